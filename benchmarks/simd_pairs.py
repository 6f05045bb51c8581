#!/usr/bin/env python3
"""Would SIMD over contacts make the pair pass faster? The engine's pair pass against two vectorised ones.

    python3 benchmarks/simd_pairs.py [-n 8000] [--repeat 300] [--rounds 3]

Issue 12 item 4 (a step twice as fast as LAMMPS) asks what a different memory layout could give. The
engine's pair pass (``liquefy.engine._chunk``, one thread) computes each contact in scalar registers.
numba (LLVM) vectorises a loop only when it reads and writes contiguous arrays, so this script times,
on the cached 8000-sphere bench packing (linear + Coulomb, 30 deg):

* ``engine``: the engine's pair pass (``kernels()._pairs`` on one buffer: the forces only, no update);
* ``gathered``: the same contacts in three passes: sort and gather every touching pair's 23 numbers
  (positions, radii, velocities, spins of i and j, its shear spring) into one array per number,
  compute the contact law over those arrays (AVX: 4 contacts at a time), then scatter the forces row
  by row as the engine sums them and write the springs back. Its results must be the engine's bit
  for bit (checked);
* ``law (scalar)``: the gathered pass's contact law compiled without numba's parallel pass (no
  no-alias guarantee, so LLVM keeps it scalar): what vectorising the law gains;
* ``in-loop gathers``: the contact law over all listed pairs, reading i's and j's data through the
  pair indices (AVX gather instructions) and writing forces to contiguous arrays; it leaves out the
  spring write-back (which stops LLVM vectorising) and sums no forces per particle, so it is not a
  whole pass.

For each it prints ns per particle (best of ``--rounds``) and whether LLVM vectorised the contact law
(ymm/zmm registers, gather instructions in its machine code). The contact law here is a copy of
linear + Coulomb as the effects compute it (``liquefy/effects/linear.py``, ``coulomb.py``,
``geometry.py``), kept only to measure; the bit-for-bit check fails if they drift apart.
It calls the kernels' private signatures as of this writing (as ``profile_step.py`` does).
"""
import argparse
import math
import time

import numba
import numpy as np

from liquefy.numba_options import KERNEL

NG = 23  # gathered numbers per contact


@numba.njit(**KERNEL, parallel=True)
def split_gather(pj, istart, pos, vel, angvel, radius, hist, near, apart, count, G, nn):
    """Sort the pairs into touching (near) and apart ones and gather each touching pair's data into
    G (NG, M) (branch-free: every pair is written, the apart ones overwritten). nn: (2,) counts out."""
    for c in numba.prange(1):
        n = radius.shape[0]
        nt = 0
        na = 0
        for i in range(n):
            n0 = nt
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2]
            ri = radius[i]
            for k in range(istart[i], istart[i + 1]):
                j = pj[k]
                dx = pos[j, 0] - xi
                dy = pos[j, 1] - yi
                dz = pos[j, 2] - zi
                rs = ri + radius[j]
                t = (dx * dx + dy * dy + dz * dz) < rs * rs
                G[0, nt] = xi
                G[1, nt] = yi
                G[2, nt] = zi
                G[3, nt] = ri
                for a in range(3):
                    G[4 + a, nt] = vel[i, a]
                    G[7 + a, nt] = angvel[i, a]
                    G[10 + a, nt] = pos[j, a]
                    G[14 + a, nt] = vel[j, a]
                    G[17 + a, nt] = angvel[j, a]
                    G[20 + a, nt] = hist[k, a]
                G[13, nt] = radius[j]
                near[nt] = k
                apart[na] = k
                nt += t
                na += 1 - t
            count[i] = nt - n0
        nn[0] = nt
        nn[1] = na


