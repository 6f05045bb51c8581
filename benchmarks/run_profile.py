"""Where one loop run's time goes: a 1000-sphere drained triaxial test and a 400-disc cyclic biaxial test,
each as the loop runs it (`liquefy.calibrate.dem.run_test`), profiled end to end.

    python benchmarks/run_profile.py [--n3 1000] [--n2 400] [--out $TMPDIR/run_profile]

For each test it prints, in seconds and as shares of the run:

* ``prepare``: the sample's preparation (the first run on a seed only: every later run loads it);
* ``load + reconsolidate``: loading the sample and re-consolidating it with the run's law;
* ``test: physics``: the engine's steps (``advance`` of the generated kernels);
* ``test: records``: what the protocol measures between blocks (stresses, unbalanced force,
  coordination, rows);
* ``test: other``: the protocol's remaining Python (servo, checks, numba dispatch);
* ``features``: the loop's features of the curves;
* ``process start``: a fresh spawned worker's import of liquefy and load of the cached kernels, what a
  pool pays once per worker (measured in a subprocess, not in the run).

The shares come from cProfile over a second run on the prepared sample (cProfile's own overhead is
in "other"); the wall clock of that run unprofiled is printed beside them. One thread, the default
time-step rule.
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy.calibrate import dem  # noqa: E402

LAW = {"normal": "linear", "tangential": "coulomb", "params": {"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0}}
KFS = {"density": 2660.0, "gsd": "kfs", "scale": 10.0}
CASES = {
    "drained_triaxial": ({"sigma3": 100e3, "compaction_friction_deg": 10.0},
                         {"inertial_number": 1e-3, "max_strain": 0.2}),
    "cyclic_biaxial": ({"p0": 30e3, "q_amp": 9e3, "mode": "stress", "compaction_friction_deg": 10.0},
                       {"max_cycles": 10, "post_cycles": 2}),
}
ENGINE = {"damping": 0.2, "threads": 1}


def _cum(stats: pstats.Stats, name: str) -> float:
    """Cumulative seconds of every function called ``name`` (no recursion double counting at top level)."""
    return sum(v[3] for k, v in stats.stats.items() if k[2] == name)


def _process_start() -> float:
    code = ("import time; t = time.perf_counter(); import liquefy.calibrate.dem, liquefy.engine as e; "
            "e.kernels(); print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def profile(kind: str, n: int, out: Path) -> dict:
    cond, loading = CASES[kind]
    samples = out / "samples"
    shutil.rmtree(samples, ignore_errors=True)   # the preparation is timed, not loaded
    t = time.perf_counter()
    dem.prepared_sample(KFS, kind, cond, n, 1, damping=ENGINE["damping"], sample_dir=samples)
    t_prep = time.perf_counter() - t
    dem.run_test(LAW, kind, cond, KFS, n, 1, ENGINE, loading, samples)   # warms every kernel of the run
    t = time.perf_counter()
    again = dem.run_test(LAW, kind, cond, KFS, n, 1, ENGINE, loading, samples)
    wall = time.perf_counter() - t
    prof = cProfile.Profile()
    prof.enable()
    dem.run_test(LAW, kind, cond, KFS, n, 1, ENGINE, loading, samples)
    dem.test_features("t", kind, cond, again["curves"])
    prof.disable()
    st = pstats.Stats(prof)
    total = _cum(st, "run_test") + _cum(st, "test_features")
    parts = {"load + reconsolidate": _cum(st, "load_consolidated"), "test: physics": _cum(st, "advance"),
             "features": _cum(st, "test_features")}
    parts["test: records"] = _cum(st, "after_block")     # the protocol's work between blocks (the engine not in it)
    parts["test: other"] = max(total - sum(parts.values()), 0.0)
    top = sorted(((v[3], f"{k[0].split('/')[-1]}:{k[2]}") for k, v in st.stats.items()
                  if k[2] not in ("run_test", "after_block")), reverse=True)
    return {"kind": kind, "n": n, "prepare_s": t_prep, "wall_s": wall, "top": top[:25],
            "profiled_s": total, "parts": parts}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n3", type=int, default=1000, help="spheres of the drained triaxial test")
    ap.add_argument("--n2", type=int, default=400, help="discs of the cyclic biaxial test")
    ap.add_argument("--top", action="store_true", help="also list the 25 largest cumulative times of each test")
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "run_profile")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    print(f"process start (import + cached kernels, fresh process): {_process_start():.2f} s")
    for kind, n in (("drained_triaxial", a.n3), ("cyclic_biaxial", a.n2)):
        r = profile(kind, n, a.out)
        print(f"\n{kind}, {n} particles: preparation {r['prepare_s']:.1f} s (first run on a seed only); "
              f"a run on the prepared sample {r['wall_s']:.2f} s unprofiled, {r['profiled_s']:.2f} s profiled")
        for k, v in r["parts"].items():
            print(f"  {k:22s} {v:8.2f} s  {100 * v / r['profiled_s']:5.1f} %")
        if a.top:
            print("  largest cumulative times:")
            for v, name in r["top"]:
                print(f"    {v:8.2f} s  {name}")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
