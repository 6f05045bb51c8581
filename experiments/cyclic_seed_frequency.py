"""How often the main job's sample state liquefies over seeds, and the spread of N (docs/cyclic.md).

The state is the one a config names (default: experiments/cyclic_stress.toml, the main job, and
experiments/cyclic_stress_dense.toml, its dense variant): the same [sample], [model], [engine] and
[loading], only [sample] seed changes (1..10 by default). Each seed is its own cloud of the up-scaled
KFS curve; e0 and ID (against e_min / e_max of the same cloud compacted at 0 / 60 deg) are printed beside
N (cycles to initial liquefaction, p <= 0.05 p0; "-" if not within the config's max_cycles). The tests
stop at initial liquefaction (post_cycles = 0): N does not depend on what follows. Samples and limits are
cached in --cache, so a second run only repeats the cyclic tests.

    PYTHONPATH=. python experiments/cyclic_seed_frequency.py [--configs A.toml B.toml] [--seeds 1 2 ... 10]
        [--write-docs]      # also write the table into docs/cyclic.md (between its seed-frequency markers)
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from liquefy import config
from liquefy.cyclic import SPEC, cyclic_biaxial
from liquefy.docs_figures import write_block
from liquefy.laws import ContactModel
from liquefy.sample import prepare_sample

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = [ROOT / "experiments" / "cyclic_stress.toml", ROOT / "experiments" / "cyclic_stress_dense.toml"]
DOC = ROOT / "docs" / "cyclic.md"
BEGIN = "<!-- seed-frequency table: written by experiments/cyclic_seed_frequency.py --write-docs -->"
END = "<!-- end of seed-frequency table -->"


def run_seed(path: Path, seed: int, cache: Path) -> dict:
    """One seed of the state ``path`` describes: e0, ID, N (None if not liquefied), cycles, wall clock."""
    sec = SPEC.parse(config.load(path))
    s, eng, ld = sec["sample"], sec["engine"], sec["loading"]
    model = ContactModel.from_dict(sec["model"])
    stem = f"{path.stem}_n{s.n}_seed{seed}"
    t = time.perf_counter()
    sim, info = prepare_sample(2, s.n, s.p0, model, seed=seed, compaction_friction_deg=s.compaction_friction_deg,
                               method=s.method, scale=s.scale, by=s.by, density=s.density, damping=eng.damping,
                               cache=cache / f"{stem}.npz", compaction_rolling=True, settle=False,
                               find_limits=True, limits_cache=cache / f"limits_n{s.n}_seed{seed}.json")
    res = cyclic_biaxial(sim, ld.replace(post_cycles=0.0), outdir=None, progress=False)
    return {"config": path.name, "seed": seed, "n": s.n, "compaction_friction_deg": s.compaction_friction_deg,
            "e0": info.e0, "ID": info.ID, "N": res.cycles_to_liquefaction if res.liquefied else None,
            "cycles_done": res.cycles_done, "max_cycles": ld.max_cycles, "ru_max": float(np.max(res.history["ru"])),
            "wallclock_s": time.perf_counter() - t}


def summarise(rows: list[dict]) -> dict:
    """Per config: liquefied count, N sorted, median and range of N, e0 and ID ranges."""
    out = {}
    for name in dict.fromkeys(r["config"] for r in rows):
        sel = [r for r in rows if r["config"] == name]
        n_liq = sorted(r["N"] for r in sel if r["N"] is not None)
        out[name] = {"runs": len(sel), "liquefied": len(n_liq), "N": n_liq,
                     "N_median": float(np.median(n_liq)) if n_liq else math.nan,
                     "e0": (min(r["e0"] for r in sel), max(r["e0"] for r in sel)),
                     "ID": (min(r["ID"] for r in sel), max(r["ID"] for r in sel)),
                     "compaction_friction_deg": sel[0]["compaction_friction_deg"], "n": sel[0]["n"],
                     "max_cycles": sel[0]["max_cycles"]}
    return out


def table(rows: list[dict]) -> str:
    """The markdown of docs/cyclic.md: a summary line per state, then one row per seed."""
    summ = summarise(rows)
    lines = ["| config | compaction friction | seeds | liquefied | N (sorted) | median N | e0 | ID |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in summ.items():
        ns = ", ".join(f"{x:.2f}" for x in s["N"]) or "-"
        med = f"{s['N_median']:.2f}" if s["N"] else "-"
        lines.append(f"| `{name}` | {s['compaction_friction_deg']:g} deg | {s['runs']} | **{s['liquefied']} of "
                     f"{s['runs']}** within {s['max_cycles']:g} cycles | {ns} | {med} | {s['e0'][0]:.4f}-"
                     f"{s['e0'][1]:.4f} | {s['ID'][0]:.2f}-{s['ID'][1]:.2f} |")
    lines += ["", "| config | seed | e0 | ID | N | cycles run | largest r_u |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        n = f"{r['N']:.2f}" if r["N"] is not None else f"- (> {r['max_cycles']:g})"
        lines.append(f"| `{r['config']}` | {r['seed']} | {r['e0']:.4f} | {r['ID']:.2f} | {n} | {r['cycles_done']:.2f} | "
                     f"{r['ru_max']:.2f} |")
    return "\n".join(lines)


def write_docs(rows: list[dict], doc: Path = DOC) -> None:
    write_block(doc, BEGIN, END, table(rows))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", nargs="*", default=[str(c) for c in CONFIGS])
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(1, 11)))
    ap.add_argument("--cache", default=str(ROOT / "out" / "cyclic_seed_frequency"))
    ap.add_argument("--write-docs", action="store_true")
    a = ap.parse_args(argv)
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for c in a.configs:
        for seed in a.seeds:
            r = run_seed(Path(c), seed, cache)
            rows.append(r)
            n = f"{r['N']:.2f}" if r["N"] is not None else f"- (not within {r['max_cycles']:g} cycles)"
            print(f"{r['config']} seed {seed}: e0 {r['e0']:.4f}, ID {r['ID']:.2f}, N {n}, r_u max "
                  f"{r['ru_max']:.2f} ({r['wallclock_s']:.0f} s)", flush=True)
    (cache / "rows.json").write_text(json.dumps(rows, indent=2))
    for name, s in summarise(rows).items():
        print(f"{name}: {s['liquefied']} of {s['runs']} liquefy within {s['max_cycles']:g} cycles; N "
              f"{', '.join(f'{x:.2f}' for x in s['N']) or '-'}; e0 {s['e0'][0]:.4f}-{s['e0'][1]:.4f}, "
              f"ID {s['ID'][0]:.2f}-{s['ID'][1]:.2f}")
    if a.write_docs:
        write_docs(rows)
        print(f"wrote the table into {DOC}")


if __name__ == "__main__":
    main()
