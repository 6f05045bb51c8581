"""Constant-volume cyclic biaxial test (2D): area, reversals, liquefaction, output as it runs."""
import numpy as np
import pytest

from liquefy import config, measure
from liquefy.cyclic import cyclic_biaxial
from liquefy.history import read_history
from liquefy.laws import ContactModel
from liquefy.sample import make_sample

P0 = 30e3
LAW = ContactModel(params={"friction_deg": 30.0})
#: what made the two cached samples (a cache is reused only for the inputs that made it)
LOOSE = {"seed": 1, "compaction_friction_deg": 30.0, "model": LAW}


@pytest.fixture(scope="module")
def loose_sample(tmp_path_factory):
    """The report's 100 discs, compacted with 30 deg friction (loose)."""
    path = tmp_path_factory.mktemp("sample") / "sample.npz"
    make_sample(2, 100, P0, cache=path, **LOOSE)
    return path


def test_stress_cycles_liquefy_with_constant_area(loose_sample, tmp_path):
    sim = make_sample(2, 100, P0, cache=loose_sample, **LOOSE)
    q_amp = 10e3
    res = cyclic_biaxial(sim, mode="stress", q_amp=q_amp, max_cycles=10, post_cycles=0, outdir=tmp_path,
                         inertial_number=1e-4, progress=False)
    h = res.history
    area0 = h["area"][0]
    assert np.max(np.abs(h["area"] / area0 - 1)) < 1e-6
    assert res.liquefied, f"no liquefaction in {res.cycles_done:.1f} cycles (p min {h['p'].min():.0f} Pa)"
    # this loose sample collapses in the first quarter cycle, before q reaches q_amp: q never
    # overshoots the amplitude (the reversals are checked on the dense sample below)
    assert np.abs(h["q"]).max() <= 1.05 * q_amp
    assert h["p"][0] == pytest.approx(P0, rel=0.01)
    assert np.min(h["p"]) <= 0.05 * P0
    assert h["ru"].max() >= 0.95
    # the history on disk holds the same rows, and snapshots were written for fabric/
    disk = read_history(tmp_path / "history.csv")
    assert len(disk["p"]) == len(h["p"])
    assert len(list((tmp_path / "snapshots").glob("snap_*.npz"))) >= 2  # start and liquefaction


@pytest.fixture(scope="module")
def dense_sample(tmp_path_factory):
    """The fabric of experiments/cyclic_stress.toml: seed 3 compacted with 1 deg friction (ID ~ 0.7)."""
    path = tmp_path_factory.mktemp("sample") / "dense.npz"
    make_sample(2, 100, P0, cache=path, **DENSE)
    return path


DENSE_FRICTION = 1.0  # experiments/cyclic_stress.toml, chosen by experiments/choose_cyclic_fabric.py
DENSE = {"seed": 3, "compaction_friction_deg": DENSE_FRICTION, "model": LAW}


def test_dense_sample_shakes_down_under_stress_cycles(dense_sample, tmp_path):
    """A dense 100-disc sample (ID ~ 0.7 against e_min/e_max of the same cloud) from the random cloud
    responds elastically to q_amp = 10 kPa: p stays at p0 and the shear strain amplitude stays small,
    cycle after cycle (README "Cyclic liquefaction": 0 of 8 seeds at this friction liquefy within 25
    cycles). The lattice-born sample of the same ID, compacted with 10 deg, liquefied after 11.5 cycles."""
    model = ContactModel(params={"friction_deg": 30.0})
    e = {f: make_sample(2, 100, P0, seed=3, model=model, compaction_friction_deg=f).prepared.e0
         for f in (0.0, 60.0)}
    sim = make_sample(2, 100, P0, cache=dense_sample, **DENSE)
    assert sim.prepared.e0 == measure.void_ratio(sim) and sim.prepared.loaded_from_cache
    density = (e[60.0] - sim.prepared.e0) / (e[60.0] - e[0.0])
    assert 0.6 <= density <= 1.0, f"ID = {density:.2f}, e = {e}"
    res = cyclic_biaxial(sim, mode="stress", q_amp=10e3, max_cycles=8, post_cycles=0, outdir=tmp_path,
                         progress=False)
    h = res.history
    assert not res.liquefied and res.stopped_because == "max_cycles" and res.cycles_done >= 8.0
    assert np.all(np.abs(h["p"] / P0 - 1.0) < 0.1)
    assert np.abs(h["gamma"]).max() < 5e-4
    assert np.abs(h["q"]).max() == pytest.approx(10e3, rel=0.05)


def test_strain_cycles_reverse_at_gamma_amp(dense_sample, tmp_path):
    # the dense sample: the loose one liquefies within the first quarter cycle, before any reversal
    sim = make_sample(2, 100, P0, cache=dense_sample, **DENSE)
    g = 5e-4
    res = cyclic_biaxial(sim, mode="strain", gamma_amp=g, max_cycles=2, post_cycles=0, outdir=tmp_path,
                         inertial_number=1e-4, progress=False)
    h = res.history
    assert h["gamma"].max() == pytest.approx(g, rel=0.05)
    assert h["gamma"].min() == pytest.approx(-g, rel=0.05)
    assert np.max(np.abs(h["area"] / h["area"][0] - 1)) < 1e-6
    if res.liquefied:  # post_cycles = 0: the run stops at initial liquefaction
        assert res.stopped_because == "post_cycles" and h["p"][-1] <= 0.05 * P0
        assert h["q"][-1] == pytest.approx(0.0, abs=0.05 * P0)  # strain cycles: q shrinks with p
    else:
        assert res.cycles_done == pytest.approx(2.0, abs=0.05)


def test_progress_bar_is_shown(loose_sample, tmp_path, capsys):
    """progress=True shows the tqdm bar (a local variable once shadowed the argument and hid it)."""
    sim = make_sample(2, 100, P0, cache=loose_sample, **LOOSE)
    cyclic_biaxial(sim, mode="stress", max_cycles=0.3, post_cycles=0, outdir=tmp_path, progress=True)
    err = capsys.readouterr().err
    assert "/0.3 cycles" in err and "p=" in err, err
    cyclic_biaxial(sim, mode="stress", max_cycles=0.3, post_cycles=0, outdir=tmp_path / "quiet", progress=False)
    assert "cycles" not in capsys.readouterr().err


def test_bad_input_is_named(loose_sample, tmp_path):
    sim = make_sample(2, 100, P0, cache=loose_sample, **LOOSE)
    with pytest.raises(ValueError, match="q_amp"):
        cyclic_biaxial(sim, q_amp=-1.0, outdir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="mode"):
        cyclic_biaxial(sim, mode="torsion", outdir=tmp_path, progress=False)


def test_config_rejects_unknown_keys():
    with pytest.raises(ValueError, match=r"q_ampl"):
        config.check({"test": {"kind": "cyclic_biaxial"}, "loading": {"q_ampl": 1.0}})
    with pytest.raises(ValueError, match=r"\[sampel\]"):
        config.check({"test": {"kind": "cyclic_biaxial"}, "sampel": {}})
