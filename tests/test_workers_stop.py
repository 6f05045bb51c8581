"""Stopping a command that runs a batch leaves no process behind (issue 27, item 3).

SIGTERM to `liquefy diagnose` ends it and every process it started (pool workers, the resource
tracker) within seconds, keeping what finished in the cache; a SIGKILL of its main process does
not leave its workers computing. The same for SIGINT to the whole group (Ctrl-C) and SIGHUP, and
for the watchdog thread alone (a pool started outside the main thread, where Linux's parent-death
signal is not asked for), on a stand-in job that sleeps.
"""
from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from tiny_loop import end_session, live_in_session, liquefy, start, wait_until, write_problem

HERE = Path(__file__).resolve().parent


def _runs_done(cache: Path) -> int:
    """Finished DEM runs in the loop's cache (each entry's inputs name the job function)."""
    return sum("liquefy.calibrate.dem.run_job" in p.read_text() for p in cache.rglob("*.json")
               if not p.name.startswith(".tmp-"))


def _workers(pid: int) -> list:
    import psutil
    try:
        return [c for c in psutil.Process(pid).children() if "multiprocessing.spawn" in " ".join(c.cmdline())]
    except psutil.Error:
        return []


def test_sigterm_and_sigkill_of_diagnose_leave_no_process_and_keep_what_finished(tmp_path):
    model, meas = write_problem(tmp_path)
    out = tmp_path / "diagnose"
    cache = out / "cache" / "runs"
    argv = liquefy("diagnose", model, meas, "--out", out, "--workers", 2, "--no-progress")
    started = []
    try:
        p = start(argv, tmp_path / "term.log")
        started.append(p.pid)
        wait_until(lambda: _runs_done(cache) >= 1 and len(_workers(p.pid)) == 2, 900, "a first cached run")
        workers = _workers(p.pid)
        done = _runs_done(cache)
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=60) == 130
        assert "liquefy: interrupted (SIGTERM)" in (tmp_path / "term.log").read_text()
        wait_until(lambda: not live_in_session(p.pid), 10, "every process of the SIGTERMed diagnose ended")
        assert not any(w.is_running() and w.status() != "zombie" for w in workers)
        assert _runs_done(cache) >= done and not list(cache.rglob(".tmp-*"))   # what finished is kept

        # again, resuming from the cache; SIGKILL the main process once its workers compute new runs
        p = start(argv, tmp_path / "kill.log")
        started.append(p.pid)
        wait_until(lambda: _runs_done(cache) > done and len(_workers(p.pid)) == 2, 900, "a new cached run")
        workers = _workers(p.pid)
        assert workers
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=60)
        wait_until(lambda: not live_in_session(p.pid), 10, "every process of the SIGKILLed diagnose ended")
    finally:
        for sid in started:
            end_session(sid)


def sleeper(log_dir: str, i: int) -> int:
    """A stand-in job that marks its start (with its process id) and then computes for two minutes."""
    (Path(log_dir) / f"start-{i}-{os.getpid()}").touch()
    time.sleep(120)
    return i


SCRIPT = """
import sys, threading
import test_workers_stop as t
from liquefy.calibrate.executor import Executor, Job, stop_on_signals
jobs = [Job(t.sleeper, (sys.argv[1], i)) for i in range(4)]
with stop_on_signals(), Executor(workers=2, progress=False) as ex:
    if sys.argv[2] == "thread":   # the pool is started from this thread: the watchdog alone
        th = threading.Thread(target=ex.run, args=(jobs,), daemon=True)
        th.start()
        th.join()
    else:
        ex.run(jobs)
"""


@pytest.mark.parametrize("how", ["SIGINT to the group", "SIGHUP", "SIGKILL, pool from a thread"])
def test_a_stopped_batch_leaves_no_worker(tmp_path, how):
    argv = [sys.executable, "-c", SCRIPT, str(tmp_path), "thread" if "thread" in how else "main"]
    p = start(argv, tmp_path / "log", extra_paths=[HERE])
    try:
        def worker_pids():
            return {int(f.name.split("-")[2]) for f in tmp_path.glob("start-*")}
        pids = wait_until(lambda: len(worker_pids()) == 2 and worker_pids(), 300, "two workers computing")
        if how.startswith("SIGINT"):
            os.killpg(p.pid, signal.SIGINT)   # what Ctrl-C in a terminal does
        else:
            p.send_signal(getattr(signal, how.split(",")[0]))
        p.wait(timeout=60)
        wait_until(lambda: not live_in_session(p.pid), 10, f"every process ended after {how}")
        assert all(not _alive(pid) for pid in pids)
    finally:
        end_session(p.pid)


def _alive(pid: int) -> bool:
    import psutil
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False
