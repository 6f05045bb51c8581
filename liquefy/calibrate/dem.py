"""DEM runs of the loop: a prepared sample per (grading, n, seed, initial state), one test per job.

A laboratory test becomes a DEM job in two steps.

1. **Sample** (:func:`prepared_sample`). The DEM sample depends on the grading, the number of
   particles, the seed, the initial density (e0, ID0 or a compaction friction) and the
   consolidation stress, never on the contact parameters under calibration (the report keeps one
   fabric through its parametric study for the same reason, and common random numbers need it:
   every parameter set is evaluated on the same packings). It is compacted with the fixed
   compaction law :data:`COMPACTION_MODEL` (linear + Coulomb at the engine defaults; density by
   the friction, REFD), or with a fixed law the caller names (``prepared_with``: the loop's
   starting model, for deposits of rolling-resistant grains), written to ``sample_dir`` under a hash of those inputs and reused by
   every evaluation. e0 is reached as the porosity e0 / (1 + e0) by REFD from 30 deg; ID0 needs
   e_min / e_max of the same cloud at the same pressure, computed once and cached beside it.
2. **Test** (:func:`run_test`, a module-level function so that process pools and Dask workers can
   call it). The sample is loaded, the model's contact law set, re-consolidated isotropically at
   the test's stress with that law, the effects that need a step of their own after
   consolidation get it (cohesion bonds are made then, as in cemented sand: an effect module
   declares ``after_consolidation(sim)``), and the protocol of the test kind runs in-process
   (:mod:`liquefy.protocols`). The job returns the curves (plain lists, a few hundred points).
   As an executor job (:func:`run_job`) a run that fails because of its inputs (start overlaps
   too large for the test, a consolidation that does not converge, a blow-up:
   :data:`INFEASIBLE`) returns a :class:`liquefy.calibrate.executor.Failed` record, so one bad parameter
   set is an infeasible point of a fit, not the end of a diagnosis; any other exception (a
   programming error) is raised. Failures are cached per :func:`code_version`.

Both steps run under one time-step rule (:class:`liquefy.Simulation`: ``engine["timestep_rule"]``,
default ``Simulation.default_timestep_rule``), and the rule is part of what a sample file and a job
are keyed by (:func:`liquefy.simulation.timestep_rule_inputs`: named unless it is the rule every cache
made before the option was made with, so those caches are reused only when that rule is asked for); a
drained test's key also names its lateral servo (:func:`servo_inputs`).

Everything that depends on the test kind comes from the kind's adapter
(:class:`liquefy.adapters.LoopAdapter`, ``protocols.get(kind).adapter``): the sample dimension,
the consolidation stress, the run, the features and the curve points. Features of a curve are
computed by the same adapter for the measurement and for the model, so a difference is never a
difference of definitions.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import warnings
from pathlib import Path

import numpy as np

from liquefy.checks import PhysicalMisuse
from liquefy.errors import RunFailed, SimulationBlowUp

from .executor import Failed, source_version


#: Exceptions of a DEM run that make its parameter set an infeasible point (not a programming error).
INFEASIBLE = (PhysicalMisuse, SimulationBlowUp, RunFailed)

#: The law samples are compacted with (density is set by its friction, REFD); not calibrated.
COMPACTION_MODEL = {"normal": "linear", "tangential": "coulomb", "params": {}}
#: REFD start friction [deg] (liquefy.sample.prepare_sample's default), and the start of a loose ID0
#: that 30 deg compacts too densely: the e_max friction of the limit void ratios.
REFD_START_DEG = 30.0
REFD_LOOSE_START_DEG = 60.0


def adapter_of(kind: str):
    """The loop adapter of a test kind (:class:`liquefy.adapters.LoopAdapter`); ValueError naming
    the kinds the loop can compare when the kind has none."""
    from liquefy import protocols
    spec = protocols.get(kind)
    if spec.adapter is None:
        raise ValueError(f"test kind {kind!r} has no DEM evaluation in the loop; kinds: {loop_kinds()}")
    return spec.adapter


def loop_kinds() -> list[str]:
    """Every registered test kind (and alias) the loop can compare: those with an adapter."""
    from liquefy import protocols
    return [k for k in protocols.kinds() if protocols.get(k).adapter is not None]


def dim_of(kind: str, conditions=None) -> int:
    """Sample dimension of a test (its kind's adapter; some kinds take it from ``conditions``)."""
    return adapter_of(kind).dim_of(conditions)


def stress_of(kind: str, conditions) -> float:
    """The consolidation stress [Pa] of a test: its kind's ``stress_key`` condition (sigma3 or p0)."""
    try:
        return adapter_of(kind).stress_of(conditions)
    except ValueError as exc:
        raise ValueError(f"a {kind} test: {exc}") from None


def _curve(material: dict):
    from liquefy.gsd import KFS, SieveCurve
    if material.get("diameters") is not None:
        return SieveCurve(np.asarray(material["diameters"], float), 100.0 * np.asarray(material["passing"], float),
                          name="user grading")
    if material.get("gsd", "kfs") not in ("kfs", None):
        raise ValueError(f"[material] gsd = {material.get('gsd')!r}: the built-in grading is 'kfs'")
    return KFS


def sample_inputs(material: dict, kind: str, conditions, n: int, seed: int, damping: float,
                  timestep_rule: str | None = None, prepared_with: dict | None = None) -> dict:
    """What a prepared sample depends on (and nothing else): its cache key. timestep_rule: the rule
    it is prepared under (None: the default; :func:`liquefy.simulation.timestep_rule_inputs`);
    prepared_with: the law it is prepared with (None: :data:`COMPACTION_MODEL`)."""
    from liquefy.simulation import timestep_rule_inputs
    density_keys = {k: conditions[k] for k in ("e0", "ID0", "compaction_friction_deg", "preparation",
                                               "tamping_pressure", "tamping_cohesion", "pluviation_height")
                    if k in conditions}
    if "ID0" in density_keys:  # REFD against e_min / e_max: its friction schedule too (e0: no limits, "factor")
        from liquefy.refd import preparation_inputs
        density_keys.update(preparation_inputs())
    return {"dim": dim_of(kind, conditions), "stress": stress_of(kind, conditions), "n": int(n), "seed": int(seed),
            "material": {k: v for k, v in material.items() if v is not None}, "density": density_keys,
            "damping": float(damping), "compaction_model": prepared_with or COMPACTION_MODEL,
            **timestep_rule_inputs(timestep_rule)}


def servo_inputs(kind: str, servo_follow: bool | None = None) -> dict:
    """What a cached run of a kind depends on besides its arguments (the kind adapter's
    ``cache_inputs``: the lateral servo's feed-forward of a drained test, {} for most kinds);
    ``servo_follow`` overrides the protocol default where the kind has that servo."""
    out = adapter_of(kind).cache_inputs()
    if servo_follow is not None and "servo_follow" in out:
        out["servo_follow"] = bool(servo_follow)
    return out


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=float).encode()).hexdigest()[:20]


