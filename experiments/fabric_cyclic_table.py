"""The table of fabric descriptors (docs/fabric.md) along the cyclic stress test, from descriptors.csv.

    python experiments/fabric_cyclic_table.py OUTDIR [--readme docs/fabric.md]

OUTDIR is a run folder analysed by ``liquefy fabric OUTDIR`` (it reads
``OUTDIR/fabric/descriptors.csv``). The columns are the first snapshot (N = 0), the range over
the steady cycles (from round(N_liq / 3) to floor(N_liq - 1): cycles 4-10 for N_liq = 11.5), the
snapshot at initial liquefaction (the first with p < ratio * p0, default 5 %) and the range over
the snapshots after it. The table is printed, written to ``OUTDIR/fabric/readme_table.md`` and,
with ``--readme PAGE``, put into that markdown page between the lines ``<!-- fabric-table:start -->`` and
``<!-- fabric-table:end -->`` (the text between them is replaced). Stresses in the CSV are kPa.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from fabric.track import read_descriptors

START, END = "<!-- fabric-table:start -->", "<!-- fabric-table:end -->"

#: (column of descriptors.csv, label, digits after the point)
ROWS = (
    ("Z", "coordination Z", 2),
    ("Zm", "mechanical coordination Zm", 2),
    ("I_R", "redundancy index I_R", 2),
    ("rattler_fraction", "share of rattlers", 2),
    ("strong_kept_initial", "share of the initial strong network kept", 2),
    ("fabric_a", "contact-normal anisotropy a", 2),
    ("A_d", "particle-void anisotropy A_d", 3),
    ("MNPD", "MNPD / D_mean", 3),
)


def _span(v, digits):
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "-"
    lo, hi = f"{v.min():.{digits}f}", f"{v.max():.{digits}f}"
    return lo if lo == hi else f"{lo}-{hi}"


def fabric_table(descriptors_csv, ratio: float = 0.05) -> str:
    """Markdown: a heading line and the table of :data:`ROWS` over the four stages."""
    if not 0 < ratio < 1:
        raise ValueError(f"ratio must lie in (0, 1), got {ratio!r}")
    d = read_descriptors(descriptors_csv)
    for key in ("cycle", "p_kPa") + tuple(k for k, _, _ in ROWS):
        if key not in d:
            raise ValueError(f"{descriptors_csv}: no column {key!r}")
    cyc, p = d["cycle"], d["p_kPa"]
    if cyc.size < 2:
        raise ValueError(f"{descriptors_csv}: need at least 2 snapshots, got {cyc.size}")
    hit = np.flatnonzero(p < ratio * p[0])
    if hit.size == 0:
        raise ValueError(f"{descriptors_csv}: p never drops below {ratio:g} p0 = "
                         f"{ratio * p[0]:.3g} kPa: no initial liquefaction to tabulate")
    k = int(hit[0])
    n_liq = float(cyc[k])
    lo, hi = max(1, round(n_liq / 3)), max(1, math.floor(n_liq - 1))
    steady = (cyc >= lo) & (cyc < hi + 0.5)
    after = np.arange(cyc.size) > k
    n_after = cyc[after].max() - n_liq if after.any() else 0.0
    lines = [f"What changes on the way to initial liquefaction (N = {n_liq:.1f}, the first snapshot "
             f"with p < {ratio:.0%} p0), from `OUTDIR/fabric/descriptors.csv` "
             f"({cyc.size} snapshots):", "",
             f"| descriptor | start (N = 0) | cycles {lo}-{hi} | at liquefaction | "
             f"the {n_after:.0f} cycles after |", "|---|---|---|---|---|"]
    for key, label, dig in ROWS:
        v = d[key]
        lines.append(f"| {label} | {v[0]:.{dig}f} | {_span(v[steady], dig)} | {v[k]:.{dig}f} | "
                     f"{_span(v[after], dig)} |")
    return "\n".join(lines) + "\n"


def put_in_readme(readme, table: str) -> None:
    """Replace the text between the START and END marker lines of ``readme`` by ``table``."""
    path = Path(readme)
    text = path.read_text()
    if text.count(START) != 1 or text.count(END) != 1 or text.index(START) > text.index(END):
        raise ValueError(f"{path}: needs exactly one {START!r} line followed by one {END!r} line")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{START}\n{table}{END}{tail}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="fabric_cyclic_table", description=__doc__.splitlines()[0])
    ap.add_argument("outdir", help="run folder with fabric/descriptors.csv")
    ap.add_argument("--readme", default=None, help="markdown page to update between the markers (docs/fabric.md)")
    ap.add_argument("--liquefaction-ratio", type=float, default=0.05,
                    help="initial liquefaction at p < ratio * p0 (default 0.05)")
    args = ap.parse_args(argv)
    fdir = Path(args.outdir) / "fabric"
    try:
        table = fabric_table(fdir / "descriptors.csv", args.liquefaction_ratio)
        (fdir / "readme_table.md").write_text(table)
        if args.readme:
            put_in_readme(args.readme, table)
    except (OSError, ValueError) as exc:
        print(f"fabric_cyclic_table: error: {exc}", file=sys.stderr)
        return 2
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
