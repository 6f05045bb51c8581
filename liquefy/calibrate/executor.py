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
import functools
import hashlib
import json
import multiprocessing
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from tqdm.auto import tqdm

from .. import plainfile

__all__ = ["canonical_json", "job_key", "Job", "Failed", "source_version", "Executor"]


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


class Executor:
    """Run lists of `Job` (see the module doc). Use as a context manager or call `close`.

    workers : processes of the local pool (default os.cpu_count(); 1: in this process).
    scheduler : Dask scheduler address or Client (then ``workers`` is ignored).
    start_method : of the pool's processes; "forkserver" by default because forking a process
        whose numba threading layer is running is unsafe (the "workqueue" layer is not fork-safe);
        job functions must then be importable by module name.
    cache_dir : folder of the result cache (None: no cache). progress : show tqdm.
    code_version : the version a cached `Failed` belongs to (default: `source_version` of each
        job function's top-level package).
    After each `run`: ``hits`` (cache hits), ``computed`` (jobs run) and ``failed`` (jobs, run or
    cached, that returned `Failed`) of that batch.
    """

    def __init__(self, workers: int | None = None, scheduler=None, cache_dir=None, progress: bool = True,
                 desc: str = "runs", start_method: str | None = "forkserver", code_version: str | None = None):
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
                self._client, self._own_client = Client(self._scheduler), True
        return self._client

    def _local(self):
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method) if self.start_method else None
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx)
        return self._pool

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
            pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
            raise
        if error is not None:
            raise error

    def _run_dask(self, todo, results, bar):
        from dask.distributed import as_completed

        client = self._dask()
        futs = {client.submit(_call, j.fn, j.args, dict(j.kwargs), pure=False): k for k, j in todo.items()}
        error = None
        try:
            for f in as_completed(list(futs)):
                k = futs[f]
                if f.status == "error":
                    if error is None:
                        error = f.exception()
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
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        if self._client is not None and self._own_client:
            self._client.close()
        self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
