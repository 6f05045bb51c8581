"""Same limit void ratios, faster? e_min / e_max of KFS clouds under variants of the method, seed by seed.

A variant is ``RULE:Q``: the time-step rule of the compressions (``bound`` or ``per_axis``) and the
density scaling of :func:`liquefy.prepare.scaled_masses` (``mass_scaling``: grains below the radius
quantile Q made heavier; 0: true masses). For each seed, e_min (friction 0) and e_max (60 deg) at
``--p0`` are found under each variant from the same seeded cloud
(:class:`liquefy.prepare.LimitVoidRatioStudy`, one thread, the Fig. 4 settings: KFS x 10 by mass),
and the script prints e_min, e_max, the steps of each compression and the CPU time
(``time.process_time``), then each variant against the first: mean difference +/- its standard
error (Welch), the seed-to-seed spread and z (``welch.py``). A faster variant keeps the limits
when |z| < 2 and the difference is small against the spread.

    python benchmarks/limits_seeds.py --n 1000 --seeds 1 2 3 4 5 6 --variants bound:0 per_axis:0 per_axis:0.5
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

from liquefy.driver import run_protocol  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.prepare import LimitVoidRatios, LimitVoidRatioStudy  # noqa: E402
from liquefy.simulation import using_timestep_rule  # noqa: E402
from welch import print_comparison  # noqa: E402  (benchmarks/ is on sys.path when run as a script)

KEYS = ("e_min", "e_max", "steps_emin", "steps_emax", "cpu_s")


def run(seed: int, n: int, p0: float, rule: str, q: float) -> dict:
    r = sample_radii(KFS, n, seed, scale=10.0, by="mass", dim=3)
    c = time.process_time()
    with using_timestep_rule(rule):
        study = LimitVoidRatioStudy(r, 3, LimitVoidRatios(pressures=[p0], mass_scaling=q), seed=seed)
        res = run_protocol(None, study, None)
    cpu = time.process_time() - c
    h = res.history
    loose = np.asarray(h["loose"], bool)
    lim = res.limits[0]
    return {"e_min": lim.e_min, "e_max": lim.e_max, "steps_emin": float(np.sum(np.asarray(h["steps"])[~loose])),
            "steps_emax": float(np.sum(np.asarray(h["steps"])[loose])), "cpu_s": cpu}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--p0", type=float, default=1e5)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5, 6])
    ap.add_argument("--variants", nargs="+", default=["bound:0", "per_axis:0", "per_axis:0.5"],
                    help="RULE:Q, RULE a time-step rule, Q the mass_scaling radius quantile (0: off)")
    ap.add_argument("--json", default=None, help="write the rows there")
    a = ap.parse_args(argv)
    numba.set_num_threads(1)
    variants = []
    for v in a.variants:
        rule, _, q = v.partition(":")
        variants.append((v, rule, float(q or 0.0)))
    rows = {v: [] for v, _, _ in variants}
    for seed in a.seeds:
        for v, rule, q in variants:  # interleaved: every variant of one seed back to back
            row = run(seed, a.n, a.p0, rule, q)
            rows[v].append(row)
            print(f"seed {seed:3d} {v:14s} " + " ".join(f"{k}={row[k]:.5g}" for k in KEYS), flush=True)
    print(f"\n{len(a.seeds)} seeds, {a.n} spheres, p0 = {a.p0 / 1e3:g} kPa: diff = mean(variant) - mean({variants[0][0]}) "
          "+/- its standard error (Welch); spread = seed-to-seed std (pooled); z = diff / se")
    for v, _, _ in variants[1:]:
        print(f"{v} against {variants[0][0]}:")
        print_comparison(rows, variants[0][0], v, KEYS)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
