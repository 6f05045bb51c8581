"""Snapshot loading (the solver's npz keys), array input, and analysis along a run directory."""

import csv
import os

import numpy as np
import pytest

from fabric.describe import COLUMNS, describe
from fabric.snapshot import Snapshot, load_snapshot, save_snapshot
from fabric.synthetic import make_snapshot, random_dense_packing
from fabric.track import analyse_run, main, read_descriptors


def _solver_npz(path):
    """An npz written the way the solver does: exactly the documented keys."""
    pos = np.array([[1.0, 1.0], [2.9, 1.0], [1.0, 2.9]])
    ids = np.array([[0, 1], [0, 2]], dtype=np.int64)
    branch = pos[ids[:, 1]] - pos[ids[:, 0]]
    normal = branch / np.linalg.norm(branch, axis=1)[:, None]
    fn = np.array([2.0, 1.0])
    ft = np.array([[0.0, 0.5], [0.2, 0.0]])
    np.savez(path, dim=2, time=0.25, step=1200, positions=pos, radii=np.full(3, 1.0),
             box_lo=np.zeros(2), box_hi=np.full(2, 4.0), contact_ids=ids,
             contact_normal=normal, contact_branch=branch,
             contact_force=fn[:, None] * normal + ft, contact_fn=fn, contact_ft=ft,
             contact_sliding=np.array([True, False]),
             contact_rolling_moment=np.zeros((2, 3)), rolling_active=False, friction=0.577,
             wall_contacts=np.array([1, 0, 1, 0]))
    return pos, ids, fn, ft


def test_load_snapshot_reads_the_solver_keys(tmp_path):
    path = tmp_path / "snap_001200.npz"
    pos, ids, fn, ft = _solver_npz(path)
    s = load_snapshot(path)
    assert s.dim == 2 and s.time == 0.25 and s.step == 1200
    np.testing.assert_array_equal(s.positions, pos)
    np.testing.assert_array_equal(s.contact_ids, ids)
    np.testing.assert_allclose(s.contact_fn, fn)
    np.testing.assert_allclose(s.contact_ft, ft)
    np.testing.assert_array_equal(s.contact_sliding, [True, False])
    assert s.friction == pytest.approx(0.577) and s.rolling_active is False
    np.testing.assert_array_equal(s.wall_contacts, [1, 0, 1, 0])
    # the same through describe(path) and a round trip through save_snapshot
    row = describe(str(path))
    assert row["n_contacts"] == 2 and row["sliding_fraction"] == 0.5
    save_snapshot(s, tmp_path / "copy.npz")
    s2 = load_snapshot(tmp_path / "copy.npz")
    for key in ("positions", "contact_force", "contact_fn", "contact_ft", "contact_normal"):
        np.testing.assert_array_equal(getattr(s2, key), getattr(s, key))
    with pytest.raises(FileNotFoundError):
        load_snapshot(tmp_path / "missing.npz")


def test_from_arrays_derives_geometry_and_sorts_pairs():
    pos = np.array([[1.0, 1.0], [2.9, 1.0]])
    # pair given as (1, 0) with the force by 1 on 0: stored as (0, 1), force by 0 on 1
    s = Snapshot.from_arrays(pos, [1.0, 1.0], [0, 0], [4, 2], contact_ids=[[1, 0]],
                             contact_force=[[-3.0, 0.5]])
    np.testing.assert_array_equal(s.contact_ids, [[0, 1]])
    np.testing.assert_allclose(s.contact_normal, [[1.0, 0.0]])
    np.testing.assert_allclose(s.contact_branch, [[1.9, 0.0]])
    np.testing.assert_allclose(s.contact_force, [[3.0, -0.5]])
    assert s.contact_fn[0] == pytest.approx(3.0)
    np.testing.assert_allclose(s.contact_ft, [[0.0, -0.5]])
    # YADE-style minimal input: normal forces only
    s = Snapshot.from_arrays(pos, [1.0, 1.0], [0, 0], [4, 2], contact_ids=[[0, 1]],
                             contact_fn=[2.0])
    np.testing.assert_allclose(s.contact_force, [[2.0, 0.0]])


