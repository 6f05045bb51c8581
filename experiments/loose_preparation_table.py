"""e0 and fabric of moist-tamped samples against REFD / friction compaction (docs/preparation.md).

For each seed (its own cloud of the up-scaled KFS curve, 2D, 100 discs at p0 = 30 kPa, test law linear
E_c 5e8 Pa, friction 30 deg): compaction at 0 deg (e_min), 30 deg, 60 deg (e_max, REFD's loosest) and moist
tamping (liquefy.tamping) at the default tamping stress 0.1 p0 with cohesions of 3, 10 (the default) and 30
times it. For every sample: e0, ID against e_min / e_max of the same cloud, Z (contacts per particle, all
particles), the rattler-free mechanical Z_m (fabric.coordination), and the bond-orientational order psi6
(global and local, fabric.order; random level 1/sqrt(bonds)).

    PYTHONPATH=. python experiments/loose_preparation_table.py [--seeds 1 2 3 4 5] [--n 100] [--write-docs]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from fabric.coordination import mechanical_coordination_number
from fabric.order import psi
from liquefy import measure
from liquefy.docs_figures import write_block
from liquefy.laws import ContactModel
from liquefy.sample import prepare_sample

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "preparation.md"
BEGIN = "<!-- preparation table: written by experiments/loose_preparation_table.py --write-docs -->"
END = "<!-- end of preparation table -->"
P0 = 30e3
#: (label, prepare_sample keywords)
METHODS = (("compaction 0 deg (e_min)", {"compaction_friction_deg": 0.0}),
           ("compaction 30 deg", {"compaction_friction_deg": 30.0}),
           ("compaction 60 deg (e_max)", {"compaction_friction_deg": 60.0}),
           ("moist tamping, cohesion 3 x 3 kPa", {"preparation": "moist_tamping", "tamping_cohesion": 9e3}),
           ("moist tamping, cohesion 10 x 3 kPa (default)", {"preparation": "moist_tamping"}),
           ("moist tamping, cohesion 30 x 3 kPa", {"preparation": "moist_tamping", "tamping_cohesion": 90e3}))


def fabric_of(sim) -> dict:
    """Z, mechanical Z_m and psi6 (global, local) of the contacts of ``sim``."""
    mask = sim.touching()
    bonds = np.stack([sim.pi[mask], sim.pj[mask]], axis=1).astype(int)
    g, loc = psi(sim.particles.pos[:, : sim.dim], bonds, 6)
    return {"Z": measure.coordination(sim), "Z_m": mechanical_coordination_number(bonds, sim.particles.n),
            "psi6": g, "psi6_local": loc, "random_level": 1.0 / np.sqrt(max(len(bonds), 1))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3, 4, 5])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--write-docs", action="store_true")
    ap.add_argument("--cache", default=str(ROOT / "out" / "loose_preparation"))
    a = ap.parse_args(argv)
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    model = ContactModel(params={"friction_deg": 30.0})
    rows = []
    for seed in a.seeds:
        e = {}
        for label, kw in METHODS:
            t = time.perf_counter()
            key = "_".join(f"{k}{v}" for k, v in kw.items())
            sim, info = prepare_sample(2, a.n, P0, model, seed=seed, compaction_rolling=True, settle=False,
                                       cache=cache / f"n{a.n}_seed{seed}_{key}.npz", **kw)
            e[label] = info.e0
            rows.append({"seed": seed, "method": label, "e0": info.e0, **fabric_of(sim),
                         "wallclock_s": time.perf_counter() - t})
        e_min, e_max = e[METHODS[0][0]], e[METHODS[2][0]]
        for r in rows[-len(METHODS):]:
            r["ID"] = (e_max - r["e0"]) / (e_max - e_min)
            print(f"seed {seed}, {r['method']}: e0 {r['e0']:.4f}, ID {r['ID']:.2f}, Z {r['Z']:.2f}, Z_m {r['Z_m']:.2f}, "
                  f"psi6 {r['psi6']:.3f} (local {r['psi6_local']:.3f}) ({r['wallclock_s']:.0f} s)", flush=True)
    (cache / "rows.json").write_text(json.dumps(rows, indent=2))
    lines = ["| preparation | e0 (mean, min-max) | ID (mean, min-max) | Z | Z_m | psi6 global | psi6 local |",
             "|---|---|---|---|---|---|---|"]
    for label, _ in METHODS:
        sel = [r for r in rows if r["method"] == label]
        col = {k: np.array([r[k] for r in sel]) for k in ("e0", "ID", "Z", "Z_m", "psi6", "psi6_local")}
        lines.append(f"| {label} | {col['e0'].mean():.4f} ({col['e0'].min():.4f}-{col['e0'].max():.4f}) | "
                     f"{col['ID'].mean():.2f} ({col['ID'].min():.2f}-{col['ID'].max():.2f}) | {col['Z'].mean():.2f} | "
                     f"{col['Z_m'].mean():.2f} | {col['psi6'].mean():.3f} | {col['psi6_local'].mean():.3f} |")
    levels = np.array([r["random_level"] for r in rows])
    lines.append("")
    lines.append(f"{len(a.seeds)} seeds ({', '.join(map(str, a.seeds))}), {a.n} discs each; means over the seeds. "
                 f"Random level of the global psi6 (1/sqrt(contacts)): {levels.min():.3f}-{levels.max():.3f}.")
    text = "\n".join(lines)
    print(text)
    if a.write_docs:
        write_block(DOC, BEGIN, END, text)
        print(f"wrote the table into {DOC}")


if __name__ == "__main__":
    main()
