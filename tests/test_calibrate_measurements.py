"""liquefy.calibrate.measurements: reading MEASUREMENTS.toml / MODEL.toml and each reading error."""
import textwrap

import numpy as np
import pytest

from liquefy.calibrate import measurements as M
from liquefy.calibrate.measurements import MeasurementError, read_measurements, read_model
from tiny_loop import LINEAR_MODEL, MEASUREMENTS_TEMPLATE

CSV = """# dense sample, drained, 100 kPa
axial_strain,q_kPa,volumetric_strain
0.0,0.0,0.0
0.5,80.0,0.1
1.0,120.0,-0.2
2.0,150.0,-1.0
3.0,160.0,-1.8
4.0,158.0,-2.4
5.0,152.0,-2.9
6.0,148.0,-3.2
7.0,146.0,-3.4
8.0,145.0,-3.5
"""

GOOD = MEASUREMENTS_TEMPLATE.format(curve="data/plain_100.csv") + "noise = { q_peak = 5e3 }\n"


def write(tmp_path, text, csv=CSV, name="MEASUREMENTS.toml"):
    (tmp_path / "data").mkdir(exist_ok=True)
    (tmp_path / "data" / "plain_100.csv").write_text(csv)
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_reads_curve_in_si_relative_to_the_file(tmp_path, monkeypatch):
    p = write(tmp_path, GOOD)
    monkeypatch.chdir("/")   # paths are relative to the file, not to the working directory
    m = read_measurements(p)
    t = m.test("s100")
    assert m.title == "dense, drained" and m.material.gsd == "kfs" and m.material.scale == 10.0
    assert t.kind == "drained_triaxial" and t.role == "calibration"
    assert t.conditions["sigma3"] == 100e3 and t.conditions["e0"] == 0.7613
    np.testing.assert_allclose(t.curve["q"][:4], [0, 80e3, 120e3, 150e3])
    np.testing.assert_allclose(t.curve["axial_strain"][:4], [0, 0.005, 0.01, 0.02])
    np.testing.assert_allclose(t.curve["volumetric_strain"][:4], [0, 0.001, -0.002, -0.01])
    assert dict(t.noise) == {"q_peak": 5e3}
    with pytest.raises(TypeError):
        t.conditions["sigma3"] = 1.0   # frozen


def _expect(tmp_path, text, *words, csv=CSV, **kw):
    p = write(tmp_path, text, csv)
    with pytest.raises(MeasurementError) as exc:
        read_measurements(p, **kw)
    msg = str(exc.value)
    assert str(p) in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_missing_column(tmp_path):
    # mapped to a header the CSV lacks
    _expect(tmp_path, GOOD.replace('q = "q_kPa"', 'q = "deviator"'), "s100", "columns.q", "deviator")
    # a column the kind needs is not mapped
    _expect(tmp_path, GOOD.replace(', volumetric_strain = "volumetric_strain" }', " }")
            .replace(', volumetric_strain = "%"', ""), "s100", "columns.volumetric_strain")


def test_curve_with_nan(tmp_path):
    _expect(tmp_path, GOOD, "s100", "columns.q", "NaN", csv=CSV.replace("120.0", "nan"))
    _expect(tmp_path, GOOD, "s100", "columns.q", csv=CSV.replace("120.0", ""))


def test_unknown_kind_and_the_accepted_kinds(tmp_path):
    _expect(tmp_path, GOOD.replace('"drained_triaxial"', '"drained_triax"'), "s100", "kind", "drained_triax")
    # the caller may restrict the kinds: then the registry's set no longer applies
    _expect(tmp_path, GOOD, "s100", "kind", "drained_triaxial", kinds=["cyclic_biaxial"])
    assert read_measurements(write(tmp_path, GOOD), kinds=["drained_triaxial"]).tests[0].kind == "drained_triaxial"
    # by default every registered kind with a loop adapter, and nothing else
    assert {"drained_triaxial", "drained_biaxial", "undrained_triaxial", "cyclic_biaxial",
            "isotropic_compression"} <= M.allowed_kinds() and "limit_void_ratios" not in M.allowed_kinds()


@pytest.mark.parametrize("e0", ["0.0", "5.0", "-0.3", "7"])
def test_e0_outside_0_5(tmp_path, e0):
    _expect(tmp_path, GOOD.replace("e0 = 0.7613", f"e0 = {e0}"), "s100", "'e0'", "(0.0, 5.0)")


