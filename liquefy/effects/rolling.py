"""Elastic-plastic rolling (bending) resistance of YADE's CohFrictMat (incremental form).

kr = alphaKr ks R1 R2 (YADE Ip2_CohFrictMat_CohFrictMat_CohFrictPhys: kr = Da Db Ks AlphaKr),
M <- rotate(M) - kr w_bend dt, |M| <= etaRoll min(R1, R2) Fn (YADE: maxRollPl = min(etaRoll1 R1,
etaRoll2 R2), RollMax = maxRollPl |Fn|), w_bend the part of w2 - w1 normal to n; the moment acts as
+M on j and -M on i (Law2_ScGeom6D_CohFrictPhys_CohesionMoment, useIncrementalForm=True,
always_use_moment_law=True). rotate() carries M into the new tangent plane (length kept). An
Iwashita & Oda (1998) type rolling resistance; YADE's default total form does not make the plastic
cap irreversible, this one does. Energy 1/2 |M|^2/kr.
Its kernels read like twisting's (an incremental spring under a cap): kept apart on purpose, each
effect's stateless kernels are inlined into the pair kernel one slot at a time (generate.py).
"""
import math

import numba

from ..numba_options import KERNEL
from .base import R1, R2, Case, Param, case_kn
from .geometry import onto_plane

SLOT = "rolling"
NAME = "rolling"
MEANING = "rolling resistance: stands for grain angularity / interlocking"
SOURCE = ("Iwashita & Oda (1998); YADE CohFrictMat alphaKr, etaRoll, Law2_ScGeom6D_CohFrictPhys_CohesionMoment "
          "(incremental form)")
PARAMS = (
    Param("rolling_stiffness", 0.15, 0.0, 1e6, "-", "alphaKr: kr = alphaKr ks R1 R2", (0.01, 2.0), "log", off=0.0),
    Param("rolling_coefficient", 0.5, 0.0, 1e6, "-", "etaRoll: |M| <= etaRoll min(R) Fn", (0.01, 1.0), "log",
          off=0.0),
)
HISTORY = 3
HISTORY_KIND = "pseudovector"
COEFFICIENTS = ("alpha_kr", "eta_roll")


def coefficients(params, dim, names):
    return params["rolling_stiffness"], params["rolling_coefficient"]


@numba.njit(**KERNEL, inline="always")
def force(lp, o, hist, k, h, g, fn, kt, dt):
    mx, my, mz = onto_plane(hist[k, h], hist[k, h + 1], hist[k, h + 2], g)
    on = g.ox * g.nx + g.oy * g.ny + g.oz * g.nz
    kr = lp[o] * kt * g.ri * g.rj
    mx -= kr * (g.ox - on * g.nx) * dt
    my -= kr * (g.oy - on * g.ny) * dt
    mz -= kr * (g.oz - on * g.nz) * dt
    mlim = lp[o + 1] * g.rmin * max(fn, 0.0)
    m2 = mx * mx + my * my + mz * mz
    if m2 > mlim * mlim:
        scale = mlim / math.sqrt(m2)
        mx *= scale
        my *= scale
        mz *= scale
    hist[k, h] = mx
    hist[k, h + 1] = my
    hist[k, h + 2] = mz
    return mx, my, mz


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, kt):
    return lp[o] * kt * ri * rj


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    kr = lp[o] * kt * ri * rj
    if kr <= 0.0:
        return 0.0
    return 0.5 * (hist[k, h] ** 2 + hist[k, h + 1] ** 2 + hist[k, h + 2] ** 2) / kr


def _case(w, dim, alpha=0.15, eta=0.5, delta=1e-7, dt=1e-7):
    """j spins at w about z and i at -R2/R1 w (no slip at the contact): one step bends the pair by
    (1 + R2/R1) w dt, M = -kr that on j, kr = alpha 0.1 kn R1 R2, capped at eta min(R) Fn."""
    kn = case_kn(dim)
    m = -alpha * 0.1 * kn * R1 * R2 * (1 + R2 / R1) * w * dt
    m = max(m, -eta * min(R1, R2) * kn * delta)
    return Case(f"bending at {w:g} rad/s", dim, {"rolling_stiffness": alpha, "rolling_coefficient": eta},
                delta=delta, w_i=(0.0, 0.0, -R2 / R1 * w), w_j=(0.0, 0.0, w), dt=dt, force=(-kn * delta, 0.0, 0.0),
                torque_i=(0.0, 0.0, -m), torque_j=(0.0, 0.0, m), history_after=(0.0, 0.0, m),
                energy=0.5 * kn * delta**2 + 0.5 * m**2 / (alpha * 0.1 * kn * R1 * R2),
                note="YADE CohFrictPhys incremental rolling: kr = alphaKr ks R1 R2; the last case is at the cap")


REFERENCE_CASES = tuple(_case(w, dim) for dim in (2, 3) for w in (1.0, 10.0, 1e7))
