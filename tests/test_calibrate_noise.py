"""liquefy.calibrate.noise: seed-scatter noise with its floor, measurement noise, adequacy test, curves."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from liquefy.calibrate.noise import (REL_FLOOR, adequacy, curve_grid, curve_points, estimate_noise, group_of, nrmse,
                             repeat_groups, repeat_noise, resample)


def test_group_of():
    assert group_of("s100/q_peak") == "q_peak" and group_of("s100/q@3") == "q" and group_of("x") == "x"


def test_zero_scatter_gets_the_floor_and_scatter_adds_in_quadrature():
    seeds = [{"a/f": 10.0, "a/g": 1.0}, {"a/f": 10.0, "a/g": 3.0}]
    nz = estimate_noise(seeds, {"a/f": 12.0, "a/g": 2.0}, pool=False)
    # f: no scatter -> floor relative to its scale max(|measured|, |mean|) = 12
    assert nz.sigma["a/f"] == pytest.approx(REL_FLOOR * 12.0 * math.sqrt(1.5))
    s = np.std([1.0, 3.0], ddof=1)
    assert nz.sigma["a/g"] == pytest.approx(math.sqrt(s**2 + (REL_FLOOR * 2.0) ** 2) * math.sqrt(1.5))
    assert nz.mean["a/g"] == 2.0 and nz.dof == 1 and nz.n_seeds == 2
    # all zero: still finite and positive (never a division by zero)
    z = estimate_noise([{"a/f": 0.0}, {"a/f": 0.0}], {"a/f": 0.0})
    assert 0 < z.sigma["a/f"] < math.inf


def test_measurement_noise_replaces_the_specimen_part():
    seeds = [{"t/f": 1.0}, {"t/f": 2.0}, {"t/f": 3.0}, {"t/f": 2.0}]
    s = estimate_noise(seeds, {"t/f": 2.0}, pool=False).seed["t/f"]
    nz = estimate_noise(seeds, {"t/f": 2.0}, {"t/f": 0.5}, pool=False)
    assert nz.sigma["t/f"] == pytest.approx(math.sqrt(0.25 + s**2 / 4))
    assert nz.dof == math.inf   # every key's noise is given


def test_pooling_over_tests_shares_the_relative_scatter():
    rng = np.random.default_rng(0)
    seeds = [{"a/f": 100 * (1 + 0.05 * rng.standard_normal()), "b/f": 300 * (1 + 0.05 * rng.standard_normal())}
             for _ in range(3)]
    nz = estimate_noise(seeds, {"a/f": 100.0, "b/f": 300.0})
    assert nz.dof == 4                                            # (3 - 1) seeds x 2 tests
    assert nz.seed["b/f"] / nz.seed["a/f"] == pytest.approx(3.0, rel=0.02)   # same relative scatter


def test_estimate_noise_rejects_missing_features():
    with pytest.raises(ValueError, match="b/f"):
        estimate_noise([{"a/f": 1.0}], {"a/f": 1.0, "b/f": 2.0})


def test_adequacy_p_values_are_scipys():
    r = np.array([1.0, -2.0, 0.5, 1.5, -0.3])
    a = adequacy(r, 2)
    assert a["dof"] == 3 and a["chi2"] == pytest.approx(7.59)
    assert a["p_value"] == pytest.approx(stats.chi2.sf(7.59, 3)) and a["test"] == "chi2"
    b = adequacy(r, 2, noise_dof=6)
    assert b["test"] == "F" and b["p_value"] == pytest.approx(stats.f.sf(7.59 / 3, 3, 6))
    assert adequacy(10 * r, 2)["adequate"] is False
    with pytest.raises(ValueError, match="degree of freedom"):
        adequacy(r, 5)


def test_f_test_holds_its_level_when_the_noise_is_estimated_from_few_seeds():
    """Residuals scaled by a noise estimated with nu = 3 dof: the F test rejects a correct model
    about alpha of the time, the plain chi-square (which ignores the estimate) far more often."""
    rng = np.random.default_rng(1)
    n, nu, trials = 15, 3, 2000
    f_rej = chi_rej = 0
    for _ in range(trials):
        e = rng.standard_normal(n)
        s2 = rng.chisquare(nu) / nu          # estimated variance / true variance
        r = e / math.sqrt(s2)
        f_rej += not adequacy(r, 0, noise_dof=nu)["adequate"]
        chi_rej += not adequacy(r, 0)["adequate"]
    lo, hi = stats.binom.ppf([0.0005, 0.9995], trials, 0.05) / trials
    assert lo <= f_rej / trials <= hi
    assert chi_rej / trials > 0.2


def test_weak_evidence_is_stated():
    assert adequacy(np.ones(10) * 1.2, 0)["weak"] is False
    a = adequacy(np.ones(10), 0, noise_dof=2)
    assert a["weak"] and "weak" in a["note"]


def test_repeated_tests_give_measurement_noise():
    T = SimpleNamespace
    tests = [T(name="a", kind="drained_triaxial", conditions={"sigma3": 100e3, "e0": 0.70}),
             T(name="b", kind="drained_triaxial", conditions={"sigma3": 101e3, "e0": 0.71}),
             T(name="c", kind="drained_triaxial", conditions={"sigma3": 200e3, "e0": 0.70})]
    g = repeat_groups(tests)
    assert g == [["a", "b"]]
    noise = repeat_noise(g, {"a": {"q_peak": 300e3}, "b": {"q_peak": 310e3}, "c": {"q_peak": 500e3}})
    assert noise == {"a/q_peak": pytest.approx(np.std([300e3, 310e3], ddof=1)),
                     "b/q_peak": pytest.approx(np.std([300e3, 310e3], ddof=1))}


def test_resample_nrmse_and_curve_points():
    x = np.array([0.0, 0.01, 0.02, 0.02, 0.03])      # a step backwards/duplicate as in lab files
    y = np.array([0.0, 10.0, 19.0, 21.0, 30.0])
    mask, yy = resample(x, y, [-0.01, 0.005, 0.02, 0.04])
    assert mask.tolist() == [False, True, True, False]
    np.testing.assert_allclose(yy[mask], [5.0, 20.0])
    assert np.isnan(yy[0]) and np.isnan(yy[3])
    assert nrmse([1.0, 2.0, 3.0], [1.0, 2.0, 5.0]) == pytest.approx(math.sqrt(4 / 3) / 4)
    with pytest.raises(ValueError):
        nrmse([1.0], [2.0])
    grid = curve_grid(np.linspace(0, 0.2, 50), 4, x_max=0.1)
    np.testing.assert_allclose(grid, [0.025, 0.05, 0.075, 0.1])
    pts = curve_points("s100", "q", grid, np.linspace(0, 0.06, 7), np.linspace(0, 6, 7))
    assert pts == {"s100/q@0.025": pytest.approx(2.5), "s100/q@0.05": pytest.approx(5.0)}
    # a key names its abscissa in the label's unit, with the digits that keep the grid's labels apart
    pts = curve_points("s100", "q", [0.02, 0.0201], [0.0, 0.03], [0.0, 3.0], label="{}%", scale=100.0)
    assert list(pts) == ["s100/q@2%", "s100/q@2.01%"]


def test_curve_points_take_the_floor_of_their_curve():
    meas = {"t/q@0": 1.0, "t/q@1": 50.0, "t/q@2": 100.0, "t/q_peak": 100.0}
    seeds = [dict(meas), dict(meas)]
    nz = estimate_noise(seeds, meas)
    assert nz.seed["t/q@0"] == pytest.approx(REL_FLOOR * 100.0) == nz.seed["t/q@2"]


def test_declared_noise_maps_onto_residual_keys():
    from liquefy.calibrate.noise import declared_noise

    tests = [SimpleNamespace(name="s100", noise={"q_peak": 5e3, "q": 2e3}), SimpleNamespace(name="s200", noise={})]
    got = declared_noise(tests, ["s100/q_peak", "s100/q@0", "s100/q@1", "s100/phi_peak", "s200/q_peak"])
    assert got == {"s100/q_peak": 5e3, "s100/q@0": 2e3, "s100/q@1": 2e3}
