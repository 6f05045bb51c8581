"""Drained triaxial compression in a box of rigid walls (report section 3.2): spheres (3D,
kind ``drained_triaxial``, alias ``triaxial``) and discs (2D, kind ``drained_biaxial``, the same
protocol on a cheap disc sample for quick studies).

Protocol (:class:`DrainedTriaxialTest`, entry point :func:`drained_triaxial`)
    The lateral walls hold sigma3 by the servo of :mod:`liquefy.walls` (YADE's
    TriaxialStressController, with a feed-forward of each wall's mean velocity over the last block
    of steps, so that the lag of a moving wall does not grow with the time step); the two walls
    normal to the loading axis (z in 3D, y in 2D by default) move towards each other at equal
    speed, in velocity mode. Before every block of steps their speed is set from the current
    height H so that over the block

      * ``rate_mode = "true"`` (default, as YADE's TriaxialStressController, whose wall speed is
        strainRate x current height): H_new = H exp(-rate T), i.e. a constant true (logarithmic)
        strain rate -d ln H / dt = rate; the engineering strain rate then falls as
        rate (1 - eps_a), to 0.75 rate at eps_a = 25 %;
      * ``rate_mode = "engineering"``: H_new = H - rate H0 T, i.e. a constant displacement rate
        as in a lab press, d eps_a / dt = rate.

    The test stops when the axial strain reaches ``max_strain`` (default 0.25). The driver
    (:func:`liquefy.driver.run_protocol`) does the output, the bar, Ctrl-C and meta.json.

Loading rate
    From a target inertial number I = rate d50 sqrt(rho / p) (:mod:`liquefy.inertial`; d50 the
    median particle diameter by number, rho the grain density) evaluated at p = sigma3, the lowest
    mean stress of a compression test, so the inertial number stays at or below the target
    throughout. Default I = 1e-3 (the usual quasi-static bound; the history records I as the test
    runs). For the up-scaled KFS sample (d50 1.1 mm) at 100 kPa this is a strain rate of ~5 1/s,
    25 % strain in ~0.05 s of simulated time, ~5e4 time steps. A strain rate (``strain_rate``
    [1/s], e.g. the report's) can be given instead.

History (written row by row to ``OUTDIR/history.csv`` while the test runs; one row every
``record_every`` of axial strain)
    step, time [s]; eps_a = (H0 - H)/H0 [-] (engineering, compression positive);
    eps_v = (V0 - V)/V0 [-] from the wall positions (contraction positive, dilation negative; the
    area in 2D); eps_lat: mean lateral strain [-]; s_a, s_lat1, s_lat2: wall stresses [Pa] (in 2D
    both lateral columns hold the one lateral stress); q = s_a - mean(s_lat) [Pa];
    p = mean of the wall stresses [Pa] ((s_a + s_lat1 + s_lat2)/3 in 3D, (s_a + s_lat)/2 in 2D);
    eta = q/p; sigma3_error = mean(s_lat)/sigma3 - 1; e: void ratio; porosity; Z = 2C/N (all
    particles); Zm: mechanical coordination (``fabric.coordination.mechanical_coordination_number``;
    walls not counted); unbalanced: YADE's unbalanced-force ratio; I: inertial number with the
    current rate and p; rate [1/s] (true strain rate of the block).
Snapshots for ``fabric/`` every ``snapshot_every`` of axial strain (and at start and end) in
``OUTDIR/snapshots``; the final state in ``OUTDIR/final_state.npz`` (:func:`liquefy.io.load_state`).

TOML runner (:func:`run_triaxial_config`, called by ``liquefy run CONFIG.toml`` for
``[test] kind = "drained_triaxial"`` (or ``"triaxial"``), and for ``"drained_biaxial"`` on discs).
Sections and keys, SI units or strings with their unit (sigma3 = "100 kPa"), all optional; the
dataclasses below give every default and range
(``liquefy keys drained_triaxial`` prints them):

  [test]     kind (required); out: output folder; title: plot title
  [sample]   :class:`TriaxialSample` (:class:`BiaxialSample` for discs: n = 400): n, seed, scale,
             by, density, method ("servo"|"growth"); density control, one of (first given wins):
               ID0: target relative density: e_min/e_max are found by isotropic compression at
                    sigma3 with friction friction_min_deg (0) and friction_max_deg (60), unless
                    e_min and e_max are given; the target porosity is then reached from
                    friction_start_deg (30) by lowering the friction (REFD);
               porosity: target porosity, reached the same way;
               compaction_friction_deg (0): plain compression at that friction;
             compaction_rolling (false): keep the model's rolling resistance during compaction
             (default: compaction with linear + Coulomb only, as the report's e_min/e_max study);
             cache: path of the prepared sample (.npz; loaded if it exists, else written; default
             OUTDIR/sample.npz); limits_cache: path of the e_min/e_max JSON (default
             OUTDIR/limits.json)
  [model]    normal, tangential, rolling, damping, cohesion and [model.params] (the test's contact
             law, see ``liquefy.laws.describe_submodels()``; friction_deg is the test's friction)
  [engine]   damping (0.2, YADE local damping); threads (numba threads)
  [loading]  :class:`DrainedTriaxial`: sigma3 (1e5) [Pa]; max_strain (0.25); inertial_number (1e-3)
             or strain_rate [1/s]; rate_mode ("true"|"engineering"); axis (last axis);
             record_every (5e-4); snapshot_every (0.05); servo_cap (10): lateral wall speed cap as
             a multiple of the axial strain rate times the wall's box length; max_block (1000);
             consolidate (true); servo_follow (true): the lateral servo's feed-forward of each
             wall's motion (false: YADE's servo exactly)
  [compare]  (3D only) lab: name of a KFS drained test (e.g. "TMD17"): overlay it on the plots and
             write ``OUTDIR/errors.md`` with ``liquefy.features.error_table``

Outputs: history.csv, meta.json, snapshots/, final_state.npz, sample.npz and limits.json (the
caches above, unless pointed elsewhere), triaxial.png (q - eps_a and eps_v - eps_a;
``drained_triaxial(..., plot=True)`` or ``result.plot(path)`` in Python), and errors.md with
[compare]. ``liquefy keys drained_triaxial`` lists every key with its type, unit, default and range.

Sign convention (soil mechanics): compression and contraction positive. 3D: p = (s1 + s2 + s3)/3,
q = s1 - s3 (axial minus lateral); 2D: p = (s1 + s2)/2, q = s1 - s2.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from fabric.coordination import mechanical_coordination_number
from liquefy import features, measure
from liquefy.adapters import LoopAdapter, phi_2d, pick, thin
from liquefy.driver import Outcome, Protocol, RunRecord, run_protocol
from liquefy.gsd import DEFAULT_SCALE
from liquefy.inertial import inertial_number as _inertial_number
from liquefy.inertial import inertial_strain_rate, median_diameter
from liquefy.laws import ContactModel
from liquefy.options import SOIL_STRESS, EngineSection, Options, option
from liquefy.compression import isotropic_compression
from liquefy.void_ratio import VoidRatioLimits
from liquefy import protocols
from liquefy.pluviation import pluviation_height_option
from liquefy.tamping import preparation_option, tamping_cohesion_option, tamping_pressure_option
from liquefy.protocols import ProtocolSpec, register
from liquefy.sample import prepare_sample

COLUMNS = ("step", "time", "eps_a", "eps_v", "eps_lat", "s_a", "s_lat1", "s_lat2", "q", "p", "eta",
           "sigma3_error", "e", "porosity", "Z", "Zm", "unbalanced", "I", "rate")
_POS = dict(low=0.0, high=math.inf, low_open=True, high_open=True)


@dataclass
class DrainedTriaxial(Options):
    """Parameters of the drained triaxial (3D) / biaxial (2D) test: the ``[loading]`` section."""

    section: ClassVar[str] = "loading"
    sigma3: float = option(1e5, **_POS, unit="Pa", plausible=SOIL_STRESS,
                           doc="lateral (confining) stress held by the servo")
    max_strain: float = option(0.25, low=0.0, high=0.9, low_open=True, unit="-",
                               doc="axial strain at which the test stops (a fraction: 0.25 = 25 %)")
    inertial_number: float = option(1e-3, low=0.0, high=1.0, low_open=True,
                                    doc="target I = rate d50 sqrt(rho/sigma3) (used without strain_rate)")
    strain_rate: float | None = option(None, type=float, **_POS, unit="1/s", doc="axial strain rate (None: from I)")
    rate_mode: str = option("true", choices=("true", "engineering"), doc="constant true or engineering rate")
    axis: int | None = option(None, type=int, low=0, high=2, doc="loading axis (None: the last, z in 3D, y in 2D)")
    record_every: float = option(5e-4, low=0.0, high=1.0, low_open=True, unit="-",
                                 doc="axial strain between history rows")
    snapshot_every: float = option(0.05, low=0.0, high=1.0, unit="-", doc="axial strain between snapshots (0: none)")
    servo_cap: float = option(10.0, **_POS, doc="lateral wall speed cap / (rate x box length)")
    max_block: int = option(1000, low=1, high=10**9, doc="most steps between wall-speed updates")
    servo_follow: bool = option(True, doc="feed the lateral walls' mean velocity of the last block forward into "
                                          "their servo (false: YADE's servo exactly, whose stress error grows with dt)")
    consolidate: bool = option(True, doc="first bring the sample to a quasi-static isotropic state at sigma3")


@dataclass
class TriaxialSample(Options):
    """The ``[sample]`` section (:func:`liquefy.sample.prepare_sample` at p0 = sigma3)."""

    section: ClassVar[str] = "sample"
    n: int = option(8000, low=2, high=10**8, doc="number of particles")
    seed: int = option(1, low=0, high=2**63 - 1, doc="seed of the random cloud (the same seed, the same sample)")
    scale: float = option(DEFAULT_SCALE, **_POS, doc="up-scaling of the KFS sieve curve")
    by: str = option("mass", choices=("mass", "number"), doc="sieve curve by mass or by number")
    density: float = option(2660.0, **_POS, unit="kg/m3", doc="grain density")
    method: str = option("servo", choices=("servo", "growth"), doc="isotropic compression method")
    ID0: float | None = option(None, type=float, low=0.0, high=1.0, doc="target relative density")
    porosity: float | None = option(None, type=float, low=0.0, high=1.0, low_open=True, high_open=True,
                                    doc="target porosity")
    e_min: float | None = option(None, type=float, low=0.0, low_open=True, doc="given e_min (with e_max)")
    e_max: float | None = option(None, type=float, low=0.0, low_open=True, doc="given e_max (with e_min)")
    compaction_friction_deg: float = option(0.0, low=0.0, high=90.0, high_open=True, unit="deg",
                                            doc="plain compression at this friction (without ID0/porosity)")
    friction_start_deg: float = option(30.0, low=0.0, high=90.0, high_open=True, unit="deg",
                                       doc="REFD start friction")
    friction_min_deg: float = option(0.0, low=0.0, high=90.0, high_open=True, unit="deg", doc="e_min friction")
    friction_max_deg: float = option(60.0, low=0.0, high=90.0, high_open=True, unit="deg", doc="e_max friction")
    compaction_rolling: bool = option(False, doc="keep the model's rolling resistance during compaction")
    preparation: str = preparation_option()
    tamping_pressure: float | None = tamping_pressure_option()
    tamping_cohesion: float | None = tamping_cohesion_option()
    pluviation_height: float | None = pluviation_height_option()
    cache: str | None = option(None, type=str, doc="prepared sample .npz (default OUTDIR/sample.npz)")
    limits_cache: str | None = option(None, type=str, doc="e_min/e_max JSON (default OUTDIR/limits.json)")


@dataclass
class BiaxialSample(TriaxialSample):
    """The ``[sample]`` section of a drained biaxial (disc) test: as :class:`TriaxialSample`, 400 discs."""

    n: int = option(400, low=2, high=10**8, doc="number of discs")


@dataclass
class CompareSection(Options):
    """The ``[compare]`` section of the shear tests: the KFS test of the same kind to overlay and score."""

    section: ClassVar[str] = "compare"
    lab: str | None = option(None, type=str, doc="KFS test name of the same kind: TMDk (drained), TMUk (undrained), "
                                                 "OEk (oedometer)")

    def __post_init__(self):
        super().__post_init__()
        if self.lab is not None:   # the data are outside liquefy: checked with the config, before any work
            from . import kfs
            try:
                kfs.require([self.lab], kfs.kind_of(self.lab))
            except FileNotFoundError as exc:
                raise ValueError(f"[compare] lab = {self.lab!r}: {exc}") from None


def history_column(name: str) -> property:
    """A read-only attribute of a result that is the column ``name`` of its ``history`` ((K,) array)."""
    return property(lambda self: self.history[name], doc=f"history['{name}'] ((K,) array)")


@dataclass
class ShearResult:
    """What the result of every shear test holds (the drained, undrained and oedometer tests):
    strain_rate [1/s] (true, or engineering per a drained test's rate_mode); inertial_number: the
    target at the consolidation stress; d50: median diameter by number [m] (of the inertial number);
    steps; wallclock_s; stopped_because; outdir (None if nothing written); history: {column: (K,)
    array}; cpu_s (CPU time of this process; on a shared machine wall-clock > CPU)."""

    strain_rate: float
    inertial_number: float
    d50: float
    steps: int
    wallclock_s: float
    stopped_because: str
    outdir: str | None
    history: dict = field(repr=False, default_factory=dict)
    cpu_s: float = math.nan

    @classmethod
    def of(cls, test, run: RunRecord, **own):
        """The result of the protocol ``test`` (a :class:`ShearTest`) after ``run``, with the
        subclass's own fields ``own``."""
        return cls(test.rate, test.inertial_number, test.d50, run.steps, run.wallclock_s, run.stopped_because,
                   run.outdir, run.history, run.cpu_s, **own)


@dataclass(kw_only=True)
class TriaxialResult(ShearResult):
    """Outcome of :func:`drained_triaxial`: a :class:`ShearResult` (history columns in the module
    docstring) with sigma3 [Pa] and rate_mode ('true' | 'engineering')."""

    sigma3: float
    rate_mode: str

    def plot(self, path=None, title: str | None = None, lab=None) -> Path:
        """q - eps_a and eps_v - eps_a (:func:`plot_triaxial`) as a PNG at ``path`` (default
        ``OUTDIR/triaxial.png``), with an optional lab curve ``lab`` (eps_a, q, eps_v; e.g.
        ``src3d.kfs.read_drained("TMD17")``) dashed; returns the path."""
        if path is None:
            if self.outdir is None:
                raise ValueError("result.plot() needs a path: the test wrote no output folder (outdir=None)")
            path = Path(self.outdir) / "triaxial.png"
        label = f"{self.sigma3 / 1e3:g} kPa"
        name = getattr(lab, "name", "lab")
        return plot_triaxial({label: self}, path, labs={name: lab} if lab is not None else None,
                             title=title or f"drained test, sigma3 = {self.sigma3 / 1e3:g} kPa")

    # the curve interface of liquefy.features.compare_drained
    eps_a = history_column("eps_a")
    eps_v = history_column("eps_v")
    q = history_column("q")
    p = history_column("p")


def mechanical_coordination(sim) -> float:
    """Zm of the current contacts (walls not counted): ``fabric``'s definition (Thornton 2000)."""
    mask = sim.touching()
    return mechanical_coordination_number(np.stack([sim.pi[mask], sim.pj[mask]], axis=1), sim.particles.n)


def shear_row(sim, axis, h0, v0, l0, d50, rate) -> tuple[dict, float]:
    """The history columns every shear test records (the drained and the undrained triaxial test),
    and the mean lateral stress [Pa]: strains from the wall positions against the start of shearing
    (h0 [m], v0 [m^3], l0 (dim,) [m]), wall stresses, p, q, eta, fabric and the inertial number at
    the strain rate ``rate`` [1/s] for the median diameter ``d50`` [m]."""
    s = measure.wall_stresses(sim)
    lat = [a for a in range(sim.dim) if a != axis]
    lengths = sim.walls.lengths
    s_lat = s[lat]
    p = float(s.mean())
    q = float(s[axis] - s_lat.mean())
    v = sim.walls.volume()
    return {
        "step": sim.nstep, "time": sim.time,
        "eps_a": float((h0 - lengths[axis]) / h0),
        "eps_v": float((v0 - v) / v0),
        "eps_lat": float(np.mean((l0[lat] - lengths[lat]) / l0[lat])),
        "s_a": float(s[axis]), "s_lat1": float(s_lat[0]), "s_lat2": float(s_lat[-1]),
        "q": q, "p": p, "eta": q / p if p > 0 else math.nan,
        "e": measure.void_ratio(sim), "Z": measure.coordination(sim), "Zm": mechanical_coordination(sim),
        "unbalanced": measure.unbalanced_force(sim),
        "I": _inertial_number(rate, d50, sim.particles.density, p), "rate": rate, "volume": v,
    }, float(s_lat.mean())


def _row(sim, axis, h0, v0, l0, sigma3, d50, rate):
    row, s_lat = shear_row(sim, axis, h0, v0, l0, d50, rate)
    del row["volume"]
    return {**row, "sigma3_error": s_lat / sigma3 - 1.0, "porosity": measure.porosity(sim)}


class ShearTest(Protocol):
    """What the drained and the undrained triaxial tests share: the loading axis, the consolidation
    before shearing, the strain rate from the inertial number, the start geometry and the history
    cadence, a snapshot every ``snapshot_every`` of |eps_a|, and the time step re-estimated every 50
    rows (contacts change the stiffness it depends on). Subclasses set ``kind``, ``columns`` and
    ``bar_format`` and write the walls of a block (:meth:`next_block`) and a row (:meth:`_record`).
    ``self.strain`` is the strain the test runs to max_strain in (|eps_a|)."""

    shear_test = True
    stop_reasons = {"max_strain": "the axial strain reached max_strain"}
    bar_unit = "%"
    #: the largest relative deviation of a wall stress from the target of a consolidated sample
    consolidated_tol = 0.01

    def __init__(self, loading):
        self.c = loading
        self.bar_total = round(100 * loading.max_strain, 3)

    def _axis(self, sim) -> int:
        axis = sim.dim - 1 if self.c.axis is None else self.c.axis
        if not 0 <= axis < sim.dim:
            raise ValueError(f"[loading] axis = {axis!r} must be an integer in [0, {sim.dim - 1}]")
        self.axis = axis
        return axis

    def _consolidate(self, sim, stress: float, name: str) -> None:
        """Bring the sample to ``stress`` [Pa] on every wall first, unless ``consolidate`` is off or
        it is there already (a fresh sample, nstep 0, always is consolidated)."""
        if not self.c.consolidate:
            return
        s = measure.wall_stresses(sim)
        if sim.nstep == 0 or not np.all(np.abs(s / stress - 1.0) < self.consolidated_tol):
            res = isotropic_compression(sim, stress)
            if not res.converged:
                raise RuntimeError(f"could not consolidate the sample at {name} = {stress:g} Pa: {res}")

    def _set_rate(self, sim, stress: float) -> None:
        """The strain rate [1/s]: ``strain_rate``, or the one of ``inertial_number`` at ``stress`` [Pa]."""
        c = self.c
        self.d50 = d50 = median_diameter(sim.particles.radius)
        rho = sim.particles.density
        if c.strain_rate is None:
            self.rate = inertial_strain_rate(c.inertial_number, d50, rho, stress)
            self.inertial_number = c.inertial_number
        else:
            self.rate = c.strain_rate
            self.inertial_number = _inertial_number(self.rate, d50, rho, stress)

    def _start_geometry(self, sim) -> None:
        """The time step, the box at the start of shearing and the steps between rows."""
        sim.dt = sim.estimate_timestep()
        self.l0 = sim.walls.lengths.copy()
        self.h0 = float(self.l0[self.axis])
        self.v0 = sim.walls.volume()
        self._cadence(sim)

    def _cadence(self, sim) -> None:
        self.steps_per_record = max(1, int(math.ceil(self.c.record_every / (self.rate * sim.dt))))
        self.block = min(self.steps_per_record, int(self.c.max_block))

    def _first(self, row: dict, info: dict) -> Outcome:
        """The begin() outcome: the first row, the start snapshot, the counters."""
        c = self.c
        self.nrows = 1
        self.strain = 0.0
        self.since_record = 0
        self.next_snap = 0.0
        snaps = []
        if c.snapshot_every:
            snaps.append({"eps_a": 0.0, "q": row["q"], "p": row["p"]})
            self.next_snap = c.snapshot_every
        return Outcome(rows=[row], snapshots=[*snaps], meta=info)

    def _block_size(self) -> int:
        return min(self.block, self.steps_per_record - self.since_record)

    def _after(self, sim, nb: int, eps_a: float, status) -> Outcome:
        """after_block's common part, with the signed axial strain ``eps_a`` of the walls now:
        a row (``self._record(sim)``) every ``steps_per_record`` steps and at the end, the progress,
        ``status(row)`` for the bar, snapshots, the time step refreshed, the stop at max_strain."""
        c = self.c
        self.since_record += nb
        self.strain = strain = self.sign * eps_a
        out = Outcome()
        done = strain >= c.max_strain - 1e-9
        if self.since_record >= self.steps_per_record or done:
            self.since_record = 0
            row = self._record(sim)
            out.rows.append(row)
            self.nrows += 1
            out.progress = round(100 * min(strain, c.max_strain), 3)
            out.status = status(row)
            if c.snapshot_every and strain >= self.next_snap - 1e-12:
                out.snapshots.append({"eps_a": eps_a, "q": row["q"], "p": row["p"]})
                while self.next_snap <= strain + 1e-12:
                    self.next_snap += c.snapshot_every
            if self.nrows % 50 == 0:
                sim.dt = sim.estimate_timestep()
                self._cadence(sim)
        if done:
            out.stop = "max_strain"
        return out

    def finish(self, sim, stopped: str) -> Outcome:
        """The end snapshot (unless one was just taken or the test was interrupted); walls at rest."""
        out = Outcome()
        c = self.c
        if stopped != "interrupted" and c.snapshot_every and self.next_snap - c.snapshot_every < self.strain - 1e-9:
            out.snapshots.append({"eps_a": self.sign * self.strain, "q": self.last["q"], "p": self.last["p"]})
        for k in self._walls_to_stop(sim):
            sim.walls.set_velocity(k, 0.0)
        return out

    def _walls_to_stop(self, sim):
        """The walls set at rest when the test ends (all of them; a servo test keeps its servo)."""
        return range(2 * sim.dim)


class DrainedTriaxialTest(ShearTest):
    """The protocol: lateral walls on the servo at sigma3, axial walls at the strain rate, one row
    every ``record_every`` of axial strain, stop at ``max_strain`` (module docstring)."""

    kind = "drained_triaxial"
    columns = COLUMNS
    bar_format = "{l_bar}{bar}| {n:.2f}/{total} % eps_a [{elapsed}<{remaining}{postfix}]"
    sign = 1.0  # compression

    def begin(self, sim) -> Outcome:
        c = self.c
        axis = self._axis(sim)
        self.kind = "drained_triaxial" if sim.dim == 3 else "drained_biaxial"
        sigma3 = c.sigma3
        self._set_rate(sim, sigma3)
        self._consolidate(sim, sigma3, "sigma3")
        self._start_geometry(sim)
        self.lat_walls = [k for k in range(2 * sim.dim) if k // 2 != axis]
        info = {"sigma3": sigma3, "strain_rate": self.rate, "rate_mode": c.rate_mode,
                "inertial_number": self.inertial_number, "d50": self.d50, "density": sim.particles.density,
                "axis": axis, "max_strain": c.max_strain, "dt": sim.dt, "n": sim.particles.n, "dim": sim.dim,
                "model": sim.model.to_dict(), "local_damping": sim.damping, "loading": asdict(c),
                "steps_per_record": self.steps_per_record, "block": self.block, "H0": self.h0, "V0": self.v0}
        return self._first(self._record(sim), info)

    def _set_lateral(self, sim):
        lengths = sim.walls.lengths
        for k in self.lat_walls:
            sim.walls.set_stress(k, self.c.sigma3, self.c.servo_cap * self.rate * lengths[k // 2])

    def _record(self, sim):
        h = float(sim.walls.lengths[self.axis])
        rate = self.rate if self.c.rate_mode == "true" else self.rate * self.h0 / h  # true strain rate now
        self.last = _row(sim, self.axis, self.h0, self.v0, self.l0, self.c.sigma3, self.d50, rate)
        # at every row, keep the servo cap proportional to the current box
        self._set_lateral(sim)
        return self.last

    def next_block(self, sim) -> int:
        c, axis, h0, rate, w = self.c, self.axis, self.h0, self.rate, sim.walls
        h = float(w.lengths[axis])
        nb = self._block_size()
        # shorten the last block so that it ends on max_strain at the full rate
        h_end = h0 * (1.0 - c.max_strain)
        dh_step = h * -math.expm1(-rate * sim.dt) if c.rate_mode == "true" else rate * h0 * sim.dt
        nb = max(1, min(nb, int(math.ceil((h - h_end) / dh_step - 1e-9))))
        T = nb * sim.dt
        if c.rate_mode == "true":
            h_new = h * math.exp(-rate * T)
        else:
            h_new = h - rate * h0 * T
        h_new = max(h_new, h_end)  # land on max_strain exactly
        v = 0.5 * (h - h_new) / T
        w.set_velocity(2 * axis, v)
        w.set_velocity(2 * axis + 1, -v)
        self.block_start = w.pos.copy()
        return nb

    def after_block(self, sim, nb: int) -> Outcome:
        c, w = self.c, sim.walls
        if c.servo_follow:  # the lateral servo's feed-forward: each wall's mean velocity over this block
            for k in self.lat_walls:
                w.follow(k, float(w.pos[k] - self.block_start[k]), nb, sim.dt)
        return self._after(sim, nb, (self.h0 - float(w.lengths[self.axis])) / self.h0, lambda row: (
            f"p={row['p'] / 1e3:.1f} kPa q={row['q'] / 1e3:.1f} kPa ev={100 * row['eps_v']:.2f}%"))

    def _walls_to_stop(self, sim):
        return (2 * self.axis, 2 * self.axis + 1)

    def finish(self, sim, stopped: str) -> Outcome:
        out = super().finish(sim, stopped)
        for k in self.lat_walls:  # a plain servo again (the sample is left at rest)
            sim.walls.feed[k] = 0.0
        return out

    def result(self, run: RunRecord) -> TriaxialResult:
        return TriaxialResult.of(self, run, sigma3=self.c.sigma3, rate_mode=self.c.rate_mode)


def drained_triaxial(sim, sigma3: float | str | DrainedTriaxial | None = None, *, outdir=None,
                     meta: dict | None = None, save_final_state: bool = True, progress: bool = True, on_block=None,
                     plot: bool = False, overwrite: bool | None = None, **params) -> TriaxialResult:
    """Drained triaxial (3D) or biaxial (2D) compression at constant lateral stress ``sigma3`` [Pa].

    sim: a prepared sample (walls around it; its contact law is the test's law);
    sigma3: the lateral stress [Pa] (or a string with a unit, "100 kPa"), or a whole
    :class:`DrainedTriaxial`; ``params``: its other keys
    (axis, max_strain, inertial_number (target I at p = sigma3, used when ``strain_rate`` [1/s] is
    None), rate_mode ('true' or 'engineering'), record_every / snapshot_every (axial strain between
    history rows / snapshots), servo_cap, max_block, consolidate: first bring the sample to a
    quasi-static isotropic state at sigma3 if it is not there (every axis within 1 %));
    outdir: output folder (history.csv, meta.json, snapshots/, final_state.npz with
    ``save_final_state``) or None; a folder holding another run's results is refused unless
    ``overwrite`` (which clears it); progress: tqdm bar with eps_a, p and q; on_block: driver
    hook; plot: write ``OUTDIR/triaxial.png`` (:meth:`TriaxialResult.plot`).
    Ctrl-C stops the test cleanly (``stopped_because = "interrupted"``).
    Returns a :class:`TriaxialResult` (its eps_a, eps_v, q, p arrays feed ``liquefy.features.compare_drained``).
    """
    if isinstance(sigma3, DrainedTriaxial):
        loading = sigma3.replace(**params) if params else sigma3
    else:
        loading = DrainedTriaxial(**({"sigma3": sigma3} if sigma3 is not None else {}), **params)
    if plot and outdir is None:
        raise ValueError("plot=True needs an outdir; without one call result.plot(path)")
    res = run_protocol(sim, DrainedTriaxialTest(loading), outdir, progress=progress, meta=meta,
                       save_final_state=save_final_state, on_block=on_block, overwrite=overwrite)
    if plot:
        res.plot()
    return res


# ------------------------------------------------------------------------------------ plots
def plot_triaxial(curves: dict, path, labs: dict | None = None, title: str | None = None) -> Path:
    """q - eps_a and eps_v - eps_a side by side (PNG).

    curves: {label: curve with eps_a [-], q [Pa], eps_v [-]} (a TriaxialResult, a history dict...);
    labs: {label: lab curve} drawn as dashed lines in the same colour order; axes in % and kPa,
    eps_v > 0 contraction.
    """
    from liquefy.plots import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    def get(c, k):
        return np.asarray(c[k] if isinstance(c, dict) else getattr(c, k), dtype=float)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.3))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (name, c) in enumerate(curves.items()):
        col = colours[i % len(colours)]
        a1.plot(100 * get(c, "eps_a"), get(c, "q") / 1e3, color=col, lw=1.6, label=f"DEM {name}")
        a2.plot(100 * get(c, "eps_a"), 100 * get(c, "eps_v"), color=col, lw=1.6, label=f"DEM {name}")
    for i, (name, c) in enumerate((labs or {}).items()):
        col = colours[i % len(colours)]
        a1.plot(100 * get(c, "eps_a"), get(c, "q") / 1e3, "--", color=col, lw=1.2, label=f"lab {name}")
        a2.plot(100 * get(c, "eps_a"), 100 * get(c, "eps_v"), "--", color=col, lw=1.2, label=f"lab {name}")
    a1.set_xlabel("axial strain eps_a [%]")
    a1.set_ylabel("deviator stress q = s1 - s3 [kPa]")
    a2.set_xlabel("axial strain eps_a [%]")
    a2.set_ylabel("volumetric strain eps_v [%] (contraction > 0)")
    a2.invert_yaxis()
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.set_xlim(left=0)
    a1.legend(fontsize=7, ncol=2)
    return save_figure(fig, path, title, dpi=130)


# ------------------------------------------------------------------------------------ TOML runner
def prepare_from_section(s: TriaxialSample, eng: EngineSection, model: ContactModel, dim: int, stress: float,
                         outdir: Path):
    """The sample a ``[sample]`` section describes (:func:`liquefy.sample.prepare_sample` at ``stress``
    [Pa] with the test law ``model``), caches defaulting to ``outdir``/sample.npz and limits.json;
    returns (sim, info). Shared by the drained and the undrained (constant-volume) runners."""
    limits = None
    if s.e_min is not None or s.e_max is not None:
        if s.e_min is None or s.e_max is None:
            raise ValueError("[sample] needs both e_min and e_max, or neither")
        limits = VoidRatioLimits(s.e_min, s.e_max, stress, s.n)
    sim, info = prepare_sample(
        dim, s.n, stress, model, log=print, seed=s.seed, scale=s.scale, by=s.by, density=s.density,
        damping=eng.damping, method=s.method, ID0=s.ID0, porosity=s.porosity, limits=limits,
        compaction_friction_deg=s.compaction_friction_deg, friction_start_deg=s.friction_start_deg,
        friction_min_deg=s.friction_min_deg, friction_max_deg=s.friction_max_deg,
        compaction_rolling=s.compaction_rolling, cache=s.cache if s.cache is not None else outdir / "sample.npz",
        preparation=s.preparation, tamping_pressure=s.tamping_pressure, tamping_cohesion=s.tamping_cohesion,
        pluviation_height=s.pluviation_height,
        limits_cache=s.limits_cache if s.limits_cache is not None else outdir / "limits.json",
        own_cache=s.cache is None)
    if abs(sim.damping - eng.damping) > 0:
        sim.damping = eng.damping
    return sim, info


def sample_of_config(sec: dict, dim: int, stress: float, outdir: Path):
    """The prepared sample of a parsed shear-test config (``[sample]``, ``[engine]``, ``[model]``)
    at the isotropic ``stress`` [Pa], with ``outdir`` made; returns (sim, sample info)."""
    outdir.mkdir(parents=True, exist_ok=True)
    sec["engine"].apply_threads()
    return prepare_from_section(sec["sample"], sec["engine"], sec["law"], dim, stress, outdir)


def score_against_lab(sec: dict, res, outdir: Path, read, compare, table) -> dict | None:
    """With ``[compare] lab``: the lab test of that name (``read(name)``, e.g.
    :func:`src3d.kfs.read_drained`) scored against ``res`` by ``compare(res, lab)`` (e.g.
    :func:`liquefy.features.compare_drained`), the error table ``table({name: errors})`` printed and
    written to OUTDIR/errors.md; returns {lab name: lab curve}, or None without a lab."""
    cmp_ = sec.get("compare")
    if cmp_ is None or cmp_.lab is None:
        return None
    lab = read(cmp_.lab)
    text = table({lab.name: compare(res, lab)})
    (outdir / "errors.md").write_text(text)
    print(text)
    return {lab.name: lab}


def run_triaxial_config(cfg: dict, outdir, sec: dict) -> TriaxialResult:
    """Run the drained triaxial (``kind = "drained_triaxial"``/``"triaxial"``, spheres) or biaxial
    (``"drained_biaxial"``, discs) test a TOML config describes (keys in the module docstring);
    results go to ``outdir``. Returns the :class:`TriaxialResult`."""
    dim = 2 if protocols.get(cfg["test"]["kind"]) is SPEC_2D else 3
    ld = sec["loading"]
    sigma3 = ld.sigma3
    outdir = Path(outdir)
    sim, info = sample_of_config(sec, dim, sigma3, outdir)
    print(f"shearing at sigma3 = {sigma3 / 1e3:g} kPa to eps_a = {100 * ld.max_strain:g} % ...", flush=True)
    res = drained_triaxial(sim, ld, outdir=outdir, meta={"config": cfg, "sample": info})
    from . import kfs
    labs = score_against_lab(sec, res, outdir, kfs.read_drained, features.compare_drained, features.error_table)
    name = "drained triaxial" if dim == 3 else "drained biaxial"
    id_text = f"ID = {info.ID:.2f}" if math.isfinite(info.ID) else f"e0 = {info.e0:.3f}"
    title = sec["test"].title or f"{name}, sigma3 = {sigma3 / 1e3:g} kPa, {id_text}"
    png = res.plot(outdir / "triaxial.png", title=title, lab=next(iter(labs.values())) if labs else None)
    print(f"{name} to eps_a = {100 * res.eps_a[-1]:.1f} % ({res.steps} steps, rate {res.strain_rate:.3g} 1/s, "
          f"I = {res.inertial_number:.2g}); history {outdir / 'history.csv'}, plot {png}")
    return res


def _run_sample(sim, loading: DrainedTriaxial, outdir=None, progress: bool = False) -> TriaxialResult:
    return drained_triaxial(sim, loading, outdir=outdir, progress=progress, save_final_state=outdir is not None)



# ------------------------------------------------------------------------------------ the loop's adapter
class DrainedAdapter(LoopAdapter):
    """The calibration loop's view of a drained triaxial (3D) / biaxial (2D) test at sigma3
    (:mod:`liquefy.adapters`): E50, q_peak, eps_a_peak, dilatancy_max, eps_v_max
    (:func:`liquefy.features.drained_features`) and the q and volumetric-strain curves at a few
    axial strains. phi_peak is a function of q_peak at a known sigma3 and phi_end nearly of the last
    q point, so both are reported (:meth:`scalar_features`) but not counted in the residual: each
    piece of information enters once. 3D: p = sigma3 + q/3, sin phi = 3 eta / (6 + eta); 2D: p =
    sigma3 + q/2, sin phi = eta / 2."""

    columns = ("axial_strain", "q", "volumetric_strain")
    residual_keys = ("E50", "q_peak", "eps_a_peak", "dilatancy_max", "eps_v_max")
    curve_columns = ("q", "volumetric_strain")
    kfs_has_density = True

    def __init__(self, dim: int):
        self.dim = dim
        self.kfs_prefix = "TMD" if dim == 3 else None   # the KFS drained tests are triaxial
        q, ev = (("q = s1 - s3", "volumetric strain eps_v") if dim == 3
                 else ("q = s1 - s2", "areal (2D volumetric) strain eps_v"))
        self.axes = (("axial_strain", "q", "axial strain eps_a [%]", f"deviator stress {q} [kPa]", 100.0, 1e-3),
                     ("axial_strain", "volumetric_strain", "axial strain eps_a [%]",
                      f"{ev} [%]\n(contraction > 0, dilation < 0)", 100.0, 100.0))

    def read_kfs(self, name):
        from . import kfs
        t = kfs.read_drained(name)
        prog = kfs.test_programme()[t.name]
        return ({"sigma3": prog.sigma3_0, "e0": prog.e0, "ID0": prog.ID0},
                {"axial_strain": t.eps1, "q": t.q, "volumetric_strain": t.epsv})

    def cache_inputs(self) -> dict:
        # the lateral servo's feed-forward changed every drained result: a cached run names it
        return {"servo_follow": bool(DrainedTriaxial.servo_follow)}

    def run(self, spec, sim, conditions, loading, stress, seed):
        h = spec.history(sim, {**pick(loading, self.loading_keys), "sigma3": stress, "consolidate": False,
                               "snapshot_every": 0.0})
        c = thin(h, ["eps_a", "q", "eps_v", "p"])
        return {"axial_strain": c["eps_a"], "q": c["q"], "volumetric_strain": c["eps_v"], "p": c["p"]}

    def scalar_features(self, conditions, curves):
        q = np.asarray(curves["q"], float)
        dim = self.dim_of(conditions)
        f = features.drained_features(np.asarray(curves["axial_strain"], float), q,
                                      np.asarray(curves["volumetric_strain"], float),
                                      self.stress_of(conditions) + q / dim)
        if dim == 2:
            f["phi_peak_deg"] = phi_2d(f["eta_peak"])
            f["phi_end_deg"] = phi_2d(f["eta_end"])
        return f


SPEC_3D = register(ProtocolSpec(
    kind="drained_triaxial", aliases=("triaxial",), config_class=DrainedTriaxial, run_config=run_triaxial_config,
    run_sample=_run_sample, features=COLUMNS, dims=(3,),
    sections={"sample": TriaxialSample, "engine": EngineSection, "loading": DrainedTriaxial,
              "compare": CompareSection}, adapter=DrainedAdapter(3),
    description="drained triaxial compression of spheres: sigma3 by servo, constant axial strain rate"))
SPEC_2D = register(ProtocolSpec(
    kind="drained_biaxial", config_class=DrainedTriaxial, run_config=run_triaxial_config,
    run_sample=_run_sample, features=COLUMNS, dims=(2,),
    sections={"sample": BiaxialSample, "engine": EngineSection, "loading": DrainedTriaxial},
    adapter=DrainedAdapter(2),
    description="the drained triaxial protocol on discs (2D): lateral stress by servo, axial strain rate"))
