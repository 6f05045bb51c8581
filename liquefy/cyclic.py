"""Undrained cyclic biaxial test (2D) as a constant-volume test, with stress or strain cycles.

The report (section 4.1): a disc sample prepared isotropically at p0 = 30 kPa is loaded by the
four walls moving so that the enclosed area stays constant (vertical and horizontal walls at
equal and opposite strain rates), which is the undrained condition for incompressible grains
and fluid. The excess pore pressure is inferred as u = p0 - p.

Conventions (2D, compression positive): s_v = sigma_yy (vertical, y), s_h = sigma_xx;
p = (s_v + s_h)/2, q = s_v - s_h (signed, so that stress paths show both compression and
extension), shear strain gamma = eps_v - eps_h with eps_a = (L0_a - L_a)/L0_a.

Loading: the vertical walls move at the true strain rate -d ln(L_y)/dt = +/- rate; after every
block of steps the horizontal walls are placed so that L_x L_y = A0 exactly, so the area is
constant to rounding (not to first order only). The wall kinematics are
:mod:`liquefy.constant_volume`, shared with the 3D constant-volume triaxial test.
  * stress cycles: the direction reverses when q reaches +q_amp (compression) or -q_amp;
  * strain cycles: it reverses when gamma reaches +gamma_amp or -gamma_amp. gamma_amp is a
    fraction [-], like every strain here: gamma_amp = 8e-4 is 0.08 %; a config may write it as
    ``gamma_amp = "0.08 %"``, and a bare number above 0.05 (5 %) stops ``liquefy run`` as
    implausible. The report gives gamma_amp = 0.08 without a unit; we read it as 0.08 %
    (8e-4): with 8 % the first quarter cycle alone would already liquefy a 100-disc sample,
    while the report's Fig. 6c/d shows a gradual decay over many cycles.
Cycles are counted from the reversals: one cycle is 0 -> +amp -> -amp -> 0, the first reversal is at
1/4 cycle and each later one adds 1/2; between reversals the count grows with the largest progress
of the controlled quantity towards the next reversal (so noise cannot count cycles).
Blocks are shortened near a reversal so that the amplitude is overshot by about 1 % of it (a few
per cent where the packing stiffens within the last block).

Initial liquefaction: the first time p <= liquefaction_ratio * p0 (default 0.05, i.e. r_u = u/p0
= 0.95, a common DEM criterion); the test then continues for ``post_cycles`` more cycles.

Rate: by default chosen from an inertial number I = rate d50 sqrt(rho/p0) = 1e-4 (quasi-static,
I < 1e-3; d50 the median diameter by number, :mod:`liquefy.inertial`). The report's 0.001 1/s
corresponds to I ~ 4e-7 for 1.3 mm discs at 30 kPa, about 260 times slower than the default: see
``report_rate_wallclock_s`` in the run's meta.json for what it would cost in wall-clock time.

Structure: :class:`CyclicBiaxial` holds the parameters (the ``[loading]`` section of a
``kind = "cyclic_biaxial"`` config: keys, defaults and ranges), :class:`CyclicBiaxialTest` is the
protocol (wall moves, rows, reversals, stop) that :func:`liquefy.driver.run_protocol` runs (output
folder, history, snapshots, bar, Ctrl-C, meta.json), :func:`cyclic_biaxial` is the Python entry
point and :func:`run_cyclic_config` the TOML runner; the kind is registered in
:mod:`liquefy.protocols`.

TOML sections (SI units or strings with units; every key optional): [test] kind =
"cyclic_biaxial", out, title; [sample] (:class:`CyclicSample`: n, seed, p0,
compaction_friction_deg, preparation, tamping_pressure, tamping_cohesion, pluviation_height, method, scale, by, density, e_min,
e_max, find_limits, cache); [model] (the contact
law, ``liquefy.laws.describe_submodels()``); [engine] damping, threads; [loading]
(:class:`CyclicBiaxial`). ``liquefy keys cyclic_biaxial`` lists every key with its type, unit,
default and range.

Figure: ``cyclic_biaxial(..., plot=True)`` or ``result.plot(path)`` write the three panels of
:func:`liquefy.plots.cyclic_figure` (``OUTDIR/cyclic.png`` by default).
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from . import constant_volume, measure
from .adapters import CURVE_POINTS, Condition, ConditionError, LoopAdapter, pick, thin
from .driver import Outcome, Protocol, RunRecord, run_protocol
from .inertial import inertial_number, inertial_strain_rate, median_diameter
from .options import CYCLIC_STRAIN, SOIL_STRESS, EngineSection, Options, option
from .features import curve_grid, curve_points, cyclic_features
from .protocols import ProtocolSpec, register
from .simulation import timestep_rule_inputs
from .pluviation import pluviation_height_option
from .tamping import preparation_option, tamping_cohesion_option, tamping_pressure_option

COLUMNS = ("step", "time", "cycle", "direction", "gamma", "eps_h", "eps_v", "s_h", "s_v", "p", "q", "u", "ru",
           "e", "Z", "unbalanced", "area")


@dataclass
class CyclicBiaxial(Options):
    """Parameters of the constant-volume cyclic biaxial test (the ``[loading]`` section)."""

    section: ClassVar[str] = "loading"
    mode: str = option("stress", choices=("stress", "strain"), doc="reverse at +/- q_amp or at +/- gamma_amp")
    q_amp: float = option(10e3, low=0.0, high=math.inf, low_open=True, high_open=True, unit="Pa",
                          plausible=SOIL_STRESS, doc="deviator amplitude (stress cycles)")
    gamma_amp: float = option(8e-4, low=0.0, high=1.0, low_open=True, unit="-", plausible=CYCLIC_STRAIN,
                              doc="shear strain amplitude as a fraction: 8e-4 = \"0.08 %\" (strain cycles)")
    strain_rate: float | None = option(None, type=float, low=0.0, high=math.inf, low_open=True, high_open=True,
                                       unit="1/s", doc="true strain rate of the vertical walls (None: from I)")
    inertial_number: float = option(1e-4, low=0.0, high=1.0, low_open=True,
                                    doc="I = rate d50 sqrt(rho/p0) when strain_rate is not given")
    max_cycles: float = option(50.0, low=0.0, high=1e6, low_open=True, doc="stop here if not liquefied")
    post_cycles: float = option(5.0, low=0.0, high=1e6, doc="cycles to run after initial liquefaction")
    liquefaction_ratio: float = option(0.05, low=0.0, high=1.0, low_open=True, high_open=True,
                                       doc="initial liquefaction when p <= this x p0")
    gamma_limit: float = option(0.3, low=0.0, high=10.0, low_open=True, unit="-",
                                doc="stop when |gamma| exceeds it (flow), a fraction")
    snapshots_per_cycle: int = option(4, low=1, high=1000,
                                      doc="snapshots per cycle at reversals / zero crossings (at most 4 apart)")
    record_every: int = option(200, low=1, high=10**9, doc="steps between history rows (and every reversal)")
    max_block: int = option(200, low=1, high=10**9, doc="most steps between wall-speed updates")


@dataclass
class CyclicSample(Options):
    """The ``[sample]`` section of a cyclic config (:func:`liquefy.sample.make_sample`)."""

    section: ClassVar[str] = "sample"
    n: int = option(100, low=2, high=10**8, doc="number of discs")
    seed: int = option(1, low=0, high=2**63 - 1, doc="seed of the random cloud (the same seed, the same sample)")
    p0: float = option(30e3, low=0.0, high=math.inf, low_open=True, high_open=True, unit="Pa",
                       plausible=SOIL_STRESS, doc="isotropic confining stress")
    compaction_friction_deg: float = option(0.0, low=0.0, high=90.0, high_open=True, unit="deg",
                                            doc="contact friction during compaction (sets the density)")
    method: str = option("servo", choices=("servo", "growth"), doc="isotropic compression method")
    scale: float = option(10.0, low=0.0, high=math.inf, low_open=True, high_open=True,
                          doc="up-scaling of the KFS sieve curve")
    by: str = option("mass", choices=("mass", "number"), doc="sieve curve by mass or by number")
    density: float = option(2660.0, low=0.0, high=math.inf, low_open=True, high_open=True, unit="kg/m3", doc="grain density")
    e_min: float | None = option(None, type=float, low=0.0, low_open=True,
                                 doc="e_min of this cloud at p0 (with e_max: ID is reported)")
    e_max: float | None = option(None, type=float, low=0.0, low_open=True,
                                 doc="e_max of this cloud at p0 (kind limit_void_ratios finds both)")
    preparation: str = preparation_option()
    tamping_pressure: float | None = tamping_pressure_option()
    tamping_cohesion: float | None = tamping_cohesion_option()
    pluviation_height: float | None = pluviation_height_option()
    find_limits: bool = option(False, doc="find e_min / e_max of this cloud at p0 (compaction friction 0 / 60 deg; "
                                          "cached in OUTDIR/limits_<hash>.json), so the run reports ID")
    cache: str | None = option(None, type=str, doc="prepared sample (.npz): loaded if it exists, else written "
                                                   "(default OUTDIR/sample_<hash>.npz)")


@dataclass
class CyclicResult:
    """Outcome of :func:`cyclic_biaxial`: mode; cycles_done; liquefied; cycles_to_liquefaction (None
    if not); steps; wallclock_s [s] of the test; p0 [Pa]; strain_rate [1/s]; outdir (None: nothing
    written); stopped_because; history {column: (K,) array}. :meth:`plot` draws it."""

    mode: str
    cycles_done: float
    liquefied: bool
    cycles_to_liquefaction: float | None
    steps: int
    wallclock_s: float
    p0: float
    strain_rate: float
    outdir: str
    stopped_because: str
    history: dict = field(repr=False, default_factory=dict)

    def plot(self, path=None, title: str | None = None) -> Path:
        """The q - p path, gamma - q loops and p/p0 against cycles (:func:`liquefy.plots.cyclic_figure`)
        as a PNG at ``path`` (default ``OUTDIR/cyclic.png``); returns the path."""
        from .plots import cyclic_figure
        if path is None:
            if self.outdir is None:
                raise ValueError("result.plot() needs a path: the test wrote no output folder (outdir=None)")
            path = Path(self.outdir) / "cyclic.png"
        return cyclic_figure(self.history, path, title=title or f"cyclic biaxial, {self.mode} cycles", p0=self.p0,
                             liquefaction_cycle=self.cycles_to_liquefaction)


def _state(sim, l0, p0, cycle, direction, unbalanced=True):
    """A history row of the test's columns at the current step. unbalanced: compute YADE's unbalanced
    force (the contact table of every pair: a quarter of the test's time when done at every block);
    False leaves it None, for a row that is only looked at (:func:`_with_unbalanced` adds it to one
    that is recorded)."""
    s = measure.wall_stresses(sim)
    eps = (l0 - sim.walls.lengths) / l0
    p = 0.5 * (s[0] + s[1])
    return {
        "step": sim.nstep, "time": sim.time, "cycle": cycle, "direction": direction,
        "gamma": eps[1] - eps[0], "eps_h": eps[0], "eps_v": eps[1], "s_h": s[0], "s_v": s[1],
        "p": p, "q": s[1] - s[0], "u": p0 - p, "ru": (p0 - p) / p0, "e": measure.void_ratio(sim),
        "Z": measure.coordination(sim), "unbalanced": measure.unbalanced_force(sim) if unbalanced else None,
        "area": float(np.prod(sim.walls.lengths)),
    }


def _with_unbalanced(st, sim):
    """The row ``st`` of :func:`_state` with its unbalanced force (computed if it was left out)."""
    if st["unbalanced"] is None:
        st["unbalanced"] = measure.unbalanced_force(sim)
    return st


class CyclicBiaxialTest(Protocol):
    """The protocol: vertical walls at +/- the strain rate, horizontal walls keeping the area, reversals
    at the amplitude, cycles counted from the reversals, stop at max_cycles, post_cycles after initial
    liquefaction, or gamma_limit (module docstring)."""

    kind = "cyclic_biaxial"
    columns = COLUMNS
    shear_test = True
    stop_reasons = {"post_cycles": "initial liquefaction, then post_cycles more cycles",
                    "max_cycles": "max_cycles reached without initial liquefaction",
                    "gamma_limit": "|gamma| exceeded gamma_limit (flow)"}
    bar_unit = "cycle"
    bar_format = "{l_bar}{bar}| {n:.2f}/{total} cycles [{elapsed}<{remaining}{postfix}]"

    def __init__(self, loading: CyclicBiaxial):
        self.c = loading
        self.bar_total = float(loading.max_cycles)

    def begin(self, sim) -> Outcome:
        c = self.c
        if sim.dim != 2:
            raise ValueError(f"cyclic_biaxial is a 2D test; the simulation is {sim.dim}D")
        self.l0 = sim.walls.lengths.copy()
        self.area0 = float(np.prod(self.l0))
        self.p0 = p0 = measure.mean_stress(sim)
        if not p0 > 0:
            raise ValueError("the sample carries no stress: prepare it isotropically before cyclic loading")
        d50 = median_diameter(sim.particles.radius)
        rho = sim.particles.density
        self.rate = c.strain_rate if c.strain_rate is not None else inertial_strain_rate(c.inertial_number, d50,
                                                                                          rho, p0)
        self.amp = c.q_amp if c.mode == "stress" else c.gamma_amp
        self.key = "q" if c.mode == "stress" else "gamma"
        self.direction = 1
        self.reversals = 0
        self.half_progress = 0.0  # progress inside the current half cycle (its largest value so far)
        self.cycle = 0.0
        self.liq_cycle = None
        self.rate_per_step = None
        self.since_record = c.record_every
        self.quarter = 0
        self.sign_prev = 0
        self.snap_every = max(1, int(round(4 / max(1, c.snapshots_per_cycle))))  # quarter cycles between snapshots
        st = _state(sim, self.l0, p0, 0.0, self.direction)
        self.last_val = st[self.key]
        loading = asdict(c)
        loading.pop("gamma_amp" if c.mode == "stress" else "q_amp")  # the amplitude this mode does not use
        info = {**loading, "strain_rate": self.rate, "inertial_number": inertial_number(self.rate, d50, rho, p0),
                "d50": d50, "p0": p0, "n": sim.particles.n, "dt": sim.dt, "model": sim.model.to_dict(),
                "local_damping": sim.damping}
        snap = {"cycle": 0.0, "p": p0, "q": self.last_val if c.mode == "stress" else 0.0}
        return Outcome(rows=[st], snapshots=[snap], meta=info)

    def next_block(self, sim) -> int:
        # block length: far from the reversal, a third of the remaining way; near it, 1 % of the
        # amplitude, so that the reversal overshoots by about 1 % at most
        amp = self.amp
        if self.rate_per_step is None:
            block = 10
        else:
            remaining = max(amp - self.direction * self.last_val, 0.0)
            reach = 0.3 * remaining if remaining > 0.05 * amp else 0.01 * amp
            block = int(np.clip(reach / self.rate_per_step, 1, self.c.max_block))
        # vertical walls at the true strain rate, horizontal ones keeping the area
        constant_volume.set_velocities(sim.walls, 1, -self.direction * self.rate * (block * sim.dt), block * sim.dt,
                                       self.area0)
        return block

    def after_block(self, sim, block: int) -> Outcome:
        c, amp = self.c, self.amp
        constant_volume.close_volume(sim.walls, 1, self.area0)  # the area exactly (rounding of the velocities)
        self.since_record += block
        # no stopping rule reads the unbalanced force: it is computed only for a row that is recorded
        st = _state(sim, self.l0, self.p0, self.cycle, self.direction, unbalanced=False)
        val = st[self.key]
        # rate of the controlled quantity per step, smoothed over blocks (noise at low p)
        r_now = max(self.direction * (val - self.last_val), 0.0) / block
        self.rate_per_step = max(r_now if self.rate_per_step is None else 0.5 * (self.rate_per_step + r_now),
                                 1e-9 * amp)
        self.last_val = val
        # cycles from the reversals and the progress inside the current half cycle (its largest
        # value so far, so that noise cannot count cycles): the first reversal is at 1/4 cycle
        if self.reversals == 0:
            self.half_progress = max(self.half_progress, 0.25 * min(max(val / amp, 0.0), 1.0))
            self.cycle = self.half_progress
        else:
            self.half_progress = max(self.half_progress,
                                     0.5 * min(max((amp + self.direction * val) / (2 * amp), 0.0), 1.0))
            self.cycle = 0.25 + 0.5 * (self.reversals - 1) + self.half_progress
        out = Outcome()
        # quarter-cycle bookkeeping: zero crossings and reversals
        # a zero crossing counts once the value is 10 % of the amplitude past zero (noise band)
        sgn = self.sign_prev if abs(val) < 0.1 * amp else (1 if val > 0 else -1)
        if self.sign_prev and sgn != self.sign_prev:
            self.quarter += 1
            if self.quarter % self.snap_every == 0:
                out.snapshots.append({"cycle": self.cycle, "p": st["p"], "q": st["q"]})
        self.sign_prev = sgn
        if self.direction * val >= amp:
            self.direction = -self.direction
            self.reversals += 1
            self.half_progress = 0.0
            self.cycle = 0.25 + 0.5 * (self.reversals - 1)
            self.quarter += 1
            if self.quarter % self.snap_every == 0:
                out.snapshots.append({"cycle": self.cycle, "p": st["p"], "q": st["q"]})
            self.since_record = c.record_every  # record every reversal point
        st["cycle"] = self.cycle
        if self.since_record >= c.record_every:
            out.rows.append(_with_unbalanced(st, sim))
            self.since_record = 0
            out.progress = min(self.cycle, c.max_cycles)
            out.status = f"p={st['p'] / 1e3:.2f} kPa q={st['q'] / 1e3:.2f} kPa gamma={st['gamma']:.4f}"
        if self.liq_cycle is None and st["p"] <= c.liquefaction_ratio * self.p0:
            self.liq_cycle = self.cycle
            out.rows.append(_with_unbalanced(st, sim))
            out.snapshots.append({"cycle": self.cycle, "p": st["p"], "q": st["q"], "liquefaction": True})
        if self.liq_cycle is not None and self.cycle >= self.liq_cycle + c.post_cycles:
            out.stop = "post_cycles"
        elif self.liq_cycle is None and self.cycle >= c.max_cycles:
            out.stop = "max_cycles"
        elif abs(st["gamma"]) > c.gamma_limit:
            out.stop = "gamma_limit"
        return out

    def finish(self, sim, stopped: str) -> Outcome:
        self.nstep = sim.nstep
        st = _state(sim, self.l0, self.p0, self.cycle, self.direction)
        return Outcome(rows=[st], snapshots=[{"cycle": self.cycle, "p": st["p"], "q": st["q"]}])

    def summary(self, wallclock_s: float) -> dict:
        # wall-clock that the report's 0.001 1/s would need, from the cost of a step here
        return {"cycles_done": self.cycle, "cycles_to_liquefaction": self.liq_cycle,
                "report_rate_wallclock_s": wallclock_s * self.rate / 1e-3}

    def result(self, run: RunRecord) -> CyclicResult:
        return CyclicResult(self.c.mode, self.cycle, self.liq_cycle is not None, self.liq_cycle, self.nstep,
                            run.wallclock_s, self.p0, self.rate, run.outdir, run.stopped_because, run.history)


def cyclic_biaxial(sim, loading: CyclicBiaxial | None = None, *, outdir="out/cyclic", progress: bool = True,
                   meta: dict | None = None, on_block=None, plot: bool = False, overwrite: bool | None = None,
                   **params) -> CyclicResult:
    """Run the constant-volume cyclic biaxial test on a prepared 2D sample.

    sim: a 2D Simulation in isotropic equilibrium at p0 (its walls are taken over);
    loading: a :class:`CyclicBiaxial`, or its keys as keywords (``params``): mode ('stress':
    reverse at +/- q_amp [Pa]; 'strain': at +/- gamma_amp, a fraction [-]: 8e-4 is 0.08 %; strings
    with units work too, ``gamma_amp="0.08 %"``, ``q_amp="10 kPa"``), strain_rate [1/s] of the
    vertical walls or None to derive it from ``inertial_number``, max_cycles, post_cycles,
    liquefaction_ratio (p/p0 of initial liquefaction), gamma_limit (stop on flow),
    snapshots_per_cycle, record_every, max_block; outdir: output folder (history.csv written row by
    row, snapshots at evenly spaced reversals / zero crossings, meta.json) or None (memory only);
    a folder holding another run's results is refused unless ``overwrite`` (which clears it);
    progress: tqdm bar; meta: extra meta.json entries; on_block: driver hook; plot: write
    ``OUTDIR/cyclic.png`` (:meth:`CyclicResult.plot`).
    Ctrl-C stops the test cleanly (``stopped_because = "interrupted"``).
    """
    c = loading.replace(**params) if loading is not None else CyclicBiaxial(**params)
    if plot and outdir is None:
        raise ValueError("plot=True needs an outdir; without one call result.plot(path)")
    res = run_protocol(sim, CyclicBiaxialTest(c), outdir, progress=progress, meta=meta, on_block=on_block,
                       overwrite=overwrite)
    if plot:
        res.plot()
    return res


def sample_of_config(sec: dict, outdir: Path):
    """The prepared 2D sample of a parsed cyclic config (``[sample]``, ``[engine]``, the law): cached
    in ``[sample] cache`` (default ``OUTDIR/sample_<hash of what shapes it>.npz``); returns (sim, info)."""
    from .void_ratio import VoidRatioLimits
    from .sample import prepare_sample

    s, eng = sec["sample"], sec["engine"]
    model = sec["law"]
    eng.apply_threads()
    if (s.e_min is None) != (s.e_max is None):
        raise ValueError("[sample] needs both e_min and e_max, or neither")
    if s.find_limits and s.e_min is not None:
        raise ValueError("[sample] find_limits = true finds e_min / e_max of the cloud: give it or e_min / e_max, "
                         "not both")
    limits = VoidRatioLimits(s.e_min, s.e_max, s.p0, s.n) if s.e_min is not None else None
    outdir = Path(outdir)
    # the prepared sample is cached under a name that depends on everything that shapes it
    shape = {k: v for k, v in asdict(s).items() if k not in ("cache", "e_min", "e_max")}
    # and the time-step rule, named unless it is the rule of the caches made before it was an option
    # (their names stay what they were)
    rule = timestep_rule_inputs(None)
    key = hashlib.sha1(json.dumps([shape, model.to_dict(), eng.damping] + ([rule] if rule else []), sort_keys=True,
                                  default=str).encode()).hexdigest()[:12]
    cache = Path(s.cache) if s.cache is not None else outdir / f"sample_{key}.npz"
    # the limits depend on the cloud, not on the compaction friction of the sample
    cloud = {k: v for k, v in shape.items()
             if k not in ("compaction_friction_deg", "find_limits", "preparation", "tamping_pressure", "tamping_cohesion",
                          "pluviation_height")}
    lkey = hashlib.sha1(json.dumps([cloud, model.to_dict(), eng.damping] + ([rule] if rule else []), sort_keys=True,
                                   default=str).encode()).hexdigest()[:12]
    return prepare_sample(2, s.n, s.p0, model, seed=s.seed, compaction_friction_deg=s.compaction_friction_deg,
                          method=s.method, scale=s.scale, by=s.by, density=s.density, damping=eng.damping,
                          cache=cache, compaction_rolling=True, settle=False, limits=limits, log=print,
                          find_limits=s.find_limits, limits_cache=cache.with_name(f"limits_{lkey}.json"),
                          preparation=s.preparation, tamping_pressure=s.tamping_pressure,
                          tamping_cohesion=s.tamping_cohesion, pluviation_height=s.pluviation_height,
                          own_cache=s.cache is None)


def run_cyclic_config(cfg: dict, outdir, sec: dict) -> CyclicResult:
    """Run the cyclic biaxial test a TOML config describes (sections in the module docstring): the
    sample (:func:`sample_of_config`), the test and ``OUTDIR/cyclic.png``."""
    from .units import format_quantity

    ld = sec["loading"]
    outdir = Path(outdir)
    sim, info = sample_of_config(sec, outdir)
    amp = (f"q_amp = {format_quantity(ld.q_amp, 'Pa')}" if ld.mode == "stress"
           else f"gamma_amp = {format_quantity(ld.gamma_amp, '-')}")
    print(f"{ld.mode} cycles at {amp}, at most {ld.max_cycles:g} cycles ...", flush=True)
    res = cyclic_biaxial(sim, ld, outdir=outdir, meta={"config": cfg, "sample": info})
    png = res.plot(outdir / "cyclic.png", title=sec["test"].title or f"cyclic biaxial, {res.mode} cycles")
    liq = (f"initial liquefaction after {res.cycles_to_liquefaction:.2f} cycles" if res.liquefied
           else f"no initial liquefaction (p stayed above {ld.liquefaction_ratio:g} p0)")
    print(f"{res.mode} cycles: {liq}; {res.cycles_done:.2f} cycles, {res.steps} steps; "
          f"history {outdir / 'history.csv'}, plot {png}")
    return res


def _run_sample(sim, loading: CyclicBiaxial, outdir=None, progress: bool = False) -> CyclicResult:
    return cyclic_biaxial(sim, loading, outdir=outdir, progress=progress)



# ------------------------------------------------------------------------------------ the loop's adapter
class CyclicAdapter(LoopAdapter):
    """The calibration loop's view of a constant-volume cyclic biaxial test from p0
    (:mod:`liquefy.adapters`): cycles to initial liquefaction (censored at the cycles run when the
    model does not liquefy), the strain amplitude after liquefaction, and the decay of p/p0 at a few
    cycle counts (the largest pore-pressure ratio is reported, not compared again: it is the decay's
    last point).

    The decay is the envelope of p/p0, its running minimum (1 - r_u,max up to that cycle, the
    pore-pressure build-up curve of the laboratory's r_u-N plots), not p/p0 at the cycle: p swings
    with dilatancy inside each cycle, so its value at a cycle count depends on the phase there. Once a
    test has reached initial liquefaction its envelope stays at liquefaction (at most the liquefaction
    ratio), so it is defined for every cycle count after the run stopped, ``post_cycles`` after
    liquefaction: a run that liquefies earlier than the data still scores its whole decay curve.
    """

    dim = 2
    stress_key = "p0"
    columns = ("cycle", "p", "q", "shear_strain")
    conditions = {"q_amp": Condition("Pa", doc="deviator amplitude of stress cycles"),
                  "gamma_amp": Condition("-", high=1.0, closed=True, doc="shear strain amplitude of strain cycles"),
                  "mode": Condition(None, choices=("stress", "strain"), doc="stress or strain cycles")}
    # ru_max is reported, not counted again: it is 1 - the last point of the p/p0 envelope
    residual_keys = ("cycles_to_liquefaction", "strain_amplitude_after")
    x_column, x_label, x_scale, x_limit_key = "cycle", "N={}", 1.0, "max_cycles"
    record_column = "cycle"
    curve_columns = ("p_ratio",)
    axes = (("cycle", "p", "cycle", "mean stress p [kPa]", 1.0, 1e-3),)
    loading_keys = ("inertial_number", "strain_rate", "max_cycles", "post_cycles", "liquefaction_ratio",
                    "gamma_limit")

    def check(self, conditions, curve):
        self.stress_of(conditions)
        if ("q_amp" in conditions) == ("gamma_amp" in conditions):
            raise ConditionError("q_amp", "give exactly one of q_amp (stress cycles) or gamma_amp (strain cycles)")
        return conditions

    def run(self, spec, sim, conditions, loading, stress, seed):
        ld = pick(loading, self.loading_keys)
        ld.update(pick(conditions, ("mode", "q_amp", "gamma_amp")))
        h = spec.history(sim, ld)
        c = thin(h, ["cycle", "p", "q", "gamma"])
        return {"cycle": c["cycle"], "p": c["p"], "q": c["q"], "shear_strain": c["gamma"]}

    def grids(self, curves, x_max=None, conditions=None):
        return {"p_ratio": curve_grid(curves["cycle"], CURVE_POINTS, x_max)}

    def curve_values(self, conditions, curves, column):
        p = np.asarray(curves["p"], float)
        return np.minimum.accumulate(p / float((conditions or {}).get("p0", p[0])))

    outcome_name = "liquefies"

    def outcome(self, scalars):
        return bool(scalars["liquefied"])

    def curve_features(self, name, conditions, curves, grid, scalars):
        if "p_ratio" not in grid:
            return {}
        x = self.x_of(conditions, curves)
        y = self.curve_values(conditions, curves, "p_ratio")
        g = np.asarray(grid["p_ratio"], float)
        if scalars["liquefied"] and g.max() > x[-1]:
            # liquefied: the envelope holds its last value up to the grid's end (class docstring)
            x, y = np.append(x, g.max()), np.append(y, y[-1])
        return curve_points(name, "p_ratio", g, x, y, self.x_label, self.x_scale)

    def scalar_features(self, conditions, curves):
        p = np.asarray(curves["p"], float)
        f = cyclic_features(np.asarray(curves["cycle"], float), p, np.asarray(curves["q"], float),
                            np.asarray(curves["shear_strain"], float), p0=float(conditions.get("p0", p[0])))
        nliq = f["cycles_to_liquefaction"]
        # censored at the cycles run: a model that does not liquefy scores its run length
        f["cycles_to_liquefaction"] = nliq if nliq is not None and math.isfinite(nliq) else f["cycles_done"]
        # the residual takes the mean single amplitude after liquefaction (NaN, left out, if none)
        f["strain_amplitude_after"] = f["strain_amplitude_after_mean"]
        return f


SPEC = register(ProtocolSpec(
    kind="cyclic_biaxial", config_class=CyclicBiaxial, run_config=run_cyclic_config, run_sample=_run_sample,
    features=COLUMNS, sections={"sample": CyclicSample, "engine": EngineSection, "loading": CyclicBiaxial},
    dims=(2,), adapter=CyclicAdapter(),
    description="undrained (constant-volume) cyclic biaxial test on discs, stress or strain cycles"))
