"""Oedometric (one-dimensional) compression of spheres (kind ``oedometer``).

The sample is held laterally by rigid walls that do not move (zero lateral strain, as the steel
ring of a laboratory oedometer) and compressed axially at a constant true strain rate from the
isotropic stress ``sigma0`` it was consolidated to, until the axial wall stress reaches
``max_stress`` (or the axial strain ``max_strain``). It is the test kind written as the tutorial of
``docs/test_kinds.md``: one module, registered by one entry-point line in pyproject.toml, with its
protocol for ``liquefy run`` and its adapter for the calibration loop (compared with the KFS
oedometer files ``OEk.dat``: sigma1, eps1, e).

Protocol (:class:`OedometerTest`, entry point :func:`oedometer`)
    Consolidation to sigma0 (unless the sample is there within 1 %); the time step, the box and
    the strain rate from the inertial number I = rate d50 sqrt(rho / sigma0) (:mod:`liquefy.inertial`),
    or ``strain_rate`` [1/s]; the two walls normal to the loading axis (z) then move symmetrically at
    the rate, the lateral walls stay where they are. One history row every ``record_every`` of axial
    strain; the test stops at the first block whose axial wall stress is at least ``max_stress``.

History columns
    step, time [s]; eps_a = (H0 - H)/H0 [-] (compression positive); eps_v [-] (= eps_a: no lateral
    strain); s_a, s_lat1, s_lat2: wall stresses [Pa]; q = s_a - mean(s_lat) [Pa]; p = mean wall
    stress [Pa]; K0 = mean(s_lat) / s_a [-] (the coefficient of earth pressure at rest); e: void
    ratio [-]; Z = 2C/N; Zm: mechanical coordination (walls not counted); unbalanced: YADE's
    unbalanced-force ratio; I: inertial number at the current p; rate [1/s].

TOML runner (:func:`run_oedometer_config`, ``liquefy run CONFIG.toml`` with ``[test] kind =
"oedometer"``): [sample] as the drained test (:class:`src3d.triaxial.TriaxialSample`), prepared at
sigma0; [model]; [engine]; [loading] :class:`Oedometer`; [compare] lab = the name of a KFS
oedometer test (e.g. "OE11"): its loading branch is overlaid. Outputs: history.csv, meta.json,
snapshots/, final_state.npz, oedometer.png (axial strain and void ratio against the axial stress,
log scale).

Sign convention (soil mechanics): compression and contraction positive.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from liquefy import features, measure
from liquefy.adapters import LoopAdapter, pick, thin
from liquefy.driver import Outcome, RunRecord, run_protocol
from liquefy.options import SOIL_STRESS, EngineSection, Options, option
from liquefy.protocols import ProtocolSpec, register

from .triaxial import (CompareSection, ShearResult, ShearTest, TriaxialSample, history_column, sample_of_config,
                       shear_row)

COLUMNS = ("step", "time", "eps_a", "eps_v", "s_a", "s_lat1", "s_lat2", "q", "p", "K0", "e", "Z", "Zm",
           "unbalanced", "I", "rate")
_POS = dict(low=0.0, high=math.inf, low_open=True, high_open=True)


@dataclass
class Oedometer(Options):
    """Parameters of the oedometric compression test: the ``[loading]`` section."""

    section: ClassVar[str] = "loading"
    sigma0: float = option(10e3, **_POS, unit="Pa", plausible=SOIL_STRESS,
                           doc="isotropic stress the sample is consolidated to before the axial loading")
    max_stress: float = option(400e3, **_POS, unit="Pa", plausible=SOIL_STRESS,
                               doc="axial stress at which the test stops")
    max_strain: float = option(0.2, low=0.0, high=0.9, low_open=True, unit="-",
                               doc="axial strain at which the test stops if max_stress is not reached first")
    inertial_number: float = option(1e-3, low=0.0, high=1.0, low_open=True,
                                    doc="target I = rate d50 sqrt(rho/sigma0) (used without strain_rate)")
    strain_rate: float | None = option(None, type=float, **_POS, unit="1/s", doc="axial strain rate (None: from I)")
    axis: int | None = option(None, type=int, low=0, high=2, doc="loading axis (None: the last, z)")
    record_every: float = option(5e-5, low=0.0, high=1.0, low_open=True, unit="-",
                                 doc="axial strain between history rows")
    snapshot_every: float = option(0.0, low=0.0, high=1.0, unit="-", doc="axial strain between snapshots (0: none)")
    max_block: int = option(1000, low=1, high=10**9, doc="most steps between wall-speed updates")
    consolidate: bool = option(True, doc="first bring the sample to a quasi-static isotropic state at sigma0")

    def __post_init__(self):
        super().__post_init__()
        if not self.max_stress > self.sigma0:
            raise ValueError(f"[loading] max_stress = {self.max_stress:g} Pa must be above sigma0 = {self.sigma0:g} Pa")


@dataclass(kw_only=True)
class OedometerResult(ShearResult):
    """Outcome of :func:`oedometer`: a :class:`src3d.triaxial.ShearResult` (history columns in the
    module docstring; stopped_because "max_stress", "max_strain" or "interrupted") with sigma0 [Pa]."""

    sigma0: float

    eps_a = history_column("eps_a")
    s_a = history_column("s_a")
    e = history_column("e")


class OedometerTest(ShearTest):
    """The protocol: lateral walls fixed, axial walls at the true strain rate, one row every
    ``record_every`` of axial strain, stop at ``max_stress`` (module docstring)."""

    kind = "oedometer"
    columns = COLUMNS
    sign = 1.0  # compression
    stop_reasons = {"max_stress": "the axial stress reached max_stress",
                    "max_strain": "the axial strain reached max_strain"}
    bar_unit = "kPa"
    bar_format = "{l_bar}{bar}| {n:.0f}/{total} kPa s_a [{elapsed}<{remaining}{postfix}]"

    def __init__(self, loading):
        super().__init__(loading)
        self.bar_total = round(loading.max_stress / 1e3, 3)

    def begin(self, sim) -> Outcome:
        c = self.c
        axis = self._axis(sim)
        self._consolidate(sim, c.sigma0, "sigma0")
        self._set_rate(sim, c.sigma0)
        self._start_geometry(sim)
        for k in range(2 * sim.dim):
            sim.walls.set_velocity(k, 0.0)   # velocity control: the lateral walls stay put
        info = {"sigma0": c.sigma0, "strain_rate": self.rate, "inertial_number": self.inertial_number,
                "d50": self.d50, "density": sim.particles.density, "axis": axis, "max_stress": c.max_stress,
                "dt": sim.dt, "n": sim.particles.n, "dim": sim.dim, "model": sim.model.to_dict(),
                "damping": sim.damping, "loading": asdict(c), "steps_per_record": self.steps_per_record,
                "block": self.block, "H0": self.h0, "V0": self.v0}
        return self._first(self._record(sim), info)

    def _record(self, sim):
        row, s_lat = shear_row(sim, self.axis, self.h0, self.v0, self.l0, self.d50, self.rate)
        del row["eps_lat"], row["eta"], row["volume"]
        row["K0"] = s_lat / row["s_a"] if row["s_a"] > 0 else math.nan
        self.last = row
        return row

    def next_block(self, sim) -> int:
        w, axis = sim.walls, self.axis
        h = float(w.lengths[axis])
        nb = self._block_size()
        v = 0.5 * h * -math.expm1(-self.rate * nb * sim.dt) / (nb * sim.dt)   # the true rate over the block
        w.set_velocity(2 * axis, v)
        w.set_velocity(2 * axis + 1, -v)
        return nb

    def after_block(self, sim, nb: int) -> Outcome:
        s_a = float(measure.wall_stresses(sim)[self.axis])
        reached = s_a >= self.c.max_stress
        if reached:
            self.since_record = self.steps_per_record   # record the row at the stop
        out = self._after(sim, nb, (self.h0 - float(sim.walls.lengths[self.axis])) / self.h0, lambda row: (
            f"s_a={row['s_a'] / 1e3:.1f} kPa K0={row['K0']:.2f} e={row['e']:.3f}"))
        if out.rows:
            out.progress = round(min(out.rows[-1]["s_a"], self.c.max_stress) / 1e3, 3)
        if reached:
            out.stop = "max_stress"
        return out

    def result(self, run: RunRecord) -> OedometerResult:
        return OedometerResult.of(self, run, sigma0=self.c.sigma0)


def oedometer(sim, loading: Oedometer | None = None, *, outdir=None, meta: dict | None = None,
              save_final_state: bool = True, progress: bool = True, on_block=None, **params) -> OedometerResult:
    """Oedometric compression of a prepared sample (module docstring).

    sim: a prepared sample (walls around it; its contact law is the test's law); loading: an
    :class:`Oedometer`, or its keys as keywords (``params``): sigma0 [Pa], max_stress [Pa],
    max_strain [-], inertial_number (target I at sigma0, used when ``strain_rate`` [1/s] is None),
    axis, record_every / snapshot_every (axial strain between history rows / snapshots), max_block,
    consolidate; outdir: output folder or None; progress: tqdm bar; on_block: driver hook.
    Returns an :class:`OedometerResult`.
    """
    c = loading.replace(**params) if loading is not None else Oedometer(**params)
    return run_protocol(sim, OedometerTest(c), outdir, progress=progress, meta=meta,
                        save_final_state=save_final_state, on_block=on_block)


# ------------------------------------------------------------------------------------ the loop's adapter
def loading_branch(stress, *columns):
    """The first loading branch of an oedometer curve (up to the first maximum of the axial
    stress; a lab test unloads and reloads after it): the arrays cut there."""
    s = np.asarray(stress, dtype=float)
    end = int(np.argmax(s)) + 1
    return (s[:end], *(np.asarray(c, dtype=float)[:end] for c in columns))


class OedometerAdapter(LoopAdapter):
    """The calibration loop's view of an oedometer test (:mod:`liquefy.adapters`): the axial strain
    gained from sigma0, at a few axial stresses of the first loading branch between sigma0 and its
    largest stress. sigma0 is where the DEM sample starts (it is consolidated there; a DEM sample
    carries no stress below it), so the lab curve is compared from the same stress on: each curve's
    strain is counted from its own value at sigma0. No scalar feature: a constrained modulus would
    be a function of the same points."""

    stress_key = "sigma0"
    columns = ("axial_stress", "axial_strain")
    x_column, x_label, x_scale, x_limit_key = "axial_stress", "{}kPa", 1e-3, None
    record_column = "axial_stress"
    curve_columns = ("axial_strain",)
    axes = (("axial_stress", "axial_strain", "axial stress [kPa]", "axial strain [%] (compression +)", 1e-3, 100.0),)
    loading_keys = ("inertial_number", "strain_rate")
    kfs_prefix = "OE"
    kfs_has_density = True
    conditions = {}
    #: the stress a KFS oedometer test is compared from (the files start at 0 kPa)
    KFS_SIGMA0 = 10e3

    def record(self, curve):
        s = np.asarray(curve["axial_stress"], float)
        end = int(np.argmax(s)) + 1
        return {c: np.asarray(v, float)[:end] for c, v in curve.items()}

    def read_kfs(self, name):
        from . import kfs
        t = kfs.read_oedometer(name)
        e0 = float(np.interp(self.KFS_SIGMA0, *loading_branch(t.sigma1, t.e)))
        return ({"sigma0": self.KFS_SIGMA0, "e0": e0, "ID0": float(kfs.relative_density(e0))},
                {"axial_stress": t.sigma1, "axial_strain": t.eps1})

    def check(self, conditions, curve):
        s0 = self.stress_of(conditions)
        top = float(np.max(curve["axial_stress"]))
        if not top > s0:
            from liquefy.adapters import ConditionError
            raise ConditionError("sigma0", f"= {s0:g} Pa is not below the largest axial stress of the curve "
                                           f"({top:g} Pa): there is nothing to compare")
        return conditions

    def loading(self, model_loading, curve, grids):
        ld = pick(model_loading, self.loading_keys)
        # a little beyond the measured branch, so that its last grid point lies inside the model's curve
        ld["max_stress"] = 1.02 * float(np.max(curve["axial_stress"]))
        return ld

    def run(self, spec, sim, conditions, loading, stress, seed):
        h = spec.history(sim, {**loading, "sigma0": stress, "consolidate": False})
        c = thin(h, ["s_a", "eps_a", "s_lat1", "e"])
        return {"axial_stress": c["s_a"], "axial_strain": c["eps_a"], "lateral_stress": c["s_lat1"],
                "void_ratio": c["e"]}

    def grids(self, curves, x_max=None, conditions=None):
        s = loading_branch(curves["axial_stress"])[0]
        lo = self.stress_of(conditions) if conditions else float(s.min())
        return {"axial_strain": np.linspace(lo, float(s.max()), 9)[1:]}

    def x_of(self, conditions, curves):
        return loading_branch(curves["axial_stress"])[0]

    def curve_values(self, conditions, curves, column):
        s, eps = loading_branch(curves["axial_stress"], curves["axial_strain"])
        mask, at0 = features.resample(s, eps, [self.stress_of(conditions)])
        return eps - (at0[0] if mask[0] else eps[0])


# ------------------------------------------------------------------------------------ plot and runner
def plot_oedometer(curves: dict, path, labs: dict | None = None, title: str | None = None,
                   sigma0: float | None = None) -> Path:
    """Axial strain and void ratio against the axial stress (log scale), side by side (PNG).

    curves: {label: OedometerResult or history dict (s_a [Pa], eps_a [-], e [-])}; labs: {label:
    :class:`src3d.kfs.OedometerTest`} drawn dashed (their first loading branch; with ``sigma0`` [Pa],
    the DEM's start, the lab strain is counted from its value there, as the loop compares it);
    strains in %."""
    from liquefy.plots import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, c) in enumerate(curves.items()):
        h = c.history if hasattr(c, "history") else c
        s = np.asarray(h["s_a"], float) / 1e3
        a1.semilogx(s, 100 * np.asarray(h["eps_a"], float), "-", color=colours[i % 10], label=f"DEM {name}")
        a2.semilogx(s, np.asarray(h["e"], float), "-", color=colours[i % 10], label=f"DEM {name}")
    for i, (name, lab) in enumerate((labs or {}).items()):
        s, eps, e = loading_branch(lab.sigma1, lab.eps1, lab.e)
        keep = s > 0
        tag = f"lab {name}"
        if sigma0 is not None:
            keep = s >= sigma0
            eps = eps - np.interp(sigma0, s, eps)
            tag += f" (strain from {sigma0 / 1e3:g} kPa)"
        a1.semilogx(s[keep] / 1e3, 100 * eps[keep], "--", color=colours[i % 10], label=tag)
        a2.semilogx(s[keep] / 1e3, e[keep], "--", color=colours[i % 10], label=f"lab {name}")
    a1.set_xlabel("axial stress [kPa] (log)")
    a1.set_ylabel("axial strain [%] (compression +)")
    a2.set_xlabel("axial stress [kPa] (log)")
    a2.set_ylabel("void ratio e [-]")
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    a1.legend(fontsize=7)
    return save_figure(fig, path, title, dpi=130)


def run_oedometer_config(cfg: dict, outdir, sec: dict) -> OedometerResult:
    """Run the oedometer test a TOML config describes (sections in the module docstring); results go
    to ``outdir``. With ``[compare] lab`` the KFS test is read before any sample is prepared."""
    ld = sec["loading"]
    labs = None
    if sec["compare"].lab is not None:
        from . import kfs
        lab = kfs.read_oedometer(sec["compare"].lab)
        labs = {lab.name: lab}
    outdir = Path(outdir)
    sim, info = sample_of_config(sec, 3, ld.sigma0, outdir)
    print(f"oedometric compression from sigma0 = {ld.sigma0 / 1e3:g} kPa to {ld.max_stress / 1e3:g} kPa ...",
          flush=True)
    res = oedometer(sim, ld, outdir=outdir, meta={"config": cfg, "sample": info})
    title = sec["test"].title or f"oedometer, sigma0 = {ld.sigma0 / 1e3:g} kPa, e0 = {info.e0:.3f}"
    png = plot_oedometer({f"e0 = {info.e0:.3f}": res}, outdir / "oedometer.png", labs=labs, title=title,
                         sigma0=ld.sigma0)
    h = res.history
    print(f"oedometer to s_a = {h['s_a'][-1] / 1e3:.1f} kPa at eps_a = {100 * h['eps_a'][-1]:.2f} % "
          f"({res.steps} steps, "
          f"K0 at the end {h['K0'][-1]:.2f}, e {h['e'][0]:.3f} -> {h['e'][-1]:.3f}); history {outdir / 'history.csv'}, "
          f"plot {png}")
    return res


def _run_sample(sim, loading: Oedometer, outdir=None, progress: bool = False) -> OedometerResult:
    return oedometer(sim, loading, outdir=outdir, progress=progress, save_final_state=outdir is not None)


SPEC = register(ProtocolSpec(
    kind="oedometer", config_class=Oedometer, run_config=run_oedometer_config, run_sample=_run_sample,
    features=COLUMNS, dims=(3,),
    sections={"sample": TriaxialSample, "engine": EngineSection, "loading": Oedometer, "compare": CompareSection},
    adapter=OedometerAdapter(),
    description="oedometric (1D) compression of spheres: lateral walls fixed, axial strain rate to max_stress"))
