"""Air-pluviation analogue (liquefy.pluviation): grains rained under gravity land, settle, and the deposit
reaches p0 quasi-statically; the drop height sets the density; the keys work (and are refused where they do
not apply) in prepare_sample, `liquefy run` configs and MEASUREMENTS.toml, and enter the cache key."""
import math

import numpy as np
import pytest

from liquefy import measure
from liquefy.calibrate.measurements import MeasurementError
from tiny_loop import read_cyclic_preparation
from liquefy.gsd import KFS, sample_radii
from liquefy.laws import ContactModel
from liquefy.pluviation import (DEFAULT_PLUVIATION_HEIGHT, GRAVITY, MAX_PLUVIATION_HEIGHT, deposit, pluviate,
                                rain_simulation, terminal_velocity)
from liquefy.sample import prepare_sample, sample_inputs

P0 = 30e3
MODEL = ContactModel(params={"friction_deg": 30.0})
N = 60


def rain(seed=1, n=N):
    return rain_simulation(sample_radii(KFS, n, seed, dim=2), 2, seed, MODEL)


def test_terminal_velocity_is_stokes_when_small_and_sets_the_default_height():
    # a 10 um grain falls at Re ~ 0.01: Schiller-Naumann reduces to Stokes, (rho_s - rho_a) g d^2 / (18 mu)
    d = 10e-6
    stokes = (2650.0 - 1.2) * GRAVITY * d**2 / (18 * 1.8e-5)
    assert terminal_velocity(d) == pytest.approx(stokes, rel=0.01)
    assert terminal_velocity(d) < stokes  # the Re correction only adds drag
    v = terminal_velocity(0.137e-3)
    assert 0.5 < v < 1.5 and DEFAULT_PLUVIATION_HEIGHT == pytest.approx(v**2 / (2 * GRAVITY), abs=1e-3)


#: (seed, drop height [m]) of the pluviated sample the tests share. Whether a higher drop makes a denser
#: sample at p0 is not asserted: at 60 discs seed 1 gives the reverse order (e0 0.294 for a zero drop,
#: 0.321 for 30 cm);
#: experiments/loose_preparation_table.py measures it at 150 discs
CASES = ((1, 0.3),)


@pytest.fixture(scope="module")
def pluviated():
    """{(seed, height): (sim, deposit result, result at p0)} of 60 discs."""
    out = {}
    for seed, h in CASES:
        sim = rain(seed)
        out[seed, h] = (sim, *pluviate(sim, P0, MODEL, pluviation_height=h))
    return out


def test_deposit_rests_under_gravity_and_reaches_p0_quasi_statically(pluviated):
    for (seed, h), (sim, laid, res) in pluviated.items():
        assert res.converged and res.p == pytest.approx(P0, rel=0.02), (seed, h)
        assert np.allclose(measure.wall_stresses(sim), P0, rtol=0.02)   # isotropic, every axis
        assert measure.unbalanced_force(sim) < 0.01
        assert not np.any(sim.particles.fixed) and np.all(sim.gravity == 0.0)
        assert laid.p < 0.01 * P0     # the deposit stood under its own weight (tens of Pa) ...
        assert res.void_ratio < laid.void_ratio   # ... and was compressed from there
        # the deposit is about as high as wide: the cell is sized for it
        assert 0.7 < sim.walls.lengths[1] / sim.walls.lengths[0] < 1.4, (seed, h, sim.walls.lengths)


def test_released_grains_fall_at_the_drop_velocity(monkeypatch):
    """At the first check of the first layer (BLOCK steps after its release, before it can cover the release
    gap) every released grain moves down at sqrt(2 g h) plus what gravity, damped by YADE's local damping
    ((1 - d) g while force and velocity point the same way), has added: the drop height is the fall."""
    import liquefy.pluviation as pl
    sim = rain()
    h = 0.05
    seen = {}
    original = pl._landed

    def spy(s, floor):
        if "v" not in seen:
            seen["v"], seen["t"] = s.particles.vel[~s.particles.fixed, 1].copy(), s.nstep * s.dt
        return original(s, floor)
    monkeypatch.setattr(pl, "_landed", spy)
    deposit(sim, h)
    expected = -(math.sqrt(2 * GRAVITY * h) + (1 - sim.damping) * GRAVITY * seen["t"])
    assert seen["v"].size > 0 and np.allclose(seen["v"], expected, rtol=1e-6)


