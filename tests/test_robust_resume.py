"""Checkpoint and resume bit for bit (issue 10, section 1).

Real subprocesses of ``liquefy run`` are killed with SIGKILL at a seeded random moment after their
first checkpoint, resumed with ``--resume`` and their ``history.csv`` compared byte for byte with
an uninterrupted run's: the cyclic biaxial test (whose resumption is itself stopped by SIGTERM
and resumed once more), and the drained triaxial test on 60 spheres and on 40 discs
(``drained_biaxial``). Samples are tiny and cached (every run shares one fabric) and
checkpoints come every 0.2 s.
In-process: SIGINT, corrupt and half-written checkpoints, a config that differs, keep-two.
"""
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from liquefy import cli, io, protocols
from liquefy.checkpoint import Checkpointer
from liquefy.cyclic import cyclic_biaxial
from liquefy.driver import session
from liquefy.laws import ContactModel
from liquefy.sample import make_sample, prepare_sample

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.usefixtures("one_thread"), pytest.mark.slow]

CYCLIC = """[test]
kind = "cyclic_biaxial"
[sample]
n = 40
seed = 3
cache = "{cache}"
[engine]
checkpoint_every_s = 0.2
[loading]
max_cycles = {cycles}
record_every = 50
"""
DRAINED = """[test]
kind = "{kind}"
[sample]
n = {n}
seed = 2
cache = "{cache}"
[engine]
checkpoint_every_s = 0.2
[loading]
sigma3 = 1e5
max_strain = {strain}
record_every = 0.001
snapshot_every = 0.01
"""


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    d = tmp_path_factory.mktemp("samples")
    make_sample(2, 40, 30e3, seed=3, model=ContactModel(params={"friction_deg": 30.0}), cache=d / "cyc.npz")
    prepare_sample(2, 40, 1e5, ContactModel(), seed=2, cache=d / "drained_biaxial.npz")
    prepare_sample(3, 60, 1e5, ContactModel(), seed=2, cache=d / "drained_triaxial.npz")
    return d


def _config(tmp_path, text, name, **kw):
    path = tmp_path / f"{name}.toml"
    path.write_text(text.format(**kw))
    return path


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _start(cfg, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "liquefy.cli", "run", str(cfg), "--out", str(out), *extra],
                            cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _signal_after_first_checkpoint(proc, out, sig, rng, spread=0.3, timeout=120.0):
    """Wait for the first complete checkpoint this process writes, then send ``sig`` after a random
    delay [s]."""
    t = time.monotonic()
    before = set((out / "checkpoints").glob("ckpt_*"))
    while not set((out / "checkpoints").glob("ckpt_*")) - before:
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() - t < timeout, "no checkpoint appeared"
        time.sleep(0.02)
    delay = rng.uniform(0.0, spread)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=timeout)
    return delay, err


def _run_inprocess(cfg, out, *extra):
    assert cli.main(["run", str(cfg), "--out", str(out), *extra]) == 0


def test_cyclic_killed_resumed_terminated_resumed_is_identical(samples, tmp_path):
    cfg = _config(tmp_path, CYCLIC, "cyc", cache=samples / "cyc.npz", cycles=20.0)
    _run_inprocess(cfg, tmp_path / "ref")
    out = tmp_path / "run"
    rng = random.Random(10)
    proc = _start(cfg, out)
    _, err = _signal_after_first_checkpoint(proc, out, signal.SIGKILL, rng)
    assert proc.returncode == -signal.SIGKILL, err  # killed mid-run, not finished
    assert "stopped_because" not in json.loads((out / "meta.json").read_text())
    # the resumption is stopped by SIGTERM: checkpoint, history flushed, meta says why, status 0
    proc = _start(cfg, out, "--resume")
    _, err = _signal_after_first_checkpoint(proc, out, signal.SIGTERM, rng, spread=0.2)
    assert "resuming from" in err and "SIGTERM: stopping at the end of this block" in err, err
    assert proc.returncode == 0, err
    meta = json.loads((out / "meta.json").read_text())
    assert meta["stopped_because"] == "interrupted" and len(meta["resumed_at_steps"]) == 1
    _run_inprocess(cfg, out, "--resume")
    assert (out / "history.csv").read_bytes() == (tmp_path / "ref" / "history.csv").read_bytes()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["stopped_because"] == "max_cycles" and len(meta["resumed_at_steps"]) >= 2
    snaps = sorted(p.name for p in (out / "snapshots").glob("*.npz"))
    assert snaps == sorted(p.name for p in (tmp_path / "ref" / "snapshots").glob("*.npz"))


@pytest.mark.parametrize("kind, n", [("drained_biaxial", 40), ("drained_triaxial", 60)])
def test_drained_killed_and_resumed_is_identical(samples, tmp_path, kind, n):
    # long enough that the kill lands mid-run: about 0.9 s on an idle core at the per-axis step, against
    # the first checkpoint at 0.2 s and a kill at most 0.1 s after it (to 6 % strain the run ended first)
    cfg = _config(tmp_path, DRAINED, kind, kind=kind, n=n, cache=samples / f"{kind}.npz", strain=0.3)
    _run_inprocess(cfg, tmp_path / "ref")
    out = tmp_path / "run"
    proc = _start(cfg, out)
    _, err = _signal_after_first_checkpoint(proc, out, signal.SIGKILL, random.Random(7), spread=0.1)
    assert proc.returncode == -signal.SIGKILL, err
    assert "stopped_because" not in json.loads((out / "meta.json").read_text())  # killed mid-run
    _run_inprocess(cfg, out, "--resume")
    assert (out / "history.csv").read_bytes() == (tmp_path / "ref" / "history.csv").read_bytes()
    ref = np.load(tmp_path / "ref" / "final_state.npz")
    got = np.load(out / "final_state.npz")
    for k in ("particle_pos", "particle_vel", "wall_pos"):
        assert np.array_equal(ref[k], got[k]), k


