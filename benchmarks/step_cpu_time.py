"""Least disturbed step cost on a busy machine: the main thread's CPU time of the fastest of 30 blocks of
100 steps on the bench packing (``python benchmarks/step_cpu_time.py DIM [N]``; ``liquefy.bench.dense_packing``
of N particles, default 8000 spheres / 10000 discs, cached in $LIQUEFY_CACHE, built on first use). Prints one
JSON line with ns per particle-step."""
import json
import sys
import time

import numba

from liquefy import bench

numba.set_num_threads(1)
dim = int(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else (8000 if dim == 3 else 10000)
sim = bench.dense_packing(dim, n, 1)
sim.run(200)
best = 1e9
for _ in range(30):
    t = time.thread_time()
    sim.run(100)
    best = min(best, time.thread_time() - t)
print(json.dumps({"dim": dim, "ns_per_particle_step": 1e9 * best / (100 * n)}))
