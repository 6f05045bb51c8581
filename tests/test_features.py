"""liquefy.features on synthetic curves whose features follow from hand formulas.

No data folder needed: these tests never skip. (The same functions on the KFS lab curves are in
test_kfs.py, which needs ../shared/data/kfs.)
"""

import math

import numpy as np
import pytest

from liquefy.features import (DRAINED_COMPARED, compare_drained, curve_nrmse,
                                cycles_to_liquefaction, cyclic_features, dilatancy_rate,
                                drained_features, error_table, phi_from_eta,
                                pore_pressure_ratio_per_cycle, running_mean,
                                strain_amplitude_after_liquefaction)

S3 = 100e3  # Pa


def _lab():
    """q rises linearly to 300 kPa at 5 %, softens to 200 kPa at 15 % and stays; eps_v
    contracts at slope 0.2 to 0.2 % at 1 %, then dilates at slope -0.5."""
    ea = np.linspace(0.0, 0.2, 401)
    q = np.interp(ea, [0, 0.05, 0.15, 0.2], [0, 300e3, 200e3, 200e3])
    ev = np.where(ea < 0.01, 0.2 * ea, 0.002 - 0.5 * (ea - 0.01))
    return {"eps_a": ea, "q": q, "eps_v": ev, "sigma3": S3}


def _sim(ev_of_ea):
    ea = np.linspace(0.0, 0.25, 1001)
    q = np.interp(ea, [0, 0.05, 0.15, 0.25], [0, 300e3, 200e3, 200e3]) + 30e3
    return {"eps_a": ea, "q": q, "eps_v": ev_of_ea(ea), "p": S3 + q / 3}


def _lab_ev(ea):
    return np.where(ea < 0.01, 0.2 * ea, 0.002 - 0.5 * (ea - 0.01))


# --- pieces ------------------------------------------------------------------------------------
def test_phi_from_eta_by_hand():
    # eta = 1.5: sin(phi) = 4.5 / 7.5 = 0.6 (3-4-5 triangle); eta = 1.2: sin = 3.6 / 7.2 = 0.5
    assert phi_from_eta(1.5) == pytest.approx(math.degrees(math.asin(0.6)))
    assert phi_from_eta(1.2) == pytest.approx(30.0)
    assert phi_from_eta(0.0) == 0.0
    assert math.isnan(phi_from_eta(3.5))
    np.testing.assert_allclose(phi_from_eta([1.2, 1.5]), [30.0, math.degrees(math.asin(0.6))])


def test_running_mean_by_hand():
    x = np.arange(5.0)
    y = np.array([0.0, 3.0, 0.0, 3.0, 0.0])
    # width 2 covers x_i - 1 .. x_i + 1
    assert np.allclose(running_mean(x, y, 2.0), [1.5, 1.0, 2.0, 1.0, 1.5])
    assert np.array_equal(running_mean(x, y, 0.0), y)
    with pytest.raises(ValueError, match="sorted"):
        running_mean(x[::-1], y, 1.0)
    with pytest.raises(ValueError, match="width"):
        running_mean(x, y, -1.0)


def test_dilatancy_rate_of_straight_lines():
    ea = np.linspace(0.0, 0.1, 201)
    c, r = dilatancy_rate(ea, 0.01 - 0.4 * ea, window=0.01)
    assert c[0] == pytest.approx(0.005) and c[-1] == pytest.approx(0.095)
    np.testing.assert_allclose(r, -0.4)
    with pytest.raises(ValueError, match="window"):
        dilatancy_rate(ea, ea, window=0.0)
    with pytest.raises(ValueError, match="wider than the axial strain range"):
        dilatancy_rate(ea, ea, window=0.5)
    with pytest.raises(ValueError, match="step"):
        dilatancy_rate(ea, ea, step=-1.0)


