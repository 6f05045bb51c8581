"""Bad input refused before any work, outputs whole or absent (issue 27, items 1, 4, 5 and 6).

Each case: the one-line refusal (status 2) it gets, or the right result. The cases that would
allocate or run are refused before the first DEM run; in-process on 40 cached discs.
"""
import json
import shutil

import numpy as np
import pytest

from liquefy import cli, io
from liquefy.laws import ContactModel
from liquefy.sample import make_sample, prepare_sample
from tiny_loop import MEASUREMENTS_TEMPLATE

pytestmark = pytest.mark.usefixtures("one_thread")

CYCLIC = """[test]
kind = "cyclic_biaxial"
{test}
[sample]
n = 40
seed = {seed}
cache = "{cache}"
{sample}
[loading]
max_cycles = 0.25
record_every = 50
"""

# a full record (the reader refuses fewer than 9 rows): q rising to 150 kPa, then dilation
CSV = ("axial_strain,q_kPa,volumetric_strain\n0.0,0.0,0.0\n0.25,50.0,0.05\n0.5,80.0,0.1\n0.75,105.0,0.0\n"
       "1.0,120.0,-0.2\n1.25,130.0,-0.4\n1.5,140.0,-0.6\n1.75,146.0,-0.8\n2.0,150.0,-1.0\n")
MODEL = """[model]
normal = "linear"
[model.params]
friction_deg = 30.0
[free]
friction_deg = [10.0, 60.0]
[sample]
n = {n}
seeds = [1]
{extra}
"""


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    path = tmp_path_factory.mktemp("s") / "cyc.npz"
    make_sample(2, 40, 30e3, seed=3, model=ContactModel(params={"friction_deg": 30.0}), cache=path)
    return path


@pytest.fixture(scope="module")
def run_dir(cache, tmp_path_factory):
    """A finished quarter cycle run from the cached sample (two snapshots)."""
    d = tmp_path_factory.mktemp("run")
    cfg = d / "c.toml"
    cfg.write_text(CYCLIC.format(test="", seed=3, cache=cache, sample=""))
    assert cli.main(["run", str(cfg), "--out", str(d / "out")]) == 0
    assert len(list((d / "out" / "snapshots").glob("snap_*.npz"))) >= 2
    return d / "out"


def _cli(capsys, *argv):
    capsys.readouterr()
    rc = cli.main(list(argv))
    return rc, capsys.readouterr().err.strip().splitlines()


def _refused(capsys, expected, *argv, prefix="liquefy: error: "):
    rc, err = _cli(capsys, *argv)
    assert rc == 2 and len(err) == 1 and err[0].startswith(prefix), (argv, err)
    for e in [expected] if isinstance(expected, str) else expected:
        assert e in err[0], (e, err[0])
    return err[0]


