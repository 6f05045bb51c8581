"""Moist-tamping analogue (liquefy.tamping): the temporary cohesion holds a looser fabric, is gone before
shearing, and the same keys work in `liquefy run` configs and MEASUREMENTS.toml."""

import numpy as np
import pytest

from liquefy.calibrate.measurements import MeasurementError
from tiny_loop import read_cyclic_preparation
from liquefy.gsd import KFS, sample_radii
from liquefy.laws import ContactModel
from liquefy.compression import cloud_simulation, isotropic_compression
from liquefy.sample import prepare_sample
from liquefy.tamping import moist_tamp, tamping_model

P0 = 30e3
MODEL = ContactModel(params={"friction_deg": 30.0})


def cloud(seed=2, n=60):
    return cloud_simulation(sample_radii(KFS, n, seed, dim=2), 2, seed, MODEL)


def test_bonds_form_while_moist_and_are_gone_after_saturation():
    """The tamping law cements the touching contacts (bonds form on the way to the tamping stress, and
    hold tension); after saturation the sample carries the test law alone at p0, with no cohesion history,
    contracted from its moist state. (Whether the moist fabric ends looser than a dry compaction is a
    statistical claim over packings: experiments/loose_preparation_table.py measures it, docs/preparation.md.)"""
    pt = 0.1 * P0
    probe = cloud()
    probe.model = tamping_model(MODEL, 10 * pt)
    isotropic_compression(probe, pt)
    made = probe.bond_contacts()
    assert made > 0
    h, width = probe.model.history_layout()["cohesion"]
    assert width == 1 and np.count_nonzero(probe.history[:, h]) >= made
    sim = cloud()
    moist, wet = moist_tamp(sim, P0, MODEL, tamping_pressure=pt, tamping_cohesion=10 * pt)
    assert moist.converged and wet.converged
    assert moist.p == pytest.approx(pt, rel=0.02) and wet.p == pytest.approx(P0, rel=0.02)
    assert sim.model == MODEL and sim.model.history_layout()["cohesion"][1] == 0
    assert wet.void_ratio < moist.void_ratio  # saturation and compression to p0 contract it


def test_bad_tamping_inputs_are_named():
    with pytest.raises(ValueError, match="tamping_pressure"):
        moist_tamp(cloud(), P0, MODEL, tamping_pressure=2 * P0)
    with pytest.raises(ValueError, match="tamping_cohesion"):
        moist_tamp(cloud(), P0, MODEL, tamping_cohesion=-1.0)
    with pytest.raises(ValueError, match="cohesion = 'none'"):
        tamping_model(MODEL.with_effect("cohesion", "bond"), 1e3)
    with pytest.raises(ValueError, match="preparation"):
        prepare_sample(2, 30, P0, MODEL, preparation="pluviation")
    with pytest.raises(ValueError, match="ID0"):
        prepare_sample(2, 30, P0, MODEL, preparation="moist_tamping", ID0=0.5)
    with pytest.raises(ValueError, match="moist_tamping"):
        prepare_sample(2, 30, P0, MODEL, tamping_cohesion=1e3)


def test_cyclic_config_prepares_by_moist_tamping(tmp_path):
    import json

    from liquefy import config
    cfg = {"test": {"kind": "cyclic_biaxial"},
           "sample": {"n": 40, "seed": 2, "p0": P0, "preparation": "moist_tamping", "tamping_pressure": "3 kPa",
                      "tamping_cohesion": "30 kPa"},
           "model": {"params": {"friction_deg": 30.0}}, "loading": {"max_cycles": 0.25, "post_cycles": 0.0}}
    config.run(cfg, tmp_path)
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["sample"]["preparation"] == "moist_tamping"
    sim, info = prepare_sample(2, 40, P0, MODEL, seed=2, preparation="moist_tamping", tamping_pressure=3e3,
                               tamping_cohesion=30e3, compaction_rolling=True, settle=False)
    assert info.e0 == pytest.approx(meta["sample"]["e0"], abs=1e-12)  # the same seed, the same sample
    cfg["sample"]["preparation"] = "tamping"
    with pytest.raises(ValueError, match="preparation"):
        config.run(cfg, tmp_path / "bad")


def _read(tmp_path, extra=""):
    return read_cyclic_preparation(tmp_path, 'preparation = "moist_tamping"\ntamping_pressure = "3 kPa"\n' + extra)


def test_measurement_keys_are_the_config_keys(tmp_path):
    t = _read(tmp_path).tests[0]
    assert t.conditions["preparation"] == "moist_tamping" and t.conditions["tamping_pressure"] == 3e3
    with pytest.raises(MeasurementError, match="sets the density itself"):
        _read(tmp_path, "e0 = 0.3")
    with pytest.raises(MeasurementError, match="preparation"):
        read_cyclic_preparation(tmp_path, 'preparation = "pluviation"')
    np.testing.assert_equal(len(_read(tmp_path, 'tamping_cohesion = "30 kPa"').tests), 1)