# --- drained features ----------------------------------------------------------------------------
def test_drained_features_by_hand():
    lab = _lab()
    f = drained_features(lab["eps_a"], lab["q"], lab["eps_v"], sigma3=S3, smooth=0.0)
    assert f["q_peak"] == pytest.approx(300e3)
    assert f["eps_a_peak"] == pytest.approx(0.05)
    # E50: half the peak, 150 kPa, is reached at eps_a = 150 / 6000 = 2.5 %
    assert f["E50"] == pytest.approx(150e3 / 0.025)
    # eta = q / (100 + q/3) grows with q: its peak is at the q peak, 300 / 200 = 1.5
    assert f["eta_peak"] == pytest.approx(1.5)
    assert f["phi_peak_deg"] == pytest.approx(math.degrees(math.asin(0.6)))
    assert f["dilatancy_max"] == pytest.approx(-0.5)
    assert f["eps_v_max"] == pytest.approx(0.002) and f["eps_a_eps_v_max"] == pytest.approx(0.01)
    # plateau: eta = 200 / (100 + 66.67) = 1.2 -> 30 deg
    assert f["eta_end"] == pytest.approx(1.2) and f["phi_end_deg"] == pytest.approx(30.0)
    assert f["eps_a_end"] == pytest.approx(0.2)
    # p given instead of sigma3: the same numbers
    g = drained_features(lab["eps_a"], lab["q"], lab["eps_v"], S3 + lab["q"] / 3, smooth=0.0)
    for k, v in f.items():
        assert g[k] == pytest.approx(v), k
    # the default 0.5 % moving average rounds the sharp peak a little, nothing else
    h = drained_features(lab["eps_a"], lab["q"], lab["eps_v"], sigma3=S3)
    assert 0.98 * 300e3 < h["q_peak"] < 300e3
    assert h["E50"] == pytest.approx(f["E50"], rel=1e-3)
    # end of test moved into the softening branch: eta at eps_a in [9 %, 10 %]
    e = drained_features(lab["eps_a"], lab["q"], lab["eps_v"], sigma3=S3, smooth=0.0, end=0.1)
    sel = (lab["eps_a"] >= 0.09) & (lab["eps_a"] <= 0.1)
    q = lab["q"][sel]
    assert e["eta_end"] == pytest.approx(np.mean(q / (S3 + q / 3)))


def test_drained_features_short_and_starting_high():
    ea = np.array([0.0, 0.002, 0.004, 0.006])
    q = np.array([50e3, 60e3, 70e3, 80e3])       # starts above half its peak: no E50
    f = drained_features(ea, q, -ea, sigma3=S3)
    assert math.isnan(f["E50"])
    assert math.isnan(f["dilatancy_max"])         # 0.6 % of strain is shorter than the 1 % window
    assert f["q_peak"] == pytest.approx(80e3, rel=0.2)


@pytest.mark.parametrize("bad, match", [
    (dict(q=[0.0, np.nan, 1e3, 2e3]), r"q has 1 NaN/inf values \(first at index 1\)"),
    (dict(eps_a=[0.0, 0.01]), "eps_a needs at least 3 points, got 2"),
    (dict(eps_v=[0.0, 0.0, 0.0]), "equal lengths.*eps_v: 3"),
    (dict(eps_a=np.zeros((2, 2))), "eps_a must be 1-D"),
    (dict(sigma3=None), "exactly one of p"),
    (dict(p=np.full(4, S3)), "exactly one of p"),
    (dict(sigma3=-2e3), "p must be > 0"),
    (dict(window=0.0), "window"),
    (dict(smooth=-0.01), "smooth"),
])
def test_drained_feature_errors_name_the_argument(bad, match):
    kw = dict(eps_a=[0.0, 0.01, 0.02, 0.03], q=[0.0, 1e3, 2e3, 3e3], eps_v=[0.0, 0.0, -1e-4, -2e-4],
              sigma3=S3)
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        drained_features(**kw)


# --- comparison ----------------------------------------------------------------------------------
def test_curve_nrmse_by_hand():
    x = np.linspace(0.0, 2.0, 21)
    xm = np.linspace(0.5, 1.5, 11)
    r = curve_nrmse(x, x + 1.0, xm, xm)          # offset 1 over a measured range of 1
    assert r["nrmse"] == pytest.approx(1.0)
    assert r["x_range"] == (0.5, 1.5) and r["n_compared"] == 11
    assert math.isnan(curve_nrmse(x, x, xm, np.ones_like(xm))["nrmse"])
    with pytest.raises(ValueError, match="no common axial strain range"):
        curve_nrmse(x, x, xm + 5.0, xm)
    y = xm.copy()
    y[0] = np.nan
    with pytest.raises(ValueError, match="y_meas has 1 NaN"):
        curve_nrmse(x, x, xm, y)


