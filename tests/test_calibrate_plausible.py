"""Measurements checked like configs (issue 25): a unit mistake, rows out of order, too few rows or a
bare implausible condition is refused in one line with what was meant; a plausible file never is."""
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from liquefy.calibrate.measurements import MeasurementError, read_measurements, read_model
from liquefy.calibrate.plausible import JITTER_STEPS, MIN_ROWS, MIN_STAGES

ROOT = Path(__file__).resolve().parents[1]


def _kfs_root():
    from src3d import kfs
    try:
        return kfs.data_dir()
    except FileNotFoundError:   # the data are not part of the repository (docs/data.md)
        return None


KFS = _kfs_root()
needs_kfs = pytest.mark.skipif(KFS is None, reason="KFS data folder not found: set LIQUEFY_KFS_DATA (docs/data.md); "
                                                   "the synthetic curves of this file are checked without it")


def dense_curve(n=40):
    """A dense sand's drained curve: axial strain [%], q [kPa], volumetric strain [%] (contraction +)."""
    ea = np.linspace(0.0, 20.0, n)
    q = 300.0 * (1 - np.exp(-ea / 1.5)) * (1 + 0.3 * np.exp(-((ea - 3) / 2) ** 2))
    ev = 0.4 * (1 - np.exp(-ea)) - 0.35 * ea
    return ea, q, ev


def write_test(tmp_path, rows, units='{ axial_strain = "%", q = "kPa", volumetric_strain = "%" }',
               extra="", header="eps_a,q,eps_v"):
    (tmp_path / "d.csv").write_text(header + "\n" + "".join(",".join(f"{v:.6g}" for v in r) + "\n" for r in rows))
    toml = tmp_path / "MEASUREMENTS.toml"
    toml.write_text(textwrap.dedent(f"""
        [material]
        gsd = "kfs"
        [[tests]]
        name = "d100"
        kind = "drained_triaxial"
        sigma3 = "100 kPa"
        e0 = 0.70
        curve = "d.csv"
        columns = {{ axial_strain = "eps_a", q = "q", volumetric_strain = "eps_v" }}
        """) + (f"units = {units}\n" if units else "") + extra)
    return toml


def refused(toml, *words):
    with pytest.raises(MeasurementError) as exc:
        read_measurements(toml)
    msg = str(exc.value)
    assert "\n" not in msg and str(toml) in msg and "'d100'" in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_plausible_csv_in_percent_and_kpa_is_read_in_si(tmp_path):
    rows = np.column_stack(dense_curve())
    t = read_measurements(write_test(tmp_path, rows)).test("d100")
    assert t.curve["axial_strain"].max() == pytest.approx(0.2) and t.curve["q"].max() > 300e3
    assert dict(t.units) == {"axial_strain": "%", "q": "kPa", "volumetric_strain": "%"}


def test_strain_in_percent_without_units_names_the_unit_meant(tmp_path):
    rows = np.column_stack(dense_curve())
    msg = refused(write_test(tmp_path, rows, units='{ q = "kPa", volumetric_strain = "%" }'),
                  "'axial_strain'", "'eps_a' of d.csv", 'did you mean units = { axial_strain = "%" }?')
    assert "allow_implausible = true" in msg


def test_q_in_kpa_without_units_names_the_unit_meant(tmp_path):
    rows = np.column_stack(dense_curve())
    refused(write_test(tmp_path, rows, units='{ axial_strain = "%", volumetric_strain = "%" }'),
            "'q'", "read as", 'did you mean units = { q = "kPa" }?')


def test_q_in_pa_declared_as_kpa_names_the_unit_meant(tmp_path):
    ea, q, ev = dense_curve()
    refused(write_test(tmp_path, np.column_stack([ea, 1e3 * q, ev])), "'q'", 'did you mean units = { q = "Pa" }?')


def test_strain_in_percent_declared_as_percent_of_percent_has_no_guess(tmp_path):
    ea, q, ev = dense_curve()
    msg = refused(write_test(tmp_path, np.column_stack([100 * ea, q, ev])), "'axial_strain'", "2000")
    assert "did you mean" not in msg


def test_swapped_rows_are_refused_and_a_one_step_jitter_is_kept(tmp_path):
    rows = np.column_stack(dense_curve())
    swapped = rows.copy()
    swapped[[5, 25]] = swapped[[25, 5]]
    refused(write_test(tmp_path, swapped), "'axial_strain'", "falls back", "data row", "out of order")
    jitter = rows.copy()
    step = rows[1, 0] - rows[0, 0]
    jitter[10, 0] = rows[9, 0] - 0.9 * step   # a reading a step back, as a transducer jitters
    assert JITTER_STEPS >= 1
    assert read_measurements(write_test(tmp_path, jitter)).test("d100")


