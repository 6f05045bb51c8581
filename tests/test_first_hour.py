"""A new user's first hour (issue 13): units that cannot be misread, output folders never mixed,
one reference of every key, a truthful screen, and an API that matches the CLI.

The refusals (an implausible bare number, a used output folder, a typo) must come before any DEM
work: they are checked on tiny configs that would otherwise prepare a sample, and the folder is
checked to be untouched. The runs that do work are 40-60 particles and a few thousand steps.
"""
import json
import os
import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fabric.track import check_run
from liquefy import cli, compiling, effects, measure, protocols
from liquefy import keys as keyref
from liquefy.laws import ContactModel
from liquefy.void_ratio import VoidRatioLimits
from liquefy.sample import ID_UNKNOWN, make_sample

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.usefixtures("one_thread")

BIAXIAL = """[test]
kind = "drained_biaxial"
[sample]
n = 40
seed = 2
[loading]
sigma3 = {sigma3}
max_strain = "0.5 %"
record_every = 0.001
snapshot_every = 0.002
"""


def _cli_subprocess(*argv, cwd=ROOT):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    p = subprocess.run([sys.executable, "-m", "liquefy.cli", *argv], cwd=cwd, env=env, capture_output=True,
                       text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def _cli(capsys, *argv):
    capsys.readouterr()
    rc = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err.strip().splitlines()


# ------------------------------------------------------------------------------------ figures
#: axis label -> (history column, factor from SI to the axis unit; "ratio": drawn as x / x_ref)
AXIS_COLUMNS = {
    "p = (s_v + s_h)/2 [kPa]": ("p", 1e-3), "q = s_v - s_h [kPa]": ("q", 1e-3), "q [kPa]": ("q", 1e-3),
    "shear strain gamma = eps_v - eps_h [%]": ("gamma", 100.0), "cycles": ("cycle", 1.0),
    "p / p0 = 1 - u/p0": ("p", "ratio"), "time step": ("step", 1.0), "p = mean wall stress [kPa]": ("p", 1e-3),
    "p [kPa]": ("p", 1e-3), "void ratio e": ("e", 1.0), "confining pressure p [kPa]": ("pressure", 1e-3),
    "axial strain eps_a [%]": ("eps_a", 100.0), "deviator stress q = s1 - s3 [kPa]": ("q", 1e-3),
    "volumetric strain eps_v [%] (contraction > 0)": ("eps_v", 100.0),
}


@pytest.fixture
def drawn(monkeypatch):
    """{png path: what the figure showed}: every figure written through liquefy.plots.save_figure
    during the test, with its axes' labels, scales and the data of their lines."""
    from liquefy import plots

    real, seen = plots.save_figure, {}

    def record(fig, path, title=None, dpi=120):
        axes = []
        for ax in fig.axes:
            lines = [(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float), ln.get_label())
                     for ln in ax.get_lines()]
            axes.append({"xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(), "xscale": ax.get_xscale(),
                         "lines": lines})
        out = real(fig, path, title, dpi)
        seen[Path(path)] = {"title": title or "", "axes": axes}
        return out

    monkeypatch.setattr(plots, "save_figure", record)
    return seen


def _drawn_as(columns: dict, label: str) -> np.ndarray:
    name, factor = AXIS_COLUMNS[label]
    v = np.asarray(columns[name], float)
    return v / v[0] if factor == "ratio" else v * factor


