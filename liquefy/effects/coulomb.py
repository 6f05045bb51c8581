"""Coulomb friction on an incremental elastic shear spring (YADE Law2_ScGeom_FrictPhys_CundallStrack).

Ft <- rotate(Ft) + kt v_t dt, with v_t the tangential relative velocity (ScGeom with
avoidGranularRatcheting) and rotate() the projection of the stored force on the new tangent plane
keeping its magnitude (LAMMPS gran/hooke/history) followed by the turn about n by the mean spin
dt (w1 + w2).n / 2 (the twist term of YADE ScGeom::rotate). Sliding when |Ft| > tan(phi) Fn + S,
S the cohesive shear strength of a bond (0 without): Ft is scaled back to that limit. A bond is
fragile (YADE CohFrictPhys): once S is exceeded it breaks and the limit is tan(phi) Fn alone.
kt comes from the normal law (linear: ks = nu_c kn; Hertz: Mindlin). Energy 1/2 |Ft|^2/kt.
"""
import math

import numba

from ..numba_options import KERNEL
from .base import R1, R2, Case, Param, case_kn
from .geometry import onto_plane, turn_about_normal

SLOT = "tangential"
NAME = "coulomb"
MEANING = "sliding friction between grain surfaces (surface roughness, mineralogy)"
SOURCE = "Cundall & Strack (1979); YADE Law2_ScGeom_FrictPhys_CundallStrack"
PARAMS = (
    Param("friction_deg", 30.0, 0.0, 89.9, "deg", "contact friction angle phi", (5.0, 45.0), "lin", off=0.0),
)
#: the parameter that is this law's friction angle [deg]: what density control by friction (REFD) sets
FRICTION = "friction_deg"
HISTORY = 3
HISTORY_KIND = "vector"
COEFFICIENTS = ("tan_phi",)


def coefficients(params, dim, names):
    return (math.tan(math.radians(params["friction_deg"])),)


@numba.njit(**KERNEL, inline="always")
def force(lp, o, hist, k, h, g, fn, kt, strength, dt):
    mu = lp[o]
    fmax = mu * fn + strength
    if fmax <= 0.0:
        # no shear force can be carried (friction 0, as in every e_min compression, or a bond
        # pulled apart): the spring is cleared without the carry and the increment that the full
        # update below would scale away, and it slides exactly when that update's trial spring is
        # not zero, i.e. when the old spring or the tangential velocity is not (bit for bit the
        # same state; the rotation of a zero spring is zero)
        moving = (hist[k, h] != 0.0 or hist[k, h + 1] != 0.0 or hist[k, h + 2] != 0.0
                  or (kt * dt != 0.0 and (g.vtx != 0.0 or g.vty != 0.0 or g.vtz != 0.0)))
        hist[k, h] = 0.0
        hist[k, h + 1] = 0.0
        hist[k, h + 2] = 0.0
        return 0.0, 0.0, 0.0, 1 if moving else 0
    sx, sy, sz = onto_plane(hist[k, h], hist[k, h + 1], hist[k, h + 2], g)
    if g.dim == 3.0:  # no twist in 2D
        sx, sy, sz = turn_about_normal(sx, sy, sz, g)
    sx += kt * g.vtx * dt
    sy += kt * g.vty * dt
    sz += kt * g.vtz * dt
    ft2 = sx * sx + sy * sy + sz * sz
    sliding = 0
    if ft2 > fmax * fmax:
        if strength > 0.0:
            # a bond's shear strength is exceeded: it breaks (the kernel tells the cohesion law)
            # and friction alone remains
            fmax = max(mu * fn, 0.0)
        ft = math.sqrt(ft2)
        scale = fmax / ft if ft > 0.0 else 0.0
        sx *= scale
        sy *= scale
        sz *= scale
        sliding = 1
    hist[k, h] = sx
    hist[k, h + 1] = sy
    hist[k, h + 2] = sz
    return sx, sy, sz, sliding


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, kt):
    return kt


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    if kt <= 0.0:
        return 0.0
    return 0.5 * (hist[k, h] ** 2 + hist[k, h + 1] ** 2 + hist[k, h + 2] ** 2) / kt


def _case(v, dim, delta=1e-7, dt=1e-7, phi=30.0):
    """One step of shear at velocity v of j along +y: the spring kt v' dt (v' = (R1 + R2)/distance
    v, YADE avoidGranularRatcheting), capped at tan(phi) Fn; torques a n x Ft, a = R - delta/2."""
    kn = case_kn(dim)
    ft = 0.1 * kn * v * (R1 + R2) / (R1 + R2 - delta) * dt
    cap = math.tan(math.radians(phi)) * kn * delta
    sliding = ft > cap
    ft = min(ft, cap)
    return Case(f"shear at {v:g} m/s", dim, {"friction_deg": phi}, delta=delta, v_rel=(0.0, v, 0.0), dt=dt,
                force=(-kn * delta, ft, 0.0), torque_i=(0.0, 0.0, (R1 - delta / 2) * ft),
                torque_j=(0.0, 0.0, (R2 - delta / 2) * ft), history_after=(0.0, ft, 0.0), sliding=sliding,
                energy=0.5 * kn * delta**2 + 0.5 * ft**2 / (0.1 * kn),
                note="elastic: kt = 0.1 kn (stiffness_ratio); sliding: Ft = tan(30 deg) kn delta")


REFERENCE_CASES = tuple(_case(v, dim) for dim in (2, 3) for v in (1e-3, 1e-2, 100.0))