def test_from_arrays_errors_name_the_parameter():
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        Snapshot.from_arrays(np.zeros((2, 4)), [1, 1], np.zeros(4), np.ones(4))
    with pytest.raises(ValueError, match="radii"):
        Snapshot.from_arrays([[0.5, 0.5]], [0.0], [0, 0], [1, 1])
    with pytest.raises(ValueError, match=r"contact_ids must lie in \[0, 1\]"):
        Snapshot.from_arrays([[0.2, 0.5], [0.6, 0.5]], [0.1, 0.1], [0, 0], [1, 1],
                             contact_ids=[[0, 2]], contact_fn=[1.0])
    with pytest.raises(ValueError, match="contact_force or contact_fn"):
        Snapshot.from_arrays([[0.2, 0.5], [0.6, 0.5]], [0.1, 0.1], [0, 0], [1, 1],
                             contact_ids=[[0, 1]])
    with pytest.raises(ValueError, match="box_hi must exceed box_lo"):
        Snapshot.from_arrays([[0.5, 0.5]], [0.1], [0, 0], [1, -1])


def _write_run(outdir, n_snap=5):
    base = random_dense_packing(64, 2, seed=4, relax_steps=20)
    rng = np.random.default_rng(0)
    os.makedirs(outdir / "snapshots")
    for k in range(n_snap):
        pos = base.positions + rng.normal(0, 0.02 * k, base.positions.shape)
        pos = np.clip(pos, base.box_lo + 0.05, base.box_hi - 0.05)
        s = make_snapshot(pos, base.radii, base.box_lo, base.box_hi, seed=k, tangential=0.5,
                          time=0.1 * k, step=100 * k)
        save_snapshot(s, outdir / "snapshots" / f"snap_{100 * k:06d}.npz")
    steps = np.arange(0, 100 * n_snap, 50)
    with open(outdir / "history.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "time", "p", "q", "gamma", "cycle"])
        for st in steps:
            w.writerow([st, st / 1000, 1e3 * (30.0 - st / 20), 1e4 * np.sin(st / 50), 1e-4 * st, st / 200])  # Pa


@pytest.mark.slow
def test_analyse_run_writes_table_and_plots(tmp_path):
    _write_run(tmp_path)
    path = analyse_run(tmp_path)
    assert path == os.path.join(str(tmp_path), "fabric", "descriptors.csv")
    tab = read_descriptors(path)
    assert len(tab["snapshot"]) == 5
    np.testing.assert_array_equal(tab["step"], [0, 100, 200, 300, 400])
    np.testing.assert_allclose(tab["p_kPa"], 30.0 - tab["step"] / 20)     # joined by step
    np.testing.assert_allclose(tab["cycle"], tab["step"] / 200)
    assert tab["delta_MNPD"][0] == 0.0 and tab["strong_kept_initial"][0] == 1.0
    assert np.isnan(tab["strong_kept_previous"][0])
    assert np.all(np.isfinite(tab["strong_kept_previous"][1:]))
    for col in COLUMNS:
        assert col in tab
    for png in ("descriptors.png", "ed_ad_plane.png"):
        with open(tmp_path / "fabric" / png, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    # every 3rd snapshot, the last one always kept
    tab2 = read_descriptors(analyse_run(tmp_path, every=3, plots=False))
    np.testing.assert_array_equal(tab2["step"], [0, 300, 400])


def test_main_cli(tmp_path, capsys):
    _write_run(tmp_path, n_snap=2)
    assert main([str(tmp_path), "--no-plots"]) == 0
    assert "descriptors.csv" in capsys.readouterr().out
    assert main([str(tmp_path / "nowhere"), "--quiet"]) == 2
    assert "run directory not found" in capsys.readouterr().err


def test_a_broken_snapshot_is_skipped_not_fatal(tmp_path, capsys):
    _write_run(tmp_path, n_snap=3)
    bad = load_snapshot(tmp_path / "snapshots" / "snap_000100.npz")
    pos = bad.positions.copy()
    pos[0] = bad.box_hi + 1.0                     # a particle escaped the box
    save_snapshot(Snapshot.from_arrays(pos, bad.radii, bad.box_lo, bad.box_hi,
                                       contact_ids=bad.contact_ids, contact_fn=bad.contact_fn,
                                       step=100, time=0.1),
                  tmp_path / "snapshots" / "snap_000100.npz")
    tab = read_descriptors(analyse_run(tmp_path, plots=False))
    assert "skipping descriptors" in capsys.readouterr().err
    assert np.isnan(tab["MNPD"][1]) and np.isfinite(tab["MNPD"][[0, 2]]).all()
    assert tab["n_particles"][1] == 64


def test_public_api_at_package_level():
    import fabric

    assert getattr(fabric, "__file__", None) is not None, "fabric is a namespace package: re-run pip install -e ."
    assert fabric.describe is describe and fabric.COLUMNS == COLUMNS
    for name in fabric.__all__:
        assert hasattr(fabric, name), name
    assert callable(fabric.track.analyse_run) and callable(fabric.track.main)