def assert_figure_shows(figure: dict, columns: dict, png: Path) -> None:
    """Every axis of the figure is labelled with a quantity of the history, and its data lines
    together draw exactly the history's points (those a log axis can show), no more, no fewer."""
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert figure["axes"], png
    for ax in figure["axes"]:
        for label in (ax["xlabel"], ax["ylabel"]):
            assert label in AXIS_COLUMNS, f"{png.name}: axis label {label!r} names no history column"
        x, y = _drawn_as(columns, ax["xlabel"]), _drawn_as(columns, ax["ylabel"])
        keep = np.isfinite(x) & np.isfinite(y) & ((x > 0) if ax["xscale"] == "log" else True)
        want = np.stack([x[keep], y[keep]], axis=1)
        # data lines (markers of an event, such as the liquefaction line, are in axes coordinates)
        data = [np.stack([lx, ly], axis=1) for lx, ly, name in ax["lines"]
                if not name.startswith("initial liquefaction")]
        assert data, f"{png.name}: an axis ({ax['ylabel']} against {ax['xlabel']}) draws no data"
        got = np.concatenate(data)
        assert got.shape == want.shape, (png.name, ax["ylabel"], got.shape, want.shape)
        # the same points (line after line, each line a part of the history, e.g. e_max and e_min)
        og, ow = np.lexsort((got[:, 1], got[:, 0])), np.lexsort((want[:, 1], want[:, 0]))
        scale = np.abs(want).max(axis=0)
        assert np.allclose(got[og], want[ow], rtol=1e-9, atol=0) or \
            np.allclose(got[og] / scale, want[ow] / scale, rtol=0, atol=1e-12), (png.name, ax["ylabel"])
        # so the axis spans the history's range
        assert (got.min(axis=0), got.max(axis=0)) == (pytest.approx(want.min(axis=0)), pytest.approx(want.max(axis=0)))


