"""``liquefy study STUDY.toml --out DIR``: every run of a study on the executor, cached, written as
it comes, then the figures and tables.

Output folder:

* ``design.csv``: every run (run_id, point, varied, seed, parameters) before any work is done;
* ``features.csv``: one row per run (run_id, point, varied, seed, the parameters, every feature of
  the test in SI units, stopped_because, steps, wall_s and cpu_s of the run); rows are appended as
  runs finish and the file is rewritten in design order at the end;
* ``points.csv``: the seed mean, standard deviation and count of every feature at every point;
* ``features.png`` (every feature against every parameter, with the seed scatter) and, for oat
  designs of the drained and cyclic tests, ``curves.png`` (the runs' curves, and the measurement
  the base config names in ``[compare] lab``);
* ``oat_effects.csv`` / ``.md`` (oat), ``sensitivity.csv`` / ``.md`` (lhs: RBD-FAST, morris:
  Morris; :mod:`liquefy.study.sensitivity`), ``resistance.png`` / ``.md`` (stress-controlled cyclic tests
  with a varied ``[loading] q_amp``: the cyclic resistance curve per group of the other
  parameters, :mod:`liquefy.study.resistance`);
* ``summary.json`` and ``report.md``;
* ``cache/runs`` (every finished run, by the hash of its config: a second invocation computes only
  what is missing) and ``cache/samples`` (the prepared samples, by the hash of what they depend on).

A run that fails (a blow-up, a sample that does not consolidate, a state the checks refuse) is recorded with its message in
``stopped_because`` and NaN features; it is cached like any other result (delete its cache entry
to try again).
"""
from __future__ import annotations

import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from liquefy.calibrate.executor import Executor, Job
from liquefy.simulation import damped_step_inputs, resolved_timestep_rule, timestep_rule_inputs, using_timestep_rule

from . import design, plots, runs, sensitivity, tables
from .spec import Study, read_study


def run_job(cfg: dict, plan: dict | None, sample_dir: str, timestep_rule: str | None = None) -> dict:
    """:func:`liquefy.study.runs.run_point`, with a failure of the run returned as {"error": message} so that
    one bad corner of a design does not stop the others: a RuntimeError (a blow-up, a sample that
    does not consolidate) or a ValueError raised on the way (the configs were checked before any run,
    so it is the physics: e.g. :mod:`liquefy.checks` refusing a state)."""
    try:
        with using_timestep_rule(timestep_rule):   # the study's rule, in this worker's thread
            return runs.run_point(cfg, plan, sample_dir)
    except (RuntimeError, ValueError) as exc:
        return {"error": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}


def _measurement(study: Study):
    """(the KFS test the base names in [compare] lab, note): the test is None with a note when the
    data folder is not there; a name the data do not have is an error naming the key."""
    if not study.measurement:
        return None, None
    from src3d import kfs

    from .spec import StudyError
    try:
        root = kfs.data_dir()
    except FileNotFoundError as exc:
        return None, f"the measurement {study.measurement} is not drawn: {exc}"
    try:
        return kfs.read_drained(study.measurement, root), None
    except (FileNotFoundError, ValueError) as exc:
        raise StudyError(f"{study.path}: base config [compare] lab = {study.measurement!r}: {exc}") from None


def _csr(study: Study, cfg: dict) -> float:
    """q_amp / (2 p0) of a stress-controlled cyclic run (NaN otherwise)."""
    from liquefy import protocols
    sec = protocols.get(study.kind).parse(cfg)
    if study.kind != "cyclic_biaxial" or sec["loading"].mode != "stress":
        return math.nan
    return sec["loading"].q_amp / (2.0 * sec["sample"].p0)