@numba.njit(**KERNEL, inline="always")
def law(ri, rj, dx, dy, dz, vix, viy, viz, wix, wiy, wiz, vjx, vjy, vjz, wjx, wjy, wjz, x, y, z, young, ratio, mu,
        dt):
    """Linear + Coulomb on one contact, in the order of the effects' operations (forces on i, torques).

    A deliberate copy of geometry.contact and the effects (module docstring), on scalar arguments instead
    of (N, 3) arrays read through the pair indices: what lets LLVM vectorise the gathered pass.
    """
    d2 = dx * dx + dy * dy + dz * dz
    rs = ri + rj
    dist = math.sqrt(d2)
    inv = 1.0 / dist
    nx = dx * inv
    ny = dy * inv
    nz = dz * inv
    delta = rs - dist
    ai = ri - 0.5 * delta
    aj = rj - 0.5 * delta
    alpha = rs * inv
    wx = ri * wix + rj * wjx
    wy = ri * wiy + rj * wjy
    wz = ri * wiz + rj * wjz
    vx = alpha * (vjx - vix) - (wy * nz - wz * ny)
    vy = alpha * (vjy - viy) - (wz * nx - wx * nz)
    vz = alpha * (vjz - viz) - (wx * ny - wy * nx)
    vn = vx * nx + vy * ny + vz * nz
    twist = 0.5 * dt * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz)
    kn = 2.0 * young * (ri * rj / (ri + rj))
    fn = kn * delta
    kt = ratio * kn
    fmax = mu * fn
    cc = x * nx + y * ny + z * nz
    x -= cc * nx
    y -= cc * ny
    z -= cc * nz
    m2 = x * x + y * y + z * z
    scale = 1.0 + 0.5 * cc * cc / m2 if m2 > cc * cc else 1.0
    x *= scale
    y *= scale
    z *= scale
    tx = twist * nx
    ty = twist * ny
    tz = twist * nz
    sx = x - (y * tz - z * ty) + kt * (vx - vn * nx) * dt
    sy = y - (z * tx - x * tz) + kt * (vy - vn * ny) * dt
    sz = z - (x * ty - y * tx) + kt * (vz - vn * nz) * dt
    ft2 = sx * sx + sy * sy + sz * sz
    if ft2 > fmax * fmax:
        ft = math.sqrt(ft2)
        sc = fmax / ft if ft > 0.0 else 0.0
        sx *= sc
        sy *= sc
        sz *= sc
    cx = ny * sz - nz * sy
    cy = nz * sx - nx * sz
    cz = nx * sy - ny * sx
    return (-fn * nx + sx, -fn * ny + sy, -fn * nz + sz, ai * cx, ai * cy, ai * cz, aj * cx, aj * cy, aj * cz,
            sx, sy, sz)


@numba.njit(**KERNEL, parallel=True)
def compute(nn, G, O, young, ratio, mu, dt):
    """The contact law over the gathered contacts: contiguous in, contiguous out (vectorised)."""
    for c in numba.prange(1):
        for q in range(nn[0]):
            out = law(G[3, q], G[13, q], G[10, q] - G[0, q], G[11, q] - G[1, q], G[12, q] - G[2, q],
                      G[4, q], G[5, q], G[6, q], G[7, q], G[8, q], G[9, q], G[14, q], G[15, q], G[16, q],
                      G[17, q], G[18, q], G[19, q], G[20, q], G[21, q], G[22, q], young, ratio, mu, dt)
            for a in range(12):
                O[a, q] = out[a]


@numba.njit(**KERNEL, parallel=True)
def scatter(nn, near, apart, count, pj, O, hist, force, torque):
    """Forces summed as the engine sums them (row by row, i's in registers); springs written back."""
    for c in numba.prange(1):
        n = force.shape[0]
        force[:, :] = 0.0
        torque[:, :] = 0.0
        q0 = 0
        for i in range(n):
            f = np.zeros(6)
            for q in range(q0, q0 + count[i]):
                k = near[q]
                j = pj[k]
                for a in range(3):
                    f[a] += O[a, q]
                    f[3 + a] += O[3 + a, q]
                    force[j, a] -= O[a, q]
                    torque[j, a] += O[6 + a, q]
                    hist[k, a] = O[9 + a, q]
            q0 += count[i]
            for a in range(3):
                force[i, a] += f[a]
                torque[i, a] += f[3 + a]
        for q in range(nn[1]):
            for a in range(3):
                hist[apart[q], a] = 0.0


@numba.njit(**KERNEL, parallel=True)
def in_loop_gathers(pi, pj, pos, vel, angvel, radius, hist, young, ratio, mu, dt, O):
    """The law over every listed pair, reading through the indices; no spring write-back (a lower bound)."""
    for c in numba.prange(1):
        for k in range(pi.shape[0]):
            i = pi[k]
            j = pj[k]
            out = law(radius[i], radius[j], pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2],
                      vel[i, 0], vel[i, 1], vel[i, 2], angvel[i, 0], angvel[i, 1], angvel[i, 2],
                      vel[j, 0], vel[j, 1], vel[j, 2], angvel[j, 0], angvel[j, 1], angvel[j, 2],
                      hist[k, 0], hist[k, 1], hist[k, 2], young, ratio, mu, dt)
            for a in range(12):
                O[a, k] = out[a]


