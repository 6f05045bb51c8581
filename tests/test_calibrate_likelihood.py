"""liquefy.calibrate.likelihood and the statistics built on it, on analytic stand-ins with DEM-like
noise (tests/calibrate_synthetic.py, `DEMLike`: 46 keys, curve points correlated 0.9, a packing mode
shared by every key, half the noise redrawn for every parameter set): the shrinkage is sklearn's, the
likelihood is the multivariate t with its log det, the gate holds its size and sees a missing
effect, the intervals cover the truth, and the diagnosis says one of its four verdicts."""
import math

import numpy as np
import pytest
from scipy import stats
from sklearn.covariance import ledoit_wolf as sk_ledoit_wolf

import calibrate_synthetic as CS
from liquefy.calibrate.diagnose import Candidate, describe_residual, diagnose, holm, screen_out
from liquefy.calibrate.fit import FitResult, fit, from_unit, local_jacobian, parameter_intervals, to_unit
from liquefy.calibrate.likelihood import gate, ledoit_wolf, seeds_to_decide, synthetic_likelihood
from liquefy.calibrate.noise import adequacy, estimate_noise

TRUTH = {"friction_deg": 30.0}
FREE = (CS.FRICTION,)
S = 6


def test_two_seeds_are_refused_by_the_gate():
    """Two centred seeds are opposite vectors: Ledoit-Wolf's shrinkage is exactly 0 and C is one
    direction plus the floor, so the gate refuses them (the loop then uses the chi-square/F test)."""
    rng = np.random.default_rng(4)
    keys = [f"t/f{i}" for i in range(20)]
    seeds = [dict(zip(keys, 10 + rng.standard_normal(20))) for _ in range(2)]
    sl = synthetic_likelihood(seeds, dict(zip(keys, 10 + rng.standard_normal(20))))
    assert sl.shrinkage == 0.0
    with pytest.raises(ValueError, match="at least 3 seeds"):
        gate(sl)


def test_ledoit_wolf_is_sklearns_and_batches():
    rng = np.random.default_rng(0)
    X = rng.standard_normal((3, 5, 46))
    cov, a = ledoit_wolf(X)
    for b in range(3):
        c2, a2 = sk_ledoit_wolf(X[b], assume_centered=True)
        assert np.allclose(cov[b], c2) and a[b] == pytest.approx(a2)


def test_loglik_is_the_multivariate_t_and_a_wider_scatter_pays_its_log_det():
    rng = np.random.default_rng(1)
    keys = [f"t/f{i}" for i in range(10)]
    seeds = [dict(zip(keys, 100 + rng.standard_normal(10))) for _ in range(5)]
    meas = dict(zip(keys, 100 + rng.standard_normal(10)))
    sl = synthetic_likelihood(seeds, meas)
    assert sl.nu == 4 and sl.cov.shape == (10, 10)
    ref = stats.multivariate_t(loc=np.zeros(10), shape=sl.cov, df=4).logpdf(sl.residual)
    assert sl.loglik() == pytest.approx(ref, rel=1e-10)
    # the same mean with three times the scatter: a lower likelihood for the same data near the mean
    wide = [{k: sl.mean[i] + 3 * (f[k] - sl.mean[i]) for i, k in enumerate(keys)} for f in seeds]
    near = dict(zip(keys, sl.mean))
    assert synthetic_likelihood(wide, near).loglik() < synthetic_likelihood(seeds, near).loglik()
    # measurement noise replaces the specimen part of the covariance and adds its own
    m = synthetic_likelihood(seeds, meas, {keys[0]: 5.0})
    assert m.cov[0, 0] == pytest.approx(sl.sigma[0, 0] / 5 + 25.0)
    assert m.cov[0, 1] == pytest.approx(sl.sigma[0, 1] / 5)


def _one_fit(model, t, k_r=0.0, n_seeds=S):
    base = 7_000_000 + 1000 * t
    fit_seeds, fresh = range(base, base + n_seeds), range(base + n_seeds, base + 2 * n_seeds)
    effects = ("rolling",) if k_r else ()
    meas = model.data({**TRUTH, "k_r": k_r}, base + 999, effects)
    start = from_unit(to_unit(TRUTH, FREE) + 0.1, FREE)
    nz = estimate_noise(model.per_seed(start, fit_seeds), meas)
    sig = np.array([nz.sigma[k] for k in meas])
    res = fit(model.evaluate_many(fit_seeds), FREE, meas, nz.sigma, start=start,
              noise={k: nz.seed[k] ** 2 / n_seeds / nz.sigma[k] ** 2 for k in meas})
    sl = synthetic_likelihood(model.per_seed(res.params, fresh), meas)
    g = gate(sl, jacobian=res.jacobian * sig[:, None], weights=1 / sig, n_draws=199, seed=t,
             fit_seed_features=model.per_seed(res.params, fit_seeds))
    return meas, nz, res, sl, g, sig


