"""Reproduce the report's Fig. 4: drained triaxial tests on dense KFS against the measurements.

For each of TMD17, TMD18, TMD19 (ID0 = 0.785, 0.811, 0.849 at sigma3 = 99.6, 200.3, 299.0 kPa, from
the test programme) a sample of ``n`` spheres of the up-scaled KFS curve is prepared at the same
relative density *measured against the DEM's own limit void ratios*:

  1. e_min / e_max of this grading, N and seed by isotropic compression (friction 0 and 60 deg,
     linear + Coulomb law; :func:`liquefy.limits.limit_void_ratio_curve`, its two halves side by
     side: :func:`liquefy.limits.limit_void_ratio_branch`) along the tests' sigma3. They are
     found at each sigma3 because they fall with the pressure (8000 spheres, 100 -> 300 kPa: e_min
     by 0.006, e_max by 0.013), which taken at 100 kPa would put TMD19's e0 ~0.007 (ID ~0.05) off.
     True masses (``liquefy.limits.LIMITS_MASS_SCALING`` = 0): the density scaling of the e_min
     compression halves its cost at 100 kPa but moves where its creep stops (benchmarks/README.md,
     issue 12 third round), so it stays an option;
  2. the target void ratio e0 = e_max - ID0 (e_max - e_min), reached by REFD: compression at
     30 deg, then the friction is lowered step by step until the porosity is reached
     (:func:`liquefy.refd.compress_to_porosity`);
  3. the contact law of Table 1 (E_c 5e8 Pa, nu_c 0.1, k_r 0.15, eta 0.5, friction 30 deg, rolling
     resistance; damping 0.2, rho 2660 kg/m3) is set and the sample settled at sigma3;
  4. drained triaxial compression to 25 % (:func:`src3d.triaxial.drained_triaxial`).

The q - eps_a and eps_v - eps_a curves are overlaid on the measurements (``src3d.kfs.read_drained``)
and scored with ``liquefy.features.compare_drained``; the markdown error table goes to ``OUT/errors.md``.
Only the tests of ``kfs.TUNING`` may be used to tune anything; Fig. 4's three are among them.

Processes: with ``--workers 2`` (the default) the e_min and the e_max sample are compressed in two
processes, then the three tests (sample and triaxial) in the same two (the third waits for a free
one); one thread each (``[engine] threads``). ``--rule`` (else ``[engine] timestep_rule``, the
config's ``per_axis``) sets the time-step rule of every stage.

Caching: limit void ratios (JSON) and prepared samples (.npz, ``liquefy.io.save_state``) are kept
in ``experiments/out/fig4_cache`` (``--cache``), keyed by N, seed, scale, method, start friction, REFD
schedule and limits' density scaling (:func:`liquefy.refd.preparation_inputs`) and the time-step
rule (:func:`liquefy.simulation.timestep_rule_inputs`); a finished triaxial run (OUT/<test>/meta.json
with the same settings) is reused, so a re-run only re-plots. ``--force`` re-runs the triaxial tests
(samples stay cached).

    python experiments/fig4_kfs_triaxial.py --n 1000     # quick version (~1 min on 2 cores)
    python experiments/fig4_kfs_triaxial.py              # 8000 spheres, as the report

From a cold cache the 8000-sphere run took 16 min of wall clock and 501 s of CPU on the 2-core machine at
load 5-6 (limits 164 s CPU, samples 44-53 s, triaxial tests 53-76 s each; README, "Drained triaxial
tests against KFS"): about 6 min on an idle one (the e_min branch, then two tests per worker), where
it took ~45 min on one core with the ``bound`` step.

Output: experiments/out/fig4_kfs_n<N>/ (fig4_kfs.png, errors.md, summary.json, one folder per test
with history.csv, snapshots/ and final_state.npz). With the full size (the config's n) the figure
is also copied to docs/fig4_kfs.png.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import resource
import shutil
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numba

from liquefy.gsd import KFS, sample_radii
from liquefy.history import read_history
from liquefy.laws import ContactModel
from liquefy.compression import compaction_model
from liquefy.limits import limit_void_ratio_branch, limits_inputs
from liquefy.refd import preparation_inputs
from liquefy.void_ratio import VoidRatioLimits
from liquefy.sample import prepare_sample
from liquefy.simulation import resolved_timestep_rule, timestep_rule_inputs, using_timestep_rule
from liquefy.features import compare_drained, error_table
from src3d import kfs
from src3d.triaxial import drained_triaxial, plot_triaxial

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def limits_for(pressures, f, model, n, cache_dir, rule, pool=None):
    """e_min / e_max at every pressure (cached by the settings that determine them, the time-step
    rule and the density scaling among them). pool: an executor; the e_min and the e_max sample
    (:func:`liquefy.limits.limit_void_ratio_branch`) then run side by side."""
    tag = (f"limits_n{n}_s{f['seed']}_x{f['scale']:g}_{f['method']}_f{f['friction_min_deg']:g}-"
           f"{f['friction_max_deg']:g}"
           + "".join(f"_{v}" for v in {**limits_inputs(), **timestep_rule_inputs(rule)}.values()) + ".json")
    path = cache_dir / tag
    want = [round(p, 3) for p in pressures]
    if path.exists():
        d = json.loads(path.read_text())
        got = {round(x["pressure"], 3): VoidRatioLimits.from_dict(x) for x in d}
        if all(p in got for p in want):
            return {p: got[p] for p in want}
    print(f"e_min / e_max of {n} spheres at {', '.join(f'{p / 1e3:.1f}' for p in pressures)} kPa ...", flush=True)
    t = time.perf_counter()
    jobs = [{"branch": b, "pressures": sorted(pressures), "f": f, "model": model.to_dict(), "n": n, "rule": rule,
             "state_dir": str(cache_dir / path.stem.replace("limits_", "limit_states_"))} for b in ("emin", "emax")]
    e = {job["branch"]: res for job, res in zip(jobs, (pool.map if pool else map)(limit_branch, jobs))}
    dt, cpu = time.perf_counter() - t, e["emin"]["cpu"] + e["emax"]["cpu"]
    r = sample_radii(KFS, n, f["seed"], scale=f["scale"], by=f["by"], dim=3)
    extra = {"seed": f["seed"], "method": f["method"], "dim": 3, "d_mean": float(2 * r.mean()),
             **({"mass_scaling": q} if (q := limits_inputs().get("limits_mass_scaling")) else {}),
             "wallclock_s_all": dt, "cpu_s_all": cpu}
    lims = [VoidRatioLimits(lo, hi, p, n, float(f["friction_min_deg"]), float(f["friction_max_deg"]), dict(extra))
            for lo, hi, p in zip(e["emin"]["e"], e["emax"]["e"], sorted(pressures))]
    for lim in lims:
        print(f"  {lim.pressure / 1e3:6.1f} kPa: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}")
    print(f"  limit void ratios: {dt:.0f} s wall, {cpu:.0f} s CPU (e_min {e['emin']['cpu']:.0f} s, "
          f"e_max {e['emax']['cpu']:.0f} s)", flush=True)
    cache_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([lim.to_dict() for lim in lims], indent=2))
    got = {round(x.pressure, 3): x for x in lims}
    return {p: got[p] for p in want}


def limit_branch(job: dict) -> dict:
    """The e_min or the e_max sample along the pressures (a job of the pool, as :func:`run_test`):
    {"e": void ratios, "cpu": CPU time [s]}."""
    numba.set_num_threads(1)
    f, c = job["f"], time.process_time()
    r = sample_radii(KFS, job["n"], f["seed"], scale=f["scale"], by=f["by"], dim=3)
    with using_timestep_rule(job["rule"]):
        e = limit_void_ratio_branch(r, 3, job["pressures"], job["branch"], seed=f["seed"],
                                    model=compaction_model(ContactModel.from_dict(job["model"]), 0.0),
                                    friction_min_deg=f["friction_min_deg"], friction_max_deg=f["friction_max_deg"],
                                    method=f["method"], density=f["density"], state_dir=job["state_dir"])
    return {"e": e, "cpu": time.process_time() - c}


def run_test(job: dict) -> dict:
    """Prepare one test's sample (cached) and shear it; a job of the pool (spawned processes:
    everything comes in ``job``, a dict of plain values). Returns the curve, the sample info, the
    triaxial wall clock and CPU time [s] and the preparation's CPU time [s]."""
    numba.set_num_threads(1)
    t, f, n, s3 = job["t"], job["f"], job["n"], job["s3"]
    model = ContactModel.from_dict(job["model"])
    lim = VoidRatioLimits.from_dict(job["limits"])
    print(f"{t}: sigma3 = {s3 / 1e3:.1f} kPa, ID0 = {job['ID0']:.3f} -> e0 = {lim.void_ratio(job['ID0']):.4f} "
          f"(DEM e_min {lim.e_min:.4f}, e_max {lim.e_max:.4f})", flush=True)
    with using_timestep_rule(job["rule"]):
        c = time.process_time()
        sim, info = prepare_sample(
            3, n, s3, model, log=lambda msg: print(f"{t}: {msg}", flush=True), seed=f["seed"], scale=f["scale"],
            by=f["by"], density=f["density"], damping=job["damping"], method=f["method"], ID0=job["ID0"], limits=lim,
            friction_start_deg=f["friction_start_deg"], cache=Path(job["cache"]), own_cache=True)
        prep_cpu = time.process_time() - c
        res = drained_triaxial(sim, s3, max_strain=f["max_strain"], inertial_number=f["inertial_number"],
                               rate_mode=f["rate_mode"], record_every=f["record_every"],
                               snapshot_every=f["snapshot_every"], outdir=Path(job["tdir"]), overwrite=True,
                               meta={"settings": job["settings"], "sample": info, "lab": t, "prepare_cpu_s": prep_cpu})
    print(f"{t}: sheared to {100 * res.eps_a[-1]:.1f} % in {res.wallclock_s:.0f} s wall, {res.cpu_s:.0f} s CPU "
          f"({res.steps} steps, rate {res.strain_rate:.3g} 1/s, I = {res.inertial_number:.2g}); the sample took "
          f"{prep_cpu:.0f} s CPU", flush=True)
    return {"curve": {k: res.history[k] for k in ("eps_a", "eps_v", "q", "p")}, "info": dict(info),
            "wall": res.wallclock_s, "cpu": res.cpu_s, "prep_cpu": prep_cpu}


