#!/usr/bin/env python3
"""Where the time of one step goes: the kernels of ``liquefy.engine.advance`` timed one by one.

    python3 benchmarks/profile_step.py [-n 8000] [--threads 1] [--steps 1000] [--dim 3]

Loads the cached benchmark packing (liquefy/bench.py: builds it if needed) and replays advance()'s
step in Python, timing each kernel: the pair loop (``_pairs``), the particle update (``_particles``:
sum of the thread buffers, walls, damped leapfrog), the servo and the neighbour rebuilds. This is the
step of two or more threads; on one thread advance() runs the same two loops in one parallel region
(``_step``, one launch fewer), which the last line times as a whole. One thread is timed with the thread's CPU time (robust to other jobs on the
machine), more threads with the wall clock. py-spy cannot look inside numba-compiled code (it shows
only ``advance``), hence this script.

``--order morton`` / ``random`` first lists the particles in Morton (Z-curve) order or at random instead of
the cell order the packing has from its cloud (``liquefy.packing.random_cloud`` sorts by cell), to see what
the memory order costs; the pairs then start without history.

It calls the kernels' private signatures as of this writing: if engine.advance changes, update it.
"""
import argparse
import time

import numba
import numpy as np


def morton_order(x, bits=10):
    """Indices that sort the points x (N, dim) along the Morton (Z-order) curve of a 2^bits grid."""
    q = ((x - x.min(axis=0)) / max(np.ptp(x, axis=0).max(), 1e-300) * (2**bits - 1)).astype(np.uint64)
    code = np.zeros(len(x), dtype=np.uint64)
    for b in range(bits):
        for a in range(x.shape[1]):
            code |= ((q[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(x.shape[1] * b + a)
    return np.argsort(code, kind="stable")


def reorder(sim, order):
    """List the particles of sim in ``order`` (the neighbour list is rebuilt, without history)."""
    p = sim.particles
    for name in ("pos", "vel", "angvel", "radius", "mass", "inertia", "fixed"):
        v = getattr(p, name)
        v[:] = v[order]
    sim._pos_ref[:] = sim._pos_ref[order]
    sim.pi, sim.pj = np.zeros(0, np.int32), np.zeros(0, np.int32)
    sim.istart = np.zeros(p.n + 1, np.int64)
    sim.history = np.zeros((0, sim.history.shape[1]))
    sim._must_rebuild = True


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=8000)
    ap.add_argument("--dim", type=int, default=3, choices=(2, 3))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--skin", type=float, default=None, help="Verlet skin as a fraction of the mean radius")
    ap.add_argument("--order", choices=("cell", "morton", "random"), default="cell",
                    help="memory order of the particles (cell: as the packing has it)")
    a = ap.parse_args()
    numba.set_num_threads(a.threads)
    from liquefy import bench
    from liquefy.walls import servo

    sim = bench.dense_packing(a.dim, a.n, 1)
    if a.skin is not None:
        sim.skin = a.skin * float(np.mean(sim.particles.radius))
        sim._must_rebuild = True
    if a.order != "cell":
        reorder(sim, morton_order(sim.particles.pos[:, :a.dim]) if a.order == "morton"
                else np.random.default_rng(0).permutation(sim.particles.n))
    sim.run(200)
    p, w = sim.particles, sim.walls
    n, dim, thr = p.n, sim.dim, a.threads
    nchunk = 8 * thr
    ovc, kvc = np.zeros(thr), np.zeros(thr, dtype=np.int64)
    fbuf, tbuf = np.zeros((thr, n, 3)), np.zeros((thr, n, 3))
    near, apart = np.empty(sim.pi.size, np.int32), np.empty(sim.pi.size, np.int32)
    count = np.empty(n, np.int64)
    clock = time.thread_time if thr == 1 else time.perf_counter
    half_skin2 = 0.25 * sim.skin ** 2
    t = {"pairs": 0.0, "particles": 0.0, "servo": 0.0, "rebuild": 0.0}
    rebuilds = 0
    kern = sim.kernels()  # the loops compiled against the effect registry
    lt = kern.id_tuple(sim._li)
    for _ in range(a.steps):
        c0 = clock()
        kern._pairs(sim.pj, sim.pi, sim.istart, p.pos, p.vel, p.angvel, p.radius, p.mass, p.fixed, sim._lp, lt,
                    sim.history, sim.dt, fbuf, tbuf, sim.touch, sim.slide, sim.fnk, sim.fck, True, near, apart, count,
                    ovc, kvc)
        c1 = clock()
        f, k, _, d2max, _ = kern._particles(fbuf, tbuf, p.pos, p.vel, p.angvel, p.radius, p.mass, p.inertia,
                                              p.fixed, sim.force, sim.torque, w.pos, dim, sim._lp, lt,
                                              sim.gravity, sim.damping, sim.dt, sim._pos_ref, nchunk)
        c2 = clock()
        w.force[:] = f
        w.stiffness[:] = k
        servo(w.pos, w.vel, w.mode, w.target, w.max_vel, w.shift, w.feed, w.force, w.stiffness, dim, sim.dt,
              w.wall_damping)
        w.pos[:] += w.vel * sim.dt
        c3 = clock()
        if d2max > half_skin2:
            (sim.pi, sim.pj, sim.istart, sim.history) = kern.rebuild_threads(
                p.pos, p.radius, dim, sim.skin, sim.pi, sim.pj, sim.istart, sim.history, lt)
            m = sim.pi.size
            sim.touch, sim.slide, sim.fnk = np.zeros(m, np.int8), np.zeros(m, np.int8), np.zeros(m)
            sim.fck = np.zeros((m, 4))
            near, apart = np.empty(m, np.int32), np.empty(m, np.int32)
            sim._pos_ref[:] = p.pos
            rebuilds += 1
        c4 = clock()
        t["pairs"] += c1 - c0
        t["particles"] += c2 - c1
        t["servo"] += c3 - c2
        t["rebuild"] += c4 - c3
    tot = sum(t.values())
    print(f"{dim}D N={n} threads={thr} order={a.order}: {sim.pi.size / n:.2f} neighbour pairs per particle, "
          f"{sim.touch.sum() / sim.pi.size:.2f} of them touching, {rebuilds} rebuilds in {a.steps} steps")
    for key, v in t.items():
        print(f"  {key:10s} {v / a.steps * 1e6:9.1f} us/step {v / a.steps / n * 1e9:7.1f} ns/particle {100 * v / tot:5.1f} %")
    print(f"  total      {tot / a.steps * 1e6:9.1f} us/step {tot / a.steps / n * 1e9:7.1f} ns/particle "
          f"-> {n * a.steps / tot:.3g} particle-steps/s")
    c0 = clock()
    sim.run(a.steps)  # advance() itself (one thread: the pair and particle loops in one region)
    t_run = clock() - c0
    print(f"  advance()  {t_run / a.steps * 1e6:9.1f} us/step {t_run / a.steps / n * 1e9:7.1f} ns/particle "
          f"-> {n * a.steps / t_run:.3g} particle-steps/s")


if __name__ == "__main__":
    main()