def test_offset_curve_known_errors():
    # raw maxima (smooth=0): the sharp synthetic peak would be rounded by the moving average
    r = compare_drained(_sim(lambda e: _lab_ev(e) + 0.002), _lab(), smooth=0.0)
    assert r["eps_a_range"] == (0.0, pytest.approx(0.2))
    assert r["n_compared"] == 401
    assert r["nrmse_q"] == pytest.approx(30 / 300)          # offset / lab q range
    # offset / lab eps_v range (0.2 % down to 0.002 - 0.5 * 0.19 = -9.3 %)
    assert r["nrmse_eps_v"] == pytest.approx(0.002 / 0.095)
    assert r["q_peak_error"] == pytest.approx(30e3)
    assert r["q_peak_rel_error"] == pytest.approx(0.1)
    assert r["eps_a_peak_error"] == pytest.approx(0.0, abs=1e-12)
    # sim E50: half of 330 kPa = 165 kPa on q = 30 kPa + 6 MPa eps_a -> eps_a = 2.25 %
    assert r["E50_sim"] == pytest.approx(165e3 / 0.0225)
    assert r["E50_error"] == pytest.approx(165e3 / 0.0225 - 6e6)
    # lab peak eta = 300/200 = 1.5 -> asin(0.6); sim 330/210 = 11/7 -> sin = 33/53
    assert r["phi_peak_deg_lab"] == pytest.approx(math.degrees(math.asin(0.6)))
    assert r["phi_peak_deg_sim"] == pytest.approx(math.degrees(math.asin(33 / 53)))
    # end (plateau): lab 200/166.67 = 1.2 -> 30 deg; sim 230/176.67 = 69/53 -> sin = 23/43
    assert r["phi_end_deg_lab"] == pytest.approx(30.0)
    assert r["phi_end_deg_sim"] == pytest.approx(math.degrees(math.asin(23 / 43)))
    assert r["dilatancy_max_lab"] == pytest.approx(-0.5)
    assert r["dilatancy_max_error"] == pytest.approx(0.0, abs=1e-12)
    assert r["eps_v_max_error"] == pytest.approx(0.002)
    assert r["sim_peak_at_end"] is False
    for k in DRAINED_COMPARED:
        assert {f"{k}_sim", f"{k}_lab", f"{k}_error"} <= set(r), k


def test_different_dilatancy_known_errors():
    r = compare_drained(_sim(lambda e: -0.3 * e), dict(_lab(), eps_v=-0.5 * _lab()["eps_a"]),
                        smooth=0.0)
    assert r["dilatancy_max_sim"] == pytest.approx(-0.3)
    assert r["dilatancy_max_error"] == pytest.approx(0.2)
    # difference 0.2 eps_a at eps_a = 0.0005 i, i = 0..400: RMS = 1e-4 sqrt(sum i^2 / 401)
    # = 1e-4 sqrt(400 * 801 / 6) = 1e-4 sqrt(53400); lab eps_v range 0.1
    assert r["nrmse_eps_v"] == pytest.approx(1e-4 * math.sqrt(53400) / 0.1)


def test_curve_forms_and_point_order():
    s = _sim(lambda e: -0.3 * e)
    lab = _lab()
    a = compare_drained(s, lab)
    rev = {k: (v[::-1] if isinstance(v, np.ndarray) else v) for k, v in s.items()}
    tup = (s["eps_a"], s["q"], s["eps_v"], s["p"])
    b, c = compare_drained(rev, lab), compare_drained(tup, lab)

    class Curve:                                   # an object with attributes, eps1/epsv names
        eps1, q, epsv, p = s["eps_a"], s["q"], s["eps_v"], s["p"]

    d = compare_drained(Curve(), lab)
    for k in a:
        for other in (b, c, d):
            assert other[k] == pytest.approx(a[k]), k