def test_too_few_rows_are_refused(tmp_path):
    rows = np.column_stack(dense_curve(MIN_ROWS - 1))
    refused(write_test(tmp_path, rows), f"{MIN_ROWS - 1} data rows along its axial_strain", str(MIN_ROWS))
    assert read_measurements(write_test(tmp_path, np.column_stack(dense_curve(MIN_ROWS))))


def test_an_isotropic_test_of_a_few_stages_is_plausible_and_two_rows_are_not(tmp_path):
    toml = tmp_path / "M.toml"

    def write(p):
        """An isotropic compression from p[0] [kPa] through the stages p, Hertz-like eps_v [-]."""
        ev = 0.002 * (p / p[0]) ** (2 / 3) - 0.002
        (tmp_path / "iso.csv").write_text("p,ev\n" + "".join(f"{a:.6g},{b:.6g}\n" for a, b in zip(p, ev)))
        toml.write_text('[material]\ngsd = "kfs"\n[[tests]]\nname = "d100"\nkind = "isotropic_compression"\n'
                        f'sigma3 = "{p[0]:g} kPa"\ncompaction_friction_deg = 10\ncurve = "iso.csv"\n'
                        'columns = { p = "p", volumetric_strain = "ev" }\nunits = { p = "kPa" }\n')
        return toml
    # the start and five stages, as tests/test_loop.py's Hertz data
    assert read_measurements(write(np.geomspace(20, 1000, 6))).test("d100").curve["p"][-1] == pytest.approx(1e6)
    # a compression curve grows by design: 500 times its start is plausible (the q band does not apply)
    assert read_measurements(write(np.geomspace(10, 5000, 8))).test("d100").curve["p"][-1] == pytest.approx(5e6)
    refused(write(np.geomspace(20, 1000, MIN_STAGES - 1)), f"{MIN_STAGES - 1} data rows", "no shape")


@pytest.mark.parametrize("line, hint", [("sigma3 = 50", 'did you mean "50 kPa"'),
                                        ("sigma3 = 3e9", "write it with its unit")])
def test_a_bare_implausible_sigma3_is_refused(tmp_path, line, hint):
    rows = np.column_stack(dense_curve())
    toml = write_test(tmp_path, rows)
    toml.write_text(toml.read_text().replace('sigma3 = "100 kPa"', line))
    refused(toml, "sigma3", "implausible", hint, "allow_implausible = true")


def test_allow_implausible_reads_the_test_as_written(tmp_path):
    rows = np.column_stack(dense_curve())
    toml = write_test(tmp_path, rows, units="", extra="allow_implausible = true\n")
    toml.write_text(toml.read_text().replace('sigma3 = "100 kPa"', "sigma3 = 50"))
    t = read_measurements(toml).test("d100")
    assert t.conditions["sigma3"] == 50.0 and t.curve["axial_strain"].max() == pytest.approx(20.0)
    toml.write_text(toml.read_text().replace("allow_implausible = true", 'allow_implausible = "yes"'))
    refused(toml, "allow_implausible", "true or false")


def test_a_bare_implausible_cyclic_p0_is_refused(tmp_path):
    c = np.arange(12) / 4
    (tmp_path / "c.csv").write_text("cycle,p,q,g\n" + "".join(f"{x},{30 - x},{10 * (k % 2)},0.001\n"
                                                              for k, x in enumerate(c)))
    toml = tmp_path / "M.toml"
    toml.write_text('[material]\ngsd = "kfs"\n[[tests]]\nname = "d100"\nkind = "cyclic_biaxial"\np0 = 30\n'
                    'q_amp = "10 kPa"\ncompaction_friction_deg = 5\ncurve = "c.csv"\n'
                    'columns = { cycle = "cycle", p = "p", q = "q", shear_strain = "g" }\n'
                    'units = { p = "kPa", q = "kPa" }\n')
    refused(toml, "p0 = 30", 'did you mean "30 kPa"')
    toml.write_text(toml.read_text().replace("p0 = 30\n", 'p0 = "30 kPa"\n'))
    assert read_measurements(toml).test("d100").conditions["p0"] == 30e3


