"""The DEM jobs of a study: prepared samples shared by every point, one test per run, its features.

**Samples.** A prepared sample depends on the grading, the number of particles, the seed, the
density control, the consolidation stress and the damping ([sample], the test's stress and
[engine] damping), and on the *base* config's contact law as its compaction law, never on the
contact parameters a study varies: the report keeps one fabric through its parametric study for
that reason ("Omega.load"), and common random numbers need it. :func:`sample_plan` is what a
sample depends on; :func:`ensure_sample` prepares it once, under a hash of the plan, with
:func:`liquefy.sample.prepare_sample` exactly as `liquefy run` prepares the base config's sample
(the drained tests: compaction without rolling resistance, density by REFD, settled with the base
law; the cyclic test: compaction with the base law at the compaction friction, as
:func:`liquefy.sample.make_sample`). The e_min / e_max an ``ID0`` needs are cached beside it.

**Runs.** :func:`run_point` loads the sample, sets the run's contact law, damping and the time
step estimated for that law (:meth:`liquefy.Simulation.estimate_timestep`), re-consolidates isotropically at the test's stress with that law (a stiffer or softer law is not
in equilibrium on the base law's overlaps; with the base law this is a no-op within the 1 %
tolerance), gives the effects that need a step after consolidation their step (cohesion bonds),
and runs the test in-process (:meth:`liquefy.protocols.ProtocolSpec.run_on_sample`). The kinds
that make their own sample from a cloud (``isotropic_compression``, ``limit_void_ratios``) run on a
fresh cloud of the run's seed with the run's law: there the compaction is the test.

**Time step.** Samples and runs are made under one rule (:class:`liquefy.Simulation`: the base
config's ``[engine] timestep_rule``, else the default rule when the study is planned); the plan and every run's cache key name it unless it is the rule
every cache made before the option was made with (:func:`liquefy.simulation.timestep_rule_inputs`),
so an old cache is reused only when that rule is asked for; a drained run's key also names its lateral
servo (:func:`liquefy.calibrate.dem.servo_inputs`), whose feed-forward is newer than any old cache.

**Features** (:func:`features`), by the functions of :mod:`liquefy.features` (the same ones the
calibration loop uses): drained triaxial / biaxial E50 [Pa], q_peak [Pa], phi_peak_deg,
eps_a_peak [-], dilatancy_max [-], eps_v_max [-], phi_end_deg (2D friction angles from the
Mohr circle of the in-plane stresses, the kind adapter's ``scalar_features``); cyclic N_liq (cycles
to initial liquefaction, NaN when the sample did not liquefy: right-censored at cycles_done),
liquefied (0 / 1), cycles_done, ru_max, strain_amplitude_after (mean single amplitude of the
cycles after liquefaction); isotropic compression e, porosity, Z, p [Pa]; e_min / e_max at each
pressure of a limit_void_ratios study. Every kind also gives e0, the void ratio at the start of the
test (after the re-consolidation).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path

from liquefy.adapters import thin
from liquefy.calibrate.executor import canonical_json

#: kinds tested on a prepared sample: kind -> dimension of the sample
SAMPLE_KINDS = {"drained_triaxial": 3, "drained_biaxial": 2, "cyclic_biaxial": 2}
#: kinds that make their sample from a cloud themselves
CLOUD_KINDS = ("isotropic_compression", "limit_void_ratios")
DRAINED = ("E50", "q_peak", "phi_peak_deg", "eps_a_peak", "dilatancy_max", "eps_v_max", "phi_end_deg")
CYCLIC = ("N_liq", "liquefied", "cycles_done", "ru_max", "strain_amplitude_after")
COMPRESSION = ("e", "porosity", "Z", "p", "converged")
#: part of every run's cache key: raised when a change here changes what a run computes
RUN_VERSION = 2
#: most points of a curve a run returns (the history is thinned evenly beyond it)
MAX_CURVE_POINTS = 600


def feature_names(kind: str, cfg: dict | None = None) -> tuple:
    """The feature columns of a test kind, in order (e0 first)."""
    if kind in ("drained_triaxial", "triaxial", "drained_biaxial"):
        return ("e0",) + DRAINED
    if kind == "cyclic_biaxial":
        return ("e0",) + CYCLIC
    if kind == "isotropic_compression":
        return ("e0",) + COMPRESSION
    if kind == "limit_void_ratios":
        from liquefy.limits import LimitVoidRatios
        ps = LimitVoidRatios.from_section((cfg or {}).get("loading")).pressures
        return tuple(f"{x}@{p / 1e3:g}kPa" for p in ps for x in ("e_min", "e_max"))
    raise ValueError(f"test kind {kind!r} has no study features; kinds: "
                     f"{sorted(SAMPLE_KINDS) + list(CLOUD_KINDS)}")


def _hash(obj) -> str:
    return hashlib.sha256(canonical_json(obj).encode()).hexdigest()[:20]


def sample_plan(kind: str, cfg: dict, base_model: dict, timestep_rule: str | None = None) -> dict | None:
    """What the prepared sample of a run depends on (plain data, its hash names the file), or None
    for the kinds that make their own sample. cfg: the run's config; base_model: the base
    config's [model] (the compaction law); timestep_rule: the rule it is prepared under (None:
    the default), named in the plan unless it is the legacy rule."""
    from liquefy import protocols
    from liquefy.simulation import timestep_rule_inputs

    spec = protocols.get(kind)
    kind = spec.kind
    if kind not in SAMPLE_KINDS:
        return None
    sec = spec.parse(cfg)
    s = sec["sample"].to_section()
    for k in ("cache", "limits_cache"):
        s.pop(k, None)
    n, seed = int(s.pop("n")), int(s.pop("seed"))
    if s.get("ID0") is not None or (s.get("porosity") is not None and s.get("e_min") is not None):
        # reached by REFD against e_min / e_max: name its friction schedule (without them it is "factor")
        from liquefy.refd import preparation_inputs
        s.update(preparation_inputs())
    if kind == "cyclic_biaxial":
        stress = float(s.pop("p0"))
        # liquefy.sample.make_sample: compaction with the test law (rolling kept), no re-settling
        prepare = {**s, "compaction_rolling": True, "settle": False}
    else:
        stress = float(sec["loading"].sigma3)
        prepare = {**s, "settle": True}
    return {"kind": kind, "dim": SAMPLE_KINDS[kind], "n": n, "seed": seed, "stress": stress,
            "damping": float(sec["engine"].damping), "model": base_model, "prepare": prepare,
            **timestep_rule_inputs(timestep_rule)}


def servo_key(cfg: dict) -> dict:
    """The lateral servo of a run as its cache key's inputs (:func:`liquefy.calibrate.dem.servo_inputs`)."""
    from liquefy.calibrate.dem import servo_inputs
    from liquefy import protocols
    spec = protocols.get(cfg["test"]["kind"])
    loading = spec.parse(cfg)["loading"]
    return servo_inputs(spec.kind, getattr(loading, "servo_follow", None))


