"""The loop's verdicts on the YADE data: one row per hidden effect from each diagnosis's summary.json.

    python experiments/yade_loop/make_measurements.py --out out/yade/data
    liquefy diagnose experiments/yade_loop/MODEL.toml out/yade/data/<effect>/MEASUREMENTS.toml --out out/yade/<effect>
    python experiments/yade_loop/table.py out/yade

Prints a markdown table: the hidden effect (the data's README), the verdict's kind, the effect named
missing and the closest, the base's gate (p and test), the fitted friction angle and modulus with their
intervals, error_total of the fit and of the best re-fit, and the DEM runs. A folder without a
summary.json (a diagnosis not run) is listed as not run, never left out.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from make_measurements import EFFECTS

#: what each data set hides, in the loop's names (the data's README)
TRUTH = {"plain": "none", "rolling": "rolling (and twisting)", "cohesion": "bond", "hertz": "hertz"}


def _param(fp: dict, name: str, fmt: str) -> str:
    q = (fp.get("parameters") or {}).get(name)
    if q is None:
        return "-"
    return f"{q['value']:{fmt}} [{q['low']:{fmt}}, {q['high']:{fmt}}]"


def row(effect: str, folder: Path) -> list[str]:
    f = folder / "summary.json"
    if not f.is_file():
        return [effect, TRUTH[effect], "not run"] + ["-"] * 7
    s = json.loads(f.read_text())
    kind = s["verdict"].split(":")[0].split(" (")[0]
    ad = s.get("adequacy") or {}
    gate = f"{ad.get('p_value', float('nan')):.2g} ({ad.get('test', '?')})"
    confirmed = [e for e in s["ranking"] if e.get("confirmed") and e.get("achieved_error") is not None]
    best = min(confirmed, key=lambda e: e["achieved_error"]) if confirmed else None
    err = f"{s['error_total']:.1f}" + (f" -> {best['achieved_error']:.1f} ({best['effect']})" if best else "")
    fp = s.get("fitted_parameters") or {}
    return [effect, TRUTH[effect], kind, s["missing"], s.get("closest") or "-", gate,
            _param(fp, "friction_deg", ".1f"), _param(fp, "young", ".3g"), err, str(s.get("dem_runs", "?"))]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="folder holding one diagnosis folder per effect")
    a = ap.parse_args(argv)
    head = ["data", "hidden", "verdict", "missing", "closest", "base gate p", "friction_deg [deg]", "young [Pa]",
            "error_total (best re-fit)", "DEM runs"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for e in EFFECTS:
        print("| " + " | ".join(row(e, a.out / e)) + " |")


if __name__ == "__main__":
    main()
