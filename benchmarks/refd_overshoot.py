"""Where REFD stops in small samples: the REFD runs of tests/test_prepare.py and tests/test_undrained.py over seeds.

    python benchmarks/refd_overshoot.py --seeds 1 2 3 4 5 6 [--rule per_axis|bound]
    python benchmarks/refd_overshoot.py --loose --seeds 1 2 3 4 5 6 7 8 [--rule ...]

Default: e_min / e_max of 500 KFS spheres (radii and cloud of seed 3, linear + Coulomb, 100 kPa) are found
once under the rule, then each cloud seed (the same radii) is compressed at 30 deg and brought to
ID 0.7 by REFD with each schedule (``factor``: the tutorial's 5 % steps; ``secant``: the default,
:func:`liquefy.refd.compress_to_porosity`). It prints the steps, the ID reached and the settled
(friction [deg], ID) states of the secant schedule's drops: at 500 spheres a friction drop of a few
percent can set off a collapse of the packing that carries it well past the target in one drop.

--loose: the loose sample of tests/test_undrained.py for each seed (300 spheres at 200 kPa, the
calibration loop's preparation, ``liquefy.calibrate.dem.prepared_sample``): ID0 = 0.1, the ID it reached and
the compaction friction it ended at (above 30 deg: REFD started again from the e_max friction), and
the ID of the 30 deg compaction of the same cloud.
"""
import argparse
import json
import sys
import tempfile
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy import ContactModel  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.compression import cloud_simulation, with_friction  # noqa: E402
from liquefy.limits import limit_void_ratios  # noqa: E402
from liquefy.refd import compress_to_porosity  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402

N, P = 500, 1e5
MODEL = ContactModel(params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0})


def loose(seeds, rule):
    from liquefy.calibrate import dem
    material = {"gsd": "kfs", "scale": 10.0, "density": 2660.0}
    for seed in seeds:
        with tempfile.TemporaryDirectory() as tmp:
            _, info = dem.prepared_sample(material, "undrained_triaxial", {"p0": 2e5, "ID0": 0.1}, 300, seed,
                                          sample_dir=tmp, timestep_rule=rule)
            _, at30 = dem.prepared_sample(material, "undrained_triaxial", {"p0": 2e5, "compaction_friction_deg": 30.0},
                                          300, seed, sample_dir=tmp, timestep_rule=rule)
            lim = json.loads(dem.limits_path(material, "undrained_triaxial", {"p0": 2e5}, 300, seed, sample_dir=tmp,
                                             timestep_rule=rule).read_text())
            id30 = (lim["e_max"] - at30["e0"]) / (lim["e_max"] - lim["e_min"])
            print(f"{rule} seed {seed}: ID0 0.1 -> ID {info['ID']:.3f} at {info['compaction_friction_deg']:.2f} deg; "
                  f"the 30 deg compaction: ID {id30:.3f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--rule", choices=sorted(Simulation.TIMESTEP_SAFETY), default=Simulation.default_timestep_rule)
    ap.add_argument("--ID0", type=float, default=0.7)
    ap.add_argument("--loose", action="store_true", help="the loose sample of tests/test_undrained.py instead")
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    if a.loose:
        return loose(a.seeds, a.rule)
    Simulation.default_timestep_rule = a.rule
    radii = sample_radii(KFS, N, 3)
    lim = limit_void_ratios(radii, 3, P, seed=3, model=MODEL)
    print(f"rule {a.rule}: e_min {lim.e_min:.4f}, e_max {lim.e_max:.4f}", flush=True)
    for seed in a.seeds:
        for schedule in ("factor", "secant"):
            sim = cloud_simulation(radii, 3, seed, with_friction(MODEL, 30.0))
            drops = []
            res = compress_to_porosity(sim, P, float(lim.porosity(a.ID0)), limits=lim, schedule=schedule,
                                       progress=lambda d: "friction_deg" in d and drops.append(
                                           f"{d['friction_deg']:.2f}:{lim.relative_density(d['porosity'] / (1 - d['porosity'])):.3f}"))
            print(f"seed {seed} {schedule:6s} {res.steps:7d} steps, ID {res.ID:.3f} ({res.ID - a.ID0:+.3f}), "
                  f"friction {res.friction_deg:.2f} deg" + (f"; drops {' '.join(drops)}" if schedule == "secant" else ""),
                  flush=True)


if __name__ == "__main__":
    main()
