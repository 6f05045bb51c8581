"""The time-step rule in the cache keys of the loop (samples, runs) and of studies (issue 12).

A result cached before the rule was an option was made with the bound rule and keyed without a rule:
a key names the rule unless it is that one, so an old cache is found when, and only when, the bound
rule is asked for, and a run under the per-axis rule (the default) never reuses it: a key made
without a rule names the rule in force, never "the default". A drained test's
key also names its lateral servo, whose feed-forward changed its results at either rule: no drained
result cached before is reused.
"""
import json
import types

import pytest

from liquefy.calibrate import dem
from liquefy.calibrate.executor import job_key
from liquefy.calibrate.loop import Loop
from liquefy import ContactModel, io
from liquefy.sample import prepare_sample
from liquefy.simulation import Simulation, using_timestep_rule
from liquefy.calibrate.measurements import Material, MeasurementError
from liquefy.study import runs

CONDITIONS = {"sigma3": 1e5, "compaction_friction_deg": 10.0}


def test_sample_keys_name_the_rule_unless_it_is_the_old_one():
    default = dem.sample_inputs({}, "drained_biaxial", CONDITIONS, 100, 1, 0.2)
    per_axis = dem.sample_inputs({}, "drained_biaxial", CONDITIONS, 100, 1, 0.2, "per_axis")
    bound = dem.sample_inputs({}, "drained_biaxial", CONDITIONS, 100, 1, 0.2, "bound")
    assert Simulation.default_timestep_rule == "per_axis" and default == per_axis
    assert per_axis["timestep_rule"] == "per_axis"
    assert "timestep_rule" not in bound   # the rule of every sample cached before the option
    assert {k: v for k, v in per_axis.items() if k != "timestep_rule"} == bound
    with using_timestep_rule("bound"):   # a key made without a rule names the rule in force
        assert dem.sample_inputs({}, "drained_biaxial", CONDITIONS, 100, 1, 0.2) == bound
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
    return job_key({"fn": "liquefy.calibrate.dem.run_job", "inputs": kw})


@pytest.mark.parametrize("kind, conditions", [("cyclic_biaxial", CYCLIC), ("drained_biaxial", CONDITIONS)])
def test_a_loop_run_is_keyed_by_its_rule_and_runs_under_it(kind, conditions):
    engine = {"damping": 0.2, "threads": 1}
    model = {"normal": "linear", "params": {"friction_deg": 30.0}}
    lp = _loop(engine, kind, conditions)
    before = _key_before(lp, model, engine)
    new, = _loop({**engine, "timestep_rule": "per_axis"}, kind, conditions).jobs(model, lp.measurements.tests)
    assert new.kwargs["engine"]["timestep_rule"] == "per_axis" and new.key != before
    default, = lp.jobs(model, lp.measurements.tests)   # the default rule, per_axis: keyed by its name
    assert default.kwargs["engine"]["timestep_rule"] == "per_axis" and default.key == new.key
    old, = _loop({**engine, "timestep_rule": "bound"}, kind, conditions).jobs(model, lp.measurements.tests)
    assert old.kwargs["engine"]["timestep_rule"] == "bound"
    # an old cache serves the bound rule, except a drained test's, whose servo is new
    assert (old.key == before) == (kind == "cyclic_biaxial")


def test_the_loop_reads_the_rule_from_model_toml(tmp_path):
    from liquefy.calibrate.measurements import read_model
    p = tmp_path / "MODEL.toml"
    p.write_text('[model]\nnormal = "linear"\n[engine]\ntimestep_rule = "bound"\n')
    assert read_model(p).engine["timestep_rule"] == "bound"
    p.write_text('[model]\nnormal = "linear"\n[engine]\ntimestep_rule = "small"\n')
    with pytest.raises(MeasurementError, match="timestep_rule.*small"):
        read_model(p)


@pytest.mark.slow
def test_a_sample_cache_is_served_only_under_the_rule_it_was_prepared_under(tmp_path):
    """prepare_sample's cache (a .npz the caller names) and its limits cache record their rule
    (the sample's inputs; VoidRatioLimits.extra): under another rule the limits are made anew, a
    named sample is refused naming the rule, liquefy's own (own_cache) is made anew."""
    kw = dict(seed=1, cache=tmp_path / "s.npz", limits_cache=tmp_path / "lim.json", ID0=0.5, friction_start_deg=60.0, settle=False)
    model = ContactModel(params={"friction_deg": 30.0})
    with using_timestep_rule("bound"):
        _, info = prepare_sample(2, 60, 1e5, model, **kw)
    assert not info.loaded_from_cache and io.load_state(kw["cache"]).timestep_rule == "bound"
    msgs = []
    with pytest.raises(ValueError, match=r"timestep_rule \('bound' -> 'per_axis'\)"):   # the default rule
        prepare_sample(2, 60, 1e5, model, log=msgs.append, **kw)
    _, info = prepare_sample(2, 60, 1e5, model, log=msgs.append, own_cache=True, **kw)
    assert not info.loaded_from_cache and io.load_state(kw["cache"]).timestep_rule == "per_axis"
    assert any("'bound' time-step rule" in m for m in msgs if m.startswith("limits")), msgs
    assert any("timestep_rule ('bound' -> 'per_axis')" in m and "preparing anew" in m
               for m in msgs if m.startswith("the sample")), msgs
    _, info = prepare_sample(2, 60, 1e5, model, **kw)
    assert info.loaded_from_cache