def limits_path(material: dict, kind: str, conditions, n: int, seed: int, *, damping: float = 0.2,
                sample_dir, timestep_rule: str | None = None, prepared_with: dict | None = None) -> Path:
    """Where :func:`prepared_sample` keeps e_min / e_max of a test's cloud (JSON of
    ``liquefy.void_ratio.VoidRatioLimits``; written when the test's density is an ID0), found with the
    law the sample is prepared with (``prepared_with``, None: :data:`COMPACTION_MODEL`)."""
    from liquefy.limits import limits_inputs
    inputs = sample_inputs(material, kind, conditions, n, seed, damping, timestep_rule, prepared_with)
    return Path(sample_dir) / f"limits-{_hash({**inputs, 'density': limits_inputs()})}.json"


def sample_path(material: dict, kind: str, conditions, n: int, seed: int, *, damping: float = 0.2,
                sample_dir, timestep_rule: str | None = None, prepared_with: dict | None = None) -> Path:
    """Where :func:`prepared_sample` keeps the sample of these arguments (its .npz; the info beside it
    as .json), whether or not it has been prepared."""
    from liquefy.simulation import resolved_timestep_rule
    inputs = sample_inputs(material, kind, conditions, n, seed, damping, resolved_timestep_rule(timestep_rule),
                           prepared_with)
    return Path(sample_dir) / f"sample-{_hash(inputs)}.npz"


