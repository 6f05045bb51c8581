"""Tests of src3d.kfs: the KFS readers (values read by eye from the files), and the features of
liquefy.features on the real lab curves. All of them need the data folder and skip visibly
without it; the feature tests on synthetic curves, which never skip, are in test_features.py."""

import numpy as np
import pytest

from liquefy.features import compare_drained, drained_features
from src3d import kfs

try:
    DATA = kfs.data_dir()
except FileNotFoundError:  # the data folder (../shared/data/kfs or $LIQUEFY_KFS_DATA) is outside the repo
    DATA = None
pytestmark = pytest.mark.skipif(DATA is None, reason="KFS data folder not found: set LIQUEFY_KFS_DATA "
                                "or check out beside ../shared/data/kfs")


# --- locating the data ----------------------------------------------------------------------
def test_data_dir_default_explicit_and_env(monkeypatch, tmp_path):
    monkeypatch.delenv(kfs.ENV_VAR, raising=False)
    assert (kfs.data_dir() / "drained_triaxial" / "TMD17.dat").is_file()
    assert kfs.data_dir(DATA) == DATA
    monkeypatch.setenv(kfs.ENV_VAR, str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match=kfs.ENV_VAR):
        kfs.data_dir()
    monkeypatch.setenv(kfs.ENV_VAR, str(DATA))
    assert kfs.data_dir() == DATA
    with pytest.raises(FileNotFoundError, match="path="):
        kfs.data_dir(tmp_path / "missing")


# --- readers: numbers read by eye from the .dat files ---------------------------------------------
def test_read_tmd17_units_first_last_and_peak():
    t = kfs.read_drained("TMD17")
    assert len(t) == 469
    # first row: 0 0 0 0 0.758169085 1.95482 100.27986 0.0195
    assert t.eps1[0] == 0 and t.epsv[0] == 0
    assert t.e[0] == pytest.approx(0.758169085)
    assert t.q[0] == pytest.approx(1954.82)        # Pa
    assert t.p[0] == pytest.approx(100279.86)      # Pa
    # last row: 23.82935285 -9.265334097 -16.54734347 26.91779755 0.921069324 265.50 192.38
    assert t.eps1[-1] == pytest.approx(0.2382935285)
    assert t.epsv[-1] == pytest.approx(-0.09265334097)
    assert t.eps3[-1] == pytest.approx(-0.1654734347)
    assert t.epsq[-1] == pytest.approx(0.2691779755)
    assert t.e[-1] == pytest.approx(0.921069324)
    assert t.q[-1] == pytest.approx(265500.0)
    assert t.p[-1] == pytest.approx(192380.0)
    # peak: 6.681630411 % ... q 372.62512 kPa, p 225.50062 kPa
    i = int(np.argmax(t.q))
    assert t.q[i] == pytest.approx(372625.12)
    assert t.eps1[i] == pytest.approx(0.06681630411)
    assert t.p[i] == pytest.approx(225500.62)
    assert np.allclose(t.eta, t.q / t.p)
    assert np.allclose(t.eps_a, t.eps1) and np.allclose(t.eps_v, t.epsv)
    assert t.sigma3[-1] == pytest.approx(192380.0 - 265500.0 / 3)


def test_tmd17_kinematics_are_consistent():
    t = kfs.read_drained(17)
    # epsv = eps1 + 2 eps3 and e = e0 - (1 + e0) epsv (volume of solids constant)
    assert np.allclose(t.epsv, t.eps1 + 2 * t.eps3, atol=1e-9)
    assert np.allclose(t.e, t.e[0] - (1 + t.e[0]) * t.epsv, atol=1e-8)
    # dense sample: contracts a little, then dilates (epsv < 0) by about 9 %
    assert t.epsv.max() == pytest.approx(0.0019, abs=2e-4)
    assert t.epsv[-1] < -0.09


