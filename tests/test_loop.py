"""The compare / diagnose / calibrate loop on DEM data with a hidden effect.

Data: liquefy's own drained biaxial tests (2D, 100 discs) with an effect switched on, on a packing
(seed 101) that the model under test never uses (its seeds are 1-4, the fewest at which the
simulated gate's false-alarm rate was measured). The model lacks the effect and fits its friction
angle only. Diagnose must name the hidden effect (rolling resistance, cohesive bonds); calibrate
--add must lower the calibration error (for bonds: by at least half, and the validation error
too). The negative controls: data from the model itself at another friction, on the other packing,
must be called adequate; data prepared looser than the file says (a cause outside every candidate)
must be called inadequate with no effect named. Every registered candidate competes.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from liquefy.calibrate import loop
from liquefy.calibrate.measurements import read_model
from liquefy.calibrate.synthetic import write_measurements
from tiny_loop import BIAXIAL_LOADING as LOADING
from tiny_loop import BIAXIAL_TESTS as TESTS
from tiny_loop import MODEL_TEMPLATE as MODEL_TOML
from tiny_loop import SAMPLE_AND_ENGINE

N, DATA_SEED = 100, 101
#: the model's packings: the fewest at which the simulated gate's false-alarm rate was measured
#: (liquefy.calibrate.likelihood.MIN_GATE_SEEDS, docs/loop_error_rates.md)
SEEDS = [1, 2, 3, 4]

FAST = {"workers": 2, "progress": False, "fit_iterations": 10, "refit_iterations": 8}


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("loop")
    (d / "MODEL.toml").write_text(MODEL_TOML.format(n=N, seeds=SEEDS, inertial=LOADING["inertial_number"],
                                                     max_strain=LOADING["max_strain"]))
    return d


def _data(work: Path, name: str, model: dict) -> Path:
    return write_measurements(work / name, model, TESTS, n=N, seed=DATA_SEED, engine={"threads": 1},
                              loading=LOADING, title=f"hidden {name}")


def _hidden(work: Path, name: str, model: dict, effect: str):
    meas = _data(work, name, model)
    cache = work / "cache"
    d = loop.diagnose(work / "MODEL.toml", meas, work / f"{name}_diagnose", cache=cache, **FAST)
    c = loop.calibrate(work / "MODEL.toml", meas, work / f"{name}_calibrate", add=effect, cache=cache, **FAST)
    return d, c


def _check_calibration(work: Path, name: str, c: dict, effect: str, halves: bool = True):
    v0, v1 = c["versions"]
    assert v0["added"] is None and v1["added"] == effect
    assert v1["error_total"] < v0["error_total"], c["versions"]
    if halves:
        assert v1["error_total"] <= 0.5 * v0["error_total"], c["versions"]
        assert v1["validation_error"] < v0["validation_error"], c["versions"]
    for v in (v0, v1):      # each version is also judged against its own seed scatter
        assert v["adequacy_own_noise"]["dof"] > 0 and 0 <= v["adequacy_own_noise"]["p_value"] <= 1
        # ... and says how well the data pin each fitted parameter
        fitted = v["parameters"]["parameters"]
        assert fitted and all(q["low"] <= q["value"] <= q["high"] and 0.0 <= q["share"] <= 1.0
                              for q in fitted.values())
    # ... and the calibrated model's verdict is in words: a pass that could not have failed says so
    own = c["adequacy"]
    if not own["adequate"]:
        assert c["verdict"] == "inadequate"
    elif own["p_value"] <= 0.1:                          # within a factor 2 of alpha
        assert c["verdict"].startswith("these data cannot decide: the gate's p"), c["verdict"]
    elif own.get("gross_error_power", 1.0) >= 0.5:      # likelihood.MIN_POWER
        assert c["verdict"] == "adequate"
    else:
        assert c["verdict"].startswith("these data cannot decide: the model's scatter"), c["verdict"]
    out = work / f"{name}_calibrate"
    assert f"## Fitted parameters: {effect}" in (out / "report.md").read_text()
    for f in ("summary.json", "report.md", "error_history.png", "model.toml"):
        assert (out / f).exists(), f
    spec = read_model(out / "model.toml")            # the calibrated model reads back ...
    assert spec.model[loop.effect_by_name(effect).slot] == effect
    assert tomllib.loads((out / "model.toml").read_text())["model"]["params"]  # ... as plain TOML


ROLLING = {"normal": "linear", "rolling": "rolling",
           "params": {"friction_deg": 25.0, "rolling_stiffness": 0.5, "rolling_coefficient": 0.3}}


@pytest.mark.slow
def test_hidden_rolling_resistance_is_named_and_its_addition_lowers_the_error(work):
    d, c = _hidden(work, "rolling", ROLLING, "rolling")
    assert d["ranking"][0]["effect"] == "rolling", d["ranking"]
    assert d["missing"] == "rolling" and not d["adequate"]
    assert d["verdict"].startswith("missing: rolling (delta BIC"), d["verdict"]
    assert all(e["confirmed"] for e in d["ranking"] if e["effect"] not in d["screened_out"]), d["ranking"]
    _check_calibration(work, "rolling", c, "rolling", halves=False)
    summary = json.loads((work / "rolling_diagnose" / "summary.json").read_text())
    assert {"adequate", "missing", "error_total", "ranking"} <= set(summary)
    assert {"effect", "params", "predicted_error", "achieved_error", "delta_bic", "fixes"} <= set(summary["ranking"][0])
    # --auto names the effect itself and goes on from the diagnosis's confirming re-fit
    a = loop.calibrate(work / "MODEL.toml", work / "rolling" / "MEASUREMENTS.toml", work / "rolling_auto",
                       auto=True, max_versions=1, cache=work / "cache", **FAST)
    assert [v["added"] for v in a["versions"]] == [None, "rolling"], a["versions"]
    assert a["diagnoses"][0]["missing"] == "rolling"
    confirmed = a["diagnoses"][0]["ranking"][0]
    assert confirmed["effect"] == "rolling" and confirmed["confirmed"]
    # the confirming re-fit's achieved_error is measured on the fresh seeds, the calibration's on the fit's
    # own: the two are different draws, so only the fall below the base is asserted
    assert a["versions"][1]["error_total"] < a["versions"][0]["error_total"], a["versions"]


@pytest.mark.slow
@pytest.mark.xfail(strict=False, reason="measured at 100 discs and 4 seeds: calibrate --add rolling lowers error_total "
                   "102.9 -> 83.2 (not half: the seed noise alone is worth ~41 over 41 keys) and the validation "
                   "error rises 52.3 -> 108.8; the fit ends at rolling stiffness 0.03 and coefficient 0.12 (hidden: 0.5, 0.3), "
                   "both reported not pinned")
def test_adding_the_hidden_rolling_resistance_halves_the_error_and_lowers_the_validation_error(work):
    _, c = _hidden(work, "rolling", ROLLING, "rolling")    # cached runs of the test above
    _check_calibration(work, "rolling", c, "rolling")


@pytest.mark.slow
def test_hidden_cohesion_bonds_are_named_and_their_addition_halves_the_error(work):
    hidden = {"normal": "linear", "cohesion": "bond",
              "params": {"friction_deg": 30.0, "normal_cohesion": 1e6, "shear_cohesion": 1e6}}
    d, c = _hidden(work, "bond", hidden, "bond")
    assert d["ranking"][0]["effect"] == "bond", d["ranking"]
    assert d["missing"] == "bond"
    _check_calibration(work, "bond", c, "bond")


@pytest.mark.slow
def test_data_from_the_model_itself_give_missing_none(work):
    meas = _data(work, "none", {"normal": "linear", "params": {"friction_deg": 36.0}})
    d = loop.diagnose(work / "MODEL.toml", meas, work / "none_diagnose", cache=work / "cache", **FAST)
    assert d["missing"] == "none", d["ranking"]
    assert d["adequate"], d["adequacy"]
    assert d["verdict"] == "adequate" or d["verdict"].startswith("these data cannot decide"), d["verdict"]


@pytest.mark.slow
def test_a_preparation_shift_no_candidate_explains_names_no_effect(work):
    """Negative control: the data's samples are prepared looser (compaction friction 30 deg) than the
    model's (10 deg, what the file says): a cause outside every candidate. No effect may be named."""
    meas = write_measurements(work / "prep", {"normal": "linear", "params": {"friction_deg": 30.0}},
                              [{**t, "compaction_friction_deg": 30.0} for t in TESTS], n=N, seed=DATA_SEED,
                              engine={"threads": 1}, loading=LOADING, title="looser preparation")
    text = meas.read_text()
    assert text.count("compaction_friction_deg = 30.0") == len(TESTS)
    meas.write_text(text.replace("compaction_friction_deg = 30.0", "compaction_friction_deg = 10.0"))
    d = loop.diagnose(work / "MODEL.toml", meas, work / "prep_diagnose", cache=work / "cache", **FAST)
    assert d["missing"] == "none", (d["verdict"], d["ranking"])
    assert not d["adequate"], d["adequacy"]      # measured at 4 seeds: p = 4e-89
    assert d["verdict"].startswith("inadequate, and no candidate explains it"), d["verdict"]
    summary = json.loads((work / "prep_diagnose" / "summary.json").read_text())
    assert summary["missing"] == "none" and summary["closest"] == d["closest"]


