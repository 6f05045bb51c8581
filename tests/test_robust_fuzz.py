"""Property-based test of ``liquefy run`` on random and malformed TOML configs (issue 10, section 2).

Each example takes a small valid cyclic config (40 cached discs, a quarter cycle) and breaks it
one way: a key set to a wrong type (string, bool, list, table), NaN, +/-inf, a negative number or
zero; an unknown key or section; an empty table; or the whole file replaced by random text. The
config is run by ``python -m liquefy.cli run`` in a subprocess with a timeout and must end in a
clean run (status 0) or in one error line ``liquefy: error: ...`` (status 2; 1 for a run that
fails on its way), never a traceback, a hang or a silent default: a value that is invalid by
construction (wrong type, NaN, inf, a negative where every range here starts at 0, an unknown
key) must be refused. Outcomes per class are printed (``pytest -s``). 10 examples by default (about
30 s); ``LIQUEFY_FUZZ_EXAMPLES=200`` for a longer search (derandomized: the same examples each time).
"""
import json
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from liquefy.cyclic import CyclicBiaxial, CyclicSample
from liquefy.laws import ContactModel
from liquefy.options import EngineSection
from liquefy.sample import make_sample

pytestmark = pytest.mark.slow  # DEM runs of every malformed config: minutes

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120  # per subprocess (a shared 2-core machine); a hang fails the test
OUTCOMES: Counter = Counter()

