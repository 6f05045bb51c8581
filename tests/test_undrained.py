"""Undrained (constant-volume) triaxial test: the volume, u = p0 - p, the signs of q, contractive
loose and dilative dense samples, the TOML runner, the calibration loop's reader and features."""
import json
import math
import textwrap

import numpy as np
import pytest

from liquefy.calibrate import dem
from liquefy.features import compare_undrained, stress_path_nrmse, undrained_error_table, undrained_features
from liquefy.calibrate.measurements import MeasurementError, read_measurements
from liquefy import constant_volume, io, protocols
from liquefy.laws import ContactModel
from liquefy.sample import prepare_sample
from liquefy.walls import Walls
from src3d import kfs
from src3d.undrained import UndrainedTriaxial, undrained_triaxial

P0 = 1e5
LAW = ContactModel(params={"friction_deg": 30.0})

pytestmark = pytest.mark.usefixtures("one_thread")


def _kfs_or_skip():
    try:
        kfs.data_dir()
    except FileNotFoundError as exc:
        pytest.skip(f"KFS data not available: {exc}")


# ------------------------------------------------------------------------- wall kinematics
@pytest.mark.parametrize("dim", [2, 3])
def test_constant_volume_kinematics_keep_the_volume(dim):
    w = Walls.box(np.zeros(dim), np.array([1.0, 1.3, 0.9][:dim]))
    v0 = w.volume()
    axis = dim - 1
    dt = 1e-3
    for k in range(200):  # compress 2 % per block, then the other way
        constant_volume.set_velocities(w, axis, -0.02 if k < 100 else 0.02, 10 * dt, v0)
        w.pos += w.vel * 10 * dt
        constant_volume.close_volume(w, axis, v0)
        assert w.volume() == pytest.approx(v0, rel=1e-12)
    lengths = w.lengths
    assert lengths[axis] == pytest.approx(0.9 if dim == 3 else 1.3, rel=1e-9)  # back where it started
    if dim == 3:  # the lateral axes keep their ratio (axisymmetric strain)
        assert lengths[1] / lengths[0] == pytest.approx(1.3, rel=1e-12)


def test_two_dimensional_lateral_length_is_area_over_height_exactly():
    # the cyclic biaxial test's formula, bit for bit (its histories did not change)
    lengths = np.array([0.37, 0.41])
    new = constant_volume.lateral_lengths(lengths, 1, 0.4, 0.15)
    assert new[0] == 0.15 / 0.4 and new[1] == 0.4


# ------------------------------------------------------------------------- the protocol
@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    """300 spheres at 100 kPa: loose (compacted at 30 deg) and dense (frictionless compaction)."""
    import numba
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    folder = tmp_path_factory.mktemp("undrained")
    out = {}
    for name, fric in (("loose", 30.0), ("dense", 0.0)):
        out[name] = folder / f"{name}.npz"
        prepare_sample(3, 300, P0, LAW, seed=1, compaction_friction_deg=fric, cache=out[name])
    numba.set_num_threads(old)
    return out


def _run(path, **kw):
    sim = io.load_state(path)
    return undrained_triaxial(sim, p0=P0, max_strain=0.04, record_every=5e-4, progress=False, **kw)


@pytest.mark.slow
def test_volume_constant_and_pore_pressure_bookkeeping(samples, tmp_path):
    res = _run(samples["dense"], outdir=tmp_path)
    h = res.history
    assert res.stopped_because == "max_strain" and h["eps_a"][-1] == pytest.approx(0.04, rel=1e-6)
    assert np.max(np.abs(h["volume"] / h["volume"][0] - 1.0)) < 1e-12
    assert np.max(np.abs(h["eps_v"])) < 1e-12
    # the lateral walls did move: the constant volume is kept, not a box at rest
    assert h["eps_lat"][-1] == pytest.approx(-0.04 / 2, rel=0.1)
    assert res.p0 == pytest.approx(P0, rel=0.01) and h["p"][0] == pytest.approx(res.p0, rel=1e-9)
    np.testing.assert_allclose(h["u"], res.p0 - h["p"], rtol=0, atol=1e-9 * res.p0)
    np.testing.assert_allclose(h["ru"], h["u"] / res.p0, rtol=1e-12)
    # the excess pore pressure of a cell at constant total lateral stress: u + q/3 (3D)
    np.testing.assert_allclose(h["u_cell"], h["u"] + h["q"] / 3.0, rtol=0, atol=1e-6 * res.p0)
    assert (tmp_path / "history.csv").exists() and (tmp_path / "final_state.npz").exists()