def run_all(args, f, model, damping, n, tests, prog, sig3, out, cache, rule, pool):
    """The limit void ratios, then every test not finished before (prepared and sheared by
    :func:`run_test`, in ``pool`` if given). Returns ({test: result of run_test}, {sigma3: limits})."""
    limits = limits_for([sig3[t] for t in tests], f, model, n, cache, rule, pool)
    # the REFD friction schedule and the time-step rule are part of a sample's name (neither for
    # the old caches' "factor" schedule and "bound" rule)
    inputs = {**preparation_inputs(), **timestep_rule_inputs(rule)}
    name_tag = "".join(f"_{v}" for v in inputs.values())
    jobs, results = [], {}
    for t in tests:
        entry = prog[t]
        s3 = sig3[t]
        tdir = out / t
        settings = {"n": n, "seed": f["seed"], "scale": f["scale"], "ID0": entry.ID0, "sigma3": s3,
                    "inertial_number": f["inertial_number"], "max_strain": f["max_strain"],
                    "rate_mode": f["rate_mode"], "model": model.to_dict(), "damping": damping,
                    "friction_start_deg": f["friction_start_deg"], "method": f["method"], **inputs}
        meta_path = tdir / "meta.json"
        if meta_path.exists() and not args.force:
            m = json.loads(meta_path.read_text())
            if m.get("stopped_because") == "max_strain" and m.get("settings") == json.loads(json.dumps(settings)):
                h = read_history(tdir / "history.csv")
                results[t] = {"curve": {k: h[k] for k in ("eps_a", "eps_v", "q", "p")}, "info": m["sample"],
                              "wall": m["wallclock_s"], "cpu": m.get("cpu_s", float("nan")),
                              "prep_cpu": m.get("prepare_cpu_s", float("nan"))}
                print(f"{t}: reusing the finished run in {tdir} ({m['wallclock_s']:.0f} s)")
                continue
        jobs.append({"t": t, "s3": s3, "ID0": entry.ID0, "limits": limits[round(s3, 3)].to_dict(), "settings": settings,
                     "f": f, "model": model.to_dict(), "damping": damping, "n": n, "rule": rule, "tdir": str(tdir),
                     "cache": str(cache / (f"sample_{t}_n{n}_s{f['seed']}_x{f['scale']:g}_{f['method']}"
                                           f"_f{f['friction_start_deg']:g}{name_tag}.npz"))})
    for job, res in zip(jobs, (pool.map if pool is not None else map)(run_test, jobs)):
        results[job["t"]] = res
    return results, limits


