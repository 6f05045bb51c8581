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