def prepared_sample(material: dict, kind: str, conditions, n: int, seed: int, *, damping: float = 0.2,
                    sample_dir, timestep_rule: str | None = None, find_limits: bool = False,
                    prepared_with: dict | None = None) -> tuple[Path, dict]:
    """Path of the prepared sample (.npz) and its info, preparing it on first use under
    ``timestep_rule`` (None: the default rule). find_limits: also find e_min / e_max of the cloud when
    the density is not an ID0 (saved at :func:`limits_path`, so the sample's ID can be reported); the
    sample itself is the same either way. prepared_with: the law (ContactModel dict) the sample is
    prepared with, None for :data:`COMPACTION_MODEL`. The loop sets it to its starting model's law when
    MODEL.toml asks (``[sample] prepared_with = "model"``), never to the parameters it fits (its samples
    must not depend on them), so that a deposit (air pluviation, moist tamping) is made of the grains it
    is sheared as (its rolling resistance included); e_min / e_max are found with
    that law without its rolling resistance, as every e_min / e_max (:func:`liquefy.sample.prepare_sample`),
    so an ID below 0 is a sample looser than the loosest compaction.

    The file name is a hash of :func:`sample_inputs`; it is written atomically (temporary file,
    then rename), so concurrent workers preparing the same sample do not corrupt it.
    Raises RuntimeError naming the test's conditions when the density cannot be reached.
    """
    from liquefy import io
    from liquefy.laws import ContactModel
    from liquefy.sample import prepare_sample
    from liquefy.simulation import resolved_timestep_rule, using_timestep_rule

    timestep_rule = resolved_timestep_rule(timestep_rule)
    inputs = sample_inputs(material, kind, conditions, n, seed, damping, timestep_rule, prepared_with)
    sample_dir = Path(sample_dir)
    path = sample_path(material, kind, conditions, n, seed, damping=damping, sample_dir=sample_dir,
                       timestep_rule=timestep_rule, prepared_with=prepared_with)
    info_path = path.with_suffix(".json")
    if path.exists() and info_path.exists():
        info = json.loads(info_path.read_text())
        if "e" in info and "e0" not in info:   # written before the key was named e0
            info["e0"] = info.pop("e")
        return path, info
    sample_dir.mkdir(parents=True, exist_ok=True)
    c = inputs["density"]
    kw = {}
    if "e0" in c:
        kw["porosity"] = float(c["e0"]) / (1.0 + float(c["e0"]))
    elif "ID0" in c:
        kw["ID0"] = float(c["ID0"])
        kw["limits_cache"] = limits_path(material, kind, conditions, n, seed, damping=damping, sample_dir=sample_dir,
                                         timestep_rule=timestep_rule, prepared_with=prepared_with)
    elif c.get("preparation") == "moist_tamping":
        kw.update({k: c[k] for k in ("preparation", "tamping_pressure", "tamping_cohesion") if k in c})
    elif c.get("preparation") == "air_pluviation":
        kw.update({k: c[k] for k in ("preparation", "pluviation_height") if k in c})
    else:
        kw["compaction_friction_deg"] = float(c.get("compaction_friction_deg", 0.0))
    if prepared_with is not None:
        kw["compaction_rolling"] = True   # the model's law whole: a deposit of the grains it is sheared as
    if find_limits and "ID0" not in kw:
        kw["find_limits"] = True
        kw["limits_cache"] = limits_path(material, kind, conditions, n, seed, damping=damping, sample_dir=sample_dir,
                                         timestep_rule=timestep_rule, prepared_with=prepared_with)
    scale = material.get("scale") if material.get("diameters") is None else 1.0
    # REFD starts at 30 deg; a loose ID0 lies above the porosity of that compaction, and then it
    # starts again from the e_max friction, whose packing is ID = 0 by definition (any ID0 in [0, 1]
    # is reachable from there). Samples that 30 deg reaches are made as before.
    starts = (REFD_START_DEG, REFD_LOOSE_START_DEG) if "ID0" in kw else (REFD_START_DEG,)
    for k, start in enumerate(starts):
        try:
            with warnings.catch_warnings(), using_timestep_rule(timestep_rule):
                if k < len(starts) - 1:  # "start from a higher friction": that is what the next try does
                    warnings.simplefilter("ignore")
                sim, info = prepare_sample(inputs["dim"], inputs["n"], inputs["stress"],
                                           ContactModel.from_dict(inputs["compaction_model"]), seed=inputs["seed"],
                                           scale=float(scale if scale is not None else 10.0),
                                           by=material.get("by") or "mass",
                                           density=float(material.get("density", 2660.0)), damping=damping,
                                           settle=False, gsd=_curve(material), friction_start_deg=start,
                                           friction_max_deg=REFD_LOOSE_START_DEG, **kw)
            break
        except RuntimeError as exc:
            if k == len(starts) - 1:
                raise RuntimeError(f"the DEM sample for a {kind} test at {conditions} (n = {n}, seed = {seed}) could "
                                   f"not be prepared: {exc}") from None
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    io.save_state(sim, tmp, made_of={"inputs": info["inputs"], "compaction_friction_deg": info.compaction_friction_deg})
    os.replace(tmp, path)
    info = {k: v for k, v in info.items() if k in ("e0", "porosity", "ID", "compaction_friction_deg")}
    tmp = info_path.with_name(f".{info_path.name}.{os.getpid()}")
    tmp.write_text(json.dumps(info))
    os.replace(tmp, info_path)
    return path, info