class _Rows:
    """features.csv written row by row as the runs finish (flushed), rewritten in order at the end."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns
        self.f = open(path, "w", newline="")
        self.w = csv.DictWriter(self.f, columns, extrasaction="ignore")
        self.w.writeheader()
        self.f.flush()

    def add(self, row: dict) -> None:
        self.w.writerow(row)
        self.f.flush()

    def final(self, rows: list[dict]) -> None:
        self.f.close()
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, self.columns, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)
        os.replace(tmp, self.path)


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    cols = list(rows[0])
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def run_study(path, out, *, workers: int | None = None, scheduler=None, cache=None, progress: bool = True,
              log=print) -> dict:
    """Run the study file ``path`` into the folder ``out`` (module docstring). workers: local
    processes (default: the cores; 1: in this process); scheduler: a Dask scheduler address;
    cache: the cache folder (default OUT/cache). Returns the summary (also ``summary.json``)."""
    from liquefy.laws import ContactModel
    from liquefy.options import check_model_table

    t0 = time.perf_counter()
    st = read_study(path)
    pts = design.points(st)
    rs = design.runs(st, pts)
    design.check_points(st, rs)
    meas, meas_note = _measurement(st)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # absolute: the samples' folder is handed to workers, whose working folder may be another
    cache = (Path(cache) if cache is not None else out / "cache").absolute()
    sample_dir = cache / "samples"
    names = st.names()
    cfgs = [design.run_config(st, r) for r in rs]
    features = list(runs.feature_names(st.kind, cfgs[0]))
    cyclic_stress = st.kind == "cyclic_biaxial" and not math.isnan(_csr(st, cfgs[0]))
    head = ["run_id", "point", "varied", "seed", *names] + (["CSR"] if cyclic_stress else [])
    base_rows = []
    for r, cfg in zip(rs, cfgs):
        row = {"run_id": r.run_id, "point": r.point.index, "varied": r.point.varied or "", "seed": r.seed,
               **r.point.values}
        if cyclic_stress:
            row["CSR"] = _csr(st, cfg)
        base_rows.append(row)
    _write_csv(out / "design.csv", base_rows)
    base_model = ContactModel.from_dict(check_model_table(st.base.get("model"))).to_dict()
    # one rule for the whole study, samples and runs: the base config's [engine] timestep_rule, else the default
    rule = resolved_timestep_rule((st.base.get("engine") or {}).get("timestep_rule"))
    plans = [runs.sample_plan(st.kind, cfg, base_model, rule) for cfg in cfgs]
    uniq = {}
    for p in plans:
        if p is not None:
            uniq.setdefault(json.dumps(p, sort_keys=True, default=str), p)
    log(f"{st.title}: {st.kind}, design {st.design}, {len(pts)} points x {len(st.seeds)} seed(s) = {len(rs)} runs "
        f"on {len(uniq)} prepared sample(s) -> {out}")
    columns = head + features + ["stopped_because", "steps", "wall_s", "cpu_s"]
    writer = _Rows(out / "features.csv", columns)
    rows: list[dict | None] = [None] * len(rs)

    def row_of(i: int, res: dict) -> dict:
        row = dict(base_rows[i])
        if "error" in res:
            row.update({f: math.nan for f in features})
            row.update({"stopped_because": f"error: {res['error']}", "steps": 0, "wall_s": math.nan,
                        "cpu_s": math.nan})
        else:
            row.update({f: res["features"].get(f, math.nan) for f in features})
            row.update({k: res[k] for k in ("stopped_because", "steps", "wall_s", "cpu_s")})
        return row

    def on_result(i: int, res: dict) -> None:
        rows[i] = row_of(i, res)
        writer.add(rows[i])

    ex = Executor(workers=workers, scheduler=scheduler, cache_dir=cache / "runs", progress=progress,
                  desc="study runs")
    with ex:
        prep = [Job(runs.prepare_job, kwargs={"plan": p, "sample_dir": str(sample_dir)}, inputs={"sample": p})
                for p in uniq.values()]
        t_prep = time.perf_counter()
        sample_infos = ex.run(prep) if prep else []
        prep_hits, prep_computed = ex.hits, ex.computed
        t_prep = time.perf_counter() - t_prep
        jobs = [Job(run_job, kwargs={"cfg": cfg, "plan": p, "sample_dir": str(sample_dir), "timestep_rule": rule},
                    inputs={"run": cfg, "sample": p, "version": runs.RUN_VERSION, **timestep_rule_inputs(rule),
                            **runs.servo_key(cfg), **damped_step_inputs(check_model_table(cfg.get("model")))})
                for cfg, p in zip(cfgs, plans)]
        t_runs = time.perf_counter()
        results = ex.run(jobs, on_result=on_result)
        t_runs = time.perf_counter() - t_runs
        hits, computed = ex.hits, ex.computed
    writer.final(rows)
    curves = {r.run_id: res["curves"] for r, res in zip(rs, results) if "curves" in res}
    failed = [row["run_id"] for row in rows if str(row["stopped_because"]).startswith("error")]

    summary = {"study": str(st.path), "title": st.title, "kind": st.kind, "design": st.design,
               "parameters": [{"name": p.name, "section": p.section, "key": p.key, "base": p.base,
                               "values": list(p.value_list()) if st.design in ("oat", "grid") else None,
                               "low": p.low, "high": p.high, "scale": p.scale} for p in st.parameters],
               "seeds": list(st.seeds), "points": len(pts), "runs": len(rs), "computed": computed, "cache_hits": hits,
               "failed": failed, "samples": len(uniq), "samples_computed": prep_computed, "samples_cached": prep_hits,
               "workers": ex.workers if scheduler is None else None, "scheduler": str(scheduler) if scheduler else None}
    cpu_runs = float(np.nansum([r["cpu_s"] for r in rows]))
    cpu_samples = float(sum(i.get("cpu_s", 0.0) for i in sample_infos))
    summary["timing"] = {
        "wall_clock_s": time.perf_counter() - t0, "samples_wall_s": t_prep, "runs_wall_s": t_runs,
        "cpu_s_runs": cpu_runs, "cpu_s_samples": cpu_samples,
        "cpu_s_per_run_mean": cpu_runs / max(1, len(rs) - len(failed)),
        "note": "wall clock of this invocation (cache hits cost nothing); cpu_s: the runs' and samples' own CPU "
                "time, whenever they were computed"}
    if st.measurement:
        summary["measurement"] = st.measurement

    report = [f"# {st.title}", "", f"Study `{st.path}`: base test kind `{st.kind}`, design **{st.design}**, "
              f"{len(pts)} points x {len(st.seeds)} seed(s) ({', '.join(map(str, st.seeds))}) = {len(rs)} runs on "
              f"{len(uniq)} prepared sample(s); {computed} computed now, {hits} from the cache"
              + (f"; **{len(failed)} failed**: {', '.join(failed)}" if failed else "") + ".", ""]
    if st.parameters:
        report += ["| parameter | section | base | values / bounds | scale |", "|---|---|---|---|---|"]
    else:
        report += ["No parameter is varied: the base config on every seed."]
    for p in st.parameters:
        vb = (", ".join(f"{v:g}" for v in p.value_list()) if st.design in ("oat", "grid")
              else f"[{p.low:g}, {p.high:g}]")
        report.append(f"| {p.name} | {p.section} | {p.base:g} | {vb} | {p.scale} |")
    old_invocations = []
    if (out / "summary.json").is_file():
        try:
            old_invocations = json.loads((out / "summary.json").read_text()).get("invocations", [])
        except (ValueError, AttributeError):
            old_invocations = []
    report += ["", f"Wall clock of this invocation {summary['timing']['wall_clock_s']:.0f} s (samples {t_prep:.0f} s, "
               f"runs {t_runs:.0f} s); CPU time of the runs {cpu_runs:.0f} s "
               f"({summary['timing']['cpu_s_per_run_mean']:.1f} s per run), of the samples {cpu_samples:.0f} s."]
    report += [f"Earlier invocation into this folder: finished {o['finished']}, {o['wall_clock_s']:.0f} s, "
               f"{o['computed']} runs computed, {o['cache_hits']} from the cache (1-minute load average "
               f"{o['load_average_1min']:.1f} at its end)." for o in old_invocations if o.get("computed")]
    report += [""]

    ok_rows = [r for r in rows if not str(r["stopped_because"]).startswith("error")]
    means = tables.point_means(st, ok_rows, features)
    _write_csv(out / "points.csv", means)
    lab = runs.measured_features(st.kind, st.base, meas) if meas is not None else None
    if lab:
        summary["measured_features"] = lab
        report += [f"The measurement {meas.name}, through the same feature functions: "
                   + ", ".join(f"{f} = {lab[f] * plots.unit_of(f)[1]:.4g} {plots.unit_of(f)[0]}"
                               for f in features if f in lab) + " (dashed lines in `features.png`).", ""]
    figs = ([plots.features_figure(st, ok_rows, features, out / "features.png", reference=lab,
                                   reference_label=meas.name if meas is not None else "")]
            if st.parameters else [])
    if meas_note:
        report += [f"Note: {meas_note}.", ""]
    cfig = plots.curves_figure(st, ok_rows, curves, out / "curves.png", meas)
    if cfig is not None:
        figs.append(cfig)
    if st.design == "oat" and st.parameters:
        recs, md = tables.oat_effects(st, ok_rows, features)
        _write_csv(out / "oat_effects.csv", recs)
        (out / "oat_effects.md").write_text(md)
        report += ["## Which parameter moves which feature", "",
                   "Change of the seed mean from the lowest to the highest value of each parameter (the others at "
                   "the base), per-seed differences on the same samples; in brackets the change in % of the base "
                   "point's mean; '~': the seeds disagree in sign.", "", md]
    if st.design in sensitivity.METHODS:
        unit = design.unit_matrix(st, pts)
        outs = {}
        for f in features:
            y = []
            for pt in pts:
                v = []
                for r in ok_rows:
                    if r["point"] != pt.index:
                        continue
                    x = r.get(f, math.nan)
                    if f == "N_liq" and r.get("liquefied") == 0.0:
                        x = r.get("cycles_done", math.nan)  # censored: its lower bound
                    v.append(x)
                v = np.array(v, float)
                y.append(float(np.nanmean(v)) if np.isfinite(v).any() else math.nan)
            outs[f] = np.array(y)
        srows, md = sensitivity.table(st.design, names, unit, outs, {f: plots.unit_of(f) for f in features},
                                      morris_levels=st.morris_levels, seed=st.design_seed)
        _write_csv(out / "sensitivity.csv", srows)
        (out / "sensitivity.md").write_text(md)
        summary["sensitivity"] = sensitivity.METHODS[st.design]
        report += [f"## Global sensitivity: {sensitivity.METHODS[st.design]}", "",
                   "Seed means per point; N_liq of a sample that did not liquefy enters as its censored value "
                   "(cycles done)." if st.kind == "cyclic_biaxial" else "Seed means per point.", "", md]
    if cyclic_stress and "loading.q_amp" in names:
        from . import resistance
        res_md, res_summary, res_fig = resistance.write(st, ok_rows, out)
        figs.append(res_fig)
        summary["resistance"] = res_summary
        report += ["## Cyclic resistance curve", "", res_md]
    report += ["## Seed means per point", "", tables.point_table(st, means, features)]
    if figs:
        report += ["", "Figures: " + ", ".join(f"`{Path(f).name}`" for f in figs)]
    summary["figures"] = [str(f) for f in figs]
    (out / "report.md").write_text("\n".join(report) + "\n")
    summary["timing"]["wall_clock_s"] = time.perf_counter() - t0
    # every invocation of the study into this folder, so the first (computing) one stays on record
    summary["invocations"] = old_invocations + [{"finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                                     "wall_clock_s": summary["timing"]["wall_clock_s"], "computed": computed,
                                     "cache_hits": hits, "load_average_1min": os.getloadavg()[0]}]
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    log(f"{len(rs)} runs ({computed} computed, {hits} cached{', ' + str(len(failed)) + ' failed' if failed else ''}) "
        f"in {summary['timing']['wall_clock_s']:.0f} s; {out / 'features.csv'}, {out / 'report.md'}")
    return summary
