"""Undrained triaxial compression and extension as a constant-volume test (kind ``undrained_triaxial``).

The standard DEM equivalent of an undrained test on saturated sand (grains and pore water taken as
incompressible): the walls keep the sample volume constant while the axial walls are
strain-controlled, and the excess pore pressure is the drop of the mean effective stress,

    u = p0' - p'

(the constant-volume method of Ng & Dobry 1994, J. Geotech. Eng. 120(2), as cited in the DEM
literature, not checked here; the report's cyclic tests and liquefy's 2D cyclic biaxial test are
its cyclic form). The wall kinematics are
:mod:`liquefy.constant_volume`, the same code as the cyclic biaxial test's, so 2D and 3D share
one code path.

Protocol (:class:`UndrainedTriaxialTest`, entry point :func:`undrained_triaxial`)
    The sample is consolidated isotropically to ``p0`` (unless it is there within 1 %). The two
    walls normal to the loading axis (z in 3D, y in 2D) then move at a constant true strain rate
    -d ln H / dt = +rate (``direction = "compression"``) or -rate (``"extension"``), and the
    lateral walls follow so that the box volume stays V0: all lateral lengths change by one
    common factor (axisymmetric lateral strain); after every block of steps the lateral walls are
    placed so that the volume is V0 to rounding. The test stops at |eps_a| = ``max_strain``.
    The time step is the simulation's estimate (the walls are kinematic, no servo lag), refreshed
    every 50 history rows.

Loading rate
    From a target inertial number I = rate d50 sqrt(rho / p0) at the consolidation stress
    (:mod:`liquefy.inertial`), default 1e-3 as the drained test; or ``strain_rate`` [1/s]. A
    contractive sample whose p' falls runs at a higher I than the target (the history's ``I``
    column shows it): the lab test is strain-controlled in the same way.

History (one row every ``record_every`` of |eps_a|)
    step, time [s]; eps_a = (H0 - H)/H0 [-] (compression positive, < 0 in extension);
    eps_v = (V0 - V)/V0 [-] (zero to rounding: the check of the constant volume); eps_lat: mean
    lateral strain [-]; s_a, s_lat1, s_lat2: effective wall stresses [Pa] (2D: both lateral columns
    hold the one lateral stress); q = s_a - mean(s_lat) [Pa] (> 0 compression, < 0 extension);
    p = mean of the wall stresses [Pa] (the mean effective stress p': (s_a + s_lat1 + s_lat2)/3 in
    3D, (s_a + s_lat)/2 in 2D); u = p0 - p [Pa] (excess pore pressure of a test at constant total
    mean stress); u_cell = p0 - mean(s_lat) [Pa] (the excess pore pressure a laboratory cell with
    constant total lateral stress measures, = u + q/3 in 3D: the lab's u - u0); ru = u/p0 [-];
    eta = q/p [-]; e: void ratio [-]; Z = 2C/N; Zm: mechanical coordination (walls not counted);
    unbalanced: YADE's unbalanced-force ratio; I: inertial number at the current p; rate [1/s];
    volume [m^3] (area x 1 m in 2D).
Snapshots every ``snapshot_every`` of |eps_a| (and at the start and the end), for ``fabric/``.

TOML runner (:func:`run_undrained_config`, ``liquefy run CONFIG.toml`` with ``[test] kind =
"undrained_triaxial"``): [sample] as the drained test (:class:`src3d.triaxial.TriaxialSample`:
n, seed, density control by ID0, porosity or compaction friction, caches), prepared at the
[loading] p0; [model]; [engine]; [loading] :class:`UndrainedTriaxial`; [compare] lab = the name of a
KFS undrained test (e.g. "TMU6"): its curves are overlaid and ``OUTDIR/errors.md`` written with
:func:`liquefy.features.undrained_error_table`. Outputs: history.csv, meta.json, snapshots/,
final_state.npz, undrained.png (q - eps_a and the effective stress path p' - q).

Sign convention (soil mechanics): compression and contraction positive; 3D p = (s1 + s2 + s3)/3,
q = s_a - s_r; 2D p = (s1 + s2)/2, q = s_a - s_lat.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from liquefy import constant_volume, features, measure
from liquefy.adapters import MAX_CURVE_POINTS, Condition, ConditionError, LoopAdapter, pick, thin
from liquefy.driver import Outcome, RunRecord, run_protocol
from liquefy.options import SOIL_STRESS, EngineSection, Options, option
from liquefy.protocols import ProtocolSpec, register

from .triaxial import (CompareSection, ShearResult, ShearTest, TriaxialSample, history_column, sample_of_config,
                       score_against_lab, shear_row)

COLUMNS = ("step", "time", "eps_a", "eps_v", "eps_lat", "s_a", "s_lat1", "s_lat2", "q", "p", "u", "u_cell", "ru",
           "eta", "e", "Z", "Zm", "unbalanced", "I", "rate", "volume")
_POS = dict(low=0.0, high=math.inf, low_open=True, high_open=True)
#: consolidation is skipped when every axis stress is this close to p0 [-]
CONSOLIDATED_TOL = 0.01


@dataclass
class UndrainedTriaxial(Options):
    """Parameters of the constant-volume (undrained) triaxial test: the ``[loading]`` section."""

    section: ClassVar[str] = "loading"
    p0: float = option(1e5, **_POS, unit="Pa", plausible=SOIL_STRESS,
                      doc="isotropic effective stress the sample is consolidated to")
    direction: str = option("compression", choices=("compression", "extension"),
                            doc="axial compression (q > 0) or axial extension (q < 0)")
    max_strain: float = option(0.25, low=0.0, high=0.9, low_open=True, doc="|axial strain| at which the test stops")
    inertial_number: float = option(1e-3, low=0.0, high=1.0, low_open=True,
                                    doc="target I = rate d50 sqrt(rho/p0) (used without strain_rate)")
    strain_rate: float | None = option(None, type=float, **_POS, unit="1/s",
                                       doc="true axial strain rate (None: from inertial_number)")
    axis: int | None = option(None, type=int, low=0, high=2, doc="loading axis (None: the last, z in 3D, y in 2D)")
    record_every: float = option(5e-4, low=0.0, high=1.0, low_open=True, doc="|axial strain| between history rows")
    snapshot_every: float = option(0.05, low=0.0, high=1.0, doc="|axial strain| between snapshots (0: none)")
    max_block: int = option(1000, low=1, high=10**9, doc="most steps between wall-speed updates")
    consolidate: bool = option(True, doc="first bring the sample to a quasi-static isotropic state at p0")


@dataclass(kw_only=True)
class UndrainedResult(ShearResult):
    """Outcome of :func:`undrained_triaxial`: a :class:`src3d.triaxial.ShearResult` (history columns
    in the module docstring) with p0 [Pa] (mean effective stress at the start of shearing) and
    direction."""

    p0: float
    direction: str

    # the curve interface of liquefy.features.compare_undrained
    eps_a = history_column("eps_a")
    q = history_column("q")
    p = history_column("p")
    u = history_column("u")


def _row(sim, axis, h0, v0, l0, p0, d50, rate):
    row, s_lat = shear_row(sim, axis, h0, v0, l0, d50, rate)
    p = row["p"]
    return {**row, "u": p0 - p, "u_cell": p0 - s_lat, "ru": (p0 - p) / p0}


class UndrainedTriaxialTest(ShearTest):
    """The protocol: axial walls at the true strain rate (compression or extension), lateral walls
    keeping the volume, one row every ``record_every`` of |eps_a|, stop at ``max_strain`` (module doc)."""

    kind = "undrained_triaxial"
    columns = COLUMNS
    bar_format = "{l_bar}{bar}| {n:.2f}/{total} % |eps_a| [{elapsed}<{remaining}{postfix}]"
    consolidated_tol = CONSOLIDATED_TOL

    def begin(self, sim) -> Outcome:
        c = self.c
        axis = self._axis(sim)
        self._consolidate(sim, c.p0, "p0")
        # u is counted from the mean effective stress at the start of shearing
        self.p0 = p0 = measure.mean_stress(sim)
        if not p0 > 0:
            raise ValueError("the sample carries no stress: prepare it isotropically before undrained shearing")
        self._set_rate(sim, p0)
        self.sign = 1.0 if c.direction == "compression" else -1.0
        self._start_geometry(sim)
        info = {"p0": p0, "direction": c.direction, "strain_rate": self.rate, "inertial_number": self.inertial_number,
                "d50": self.d50, "density": sim.particles.density, "axis": axis, "max_strain": c.max_strain,
                "dt": sim.dt, "n": sim.particles.n, "dim": sim.dim, "model": sim.model.to_dict(),
                "damping": sim.damping, "loading": asdict(c), "steps_per_record": self.steps_per_record,
                "block": self.block, "H0": self.h0, "V0": self.v0}
        return self._first(self._record(sim), info)

    def _record(self, sim):
        self.last = _row(sim, self.axis, self.h0, self.v0, self.l0, self.p0, self.d50, self.rate)
        return self.last

    def _height_at_end(self) -> float:
        return self.h0 * (1.0 - self.sign * self.c.max_strain)

    def next_block(self, sim) -> int:
        w, rate, dt = sim.walls, self.rate, sim.dt
        h = float(w.lengths[self.axis])
        nb = self._block_size()
        # shorten the last block so that it ends on max_strain at the full rate
        log_left = abs(math.log(self._height_at_end() / h))
        nb = max(1, min(nb, int(math.ceil(log_left / (rate * dt) - 1e-9))))
        T = nb * dt
        log_strain = -self.sign * min(rate * T, log_left)  # land on max_strain exactly
        constant_volume.set_velocities(w, self.axis, log_strain, T, self.v0)
        return nb

    def after_block(self, sim, nb: int) -> Outcome:
        w = sim.walls
        constant_volume.close_volume(w, self.axis, self.v0)
        return self._after(sim, nb, (self.h0 - float(w.lengths[self.axis])) / self.h0, lambda row: (
            f"p={row['p'] / 1e3:.1f} kPa q={row['q'] / 1e3:.1f} kPa u={row['u'] / 1e3:.1f} kPa"))

    def summary(self, wallclock_s: float) -> dict:
        return {"p0": self.p0, "direction": self.c.direction}

    def result(self, run: RunRecord) -> UndrainedResult:
        return UndrainedResult.of(self, run, p0=self.p0, direction=self.c.direction)


def undrained_triaxial(sim, loading: UndrainedTriaxial | None = None, *, outdir=None, meta: dict | None = None,
                       save_final_state: bool = True, progress: bool = True, on_block=None,
                       **params) -> UndrainedResult:
    """Constant-volume (undrained) triaxial compression or extension of a prepared sample.

    sim: a prepared sample (walls around it; its contact law is the test's law), spheres (3D) or
    discs (2D, the same protocol as a biaxial test); loading: an :class:`UndrainedTriaxial`, or its
    keys as keywords (``params``): p0 [Pa] (isotropic consolidation stress), direction
    ('compression' | 'extension'), max_strain (|eps_a| at the stop), inertial_number (target I at
    p0, used when ``strain_rate`` [1/s] is None), axis, record_every / snapshot_every (|eps_a|
    between history rows / snapshots), max_block, consolidate; outdir: output folder (history.csv,
    meta.json, snapshots/, final_state.npz with ``save_final_state``) or None; progress: tqdm bar;
    on_block: driver hook. Ctrl-C stops the test cleanly (``stopped_because = "interrupted"``).
    Returns an :class:`UndrainedResult` (its eps_a, q, p arrays feed
    ``liquefy.features.compare_undrained``).
    """
    c = loading.replace(**params) if loading is not None else UndrainedTriaxial(**params)
    return run_protocol(sim, UndrainedTriaxialTest(c), outdir, progress=progress, meta=meta,
                        save_final_state=save_final_state, on_block=on_block)


# ------------------------------------------------------------------------------------ plots
def plot_undrained(curves: dict, path, labs: dict | None = None, title: str | None = None) -> Path:
    """q - eps_a and the effective stress path p' - q side by side (PNG).

    curves: {label: curve with eps_a [-], q [Pa], p [Pa]} (an UndrainedResult, a history dict, a
    ``src3d.kfs.UndrainedTest``...); labs: {label: lab curve} drawn dashed in the same colour order;
    axes in % and kPa; q < 0 is extension.
    """
    from liquefy.plots import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    def get(c, *keys):
        for k in keys:
            v = c.get(k) if isinstance(c, dict) else getattr(c, k, None)
            if v is not None:
                return np.asarray(v, dtype=float)
        raise KeyError(f"curve has none of {keys}")

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for style, lw, tag, group in (("-", 1.6, "DEM", curves), ("--", 1.2, "lab", labs or {})):
        for i, (name, c) in enumerate(group.items()):
            col = colours[i % len(colours)]
            q = get(c, "q") / 1e3
            a1.plot(100 * get(c, "eps_a", "eps1"), q, style, color=col, lw=lw, label=f"{tag} {name}")
            a2.plot(get(c, "p") / 1e3, q, style, color=col, lw=lw, label=f"{tag} {name}")
    a1.set_xlabel("axial strain eps_a [%] (< 0 extension)")
    a1.set_ylabel("deviator stress q = s_a - s_r [kPa]")
    a2.set_xlabel("mean effective stress p' [kPa]")
    a2.set_ylabel("q [kPa]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.axhline(0.0, color="k", lw=0.5)
    a2.set_xlim(left=0)
    a1.legend(fontsize=7, ncol=2)
    return save_figure(fig, path, title, dpi=130)


# ------------------------------------------------------------------------------------ TOML runner
def run_undrained_config(cfg: dict, outdir, sec: dict) -> UndrainedResult:
    """Run the undrained (constant-volume) triaxial test a TOML config describes (sections in the
    module docstring); results go to ``outdir``. Returns the :class:`UndrainedResult`."""

    ld = sec["loading"]
    outdir = Path(outdir)
    sim, info = sample_of_config(sec, 3, ld.p0, outdir)
    print(f"undrained {ld.direction} from p0 = {ld.p0 / 1e3:g} kPa ...", flush=True)
    res = undrained_triaxial(sim, ld, outdir=outdir, meta={"config": cfg, "sample": info})
    from . import kfs
    labs = score_against_lab(sec, res, outdir, kfs.read_undrained, features.compare_undrained,
                             features.undrained_error_table)
    title = sec["test"].title or f"undrained triaxial {ld.direction}, p0 = {ld.p0 / 1e3:g} kPa, ID = {info['ID']:.2f}"
    png = plot_undrained({f"{ld.p0 / 1e3:g} kPa": res}, outdir / "undrained.png", labs=labs, title=title)
    h = res.history
    print(f"undrained {ld.direction} to eps_a = {100 * h['eps_a'][-1]:.1f} % in {res.wallclock_s:.0f} s "
          f"({res.steps} steps, rate {res.strain_rate:.3g} 1/s, I = {res.inertial_number:.2g}): p' "
          f"{h['p'][0] / 1e3:.1f} -> min {h['p'].min() / 1e3:.1f} -> {h['p'][-1] / 1e3:.1f} kPa, q at the end "
          f"{h['q'][-1] / 1e3:.1f} kPa, |eps_v| <= {np.abs(h['eps_v']).max():.1e}; history {outdir / 'history.csv'}, "
          f"plot {png}")
    return res


def _run_sample(sim, loading: UndrainedTriaxial, outdir=None, progress: bool = False) -> UndrainedResult:
    return undrained_triaxial(sim, loading, outdir=outdir, progress=progress, save_final_state=outdir is not None)



# ------------------------------------------------------------------------------------ the loop's adapter
class UndrainedAdapter(LoopAdapter):
    """The calibration loop's view of an undrained (constant-volume) triaxial test from p0, in
    compression or extension (:mod:`liquefy.adapters`): q, p' and the axial strain at the phase
    transformation (the minimum of p'), the peak q before it, the friction angle there
    (:func:`liquefy.features.undrained_features`), and the q and p' curves at a few axial strains,
    all along s = sign * eps_a (sign +1 compression, -1 extension: the test's ``direction``)."""

    stress_key = "p0"
    columns = ("axial_strain", "q", "p")
    extra_columns = ("pore_pressure",)
    conditions = {"direction": Condition(None, choices=("compression", "extension"),
                                         doc="axial compression or extension (default: the sign of the curve)")}
    residual_keys = ("q_pt", "p_pt", "eps_a_pt", "q_peak_pre_pt", "phi_pt_deg")
    curve_columns = ("q", "p")
    axes = (("axial_strain", "q", "axial strain eps_a [%] (< 0 extension)", "deviator stress q = s1 - s3 [kPa]",
             100.0, 1e-3),
            ("axial_strain", "p", "axial strain eps_a [%] (< 0 extension)", "mean effective stress p' [kPa]",
             100.0, 1e-3))
    kfs_prefix = "TMU"

    def check(self, conditions, curve):
        self.stress_of(conditions)
        measured = "compression" if features.loading_sign(curve["axial_strain"]) > 0 else "extension"
        given = conditions.get("direction")
        if given is not None and given != measured:
            raise ConditionError("direction", f"= {given!r}, but the curve's axial strain is a {measured} "
                                              "(compression positive)")
        return {**conditions, "direction": measured}

    def read_kfs(self, name):
        from . import kfs
        t = kfs.read_undrained(name)
        cond = {"p0": float(t.p[0]),
                "direction": "compression" if features.loading_sign(t.eps1) > 0 else "extension"}
        return cond, {"axial_strain": t.eps1, "q": t.q, "p": t.p, "pore_pressure": t.u - t.u[0]}

    def loading(self, model_loading, curve, grids):
        ld = super().loading(model_loading, curve, grids)
        ld.setdefault("max_strain", 0.25)
        return ld

    def run(self, spec, sim, conditions, loading, stress, seed):
        ld = pick(loading, self.loading_keys)
        # a row every 1/MAX_CURVE_POINTS of the test: the phase transformation of a dense sand lies at
        # a few tenths of a per cent, within the first rows of the drained test's spacing
        h = spec.history(sim, {**ld, "p0": stress, "direction": conditions.get("direction", "compression"),
                               "consolidate": False, "snapshot_every": 0.0,
                               "record_every": ld["max_strain"] / MAX_CURVE_POINTS})
        c = thin(h, ["eps_a", "q", "p", "u"])
        return {"axial_strain": c["eps_a"], "q": c["q"], "p": c["p"], "pore_pressure": c["u"]}

    def _sign(self, conditions, curves) -> float:
        d = (conditions or {}).get("direction")
        if d is not None:
            return 1.0 if d == "compression" else -1.0
        return features.loading_sign(curves["axial_strain"])

    def x_of(self, conditions, curves):
        return self._sign(conditions, curves) * np.asarray(curves["axial_strain"], float)

    outcome_name = "liquefies statically"

    def outcome(self, scalars):
        return features.statically_liquefied(scalars["q_end"], scalars["q_peak_pre_pt"], scalars["p_end"],
                                             scalars["p0"])

    def scalar_features(self, conditions, curves):
        return features.undrained_features(np.asarray(curves["axial_strain"], float), np.asarray(curves["q"], float),
                                           np.asarray(curves["p"], float), sign=self._sign(conditions, curves))


SPEC = register(ProtocolSpec(
    kind="undrained_triaxial", config_class=UndrainedTriaxial, run_config=run_undrained_config,
    run_sample=_run_sample, features=COLUMNS, dims=(3,),
    sections={"sample": TriaxialSample, "engine": EngineSection, "loading": UndrainedTriaxial,
              "compare": CompareSection}, adapter=UndrainedAdapter(),
    description="undrained triaxial compression or extension of spheres as a constant-volume test, u = p0 - p"))