# ---------------------------------------------------------------------------------- 1. samples
def test_a_cache_of_other_inputs_is_refused_naming_the_keys(cache, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    for seed, sample, expected in [
            (7, "", ["the sample cache", "seed (3 -> 7)"]),
            (3, 'p0 = "60 kPa"', "p0 (30000.0 -> 60000.0)"),
            (3, "compaction_friction_deg = 10.0", "preparation.compaction_friction_deg (0.0 -> 10.0)"),
            (3, 'method = "growth"', "method ('servo' -> 'growth')")]:
        cfg.write_text(CYCLIC.format(test="", seed=seed, cache=cache, sample=sample))
        _refused(capsys, expected, "run", str(cfg), "--out", str(tmp_path / "o"))
        assert not (tmp_path / "o" / "history.csv").exists()


def test_a_cached_sample_records_its_inputs_in_meta(run_dir, cache):
    sample = json.loads((run_dir / "meta.json").read_text())["sample"]
    assert sample["loaded_from_cache"] and sample["compaction_friction_deg"] == 0.0
    assert sample["inputs"]["seed"] == 3 and sample["inputs"]["p0"] == 30e3 and sample["inputs"]["n"] == 40
    assert sample["inputs"] == io.state_made_of(cache)["inputs"]


def test_liquefys_own_cache_of_other_inputs_is_prepared_anew(cache, tmp_path):
    own = tmp_path / "own.npz"
    shutil.copy(cache, own)
    said = []
    sim, info = prepare_sample(2, 40, 30e3, ContactModel(params={"friction_deg": 30.0}), seed=4, cache=own,
                               own_cache=True, compaction_rolling=True, settle=False, log=said.append)
    assert not info.loaded_from_cache and io.state_made_of(own)["inputs"]["seed"] == 4
    assert any("seed (3 -> 4)" in m and "preparing anew" in m for m in said), said
    # a state saved before samples recorded their inputs: refused when named, never silently reused
    io.save_state(sim, own)
    with pytest.raises(ValueError, match="holds no record of the inputs that made it"):
        prepare_sample(2, 40, 30e3, seed=4, cache=own)


# ---------------------------------------------------------------------------------- 4. sizes
def test_sizes_that_cannot_fit_are_refused_before_allocating(cache, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CYCLIC.format(test="", seed=3, cache=cache, sample="").replace("n = 40", "n = 1e8"))
    _refused(capsys, ["[sample] n = 100000000 needs about", "GiB of memory", "this machine has available"],
             "run", str(cfg), "--out", str(tmp_path / "o"))
    cfg.write_text(CYCLIC.format(test=f'title = "{"x" * 1_000_000}"', seed=3, cache=cache, sample=""))
    msg = _refused(capsys, "[test] title is 1000000 characters long; at most 1000", "run", str(cfg))
    assert "xxxx" not in msg
    (tmp_path / "base.toml").write_text(CYCLIC.format(test="", seed=3, cache=cache, sample=""))
    study = tmp_path / "s.toml"
    for design, params, expected in [
            ('design = "lhs"\npoints = 1000000000', "friction_deg = { low = 20.0, high = 40.0 }",
             "[study] points = 1000000000 needs about"),
            ('design = "grid"', "friction_deg = { low = 20.0, high = 40.0, levels = 100000 }\n"
                                "young = { low = 1e8, high = 1e9, levels = 100000 }",
             "[parameters] levels / values = '100000 x 100000' needs about")]:
        study.write_text(f'[study]\nbase = "base.toml"\n{design}\n[parameters]\n{params}\n')
        _refused(capsys, [expected, "1e+09 design points" if "lhs" in design else "1e+10 design points"],
                 "study", str(study), "--out", str(tmp_path / "so"))
    assert not (tmp_path / "so").exists()


# ---------------------------------------------------------------------------------- 5. the loop
@pytest.fixture
def loop_files(tmp_path):
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "c.csv").write_text(CSV)
    meas = tmp_path / "M.toml"
    meas.write_text(MEASUREMENTS_TEMPLATE.format(curve="data/c.csv"))
    return tmp_path, meas


def _model(d, n=30, extra=""):
    p = d / "MODEL.toml"
    p.write_text(MODEL.format(n=n, extra=extra))
    return p


def test_the_loop_refuses_bad_effects_and_settings_before_any_run(loop_files, capsys):
    d, meas = loop_files
    model = _model(d)
    out = d / "out"
    for add, expected in [("nosuch", "--add 'nosuch' is not a registered effect"),
                          ("rollin", "did you mean 'rolling'?"),
                          ("linear", "--add 'linear' is already in the model ([model] normal = 'linear')"),
                          ("__import__('os').system('true')", "is not an effect name"),
                          ("../../etc/passwd", "--add '../../etc/passwd' is not an effect name")]:
        _refused(capsys, [str(model), expected], "calibrate", str(model), str(meas), "--out", str(out), "--add", add,
                 "--no-progress", prefix="liquefy: error: ")
    for extra, expected in [('[diagnose]\ncandidates = ["rolling", "os.system"]',
                             "[diagnose] candidates: the entry 'os.system' is not an effect name"),
                            ('[diagnose]\ncandidates = ["nosuch"]', "'nosuch' is not a registered effect"),
                            ("[loading]\ninertial_number = -1.0",
                             "[loading] inertial_number = -1.0 is outside the allowed range"),
                            ("[loading]\nmax_strain = 0.0", "[loading] max_strain = 0.0 is outside the allowed range"),
                            ("[engine]\ndamping = 2.0", "[engine] damping = 2.0 is outside the allowed range")]:
        model = _model(d, extra=extra)
        _refused(capsys, [str(model), expected], "diagnose", str(model), str(meas), "--out", str(out),
                 "--no-progress", prefix="liquefy: error: ")
    model = _model(d, n=10**9)
    _refused(capsys, "[sample] n = 1000000000 needs about", "compare", str(model), str(meas), "--out", str(out),
             "--no-progress", prefix="liquefy: error: ")
    assert not (out / "cache").exists()   # no sample was prepared, no DEM run made


