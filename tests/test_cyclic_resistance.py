"""A measured cyclic resistance curve (kind cyclic_resistance, liquefy/cyclic_resistance.py): read
from MEASUREMENTS.toml with its checks, run by the DEM on copies of one sample, compared by the loop."""
from __future__ import annotations

import math

import numpy as np
import pytest

from liquefy import protocols
from liquefy.calibrate import dem, loop
from liquefy.calibrate.measurements import MeasurementError, read_measurements
from liquefy.calibrate.synthetic import write_measurements
from liquefy.cyclic_resistance import CyclicResistance, resistance_curve
from liquefy.laws import ContactModel
from liquefy.sample import make_sample

TOML = """[material]
gsd = "kfs"
[[tests]]
name = "lab"
kind = "cyclic_resistance"
curve = "csr.csv"
columns = {{ CSR = "CSR", N = "N" }}
p0 = "30 kPa"
compaction_friction_deg = 10.0
"""


def _write(tmp_path, rows):
    (tmp_path / "csr.csv").write_text("CSR,N\n" + "".join(f"{a},{b}\n" for a, b in rows))
    p = tmp_path / "MEASUREMENTS.toml"
    p.write_text(TOML.format())
    return p


def test_a_measured_curve_is_read_and_compared_as_log_n_at_each_csr(tmp_path):
    t = read_measurements(_write(tmp_path, [(0.25, 3.0), (0.12, 40.0), (0.18, 10.0)])).tests[0]
    assert t.kind == "cyclic_resistance" and t.conditions["p0"] == 30e3
    grid = dem.curve_grids(t.kind, t.curve, None, t.conditions)
    f = dem.test_features("lab", t.kind, t.conditions, t.curve, grid)
    assert f == {"lab/log10_N@CSR=0.12": pytest.approx(math.log10(40)), "lab/log10_N@CSR=0.18": pytest.approx(1.0),
                 "lab/log10_N@CSR=0.25": pytest.approx(math.log10(3))}
    ld = dem.adapter_of(t.kind).loading({"max_cycles": 30, "max_strain": 0.1}, t.curve, grid)
    assert ld == {"max_cycles": 30, "csr": [0.12, 0.18, 0.25]}


@pytest.mark.parametrize("rows, key, words", [
    ([(12.0, 40.0), (25.0, 3.0)], "columns.CSR", "per cent"),
    ([(0.12, 40.0), (0.25, 0.0)], "columns.N", "positive"),
    ([(0.12, 40.0), (0.12, 30.0)], "columns.CSR", "once"),
])
def test_a_curve_that_cannot_be_a_resistance_curve_is_refused(tmp_path, rows, key, words):
    with pytest.raises(MeasurementError) as exc:
        read_measurements(_write(tmp_path, rows))
    assert key in str(exc.value) and words in str(exc.value)


def test_csr_values_must_be_distinct_ratios():
    with pytest.raises(ValueError, match="csr"):
        CyclicResistance(csr=[0.1, 0.1])
    with pytest.raises(ValueError, match="csr"):
        CyclicResistance(csr=[1.5])
    assert CyclicResistance(csr=[0.3, 0.1]).csr == [0.1, 0.3]


@pytest.fixture(scope="module")
def loose(tmp_path_factory):
    path = tmp_path_factory.mktemp("csr") / "loose.npz"
    make_sample(2, 100, "30 kPa", seed=3, model=ContactModel(params={"friction_deg": 30.0}),
                compaction_friction_deg=10.0, cache=path)
    return path


def test_a_larger_csr_liquefies_in_fewer_cycles_each_test_on_its_own_copy(loose):
    sim = make_sample(2, 100, "30 kPa", seed=3, compaction_friction_deg=10.0, cache=loose,
                      model=ContactModel(params={"friction_deg": 30.0}))
    x0 = sim.particles.pos.copy()
    res = resistance_curve(sim, CyclicResistance(csr=[0.12, 0.3], max_cycles=12.0, post_cycles=0.0))
    h = res.history
    assert res.stopped_because == "done" and h["CSR"].tolist() == [0.12, 0.3]
    assert h["liquefied"][1] == 1.0 and h["N"][1] < h["N"][0], h
    assert np.all(h["N"] <= h["cycles_done"] + 1e-9)
    # the sample itself is untouched: every CSR starts from a copy of it
    np.testing.assert_array_equal(sim.particles.pos, x0)


def test_compare_scores_a_dem_curve_against_a_measured_one(tmp_path):
    """Data: the DEM's own curve on another packing (seed 11); the model on seeds 1 and 2. The
    loop reads it as any lab's, runs each CSR on each seed and draws N against CSR."""
    model = {"normal": "linear", "tangential": "coulomb", "params": {"friction_deg": 30.0}}
    tests = [{"name": "csr", "kind": "cyclic_resistance", "p0": 30e3, "compaction_friction_deg": 10.0}]
    meas = write_measurements(tmp_path / "data", model, tests, n=100, seed=11, engine={"threads": 1},
                              loading={"csr": [0.15, 0.3], "max_cycles": 10.0, "post_cycles": 0.0})
    assert protocols.get("cyclic_resistance").adapter.columns == ("CSR", "N")
    (tmp_path / "MODEL.toml").write_text(
        '[model]\nnormal = "linear"\n[model.params]\nfriction_deg = 30.0\n[free]\nfriction_deg = [10.0, 50.0]\n'
        '[sample]\nn = 100\nseeds = [1, 2]\n[engine]\nthreads = 1\n[loading]\nmax_cycles = 10.0\npost_cycles = 0.0\n')
    summary = loop.compare(tmp_path / "MODEL.toml", meas, tmp_path / "out", workers=1, progress=False,
                           log=lambda *a: None)
    feats = {r["feature"] for r in summary["tests"]["csr"]["features"]}
    assert feats == {"log10_N@CSR=0.15", "log10_N@CSR=0.3"}
    assert (tmp_path / "out" / "overlay_csr_CSR.png").stat().st_size > 0
