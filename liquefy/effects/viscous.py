"""Viscous normal dashpot with an exact coefficient of restitution.

Fd = -c sqrt(m* k_sec) v_n (compression > 0, v_n > 0 separating), k_sec = Fn/delta the secant stiffness of the normal law,
m* = m1 m2/(m1 + m2) (the free grain's mass against a fixed grain or a wall). For a linear spring
(Fn ~ delta) this is the classic spring-dashpot with c = 2 beta, beta = -ln e/sqrt(pi^2 + ln^2 e)
(exact restitution e). For Hertz (Fn ~ delta^1.5) the dashpot grows as delta^(1/4) (Tsuji et al.
1992 form), so e depends only on c; c is found by integrating the dimensionless collision
x'' = -x^1.5 - c x^0.25 x' and solving e(c) = e_target (scipy), so the restitution is exact, not
the usual fitted approximation. The dashpot may pull at the end of a collision (no clamp), as in
the textbook spring-dashpot whose restitution the coefficient reproduces. It stores no energy.
"""
import math

import numba

from ..errors import check_range
from ..numba_options import KERNEL
from .base import R1, R2, Case, Param, case_kn

SLOT = "damping"
NAME = "viscous"
MEANING = "energy lost in a collision (grain inelasticity, fluid between the grains)"
SOURCE = "Cundall & Strack (1979) dashpot; Tsuji, Tanaka & Ishida (1992) for Hertz"
PARAMS = (
    Param("restitution", 0.5, 1e-6, 1.0, "-", "normal coefficient of restitution e", (0.1, 0.95), "lin", off=1.0),
)
HISTORY = 0
COEFFICIENTS = ("dashpot",)


def coefficients(params, dim, names):
    from . import get

    exponent = getattr(get("normal", names["normal"]).module, "FORCE_EXPONENT", None)
    return (damping_coefficient(params["restitution"], exponent, names["normal"]),)


def damping_ratio(params, dim, names) -> float:
    """Damping ratio zeta [-] of the dashpot on a grain between two equal grains along an axis, the
    per-particle estimate of :meth:`liquefy.Simulation.estimate_timestep`: c sqrt(m* k) against the critical
    2 sqrt(m k) of the grain on its two springs (m* = m/2, stiffness 2 k) gives zeta = c/2 (for Hertz
    c/2 of the secant stiffness, above the tangent one's: an upper bound). The time step is shortened by
    sqrt(1 + zeta^2) - zeta for it (the damped central-difference limit; see estimate_timestep)."""
    return 0.5 * coefficients(params, dim, names)[0]


def damping_coefficient(restitution: float, exponent: float = 1.0, normal: str = "") -> float:
    """Dimensionless dashpot coefficient c giving restitution e for Fn ~ delta^exponent (1 or 1.5)."""
    e = check_range("restitution", restitution, 0.0, 1.0, low_open=True)
    if exponent not in (1.0, 1.5):
        raise ValueError(f"damping = 'viscous' needs a normal law with FORCE_EXPONENT 1 or 1.5; "
                         f"normal = {normal!r} has {exponent!r}")
    if e == 1.0:
        return 0.0
    if exponent == 1.0:
        le = math.log(e)
        return 2.0 * (-le) / math.sqrt(math.pi**2 + le**2)
    return _hertz_damping_coefficient(e)


def _hertz_restitution(c: float) -> float:
    """Restitution of x'' = -x^1.5 - c x^0.25 x', x(0) = 0, x'(0) = 1 (end when x returns to 0)."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        x = max(y[0], 0.0)
        return [y[1], -x**1.5 - c * x**0.25 * y[1]]

    def back(t, y):
        return y[0]

    back.terminal, back.direction = True, -1
    sol = solve_ivp(rhs, (0.0, 50.0), [0.0, 1.0], events=back, rtol=1e-10, atol=1e-12, first_step=1e-6)
    if sol.y_events[0].size == 0:
        return 0.0  # over-damped: the grains never separate
    return -sol.y_events[0][0][1]


def _hertz_damping_coefficient(e: float) -> float:
    from scipy.optimize import brentq

    return brentq(lambda c: _hertz_restitution(c) - e, 0.0, 20.0, xtol=1e-10)


@numba.njit(**KERNEL, inline="always")
def force(lp, o, mstar, ksec, vn):
    # compression > 0 (the damping slot adds into the total normal force): a separating pair
    # (vn > 0) is held back by a pull
    return -lp[o] * math.sqrt(mstar * ksec) * vn


def _case(vn, dim, e=0.5, delta=1e-7):
    """Spring and dashpot by hand: the kernel's normal velocity is (R1 + R2)/distance times j's
    velocity (YADE avoidGranularRatcheting); m* = m1 m2/(m1 + m2) of 2660 kg/m^3 grains."""
    kn = case_kn(dim)
    vol = (4 / 3 * math.pi * R1**3, 4 / 3 * math.pi * R2**3) if dim == 3 else (math.pi * R1**2, math.pi * R2**2)
    m1, m2 = 2660.0 * vol[0], 2660.0 * vol[1]
    le = math.log(e)
    c = 2 * -le / math.sqrt(math.pi**2 + le**2)
    v = vn * (R1 + R2) / (R1 + R2 - delta)
    fntot = kn * delta - c * math.sqrt(m1 * m2 / (m1 + m2) * kn) * v
    return Case(f"{'separating' if vn > 0 else 'approaching'} at {abs(vn):g} m/s", dim, {"restitution": e},
                delta=delta, v_rel=(vn, 0.0, 0.0), fn=kn * delta, fntot=fntot, force=(-fntot, 0.0, 0.0),
                note="Fd = -2 beta sqrt(m* kn) vn, beta = -ln e / sqrt(pi^2 + ln^2 e)")


REFERENCE_CASES = tuple(_case(vn, dim) for dim in (2, 3) for vn in (-0.1, 0.05))