def test_bad_pluviation_inputs_are_named():
    with pytest.raises(ValueError, match=r"pluviation_height = -0.1 .*\[0.0, 1.0\]"):
        pluviate(rain(), P0, MODEL, pluviation_height=-0.1)
    with pytest.raises(ValueError, match="pluviation_height"):
        prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", pluviation_height=2 * MAX_PLUVIATION_HEIGHT)
    with pytest.raises(ValueError, match="air_pluviation"):
        prepare_sample(2, 30, P0, MODEL, pluviation_height=0.1)          # not with compaction
    with pytest.raises(ValueError, match="air_pluviation"):
        prepare_sample(2, 30, P0, MODEL, preparation="moist_tamping", pluviation_height=0.1)
    with pytest.raises(ValueError, match="moist_tamping"):
        prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", tamping_pressure=1e3)
    with pytest.raises(ValueError, match="ID0"):
        prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", ID0=0.5)
    with pytest.raises(ValueError, match="servo"):
        prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", method="growth")


def _inputs(**kw):
    return sample_inputs(2, N, P0, MODEL, seed=1, scale=10.0, by="mass", density=2660.0, damping=0.2, method="servo",
                         ID0=None, porosity=None, limits=None, compaction_friction_deg=0.0, friction_start_deg=30.0,
                         compaction_rolling=False, settle=True, aspect=None, gsd=KFS, refd_schedule=None,
                         preparation="air_pluviation", **kw)


def test_cache_key_names_the_height(tmp_path):
    assert _inputs(pluviation_height=0.1) != _inputs(pluviation_height=0.2)
    assert _inputs() == _inputs(pluviation_height=DEFAULT_PLUVIATION_HEIGHT)   # None is the default height
    cache = tmp_path / "s.npz"
    # 30 discs dropped from 30 cm: the quickest deposit (a zero drop settles for longest)
    sim, info = prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", pluviation_height=0.3, cache=cache)
    assert info.deposit_e > info.e0 and not info.loaded_from_cache
    assert prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", pluviation_height=0.3,
                          cache=cache)[1].loaded_from_cache
    with pytest.raises(ValueError, match="pluviation_height"):   # a cached sample of another height is not reused
        prepare_sample(2, 30, P0, MODEL, preparation="air_pluviation", pluviation_height=0.1, cache=cache)


def test_run_configs_take_the_pluviation_keys(tmp_path):
    """The [sample] sections of the cyclic and the shear-test kinds read the key with its unit and its range,
    and `liquefy run` refuses it with another preparation before preparing anything."""
    from liquefy import config
    from liquefy.cyclic import CyclicSample
    from src3d.triaxial import TriaxialSample
    for section in (CyclicSample, TriaxialSample):
        s = section.from_section({"preparation": "air_pluviation", "pluviation_height": "5 cm"})
        assert s.preparation == "air_pluviation" and s.pluviation_height == pytest.approx(0.05)
        with pytest.raises(ValueError, match=r"pluviation_height = 3.*\[0.0, 1.0\]"):
            section.from_section({"preparation": "air_pluviation", "pluviation_height": "3 m"})
    cfg = {"test": {"kind": "cyclic_biaxial"},
           "sample": {"n": 40, "seed": 2, "p0": P0, "preparation": "compaction", "pluviation_height": "5 cm"},
           "model": {"params": {"friction_deg": 30.0}}, "loading": {"max_cycles": 0.25, "post_cycles": 0.0}}
    with pytest.raises(ValueError, match="air_pluviation"):
        config.run(cfg, tmp_path / "bad")


def _read(tmp_path, prep):
    return read_cyclic_preparation(tmp_path, prep)


def test_measurement_keys_are_the_config_keys(tmp_path):
    t = _read(tmp_path, 'preparation = "air_pluviation"\npluviation_height = "20 cm"').tests[0]
    assert t.conditions["preparation"] == "air_pluviation" and t.conditions["pluviation_height"] == pytest.approx(0.2)
    with pytest.raises(MeasurementError, match="sets the density itself"):
        _read(tmp_path, 'preparation = "air_pluviation"\ne0 = 0.3')
    with pytest.raises(MeasurementError, match="applies to preparation"):
        _read(tmp_path, 'preparation = "moist_tamping"\npluviation_height = 0.1')
    with pytest.raises(MeasurementError, match="pluviation_height"):
        _read(tmp_path, 'preparation = "air_pluviation"\npluviation_height = 5.0')
