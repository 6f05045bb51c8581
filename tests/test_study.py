"""study: design generation, a tiny study through the executor with its cache, features.csv, the
SALib sensitivity table, the censored resistance fit, and bad study files."""
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from liquefy.study import StudyError, read_study, run_study
from liquefy.study import design as dsg
from liquefy.study import resistance, sensitivity
from tiny_loop import STUDY_BASE_TEMPLATE

BASE_BIAXIAL = STUDY_BASE_TEMPLATE.format(max_strain=0.05)


def study_file(tmp_path, study: str, params: str, base: str = BASE_BIAXIAL, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(f"[study]\n{study}\n{base}\n[parameters]\n{params}\n")
    return p


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --- designs -----------------------------------------------------------------------------------
def test_oat_points_vary_one_parameter_at_a_time_around_the_base(tmp_path):
    st = read_study(study_file(tmp_path, 'design = "oat"\nseeds = [1, 2]',
                               "friction_deg = [10.0, 25.0, 40.0]\n"      # 25 is the base: not repeated
                               "young = { low = 1e8, high = 1e9, levels = 3, scale = \"log\" }\n"
                               "[parameters.loading]\nsigma3 = [5e4, 2e5]"))
    pts = dsg.points(st)
    assert len(pts) == 1 + 2 + 3 + 2
    assert pts[0].varied == "base"
    assert pts[0].values == {"friction_deg": 25.0, "young": 5e8, "loading.sigma3": 1e5}
    for pt in pts[1:]:
        changed = [k for k, v in pt.values.items() if v != pts[0].values[k]]
        assert changed == [pt.varied]
    assert sorted(pt.values["young"] for pt in pts if pt.varied == "young") == pytest.approx([1e8, 10 ** 8.5, 1e9])
    rs = dsg.runs(st, pts)
    assert len(rs) == 2 * len(pts) and {r.seed for r in rs} == {1, 2}
    cfg = dsg.run_config(st, rs[-1])
    assert cfg["loading"]["sigma3"] == 2e5 and cfg["sample"]["seed"] == 2
    assert cfg["model"]["params"]["friction_deg"] == 25.0


def test_grid_is_every_combination(tmp_path):
    st = read_study(study_file(tmp_path, 'design = "grid"',
                               "friction_deg = [10.0, 40.0]\nyoung = [1e8, 5e8, 1e9]\n"
                               "[parameters.sample]\nn = { low = 40, high = 80, levels = 3 }"))
    pts = dsg.points(st)
    assert len(pts) == 2 * 3 * 3
    combos = {(p.values["friction_deg"], p.values["young"], p.values["sample.n"]) for p in pts}
    assert len(combos) == 18
    assert {p.values["sample.n"] for p in pts} == {40, 60, 80}
    assert all(isinstance(p.values["sample.n"], int) for p in pts)   # an integer key stays an integer
    assert st.seeds == (1,)                                           # the base's [sample] seed


def test_a_study_without_parameters_is_the_base_on_every_seed(tmp_path):
    st = read_study(study_file(tmp_path, 'design = "grid"\nseeds = [3, 1, 2]', ""))
    rs = dsg.runs(st)
    assert st.parameters == () and [r.run_id for r in rs] == ["0000-s3", "0000-s1", "0000-s2"]


def test_latin_hypercube_fills_each_stratum_once_inside_the_bounds(tmp_path):
    n = 12
    st = read_study(study_file(tmp_path, f'design = "lhs"\npoints = {n}\ndesign_seed = 3',
                               "friction_deg = { low = 10.0, high = 40.0 }\n"
                               "young = { low = 1e8, high = 1e10, scale = \"log\" }"))
    pts = dsg.points(st)
    assert len(pts) == n
    f = np.array([p.values["friction_deg"] for p in pts])
    y = np.array([p.values["young"] for p in pts])
    assert f.min() >= 10.0 and f.max() <= 40.0 and y.min() >= 1e8 and y.max() <= 1e10
    # one point in each of the n equal strata of every parameter (in log10 for the log scale)
    for u in ((f - 10.0) / 30.0, (np.log10(y) - 8.0) / 2.0):
        assert sorted(np.floor(u * n).astype(int)) == list(range(n))
    assert [p.values for p in dsg.points(st)] == [p.values for p in pts]   # the design seed fixes it


def test_morris_trajectories_change_one_parameter_per_step(tmp_path):
    st = read_study(study_file(tmp_path, 'design = "morris"\ntrajectories = 5\nmorris_levels = 4',
                               "friction_deg = { low = 10.0, high = 40.0 }\nyoung = { low = 1e8, high = 1e9 }\n"
                               "stiffness_ratio = { low = 0.05, high = 0.5 }"))
    pts = dsg.points(st)
    assert len(pts) == 5 * (3 + 1)
    u = dsg.unit_matrix(st, pts).reshape(5, 4, 3)
    assert np.all(np.count_nonzero(np.diff(u, axis=1), axis=2) == 1)
    assert np.all((u >= 0) & (u <= 1))
    assert all(10.0 <= p.values["friction_deg"] <= 40.0 for p in pts)


# --- a tiny study through the executor -----------------------------------------------------------
@pytest.mark.slow
def test_tiny_study_runs_on_the_pool_caches_and_writes_features(tmp_path):
    path = study_file(tmp_path, 'title = "tiny"\ndesign = "oat"\nseeds = [1, 2]', "friction_deg = [5.0, 45.0]")
    out = tmp_path / "out"
    s1 = run_study(path, out, workers=2, progress=False, log=lambda m: None)
    assert (s1["runs"], s1["computed"], s1["cache_hits"], s1["samples"]) == (6, 6, 0, 2)
    assert s1["failed"] == []
    assert len(list((out / "cache" / "samples").glob("sample-*.npz"))) == 2   # one per seed, shared by the points
    rows = read_csv(out / "features.csv")
    assert [r["run_id"] for r in rows] == ["0000-s1", "0000-s2", "0001-s1", "0001-s2", "0002-s1", "0002-s2"]
    assert list(rows[0])[:5] == ["run_id", "point", "varied", "seed", "friction_deg"]
    for col in ("e0", "E50", "q_peak", "phi_peak_deg", "eps_a_peak", "dilatancy_max", "eps_v_max", "phi_end_deg",
                "stopped_because", "wall_s", "cpu_s"):
        assert col in rows[0]
    assert {r["stopped_because"] for r in rows} == {"max_strain"}
    by = {(float(r["friction_deg"]), int(r["seed"])): r for r in rows}
    for s in (1, 2):
        # the same prepared sample under every law: the same void ratio before shearing (to the 1 % stress tolerance)
        assert float(by[(45.0, s)]["e0"]) == pytest.approx(float(by[(5.0, s)]["e0"]), rel=1e-3)
        # contact friction raises the residual strength (the end-of-test friction angle)
        assert float(by[(45.0, s)]["phi_end_deg"]) > float(by[(5.0, s)]["phi_end_deg"]) + 3.0
        for r in (by[(5.0, s)], by[(45.0, s)]):
            assert 0.0 < float(r["eps_a_peak"]) <= 0.05 + 1e-9 and float(r["q_peak"]) > 0
    for f in ("features.png", "curves.png", "oat_effects.md", "report.md", "points.csv", "design.csv"):
        assert (out / f).is_file()
    assert "friction_deg (5 -> 45)" in (out / "oat_effects.md").read_text()

    # a second invocation computes nothing and writes the same table
    first = (out / "features.csv").read_text()
    s2 = run_study(path, out, workers=2, progress=False, log=lambda m: None)
    assert (s2["computed"], s2["cache_hits"], s2["samples_computed"]) == (0, 6, 0)
    assert (out / "features.csv").read_text().split("\n")[0] == first.split("\n")[0]
    strip = [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in read_csv(out / "features.csv")]
    assert strip == [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows]


@pytest.mark.slow
def test_a_stiffer_law_than_the_samples_gets_its_own_time_step(tmp_path):
    # the sample is compacted with E_c = 5e8 Pa; at 8 times the stiffness its saved step would be above the
    # critical one (the checks refuse it), so every run re-estimates the step for its own law
    base = BASE_BIAXIAL.replace("max_strain = 0.05", "max_strain = 0.01")
    path = study_file(tmp_path, 'design = "oat"', "young = [4e9]", base=base)
    s = run_study(path, tmp_path / "out", workers=1, progress=False, log=lambda m: None)
    rows = read_csv(tmp_path / "out" / "features.csv")
    assert s["failed"] == [] and {r["stopped_because"] for r in rows} == {"max_strain"}
    soft, stiff = sorted(rows, key=lambda r: float(r["young"]))
    # the step is the law's own: dt ~ sqrt(m / k), and both tests last the same physical time (the strain
    # rate comes from the inertial number), so the stiff law takes sqrt(8) times the steps. (E50 is no
    # measure here: these 60 discs peak within the first recorded strains, so it is NaN for both laws.)
    ratio = int(stiff["steps"]) / int(soft["steps"])
    assert ratio == pytest.approx(math.sqrt(4e9 / float(soft["young"])), rel=0.05), (soft, stiff)


@pytest.mark.slow
def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path, monkeypatch):
    from liquefy.study import runs

    real = runs.run_point

    def fails_at_45(cfg, plan, sample_dir):
        if cfg["model"]["params"]["friction_deg"] == 45.0:
            raise RuntimeError("blow-up at particle 7, step 12")
        return real(cfg, plan, sample_dir)

    monkeypatch.setattr(runs, "run_point", fails_at_45)
    base = BASE_BIAXIAL.replace("max_strain = 0.05", "max_strain = 0.01")
    path = study_file(tmp_path, 'design = "oat"', "friction_deg = [45.0]", base=base)
    s = run_study(path, tmp_path / "out", workers=1, progress=False, log=lambda m: None)
    rows = {r["run_id"]: r for r in read_csv(tmp_path / "out" / "features.csv")}
    assert s["failed"] == ["0001-s1"]
    assert rows["0001-s1"]["stopped_because"] == "error: RuntimeError: blow-up at particle 7, step 12"
    assert rows["0001-s1"]["q_peak"] == "nan" and rows["0000-s1"]["stopped_because"] == "max_strain"
    assert "**1 failed**: 0001-s1" in (tmp_path / "out" / "report.md").read_text()