def main(argv=None):
    ap = argparse.ArgumentParser(description="Reproduce Fig. 4 of the report (drained triaxial, dense KFS)")
    ap.add_argument("--config", default=HERE / "fig4_kfs.toml")
    ap.add_argument("--n", type=int, default=None, help="number of spheres (default: the config's, 8000)")
    ap.add_argument("--tests", nargs="*", default=None, help="subset of the config's tests")
    ap.add_argument("--max-strain", type=float, default=None)
    ap.add_argument("--inertial-number", type=float, default=None)
    ap.add_argument("--out", default=None, help="output folder (default experiments/out/fig4_kfs_n<N>)")
    ap.add_argument("--cache", default=None,
                    help="folder of cached limit void ratios and prepared samples (default experiments/out/fig4_cache)")
    ap.add_argument("--force", action="store_true", help="re-run the triaxial tests even if finished runs exist")
    ap.add_argument("--no-docs", action="store_true", help="do not copy the figure to docs/")
    ap.add_argument("--rule", choices=("per_axis", "bound"), default=None,
                    help="time-step rule (default: the config's [engine] timestep_rule, else the code's default)")
    ap.add_argument("--workers", type=int, default=2,
                    help="processes that prepare and shear the tests side by side (one thread each; default 2)")
    args = ap.parse_args(argv)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with open(args.config, "rb") as fh:
        cfg = tomllib.load(fh)
    f = {"seed": 1, "scale": 10.0, "by": "mass", "density": 2660.0, "method": "servo", "friction_min_deg": 0.0,
         "friction_max_deg": 60.0, "friction_start_deg": 30.0, "max_strain": 0.25, "inertial_number": 1e-3,
         "rate_mode": "true", "record_every": 5e-4, "snapshot_every": 0.05, "n": 8000,
         "tests": list(kfs.FIG4), **cfg.get("fig4", {})}
    eng = cfg.get("engine", {})
    numba.set_num_threads(int(eng.get("threads", 1)))
    damping = float(eng.get("damping", 0.2))
    model = ContactModel.from_dict(cfg.get("model", {}))
    n = int(args.n or f["n"])
    if args.max_strain is not None:
        f["max_strain"] = args.max_strain
    if args.inertial_number is not None:
        f["inertial_number"] = args.inertial_number
    tests = [kfs._norm_name(t, "TMD") for t in (args.tests or f["tests"])]
    try:
        kfs.require(tests, "drained")    # the data are outside liquefy (docs/data.md): before any work
    except FileNotFoundError as exc:
        print(f"liquefy: error: {exc}", file=sys.stderr)
        return 2
    bad = [t for t in tests if t not in kfs.TUNING]
    if bad:
        print(f"warning: {bad} are prediction-checking tests (not in kfs.TUNING)", file=sys.stderr)
    out = Path(args.out) if args.out else HERE / "out" / f"fig4_kfs_n{n}"
    cache = Path(args.cache) if args.cache else HERE / "out" / "fig4_cache"
    out.mkdir(parents=True, exist_ok=True)
    prog = kfs.test_programme()
    sig3 = {t: prog[t].sigma3_0 for t in tests}
    rule = resolved_timestep_rule(args.rule or eng.get("timestep_rule"))
    workers = max(1, args.workers)
    # spawned, not forked: a fork of a process that has run numba kernels may inherit their threads
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) if workers > 1 else None
    try:
        results, limits = run_all(args, f, model, damping, n, tests, prog, sig3, out, cache, rule, pool)
    finally:
        if pool is not None:
            pool.shutdown()
    curves, labs, metrics, summary = {}, {}, {}, {}
    for t in tests:
        entry = prog[t]
        s3 = sig3[t]
        lim = limits[round(s3, 3)]
        r = results[t]
        curve, info, wall, cpu = r["curve"], r["info"], r["wall"], r["cpu"]
        lab = kfs.read_drained(t)
        label = f"{t} {s3 / 1e3:.0f} kPa"
        curves[label] = curve
        labs[label] = lab
        metrics[t] = compare_drained(curve, lab)
        summary[t] = {"sigma3": s3, "ID0_lab": entry.ID0, "e0_lab": entry.e0, "e0_dem": info.get("e0", info.get("e")),
                      "ID0_dem": info["ID"], "e_min_dem": lim.e_min, "e_max_dem": lim.e_max,
                      "triaxial_wallclock_s": wall, "triaxial_cpu_s": cpu, "prepare_cpu_s": r["prep_cpu"],
                      "metrics": metrics[t]}
    title = (f"KFS drained triaxial, dense (report Fig. 4): {n} spheres, E_c 5e8 Pa, nu_c 0.1, k_r 0.15, "
             f"eta 0.5, friction {model.params['friction_deg']:g} deg")
    png = plot_triaxial(curves, out / "fig4_kfs.png", labs=labs, title=title)
    table = error_table(metrics)
    head = (f"KFS Fig. 4 reproduction: {n} spheres (KFS x{f['scale']:g}), I = {f['inertial_number']:g}, "
            f"damping {damping:g}\n\n"
            "| test | sigma3 [kPa] | ID0 lab | ID0 DEM | e0 DEM | e_min DEM | e_max DEM | triaxial wall-clock [s] "
            "| triaxial CPU [s] | sample CPU [s] |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    for t, s in summary.items():
        head += (f"| {t} | {s['sigma3'] / 1e3:.1f} | {s['ID0_lab']:.3f} | {s['ID0_dem']:.3f} | {s['e0_dem']:.4f} | "
                 f"{s['e_min_dem']:.4f} | {s['e_max_dem']:.4f} | {s['triaxial_wallclock_s']:.0f} | "
                 f"{s['triaxial_cpu_s']:.0f} | {s['prepare_cpu_s']:.0f} |\n")
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0 + kids.ru_utime + kids.ru_stime
    lim_cpu = next(iter(limits.values())).extra.get("cpu_s_all", float("nan"))
    head += (f"\nThis invocation: {wall:.0f} s wall clock, {cpu:.0f} s CPU (this process and its {workers} worker(s); "
             f"cached parts are not recomputed); time-step rule {rule}; the limit void ratios took "
             f"{lim_cpu:.0f} s CPU when computed.\n")
    (out / "errors.md").write_text(head + "\n" + table)
    summary["invocation"] = {"wallclock_s": wall, "cpu_s": cpu, "workers": workers, "timestep_rule": rule,
                             "limits_cpu_s": lim_cpu}
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    print(head + "\n" + table)
    print(f"figure {png}")
    if n == int(f["n"]) and not args.no_docs and set(tests) == set(f["tests"]):
        docs = ROOT / "docs"
        docs.mkdir(exist_ok=True)
        shutil.copy(png, docs / "fig4_kfs.png")
        shutil.copy(out / "errors.md", docs / "fig4_kfs_errors.md")
        print(f"copied to {docs / 'fig4_kfs.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
