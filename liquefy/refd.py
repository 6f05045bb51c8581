"""Density control by friction: REFD, "radius expansion with friction decrease".

:func:`compress_to_porosity` reaches a target porosity by lowering the friction under the
confining stress, as YADE's triax tutorial does (``examples/triax-tutorial/script-session1.py``:
``compFricDegree = 0.95 * compFricDegree; setContactFriction(radians(compFricDegree));
O.run(500, 1)`` while porosity > target): the ``factor`` schedule, or by default in a few settled
drops to the friction the settled states so far point at (the ``secant`` schedule;
:data:`REFD_SCHEDULE`). The friction lowered is the tangential law's own friction parameter
(:attr:`liquefy.laws.ContactModel.friction_param`).

Units: SI (Pa); friction angles in degrees; porosity n = e / (1 + e) [-].
"""
from __future__ import annotations

import math
import warnings

from . import measure
from .compression import CompressionResult, compression_result, isotropic_compression
from .errors import check_range
from .limits import limits_inputs
from .void_ratio import VoidRatioLimits


#: friction schedule of :func:`compress_to_porosity` when none is given ("secant" or "factor")
REFD_SCHEDULE = "secant"


#: the REFD friction schedules, oldest first: what a prepared sample's cache key names (see
#: :func:`preparation_inputs`); "factor" is the schedule every cache made before this field was
REFD_SCHEDULES = ("factor", "secant")


def preparation_inputs(schedule: str | None = None) -> dict:
    """What a cache key must hold about how REFD lowers the friction and how the e_min / e_max it
    aims by were found: ``{"refd_schedule": name}`` unless the schedule is ``factor`` (the one every
    sample cached before the field existed was made with, so those caches stay valid for it), and
    :func:`limits_inputs`. schedule: None: :data:`REFD_SCHEDULE`."""
    schedule = REFD_SCHEDULE if schedule is None else schedule
    if schedule not in REFD_SCHEDULES:
        raise ValueError(f"schedule = {schedule!r} must be one of {list(REFD_SCHEDULES)}")
    return ({} if schedule == "factor" else {"refd_schedule": schedule}) | limits_inputs()