@pytest.mark.slow
def test_loose_sample_contracts_dense_sample_dilates(samples):
    loose = _run(samples["loose"]).history
    dense = _run(samples["dense"]).history
    # loose: p' falls (u > 0), to static liquefaction for this packing; q > 0 in compression
    assert loose["p"][-1] < 0.3 * P0 and loose["u"].max() > 0.7 * P0
    # dense: p' rises (negative u) and is still rising at the end, with q far above the loose one
    assert dense["p"][-1] > 2.0 * P0 and dense["u"][-1] < 0
    assert dense["p"][-1] > dense["p"][len(dense["p"]) * 3 // 4]
    assert dense["q"][-1] > 5 * loose["q"][-1]
    late = dense["eps_a"] > 0.002
    assert np.all(dense["q"][late] > 0)


@pytest.mark.slow
def test_extension_gives_negative_q_and_axial_strain(samples):
    h = _run(samples["dense"], direction="extension").history
    late = h["eps_a"] < -0.002
    assert h["eps_a"][-1] == pytest.approx(-0.04, rel=1e-6)
    assert late.sum() > 10 and np.all(h["q"][late] < 0)
    assert np.max(np.abs(h["eps_v"])) < 1e-12
    assert h["s_lat1"][-1] > h["s_a"][-1]


def test_bad_loading_is_named():
    with pytest.raises(ValueError, match=r"\[loading\] direction = 'shear' must be one of"):
        UndrainedTriaxial(direction="shear")
    with pytest.raises(ValueError, match=r"\[loading\] max_strain = 1.5 is outside the allowed range"):
        UndrainedTriaxial(max_strain=1.5)
    assert protocols.get("undrained_triaxial").config_class is UndrainedTriaxial
    assert "undrained_triaxial" in protocols.kinds()


def test_liquefy_run_with_a_tiny_config(tmp_path):
    from liquefy.cli import main
    from liquefy.history import read_history
    cfg = tmp_path / "u.toml"
    cfg.write_text(textwrap.dedent("""
        [test]
        kind = "undrained_triaxial"
        [sample]
        n = 150
        compaction_friction_deg = 10.0
        [model.params]
        friction_deg = 30.0
        [engine]
        threads = 1
        [loading]
        p0 = 50e3
        direction = "extension"
        max_strain = 0.01
        record_every = 1e-3
        snapshot_every = 0.0
    """))
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 0
    h = read_history(tmp_path / "out" / "history.csv")
    assert h["eps_a"][-1] == pytest.approx(-0.01, rel=1e-6)
    assert h["p"][0] == pytest.approx(50e3, rel=0.01) and h["q"][-1] < 0
    assert (tmp_path / "out" / "undrained.png").exists()


@pytest.mark.parametrize("kind,lab,stress", [("undrained_triaxial", "TMU12", 'p0 = 50e3\ndirection = "extension"'),
                                             ("drained_triaxial", "TMD17", "sigma3 = 100e3")])
def test_a_config_with_a_lab_test_writes_the_error_table(tmp_path, kind, lab, stress):
    """[compare] lab scores the run against that KFS test (src3d.triaxial.score_against_lab)."""
    _kfs_or_skip()
    from liquefy.cli import main
    cfg = tmp_path / "c.toml"
    cfg.write_text(textwrap.dedent(f"""
        [test]
        kind = "{kind}"
        [sample]
        n = 80
        compaction_friction_deg = 10.0
        [engine]
        threads = 1
        [compare]
        lab = "{lab}"
        [loading]
        max_strain = 0.01
        record_every = 1e-3
        snapshot_every = 0.0
    """) + stress + "\n")
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 0
    table = (tmp_path / "out" / "errors.md").read_text()
    assert f"| {lab} | NRMSE q(eps_a)" in table
    assert ("NRMSE stress path" in table) == (kind == "undrained_triaxial")
    assert ("peak friction angle" in table) == (kind == "drained_triaxial")


# ------------------------------------------------------------------------- features
def _synthetic(sign=1.0, n=2001):
    """p' = p0 - 4e6 s + 1e8 s^2 (minimum at s = 2 %), q = 4e6 s, s = |eps_a| up to 5 %."""
    s = np.linspace(0.0, 0.05, n)
    return sign * s, sign * 4e6 * s, 2e5 - 4e6 * s + 1e8 * s ** 2


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_phase_transformation_of_an_analytic_curve(sign):
    ea, q, p = _synthetic(sign)
    f = undrained_features(ea, q, p, smooth=0.0)
    assert f["eps_a_pt"] == pytest.approx(sign * 0.02, abs=1e-4)
    assert f["p_pt"] == pytest.approx(2e5 - 4e6 * 0.02 + 1e8 * 0.02 ** 2, rel=1e-6)
    assert f["q_pt"] == pytest.approx(sign * 8e4, rel=1e-3)
    assert f["u_max"] == pytest.approx(2e5 - f["p_pt"], rel=1e-9)
    assert f["q_end"] == pytest.approx(sign * 2e5, rel=1e-6) and f["p_end"] == pytest.approx(2.5e5, rel=1e-3)
    # the mobilised friction angle from the principal stresses: in extension the axial one is the minor
    s_a, s_r = f["p_pt"] + 2 * f["q_pt"] / 3, f["p_pt"] - f["q_pt"] / 3
    assert f["phi_pt_deg"] == pytest.approx(math.degrees(math.asin(abs(s_a - s_r) / (s_a + s_r))), rel=1e-6)


def test_stress_path_distance_is_geometric():
    q = np.linspace(0.0, 4e5, 49)
    p = np.full(49, 3e5)
    assert stress_path_nrmse(p, q, p, q)["nrmse"] == pytest.approx(0.0, abs=1e-12)
    # a vertical path shifted by 3e4 Pa misses every point by 3e4; the box diagonal is 4e5
    r = stress_path_nrmse(p + 3e4, q, p, q)
    assert r["nrmse"] == pytest.approx(3e4 / 4e5, rel=1e-9)
    # the same points reached at other strains do not count: a path travelled faster is no miss
    assert stress_path_nrmse(p[::3], q[::3], p, q)["nrmse"] == pytest.approx(0.0, abs=1e-12)
    # a model path that runs on along the same line to twice the length: its second half misses by
    # 0 to 4e5 (RMS over all model points 4e5 sqrt(1/6)), the measured points do not miss
    r = stress_path_nrmse(np.full(97, 3e5), np.linspace(0.0, 8e5, 97), p, q)
    assert r["meas_to_model"] == pytest.approx(0.0, abs=1e-12)
    assert r["model_to_meas"] == pytest.approx(math.sqrt(1 / 6), rel=0.02)
    assert r["nrmse"] == pytest.approx(math.sqrt(0.5 * r["model_to_meas"] ** 2), rel=1e-9)


def test_compare_undrained_rejects_opposite_directions_and_tables():
    ea, q, p = _synthetic(1.0)
    m = compare_undrained({"eps_a": ea, "q": 1.1 * q, "p": p}, {"eps_a": ea, "q": q, "p": p})
    assert m["q_end_error"] == pytest.approx(2e4, rel=1e-3) and m["p_pt_error"] == pytest.approx(0.0, abs=1.0)
    assert "q at phase transformation" in undrained_error_table({"x": m})
    with pytest.raises(ValueError, match="opposite directions"):
        compare_undrained({"eps_a": -ea, "q": -q, "p": p}, {"eps_a": ea, "q": q, "p": p})


# ------------------------------------------------------------------------- the calibration loop
def _write(tmp_path, body):
    f = tmp_path / "M.toml"
    f.write_text('title = "t"\n[material]\ngsd = "kfs"\nscale = 10.0\n' + textwrap.dedent(body))
    return f


def test_kfs_undrained_shorthand_needs_a_density(tmp_path):
    _kfs_or_skip()
    m = read_measurements(_write(tmp_path, """
        [[tests]]
        name = "u12"
        kfs = "TMU12"
        ID0 = 0.8
        [[tests]]
        name = "u6"
        kfs = "TMU6"
        kind = "undrained_triaxial"
        e0 = 0.7
    """))
    t = m.test("u12")
    assert t.kind == "undrained_triaxial" and t.source == "kfs:TMU12"
    assert t.conditions["direction"] == "extension" and t.conditions["ID0"] == 0.8
    lab = kfs.read_undrained("TMU12")
    assert t.conditions["p0"] == pytest.approx(lab.p[0])
    np.testing.assert_array_equal(t.curve["q"], lab.q)
    assert m.test("u6").conditions["direction"] == "compression"
    with pytest.raises(MeasurementError, match=r"'u'.*'e0'.*carry no void ratio"):
        read_measurements(_write(tmp_path, '[[tests]]\nname = "u"\nkfs = "TMU2"\n'))
    with pytest.raises(MeasurementError, match=r"'u'.*'p0'.*gives the curve and conditions itself"):
        read_measurements(_write(tmp_path, '[[tests]]\nname = "u"\nkfs = "TMU2"\nID0 = 0.5\np0 = 1e5\n'))
    with pytest.raises(MeasurementError, match=r"'u'.*'kind'.*TMU2.*undrained_triaxial"):
        read_measurements(_write(tmp_path, '[[tests]]\nname = "u"\nkfs = "TMU2"\nkind = "drained_triaxial"\n'
                                           'ID0 = 0.5\n'))


def test_undrained_csv_test_direction_is_checked(tmp_path):
    rows = "".join(f"{-0.5 * k:g},{-60 - 5 * k},{110 + 5 * k}\n" for k in range(3, 10))  # >= MIN_ROWS rows
    (tmp_path / "c.csv").write_text("eps,q,p\n0,0,100\n-0.5,-40,95\n-1,-60,110\n" + rows)
    body = """
        [[tests]]
        name = "x"
        kind = "undrained_triaxial"
        curve = "c.csv"
        columns = { axial_strain = "eps", q = "q", p = "p" }
        units = { axial_strain = "%", q = "kPa", p = "kPa" }
        p0 = 100e3
        compaction_friction_deg = 5.0
    """
    t = read_measurements(_write(tmp_path, body)).test("x")
    assert t.conditions["direction"] == "extension" and t.curve["p"][2] == pytest.approx(110e3)
    with pytest.raises(MeasurementError, match=r"'x'.*'direction'.*the curve's axial strain is a extension"):
        read_measurements(_write(tmp_path, body + 'direction = "compression"\n'))
    with pytest.raises(MeasurementError, match=r"'x'.*'p0'.*missing"):
        read_measurements(_write(tmp_path, body.replace("p0 = 100e3", "")))


def test_loop_job_and_features_of_an_extension_test(tmp_path):
    model = {"normal": "linear", "tangential": "coulomb", "params": {"friction_deg": 30.0}}
    cond = {"p0": 1e5, "direction": "extension", "compaction_friction_deg": 0.0}
    material = {"gsd": "kfs", "scale": 10.0, "density": 2660.0}
    r = dem.run_test(model, "undrained_triaxial", cond, material, 120, 1, {"threads": 1}, {"max_strain": 0.01},
                     tmp_path)
    c = r["curves"]
    assert set(c) == {"axial_strain", "q", "p", "pore_pressure"}
    assert c["axial_strain"][-1] == pytest.approx(-0.01, rel=1e-6) and c["q"][-1] < 0
    grid = dem.curve_grids("undrained_triaxial", c)
    assert np.all(grid["q"] > 0) and grid["q"][-1] == pytest.approx(0.01, rel=1e-6)
    f = dem.test_features("t", "undrained_triaxial", cond, c, grid)
    assert {f"t/{k}" for k in dem.adapter_of("undrained_triaxial").residual_keys} <= set(f)
    # the last curve point sits at the end of the test, 1 % strain along the extension
    assert f["t/q@1%"] == pytest.approx(c["q"][-1], rel=1e-6)


@pytest.mark.slow
def test_a_loose_relative_density_is_prepared_from_the_e_max_friction(tmp_path):
    # ID0 = 0.1 lies above the porosity of the 30 deg compaction of this cloud, so REFD from 30 deg
    # cannot reach it: it starts again from 60 deg. Which clouds of 300 spheres are that dense at 30 deg
    # is chance (ID -0.13 to 0.37 over seeds 1-6 since the kernels lost fastmath; seed 1, the cloud
    # of this test before, is at -0.07 now and was at 0.15 with fastmath on the machine the test was
    # written on): seed 2 (0.16) is, and its REFD ends at 34 deg
    seed = 2
    material = {"gsd": "kfs", "scale": 10.0, "density": 2660.0}
    path, info = dem.prepared_sample(material, "undrained_triaxial", {"p0": 2e5, "ID0": 0.1}, 300, seed,
                                     sample_dir=tmp_path)
    _, at30 = dem.prepared_sample(material, "undrained_triaxial", {"p0": 2e5, "compaction_friction_deg": 30.0},
                                  300, seed, sample_dir=tmp_path)
    limits = json.loads(dem.limits_path(material, "undrained_triaxial", {"p0": 2e5}, 300, seed,
                                        sample_dir=tmp_path).read_text())
    assert (limits["e_max"] - at30["e0"]) / (limits["e_max"] - limits["e_min"]) > 0.1 + 0.01  # the premise
    assert path.exists() and info["compaction_friction_deg"] > 30.0
    # where REFD stops (tests/test_prepare.py): within ID_tol (0.01) of ID0 on the loose side, or past
    # it by a collapse. Seeds 1-8 of these 300 spheres, each rule: REFD to 0.1 ended at ID 0.09-0.18
    # (bound step) and 0.10-0.19 (per-axis step), and the 30 deg compaction itself scatters from ID
    # -0.18 to 0.52 at this size, so it is no yardstick for the loose sample
    # (python benchmarks/refd_overshoot.py --loose --seeds 1 2 3 4 5 6 7 8 --rule bound / per_axis).
    assert 0.1 - 0.011 <= info["ID"] <= 0.1 + 0.15, info


def test_a_deposit_of_the_models_own_grains_is_looser_and_contracts(tmp_path):
    # moist tamping with the model's law (rolling resistance) against the loop's compaction law
    # (linear + Coulomb), the same cloud of 300 spheres: the rolling-resistant deposit stands looser
    # and its p' falls under undrained shear. Seeds 1-3: e0 0.96-1.03 against 0.85-0.88; the lowest p'
    # within 3 % strain 0-0.81 p0 against 0.94-1.00 p0; seed 1 has the widest margin
    model = {"normal": "linear", "tangential": "coulomb", "rolling": "rolling",
             "params": {"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0, "rolling_stiffness": 0.15,
                        "rolling_coefficient": 0.5}}
    material = {"gsd": "kfs", "scale": 10.0, "density": 2660.0}
    cond = {"p0": 2e5, "preparation": "moist_tamping", "direction": "compression"}
    kind, n, seed = "undrained_triaxial", 300, 1
    # the default is the compaction law, under the key every sample had before the option
    assert dem.sample_inputs(material, kind, cond, n, seed, 0.2)["compaction_model"] == dem.COMPACTION_MODEL
    _, plain = dem.prepared_sample(material, kind, cond, n, seed, sample_dir=tmp_path)
    _, own = dem.prepared_sample(material, kind, cond, n, seed, sample_dir=tmp_path, prepared_with=model,
                                 find_limits=True)
    assert own["e0"] > plain["e0"] + 0.05, (own, plain)
    limits = json.loads(dem.limits_path(material, kind, cond, n, seed, sample_dir=tmp_path,
                                        prepared_with=model).read_text())
    assert own["e0"] > limits["e_max"]   # looser than the loosest compaction of the same spheres
    loading = {"max_strain": 0.03}
    p_plain = dem.run_test(model, kind, cond, material, n, seed, {"threads": 1}, loading, tmp_path)["curves"]["p"]
    p_own = dem.run_test(model, kind, cond, material, n, seed, {"threads": 1}, loading, tmp_path,
                         prepared_with=model)["curves"]["p"]
    assert min(p_plain) > 0.9 * cond["p0"] and min(p_own) < 0.5 * cond["p0"]


def test_the_loop_prepares_with_the_starting_models_law_when_asked(tmp_path):
    # [sample] prepared_with = "model": the loop's samples and runs carry the MODEL.toml law (not the
    # fitted parameters); the default keeps the compaction law and the keys of every earlier cache
    from liquefy.calibrate.loop import Loop
    from liquefy.calibrate.measurements import MeasurementError, read_model
    model = tmp_path / "MODEL.toml"
    body = textwrap.dedent("""
        [model]
        normal = "linear"
        rolling = "rolling"
        [model.params]
        friction_deg = 30.0
        rolling_coefficient = 0.5
        [free]
        friction_deg = [10.0, 50.0]
        [sample]
        n = 60
        seeds = [1, 2]
        {extra}
        """)
    meas = tmp_path / "MEASUREMENTS.toml"
    (tmp_path / "c.csv").write_text("eps,q,p\n" + "".join(f"{0.1 * k:g},{1 + 10 * k},100\n" for k in range(12)))
    meas.write_text(textwrap.dedent("""
        [material]
        density = 2660.0
        gsd = "kfs"
        scale = 10.0
        [[tests]]
        name = "u"
        kind = "undrained_triaxial"
        p0 = 1e5
        compaction_friction_deg = 30.0
        curve = "c.csv"
        columns = { axial_strain = "eps", q = "q", p = "p" }
        units = { axial_strain = "%", q = "kPa", p = "kPa" }
        """))
    model.write_text(body.format(extra='prepared_with = "grains"'))
    with pytest.raises(MeasurementError, match="sample.prepared_with.*'compaction', 'model'.*'grains'"):
        read_model(model)
    for extra, law in (("", None), ('prepared_with = "model"', "model")):
        model.write_text(body.format(extra=extra))
        loop = Loop.open(model, meas, tmp_path / f"out{law}", workers=1, progress=False, log=lambda m: None)
        job = loop.jobs(loop.start_version().model(params={"friction_deg": 20.0}), loop.measurements.tests)[0]
        if law is None:
            assert loop.prepared_with is None and "prepared_with" not in job.kwargs
        else:
            # the starting model's law (friction 30, rolling), not the point being run (friction 20)
            assert job.kwargs["prepared_with"]["rolling"] == "rolling"
            assert job.kwargs["prepared_with"]["params"]["friction_deg"] == 30.0
            assert job.inputs["prepared_with"] == job.kwargs["prepared_with"]
        loop.executor.close()


def _undrained_kfs_script():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "experiments" / "undrained_kfs.py"
    spec = importlib.util.spec_from_file_location("undrained_kfs_script", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_undrained_comparisons_contraction_and_static_liquefaction_rule():
    script = _undrained_kfs_script()
    # a collapse: p' from 100 to 2 kPa, q from a peak of 56 to 2 kPa; a contraction that turns and dilates
    collapse = {"p0_sim": 1e5, "p_pt_sim": 2e3, "q_end_sim": 2e3, "q_peak_pre_pt_sim": 56e3, "p_end_sim": 2e3,
                "p0_lab": 1e5, "p_pt_lab": 10e3, "q_end_lab": 600e3, "q_peak_pre_pt_lab": 20e3, "p_end_lab": 500e3}
    m = script.with_contraction(collapse)
    assert m["p_fall_sim"] == pytest.approx(98e3) and m["p_fall_lab"] == pytest.approx(90e3)
    assert m["fall_ratio"] == pytest.approx(98 / 90)
    assert m["liquefied_sim"] == 1.0 and m["liquefied_lab"] == 0.0
    # q that stays at a third of its peak is not static liquefaction, however low p' falls
    assert script.with_contraction({**collapse, "q_end_sim": 19e3})["liquefied_sim"] == 0.0
    # a lab that does not contract has no ratio
    assert math.isnan(script.with_contraction({**collapse, "p_pt_lab": 1e5})["fall_ratio"])
    agg = {"TMU2": {"a": {**m, "p0_lab": 1e5}, "b": {**m, "p_fall_sim": 10e3, "liquefied_sim": 0.5}}}
    table = script.contraction_table(agg, ["TMU2"], {"TMU2": {"a": {}, "b": {}}})
    assert "| TMU2 | 100 | 90 | no | 98 (**1.09**) SL | 10 (0.11) sl |" in table


def test_the_loop_knows_an_undrained_run_that_liquefies_statically_by_the_comparisons_rule():
    """The undrained kind's outcome is the comparison's static-liquefaction rule applied to the same
    features: a curve whose q and p' collapse after a peak liquefies, one that dilates does not."""
    from src3d.undrained import UndrainedAdapter
    a = UndrainedAdapter()
    eps = np.linspace(0.0, 0.2, 401)
    q_col = 60e3 * np.minimum(eps / 0.01, 1.0) * np.clip((0.1 - eps) / 0.09, 0.0, 1.0)   # peak, then to 0
    p_col = 100e3 * np.clip(1.0 - eps / 0.1, 0.0, 1.0) + 100.0
    q_dil = 60e3 * np.minimum(eps / 0.01, 1.0) + 2e6 * np.maximum(eps - 0.02, 0.0)
    p_dil = 100e3 - 30e3 * np.minimum(eps / 0.02, 1.0) + 2e6 * np.maximum(eps - 0.02, 0.0)
    cond = {"p0": 100e3, "direction": "compression"}
    assert a.outcome_name == "liquefies statically"
    assert a.outcome(a.scalar_features(cond, {"axial_strain": eps, "q": q_col, "p": p_col}))
    assert not a.outcome(a.scalar_features(cond, {"axial_strain": eps, "q": q_dil, "p": p_dil}))


def test_the_undrained_comparison_runs_a_test_at_the_classes_its_config_names():
    script = _undrained_kfs_script()
    classes = {"loose": {"ID0": 0.2}, "tamped": {"preparation": "moist_tamping"}, "dense": {"ID0": 0.8}}
    u = {"classes_for": {"TMU-MT*": ["loose", "tamped"], "TMU6": ["dense"]}}
    assert list(script.classes_of(u, classes, "TMU-MT4")) == ["loose", "tamped"]
    assert list(script.classes_of(u, classes, "TMU6")) == ["dense"]
    assert list(script.classes_of(u, classes, "TMU2")) == ["loose", "tamped", "dense"]
    with pytest.raises(ValueError, match=r"classes_for 'TMU6': \['pluviated'\] not in density_classes"):
        script.classes_of({"classes_for": {"TMU6": ["pluviated"]}}, classes, "TMU6")
    assert script.label({"preparation": "air_pluviation", "pluviation_height": 0.0, "prepared_with": "model"}) == \
        "air pluviation, pluviation height 0.0, prepared with the model's law"
