"""Sample preparation: isotropic compression, density control by friction, limit void ratios.

The report (section 3.1) prepares every sample by isotropic compression of a random cloud in a box
of rigid walls, with the contact friction during compression setting the density, and measures
the relative density against e_min / e_max found the same way. This module does all of it:

:func:`isotropic_compression`
    compress to a confining pressure by one of two methods, as in YADE's triaxial tutorial:

    ``servo``   the walls are stress-controlled (TriaxialStressController, internalCompaction=False);
                each wall moves by the servo of :mod:`liquefy.walls` until it carries the target.
    ``growth``  the walls stand still and the radii grow (internalCompaction=True). Each block the
                radii are multiplied by (1 + g) with
                    g = clip(gain (target - p) / S, -growth_rate, +growth_rate),
                where S = dp/dg is the stress response of an affine growth computed from the current
                contacts (linear law: S = p sum(k (R1 + R2)) / sum(k delta); Hertz: 1.5 times that;
                S is an upper bound, non-affine relaxation makes the real response softer, so the
                controller does not overshoot). A loose cloud (S ~ 0) grows at ``growth_rate`` per
                block; the growth slows by itself as the packing jams and the radii shrink again if
                p overshoots. When p is within ``tol`` of the target and the packing is quasi-static
                the walls switch to the servo at the same target, which only evens out the three
                axes (growth controls the mean stress, not each axis); it moves the walls by a
                fraction of a per cent of strain.

    Both end at the same criterion: every axis stress within ``tol`` of the target and YADE's
    unbalanced-force ratio below ``unbalanced_tol``. The walls end stress-controlled at the target.

Density control by friction
    Contact friction during compression sets the density: 0 deg gives the densest packing,
    high friction the loosest (the grains lock before they can rearrange). Pass the compaction
    law in ``sim.model`` (or :meth:`Simulation.set_params` ``friction_deg=...``) before compressing.

:func:`compress_to_porosity`
    reaches a target porosity by lowering the friction under the confining stress: the REFD method
    ("radius expansion with friction decrease") of YADE's triax tutorial
    (``examples/triax-tutorial/script-session1.py``: ``compFricDegree = 0.95 * compFricDegree;
    setContactFriction(radians(compFricDegree)); O.run(500, 1)`` while porosity > target), the
    ``factor`` schedule, or by default in a few settled drops to the friction the settled states
    so far point at (the ``secant`` schedule; :data:`REFD_SCHEDULE`).

:func:`limit_void_ratios`
    e_min by isotropic compression with friction 0 and e_max with a high friction (the report
    varies it from 0 to 60 deg; 60 deg by default), both from the same seeded cloud, at a given
    pressure (or a ladder of pressures, each reached by further compression of the same sample).
    :class:`VoidRatioLimits` gives ID = (e_max - e) / (e_max - e_min) (report Eq. 1) and its
    inverse; pass ``limits=`` to the compression functions and ID appears in every
    :class:`CompressionResult`.

Saving and reloading prepared samples is :func:`liquefy.io.save_state` / :func:`load_state`
(lossless: a reloaded sample continues bit for bit); :func:`liquefy.sample.prepare_sample` uses
that as a cache.

Protocols on the driver (:mod:`liquefy.driver`)
    :class:`IsotropicCompressionTest` (parameters :class:`IsotropicCompression`) is the
    compression; :func:`isotropic_compression` runs it without writing anything (a Ctrl-C
    propagates), as a preparation step, unless ``outdir`` is given. :class:`LimitVoidRatioStudy`
    (parameters :class:`LimitVoidRatios`) is the e_min / e_max study, one compression per block;
    :func:`limit_void_ratio_curve` runs it. Both are registered test kinds,
    ``isotropic_compression`` and ``limit_void_ratios`` (sections: [sample] :class:`CloudSample`,
    [model] the compaction law, [engine], [loading] the parameter class), so ``liquefy run`` runs
    them from a TOML config (:func:`run_compression_config`, :func:`run_limits_config`).

Units: SI (Pa, m). Void ratio e = V_voids / V_solid, porosity n = V_voids / V = e / (1 + e), with
V the volume enclosed by the walls.
"""
from __future__ import annotations

import contextlib
import json
import math
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from . import io, measure
from .driver import Outcome, Protocol, RunRecord, run_protocol
from .adapters import Condition, LoopAdapter
from .errors import RunFailed, check_range
from .laws import ContactModel
from .options import SOIL_STRESS, EngineSection, Options, option
from .protocols import ProtocolSpec, register
from .packing import cloud_porosity as _cloud_porosity, random_cloud
from .simulation import Simulation
from .state import Particles
from .walls import Walls


# ---------------------------------------------------------------------------------------- results
@dataclass
class VoidRatioLimits:
    """Limit void ratios of a sample type from isotropic compression (report section 3.1.1).

    e_min: void ratio after compression with friction ``friction_min_deg`` (0: densest) [-];
    e_max: after compression with friction ``friction_max_deg`` (loosest) [-];
    pressure: confining pressure of both [Pa]; n: number of particles; extra: free-form notes
    (seed, method, grading).
    """

    e_min: float
    e_max: float
    pressure: float
    n: int = 0
    friction_min_deg: float = 0.0
    friction_max_deg: float = 60.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.e_max > self.e_min:
            raise ValueError(f"e_max = {self.e_max} must exceed e_min = {self.e_min}")

    def relative_density(self, e):
        """ID = (e_max - e) / (e_max - e_min) [-] (report Eq. 1); arrays allowed."""
        return relative_density(e, self.e_min, self.e_max)

    def void_ratio(self, ID):
        """Void ratio of relative density ID: e = e_max - ID (e_max - e_min)."""
        return self.e_max - np.asarray(ID, dtype=float) * (self.e_max - self.e_min)

    def porosity(self, ID):
        """Porosity n = e / (1 + e) of relative density ID."""
        e = self.void_ratio(ID)
        return e / (1.0 + e)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "VoidRatioLimits":
        return cls(**d)

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=float))
        return path

    @classmethod
    def load(cls, path) -> "VoidRatioLimits":
        return cls.from_dict(json.loads(Path(path).read_text()))


