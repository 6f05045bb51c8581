"""e_min / e_max of the up-scaled KFS grading by isotropic compression (report section 3.1.1).

The report finds the limit void ratios by isotropic compression with the contact friction set
low (densest, e_min) or high (loosest, e_max), E_c = 5e8 Pa, nu_c = 0.1, rho = 2660 kg/m3, and
studies the effect of the friction (0 to 60 deg) and of the number of particles. This script
repeats that study:

  * friction sweep: one sample of ``n_friction_sweep`` spheres per friction in ``frictions_deg``;
  * size study: e at ``friction_min_deg`` and ``friction_max_deg`` for each N in ``sizes``
    (and each seed in ``seeds``).

Every sample is a seeded random cloud compressed to ``pressure`` (quasi-static: every axis within
1 % of the target, unbalanced force < 0.01) by the ``isotropic_compression`` protocol on the
driver (:func:`liquefy.compression.isotropic_compression`). The e_min / e_max of one cloud along a
pressure path is the ``limit_void_ratios`` test kind (``liquefy run`` with ``[test] kind =
"limit_void_ratios"``, :func:`liquefy.limits.limit_void_ratio_curve`).
Results go to ``OUT/results.csv`` one row per run as it finishes (a re-run skips the runs already
there), ``OUT/limits.json`` (e_min / e_max per N) and ``OUT/limit_void_ratios.png``. Default OUT: experiments/out/limit_void_ratios.

    python experiments/limit_void_ratios.py                 # the TOML next to this script (~5 min, 1 core)
    python experiments/limit_void_ratios.py --quick         # 250 / 500 spheres, 4 frictions (< 1 min)
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
import tomllib
from pathlib import Path

import numba
import numpy as np

from liquefy.gsd import KFS, sample_radii
from liquefy.laws import ContactModel
from liquefy.compression import with_friction, cloud_simulation, isotropic_compression
from liquefy.void_ratio import VoidRatioLimits

HERE = Path(__file__).resolve().parent
FIELDS = ("study", "n", "seed", "friction_deg", "pressure", "method", "e", "porosity", "Z", "unbalanced",
          "converged", "steps", "wallclock_s")


def run_one(n, seed, friction, st, model):
    r = sample_radii(KFS, int(n), int(seed), scale=float(st.get("scale", 10.0)), dim=3)
    method = st.get("method", "servo")
    sim = cloud_simulation(r, 3, int(seed), with_friction(model, friction), damping=float(st.get("damping", 0.2)),
                           density=float(st.get("density", 2660.0)), for_growth=method == "growth")
    t = time.perf_counter()
    res = isotropic_compression(sim, float(st.get("pressure", 1e5)), method=method)
    return {"n": int(n), "seed": int(seed), "friction_deg": float(friction), "pressure": float(st.get("pressure", 1e5)),
            "method": method, "e": res.void_ratio, "porosity": res.porosity, "Z": res.coordination,
            "unbalanced": res.unbalanced, "converged": int(res.converged), "steps": res.steps,
            "wallclock_s": round(time.perf_counter() - t, 2)}


def load_done(path):
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def key(study, n, seed, friction):
    return (study, int(n), int(seed), round(float(friction), 6))


def plot(rows, st, path):
    from liquefy.plots import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.3))
    fr = sorted((r for r in rows if r["study"] == "friction"), key=lambda r: float(r["friction_deg"]))
    if fr:
        a1.plot([float(r["friction_deg"]) for r in fr], [float(r["e"]) for r in fr], "o-")
        a1.set_title(f"void ratio after isotropic compression, N = {fr[0]['n']}")
    a1.set_xlabel("contact friction angle during compression [deg]")
    a1.set_ylabel("void ratio e [-]")
    a1.grid(alpha=0.3)
    sz = [r for r in rows if r["study"] == "size"]
    for phi, lab, mk in ((float(st.get("friction_min_deg", 0.0)), "e_min", "v"),
                         (float(st.get("friction_max_deg", 60.0)), "e_max", "^")):
        sel = sorted((r for r in sz if abs(float(r["friction_deg"]) - phi) < 1e-9), key=lambda r: int(r["n"]))
        if sel:
            ns = sorted({int(r["n"]) for r in sel})
            mean = [np.mean([float(r["e"]) for r in sel if int(r["n"]) == k]) for k in ns]
            a2.semilogx([int(r["n"]) for r in sel], [float(r["e"]) for r in sel], mk, color="0.6")
            a2.semilogx(ns, mean, mk + "-", label=f"{lab} (friction {phi:g} deg)")
    if sz:
        ns_all = sorted({int(r["n"]) for r in sz})
        a2.set_xticks(ns_all)
        a2.set_xticklabels([str(k) for k in ns_all])
        a2.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    a2.set_xlabel("number of spheres N")
    a2.set_ylabel("void ratio e [-]")
    a2.set_title(f"limit void ratios at p = {float(st.get('pressure', 1e5)) / 1e3:g} kPa")
    a2.grid(alpha=0.3, which="both")
    a2.legend()
    return save_figure(fig, path, f"KFS x{float(st.get('scale', 10.0)):g}, isotropic compression "
                                  f"({st.get('method', 'servo')})", dpi=130)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=HERE / "limit_void_ratios.toml")
    ap.add_argument("--out", default=None, help="output folder (default experiments/out/limit_void_ratios)")
    ap.add_argument("--quick", action="store_true", help="small version: N 250/500, frictions 0/20/40/60")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    with open(args.config, "rb") as f:
        cfg = tomllib.load(f)
    st = cfg.get("study", {})
    model = ContactModel.from_dict(cfg.get("model", {}))
    if args.quick:
        st = {**st, "frictions_deg": [0, 20, 40, 60], "n_friction_sweep": 250, "sizes": [250, 500]}
    out = Path(args.out) if args.out else HERE / "out" / ("limit_void_ratios_quick" if args.quick else "limit_void_ratios")
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "results.csv"
    rows = load_done(csv_path)
    done = {key(r["study"], r["n"], r["seed"], r["friction_deg"]) for r in rows}
    jobs = []
    seeds = st.get("seeds", [1])
    for phi in st.get("frictions_deg", [0, 10, 20, 30, 40, 50, 60]):
        jobs.append(("friction", int(st.get("n_friction_sweep", 1000)), int(seeds[0]), float(phi)))
    for n in st.get("sizes", [250, 500, 1000, 2000, 4000]):
        for seed in seeds:
            for phi in (float(st.get("friction_min_deg", 0.0)), float(st.get("friction_max_deg", 60.0))):
                jobs.append(("size", int(n), int(seed), phi))
    new = not csv_path.exists()
    with open(csv_path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        if new:
            w.writeheader()
        for study, n, seed, phi in jobs:
            k = key(study, n, seed, phi)
            if k in done:
                continue
            # the friction sweep and the size study share runs with the same (n, seed, friction)
            same = next((r for r in rows if key(r["study"], r["n"], r["seed"], r["friction_deg"])[1:] == k[1:]), None)
            if same is not None:
                row = {**{c: same[c] for c in FIELDS}, "study": study}
            else:
                row = {"study": study, **run_one(n, seed, phi, st, model)}
                print(f"{study:8s} N={n:5d} seed={seed} friction={phi:4.1f} deg: e = {row['e']:.4f} "
                      f"(Z = {row['Z']:.2f}, {row['steps']} steps, {row['wallclock_s']:.1f} s)", flush=True)
            w.writerow(row)
            f.flush()
            rows.append({c: str(row[c]) for c in FIELDS})
            done.add(k)
    # limits per N
    limits = {}
    for n in sorted({int(r["n"]) for r in rows if r["study"] == "size"}):
        lo = [float(r["e"]) for r in rows if r["study"] == "size" and int(r["n"]) == n
              and abs(float(r["friction_deg"]) - float(st.get("friction_min_deg", 0.0))) < 1e-9]
        hi = [float(r["e"]) for r in rows if r["study"] == "size" and int(r["n"]) == n
              and abs(float(r["friction_deg"]) - float(st.get("friction_max_deg", 60.0))) < 1e-9]
        if lo and hi:
            lim = VoidRatioLimits(float(np.mean(lo)), float(np.mean(hi)), float(st.get("pressure", 1e5)), n,
                                  float(st.get("friction_min_deg", 0.0)), float(st.get("friction_max_deg", 60.0)),
                                  {"seeds": len(lo), "method": st.get("method", "servo")})
            limits[n] = lim.to_dict()
            print(f"N = {n:5d}: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}")
    (out / "limits.json").write_text(json.dumps(limits, indent=2))
    png = plot(rows, st, out / "limit_void_ratios.png")
    fr = sorted((r for r in rows if r["study"] == "friction"), key=lambda r: float(r["friction_deg"]))
    print("friction sweep: " + ", ".join(f"{float(r['friction_deg']):g} deg: {float(r['e']):.4f}" for r in fr))
    print(f"results {csv_path}, plot {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
