"""The executor on a real Dask cluster (issue 26, item 3): a scheduler and two worker processes
started with the `dask scheduler` and `dask worker` commands on localhost, reached by address.

`liquefy compare --scheduler ADDRESS` writes the same summary.json, byte for byte, as the local
pool; `liquefy study --scheduler` the same features; a worker SIGKILLed in the middle of a batch
loses no run (the scheduler runs it again elsewhere) and the results are unchanged; a scheduler
that cannot be reached is a one-line error, exit status 2; SIGTERM stops a command that uses the
cluster (exit 130) and leaves the cluster to the next one.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tiny_loop import (ROOT, STUDY_BASE_TEMPLATE, end_session, live_in_session, liquefy, start, wait_until,
                       write_problem)

HERE = Path(__file__).resolve().parent
DASK = Path(sys.executable).parent / "dask"   # the `dask` command of this interpreter's environment


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """The address of a scheduler with two single-thread worker processes (nannies), all ended after."""
    if not DASK.exists():
        pytest.skip(f"no `dask` command next to {sys.executable} (install dask[distributed] into that environment)")
    d = tmp_path_factory.mktemp("dask")
    info = d / "scheduler.json"
    # --idle-timeout: should this test process die, the scheduler ends itself (and its workers follow).
    # The scheduler unpickles the task graph too, so it imports the job functions as the workers do:
    # liquefy, and the tests' stand-in job in this folder.
    sched = start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                   "--scheduler-file", str(info), "--idle-timeout", "900"], d / "scheduler.log", extra_paths=[HERE])
    workers = None
    try:
        wait_until(lambda: info.exists() and info.stat().st_size > 0, 120, "the scheduler's address file")
        address = json.loads(info.read_text())["address"]
        workers = start([str(DASK), "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
                         "--memory-limit", "0", "--death-timeout", "60"], d / "workers.log", extra_paths=[HERE])
        from dask.distributed import Client
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=300)
        yield address
    finally:
        for p in (workers, sched):
            if p is not None:
                p.send_signal(signal.SIGTERM)
        for p in (workers, sched):
            if p is not None:
                try:
                    p.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    pass
                end_session(p.pid)


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    return write_problem(tmp_path_factory.mktemp("problem"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_compare_on_the_cluster_writes_the_local_pools_summary_byte_for_byte(cluster, problem, tmp_path):
    model, meas = problem
    for name, where in (("pool", ["--workers", "2"]), ("dask", ["--scheduler", cluster])):
        # --out relative to this command's folder, which is not the workers' (they run in ROOT)
        r = subprocess.run(liquefy("compare", model, meas, "--out", name, *where, "--no-progress"),
                           cwd=tmp_path, capture_output=True, text=True, timeout=1800,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert r.returncode == 0, r.stderr[-2000:]
        assert len(list((tmp_path / name / "cache" / "samples").rglob("*.npz"))) == 2   # the samples are here
    pool, dask = ((tmp_path / n / "summary.json").read_bytes() for n in ("pool", "dask"))
    assert json.loads(pool)["dem_runs"] == 2   # 2 seeds x 1 test, each computed (own caches)
    assert pool == dask


STUDY = ('[study]\ndesign = "oat"\nseeds = [1]\n' + STUDY_BASE_TEMPLATE.format(max_strain=0.01)
         + "[parameters]\nfriction_deg = [35.0]\n")


def test_a_study_on_the_cluster_gives_the_local_pools_features(cluster, tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(STUDY)
    rows = {}
    for name, where in (("pool", ["--workers", "2"]), ("dask", ["--scheduler", cluster])):
        r = subprocess.run(liquefy("study", study, "--out", tmp_path / name, *where, "--no-progress"),
                           cwd=ROOT, capture_output=True, text=True, timeout=1800,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert r.returncode == 0, r.stderr[-2000:]
        with open(tmp_path / name / "features.csv") as f:   # all but the runs' own timings
            rows[name] = [{k: v for k, v in row.items() if k not in ("wall_s", "cpu_s")} for row in csv.DictReader(f)]
        assert json.loads((tmp_path / name / "summary.json").read_text())["computed"] == 2
    assert len(rows["pool"]) == 2 and rows["pool"] == rows["dask"]
    assert {r["stopped_because"] for r in rows["dask"]} == {"max_strain"}


@pytest.mark.parametrize("cmd", ["compare", "study"])
def test_a_scheduler_nobody_answers_at_is_a_one_line_error(problem, tmp_path, cmd):
    address = f"tcp://127.0.0.1:{_free_port()}"   # nothing listens there
    files = problem if cmd == "compare" else [tmp_path / "s.toml"]
    (tmp_path / "s.toml").write_text(STUDY)
    t0 = time.monotonic()
    r = subprocess.run(liquefy(cmd, *files, "--out", tmp_path / "o", "--scheduler", address),
                       cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"--scheduler '{address}': cannot reach a Dask scheduler there" in lines[0]
    assert not (tmp_path / "o" / "cache" / "runs").exists()   # nothing was run
    print(f"refused after {time.monotonic() - t0:.1f} s")


def test_sigterm_stops_a_command_on_the_cluster_and_the_cluster_stays(cluster, problem, tmp_path):
    from dask.distributed import Client

    model, meas = problem
    runs = tmp_path / "o" / "cache" / "runs"
    p = start(liquefy("diagnose", model, meas, "--out", tmp_path / "o", "--scheduler", cluster, "--no-progress"),
              tmp_path / "log")
    try:
        wait_until(lambda: len(list(runs.rglob("*.json"))) >= 3, 900, "three cached jobs")   # 2 samples, 1 run
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=60) == 130
        assert "liquefy: interrupted (SIGTERM)" in (tmp_path / "log").read_text()
        wait_until(lambda: not live_in_session(p.pid), 10, "every process of the command ended")
    finally:
        end_session(p.pid)
    with Client(cluster, timeout="30s") as c:      # the cluster is not the command's: it stays
        assert len(c.scheduler_info()["workers"]) == 2


def dying_job(seed: int, log_dir: str) -> dict:
    """A stand-in run (a 'history' from the seed) that takes a second; the first attempt at seed 3
    SIGKILLs its own worker process in the middle of the batch, as a node that dies would."""
    log = Path(log_dir)
    (log / f"start-{seed}-{os.getpid()}-{time.monotonic_ns()}").touch()
    if seed == 3:
        try:
            (log / "killed").open("x").close()   # only the first attempt
            os.kill(os.getpid(), signal.SIGKILL)
        except FileExistsError:
            pass
    time.sleep(1.0)
    rng = np.random.default_rng(seed)
    return {"seed": seed, "q": np.cumsum(rng.standard_normal(200)) * 1e3}


def test_a_worker_killed_in_the_middle_of_a_batch_loses_no_run(cluster, tmp_path):
    from liquefy.calibrate.executor import Executor, Job

    seeds = [1, 2, 3, 4, 5, 6]
    jobs = [Job(dying_job, (s, str(tmp_path)), inputs={"seed": s}) for s in seeds]
    with Executor(workers=1, progress=False) as ex:   # the reference, in this process (seed 3 survives:
        (tmp_path / "killed").touch()                 # the marker is there)
        ref = ex.run(jobs)
    (tmp_path / "killed").unlink()
    for f in tmp_path.glob("start-*"):
        f.unlink()
    with Executor(scheduler=cluster, cache_dir=tmp_path / "cache", progress=False) as ex:
        out = ex.run(jobs)
        assert (ex.computed, ex.hits) == (len(seeds), 0)
    assert (tmp_path / "killed").exists()
    starts = sorted(int(f.name.split("-")[1]) for f in tmp_path.glob("start-*"))
    assert starts.count(3) == 2                    # the killed attempt and the retry
    killed_pid = {int(f.name.split("-")[2]) for f in tmp_path.glob("start-3-*")}
    assert len(killed_pid) == 2                    # the retry ran in another process
    assert [r["seed"] for r in out] == seeds
    assert all(a["q"].tobytes() == b["q"].tobytes() for a, b in zip(ref, out))
