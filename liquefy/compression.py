"""Isotropic compression of a seeded cloud in a box of rigid walls (report section 3.1).

The report prepares every sample by isotropic compression of a random cloud, with the contact
friction during compression setting the density (0 deg gives the densest packing, high friction
the loosest: the grains lock before they can rearrange; pass the compaction law in ``sim.model``,
:func:`compaction_model` / :func:`with_friction`, before compressing).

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

Saving and reloading prepared samples is :func:`liquefy.io.save_state` / :func:`load_state`
(lossless: a reloaded sample continues bit for bit); :func:`liquefy.sample.prepare_sample` uses
that as a cache. Density control by friction is :mod:`liquefy.refd`, the limit void ratios
:mod:`liquefy.limits`.

On the driver (:mod:`liquefy.driver`), :class:`IsotropicCompressionTest` (parameters
:class:`IsotropicCompression`) is the compression; :func:`isotropic_compression` runs it without
writing anything (a Ctrl-C propagates), as a preparation step, unless ``outdir`` is given. It is
the registered test kind ``isotropic_compression`` (sections: [sample] :class:`CloudSample`,
[model] the compaction law, [engine], [loading] :class:`IsotropicCompression`), so ``liquefy run``
runs it from a TOML config (:func:`run_compression_config`), and the loop compares it with
measured compression curves (:class:`CompressionAdapter`).

Units: SI (Pa, m). Void ratio e = V_voids / V_solid, porosity n = V_voids / V = e / (1 + e), with
V the volume enclosed by the walls.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from . import measure
from .adapters import Condition, LoopAdapter
from .driver import Outcome, Protocol, RunRecord, run_protocol
from .errors import RunFailed, check_range
from .laws import ContactModel
from .options import SOIL_STRESS, EngineSection, Options, option
from .packing import cloud_porosity as _cloud_porosity, random_cloud
from .protocols import ProtocolSpec, register
from .simulation import Simulation
from .state import Particles
from .void_ratio import VoidRatioLimits
from .walls import Walls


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


def compression_result(sim, ok, start, limits=None, target_porosity=math.nan) -> CompressionResult:
    """The :class:`CompressionResult` of ``sim`` now: ``ok`` its convergence, ``start`` the step it began at."""
    e = measure.void_ratio(sim)
    ID = limits.relative_density(e) if limits is not None else math.nan
    return CompressionResult(ok, sim.nstep - start, measure.mean_stress(sim), measure.porosity(sim), e,
                             measure.coordination(sim), measure.unbalanced_force(sim),
                             float(sim.model.params[sim.model.friction_param]), ID, target_porosity)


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
        res = compression_result(self.sim, self.converged, self.start, self.limits)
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

    def radii(self):
        """The seeded radii (n,) [m] of the up-scaled KFS curve (:func:`liquefy.gsd.sample_radii`)."""
        from .gsd import KFS, sample_radii
        return sample_radii(KFS, self.n, self.seed, scale=self.scale, by=self.by, dim=self.dim)


def run_compression_config(cfg: dict, outdir, sec: dict) -> CompressionResult:
    """``kind = "isotropic_compression"``: a seeded KFS cloud ([sample]: :class:`CloudSample`)
    compressed by [loading] (:class:`IsotropicCompression`) with the [model] law (its friction
    replaced by ``[sample] friction_deg`` if given); writes history.csv (one row per block),
    meta.json and final_state.npz (the compressed sample, :func:`liquefy.io.load_state`)."""
    s, eng, ld = sec["sample"], sec["engine"], sec["loading"]
    eng.apply_threads()
    model = sec["law"]
    if s.friction_deg is not None:
        model = with_friction(model, s.friction_deg)
    sim = cloud_simulation(s.radii(), s.dim, s.seed, model, damping=eng.damping, density=s.density,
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


def _compression_sample(sim, loading: IsotropicCompression, outdir=None, progress: bool = False):
    return run_protocol(sim, IsotropicCompressionTest(loading), outdir, progress=progress,
                        save_final_state=outdir is not None)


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