def test_name_variants_and_unknown_name():
    a = kfs.read_drained("TMD17")
    for nm in ("tmd17", 17, " TMD17.dat"):
        assert np.array_equal(kfs.read_drained(nm).q, a.q)
    with pytest.raises(FileNotFoundError, match=r"TMD99.*available: TMD1, TMD2"):
        kfs.read_drained("TMD99")
    with pytest.raises(ValueError, match="test name"):
        kfs.read_drained("")


def test_tmd10_with_german_two_line_header():
    t = kfs.read_drained("TMD10")
    assert len(t) == 414
    assert t.e[0] == pytest.approx(0.846817961)
    assert t.p[0] == pytest.approx(401290.0)


def test_read_undrained_column_orders():
    # undrained_triaxial/TMU2: eps1 u sigma3 sigma3' sigma1 sigma1' p q
    # first row 0.0000 198.8100 396.2900 197.4800 399.1630 200.3530 198.4377 2.8730
    t = kfs.read_undrained("TMU2")
    assert t.u[0] == pytest.approx(198810.0)
    assert t.sigma3[0] == pytest.approx(396290.0)
    assert t.sigma3_eff[0] == pytest.approx(197480.0)
    assert t.sigma1_eff[0] == pytest.approx(200353.0)
    assert t.p[0] == pytest.approx(198437.7)
    assert t.q[0] == pytest.approx(2873.0)
    # undrained_triaxial_mt_ap/TMU-AP1: eps1 sigma3 sigma3' sigma1 sigma1' u p q
    # rows: 0.0000 900.123 99.381 902.795 102.053 800.742 100.272 2.671
    #       0.0489 900.123 89.169 920.006 109.052 810.954 95.797 19.883
    a = kfs.read_undrained("tmu-ap1")
    assert a.u[0] == pytest.approx(800742.0)
    assert a.sigma3_eff[0] == pytest.approx(99381.0)
    assert a.sigma1[0] == pytest.approx(902795.0)
    assert a.eps1[1] == pytest.approx(0.000489)
    assert a.q[1] == pytest.approx(19883.0)
    assert a.p[1] == pytest.approx(95797.0)


def test_read_oedometer():
    # OE1: first 0.000 0.000 1.03858; last 407.089 4.192 0.95312
    t = kfs.read_oedometer("OE1")
    assert len(t) == 84
    assert t.e[0] == pytest.approx(1.03858)
    assert t.sigma1[-1] == pytest.approx(407089.0)
    assert t.eps1[-1] == pytest.approx(0.04192)
    assert t.e[-1] == pytest.approx(0.95312)


def test_available():
    assert kfs.available("drained") == kfs.DRAINED_TESTS
    assert "TMU-MT9" in kfs.available("undrained")
    with pytest.raises(ValueError, match="kind must be one of"):
        kfs.available("cyclic")


# --- programme, constants, split -------------------------------------------------------------
def test_programme_fig4_tests():
    prog = kfs.test_programme()
    assert set(prog) == set(kfs.DRAINED_TESTS)
    # TMD17 row: sigma_r0 99.6, sigma_v0 101.6 kPa, e_0 0.7582, Dr_0 78.5 %
    e = prog["TMD17"]
    assert e.sigma3_0 == pytest.approx(99600.0)
    assert e.sigma1_0 == pytest.approx(101600.0)
    assert e.p0 == pytest.approx((101600.0 + 2 * 99600.0) / 3)
    assert e.e0 == pytest.approx(0.7582)
    assert e.ID0 == pytest.approx(0.785)
    assert e.summary["q_peak"] == pytest.approx(372600.0)
    assert e.summary["eps1_at_peak"] == pytest.approx(0.0668)
    # TMD18: 200.3 / 203.1 kPa, 0.7483, 81.1 %; TMD19: 299 / 300.8 kPa, 0.7341, 84.9 %
    assert prog["TMD18"].p0 == pytest.approx((203100 + 2 * 200300) / 3)
    assert prog["TMD18"].e0 == 0.7483 and prog["TMD18"].ID0 == pytest.approx(0.811)
    assert prog["TMD19"].p0 == pytest.approx((300800 + 2 * 299000) / 3)
    assert prog["TMD19"].e0 == 0.7341 and prog["TMD19"].ID0 == pytest.approx(0.849)
    for nm, en in prog.items():
        assert kfs.relative_density(en.e0) == pytest.approx(en.ID0, abs=1.5e-3), nm
        assert en.summary["e0"] == pytest.approx(en.e0), nm


