#!/usr/bin/env bash
# Reproduce the performance table of docs/performance.md.
#
#   bash benchmarks/run_all.sh [OUTDIR]        (default OUTDIR: benchmarks/results)
#
# Every measurement is one `liquefy bench ...` JSON line, appended to OUTDIR/results.jsonl with a tag;
# then benchmarks/summarize.py prints the table (OUTDIR/table.md). One benchmark runs at a time, each
# after benchmarks/wait_idle.py has seen the machine idle (other jobs on a 2-core machine make timings
# meaningless; every line records other_cpu, the cores other processes used while it ran).
# Environment: REPEAT (default 5) runs of the key figures, REPEAT_BIG (default 3) of the N = 1e5 ones,
# SKIP_1E6=1 / SKIP_YADE=1 to leave those out, IDLE (default 0.9) and IDLE_TIMEOUT (default 1800 s).
# The first run of a size compacts its packing (cached in ~/.cache/liquefy/bench): the 1e5-sphere one
# takes ~15 min, the rest a few minutes; later runs reuse it.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
OUT="${1:-$HERE/results}"
mkdir -p "$OUT"
RES="$OUT/results.jsonl"
REPEAT="${REPEAT:-5}"
REPEAT_BIG="${REPEAT_BIG:-3}"
PY="${PYTHON:-python3}"
LIQ="liquefy"
command -v liquefy >/dev/null || LIQ="$PY -m liquefy"

wait_idle() { "$PY" "$HERE/wait_idle.py" --idle "${IDLE:-0.9}" --timeout "${IDLE_TIMEOUT:-1800}" || true; }

# bench TAG CMD...: run CMD (which prints one JSON line last), append {"tag": TAG, "cmd": CMD, ...result}
bench() {
    local tag="$1"; shift
    wait_idle
    echo "# [$tag] $*" >&2
    local line
    line="$("$@" | tail -n 1)"
    "$PY" -c 'import json,sys; d=json.loads(sys.argv[3]); print(json.dumps({"tag": sys.argv[1], "cmd": sys.argv[2], **d}))' \
        "$tag" "$*" "$line" | tee -a "$RES"
}

# build the cached packings first (compaction is not timed; the first call of each also compiles)
for args in "--dim 3 -n 8000" "--dim 2 -n 10000" "--dim 3 -n 10000" "--dim 3 -n 100000" "--dim 3 -n 15625"; do
    $LIQ bench $args --steps 10 --threads 1 >/dev/null
done

for i in $(seq "$REPEAT"); do
    bench 3d_8000_t1 $LIQ bench --dim 3 -n 8000 --steps 2000 --threads 1
    bench 2d_10000_t1 $LIQ bench --dim 2 -n 10000 --steps 2000 --threads 1
done
for i in $(seq "$REPEAT_BIG"); do
    bench 3d_10000_t1 $LIQ bench --dim 3 -n 10000 --steps 2000 --threads 1
    bench 3d_100000_t1 $LIQ bench --dim 3 -n 100000 --steps 500 --threads 1
    bench 3d_100000_t2 $LIQ bench --dim 3 -n 100000 --steps 500 --threads 2
done

# a second run compiles nothing: a fresh numba cache dir, run twice, count what numba compiled and saved
CACHE_TMP="$(mktemp -d)"
for run in 1 2; do
    wait_idle
    start=$(date +%s.%N)
    NUMBA_CACHE_DIR="$CACHE_TMP" NUMBA_DEBUG_CACHE=1 $LIQ bench --dim 3 -n 8000 --steps 200 --threads 1 \
        >"$OUT/cache_run$run.out" 2>&1
    end=$(date +%s.%N)
    "$PY" -c 'import json,sys; t=open(sys.argv[2]).read(); print(json.dumps({"tag": "cache_run"+sys.argv[1],
        "cmd": "NUMBA_CACHE_DIR=<fresh> NUMBA_DEBUG_CACHE=1 liquefy bench --dim 3 -n 8000 --steps 200 --threads 1",
        "process_seconds": round(float(sys.argv[4]) - float(sys.argv[3]), 2),
        "cache_saves": t.count("data saved to"), "cache_loads": t.count("data loaded from")}))' \
        "$run" "$OUT/cache_run$run.out" "$start" "$end" | tee -a "$RES"
done
rm -rf "$CACHE_TMP"

if [ -z "${SKIP_1E6:-}" ]; then
    # 1e6 spheres: 4^3 mirror images of a compacted 15625-sphere packing (compacting 1e6 from a cloud takes hours)
    bench 3d_1e6_t1 $LIQ bench --dim 3 -n 1000000 --tile 4 --relax 200 --warmup 20 --steps 100 --threads 1
    bench 3d_1e6_t2 $LIQ bench --dim 3 -n 1000000 --tile 4 --relax 200 --warmup 20 --steps 100 --threads 2
fi

if [ -z "${SKIP_YADE:-}" ]; then
    wait_idle
    "$PY" "$HERE/yade/run_compare.py" -n 8000 --steps 2000 --repeat 3 | tail -n 1 |
        "$PY" -c 'import json,sys; d=json.loads(sys.stdin.read()); print(json.dumps({"tag": "yade_compare",
        "cmd": "python3 benchmarks/yade/run_compare.py -n 8000 --steps 2000 --repeat 3", **d}))' | tee -a "$RES"
fi

"$PY" "$HERE/summarize.py" "$RES" | tee "$OUT/table.md"
