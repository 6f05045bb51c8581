"""Limit void ratios e_min / e_max by isotropic compression (report section 3.1.1).

:func:`limit_void_ratios` finds e_min by isotropic compression with friction 0 and e_max with a
high friction (the report varies it from 0 to 60 deg; 60 deg by default), both from the same seeded
cloud, at a given pressure; :func:`limit_void_ratio_curve` does it along a ladder of pressures,
each reached by further compression of the same two samples, and :func:`limit_void_ratio_branch`
one of the two halves (so that they can run in two processes). The result is one
:class:`liquefy.void_ratio.VoidRatioLimits` per pressure.

On the driver, :class:`LimitVoidRatioStudy` (parameters :class:`LimitVoidRatios`) runs one
compression per block; it is the registered test kind ``limit_void_ratios`` (sections: [sample]
:class:`liquefy.compression.CloudSample`, [model] the compaction law, [engine], [loading]
:class:`LimitVoidRatios`), so ``liquefy run`` runs it from a TOML config (:func:`run_limits_config`).

Units: SI (Pa, m); void ratio e = V_voids / V_solid [-].
"""
from __future__ import annotations

import contextlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from . import io
from .compression import CloudSample, cloud_simulation, isotropic_compression, with_friction
from .driver import Outcome, Protocol, RunRecord, run_protocol
from .errors import check_range
from .laws import ContactModel
from .options import SOIL_STRESS, EngineSection, Options, option
from .protocols import ProtocolSpec, register
from .void_ratio import VoidRatioLimits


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


#: default ``mass_scaling`` of :class:`LimitVoidRatios` (the radius quantile of :func:`scaled_masses`
#: in the e_min compressions; 0: true masses), and what :func:`limits_inputs` names
LIMITS_MASS_SCALING = 0.0


def limits_inputs(mass_scaling: float | None = None) -> dict:
    """What a cache key of e_min / e_max (and of a sample aimed by them) must hold about the method:
    ``{}`` for true masses (every result cached before the density scaling), else
    ``{"limits_mass_scaling": q}``. mass_scaling: None: the default of :class:`LimitVoidRatios`."""
    q = LIMITS_MASS_SCALING if mass_scaling is None else float(mass_scaling)
    return {"limits_mass_scaling": q} if q else {}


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


def run_limits_config(cfg: dict, outdir, sec: dict) -> list[VoidRatioLimits]:
    """``kind = "limit_void_ratios"``: e_min / e_max of a seeded KFS cloud ([sample]:
    :class:`CloudSample`) at each of [loading] pressures (:class:`LimitVoidRatios`), with the
    [model] law as the compaction law (default linear + Coulomb); writes history.csv (one row per
    compression), meta.json, limits.json and the states (``states/emin_<p>Pa.npz``...)."""
    s, eng, ld = sec["sample"], sec["engine"], sec["loading"]
    eng.apply_threads()
    outdir = Path(outdir)
    study = LimitVoidRatioStudy(s.radii(), s.dim, ld, seed=ld.seed if ld.seed is not None else s.seed, model=sec["law"],
                                damping=eng.damping, density=s.density, state_dir=outdir / "states")
    result = run_protocol(None, study, outdir, progress=True, meta={"config": cfg})
    lims = result.limits
    (outdir / "limits.json").write_text(json.dumps([lim.to_dict() for lim in lims], indent=2, default=float))
    png = result.plot(outdir / "limits.png", title=sec["test"].title) if lims else None
    for lim in lims:
        print(f"{lim.pressure / 1e3:g} kPa: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}")
    print(f"limits {outdir / 'limits.json'}, history {outdir / 'history.csv'}" + (f", plot {png}" if png else ""))
    return lims


def _limits_sample(sim, loading: LimitVoidRatios, outdir=None, progress: bool = False):
    """The study on the grains of ``sim``: its radii, dimension, contact law (the compaction law),
    damping and density; the two clouds are made from ``loading.seed`` (None: 1)."""
    study = LimitVoidRatioStudy(sim.particles.radius.copy(), sim.dim, loading,
                                seed=loading.seed if loading.seed is not None else 1, model=sim.model,
                                damping=sim.damping, density=sim.particles.density)
    return run_protocol(None, study, outdir, progress=progress)


LIMITS_SPEC = register(ProtocolSpec(
    kind="limit_void_ratios", config_class=LimitVoidRatios, run_config=run_limits_config,
    run_sample=_limits_sample, features=LIMIT_COLUMNS,
    sections={"sample": CloudSample, "engine": EngineSection, "loading": LimitVoidRatios},
    description="e_min / e_max by isotropic compression at low and high friction along a pressure path"))
