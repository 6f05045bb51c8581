"""Wall clock of the loop: ``liquefy diagnose`` on three drained triaxial tests with 1000-sphere samples,
the gate's default seeds (``--seeds``, 4), two free parameters and every registered candidate competing,
then one ``calibrate --add``; prints the minutes and the DEM runs of each.

    python benchmarks/loop_speed.py [--n 1000] [--out out/loop_speed] [--workers 2] [--rule per_axis]
                                    [--dask K] [--diagnose-only] [--seeds 4]

``--dask K`` runs the same commands on a Dask cluster of real processes on this machine (a ``dask
scheduler`` and ``dask worker --nworkers K --nthreads 1``, the commands next to this Python), reached
by address as ``--scheduler`` would, and ends them afterwards: the price of the Dask path against
``--workers K``. ``--diagnose-only`` skips the ``calibrate --add`` step. The 1 vs 2 local workers and
Dask figures: ``nice -n 10 python benchmarks/loop_speed.py --n 100 --diagnose-only --workers 1``, then
``--workers 2``, then ``--dask 2`` (each prints its own line; nothing is compared across machines).

The data are liquefy's own (rolling resistance on, seed 101: a packing the model never uses), so
the diagnosis has a right answer to find; the cache folder is emptied first, so every run counts.
Besides the wall clock it prints the CPU seconds of the DEM runs each step computed (every cached
result records its own, `liquefy.calibrate.dem.run_test`) and that sum divided by the workers: the wall clock
the same work takes on an idle machine, which is what to quote when the machine is shared.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.append(str(ROOT / "tests"))  # the loop's model text is the tests' (tests/tiny_loop.py)

from liquefy import plainfile  # noqa: E402
from liquefy.calibrate import loop  # noqa: E402
from liquefy.calibrate.likelihood import MIN_GATE_SEEDS  # noqa: E402
from liquefy.calibrate.synthetic import write_measurements  # noqa: E402
from tiny_loop import LINEAR_MODEL, SAMPLE_AND_ENGINE  # noqa: E402

MODEL = LINEAR_MODEL + """[free]
friction_deg = [10.0, 60.0]
young = {{ bounds = [1e8, 5e9], scale = "log" }}
""" + SAMPLE_AND_ENGINE + """{rule_line}[loading]
inertial_number = 1e-3
max_strain = 0.15
"""
HIDDEN = {"normal": "linear", "rolling": "rolling",
          "params": {"friction_deg": 25.0, "rolling_stiffness": 0.5, "rolling_coefficient": 0.3}}


def _cpu_seconds(cache: Path, skip: set) -> tuple[float, set]:
    """CPU seconds recorded by the cached results not in ``skip``, and every result file seen."""
    files = set(cache.glob("runs/**/*.npz"))
    cpu = 0.0
    for f in files - skip:
        try:
            r = plainfile.load(f)
        except (OSError, plainfile.CorruptFile):
            continue
        if isinstance(r, dict):
            cpu += float(r.get("cpu_s", 0.0))
    return cpu, files


@contextlib.contextmanager
def local_dask(folder: Path, workers: int):
    """The address of a `dask scheduler` with `workers` single-thread worker processes started here
    (as on a cluster node: separate processes, reached over TCP); every process ended afterwards."""
    from dask.distributed import Client

    dask = Path(sys.executable).parent / "dask"
    if not dask.exists():
        raise SystemExit(f"--dask: no `dask` command next to {sys.executable}")
    root = str(Path(__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    info = folder / "scheduler.json"
    procs = []
    try:
        with open(folder / "dask.log", "wb") as log:
            procs.append(subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                           "--scheduler-file", str(info)], env=env, stdout=log, stderr=log,
                                          start_new_session=True))
            while not (info.exists() and info.stat().st_size):
                time.sleep(0.2)
            address = json.loads(info.read_text())["address"]
            procs.append(subprocess.Popen([str(dask), "worker", address, "--nworkers", str(workers), "--nthreads", "1",
                                           "--no-dashboard", "--memory-limit", "0"], env=env, stdout=log, stderr=log,
                                          start_new_session=True))
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=300)
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--out", default="out/loop_speed")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--rule", choices=("bound", "per_axis"), default=None,
                    help="[engine] timestep_rule of the model's runs (default: the code's default rule)")
    ap.add_argument("--dask", type=int, default=None, metavar="K",
                    help="run on a local Dask cluster of K worker processes (real `dask` processes) instead of the pool")
    ap.add_argument("--diagnose-only", action="store_true", help="skip the calibrate --add step")
    ap.add_argument("--seeds", type=int, default=MIN_GATE_SEEDS,
                    help=f"the model's seeds 1..S (default {MIN_GATE_SEEDS}: the fewest at which the gate's size was measured)")
    a = ap.parse_args()
    out = Path(a.out)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    rule_line = f'timestep_rule = "{a.rule}"\n' if a.rule else ""
    (out / "MODEL.toml").write_text(MODEL.format(n=a.n, seeds=list(range(1, a.seeds + 1)), rule_line=rule_line))
    tests = [{"name": f"s{p}", "kind": "drained_triaxial", "sigma3": p * 1e3, "compaction_friction_deg": 10.0}
             for p in (100, 200, 300)]
    t = time.perf_counter()
    meas = write_measurements(out / "data", HIDDEN, tests, n=a.n, seed=101, engine={"threads": 1},
                              loading={"inertial_number": 1e-3, "max_strain": 0.15})
    t_data = time.perf_counter() - t
    with contextlib.ExitStack() as stack:
        if a.dask:
            kw = {"scheduler": stack.enter_context(local_dask(out, a.dask))}
        else:
            kw = {"workers": a.workers}
        _steps(a, out, meas, t_data, {**kw, "cache": out / "cache", "progress": False})


def _steps(a, out: Path, meas, t_data: float, kw: dict) -> None:
    t = time.perf_counter()
    workers = a.dask or a.workers or os.cpu_count()
    backend = f"dask ({a.dask} worker processes)" if a.dask else f"pool ({workers} workers)"
    _, seen = _cpu_seconds(out / "cache", set())
    d = loop.diagnose(out / "MODEL.toml", meas, out / "diagnose", **kw)
    t_diag = time.perf_counter() - t
    cpu_diag, seen_d = _cpu_seconds(out / "cache", seen)
    print(json.dumps({"backend": backend, "n": a.n, "diagnose_min": t_diag / 60, "diagnose_dem_runs": d["dem_runs"],
                      "missing": d["missing"], "diagnose_cpu_min": cpu_diag / 60,
                      "diagnose_idle_min": cpu_diag / 60 / workers, "data_min": t_data / 60}), flush=True)
    if a.diagnose_only:
        return
    t = time.perf_counter()
    c = loop.calibrate(out / "MODEL.toml", meas, out / "calibrate", add=d["missing"] if d["missing"] != "none"
                       else "rolling", **kw)
    t_cal = time.perf_counter() - t
    cpu_cal, _ = _cpu_seconds(out / "cache", seen_d)
    res = {"backend": backend, "n": a.n, "workers": workers, "rule": a.rule or "default", "data_min": t_data / 60,
           "diagnose_min": t_diag / 60,
           "diagnose_dem_runs": d["dem_runs"], "diagnose_idle_min": cpu_diag / 60 / workers,
           "missing": d["missing"], "calibrate_min": t_cal / 60, "calibrate_dem_runs": c["dem_runs"],
           "calibrate_idle_min": cpu_cal / 60 / workers,
           "errors": [v["error_total"] for v in c["versions"]]}
    print(json.dumps(res))

if __name__ == "__main__":
    main()
