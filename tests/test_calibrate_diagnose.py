"""liquefy.calibrate.diagnose on an analytic model (tests/calibrate_synthetic.py): a hidden effect is named
first and adding it cuts the error by half or more (calibration and validation); data from the
model itself give "none" and an adequate fit; parallel signatures get the identifiability warning."""

import numpy as np
import pytest

import calibrate_synthetic as S
from liquefy.calibrate.diagnose import Candidate, diagnose
from liquefy.calibrate.executor import Failed
from liquefy.calibrate.fit import fit
from liquefy.calibrate.noise import estimate_noise

START = {"friction_deg": 30.0, "young": 5e8}
CANDIDATES = ("rolling", "cohesion", "viscous", "hertz")


def candidates(names=CANDIDATES, label=lambda n: n):
    return [Candidate(label(n), S.EFFECT_PARAMS[n], S.Model((n,)), nested=n != "hertz") for n in names]


def base_fit(meas):
    """The noise of the model's seeds and the fit of the model without an effect to ``meas``."""
    nz = estimate_noise([S.seed_features(START, s) for s in S.MODEL_SEEDS], meas)
    return nz, fit(S.Model(), S.BASE_FREE, meas, nz.sigma, start=START)


def rolling_base():
    """Data with rolling resistance hidden (k_r = 0.6), and the base fit to them: (meas, nz, base)."""
    meas = S.data({"friction_deg": 25.0, "young": 1e9, "k_r": 0.6}, ("rolling",))
    return (meas, *base_fit(meas))


def run(truth, effects=(), data_seed=1001, names=CANDIDATES, label=lambda n: n):
    meas = S.data(truth, effects, data_seed)
    nz, base = base_fit(meas)
    return meas, nz, base, diagnose(base, meas, nz.sigma, candidates(names, label), noise_dof=nz.dof)


def validation_error(params, effects, truth, truth_effects, sigma_rel=S.REL):
    """error_total on the held-out tests, noise = the seed scatter scale (REL) of each feature."""
    meas = S.data(truth, truth_effects, 1002, S.VALIDATION)
    model = S.mean_features(params, effects, sigmas=S.VALIDATION)
    return sum(((model[k] - y) / (sigma_rel * abs(y))) ** 2 for k, y in meas.items())


@pytest.mark.parametrize("effect,params", [("rolling", {"k_r": 0.6}), ("cohesion", {"cohesion": 1.0}),
                                           ("viscous", {"eta_v": 0.6}), ("hertz", {})])
def test_hidden_effect_is_named_first_and_the_error_falls(effect, params):
    truth = {"friction_deg": 25.0, "young": 1e9, **params}
    meas, nz, base, d = run(truth, (effect,))
    assert d["adequate"] is False
    assert d["missing"] == effect and d["ranking"][0]["effect"] == effect
    top = d["ranking"][0]
    assert top["confirmed"] and top["delta_bic"] < -10 and top["p_value"] < 0.05
    assert top["achieved_error"] <= 0.5 * d["error_total"]           # calibration error falls >= 50 %
    assert top["adequate_after"] is True and top["cos"] > 0.3 and top["fixes"]
    # the linearised prediction ranks it first too, before any re-fit
    assert min(d["ranking"], key=lambda e: e["predicted_error"])["effect"] == effect
    before = validation_error(base.params, (), truth, (effect,))
    after = validation_error(top["fit_params"], (effect,), truth, (effect,))
    assert after < 0.5 * before                                        # the prediction improves too


def test_names_carry_no_meaning():
    """Relabel the candidates: the same evaluate_many wins whatever it is called."""
    truth = {"friction_deg": 25.0, "young": 1e9, "k_r": 0.6}
    _, _, _, d = run(truth, ("rolling",), label=lambda n: {"rolling": "effect_c", "cohesion": "effect_a",
                                                           "viscous": "effect_b", "hertz": "effect_d"}[n])
    assert d["missing"] == "effect_c"


@pytest.mark.parametrize("data_seed", range(2001, 2011))
def test_negative_control_data_from_the_model_itself(data_seed):
    rng = np.random.default_rng(data_seed)
    truth = {"friction_deg": float(rng.uniform(15, 45)), "young": float(10 ** rng.uniform(8.3, 9.5))}
    meas, nz, base, d = run(truth, (), data_seed)
    assert d["missing"] == "none"
    assert d["adequate"] is True and d["adequacy"]["p_value"] > 0.05
    assert base.params["friction_deg"] == pytest.approx(truth["friction_deg"], abs=2.0)
    assert set(d) >= {"adequate", "missing", "error_total", "ranking"}
    for e in d["ranking"]:
        assert set(e) >= {"effect", "params", "predicted_error", "achieved_error", "delta_bic", "fixes"}
        assert e["achieved_error"] is None     # adequate: no re-fit spent


def test_refit_when_adequate_still_finds_nothing():
    meas, nz, base, _ = run({"friction_deg": 35.0, "young": 2e9}, (), 2020)
    d = diagnose(base, meas, nz.sigma, candidates(), noise_dof=nz.dof, refit_when_adequate=True)
    assert d["missing"] == "none"
    assert all(e["delta_bic"] > 0 for e in d["ranking"] if e["confirmed"])