def _read_history(folder: Path) -> dict:
    import csv

    with open(folder / "history.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows, folder
    out = {}
    for k in rows[0]:
        try:
            out[k] = np.array([float(r[k]) for r in rows])
        except ValueError:
            pass
    return out


# ------------------------------------------------------------------------------------ 1. units
@pytest.mark.slow
def test_a_bare_implausible_stress_stops_before_anything_runs(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text(BIAXIAL.format(sigma3=100))
    out = tmp_path / "out"
    rc, stdout, stderr = _cli_subprocess("run", cfg, "--out", out)
    lines = stderr.strip().splitlines()
    assert rc == 2 and len(lines) == 1, stderr
    assert lines[0] == (f'liquefy: error: {cfg}: [loading] sigma3 = 100 is implausible for a stress in Pa (a soil '
                        'test: 1 kPa to 100 MPa): did you mean "100 kPa" (100e3)? write the unit in a string, or set '
                        '[test] allow_implausible = true to run anyway')
    assert not out.exists() and stdout == ""  # nothing was prepared, compiled or written


@pytest.mark.parametrize("kind, section, text, hint", [
    ("cyclic_biaxial", "sample", "p0 = 50", '"50 kPa" (50e3)'),
    ("cyclic_biaxial", "loading", 'mode = "strain"\ngamma_amp = 0.1', '"0.1 %" (0.001)'),
    ("isotropic_compression", "loading", "target = 0.2", '"0.2 MPa" (200e3)'),
    ("limit_void_ratios", "loading", "pressures = [300, 400e3]", '"300 kPa" (300e3)'),
])
def test_every_implausible_bare_number_names_what_was_meant(tmp_path, capsys, kind, section, text, hint):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[test]\nkind = "{kind}"\n[{section}]\n{text}\n')
    rc, _, err = _cli(capsys, "run", cfg, "--out", tmp_path / "o")
    assert rc == 2 and len(err) == 1 and f"did you mean {hint}?" in err[0], err
    assert not (tmp_path / "o").exists()


def test_strings_with_units_are_the_same_numbers_in_si():
    spec = protocols.get("cyclic_biaxial")
    a = spec.parse({"test": {"kind": "cyclic_biaxial"}, "sample": {"p0": "30 kPa", "density": "2.66 g/cm^3"},
                    "loading": {"mode": "strain", "gamma_amp": "0.08 %", "q_amp": "0.01 MPa"},
                    "model": {"params": {"young": "500 MPa", "friction_deg": "30 deg"}}})
    b = spec.parse({"test": {"kind": "cyclic_biaxial"}, "sample": {"p0": 30e3, "density": 2660.0},
                    "loading": {"mode": "strain", "gamma_amp": 8e-4, "q_amp": 10e3},
                    "model": {"params": {"young": 5e8, "friction_deg": 30.0}}})
    assert a["sample"] == b["sample"] and a["loading"] == b["loading"]
    assert ContactModel.from_dict(a["model"]) == ContactModel.from_dict(b["model"])
    # an explicit unit is taken as meant, however small; a wrong kind of unit is an error naming the key
    assert protocols.get("triaxial").parse({"test": {"kind": "triaxial"},
                                            "loading": {"sigma3": "100 Pa"}})["loading"].sigma3 == 100.0
    for bad, msg in ((("loading", "sigma3", "100 kPa/s")), "is not a quantity in Pa"), \
                    ((("sample", "friction_start_deg", "30 %")), "is not an angle"), \
                    ((("loading", "max_strain", "10 kPa")), "is not a fraction"), \
                    ((("loading", "sigma3", "100 kpa")), "did you mean 'kPa'?"):
        sec, key, value = bad
        with pytest.raises(ValueError, match=re.escape(f"[{sec}] {key} = {value!r}") + ".*" + re.escape(msg)):
            protocols.get("triaxial").parse({"test": {"kind": "triaxial"}, sec: {key: value}})


def test_allow_implausible_runs_the_bare_number_as_written():
    spec = protocols.get("triaxial")
    parsed = spec.parse({"test": {"kind": "triaxial", "allow_implausible": True}, "loading": {"sigma3": 100}})
    assert parsed["loading"].sigma3 == 100.0


# ------------------------------------------------------------------------------------ 2. folders
@pytest.mark.slow
def test_units_run_echo_and_a_used_folder_is_refused_then_overwritten(tmp_path, capsys):
    cfg = tmp_path / "b.toml"
    cfg.write_text(BIAXIAL.format(sigma3='"100 kPa"'))
    out = tmp_path / "run"
    rc, stdout, err = _cli(capsys, "run", cfg, "--out", out)
    assert rc == 0, err
    # the keys as read, with their units; the summary with its labels
    assert "[loading] sigma3 = 100 kPa, max_strain = 0.005 (0.5 %)" in stdout
    assert re.search(r"^sample prepared in \d+\.\d s: e0 = 0\.\d{4}, porosity = 0\.\d{4}, ID unknown", stdout, re.M)
    assert "stopped because: max_strain (the axial strain reached max_strain)" in stdout
    assert re.search(r"^wall clock: test \d+\.\d s, total \d+\.\d s \(sample prepared in", stdout, re.M)
    assert re.search(r"^results in .*: checkpoints/ \(1\), config\.json, .*snapshots/ \(\d+\), triaxial\.png$", stdout,
                     re.M)
    assert ID_UNKNOWN in stdout
    meta = json.loads((out / "meta.json").read_text())
    assert meta["inputs"]["loading"]["sigma3"] == {"value": 1e5, "unit": "Pa", "text": "100 kPa",
                                                   "meaning": "lateral (confining) stress held by the servo"}
    assert meta["sigma3"] == 1e5 and meta["sample"]["e0"] > 0 and meta["stop_meaning"]
    first = meta["run_id"]
    snaps = sorted((out / "snapshots").glob("snap_*.npz"))
    assert len(snaps) >= 3 and all(str(np.load(p)["run_id"]) == first for p in snaps)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}

    # a second run into the used folder refuses at once, naming it, and touches nothing
    rc, stdout, err = _cli(capsys, "run", cfg, "--out", out)
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"liquefy: error: the output folder {out} holds the results of another run "
                             f"(meta.json, history.csv, {len(snaps)} snapshots, checkpoints; run id {first})")
    assert "--overwrite" in err[0] and "--resume" in err[0] and "compiling" not in stdout
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before

    # --overwrite clears it: an old snapshot planted there is gone, every snapshot is the new run's
    planted = out / "snapshots" / "snap_000000001.npz"
    np.savez(planted, **{**dict(np.load(snaps[0])), "run_id": np.array("an-old-run")})
    rc, stdout, err = _cli(capsys, "run", cfg, "--out", out, "--overwrite")
    assert rc == 0, err
    assert f"cleared {out} (--overwrite)" in stdout
    meta = json.loads((out / "meta.json").read_text())
    assert meta["run_id"] != first and not planted.exists()
    new = sorted((out / "snapshots").glob("snap_*.npz"))
    assert all(str(np.load(p)["run_id"]) == meta["run_id"] for p in new)
    check_run(out, new)  # liquefy fabric accepts them

    # liquefy fabric refuses a folder whose snapshots are not all of the run in meta.json
    np.savez(planted, **{**dict(np.load(new[0])), "run_id": np.array("an-old-run")})
    rc, _, err = _cli(capsys, "fabric", out, "--quiet", "--no-plots")
    assert rc == 2 and len(err) == 1 and "1 of" in err[0] and "snap_000000001.npz (run an-old-run)" in err[0], err
    assert not (out / "fabric").exists()

    # --resume and --overwrite exclude each other
    rc, _, err = _cli(capsys, "run", cfg, "--out", out, "--resume", "--overwrite")
    assert rc == 2 and len(err) == 1