@pytest.mark.slow
def test_tiny_cyclic_study_censors_and_fits_the_resistance_curve(tmp_path):
    """Two amplitudes (CSR 0.05 and 0.2) on two 40-disc samples, 2 cycles: the runs that do not
    liquefy are censored (N_liq NaN), the resistance curve is fitted and drawn.

    Whether one 40-disc sample liquefies within 2 cycles at CSR 0.2 is chaotic: over seeds 1-6
    four did (N_liq 0.10-1.04) and seeds 2 and 3 did not (ru_max 0.11, 0.71), and before the kernels
    were compiled without fastmath the answer for a seed changed with the CPU. What holds for every
    seed is the physics asserted below: the larger amplitude builds more excess pore pressure than
    the smaller (ru_max 0.11-1.0 against 0.01-0.22 over seeds 1-6), and the smaller one liquefies,
    if at all, only after the larger; at CSR 0.05 none of the six liquefied
    (``python benchmarks/tiny_cyclic_study_seeds.py "1, 2, 3, 4, 5, 6" "3e3, 12e3"``). Seed 1
    liquefies at CSR 0.2, so the fit has an uncensored run as well as censored ones."""
    base = """
[base.test]
kind = "cyclic_biaxial"
[base.sample]
n = 40
p0 = 30e3
compaction_friction_deg = 20.0
[base.loading]
q_amp = 6e3
max_cycles = 2.0
post_cycles = 0.0
snapshots_per_cycle = 1
"""
    path = study_file(tmp_path, 'design = "grid"\nseeds = [1, 2]',
                      "[parameters.loading]\nq_amp = [3e3, 12e3]", base=base)
    out = tmp_path / "out"
    s = run_study(path, out, workers=1, progress=False, log=lambda m: None)
    rows = read_csv(out / "features.csv")
    assert len(rows) == 4
    for r in rows:
        assert float(r["CSR"]) == pytest.approx(float(r["loading.q_amp"]) / (2 * 30e3))
        liq = float(r["liquefied"]) == 1.0
        assert liq == math.isfinite(float(r["N_liq"]))                  # NaN exactly when not liquefied
        if liq:
            assert float(r["N_liq"]) <= float(r["cycles_done"]) + 1e-9
        else:
            assert float(r["cycles_done"]) >= 2.0 and float(r["ru_max"]) < 0.95
    by = {(float(r["loading.q_amp"]), int(r["seed"])): r for r in rows}
    for seed in (1, 2):   # more pore pressure at the larger amplitude; the smaller liquefies only later (if at all)
        hi, lo = by[(12e3, seed)], by[(3e3, seed)]
        assert float(hi["ru_max"]) > float(lo["ru_max"]), (hi, lo)
        assert float(lo["liquefied"]) == 0.0 or float(lo["N_liq"]) > float(hi["N_liq"])
    assert any(float(r["liquefied"]) == 1.0 for r in rows) and any(float(r["liquefied"]) == 0.0 for r in rows)
    assert (out / "resistance.png").is_file() and (out / "resistance.md").is_file()
    assert s["resistance"]["groups"][0]["runs"] == 4


