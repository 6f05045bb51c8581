#!/usr/bin/env bash
# Fabric descriptors through the report-size cyclic stress test, to initial liquefaction and after it,
# and the figure and table of docs/fabric.md from them. One command regenerates all of it:
#
#     experiments/fabric_cyclic_stress.sh [OUTDIR]          # default out/cyclic_stress
#
# 1. runs experiments/cyclic_stress.toml into OUTDIR, cleared first (history + snapshots at every reversal and q = 0
#    crossing; ~30 s on one core);
# 2. computes every descriptor on every snapshot: OUTDIR/fabric/descriptors.csv, descriptors.png
#    (aligned with the p-q path and the cycle number, initial liquefaction marked) and ed_ad_plane.png;
# 3. copies descriptors.png to docs/fabric_cyclic_stress.png and writes the table of
#    experiments/fabric_cyclic_table.py into docs/fabric.md between the fabric-table markers.
# Python runs from the repository root with it first on PYTHONPATH, so this checkout's code is used
# even when the installed `liquefy` command points at another one.
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/cyclic_stress}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
python -m liquefy.cli run experiments/cyclic_stress.toml --out "$out" --overwrite  # a fresh run: no old snapshots
python -m liquefy.cli fabric "$out" --quiet
cp "$out/fabric/descriptors.png" docs/fabric_cyclic_stress.png
python experiments/fabric_cyclic_table.py "$out" --readme docs/fabric.md
echo "updated docs/fabric_cyclic_stress.png and the fabric table of docs/fabric.md from $out"
