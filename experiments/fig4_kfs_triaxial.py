"""Reproduce the report's Fig. 4: drained triaxial tests on dense KFS against the measurements.

For each of TMD17, TMD18, TMD19 (ID0 = 0.785, 0.811, 0.849 at sigma3 = 99.6, 200.3, 299.0 kPa, from
the test programme) a sample of ``n`` spheres of the up-scaled KFS curve is prepared at the same
relative density *measured against the DEM's own limit void ratios*:

  1. e_min / e_max of this grading, N and seed by isotropic compression (friction 0 and 60 deg,
     linear + Coulomb law; :func:`liquefy.prepare.limit_void_ratio_curve`) at each test's sigma3;
  2. the target void ratio e0 = e_max - ID0 (e_max - e_min), reached by REFD: compression at
     30 deg, then the friction is lowered step by step until the porosity is reached
     (:func:`liquefy.prepare.compress_to_porosity`);
  3. the contact law of Table 1 (E_c 5e8 Pa, nu_c 0.1, k_r 0.15, eta 0.5, friction 30 deg, rolling
     resistance; damping 0.2, rho 2660 kg/m3) is set and the sample settled at sigma3;
  4. drained triaxial compression to 25 % (:func:`src3d.triaxial.drained_triaxial`).

The q - eps_a and eps_v - eps_a curves are overlaid on the measurements (``src3d.kfs.read_drained``)
and scored with ``calibrate.features.compare_drained``; the markdown error table goes to ``OUT/errors.md``.
Only the tests of ``kfs.TUNING`` may be used to tune anything; Fig. 4's three are among them.

Caching: limit void ratios (JSON) and prepared samples (.npz, ``liquefy.io.save_state``) are kept
in ``experiments/out/fig4_cache`` (``--cache``), keyed by N, seed, scale, method, start friction and REFD
schedule (:func:`liquefy.prepare.preparation_inputs`) and time-step rule (named unless "bound", whose
caches were made before the option); a finished triaxial run (OUT/<test>/meta.json with the same settings) is reused,
so a re-run only re-plots. ``--force`` re-runs the triaxial tests (samples stay cached).

    python experiments/fig4_kfs_triaxial.py --n 1000     # quick version (~2 min on 1 core)
    python experiments/fig4_kfs_triaxial.py              # 8000 spheres, as the report (~25 min quiet, 45 min loaded)

Output: experiments/out/fig4_kfs_n<N>/ (fig4_kfs.png, errors.md, summary.json, one folder per test
with history.csv, snapshots/ and final_state.npz). With the full size (the config's n) the figure
is also copied to docs/fig4_kfs.png.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
import tomllib
from pathlib import Path

import numba

from liquefy.gsd import KFS, sample_radii
from liquefy.history import read_history
from liquefy.laws import ContactModel
from liquefy.prepare import VoidRatioLimits, compaction_model, limit_void_ratio_curve, preparation_inputs
from liquefy.sample import prepare_sample
from liquefy.simulation import Simulation, resolved_timestep_rule, timestep_rule_inputs
from calibrate.features import compare_drained, error_table
from src3d import kfs
from src3d.triaxial import drained_triaxial, plot_triaxial

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def rule_tag() -> str:
    """The time-step rule in force as a cache name's suffix: none for the bound rule (the caches made
    before the option), "_per_axis" otherwise (:func:`liquefy.simulation.timestep_rule_inputs`)."""
    return "".join(f"_{v}" for v in timestep_rule_inputs(None).values())


def limits_for(pressures, f, model, n, cache_dir):
    """e_min / e_max at every pressure (cached by the settings that determine them)."""
    tag = (f"limits_n{n}_s{f['seed']}_x{f['scale']:g}_{f['method']}_f{f['friction_min_deg']:g}-"
           f"{f['friction_max_deg']:g}{rule_tag()}.json")
    path = cache_dir / tag
    want = [round(p, 3) for p in pressures]
    if path.exists():
        d = json.loads(path.read_text())
        got = {round(x["pressure"], 3): VoidRatioLimits.from_dict(x) for x in d}
        if all(p in got for p in want):
            return {p: got[p] for p in want}
    print(f"e_min / e_max of {n} spheres at {', '.join(f'{p / 1e3:.1f}' for p in pressures)} kPa ...", flush=True)
    t = time.perf_counter()
    r = sample_radii(KFS, n, f["seed"], scale=f["scale"], by=f["by"], dim=3)
    lims = limit_void_ratio_curve(r, 3, sorted(pressures), seed=f["seed"], model=compaction_model(model, 0.0),
                                  friction_min_deg=f["friction_min_deg"], friction_max_deg=f["friction_max_deg"],
                                  method=f["method"], density=f["density"], state_dir=cache_dir / f"limit_states_n{n}")
    dt = time.perf_counter() - t
    for lim in lims:
        lim.extra["wallclock_s_all"] = dt
        print(f"  {lim.pressure / 1e3:6.1f} kPa: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}")
    cache_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([lim.to_dict() for lim in lims], indent=2))
    got = {round(x.pressure, 3): x for x in lims}
    return {p: got[p] for p in want}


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
                    help="time-step rule (default: the config's [engine] timestep_rule, else the code's default; "
                         "the README's figures were made with bound)")
    args = ap.parse_args(argv)
    with open(args.config, "rb") as fh:
        cfg = tomllib.load(fh)
    f = {"seed": 1, "scale": 10.0, "by": "mass", "density": 2660.0, "method": "servo", "friction_min_deg": 0.0,
         "friction_max_deg": 60.0, "friction_start_deg": 30.0, "max_strain": 0.25, "inertial_number": 1e-3,
         "rate_mode": "true", "record_every": 5e-4, "snapshot_every": 0.05, "n": 8000,
         "tests": list(kfs.FIG4), **cfg.get("fig4", {})}
    eng = cfg.get("engine", {})
    # one rule for the whole script (samples, limits, tests) and its cache names (rule_tag)
    Simulation.default_timestep_rule = resolved_timestep_rule(args.rule or eng.get("timestep_rule"))
    numba.set_num_threads(int(eng.get("threads", 1)))
    damping = float(eng.get("damping", 0.2))
    model = ContactModel.from_dict(cfg.get("model", {}))
    n = int(args.n or f["n"])
    if args.max_strain is not None:
        f["max_strain"] = args.max_strain
    if args.inertial_number is not None:
        f["inertial_number"] = args.inertial_number
    tests = [kfs._norm_name(t, "TMD") for t in (args.tests or f["tests"])]
    bad = [t for t in tests if t not in kfs.TUNING]
    if bad:
        print(f"warning: {bad} are prediction-checking tests (not in kfs.TUNING)", file=sys.stderr)
    out = Path(args.out) if args.out else HERE / "out" / f"fig4_kfs_n{n}"
    cache = Path(args.cache) if args.cache else HERE / "out" / "fig4_cache"
    out.mkdir(parents=True, exist_ok=True)
    prog = kfs.test_programme()
    sig3 = {t: prog[t].sigma3_0 for t in tests}
    limits = limits_for([sig3[t] for t in tests], f, model, n, cache)

    curves, labs, metrics, summary = {}, {}, {}, {}
    # the REFD friction schedule is part of a sample's name (none for "factor", the old caches' one)
    schedule_tag = "".join(f"_{v}" for v in preparation_inputs().values())
    for t in tests:
        entry = prog[t]
        s3 = sig3[t]
        lim = limits[round(s3, 3)]
        tdir = out / t
        settings = {"n": n, "seed": f["seed"], "scale": f["scale"], "ID0": entry.ID0, "sigma3": s3,
                    "inertial_number": f["inertial_number"], "max_strain": f["max_strain"],
                    "rate_mode": f["rate_mode"], "model": model.to_dict(), "damping": damping,
                    "friction_start_deg": f["friction_start_deg"], "method": f["method"], **preparation_inputs(),
                    **timestep_rule_inputs(None)}
        meta_path = tdir / "meta.json"
        done = False
        if meta_path.exists() and not args.force:
            m = json.loads(meta_path.read_text())
            done = m.get("stopped_because") == "max_strain" and m.get("settings") == json.loads(json.dumps(settings))
        if done:
            h = read_history(tdir / "history.csv")
            m = json.loads(meta_path.read_text())
            curve = {k: h[k] for k in ("eps_a", "eps_v", "q", "p")}
            info = m["sample"]
            wall = m["wallclock_s"]
            cpu = m.get("cpu_s", float("nan"))
            print(f"{t}: reusing the finished run in {tdir} ({wall:.0f} s)")
        else:
            print(f"{t}: sigma3 = {s3 / 1e3:.1f} kPa, ID0 = {entry.ID0:.3f} -> e0 = {lim.void_ratio(entry.ID0):.4f} "
                  f"(DEM e_min {lim.e_min:.4f}, e_max {lim.e_max:.4f})", flush=True)
            sim, info = prepare_sample(
                3, n, s3, model, log=print, seed=f["seed"], scale=f["scale"], by=f["by"], density=f["density"], damping=damping,
                method=f["method"], ID0=entry.ID0, limits=lim, friction_start_deg=f["friction_start_deg"],
                cache=cache / (f"sample_{t}_n{n}_s{f['seed']}_x{f['scale']:g}_{f['method']}"
                               f"_f{f['friction_start_deg']:g}{schedule_tag}{rule_tag()}.npz"))
            if info.get("loaded_from_cache"):
                print(f"  sample from cache: {info}")
            res = drained_triaxial(sim, s3, max_strain=f["max_strain"], inertial_number=f["inertial_number"],
                                   rate_mode=f["rate_mode"], record_every=f["record_every"],
                                   snapshot_every=f["snapshot_every"], outdir=tdir, overwrite=True,
                                   meta={"settings": settings, "sample": info, "lab": t})
            curve = {k: res.history[k] for k in ("eps_a", "eps_v", "q", "p")}
            wall = res.wallclock_s
            cpu = res.cpu_s
            print(f"  sheared to {100 * res.eps_a[-1]:.1f} % in {wall:.0f} s ({res.steps} steps, "
                  f"rate {res.strain_rate:.3g} 1/s, I = {res.inertial_number:.2g})", flush=True)
        lab = kfs.read_drained(t)
        label = f"{t} {s3 / 1e3:.0f} kPa"
        curves[label] = curve
        labs[label] = lab
        metrics[t] = compare_drained(curve, lab)
        summary[t] = {"sigma3": s3, "ID0_lab": entry.ID0, "e0_lab": entry.e0, "e0_dem": info.get("e0", info.get("e")),
                      "ID0_dem": info["ID"], "e_min_dem": lim.e_min, "e_max_dem": lim.e_max,
                      "triaxial_wallclock_s": wall, "triaxial_cpu_s": cpu, "metrics": metrics[t]}
    title = (f"KFS drained triaxial, dense (report Fig. 4): {n} spheres, E_c 5e8 Pa, nu_c 0.1, k_r 0.15, "
             f"eta 0.5, friction {model.params['friction_deg']:g} deg")
    png = plot_triaxial(curves, out / "fig4_kfs.png", labs=labs, title=title)
    table = error_table(metrics)
    head = (f"KFS Fig. 4 reproduction: {n} spheres (KFS x{f['scale']:g}), I = {f['inertial_number']:g}, "
            f"damping {damping:g}\n\n"
            "| test | sigma3 [kPa] | ID0 lab | ID0 DEM | e0 DEM | e_min DEM | e_max DEM | triaxial wall-clock [s] "
            "| triaxial CPU [s] |\n"
            "|---|---|---|---|---|---|---|---|---|\n")
    for t, s in summary.items():
        head += (f"| {t} | {s['sigma3'] / 1e3:.1f} | {s['ID0_lab']:.3f} | {s['ID0_dem']:.3f} | {s['e0_dem']:.4f} | "
                 f"{s['e_min_dem']:.4f} | {s['e_max_dem']:.4f} | {s['triaxial_wallclock_s']:.0f} | "
                 f"{s['triaxial_cpu_s']:.0f} |\n")
    (out / "errors.md").write_text(head + "\n" + table)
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