@pytest.mark.slow
@pytest.mark.parametrize("design, extra, n_runs", [("lhs", "points = 8", 8), ("morris", "trajectories = 2", 6)])
def test_hypercube_and_morris_studies_write_the_sensitivity_table(tmp_path, design, extra, n_runs):
    base = BASE_BIAXIAL.replace("n = 60", "n = 40").replace("max_strain = 0.05", "max_strain = 0.02")
    path = study_file(tmp_path, f'design = "{design}"\n{extra}\nseeds = [1]',
                      "friction_deg = { low = 10.0, high = 40.0 }\nyoung = { low = 2e8, high = 2e9, scale = \"log\" }",
                      base=base)
    s = run_study(path, tmp_path / "out", workers=1, progress=False, log=lambda m: None)
    assert s["runs"] == n_runs and s["samples"] == 1 and s["sensitivity"] == sensitivity.METHODS[design]
    rows = read_csv(tmp_path / "out" / "sensitivity.csv")
    assert {r["parameter"] for r in rows} == {"friction_deg", "young"}
    assert "q_peak" in {r["feature"] for r in rows}
    key = "S1" if design == "lhs" else "mu_star"
    assert all(math.isfinite(float(r[key])) for r in rows)
    assert "| q_peak |" in (tmp_path / "out" / "sensitivity.md").read_text()