def test_unknown_keys_are_errors(tmp_path):
    _expect(tmp_path, GOOD.replace("role =", "rol ="), "s100", "'rol'")
    _expect(tmp_path, GOOD.replace("scale = 10.0", "scale = 10.0\nsclae = 3"), "sclae")
    _expect(tmp_path, GOOD.replace('title =', 'titel ='), "titel")
    _expect(tmp_path, GOOD.replace('units = { q = "kPa"', 'units = { q = "MPa"'), "s100", "units.q", "MPa")


def test_density_and_role_checks(tmp_path):
    _expect(tmp_path, GOOD.replace("e0 = 0.7613", "e0 = 0.7613\nID0 = 0.8"), "s100", "exactly one")
    _expect(tmp_path, GOOD.replace('role = "calibration"', 'role = "test"'), "s100", "role")
    _expect(tmp_path, GOOD.replace("sigma3 = 100e3\n", ""), "s100", "sigma3")
    second = GOOD[GOOD.index("[[tests]]"):]
    _expect(tmp_path, GOOD + second, "s100", "duplicate")


def test_cyclic_test_columns_and_conditions(tmp_path):
    csv = "cycle,p,q,shear_strain\n" + "".join(f"{c / 4:g},{30 - c},{10 * (c % 2)},{0.001 * (c % 2)}\n"
                                                for c in range(10))
    text = """
    [material]
    diameters = [0.04, 0.05, 0.06, 0.075]
    passing = [0, 0.3, 0.7, 1]
    by = "number"
    [[tests]]
    name = "cyc"
    kind = "cyclic_biaxial"
    p0 = 30e3
    q_amp = 10e3
    mode = "stress"
    compaction_friction_deg = 5
    curve = "data/plain_100.csv"
    columns = { cycle = "cycle", p = "p", q = "q", shear_strain = "shear_strain" }
    units = { p = "kPa", q = "kPa" }
    role = "validation"
    """
    m = read_measurements(write(tmp_path, text, csv))
    t = m.tests[0]
    assert m.material.by == "number" and m.material.diameters[-1] == 0.075
    assert t.role == "validation" and t.conditions["q_amp"] == 10e3
    np.testing.assert_allclose(t.curve["p"][:3], [30e3, 29e3, 28e3])
    _expect(tmp_path, text.replace(', shear_strain = "shear_strain"', ""), "cyc", "columns.shear_strain", csv=csv)
    _expect(tmp_path, text.replace("q_amp = 10e3", "q_amp = 10e3\ngamma_amp = 0.08"), "cyc", "q_amp", csv=csv)


def test_kfs_shorthand_uses_the_reader(tmp_path):
    seen = []

    def reader(name):
        seen.append(name)
        return {"sigma3": 99.6e3, "e0": 0.76}, {"axial_strain": np.linspace(0, 0.1, 10), "q": np.linspace(0, 1e5, 10),
                                                "volumetric_strain": np.zeros(10)}

    text = '[material]\ngsd = "kfs"\n[[tests]]\nname = "TMD17"\nkfs = "TMD17"\n'
    t = read_measurements(write(tmp_path, text), kfs_reader=reader).tests[0]
    assert seen == ["TMD17"] and t.kind == "drained_triaxial" and t.conditions["sigma3"] == 99.6e3
    assert t.source == "kfs:TMD17"
    _expect(tmp_path, text + "e0 = 0.7\n", "TMD17", "'e0'", "kfs", kfs_reader=reader)


def _kfs_data_missing() -> bool:
    from src3d import kfs
    try:
        kfs.data_dir()
    except FileNotFoundError:  # the data folder (../shared/data/kfs or $LIQUEFY_KFS_DATA) is outside the repo
        return True
    return False


@pytest.mark.skipif(_kfs_data_missing(), reason="KFS data folder not found: set LIQUEFY_KFS_DATA or check out "
                    "beside ../shared/data/kfs (the shorthand with an injected reader is tested above)")
def test_kfs_shorthand_default_reader_reads_src3d_kfs(tmp_path):
    from src3d import kfs

    text = '[material]\ngsd = "kfs"\n[[tests]]\nname = "d100"\nkfs = "TMD17"\n'
    t = read_measurements(write(tmp_path, text)).tests[0]
    ref = kfs.read_drained("TMD17")
    np.testing.assert_array_equal(t.curve["q"], ref.q)
    assert t.conditions["e0"] == pytest.approx(kfs.test_programme()["TMD17"].e0)


MODEL = LINEAR_MODEL + """[free]
friction_deg = [10.0, 50.0]
young = { bounds = [1e8, 5e9], scale = "log" }
[sample]
n = 1000
seeds = [1, 2]
[engine]
damping = 0.2
[loading]
inertial_number = 1e-3
max_strain = 0.2
[diagnose]
candidates = ["rolling", "hertz"]
"""


