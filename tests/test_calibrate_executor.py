"""liquefy.calibrate.executor: same results in-process, through the process pool and a Dask LocalCluster;
cache hits on re-run; an interrupted batch resumes from the cache."""
import os
from pathlib import Path

import numpy as np
import pytest

from liquefy.calibrate.executor import Executor, Failed, Job, canonical_json, job_key


def history_job(seed: int, log_dir: str, fail_on: int | None = None):
    """A stand-in for a DEM run: a 'history' from the seed; logs each call (any process)."""
    if fail_on is not None and seed == fail_on and (Path(log_dir) / "fail").exists():
        raise RuntimeError(f"run {seed} killed")
    with open(Path(log_dir) / f"call-{seed}-{os.getpid()}-{np.random.default_rng().integers(1 << 62)}", "w"):
        pass
    rng = np.random.default_rng(seed)
    return {"seed": seed, "q": np.cumsum(rng.standard_normal(200)) * 1e3}


def calls(log_dir) -> list[int]:
    return sorted(int(p.name.split("-")[1]) for p in Path(log_dir).glob("call-*"))


def jobs(log_dir, seeds, fail_on=None):
    return [Job(history_job, (s, str(log_dir), fail_on), inputs={"seed": s, "model": {"young": 5e8}})
            for s in seeds]


def test_canonical_json_and_key():
    a = {"b": [1, 2.5, np.float64(1e-3)], "a": np.arange(3)}
    b = {"a": [0, 1, 2], "b": [1, 2.5, 0.001]}
    assert canonical_json(a) == canonical_json(b)
    assert job_key(a) == job_key(b)
    assert job_key({"x": 0.1 + 0.2}) != job_key({"x": 0.3})
    assert job_key({"x": 1}) != job_key({"x": 1.0})
    with pytest.raises(TypeError, match="plain data"):
        canonical_json({"f": object()})


@pytest.mark.slow
def test_pool_dask_and_inprocess_give_identical_results(tmp_path):
    from dask.distributed import Client, LocalCluster

    seeds = [3, 1, 2, 5]
    with Executor(workers=1, progress=False) as ex:
        ref = ex.run(jobs(tmp_path, seeds))
    with Executor(workers=2, progress=False) as ex:   # the default start method, spawn
        pool = ex.run(jobs(tmp_path, seeds))
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=2, dashboard_address=None) as cl, \
            Client(cl) as client, Executor(scheduler=client, progress=False) as ex:
        dask = ex.run(jobs(tmp_path, seeds))
    for out in (pool, dask):
        assert [r["seed"] for r in out] == seeds          # the order of the jobs
        for a, b in zip(ref, out):
            assert a["q"].tobytes() == b["q"].tobytes()   # bit-identical histories
    assert len(calls(tmp_path)) == 3 * len(seeds)          # no cache: every run computed


def test_cache_hit_on_rerun(tmp_path):
    log, cache = tmp_path / "log", tmp_path / "cache"
    log.mkdir()
    with Executor(workers=2, cache_dir=cache, progress=False, start_method="fork") as ex:
        first = ex.run(jobs(log, [1, 2, 3, 2]))            # the duplicate runs once
        assert (ex.hits, ex.computed) == (0, 3)
        again = ex.run(jobs(log, [1, 2, 3]))
        assert (ex.hits, ex.computed) == (3, 0)
    assert calls(log) == [1, 2, 3]
    assert all(a["q"].tobytes() == b["q"].tobytes() for a, b in zip(first, again))
    assert len(list(cache.rglob("*.json"))) == 3 and not list(cache.rglob(".tmp-*"))
    # other inputs (another model) are another key
    other = [Job(history_job, (1, str(log)), inputs={"seed": 1, "model": {"young": 6e8}})]
    with Executor(workers=1, cache_dir=cache, progress=False) as ex:
        ex.run(other)
        assert ex.computed == 1


