"""Files liquefy reads back cannot run code, and a damaged one is named and redone (issue 27, item 2).

A planted pickle in the loop's cache and a forged checkpoint (manifest checksums updated to match)
run nothing; a truncated cache entry is reported with its file name and computed again; the
plain-data format keeps what the loop and the checkpoints store, bit for bit.
"""
import hashlib
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from liquefy import plainfile
from liquefy.calibrate.executor import Executor, Failed, Job
from liquefy.checkpoint import Checkpointer


class _Payload:
    """Unpickling this creates the file ``marker``: the proof that a pickle ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def square_job(x: float, log_dir: str):
    (Path(log_dir) / f"call-{x}").write_text("")
    return {"x": x, "y": np.arange(5.0) * x, "pair": (x, "sq"), 7: None, "nan": float("nan")}


def _calls(d):
    return sorted(p.name for p in Path(d).glob("call-*"))


def test_plain_values_come_back_exactly_and_other_objects_are_refused(tmp_path):
    value = {"a": [1, 2.5, 0.1 + 0.2, float("inf")], 3: np.arange(4, dtype=np.int32), "t": (1, ("x", None)),
             "s": np.float32(2.5), "f": Failed("PhysicalMisuse", "overlap"), "$array": "not a tag"}
    back = plainfile.load(plainfile.save(value, tmp_path / "v.npz"))
    assert back["a"] == value["a"] and back["t"] == value["t"] and back["$array"] == "not a tag"
    assert back[3].dtype == np.int32 and np.array_equal(back[3], value[3])
    assert type(back["s"]) is np.float32 and back["f"] == value["f"]
    with pytest.raises(TypeError, match="cannot store a builtin_function"):
        plainfile.dumps({"f": print})
    with pytest.raises(TypeError, match="array of Python objects"):
        plainfile.dumps(np.array([object()]))


def test_a_planted_pickle_in_the_cache_runs_nothing_and_is_recomputed(tmp_path, capsys):
    cache, log = tmp_path / "cache", tmp_path / "log"
    log.mkdir()
    job = Job(square_job, (3.0, str(log)), inputs={"x": 3.0})
    marker = tmp_path / "pwned"
    entry = cache / job.key[:2] / f"{job.key}.npz"
    entry.parent.mkdir(parents=True)
    evil = pickle.dumps(_Payload(marker))
    entry.write_bytes(evil)                                          # a raw pickle under the entry's name
    entry.with_suffix(".pkl").write_bytes(evil)                      # and where the old cache kept it
    with Executor(workers=1, cache_dir=cache, progress=False) as ex:
        out = ex.run([job])[0]
        err = capsys.readouterr().err
        assert not marker.exists()
        assert f"cache entry skipped and computed again: {entry}" in err
        assert ex.computed == 1 and _calls(log) == ["call-3.0"]
        # an npz whose array holds a pickle (numpy's object arrays) is refused the same way
        np.savez(entry, tree=np.array([_Payload(marker)], dtype=object))
        again = ex.run([job])[0]
        assert not marker.exists() and ex.computed == 1
        assert str(entry) in capsys.readouterr().err
    assert np.array_equal(out["y"], again["y"]) and again["pair"] == (3.0, "sq")


def test_a_truncated_cache_entry_is_named_and_recomputed(tmp_path, capsys):
    cache, log = tmp_path / "cache", tmp_path / "log"
    log.mkdir()
    jobs = [Job(square_job, (x, str(log)), inputs={"x": x}) for x in (1.0, 2.0)]
    with Executor(workers=1, cache_dir=cache, progress=False) as ex:
        first = ex.run(jobs)
        entry = cache / jobs[1].key[:2] / f"{jobs[1].key}.npz"
        entry.write_bytes(entry.read_bytes()[:200])
        capsys.readouterr()
        second = ex.run(jobs)
        err = capsys.readouterr().err.strip().splitlines()
        assert ex.hits == 1 and ex.computed == 1
    assert len(err) == 1 and str(entry) in err[0] and "truncated" in err[0], err
    assert _calls(log) == ["call-1.0", "call-2.0"] and len(list(log.iterdir())) == 2
    assert np.array_equal(first[1]["y"], second[1]["y"]) and np.isnan(second[1]["nan"])
    assert plainfile.load(entry)["x"] == 2.0                      # rewritten whole


@pytest.fixture
def checkpointed(tmp_path):
    """A tiny cloud (no compression) and one checkpoint of it with a protocol-like progress dict."""
    from liquefy.laws import ContactModel
    from liquefy.compression import cloud_simulation

    sim = cloud_simulation(np.full(8, 1e-3), 2, 1, ContactModel())
    ck = Checkpointer(tmp_path / "run", every_s=0.0, log=lambda msg: logged.append(msg))
    logged = []
    ck.write(sim, {"protocol": {"cycle": 0.25, "direction": -1, "last": np.arange(3.0)}, "rows": 4,
                   "stopped": None, "info": {"kind": "test"}})
    return ck, logged, sim


def _forge(path: Path, name: str, data: bytes) -> None:
    """Replace ``name`` in the checkpoint folder and update the manifest as a forger would."""
    (path / name).write_bytes(data)
    man = json.loads((path / "manifest.json").read_text())
    man["files"] = {k: v for k, v in man["files"].items() if k != "progress.npz"} if name != "progress.npz" \
        else man["files"]
    man["files"][name] = hashlib.sha256(data).hexdigest()
    (path / "manifest.json").write_text(json.dumps(man))


def test_a_checkpoint_round_trips_and_a_forged_one_runs_nothing(checkpointed, tmp_path):
    ck, logged, sim = checkpointed
    got = ck.latest()
    assert got.progress["protocol"]["direction"] == -1 and np.array_equal(got.progress["protocol"]["last"],
                                                                          np.arange(3.0))
    assert got.progress["rng"]["numpy"][1].dtype == np.uint32        # the generators' state, as arrays
    path = got.path
    marker = tmp_path / "pwned"
    forgeries = [
        ("progress.npz", pickle.dumps({"protocol": _Payload(marker)})),                      # a raw pickle
        ("progress.npz", _npz(tree=np.array([_Payload(marker)], dtype=object))),              # an object array
        ("progress.npz", plainfile.dumps({"x": 1})[:-40]),                                   # truncated
        ("progress.npz", _tree({"format": plainfile.FORMAT,
                                "value": {"$dataclass": "subprocess:Popen", "fields": {}}})),  # a class by name
        ("progress.pkl", pickle.dumps(_Payload(marker))),                                     # format 1's file
    ]
    for name, data in forgeries:
        logged.clear()
        _forge(path, name, data)
        assert ck.latest() is None, name
        assert not marker.exists()
        assert len(logged) == 1 and str(path) in logged[0] and "skipped" in logged[0], logged


def _npz(**arrays) -> bytes:
    import io
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _tree(doc) -> bytes:
    return _npz(tree=np.array(json.dumps(doc)))
