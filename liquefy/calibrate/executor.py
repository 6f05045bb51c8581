"""Run batches of independent jobs: in-process, a local process pool, or a Dask cluster, cached.

A `Job` is a picklable callable with its arguments and the inputs that identify its result
(model, test, seed, settings). Its cache key is the SHA-256 of the canonical JSON of those inputs
(`canonical_json`: sorted keys, no whitespace, numpy values as lists, floats by their shortest
round-trip ``repr``, so 1e-3 and 0.001 hash alike while 0.1 + 0.2 and 0.3 do not). A finished result is written to
``cache_dir/ab/abcdef...npz`` as a plain-data file (:mod:`liquefy.plainfile`: JSON and numpy arrays
read with ``allow_pickle=False``, so a planted or forged cache file cannot run code) through a
temporary file and ``os.replace`` (atomic on POSIX), as soon as it finishes, so a batch
interrupted midway (a crash, Ctrl-C, a killed node) resumes with the finished jobs as cache hits.
An entry that cannot be read (truncated, foreign) is reported with its file name and computed
again. The canonical inputs are written beside it (``.json``) so a cache entry can be read by a
person.

Back ends: ``workers=1`` runs in this process (debugging, tests); otherwise a
``concurrent.futures.ProcessPoolExecutor`` with ``workers`` processes (default ``os.cpu_count()``);
with ``scheduler`` (an address such as "tcp://10.0.0.5:8786", or a ``dask.distributed.Client``)
the jobs go to that Dask cluster. Results come back in the order of the jobs whichever finishes
first; tqdm shows the progress over the batch (cache hits included).

Stopping (docs/cluster.md). The pool's workers are started with "spawn" (children of this
process) and watch it: on Linux the kernel kills them when it dies (``PR_SET_PDEATHSIG``), and
everywhere a watchdog thread ends a worker whose parent is gone within a second (or at the end of
the numba kernel call it is in: a kernel holds the GIL). An exception or KeyboardInterrupt inside
a batch kills the workers at once; :func:`stop_on_signals` turns SIGTERM and SIGHUP into that
KeyboardInterrupt (as Ctrl-C is) and ends the pool of every open executor, so a ``timeout`` or a
closed terminal leaves no process behind. A job that was running is lost; what finished is in the
cache. On a Dask cluster the client connects at construction (an unreachable scheduler is a
:class:`SchedulerError` within ``connect_timeout`` seconds), a job whose worker dies is run again
on another worker by the scheduler (its ``allowed-failures``), and an interrupt cancels the batch.

Failed runs. A job whose inputs make it fail (a DEM run whose start overlaps are too large, a
consolidation that does not converge) returns a :class:`Failed` record instead of raising; the
caller treats that point as infeasible. A failure is cached too, so a resumed calibration does not
retry it for ever, but under a key that also holds the code version (``code_version``: by default
the SHA-256 of the source files of the job function's top-level package, :func:`source_version`),
so a fixed bug retries. A result is looked up under its plain key first (results do not depend on
the code version), then as a failure of this code version. An exception a job raises (a
programming error, an interrupted worker) still stops the batch and is raised here.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import functools
import hashlib
import json
import multiprocessing
import os
import signal
import sys
import tempfile
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from tqdm.auto import tqdm

from .. import plainfile

__all__ = ["canonical_json", "job_key", "Job", "Failed", "source_version", "Executor", "SchedulerError",
           "stop_on_signals"]


def positive_int(s: str) -> int:
    """argparse type of a count >= 1 (``--workers``, ``--max-effects``)."""
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {s}")
    return v


def add_batch_arguments(ap: argparse.ArgumentParser, outputs: str) -> argparse.ArgumentParser:
    """The options of a command that runs a cached batch of DEM runs (``liquefy study``, ``compare``,
    ``diagnose``, ``calibrate``): --out (its help names ``outputs``), --workers, --scheduler, --cache,
    --no-progress; they map onto :func:`run_jobs`'s arguments."""
    ap.add_argument("--out", required=True, help=f"output folder ({outputs}, cache/)")
    ap.add_argument("--workers", type=positive_int, default=None, help="local worker processes (default: the cores)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (then --workers is ignored)")
    ap.add_argument("--cache", default=None, help="run and sample cache folder (default OUT/cache)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def _plain(obj):
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj)   # json writes repr(x): round-trip exact, 1.0 distinct from 1
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot hash a {type(obj).__name__} ({obj!r}): job inputs must be plain data "
                    "(dict, list, str, number, bool, None, numpy arrays)")


