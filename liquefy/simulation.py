"""The Simulation object: owns particles, walls, contact law and contact history, and steps them.

Typical use::

    sim = Simulation(Particles.create(x, r), Walls.box(lo, hi), ContactModel(), damping=0.2)
    sim.run(10_000)
    measure.mean_stress(sim)

Engines run in the order YADE lists them: neighbour list (collider) -> contact laws (interaction
loop) -> walls and servo (controller) -> damped leapfrog (NewtonIntegrator); see ``engine.advance``.
"""
from __future__ import annotations

import contextlib
import contextvars
import math

import numba
import numpy as np

from . import compiling, effects, engine
from .errors import SimulationBlowUp, check_range
from .integrate import critical_timestep
from .laws import ContactModel
from .state import Particles
from .walls import Walls


class Simulation:
    """A DEM system of discs (2D) or spheres (3D) in a box of rigid walls.

    particles: :class:`Particles`; walls: :class:`Walls` (None: a box far around the particles
    with no contacts, i.e. free space); model: :class:`ContactModel`;
    damping: YADE local damping coefficient in [0, 1); dt: time step [s] (None: estimated by
    :meth:`estimate_timestep` with ``timestep_rule`` and ``timestep_safety``); gravity: (dim,) [m/s^2];
    skin: Verlet skin [m] (None: 0.2 x mean radius); overlap_limit: largest allowed
    overlap / min(R1, R2) before the run is declared blown up.
    timestep_rule: None (the rule of :func:`using_timestep_rule` if one is in force in this thread,
    else the class's ``default_timestep_rule``, "per_axis"), "per_axis" (the default, YADE's
    GlobalStiffnessTimeStepper: per-particle, per-axis diagonal stiffness, default safety 0.8) or
    "bound" (the rule before, and of every result cached before the option: the scalar sum of the
    normal stiffnesses on every axis, default safety 0.5; about 2.4x smaller steps); see
    :meth:`estimate_timestep`;
    timestep_safety: fraction of the critical step taken (None: the rule's default).
    """

    #: default safety factor of each time-step rule (YADE's timestepSafetyCoefficient is 0.8)
    TIMESTEP_SAFETY = {"per_axis": 0.8, "bound": 0.5}
    #: the rule of a Simulation made without ``timestep_rule`` (set it on the class to switch a whole
    #: run); README "time step" says why it is safe
    default_timestep_rule = "per_axis"
    #: the rule of every state and cached result made before the rule was an option
    LEGACY_TIMESTEP_RULE = "bound"

    parallel_min_particles = 10_000  #: below this many particles a run uses one thread
    #: how the sample was made (:class:`liquefy.sample.SampleInfo`: e0, porosity, ID), set by
    #: :func:`liquefy.sample.prepare_sample` / ``make_sample``; None for a Simulation made otherwise
    prepared = None

    def __init__(self, particles: Particles, walls: Walls | None = None, model: ContactModel | None = None,
                 damping: float = 0.2, dt: float | None = None, gravity=None, skin: float | None = None,
                 timestep_safety: float | None = None, overlap_limit: float = 1.0,
                 timestep_rule: str | None = None):
        self.particles = particles
        self.dim = particles.dim
        if walls is None:
            span = np.ptp(particles.positions, axis=0) + 10 * particles.radius.max() + 1.0
            centre = particles.positions.mean(axis=0)
            walls = Walls.box(centre - 10 * span, centre + 10 * span)
        if walls.dim != self.dim:
            raise ValueError(f"walls are {walls.dim}D but particles are {self.dim}D")
        self.walls = walls
        self.model = model if model is not None else ContactModel()
        self.damping = check_range("damping", damping, 0.0, 1.0, high_open=True)
        self.gravity = np.zeros(3)
        if gravity is not None:
            self.gravity[: self.dim] = np.asarray(gravity, dtype=np.float64)
        self.skin = float(skin) if skin is not None else 0.2 * float(np.mean(particles.radius))
        check_range("skin", self.skin, 0.0, np.inf, low_open=True)
        if timestep_rule is None:
            timestep_rule = resolved_timestep_rule()
        if timestep_rule not in self.TIMESTEP_SAFETY:
            raise ValueError(f"timestep_rule = {timestep_rule!r} must be one of {list(self.TIMESTEP_SAFETY)}")
        self.timestep_rule = timestep_rule
        if timestep_safety is None:
            timestep_safety = self.TIMESTEP_SAFETY[timestep_rule]
        self.timestep_safety = check_range("timestep_safety", timestep_safety, 0.0, 1.0, low_open=True)
        self.overlap_limit = check_range("overlap_limit", overlap_limit, 0.0, 2.0, low_open=True)
        n = particles.n
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))
        self._pos_ref = particles.pos.copy()
        self.pi = np.zeros(0, dtype=np.int32)
        self.pj = np.zeros(0, dtype=np.int32)
        self.istart = np.zeros(n + 1, dtype=np.int64)
        # self.history (M, H), the per-pair history with columns by model.history_layout(), is made
        # by the model setter above
        self.touch = np.zeros(0, dtype=np.int8)
        self.slide = np.zeros(0, dtype=np.int8)
        self.fnk = np.zeros(0)  # elastic normal force of each pair at the last step [N]
        # contact force of each pair at the last step, as the kernel applied it: Fntot (the normal
        # force of every slot, compression > 0) [N], then the tangential force on i (3) [N]
        self.fck = np.zeros((0, 4))
        self._must_rebuild = True
        self.time = 0.0
        self.nstep = 0
        self.rebuilds = 0
        self.dt = float(dt) if dt is not None else self.estimate_timestep()
        check_range("dt", self.dt, 0.0, np.inf, low_open=True, high_open=True)

    # ------------------------------------------------------------------ model
    @property
    def model(self) -> ContactModel:
        return self._model

    @model.setter
    def model(self, model: ContactModel):
        if not isinstance(model, ContactModel):
            raise TypeError(f"model must be a ContactModel, got {type(model).__name__}")
        old = getattr(self, "_model", None)
        self._lp, self._li = model.compile(self.particles.dim)
        self._model = model
        if old is None or old.names() != model.names():
            self.history = self._remap_history(old, model)

    def _remap_history(self, old: ContactModel | None, new: ContactModel) -> np.ndarray:
        """The history under the column layout of ``new``: kept for every slot whose sub-model
        stays, zero for the others (a new effect starts unloaded)."""
        hist = getattr(self, "history", np.zeros((0, 0)))
        layout = new.history_layout()
        out = np.zeros((hist.shape[0], sum(n for _, n in layout.values())))
        if old is not None and hist.size:
            before = old.history_layout()
            for slot, (h, n) in layout.items():
                if getattr(old, slot) == getattr(new, slot) and n:
                    h0 = before[slot][0]
                    out[:, h:h + n] = hist[:, h0:h0 + n]
        return out

    def kernels(self):
        """The compiled kernels of this model's effects (``engine.kernels(model)``): no branch for a
        sub-model the model does not use is compiled into the loops. Asked at every run call and every
        measurement, so the answer is kept while the model (immutable), the laws the process has run
        and the effect registry stay the same (looking it up again cost 1.2 s of the main job's 25 s)."""
        memo = getattr(self, "_kernel_memo", None)
        if (memo is not None and memo[0] is self._model
                and memo[1:3] == (len(engine.laws_seen()), effects.registry_version())):
            return memo[3]
        k = engine.kernels(self._model)   # first: it may add this law to the laws seen
        self._kernel_memo = (self._model, len(engine.laws_seen()), effects.registry_version(), k)
        return k

    def history_of(self, slot: str) -> np.ndarray:
        """(M, n) view of the history columns of the model's sub-model in ``slot`` (n = 0 if none)."""
        h, n = self.model.history_layout()[slot]
        return self.history[:, h:h + n]

    def _vector_history(self, slot: str, columns: int) -> np.ndarray:
        v = self.history_of(slot)
        return v[:, :columns] if v.shape[1] >= columns else np.zeros((self.history.shape[0], columns))

    @property
    def hs(self) -> np.ndarray:
        """(M, 3) tangential force on i of every pair [N] (history columns of the tangential slot)."""
        return self._vector_history("tangential", 3)

    @property
    def hr(self) -> np.ndarray:
        """(M, 3) rolling moment on j [N m] (zeros without a rolling effect)."""
        return self._vector_history("rolling", 3)

    @property
    def ht(self) -> np.ndarray:
        """(M,) twisting moment on j along the normal [N m] (zeros without a twisting effect)."""
        return self._vector_history("twisting", 1)[:, 0]

    @property
    def hb(self) -> np.ndarray:
        """(M,) bool: the pair is cemented (cohesion effect state; False without one)."""
        return self._vector_history("cohesion", 1)[:, 0] != 0.0

    def set_params(self, **params) -> None:
        """Change contact-law parameters in place (e.g. ``friction_deg=0``); history is kept."""
        d = self.model.to_dict()
        d["params"].update(params)
        self.model = ContactModel.from_dict(d)

    # ------------------------------------------------------------------ stepping
    def run(self, nsteps: int) -> None:
        """Advance ``nsteps`` time steps. Raises SimulationBlowUp on non-finite values or an
        overlap beyond ``overlap_limit``, naming the particle(s) and what to change."""
        nsteps = int(nsteps)
        if nsteps < 0:
            raise ValueError(f"nsteps = {nsteps} must be >= 0")
        if nsteps == 0:
            return
        p, w = self.particles, self.walls
        # small systems run on one thread: a parallel region costs more than it saves below
        # ~1e4 particles, and badly more when the cores are shared with other processes
        threads = numba.get_num_threads()
        if p.n < self.parallel_min_particles and threads > 1:
            numba.set_num_threads(1)
        try:
            res = self._advance(nsteps, p, w)
        finally:
            numba.set_num_threads(threads)
        self._finish(res)

    def _advance(self, nsteps, p, w):
        args = (nsteps, p.pos, p.vel, p.angvel, p.radius, p.mass, p.inertia, p.fixed, self.force, self.torque,
                self._pos_ref, self.pi, self.pj, self.istart, self.history,
                self.touch, self.slide, self.fnk, self.fck, w.pos, w.vel, w.mode, w.target, w.max_vel, w.shift,
                w.feed, w.force, w.stiffness, w.contacts, w.wall_damping, self.dim, self._lp, self._li, self.gravity,
                self.damping, self.dt, self.skin, self._must_rebuild, self.overlap_limit)
        threads = numba.get_num_threads()
        k = self.kernels()
        # two loops, so that a run on one thread never compiles the threaded one (engine.advance)
        loop, extra = (k.advance, ()) if threads == 1 else (k.advance_threads, (threads,))
        if not loop.overloads:
            # the first call compiles (or loads from the cache): zero steps, with the same argument
            # types, on a fresh frame stack (compiling.on_fresh_stack says why); nothing is changed
            compiling.on_fresh_stack(loop, 0, *args[1:], *extra)
        return loop(*args, *extra)

    def _finish(self, res):
        done, status, who, worst, rebuilds = res[:5]
        (self.pi, self.pj, self.istart, self.history, self.touch, self.slide, self.fnk, self.fck, rebuild) = res[5:]
        self._must_rebuild = bool(rebuild)  # the last step's verdict carries over to the next call
        self.rebuilds += rebuilds
        self.nstep += done
        self.time += done * self.dt
        if status == engine.BLOWUP_OVERLAP:
            i, j = int(self.pi[who]), int(self.pj[who])
            raise SimulationBlowUp(
                f"step {self.nstep}: particles {i} and {j} overlap by {worst:.3g} of the smaller radius "
                f"(limit {self.overlap_limit}); the time step dt = {self.dt:.3g} s is too large for the "
                f"contact stiffness or the loading is too fast: lower dt (timestep_safety) or the wall velocity")
        if status == engine.BLOWUP_NONFINITE:
            raise SimulationBlowUp(
                f"step {self.nstep}: particle {who} has a non-finite position or velocity; "
                f"the time step dt = {self.dt:.3g} s is unstable: lower dt (timestep_safety)")

    # ------------------------------------------------------------------ time step
    def estimate_timestep(self, rule: str | None = None) -> float:
        """timestep_safety x the critical step of the leapfrog scheme from the current contacts.

        rule: None (the Simulation's ``timestep_rule`` and ``timestep_safety``) or a rule name, taken
        with that rule's default safety.

        Both rules are YADE's GlobalStiffnessTimeStepper (``findTimeStepFromBody``):
        dt = safety sqrt(2) min over free particles of sqrt(m / max_a K_a) and sqrt(I / K_rot,a),
        the eigen-period of each particle on its own contact springs, with its neighbours held.

        ``per_axis`` (the default, safety 0.8 as YADE; README "time step"): ``computeStiffnesses``' diagonal
        stiffness per axis a, summed over the particle's contacts of normal n:
            K_a = sum kn n_a^2 + kt (1 - n_a^2),
            K_rot,a = sum kt r^2 (1 - n_a^2) + k_roll + k_twist
        (the rolling and twisting springs counted on every axis, a bound YADE leaves out).
        ``bound`` (the rule before, safety 0.5): every axis gets the whole sum of kn (and of
        kt r^2 + k_roll + k_twist); about 2.4x smaller than ``per_axis`` in a packing.
        The stiffnesses are the effects' own (``stiffness`` of the normal, tangential, rolling
        and twisting modules, by the registry); a wall contact adds the tangent stiffness of the
        normal law's ``wall_force`` along its axis (walls are frictionless). Either rule takes,
        particle by particle, at least the stiffness of 2*dim contacts along the axes with an equal
        grain (overlap 1 % of the radius for Hertz), so that a loose cloud still gets a step that
        stays stable once it is compressed; per axis that is 2 kn + 2 (dim - 1) kt and 4 kt r^2 + 2 dim k_rot
        ("bound": 2 dim kn and 2 dim (kt r^2 + k_rot)).
        A contact dashpot (the damping slot's ``damping_ratio`` hook, :mod:`liquefy.effects.viscous`) shortens
        the step by :func:`damped_step_factor`, sqrt(1 + zeta^2) - zeta: without it a strong dashpot
        (restitution 0.1, zeta 0.59) keeps a packing vibrating at an unbalanced-force ratio near 1 forever.
        Why sqrt(2): leapfrog is stable for dt < 2 / omega_max, and by Gershgorin omega_max^2 is at
        most twice the largest m^-1 K of one particle on its own springs, so sqrt(2 m / K) is a
        stable step; the safety factor covers the off-diagonal (xy) terms the per-axis rule drops.
        tests/test_engine_conservation.py checks energy at this step on a lattice (axis-aligned
        contacts, the worst case of the per-axis rule): stable up to 2x the per-axis step.
        """
        p = self.particles
        n = p.n
        dim = self.dim
        r = p.radius
        k = self.kernels()
        kn_self, kt_self, kr_self = k.contact_stiffness(self._lp, self._li, r, r, 0.01 * r)
        if rule is not None and rule not in self.TIMESTEP_SAFETY:
            raise ValueError(f"rule = {rule!r} must be one of {list(self.TIMESTEP_SAFETY)}")
        safety = self.timestep_safety if rule is None else self.TIMESTEP_SAFETY[rule]
        per_axis = (self.timestep_rule if rule is None else rule) == "per_axis"
        if per_axis:
            ksum = 2 * kn_self + 2 * (dim - 1) * kt_self
            # rotation about an axis: the 4 contacts off that axis turn it (a disc's z: all 4)
            rsum = 4 * kt_self * r**2 + 2 * dim * kr_self
        else:
            ksum = 2 * dim * kn_self
            rsum = 2 * dim * (kt_self * r**2 + kr_self)
        # the contacts' stiffness along each axis (per_axis) or in all (bound); walls are frictionless
        # grains of the normal law, so a wall contact adds its normal stiffness along its own axis
        kc = np.zeros((n, dim) if per_axis else n)
        krot = np.zeros((n, 3 if dim == 3 else 1) if per_axis else n)
        if self.touch.size and np.any(self.touch):
            mask = self.touch.astype(bool)
            i, j = self.pi[mask], self.pj[mask]
            dx = (p.pos[j] - p.pos[i])[:, :dim]
            d = np.linalg.norm(dx, axis=1)
            delta = np.maximum(r[i] + r[j] - d, 1e-6 * np.minimum(r[i], r[j]))
            kn, kt, kr = k.contact_stiffness(self._lp, self._li, r[i], r[j], delta)
            if per_axis:
                n2 = (dx / np.maximum(d, 1e-300)[:, None]) ** 2  # (C, dim) squared normal components
                kax = (kn - kt)[:, None] * n2 + kt[:, None]
                np.add.at(kc, i, kax)
                np.add.at(kc, j, kax)
                # rotation axes: only z turns a disc; a sphere turns about x, y, z
                m2 = 1.0 - (n2 if dim == 3 else np.zeros((n2.shape[0], 1)))
                np.add.at(krot, i, kt[:, None] * r[i, None] ** 2 * m2 + kr[:, None])
                np.add.at(krot, j, kt[:, None] * r[j, None] ** 2 * m2 + kr[:, None])
            else:
                np.add.at(kc, i, kn)
                np.add.at(kc, j, kn)
                np.add.at(krot, i, kt * r[i] ** 2 + kr)
                np.add.at(krot, j, kt * r[j] ** 2 + kr)
        ids, walls, dw = self.walls.overlaps(p.pos, r)
        if ids.size:
            kw = k.wall_forces(self._lp, self._li, dw, r[ids])[2]
            np.add.at(kc, (ids, walls // 2) if per_axis else ids, kw)
        if per_axis:
            kc, krot = kc.max(axis=1), krot.max(axis=1)
        ksum = np.maximum(ksum, kc)
        rsum = np.maximum(rsum, krot)
        free = ~p.fixed
        dtc = critical_timestep(p.mass[free], p.inertia[free], r[free], ksum[free], rsum[free])
        if not math.isfinite(dtc):
            raise ValueError("cannot estimate a time step: no free particle")
        return safety * math.sqrt(2.0) * dtc * damped_step_factor(self.model, dim)

    # ------------------------------------------------------------------ geometry changes
    def set_radii(self, radius) -> None:
        """Replace the radii (e.g. particle growth); masses follow, the neighbour list is rebuilt."""
        r = np.asarray(radius, dtype=np.float64)
        if r.shape != self.particles.radius.shape or not np.all(r > 0):
            raise ValueError("radius must have one positive entry per particle")
        self.particles.radius[:] = r
        self.particles.update_inertia()
        self._must_rebuild = True

    def set_skin(self, skin: float) -> None:
        """Set the Verlet skin [m] (> 0). A wider skin rebuilds the neighbour list before the next
        step (a list built with a thinner one does not cover the moves a wider one lets through); a
        thinner one keeps the list, which covers more than it needs until the next rebuild, so
        nothing that steps only when a rebuild is due (:meth:`bond_contacts`) takes an extra step.
        The results do not depend on the skin, only the cost does: a pair enters the list before it
        touches under any skin, and the forces are summed over the touching pairs in (i, j) order
        either way. A wider skin rebuilds less often and carries more pairs that are apart."""
        skin = check_range("skin", float(skin), 0.0, np.inf, low_open=True)
        if skin > self.skin:
            self._must_rebuild = True
        self.skin = skin

    def touching(self) -> np.ndarray:
        """(M,) bool mask of neighbour pairs in contact after the last step."""
        return self.touch.astype(bool)

    def bond_contacts(self) -> int:
        """Cement every current contact (a cohesion effect that forms bonds, e.g. cohesion = 'bond');
        returns the number of bonds made."""
        effect = effects.get("cohesion", self.model.cohesion)
        if not hasattr(effect.module, "form"):
            formers = [e.name for e in effects.registry()["cohesion"].values() if hasattr(e.module, "form")]
            raise ValueError(f"bond_contacts needs a cohesion effect that forms bonds ({formers}) in the model, "
                             f"got cohesion = {self.model.cohesion!r}")
        if self._must_rebuild or self.touch.size != self.pi.size:
            self.run(1)
        mask = self.touching()
        h, _ = self.model.history_layout()["cohesion"]
        column = self.history[mask, h]
        effect.module.form(column)
        self.history[mask, h] = column
        return int(mask.sum())


_RULE = contextvars.ContextVar("timestep_rule", default=None)


def resolved_timestep_rule(rule: str | None = None) -> str:
    """``rule``, or the rule a Simulation made now without one takes: that of the innermost
    :func:`using_timestep_rule` of this thread, else ``Simulation.default_timestep_rule``.
    Raises ValueError for an unknown rule name."""
    rule = rule if rule is not None else (_RULE.get() or Simulation.default_timestep_rule)
    if rule not in Simulation.TIMESTEP_SAFETY:
        raise ValueError(f"timestep_rule = {rule!r} must be one of {list(Simulation.TIMESTEP_SAFETY)}")
    return rule


@contextlib.contextmanager
def using_timestep_rule(rule: str | None):
    """Within the block, Simulations made without a ``timestep_rule`` (by sample preparation, a
    cloud) take ``rule`` (None: the default), in this thread only (a context variable, so jobs run
    side by side in threads do not see each other's rule)."""
    token = _RULE.set(resolved_timestep_rule(rule))
    try:
        yield
    finally:
        _RULE.reset(token)


def _damping_ratio_hook(model: ContactModel):
    """The ``damping_ratio(params, dim, names)`` of the model's damping sub-model, or None."""
    return getattr(effects.get("damping", model.damping).module, "damping_ratio", None)


def damped_step_factor(model: ContactModel, dim: int) -> float:
    """Factor [-] in (0, 1] on the critical step for the contact dashpot of ``model``: sqrt(1 + zeta^2) - zeta,
    zeta the damping ratio its damping sub-model declares (``damping_ratio(params, dim, names)``; 1 for
    none). The stability limit of the central-difference scheme for a damped oscillator, dt_crit =
    (2 / omega) (sqrt(1 + zeta^2) - zeta) (Belytschko, Liu & Moran 2000, Nonlinear Finite Elements for
    Continua and Structures, sec. 6.2; the form used by O'Sullivan & Bray 2004, Engineering
    Computations 21:278, for DEM; neither text was checked here for its exact equation number)."""
    hook = _damping_ratio_hook(model)
    if hook is None:
        return 1.0
    zeta = float(hook(model.params, dim, model.names()))
    return math.sqrt(1.0 + zeta * zeta) - zeta


def damped_step_inputs(model: dict) -> dict:
    """The dashpot's share of the time step as a cache key's inputs: {} for a model without a damping
    ratio (its results were made with the same step before the factor existed, so they stay found),
    {"damped_step": True} for one with (a result made before the factor ran at a longer step)."""
    return {"damped_step": True} if _damping_ratio_hook(ContactModel.from_dict(model)) is not None else {}


def timestep_rule_inputs(rule: str | None) -> dict:
    """The time-step rule as a cache key's inputs. rule: a rule name or None (the rule in force,
    :func:`resolved_timestep_rule`; the key then names the rule that will run, never "the default").
    {} for the rule every result cached before the rule was an option was made with
    (``LEGACY_TIMESTEP_RULE``, "bound", so those results stay found, and only when that rule is
    asked for), {"timestep_rule": rule} for any other (the default, "per_axis", included)."""
    rule = resolved_timestep_rule(rule)
    return {} if rule == Simulation.LEGACY_TIMESTEP_RULE else {"timestep_rule": rule}