@pytest.mark.slow
def test_the_api_refuses_a_used_folder_too(tmp_path, drawn):
    from liquefy.cyclic import cyclic_biaxial

    cache = tmp_path / "s.npz"
    made = {"seed": 3, "model": ContactModel(params={"friction_deg": 30.0})}   # a cache serves what made it
    make_sample(2, 40, 30e3, cache=cache, **made)
    out = tmp_path / "cyc"
    res = cyclic_biaxial(make_sample(2, 40, 30e3, cache=cache, **made), max_cycles=0.5, outdir=out, progress=False,
                         plot=True)
    assert_figure_shows(drawn[out / "cyclic.png"], res.history, out / "cyclic.png")
    again = res.plot(tmp_path / "again.png")
    assert_figure_shows(drawn[again], res.history, again)
    assert [a["xlabel"] for a in drawn[again]["axes"]] == ["p = (s_v + s_h)/2 [kPa]",
                                                           "shear strain gamma = eps_v - eps_h [%]", "cycles"]
    with pytest.raises(ValueError, match=re.escape(f"the output folder {out} holds the results of another run")):
        cyclic_biaxial(make_sample(2, 40, 30e3, cache=cache, **made), max_cycles=0.5, outdir=out, progress=False)
    cyclic_biaxial(make_sample(2, 40, 30e3, cache=cache, **made), max_cycles=0.5, outdir=out, progress=False,
                   overwrite=True)
    assert not (out / "cyclic.png").exists()  # cleared, and this run drew nothing


# ------------------------------------------------------------------------------------ 3. keys
def _listed(text: str) -> dict:
    """{(section, key): the rest of the line} from the output of ``liquefy keys KIND``."""
    out, section = {}, None
    for line in text.splitlines():
        m = re.match(r"^\[([\w.]+)\]", line)
        if m:
            section = m.group(1)
            continue
        m = re.match(r"^  (\w+)\s+(.*)$", line)
        if section and m and m.group(1) != "key":
            out.setdefault((section, m.group(1)), []).append(m.group(2))
    return out


@pytest.mark.slow
def test_keys_triaxial_lists_every_key_the_runner_accepts_and_nothing_else():
    rc, stdout, stderr = _cli_subprocess("keys", "triaxial")
    assert rc == 0, stderr
    listed = _listed(stdout)
    spec = protocols.get("triaxial")
    accepted = {(s, k) for s, keys in spec.allowed().items() for k in keys if (s, k) != ("model", "params")}
    params = {("model.params", p.name) for models in effects.registry().values() for e in models.values()
              for p in e.params}
    assert set(listed) == accepted | params
    # each listed key passes the runner's own check with its default, and a near miss does not
    for (section, key), rest in listed.items():
        if section == "model.params":
            slot, name = re.search(r"\((\w+) = '(\w+)'\)$", rest[0]).groups()
            e = effects.get(slot, name)
            spec.parse({"test": {"kind": "triaxial"}, "model": {slot: name, "params": {key: e.param(key).default}}})
            continue
        row = next(r for r in keyref.rows("triaxial") if (r["section"], r["key"]) == (section, key))
        if row["default"] is not None and section != "test":
            spec.parse({"test": {"kind": "triaxial"}, section: {key: row["default"]}})
        with pytest.raises(ValueError, match=rf"unknown key\(s\) \['{key}x'\] in \[{re.escape(section)}\]; "
                                             rf"did you mean '{key}'\?"):
            spec.parse({"test": {"kind": "triaxial"}, section: {f"{key}x": 1}})
    assert "liquefy keys" in _cli_subprocess("run", "--help")[1]