def vector_registers(f, *args) -> str:
    """Vector registers and gathers in f's machine code (a fresh, uncached compilation: code loaded
    from numba's cache carries no assembly)."""
    g = numba.njit(**{**KERNEL, "cache": False}, parallel=True)(f.py_func)
    g(*args)
    asm = "".join(g.inspect_asm().values())
    return f"ymm {asm.count('ymm')}, zmm {asm.count('zmm')}, gathers {asm.count('gather')}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=8000)
    ap.add_argument("--repeat", type=int, default=300, help="pair passes per timing")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    numba.set_num_threads(1)
    from liquefy import bench

    sim = bench.dense_packing(3, a.n, 1)
    sim.run(200)
    p, n, m = sim.particles, sim.particles.n, sim.pi.size
    kern = sim.kernels()
    lt = kern.id_tuple(sim._li)
    coef = (sim._lp[4], sim._lp[5], sim._lp[7], sim.dt)  # young, stiffness ratio, tan(phi) of the bench model
    near_e, apart_e, count_e = np.empty(m, np.int32), np.empty(m, np.int32), np.empty(n, np.int64)
    ovc, kvc = np.zeros(1), np.zeros(1, np.int64)
    fe, te = np.zeros((1, n, 3)), np.zeros((1, n, 3))

    def engine_pass(h):
        kern._pairs(sim.pj, sim.pi, sim.istart, p.pos, p.vel, p.angvel, p.radius, p.mass, p.fixed, sim._lp, lt, h,
                    sim.dt, fe, te, sim.touch, sim.slide, sim.fnk, sim.fck, False, near_e, apart_e, count_e, ovc, kvc)

    near, apart, count = np.empty(m, np.int32), np.empty(m, np.int32), np.empty(n, np.int64)
    G, O, nn = np.empty((NG, m)), np.empty((12, m)), np.zeros(2, np.int64)
    fg, tg = np.zeros((n, 3)), np.zeros((n, 3))
    parts = {"split+gather": lambda h: split_gather(sim.pj, sim.istart, p.pos, p.vel, p.angvel, p.radius, h, near,
                                                    apart, count, G, nn),
             "law (vectorised)": lambda h: compute(nn, G, O, *coef),
             "scatter": lambda h: scatter(nn, near, apart, count, sim.pj, O, h, fg, tg)}
    # the same loop compiled without the parallel pass: no no-alias guarantee, so LLVM keeps it scalar
    # (uncached: numba's cache keys a function by its signature, not by its options, and would hand
    # back the parallel compilation)
    compute_scalar = numba.njit(**{**KERNEL, "cache": False})(compute.py_func)
    Ol = np.empty((12, m))

    def in_loop(h):
        in_loop_gathers(sim.pi, sim.pj, p.pos, p.vel, p.angvel, p.radius, h, *coef, Ol)

    h_e, h_g = sim.history.copy(), sim.history.copy()
    engine_pass(h_e)
    for f in parts.values():
        f(h_g)
    in_loop(sim.history.copy())
    same = np.array_equal(fe[0], fg) and np.array_equal(te[0], tg) and np.array_equal(h_e, h_g)
    print(f"3D N={n}: {m / n:.2f} listed pairs and {nn[0] / n:.2f} touching per particle")
    print(f"gathered pass gives the engine's forces, torques and springs bit for bit: {same}")
    in_loop_args = (sim.pi, sim.pj, p.pos, p.vel, p.angvel, p.radius, sim.history.copy(), *coef, Ol)
    compute_scalar(nn, G, O, *coef)
    asm = "".join(compute_scalar.inspect_asm().values())
    print(f"law compiled without the parallel pass: ymm {asm.count('ymm')}, zmm {asm.count('zmm')}")
    print(f"law over gathered arrays: {vector_registers(compute, nn, G, O, *coef)}; with in-loop gathers: "
          f"{vector_registers(in_loop_gathers, *in_loop_args)}")

    def timed(f):
        h = sim.history.copy()
        t0 = time.thread_time()
        for _ in range(a.repeat):
            f(h)
        return (time.thread_time() - t0) / a.repeat / n * 1e9

    best = {}
    for _ in range(a.rounds):
        for name, f in [("engine", engine_pass), *parts.items(), ("in-loop gathers", in_loop),
                        ("law (scalar)", lambda h: compute_scalar(nn, G, O, *coef))]:
            best[name] = min(best.get(name, math.inf), timed(f))
    g = sum(best[k] for k in parts)
    print(f"ns per particle (best of {a.rounds} x {a.repeat} passes, thread CPU time):")
    print(f"  engine pair pass      {best['engine']:7.1f}")
    print(f"  gathered, in all      {g:7.1f} = " + " + ".join(f"{k} {best[k]:.1f}" for k in parts))
    print(f"  the law alone, scalar {best['law (scalar)']:7.1f} (the vectorised loop without numba's parallel pass)")
    print(f"  in-loop gathers       {best['in-loop gathers']:7.1f} (without the spring write-back)")
    if not same:
        raise SystemExit("the gathered pass does not reproduce the engine: the copy of the law has drifted")


if __name__ == "__main__":
    main()
