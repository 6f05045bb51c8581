"""Verlet neighbour list built on a cell list, with contact history carried across rebuilds.

The list holds every pair i < j whose surfaces are closer than ``skin``
(|x_j - x_i| < R_i + R_j + skin), sorted by i, then j. It stays valid while no particle has
moved more than skin/2 since the build (and radii are unchanged), so it is rebuilt only then.
The cell size is the largest cut-off 2 R_max + skin, so the build costs O(N) for any
polydispersity (a radius ratio of 3 costs at most 27/8 more candidates per cell in 3D).

History (one flat float row per pair, (M, H): tangential force, rolling moment, bond flag, ...;
the columns of each effect are laid out by ``liquefy.effects.history_layout``) is stored per pair;
after a rebuild each new pair takes the history of the same (i, j) pair in the old list (binary search in i's sorted
segment), so springs survive rebuilds. A pair that an effect holds together (a bond) stays in the list however
far apart it is pulled (:func:`keep_pairs`): dropped, it would lose its bond at the rebuild. Pairs are int32
(N < 2^31).
"""
from __future__ import annotations

import numba

from .numba_options import KERNEL
import numpy as np


@numba.njit(**KERNEL)
def _cell_grid(pos, n, dim, cell):
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = np.inf
        hi[a] = -np.inf
    for i in range(n):
        for a in range(3):
            x = pos[i, a]
            if x < lo[a]:
                lo[a] = x
            if x > hi[a]:
                hi[a] = x
    nc = np.ones(3, dtype=np.int64)
    for a in range(dim):
        nc[a] = max(1, int((hi[a] - lo[a]) / cell) + 1)
    # keep the grid at most ~4 N cells (a dilute cloud simply gets larger cells)
    while nc[0] * nc[1] * nc[2] > 4 * n + 64:
        cell *= 1.26
        for a in range(dim):
            nc[a] = max(1, int((hi[a] - lo[a]) / cell) + 1)
    return lo, nc, cell