def test_compare_errors():
    lab = _lab()
    far = dict(_sim(lambda e: -0.5 * e))
    far["eps_a"] = far["eps_a"] + 1.0
    with pytest.raises(ValueError, match="no common axial strain range"):
        compare_drained(far, lab)
    nop = {k: v for k, v in lab.items() if k != "sigma3"}
    with pytest.raises(ValueError, match="measured: needs 'p' or 'sigma3'"):
        compare_drained(lab, nop)
    with pytest.raises(ValueError, match="model: needs the field q"):
        compare_drained({"eps_a": [0, 1, 2], "eps_v": [0, 0, 0], "p": [1, 1, 1]}, lab)
    with pytest.raises(ValueError, match="a tuple must be"):
        compare_drained((lab["eps_a"], lab["q"]), lab)
    with pytest.warns(UserWarning, match="both must be in Pa"):
        compare_drained(dict(lab, q=lab["q"] / 1e3), lab)


def test_smoothing_removes_noise_bias_of_the_peak():
    ea = np.linspace(0.0, 0.2, 50_000)
    hump = 300e3 * np.sin(np.pi * ea / 0.24)          # smooth peak of 300 kPa at 12 %
    lab = {"eps_a": ea[::100], "q": hump[::100], "eps_v": -0.4 * ea[::100], "sigma3": S3}
    rng = np.random.default_rng(0)
    sim = {"eps_a": ea, "q": hump * (1 + 0.03 * rng.standard_normal(ea.size)),
           "eps_v": -0.4 * ea + 1e-4 * rng.standard_normal(ea.size), "sigma3": S3}
    assert compare_drained(sim, lab, smooth=0.0)["q_peak_rel_error"] > 0.05
    r = compare_drained(sim, lab)
    assert abs(r["q_peak_rel_error"]) < 0.01
    assert abs(r["phi_peak_deg_error"]) < 0.3
    assert abs(r["dilatancy_max_error"]) < 0.02


def test_error_table_markdown():
    r = compare_drained(_sim(lambda e: _lab_ev(e) + 0.002), _lab(), smooth=0.0)
    md = error_table({"TMD17": r})
    lines = md.strip().splitlines()
    assert lines[0].startswith("| test | quantity | unit | DEM | lab | DEM - lab |")
    assert len(lines) == 2 + 2 + 7
    assert "| TMD17 | peak q | kPa | 330 | 300 | 30 |" in md
    assert "| TMD17 | secant stiffness E50 | MPa | 7.33 | 6 | 1.33 |" in md
    assert "| TMD17 | max contraction eps_v | % | 0.4 | 0.2 | 0.2 |" in md
    assert "| TMD17 | end-of-test friction angle | deg |" in md
    assert error_table(r).count("\n") == 11
    with pytest.raises(ValueError, match="non-empty mapping"):
        error_table({})
    with pytest.raises(ValueError, match="not a compare_drained result"):
        error_table({"x": {"q_peak_sim": 1.0}})


# --- cyclic features -------------------------------------------------------------------------------
def _cyclic(n_end=13.0, liquefy=True):
    """p falls linearly from 30 kPa to 0 over 10 cycles (p <= 1.5 kPa = 5 % p0 at N = 9.5); q
    cycles at 10 kPa; gamma cycles at 0.1 % before N = 9.5 and 2 % after."""
    c = np.linspace(0.0, n_end, int(round(n_end * 1000)) + 1)
    p = 30e3 * np.clip(1.0 - c / 10.0, 0.0, 1.0) if liquefy else np.full(c.size, 30e3)
    q = 10e3 * np.sin(2 * np.pi * c)
    amp = np.where(c < 9.5, 0.001, 0.02) if liquefy else np.full(c.size, 0.001)
    return c, p, q, amp * np.sin(2 * np.pi * c)


