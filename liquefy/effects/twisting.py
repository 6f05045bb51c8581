"""Twisting (torsion) resistance of YADE's CohFrictMat: an elastic-plastic spring about the normal.

The twisting moment on j is M_t n (-M_t n on i), incremental as YADE's
Law2_ScGeom6D_CohFrictPhys_CohesionMoment with useIncrementalForm=True:
    M_t <- M_t - k_tw (n . (w_j - w_i)) dt,   k_tw = alphaKtw ks R1 R2,
    |M_t| <= etaTwist min(R1, R2) Fn   (no limit for etaTwist = inf),
with ks the tangential stiffness of the normal law (linear: nu_c kn). Sources, checked against YADE's
pkg/dem/CohesiveFrictionalContactLaw.cpp: Ip2_CohFrictMat_CohFrictMat_CohFrictPhys sets
``ktw = Da*Db*Ks*AlphaKtw`` and ``maxTwistPl = min(etaTwist1*Da, etaTwist2*Db)``; the Law2 limits
``|moment_twist| <= maxTwistPl*|Fn|`` only when maxTwistPl >= 0, so YADE's default etaTwist = -1
leaves the moment unlimited (here: twisting_coefficient = inf); CohFrictMat's default alphaKtw is 2.
Differences: the moment is kept as its component along n (YADE rotates the vector with the contact,
which to first order is the same), and the limit uses max(Fn, 0) as the rolling law here does (YADE
|Fn|: they differ only for bonded contacts in tension). In 2D n lies in the plane and the spins are
normal to it, so there is no twist and the effect is inert. Energy 1/2 M_t^2/k_tw.
Its kernels read like rolling's: kept apart on purpose, each effect's stateless kernels are inlined
into the pair kernel one slot at a time (generate.py).
"""
import math

import numba

from ..numba_options import KERNEL
from .base import INF, R1, R2, Case, Param

SLOT = "twisting"
NAME = "twisting"
# discs: the normal lies in the plane and the spins are normal to it, so there is no twist to resist
DIMS = (3,)
MEANING = "twisting resistance: stands for the finite contact area of non-spherical grains resisting spin about the normal"
SOURCE = ("YADE CohFrictMat alphaKtw, etaTwist; Ip2_CohFrictMat_CohFrictMat_CohFrictPhys (ktw), "
          "Law2_ScGeom6D_CohFrictPhys_CohesionMoment (maxTwistPl), incremental form")
PARAMS = (
    Param("twisting_stiffness", 2.0, 0.0, 1e6, "-", "alphaKtw: k_tw = alphaKtw ks R1 R2", (0.01, 10.0), "log",
          off=0.0),
    Param("twisting_coefficient", INF, 0.0, INF, "-", "etaTwist: |M_t| <= etaTwist min(R) Fn (inf: no limit)",
          (0.01, 1.0), "log", off=0.0),
)
HISTORY = 1
HISTORY_KIND = "pseudoscalar"
COEFFICIENTS = ("alpha_ktw", "eta_twist")


def coefficients(params, dim, names):
    return params["twisting_stiffness"], params["twisting_coefficient"]


@numba.njit(**KERNEL, inline="always")
def force(lp, o, hist, k, h, g, fn, kt, dt):
    ktw = lp[o] * kt * g.ri * g.rj
    m = hist[k, h] - ktw * (g.ox * g.nx + g.oy * g.ny + g.oz * g.nz) * dt
    eta = lp[o + 1]
    if eta < INF:
        mlim = eta * g.rmin * max(fn, 0.0)
        if abs(m) > mlim:
            m = math.copysign(mlim, m)
    hist[k, h] = m
    return m * g.nx, m * g.ny, m * g.nz


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, kt):
    return lp[o] * kt * ri * rj


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    ktw = lp[o] * kt * ri * rj
    if ktw <= 0.0:
        return 0.0
    return 0.5 * hist[k, h] ** 2 / ktw


def _case(w, eta=INF, alpha=2.0, delta=1e-7, dt=1e-7):
    """j spins at w about the normal (x): M_t = -k_tw w dt on j, k_tw = alpha 0.1 kn R1 R2, capped
    at eta min(R) Fn (no cap for eta = inf); kn = 2 E R1 R2/(R1 + R2), E = 5e8 Pa."""
    kn = 2 * 5e8 * R1 * R2 / (R1 + R2)
    ktw = alpha * 0.1 * kn * R1 * R2
    m = -ktw * w * dt
    if eta < INF:
        m = max(m, -eta * min(R1, R2) * kn * delta)
    return Case(f"twist at {w:g} rad/s, etaTwist {eta:g}", 3, {"twisting_stiffness": alpha,
                                                               "twisting_coefficient": eta},
                delta=delta, w_j=(w, 0.0, 0.0), dt=dt, force=(-kn * delta, 0.0, 0.0), torque_i=(-m, 0.0, 0.0),
                torque_j=(m, 0.0, 0.0), history_after=(m,), energy=0.5 * kn * delta**2 + 0.5 * m**2 / ktw,
                note="YADE CohFrictPhys ktw = alphaKtw ks R1 R2, maxTwistPl = etaTwist min(R)")


REFERENCE_CASES = (_case(1.0), _case(10.0), _case(1e7, eta=0.5), _case(1e7))