def test_a_calibration_worse_than_its_start_is_not_the_calibrated_model(loop_files, monkeypatch):
    """``calibrate --add rolling`` whose re-fit ends worse than the fitted start (error_total 179 ->
    313, the case of the issue): model.toml stays the fitted start and the report says so. The DEM
    and the statistics are stood in for; the files, the loop and the writing are the real ones."""
    from dataclasses import dataclass, field

    from liquefy.calibrate import loop as L
    from liquefy.calibrate import report
    d, meas = loop_files
    model = _model(d)
    written = {}

    @dataclass
    class Fit:                     # the fields of a FitResult the calibration reads
        error_total: float
        history: list
        residual: np.ndarray = field(default_factory=lambda: np.zeros(3))
        features: dict = field(default_factory=dict)

    def fit_version(loop, version, start=None, max_iter=20):
        err = 313.0 if version.added else 179.0
        return version, Fit(err, [err]), 4

    monkeypatch.setattr(L.Loop, "prepare_samples", lambda self: None)
    monkeypatch.setattr(L.Loop, "rows", lambda self, features, keys: [])
    monkeypatch.setattr(L.Loop, "evaluate_one", lambda self, *a, **k: None)
    monkeypatch.setattr(L, "_start", lambda loop: loop.start_version())
    monkeypatch.setattr(L, "_fit_version", fit_version)
    monkeypatch.setattr(L, "_validation", lambda loop, version, label: (None, []))
    monkeypatch.setattr(L, "_own_noise_adequacy", lambda loop, version, label, res: ({"adequate": False}, None))
    monkeypatch.setattr(L, "_diagnose", lambda *a, **k: {"ranking": []})
    monkeypatch.setattr(L, "_design_start", lambda loop, version, start: start)
    monkeypatch.setattr(L, "_overlays", lambda *a: [])
    monkeypatch.setattr(L, "parameter_intervals", lambda res, *a, **k: {})
    monkeypatch.setattr(L, "adequacy", lambda residual, k, noise_dof=None: {"adequate": False})
    monkeypatch.setattr(report, "plot_error_history", lambda *a, **k: None)
    monkeypatch.setattr(report, "write_report", lambda out, **kw: written.update(kw))
    summary = L.calibrate(model, meas, d / "out", add="rolling", progress=False, log=lambda msg: None)
    assert [v["error_total"] for v in summary["versions"]] == [179.0, 313.0]
    assert summary["calibrated"] == "fitted start"
    calibrated = (d / "out" / "model.toml").read_text()
    assert 'rolling = "none"' in calibrated and "rolling_stiffness" not in calibrated
    assert any("larger error_total (313) than the fitted start (179)" in n and "not the worse model" in n
               for n in written["notes"]), written["notes"]
    assert L.worse_than_start([{"error_total": 179.0}, {"error_total": 120.0}]) is False


