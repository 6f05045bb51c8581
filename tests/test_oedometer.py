"""The oedometer test kind (src3d/oedometer.py): one module and one entry-point line, run by
`liquefy run`, read from the KFS OE files, compared by the loop. Also: the loop never switches on
the kind (every kind-specific answer comes from the kind's adapter)."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from liquefy import protocols
from liquefy.calibrate import dem, loop
from liquefy.calibrate.measurements import MeasurementError, read_measurements
from liquefy.calibrate.synthetic import write_measurements
from liquefy.laws import ContactModel
from liquefy.sample import make_sample
from src3d.oedometer import loading_branch, oedometer

ROOT = Path(__file__).resolve().parents[1]


def test_the_loop_asks_the_adapter_and_never_the_kind():
    """No `kind ==`, `kind in (...)` or per-kind table in liquefy/calibrate: a new kind is its module."""
    for f in sorted((ROOT / "liquefy" / "calibrate").glob("*.py")):
        text = f.read_text()
        assert not re.search(r"kind\s*(==|!=)\s*[\"']|kind\s+(not\s+)?in\s*[(\[{]\s*[\"']", text), \
            f"{f.name} switches on the test kind"
        for name in ("drained_triaxial", "drained_biaxial", "undrained_triaxial", "cyclic_biaxial",
                     "isotropic_compression", "oedometer"):
            assert f'"{name}"' not in text, f"{f.name} names the kind {name!r}"


def test_the_kind_is_registered_by_its_entry_point_alone():
    from importlib.metadata import entry_points
    eps = {ep.name: ep.value for ep in entry_points(group=protocols.ENTRY_POINT_GROUP)}
    assert eps.get("oedometer") == "src3d.oedometer"
    spec = protocols.get("oedometer")
    assert spec.kind == "oedometer" and spec.adapter is not None and "oedometer" in dem.loop_kinds()
    assert not hasattr(protocols, "BUILTIN")


@pytest.fixture(scope="module")
def small_sample(tmp_path_factory):
    path = tmp_path_factory.mktemp("oed") / "sample.npz"
    make_sample(3, 150, "10 kPa", seed=4, model=ContactModel(params={"friction_deg": 30.0}), cache=path)
    return path


def test_lateral_walls_hold_the_sample_while_the_axial_stress_rises(small_sample, tmp_path):
    sim = make_sample(3, 150, "10 kPa", seed=4, cache=small_sample, model=ContactModel(params={"friction_deg": 30.0}))
    res = oedometer(sim, sigma0=10e3, max_stress=200e3, inertial_number=3e-3, outdir=None, progress=False)
    h = res.history
    assert res.stopped_because == "max_stress"
    assert h["s_a"][-1] >= 200e3 and h["s_a"][0] == pytest.approx(10e3, rel=0.02)
    # no lateral strain: the volumetric strain is the axial strain to rounding
    np.testing.assert_allclose(h["eps_v"], h["eps_a"], atol=1e-9)
    assert np.all(np.diff(h["eps_a"]) > 0) and h["e"][-1] < h["e"][0]
    # a sand at rest: the lateral stress a fraction of the axial one, rising with it
    k0 = h["K0"][len(h["K0"]) // 2:]
    assert np.all((k0 > 0.2) & (k0 < 1.0)), k0
    assert h["s_lat1"][-1] > 3 * h["s_lat1"][0]


def test_max_stress_must_be_above_sigma0():
    with pytest.raises(ValueError, match="max_stress"):
        protocols.get("oedometer").loading({"sigma0": 50e3, "max_stress": 40e3})


def _oe_reader(name):
    # the shape of a KFS OE file: load to 400 kPa, unload, reload (a branch the loop must ignore)
    s = np.array([0, 5, 10, 25, 50, 75, 100, 150, 200, 300, 400, 100, 10, 100, 400.0]) * 1e3
    eps = np.array([0, 0.1, 0.2, 0.35, 0.5, 0.6, 0.7, 0.83, 0.95, 1.08, 1.2, 1.1, 0.95, 1.05, 1.25]) * 1e-2
    return ({"sigma0": 10e3, "e0": 0.74, "ID0": 0.83}, {"axial_stress": s, "axial_strain": eps})


def test_kfs_oedometer_tests_are_read_and_compared_on_their_first_loading_branch(tmp_path):
    p = tmp_path / "MEASUREMENTS.toml"
    p.write_text('[material]\ngsd = "kfs"\n[[tests]]\nname = "OE11"\nkfs = "OE11"\nkfs_density = "ID0"\n')
    t = read_measurements(p, kfs_reader=_oe_reader).tests[0]
    assert t.kind == "oedometer" and t.conditions["sigma0"] == 10e3 and t.conditions["ID0"] == 0.83
    grid = dem.curve_grids(t.kind, t.curve, None, t.conditions)["axial_strain"]
    np.testing.assert_allclose(grid, np.linspace(10e3, 400e3, 9)[1:])
    f = dem.test_features("OE11", t.kind, t.conditions, t.curve, {"axial_strain": grid})
    assert list(f)[0] == "OE11/axial_strain@58.8kPa" and len(f) == 8
    # the strain gained from sigma0 along the loading branch: at 400 kPa 1.2 % - 0.2 %
    assert f["OE11/axial_strain@400kPa"] == pytest.approx(1.0e-2)
    s, eps = loading_branch(t.curve["axial_stress"], t.curve["axial_strain"])
    assert s.max() == 400e3 and len(s) == 11 and eps[-1] == 1.2e-2


def test_a_measured_oedometer_test_without_a_stress_above_sigma0_is_refused(tmp_path):
    (tmp_path / "oe.csv").write_text("s,eps\n0,0\n5,0.1\n8,0.2\n")
    p = tmp_path / "MEASUREMENTS.toml"
    p.write_text('[material]\ngsd = "kfs"\n[[tests]]\nname = "oe"\nkind = "oedometer"\ncurve = "oe.csv"\n'
                 'columns = { axial_stress = "s", axial_strain = "eps" }\nunits = { axial_stress = "kPa", '
                 'axial_strain = "%" }\nsigma0 = "10 kPa"\ne0 = 0.75\n')
    with pytest.raises(MeasurementError, match="sigma0"):
        read_measurements(p)


def _kfs_data_missing() -> bool:
    from src3d import kfs
    try:
        kfs.data_dir()
    except FileNotFoundError:
        return True
    return False


@pytest.mark.skipif(_kfs_data_missing(), reason="KFS data folder not found: set LIQUEFY_KFS_DATA to the "
                    "oedometer/ files of the Wichtmann & Triantafyllidis database (docs/data.md)")
def test_every_kfs_oedometer_file_is_read_with_its_density():
    from src3d import kfs
    names = kfs.available("oedometer")
    assert len(names) >= 10
    ad = protocols.get("oedometer").adapter
    for n in names:
        cond, curve = ad.read_kfs(n)
        assert 0.6 < cond["e0"] < 1.1 and -0.1 < cond["ID0"] < 1.1
        assert curve["axial_stress"].max() == pytest.approx(407.089e3)


def test_compare_runs_an_oedometer_measurement_through_the_loop(tmp_path):
    """Data made by the DEM on another packing (seed 11) at a softer contact modulus: the loop reads
    them, runs the model on its own seeds and reports the strain curve's error, which a stiffer
    model (young 5e8 against 2e8) underestimates at every stress (positive residuals of the data)."""
    data = tmp_path / "data"
    model = {"normal": "linear", "tangential": "coulomb", "params": {"young": 2e8, "friction_deg": 30.0}}
    tests = [{"name": "oe", "kind": "oedometer", "sigma0": 10e3, "compaction_friction_deg": 5.0}]
    meas = write_measurements(data, model, tests, n=100, seed=11, engine={"threads": 1},
                              loading={"inertial_number": 3e-3, "max_stress": 150e3})
    (tmp_path / "MODEL.toml").write_text(
        '[model]\nnormal = "linear"\n[model.params]\nyoung = 5e8\nfriction_deg = 30.0\n'
        '[free]\nyoung = { bounds = [1e8, 2e9], scale = "log" }\n[sample]\nn = 100\nseeds = [1, 2]\n'
        '[engine]\nthreads = 1\n[loading]\ninertial_number = 3e-3\n')
    summary = loop.compare(tmp_path / "MODEL.toml", meas, tmp_path / "out", workers=1, progress=False,
                           log=lambda *a: None)
    feats = summary["tests"]["oe"]["features"]
    assert len(feats) == 8 and all(r["feature"].startswith("axial_strain@") for r in feats)
    # the stiffer model compresses less than the soft data at every stress above the start
    assert all(r["model"] < r["measured"] for r in feats[2:]), feats
    assert math.isfinite(summary["error_total"]) and summary["error_total"] > 0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["command"] == "compare"