def test_the_gate_holds_its_size_where_the_old_test_does_not():
    """Three seeds: the chi-square/F test on the pooled diagonal noise calls the right model
    inadequate far more often than its nominal 5 % on this noise (docs/loop_error_rates.md)."""
    model = CS.DEMLike()
    new = old = 0
    trials = 60
    for t in range(trials):
        _, nz, res, _, g, _ = _one_fit(model, t, n_seeds=3)
        new += not g["adequate"]
        old += not adequacy(res.residual, 1, noise_dof=nz.dof)["adequate"]
        assert g["test"] == "simulated" and 0 < g["p_value"] <= 1
    # binomial(60, 0.05) reaches 8 with probability < 2 %
    assert new <= 7, (new, old)


def test_the_gate_sees_a_missing_effect():
    model = CS.DEMLike()
    hits = sum(not _one_fit(model, t, k_r=0.4)[4]["adequate"] for t in range(12))
    assert hits >= 10


def test_intervals_cover_the_truth_under_correlated_noise():
    model = CS.DEMLike()
    cov = 0
    trials = 40
    for t in range(trials):
        _, _, res, sl, _, sig = _one_fit(model, 100 + t)
        iv = parameter_intervals(res, noise_dof=S - 1, covariance=sl.cov_full / np.outer(sig, sig))
        q = iv["parameters"]["friction_deg"]
        cov += q["low"] <= TRUTH["friction_deg"] <= q["high"]
        assert iv["jacobian"] == "regression"
    # nominal 95 %: binomial(40, 0.95) falls below 33 with probability < 1 %
    assert cov >= 33, cov


def test_a_fit_that_stopped_at_its_start_is_never_pinned():
    J = np.full((5, 1), 50.0)           # a steep Jacobian: the interval alone would call it pinned
    res = FitResult({"friction_deg": 30.0}, FREE, np.array([0.4]), np.zeros(5), tuple("abcde"), 0.0, J, {},
                    history=[0.0])
    iv = parameter_intervals(res)
    assert iv["stopped_at_start"] and not iv["parameters"]["friction_deg"]["pinned"]
    assert any("stopped at its start" in n for n in iv["notes"])
    moved = parameter_intervals(FitResult(**{**res.__dict__, "history": [3.0, 0.0]}))
    assert moved["parameters"]["friction_deg"]["pinned"]


def test_local_jacobian_is_the_slope_of_the_cached_points_and_needs_them_to_span():
    A = np.array([[1.0, 2.0], [3.0, -1.0], [0.5, 0.5]])
    u0 = np.array([0.5, 0.5])
    pts = [(u0 + d, A @ d) for d in ([0.15, 0], [0, 0.15], [-0.1, 0.1], [0.2, 0.2])]
    assert np.allclose(local_jacobian(pts, u0, np.zeros(3)), A)
    assert local_jacobian(pts[:1], u0, np.zeros(3)) is None                       # one direction only
    assert local_jacobian([(u0 + [0.9, 0], A @ [0.9, 0])] * 2, u0, np.zeros(3)) is None  # too far


def test_holm_and_the_screening_rule():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5]
    v = np.full(46, 0.1)
    rng = np.random.default_rng(2)
    assert screen_out(math.sqrt(2 * 0.1) * rng.standard_normal(46), np.zeros((46, 1)), v)   # noise only
    assert not screen_out(np.full(46, 1.0), np.zeros((46, 1)), v)                            # it acts
    assert not screen_out(np.zeros(46), np.full((46, 1), 1.0), v)          # off at its on point, acts when moved
    assert screen_out(np.zeros(3), np.zeros((3, 2)), 0.0)
    assert not screen_out(np.array([1e-9, 0, 0]), np.zeros((3, 0)), 0.0)


def test_seeds_to_decide_grows_as_the_misfit_shrinks():
    model = CS.DEMLike()

    def needed(k_r):
        _, _, res, sl, _, sig = _one_fit(model, 5, k_r=k_r, n_seeds=3)
        return seeds_to_decide(sl, jacobian=res.jacobian * sig[:, None], weights=1 / sig, n_draws=200)
    big, small = needed(0.2), needed(0.05)
    assert big is not None and 3 < big <= 8                 # a clear misfit: a few more seeds decide it
    assert small is None or small > big                     # a small one needs more, or more seeds cannot


# --- the diagnosis with evidence on fresh seeds ----------------------------------------------------
EFFECT = {"rolling": (CS.ROLLING,), "decoy": (CS.DECOY,)}


