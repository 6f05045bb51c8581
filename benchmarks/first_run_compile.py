"""Where the first run's time goes: numba compilation per kernel, on a cold cache and on a warm one.

Runs, in a fresh subprocess with empty NUMBA_CACHE_DIR and LIQUEFY_KERNEL_DIR, a tiny simulation
(60 discs or spheres, a few steps) and the measurements a run makes (stress, energy, time step), and
prints the wall clock of every compiled function (``liquefy.compiling.per_function``: the
outermost compilations, each including what it compiles on the way), the total compilation and the
wall clock of the whole. The same run again on the now warm cache shows what a second run costs.

    python benchmarks/first_run_compile.py [--dim 2|3] [--threads 1]

Say what else ran on the machine when you quote the figures (the script prints the load average).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
from liquefy import compiling
compiling.watch(say=lambda m: None, status=lambda s: None)
import numpy as np
from liquefy import measure
from liquefy.laws import ContactModel
from liquefy.packing import random_cloud
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls
dim = int(sys.argv[1])
t_import = time.perf_counter() - t0
r = np.random.default_rng(1).uniform(0.8e-3, 1.2e-3, 60)
x, r, lo, hi = random_cloud(r, dim, seed=1)
sim = Simulation(Particles.create(x, r), Walls.box(lo, hi), ContactModel(), damping=0.2)
sim.run(20)
measure.stress_tensor(sim)
measure.elastic_energy(sim)
print(json.dumps({"import_s": t_import, "wall_s": time.perf_counter() - t0, "compile_s": compiling.seconds(),
                  "per_function": compiling.per_function()}))
'''


def run(dim: int, threads: int, env: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(dim)], cwd=ROOT,
                         env={**env, "NUMBA_NUM_THREADS": str(threads)}, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_CACHE_DIR": str(Path(tmp) / "numba"),
               "LIQUEFY_KERNEL_DIR": str(Path(tmp) / "kernels")}
        load0 = os.getloadavg()[0]
        cold = run(a.dim, a.threads, env)
        warm = run(a.dim, a.threads, env)
        load1 = os.getloadavg()[0]
    print(f"first run compile figures, {a.dim}D, {a.threads} thread(s); load average {load0:.1f} -> {load1:.1f} "
          f"on {os.cpu_count()} cores")
    print(f"{'function':60s} {'cold [s]':>9s}")
    for name, s in sorted(cold["per_function"].items(), key=lambda kv: -kv[1]):
        print(f"{name:60s} {s:9.1f}")
    for label, r in (("cold cache", cold), ("warm cache", warm)):
        print(f"{label}: total {r['wall_s']:.1f} s, of which compiling {r['compile_s']:.1f} s, "
              f"imports {r['import_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
