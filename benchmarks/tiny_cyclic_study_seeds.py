"""The tiny cyclic study of tests/test_study.py over more seeds: liquefied, N_liq, ru_max per (q_amp, seed).

    python benchmarks/tiny_cyclic_study_seeds.py "1, 2, 3, 4, 5, 6" "3e3, 12e3" [compaction_friction_deg]

40 discs at p0 = 30 kPa compacted with 20 deg (default), stress cycles to 2 cycles at each q_amp, one
sample per seed (the test runs seeds 1 and 2). Prints one line per run.
"""
import csv
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy.study import run_study  # noqa: E402

seeds = sys.argv[1]            # e.g. "1, 2, 3"
amps = sys.argv[2]             # e.g. "3e3, 12e3"
friction = sys.argv[3] if len(sys.argv) > 3 else "20.0"
base = f"""
[base.test]
kind = "cyclic_biaxial"
[base.sample]
n = 40
p0 = 30e3
compaction_friction_deg = {friction}
[base.loading]
q_amp = 6e3
max_cycles = 2.0
post_cycles = 0.0
snapshots_per_cycle = 1
"""
with tempfile.TemporaryDirectory() as tmp:
    p = Path(tmp) / "s.toml"
    p.write_text(f'[study]\ndesign = "grid"\nseeds = [{seeds}]\n{base}\n'
                 f'[parameters]\n[parameters.loading]\nq_amp = [{amps}]\n')
    run_study(p, Path(tmp) / "out", workers=1, progress=False, log=lambda m: None)
    with open(Path(tmp) / "out" / "features.csv", newline="") as f:
        for r in csv.DictReader(f):
            print(f"friction {friction} q_amp {float(r['loading.q_amp']):.0f} seed {r['seed']}: "
                  f"liquefied {r['liquefied']} N_liq {r['N_liq']} cycles {float(r['cycles_done']):.2f} "
                  f"ru_max {float(r['ru_max']):.3f} e0 {r.get('e0', '')}", flush=True)