def test_cyclic_features_by_hand():
    c, p, q, g = _cyclic()
    assert cycles_to_liquefaction(c, p) == pytest.approx(9.5)
    # sparse record: the crossing of 1.5 kPa is interpolated between N = 9 (3 kPa) and 10 (0)
    assert cycles_to_liquefaction([0.0, 9.0, 10.0], [30e3, 3e3, 0.0]) == pytest.approx(9.5)
    # ratio 0.2: 6 kPa, on the segment 30 kPa (N = 0) -> 3 kPa (N = 9): N = 9 (30 - 6) / 27 = 8
    assert cycles_to_liquefaction([0.0, 9.0, 10.0], [30e3, 3e3, 0.0], ratio=0.2) == \
        pytest.approx(8.0)
    # r_u = 1 - p/p0 = N / 10 at most k / 10 in cycle k, then 1
    np.testing.assert_allclose(pore_pressure_ratio_per_cycle(c, p),
                               [0.1 * k for k in range(1, 11)] + [1.0, 1.0, 1.0])
    amp = strain_amplitude_after_liquefaction(c, g, 9.5)
    np.testing.assert_allclose(amp, [0.02, 0.02, 0.02], rtol=1e-6)   # [9.5, 10.5] .. [11.5, 12.5]
    f = cyclic_features(c, p, q, g)
    assert f["liquefied"] is True and f["p0"] == 30e3
    assert f["cycles_to_liquefaction"] == pytest.approx(9.5)
    assert f["cycles_done"] == pytest.approx(13.0)
    assert f["ru_max"] == pytest.approx(1.0)
    assert f["q_amplitude"] == pytest.approx(10e3)
    assert f["strain_amplitude_before"] == pytest.approx(0.001)
    assert f["strain_amplitude_after_mean"] == pytest.approx(0.02)
    np.testing.assert_allclose(f["ru_per_cycle"], pore_pressure_ratio_per_cycle(c, p))


def test_cyclic_features_without_liquefaction_and_partial_records():
    c, p, q, g = _cyclic(n_end=5.5, liquefy=False)
    f = cyclic_features(c, p, q, g)
    assert f["liquefied"] is False and math.isnan(f["cycles_to_liquefaction"])
    assert f["strain_amplitude_after"].size == 0 and math.isnan(f["strain_amplitude_after_mean"])
    np.testing.assert_allclose(f["ru_per_cycle"], np.zeros(5), atol=1e-12)   # 5 full cycles
    assert pore_pressure_ratio_per_cycle([0.0, 0.5], [30e3, 20e3]).size == 0
    # a record from N = 0.3 covers cycles 2 .. 5 completely, not the first
    assert pore_pressure_ratio_per_cycle(c[c >= 0.3], p[c >= 0.3]).size == 4
    assert strain_amplitude_after_liquefaction(c, g, 5.0).size == 0


@pytest.mark.parametrize("call, match", [
    (lambda: cycles_to_liquefaction([0, 1, 0.5], [3, 2, 1]), r"cycle must not decrease.*cycle\[2\]"),
    (lambda: cycles_to_liquefaction([0, 1, 2], [3, np.nan, 1]), "p has 1 NaN"),
    (lambda: cycles_to_liquefaction([0, 1, 2], [3, 2, 1], ratio=1.5), "ratio must lie in"),
    (lambda: cycles_to_liquefaction([0, 1, 2], [3, 2, 1], p0=0.0), "p0"),
    (lambda: cycles_to_liquefaction([0], [3]), "cycle needs at least 2 points"),
    (lambda: cycles_to_liquefaction([0, 1, 2], [3, 2]), "equal lengths"),
    (lambda: strain_amplitude_after_liquefaction([0, 1, 2], [0, 1, 0], -1.0), "n_liq"),
    (lambda: cyclic_features([0, 1, 2], [3, 2, 1], [0], [0, 1, 0]), "q needs at least 2"),
    (lambda: cyclic_features([0, 1, 2], [3, 2, 1], [0, 1], [0, 1, 0]), "equal lengths"),
    (lambda: cyclic_features([0, 1, 2], [3, 2, 1], [0, 1, 0], [0, np.inf, 0]),
     "shear_strain has 1 NaN/inf"),
])
def test_cyclic_errors_name_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()
