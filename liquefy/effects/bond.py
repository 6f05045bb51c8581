"""Fragile cemented contacts (YADE CohFrictPhys with fragile=True).

A bond made by :meth:`Simulation.bond_contacts` carries tension up to normal_cohesion x A and adds
shear_cohesion x A to the Coulomb limit, with A = min(R1, R2)^2 in 3D (YADE:
normalAdhesion = normalCohesion min(R1, R2)^2) and A = 2 min(R1, R2) x 1 m in 2D (unit thickness).
Exceeding either breaks the bond for good (friction alone remains). While bonded the grains
interact even when their surfaces separate. Linear normal law only (the tension side of the spring
is the linear one). The bond itself stores no energy (the stretched normal spring holds it).
History column 0: 1.0 while bonded, 0.0 otherwise.
"""
import numba

from ..numba_options import KERNEL
from .base import INF, R1, R2, Case, Param, case_kn

SLOT = "cohesion"
NAME = "bond"
REQUIRES = {"normal": ("linear",)}
MEANING = "cementation between grains (bonded contacts carrying tension until they break)"
SOURCE = "YADE CohFrictMat / CohFrictPhys (fragile), Law2_ScGeom6D_CohFrictPhys_CohesionMoment"
PARAMS = (
    Param("normal_cohesion", 1e6, 0.0, INF, "Pa", "tensile strength of a bond", (1e3, 1e8), "log", off=0.0),
    Param("shear_cohesion", 1e6, 0.0, INF, "Pa", "shear strength of a bond", (1e3, 1e8), "log", off=0.0),
)
HISTORY = 1
HISTORY_KIND = "flag"
COEFFICIENTS = ("normal_cohesion", "shear_cohesion")


def coefficients(params, dim, names):
    return params["normal_cohesion"], params["shear_cohesion"]


def form(column):
    """Cement the contacts whose history column 0 is ``column`` (a writable (C,) view)."""
    column[:] = 1.0


@numba.njit(**KERNEL, inline="always")
def holds(hist, k, h):
    return hist[k, h] != 0.0


@numba.njit(**KERNEL, inline="always")
def strength(lp, o, dim, hist, k, h, fn, rmin):
    """(bond still alive, its shear strength [N]); breaks it when the tension exceeds its strength."""
    if hist[k, h] == 0.0:
        return False, 0.0
    area = rmin * rmin if dim == 3.0 else 2.0 * rmin
    if -fn > lp[o] * area:
        hist[k, h] = 0.0
        return False, 0.0
    return True, lp[o + 1] * area


@numba.njit(**KERNEL, inline="always")
def shear_failed(hist, k, h):
    hist[k, h] = 0.0


def after_consolidation(sim):
    """The protocol step this effect needs: cement the contacts of the consolidated sample (as in a
    cemented sand, bonds form once the grains are in place). Called by the calibration loop after
    the isotropic consolidation of every test; returns the number of bonds made."""
    return sim.bond_contacts()


def _area(dim):
    return min(R1, R2) ** 2 if dim == 3 else 2 * min(R1, R2)


def _held(gap, dim):
    kn = case_kn(dim)
    return Case(f"held {gap:g} m apart", dim, {"normal_cohesion": 1e5, "shear_cohesion": 1e5}, delta=-gap,
                history=(1.0,), fn=-kn * gap, fntot=-kn * gap, force=(kn * gap, 0.0, 0.0), touching=True,
                history_after=(1.0,), note="the stretched linear spring pulls i towards j: F = kn gap along +n")


def _broken(dim):
    gap = 2 * 1e5 * _area(dim) / case_kn(dim)  # twice the tensile strength
    return Case("pulled beyond its strength", dim, {"normal_cohesion": 1e5, "shear_cohesion": 1e5}, delta=-gap,
                history=(1.0,), force=(0.0, 0.0, 0.0), touching=False, history_after=(0.0,),
                note="tension kn gap = 2 x normal_cohesion x A: the bond breaks for good, no force")


REFERENCE_CASES = tuple(c for dim in (2, 3) for c in (_held(1e-8, dim), _held(1e-7, dim), _broken(dim)))
