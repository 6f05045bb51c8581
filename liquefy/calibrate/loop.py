"""The user's loop over DEM runs: compare, diagnose, calibrate (``--add EFFECT`` or ``--auto``).

Each command reads MEASUREMENTS.toml and MODEL.toml (:mod:`liquefy.calibrate.measurements`), turns every
(model version, parameter set, test, seed) into one cached DEM job (:func:`liquefy.calibrate.dem.run_test`
on :class:`liquefy.calibrate.executor.Executor`), and writes ``summary.json``, ``report.md`` and PNG
figures into its output folder.

Residuals and noise. Every test contributes its features and a few curve points
(:func:`liquefy.calibrate.dem.test_features`); each key's noise comes from the scatter over the model's
seeds at the starting model (:func:`liquefy.calibrate.noise.estimate_noise`, combined with the
measurement's own ``noise`` table or the scatter of repeated tests) and weighs every fit of the
command, so errors of all versions are in the same units. The verdicts do not use it: each
compared point (the base's fit, each candidate's, each version's) is run again on fresh seeds
(:attr:`Loop.fresh_seeds`), and its synthetic likelihood and simulated gate are estimated there
(:mod:`liquefy.calibrate.likelihood`, docs/loop_statistics.md). ``error_total`` = sum over the calibration keys of
((model - measured) / sigma)^2; ``validation_error`` the same sum over the validation keys
(never fitted). Every evaluation of every parameter set uses the same seeds (common random
numbers, LOOP.md).

Failed runs. A parameter set some of whose runs fail (:func:`liquefy.calibrate.dem.run_job` returns a
:class:`liquefy.calibrate.executor.Failed`) is an infeasible point: ``evaluate`` gives a ``Failed`` for it
instead of its features, the fit penalises it and the diagnosis drops that direction or candidate
with a note (:mod:`liquefy.calibrate.fit`, :mod:`liquefy.calibrate.diagnose`). The starting model must run: its
failure is an error that names the run.

Candidates. The effects the diagnosis may add are the effect registry's
(:func:`liquefy.effects.candidates`: every sub-model the model does not have, in the samples'
dimension), or those MODEL.toml names in ``[diagnose] candidates``. Each brings its parameters
with calibration bounds, scale and "off" value from its own module, overridable in ``[free]``; an
effect a user adds as a new file is diagnosed the same way as the built-in ones. A candidate that
replaces the sub-model of a slot that already has one (Hertz for linear) is a replacement
candidate; one that fills an empty slot (rolling, bond, viscous) is nested.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from liquefy.simulation import damped_step_inputs, timestep_rule_inputs

from ..adapters import OUTCOME
from . import dem
from .diagnose import Candidate, diagnose as rank_candidates
from .executor import Executor, Failed, Job
from .fit import fit, parameter_intervals
from .likelihood import MAX_SEEDS, N_DRAWS, verdict_of
from .measurements import FreeParam, Measurements, ModelSpec, read_measurements, read_model
from .noise import ALPHA, REL_FLOOR, adequacy, declared_noise, estimate_noise

__all__ = ["Loop", "compare", "diagnose", "calibrate", "effect_by_name", "write_model_toml"]


def effect_by_name(name: str):
    """The registered effect called ``name`` (any slot); ValueError listing the known ones."""
    from liquefy import effects
    for slot, models in effects.registry().items():
        if name in models and name != "none":
            return models[name]
    known = sorted({n for m in effects.registry().values() for n in m if n != "none"})
    raise ValueError(f"effect {name!r} is not registered; effects: {known}")


#: what an effect name looks like (a registered sub-model's module name): anything else, code or a
#: path, is refused without being looked up
_EFFECT_NAME = re.compile(r"[a-z][a-z0-9_]{0,39}")


def _shown(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def check_effect_name(name, what: str, model_names: dict, dims: set, *, in_model_ok: bool = False):
    """The registered effect ``name`` may be added to a model with sub-models ``model_names``
    ({slot: name}) for samples of dimensions ``dims``: else ValueError naming ``what``
    (``--add``, ``[diagnose] candidates``) and why (not an effect name, not registered, already in
    the model, not in this dimension). Returns the effect."""
    from liquefy import effects
    from liquefy.errors import did_you_mean
    known = sorted({n for m in effects.registry().values() for n in m if n != "none"})
    if not isinstance(name, str) or not _EFFECT_NAME.fullmatch(name):
        raise ValueError(f"{what} {_shown(name)} is not an effect name (lower-case letters, digits and _); "
                         f"effects: {known}")
    if name not in known:
        raise ValueError(f"{what} {name!r} is not a registered effect;{did_you_mean(name, known)} effects: {known}")
    e = effect_by_name(name)
    if e.name in model_names.values() and not in_model_ok:
        raise ValueError(f"{what} {name!r} is already in the model ([model] {e.slot} = {name!r}): nothing to add; "
                         f"effects not in it: {[k for k in known if k not in model_names.values()]}")
    if not dims <= set(e.dims):
        raise ValueError(f"{what} {name!r} works in {'/'.join(f'{d}D' for d in e.dims)} only, the measurements "
                         f"need {'/'.join(f'{d}D' for d in sorted(dims))}")
    return e


def check_before_runs(spec: ModelSpec, meas: Measurements, add: str | None = None) -> None:
    """Everything MODEL.toml and the command ask for, checked before any sample or DEM run: the
    effect to ``add`` and ``[diagnose] candidates`` (:func:`check_effect_name`), ``[engine]``
    (:class:`liquefy.options.EngineSection`), ``[loading]`` against each measured kind's own
    parameters (its protocol's ``config_class``), and ``[sample] n`` against the machine's memory
    (:mod:`liquefy.sizes`). Raises ValueError naming the file and the key."""
    from liquefy import protocols
    from liquefy.laws import ContactModel
    from liquefy.options import EngineSection
    from liquefy.sizes import check_particles

    where = f"{spec.path}: " if spec.path is not None else ""
    dims = {dem.dim_of(t.kind, t.conditions) for t in meas.tests}
    names = ContactModel.from_dict(dict(spec.model)).names()
    try:
        for c in spec.candidates or ():
            check_effect_name(c, "[diagnose] candidates: the entry", names, dims, in_model_ok=True)
        if add is not None:
            e = check_effect_name(add, "--add", names, dims)
            ContactModel.from_dict(dict(spec.model)).with_effect(e.slot, e.name)   # e.g. needs another first
        n = spec.sample.get("n", 1000)
        for d in sorted(dims):
            check_particles("[sample] n", n, d)
        EngineSection.from_section(dict(spec.engine))
        for kind in sorted({t.kind for t in meas.tests}):
            cls = protocols.get(kind).config_class
            own = {k: v for k, v in spec.loading.items() if k in cls.keys() and v is not None}
            try:
                cls.from_section(own)
            except ValueError as exc:
                raise ValueError(f"{exc} (for the {kind} tests)") from None
    except ValueError as exc:
        raise ValueError(f"{where}{exc}") from None


def _model_params(names: dict) -> set[str]:
    from liquefy import effects
    return {p.name for slot, name in names.items() for p in effects.get(slot, name).params}


class UndefinedFeature(RuntimeError):
    """A residual key the model's curves do not define on any seed (no peak, a curve too short)."""


@dataclass
class Version:
    """One model version of a calibration: its sub-model names, parameters and free parameters."""

    names: dict
    params: dict
    free: tuple
    added: str | None = None

    def model(self, params: dict | None = None) -> dict:
        """ContactModel dict with ``params`` (only those this version's sub-models use) applied."""
        from liquefy.laws import ContactModel
        allowed = _model_params(self.names)
        p = {k: v for k, v in {**self.params, **(params or {})}.items() if k in allowed}
        return ContactModel.from_dict({**self.names, "params": p}).to_dict()


@dataclass
class Loop:
    """Everything one command needs: the files, the executor, the measured features and the noise.

    measurements, spec: the two files read; out: output folder; executor: runs the DEM jobs;
    sample_dir: prepared samples; log: one-line messages.
    """

    measurements: Measurements
    spec: ModelSpec
    out: Path
    executor: Executor
    sample_dir: Path
    log: Callable[[str], None] = print
    grids: dict = field(default_factory=dict)
    measured: dict = field(default_factory=dict)
    dem_runs: int = 0
    sigma: dict = field(default_factory=dict)
    eval_noise: dict = field(default_factory=dict)   # key -> variance of r from the model mean's noise
    noise_dof: float = math.inf
    curves: dict = field(default_factory=dict)   # version label -> {test: [seed curves]}
    n_fresh: int = 0    # fresh seeds after a second look of diagnose's gate (0: as many as [sample] seeds)
    notes: list = field(default_factory=list)    # what the report must say (tests left out, ...)

    @classmethod
    def open(cls, model_toml, measurements_toml, out, *, workers=None, scheduler=None, cache=None,
             progress: bool = True, log=print, add: str | None = None) -> "Loop":
        """Read and check both files, every setting and the effect to ``add`` (:func:`check_before_runs`),
        then prepare the samples: a bad input is refused before the first DEM run."""
        meas = read_measurements(measurements_toml, kinds=dem.loop_kinds())
        spec = read_model(model_toml)
        check_before_runs(spec, meas, add)
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        # absolute: the samples' folder is handed to workers, whose working folder may be another
        cache = (Path(cache) if cache is not None else out / "cache").absolute()
        ex = Executor(workers=workers, scheduler=scheduler, cache_dir=cache / "runs", progress=progress,
                      desc="DEM runs", code_version=dem.code_version())
        loop = cls(meas, spec, out, ex, cache / "samples", log)
        for t in meas.tests:
            loop.grids[t.name] = dem.curve_grids(t.kind, t.curve, loop._x_max(t), t.conditions)
            loop.measured.update(dem.test_features(t.name, t.kind, t.conditions, t.curve, loop.grids[t.name]))
        loop.prepare_samples()
        return loop

    def prepare_samples(self, seeds=None) -> None:
        """Prepare every test's samples (all ``seeds``, default [sample] seeds, one batch) before
        any model run. A test whose initial state the DEM cannot reach (spheres do not pack as
        loose as a loose sand) is left out of the comparison, with a note that says so, instead of
        stopping the command."""
        extra = seeds is not None   # fresh seeds: a failure shows in the runs' results, it drops no test
        seeds = self.spec.sample.get("seeds", (1,)) if seeds is None else tuple(seeds)
        n = int(self.spec.sample.get("n", 1000))
        damping = float(self.spec.engine.get("damping", 0.2))
        jobs = []
        law = self.prepared_with
        for t in self.measurements.tests:
            for s in seeds:
                kw = {"material": self._material(), "kind": t.kind, "conditions": dict(t.conditions), "n": n,
                      "seed": int(s), "damping": damping, **({"prepared_with": law} if law else {})}
                jobs.append(Job(dem.try_prepare, kwargs={**kw, "sample_dir": str(self.sample_dir),
                                                         "timestep_rule": self.timestep_rule},
                                inputs={"prepare": {**kw, **timestep_rule_inputs(self.timestep_rule)}}))
        res = self.executor.run(jobs)
        bad, i = {}, 0
        for t in self.measurements.tests:
            for _ in seeds:
                if not res[i]["ok"]:
                    bad.setdefault(t.name, res[i]["error"])
                i += 1
        if extra:
            return
        for name, msg in bad.items():
            self.notes.append(f"test {name} left out: {msg}")
            self.log(f"note: test {name} left out: {msg}")
        if bad:
            keep = tuple(t for t in self.measurements.tests if t.name not in bad)
            if not any(t.role == "calibration" for t in keep):
                raise RuntimeError("no calibration test can be prepared in the DEM: " + "; ".join(self.notes))
            self.measurements = dataclasses.replace(self.measurements, tests=keep)
            self.measured = {k: v for k, v in self.measured.items() if k.split("/", 1)[0] not in bad}

    # --- the DEM jobs ------------------------------------------------------------------------
    @property
    def timestep_rule(self) -> str:
        """The time-step rule of every sample and run: [engine] timestep_rule, else the default."""
        from liquefy.simulation import resolved_timestep_rule
        return resolved_timestep_rule(self.spec.engine.get("timestep_rule"))

    @property
    def prepared_with(self) -> dict | None:
        """The law every sample is prepared with: None for the compaction law ([sample] prepared_with =
        "compaction", the default), else the starting model's law (``"model"``): fixed for the whole
        command, never the parameters being fitted, so every parameter set is run on the same packings."""
        if self.spec.sample.get("prepared_with", "compaction") == "compaction":
            return None
        return self.start_version().model()

    def _x_max(self, test) -> float | None:
        key = dem.adapter_of(test.kind).x_limit_key
        return self.spec.loading.get(key) if key else None

    def _loading(self, test) -> dict:
        return dem.adapter_of(test.kind).loading(dict(self.spec.loading), test.curve, self.grids.get(test.name))

    def _material(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self.measurements.material).items() if v is not None}

    @property
    def fresh_seeds(self) -> tuple:
        """Seeds no fit uses, as many as [sample] seeds (or ``n_fresh``, after a second look of the
        gate), after the largest of them: the packings on which the final points are judged (evidence
        on fresh packings, liquefy.calibrate.diagnose)."""
        seeds = tuple(self.spec.sample.get("seeds", (1,)))
        return tuple(max(seeds) + 1 + i for i in range(max(len(seeds), self.n_fresh)))

    def jobs(self, model: dict, tests, seeds=None) -> list[Job]:
        seeds = self.spec.sample.get("seeds", (1,)) if seeds is None else tuple(seeds)
        n = int(self.spec.sample.get("n", 1000))
        law = self.prepared_with      # once per call: it builds the starting model
        out = []
        for t in tests:
            for s in seeds:
                engine = {k: v for k, v in self.spec.engine.items() if k != "timestep_rule"}
                kw = {"model": model, "kind": t.kind, "conditions": dict(t.conditions), "material": self._material(),
                      "n": n, "seed": int(s), "engine": engine, "loading": self._loading(t),
                      **({"prepared_with": law} if law else {})}
                # the job runs under the loop's rule; its key names the rule unless it is the old one, a
                # dashpot's shorter step, and for a drained test the lateral servo (its feed-forward is newer
                # than any old cache)
                run = {**kw, "engine": {**engine, "timestep_rule": self.timestep_rule}}
                key = {**kw, "engine": {**engine, **timestep_rule_inputs(self.timestep_rule), **damped_step_inputs(model)},
                       "loading": {**kw["loading"], **dem.servo_inputs(t.kind)}}
                out.append(Job(dem.run_job, kwargs={**run, "sample_dir": str(self.sample_dir)}, inputs=key))
        return out

    def evaluate(self, models: list[dict], tests, label: str | None = None,
                 seeds=None) -> list[list[dict] | Failed]:
        """Features of every model on every test, per seed: [model][seed] -> {key: value}, or a
        `Failed` for a model some of whose runs failed (it says how many and the first reason).
        All jobs of the call go to the executor in one batch. seeds : default [sample] seeds."""
        tests = list(tests)
        seeds = self.spec.sample.get("seeds", (1,)) if seeds is None else tuple(seeds)
        jobs = [j for m in models for j in self.jobs(m, tests, seeds)]
        results = self.executor.run(jobs)
        self.dem_runs += self.executor.computed
        per_model = len(tests) * len(seeds)
        out = []
        for i in range(len(models)):
            runs = results[i * per_model:(i + 1) * per_model]
            failed = [r for r in runs if isinstance(r, Failed)]
            if failed:
                out.append(Failed(failed[0].error, f"{len(failed)} of {per_model} runs failed: {failed[0].message}"))
                continue
            per_seed = [dict() for _ in seeds]
            for j, r in enumerate(runs):
                t, k = tests[j // len(seeds)], j % len(seeds)
                # with the run's outcome, which is never measured, so never compared: see mixed_outcomes
                per_seed[k].update(dem.test_features(t.name, t.kind, t.conditions, r["curves"], self.grids[t.name],
                                                     outcome=True))
                if label is not None:
                    self.curves.setdefault(label, {}).setdefault(t.name, []).append(r["curves"])
            out.append(per_seed)
        return out

    def evaluate_one(self, model: dict, tests, label: str | None = None, what: str = "the model") -> list[dict]:
        """`evaluate` of one model that must run: a failed run is an error naming it."""
        r = self.evaluate([model], tests, label=label)[0]
        if isinstance(r, Failed):
            raise RuntimeError(f"{what} {model} cannot be evaluated: {r}")
        return r

    def mean_or_failed(self, per_seed: list[dict] | Failed, keys) -> dict | Failed:
        """`mean_features`, or a `Failed` when the runs failed or a key is undefined on every seed
        (both make the parameter set an infeasible point of a fit)."""
        if isinstance(per_seed, Failed):
            return per_seed
        try:
            return self.mean_features(per_seed, keys)
        except UndefinedFeature as exc:
            return Failed("UndefinedFeature", str(exc))

    def mean_features(self, per_seed: list[dict], keys) -> dict:
        """Mean over seeds of every key; a key no seed has raises naming it."""
        out = {}
        for k in keys:
            v = [f[k] for f in per_seed if k in f and math.isfinite(f[k])]
            if not v:
                raise UndefinedFeature(f"the model gives no value of {k!r} on any seed (curve too short or "
                                       f"the feature undefined for it)")
            out[k] = float(np.mean(v))
        return out

    def keys(self, role: str) -> list[str]:
        names = {t.name for t in self.measurements.by_role(role)}
        return [k for k in self.measured if k.split("/", 1)[0] in names]

    def estimate_noise(self, per_seed: list[dict]) -> None:
        """Fix the noise of every key from the seed scatter of the starting model (module doc).
        Keys the model cannot produce on some seed are dropped from the comparison, with a note."""
        keys = [k for k in self.measured if all(k in f and math.isfinite(f[k]) for f in per_seed)]
        dropped = sorted(set(self.measured) - set(keys))
        if dropped:
            self.log(f"note: left out of the comparison (undefined for the model on some seed): {dropped}")
            self.measured = {k: self.measured[k] for k in keys}
        mnoise = _measurement_noise(self, keys)
        nz = estimate_noise(per_seed, self.measured, mnoise)
        self.sigma, self.noise_dof = dict(nz.sigma), nz.dof
        bare = [k for k in keys if k not in mnoise]
        if nz.n_seeds == 1 and bare:
            note = (f"one seed ([sample] seeds) and no measurement noise for {len(bare)} of {len(keys)} residuals: "
                    f"their noise rests on the {100 * REL_FLOOR:g} % floor alone (times sqrt(2)), far below what "
                    "another packing changes, so a misfit looks significant and the fit chases the packing; give "
                    "seeds = [1, 2, 3] or more, or the tests' own noise")
            self.notes.append(note)
            self.log(f"note: {note}")
        # the model mean over n seeds carries seed**2 / n of sigma**2: the noise of one evaluation
        self.eval_noise = {k: nz.seed[k] ** 2 / nz.n_seeds / nz.sigma[k] ** 2 for k in keys}

    def evaluate_many(self, version: Version, tests) -> Callable[[list[dict]], list[dict]]:
        """The ``evaluate_many`` of liquefy.calibrate.fit for a version: parameter dicts -> mean features."""
        keys = [k for k in self.measured if k.split("/", 1)[0] in {t.name for t in tests}]

        def run(param_sets: list[dict]) -> list[dict | Failed]:
            feats = self.evaluate([version.model(p) for p in param_sets], tests)
            return [self.mean_or_failed(f, keys) for f in feats]
        return run

    def errors(self, features: dict, keys) -> float:
        return float(sum(((features[k] - self.measured[k]) / self.sigma[k]) ** 2 for k in keys))

    def rows(self, features: dict, keys) -> list[dict]:
        from .report import error_rows
        return error_rows({k: self.measured[k] for k in keys}, features, self.sigma)

    def start_version(self) -> Version:
        from liquefy.laws import ContactModel
        cm = ContactModel.from_dict(dict(self.spec.model))
        free = tuple(self.spec.free)
        unknown = [p.name for p in free if p.name not in cm.params]
        if unknown:
            raise ValueError(f"{self.spec.path}: [free] names {unknown}, which the model {cm.names()} does not "
                             f"use; its parameters are {sorted(cm.params)}")
        return Version(cm.names(), dict(cm.params), free)

    def effect_params(self, effect, version: Version | None = None) -> tuple:
        """The effect's free parameters: calibration bounds of its module, overridden by [free].

        A parameter of the same name as one the version's own sub-models use (Hertz's grain
        modulus ``young`` replacing the linear law's contact modulus ``young``) means another
        quantity: it takes the module's bounds, not the [free] entry written for the old law."""
        over = {p.name: p for p in self.spec.free}
        if version is not None:
            over = {k: v for k, v in over.items() if k not in _model_params(version.names)}
        out = []
        for p in effect.params:
            lo, hi = p.calibration
            if p.name in over:
                q = over[p.name]
                out.append(FreeParam(p.name, q.low, q.high, q.scale, p.off))
            else:
                out.append(FreeParam(p.name, float(lo), float(hi), p.scale, p.off))
        return tuple(out)

    def extend(self, version: Version, effect_name: str) -> Version:
        """The version with the effect added (its slot's sub-model replaced), its parameters free."""
        from liquefy.laws import ContactModel
        e = effect_by_name(effect_name)
        cm = ContactModel.from_dict(version.model()).with_effect(e.slot, e.name)
        eparams = self.effect_params(e, version)
        enames = {p.name for p in eparams}
        free = tuple(p for p in version.free if p.name not in enames and p.name in cm.params) + eparams
        return Version(cm.names(), {**dict(cm.params), **{k: v for k, v in version.params.items() if k in cm.params}},
                       free, effect_name)

    def candidates(self, version: Version) -> list[str]:
        if self.spec.candidates is not None:
            for c in self.spec.candidates:
                effect_by_name(c)
            return [c for c in self.spec.candidates if effect_by_name(c).name not in version.names.values()]
        from liquefy import effects
        from liquefy.laws import ContactModel
        dims = {dem.dim_of(t.kind, t.conditions) for t in self.measurements.tests}
        cm = ContactModel.from_dict(version.model())
        return [e.name for e in effects.candidates(cm) if all(d in e.dims for d in dims)]


# --- plots ---------------------------------------------------------------------------------------
def _overlays(loop: Loop, label: str, prefix: str) -> list[str]:
    from .report import plot_overlay
    figs = []
    for t in loop.measurements.tests:
        seeds = loop.curves.get(label, {}).get(t.name, [])
        if not seeds:
            continue
        for x, y, xl, yl, fx, fy in dem.adapter_of(t.kind).axes:
            name = f"{prefix}{t.name}_{y}.png"
            plot_overlay(loop.out / name, (fx * np.asarray(t.curve[x]), fy * np.asarray(t.curve[y])),
                         [(fx * np.asarray(c[x]), fy * np.asarray(c[y]))
                          for c in seeds[-len(loop.spec.sample.get('seeds', (1,))):]],
                         xlabel=xl, ylabel=yl, title=f"{t.name} ({t.role}): {label}")
            figs.append(name)
    return figs


def _where(loop: Loop, rows: list[dict], prefix: str) -> list[str]:
    from .report import plot_where_it_fails
    figs = []
    conds = {t.name: {k: v for k, v in t.conditions.items() if isinstance(v, (int, float))}
             for t in loop.measurements.tests}
    for cond, scale, xl in (("sigma3", 1e-3, "sigma3 [kPa]"), ("p0", 1e-3, "p0 [kPa]"), ("e0", 1.0, "e0 [-]"),
                            ("ID0", 1.0, "ID0 [-]")):
        vals = {c.get(cond) for c in conds.values() if cond in c}
        if len(vals) > 1:
            name = f"{prefix}where_it_fails_{cond}.png"
            plot_where_it_fails(loop.out / name, rows, conds, cond, scale=scale, xlabel=xl,
                                title=f"error of each feature against {cond}")
            figs.append(name)
    return figs


# --- the commands --------------------------------------------------------------------------------
def compare(model_toml, measurements_toml, out, **kw) -> dict:
    """Where does the model fail? Runs the model (every test, every seed) and writes the errors
    per test and feature, curve NRMSE, overlays, "where it fails" plots, summary.json, report.md."""
    from .. import features as ft
    from .report import write_report, write_summary
    loop = Loop.open(model_toml, measurements_toml, out, **kw)
    v = loop.start_version()
    per_seed = loop.evaluate_one(v.model(), loop.measurements.tests, label="model", what="the model")
    loop.estimate_noise(per_seed)
    mean = loop.mean_features(per_seed, loop.measured)
    cal, val = loop.keys("calibration"), loop.keys("validation")
    rows, vrows = loop.rows(mean, cal), loop.rows(mean, val)
    adeq = _compare_gate(loop, per_seed, cal, np.array([r["z"] for r in rows]))
    tests = {}
    for t in loop.measurements.tests:
        curves = loop.curves["model"][t.name]
        nr = {}
        for x, y in dem.adapter_of(t.kind).nrmse_axes():
            vals = [ft.curve_nrmse(c[x], c[y], t.curve[x], t.curve[y])["nrmse"] for c in curves]
            nr[y] = float(np.nanmean(vals))
        tests[t.name] = {"kind": t.kind, "role": t.role, "conditions": dict(t.conditions), "nrmse": nr,
                         "features": [r for r in rows + vrows if r["test"] == t.name]}
    summary = {"command": "compare", "model": v.model(), "verdict": verdict_of(adeq),
               "error_total": loop.errors(mean, cal),
               "validation_error": loop.errors(mean, val) if val else None, "adequacy": adeq, "tests": tests,
               "noise_dof": loop.noise_dof, "dem_runs": loop.dem_runs, "notes": loop.notes}
    figs = _overlays(loop, "model", "overlay_") + _where(loop, rows + vrows, "")
    write_summary(loop.out, summary)
    write_report(loop.out, title=f"compare: {loop.measurements.title}", rows=rows, validation_rows=vrows,
                 adequacy=adeq, figures=figs, notes=loop.notes)
    from .terminal import compare_lines
    for line in compare_lines(title=loop.measurements.title, tests=loop.measurements.tests,
                              rows=rows, validation_rows=vrows, adequacy=adeq, error_total=summary["error_total"],
                              validation_error=summary["validation_error"],
                              n_seeds=len(loop.spec.sample.get("seeds", (1,))), dem_runs=loop.dem_runs,
                              out=loop.out, n_notes=len(loop.notes)):
        loop.log(line)
    loop.executor.close()
    return summary


def _gate_ok(loop: Loop) -> bool:
    """Enough seeds for the synthetic likelihood's gate; else the chi-square/F test, with a note."""
    from .likelihood import GATE_MIN_SEEDS
    s = len(loop.spec.sample.get("seeds", (1,)))
    if s >= GATE_MIN_SEEDS:
        return True
    note = (f"{s} seed(s): the verdicts rest on the chi-square/F test of the pooled diagonal noise, which calls a "
            f"right model inadequate far more often than its nominal 5 % (docs/loop_error_rates.md); the simulated "
            f"gate needs at least {GATE_MIN_SEEDS} seeds")
    if note not in loop.notes:
        loop.notes.append(note)
        loop.log(f"note: {note}")
    return False


def _compare_gate(loop: Loop, per_seed: list[dict], keys, z) -> dict:
    """compare's adequacy: the synthetic likelihood of the model's own seeds and the gate with a
    simulated null (nothing fitted, no fresh seeds: the null replays the same seeds' role); the
    chi-square/F test on the diagonal noise with one seed."""
    from .likelihood import gate, synthetic_likelihood, with_outcomes, with_power
    mixed = mixed_outcomes(loop)(per_seed)
    if not _gate_ok(loop):
        return with_outcomes(adequacy(z, 0, noise_dof=loop.noise_dof), mixed)
    sl = synthetic_likelihood(per_seed, {k: loop.measured[k] for k in keys}, _measurement_noise(loop, keys))
    return with_outcomes(with_power(gate(sl, refit=False), sl, refit=False), mixed)


def _fit_version(loop: Loop, version: Version, start: dict | None = None, max_iter: int = 20):
    tests = loop.measurements.by_role("calibration")
    keys = loop.keys("calibration")
    measured = {k: loop.measured[k] for k in keys}
    sigma = {k: loop.sigma[k] for k in keys}
    fixed = {k: v for k, v in version.params.items() if k not in {p.name for p in version.free}}
    start = start or {p.name: version.params[p.name] for p in version.free if p.name in version.params}
    start = {k: min(max(v, p.low), p.high) for p in version.free for k, v in start.items() if k == p.name}
    runs0 = loop.dem_runs
    res = fit(loop.evaluate_many(version, tests), version.free, measured, sigma, start=start or None, fixed=fixed,
              max_iter=max_iter, noise={k: loop.eval_noise[k] for k in keys})
    _fit_notes(loop, version, res)
    fitted = Version(version.names, {**version.params, **res.params}, version.free, version.added)
    return fitted, res, loop.dem_runs - runs0


def _fit_notes(loop: Loop, version: Version, res) -> None:
    """What the report must say about a fit: why it stopped, and its infeasible points."""
    name = f"+ {version.added}" if version.added else "the starting model"
    loop.log(f"  fit of {name}: {len(res.history)} iteration(s), {res.n_evaluations} evaluations; stopped: "
             f"{res.message}")
    if res.failures:
        note = (f"fit of {name}: {len(res.failures)} of {res.n_evaluations} evaluations failed and were treated "
                f"as infeasible: {res.failures[0]['error']}")
        loop.notes.append(note)
        loop.log(f"note: {note}")
    if res.frozen:
        loop.notes.append(f"fit of {name}: {', '.join(res.frozen)} held for an iteration (both finite-difference "
                          "steps failed)")
    # how well the data pin each fitted parameter (the report's "Fitted parameters" sections say it too)
    for n in parameter_intervals(res, noise_dof=loop.noise_dof)["notes"]:
        loop.log(f"note: fit of {name}: {n}")


def _design_start(loop: Loop, version: Version, start: dict, n_points: int | None = None, seed: int = 0) -> dict:
    """The best of ``start`` and a Latin hypercube of the free parameters (scipy.stats.qmc, seeded,
    2 (p + 1) points by default), evaluated in one batch: a start for the local fit that does not
    depend on where an added effect's parameters happen to begin (a parameter the old version
    raised to stand in for the missing effect must be able to come back down)."""
    from scipy.stats import qmc

    from .fit import from_unit
    tests = loop.measurements.by_role("calibration")
    keys = loop.keys("calibration")
    p = len(version.free)
    pts = qmc.LatinHypercube(d=p, seed=seed).random(n_points or 2 * (p + 1))
    sets = [dict(start)] + [from_unit(u, version.free) for u in pts]
    fixed = {k: v for k, v in version.params.items() if k not in {q.name for q in version.free}}
    feats = loop.evaluate_many(version, tests)([{**fixed, **x} for x in sets])
    errs = [math.inf if isinstance(f, Failed) else loop.errors(f, keys) for f in feats]
    failed = [f for f in feats if isinstance(f, Failed)]
    if failed:
        note = (f"start of + {version.added}: {len(failed)} of {len(sets)} design points failed and were left "
                f"out: {failed[0]}")
        loop.notes.append(note)
        loop.log(f"note: {note}")
    if not math.isfinite(min(errs)):
        raise RuntimeError(f"no point of the start design of + {version.added} can be evaluated: {failed[0]}")
    best = int(np.argmin(errs))
    loop.log(f"  start from the best of {len(sets)} points (error_total {min(errs):.4g}; the given start "
             f"{errs[0]:.4g})")
    return sets[best]


def _validation(loop: Loop, version: Version, label: str) -> tuple[float | None, list[dict]]:
    vtests = loop.measurements.by_role("validation")
    if not vtests:
        return None, []
    keys = loop.keys("validation")
    feats = loop.mean_or_failed(loop.evaluate([version.model()], vtests, label=label)[0], keys)
    if isinstance(feats, Failed):
        note = f"validation of {label}: the model cannot be evaluated on the validation tests: {feats}"
        if note not in loop.notes:
            loop.notes.append(note)
            loop.log(f"note: {note}")
        return None, []
    return loop.errors(feats, keys), loop.rows(feats, keys)


def _intervals(loop: Loop, res, sl=None) -> dict:
    """`parameter_intervals` of a fit: with the synthetic likelihood at its fitted point, the
    sandwich covariance of correlated noise and Student's t with S - 1 degrees of freedom."""
    if sl is None:
        return parameter_intervals(res, noise_dof=loop.noise_dof)
    sig = np.array([loop.sigma[k] for k in res.keys])
    return parameter_intervals(res, noise_dof=sl.n_seeds - 1, covariance=sl.cov_full / np.outer(sig, sig))


def _own_noise_adequacy(loop: Loop, version: Version, label: str, res) -> tuple[dict, object]:
    """Adequacy of a fitted version against its OWN noise, on fresh seeds: the synthetic likelihood
    at its fitted point from packings the fit never used, and the gate whose null is simulated
    (`liquefy.calibrate.likelihood`). error_total stays in the starting model's noise units so that
    versions compare; but an effect can change the scatter itself (rolling resistance makes a small
    sample's peak and dilatancy jerkier), and the data, if the version is right, scatter like it.
    Returns (the adequacy dict, the synthetic likelihood or None)."""
    from .diagnose import _evidence
    if not _gate_ok(loop):
        return adequacy(res.residual, len(version.free), noise_dof=loop.noise_dof), None
    keys = loop.keys("calibration")
    meas = {k: loop.measured[k] for k in keys}
    sig = np.array([loop.sigma[k] for k in keys])
    per_seed = _per_seed(loop, version, {}, loop.measurements.by_role("calibration"))
    got = _evidence([(None, res)], meas, sig, per_seed, _measurement_noise(loop, keys), ALPHA, N_DRAWS,
                    mixed_outcomes(loop))[0]
    if not isinstance(got, tuple):
        note = f"{label}: cannot be judged on fresh seeds ({got}); its adequacy is that of its own fit's noise"
        loop.notes.append(note)
        loop.log(f"  {note}")
        return adequacy(res.residual, len(version.free), noise_dof=loop.noise_dof), None
    sl, ad = got
    note = f"{label}: on fresh seeds, against its own noise, {ad['note']}"
    loop.notes.append(note)
    loop.log(f"  {note}")
    return ad, sl


def _judged(loop: Loop, version: Version, label: str, res) -> dict:
    """A version's {"adequacy_own_noise", "parameters"}: its gate on fresh seeds and its intervals."""
    ad, sl = _own_noise_adequacy(loop, version, label, res)
    return {"adequacy_own_noise": ad, "parameters": _intervals(loop, res, sl)}


def _start(loop: Loop) -> Version:
    """The starting model, evaluated on every test (its seed scatter fixes the noise)."""
    v = loop.start_version()
    per_seed = loop.evaluate_one(v.model(), loop.measurements.tests, label="start", what="the starting model")
    loop.estimate_noise(per_seed)
    return v


def _diagnose(loop: Loop, base: Version, res, refit_iterations: int = 8, names=None,
              confirm_all: bool = False) -> dict:
    """`liquefy.calibrate.diagnose.diagnose` of the candidates ``names`` (default: the model's candidates)
    around the fitted ``base`` (its FitResult ``res``)."""
    keys = loop.keys("calibration")
    tests = loop.measurements.by_role("calibration")
    cands = []
    for name in (loop.candidates(base) if names is None else names):
        try:
            ext = loop.extend(base, name)
        except ValueError as exc:      # e.g. an effect that needs another sub-model first
            loop.log(f"note: candidate {name} skipped: {exc}")
            continue
        slot = effect_by_name(name).slot
        nested = base.names.get(slot, "none") == "none"     # fills an empty slot; else replaces a sub-model
        own = {p.name for p in loop.effect_params(effect_by_name(name), base)}
        eparams = tuple(p for p in ext.free if p.name in own)
        cands.append(Candidate(name, eparams, loop.evaluate_many(ext, tests), nested=nested))
    if not cands:
        raise ValueError("no candidate effect to diagnose: every registered effect is in the model or excluded")
    exts = {c.name: loop.extend(base, c.name) for c in cands}

    def batch(pairs):
        models = [exts[name].model(p) for name, p in pairs]
        feats = loop.evaluate(models, tests)
        return [loop.mean_or_failed(f, keys) for f in feats]
    return rank_candidates(res, {k: loop.measured[k] for k in keys}, {k: loop.sigma[k] for k in keys}, cands,
                           noise_dof=loop.noise_dof, batch=batch, refit_iter=refit_iterations,
                           noise={k: loop.eval_noise[k] for k in keys}, confirm_all=confirm_all,
                           per_seed=_per_seed(loop, base, exts, tests) if _gate_ok(loop) else None,
                           measurement_noise=_measurement_noise(loop, keys), extend_fresh=_extend_fresh(loop),
                           max_seeds=MAX_SEEDS if loop.spec.max_seeds is None else loop.spec.max_seeds,
                           mixed_outcomes=mixed_outcomes(loop))


def mixed_outcomes(loop: Loop, role: str | None = "calibration") -> Callable[[list[dict]], list[str]]:
    """Per-seed features (`Loop.evaluate`) -> the tests of ``role`` (None: every test) whose packings
    disagree on their kind's outcome (`liquefy.adapters.LoopAdapter.outcome_name`), as "liquefies on 2 of
    4 packings in q25". The gates judge the calibration tests, so by default only those count."""
    tests = loop.measurements.tests if role is None else loop.measurements.by_role(role)
    named = [(t.name, dem.adapter_of(t.kind).outcome_name) for t in tests]
    named = [(test, what) for test, what in named if what]

    def mixed(per_seed: list[dict]) -> list[str]:
        out = []
        for test, what in named:
            got = [f[f"{test}/{OUTCOME}"] for f in per_seed if f"{test}/{OUTCOME}" in f]
            if got and 0 < sum(got) < len(got):
                out.append(f"{what} on {int(sum(got))} of {len(got)} packings in {test}")
        return out
    return mixed


def _extend_fresh(loop: Loop):
    """The ``extend_fresh`` of liquefy.calibrate.diagnose: the loop's fresh seeds become S'."""
    def extend(n: int) -> None:
        loop.log(f"  the gate's fresh seeds: {len(loop.fresh_seeds)} -> {n} (diagnose's second look)")
        loop.n_fresh = int(n)
    return extend


def _measurement_noise(loop: Loop, keys) -> dict:
    """The measurement's own noise of ``keys``: the tests' ``noise`` tables, else the scatter of
    repeated tests (`liquefy.calibrate.noise.repeat_noise`: same kind and conditions), for features."""
    from .noise import repeat_groups, repeat_noise
    tests = loop.measurements.tests
    by_test: dict = {}
    for k, v in loop.measured.items():
        t, _, f = k.partition("/")
        if "@" not in f:
            by_test.setdefault(t, {})[f] = v
    rep = repeat_noise(repeat_groups(tests), by_test) if by_test else {}
    return {**{k: rep[k] for k in keys if k in rep}, **declared_noise(tests, keys)}


def _per_seed(loop: Loop, base: Version, exts: dict, tests):
    """The ``per_seed`` of liquefy.calibrate.diagnose: (candidate or None, parameters) pairs ->
    features per seed, on the fresh seeds (prepared first, in one batch) or on the fit's own."""
    prepared = set()

    def run(pairs, fresh: bool):
        if fresh and not prepared.issuperset(loop.fresh_seeds):
            loop.prepare_samples(loop.fresh_seeds)
            prepared.update(loop.fresh_seeds)
        models = [(base if name is None else exts[name]).model(p) for name, p in pairs]
        return loop.evaluate(models, tests, seeds=loop.fresh_seeds if fresh else None)
    return run


def diagnose(model_toml, measurements_toml, out, *, fit_iterations: int = 20, refit_iterations: int = 8,
             **kw) -> dict:
    """Which effect is missing? Fits the model's free parameters, then ranks every candidate effect
    (liquefy.calibrate.diagnose); writes summary.json {"adequate", "missing", "closest", "error_total", "ranking"}.
    fit_iterations, refit_iterations: residual evaluations of the base fit and of each confirming
    re-fit (scipy least_squares max_nfev)."""
    from .report import plot_signatures, write_report, write_summary
    loop = Loop.open(model_toml, measurements_toml, out, **kw)
    v0 = _start(loop)
    loop.log(f"fitting {[p.name for p in v0.free]} of {v0.names} ...")
    fitted, res, runs = _fit_version(loop, v0, max_iter=fit_iterations)
    loop.log(f"  error_total {res.history[0] if res.history else res.error_total:.4g} -> {res.error_total:.4g} "
             f"({runs} DEM runs); ranking the candidates ...")
    d = _diagnose(loop, fitted, res, refit_iterations)
    keys = loop.keys("calibration")
    rows = loop.rows(res.features, keys)
    figs = []
    if d["ranking"]:
        plot_signatures(loop.out / "signatures.png", dict(zip(keys, res.residual)), d["ranking"],
                        title="what the model must change (-residual) and what each candidate changes")
        figs.append("signatures.png")
    intervals = _intervals(loop, res, d.get("likelihood"))
    summary = {"command": "diagnose", "verdict": d["verdict"], "adequate": d["adequate"], "missing": d["missing"],
               "closest": d["closest"], "error_total": d["error_total"], "ranking": d["ranking"], "fitted_model": fitted.model(),
               "fitted_parameters": intervals,
               "fit_history": res.history, "adequacy": d.get("adequacy"), "identifiability": d.get("identifiability"),
               "dropped": d.get("dropped", []), "screened_out": d.get("screened_out", []),
               "seeds_to_decide": d.get("seeds_to_decide"), "notes": (d.get("notes") or []) + loop.notes,
               "dem_runs": loop.dem_runs}
    write_summary(loop.out, summary)
    write_report(loop.out, title=f"diagnose: {loop.measurements.title}", rows=rows, adequacy=d.get("adequacy"),
                 diagnosis=d, parameters={"fitted model": intervals}, figures=figs, notes=loop.notes)
    from .report import terminal_table
    loop.log(terminal_table([{k: e.get(k) for k in ("effect", "predicted_error", "achieved_error", "delta_bic")}
                             for e in d["ranking"]], ("effect", "predicted_error", "achieved_error", "delta_bic")))
    loop.log(f"verdict: {d['verdict']}; {loop.dem_runs} DEM runs; written to {loop.out}")
    loop.executor.close()
    return summary


def write_model_toml(path, spec: ModelSpec, version: Version) -> Path:
    """The calibrated MODEL.toml: [model] of the version, [free] with its free parameters, the other
    sections as they were. Usable by ``liquefy run`` ([model]) and as the next MODEL.toml."""
    model = version.model()
    lines = ["# written by liquefy calibrate", "[model]"]
    lines += [f'{k} = "{v}"' for k, v in model.items() if k != "params"]
    lines += ["", "[model.params]"] + [f"{k} = {float(v)!r}" for k, v in model["params"].items()]
    lines += ["", "[free]"]
    for p in version.free:
        lines.append(f'{p.name} = {{ bounds = [{float(p.low)!r}, {float(p.high)!r}], scale = "{p.scale}" }}')
    for sec in ("sample", "engine", "loading"):
        d = dict(getattr(spec, sec))
        if d:
            lines += ["", f"[{sec}]"] + [f"{k} = {json.dumps(list(v) if isinstance(v, tuple) else v)}"
                                         for k, v in d.items()]
    diag = {**({"candidates": list(spec.candidates)} if spec.candidates is not None else {}),
            **({"max_seeds": spec.max_seeds} if spec.max_seeds is not None else {})}
    if diag:
        lines += ["", "[diagnose]"] + [f"{k} = {json.dumps(v)}" for k, v in diag.items()]
    text = "\n".join(lines).replace("inf,", "inf,") + "\n"
    tomllib.loads(text)   # what we write must read back
    p = Path(path)
    p.write_text(text)
    return p


def worse_than_start(versions: list[dict]) -> bool:
    """Whether the last version's error_total is larger than the first's (the fitted start): such a
    result is not written as the calibrated model (:func:`calibrate`)."""
    return len(versions) > 1 and versions[-1]["error_total"] > versions[0]["error_total"]


def calibrate(model_toml, measurements_toml, out, *, add: str | None = None, auto: bool = False,
              max_versions: int = 3, fit_iterations: int = 20, refit_iterations: int = 8, **kw) -> dict:
    """Add an effect (``add``) or let the diagnosis choose (``auto``), re-fit, and watch the error fall.

    ``auto`` adds at most ``max_versions`` effects. Each added effect's fit goes on from the
    diagnosis's confirming re-fit of it (`liquefy.calibrate.diagnose`: from the best of the linearised
    optimum and a small Latin hypercube); ``add`` runs that re-fit for its one effect, so after a
    ``diagnose`` with the same cache it costs no new runs. The error history of an added version
    is the re-fit's followed by the fit's.

    Writes model.toml (the calibrated model), error_history.png (error against fit iteration, one
    line per version), before/after overlays, the validation tests' prediction errors and
    summary.json {"versions": [{"added", "model", "error_total", "validation_error",
    "iterations", "dem_runs"}], "calibrated", "adequate"}, the first version being the fitted starting
    model. A result with a larger error_total than the fitted start is never written as the
    calibrated model: model.toml is then the fitted start ("calibrated": "fitted start") and the
    report's notes say so. The effect to add, the candidates and every setting are checked before
    the first DEM run (:func:`check_before_runs`).
    """
    from .report import plot_error_history, write_report, write_summary
    if (add is None) == (not auto):
        raise ValueError("calibrate needs exactly one of add=EFFECT or auto=True")
    loop = Loop.open(model_toml, measurements_toml, out, add=add, **kw)
    v = _start(loop)
    versions, histories = [], {}
    fitted, res, runs = _fit_version(loop, v, max_iter=fit_iterations)
    label = "fitted start"
    start_fit = (fitted, res, label)
    verr, _ = _validation(loop, fitted, label)
    versions.append({"added": None, "model": fitted.model(), "error_total": res.error_total, "validation_error": verr,
                     "iterations": len(res.history), "dem_runs": runs,
                     **_judged(loop, fitted, label, res)})
    histories[label] = res.history
    adeq = versions[-1]["adequacy_own_noise"]
    todo = [add] if add else []
    diagnoses = []
    confirmed: dict = {}
    while True:
        if auto:
            if adeq["adequate"] or len(versions) > max_versions:
                break
            d = _diagnose(loop, fitted, res, refit_iterations)
            diagnoses.append({k: d[k] for k in ("adequate", "missing", "error_total", "ranking")})
            if d["missing"] == "none":
                break
            todo = [d["missing"]]
            confirmed = next(e for e in d["ranking"] if e["effect"] == d["missing"])
        if not todo:
            break
        name = todo.pop()
        runs0 = loop.dem_runs
        if not auto:
            # the diagnosis's confirming re-fit of this one effect (screening, a design of starts,
            # a short re-fit): after a `diagnose` with the same cache every run of it is a cache hit
            loop.log(f"adding {name}: its confirming re-fit, as the diagnosis does it ...")
            d = _diagnose(loop, fitted, res, refit_iterations, names=[name], confirm_all=True)
            confirmed = next((e for e in d["ranking"] if e["effect"] == name), {})
        ext = loop.extend(fitted, name)
        loop.log(f"adding {name}: fitting {[p.name for p in ext.free]} ...")
        was_free = {q.name for q in fitted.free}
        # the re-fit started from a design of starts, so a base parameter that stood in for the
        # missing effect could come back down; the calibration goes on from where it ended
        refit = confirmed.get("fit_params") if confirmed.get("confirmed") else None
        pre = []
        if refit and all(p.name in refit for p in ext.free):
            start = {p.name: refit[p.name] for p in ext.free}
            pre = list(confirmed.get("history") or [])[:-1]
            loop.log(f"  start from the confirming re-fit of {name} (error_total {confirmed['achieved_error']:.4g})")
        else:
            start = {p.name: (fitted.params[p.name] if p.name in was_free else _on_value(p)) for p in ext.free}
            start = _design_start(loop, ext, start)
        fitted, res, _ = _fit_version(loop, ext, start, max_iter=fit_iterations)
        runs = loop.dem_runs - runs0
        res = dataclasses.replace(res, history=pre + list(res.history))
        label = f"+ {name}" if len(versions) == 1 else f"{label} + {name}"
        verr, _ = _validation(loop, fitted, label)
        versions.append({"added": name, "model": fitted.model(), "error_total": res.error_total,
                         "validation_error": verr, "iterations": len(res.history), "dem_runs": runs,
                         **_judged(loop, fitted, label, res)})
        histories[label] = res.history
        adeq = versions[-1]["adequacy_own_noise"]
        loop.log(f"  error_total {versions[-2]['error_total']:.4g} -> {res.error_total:.4g}"
                 + (f", validation {versions[-2]['validation_error']:.4g} -> {verr:.4g}" if verr is not None else ""))
        if not auto:
            break
    if worse_than_start(versions):
        # a worse model is never the calibrated one: the fitted start stays, and the report says so
        loop.notes.append(f"the calibrated model with {', '.join(v['added'] for v in versions[1:])} has a larger "
                          f"error_total ({versions[-1]['error_total']:.4g}) than the fitted start "
                          f"({versions[0]['error_total']:.4g}): model.toml is the fitted start, not the worse model")
        loop.log(f"note: {loop.notes[-1]}")
        fitted, res, label = start_fit
        adeq = versions[0]["adequacy_own_noise"]     # the fitted start's own gate, as judged above
    write_model_toml(loop.out / "model.toml", loop.spec, fitted)
    plot_error_history(loop.out / "error_history.png", histories, title="error_total against fit iteration")
    keys = loop.keys("calibration")
    rows = loop.rows(res.features, keys)
    _, vrows = _validation(loop, fitted, label)
    loop.evaluate_one(fitted.model(), loop.measurements.by_role("calibration"), label=label,
                      what="the calibrated model")
    figs = ["error_history.png"] + _overlays(loop, "start", "before_") + _overlays(loop, label, "after_")
    summary = {"command": "calibrate", "versions": versions, "calibrated": label, "adequate": bool(adeq["adequate"]),
               "verdict": verdict_of(adeq), "adequacy": adeq, "diagnoses": diagnoses, "dem_runs": loop.dem_runs,
               "notes": loop.notes}
    write_summary(loop.out, summary)
    write_report(loop.out, title=f"calibrate: {loop.measurements.title}", rows=rows, validation_rows=vrows,
                 adequacy=adeq, versions=versions,
                 parameters={v["added"] or "fitted start": v["parameters"] for v in versions}, figures=figs,
                 notes=loop.notes)
    from .report import terminal_table
    loop.log(terminal_table(versions, ("added", "error_total", "validation_error", "iterations", "dem_runs")))
    loop.log(f"calibrated model: {loop.out / 'model.toml'}; {summary['verdict']}")
    loop.executor.close()
    return summary


def _on_value(p: FreeParam) -> float:
    """Where a newly added parameter starts: the middle of its calibration range (in its scale)."""
    if p.scale == "log":
        return math.sqrt(p.low * p.high)
    return 0.5 * (p.low + p.high)