def canonical_json(inputs) -> str:
    """Canonical JSON of plain data: sorted keys, compact, floats by repr; other types are errors."""
    return json.dumps(_plain(inputs), sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def job_key(inputs) -> str:
    """SHA-256 (hex) of `canonical_json` of the inputs."""
    return hashlib.sha256(canonical_json(inputs).encode("ascii")).hexdigest()


@dataclass(frozen=True)
class Job:
    """fn(*args, **kwargs), identified by ``inputs`` (default: fn's qualified name, args, kwargs).

    fn must be picklable (a module-level function) for the process pool and Dask.
    """

    fn: Callable
    args: tuple = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    inputs: Mapping[str, Any] | None = None

    @property
    def key(self) -> str:
        ident = self.inputs if self.inputs is not None else {"args": self.args, "kwargs": dict(self.kwargs)}
        return job_key({"fn": f"{self.fn.__module__}.{self.fn.__qualname__}", "inputs": ident})


@dataclass(frozen=True)
class Failed:
    """A job that ran and failed because of its inputs: a recorded, infeasible point.

    error : the exception's class name ("PhysicalMisuse"). message : what failed, with the job's
    identifying conditions (test, seed).
    """

    error: str
    message: str

    def __str__(self) -> str:
        return f"{self.error}: {self.message}"


def source_version(modules) -> str:
    """SHA-256 (hex, 16 digits) of the source files (.py) of the named modules or packages (a
    package: every .py file below its folder), by their paths relative to it and their bytes.
    Computed once per process and set of names (the sources do not change under a running batch)."""
    return _source_version(tuple(sorted(set(modules))))


@functools.lru_cache(maxsize=None)
def _source_version(modules: tuple) -> str:
    import importlib.util

    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            h.update(f"{name}:not found".encode())
            continue
        origin = Path(spec.origin)
        files = sorted(origin.parent.rglob("*.py")) if origin.name == "__init__.py" else [origin]
        root = origin.parent
        for f in files:
            h.update(f"{name}/{f.relative_to(root)}".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _call(fn, args, kwargs):
    return fn(*args, **kwargs)


class SchedulerError(ValueError):
    """The Dask scheduler given by ``--scheduler`` cannot be reached (or its address is malformed)."""


def connect(address: str, timeout: float = 5.0):
    """A ``dask.distributed.Client`` of the scheduler at ``address`` ("tcp://host:8786"); a
    :class:`SchedulerError` (one line, naming the address) if it is malformed or no scheduler
    answers within ``timeout`` seconds. A cluster without workers yet is fine: jobs wait for them."""
    from dask.distributed import Client

    try:
        return Client(address, timeout=f"{timeout}s")
    except (OSError, ValueError, TypeError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise SchedulerError(f"--scheduler {address!r}: cannot reach a Dask scheduler there ({why}); "
                             "start one with `dask scheduler` and give the address it prints") from None


#: seconds between two looks of a pool worker's watchdog at its parent
WATCH_INTERVAL_S = 0.5
_PR_SET_PDEATHSIG = 1   # linux/prctl.h


def _watch_parent(parent_pid: int, deathsig: bool) -> None:
    """Initializer of a pool worker: end this process when ``parent_pid`` (the process that owns
    the pool) is gone, so a SIGKILLed main process leaves nothing computing.

    deathsig: also ask Linux to SIGKILL this process when the thread that started it ends
    (``prctl(PR_SET_PDEATHSIG)``; the pool starts its workers from the caller's thread, so this
    is asked only when that is the main thread). It acts at once, even inside a numba kernel that
    holds the GIL; the watchdog thread is the portable fallback (macOS): it looks every
    WATCH_INTERVAL_S whether the parent died (this process was re-parented, or the parent is gone
    or a zombie: psutil, which tells a reused pid by its start time), and then SIGKILLs this
    process (nothing of a worker is worth keeping: results are stored by the parent)."""
    import psutil

    if deathsig and sys.platform.startswith("linux"):
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    try:
        parent = psutil.Process(parent_pid)
    except psutil.NoSuchProcess:
        os.kill(os.getpid(), signal.SIGKILL)
        return
    # a spawned or forked worker is the pool owner's child (re-parented when it dies); under
    # "forkserver" its parent is the server, and only the owner's own state tells
    child = os.getppid() == parent_pid

    def gone() -> bool:
        if child and os.getppid() != parent_pid:
            return True
        try:
            return not parent.is_running() or parent.status() == psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return True

    def watch():
        while not gone():
            time.sleep(WATCH_INTERVAL_S)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="liquefy-parent-watchdog", daemon=True).start()


#: every Executor not yet closed, so that stop_on_signals can end their workers
_OPEN: "weakref.WeakSet[Executor]" = weakref.WeakSet()


@contextlib.contextmanager
def stop_on_signals(signals=("SIGTERM", "SIGHUP")):
    """Within the block, SIGTERM and SIGHUP raise KeyboardInterrupt (naming the signal) in the main
    thread, as SIGINT does; when the block ends with any exception, every open :class:`Executor`
    is ended (:meth:`Executor.terminate`: pool workers killed, Dask futures cancelled). For the
    commands that run batches (``liquefy study``, ``compare``, ``diagnose``, ``calibrate``).
    Outside the main thread only the clean-up applies. A signal that arrives during the clean-up
    is ignored: the first one already stops everything."""
    old = {}
    stopping = []

    def handler(signum, frame):
        if stopping:
            return
        stopping.append(signum)
        raise KeyboardInterrupt(signal.Signals(signum).name)

    if threading.current_thread() is threading.main_thread():
        for name in signals:
            sig = getattr(signal, name, None)
            if sig is not None:
                old[sig] = signal.signal(sig, handler)
    try:
        yield
    except BaseException:
        stopping.append(None)
        for ex in list(_OPEN):
            ex.terminate()
        raise
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


class Executor:
    """Run lists of `Job` (see the module doc). Use as a context manager or call `close`.

    workers : processes of the local pool (default os.cpu_count(); 1: in this process).
    scheduler : Dask scheduler address or Client (then ``workers`` is ignored). An address is
        connected to at once: :class:`SchedulerError` if no scheduler answers within
        ``connect_timeout`` seconds.
    start_method : of the pool's processes; "spawn" by default because forking a process whose
        numba threading layer is running is unsafe (the "workqueue" layer is not fork-safe), and
        spawned workers are children of this process, which they watch (module doc: Stopping);
        job functions must then be importable by module name.
    cache_dir : folder of the result cache (None: no cache). progress : show tqdm.
    code_version : the version a cached `Failed` belongs to (default: `source_version` of each
        job function's top-level package).
    After each `run`: ``hits`` (cache hits), ``computed`` (jobs run) and ``failed`` (jobs, run or
    cached, that returned `Failed`) of that batch.
    """

    def __init__(self, workers: int | None = None, scheduler=None, cache_dir=None, progress: bool = True,
                 desc: str = "runs", start_method: str | None = "spawn", code_version: str | None = None,
                 connect_timeout: float = 5.0):
        self.workers = int(workers or os.cpu_count() or 1)
        if self.workers < 1:
            raise ValueError(f"workers = {workers!r} must be >= 1")
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        self.progress, self.desc = progress, desc
        self._scheduler = scheduler
        self._client = None
        self._own_client = False
        self._pool = None
        self.start_method = start_method
        self.code_version = code_version
        self.hits = self.computed = self.failed = 0
        self._on_result = None
        self.connect_timeout = float(connect_timeout)
        _OPEN.add(self)
        if scheduler is not None:
            self._dask()   # before any work: an unreachable scheduler is refused now

    # --- cache ---------------------------------------------------------------------------------
    def _path(self, key: str) -> Path:
        return self.cache_dir / key[:2] / f"{key}.npz"

    def _version(self, job: Job) -> str:
        if self.code_version is not None:
            return self.code_version
        return source_version([job.fn.__module__.split(".", 1)[0]])

    def _failure_key(self, job: Job, key: str) -> str:
        return job_key({"failed": key, "code_version": self._version(job)})

    def _load(self, job: Job, key: str):
        if self.cache_dir is None:
            return False, None
        for k in (key, self._failure_key(job, key)):
            p = self._path(k)
            if p.is_file():
                try:
                    return True, plainfile.load(p)
                except plainfile.CorruptFile as exc:   # never trusted, never fatal: computed again
                    print(f"liquefy: cache entry skipped and computed again: {exc}", file=sys.stderr, flush=True)
        return False, None

    def _store(self, job: Job, key: str, result) -> None:
        if self.cache_dir is None:
            return
        if isinstance(result, Failed):
            key = self._failure_key(job, key)
        p = self._path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        for suffix, data in ((".json", canonical_json({"fn": f"{job.fn.__module__}.{job.fn.__qualname__}",
                                                       "inputs": job.inputs if job.inputs is not None
                                                       else {"args": job.args, "kwargs": dict(job.kwargs)}}
                                                      ).encode()),
                             (".npz", plainfile.dumps(result))):
            fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".tmp-")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                os.replace(tmp, p.with_suffix(suffix))   # the .npz last: it marks the entry complete
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise

    # --- back ends -----------------------------------------------------------------------------
    def _dask(self):
        if self._client is None:
            from dask.distributed import Client

            if isinstance(self._scheduler, Client):
                self._client = self._scheduler
            else:
                self._client, self._own_client = connect(self._scheduler, self.connect_timeout), True
        return self._client

    def _local(self):
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method) if self.start_method else None
            main = threading.current_thread() is threading.main_thread()
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_watch_parent,
                                                initargs=(os.getpid(), main))
        return self._pool

    def _kill_pool(self) -> None:
        """Kill the pool's workers now (SIGKILL: a worker holds nothing that must be saved, the
        results are stored here) and drop the pool; a later batch starts a new one."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        # the pool's process table: ProcessPoolExecutor has no public way to kill before Python 3.14
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                p.kill()
        for p in procs:
            with contextlib.suppress(OSError, ValueError, AttributeError):
                p.join(timeout=5.0)

    def run(self, jobs: Sequence[Job], on_result: Callable[[int, Any], None] | None = None) -> list:
        """Results of the jobs, in their order. Identical jobs (same key) run once.

        on_result(i, result) is called in this process for every job i as soon as its result is
        there (cache hits first, then in the order the jobs finish), so a caller can write results
        as they come."""
        keys = [j.key for j in jobs]
        results: dict[str, Any] = {}
        todo: dict[str, Job] = {}
        self._on_result = None
        if on_result is not None:
            where: dict[str, list] = {}
            for i, k in enumerate(keys):
                where.setdefault(k, []).append(i)
            self._on_result = lambda k, v: [on_result(i, v) for i in where[k]]
        for j, k in zip(jobs, keys):
            if k in results or k in todo:
                continue
            hit, val = self._load(j, k)
            if hit:
                results[k] = val
                if self._on_result is not None:
                    self._on_result(k, val)
            else:
                todo[k] = j
        self.hits, self.computed, self.failed = len(results), 0, 0
        bar = tqdm(total=len(results) + len(todo), initial=len(results), desc=self.desc,
                   disable=not self.progress, leave=False)
        try:
            if not todo:
                pass
            elif self._scheduler is not None:
                self._run_dask(todo, results, bar)
            elif self.workers == 1:
                for k, j in todo.items():
                    self._done(j, k, _call(j.fn, j.args, dict(j.kwargs)), results, bar)
            else:
                self._run_pool(todo, results, bar)
        finally:
            bar.close()
        self.failed = sum(isinstance(v, Failed) for v in results.values())
        return [results[k] for k in keys]

    def _done(self, job, key, value, results, bar):
        self._store(job, key, value)
        results[key] = value
        self.computed += 1
        bar.update(1)
        if self._on_result is not None:
            self._on_result(key, value)

    def _run_pool(self, todo, results, bar):
        pool = self._local()
        futs = {pool.submit(_call, j.fn, j.args, dict(j.kwargs)): k for k, j in todo.items()}
        error = None
        try:
            for f in cf.as_completed(futs):
                k = futs[f]
                if f.cancelled():   # not started after an earlier job failed: nothing to keep
                    continue
                exc = f.exception()
                if exc is not None:
                    if error is None:
                        error = exc
                        for g in futs:   # stop what has not started; keep what is running
                            g.cancel()
                    continue
                self._done(todo[k], k, f.result(), results, bar)
        except BaseException:
            self._kill_pool()
            raise
        if error is not None:
            raise error

    def _run_dask(self, todo, results, bar):
        from dask.distributed import as_completed
        from distributed.scheduler import KilledWorker

        client = self._dask()
        futs = {client.submit(_call, j.fn, j.args, dict(j.kwargs), pure=False): k for k, j in todo.items()}
        error = None
        try:
            for f in as_completed(list(futs)):
                k = futs[f]
                if f.status == "error":
                    if error is None:
                        error = f.exception()
                        if isinstance(error, KilledWorker):   # the scheduler's retries are used up
                            error = RuntimeError(
                                f"a run was lost with every Dask worker that tried it ({error}); the finished "
                                "runs are cached: run the command again (more retries: "
                                "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES)")
                        client.cancel([g for g in futs if g.status == "pending"])
                    continue
                if f.status == "cancelled":
                    continue
                self._done(todo[k], k, f.result(), results, bar)
        except BaseException:
            client.cancel(list(futs))
            raise
        if error is not None:
            raise error

    def close(self) -> None:
        """Wait for the pool's workers to exit; close the Dask client this executor opened."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        self._close_client()
        _OPEN.discard(self)

    def terminate(self) -> None:
        """Stop at once: kill the pool's workers, cancel this client's Dask futures, close the client."""
        self._kill_pool()
        if self._client is not None and self._own_client:
            with contextlib.suppress(Exception):
                self._client.cancel(list(self._client.futures.values()), force=True)
        self._close_client()
        _OPEN.discard(self)

    def _close_client(self) -> None:
        if self._client is not None and self._own_client:
            with contextlib.suppress(Exception):
                self._client.close(timeout=self.connect_timeout)
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
