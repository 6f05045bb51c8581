"""The KFS table before and after: every model version of a `liquefy calibrate` run on every test.

    liquefy calibrate experiments/kfs_loop/MODEL.toml experiments/kfs_loop/MEASUREMENTS.toml --auto \
        --max-effects 1 --out out/kfs_loop --cache out/kfs_loop/cache
    python experiments/kfs_loop/table.py out/kfs_loop [--cache out/kfs_loop/cache]

For each version in OUT/summary.json (the fitted starting model, then each added effect) it writes
the version's MODEL.toml into OUT/versions/K/ and runs `liquefy.calibrate.loop.compare` with it on the same
cache (every run was made by the calibration, so nothing is computed), then prints a markdown table
per test: peak friction angle (lab, each version; mean over the seeds), q NRMSE on the measured strain
range (mean over the seeds), and the issue's goals on the validation tests (phi_peak within 1.5 deg,
q NRMSE below 10 %).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from liquefy.calibrate import loop
from liquefy.calibrate.loop import Version
from liquefy.calibrate.measurements import read_model

HERE = Path(__file__).resolve().parent


def _version_model(out: Path, k: int, model: dict, spec) -> Path:
    from liquefy.laws import ContactModel
    cm = ContactModel.from_dict(model)
    free = tuple(p for p in spec.free if p.name in cm.params)
    path = out / "versions" / str(k) / "MODEL.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    return loop.write_model_toml(path, spec, Version(cm.names(), dict(cm.params), free))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="the calibrate command's --out folder")
    ap.add_argument("--cache", default=None, help="its --cache folder (default OUT/cache)")
    ap.add_argument("--model", default=str(HERE / "MODEL.toml"))
    ap.add_argument("--measurements", default=str(HERE / "MEASUREMENTS.toml"))
    a = ap.parse_args()
    out = Path(a.out)
    cache = Path(a.cache) if a.cache else out / "cache"
    summary = json.loads((out / "summary.json").read_text())
    spec = read_model(a.model)
    results = []
    for k, v in enumerate(summary["versions"]):
        toml = _version_model(out, k, v["model"], spec)
        s = loop.compare(toml, a.measurements, out / "versions" / str(k), cache=cache, progress=False,
                         log=lambda *_: None)
        results.append((v["added"] or "fitted start", s))
    names = [n for n, _ in results]
    head = ["test", "role", "sigma3 [kPa]", "ID0", "phi_peak lab"] + [f"phi_peak {n}" for n in names] + \
           [f"q NRMSE {n}" for n in names]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    tests = results[0][1]["tests"]
    goal = {n: [0, 0] for n in names}
    for t, info in tests.items():
        c = info["conditions"]
        lab = next((r["measured"] for r in info["features"] if r["feature"] == "phi_peak_deg"), float("nan"))
        phis, nrs = [], []
        for n, s in results:
            ti = s["tests"][t]
            phi = next((r["model"] for r in ti["features"] if r["feature"] == "phi_peak_deg"), float("nan"))
            nr = ti["nrmse"].get("q", float("nan"))
            phis.append(f"{phi:.1f}")
            nrs.append(f"{100 * nr:.1f} %")
            if info["role"] == "validation":
                goal[n][0] += abs(phi - lab) <= 1.5 and nr < 0.10
                goal[n][1] += 1
        print(f"| {t} | {info['role']} | {c['sigma3'] / 1e3:.0f} | {c.get('ID0', float('nan')):.2f} | {lab:.1f} | "
              + " | ".join(phis + nrs) + " |")
    print()
    for n in names:
        print(f"{n}: {goal[n][0]} of {goal[n][1]} validation tests meet phi_peak within 1.5 deg and q NRMSE < 10 %")


if __name__ == "__main__":
    main()