def test_sigint_checkpoint_resume_and_corrupt_checkpoints(samples, tmp_path, capsys):
    sim = io.load_state(samples / "cyc.npz")
    ref = cyclic_biaxial(io.load_state(samples / "cyc.npz"), max_cycles=2.0, outdir=tmp_path / "ref",
                         progress=False)
    blocks = []

    def ctrl_c(sim_, oc):  # Ctrl-C as the user gives it: a signal, not an exception
        blocks.append(1)
        if len(blocks) == 30:
            os.kill(os.getpid(), signal.SIGINT)

    out = tmp_path / "run"
    with session(checkpoint_every_s=0.0):  # checkpoints at stops only
        res = cyclic_biaxial(sim, max_cycles=2.0, outdir=out, progress=False, on_block=ctrl_c)
    assert res.stopped_because == "interrupted" and len(blocks) == 30  # no block started after the signal
    assert json.loads((out / "meta.json").read_text())["stopped_because"] == "interrupted"
    ck = Checkpointer(out)
    assert [p.name for _, p in ck._existing()] == ["ckpt_000001"]
    # resume: a fresh sample object becomes the checkpoint's; the history is the uninterrupted one
    with session(checkpoint_every_s=0.0, resume=True):
        res2 = cyclic_biaxial(io.load_state(samples / "cyc.npz"), max_cycles=2.0, outdir=out, progress=False)
    assert res2.stopped_because == "max_cycles"
    assert (out / "history.csv").read_bytes() == (tmp_path / "ref" / "history.csv").read_bytes()
    for k in ref.history:
        assert np.array_equal(ref.history[k], res2.history[k]), k
    assert [p.name for _, p in ck._existing()] == ["ckpt_000001", "ckpt_000002"]  # keeps two
    # a half-written checkpoint (a kill during the write) and a corrupt newest one are skipped
    (ck.dir / ".ckpt_000003.tmp").mkdir()
    newest = ck.dir / "ckpt_000002" / "state.npz"
    newest.write_bytes(newest.read_bytes()[:1000])
    capsys.readouterr()
    found = ck.latest()
    assert found is not None and found.seq == 1
    assert "ckpt_000002 is corrupt or incomplete" in capsys.readouterr().err
    shutil.rmtree(ck.dir / "ckpt_000001")
    (ck.dir / "ckpt_000002" / "manifest.json").write_text("{not json")
    assert ck.latest() is None


def test_resume_with_another_config_is_refused_naming_the_keys(samples, tmp_path, capsys):
    cfg = _config(tmp_path, CYCLIC, "cyc", cache=samples / "cyc.npz", cycles=0.5)
    _run_inprocess(cfg, tmp_path / "run")
    other = _config(tmp_path, CYCLIC.replace("record_every = 50", "record_every = 60\npost_cycles = 1.0"), "other",
                    cache=samples / "cyc.npz", cycles=0.75)
    capsys.readouterr()
    assert cli.main(["run", str(other), "--out", str(tmp_path / "run"), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("liquefy: error: cannot resume")
    for key in ("[loading] max_cycles (0.5 -> 0.75)", "[loading] record_every (50 -> 60)",
                "[loading] post_cycles ('not set' -> 1.0)"):
        assert key in err[0], err[0]
    # checkpoint_every_s may change: it does not touch the physics; the finished run resumes as a no-op
    same = _config(tmp_path, CYCLIC.replace("checkpoint_every_s = 0.2", "checkpoint_every_s = 5"), "same",
                   cache=samples / "cyc.npz", cycles=0.5)
    before = (tmp_path / "run" / "history.csv").read_bytes()
    _run_inprocess(same, tmp_path / "run", "--resume")
    assert (tmp_path / "run" / "history.csv").read_bytes() == before
    # keys compare by meaning: the default amplitude written out with a unit is the same config
    cyc = protocols.get("cyclic_biaxial").config_class()
    assert cyc.q_amp == 10e3, "the default amplitude changed: write the new one below"
    spelled = _config(tmp_path, CYCLIC.replace("record_every = 50", 'record_every = 50\nq_amp = "10 kPa"'),
                      "spelled", cache=samples / "cyc.npz", cycles=0.5)
    _run_inprocess(spelled, tmp_path / "run", "--resume")
    assert (tmp_path / "run" / "history.csv").read_bytes() == before
    # and a different amplitude, however written, is a difference
    capsys.readouterr()
    louder = _config(tmp_path, CYCLIC.replace("record_every = 50", 'record_every = 50\nq_amp = "12 kPa"'),
                     "louder", cache=samples / "cyc.npz", cycles=0.5)
    assert cli.main(["run", str(louder), "--out", str(tmp_path / "run"), "--resume"]) == 2
    assert "[loading] q_amp ('not set' -> '12 kPa')" in capsys.readouterr().err
