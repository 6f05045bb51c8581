"""Linear elastic normal contact (YADE Ip2_FrictMat_FrictMat_FrictPhys), with ks = nu_c kn.

3D: kn = 2 E_c R1 R2/(R1 + R2) (YADE with equal Young's moduli: 2 E1 R1 E2 R2/(E1 R1 + E2 R2)).
2D discs of unit thickness t = 1 m: kn = E_c A/L with A = 2 min(R1, R2) t and L = R1 + R2 (PFC's
deformability form), i.e. kn = E_c t for equal discs. The 3D formula would make a 1 m thick disc a
thousand times too soft for stresses per metre of thickness; with this one the stiffness-to-pressure
ratio kn/(p d) = E_c/p is the same in 2D and 3D, so E_c means the same thing in both.
Tangential stiffness ks = nu_c kn (YADE's FrictMat ``poisson`` is this ratio, not Poisson's ratio).
Walls act as a flat body: kn = E_c R in 3D (YADE takes the sphere radius for both bodies,
2 E R R/(R + R)), kn = E_c x 1 m in 2D (the wall acts as an equal disc).
Energy 1/2 kn delta^2 = 1/2 Fn delta.
Its stiffness/energy kernels read like hertz's: kept apart on purpose, each normal law's stateless
kernels are inlined into the pair kernel as the slot's one choice (generate.py).
"""
import numba

from ..numba_options import KERNEL
from .base import INF, Case, Param, case_kn

SLOT = "normal"
NAME = "linear"
MEANING = "grain contact stiffness: a linear spring standing for the elastic deformation of the grains"
SOURCE = "YADE Ip2_FrictMat_FrictMat_FrictPhys (kn = 2 E R1 R2/(R1 + R2), ks = poisson kn); PFC linear model in 2D"
PARAMS = (
    Param("young", 5e8, 1.0, INF, "Pa", "contact modulus E_c", (1e7, 1e10), "log", high_open=True),
    Param("stiffness_ratio", 0.1, 0.0, 10.0, "-", "ks/kn (YADE FrictMat poisson)", (0.05, 1.0), "lin"),
)
HISTORY = 0
FORCE_EXPONENT = 1.0  # Fn ~ delta^FORCE_EXPONENT (the dashpot calibration needs it)
COEFFICIENTS = ("young", "stiffness_ratio")


def coefficients(params, dim, names):
    return params["young"], params["stiffness_ratio"]


@numba.njit(**KERNEL, inline="always")
def force(lp, o, dim, delta, ri, rj):
    if dim == 3.0:
        kn = 2.0 * lp[o] * (ri * rj / (ri + rj))
    else:
        kn = 2.0 * lp[o] * min(ri, rj) / (ri + rj)  # discs of unit thickness (PFC: E A/L)
    return kn * delta, kn, lp[o + 1] * kn


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, delta):
    # the same kn as force(), multiplied in the order the time-step estimate always used (so that
    # dt, and every run after it, stays bit for bit what it was)
    if dim == 3.0:
        kn = 2.0 * lp[o] * ri * rj / (ri + rj)
    else:
        kn = 2.0 * lp[o] * min(ri, rj) / (ri + rj)
    return kn, lp[o + 1] * kn


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    return 0.5 * fn * delta


@numba.njit(**KERNEL, inline="always")
def wall_force(lp, o, dim, delta, r):
    kn = lp[o] * r if dim == 3.0 else lp[o]
    return kn * delta, kn


@numba.njit(**KERNEL, inline="always")
def wall_energy(lp, o, dim, delta, r):
    fe, kn = wall_force(lp, o, dim, delta, r)
    return 0.5 * fe * delta


#: overlaps of 1e-8 to 1e-6 m in 2D and 3D: Fn = kn delta along -n on i, U = kn delta^2/2
REFERENCE_CASES = tuple(
    Case(f"overlap {d:g} m", dim, {"young": 5e8}, delta=d, fn=case_kn(dim) * d, fntot=case_kn(dim) * d,
         force=(-case_kn(dim) * d, 0.0, 0.0), torque_i=(0.0, 0.0, 0.0), energy=0.5 * case_kn(dim) * d * d, touching=True,
         sliding=False, note="Fn = kn delta; U = kn delta^2 / 2")
    for dim in (2, 3) for d in (1e-8, 1e-7, 1e-6))
