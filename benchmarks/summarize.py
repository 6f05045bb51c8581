#!/usr/bin/env python3
"""Turn benchmarks/run_all.sh's results.jsonl into the markdown performance table (docs/performance.md).

    python3 benchmarks/summarize.py benchmarks/results/results.jsonl

Each figure is the median over the repeated runs of a tag, with the spread (min-max) beside it; a run
whose other_cpu (cores used by other processes during the timed steps) exceeded 0.15 is left out of the
median when there are clean runs of the same tag, and the table says how many were left out.
"""
import json
import statistics
import sys
from collections import defaultdict

DISTURBED = 0.15


def load(path):
    runs = defaultdict(list)
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line.startswith("{"):
                d = json.loads(line)
                runs[d["tag"]].append(d)
    return runs


def clean(rs):
    ok = [r for r in rs if (r.get("other_cpu") or 0.0) <= DISTURBED]
    return (ok, len(rs) - len(ok)) if ok else (rs, 0)


def stat(rs, key):
    v = [r[key] for r in rs]
    return statistics.median(v), min(v), max(v)


def fmt(x):
    return f"{x:.3g}" if isinstance(x, float) else str(x)


def main(path):
    runs = load(path)
    rows = []

    def rate_row(tag, what, need, zmin):
        if tag not in runs:
            return
        rs, dropped = clean(runs[tag])
        med, lo, hi = stat(rs, "particle_steps_per_s")
        z = statistics.median(r["contacts_per_particle"] for r in rs)
        ok = med >= need and z >= zmin
        note = f"{len(rs)} runs, {lo:.3g}-{hi:.3g}; Z = {z:.2f}" + (f"; {dropped} disturbed runs left out" if dropped else "")
        rows.append((what, f"`{rs[0]['cmd']}`", f"{med:.3g} particle-steps/s ({note})",
                     f">= {need:.2g}, Z >= {zmin}", "pass" if ok else "FAIL"))

    rate_row("3d_8000_t1", "3D, 8000 spheres, 1 thread", 6.5e6, 4)
    rate_row("2d_10000_t1", "2D, 10 000 discs, 1 thread", 1e7, 3)

    if "3d_10000_t1" in runs and "3d_100000_t1" in runs:
        a, da = clean(runs["3d_10000_t1"])
        b, db = clean(runs["3d_100000_t1"])
        ca = stat(a, "ns_per_particle_step")
        cb = stat(b, "ns_per_particle_step")
        ratio = cb[0] / ca[0]
        rows.append(("3D cost per particle-step, N = 1e5 / N = 1e4", f"`{b[0]['cmd']}` / `{a[0]['cmd']}`",
                     f"{ratio:.2f} ({cb[0]:.0f} ns [{cb[1]:.0f}-{cb[2]:.0f}] / {ca[0]:.0f} ns [{ca[1]:.0f}-{ca[2]:.0f}], "
                     f"{len(b)}+{len(a)} runs)", "<= 1.3", "pass" if ratio <= 1.3 else "FAIL"))
    if "3d_100000_t1" in runs and "3d_100000_t2" in runs:
        a, _ = clean(runs["3d_100000_t1"])
        b, db = clean(runs["3d_100000_t2"])
        ra, rb = stat(a, "particle_steps_per_s"), stat(b, "particle_steps_per_s")
        sp = rb[0] / ra[0]
        rows.append(("2 threads vs 1, N = 1e5 (3D)", f"`{b[0]['cmd']}` / `--threads 1`",
                     f"{sp:.2f}x ({rb[0]:.3g} [{rb[1]:.3g}-{rb[2]:.3g}] / {ra[0]:.3g} [{ra[1]:.3g}-{ra[2]:.3g}])"
                     + (f"; {db} disturbed runs left out" if db else ""), ">= 1.6x", "pass" if sp >= 1.6 else "FAIL"))
    if "cache_run1" in runs and "cache_run2" in runs:
        r1, r2 = runs["cache_run1"][-1], runs["cache_run2"][-1]
        ok = r2["cache_saves"] == 0 and r2["cache_loads"] > 0
        rows.append(("a second run compiles nothing", f"`{r2['cmd']}`, twice",
                     f"run 1: {r1['cache_saves']} functions compiled and saved, {r1['process_seconds']} s; "
                     f"run 2: {r2['cache_saves']} saved, {r2['cache_loads']} loaded, {r2['process_seconds']} s",
                     "0 compiled in run 2", "pass" if ok else "FAIL"))
    for tag, what in (("3d_1e6_t1", "10^6 spheres (3D), 1 thread"), ("3d_1e6_t2", "10^6 spheres (3D), 2 threads")):
        if tag in runs:
            r = runs[tag][-1]
            ok = r["peak_rss_mb"] <= 2048
            rows.append((f"peak RSS, {what}", f"`{r['cmd']}`",
                         f"{r['peak_rss_mb']:.0f} MB ({r['particle_steps_per_s']:.3g} particle-steps/s, Z = "
                         f"{r['contacts_per_particle']:.2f}, {r['prep']})", "<= 2048 MB", "pass" if ok else "FAIL"))
    if "yade_compare" in runs:
        r = runs["yade_compare"][-1]
        ratio = r.get("ratio_liquefy_over_yade")
        z = r.get("contacts_per_particle", {})
        ys, ls = r.get("yade_spread", {}), r.get("liquefy_spread", {})
        rows.append(("liquefy / YADE 2023.02a, 3D 8000 spheres, 1 thread, same kind of packing", f"`{r['cmd']}`",
                     f"{ratio:.2f}x (YADE {r['yade_particle_steps_per_s']:.3g} [{ys.get('min', 0):.3g}-{ys.get('max', 0):.3g}], "
                     f"liquefy {r['liquefy_particle_steps_per_s']:.3g} [{ls.get('min', 0):.3g}-{ls.get('max', 0):.3g}]; "
                     f"Z YADE {z.get('yade', float('nan')):.2f}, liquefy {z.get('liquefy', float('nan')):.2f})"
                     if ratio else "no YADE figure", ">= 5x (6.5e6 = 5 x YADE's 1.3e6)",
                     "pass" if ratio and ratio >= 5 else "FAIL"))

    print("| figure | command | measured | required | |")
    print("|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/results.jsonl")
