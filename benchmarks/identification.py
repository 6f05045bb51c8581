"""Identification benchmark of the loop (issue 22, item 7): is the hidden effect named, and only it?

Data: liquefy's own drained biaxial tests (2D; s50 and s200 calibration, s100 validation) made
with a hidden effect, by ANOTHER preparation than the model's: the data's samples have DATA_N
discs, the model's MODEL_N (another packing size: another cloud, another density at equal
protocol). K data packings per hidden effect (seeds 1001..1000 + K, none of the model's seeds).
The model: linear + Coulomb, friction free, the loop's default seeds, every registered candidate
competing (`[diagnose] candidates` is not set). Hidden: none, rolling, bond, viscous, and a
dose-response of the rolling coefficient (0.05, 0.1 beside 0.3 and 0 = none).

The pass rule is fixed here, printed before any run, and never changed after one:
* each hidden effect (rolling 0.3, bond, viscous) is named ("missing: X") in >= 8 of 10 data
  packings (>= 4 of 5);
* the negative control (none) names an effect in <= 1 of 10 (0 of 5);
* the dose-response rows and the interval coverage of the hidden parameters (calibrate --add of
  the hidden effect; 95 % intervals) are reported, not judged.
"This data cannot decide" counts as not named and as no false name.

    python benchmarks/identification.py [--packings 5] [--workers 2] [--no-coverage] [--dry-run]

writes docs/identification.md and docs/identification_confusion.png. Cost: every data set is one
`diagnose` (a base fit, the screening of 3 candidates, up to 3 re-fits, fresh-seed evaluations)
plus one `calibrate --add` for the coverage, each a few hundred short 2D runs; --dry-run prints
the plan and the rule without running anything.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.append(str(ROOT / "tests"))  # the loop proof's tests, loading and model text are the tests' (tiny_loop.py)

from tiny_loop import BIAXIAL_LOADING as LOADING  # noqa: E402
from tiny_loop import BIAXIAL_TESTS as TESTS  # noqa: E402
from tiny_loop import LINEAR_MODEL  # noqa: E402

MODEL_N, DATA_N = 150, 200
MARK_BEGIN = "<!-- identification table: written by python benchmarks/identification.py -->"
MARK_END = "<!-- end of the identification table -->"
HIDDEN = {
    "none": {"normal": "linear", "params": {"friction_deg": 30.0}},
    "rolling": {"normal": "linear", "rolling": "rolling",
                "params": {"friction_deg": 25.0, "rolling_stiffness": 0.5, "rolling_coefficient": 0.3}},
    "bond": {"normal": "linear", "cohesion": "bond",
             "params": {"friction_deg": 30.0, "normal_cohesion": 1e6, "shear_cohesion": 1e6}},
    "viscous": {"normal": "linear", "damping": "viscous", "params": {"friction_deg": 30.0, "restitution": 0.3}},
}
DOSE = {f"rolling {c}": {"normal": "linear", "rolling": "rolling",
                         "params": {"friction_deg": 25.0, "rolling_stiffness": 0.5, "rolling_coefficient": c}}
        for c in (0.05, 0.1)}
EFFECT_OF = {"none": None, "rolling": "rolling", "bond": "bond", "viscous": "viscous",
             **{k: "rolling" for k in DOSE}}


def model_toml(seeds) -> str:
    return (LINEAR_MODEL
            + f"[free]\nfriction_deg = [10.0, 60.0]\n[sample]\nn = {MODEL_N}\nseeds = {json.dumps(list(seeds))}\n"
            f"[engine]\ndamping = 0.2\nthreads = 1\n[loading]\ninertial_number = {LOADING['inertial_number']}\n"
            f"max_strain = {LOADING['max_strain']}\n")


def pass_rule(k: int) -> str:
    hit, false = (8, 1) if k >= 10 else (4, 0) if k >= 5 else (k, 0)
    return (f"PASS RULE (fixed before any run): each of rolling, bond, viscous named in >= {hit} of {k} data packings; "
            f"the negative control names an effect in <= {false} of {k}; dose-response and interval coverage reported")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packings", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-coverage", action="store_true")
    ap.add_argument("--dry-run", action="store_true")
    ap.add_argument("--work", default=str(ROOT / "benchmarks" / "results" / "identification"))
    a = ap.parse_args(argv)
    from liquefy.calibrate.measurements import DEFAULT_SEEDS
    k = a.packings
    if k < 1:
        print(f"identification: error: --packings = {k}, must be >= 1", file=sys.stderr)
        return 2
    rule = pass_rule(k)
    print(rule, flush=True)
    cases = {**HIDDEN, **DOSE}
    print(f"plan: {len(cases)} hidden cases x {k} data packings = {len(cases) * k} diagnoses"
          + ("" if a.no_coverage else f" + {(len(cases) - 1) * k} calibrate --add") +
          f"; model {MODEL_N} discs on seeds {list(DEFAULT_SEEDS)}, data {DATA_N} discs", flush=True)
    if a.dry_run:
        return 0
    from liquefy.calibrate import loop
    from liquefy.calibrate.synthetic import write_measurements
    from liquefy.plots import plt, save_figure
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    (work / "MODEL.toml").write_text(model_toml(DEFAULT_SEEDS))
    kw = {"workers": a.workers, "progress": False, "cache": work / "cache"}
    # one line per finished data set, written as it goes: a rerun with the same --work skips what is done
    done_file = work / "rows.jsonl"
    done = {}
    if done_file.exists():
        for line in done_file.read_text().splitlines():
            r = json.loads(line)
            done[(r["case"], r["seed"])] = r
    rows = []
    for case, model in cases.items():
        for j in range(k):
            seed = 1001 + j
            if (case, seed) in done and (done[(case, seed)]["covered"] is not None or a.no_coverage
                                         or EFFECT_OF[case] is None):
                rows.append(done[(case, seed)])
                print(f"{case} / packing {seed} (done before): {done[(case, seed)]['verdict']}", flush=True)
                continue
            t1 = time.time()
            d = work / f"{case.replace(' ', '_')}_{seed}"
            meas = write_measurements(d / "data", model, TESTS, n=DATA_N, seed=seed, engine={"threads": 1},
                                      loading=LOADING, title=f"hidden {case}, packing {seed}")
            s = loop.diagnose(work / "MODEL.toml", meas, d / "diagnose", **kw)
            row = {"case": case, "seed": seed, "verdict": s["verdict"], "missing": s["missing"], "covered": None}
            eff = EFFECT_OF[case]
            if eff and not a.no_coverage:
                c = loop.calibrate(work / "MODEL.toml", meas, d / "calibrate", add=eff, **kw)
                iv = c["versions"][-1]["parameters"]["parameters"]
                hidden = {p: v for p, v in model["params"].items() if p in iv and p != "friction_deg"}
                row["covered"] = all(iv[p]["low"] <= v <= iv[p]["high"] for p, v in hidden.items())
            row["wall_s"] = round(time.time() - t1, 1)
            rows.append(row)
            with done_file.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"{case} / packing {seed} ({row['wall_s']:.0f} s): {s['verdict']}", flush=True)
    names = ["adequate", "rolling", "bond", "viscous", "cannot decide", "inadequate, unexplained"]

    def label(r):
        if r["verdict"].startswith("these data cannot decide"):
            return "cannot decide"
        if r["verdict"].startswith("inadequate"):
            return "inadequate, unexplained"
        return "adequate" if r["missing"] == "none" else r["missing"]
    table = {c: {n: sum(label(r) == n for r in rows if r["case"] == c) for n in names} for c in cases}
    ok = all(table[c][c] >= (8 if k >= 10 else 4 if k >= 5 else k) for c in ("rolling", "bond", "viscous"))
    false = sum(table["none"][n] for n in ("rolling", "bond", "viscous"))
    ok &= false <= (1 if k >= 10 else 0)
    wall = sum(r.get("wall_s", 0) for r in rows)
    md = [MARK_BEGIN, "", rule + ".", "",
          f"`python benchmarks/identification.py --packings {k}`: {len(rows)} data sets, {wall / 3600:.1f} h of wall clock "
          f"on 2 workers. Model {MODEL_N} discs on seeds {list(DEFAULT_SEEDS)}, data {DATA_N} discs on seeds "
          f"1001-{1000 + k}; every registered candidate competing.", "",
          "| hidden | " + " | ".join(names) + " | hidden parameters inside the 95 % intervals of calibrate --add |",
          "|---|" + "---|" * (len(names) + 1)]
    for c in cases:
        cov = [r["covered"] for r in rows if r["case"] == c and r["covered"] is not None]
        md.append(f"| {c} | " + " | ".join(str(table[c][n]) for n in names) + " | "
                  + (f"{sum(cov)} of {len(cov)}" if cov else "-") + " |")
    md += ["", f"**{'PASS' if ok else 'FAIL'}** (the rule above, on these counts).", "",
           "Every verdict:", "", "| hidden | data packing | verdict | wall clock [s] |",
           "|---|---|---|---|"]
    md += [f"| {r['case']} | {r['seed']} | {r['verdict']} | {r.get('wall_s', '-')} |" for r in rows]
    md += ["", MARK_END]
    doc = ROOT / "docs" / "identification.md"
    text = doc.read_text(encoding="utf-8") if doc.exists() else ""
    if MARK_BEGIN in text and MARK_END in text:
        text = text[:text.index(MARK_BEGIN)] + "\n".join(md) + text[text.index(MARK_END) + len(MARK_END):]
    else:
        text = "# Identification benchmark of the loop\n\n" + "\n".join(md) + "\n"
    doc.write_text(text, encoding="utf-8")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.imshow([[table[c][n] for n in names] for c in cases], cmap="Blues")
    ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
    ax.set_yticks(range(len(cases)), list(cases))
    for i, c in enumerate(cases):
        for j, n in enumerate(names):
            ax.text(j, i, table[c][n], ha="center", va="center", color="white" if table[c][n] > k / 2 else "black")
    ax.set_xlabel("verdict")
    ax.set_ylabel("hidden effect")
    save_figure(fig, ROOT / "docs" / "identification_confusion.png", "identification: verdict per data packing")
    print("\n".join(md))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
