"""Radical (power, Laguerre) tessellation of a disc or sphere packing inside its rigid box.

The cell of particle i is the set of points x whose power distance |x - x_i|^2 - r_i^2 is
smallest among all particles. Unlike the plain Voronoi tessellation, faces between touching
particles of unequal size pass through the contact (the radical plane), so each particle lies
in its own cell, which is why the granular-mechanics literature prefers it for polydisperse
packings.

Method (one code path for 2D and 3D):

1. Lifting: the power diagram is dual to the regular (weighted Delaunay) triangulation, which
   is the lower convex hull of the lifted points (x_i, |x_i|^2 - r_i^2) in dim + 1 dimensions
   (Aurenhammer 1987, SIAM J. Comput. 16:78). scipy.spatial.ConvexHull (qhull) computes it.
   The power vertex of each lower simplex solves 2 (x_k - x_0) . c = w_k - w_0 with
   w = |x|^2 - r^2.
2. Clipping to the box by reflection: each particle near a wall gets a mirror image (same
   radius) across that wall. The radical plane of a particle and its image is the wall itself,
   so the cells of the real particles are exactly the power cells clipped to the box: inside
   the box a real particle is always at least as close (in power distance) as any image. Four
   (2D) or eight (3D) far points keep every real cell bounded. The result is checked: every
   cell vertex must lie in the box and the cells must fill the box; if not, the band of
   mirrored particles is widened (up to mirroring every particle).
3. Cells from faces: each edge (i, j) of the triangulation is a face of cells i and j (a
   segment in 2D, a convex polygon in 3D made of the power vertices of the simplices around
   the edge). Areas, volumes, centroids and second moments follow from the simplices
   (x_i, face triangle) by the divergence theorem, with signed heights, so they stay correct
   when a centre lies outside its own cell (possible in power diagrams).

Degenerate configurations (square or cubic lattices, where four or more points are co-circular)
make qhull split a face into zero-size pieces; tessellation neighbours are therefore the pairs
whose shared face has a measure above ``face_tol`` (relative to the mean cell face size).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from .checks import as_array, check_positive


@dataclass(frozen=True)
class Tessellation:
    """Radical tessellation of N particles clipped to the box.

    Attributes
    ----------
    dim : 2 or 3
    volumes : (N,) cell areas [m^2] (2D) or volumes [m^3] (3D); 0 for an empty cell
    centroids : (N, dim) cell centroids [m]; NaN for an empty cell
    second_moments : (N, dim, dim) integral of (x - x_i)(x - x_i)^T over cell i, about the
        particle centre x_i [m^4] (2D) or [m^5] (3D)
    neighbours : (K, 2) int64 pairs i < j sharing a face of positive measure
    face_measures : (K,) shared face length [m] (2D) or area [m^2] (3D)
    wall_faces : (N,) measure of the cell boundary lying on the walls
    has_cell : (N,) bool, False where the particle has an empty power cell
    box_lo, box_hi : (dim,) box [m]
    vertex_owner : (V,) particle index of each cell-vertex record (vertices repeat)
    vertex_coords : (V, dim) coordinates of those vertices [m]
    n_images : number of mirror images used
    """

    dim: int
    volumes: np.ndarray
    centroids: np.ndarray
    second_moments: np.ndarray
    neighbours: np.ndarray
    face_measures: np.ndarray
    wall_faces: np.ndarray
    has_cell: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    vertex_owner: np.ndarray
    vertex_coords: np.ndarray
    n_images: int

    @property
    def n_particles(self) -> int:
        return int(self.volumes.shape[0])

    def neighbour_counts(self) -> np.ndarray:
        """Number of tessellation neighbours per particle, shape (N,)."""
        return np.bincount(self.neighbours.ravel(), minlength=self.n_particles)

    def cell_vertices(self, i: int) -> np.ndarray:
        """Distinct vertices of cell i, shape (k, dim) [m]."""
        v = self.vertex_coords[self.vertex_owner == i]
        if v.size == 0:
            return v
        scale = float(np.max(self.box_hi - self.box_lo))
        _, idx = np.unique(np.round(v / (scale * 1e-9)).astype(np.int64), axis=0, return_index=True)
        return v[np.sort(idx)]

    def polygons(self):
        """2D only: the cells as shapely Polygons (list of N; empty Polygon for empty cells)."""
        if self.dim != 2:
            raise ValueError(f"polygons() needs a 2D tessellation, this one has dim={self.dim}")
        from shapely.geometry import MultiPoint, Polygon

        order = np.argsort(self.vertex_owner, kind="stable")
        owners = self.vertex_owner[order]
        coords = self.vertex_coords[order]
        bounds = np.searchsorted(owners, np.arange(self.n_particles + 1))
        out = []
        for i in range(self.n_particles):
            pts = coords[bounds[i]:bounds[i + 1]]
            hull = MultiPoint(pts).convex_hull if len(pts) >= 3 else Polygon()
            out.append(hull if hull.geom_type == "Polygon" else Polygon())
        return out


class _Incomplete(Exception):
    """The mirror band was too narrow: some cell reached a wall without its image."""


def radical_tessellation(positions, radii, box_lo, box_hi, band=None, face_tol=1e-6):
    """Radical tessellation of discs (2D) or spheres (3D) clipped to the axis-aligned box.

    Parameters
    ----------
    positions : (N, dim) centres [m], strictly inside the box
    radii : (N,) radii [m], > 0
    box_lo, box_hi : (dim,) inner faces of the walls [m]
    band : width [m] of the layer near each wall whose particles are mirrored; default three
        times the larger of the mean spacing and the largest diameter (widened automatically
        when too narrow)
    face_tol : a pair is a tessellation neighbour when its face measure exceeds
        ``face_tol`` times the typical face size (mean spacing^(dim-1)); 0 < face_tol < 1

    Returns
    -------
    Tessellation
    """
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3):
        raise ValueError(f"positions must have shape (N, 2) or (N, 3), got {pos.shape}")
    d = pos.shape[1]
    n = pos.shape[0]
    r = as_array(radii, "radii", (n,))
    lo = as_array(box_lo, "box_lo", (d,))
    hi = as_array(box_hi, "box_hi", (d,))
    if not np.all(hi > lo):
        raise ValueError(f"box_hi must exceed box_lo on every axis, got {lo} and {hi}")
    if n < 1:
        raise ValueError("positions must hold at least one particle")
    if not np.all(r > 0):
        raise ValueError("radii must all be > 0")
    inside = np.all((pos > lo) & (pos < hi), axis=1)
    if not inside.all():
        bad = int(np.flatnonzero(~inside)[0])
        raise ValueError(
            f"positions must lie strictly inside the box [{lo}, {hi}]; "
            f"particle {bad} is at {pos[bad]}")
    face_tol = float(face_tol)
    if not 0 < face_tol < 1:
        raise ValueError(f"face_tol must lie in (0, 1), got {face_tol!r}")

    # work in a unit-size frame for qhull's sake
    centre = 0.5 * (lo + hi)
    scale = float(np.max(hi - lo))
    P = (pos - centre) / scale
    R = r / scale
    L = (lo - centre) / scale
    H = (hi - centre) / scale
    spacing = (np.prod(H - L) / n) ** (1.0 / d)
    if band is None:
        b0 = 3.0 * max(spacing, 2.0 * R.max())
    else:
        b0 = check_positive(band, "band") / scale
    bands = [b0, 2 * b0, 4 * b0, np.inf]
    for b in bands:
        try:
            res = _attempt(P, R, L, H, b, face_tol * spacing ** (d - 1))
            break
        except _Incomplete:
            continue
    else:  # pragma: no cover - mirroring every particle is exact in exact arithmetic
        raise RuntimeError("radical tessellation failed to close the cells even with every "
                           "particle mirrored; check for coincident particles")

    vol, cen, mom, nb, fm, wall, owner, vcoord, n_img = res
    has = vol > 0
    cen = np.where(has[:, None], cen * scale + centre, np.nan)
    return Tessellation(
        dim=d,
        volumes=vol * scale**d,
        centroids=cen,
        second_moments=mom * scale ** (d + 2),
        neighbours=nb,
        face_measures=fm * scale ** (d - 1),
        wall_faces=wall * scale ** (d - 1),
        has_cell=has,
        box_lo=lo.copy(),
        box_hi=hi.copy(),
        vertex_owner=owner,
        vertex_coords=vcoord * scale + centre,
        n_images=n_img,
    )


def _attempt(P, R, L, H, band, face_min):
    n, d = P.shape
    pts, wts = [P], [R]
    for axis in range(d):
        for plane in (L[axis], H[axis]):
            sel = np.abs(P[:, axis] - plane) < band
            Q = P[sel].copy()
            Q[:, axis] = 2.0 * plane - Q[:, axis]
            pts.append(Q)
            wts.append(R[sel])
    n_img = sum(len(q) for q in pts[1:])
    corners = np.array(np.meshgrid(*[[-10.0, 10.0]] * d, indexing="ij")).reshape(d, -1).T
    pts.append(corners)
    wts.append(np.zeros(len(corners)))
    X = np.vstack(pts)
    W = np.concatenate(wts)
    lift = (X**2).sum(axis=1) - W**2
    hull = ConvexHull(np.column_stack([X, lift]))
    lower = hull.equations[:, d] < -1e-12
    simp = hull.simplices[lower]

    # power vertices
    A = 2.0 * (X[simp[:, 1:]] - X[simp[:, :1]])
    rhs = lift[simp[:, 1:]] - lift[simp[:, :1]]
    det = np.linalg.det(A)
    size = np.prod(np.linalg.norm(A, axis=2), axis=1)
    good = np.abs(det) > 1e-10 * size
    simp, A, rhs = simp[good], A[good], rhs[good]
    V = np.linalg.solve(A, rhs[..., None])[..., 0]

    if d == 2:
        out = _cells_2d(X, simp, V, n)
    else:
        out = _cells_3d(X, simp, V, n)
    vol, cen_mom, mom, pairs, fmeasure, wall, owner, vcoord = out

    # validation: the real cells must lie in the box and fill it
    tol = 1e-9
    if vcoord.size and (np.any(vcoord < L - tol) or np.any(vcoord > H + tol)):
        raise _Incomplete
    box = float(np.prod(H - L))
    if abs(vol.sum() - box) > 1e-8 * box or np.any(vol < -1e-12 * box):
        raise _Incomplete
    vol = np.maximum(vol, 0.0)
    has = vol > 1e-14 * box
    with np.errstate(invalid="ignore", divide="ignore"):
        cen = np.where(has[:, None], cen_mom / np.where(has, vol, 1.0)[:, None] + P, np.nan)
    vol = np.where(has, vol, 0.0)
    keep = fmeasure > face_min
    return vol, cen, mom, pairs[keep], fmeasure[keep], wall, owner, vcoord, n_img


def _simplex_moment(rel, vol):
    """Second moment about the origin of simplices with one vertex at the origin.

    rel: (M, d, d) the other d vertices relative to the origin; vol: (M,) signed measure.
    Integral of y y^T over a simplex = vol / ((d+1)(d+2)) * (sum_k v_k v_k^T + s s^T), with
    the origin as the remaining vertex and s the sum of the vertices.
    """
    d = rel.shape[1]
    s = rel.sum(axis=1)
    m = np.einsum("mki,mkj->mij", rel, rel) + np.einsum("mi,mj->mij", s, s)
    return m * (vol / ((d + 1) * (d + 2)))[:, None, None]


def _accumulate(n, owners, vols, firsts, moms, walls):
    """Sum the simplices' pieces per owning particle, from the lists each side of a face collected.

    owners: arrays of owner ids (M_k,); vols: signed measures (M_k,); firsts: first moments (M_k, d);
    moms: second moments (M_k, d, d); walls: the wall measure of each piece (M_k,). Returns owner
    (M,), the concatenated ids, and per particle (n,) V, (n, d) C (first moment), (n, d, d) M and
    (n,) the wall measure.
    """
    owner = np.concatenate(owners)
    vol, first_moment, moment = np.concatenate(vols), np.concatenate(firsts), np.concatenate(moms)
    d = first_moment.shape[1]
    V = np.bincount(owner, weights=vol, minlength=n)
    C = np.stack([np.bincount(owner, weights=first_moment[:, k], minlength=n) for k in range(d)], 1)
    M = np.empty((n, d, d))
    for a in range(d):
        for b in range(a, d):
            M[:, a, b] = np.bincount(owner, weights=moment[:, a, b], minlength=n)
            M[:, b, a] = M[:, a, b]
    return owner, V, C, M, np.bincount(owner, weights=np.concatenate(walls), minlength=n)


def _edge_rows(simp, n, combos):
    """Rows (a, b, simplex) for the simplex edges touching a real particle, sorted by edge."""
    a = np.concatenate([simp[:, i] for i, _ in combos])
    b = np.concatenate([simp[:, j] for _, j in combos])
    t = np.tile(np.arange(len(simp)), len(combos))
    lo_, hi_ = np.minimum(a, b), np.maximum(a, b)
    real = lo_ < n
    lo_, hi_, t = lo_[real], hi_[real], t[real]
    key = lo_.astype(np.int64) * (int(simp.max()) + 1) + hi_
    order = np.argsort(key, kind="stable")
    key, lo_, hi_, t = key[order], lo_[order], hi_[order], t[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    counts = np.diff(np.r_[starts, len(key)])
    return lo_, hi_, t, starts, counts


def _cells_2d(X, simp, V, n):
    lo_, hi_, t, starts, counts = _edge_rows(simp, n, [(0, 1), (1, 2), (0, 2)])
    two = counts == 2
    s = starts[two]
    ea, eb = lo_[s], hi_[s]
    u, v = V[t[s]], V[t[s + 1]]
    length = np.linalg.norm(v - u, axis=1)
    owners, vols, firsts, moms, walls = [], [], [], [], []
    for own, oth in ((ea, eb), (eb, ea)):
        m = own < n
        o, q = own[m], oth[m]
        nrm = X[q] - X[o]
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
        uu, vv = u[m] - X[o], v[m] - X[o]
        h = np.einsum("ij,ij->i", uu, nrm)
        area = 0.5 * h * length[m]
        rel = np.stack([uu, vv], axis=1)
        owners.append(o)
        vols.append(area)
        firsts.append(area[:, None] * (uu + vv) / 3.0)
        moms.append(_simplex_moment(rel, area))
        walls.append(np.where(q >= n, length[m], 0.0))
    owner, vol, C, M, wall = _accumulate(n, owners, vols, firsts, moms, walls)
    real_pair = eb < n
    pairs = np.column_stack([ea[real_pair], eb[real_pair]]).astype(np.int64)
    vowner = np.concatenate([owner, owner])
    vcoord = np.concatenate([np.concatenate([u[ea < n], u[eb < n]]),
                             np.concatenate([v[ea < n], v[eb < n]])])
    return vol, C, M, pairs, length[real_pair], wall, vowner, vcoord


def _cells_3d(X, simp, V, n):
    combos = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    lo_, hi_, t, starts, counts = _edge_rows(simp, n, combos)
    g = np.repeat(np.arange(len(starts)), counts)           # face id of each row
    ea, eb = lo_[starts], hi_[starts]
    nrm = X[eb] - X[ea]
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    # orthonormal basis (e1, e2) of each face plane, right-handed with the normal
    helper = np.where((np.abs(nrm[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    e1 = np.cross(nrm, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    e2 = np.cross(nrm, e1)
    pv = V[t]
    mean = np.add.reduceat(pv, starts, axis=0) / counts[:, None]
    rel = pv - mean[g]
    ang = np.arctan2(np.einsum("ij,ij->i", rel, e2[g]), np.einsum("ij,ij->i", rel, e1[g]))
    order = np.lexsort((ang, g))
    pv = pv[order]
    # fan triangles (v0, v_k, v_k+1) in each face
    k = np.arange(len(g)) - starts[g]
    fan = (k >= 1) & (k <= counts[g] - 2)
    rows = np.flatnonzero(fan)
    fg = g[rows]
    a0, b0, c0 = pv[starts[fg]], pv[rows], pv[rows + 1]
    tri_area = 0.5 * np.einsum("ij,ij->i", np.cross(b0 - a0, c0 - a0), nrm[fg])
    face_area = np.bincount(fg, weights=tri_area, minlength=len(starts))
    owners, vols, firsts, moms, walls = [], [], [], [], []
    for own, oth, sgn in ((ea, eb, 1.0), (eb, ea, -1.0)):
        m = own[fg] < n
        o = own[fg][m]
        aa, bb, cc = a0[m] - X[o], b0[m] - X[o], c0[m] - X[o]
        h = sgn * np.einsum("ij,ij->i", aa, nrm[fg][m])
        vol = h * tri_area[m] / 3.0
        owners.append(o)
        vols.append(vol)
        firsts.append(vol[:, None] * (aa + bb + cc) / 4.0)
        moms.append(_simplex_moment(np.stack([aa, bb, cc], axis=1), vol))
        walls.append(np.where(oth[fg][m] >= n, tri_area[m], 0.0))
    owner, vol, C, M, wall = _accumulate(n, owners, vols, firsts, moms, walls)
    real_pair = eb < n
    pairs = np.column_stack([ea[real_pair], eb[real_pair]]).astype(np.int64)
    rows_face = g  # vertices of every face, recorded for both real owners
    vo_a = ea[rows_face] < n
    vo_b = eb[rows_face] < n
    vowner = np.concatenate([ea[rows_face][vo_a], eb[rows_face][vo_b]])
    vcoord = np.concatenate([pv[vo_a], pv[vo_b]])
    return vol, C, M, pairs, face_area[real_pair], wall, vowner, vcoord


def local_void_ratio(tessellation: Tessellation, radii) -> np.ndarray:
    """Local void ratio per particle, e_i = (V_cell,i - V_p,i) / V_p,i, shape (N,).

    V_p is the full disc area pi r^2 (2D) or sphere volume 4/3 pi r^3 (3D); the small parts of
    overlapping particles that cross into a neighbour's cell are neglected. NaN for an empty
    cell.
    """
    r = as_array(radii, "radii", (tessellation.n_particles,))
    vp = np.pi * r**2 if tessellation.dim == 2 else 4.0 / 3.0 * np.pi * r**3
    e = tessellation.volumes / vp - 1.0
    return np.where(tessellation.has_cell, e, np.nan)


def tessellate(snapshot, **kwargs) -> Tessellation:
    """Radical tessellation of a :class:`~fabric.snapshot.Snapshot` (see radical_tessellation)."""
    return radical_tessellation(snapshot.positions, snapshot.radii, snapshot.box_lo,
                                snapshot.box_hi, **kwargs)
