"""Contact geometry of a pair of spheres (or discs), computed once per pair and step.

Every effect reads the same :class:`Contact`: the unit normal n (i -> j), the overlap, the
relative velocity at the contact point split into normal and tangential parts, the relative spin,
and the twist angle of the tangent plane over the step. Stored vectors (shear spring, rolling
moment) are carried into the current tangent plane by :func:`onto_plane` and turned with the pair
by :func:`turn_about_normal`, as YADE's ScGeom::rotate does.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numba

from ..numba_options import KERNEL

#: nx, ny, nz: unit normal i -> j; delta: overlap [m] (< 0 for a bond holding apart grains);
#: ri, rj, rmin: radii [m]; ai, aj: lever arms from the centres to the contact point [m];
#: vn: normal relative velocity of j w.r.t. i [m/s] (> 0 separating); vtx, vty, vtz: tangential
#: relative velocity at the contact [m/s]; ox, oy, oz: relative spin w_j - w_i [rad/s];
#: twist: rotation angle of the pair about n over the step, dt (w_i + w_j).n / 2 [rad] (0 in 2D);
#: dim: 2.0 or 3.0.
Contact = namedtuple("Contact", "nx ny nz delta ri rj rmin ai aj vn vtx vty vtz ox oy oz twist dim")


@numba.njit(**KERNEL, inline="always")
def separation(pos, i, j):
    """Centre separation x_j - x_i [m] and its squared length [m^2]."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    dz = pos[j, 2] - pos[i, 2]
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@numba.njit(**KERNEL, inline="always")
def contact(i, j, dx, dy, dz, d2, ri, rj, vel, angvel, dim, dt):
    """The :class:`Contact` of particles i and j (separation from :func:`separation`).

    The relative velocity is YADE's ScGeom::getIncidentVel with avoidGranularRatcheting: centre
    velocities scaled by alpha = (R1 + R2)/distance, spins at the full radii (McNamara et al. 2008),
    so that a rigid rotation of the pair gives no shear. vel, angvel: (N, 3); dim 2.0 or 3.0.
    """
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
    wx = ri * angvel[i, 0] + rj * angvel[j, 0]
    wy = ri * angvel[i, 1] + rj * angvel[j, 1]
    wz = ri * angvel[i, 2] + rj * angvel[j, 2]
    vx = alpha * (vel[j, 0] - vel[i, 0]) - (wy * nz - wz * ny)
    vy = alpha * (vel[j, 1] - vel[i, 1]) - (wz * nx - wx * nz)
    vz = alpha * (vel[j, 2] - vel[i, 2]) - (wx * ny - wy * nx)
    vn = vx * nx + vy * ny + vz * nz
    # no twist in 2D: n lies in the plane and the spins are normal to it
    twist = 0.0
    if dim == 3.0:
        twist = 0.5 * dt * ((angvel[i, 0] + angvel[j, 0]) * nx + (angvel[i, 1] + angvel[j, 1]) * ny
                            + (angvel[i, 2] + angvel[j, 2]) * nz)
    return Contact(nx, ny, nz, delta, ri, rj, min(ri, rj), ai, aj, vn,
                   vx - vn * nx, vy - vn * ny, vz - vn * nz,
                   angvel[j, 0] - angvel[i, 0], angvel[j, 1] - angvel[i, 1], angvel[j, 2] - angvel[i, 2], twist, dim)


@numba.njit(**KERNEL, inline="always")
def onto_plane(x, y, z, g):
    """The stored vector (x, y, z) carried into the plane normal to g's n, length kept.

    The normal component c is removed and the rest rescaled by |old|/|new| = sqrt(1 + c^2/|new|^2),
    taken to second order in the (per-step tiny) rotation angle, which saves two square roots per
    contact and step. A zero vector stays zero.

    A vector whose in-plane part is no longer than its normal part (c^2 >= |new|^2: the plane would
    have turned by 45 deg or more in one step) is not a spring carried by a turning plane but the
    rounding noise of a head-on approach (v_t = v - (v.n) n is not exactly zero when v lies along n,
    e.g. a bond pulled straight open): its in-plane part is kept unscaled. Rescaled, the noise would
    grow by about c^2/|new|^2 every step, up to the Coulomb limit (it broke a bond held in tension
    that way). Below 45 deg the rescale is the one above, so no ordinary contact changes.
    """
    c = x * g.nx + y * g.ny + z * g.nz
    x -= c * g.nx
    y -= c * g.ny
    z -= c * g.nz
    m2 = x * x + y * y + z * z
    if m2 > c * c:
        scale = 1.0 + 0.5 * c * c / m2
        x *= scale
        y *= scale
        z *= scale
    return x, y, z


@numba.njit(**KERNEL, inline="always")
def turn_about_normal(x, y, z, g):
    """(x, y, z) turned about n by the twist angle of the step, to first order (YADE ScGeom::rotate).

    In 2D the angle is 0 and this is the identity; callers skip it there (``if g.dim == 3.0``).
    """
    tx = g.twist * g.nx
    ty = g.twist * g.ny
    tz = g.twist * g.nz
    return x - (y * tz - z * ty), y - (z * tx - x * tz), z - (x * ty - y * tx)


@numba.njit(**KERNEL, inline="always")
def reduced_mass(mass, fixed, i, j):
    """m* = m_i m_j/(m_i + m_j) [kg]; the mass of the free grain when the other is fixed."""
    if fixed[i]:
        return mass[j]
    if fixed[j]:
        return mass[i]
    return mass[i] * mass[j] / (mass[i] + mass[j])