def test_parallel_signatures_get_the_identifiability_warning():
    truth = {"friction_deg": 25.0, "young": 1e9, "k_r": 0.6}
    _, _, _, d = run(truth, ("rolling",), names=("rolling", "rolling_twin", "viscous"))
    pairs = [set(w["effects"]) for w in d["identifiability"]]
    assert pairs == [{"rolling", "rolling_twin"}]
    assert d["identifiability"][0]["cos"] > 0.95
    assert "cannot tell" in d["identifiability"][0]["message"]
    assert any("not identifiable" in n for n in d["notes"])
    # distinct effects are not flagged
    _, _, _, d2 = run(truth, ("rolling",), names=("rolling", "cohesion", "viscous"))
    assert d2["identifiability"] == []


def _lab_shift(meas, feature, factors):
    """'Another lab': a pattern over the tests that none of the candidates produces."""
    out = dict(meas)
    for t, f in zip(S.SIGMAS, factors):
        out[f"{t}/{feature}"] *= f
    return out


def _diagnose(meas):
    nz, base = base_fit(meas)
    return diagnose(base, meas, nz.sigma, candidates(), noise_dof=nz.dof)


@pytest.mark.parametrize("data_seed", range(4001, 4011))
def test_a_shift_no_candidate_explains_is_not_evidence(data_seed):
    meas = _lab_shift(S.data({"friction_deg": 30.0, "young": 1e9}, (), data_seed), "dil_max", (0.9, 1.1, 0.9))
    d = _diagnose(meas)
    assert d["adequate"] is False                  # the data do differ from the model ...
    assert d["missing"] == "none"                  # ... but no candidate is the reason
    assert any("not evidence" in n for n in d["notes"])


@pytest.mark.parametrize("data_seed", range(4001, 4006))
def test_a_hidden_effect_behind_an_unexplained_shift_comes_closest_but_is_not_named(data_seed):
    """Cohesion hidden and a lab shift on top: the model with cohesion fits better but still not within
    the noise, which is also what a candidate that only takes up part of a shift looks like (the DEM
    negative control of tests/test_loop.py). So the loop says cohesion comes closest and names nothing."""
    truth = {"friction_deg": 25.0, "young": 1e9, "cohesion": 1.0}
    meas = _lab_shift(S.data(truth, ("cohesion",), data_seed), "eps_peak", (1.1, 0.9, 1.1))
    d = _diagnose(meas)
    assert d["missing"] == "none" and d["closest"] == "cohesion", d["verdict"]
    assert d["verdict"].startswith("inadequate, and no candidate explains it"), d["verdict"]
    assert "cohesion comes closest" in d["verdict"]
    assert any("still not consistent" in n for n in d["notes"])


def test_screening_of_all_candidates_goes_out_as_one_batch():
    meas, nz, base = rolling_base()
    cands = candidates()
    by_name = {c.name: c for c in cands}
    calls = []

    def batch(pairs):
        calls.append(len(pairs))
        return [by_name[n].evaluate_many([p])[0] for n, p in pairs]

    d1 = diagnose(base, meas, nz.sigma, cands, noise_dof=nz.dof, batch=batch)
    d2 = diagnose(base, meas, nz.sigma, cands, noise_dof=nz.dof)
    # one batch for the screening of every candidate, one for the starts of every re-fit
    assert len(calls) == 2 and calls[0] == sum(1 + len(S.EFFECT_PARAMS[n]) for n in CANDIDATES)
    confirmed = [e for e in d1["ranking"] if e["confirmed"]]
    assert calls[1] == sum(1 + (len(S.BASE_FREE) + e["n_params"] + 1) for e in confirmed)
    assert [e["effect"] for e in d1["ranking"]] == [e["effect"] for e in d2["ranking"]]
    assert d1["ranking"][0]["predicted_error"] == d2["ranking"][0]["predicted_error"]


def _failing(model, when, message):
    def ev(plist):
        out = model(plist)
        return [Failed("PhysicalMisuse", message) if when(p) else f for p, f in zip(plist, out)]
    return ev


def test_a_candidate_whose_runs_fail_is_dropped_with_a_note_and_the_rest_is_ranked():
    meas, nz, base = rolling_base()
    cands = candidates()
    cands[1] = Candidate("cohesion", S.EFFECT_PARAMS["cohesion"],      # every cohesion run fails
                         _failing(S.Model(("cohesion",)), lambda p: True, "start overlap 0.111 R > 0.1 R"))
    d = diagnose(base, meas, nz.sigma, cands, noise_dof=nz.dof)
    assert d["missing"] == "rolling"
    assert [x["effect"] for x in d["dropped"]] == ["cohesion"] and "start overlap" in d["dropped"][0]["reason"]
    assert "cohesion" not in [e["effect"] for e in d["ranking"]]
    assert any(n.startswith("cohesion: 2 of 2 design points failed") for n in d["notes"])


def test_a_failed_sensitivity_step_drops_that_direction_only():
    meas, nz, base = rolling_base()
    on = 0.5 * (S.EFFECT_PARAMS["rolling"][0].low + S.EFFECT_PARAMS["rolling"][0].high)
    cands = candidates()
    # the rolling sensitivity step (k_r above its on value) fails; its re-fit stays below it
    cands[0] = Candidate("rolling", S.EFFECT_PARAMS["rolling"],
                         _failing(S.Model(("rolling",)), lambda p: p["k_r"] > on + 1e-9, "did not consolidate"))
    d = diagnose(base, meas, nz.sigma, cands, noise_dof=nz.dof)
    assert any(n.startswith("rolling: 1 of 2 design points failed") for n in d["notes"])
    assert d["dropped"] == []
    top = {e["effect"]: e for e in d["ranking"]}["rolling"]
    assert top["confirmed"] and top["achieved_error"] < d["error_total"]
