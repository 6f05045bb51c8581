"""The figures behind liquefy.sizes: memory per particle and per study run.

For each dimension: tracemalloc's peak while a random cloud of N particles is made and run for 10
steps (after a warm-up, so that numba's one-time allocations are not counted), and the bytes of
every array of a compacted sample of M particles (at 100 kPa, friction 0: the densest packing, the
most contacts) after a neighbour rebuild; both per particle. Then the
memory of the design points, runs and run configs of a Latin-hypercube study of P points (two
parameters), per run. ``python benchmarks/memory_estimates.py [--n 4000] [--m 400] [--p 2000]``
prints one line each.
"""
from __future__ import annotations

import argparse
import tracemalloc

import numpy as np

from liquefy.gsd import KFS, sample_radii
from liquefy.compression import cloud_simulation
from liquefy.sample import make_sample
from liquefy.sizes import BYTES_PER_DESIGN_POINT, BYTES_PER_PARTICLE


def _array_bytes(obj, seen=None) -> int:
    seen = set() if seen is None else seen
    total = 0
    for v in vars(obj).values():
        if isinstance(v, np.ndarray) and id(v) not in seen:
            seen.add(id(v))
            total += v.nbytes
        elif hasattr(v, "__dict__") and type(v).__module__.startswith("liquefy") and id(v) not in seen:
            seen.add(id(v))
            total += _array_bytes(v, seen)
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4000, help="particles of the cloud")
    ap.add_argument("--m", type=int, default=400, help="particles of the compacted sample")
    ap.add_argument("--p", type=int, default=2000, help="points of the study design")
    a = ap.parse_args()
    for dim in (2, 3):   # warm-up: numba's first calls allocate (loading the compiled kernels) once
        cloud_simulation(sample_radii(KFS, 50, 2, dim=dim), dim, 2).run(10)
    for dim in (2, 3):
        r = sample_radii(KFS, a.n, 1, dim=dim)
        tracemalloc.start()
        sim = cloud_simulation(r, dim, 1)
        sim.run(10)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        dense = make_sample(dim, a.m, 100e3, seed=1)
        dense.run(1)
        packed = _array_bytes(dense) / a.m
        print(f"{dim}D: cloud of {a.n}: peak {peak / a.n:.0f} B/particle; compacted sample of {a.m}: arrays "
              f"{packed:.0f} B/particle ({dense.pi.shape[0] / a.m:.1f} pairs a particle); "
              f"liquefy.sizes estimate {BYTES_PER_PARTICLE} B")
    print(f"study: {_study_bytes(a.p):.0f} B a run for its design point and config; liquefy.sizes estimate "
          f"{BYTES_PER_DESIGN_POINT} B (with its result's curves)")


def _study_bytes(points: int) -> float:
    import tempfile
    from pathlib import Path

    from liquefy.study import design
    from liquefy.study.spec import read_study

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "study.toml"
        p.write_text(f'[study]\ndesign = "lhs"\npoints = {points}\n[base.test]\nkind = "cyclic_biaxial"\n'
                     '[parameters]\nfriction_deg = { low = 20.0, high = 40.0 }\n'
                     'young = { low = 1e8, high = 1e9, scale = "log" }\n')
        study = read_study(p)
        tracemalloc.start()
        runs = design.runs(study)
        configs = [design.run_config(study, r) for r in runs]
        now, _ = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert len(configs) == len(runs)
    return now / len(runs)


if __name__ == "__main__":
    main()