# --- sensitivity -----------------------------------------------------------------------------------
def test_rbd_fast_and_morris_rank_an_analytic_function():
    from scipy.stats import qmc
    from SALib.sample import morris

    f = lambda u: 3.0 * u[:, 0] + 0.0 * u[:, 1] + 1.0 * u[:, 2]      # variance shares 0.9, 0, 0.1
    u = qmc.LatinHypercube(d=3, seed=0).random(60)
    s1 = {r["name"]: r["S1"] for r in sensitivity.analyse("lhs", ["a", "b", "c"], u, f(u))}
    assert s1["a"] == pytest.approx(0.9, abs=0.1) and abs(s1["b"]) < 0.15 and s1["c"] < s1["a"] / 3
    um = morris.sample({"num_vars": 3, "names": list("abc"), "bounds": [[0, 1]] * 3}, 6, num_levels=4, seed=1)
    mr = {r["name"]: r for r in sensitivity.analyse("morris", list("abc"), um, f(um))}
    # a linear function: every elementary effect is its slope per full range, with no spread
    assert [mr[k]["mu_star"] for k in "abc"] == pytest.approx([3.0, 0.0, 1.0])
    assert [mr[k]["sigma"] for k in "abc"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    rows, md = sensitivity.table("morris", list("abc"), um, {"y": f(um), "bad": np.full(len(um), np.nan)})
    assert len(rows) == 3 and "mu* a" in md and "bad: not analysed" in md
    with pytest.raises(ValueError, match="no global sensitivity"):
        sensitivity.analyse("oat", ["a"], u[:, :1], u[:, 0])


# --- the resistance fit --------------------------------------------------------------------------------
@pytest.mark.slow
def test_censored_fit_recovers_b_where_leaving_out_the_censored_tests_is_biased():
    rng = np.random.default_rng(4)
    a, b = 0.35, 0.3
    x = np.repeat([0.1, 0.14, 0.2, 0.3], 30)
    n = (x / a) ** (-1.0 / b) * 10 ** rng.normal(0.0, 0.25, x.size)
    cap = 30.0
    cen = n > cap
    assert 10 < cen.sum() < 40
    nobs = np.where(cen, cap, n)
    fc = resistance.fit_censored(x, nobs, cen, bootstrap=200)
    fl = resistance.fit_liquefied(x, nobs, cen, bootstrap=0)
    assert abs(fc.b - b) < 0.03 and fc.b_ci[0] < b < fc.b_ci[1]
    assert abs(fl.b - b) > 2 * abs(fc.b - b)
    assert (fc.n, fc.n_censored, fl.n) == (x.size, int(cen.sum()), int((~cen).sum()))
    # without censored tests the Tobit fit is least squares
    nc = np.minimum(n, 1e9)
    f0 = resistance.fit_censored(x, nc, np.zeros(x.size, bool), bootstrap=0)
    f1 = resistance.fit_liquefied(x, nc, np.zeros(x.size, bool), bootstrap=0)
    assert (f0.a, f0.b) == pytest.approx((f1.a, f1.b), rel=1e-4)
    one = resistance.fit_censored([0.1, 0.1, 0.2], [30, 30, 5], [True, True, False])
    assert not one.ok and "at least 2" in one.note


# --- bad input -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("study, params, match", [
    ('design = "oat"', "yung = [1e8, 1e9]", r"s\.toml: \[parameters\] yung = \[100000000\.0, 1000000000\.0\]: "
                                           r"'yung' is not a parameter"),
    ('design = "lhs"\npoints = 10', "young = { low = 2e9, high = 1e8 }",
     r"s\.toml: \[parameters\] young: low = 2000000000\.0 must be < high = 100000000\.0"),
    ('design = "sobol"', "young = [1e8]", r"s\.toml: \[study\] design = 'sobol' is not one of \['oat', 'grid', "
                                           r"'lhs', 'morris'\]"),
    ('design = "oat"', "[parameters.loading]\nsigma_3 = [1e5]",
     r"s\.toml: \[parameters\.loading\] sigma_3 = \[100000\.0\]: \[loading\] has no key 'sigma_3'"),
    ('design = "lhs"', "young = { low = 1e8, high = 1e9 }", r"design = 'lhs' needs points"),
    ('design = "lhs"\npoints = 10', "young = [1e8, 1e9]", r"\[parameters\] young: design = 'lhs' samples inside "
                                                           r"bounds"),
    ('design = "oat"', "young = { low = 1e8, high = 1e9 }", r"young: design = 'oat' needs levels"),
    ('design = "oat"\nseeds = []', "young = [1e8]", r"\[study\] seeds = \[\] must be a non-empty list"),
    ('design = "oat"\nsweeps = 3', "young = [1e8]", r"unknown key\(s\) \['sweeps'\] in \[study\]"),
    ('design = "oat"', "[parameters.sample]\nseed = [1, 2]", r"\[parameters\.sample\] seed: cannot be varied"),
    ('design = "lhs"\npoints = 10', "", r"design = 'lhs' needs a \[parameters\] table"),
])
def test_bad_study_files_name_the_file_key_and_value(tmp_path, study, params, match):
    with pytest.raises(StudyError, match=match):
        read_study(study_file(tmp_path, study, params))


def test_out_of_range_values_are_caught_before_any_run(tmp_path):
    path = study_file(tmp_path, 'design = "oat"', "friction_deg = [10.0, 95.0]")
    st = read_study(path)
    with pytest.raises(StudyError, match=r"s\.toml: design point 2 \(friction_deg = 95\): .*friction_deg.*95"):
        dsg.check_points(st, dsg.runs(st))


def test_cli_reports_a_bad_study_in_one_line(tmp_path, capsys):
    from liquefy.cli import main

    path = study_file(tmp_path, 'design = "sobol"', "young = [1e8]")
    assert main(["study", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("liquefy: error: ") and "design = 'sobol'" in err[0]
    assert main(["study", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
