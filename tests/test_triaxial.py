"""Drained triaxial test (src3d.triaxial): sigma3 held by the servo, peak and softening of a dense
sample, history written while the test runs, the TOML runner."""
import math

import numba
import numpy as np
import pytest

from liquefy import ContactModel, io
from liquefy.gsd import KFS, sample_radii
from liquefy.history import read_history
from liquefy.compression import cloud_simulation, isotropic_compression, with_friction
from liquefy.config import run as run_triaxial_config   # the whole config, parsed once
from src3d.triaxial import drained_triaxial

SIGMA3 = 1e5
TEST_LAW = ContactModel(rolling="rolling", params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                                   "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})


pytestmark = [pytest.mark.usefixtures("one_thread"), pytest.mark.slow]


@pytest.fixture(scope="module")
def dense_sample(tmp_path_factory):
    """400 spheres compacted frictionless (dense) at 100 kPa, then given the test law."""
    numba.set_num_threads(1)
    sim = cloud_simulation(sample_radii(KFS, 400, 2), 3, 2, with_friction(TEST_LAW.with_effect("rolling", "none"), 0.0))
    assert isotropic_compression(sim, SIGMA3).converged
    sim.model = TEST_LAW
    assert isotropic_compression(sim, SIGMA3).converged
    path = tmp_path_factory.mktemp("sample") / "dense.npz"
    io.save_state(sim, path)
    return path


def test_dense_sample_peaks_then_softens_with_sigma3_held(dense_sample, tmp_path):
    sim = io.load_state(dense_sample)
    res = drained_triaxial(sim, SIGMA3, max_strain=0.12, inertial_number=1e-3, outdir=tmp_path / "tx",
                           progress=False)
    h = res.history
    assert res.stopped_because == "max_strain"
    assert h["eps_a"][-1] == pytest.approx(0.12, abs=1e-6)
    # lateral walls hold sigma3. Each row reads the instantaneous wall force, which scatters about
    # sigma3: the servo corrects an imbalance per step (ringing with a period of 6.7 steps, e-folding
    # in 9), so what a grain rearrangement at a wall builds before the correction grows with the step.
    # Measured on this test, seeds 1-6 at the bound step / 1-8 at the 2.5x larger per-axis one
    # (python benchmarks/servo_scatter.py): mean |error| 0.03-0.05 % / 0.09-0.15 %, 99th percentile
    # 0.15-0.40 % / 0.55-1.05 %, the largest of the ~500 readings 0.2-0.9 % / 0.7-5.4 % (three seeds
    # above 2 %: brief heavy-tailed spikes). What a drained test needs is sigma3 held: no lag (the
    # signed mean; YADE's servo alone lags by 0.27 K v dt) and the bulk of the readings within 2 %.
    err = np.concatenate([h["s_lat1"], h["s_lat2"]]) / SIGMA3 - 1.0
    assert abs(err.mean()) < 0.002, err.mean()
    assert np.quantile(np.abs(err), 0.99) < 0.02, np.quantile(np.abs(err), 0.99)
    assert np.abs(err).max() < 0.1, np.abs(err).max()   # no wall running away
    # q rises to a peak, then softens (dense sample)
    q = h["q"]
    ipk = int(np.argmax(q))
    assert 0.003 < h["eps_a"][ipk] < 0.08
    assert q[ipk] > 1.5 * SIGMA3
    end = h["eps_a"] > h["eps_a"][-1] - 0.01
    assert q[end].mean() < 0.85 * q[ipk]
    # dense: brief contraction, then dilation
    assert h["eps_v"][-1] < -0.01
    # the history records the inertial number at or below the target
    assert np.all(h["I"] <= 1e-3 * 1.0001)
    # p = (s_a + 2 s3)/3 and q = s_a - s3 consistent
    assert np.allclose(h["p"], (h["s_a"] + h["s_lat1"] + h["s_lat2"]) / 3)
    disk = read_history(tmp_path / "tx" / "history.csv")
    assert np.allclose(disk["q"], q) and disk["eps_a"].size == q.size
    assert (tmp_path / "tx" / "final_state.npz").exists()
    assert len(list((tmp_path / "tx" / "snapshots").glob("snap_*.npz"))) >= 3


def test_history_is_written_while_running(dense_sample, tmp_path):
    sim = io.load_state(dense_sample)
    calls = {"n": 0}
    real_run = sim.run

    def crashing_run(n):
        calls["n"] += 1
        if calls["n"] > 40:
            raise RuntimeError("simulated crash")
        real_run(n)

    sim.run = crashing_run
    with pytest.raises(RuntimeError, match="simulated crash"):
        drained_triaxial(sim, SIGMA3, max_strain=0.25, outdir=tmp_path / "crash", progress=False, consolidate=False,
                         record_every=2e-4, snapshot_every=0)
    h = read_history(tmp_path / "crash" / "history.csv")
    assert h["eps_a"].size >= 5
    assert np.all(np.diff(h["eps_a"]) > 0)
    assert 0 < h["eps_a"][-1] < 0.25


def test_engineering_rate_is_constant_displacement_rate(dense_sample):
    sim = io.load_state(dense_sample)
    res = drained_triaxial(sim, SIGMA3, max_strain=0.01, strain_rate=5.0, rate_mode="engineering", progress=False)
    h = res.history
    rate = np.diff(h["eps_a"]) / np.diff(h["time"])
    assert rate.size > 10
    assert np.allclose(rate[:-1], 5.0, rtol=1e-6)  # the last block lands on max_strain
    assert rate[-1] == pytest.approx(5.0, rel=0.05)
    assert res.inertial_number == pytest.approx(5.0 * res.d50 * math.sqrt(2660.0 / SIGMA3))


def test_toml_runner(tmp_path):
    cfg = {
        "test": {"kind": "triaxial"},
        "sample": {"n": 150, "seed": 4, "compaction_friction_deg": 10.0},
        "model": {"rolling": "rolling", "params": {"friction_deg": 30.0}},
        "loading": {"sigma3": 1e5, "max_strain": 0.02, "snapshot_every": 0.01},
        "compare": {"lab": "TMD17"},
    }
    from src3d import kfs
    try:
        kfs.data_dir()
        have_lab = True
    except FileNotFoundError:  # a checkout without ../shared/data/kfs: run without the lab comparison
        have_lab = False
        del cfg["compare"]
    res = run_triaxial_config(cfg, tmp_path / "run")
    for f in ("history.csv", "meta.json", "triaxial.png", "sample.npz", "final_state.npz"):
        assert (tmp_path / "run" / f).exists(), f
    assert res.eps_a[-1] == pytest.approx(0.02, abs=1e-6)
    if have_lab:
        assert "TMD17" in (tmp_path / "run" / "errors.md").read_text()
    bad = {**cfg, "loading": {"sigma3": 1e5, "max_strian": 0.02}}
    with pytest.raises(ValueError, match="max_strian"):
        run_triaxial_config(bad, tmp_path / "bad")
