"""The time-step rule in the cache keys of the loop (samples, runs) and of studies (issue 12).

A result cached before the rule was an option was made with the bound rule and keyed without a rule:
a key names the rule unless it is that one, so an old cache is found when, and only when, the bound
rule (the default) is asked for, and a run under the per-axis rule never reuses it. A drained test's
key also names its lateral servo, whose feed-forward changed its results at either rule: no drained
result cached before is reused.
"""
import types

import pytest

from calibrate import dem
from calibrate.executor import job_key
from calibrate.loop import Loop
from calibrate.measurements import Material, MeasurementError
from study import runs

CONDITIONS = {"sigma3": 1e5, "compaction_friction_deg": 10.0}


def test_sample_keys_name_the_rule_unless_it_is_the_old_one():
    default = dem.sample_inputs({}, "drained_biaxial", CONDITIONS, 100, 1, 0.2)
    per_axis = dem.sample_inputs({}, "drained_biaxial", CONDITIONS, 100, 1, 0.2, "per_axis")
    assert per_axis["timestep_rule"] == "per_axis"
    assert "timestep_rule" not in default   # the bound rule, the default
    assert {k: v for k, v in per_axis.items() if k != "timestep_rule"} == default
    cfg = {"test": {"kind": "drained_biaxial"}, "sample": {"n": 60}, "loading": {"sigma3": 1e5}}
    assert runs.sample_plan("drained_biaxial", cfg, {}, "per_axis")["timestep_rule"] == "per_axis"
    plan = runs.sample_plan("drained_biaxial", cfg, {}, "bound")
    assert "timestep_rule" not in plan and runs.plan_rule(plan) == "bound"


CYCLIC = {"p0": 30e3, "q_amp": 10e3, "mode": "stress", "compaction_friction_deg": 10.0}


def _loop(engine: dict, kind="drained_biaxial", conditions=CONDITIONS) -> Loop:
    spec = types.SimpleNamespace(sample={"n": 100, "seeds": (1,)}, engine=engine,
                                 loading={"inertial_number": 3e-3, "max_strain": 0.05})
    test = types.SimpleNamespace(name="t", kind=kind, conditions=conditions, curve={"axial_strain": [0.0, 0.05]})
    meas = types.SimpleNamespace(material=Material(), tests=(test,))
    return Loop(meas, spec, None, None, None)


def _key_before(lp: Loop, model: dict, engine: dict) -> str:
    """The key a run had before the rule was an option: the spec's engine as it stood."""
    test = lp.measurements.tests[0]
    kw = {"model": model, "kind": test.kind, "conditions": dict(test.conditions),
          "material": lp._material(), "n": 100, "seed": 1, "engine": engine, "loading": lp._loading(test)}
    return job_key({"fn": "calibrate.dem.run_job", "inputs": kw})


@pytest.mark.parametrize("kind, conditions", [("cyclic_biaxial", CYCLIC), ("drained_biaxial", CONDITIONS)])
def test_a_loop_run_is_keyed_by_its_rule_and_runs_under_it(kind, conditions):
    engine = {"damping": 0.2, "threads": 1}
    model = {"normal": "linear", "params": {"friction_deg": 30.0}}
    lp = _loop(engine, kind, conditions)
    before = _key_before(lp, model, engine)
    new, = _loop({**engine, "timestep_rule": "per_axis"}, kind, conditions).jobs(model, lp.measurements.tests)
    assert new.kwargs["engine"]["timestep_rule"] == "per_axis" and new.key != before
    old, = lp.jobs(model, lp.measurements.tests)   # the default rule
    assert old.kwargs["engine"]["timestep_rule"] == "bound"
    # an old cache serves the bound rule, except a drained test's, whose servo is new
    assert (old.key == before) == (kind == "cyclic_biaxial")


def test_the_loop_reads_the_rule_from_model_toml(tmp_path):
    from calibrate.measurements import read_model
    p = tmp_path / "MODEL.toml"
    p.write_text('[model]\nnormal = "linear"\n[engine]\ntimestep_rule = "bound"\n')
    assert read_model(p).engine["timestep_rule"] == "bound"
    p.write_text('[model]\nnormal = "linear"\n[engine]\ntimestep_rule = "small"\n')
    with pytest.raises(MeasurementError, match="timestep_rule.*small"):
        read_model(p)
