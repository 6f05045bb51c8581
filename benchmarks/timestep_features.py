"""Same features with either time-step rule? A drained triaxial and a cyclic test, seed by seed.

For each seed the whole path (preparation and test) runs twice, once with the rule before
(``bound``, safety 0.5) and once with YADE's per-axis rule (``per_axis``, safety 0.8, the default now;
:meth:`liquefy.simulation.Simulation.estimate_timestep`), via ``Simulation.default_timestep_rule``.
It prints the features (``liquefy.features.drained_features`` / ``cyclic_features``) of each run,
then for each feature the mean difference per_axis - bound over the seeds, its standard error,
and the seed-to-seed standard deviation under one rule: the rule is harmless when the difference
is small against the seed-to-seed spread.

    python benchmarks/timestep_features.py drained --seeds 1 2 3 4 [--n 400]
    python benchmarks/timestep_features.py cyclic --seeds 1 2 3 4 5 6
    python benchmarks/timestep_features.py test-step --seeds 2 3 4

test-step: the control that separates the test's step from the preparation's: one sample per seed
prepared with ``bound``, then the drained test on it twice, with each rule's step (the per-axis
step is 2.37x the bound one on these packings).

The drained test takes the rule's step itself (its lateral servo follows the walls' motion, so its
lag no longer grows with dt: ``benchmarks/servo_lag.py``); the logs in benchmarks/results/ named
``*_seeds1-10`` and ``*_seeds11-24`` were made before that, with every drained test at the bound step.

drained: n spheres (default 400) of the KFS curve, compacted frictionless (dense) at 100 kPa,
settled with the test law (linear + Coulomb 30 deg + rolling 0.15/0.5), drained triaxial at I = 1e-3
to 8 % axial strain. cyclic: 100 discs compacted at 10 deg (dense), stress cycles q_amp = 10 kPa at
p0 = 30 kPa, I = 1e-4, up to 15 cycles.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy.features import cyclic_features, drained_features  # noqa: E402
from liquefy import ContactModel  # noqa: E402
from liquefy.sample import prepare_sample  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402
from welch import print_comparison  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

RULES = ("bound", "per_axis")
TEST_LAW = ContactModel(rolling="rolling", params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                                   "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})
DRAINED_KEYS = ("q_peak", "eps_a_peak", "phi_peak_deg", "dilatancy_max", "eps_v_max", "phi_end_deg", "E50")
CYCLIC_KEYS = ("liquefied", "cycles_to_liquefaction", "ru_cycle_1", "ru_cycle_3", "ru_max", "q_amplitude",
               "strain_amplitude_before")


def drained(seed, n):
    from src3d.triaxial import drained_triaxial
    sim, info = prepare_sample(3, n, 1e5, TEST_LAW, seed=seed, compaction_friction_deg=0.0)
    dt = sim.estimate_timestep()
    res = drained_triaxial(sim, 1e5, max_strain=0.08, inertial_number=1e-3, progress=False,
                           save_final_state=False)
    h = res.history
    f = drained_features(h["eps_a"], h["q"], h["eps_v"], h["p"])
    return {k: f[k] for k in DRAINED_KEYS} | {"e0": info.e0, "dt": dt, "steps": sim.nstep}


def cyclic(seed, n=100):
    from liquefy.cyclic import cyclic_biaxial
    sim, info = prepare_sample(2, n, 30e3, ContactModel(params={"friction_deg": 30.0}), seed=seed,
                               compaction_friction_deg=10.0, compaction_rolling=True, settle=False)
    dt = sim.estimate_timestep()
    res = cyclic_biaxial(sim, mode="stress", q_amp=10e3, max_cycles=15, post_cycles=0, outdir=None,
                         inertial_number=1e-4, progress=False)
    h = res.history
    f = cyclic_features(h["cycle"], h["p"], h["q"], h["gamma"])
    ru = np.asarray(f["ru_per_cycle"], float)
    # r_u reached by the end of cycle k (1 once liquefied); a continuous feature where the binary
    # "liquefied within 15 cycles" of a 100-disc sample is mostly fabric luck
    f["ru_cycle_1"] = float(np.max(ru[:1])) if ru.size >= 1 else 1.0
    f["ru_cycle_3"] = float(np.max(ru[:3])) if ru.size >= 3 else 1.0
    f["liquefied"] = float(f["liquefied"])
    return {k: f[k] for k in CYCLIC_KEYS} | {"e0": info.e0, "dt": dt, "steps": sim.nstep}


def test_step(seed, n):
    from liquefy import io
    from src3d.triaxial import drained_triaxial
    Simulation.default_timestep_rule = "bound"
    sim, _ = prepare_sample(3, n, 1e5, TEST_LAW, seed=seed, compaction_friction_deg=0.0)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        io.save_state(sim, Path(tmp) / "s.npz")
        for rule in RULES:
            s = io.load_state(Path(tmp) / "s.npz")
            s.timestep_rule, s.timestep_safety = rule, Simulation.TIMESTEP_SAFETY[rule]
            h = drained_triaxial(s, 1e5, max_strain=0.08, inertial_number=1e-3, progress=False,
                                 save_final_state=False).history
            out[rule] = drained_features(h["eps_a"], h["q"], h["eps_v"], h["p"])
            out[rule]["dt"] = s.dt
    b, p = out["bound"], out["per_axis"]
    print(f"seed {seed} same sample: dt {b['dt']:.3g} -> {p['dt']:.3g} s; " + "; ".join(
        f"{k} {b[k]:.4g} -> {p[k]:.4g}" for k in DRAINED_KEYS) + f"; q_peak {p['q_peak'] / b['q_peak'] - 1:+.2%}",
        flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("test", choices=("drained", "cyclic", "test-step"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--n", type=int, default=None, help="particles (drained: 400, cyclic: 100)")
    ap.add_argument("--json", default=None, help="write the rows there")
    a = ap.parse_args(argv)
    if a.test == "test-step":
        for seed in a.seeds:
            test_step(seed, a.n or 400)
        return
    run = drained if a.test == "drained" else cyclic
    keys = (DRAINED_KEYS if a.test == "drained" else CYCLIC_KEYS) + ("e0",)
    rows = {rule: [] for rule in RULES}
    for seed in a.seeds:
        for rule in RULES:  # interleaved: both rules of one seed back to back
            Simulation.default_timestep_rule = rule
            t = time.process_time()
            row = run(seed, a.n or (400 if a.test == "drained" else 100))
            row["cpu_s"] = time.process_time() - t
            rows[rule].append(row)
            print(f"seed {seed} {rule:8s} " + " ".join(f"{k}={row[k]:.4g}" for k in keys + ("dt", "steps", "cpu_s")),
                  flush=True)
    print(f"\n{a.test}: {len(a.seeds)} seeds. A different step sends a granular packing down another path "
          "(chaos), so the two runs of a seed are two samples, not a pair: diff = mean(per_axis) - mean(bound) "
          "+/- its standard error (Welch); spread = seed-to-seed std under either rule (pooled); "
          "z = diff / se (|z| < 2: no detectable change)")
    print_comparison(rows, "bound", "per_axis", keys + ("dt", "steps", "cpu_s"), width=24, counts=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