@numba.njit(**KERNEL)
def _bin(pos, n, dim, lo, nc, cell):
    ncell = nc[0] * nc[1] * nc[2]
    cid = np.empty(n, dtype=np.int64)
    count = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c = 0
        stride = 1
        for a in range(dim):
            ca = int((pos[i, a] - lo[a]) / cell)
            if ca >= nc[a]:
                ca = nc[a] - 1
            c += ca * stride
            stride *= nc[a]
        cid[i] = c
        count[c + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    members = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = cid[i]
        members[fill[c]] = i
        fill[c] += 1
    return cid, start, members


@numba.njit(**KERNEL, inline="always")
def _visit(i, pos, radius, skin, dim, nc, cid, start, members, out, base):
    """Count (out is None-like: base < 0) or write the j > i within the cut-off of particle i."""
    c = cid[i]
    cx = c % nc[0]
    cy = (c // nc[0]) % nc[1]
    cz = c // (nc[0] * nc[1])
    zlo = -1 if dim == 3 else 0
    zhi = 1 if dim == 3 else 0
    cnt = 0
    for oz in range(zlo, zhi + 1):
        z = cz + oz
        if z < 0 or z >= nc[2]:
            continue
        for oy in range(-1, 2):
            y = cy + oy
            if y < 0 or y >= nc[1]:
                continue
            for ox in range(-1, 2):
                x = cx + ox
                if x < 0 or x >= nc[0]:
                    continue
                cc = x + nc[0] * (y + nc[1] * z)
                for m in range(start[cc], start[cc + 1]):
                    j = members[m]
                    if j <= i:
                        continue
                    dx = pos[j, 0] - pos[i, 0]
                    dy = pos[j, 1] - pos[i, 1]
                    dz = pos[j, 2] - pos[i, 2]
                    cut = radius[i] + radius[j] + skin
                    if dx * dx + dy * dy + dz * dz < cut * cut:
                        if base >= 0:
                            out[base + cnt] = j
                        cnt += 1
    return cnt


@numba.njit(**KERNEL, inline="always")
def _pair_list(pos, radius, dim, skin):
    """The body of :func:`build_pairs` and :func:`build_pairs_serial` (prange is range in the latter)."""
    n = radius.shape[0]
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, radius[i])
    lo, nc, cell = _cell_grid(pos, n, dim, 2.0 * rmax + skin)
    cid, start, members = _bin(pos, n, dim, lo, nc, cell)
    counts = np.zeros(n + 1, dtype=np.int64)
    dummy = np.empty(1, dtype=np.int64)
    for i in numba.prange(n):
        counts[i + 1] = _visit(i, pos, radius, skin, dim, nc, cid, start, members, dummy, -1)
    istart = np.cumsum(counts)
    m = istart[n]
    pj64 = np.empty(m, dtype=np.int64)
    for i in numba.prange(n):
        b = istart[i]
        _visit(i, pos, radius, skin, dim, nc, cid, start, members, pj64, b)
        # insertion sort of the (short) segment so that pairs are ordered by j
        for a in range(b + 1, istart[i + 1]):
            v = pj64[a]
            q = a - 1
            while q >= b and pj64[q] > v:
                pj64[q + 1] = pj64[q]
                q -= 1
            pj64[q + 1] = v
    pi = np.empty(m, dtype=np.int32)
    pj = np.empty(m, dtype=np.int32)
    for i in numba.prange(n):
        for a in range(istart[i], istart[i + 1]):
            pi[a] = i
            pj[a] = pj64[a]
    return pi, pj, istart


@numba.njit(**KERNEL, parallel=True)
def build_pairs(pos, radius, dim, skin):
    """Pairs (i < j) closer than skin, sorted by (i, j), built on numba's threads.

    pos: (N, 3) [m]; radius: (N,) [m]; skin [m].
    Returns pi (M,) int32, pj (M,) int32, istart (N+1,) int64 (pairs of i are istart[i]:istart[i+1]).
    """
    return _pair_list(pos, radius, dim, skin)


@numba.njit(**KERNEL)
def build_pairs_serial(pos, radius, dim, skin):
    """:func:`build_pairs` on one thread: the same pairs. Its own function (not the parallel one on
    one thread) because a parallel function takes several times longer to compile, and a run on one
    thread should not wait for it."""
    return _pair_list(pos, radius, dim, skin)


@numba.njit(**KERNEL, inline="always")
def _find(pj, istart, i, j):
    """Index of the pair (i, j) in a list sorted by (i, j), or -1 (binary search in the row of i)."""
    a = istart[i]
    b = istart[i + 1]
    while a < b:
        mid = (a + b) // 2
        if pj[mid] < j:
            a = mid + 1
        else:
            b = mid
    if a < istart[i + 1] and pj[a] == j:
        return a
    return -1


@numba.njit(**KERNEL, inline="always")
def _copy_row(dst, q, src, k, nh):
    """dst[q, :nh] = src[k, :nh], element by element: a row assignment between arrays makes numba
    compile a shape check with its error message, seconds of a first run for nothing."""
    for c in range(nh):
        dst[q, c] = src[k, c]


@numba.njit(**KERNEL)
def keep_pairs(pi, pj, istart, hist, opi, opj, oistart, ohist, held):
    """The new list (pi, pj, istart, hist) with every old pair k with held[k] that it lacks put back,
    with its history: a bonded pair pulled open wider than the skin stays listed.

    opi, opj, oistart, ohist: the old list (sorted by (i, j)); held: (M_old,) bool.
    Returns (pi, pj, istart, hist), still sorted by (i, j): the same arrays when nothing is missing.
    """
    n = istart.shape[0] - 1
    extra = np.zeros(n + 1, dtype=np.int64)
    for k in range(opi.shape[0]):
        if held[k] and _find(pj, istart, opi[k], opj[k]) < 0:
            extra[opi[k] + 1] += 1
    if extra.sum() == 0:
        return pi, pj, istart, hist
    nistart = istart + np.cumsum(extra)
    m = nistart[n]
    npi = np.empty(m, dtype=np.int32)
    npj = np.empty(m, dtype=np.int32)
    nh = hist.shape[1]
    nhist = np.empty((m, nh))
    for i in range(n):
        # merge the new row of i with its missing held pairs (both sorted by j)
        a = istart[i]
        q = nistart[i]
        for k in range(oistart[i], oistart[i + 1]):
            if not held[k] or _find(pj, istart, i, opj[k]) >= 0:
                continue
            while a < istart[i + 1] and pj[a] < opj[k]:
                npj[q] = pj[a]
                _copy_row(nhist, q, hist, a, nh)
                a += 1
                q += 1
            npj[q] = opj[k]
            _copy_row(nhist, q, ohist, k, nh)
            q += 1
        for b in range(a, istart[i + 1]):
            npj[q] = pj[b]
            _copy_row(nhist, q, hist, b, nh)
            q += 1
        for b in range(nistart[i], nistart[i + 1]):
            npi[b] = i
    return npi, npj, nistart, nhist


@numba.njit(**KERNEL, inline="always")
def _carried(pi, pj, opj, oistart, ohist):
    """The body of :func:`carry_history` and :func:`carry_history_serial`."""
    m = pi.shape[0]
    nh = ohist.shape[1]
    hist = np.zeros((m, nh))
    for k in numba.prange(m):
        a = _find(opj, oistart, pi[k], pj[k])
        if a >= 0:
            for c in range(nh):
                hist[k, c] = ohist[a, c]
    return hist


@numba.njit(**KERNEL, parallel=True)
def carry_history(pi, pj, opj, oistart, ohist):
    """History of the new pairs (pi, pj) taken from the old list (sorted by (i, j)), on numba's threads.

    opj: (M_old,) second particle of old pairs; oistart: (N+1,) old CSR by i;
    ohist: (M_old, H). Returns hist (M, H) for the new pairs; pairs not present before start
    with zero history.
    """
    return _carried(pi, pj, opj, oistart, ohist)


@numba.njit(**KERNEL)
def carry_history_serial(pi, pj, opj, oistart, ohist):
    """:func:`carry_history` on one thread (see :func:`build_pairs_serial`)."""
    return _carried(pi, pj, opj, oistart, ohist)