def test_constants_match_files_and_split():
    ip = kfs.index_properties()
    assert ip["e_max"] == kfs.E_MAX and ip["e_min"] == kfs.E_MIN
    assert ip["Gs"] == kfs.GS and ip["phi_c"] == kfs.PHI_CS_DEG
    assert ip["d50"] == pytest.approx(kfs.D50) and ip["Cu"] == kfs.CU
    assert set(kfs.TUNING) | set(kfs.CHECKING) == set(kfs.DRAINED_TESTS)
    assert not set(kfs.TUNING) & set(kfs.CHECKING)
    assert set(kfs.FIG4) <= set(kfs.TUNING) and len(kfs.TUNING) == 9
    assert kfs.void_ratio(kfs.relative_density(0.75)) == pytest.approx(0.75)


# --- features on the lab curves (liquefy.features) ------------------------------------------
def test_identical_curves_score_zero():
    t = kfs.read_drained("TMD19")  # eps1 strictly increasing in this file
    r = compare_drained(t, t, smooth=0.0)
    assert r["nrmse_q"] == 0 and r["nrmse_eps_v"] == 0
    for k in ("E50", "q_peak", "eps_a_peak", "phi_peak_deg", "dilatancy_max", "eps_v_max",
              "phi_end_deg"):
        assert r[f"{k}_error"] == 0, k
    assert r["q_peak_lab"] == pytest.approx(1092075.804)  # max q column: 1092.075804 kPa


def test_tmd17_self_score_nearly_zero():
    # TMD17 file lines 444 and 446 both have eps1 = 22.48585712 % with other epsv / q, so the
    # interpolated self-comparison averages the two: tiny but not exactly zero
    t = kfs.read_drained("TMD17")
    r = compare_drained(t, t, smooth=0.0)
    assert r["nrmse_q"] < 1e-4 and r["nrmse_eps_v"] < 1e-4
    assert r["q_peak_error"] == 0 and r["phi_peak_deg_error"] == 0
    assert r["eps_a_range"] == (0.0, pytest.approx(0.2382935285))
    assert r["q_peak_lab"] == pytest.approx(372625.12)


def test_tmd17_features_against_summary_file():
    t = kfs.read_drained("TMD17")
    f = drained_features(t.eps_a, t.q, t.eps_v, t.p)
    s = kfs.test_programme()["TMD17"].summary
    assert f["phi_peak_deg"] == pytest.approx(s["phi_peak_deg"], abs=0.05)
    assert f["dilatancy_max"] == pytest.approx(-s["max_dilation_rate"], abs=0.02)
    assert f["phi_end_deg"] == pytest.approx(s["phi_end_deg"], abs=0.3)
    # E50 by hand from the file: half of the 372.6 kPa peak is crossed on the rising branch
    i = int(np.argmax(t.q >= 0.5 * t.q.max()))
    e50 = np.interp(0.5 * t.q.max(), t.q[i - 1:i + 1], t.eps_a[i - 1:i + 1])
    f0 = drained_features(t.eps_a, t.q, t.eps_v, t.p, smooth=0.0)
    assert f0["E50"] == pytest.approx(0.5 * t.q.max() / e50)
    assert f0["eps_v_max"] == pytest.approx(t.epsv.max())   # 0.19 %, the dense sample's contraction