@pytest.mark.parametrize("workers", [1, 2])
def test_interrupted_batch_resumes_from_cache(tmp_path, workers):
    log, cache = tmp_path / "log", tmp_path / "cache"
    log.mkdir()
    (log / "fail").touch()
    seeds = [1, 2, 3, 4, 5, 6]
    with Executor(workers=workers, cache_dir=cache, progress=False, start_method="fork") as ex:
        with pytest.raises(RuntimeError, match="run 4 killed"):
            ex.run(jobs(log, seeds, fail_on=4))
    done_before = set(calls(log))
    assert 4 not in done_before and {1, 2, 3} <= done_before
    (log / "fail").unlink()
    with Executor(workers=workers, cache_dir=cache, progress=False, start_method="fork") as ex:
        out = ex.run(jobs(log, seeds, fail_on=4))
        assert ex.hits == len(done_before)
    assert sorted(calls(log)) == sorted(list(done_before) + [s for s in seeds if s not in done_before])
    with Executor(workers=1, progress=False) as ex:
        ref = ex.run(jobs(tmp_path, seeds))
    assert all(a["q"].tobytes() == b["q"].tobytes() for a, b in zip(ref, out))


def failing_job(seed: int, log_dir: str, error: str = "failed"):
    """A run whose inputs make it fail (a Failed record) or that has a bug (TypeError)."""
    with open(Path(log_dir) / f"call-{seed}-{os.getpid()}-{np.random.default_rng().integers(1 << 62)}", "w"):
        pass
    if error == "bug":
        raise TypeError(f"run {seed}: a programming error")
    if seed % 2:
        return Failed("PhysicalMisuse", f"run {seed}: start overlap 0.111 R > 0.1 R")
    return {"seed": seed}


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failed_run_is_a_record_cached_per_code_version(tmp_path, workers):
    log, cache = tmp_path / "log", tmp_path / "cache"
    log.mkdir()
    js = [Job(failing_job, (s, str(log)), inputs={"seed": s}) for s in (1, 2, 3)]
    with Executor(workers=workers, cache_dir=cache, progress=False, start_method="fork", code_version="v1") as ex:
        out = ex.run(js)
        assert [isinstance(r, Failed) for r in out] == [True, False, True]
        assert "start overlap" in str(out[0]) and (ex.computed, ex.failed) == (3, 2)
        again = ex.run(js)                             # a resume does not retry the failures
        assert (ex.hits, ex.computed, ex.failed) == (3, 0, 2) and again == out
    with Executor(workers=workers, cache_dir=cache, progress=False, start_method="fork", code_version="v2") as ex:
        ex.run(js)                                     # another code version: the failures run again
        assert (ex.hits, ex.computed) == (1, 2)
    assert calls(log) == [1, 1, 2, 3, 3]


def test_a_programming_error_in_a_job_still_raises(tmp_path):
    with Executor(workers=1, cache_dir=tmp_path, progress=False) as ex:
        with pytest.raises(TypeError, match="programming error"):
            ex.run([Job(failing_job, (2, str(tmp_path), "bug"), inputs={"seed": 2, "bug": True})])
    assert not list(tmp_path.rglob("*.npz"))


def test_the_default_code_version_follows_the_job_functions_package():
    from liquefy.calibrate.executor import source_version
    a = source_version(["calibrate"])
    assert a == source_version(["calibrate"]) and a != source_version(["fabric"]) and len(a) == 16


def test_on_result_reports_every_job_as_it_comes(tmp_path):
    seeds = [4, 2, 4, 7]                                   # a repeated job runs once, reported twice
    with Executor(workers=1, cache_dir=tmp_path / "cache", progress=False) as ex:
        ex.run(jobs(tmp_path, [2]))                         # seed 2 is a cache hit below
        got = []
        out = ex.run(jobs(tmp_path, seeds), on_result=lambda i, r: got.append((i, r["seed"])))
    assert sorted(got) == [(0, 4), (1, 2), (2, 4), (3, 7)]
    assert got[0] == (1, 2)                                 # hits first, before anything is computed
    assert [r["seed"] for r in out] == seeds and ex.hits == 1 and ex.computed == 2


@pytest.mark.parametrize("argv", [["study", "s.toml"], ["compare", "m.toml", "x.toml"], ["diagnose", "m.toml", "x.toml"],
                                  ["calibrate", "m.toml", "x.toml", "--auto"]])
def test_batch_commands_refuse_a_worker_count_below_one(argv, capsys):
    """Every command that runs a batch takes the same options (liquefy.calibrate.executor.add_batch_arguments)."""
    from liquefy import cli

    assert cli.main([*argv, "--out", "o", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("liquefy: error:") and "argument --workers: must be >= 1, got 0" in err
