"""e0 and fabric of moist-tamped and air-pluviated samples against friction compaction (REFD's e_min / e_max)
(docs/preparation.md).

For each seed (its own cloud of the up-scaled KFS curve, 2D, 400 discs by default (docs: 150) at p0 = 30 kPa, test law linear
E_c 5e8 Pa, friction 30 deg) and each of two test laws (the report's cyclic law, without rolling resistance,
and the same with the report's rolling resistance k_r = 0.15, eta = 0.5): compaction at 0 deg (e_min) and
60 deg (e_max, the loosest friction compaction; the test law is then set without re-settling, as the
cyclic test takes its sample, and once more settled at p0 with the test law) and moist tamping (liquefy.tamping) at the default tamping
stress 0.1 p0 with cohesions of 10 (the default) and 30 times it, and air pluviation (liquefy.pluviation)
from drop heights 0, the default (the KFS terminal velocity, 4.3 cm) and 30 cm. For every sample: e0, ID against e_min /
e_max of the same cloud and law, Z (contacts per particle), the rattler-free mechanical Z_m
(fabric.coordination) and the bond-orientational order psi6 (global and local, fabric.order); for the tamped
ones also e as tamped, before saturation, for the pluviated ones e as deposited under gravity (in the cell
closed at the highest grain), before the compression to p0. Rows are cached in --cache (one JSON per sample).

    PYTHONPATH=. python experiments/loose_preparation_table.py [--seeds 1 2 3 4] [--n 400] [--write-docs]
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from fabric.coordination import mechanical_coordination_number
from fabric.order import psi
from liquefy import measure
from liquefy.docs_figures import write_block
from liquefy.laws import ContactModel
from liquefy.pluviation import DEFAULT_PLUVIATION_HEIGHT
from liquefy.sample import prepare_sample

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "preparation.md"
BEGIN = "<!-- preparation table: written by experiments/loose_preparation_table.py --write-docs -->"
END = "<!-- end of preparation table -->"
P0 = 30e3
#: (label, prepare_sample keywords)
METHODS = (("compaction 0 deg (e_min)", {"compaction_friction_deg": 0.0}),
           ("compaction 60 deg (e_max)", {"compaction_friction_deg": 60.0}),
           ("compaction 60 deg, then settled at p0 with the test law", {"compaction_friction_deg": 60.0, "settle": True}),
           ("moist tamping, 3 kPa, cohesion 30 kPa (default)", {"preparation": "moist_tamping"}),
           ("moist tamping, 3 kPa, cohesion 90 kPa", {"preparation": "moist_tamping", "tamping_cohesion": 90e3}),
           ("air pluviation, drop 0", {"preparation": "air_pluviation", "pluviation_height": 0.0}),
           (f"air pluviation, drop {DEFAULT_PLUVIATION_HEIGHT * 100:g} cm (default)", {"preparation": "air_pluviation"}),
           ("air pluviation, drop 30 cm", {"preparation": "air_pluviation", "pluviation_height": 0.3}))
#: (label, test law)
LAWS = (("no rolling resistance (the report's cyclic law)", ContactModel(params={"friction_deg": 30.0})),
        ("rolling resistance k_r 0.15, eta 0.5", ContactModel(rolling="rolling", params={
            "friction_deg": 30.0, "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})))


def fabric_of(sim) -> dict:
    """Z, mechanical Z_m and psi6 (global, local) of the contacts of ``sim``."""
    mask = sim.touching()
    bonds = np.stack([sim.pi[mask], sim.pj[mask]], axis=1).astype(int)
    g, loc = psi(sim.particles.pos[:, : sim.dim], bonds, 6)
    return {"Z": measure.coordination(sim), "Z_m": mechanical_coordination_number(bonds, sim.particles.n),
            "psi6": g, "psi6_local": loc, "random_level": 1.0 / np.sqrt(max(len(bonds), 1))}


def row_of(n: int, seed: int, law, kw: dict, cache: Path) -> dict:
    """One sample's row (cached as JSON in ``cache``)."""
    key = json.dumps([n, seed, law.to_dict(), kw], sort_keys=True)
    path = cache / f"{hashlib.sha1(key.encode()).hexdigest()[:16]}.json"
    if path.exists():
        return json.loads(path.read_text())
    t = time.perf_counter()
    kw = {"settle": False, **kw}  # as the cyclic test takes its sample: the test law set without re-settling
    sim, info = prepare_sample(2, n, P0, law, seed=seed, compaction_rolling=True, **kw)
    row = {"e0": info.e0, **fabric_of(sim), "moist_e": info.get("moist_e", info.get("deposit_e", math.nan)),
           "moist_Z": info.get("moist_Z", math.nan), "wallclock_s": time.perf_counter() - t}
    path.write_text(json.dumps(row))
    return row