def plan_rule(plan: dict) -> str:
    """The time-step rule a :func:`sample_plan` was made under (a plan that names none: the legacy rule)."""
    from liquefy.simulation import Simulation
    return plan.get("timestep_rule", Simulation.LEGACY_TIMESTEP_RULE)


def sample_path(plan: dict, sample_dir) -> Path:
    return Path(sample_dir) / f"sample-{_hash(plan)}.npz"


def ensure_sample(plan: dict, sample_dir) -> tuple[Path, dict]:
    """Path and info of the prepared sample of ``plan``, preparing it on first use (written through a
    temporary file and a rename, so workers preparing the same sample concurrently cannot corrupt
    it). Raises RuntimeError naming the plan when the preparation does not converge."""
    from liquefy import io
    from liquefy.laws import ContactModel
    from liquefy.void_ratio import VoidRatioLimits
    from liquefy.sample import prepare_sample
    from liquefy.simulation import using_timestep_rule

    path = sample_path(plan, sample_dir)
    info_path = path.with_suffix(".json")
    if path.exists() and info_path.exists():
        return path, json.loads(info_path.read_text())
    path.parent.mkdir(parents=True, exist_ok=True)
    kw = dict(plan["prepare"])
    e_min, e_max = kw.pop("e_min", None), kw.pop("e_max", None)
    limits = None
    if e_min is not None and e_max is not None:
        limits = VoidRatioLimits(e_min, e_max, plan["stress"], plan["n"])
    elif e_min is not None or e_max is not None:
        raise ValueError("[sample] needs both e_min and e_max, or neither")
    # e_min / e_max do not depend on the target density: one file for every ID0 of this cloud
    lim_plan = {**plan, "prepare": {k: v for k, v in plan["prepare"].items()
                                    if k not in ("ID0", "porosity", "compaction_friction_deg", "friction_start_deg",
                                                 "settle", "refd_schedule")}}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        with using_timestep_rule(plan_rule(plan)):
            sim, info = prepare_sample(plan["dim"], plan["n"], plan["stress"], ContactModel.from_dict(plan["model"]),
                                       seed=plan["seed"], damping=plan["damping"], limits=limits,
                                       limits_cache=Path(sample_dir) / f"limits-{_hash(lim_plan)}.json", **kw)
    except RuntimeError as exc:
        raise RuntimeError(f"the sample (n = {plan['n']}, seed = {plan['seed']}, {plan['prepare']}) at "
                           f"{plan['stress']:g} Pa could not be prepared: {exc}") from None
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    io.save_state(sim, tmp, made_of={"inputs": info["inputs"], "compaction_friction_deg": info.compaction_friction_deg})
    os.replace(tmp, path)
    keep = {k: info[k] for k in ("e", "porosity", "ID", "compaction_friction_deg") if k in info}
    keep.update({"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0})
    tmp = info_path.with_name(f".{info_path.name}.{os.getpid()}")
    tmp.write_text(json.dumps(keep))
    os.replace(tmp, info_path)
    return path, keep


def prepare_job(plan: dict, sample_dir: str) -> dict:
    """:func:`ensure_sample` as an executor job: returns the sample's info."""
    return ensure_sample(plan, sample_dir)[1]


def run_point(cfg: dict, plan: dict | None, sample_dir: str) -> dict:
    """One run of a study (module docstring). cfg: the run's `liquefy run` config; plan: its
    :func:`sample_plan` (None for the cloud kinds); sample_dir: folder of the prepared samples.
    The run takes the plan's time-step rule (the cloud kinds: the rule in force,
    :func:`liquefy.simulation.resolved_timestep_rule`).

    Returns {"features": {name: float}, "curves": {column: list} (thinned), "sample": info,
    "stopped_because": str, "steps": int, "wall_s", "cpu_s": of this run [s] (the sample's
    preparation not included)}.
    """
    from liquefy.calibrate.dem import load_consolidated
    from liquefy import measure, protocols
    from liquefy.laws import ContactModel
    from liquefy.simulation import resolved_timestep_rule, using_timestep_rule

    rule = resolved_timestep_rule() if plan is None else plan_rule(plan)
    spec = protocols.get(cfg["test"]["kind"])
    kind = spec.kind
    sec = spec.parse(cfg)
    eng = sec["engine"]
    eng.apply_threads()
    model = ContactModel.from_dict(sec["model"])
    info = {}
    if plan is not None:
        path, info = ensure_sample(plan, sample_dir)
    t0, c0 = time.perf_counter(), time.process_time()
    if plan is None:
        with using_timestep_rule(rule):
            sim = _cloud(kind, sec, model)
        e0 = math.nan
    else:
        sim = load_consolidated(path, model.to_dict(), eng.damping, plan["stress"],
                                f"the {kind} sample (seed {plan['seed']})", timestep_rule=rule)
        e0 = measure.void_ratio(sim)
    loading = sec["loading"]
    if kind == "limit_void_ratios" and loading.seed is None:
        loading = loading.replace(seed=sec["sample"].seed)  # the two clouds of the run's seed
    result = protocols.raise_if_interrupted(spec.run_on_sample(sim, loading))
    feats, curves = features(kind, sec, result, e0)
    return {"features": feats, "curves": curves, "sample": info,
            "stopped_because": str(getattr(result, "stopped_because", "")),
            "steps": int(getattr(result, "steps", 0)),
            "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}


def _cloud(kind, sec, model):
    from liquefy.gsd import KFS, sample_radii
    from liquefy.compression import cloud_simulation, with_friction

    s, ld = sec["sample"], sec["loading"]
    if kind == "isotropic_compression" and s.friction_deg is not None:
        model = with_friction(model, s.friction_deg)
    r = sample_radii(KFS, s.n, s.seed, scale=s.scale, by=s.by, dim=s.dim)
    return cloud_simulation(r, s.dim, s.seed, model, damping=sec["engine"].damping, density=s.density,
                            for_growth=getattr(ld, "method", "servo") == "growth")


def features(kind: str, sec: dict, result, e0: float) -> tuple[dict, dict]:
    """({feature: float}, thinned curves) of one finished test (module docstring); NaN where a
    feature is not defined for the curve."""
    from liquefy.calibrate import dem
    from liquefy import features as ft

    h = getattr(result, "history", {}) or {}
    nan = math.nan
    if kind in ("drained_triaxial", "drained_biaxial"):
        curves = thin(h, ["eps_a", "q", "eps_v", "p"], MAX_CURVE_POINTS)
        f = dem.adapter_of(kind).scalar_features({"sigma3": sec["loading"].sigma3},
                                                 {"axial_strain": h["eps_a"], "q": h["q"], "volumetric_strain": h["eps_v"]})
        out = {"e0": e0, **{k: f.get(k, nan) for k in DRAINED}}
    elif kind == "cyclic_biaxial":
        curves = thin(h, ["cycle", "p", "q", "gamma"], MAX_CURVE_POINTS)
        p0 = float(getattr(result, "p0", h["p"][0]))
        f = ft.cyclic_features(h["cycle"], h["p"], h["q"], h["gamma"], ratio=sec["loading"].liquefaction_ratio, p0=p0)
        out = {"e0": e0, "N_liq": f["cycles_to_liquefaction"], "liquefied": float(f["liquefied"]),
               "cycles_done": f["cycles_done"], "ru_max": f["ru_max"],
               "strain_amplitude_after": f["strain_amplitude_after_mean"]}
    elif kind == "isotropic_compression":
        curves = thin(h, ["step", "p", "e"], MAX_CURVE_POINTS) if h else {}
        out = {"e0": nan, "e": result.void_ratio, "porosity": result.porosity, "Z": result.coordination,
               "p": result.p, "converged": float(result.converged)}
    elif kind == "limit_void_ratios":
        curves = {}
        out = {}
        for lim in result.limits:
            out[f"e_min@{lim.pressure / 1e3:g}kPa"] = lim.e_min
            out[f"e_max@{lim.pressure / 1e3:g}kPa"] = lim.e_max
    else:
        raise ValueError(f"test kind {kind!r} has no study features")
    return {k: float(v) for k, v in out.items()}, curves


def measured_features(kind: str, base: dict, measurement) -> dict:
    """The features of a measured drained curve (``measurement``: eps_a, q, eps_v arrays in SI, e.g. a
    :class:`src3d.kfs.DrainedTest`) by the same functions as the runs', at the base config's sigma3;
    {} for other kinds."""
    from liquefy.calibrate import dem
    from liquefy import protocols

    kind = protocols.get(kind).kind
    if kind not in ("drained_triaxial", "drained_biaxial"):
        return {}
    sigma3 = protocols.get(kind).parse(base)["loading"].sigma3
    f = dem.adapter_of(kind).scalar_features({"sigma3": sigma3}, {"axial_strain": measurement.eps_a,
                                                                   "q": measurement.q, "volumetric_strain": measurement.eps_v})
    return {k: float(f[k]) for k in DRAINED if f.get(k) is not None and math.isfinite(f[k])}
