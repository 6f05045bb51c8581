"""The lateral stress of the 3D drained test of tests/test_triaxial.py, row by row, under each time-step rule.

    python benchmarks/servo_scatter.py --seeds 1 2 3 4 5 6 [--rules bound per_axis]

For each seed and rule: 400 KFS spheres (radii and cloud of that seed) compacted frictionless at
100 kPa, settled with the test law (linear + Coulomb 30 deg + rolling 0.15/0.5), then the drained
test (sigma3 = 100 kPa, I = 1e-3, 12 % axial strain), the whole path under the rule. It prints the
statistics of the lateral stress error s_lat / sigma3 - 1 over the ~500 history readings (two
lateral walls x ~255 rows): the signed mean (the servo's lag), the mean |error|, its 95th and 99th
percentiles and the largest one. Each reading is the instantaneous wall force, which scatters about
sigma3: YADE's servo (liquefy/walls.py) corrects a force imbalance per step, ringing with a period
of 6.7 steps and an e-folding of 9 steps (the roots of z^2 - 1.05 z + 0.8 of its recursion
shift_n = 0.75 err_n / K + 0.8 shift_n-1 on a wall of stiffness K), so the imbalance a grain
rearrangement at a wall builds before the correction, and the scatter, grow with the step.
"""
import argparse
import sys
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy import ContactModel  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.compression import cloud_simulation, isotropic_compression, with_friction  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402
from src3d.triaxial import drained_triaxial  # noqa: E402

SIGMA3 = 1e5
TEST_LAW = ContactModel(rolling="rolling", params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                                   "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})


def lateral_error(seed: int, rule: str, n: int = 400):
    """(dt [s], (R,) lateral stress errors of every history row of both lateral walls)."""
    Simulation.default_timestep_rule = rule
    sim = cloud_simulation(sample_radii(KFS, n, seed), 3, seed, with_friction(TEST_LAW.with_effect("rolling", "none"), 0.0))
    if not isotropic_compression(sim, SIGMA3).converged:
        raise RuntimeError(f"seed {seed}: the frictionless compaction did not converge")
    sim.model = TEST_LAW
    if not isotropic_compression(sim, SIGMA3).converged:
        raise RuntimeError(f"seed {seed}: the sample did not settle with the test law")
    h = drained_triaxial(sim, SIGMA3, max_strain=0.12, inertial_number=1e-3, progress=False,
                         save_final_state=False).history
    return sim.dt, np.concatenate([h["s_lat1"], h["s_lat2"]]) / SIGMA3 - 1.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--rules", nargs="+", choices=sorted(Simulation.TIMESTEP_SAFETY), default=["bound", "per_axis"])
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    for rule in a.rules:
        for seed in a.seeds:
            dt, e = lateral_error(seed, rule)
            x = np.abs(e)
            print(f"{rule:8s} seed {seed:2d} dt {dt:.3g} s, {e.size} readings: signed mean {e.mean():+.5f}, "
                  f"mean |err| {x.mean():.5f}, p95 {np.quantile(x, 0.95):.4f}, p99 {np.quantile(x, 0.99):.4f}, "
                  f"max {x.max():.4f} ({int((x > 0.02).sum())} above 2 %)", flush=True)


if __name__ == "__main__":
    main()