KEYS = {
    "test": ["kind", "out", "title"],
    "sample": [k for k in CyclicSample.keys() if k != "cache"],
    "engine": EngineSection.keys(),
    "loading": CyclicBiaxial.keys(),
    "model": ["normal", "tangential", "rolling", "damping", "cohesion"],
    "model.params": ["young", "friction_deg", "stiffness_ratio"],
}
STRING_KEYS = {"kind", "out", "title", "method", "by", "mode", "normal", "tangential", "rolling", "damping",
               "cohesion"}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(cfg: dict) -> str:
    lines = []
    for sec, table in cfg.items():
        lines.append(f"[{sec}]")
        lines += [f"{json.dumps(k) if not k.isidentifier() else k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def base(cache) -> dict:
    return {"test": {"kind": "cyclic_biaxial"}, "sample": {"n": 40, "seed": 3, "cache": str(cache)},
            "engine": {"checkpoint_every_s": 0.5}, "loading": {"max_cycles": 0.25, "record_every": 50},
            "model": {"normal": "linear"}, "model.params": {"friction_deg": 30.0}}


VALUES = {
    "string": st.text(min_size=0, max_size=8),
    "bool": st.booleans(),
    "list": st.lists(st.integers(-3, 3), max_size=3),
    "table": st.dictionaries(st.sampled_from(["a", "b"]), st.integers(0, 3), max_size=2),
    "nan": st.just(math.nan),
    "inf": st.sampled_from([math.inf, -math.inf]),
    "negative": st.one_of(st.integers(-10**6, -1), st.floats(-1e9, -1e-9)),
    "zero": st.sampled_from([0, 0.0]),
}


@st.composite
def broken_config(draw):
    """(class, TOML text, invalid by construction) for one way of breaking the base config."""
    how = draw(st.sampled_from(["value"] * 6 + ["unknown_key", "unknown_section", "empty_table", "garbage"]))
    cfg = base("CACHE")
    if how == "garbage":
        return "garbage", draw(st.text(max_size=40)), None
    if how == "unknown_key":
        sec = draw(st.sampled_from(list(KEYS)))
        cfg[sec][draw(st.sampled_from(["radius", "nn", "dampign", "q_ampl", "Young"]))] = 1.0
        return "unknown_key", cfg, True
    if how == "unknown_section":
        cfg[draw(st.sampled_from(["walls", "samples", "output"]))] = {"x": 1}
        return "unknown_section", cfg, True
    if how == "empty_table":
        sec = draw(st.sampled_from(["test", "engine", "model", "model.params", "extra"]))
        cfg[sec] = {}
        return "empty_table", cfg, sec in ("test", "extra")
    sec = draw(st.sampled_from(list(KEYS)))
    key = draw(st.sampled_from(KEYS[sec]))
    cls = draw(st.sampled_from(list(VALUES)))
    cfg[sec][key] = draw(VALUES[cls])
    is_str = key in STRING_KEYS
    invalid = {"string": not is_str, "bool": True, "list": True, "table": True, "nan": not is_str,
               "inf": not is_str, "negative": not is_str, "zero": None}[cls]
    if cls == "string" and is_str:
        invalid = None  # a random name may be a valid title, and is an unknown kind or sub-model otherwise
    return f"{cls}", cfg, invalid


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "cyc.npz"
    make_sample(2, 40, 30e3, seed=3, model=ContactModel(params={"friction_deg": 30.0}), cache=path)
    yield path
    print("\nfuzz outcomes (class, status):", dict(sorted(OUTCOMES.items())))


@settings(max_examples=int(os.environ.get("LIQUEFY_FUZZ_EXAMPLES", 10)), deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=broken_config())
def test_random_and_malformed_configs_end_cleanly(case, cache, tmp_path_factory):
    cls, cfg, invalid = case
    work = tmp_path_factory.mktemp("case")
    text = cfg if isinstance(cfg, str) else to_toml(cfg).replace('"CACHE"', json.dumps(str(cache)))
    (work / "c.toml").write_text(text)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    try:
        p = subprocess.run([sys.executable, "-m", "liquefy.cli", "run", "c.toml", "--out", "out"], cwd=work, env=env,
                           capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"liquefy run hung (> {TIMEOUT_S} s) on\n{text}")
    OUTCOMES[(cls, p.returncode)] += 1
    err = [line for line in p.stderr.splitlines() if line.strip()]
    assert "Traceback" not in p.stderr, f"{text}\n{p.stderr}"
    assert p.returncode in (0, 1, 2), f"{text}\n{p.stderr}"
    if p.returncode == 2:
        assert len(err) == 1 and err[0].startswith("liquefy: error: "), f"{text}\n{p.stderr}"
    elif p.returncode == 1:
        assert err and err[-1].split("\r")[-1].strip().startswith("liquefy: error: "), f"{text}\n{p.stderr}"
    if invalid:
        assert p.returncode == 2, f"accepted an invalid config:\n{text}\n{p.stdout}"


# ------------------------------------------------------------------ the loop's files, studies, snapshots
# In-process (the readers, before any DEM run): every broken MEASUREMENTS.toml, MODEL.toml, study
# file or snapshot is read to a result or refused by a ValueError of one line that names the file;
# never another exception (a traceback at the command line) and never a hang (each example returns).
IN_PROCESS = settings(max_examples=int(os.environ.get("LIQUEFY_FUZZ_EXAMPLES", 25)), deadline=None,
                      derandomize=True, database=None,
                      suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
# a full record (the reader refuses fewer than 9 rows)
CSV = ("axial_strain,q_kPa,volumetric_strain\n0.0,0.0,0.0\n0.25,50.0,0.05\n0.5,80.0,0.1\n0.75,105.0,0.0\n"
       "1.0,120.0,-0.2\n1.25,130.0,-0.4\n1.5,140.0,-0.6\n1.75,146.0,-0.8\n2.0,150.0,-1.0\n")
MEASUREMENTS = {"title": "fuzz", "material": {"density": 2660.0, "gsd": "kfs", "scale": 10.0},
                "tests": [{"name": "s100", "kind": "drained_triaxial", "sigma3": 100e3, "e0": 0.7613,
                           "curve": "c.csv", "role": "calibration",
                           "columns": {"axial_strain": "axial_strain", "q": "q_kPa",
                                       "volumetric_strain": "volumetric_strain"},
                           "units": {"q": "kPa", "axial_strain": "%", "volumetric_strain": "%"}}]}
MODEL = {"model": {"normal": "linear", "params": {"friction_deg": 30.0}}, "free": {"friction_deg": [10.0, 60.0]},
         "sample": {"n": 30, "seeds": [1]}, "engine": {"damping": 0.2},
         "loading": {"inertial_number": 1e-3, "max_strain": 0.1}, "diagnose": {"candidates": ["rolling"]}}
STUDY = {"study": {"base": "base.toml", "design": "lhs", "points": 4, "seeds": [1]},
         "parameters": {"friction_deg": {"low": 20.0, "high": 40.0}}}
BREAK_VALUES = st.one_of(VALUES["string"], VALUES["bool"], VALUES["list"], VALUES["table"], VALUES["nan"],
                         VALUES["inf"], VALUES["negative"], VALUES["zero"],
                         st.sampled_from(["../../../../etc/passwd", "/", "__import__('os')", "x" * 5000, 10**12,
                                          1e300, -0.0]))


def _toml(doc: dict, prefix: str = "") -> str:
    """TOML of a nested dict (tables, inline values, an array of tables for ``tests``)."""
    def tables(k, v):
        return k == "tests" and isinstance(v, list) and v and all(isinstance(t, dict) for t in v)
    plain = {k: v for k, v in doc.items() if not isinstance(v, dict) and not tables(k, v)}
    lines = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in plain.items()]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{json.dumps(k)}]", _toml(v, f"{prefix}{json.dumps(k)}.")]
        elif tables(k, v):
            for t in v:
                lines += ["", "[[tests]]"] + [f"{json.dumps(a)} = {_toml_value(b)}" for a, b in t.items()]
    return "\n".join(lines)


@st.composite
def broken_doc(draw, good: dict):
    """(how, file bytes) of ``good`` broken one way: a value replaced at any depth, a key added or
    removed, the text cut short, random bytes, or a non-UTF-8 byte."""
    import copy
    doc = copy.deepcopy(good)
    how = draw(st.sampled_from(["value"] * 5 + ["unknown_key", "drop", "truncate", "bytes", "latin1"]))
    if how in ("value", "unknown_key", "drop"):
        node = doc
        while True:   # walk down to a table
            keys = list(node)
            k = draw(st.sampled_from(keys))
            child = node[k]
            if isinstance(child, list) and child and isinstance(child[0], dict):
                child = child[0]
            if isinstance(child, dict) and child and draw(st.booleans()):
                node = child
                continue
            break
        if how == "value":
            node[k] = draw(BREAK_VALUES)
        elif how == "unknown_key":
            node[draw(st.sampled_from(["radius", "nn", "Young", "cmd"]))] = 1.0
        else:
            del node[k]
    text = _toml(doc).encode()
    if how == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    elif how == "bytes":
        text = draw(st.binary(max_size=200))
    elif how == "latin1":
        text = text.replace(b"fuzz", "f\u00fcz".encode("latin-1")).replace(b"kfs", "kf\u00df".encode("latin-1"))
    return how, text