# ---------------------------------------------------------------------------------- 6. outputs
def test_export_and_fabric_refuse_a_truncated_snapshot_and_write_nothing(run_dir, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    snap = sorted((run / "snapshots").glob("snap_*.npz"))[-1]
    snap.write_bytes(snap.read_bytes()[:3000])
    _refused(capsys, [str(snap), "is not a readable snapshot"], "export", str(run), "--vtk")
    assert not (run / "vtk").exists() and not list(run.glob(".vtk.tmp-*"))
    _refused(capsys, [str(snap), "is not a readable snapshot"], "fabric", str(run), "--no-plots", "--quiet",
             prefix="liquefy fabric: error: ")


def test_export_refuses_snapshots_of_two_runs_and_writes_a_whole_series(run_dir, cache, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    rc, _ = _cli(capsys, "export", str(run), "--vtk")
    assert rc == 0
    vtus = sorted(p.name for p in (run / "vtk").glob("*.vtu"))
    assert len(vtus) == 3 * len(list((run / "snapshots").glob("*.npz")))
    assert {p.name for p in (run / "vtk").glob("*.pvd")} == {"particles.pvd", "contacts.pvd", "walls.pvd"}
    other = tmp_path / "other"
    cfg = tmp_path / "c.toml"
    cfg.write_text(CYCLIC.format(test="", seed=3, cache=cache, sample="").replace("0.25", "0.3"))
    assert cli.main(["run", str(cfg), "--out", str(other)]) == 0
    stranger = sorted((other / "snapshots").glob("snap_*.npz"))[-1]
    shutil.copy(stranger, run / "snapshots" / "snap_999999999.npz")
    shutil.rmtree(run / "vtk")
    _refused(capsys, ["snap_999999999.npz is of run", "snapshots of two runs are not exported together"],
             "export", str(run), "--vtk")
    assert not (run / "vtk").exists()


def test_fabric_refuses_meaningless_options(run_dir, capsys):
    for argv, expected in [(["--chain-angle", "-45"], "--chain-angle -45 is outside the allowed range"),
                           (["--chain-angle", "nan"], "--chain-angle nan"),
                           (["--every", "0"], "--every 0"), (["--liquefaction-ratio", "1.5"], "--liquefaction-ratio")]:
        _refused(capsys, expected, "fabric", str(run_dir), "--no-plots", "--quiet", *argv,
                 prefix="liquefy fabric: error: ")


def test_overwrite_removes_only_what_liquefy_wrote(run_dir, cache, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    listed = json.loads((run / "meta.json").read_text())["files"]
    assert {"history.csv", "meta.json", "snapshots", "config.json", "cyclic.png"} <= set(listed)
    (run / "precious.txt").write_text("keep me")
    (run / "sub").mkdir()
    cfg = tmp_path / "c.toml"
    cfg.write_text(CYCLIC.format(test="", seed=3, cache=cache, sample=""))
    _refused(capsys, ["will not clear", "precious.txt, sub/", "which liquefy did not write"],
             "run", str(cfg), "--out", str(run), "--overwrite")
    assert (run / "precious.txt").read_text() == "keep me" and (run / "history.csv").exists()
    (run / "precious.txt").unlink()
    (run / "sub").rmdir()
    assert cli.main(["run", str(cfg), "--out", str(run), "--overwrite"]) == 0   # all of it liquefy's: cleared


def test_readers_name_the_file_and_never_echo_its_contents(loop_files, tmp_path, capsys):
    d, meas = loop_files
    model = _model(d)
    secret = tmp_path / "secret.txt"
    secret.write_text("s3cr3t:x:0:0:s3cr3t:/home:/bin/bash\nline two\n")
    cases = [
        (MEASUREMENTS_TEMPLATE.format(curve=str(secret)), ["is not in secret.txt", "are not column names"]),
        (MEASUREMENTS_TEMPLATE.format(curve="data"), [str(d / "data"), "is a folder, not a curve file"]),
        (MEASUREMENTS_TEMPLATE.format(curve="data/latin1.csv"), [str(d / "data" / "latin1.csv"), "not UTF-8 text (byte"]),
        (MEASUREMENTS_TEMPLATE.format(curve="data/text.csv"), ["column 'q_kPa' of text.csv is not numeric (data row 3)"]),
    ]
    (d / "data" / "latin1.csv").write_bytes(CSV.replace("q_kPa", "q_kPa_\u00e9").encode("latin-1"))
    (d / "data" / "text.csv").write_text(CSV.replace("80.0", "s3cr3t:x:0:0"))
    for text, expected in cases:
        meas.write_text(text)
        msg = _refused(capsys, expected, "compare", str(model), str(meas), "--out", str(d / "out"),
                       prefix="liquefy: error: ")
        assert "s3cr3t" not in msg and "bin/bash" not in msg, msg
    meas.write_bytes(b"\x00\xff\xfe binary \x89PNG")
    _refused(capsys, [str(meas), "not UTF-8 text"], "compare", str(model), str(meas), "--out", str(d / "out"),
             prefix="liquefy: error: ")
    _refused(capsys, [str(d / "data"), "is a folder"], "compare", str(model), str(d / "data"), "--out",
             str(d / "out"), prefix="liquefy: error: ")
    study = tmp_path / "study.toml"
    study.write_bytes("[study]\ntitle = 'caf\u00e9'\n".encode("latin-1"))
    _refused(capsys, [str(study), "not UTF-8 text"], "study", str(study), "--out", str(d / "so"))
    _refused(capsys, [str(tmp_path), "is a folder, not a study file"], "study", str(tmp_path), "--out", str(d / "so"))


def test_the_yade_reader_names_the_file_and_not_its_contents(tmp_path):
    from liquefy.io import read_yade_spheres
    f = tmp_path / "spheres.txt"
    f.write_bytes("# x y z r\n0 0 0 1e-3\n0 0 s3cr3t 1e-3\n".encode())
    with pytest.raises(ValueError, match=r"spheres.txt:3: not a number in the 4 columns of this line") as exc:
        read_yade_spheres(f)
    assert "s3cr3t" not in str(exc.value)
    f.write_bytes("# caf\u00e9\n0 0 0 1e-3\n".encode("latin-1"))
    with pytest.raises(ValueError, match=r"spheres.txt: not UTF-8 text \(byte 5"):
        read_yade_spheres(f)
    with pytest.raises(ValueError, match="is a folder, not a YADE sphere file"):
        read_yade_spheres(tmp_path)


def test_a_huge_measurements_title_is_refused(loop_files, capsys):
    d, meas = loop_files
    meas.write_text(MEASUREMENTS_TEMPLATE.format(curve="data/c.csv").replace('"dense, drained"', '"' + "t" * 100_000 + '"'))
    msg = _refused(capsys, [str(meas), "title", "at most 1000 characters, got 100000"], "compare", str(_model(d)),
                   str(meas), "--out", str(d / "out"), prefix="liquefy: error: ")
    assert "tttt" not in msg