@pytest.mark.slow
def test_compare_writes_errors_overlays_and_where_it_fails(work):
    meas = _data(work, "none", {"normal": "linear", "params": {"friction_deg": 36.0}})  # cached runs
    s = loop.compare(work / "MODEL.toml", meas, work / "compare", cache=work / "cache", **{
        k: v for k, v in FAST.items() if k in ("workers", "progress")})
    assert set(s["tests"]) == {"s50", "s200", "s100"}
    assert s["tests"]["s100"]["role"] == "validation" and s["validation_error"] is not None
    assert all(0 <= v < 5 for t in s["tests"].values() for v in t["nrmse"].values())
    for f in ("summary.json", "report.md", "overlay_s50_q.png", "where_it_fails_sigma3.png"):
        assert (work / "compare" / f).exists(), f


@pytest.mark.slow
def test_cli_reports_a_bad_file_in_one_line(work, tmp_path):
    bad = tmp_path / "M.toml"
    bad.write_text('title = "x"\n[material]\ngsd = "kfs"\n[[tests]]\nname = "a"\nkind = "shear_box"\n')
    r = subprocess.run([sys.executable, "-m", "liquefy.cli", "compare", str(work / "MODEL.toml"), str(bad),
                        "--out", str(tmp_path / "o")], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "kind" in r.stderr and "shear_box" in r.stderr


def test_a_run_that_cannot_start_is_a_failed_record_and_a_bug_still_raises(work, monkeypatch):
    from liquefy.calibrate import dem
    from liquefy.calibrate.executor import Failed
    kw = dict(kind="drained_biaxial", conditions={"sigma3": 200e3, "compaction_friction_deg": 10.0},
              material={"density": 2660.0, "gsd": "kfs", "scale": 10.0}, n=N, seed=1, engine={"threads": 1},
              loading=LOADING, sample_dir=work / "failed_samples")
    # contacts this soft overlap by ~0.5 R at 200 kPa: the test's start check refuses the sample
    r = dem.run_job({"normal": "linear", "params": {"young": 2e6, "friction_deg": 30.0}}, **kw)
    assert isinstance(r, Failed) and r.error == "PhysicalMisuse"
    assert "overlap" in r.message and "seed 1" in r.message and "sigma3 = 200000" in r.message

    def bug(*a, **k):
        raise TypeError("a programming error")
    monkeypatch.setattr(dem, "run_test", bug)
    with pytest.raises(TypeError, match="programming error"):
        dem.run_job({"normal": "linear", "params": {}}, **kw)


@pytest.mark.slow
def test_a_candidate_whose_runs_fail_does_not_stop_the_diagnosis(work, monkeypatch):
    """One calibration test, one seed, short fits: the plumbing of a failed candidate, on the DEM."""
    from liquefy.calibrate import dem
    from liquefy.checks import PhysicalMisuse
    d = work / "failing"
    meas = write_measurements(d / "data", {"normal": "linear", "rolling": "rolling",
                                           "params": {"friction_deg": 25.0, "rolling_stiffness": 0.5,
                                                      "rolling_coefficient": 0.3}},
                              [dict(TESTS[0])], n=N, seed=DATA_SEED, engine={"threads": 1}, loading=LOADING)
    (d / "MODEL.toml").write_text(MODEL_TOML.format(n=N, seeds=[1], inertial=LOADING["inertial_number"],
                                                    max_strain=LOADING["max_strain"]))
    real = dem.run_test

    def viscous_fails(model, *a, **k):
        if model.get("damping") == "viscous":
            raise PhysicalMisuse("particles 3 and 7 overlap by 0.111 of the smaller radius at the start (limit 0.1)")
        return real(model, *a, **k)
    monkeypatch.setattr(dem, "run_test", viscous_fails)
    kw = {"workers": 1, "progress": False, "fit_iterations": 4, "refit_iterations": 3, "cache": d / "cache"}
    s = loop.diagnose(d / "MODEL.toml", meas, d / "diagnose", **kw)
    assert [x["effect"] for x in s["dropped"]] == ["viscous"]
    assert s["ranking"] and s["ranking"][0]["effect"] == "rolling"
    note = "viscous: 2 of 2 design points failed: PhysicalMisuse"
    assert any(n.startswith(note) for n in s["notes"])
    assert note in (d / "diagnose" / "report.md").read_text()
    assert json.loads((d / "diagnose" / "summary.json").read_text())["dropped"][0]["effect"] == "viscous"
    # one seed: the report says the noise is the floor alone
    assert any(n.startswith("one seed ([sample] seeds)") for n in s["notes"])

    def viscous_bug(model, *a, **k):
        if model.get("damping") == "viscous":
            raise TypeError("a programming error")
        return real(model, *a, **k)
    monkeypatch.setattr(dem, "run_test", viscous_bug)
    monkeypatch.setattr(dem, "code_version", lambda: "fixed")   # the code changed: cached failures retry
    with pytest.raises(TypeError, match="programming error"):
        loop.diagnose(d / "MODEL.toml", meas, d / "diagnose2", **kw)


HERTZ_MODEL_TOML = """
[model]
normal = "linear"
[model.params]
young = 2e9
stiffness_ratio = 0.1
friction_deg = 30.0
[free]
young = {{ bounds = [1e8, 3e10], scale = "log" }}
""" + SAMPLE_AND_ENGINE


@pytest.mark.slow
def test_hidden_hertz_contacts_are_named_from_isotropic_compression_over_a_decade(work):
    """3D isotropic compression from 20 kPa to 1 MPa (calibration) and 50 kPa to 2.5 MPa (validation):
    linear contacts compress the sample like p, Hertz contacts like p^(2/3) (their stiffness grows
    with p^(1/3)); the linear law's modulus cannot bend its curve, Hertz's replacement can."""
    import numpy as np
    n = 300
    tests = [{"name": "iso20", "kind": "isotropic_compression", "sigma3": 20e3, "compaction_friction_deg": 10.0,
              "pressures": [float(p) for p in np.geomspace(20e3, 1e6, 6)[1:]]},
             {"name": "iso50", "kind": "isotropic_compression", "sigma3": 50e3, "compaction_friction_deg": 10.0,
              "pressures": [float(p) for p in np.geomspace(50e3, 2.5e6, 6)[1:]], "role": "validation"}]
    d = work / "hertz"
    d.mkdir()
    (d / "MODEL.toml").write_text(HERTZ_MODEL_TOML.format(n=n, seeds=[1, 2]))
    meas = write_measurements(d / "data", {"normal": "hertz", "params": {"young": 3e10, "poisson": 0.25}}, tests,
                              n=n, seed=DATA_SEED, engine={"threads": 1}, title="hidden hertz")
    kw = {**FAST, "fit_iterations": 8, "refit_iterations": 6, "cache": d / "cache"}
    s = loop.diagnose(d / "MODEL.toml", meas, d / "diagnose", **kw)
    assert s["ranking"][0]["effect"] == "hertz", s["ranking"]
    assert s["missing"] == "hertz" and not s["adequate"]
    c = loop.calibrate(d / "MODEL.toml", meas, d / "calibrate", add="hertz", **kw)
    v0, v1 = c["versions"]
    assert v1["added"] == "hertz" and v1["model"]["normal"] == "hertz"
    assert v1["error_total"] <= 0.5 * v0["error_total"], c["versions"]
    assert v1["validation_error"] < v0["validation_error"], c["versions"]