def _one_line_naming(exc, path) -> None:
    msg = str(exc)
    assert "\n" not in msg.strip() and str(path) in msg, msg
    assert "Traceback" not in msg


@IN_PROCESS
@given(case=broken_doc(MEASUREMENTS))
def test_broken_measurements_are_read_or_refused_in_one_line(case, tmp_path_factory):
    from liquefy.calibrate import dem
    from liquefy.calibrate.measurements import read_measurements
    how, data = case
    d = tmp_path_factory.mktemp("meas")
    (d / "c.csv").write_text(CSV)
    path = d / "MEASUREMENTS.toml"
    path.write_bytes(data)
    OUTCOMES[("measurements", how)] += 1
    try:
        read_measurements(path, kinds=dem.loop_kinds())
    except ValueError as exc:       # MeasurementError is one
        _one_line_naming(exc, path)


@IN_PROCESS
@given(case=broken_doc(MODEL), add=st.one_of(st.none(), st.sampled_from(["rolling", "linear", "nosuch", "a/b"])))
def test_broken_models_are_refused_before_any_run(case, add, tmp_path_factory):
    from liquefy.calibrate import dem
    from liquefy.calibrate.loop import check_before_runs
    from liquefy.calibrate.measurements import read_measurements, read_model
    how, data = case
    d = tmp_path_factory.mktemp("model")
    (d / "c.csv").write_text(CSV)
    (d / "MEASUREMENTS.toml").write_text(_toml(MEASUREMENTS))
    meas = read_measurements(d / "MEASUREMENTS.toml", kinds=dem.loop_kinds())
    path = d / "MODEL.toml"
    path.write_bytes(data)
    OUTCOMES[("model", how)] += 1
    try:
        check_before_runs(read_model(path), meas, add)
    except ValueError as exc:
        _one_line_naming(exc, path)


@IN_PROCESS
@given(case=broken_doc(STUDY))
def test_broken_study_files_are_read_or_refused_in_one_line(case, cache, tmp_path_factory):
    from liquefy.study.spec import read_study
    how, data = case
    d = tmp_path_factory.mktemp("study")
    (d / "base.toml").write_text(to_toml(base("CACHE")).replace('"CACHE"', json.dumps(str(cache))))
    path = d / "study.toml"
    path.write_bytes(data)
    OUTCOMES[("study", how)] += 1
    try:
        read_study(path)
    except (ValueError, FileNotFoundError) as exc:
        _one_line_naming(exc, path)


@st.composite
def broken_snapshot(draw, good: bytes, arrays: dict):
    """(how, bytes) of a snapshot cut short, with bytes overwritten, or with one array replaced by
    one of another shape, type or value."""
    how = draw(st.sampled_from(["truncate", "overwrite", "array"]))
    if how == "truncate":
        return how, good[:draw(st.integers(0, len(good) - 1))]
    if how == "overwrite":
        at = draw(st.integers(0, len(good) - 8))
        return how, good[:at] + draw(st.binary(min_size=1, max_size=8)) + good[at + 8:]
    import io as _io
    key = draw(st.sampled_from(sorted(arrays)))
    new = dict(arrays)
    new[key] = draw(st.sampled_from([np.zeros(0), np.full((3, 7), np.nan), np.array("text"), np.arange(5) - 9,
                                     np.array(np.inf)]))
    buf = _io.BytesIO()
    np.savez(buf, **new)
    return f"array {key}", buf.getvalue()


@pytest.fixture(scope="module")
def snapshot_bytes(cache, tmp_path_factory):
    from liquefy import io as lio
    path = tmp_path_factory.mktemp("snap") / "snap_000000001.npz"
    lio.write_snapshot(lio.load_state(cache), path, run_id="fuzz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return path.read_bytes(), arrays


def test_broken_snapshots_are_read_or_refused_in_one_line(snapshot_bytes, tmp_path_factory):
    good, arrays = snapshot_bytes

    @IN_PROCESS
    @given(case=broken_snapshot(good, arrays))
    def check(case):
        from fabric import load_snapshot
        from liquefy.vtk_export import check_snapshots
        how, data = case
        d = tmp_path_factory.mktemp("snaps")
        (d / "snapshots").mkdir()
        path = d / "snapshots" / "snap_000000001.npz"
        path.write_bytes(data)
        OUTCOMES[("snapshot", how.split()[0])] += 1
        for read in (load_snapshot, lambda p: check_snapshots(d, [p])):
            try:
                read(path)
            except ValueError as exc:
                _one_line_naming(exc, path)
    check()
