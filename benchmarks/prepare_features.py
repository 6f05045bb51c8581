"""Same sample, same test? The REFD friction schedules side by side, seed by seed.

For each seed, e_min / e_max of the cloud are found once (``limit_void_ratio_curve`` at 100 kPa),
then a sample at ``--ID0`` is prepared twice from the same seeded cloud (``prepare_sample``: REFD
from 30 deg, the test law set and settled), once with each friction schedule (``factor``: the
tutorial's 5 % steps; ``secant``: :func:`liquefy.refd.compress_to_porosity`), and a drained
triaxial test (sigma3 = 100 kPa, I = 1e-3, to ``--max-strain``) runs on each. It prints the state of
each sample (ID, p, coordination Z, unbalanced force, steps and CPU of the preparation) and the
test's features (``liquefy.features.drained_features``), then for each quantity the mean
difference secant - factor over the seeds, its standard error, the seed-to-seed spread and z:
the faster schedule gives the same sample when |z| < 2 and the difference is small against the
spread.

    python benchmarks/prepare_features.py --n 1000 --seeds 1 2 3 4 5 [--ID0 0.8] [--max-strain 0.1]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy.features import drained_features  # noqa: E402
from liquefy import ContactModel, measure  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.compression import compaction_model  # noqa: E402
from liquefy.limits import limit_void_ratio_curve  # noqa: E402
from liquefy.sample import prepare_sample  # noqa: E402
from welch import print_comparison  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

SCHEDULES = ("factor", "secant")
TEST_LAW = ContactModel(rolling="rolling", params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                                   "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})
STATE_KEYS = ("ID", "p_kPa", "Z", "unbalanced", "prep_steps", "prep_cpu_s")
FEATURE_KEYS = ("q_peak", "phi_peak_deg", "eps_a_peak", "dilatancy_max", "eps_v_max", "E50")


def run(seed, n, ID0, limits, schedule, max_strain):
    from src3d.triaxial import drained_triaxial
    c = time.process_time()
    sim, info = prepare_sample(3, n, 1e5, TEST_LAW, seed=seed, ID0=ID0, limits=limits, friction_start_deg=30.0,
                               refd_schedule=schedule)
    row = {"ID": info.ID, "p_kPa": measure.mean_stress(sim) / 1e3, "Z": measure.coordination(sim),
           "unbalanced": measure.unbalanced_force(sim), "prep_steps": sim.nstep, "prep_cpu_s": time.process_time() - c}
    h = drained_triaxial(sim, 1e5, max_strain=max_strain, inertial_number=1e-3, progress=False,
                         save_final_state=False).history
    f = drained_features(h["eps_a"], h["q"], h["eps_v"], h["p"])
    return row | {k: f[k] for k in FEATURE_KEYS}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--ID0", type=float, default=0.8)
    ap.add_argument("--max-strain", type=float, default=0.10)
    ap.add_argument("--json", default=None, help="write the rows there")
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    rows = {s: [] for s in SCHEDULES}
    keys = STATE_KEYS + FEATURE_KEYS
    for seed in a.seeds:
        r = sample_radii(KFS, a.n, seed, scale=10.0, by="mass", dim=3)
        lim = limit_void_ratio_curve(r, 3, [1e5], seed=seed, model=compaction_model(TEST_LAW, 0.0))[0]
        for schedule in SCHEDULES:  # interleaved: both schedules of one seed back to back
            row = run(seed, a.n, a.ID0, lim, schedule, a.max_strain)
            rows[schedule].append(row)
            print(f"seed {seed} {schedule:6s} " + " ".join(f"{k}={row[k]:.4g}" for k in keys), flush=True)
    print(f"\n{len(a.seeds)} seeds, {a.n} spheres, ID0 = {a.ID0}: diff = mean(secant) - mean(factor) +/- its "
          "standard error (Welch); spread = seed-to-seed std under either schedule (pooled); z = diff / se")
    print_comparison(rows, "factor", "secant", keys)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