def relative_density(e, e_min: float, e_max: float):
    """ID = (e_max - e) / (e_max - e_min) [-]; float for a scalar e."""
    if not e_max > e_min:
        raise ValueError(f"e_max = {e_max} must exceed e_min = {e_min}")
    out = (e_max - np.asarray(e, dtype=float)) / (e_max - e_min)
    return float(out) if out.ndim == 0 else out


@dataclass
class CompressionResult:
    """Outcome of a compression. converged: quasi-static at the target (and, for
    :func:`compress_to_porosity`, porosity at or below the target, or with the secant schedule
    within its ``ID_tol`` above it); steps: time steps used;
    p [Pa]; porosity, void_ratio [-]; coordination Z = 2C/N; unbalanced: YADE's ratio;
    friction_deg: contact friction at the end [deg]; ID: relative density (NaN without limits);
    target_porosity: the requested porosity (NaN if none); history: {column: (K,) array} of the
    compression (:data:`COMPRESSION_COLUMNS`; empty for the combined result of
    :func:`compress_to_porosity`); outdir: where the driver wrote it (None: nothing written).
    :meth:`plot` draws p against steps and e against p."""

    converged: bool
    steps: int
    p: float
    porosity: float
    void_ratio: float
    coordination: float
    unbalanced: float
    friction_deg: float = math.nan
    ID: float = math.nan
    target_porosity: float = math.nan
    history: dict = field(default_factory=dict, repr=False, compare=False)
    outdir: str | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("history")
        d.pop("outdir")
        return d

    def plot(self, path=None, title: str | None = None) -> Path:
        """p against time steps and e against p (:func:`liquefy.plots.compression_figure`) as a PNG
        at ``path`` (default ``OUTDIR/compression.png``); returns the path."""
        from .plots import compression_figure
        if not self.history:
            raise ValueError("this compression result has no history to plot (compress_to_porosity combines "
                             "several compressions)")
        if path is None:
            if self.outdir is None:
                raise ValueError("result.plot() needs a path: the compression wrote no output folder")
            path = Path(self.outdir) / "compression.png"
        return compression_figure(self.history, path, title=title or f"isotropic compression to "
                                  f"{self.p / 1e3:.4g} kPa")