def _diagnosis(truth, effects, t, shift=None):
    model = CS.DEMLike()
    base = 9_000_000 + 1000 * t
    fit_seeds, fresh = list(range(base, base + S)), list(range(base + S, base + 2 * S))
    meas = model.data(truth, base + 999, effects)
    if shift:      # stiffer at the low pressure, softer at the high one: no candidate's signature
        meas = {k: v * (shift if k == "s50/e50" else 1 / shift if k == "s200/e50" else 1.0) for k, v in meas.items()}
    start = from_unit(to_unit(TRUTH, FREE) + 0.1, FREE)
    nz = estimate_noise(model.per_seed(start, fit_seeds), meas)
    v = {k: nz.seed[k] ** 2 / S / nz.sigma[k] ** 2 for k in meas}
    res = fit(model.evaluate_many(fit_seeds), FREE, meas, nz.sigma, start=start, noise=v)
    cands = [Candidate(n, EFFECT[n], model.evaluate_many(fit_seeds, (n,))) for n in EFFECT]

    def per_seed(pairs, is_fresh):
        seeds = fresh if is_fresh else fit_seeds
        return [model.per_seed(p, seeds, () if name is None else (name,)) for name, p in pairs]
    return diagnose(res, meas, nz.sigma, cands, noise=v, per_seed=per_seed, n_draws=299)


def test_a_hidden_effect_is_named_on_fresh_seeds_beside_a_decoy():
    d = _diagnosis({**TRUTH, "k_r": 0.5}, ("rolling",), 1)
    assert d["missing"] == "rolling" and d["verdict"].startswith("missing: rolling"), d["verdict"]
    top = d["ranking"][0]
    assert top["confirmed"] and top["p_holm"] < 0.05 and "d2_after" in top
    assert all(e["confirmed"] for e in d["ranking"])            # every candidate re-fitted


def test_data_from_the_model_itself_are_adequate():
    d = _diagnosis(TRUTH, (), 2)
    assert d["verdict"] in ("adequate",) or d["verdict"].startswith("these data cannot decide"), d["verdict"]
    assert d["missing"] == "none"


def test_a_shift_outside_the_candidates_names_nothing_and_says_where_it_sits():
    d = _diagnosis(TRUTH, (), 3, shift=1.25)
    assert d["missing"] == "none" and not d["adequate"]
    assert d["verdict"].startswith("inadequate, and no candidate explains it: largest in e50"), d["verdict"]
    assert "missing: none" not in d["verdict"]


def test_describe_residual_names_the_largest_share_with_its_sign():
    keys = ["a/q_peak", "a/q@0", "a/q@1", "b/q_peak"]
    txt = describe_residual(keys, [0.1, -3.0, -2.0, 0.2])
    assert txt.startswith("largest in q (curve): model below the data, 100 %") and "by test: a 100 %" in txt
    mixed = describe_residual(["a/e50", "b/e50"], [2.0, -1.5])
    assert mixed.startswith("largest in e50: model above the data in a, below the data in b, 100 %")