def compress_to_porosity(sim, target: float, porosity: float, *, friction_start_deg: float | None = None,
                         factor: float = 0.95, friction_floor_deg: float = 0.0, steps_per_decrease: int = 500,
                         method: str = "servo", tol: float = 0.01, unbalanced_tol: float = 0.01,
                         max_steps: int = 4_000_000, block: int = 200, max_strain_per_step: float = 2e-5,
                         settle: bool = True, settle_tol: float = 2e-5, max_settle_blocks: int = 20,
                         limits: VoidRatioLimits | None = None, progress=None, schedule: str | None = None,
                         ID_tol: float = 0.01, aim: float = 0.5, **compression_kw) -> CompressionResult:
    """Reach ``porosity`` at the confining pressure ``target`` [Pa] by lowering friction (REFD).

    1. set the friction to ``friction_start_deg`` (default: the model's) and compress
       isotropically to ``target`` with ``method`` (see :func:`isotropic_compression`);
    2. while the porosity exceeds the target, lower the friction (applied to every contact, the
       walls holding the stress) by one of two schedules:

       ``secant`` (default; needs ``limits``, else ``factor`` is used): each decrease goes straight
       to the friction that straight lines in sqrt(friction - friction_min_deg) give for an aim
       porosity ``target + aim (current - target)`` (never closer to the target than ``ID_tol / 2``
       in relative density): the chord from the densest packing (friction_min_deg, porosity at
       e_min) and the secant through the last two settled states, the larger friction of the two,
       and at most half-way down (:func:`_secant_friction`); the packing is then settled
       (``steps_per_decrease`` steps, then to a quasi-static state at the stress as
       :func:`isotropic_compression`) before the next decrease. It stops once the settled
       porosity is within ``ID_tol`` in relative density of the target (or below it). Why it
       works: the settled porosity is, to a few 1e-4, a function of the friction alone, not of the
       way down to it (2000 KFS spheres at 100 kPa: one drop 30 -> 1.7 deg settles at the porosity
       of the 56 tutorial steps), so the descent needs a few drops instead of dozens (each halves
       the porosity gap, with the default ``aim``); sqrt is only the interpolation (porosity rises
       steeply from the frictionless packing and flattens at high friction, as the jamming packing
       fraction of frictional spheres does, Silbert 2010, Soft Matter 6, 2918; 200 spheres in a box
       bend the other way, which the secant follows); approaching the target from the loose side
       keeps the friction free to go lower.
       ``factor`` (YADE's triax tutorial, ``examples/triax-tutorial/script-session1.py``:
       ``compFricDegree = 0.95 * compFricDegree; setContactFriction(radians(compFricDegree));
       O.run(500, 1)``): friction <- max(factor x friction, ``friction_floor_deg``) (0 deg is reached
       after the first step below 0.5 deg), then ``steps_per_decrease`` steps; with ``settle``
       (default) further blocks of ``steps_per_decrease`` steps follow, up to
       ``max_settle_blocks``, until a block changes the porosity by less than ``settle_tol``
       (``settle=False`` is the tutorial's loop). From 30 deg to ID 0.8 this takes ~56 decreases.
    3. as soon as the porosity is at or below the target (``secant``: within ``ID_tol``) the
       friction stays where it is and the sample is brought to a quasi-static state at ``target``
       (servo; the packing may still contract a little: the overshoot is the price of the method).

    schedule: None: the module's :data:`REFD_SCHEDULE`. The friction at the end is in
    ``result.friction_deg``; the caller sets the test's law afterwards (as the tutorial does).
    ``converged`` is False if the stress did not settle, or if the porosity could not be reached
    (friction at the floor and the sample still too loose: warns), or if the sample was already
    denser than the target after step 1 (warns: start from a higher friction).
    """
    check_range("porosity", porosity, 0.0, 1.0, low_open=True, high_open=True)
    check_range("factor", factor, 0.0, 1.0, low_open=True, high_open=True)
    check_range("ID_tol", ID_tol, 0.0, 1.0, low_open=True)
    check_range("aim", aim, 0.0, 1.0, high_open=True)
    schedule = REFD_SCHEDULE if schedule is None else schedule
    if schedule not in REFD_SCHEDULES:
        raise ValueError(f"schedule = {schedule!r} must be one of {list(REFD_SCHEDULES)}")
    if limits is None:
        schedule = "factor"
    kw = dict(tol=tol, unbalanced_tol=unbalanced_tol, block=block, max_strain_per_step=max_strain_per_step,
              progress=progress, **compression_kw)
    start = sim.nstep
    if friction_start_deg is not None:
        sim.set_params(**{sim.model.friction_param: float(friction_start_deg)})
    first = isotropic_compression(sim, target, method=method, max_steps=max_steps, **kw)
    if not first.converged:
        return compression_result(sim, False, start, limits, porosity)
    if measure.porosity(sim) < porosity:
        warnings.warn(f"compress_to_porosity: porosity {measure.porosity(sim):.4f} after compression at "
                      f"friction {sim.model.params[sim.model.friction_param]:.3g} deg is already below the target "
                      f"{porosity:.4f}; start from a higher friction_start_deg", stacklevel=2)
        return compression_result(sim, False, start, limits, porosity)
    phi = float(sim.model.params[sim.model.friction_param])
    floor = float(friction_floor_deg)
    if schedule == "secant":
        # porosity a settled packing may keep above the target: ID_tol in relative density
        e_t = porosity / (1.0 - porosity)
        e_hi = e_t + ID_tol * (limits.e_max - limits.e_min)
        stop_at = e_hi / (1.0 + e_hi)
        phi0 = float(limits.friction_min_deg)
        n0 = float(limits.e_min / (1.0 + limits.e_min))
        points = []  # settled (friction, porosity) states
    reached = False
    while sim.nstep - start < max_steps:
        n_now = measure.porosity(sim)
        if n_now <= (stop_at if schedule == "secant" else porosity):
            reached = True
            break
        if phi <= floor:
            # friction at its floor: give the packing time to finish contracting, then give up
            isotropic_compression(sim, target, method="servo", max_steps=max(0, max_steps - (sim.nstep - start)),
                                  **kw)
            reached = measure.porosity(sim) <= (stop_at if schedule == "secant" else porosity)
            if not reached:
                warnings.warn(f"compress_to_porosity: friction at its floor {floor:g} deg but porosity "
                              f"{measure.porosity(sim):.4f} > target {porosity:.4f}", stacklevel=2)
                return compression_result(sim, False, start, limits, porosity)
            break
        if schedule == "secant":
            points.append((phi, n_now))
            phi = max(_secant_friction(points, porosity, stop_at, phi0, n0, aim), floor)
            sim.set_params(**{sim.model.friction_param: phi})
            # the sliding a friction drop sets off takes a while to start: the packing can look
            # quasi-static for a check or two right after a small drop
            sim.run(steps_per_decrease)
            settled = isotropic_compression(sim, target, method="servo",
                                            max_steps=max(1, max_steps - (sim.nstep - start)), **kw)
            if not settled.converged:
                return compression_result(sim, False, start, limits, porosity)
        else:
            phi = phi * factor
            if phi < max(floor, 0.5) and floor == 0.0:
                phi = 0.0
            phi = max(phi, floor)
            sim.set_params(**{sim.model.friction_param: phi})
            sim.run(steps_per_decrease)
            if settle:
                # let the packing finish contracting at this friction before lowering it again
                # (stops when a block changes the porosity by less than settle_tol)
                for _ in range(int(max_settle_blocks)):
                    n_before = measure.porosity(sim)
                    if n_before <= porosity:
                        break
                    sim.run(steps_per_decrease)
                    if abs(n_before - measure.porosity(sim)) < settle_tol:
                        break
        if progress:
            progress({"step": sim.nstep, "p": measure.mean_stress(sim), "porosity": measure.porosity(sim),
                      "friction_deg": phi})
    if not reached:
        return compression_result(sim, False, start, limits, porosity)
    final = isotropic_compression(sim, target, method="servo", max_steps=max(1, max_steps - (sim.nstep - start)),
                                  **kw)
    return compression_result(sim, final.converged, start, limits, porosity)