# ---------------------------------------------------------------------------------------- helpers
def _servo_all(sim, target, max_strain_per_step):
    w = sim.walls
    lengths = w.lengths
    for k in range(2 * sim.dim):
        # cap each wall's speed at a strain per step of its own axis (YADE scales max_vel the same way)
        cap = max_strain_per_step * lengths[k // 2] / sim.dt
        w.set_stress(k, target, cap)


def quasi_static(sim, target, tol, unbalanced_tol) -> bool:
    """Every axis stress within ``tol`` of ``target`` [Pa] and unbalanced force < ``unbalanced_tol``."""
    s = measure.wall_stresses(sim)
    return bool(np.all(np.abs(s / target - 1.0) < tol) and measure.unbalanced_force(sim) < unbalanced_tol)


def _growth_response(sim) -> float:
    """dp/dg [Pa] of an affine radius growth R -> R (1 + g) from the current contacts (an upper bound)."""
    p = measure.mean_stress(sim)
    if p <= 0.0:
        return 0.0
    mask = sim.touching()
    if not np.any(mask):
        return 0.0
    r = sim.particles.radius
    i, j = sim.pi[mask], sim.pj[mask]
    x = sim.particles.pos
    d = np.linalg.norm(x[j] - x[i], axis=1)
    rs = r[i] + r[j]
    delta = rs - d
    ok = delta > 0
    if not np.any(ok):
        return 0.0
    # contact stiffness weights: linear kn ~ R1 R2/(R1+R2), Hertz tangent ~ sqrt(R* delta)
    rstar = r[i] * r[j] / rs
    if sim.model.normal == "linear":
        k, power = rstar, 1.0
    else:
        k, power = np.sqrt(rstar * np.maximum(delta, 0.0)), 1.5
    num = np.sum(k[ok] * rs[ok])
    den = np.sum(k[ok] * delta[ok])
    return power * p * num / den if den > 0 else 0.0


def _result(sim, ok, start, limits=None, target_porosity=math.nan):
    e = measure.void_ratio(sim)
    ID = limits.relative_density(e) if limits is not None else math.nan
    return CompressionResult(ok, sim.nstep - start, measure.mean_stress(sim), measure.porosity(sim), e,
                             measure.coordination(sim), measure.unbalanced_force(sim),
                             float(sim.model.params[sim.model.friction_param]), ID, target_porosity)


@contextlib.contextmanager
def scaled_masses(sim, radius_quantile: float):
    """Within the block, the particles smaller than the radius R_q at ``radius_quantile`` of the
    sample's radii are heavier: mass and moment of inertia times (R_q / R)^(dim - 1), so that each
    has the critical time step of a grain of radius R_q (the leapfrog step of a grain on its own
    springs goes as sqrt(m / k), with m ~ R^dim and the linear law's k ~ R); the time step is
    re-estimated on entry and on exit. 0 leaves the masses alone.

    Density scaling for quasi-static runs (the idea of YADE's ``NewtonIntegrator.densityScaling``
    with ``GlobalStiffnessTimeStepper.targetDt``; the exact form here, a factor from each grain's
    own radius, is ours): a static packing does not depend on the masses, only the way to it does,
    and with a wide grading the smallest grains set the step while the skeleton of the large ones
    sets how many steps the packing takes to come to rest. :class:`LimitVoidRatioStudy` can use it
    (``mass_scaling``) in the e_min compression, whose slow frictionless creep is the whole cost
    (8000 KFS spheres: half the CPU time); it is off by default because where the unbalanced-force
    test ends that creep moves with it (8000 spheres, three clouds: e_min -0.002 to +0.004; 1000
    spheres, 14 seeds: +0.001 +/- 0.002 against a spread of 0.006; benchmarks/limits_seeds.py).
    The states saved afterwards have the true masses. Not for tests: it changes the inertia of the grains. A
    growth of the radii (``method="growth"``) recomputes the true masses as it goes, so there it only
    scales what follows the growth."""
    q = check_range("radius_quantile", radius_quantile, 0.0, 1.0)
    if q == 0.0:
        yield
        return
    p = sim.particles
    f = np.maximum(1.0, (np.quantile(p.radius, q) / p.radius) ** (sim.dim - 1))
    p.mass *= f
    p.inertia *= f
    sim.dt = sim.estimate_timestep()
    try:
        yield
    finally:
        p.update_inertia()  # the true masses of the present radii (growth may have changed them)
        sim.dt = sim.estimate_timestep()


# ---------------------------------------------------------------------------------------- compression
@dataclass
class IsotropicCompression(Options):
    """Parameters of an isotropic compression (the ``[loading]`` section of
    ``kind = "isotropic_compression"``; the keywords of :func:`isotropic_compression`)."""

    section: ClassVar[str] = "loading"
    target: float = option(1e5, low=0.0, high=math.inf, low_open=True, high_open=True, unit="Pa",
                           plausible=SOIL_STRESS, doc="confining pressure")
    method: str = option("servo", choices=("servo", "growth"), doc="stress-controlled walls or radius growth")
    tol: float = option(0.01, low=0.0, high=1.0, low_open=True, doc="relative stress tolerance on every axis")
    unbalanced_tol: float = option(0.01, low=0.0, high=1.0, low_open=True, doc="YADE unbalanced-force ratio")
    max_steps: int = option(2_000_000, low=0, high=10**12, doc="give up after this many steps")
    block: int = option(200, low=1, high=10**9, doc="steps between checks")
    max_strain_per_step: float = option(2e-5, low=0.0, high=1.0, low_open=True,
                                        doc="servo speed cap as a fraction of the box length per step")
    growth_rate: float = option(2e-3, low=0.0, high=0.1, low_open=True,
                                doc="largest relative radius change per block (growth)")
    growth_gain: float = option(0.5, low=0.0, high=1.0, low_open=True,
                                doc="fraction of the stress error corrected per block (growth)")
    record_every: int = option(1, low=1, high=10**9, doc="blocks between history rows")


COMPRESSION_COLUMNS = ("step", "time", "phase", "p", "porosity", "e", "Z", "unbalanced")

#: Verlet skin of an isotropic compression, as a multiple of the mean radius (the simulation's own
#: skin, 0.2 x the mean radius by default, if it is wider), restored at the end. It changes no
#: result (:meth:`Simulation.set_skin`), only the cost: under compression, and in the creep of a
#: frictionless packing, the rattlers move fast and a thin skin rebuilds the neighbour list every
#: ~30 steps (8000 KFS spheres: 2400 rebuilds of 16 ms in the 69 000 steps of the e_min compression,
#: 98 s of CPU; 940 rebuilds and 78 s at 0.5; the same void ratio to the last bit). 2000 spheres,
#: frictionless and at 60 deg, were fastest at 0.8 of 0.2 / 0.5 / 0.8 / 1.2 (benchmarks/README.md,
#: "Fourth round: ... a wider skin under compression").
COMPRESSION_SKIN = 0.8


class IsotropicCompressionTest(Protocol):
    """Isotropic compression on the driver: phase 0 'growth' (walls still, radii grown by the
    affine-response controller), phase 1 'servo' (every wall on the servo at the target); stops
    'converged' when quasi-static, 'max_steps' otherwise (module docstring)."""

    kind = "isotropic_compression"
    columns = COMPRESSION_COLUMNS
    bar_unit = "block"
    stop_reasons = {"converged": "quasi-static at the target pressure",
                    "max_steps": "max_steps reached before a quasi-static state at the target"}

    def __init__(self, c: IsotropicCompression, callback=None, limits=None):
        self.c = c
        self.callback = callback
        self.limits = limits

    def _row(self, sim):
        return {"step": sim.nstep, "time": sim.time, "phase": 0 if self.phase == "growth" else 1,
                "p": measure.mean_stress(sim), "porosity": measure.porosity(sim), "e": measure.void_ratio(sim),
                "Z": measure.coordination(sim), "unbalanced": measure.unbalanced_force(sim)}

    def begin(self, sim) -> Outcome:
        c = self.c
        self.sim = sim
        self.start = sim.nstep
        self.own_skin = sim.skin
        sim.set_skin(max(sim.skin, COMPRESSION_SKIN * float(np.mean(sim.particles.radius))))
        self.blocks = 0
        self.checks = 0
        self.converged = False
        if c.method == "growth":
            for k in range(2 * sim.dim):
                sim.walls.set_velocity(k, 0.0)
            self.phase = "growth"
        else:
            self._to_servo(sim, estimate=False)
        info = {**asdict(c), "n": sim.particles.n, "dim": sim.dim, "model": sim.model.to_dict()}
        stop = "max_steps" if sim.nstep - self.start >= c.max_steps else None
        return Outcome(rows=[self._row(sim)], meta=info, stop=stop)

    def _to_servo(self, sim, estimate=True):
        if estimate:
            sim.dt = sim.estimate_timestep()
        _servo_all(sim, self.c.target, self.c.max_strain_per_step)
        self.phase = "servo"

    def next_block(self, sim) -> int:
        return self.c.block

    def after_block(self, sim, nsteps: int) -> Outcome:
        c = self.c
        out = Outcome()
        if self.phase == "growth":
            self.blocks += 1
            p = measure.mean_stress(sim)
            if self.callback:
                self.callback({"step": sim.nstep, "p": p, "porosity": measure.porosity(sim)})
            err = c.target - p
            if abs(err) < c.tol * c.target and measure.unbalanced_force(sim) < c.unbalanced_tol:
                self._to_servo(sim)
            else:
                s = _growth_response(sim)
                g = c.growth_gain * err / s if s > 0 else c.growth_rate
                g = min(max(g, -c.growth_rate), c.growth_rate)
                sim.set_radii(sim.particles.radius * (1.0 + g))
                if self.blocks % 20 == 0:
                    sim.dt = sim.estimate_timestep()
        else:
            self.checks += 1
            if self.checks % 20 == 0:
                sim.dt = sim.estimate_timestep()
                _servo_all(sim, c.target, c.max_strain_per_step)
            if self.callback:
                self.callback({"step": sim.nstep, "p": measure.mean_stress(sim), "porosity": measure.porosity(sim)})
            if quasi_static(sim, c.target, c.tol, c.unbalanced_tol):
                self.converged = True
                out.stop = "converged"
        if out.stop is None and sim.nstep - self.start >= c.max_steps:
            out.stop = "max_steps"
        if (self.blocks + self.checks) % c.record_every == 0 or out.stop:
            out.rows.append(self._row(sim))
            out.progress = self.blocks + self.checks
            out.status = f"p={out.rows[-1]['p'] / 1e3:.2f} kPa n={out.rows[-1]['porosity']:.4f}"
        return out

    def finish(self, sim, stopped: str) -> Outcome:
        sim.set_skin(self.own_skin)  # before the final state is saved
        return Outcome()

    def result(self, run: RunRecord) -> CompressionResult:
        res = _result(self.sim, self.converged, self.start, self.limits)
        res.history = run.history
        res.outdir = run.outdir
        return res


def isotropic_compression(sim, target: float, method: str = "servo", tol: float = 0.01,
                          unbalanced_tol: float = 0.01, max_steps: int = 2_000_000, block: int = 200,
                          max_strain_per_step: float = 2e-5, growth_rate: float = 2e-3,
                          progress=None, *, growth_gain: float = 0.5, limits: VoidRatioLimits | None = None,
                          outdir=None, record_every: int = 1, plot: bool = False,
                          overwrite: bool | None = None) -> CompressionResult:
    """Compress isotropically to ``target`` [Pa] (the walls end stress-controlled at the target).

    sim: a :class:`Simulation` (a cloud from :func:`cloud_simulation` or an already loaded sample);
    method: 'servo' (walls) or 'growth' (radius expansion, walls fixed; see the module docstring);
    tol: relative stress tolerance on every axis; unbalanced_tol: YADE's unbalanced-force ratio;
    max_steps: give up after this many steps (returns ``converged=False``); block: steps between
    checks; max_strain_per_step: servo velocity cap as a fraction of the box length per step;
    growth_rate: largest relative radius change per block (growth method);
    growth_gain: fraction of the stress error the growth corrects per block (of the affine estimate);
    progress: optional callable(dict) called every block with step, p, porosity;
    limits: optional :class:`VoidRatioLimits`, to report ID; outdir: if given, the driver writes
    the compression's history (one row every ``record_every`` blocks), meta.json and
    final_state.npz there (default: nothing written, as inside a sample preparation), and with
    ``plot`` ``compression.png`` (:meth:`CompressionResult.plot`); a folder holding another run's
    results is refused unless ``overwrite`` (which clears it).
    The time step is re-estimated from the contacts every 20 blocks as the sample densifies.
    The keywords are the fields of :class:`IsotropicCompression`; this runs
    :class:`IsotropicCompressionTest` on :func:`liquefy.driver.run_protocol` (a Ctrl-C propagates).
    """
    c = IsotropicCompression(target=target, method=method, tol=tol, unbalanced_tol=unbalanced_tol,
                             max_steps=max_steps, block=block, max_strain_per_step=max_strain_per_step,
                             growth_rate=growth_rate, growth_gain=growth_gain, record_every=record_every)
    if plot and outdir is None:
        raise ValueError("plot=True needs an outdir; without one call result.plot(path)")
    res = run_protocol(sim, IsotropicCompressionTest(c, progress, limits), outdir, interrupt="raise",
                       save_final_state=outdir is not None, overwrite=overwrite)
    if plot:
        res.plot()
    return res


#: default ``mass_scaling`` of :class:`LimitVoidRatios` (the radius quantile of :func:`scaled_masses`
#: in the e_min compressions; 0: true masses), and what :func:`limits_inputs` names
LIMITS_MASS_SCALING = 0.0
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


def limits_inputs(mass_scaling: float | None = None) -> dict:
    """What a cache key of e_min / e_max (and of a sample aimed by them) must hold about the method:
    ``{}`` for true masses (every result cached before the density scaling), else
    ``{"limits_mass_scaling": q}``. mass_scaling: None: the default of :class:`LimitVoidRatios`."""
    q = LIMITS_MASS_SCALING if mass_scaling is None else float(mass_scaling)
    return {"limits_mass_scaling": q} if q else {}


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
        return _result(sim, False, start, limits, porosity)
    if measure.porosity(sim) < porosity:
        warnings.warn(f"compress_to_porosity: porosity {measure.porosity(sim):.4f} after compression at "
                      f"friction {sim.model.params[sim.model.friction_param]:.3g} deg is already below the target "
                      f"{porosity:.4f}; start from a higher friction_start_deg", stacklevel=2)
        return _result(sim, False, start, limits, porosity)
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
                return _result(sim, False, start, limits, porosity)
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
                return _result(sim, False, start, limits, porosity)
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
        return _result(sim, False, start, limits, porosity)
    final = isotropic_compression(sim, target, method="servo", max_steps=max(1, max_steps - (sim.nstep - start)),
                                  **kw)
    return _result(sim, final.converged, start, limits, porosity)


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


# ---------------------------------------------------------------------------------------- samples
def cloud_simulation(radii, dim: int, seed: int, model: ContactModel | None = None, *, damping: float = 0.2,
                     density: float = 2660.0, gap: float = 0.05, aspect=None, for_growth: bool = False,
                     solid_fraction: float | None = None) -> Simulation:
    """A seeded random cloud of the given radii (N,) [m] in a box of rigid walls, ready to compress.

    model: contact law (default ``ContactModel()``); damping: YADE local damping; density [kg/m3];
    gap, aspect: see :func:`liquefy.packing.random_cloud`.
    for_growth: the growth method multiplies the radii by (solid fraction at the end / of the
    cloud)^(1/dim) in its fixed box (about 2.2 for spheres from :func:`random_cloud`); with
    ``for_growth`` the whole cloud (positions, radii, box) starts scaled down by the inverse of that
    factor, estimated with ``solid_fraction`` (default 0.62 for spheres, 0.82 for discs), so that
    the radii end within a few per cent of the requested sizes.
    The Verlet skin is 0.2 x the requested mean radius either way.
    """
    r0 = np.asarray(radii, dtype=float)
    x, r, lo, hi = random_cloud(r0, dim, seed=seed, gap=gap, aspect=aspect)
    if for_growth:
        phi_end = solid_fraction if solid_fraction is not None else (0.62 if dim == 3 else 0.82)
        check_range("solid_fraction", phi_end, 0.0, 1.0, low_open=True, high_open=True)
        phi_cloud = 1.0 - _cloud_porosity(r, lo, hi, dim)
        f = (phi_cloud / phi_end) ** (1.0 / dim)  # the same cloud, scaled down as a whole
        x, r, lo, hi = x * f, r * f, lo * f, hi * f
    return Simulation(Particles.create(x, r, density), Walls.box(lo, hi), model or ContactModel(), damping=damping,
                      skin=0.2 * float(r0.mean()))


def with_friction(model: ContactModel, friction_deg: float) -> ContactModel:
    """``model`` with its tangential law's friction angle (:attr:`ContactModel.friction_param`) at
    ``friction_deg`` [deg]."""
    d = model.to_dict()
    d["params"][model.friction_param] = float(friction_deg)
    return ContactModel.from_dict(d)


def compaction_model(model: ContactModel, friction_deg: float, rolling: bool = False) -> ContactModel:
    """The test law with friction ``friction_deg`` and (unless ``rolling``) no rolling resistance."""
    m = model if rolling or model.rolling == "none" else model.with_effect("rolling", "none")
    return with_friction(m, friction_deg)


@dataclass
class LimitVoidRatios(Options):
    """Parameters of the e_min / e_max study (the ``[loading]`` section of ``kind = "limit_void_ratios"``)."""

    section: ClassVar[str] = "loading"
    pressures: list = option(factory=lambda: [1e5], low=0.0, high=math.inf, low_open=True, high_open=True,
                             unit="Pa", plausible=SOIL_STRESS, doc="increasing confining pressures of the isotropic loading path")
    friction_min_deg: float = option(0.0, low=0.0, high=90.0, high_open=True, unit="deg", doc="e_min friction")
    friction_max_deg: float = option(60.0, low=0.0, high=90.0, high_open=True, unit="deg", doc="e_max friction")
    method: str = option("servo", choices=("servo", "growth"), doc="compression method to the first pressure")
    tol: float = option(0.01, low=0.0, high=1.0, low_open=True, doc="relative stress tolerance on every axis")
    unbalanced_tol: float = option(0.01, low=0.0, high=1.0, low_open=True, doc="YADE unbalanced-force ratio")
    max_steps: int = option(2_000_000, low=0, high=10**12, doc="most steps of one compression")
    mass_scaling: float = option(LIMITS_MASS_SCALING, low=0.0, high=1.0,
                                 doc="radius quantile below which grains are made heavier for a larger "
                                     "time step in the e_min compressions (0: true masses; scaled_masses)")
    seed: int | None = option(None, type=int, low=0, high=2**63 - 1,
                              doc="seed of the two clouds (None: [sample] seed)")

    def __post_init__(self):
        super().__post_init__()
        ps = [float(p) for p in self.pressures]
        if not ps or any(b <= a for a, b in zip(ps, ps[1:])):
            raise ValueError(f"[loading] pressures = {ps} must be a non-empty increasing list")
        self.pressures = ps


@dataclass
class CloudSample(Options):
    """The ``[sample]`` section of a compression study: a seeded cloud of the up-scaled KFS curve."""

    section: ClassVar[str] = "sample"
    dim: int = option(3, choices=(2, 3), doc="2: discs, 3: spheres")
    n: int = option(1000, low=2, high=10**8, doc="number of particles")
    seed: int = option(1, low=0, high=2**63 - 1, doc="seed of the random cloud (the same seed, the same sample)")
    scale: float = option(10.0, low=0.0, high=math.inf, low_open=True, high_open=True,
                          doc="up-scaling of the KFS sieve curve")
    by: str = option("mass", choices=("mass", "number"), doc="sieve curve by mass or by number")
    density: float = option(2660.0, low=0.0, high=math.inf, low_open=True, high_open=True, unit="kg/m3", doc="grain density")
    friction_deg: float | None = option(None, type=float, low=0.0, high=90.0, high_open=True, unit="deg",
                                        doc="compaction friction (isotropic_compression; None: the model's)")


LIMIT_COLUMNS = ("loose", "friction_deg", "pressure", "e", "porosity", "Z", "unbalanced", "steps", "converged")


class LimitVoidRatioStudy(Protocol):
    """The e_min / e_max study on the driver. Each block is one isotropic compression (run by
    :class:`IsotropicCompressionTest`): two samples from the same seeded cloud, one at the low
    friction (e_min, ``loose`` = 0), one at the high friction (e_max, ``loose`` = 1), each taken
    along the pressures in turn; one history row per compression. It makes its own samples
    (``run_protocol(None, ...)``)."""

    kind = "limit_void_ratios"
    columns = LIMIT_COLUMNS
    bar_unit = "compression"
    stop_reasons = {"done": "every compression of the study converged"}

    def __init__(self, radii, dim: int, c: LimitVoidRatios, *, seed: int = 1, model: ContactModel | None = None,
                 damping: float = 0.2, density: float = 2660.0, state_dir=None, progress=None,
                 branches=("emin", "emax"), **compression_kw):
        if not branches or any(b not in ("emin", "emax") for b in branches):
            raise ValueError(f"branches = {branches!r} must be a non-empty subset of ('emin', 'emax')")
        self.r = np.asarray(radii, dtype=float)
        self.dim, self.c, self.seed = dim, c, seed
        self.base = model or ContactModel()
        self.damping, self.density, self.state_dir = damping, density, state_dir
        self.callback = progress
        self.kw = {"tol": c.tol, "unbalanced_tol": c.unbalanced_tol, "max_steps": c.max_steps, **compression_kw}
        self.jobs = [(tag, phi, k, p) for tag, phi in (("emin", c.friction_min_deg), ("emax", c.friction_max_deg))
                     if tag in branches for k, p in enumerate(c.pressures)]
        self.bar_total = len(self.jobs)

    def begin(self, sim) -> Outcome:
        self.done = 0
        self.e = {"emin": [], "emax": []}
        self.steps = 0
        info = {**asdict(self.c), "n": int(self.r.size), "dim": self.dim, "seed": self.seed,
                "model": self.base.to_dict(), "damping": self.damping, "density": self.density}
        return Outcome(meta=info)

    def next_block(self, sim) -> int:
        tag, phi, k, p = self.jobs[self.done]
        c = self.c
        if k == 0:
            self.cur = cloud_simulation(self.r, self.dim, self.seed, with_friction(self.base, phi),
                                        damping=self.damping, density=self.density, for_growth=c.method == "growth")
        # only the frictionless (e_min) packing: its rest state does not depend on the masses; a
        # frictional packing locks in a state its dynamics choose (heavier small grains loosen e_max)
        with scaled_masses(self.cur, c.mass_scaling if tag == "emin" else 0.0):
            res = isotropic_compression(self.cur, p, method=c.method if k == 0 else "servo", progress=self.callback,
                                        **self.kw)
        if not res.converged:
            raise RuntimeError(f"limit_void_ratios: compression with friction {phi:g} deg to {p:g} Pa "
                               f"did not converge: {res}")
        self.e[tag].append(res.void_ratio)
        self.steps += res.steps
        if self.state_dir is not None:
            io.save_state(self.cur, Path(self.state_dir) / f"{tag}_{p:.0f}Pa.npz")
        self.row = {"loose": float(tag == "emax"), "friction_deg": float(phi), "pressure": p, "e": res.void_ratio,
                    "porosity": res.porosity, "Z": res.coordination, "unbalanced": res.unbalanced,
                    "steps": res.steps, "converged": float(res.converged)}
        return 0  # the compression ran its own steps

    def after_block(self, sim, nsteps: int) -> Outcome:
        self.done += 1
        row = self.row
        stop = "done" if self.done == len(self.jobs) else None
        return Outcome(rows=[row], stop=stop, progress=self.done,
                       status=f"{'e_max' if row['loose'] else 'e_min'} {row['pressure'] / 1e3:g} kPa: e = {row['e']:.4f}")

    def summary(self, wallclock_s: float) -> dict:
        return {"steps": self.steps, "limits": [lim.to_dict() for lim in self.limits()]}

    def limits(self) -> list:
        c = self.c
        extra = {"seed": self.seed, "method": c.method, "dim": self.dim, "d_mean": float(2 * self.r.mean())}
        if c.mass_scaling:
            extra["mass_scaling"] = c.mass_scaling
        ps = c.pressures[:min(len(self.e["emin"]), len(self.e["emax"]))]
        return [VoidRatioLimits(self.e["emin"][k], self.e["emax"][k], p, int(self.r.size), float(c.friction_min_deg),
                                float(c.friction_max_deg), dict(extra)) for k, p in enumerate(ps)]

    def result(self, run: RunRecord) -> "LimitVoidRatioResult":
        return LimitVoidRatioResult(self.limits(), run.history, run.stopped_because, run.wallclock_s, run.outdir)


@dataclass
class LimitVoidRatioResult:
    """Outcome of the study: limits (one :class:`VoidRatioLimits` per pressure), history
    {column: (K,) array} (one row per compression), stopped_because, wallclock_s [s], outdir."""

    limits: list
    history: dict = field(repr=False, default_factory=dict)
    stopped_because: str = ""
    wallclock_s: float = math.nan
    outdir: str | None = None

    def plot(self, path=None, title: str | None = None) -> Path:
        """e_min and e_max against the pressure (:func:`liquefy.plots.limits_figure`) as a PNG at
        ``path`` (default ``OUTDIR/limits.png``); returns the path."""
        from .plots import limits_figure
        if path is None:
            if self.outdir is None:
                raise ValueError("result.plot() needs a path: the study wrote no output folder (outdir=None)")
            path = Path(self.outdir) / "limits.png"
        return limits_figure(self.limits, path, title=title or "limit void ratios")


def limit_void_ratio_curve(radii, dim: int, pressures, *, seed: int = 1, model: ContactModel | None = None,
                           friction_min_deg: float = 0.0, friction_max_deg: float = 60.0,
                           method: str = "servo", damping: float = 0.2, density: float = 2660.0,
                           state_dir=None, progress=None, outdir=None, plot: bool = False,
                           overwrite: bool | None = None, **compression_kw) -> list[VoidRatioLimits]:
    """e_min and e_max at each pressure of the increasing sequence ``pressures`` [Pa] (numbers, or
    strings with their unit: ``["50 kPa", "100 kPa"]``).

    Two samples are made from the same seeded cloud of ``radii``: one compressed with friction
    ``friction_min_deg`` (e_min), one with ``friction_max_deg`` (e_max), both with ``method`` to
    the first pressure and then by servo to each next one (an isotropic loading path), stopping at
    a quasi-static state each time. model: the compaction law apart from the friction (default
    linear + Coulomb, E_c 5e8 Pa, nu_c 0.1: the report's); state_dir: if given, each state is saved
    there as ``emin_<p>Pa.npz`` / ``emax_<p>Pa.npz`` (reload with :func:`liquefy.io.load_state`);
    outdir: if given, the study's history (one row per compression) and meta.json go there, and
    with ``plot`` ``limits.png`` (:meth:`LimitVoidRatioResult.plot`); a folder holding another
    run's results is refused unless ``overwrite`` (which clears it).
    Runs :class:`LimitVoidRatioStudy` on the driver. Raises RuntimeError if a compression does not
    converge.
    """
    c = _limits_options(pressures, friction_min_deg, friction_max_deg, method, compression_kw)
    study = LimitVoidRatioStudy(radii, dim, c, seed=seed, model=model, damping=damping, density=density,
                                state_dir=state_dir, progress=progress, **compression_kw)
    if plot and outdir is None:
        raise ValueError("plot=True needs an outdir; without one call liquefy.plots.limits_figure(limits, path)")
    result = run_protocol(None, study, outdir, interrupt="raise", overwrite=overwrite)
    if plot:
        result.plot()
    return result.limits


def _limits_options(pressures, friction_min_deg, friction_max_deg, method, compression_kw) -> LimitVoidRatios:
    """The study's options from the keywords of :func:`limit_void_ratio_curve` (its own taken out of
    ``compression_kw``, the rest left for the compressions)."""
    return LimitVoidRatios(pressures=list(np.atleast_1d(pressures).tolist()), friction_min_deg=friction_min_deg,
                           friction_max_deg=friction_max_deg, method=method,
                           **{k: compression_kw.pop(k) for k in ("tol", "unbalanced_tol", "max_steps", "mass_scaling")
                              if k in compression_kw})


def limit_void_ratio_branch(radii, dim: int, pressures, branch: str, *, seed: int = 1,
                            model: ContactModel | None = None, friction_min_deg: float = 0.0,
                            friction_max_deg: float = 60.0, method: str = "servo", damping: float = 0.2,
                            density: float = 2660.0, state_dir=None, **compression_kw) -> list[float]:
    """One half of :func:`limit_void_ratio_curve`, so that the two can run in two processes: the void
    ratios [-] at each pressure of the e_min (``branch="emin"``, friction ``friction_min_deg``) or
    the e_max sample (``"emax"``), the same numbers bit for bit as the curve's (the same cloud and
    compressions). Keywords as :func:`limit_void_ratio_curve`; combine the two halves with
    :class:`VoidRatioLimits` (e_min, e_max, pressure, ...)."""
    c = _limits_options(pressures, friction_min_deg, friction_max_deg, method, compression_kw)
    study = LimitVoidRatioStudy(radii, dim, c, seed=seed, model=model, damping=damping, density=density,
                                state_dir=state_dir, branches=(branch,), **compression_kw)
    run_protocol(None, study, None, interrupt="raise")
    return list(study.e[branch])


def limit_void_ratios(radii, dim: int, pressure: float, **kw) -> VoidRatioLimits:
    """e_min (friction 0) and e_max (friction 60 deg by default) at ``pressure`` [Pa]: see
    :func:`limit_void_ratio_curve` for the keywords."""
    return limit_void_ratio_curve(radii, dim, [pressure], **kw)[0]


# ---------------------------------------------------------------------------------------- TOML runners
def _cloud(sec, model):
    from .gsd import KFS, sample_radii

    s = sec["sample"]
    return sample_radii(KFS, s.n, s.seed, scale=s.scale, by=s.by, dim=s.dim), model


def _engine(eng):
    if eng.threads is not None:
        import numba
        numba.set_num_threads(eng.threads)


def run_compression_config(cfg: dict, outdir, sec: dict) -> CompressionResult:
    """``kind = "isotropic_compression"``: a seeded KFS cloud ([sample]: :class:`CloudSample`)
    compressed by [loading] (:class:`IsotropicCompression`) with the [model] law (its friction
    replaced by ``[sample] friction_deg`` if given); writes history.csv (one row per block),
    meta.json and final_state.npz (the compressed sample, :func:`liquefy.io.load_state`)."""
    s, eng, ld = sec["sample"], sec["engine"], sec["loading"]
    _engine(eng)
    model = sec["law"]
    if s.friction_deg is not None:
        model = with_friction(model, s.friction_deg)
    r, model = _cloud(sec, model)
    sim = cloud_simulation(r, s.dim, s.seed, model, damping=eng.damping, density=s.density,
                           for_growth=ld.method == "growth")
    print(f"compressing {s.n} {'spheres' if s.dim == 3 else 'discs'} to {ld.target / 1e3:g} kPa "
          f"({ld.method}, friction {model.params[model.friction_param]:g} deg) ...", flush=True)
    res = run_protocol(sim, IsotropicCompressionTest(ld), Path(outdir), progress=True, meta={"config": cfg},
                       save_final_state=True)
    png = res.plot(Path(outdir) / "compression.png", title=sec["test"].title)
    print(f"{'converged' if res.converged else 'NOT converged'} after {res.steps} steps: p = {res.p / 1e3:.2f} kPa, "
          f"e = {res.void_ratio:.4f}, porosity = {res.porosity:.4f}, Z = {res.coordination:.2f}; "
          f"state {Path(outdir) / 'final_state.npz'}, plot {png}")
    return res


def run_limits_config(cfg: dict, outdir, sec: dict) -> list[VoidRatioLimits]:
    """``kind = "limit_void_ratios"``: e_min / e_max of a seeded KFS cloud ([sample]:
    :class:`CloudSample`) at each of [loading] pressures (:class:`LimitVoidRatios`), with the
    [model] law as the compaction law (default linear + Coulomb); writes history.csv (one row per
    compression), meta.json, limits.json and the states (``states/emin_<p>Pa.npz``...)."""
    s, eng, ld = sec["sample"], sec["engine"], sec["loading"]
    _engine(eng)
    r, model = _cloud(sec, sec["law"])
    outdir = Path(outdir)
    study = LimitVoidRatioStudy(r, s.dim, ld, seed=ld.seed if ld.seed is not None else s.seed, model=model,
                                damping=eng.damping, density=s.density, state_dir=outdir / "states")
    result = run_protocol(None, study, outdir, progress=True, meta={"config": cfg})
    lims = result.limits
    (outdir / "limits.json").write_text(json.dumps([lim.to_dict() for lim in lims], indent=2, default=float))
    png = result.plot(outdir / "limits.png", title=sec["test"].title) if lims else None
    for lim in lims:
        print(f"{lim.pressure / 1e3:g} kPa: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}")
    print(f"limits {outdir / 'limits.json'}, history {outdir / 'history.csv'}" + (f", plot {png}" if png else ""))
    return lims


def _compression_sample(sim, loading: IsotropicCompression, outdir=None, progress: bool = False):
    return run_protocol(sim, IsotropicCompressionTest(loading), outdir, progress=progress,
                        save_final_state=outdir is not None)


def _limits_sample(sim, loading: LimitVoidRatios, outdir=None, progress: bool = False):
    """The study on the grains of ``sim``: its radii, dimension, contact law (the compaction law),
    damping and density; the two clouds are made from ``loading.seed`` (None: 1)."""
    study = LimitVoidRatioStudy(sim.particles.radius.copy(), sim.dim, loading,
                                seed=loading.seed if loading.seed is not None else 1, model=sim.model,
                                damping=sim.damping, density=sim.particles.density)
    return run_protocol(None, study, outdir, progress=progress)



# ------------------------------------------------------------------------------------ the loop's adapter
class CompressionAdapter(LoopAdapter):
    """The calibration loop's view of an isotropic compression test: the volumetric strain at a few
    pressures (the measured curve p [Pa], volumetric_strain [-] from the consolidation stress
    sigma3; the model is loaded in stages to the same pressures, in equilibrium at each). The
    dimension is the test's ``dim`` condition (default 3)."""

    dim = None
    columns = ("p", "volumetric_strain")
    conditions = {"dim": Condition("-", low=2, high=3, closed=True, doc="sample dimension (2 or 3)")}
    x_column, x_label, x_scale, x_limit_key = "p", "p={}kPa", 1e-3, None
    record_column = None   # one row per stage
    curve_columns = ("volumetric_strain",)
    axes = (("p", "volumetric_strain", "p [kPa]", "volumetric strain [%] (contraction +)", 1e-3, 100.0),)
    loading_keys = ()

    def loading(self, model_loading, curve, grids):
        grid = [float(p) for p in grids["volumetric_strain"]]
        # the servo holds each stage within its 1 % tolerance, so the model's last stress may sit
        # just below the last grid point: one stage beyond it keeps that point inside the curve
        return {"pressures": grid + [1.02 * grid[-1]]}

    def run(self, spec, sim, conditions, loading, stress, seed):
        v0 = sim.walls.volume()
        ps, evs = [stress], [0.0]
        for p in loading["pressures"]:
            sim.dt = sim.estimate_timestep()   # Hertz contacts stiffen with the pressure
            res = isotropic_compression(sim, float(p))
            if not res.converged:
                raise RunFailed(f"isotropic compression to {p:g} Pa did not converge (seed {seed}): {res}")
            ps.append(measure.mean_stress(sim))
            evs.append(float((v0 - sim.walls.volume()) / v0))
        return {"p": ps, "volumetric_strain": evs}


COMPRESSION_SPEC = register(ProtocolSpec(
    kind="isotropic_compression", config_class=IsotropicCompression, run_config=run_compression_config,
    run_sample=_compression_sample, features=COMPRESSION_COLUMNS,
    sections={"sample": CloudSample, "engine": EngineSection, "loading": IsotropicCompression},
    adapter=CompressionAdapter(), description="isotropic compression of a cloud to a confining pressure (servo walls or radius growth)"))
LIMITS_SPEC = register(ProtocolSpec(
    kind="limit_void_ratios", config_class=LimitVoidRatios, run_config=run_limits_config,
    run_sample=_limits_sample, features=LIMIT_COLUMNS,
    sections={"sample": CloudSample, "engine": EngineSection, "loading": LimitVoidRatios},
    description="e_min / e_max by isotropic compression at low and high friction along a pressure path"))