def test_model_toml(tmp_path):
    p = tmp_path / "MODEL.toml"
    p.write_text(MODEL)
    s = read_model(p)
    assert s.model["normal"] == "linear" and s.model["params"]["young"] == 5e8
    assert [(f.name, f.low, f.high, f.scale) for f in s.free] == [
        ("friction_deg", 10.0, 50.0, "lin"), ("young", 1e8, 5e9, "log")]
    assert s.sample["seeds"] == (1, 2) and s.candidates == ("rolling", "hertz")
    assert s.loading["max_strain"] == 0.2 and s.engine["damping"] == 0.2
    assert s.max_seeds is None     # diagnose's second look at its default cap
    p.write_text(MODEL + "max_seeds = 8\n")
    assert read_model(p).max_seeds == 8


@pytest.mark.parametrize("old,new,words", [
    ("friction_deg = [10.0, 50.0]", "friction_deg = [50.0, 10.0]", ("free.friction_deg", "low")),
    ("bounds = [1e8, 5e9], scale = \"log\"", "bounds = [-1.0, 5e9], scale = \"log\"", ("free.young", "log")),
    ("scale = \"log\"", "scale = \"ln\"", ("free.young.scale",)),
    ("max_strain = 0.2", "max_strian = 0.2", ("max_strian",)),
    ("normal = \"linear\"", "normal = \"linear\"\nnormall = \"hertz\"", ("model", "normall")),
    ("seeds = [1, 2]", "seeds = [1, 1]", ("sample.seeds",)),
    ("[diagnose]", "[diagnosis]", ("diagnosis",)),
    ("[diagnose]", "[diagnose]\nmax_seeds = 1000", ("diagnose.max_seeds", "[0, 256]", "1000")),
    ("[diagnose]", "[diagnose]\nmax_seeds = 8.5", ("diagnose.max_seeds", "8.5")),
    ("n = 1000", "n = 1000\nprepared_with = \"grains\"", ("sample.prepared_with", "'model'", "'grains'")),
])
def test_model_toml_errors(tmp_path, old, new, words):
    p = tmp_path / "MODEL.toml"
    assert old in MODEL
    p.write_text(MODEL.replace(old, new))
    with pytest.raises(MeasurementError) as exc:
        read_model(p)
    for w in (str(p),) + words:
        assert w in str(exc.value), str(exc.value)


def test_specs_are_read_only_and_picklable(tmp_path):
    import pickle

    t = read_measurements(write(tmp_path, GOOD)).tests[0]
    back = pickle.loads(pickle.dumps(t))
    assert back.conditions == t.conditions and np.array_equal(back.curve["q"], t.curve["q"])
    with pytest.raises(TypeError):
        back.conditions.update(sigma3=1.0)
    with pytest.raises(ValueError):
        t.curve["q"][0] = 1.0
    p = tmp_path / "MODEL.toml"
    p.write_text(MODEL)
    s = pickle.loads(pickle.dumps(read_model(p)))
    assert s.model["params"]["friction_deg"] == 30.0
    from liquefy.laws import ContactModel

    assert ContactModel.from_dict(s.model).params["young"] == 5e8


def test_kfs_density_chooses_the_lab_state(tmp_path):
    def reader(name):
        return ({"sigma3": 100.2e3, "e0": 0.9753, "ID0": 0.209},
                {"axial_strain": np.linspace(0, 0.1, 10), "q": np.linspace(0, 1e5, 10), "volumetric_strain": np.zeros(10)})

    text = '[material]\ngsd = "kfs"\n[[tests]]\nname = "TMD2"\nkfs = "TMD2"\n'
    by_e0 = read_measurements(write(tmp_path, text), kfs_reader=reader).tests[0].conditions
    assert by_e0["e0"] == 0.9753 and "ID0" not in by_e0
    by_id = read_measurements(write(tmp_path, text + 'kfs_density = "ID0"\n'), kfs_reader=reader).tests[0].conditions
    assert by_id["ID0"] == 0.209 and "e0" not in by_id and by_id["sigma3"] == 100.2e3
    _expect(tmp_path, text + 'kfs_density = "Dr"\n', "TMD2", "kfs_density", "'Dr'", kfs_reader=reader)
    _expect(tmp_path, text + 'kfs_density = "ID0"\nID0 = 0.5\n', "TMD2", "ID0", kfs_reader=reader)
