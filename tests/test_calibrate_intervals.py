"""liquefy.calibrate.fit.parameter_intervals: linearised confidence intervals of the fitted parameters, on a
model linear in the unit cube, where the exact answer is known: the intervals match the least-squares
covariance, cover the truth at their level over repeated noisy data, widen with a misfit, and say
when a parameter is not seen by the data or two of them trade off."""

import math

import numpy as np
import pytest
from scipy.stats import norm
from scipy.stats import t as student

from liquefy.calibrate.fit import TRADE_OFF_CORR, fit, from_unit, parameter_intervals, to_unit
from liquefy.calibrate.measurements import FreeParam

FREE = (FreeParam("a", 10.0, 50.0), FreeParam("b", 1e7, 1e9, "log"))
KEYS = tuple(f"t/f{i}" for i in range(12))
A = np.random.default_rng(7).normal(0.0, 4.0, (len(KEYS), 2))  # d feature / d u: a few noise units per tenth


def linear_model(A):
    """evaluate_many of the features A u(params) of the parameters FREE (in noise units)."""
    def ev(plist):
        return [dict(zip(KEYS, A @ to_unit(p, FREE))) for p in plist]
    return ev


def measured_at(u_true, noise, A=A):
    return dict(zip(KEYS, A @ u_true + noise))


def test_intervals_are_the_least_squares_covariance_mapped_through_the_scales():
    u_true = np.array([0.4, 0.55])
    meas = measured_at(u_true, 0.5 * np.random.default_rng(3).normal(0.0, 1.0, len(KEYS)))
    res = fit(linear_model(A), FREE, meas, dict.fromkeys(KEYS, 1.0), start={"a": 30.0, "b": 1e8})
    iv = parameter_intervals(res, level=0.9)
    assert res.error_total < len(KEYS) - 2  # residuals within the noise: no widening by the misfit
    assert iv["scale_factor"] == 1.0 and iv["dof"] == math.inf
    hw = norm.ppf(0.95) * np.sqrt(np.diag(np.linalg.inv(A.T @ A)))
    for k, q in enumerate(FREE):
        p = iv["parameters"][q.name]
        lo, hi = from_unit(res.u - hw, FREE)[q.name], from_unit(res.u + hw, FREE)[q.name]
        assert p["low"] == pytest.approx(lo, rel=1e-6) and p["high"] == pytest.approx(hi, rel=1e-6)
        assert p["share"] == pytest.approx(2 * hw[k], rel=1e-6) and p["pinned"] and not p["at_bound"]
    # the log-scale parameter's interval is multiplicative about its value
    b = iv["parameters"]["b"]
    assert b["value"] / b["low"] == pytest.approx(b["high"] / b["value"], rel=1e-6)
    assert iv["notes"] == [] and iv["trade_offs"] == []
    # a noise estimated from few seeds widens them by Student's t over the normal quantile
    few = parameter_intervals(res, level=0.9, noise_dof=3)
    assert few["parameters"]["a"]["share"] == pytest.approx(
        iv["parameters"]["a"]["share"] * student.ppf(0.95, 3) / norm.ppf(0.95), rel=1e-9)


def test_95_percent_intervals_cover_the_truth_95_percent_of_the_time():
    rng = np.random.default_rng(11)
    u_true = np.array([0.3, 0.6])
    truth = from_unit(u_true, FREE)
    hits = np.zeros(2)
    trials = 300
    for _ in range(trials):
        meas = measured_at(u_true, rng.normal(0.0, 1.0, len(KEYS)))
        res = fit(linear_model(A), FREE, meas, dict.fromkeys(KEYS, 1.0), start={"a": 30.0, "b": 1e8})
        iv = parameter_intervals(res)["parameters"]
        hits += [iv[q.name]["low"] <= truth[q.name] <= iv[q.name]["high"] for q in FREE]
    share = hits / trials
    # s = max(1, chi2 / dof) makes them a little conservative; half as wide would cover 68 %
    assert np.all(share > 0.92) and np.all(share < 0.995), share