@pytest.mark.slow
def test_a_run_config_takes_its_engine_rule(tmp_path):
    """`liquefy run` / `liquefy study` configs name the rule in [engine] timestep_rule (absent: the default)."""
    from liquefy import config
    cfg = {"test": {"kind": "isotropic_compression"}, "sample": {"dim": 2, "n": 40, "seed": 1},
           "engine": {"timestep_rule": "bound", "threads": 1}, "loading": {"target": 1e5}}
    config.run(cfg, tmp_path / "bound")
    assert io.load_state(tmp_path / "bound" / "final_state.npz").timestep_rule == "bound"
    config.run({**cfg, "engine": {"threads": 1}}, tmp_path / "default")
    assert io.load_state(tmp_path / "default" / "final_state.npz").timestep_rule == "per_axis"
    with pytest.raises(ValueError, match="timestep_rule.*small"):
        config.run({**cfg, "engine": {"timestep_rule": "small"}}, tmp_path / "bad")


@pytest.mark.slow
def test_the_bench_packing_is_cached_per_rule(tmp_path, monkeypatch):
    """`liquefy bench` builds and steps its packing under the rule in force; a packing cached under
    another rule is not reused (a warm cache and a fresh machine bench the same step)."""
    from liquefy import bench

    monkeypatch.setenv("LIQUEFY_CACHE", str(tmp_path))
    sims = {}
    for rule in ("per_axis", "bound"):
        with using_timestep_rule(rule):
            sims[rule] = bench.dense_packing(2, 60, 1)
            assert sims[rule].timestep_rule == rule
            assert bench.dense_packing(2, 60, 1).dt == sims[rule].dt  # the second call loads the cache
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == [
        f"packing_v{bench.CACHE_VERSION}_2d_60_1.npz", f"packing_v{bench.CACHE_VERSION}_2d_60_1_per_axis.npz"]
    assert sims["per_axis"].dt > 1.5 * sims["bound"].dt


def test_liquefy_bench_rule_option_times_that_rule(tmp_path, monkeypatch, capsys):
    """`liquefy bench --rule bound` times the bound step on its own cached packing, and says so."""
    from liquefy import bench
    from liquefy.cli import main

    monkeypatch.setenv("LIQUEFY_CACHE", str(tmp_path))
    out = {}
    for rule in ("bound", "per_axis"):
        assert main(["bench", "--dim", "2", "-n", "60", "--steps", "20", "--warmup", "5", "--rule", rule]) == 0
        out[rule] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert out[rule]["timestep_rule"] == rule
    assert out["per_axis"]["dt"] > 1.5 * out["bound"]["dt"]
    assert (tmp_path / f"packing_v{bench.CACHE_VERSION}_2d_60_1.npz").exists()
    assert main(["bench", "--rule", "small"]) == 2
    assert "--rule" in capsys.readouterr().err


def test_a_run_with_a_dashpot_has_its_own_key_and_the_others_keep_theirs():
    """The time step counts the viscous dashpot (liquefy.simulation.damped_step_factor): a loop run with one
    ran at a longer step before, so its key names the damped step; a run without one ran at the same step
    before and after, so its key is what it was (its cache stays found)."""
    from liquefy.simulation import damped_step_inputs

    engine = {"damping": 0.2, "threads": 1}
    lp = _loop(engine, "cyclic_biaxial", CYCLIC)
    plain = {"normal": "linear", "params": {"friction_deg": 30.0}}
    viscous = {"normal": "linear", "damping": "viscous", "params": {"friction_deg": 30.0, "restitution": 0.3}}
    assert damped_step_inputs(plain) == {} and damped_step_inputs(viscous) == {"damped_step": True}
    (p,), (v,) = lp.jobs(plain, lp.measurements.tests), lp.jobs(viscous, lp.measurements.tests)
    assert "damped_step" not in p.inputs["engine"] and v.inputs["engine"]["damped_step"] is True
    assert "damped_step" not in v.kwargs["engine"]      # a key's input only: the run takes its step itself