def _secant_friction(points, target_n, stop_at, phi0, n0, aim) -> float:
    """Next friction [deg] of the secant schedule.

    points: the settled (friction [deg], porosity) states so far, the last one current; target_n,
    stop_at: the target porosity and the porosity the schedule may stop at; (phi0, n0): the
    densest packing (friction_min_deg, porosity at e_min); aim: fraction of the porosity gap to
    leave. In x = sqrt(friction - phi0) two straight lines give a friction for the aim porosity
    target_n + aim (n - target_n) (never closer than half-way to ``stop_at``): the chord from
    (phi0, n0) and the secant through the last two states; the larger friction of the two is
    taken (the chord errs on the safe side where the porosity-friction curve bends away from the
    frictionless packing, the secant where it flattens towards it), and never less than half the
    current friction, so a wrong line costs a drop, not the target. Below 0.5 deg the next step is
    phi0 itself.
    """
    phi, n = points[-1]
    x = math.sqrt(max(phi - phi0, 0.0))
    n_aim = max(target_n + aim * (n - target_n), 0.5 * (target_n + stop_at))
    xs = []
    if n > n0 and x > 0.0:
        xs.append(x * (n_aim - n0) / (n - n0))
    if len(points) >= 2:
        xp, np_ = math.sqrt(max(points[-2][0] - phi0, 0.0)), points[-2][1]
        if xp > x and np_ > n:
            xs.append(x - (n - n_aim) * (xp - x) / (np_ - n))
    step = phi0 + max(xs) ** 2 if xs else phi0
    nxt = max(step, phi0 + 0.5 * (phi - phi0))
    return phi0 if nxt - phi0 < 0.5 else nxt