def test_kinds_is_the_same_command_as_keys(capsys):
    assert _cli(capsys, "kinds", "cyclic_biaxial")[:2] == _cli(capsys, "keys", "cyclic_biaxial")[:2]
    rc, stdout, _ = _cli(capsys, "keys")
    assert rc == 0 and all(k in stdout for k in protocols.kinds())


# ------------------------------------------------------------------------------------ 4. screen
@pytest.mark.slow
def test_errors_are_one_line_with_status_2_and_a_traceback_only_with_debug(tmp_path):
    cfg = tmp_path / "typo.toml"
    cfg.write_text('[test]\nkind = "triaxial"\n[loading]\nsigma = 100e3\n')
    rc, stdout, stderr = _cli_subprocess("run", cfg, "--out", tmp_path / "o")
    assert rc == 2 and len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    line = stderr.strip()
    assert line.startswith(f"liquefy: error: {cfg}: unknown key(s) ['sigma'] in [loading]; did you mean 'sigma3'? "
                           "allowed: ['axis', ")
    cfg.write_text('[test]\nkind = "triaxial"\n[loading]\nmax_strain = 2\n')
    rc, _, stderr = _cli_subprocess("run", cfg)
    assert rc == 2 and stderr.strip() == (f"liquefy: error: {cfg}: [loading] max_strain = 2.0 is outside the "
                                          "allowed range (0.0, 0.9]")
    rc, _, stderr = _cli_subprocess("--debug", "run", cfg)
    assert rc != 0 and "Traceback (most recent call last)" in stderr and "max_strain = 2.0" in stderr


def test_the_compile_notice_shows_only_while_numba_compiles():
    import numba

    said = []
    compiling.watch(said.append)
    before = compiling.seconds()

    @numba.njit(cache=False)
    def fresh(x):  # a function numba has never seen: it must compile
        return x * 2.0 + 1.0

    assert fresh(1.0) == 3.0
    assert compiling.seconds() > before and said == [compiling.NOTICE]

    @numba.njit(cache=False)
    def other(x):
        return x - 1.0

    assert fresh(2.0) == 5.0 and other(1.0) == 0.0 and said == [compiling.NOTICE]  # said once only


# ------------------------------------------------------------------------------------ 5. API
def test_make_sample_reports_e0_porosity_and_id(tmp_path):
    model = ContactModel(params={"friction_deg": 30.0})
    sim = make_sample(2, 40, "30 kPa", seed=3, model=model, cache=tmp_path / "s.npz")
    info = sim.prepared
    assert info.e0 == pytest.approx(measure.void_ratio(sim)) and info.porosity == pytest.approx(measure.porosity(sim))
    assert np.isnan(info.ID) and info.ID_text == ID_UNKNOWN and not info.loaded_from_cache
    lim = VoidRatioLimits(info.e0 - 0.02, info.e0 + 0.06, 30e3, 40)
    said = []
    again = make_sample(2, 40, 30e3, seed=3, model=model, cache=tmp_path / "s.npz", limits=lim,
                        log=said.append).prepared
    assert again.loaded_from_cache and again.e0 == info.e0
    assert again.ID == pytest.approx(0.75) and again.ID_text.startswith("ID = 0.750 (e_min ")
    assert said == [f"sample loaded from cache ({tmp_path / 's.npz'}): e0 = {info.e0:.4f}, porosity = "
                    f"{info.porosity:.4f}, ID = 0.750 (e_min {lim.e_min:.4f}, e_max {lim.e_max:.4f})"]


@pytest.mark.parametrize("script, argv", [
    ("example_isotropic.py", ["--n", "60"]),
    ("example_cyclic.py", ["--n", "60", "--cycles", "0.5"]),
    ("example_triaxial.py", ["--n", "100", "--strain", "1 %"]),
])
@pytest.mark.slow
def test_example_scripts_run_on_the_public_api(tmp_path, drawn, script, argv):
    main = runpy.run_path(str(ROOT / "experiments" / script))["main"]
    main(["--out", str(tmp_path / "ex"), *argv])
    pngs = sorted((tmp_path / "ex").rglob("*.png"))
    assert pngs and set(pngs) == set(drawn), (pngs, list(drawn))
    for png in pngs:
        assert_figure_shows(drawn[png], _read_history(png.parent), png)