def _cell(values, digits):
    v = np.asarray(values, float)
    if np.all(np.isnan(v)):
        return "-"
    return f"{np.nanmean(v):.{digits}f} ({np.nanmin(v):.{digits}f}-{np.nanmax(v):.{digits}f})"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3, 4])
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--cache", default=str(ROOT / "out" / "loose_preparation"))
    a = ap.parse_args(argv)
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for law_label, law in LAWS:
        for seed in a.seeds:
            group = []
            for label, kw in METHODS:
                r = {"law": law_label, "seed": seed, "method": label, **row_of(a.n, seed, law, kw, cache)}
                group.append(r)
            e_min, e_max = group[0]["e0"], group[1]["e0"]
            for r in group:
                r["ID"] = (e_max - r["e0"]) / (e_max - e_min)
                print(f"{law_label}, seed {seed}, {r['method']}: e0 {r['e0']:.4f} (as tamped / deposited "
                      f"{r['moist_e']:.4f}), "
                      f"ID {r['ID']:.2f}, Z {r['Z']:.2f}, Z_m {r['Z_m']:.2f}, psi6 {r['psi6']:.3f} "
                      f"(local {r['psi6_local']:.3f})", flush=True)
            rows += group
    lines = ["| test law | preparation | e0 | ID | looser than 60 deg | e as tamped / deposited | Z | Z_m | psi6 global | "
             "psi6 local |", "|---|---|---|---|---|---|---|---|---|---|"]
    for law_label, _ in LAWS:
        for label, _ in METHODS:
            sel = [r for r in rows if r["method"] == label and r["law"] == law_label]
            looser = sum(r["ID"] < 0 for r in sel) if ("tamping" in label or "pluviation" in label) else None
            lines.append(f"| {law_label} | {label} | {_cell([r['e0'] for r in sel], 4)} | "
                         f"{_cell([r['ID'] for r in sel], 2)} | "
                         f"{'-' if looser is None else f'{looser} of {len(sel)}'} | "
                         f"{_cell([r['moist_e'] for r in sel], 4)} | {_cell([r['Z'] for r in sel], 2)} | "
                         f"{_cell([r['Z_m'] for r in sel], 2)} | {_cell([r['psi6'] for r in sel], 3)} | "
                         f"{_cell([r['psi6_local'] for r in sel], 3)} |")
    levels = np.array([r["random_level"] for r in rows])
    lines += ["", f"Mean (min-max) over {len(a.seeds)} seeds ({', '.join(map(str, a.seeds))}), {a.n} discs each, "
                  f"p0 = {P0 / 1e3:g} kPa. ID against e_min / e_max of the same cloud and law. Random level of "
                  f"the global psi6 (1/sqrt(contacts)): {levels.min():.3f}-{levels.max():.3f}."]
    text = "\n".join(lines)
    print(text)
    if a.write_docs:
        write_block(DOC, BEGIN, END, text)
        print(f"wrote the table into {DOC}")


if __name__ == "__main__":
    main()
