"""No hidden neighbours (issue 25): every command that needs the KFS data (outside liquefy,
docs/data.md) says so in one line, exit status 2, before any sample is prepared."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(args, tmp_path, data):
    env = {**os.environ, "LIQUEFY_KFS_DATA": str(data), "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)


def one_line(r, *words):
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("liquefy: error: "), r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("command", [
    ["-m", "liquefy.cli", "run", "experiments/triaxial_tmd17.toml", "--out", "{out}"],
    ["-m", "liquefy.cli", "run", "experiments/triaxial_tmd18.toml", "--out", "{out}"],
    ["experiments/fig4_kfs_triaxial.py", "--n", "50", "--out", "{out}", "--no-docs"],
    ["experiments/undrained_kfs.py", "--n", "50", "--out", "{out}", "--no-docs"],
])
def test_a_kfs_command_without_the_data_stops_before_any_work(tmp_path, command):
    out = tmp_path / "out"
    r = run([a.format(out=out) for a in command], tmp_path, tmp_path / "no_such_folder")
    msg = one_line(r, "LIQUEFY_KFS_DATA", "docs/data.md")
    assert "no_such_folder" in msg
    assert not out.exists() or not any(out.rglob("*.npz")), sorted(out.rglob("*"))   # no sample prepared
    assert "shearing" not in r.stdout and "preparing" not in r.stdout.lower()


def test_compare_with_kfs_curves_without_the_data_stops_before_any_work(tmp_path):
    meas = tmp_path / "M.toml"
    meas.write_text('[material]\ngsd = "kfs"\n[[tests]]\nname = "d"\nkfs = "TMD17"\n')
    model = tmp_path / "MODEL.toml"
    model.write_text('[model]\nnormal = "linear"\n[sample]\nn = 100\nseeds = [1]\n')
    r = run(["-m", "liquefy.cli", "compare", str(model), str(meas), "--out", str(tmp_path / "out"), "--no-progress"],
            tmp_path, tmp_path / "no_such_folder")
    one_line(r, "'TMD17'", "LIQUEFY_KFS_DATA", "docs/data.md")
    assert not (tmp_path / "out").exists()


def test_a_lab_name_the_data_do_not_have_is_a_config_error(tmp_path):
    from src3d import kfs, triaxial
    try:
        root = kfs.data_dir()
    except FileNotFoundError:
        pytest.skip("KFS data folder not found: set LIQUEFY_KFS_DATA (docs/data.md); the missing-folder case "
                    "is tested above")
    with pytest.raises(ValueError, match=r"\[compare\] lab = 'TMD99': no KFS drained test TMD99 .*TMD17"):
        triaxial.CompareSection(lab="TMD99")
    assert triaxial.CompareSection(lab="TMD17").lab == "TMD17" and kfs.require(["TMD17"]) == root


def test_a_study_whose_base_names_a_lab_still_reads_without_the_data(tmp_path, monkeypatch):
    """liquefy study draws the measurement when the data are there and notes it when they are not."""
    from liquefy.study.spec import read_study
    monkeypatch.setenv("LIQUEFY_KFS_DATA", str(tmp_path / "no_such_folder"))
    assert read_study(ROOT / "experiments" / "parametric_kfs.toml").measurement == "TMD18"
