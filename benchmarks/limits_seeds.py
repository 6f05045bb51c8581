"""Same limit void ratios, faster? e_min / e_max of KFS clouds under variants of the method, seed by seed.

A variant is ``RULE:Q[:CAP]``: the time-step rule of the compressions (``bound`` or ``per_axis``), the
density scaling of :func:`liquefy.limits.scaled_masses` (``mass_scaling``: grains below the radius
quantile Q made heavier; 0: true masses) and the servo's speed cap: a number scales
``max_strain_per_step`` (default 1), ``bound`` sets each wall's cap [m/s] from the bound rule's step
(``max_strain_per_step L / dt_bound``, the physical compression speed of ``bound:0`` at any step rule).
Each compression also reports ``capped``: the fraction of its servo blocks that end with a wall at its
speed cap (|F_err / K_wall| > max_vel dt on the last step, the clipping of ``liquefy.walls.servo``).
For each seed, e_min (friction 0) and e_max (60 deg) at
``--p0`` are found under each variant from the same seeded cloud
(:class:`liquefy.limits.LimitVoidRatioStudy`, one thread, the Fig. 4 settings: KFS x 10 by mass),
and the script prints e_min, e_max, the steps of each compression and the CPU time
(``time.process_time``), then each variant against the first: mean difference +/- its standard
error (Welch), the seed-to-seed spread and z (``welch.py``), and the paired difference (the same
cloud under both variants) +/- its standard error. A faster variant keeps the limits when |z| < 2 and
the difference is small against the spread.

    python benchmarks/limits_seeds.py --n 1000 --seeds 1 2 3 4 5 6 --variants bound:0 per_axis:0 per_axis:0.5
    python benchmarks/limits_seeds.py --n 2000 --seeds 1 2 3 4 5 6 --branches emax \
        --variants bound:0 per_axis:0 per_axis:0:bound
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy import compression  # noqa: E402
from liquefy.driver import run_protocol  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.compression import IsotropicCompressionTest  # noqa: E402
from liquefy.limits import LimitVoidRatios, LimitVoidRatioStudy  # noqa: E402
from liquefy.simulation import using_timestep_rule  # noqa: E402
from welch import print_comparison  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

KEYS = ("e_min", "e_max", "steps_emin", "steps_emax", "capped_emin", "capped_emax", "dt_ratio", "cpu_s")
_servo_all = compression._servo_all


def _capped(sim) -> float:
    """Fraction of the stress-controlled walls whose last servo correction was clipped at max_vel dt."""
    w = sim.walls
    on = w.mode == 1
    err = np.abs(w.force - w.target * w.areas())
    cap = w.max_vel * sim.dt
    clipped = np.where(w.stiffness > 0, err / np.where(w.stiffness > 0, w.stiffness, 1.0) > cap, err > 0)
    return float(np.mean(clipped[on])) if np.any(on) else 0.0


class _Count:
    """Instruments the compressions of one study run: servo blocks, blocks ending with a wall at its
    cap, and the bound-rule / in-force step ratio at the end of each compression."""

    def __init__(self, cap: str):
        self.cap, self.blocks, self.capped, self.ratio = cap, 0, 0, []

    def servo_all(self, sim, target, max_strain_per_step):
        if self.cap == "bound":  # the bound rule's physical speed cap at the step in force
            max_strain_per_step *= sim.dt / sim.estimate_timestep("bound")
        else:
            max_strain_per_step *= float(self.cap)
        _servo_all(sim, target, max_strain_per_step)

    def __enter__(self):
        count, after, result = self, IsotropicCompressionTest.after_block, IsotropicCompressionTest.result

        def after_block(test, sim, nsteps):
            if test.phase == "servo":
                count.blocks += 1
                count.capped += _capped(sim) > 0.0
            return after(test, sim, nsteps)

        def res(test, run):
            count.ratio.append(test.sim.estimate_timestep("bound") / test.sim.dt)
            return result(test, run)

        self._saved = (after, result)
        IsotropicCompressionTest.after_block, IsotropicCompressionTest.result = after_block, res
        compression._servo_all = self.servo_all
        return self

    def __exit__(self, *exc):
        IsotropicCompressionTest.after_block, IsotropicCompressionTest.result = self._saved
        compression._servo_all = _servo_all


def run(seed: int, n: int, p0: float, rule: str, q: float, cap: str = "1", branches=("emin", "emax")) -> dict:
    r = sample_radii(KFS, n, seed, scale=10.0, by="mass", dim=3)
    row = {"e_min": np.nan, "e_max": np.nan}
    c = time.process_time()
    ratio = []
    for b in branches:  # one branch at a time, to count each one's capped blocks
        with using_timestep_rule(rule), _Count(cap) as count:
            study = LimitVoidRatioStudy(r, 3, LimitVoidRatios(pressures=[p0], mass_scaling=q), seed=seed,
                                        branches=(b,))
            run_protocol(None, study, None)
        row["e_min" if b == "emin" else "e_max"] = study.e[b][0]
        row[f"steps_{b}"] = float(study.steps)
        row[f"capped_{b}"] = count.capped / max(count.blocks, 1)
        ratio += count.ratio
    row["dt_ratio"] = float(np.mean(ratio))
    row["cpu_s"] = time.process_time() - c
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--p0", type=float, default=1e5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--variants", nargs="+", default=["bound:0", "per_axis:0", "per_axis:0.5"],
                    help="RULE:Q[:CAP], RULE a time-step rule, Q the mass_scaling radius quantile (0: off), "
                         "CAP a factor on max_strain_per_step or 'bound' (the bound rule's speed cap in m/s)")
    ap.add_argument("--branches", nargs="+", default=["emin", "emax"], choices=["emin", "emax"])
    ap.add_argument("--json", default=None, help="write the rows there")
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    variants = []
    for v in a.variants:
        rule, q, cap = (v.split(":") + ["", ""])[:3]
        variants.append((v, rule, float(q or 0.0), cap or "1"))
    rows = {v[0]: [] for v in variants}
    for seed in a.seeds:
        for v, rule, q, cap in variants:  # interleaved: every variant of one seed back to back
            row = run(seed, a.n, a.p0, rule, q, cap, tuple(a.branches))
            rows[v].append(row)
            print(f"seed {seed:3d} {v:18s} " + " ".join(f"{k}={row.get(k, np.nan):.5g}" for k in KEYS), flush=True)
    print(f"\n{len(a.seeds)} seeds, {a.n} spheres, p0 = {a.p0 / 1e3:g} kPa: diff = mean(variant) - mean({variants[0][0]}) "
          "+/- its standard error (Welch); spread = seed-to-seed std (pooled); z = diff / se")
    keys = [k for k in KEYS if all(k in r for r in rows[variants[0][0]])]
    for v in [v[0] for v in variants[1:]]:
        print(f"{v} against {variants[0][0]}:")
        print_comparison(rows, variants[0][0], v, keys)
        for k in ("e_min", "e_max"):
            d = np.array([b[k] - a_[k] for a_, b in zip(rows[variants[0][0]], rows[v])], float)
            d = d[np.isfinite(d)]
            if d.size >= 2:
                se = d.std(ddof=1) / np.sqrt(d.size)
                print(f"  paired {k}: {d.mean():+.4f} +/- {se:.4f} (z {d.mean() / se if se > 0 else np.nan:+.2f}, "
                      f"{d.size} seeds)")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
