"""Time to a prepared KFS sample: e_min / e_max at one pressure, then a sample at a target ID.

    python benchmarks/prepare_speed.py [--n 8000] [--p0 1e5] [--ID0 0.8] [--rule per_axis|bound]
                                       [--method servo|growth] [--schedule secant|factor] [--phases]
                                       [--mass-scaling Q] [--limits-only]

Prints, for each of the two stages, the CPU time (``time.process_time``, steadier than the wall
clock on a shared machine), the wall clock and the time steps, then the ID reached against the
target. One thread (numba), the Fig. 4 settings (seed 1, KFS x 10 by mass, REFD from 30 deg,
the Table 1 test law for settling). ``--phases``: where the time of the sample goes, one line per
friction decrease of REFD (friction, settled porosity, steps and CPU since the previous line; the
first line includes the compression of the cloud at 30 deg). ``--mass-scaling Q``: the density
scaling of the e_min compression (:func:`liquefy.limits.scaled_masses`; default
:data:`liquefy.limits.LIMITS_MASS_SCALING`, 0: true masses); ``--limits-only``: stop after the limits.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy import ContactModel  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy import prepare  # noqa: E402
from liquefy.compression import compaction_model  # noqa: E402
from liquefy.limits import limit_void_ratio_curve  # noqa: E402
from liquefy.void_ratio import VoidRatioLimits  # noqa: E402
from liquefy.sample import prepare_sample  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402

TEST_LAW = ContactModel(rolling="rolling", params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                                   "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=8000)
    ap.add_argument("--p0", type=float, default=1e5)
    ap.add_argument("--ID0", type=float, default=0.8)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rule", choices=sorted(Simulation.TIMESTEP_SAFETY), default=Simulation.default_timestep_rule)
    ap.add_argument("--method", choices=("servo", "growth"), default="servo")
    ap.add_argument("--schedule", choices=prepare.REFD_SCHEDULES, default=None,
                    help="REFD friction schedule (default: liquefy.refd.REFD_SCHEDULE)")
    ap.add_argument("--phases", action="store_true", help="print each friction decrease of REFD")
    ap.add_argument("--limits", default=None,
                    help="JSON of liquefy.void_ratio.VoidRatioLimits: read if it exists (the limits stage is skipped), "
                         "else written after the limits stage")
    ap.add_argument("--mass-scaling", type=float, default=None,
                    help="radius quantile of the e_min compression's density scaling (default: the library's)")
    ap.add_argument("--limits-only", action="store_true", help="stop after e_min / e_max")
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    Simulation.default_timestep_rule = a.rule
    if a.schedule:
        prepare.REFD_SCHEDULE = a.schedule
    r = sample_radii(KFS, a.n, a.seed, scale=10.0, by="mass", dim=3)
    print(f"{a.n} spheres, p0 = {a.p0 / 1e3:g} kPa, rule {a.rule}, method {a.method}, "
          f"schedule {prepare.REFD_SCHEDULE}", flush=True)
    if a.limits and Path(a.limits).exists():
        lim = VoidRatioLimits.load(a.limits)
        print(f"limits from {a.limits}: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}", flush=True)
    else:
        c, w = time.process_time(), time.perf_counter()
        q = prepare.LIMITS_MASS_SCALING if a.mass_scaling is None else a.mass_scaling
        lim = limit_void_ratio_curve(r, 3, [a.p0], seed=a.seed, model=compaction_model(TEST_LAW, 0.0),
                                     method=a.method, mass_scaling=q)[0]
        c1, w1 = time.process_time() - c, time.perf_counter() - w
        print(f"limits (mass_scaling {q:g}): e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}: cpu {c1:.1f} s, "
              f"wall {w1:.1f} s", flush=True)
        if a.limits:
            lim.save(a.limits)
    if a.limits_only:
        return
    c, w = time.process_time(), time.perf_counter()
    last = [0, c]

    def phase(d):
        if a.phases and "friction_deg" in d:
            now = time.process_time()
            print(f"  friction {d['friction_deg']:7.3f} deg: porosity {d['porosity']:.5f} "
                  f"(ID {lim.relative_density(d['porosity'] / (1 - d['porosity'])):.3f}), "
                  f"{d['step'] - last[0]} steps, cpu {now - last[1]:.1f} s", flush=True)
            last[:] = [d["step"], now]

    sim, info = prepare_sample(3, a.n, a.p0, TEST_LAW, seed=a.seed, ID0=a.ID0, limits=lim, method=a.method,
                               friction_start_deg=30.0, progress=phase)
    c2, w2 = time.process_time() - c, time.perf_counter() - w
    print(f"sample at ID0 = {a.ID0}: ID = {info['ID']:.4f} (error {info['ID'] - a.ID0:+.4f}), e0 = {info.e0:.4f}, "
          f"friction {info['compaction_friction_deg']:.3g} deg, {sim.nstep} steps, dt = {sim.dt:.3g} s: "
          f"cpu {c2:.1f} s, wall {w2:.1f} s", flush=True)


if __name__ == "__main__":
    main()