def test_typos_in_measurement_and_model_keys_get_the_closest_key(tmp_path):
    rows = np.column_stack(dense_curve())
    toml = write_test(tmp_path, rows)
    toml.write_text(toml.read_text().replace("sigma3 =", "sigma_3 ="))
    refused(toml, "'sigma_3'", "did you mean 'sigma3'?")
    toml.write_text(toml.read_text().replace("sigma_3 =", "sigma3 =").replace('"drained_triaxial"',
                                                                                '"drained_triaxal"'))
    refused(toml, "did you mean 'drained_triaxial'?")
    model = tmp_path / "MODEL.toml"
    base = '[model]\nnormal = "linear"\n[free]\nfriction_deg = [10.0, 50.0]\n[sample]\nseeds = [1, 2]\n'
    for old, new, hint in (("seeds", "seed", "did you mean 'seeds'?"),
                           ("friction_deg = [", "frction_deg = [", "did you mean 'friction_deg'?"),
                           ("[sample]", "[sampel]", "did you mean 'sample'?")):
        model.write_text(base.replace(old, new, 1))
        with pytest.raises(MeasurementError, match=r"did you mean") as exc:
            read_model(model)
        assert hint in str(exc.value) and "\n" not in str(exc.value)


def test_compare_refuses_an_implausible_file_in_one_line_before_any_run(tmp_path):
    rows = np.column_stack(dense_curve())
    toml = write_test(tmp_path, rows, units='{ q = "kPa", volumetric_strain = "%" }')
    model = tmp_path / "MODEL.toml"
    model.write_text('[model]\nnormal = "linear"\n[sample]\nn = 100\nseeds = [1]\n')
    r = subprocess.run([sys.executable, "-m", "liquefy.cli", "compare", str(model), str(toml), "--out",
                        str(tmp_path / "out"), "--no-progress"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("liquefy: error: "), r.stderr
    assert 'did you mean units = { axial_strain = "%" }?' in lines[0]
    assert not (tmp_path / "out").exists()     # nothing prepared, nothing run


@needs_kfs
def test_every_kfs_file_is_plausible_through_the_shorthand(tmp_path):
    from src3d import kfs
    tests = [f'[[tests]]\nname = "{t}"\nkfs = "{t}"\n' for t in kfs.available("drained")]
    tests += [f'[[tests]]\nname = "{t}"\nkfs = "{t}"\nID0 = 0.8\n' for t in kfs.available("undrained")]
    assert len(tests) == 25 + len(kfs.available("undrained")) and kfs.available("undrained")
    toml = tmp_path / "M.toml"
    toml.write_text('[material]\ngsd = "kfs"\n' + "".join(tests))
    m = read_measurements(toml)
    assert len(m.tests) == len(tests)
    assert all(t.units["q"] == "kPa" and t.units["axial_strain"] == "%" for t in m.tests)


@needs_kfs
def test_every_kfs_drained_file_as_a_users_csv_is_plausible_and_its_unit_slips_are_caught(tmp_path):
    """Each TMD file written as a user would (% and kPa, the file's row order, back-steps and all)."""
    from src3d import kfs
    prog = kfs.test_programme()
    for name in kfs.available("drained"):
        t = kfs.read_drained(name)
        rows = np.column_stack([100 * t.eps1, 1e-3 * t.q, 100 * t.epsv])
        sigma3 = f'sigma3 = "{prog[name].sigma3_0 / 1e3:g} kPa"'

        def write(units):
            toml = write_test(tmp_path, rows, units)
            toml.write_text(toml.read_text().replace('sigma3 = "100 kPa"', sigma3))
            return toml
        assert read_measurements(write('{ axial_strain = "%", q = "kPa", volumetric_strain = "%" }')), name
        # the two slips of issue 25, on every file (the 400 kPa tests peak at q ~ 1.5 MPa: 1.5 kPa if read as Pa)
        refused(write('{ q = "kPa", volumetric_strain = "%" }'), 'did you mean units = { axial_strain = "%" }?')
        refused(write('{ axial_strain = "%", volumetric_strain = "%" }'), 'did you mean units = { q = "kPa" }?')


@needs_kfs
def test_the_examples_in_experiments_are_plausible():
    for toml in sorted((ROOT / "experiments").glob("**/MEASUREMENTS.toml")):
        assert read_measurements(toml).tests, toml
    assert (ROOT / "experiments" / "kfs_loop" / "MEASUREMENTS.toml").exists()


def test_the_models_in_experiments_read_and_let_every_candidate_compete():
    """Every MODEL.toml of experiments/ reads; none of the loop's examples hand-picks its candidates, and those
    that judge a model's adequacy use at least the seeds the gate's size was measured at."""
    from liquefy.calibrate.likelihood import MIN_GATE_SEEDS

    models = sorted((ROOT / "experiments").glob("**/MODEL.toml"))
    assert len(models) >= 4
    for toml in models:
        spec = read_model(toml)
        assert "candidates" not in tomllib.loads(toml.read_text()).get("diagnose", {}), toml
        if toml.parent.name in ("hidden_effect", "kfs_loop", "yade_loop"):
            assert len(spec.sample["seeds"]) >= MIN_GATE_SEEDS, toml