def test_the_gate_and_the_likelihood_do_not_depend_on_the_units():
    """Stresses in Pa (variances ~1e10) beside strains (~1e-8) put C's eigenvalues 18 orders apart:
    the same data in other units must give the same d2, log-likelihood (up to the Jacobian of the
    units) and gate p-value, bit for bit up to rounding."""
    rng = np.random.default_rng(11)
    K, n_seeds = 24, 4
    keys = [f"t/q@{i}%" for i in range(K // 2)] + [f"t/volumetric_strain@{i}%" for i in range(K // 2)]
    mode = rng.standard_normal(K)
    draw = lambda: 1.0 + 0.1 * (rng.standard_normal() * mode + rng.standard_normal(K))  # noqa: E731
    seeds, meas = [draw() for _ in range(n_seeds)], draw() + 0.05
    own = [draw() for _ in range(n_seeds)]

    def run(units):
        as_dict = lambda v: dict(zip(keys, v * units))  # noqa: E731
        sl = synthetic_likelihood([as_dict(v) for v in seeds], as_dict(meas))
        g = gate(sl, n_draws=199, seed=3, fit_seed_features=[as_dict(v) for v in own])
        return sl, g
    ones = np.ones(K)
    raw = np.r_[np.full(K // 2, 2e5), np.full(K // 2, 1e-4)]    # q in Pa, strains as fractions
    sl1, g1 = run(ones)
    sl2, g2 = run(raw)
    assert sl2.mahalanobis() == pytest.approx(sl1.mahalanobis(), rel=1e-8)
    assert sl2.loglik() == pytest.approx(sl1.loglik() - np.sum(np.log(raw)), rel=1e-8)
    assert g2["p_value"] == g1["p_value"] and g2["null_mean"] == pytest.approx(g1["null_mean"], rel=1e-6)


def test_an_undecided_gate_looks_again_on_more_fresh_seeds():
    """Sequential seeds: with 3 seeds (fewer than the gate's size needs) the first look cannot decide,
    so diagnose runs the gate again on the fresh seeds `second_look` names, judges every candidate on
    them, and says so; a decided gate, or a cap at the seeds it has, takes no second look."""
    from liquefy.calibrate.diagnose import second_look
    from liquefy.calibrate.likelihood import MIN_GATE_SEEDS
    model, n0, t = CS.DEMLike(), 3, 4
    base = 9_500_000 + 1000 * t
    fit_seeds = list(range(base, base + n0))
    n_fresh = [n0]
    meas = model.data({**TRUTH, "k_r": 0.5}, base + 999, ("rolling",))
    start = from_unit(to_unit(TRUTH, FREE) + 0.1, FREE)
    nz = estimate_noise(model.per_seed(start, fit_seeds), meas)
    v = {k: nz.seed[k] ** 2 / n0 / nz.sigma[k] ** 2 for k in meas}
    res = fit(model.evaluate_many(fit_seeds), FREE, meas, nz.sigma, start=start, noise=v)
    cands = [Candidate(n, EFFECT[n], model.evaluate_many(fit_seeds, (n,))) for n in EFFECT]
    looked = []

    def per_seed(pairs, is_fresh):
        seeds = list(range(base + n0, base + n0 + n_fresh[0])) if is_fresh else fit_seeds
        return [model.per_seed(p, seeds, () if name is None else (name,)) for name, p in pairs]

    def extend(n):
        looked.append(n)
        n_fresh[0] = n
    d = diagnose(res, meas, nz.sigma, cands, noise=v, per_seed=per_seed, n_draws=299, extend_fresh=extend)
    assert len(looked) == 1 and MIN_GATE_SEEDS <= looked[0] <= 16, looked
    assert d["adequacy"]["first_look"]["n_seeds"] == n0 and d["adequacy"]["n_seeds"] == looked[0]
    assert any(f"looked again on {looked[0]}" in n for n in d["notes"]), d["notes"]
    assert d["missing"] == "rolling", d["verdict"]
    assert all(e.get("d2_after") is not None for e in d["ranking"] if e["confirmed"])
    # no second look for a decided gate, nor when the cap is the seeds it has
    assert second_look({**d["adequacy"], "weak": False}, d["likelihood"], None, None) is None
    assert second_look({"weak": True, "n_seeds": 16}, d["likelihood"], None, None, max_seeds=16) is None


def test_adequate_needs_a_gate_that_could_have_seen_a_gross_error():
    """gross_error_power: on the stand-in's 3 % scatter the gate sees a 25 % error on every feature
    for sure; with every seed's features scattered as widely as the data themselves it cannot, and
    the verdict is then "these data cannot decide", never "adequate"."""
    from liquefy.calibrate.diagnose import _verdict
    from liquefy.calibrate.likelihood import MIN_POWER, gross_error_power, with_power
    model = CS.DEMLike()
    meas, nz, res, sl, g, sig = _one_fit(model, 8)
    J = res.jacobian * sig[:, None]
    assert gross_error_power(sl, jacobian=J, weights=1 / sig) > 0.95
    # the same fit's seeds, each feature scattered by its own size (a collapse on some seeds, not others)
    rng = np.random.default_rng(5)
    wild = [{k: v * (1 + rng.standard_normal()) for k, v in f.items()}
            for f in model.per_seed(res.params, range(7_100_000, 7_100_000 + S))]
    wide = synthetic_likelihood(wild, meas)
    power = gross_error_power(wide, jacobian=J, weights=1 / sig)
    assert power < MIN_POWER
    passed = {"adequate": True, "p_value": 0.6, "alpha": 0.05, "test": "simulated", "note": "p = 0.6"}
    adeq = with_power(passed, wide, jacobian=J, weights=1 / sig)
    assert adeq["gross_error_power"] == power
    v = _verdict(adeq, "none", [], res.residual, list(meas), None)
    assert v.startswith("these data cannot decide: the model's scatter between packings is so large"), v
    assert adeq["verdict"] == v and "too large for a pass to say much" in adeq["note"]
    sure = with_power(passed, sl, jacobian=J, weights=1 / sig)
    assert _verdict(sure, "none", [], res.residual, list(meas), None) == "adequate" == sure["verdict"]
    # a failed gate is "inadequate" whatever its power; compare's gate (nothing fitted) has a power too
    assert with_power({**passed, "adequate": False}, wide)["verdict"] == "inadequate"
    assert gross_error_power(wide, refit=False) < MIN_POWER < gross_error_power(sl, refit=False)
