"""What liquefy compare prints (issue 25): a screenful, features named with their abscissa, values in
the user's units, one chi-square per line with its meaning."""
import re
from pathlib import Path

import numpy as np

from liquefy.calibrate.measurements import TestSpec
from liquefy.calibrate.noise import adequacy
from liquefy.calibrate.terminal import compare_lines, shown

KPA = {"axial_strain": "%", "q": "kPa", "volumetric_strain": "%"}


def test_curve_points_carry_their_abscissa():
    """The loop's keys name where a curve point sits, in the unit of the kind's axis."""
    from liquefy.calibrate import dem
    ea = np.linspace(0, 0.2, 41)
    curves = {"axial_strain": ea, "q": 1e5 * np.tanh(30 * ea), "volumetric_strain": 0.01 * np.sin(20 * ea)}
    grid = dem.curve_grids("drained_triaxial", curves)
    keys = [k for k in dem.test_features("t", "drained_triaxial", {"sigma3": 1e5}, curves, grid) if "@" in k]
    assert keys[0] == "t/q@2.5%" and "t/volumetric_strain@20%" in keys
    cyc = {"cycle": np.linspace(0, 8, 50), "p": np.linspace(3e4, 1e4, 50), "q": np.zeros(50),
           "shear_strain": np.zeros(50)}
    g = dem.curve_grids("cyclic_biaxial", cyc)
    assert "t/p_ratio@N=3" in dem.test_features("t", "cyclic_biaxial", {"p0": 3e4, "q_amp": 1e4}, cyc, g)
    iso = {"p": np.array([1e5, 1.5e5, 2e5]), "volumetric_strain": np.array([0.0, 0.001, 0.002])}
    g = {"volumetric_strain": np.array([1.5e5])}
    assert list(dem.test_features("t", "isotropic_compression", {"sigma3": 1e5}, iso, g)) == [
        "t/volumetric_strain@p=150kPa"]


def test_values_are_in_the_unit_of_the_users_file():
    assert shown("q_peak", 372.6e3, KPA) == "372.6 kPa"
    assert shown("q@3", 150e3, KPA) == "150 kPa"
    assert shown("eps_a_peak", 0.0412, KPA) == "4.12 %"
    assert shown("q_peak", 372.6e3, {"q": "Pa"}) == "372.6e3 Pa"
    assert shown("phi_peak_deg", 38.21, KPA) == "38.21 deg"
    assert shown("dilatancy_max", 0.61, KPA) == "0.61"


def _tests(n_cal, n_val):
    t = []
    for k in range(n_cal + n_val):
        t.append(TestSpec(f"TMD{k + 1}", "drained_triaxial", {"sigma3": 100e3 * (1 + k % 3), "ID0": 0.8}, {},
                          "calibration" if k < n_cal else "validation", {}, "kfs", KPA))
    return t


def _rows(tests, role, rng):
    rows = []
    for t in tests:
        if t.role != role:
            continue
        for f in ("q_peak", "eps_a_peak", "phi_peak_deg", *(f"q@{2.5 * (i + 1):g}%" for i in range(8))):
            z = rng.normal(0, 3)
            rows.append({"test": t.name, "feature": f, "measured": 3e5, "model": 3e5 + z * 1e4, "error": z * 1e4,
                         "sigma": 1e4, "z": z})
    return rows


def test_compare_prints_at_most_20_lines_with_the_worst_features_and_one_chi2_per_line():
    rng = np.random.default_rng(1)
    tests = _tests(9, 5)
    rows, vrows = _rows(tests, "calibration", rng), _rows(tests, "validation", rng)
    adeq = adequacy(np.array([r["z"] for r in rows]), 0)
    lines = compare_lines(title="KFS", tests=tests, rows=rows,
                          validation_rows=vrows, adequacy=adeq, error_total=sum(r["z"] ** 2 for r in rows),
                          validation_error=sum(r["z"] ** 2 for r in vrows), n_seeds=2, dem_runs=28,
                          out=Path("out/kfs"))
    text = "\n".join(lines)
    assert len(lines) <= 20, text
    worst = max(rows + vrows, key=lambda r: abs(r["z"]))
    assert f"{worst['z']:+.1f}" in text                     # the worst feature is listed
    assert "kPa" in text and "q@" in text and "%" in text    # in the user's units, with the abscissa
    labels = re.findall(r"\bq@[0-9.]+%?", text)
    assert labels and all(lab.endswith("%") for lab in labels), labels   # never a bare index 'q@3'
    chi2 = [ln for ln in lines if "chi2 =" in ln]
    assert len(chi2) == 2 and all(ln.count("chi2 =") == 1 for ln in chi2)
    assert "calibration" in chi2[0] and "validation" in chi2[1] and "never fitted" in chi2[1]
    assert lines[-1].startswith("report: out/kfs/report.md")
    assert any(ln.startswith("verdict:") for ln in lines)
    # a pass whose gate could not have seen a gross error is said as such, not as "consistent"
    weak = {**adeq, "adequate": True, "verdict": "these data cannot decide: the model's scatter ..."}
    said = compare_lines(title="KFS", tests=tests, rows=rows, validation_rows=vrows, adequacy=weak, error_total=1.0,
                         validation_error=None, n_seeds=4, dem_runs=1, out=Path("o"))
    assert "verdict: these data cannot decide: the model's scatter ..." in said and len(said) <= 20
    assert "9 tests" in text and "sigma3 100-300 kPa" in text
    few = compare_lines(title="KFS", tests=tests[:1], rows=rows[:3], validation_rows=[], adequacy=adeq,
                        error_total=1.0, validation_error=None, n_seeds=1, dem_runs=1, out=Path("o"))
    assert "TMD1 (sigma3 100 kPa, ID0 0.8)" in few[1] and not any("validation" in ln for ln in few)


def test_loop_usage_errors_are_one_line_and_help_is_plain_text():
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[1]
    for cmd in ("compare", "diagnose", "calibrate"):
        r = subprocess.run([sys.executable, "-m", "liquefy.cli", cmd, "MODEL.toml"], capture_output=True, text=True,
                           cwd=root)
        assert r.returncode == 2 and r.stderr.startswith("liquefy: error: ") and len(r.stderr.splitlines()) == 1, r
        h = subprocess.run([sys.executable, "-m", "liquefy.cli", cmd, "--help"], capture_output=True, text=True,
                           cwd=root)
        assert h.returncode == 0 and "`" not in h.stdout and "MEASUREMENTS.toml" in h.stdout, h.stdout