def try_prepare(material: dict, kind: str, conditions: dict, n: int, seed: int, damping: float, sample_dir,
                timestep_rule: str | None = None, prepared_with: dict | None = None) -> dict:
    """:func:`prepared_sample` as a job that reports instead of raising when the test's initial state
    cannot be reached: {"ok": True, "sample": info} or {"ok": False, "error": message}, each with
    "cpu_s", the CPU time of the call [s]."""
    import time
    c0 = time.process_time()
    try:
        out = {"ok": True, "sample": prepared_sample(material, kind, conditions, n, seed, damping=damping,
                                                     sample_dir=sample_dir, timestep_rule=timestep_rule,
                                                     prepared_with=prepared_with)[1]}
    except RuntimeError as exc:
        out = {"ok": False, "error": str(exc)}
    return {**out, "cpu_s": time.process_time() - c0}


def load_consolidated(path, model: dict, damping: float, stress: float, what: str, *,
                      timestep_rule: str | None = None):
    """The prepared sample at ``path`` made ready for a test with the contact law ``model``
    (ContactModel dict): the law, ``damping`` and the time-step rule set (None: the default
    rule, `liquefy.simulation.resolved_timestep_rule`), the time step re-estimated for the law (the
    sample was saved with the compaction law's step; a stiffer law, a higher modulus or Hertz,
    needs its own, or the run's start check refuses it), re-consolidated isotropically at
    ``stress`` [Pa] with the law (a stiffer or softer law is not in equilibrium on the compaction
    law's overlaps; with that law it is a no-op within the 1 % tolerance), the step after
    consolidation of every effect that declares one (cohesion bonds), and the time step re-estimated
    if the consolidation left it above the critical one. Raises `RunFailed`
    (naming ``what``) when the consolidation does not converge. Shared by the loop and studies."""
    from liquefy import effects, io
    from liquefy.checks import critical_timestep
    from liquefy.laws import ContactModel
    from liquefy.compression import isotropic_compression
    from liquefy.simulation import Simulation, resolved_timestep_rule

    rule = resolved_timestep_rule(timestep_rule)
    sim = io.load_state(path)
    sim.timestep_rule, sim.timestep_safety = rule, Simulation.TIMESTEP_SAFETY[rule]
    sim.damping = float(damping)
    law = ContactModel.from_dict(model)
    sim.model = law
    sim.dt = sim.estimate_timestep()
    res = isotropic_compression(sim, stress)
    if not res.converged:
        raise RunFailed(f"{what} did not consolidate at {stress:g} Pa with the model {law.to_dict()}: {res}")
    for slot, name in law.names().items():
        hook = getattr(effects.get(slot, name).module, "after_consolidation", None)
        if hook is not None:
            hook(sim)
    # the servo refreshes the step every 20 checks, so a law whose stiffness grows with the overlap
    # (Hertz) can end the consolidation just above its critical step, which the test's start check
    # refuses; a step within it is left as it is (every such run unchanged)
    if sim.dt > critical_timestep(sim):
        sim.dt = sim.estimate_timestep()
    return sim


