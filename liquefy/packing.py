"""Random clouds of non-overlapping particles in a box (the starting point of every sample).

:func:`random_cloud` (the default of every sample) has no lattice order. It places the particles,
largest first, by random sequential insertion (RSA: each one at a uniformly random point of the
box, retried until it overlaps nobody; as YADE's ``SpherePack.makeCloud`` does) on a cell grid,
so a try costs O(1) and the cloud O(N). RSA jams at a solid fraction of about 0.55 (discs) or 0.38
(spheres) for equal sizes (Feder 1980; Cooper 1988), and it slows down long before. Denser clouds
are therefore made in two stages (documented fallback, in the spirit of the Lubachevsky-Stillinger
and Jodrey-Tory growth algorithms): RSA at radii scaled down to a safe solid fraction, then the
radii grow back in steps of 5 % while a Gauss-Seidel overlap removal (each overlapping pair pushed
apart along its centre line, walls clamp) keeps the cloud free of overlaps. Nothing in either stage
has a preferred direction or spacing, so the cloud is isotropic and lattice-free.

:func:`jittered_lattice_cloud` is the old cloud (each particle on its own site of a square or cubic
lattice, shifted at random within it). It remembers the lattice and the memory survives compaction
(issue 14): a loose sample compacted from it keeps the cubic lattice in its contact directions
(global Q4 of the interior contacts 2-2.5 times the level of a random packing, README "Starting
cloud"), and at 10 deg compaction friction 100 discs reach ID 0.70 where the random cloud stays at
ID ~ 0. It is kept as the negative example of the fabric tests and for comparisons.

Both are seeded: the same seed gives the same cloud, bit for bit.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .errors import check_range
from .numba_options import KERNEL

#: Largest solid fraction of the clouds, counted with the exclusion radii R (1 + gap) (growth stage).
MAX_SOLID_FRACTION = {2: 0.75, 3: 0.52}
#: Solid fraction (with exclusion radii) up to which plain RSA is used; above it, RSA at reduced radii + growth.
RSA_SOLID_FRACTION = {2: 0.45, 3: 0.28}
_GROWTH_STEP = 1.05
_GROWTH_TOL = 1e-2
_MAX_SWEEPS = 400


# ------------------------------------------------------------------------------------------- kernels
@numba.njit(**KERNEL)
def _cell_of(x, lo, nc, cell, dim):
    c = 0
    stride = 1
    for a in range(dim):
        ca = int((x[a] - lo[a]) / cell)
        ca = min(max(ca, 0), nc[a] - 1)
        c += ca * stride
        stride *= nc[a]
    return c


@numba.njit(**KERNEL, inline="always")
def _cells_around(x, lo, nc, cell, dim):
    """The cell of the point x (3,) and its neighbours, clipped to the grid: the inclusive index ranges
    x0..x1, y0..y1, z0..z1 (z0 = z1 = 0 in 2D)."""
    cx = min(max(int((x[0] - lo[0]) / cell), 0), nc[0] - 1)
    cy = min(max(int((x[1] - lo[1]) / cell), 0), nc[1] - 1)
    z0 = z1 = 0
    if dim == 3:
        cz = min(max(int((x[2] - lo[2]) / cell), 0), nc[2] - 1)
        z0, z1 = max(cz - 1, 0), min(cz + 1, nc[2] - 1)
    return max(cx - 1, 0), min(cx + 1, nc[0] - 1), max(cy - 1, 0), min(cy + 1, nc[1] - 1), z0, z1


@numba.njit(**KERNEL)
def _overlaps(x, rx, pos, rex, head, nxt, lo, nc, cell, dim, skip):
    """True if a particle at x (3,) of exclusion radius rx overlaps any particle in the grid."""
    x0, x1, y0, y1, z0, z1 = _cells_around(x, lo, nc, cell, dim)
    for cz in range(z0, z1 + 1):
        for cy in range(y0, y1 + 1):
            for cx in range(x0, x1 + 1):
                j = head[cx + nc[0] * (cy + nc[1] * cz)]
                while j >= 0:
                    if j != skip:
                        d2 = 0.0
                        for a in range(dim):
                            t = x[a] - pos[j, a]
                            d2 += t * t
                        s = rx + rex[j]
                        if d2 < s * s:
                            return True
                    j = nxt[j]
    return False


@numba.njit(**KERNEL)
def _rsa(rex, lo, hi, dim, cell, nc, attempts, seed, pos):
    """Random sequential insertion of exclusion radii rex (N,) (sorted, largest first) into the box.

    Writes pos (N, 3) and returns how many were placed (N, or the index of the first particle that
    found no room in ``attempts`` tries: the cloud jammed there)."""
    np.random.seed(seed)
    n = rex.shape[0]
    head = -np.ones(nc[0] * nc[1] * nc[2], dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    x = np.zeros(3)
    for i in range(n):
        placed = False
        for _ in range(attempts):
            for a in range(dim):
                x[a] = lo[a] + rex[i] + np.random.random() * (hi[a] - lo[a] - 2.0 * rex[i])
            if not _overlaps(x, rex[i], pos, rex, head, nxt, lo, nc, cell, dim, -1):
                placed = True
                break
        if not placed:
            return i
        for a in range(3):
            pos[i, a] = x[a]
        c = _cell_of(x, lo, nc, cell, dim)
        nxt[i] = head[c]
        head[c] = i
    return n


@numba.njit(**KERNEL)
def _relax_sweep(pos, rex, vol, lo, hi, dim, cell, nc, move):
    """One Gauss-Seidel sweep of overlap removal (if ``move``); returns the largest overlap left
    relative to the exclusion distance (measured before each particle's move). vol: (N,) weights
    proportional to the particle volumes; particles should be in cell order (memory locality)."""
    n = rex.shape[0]
    head = -np.ones(nc[0] * nc[1] * nc[2], dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    for i in range(n):
        c = _cell_of(pos[i], lo, nc, cell, dim)
        nxt[i] = head[c]
        head[c] = i
    worst = 0.0
    for i in range(n):
        x0, x1, y0, y1, z0, z1 = _cells_around(pos[i], lo, nc, cell, dim)
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                for cx in range(x0, x1 + 1):
                    j = head[cx + nc[0] * (cy + nc[1] * cz)]
                    while j >= 0:
                        if j > i:
                            d2 = 0.0
                            for a in range(dim):
                                t = pos[j, a] - pos[i, a]
                                d2 += t * t
                            s = rex[i] + rex[j]
                            if d2 < s * s:
                                d = math.sqrt(d2)
                                ov = (s - d) / s
                                worst = max(worst, ov)
                                if move:
                                    # push both apart along the centre line, the smaller one further
                                    # (inverse-volume weights), to 0.1 % beyond touching
                                    push = (s * 1.001 - d)
                                    wi = vol[j] / (vol[i] + vol[j])
                                    if d > 0.0:
                                        for a in range(dim):
                                            u = (pos[j, a] - pos[i, a]) / d
                                            pos[i, a] -= wi * push * u
                                            pos[j, a] += (1.0 - wi) * push * u
                                    else:
                                        pos[j, 0] += push
                        j = nxt[j]
        if move:
            for a in range(dim):
                pos[i, a] = min(max(pos[i, a], lo[a] + rex[i]), hi[a] - rex[i])
    return worst


# ------------------------------------------------------------------------------------------- helpers
def _solid_volume(r, dim):
    return float(np.sum(4.0 / 3.0 * math.pi * r**3) if dim == 3 else np.sum(math.pi * r**2))


def _check_common(radii, dim, gap, aspect):
    r = np.asarray(radii, dtype=np.float64)
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim} must be 2 or 3")
    if r.ndim != 1 or r.shape[0] < 1:
        raise ValueError(f"radii must be a 1-D array of at least one radius, got shape {r.shape}")
    if not np.all(np.isfinite(r)) or not np.all(r > 0):
        raise ValueError(f"radii must be positive and finite (smallest {r.min()!r})")
    check_range("gap", gap, 0.0, 10.0)
    asp = np.ones(dim) if aspect is None else np.asarray(aspect, dtype=np.float64)
    if asp.shape != (dim,) or not np.all(asp > 0):
        raise ValueError(f"aspect must be {dim} positive numbers, got {aspect!r}")
    return r, asp


def _lattice_counts(n, dim, asp):
    """Sites per axis of the jittered lattice: proportional to the aspect ratios, at least n in all."""
    scale = (n / np.prod(asp)) ** (1.0 / dim)
    counts = np.maximum(1, np.ceil(asp * scale).astype(int))
    while np.prod(counts) < n:
        counts[np.argmin(counts / asp)] += 1
    return counts


def lattice_solid_fraction(radii, dim: int, gap: float = 0.05, aspect=None) -> float:
    """Solid fraction [-] of :func:`jittered_lattice_cloud` for these radii (N,) [m], gap and aspect:
    the default of :func:`random_cloud`, so that the new cloud fills the same box as the old one."""
    r, asp = _check_common(radii, dim, gap, aspect)
    counts = _lattice_counts(r.shape[0], dim, asp)
    side = 2.0 * r.max() * (1.0 + gap)
    return _solid_volume(r, dim) / float(np.prod(counts * side))


def _grid(lo, hi, dim, rmax, n):
    """Cell size (>= the largest exclusion diameter) and cells per axis (3,), at most ~4 N cells."""
    cell = 2.0 * rmax * 1.05
    ext = hi - lo
    while True:
        nc = np.ones(3, dtype=np.int64)
        nc[:dim] = np.maximum(1, np.floor(ext / cell).astype(np.int64))
        if np.prod(nc) <= 4 * n + 64:
            return cell, nc
        cell *= 1.26


# ------------------------------------------------------------------------------------------- clouds
def random_cloud(radii, dim: int, seed: int, gap: float = 0.05, aspect=None, *,
                 solid_fraction: float | None = None, attempts: int = 1000):
    """Place particles of the given radii at random, without overlap and without lattice order, in a box.

    Random sequential insertion, largest first, on a cell grid (O(N)); above a solid fraction of
    ``RSA_SOLID_FRACTION`` (0.45 discs, 0.28 spheres, counted with the radii R (1 + gap)) the
    insertion is done at radii scaled down to that fraction and the radii then grow back to their
    size with overlap removal (see the module docstring). The output is sorted by cell (x fastest),
    which keeps neighbours close in memory.

    radii: (N,) [m]; dim: 2 or 3; seed: int (same seed, same cloud);
    gap >= 0: smallest clearance between particles, as a fraction of the sum of their radii
    (centre distance >= (R_i + R_j)(1 + gap); from a wall >= R (1 + gap));
    aspect: (dim,) relative box side lengths (default all 1);
    solid_fraction: solid volume / box volume [-] (default: that of :func:`jittered_lattice_cloud`
    with the same radii, gap and aspect, i.e. the same box); with the gap counted it must not exceed
    ``MAX_SOLID_FRACTION`` (0.75 discs, 0.52 spheres); attempts: random tries per particle before
    the insertion counts as jammed (then the growth stage takes over).
    Returns positions (N, dim) [m], radii (N,) [m] in the order of the positions, box_lo (dim,),
    box_hi (dim,) [m] (box_lo = 0).
    Raises ValueError naming the parameter, its value and the reachable range if the fraction is
    out of reach, RuntimeError if the overlap removal does not converge.
    """
    r, asp = _check_common(radii, dim, gap, aspect)
    n = r.shape[0]
    attempts = int(check_range("attempts", attempts, 1, 1e9))
    if solid_fraction is None:
        solid_fraction = lattice_solid_fraction(r, dim, gap, aspect)
    phi = check_range("solid_fraction", solid_fraction, 0.0, 1.0, low_open=True, high_open=True)
    eff = phi * (1.0 + gap) ** dim  # solid fraction of the exclusion spheres
    phi_max = MAX_SOLID_FRACTION[dim] / (1.0 + gap) ** dim
    if eff > MAX_SOLID_FRACTION[dim]:
        raise ValueError(f"solid_fraction = {solid_fraction!r} is out of reach with gap = {gap!r} in {dim}D: "
                         f"the cloud reaches (0, {phi_max:.4g}] (a solid fraction of {MAX_SOLID_FRACTION[dim]} "
                         f"counted with the radii R (1 + gap)); lower it or the gap, or compress afterwards")
    rng = np.random.default_rng(seed)
    # equal radii in random order, then largest first (stable)
    r = rng.permutation(r)
    r = r[np.argsort(-r, kind="stable")]
    rex = r * (1.0 + gap)
    side = (_solid_volume(r, dim) / phi / np.prod(asp)) ** (1.0 / dim)
    hi = asp * side
    lo = np.zeros(dim)
    if np.any(hi < 2.0 * rex[0]):
        raise ValueError(f"solid_fraction = {solid_fraction!r}: the box {hi} m is narrower than the largest "
                         f"particle (diameter {2 * rex[0]:.4g} m with the gap); lower the solid fraction or "
                         f"use more particles")
    cell, nc = _grid(lo, hi, dim, rex[0], n)
    seeds = rng.integers(0, 2**31 - 1, size=2)
    pos = np.zeros((n, 3))
    s0 = min(1.0, (RSA_SOLID_FRACTION[dim] / eff) ** (1.0 / dim))
    placed = _rsa(rex * s0, lo, hi, dim, cell, nc, attempts, int(seeds[0]), pos) if s0 == 1.0 else 0
    if placed < n:
        # documented fallback: RSA at reduced radii, then growth with overlap removal
        s = s0 if s0 < 1.0 else 0.9
        while True:
            placed = _rsa(rex * s, lo, hi, dim, cell, nc, attempts, int(seeds[1]), pos)
            if placed == n:
                break
            s *= 0.9
        # cell order from here on: the sweeps then read memory in order (5-10x faster at 1e5)
        order = np.argsort(_cell_ids(pos, lo, cell, nc, dim), kind="stable")
        pos, r, rex = np.ascontiguousarray(pos[order]), r[order], rex[order]
        vol = rex**dim
        while True:
            s = min(1.0, s * _GROWTH_STEP)
            _relax(pos, rex * s, vol, lo, hi, dim, cell, nc, _GROWTH_TOL if s < 1.0 else 0.0, phi)
            if s == 1.0:
                break
    pos = pos[:, :dim]
    order = np.argsort(_cell_ids(pos, lo, cell, nc, dim), kind="stable")
    return np.ascontiguousarray(pos[order]), r[order], lo, hi


def _relax(pos, rex, vol, lo, hi, dim, cell, nc, tol, phi):
    """Sweeps of overlap removal until the largest overlap is at most ``tol`` (relative; 0: none)."""
    for _ in range(_MAX_SWEEPS):
        if _relax_sweep(pos, rex, vol, lo, hi, dim, cell, nc, True) <= tol and \
                _relax_sweep(pos, rex, vol, lo, hi, dim, cell, nc, False) <= tol:
            return
    raise RuntimeError(f"random_cloud: the overlap removal did not converge in {_MAX_SWEEPS} sweeps at "
                       f"solid_fraction = {phi:.4g}; lower solid_fraction or gap")


def _cell_ids(pos, lo, cell, nc, dim):
    c = np.zeros(pos.shape[0], dtype=np.int64)
    stride = 1
    for a in range(dim):
        ca = np.clip(((pos[:, a] - lo[a]) / cell).astype(np.int64), 0, nc[a] - 1)
        c += ca * stride
        stride *= int(nc[a])
    return c


def jittered_lattice_cloud(radii, dim: int, seed: int, gap: float = 0.05, aspect=None):
    """The old cloud, kept as the lattice-born negative example: each particle on its own site of a
    cubic (square) lattice of spacing 2 R_max (1 + gap), shifted at random within the room the site
    leaves it, radii shuffled over the sites. It remembers its lattice (see the module docstring).

    radii: (N,) [m]; dim: 2 or 3; seed: int; gap >= 0: extra spacing; aspect: (dim,) relative box
    side lengths (default all 1).
    Returns positions (N, dim) [m], radii (N,) [m] in the order of the positions, box_lo (dim,),
    box_hi (dim,).
    """
    r, asp = _check_common(radii, dim, gap, aspect)
    n = r.shape[0]
    rng = np.random.default_rng(seed)
    counts = _lattice_counts(n, dim, asp)
    spacing = 2.0 * r.max() * (1.0 + gap)
    grids = np.meshgrid(*[np.arange(c) for c in counts], indexing="ij")
    sites = np.stack([g.ravel(order="F") for g in grids], axis=1)[:n]  # x fastest
    centres = (sites + 0.5) * spacing
    rr = rng.permutation(r)
    room = 0.5 * spacing - rr  # how far a particle may move off its site centre
    pos = centres + (rng.random((n, dim)) * 2.0 - 1.0) * room[:, None]
    lo = np.zeros(dim)
    hi = counts * spacing
    return pos, rr, lo, hi


def cloud_porosity(radii, lo, hi, dim: int) -> float:
    """Porosity of particles of radii (N,) in the box [lo, hi]."""
    vol = float(np.prod(np.asarray(hi) - np.asarray(lo)))
    return (vol - _solid_volume(np.asarray(radii), dim)) / vol