def test_a_misfit_widens_the_intervals_by_its_own_size():
    u_true = np.array([0.4, 0.55])
    sig = dict.fromkeys(KEYS, 1.0)
    A10 = 10.0 * A  # narrow intervals, so that the widened ones stay inside the bounds
    clean = fit(linear_model(A10), FREE, measured_at(u_true, np.zeros(len(KEYS)), A10), sig,
                start={"a": 30.0, "b": 1e8})
    # a pattern the model cannot produce (orthogonal to both columns of A), 5 noise units per residual
    q, _ = np.linalg.qr(np.column_stack([A, np.random.default_rng(5).normal(size=len(KEYS))]))
    miss = 5.0 * math.sqrt(len(KEYS)) * q[:, 2]
    assert parameter_intervals(clean)["scale_factor"] == 1.0
    off = fit(linear_model(A10), FREE, measured_at(u_true, miss, A10), sig, start={"a": 30.0, "b": 1e8})
    w_clean = parameter_intervals(clean)["parameters"]["a"]["share"]
    iv = parameter_intervals(off)
    dof = len(KEYS) - 2
    assert iv["scale_factor"] == pytest.approx(math.sqrt(25.0 * len(KEYS) / dof), rel=1e-6)
    # the misfit's scale is estimated from the residuals' n - p degrees of freedom: Student's t for them
    assert iv["dof"] == dof
    assert iv["parameters"]["a"]["share"] == pytest.approx(
        iv["scale_factor"] * student.ppf(0.975, dof) / norm.ppf(0.975) * w_clean, rel=1e-6)
    assert iv["parameters"]["a"]["share"] < 1.0  # not cut at the bounds: the comparison means something


def test_a_parameter_the_data_do_not_see_is_not_pinned_and_two_that_trade_off_are_named():
    free3 = FREE + (FreeParam("c", 0.0, 1.0),)
    A3 = np.column_stack([A, np.zeros(len(KEYS))])  # no feature depends on c
    u_true = np.array([0.4, 0.55, 0.5])

    def ev(plist):
        return [dict(zip(KEYS, A3 @ to_unit(p, free3))) for p in plist]

    res = fit(ev, free3, dict(zip(KEYS, A3 @ u_true)), dict.fromkeys(KEYS, 1.0))
    iv = parameter_intervals(res)
    c = iv["parameters"]["c"]
    assert (c["low"], c["high"], c["share"], c["pinned"]) == (0.0, 1.0, 1.0, False)
    assert iv["parameters"]["a"]["pinned"] and iv["parameters"]["b"]["pinned"]
    assert any(n.startswith("c is not pinned") for n in iv["notes"])
    # features that see almost only a + b: the data fix the sum, not each one
    A2 = np.column_stack([A[:, 0], A[:, 0] + 0.02 * A[:, 1]])
    res = fit(linear_model(A2), FREE, measured_at(np.array([0.4, 0.55]), np.zeros(len(KEYS)), A2),
              dict.fromkeys(KEYS, 1.0), start={"a": 30.0, "b": 1e8})
    iv = parameter_intervals(res)
    assert [(t["a"], t["b"]) for t in iv["trade_offs"]] == [("a", "b")]
    assert iv["trade_offs"][0]["correlation"] < -TRADE_OFF_CORR
    assert any("trade off" in n for n in iv["notes"])
    with pytest.raises(ValueError, match=r"level = 1\.5"):
        parameter_intervals(res, level=1.5)
    with pytest.raises(ValueError, match=r"noise_dof = -1"):
        parameter_intervals(res, noise_dof=-1)


def test_a_noise_of_one_seed_no_free_parameter_and_too_few_residuals_are_said_not_refused():
    u_true = np.array([0.4, 0.55])
    meas = measured_at(u_true, np.zeros(len(KEYS)))
    res = fit(linear_model(A), FREE, meas, dict.fromkeys(KEYS, 1.0), start={"a": 30.0, "b": 1e8})
    one_seed = parameter_intervals(res, noise_dof=0)  # estimate_noise's dof for one seed
    assert one_seed["dof"] == math.inf and any("one seed" in n for n in one_seed["notes"])
    assert one_seed["parameters"]["a"]["share"] == pytest.approx(parameter_intervals(res)["parameters"]["a"]["share"])
    nothing = fit(linear_model(A), (), meas, dict.fromkeys(KEYS, 1.0), fixed={"a": 30.0, "b": 1e8})
    assert parameter_intervals(nothing)["parameters"] == {}
    two = KEYS[:2]
    short = fit(lambda plist: [{k: v for k, v in f.items() if k in two} for f in linear_model(A)(plist)], FREE,
                {k: meas[k] for k in two}, dict.fromkeys(two, 1.0), start={"a": 30.0, "b": 1e8})
    assert any("no degrees of freedom are left" in n for n in parameter_intervals(short)["notes"])