def run_test(model: dict, kind: str, conditions: dict, material: dict, n: int, seed: int, engine: dict,
             loading: dict, sample_dir, prepared_with: dict | None = None) -> dict:
    """One DEM test on one seed (see the module doc). Returns {"curves": {column: list},
    "sample": info of the prepared sample, "dim": 2 | 3, "wall_s", "cpu_s": wall clock and CPU
    time of this call [s] (a sample prepared on first use included)}.

    model: ContactModel dict; conditions: the test's (SI); loading: the MODEL.toml [loading]
    keys (inertial_number, strain_rate, max_strain, max_cycles, post_cycles, liquefaction_ratio,
    gamma_limit) plus the test's own; engine: damping, threads, timestep_rule (None or absent: the
    default rule; the sample is prepared and the test run under it); prepared_with: the sample's law
    (:func:`prepared_sample`).
    """
    import time

    import numba

    from liquefy import protocols
    from liquefy.simulation import resolved_timestep_rule

    t0, c0 = time.perf_counter(), time.process_time()
    if engine.get("threads"):
        numba.set_num_threads(int(engine["threads"]))
    damping = float(engine.get("damping", 0.2))
    rule = resolved_timestep_rule(engine.get("timestep_rule"))
    path, info = prepared_sample(material, kind, conditions, n, seed, damping=damping, sample_dir=sample_dir,
                                 timestep_rule=rule, prepared_with=prepared_with)
    stress = stress_of(kind, conditions)
    sim = load_consolidated(path, model, damping, stress, f"the {kind} sample (seed {seed})", timestep_rule=rule)
    spec = protocols.get(kind)
    curves = adapter_of(kind).run(spec, sim, conditions, loading, stress, seed)
    dim = sim.dim
    return {"curves": curves, "sample": info, "dim": dim,
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}


def run_job(model: dict, kind: str, conditions: dict, material: dict, n: int, seed: int, engine: dict,
            loading: dict, sample_dir, prepared_with: dict | None = None):
    """:func:`run_test` as an executor job: its result, or a :class:`Failed` record when the run
    raises one of :data:`INFEASIBLE` (the message names the test kind, conditions and seed)."""
    try:
        return run_test(model, kind, conditions, material, n, seed, engine, loading, sample_dir, prepared_with)
    except INFEASIBLE as exc:
        where = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in conditions.items())
        return Failed(type(exc).__name__, f"{kind} ({where}), seed {seed}: {exc}")


@functools.lru_cache(maxsize=None)
def code_version() -> str:
    """The version failed runs are cached under: :func:`liquefy.calibrate.executor.source_version` of the
    packages a run executes (liquefy with its loop, src3d) and of every registered effect's module
    (an effect a user adds as a file of their own)."""
    from liquefy import effects
    mods = {"liquefy", "src3d"}
    for models in effects.registry().values():
        for e in models.values():
            mod = getattr(e, "module", None)
            if mod is not None and mod.__name__.split(".", 1)[0] not in mods:
                mods.add(mod.__name__)
    return source_version(mods)


def test_features(name: str, kind: str, conditions, curves: dict, grid: dict | None = None,
                  outcome: bool = False) -> dict:
    """Flat features {"name/feature": value, "name/column@x": value} of one curve set (SI), by the
    kind's adapter (:meth:`liquefy.adapters.LoopAdapter.features`). curves: {column: (K,) array} as
    a measurement or :func:`run_test` gives; grid: {column: abscissae of the curve points} (from
    the measurement, :func:`curve_grids`), None for none; outcome: a model run's outcome too."""
    return adapter_of(kind).features(name, conditions, curves, grid, outcome)


def curve_grids(kind: str, curves: dict, x_max: float | None = None, conditions=None) -> dict:
    """Abscissae of the curve points of a measured test: {column: (CURVE_POINTS,) array}."""
    return adapter_of(kind).grids(curves, x_max, conditions)
