"""Hertz normal contact with Mindlin's no-slip tangential stiffness, for spheres (3D only).

Fn = 4/3 E* sqrt(R*) delta^1.5, R* = R1 R2/(R1 + R2), 1/E* = 2 (1 - nu^2)/E (identical grains);
tangent stiffness dFn/ddelta = 2 E* sqrt(R* delta); tangential stiffness kt = 8 G* sqrt(R* delta),
1/G* = 2 (2 - nu)/G, G = E/(2 (1 + nu)) (Johnson 1985, Contact Mechanics, ch. 4 and 7; the pair
LAMMPS granular "hertz/material" + "mindlin"). Against a flat wall R* = R. Energy 2/5 Fn delta.
2D discs have no Hertz power law: use ``linear`` in 2D.
Its stiffness/energy kernels read like linear's: kept apart on purpose, each normal law's stateless
kernels are inlined into the pair kernel as the slot's one choice (generate.py).
"""
import math

import numba

from ..numba_options import KERNEL
from .base import INF, R1, R2, Case, Param

SLOT = "normal"
NAME = "hertz"
DIMS = (3,)
MEANING = "Hertzian grain contact: stiffness growing with the overlap, as for smooth elastic spheres"
SOURCE = "Johnson (1985) Contact Mechanics ch. 4, 7; LAMMPS GRANULAR hertz/material + mindlin"
PARAMS = (
    Param("young", 7e10, 1.0, INF, "Pa", "Young's modulus of the grain material E", (1e9, 1e11), "log",
          high_open=True),
    Param("poisson", 0.25, 0.0, 0.499, "-", "Poisson's ratio of the grain material", (0.1, 0.45), "lin"),
)
HISTORY = 0
FORCE_EXPONENT = 1.5  # Fn ~ delta^FORCE_EXPONENT (the dashpot calibration needs it)
COEFFICIENTS = ("estar", "gstar", "kt_over_kn")


def coefficients(params, dim, names):
    e, nu = params["young"], params["poisson"]
    # kt/kn = 8 G*/(2 E*) = 2 (1 - nu)/(2 - nu): Mindlin over the Hertz tangent stiffness
    return e / (2.0 * (1.0 - nu * nu)), e / (2.0 * (1.0 + nu)) / (2.0 * (2.0 - nu)), 2 * (1 - nu) / (2 - nu)


@numba.njit(**KERNEL, inline="always")
def force(lp, o, dim, delta, ri, rj):
    sq = math.sqrt((ri * rj / (ri + rj)) * delta)
    ksec = 4.0 / 3.0 * lp[o] * sq
    return ksec * delta, ksec, 8.0 * lp[o + 1] * sq


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, delta):
    kn = 2.0 * lp[o] * math.sqrt((ri * rj / (ri + rj)) * max(delta, 0.0))
    return kn, lp[o + 2] * kn


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    return 0.4 * fn * delta


@numba.njit(**KERNEL, inline="always")
def wall_force(lp, o, dim, delta, r):
    ksec = 4.0 / 3.0 * lp[o] * math.sqrt(r * delta)
    return ksec * delta, ksec


@numba.njit(**KERNEL, inline="always")
def wall_energy(lp, o, dim, delta, r):
    fe, ksec = wall_force(lp, o, dim, delta, r)
    return 0.4 * fe * delta


def _fn(delta, young=5e8, nu=0.25):
    """Hertz by hand: 4/3 E* sqrt(R*) delta^1.5, E* = E / (2 (1 - nu^2)), R* = R1 R2/(R1 + R2)."""
    estar = young / (2 * (1 - nu**2))
    return 4 / 3 * estar * math.sqrt(R1 * R2 / (R1 + R2)) * delta**1.5


REFERENCE_CASES = tuple(
    Case(f"overlap {d:g} m", 3, {"young": 5e8, "poisson": 0.25}, delta=d, fn=_fn(d), fntot=_fn(d),
         force=(-_fn(d), 0.0, 0.0), energy=0.4 * _fn(d) * d, touching=True,
         note="Johnson (1985) eq. 4.23; U = 2/5 Fn delta")
    for d in (1e-8, 1e-7, 1e-6))
