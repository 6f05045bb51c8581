"""Checkpoints of a running test: write atomically, keep the last two, load the newest valid one.

A checkpoint is a folder ``OUTDIR/checkpoints/ckpt_<seq>`` (``seq`` counts up from 1) with

  * ``state.npz``: the lossless simulation state (:func:`liquefy.io.save_state`);
  * ``progress.npz``: the protocol's own progress (:meth:`liquefy.driver.Protocol.state`: cycle
    counter, direction, next record and snapshot, ...), the number of history rows written, the
    stop reason if the test had stopped, the meta.json settings, the wall-clock and CPU time
    spent so far [s] and the state of the global random generators (Python's and numpy's
    legacy one; no protocol draws from them during a test, they are kept so that one may), as a
    plain-data file (:mod:`liquefy.plainfile`: JSON and numpy arrays, nothing that can run code);
  * ``manifest.json``: format, step, row count and the SHA-256 of the two files.

It is written into ``.ckpt_<seq>.tmp`` (files fsync'ed) and renamed in one step, so a kill leaves
either a complete checkpoint or a temporary folder that is removed on the next write. Loading
checks the manifest and both checksums: a corrupt or half-written checkpoint is skipped with a
message naming it and why, never loaded, and the next older one is tried. The checksums find
damage, not forgery (a forger can rewrite the manifest too); safety against a forged checkpoint
comes from its formats: neither ``state.npz`` (``allow_pickle=False``) nor ``progress.npz`` can
name code to run, and a class is only rebuilt if liquefy has imported it already. A checkpoint of
format 1 (a pickle) is skipped, never read.
"""
from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import io, plainfile

FORMAT = "liquefy-checkpoint-2"
KEEP = 2


@dataclass
class Checkpoint:
    """A loaded checkpoint. sim: the restored :class:`liquefy.Simulation`; progress: the dict
    written by :meth:`Checkpointer.write` (keys protocol, rows, stopped, info, wallclock_s, cpu_s,
    rng); path: its folder; seq: its sequence number; step: ``sim.nstep`` at the checkpoint."""

    sim: object
    progress: dict
    path: Path
    seq: int
    step: int


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _rng_state() -> dict:
    return {"python": random.getstate(), "numpy": np.random.get_state()}


def restore_rng(state: dict | None) -> None:
    """Put the global random generators back where the checkpoint found them."""
    if state:
        random.setstate(state["python"])
        np.random.set_state(state["numpy"])


class Checkpointer:
    """Checkpoints of one output folder.

    outdir: the run's output folder (checkpoints go to ``outdir/checkpoints``);
    every_s: wall-clock interval between periodic checkpoints [s] (0: only at stops);
    keep: how many complete checkpoints to keep (the newest ones; at least 1);
    log: callable for one-line messages (default: print to stderr).
    """

    def __init__(self, outdir, every_s: float = 60.0, keep: int = KEEP, log=None):
        from .errors import check_range
        self.every_s = check_range("checkpoint_every_s", every_s, 0.0, 1e9)
        if isinstance(keep, bool) or not isinstance(keep, int) or keep < 1:
            raise ValueError(f"keep = {keep!r} must be an integer >= 1")
        self.dir = Path(outdir) / "checkpoints"
        self.keep = keep
        self.log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self._last = time.perf_counter()
        self.written = 0
        self.seconds = 0.0  #: wall clock spent writing checkpoints [s]

    # ------------------------------------------------------------------ writing
    def due(self) -> bool:
        """True when ``every_s`` of wall clock has passed since the last checkpoint (or the start)."""
        return self.every_s > 0 and time.perf_counter() - self._last >= self.every_s

    def _existing(self) -> list[tuple[int, Path]]:
        if not self.dir.is_dir():
            return []
        out = []
        for p in self.dir.iterdir():
            if p.is_dir() and p.name.startswith("ckpt_") and p.name[5:].isdigit():
                out.append((int(p.name[5:]), p))
        return sorted(out)

    def write(self, sim, progress: dict) -> Path:
        """Write a checkpoint of ``sim`` with ``progress`` (a dict of plain data, :mod:`liquefy.plainfile`;
        the RNG state is added)
        and drop all but the newest ``keep``. Returns its folder."""
        t = time.perf_counter()
        self.dir.mkdir(parents=True, exist_ok=True)
        for p in self.dir.glob(".ckpt_*.tmp"):  # left by a kill during a write
            shutil.rmtree(p, ignore_errors=True)
        existing = self._existing()
        seq = existing[-1][0] + 1 if existing else 1
        tmp = self.dir / f".ckpt_{seq:06d}.tmp"
        tmp.mkdir()
        io.save_state(sim, tmp / "state.npz")
        payload = {**progress, "rng": _rng_state()}
        plainfile.save(payload, tmp / "progress.npz")
        files = {}
        for name in ("state.npz", "progress.npz"):
            _fsync_file(tmp / name)
            files[name] = _sha256(tmp / name)
        manifest = {"format": FORMAT, "seq": seq, "step": int(sim.nstep), "rows": int(progress.get("rows", 0)),
                    "stopped": progress.get("stopped"), "files": files}
        with open(tmp / "manifest.json", "w") as f:
            json.dump(manifest, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        final = self.dir / f"ckpt_{seq:06d}"
        os.rename(tmp, final)
        _fsync_dir(self.dir)
        for _, old in (existing + [(seq, final)])[:-self.keep]:
            shutil.rmtree(old, ignore_errors=True)
        self._last = time.perf_counter()
        self.written += 1
        self.seconds += self._last - t
        return final

    # ------------------------------------------------------------------ reading
    def latest_step(self) -> int | None:
        """The step of the newest complete checkpoint (from its manifest), or None."""
        for _, path in reversed(self._existing()):
            try:
                return int(json.loads((path / "manifest.json").read_text())["step"])
            except (OSError, ValueError, KeyError):
                continue
        return None

    def latest(self) -> Checkpoint | None:
        """The newest checkpoint that passes every check, or None; each one skipped is reported
        through ``log`` with the reason."""
        for seq, path in reversed(self._existing()):
            try:
                return self._load(seq, path)
            except Exception as exc:  # any defect of a checkpoint means: do not use it
                self.log(f"checkpoint {path} is corrupt or incomplete ({type(exc).__name__}: {exc}): skipped")
        return None

    @staticmethod
    def _load(seq: int, path: Path) -> Checkpoint:
        manifest = json.loads((path / "manifest.json").read_text())
        if manifest.get("format") != FORMAT:
            raise ValueError(f"format {manifest.get('format')!r}, expected {FORMAT!r}")
        if set(manifest["files"]) != {"state.npz", "progress.npz"}:
            raise ValueError(f"the manifest lists {sorted(manifest['files'])}, not state.npz and progress.npz")
        for name, digest in manifest["files"].items():
            if _sha256(path / name) != digest:
                raise ValueError(f"{name} does not match its checksum")
        progress = plainfile.load(path / "progress.npz")
        if not isinstance(progress, dict):
            raise ValueError("progress.npz does not hold a dict")
        sim = io.load_state(path / "state.npz")
        if int(sim.nstep) != int(manifest["step"]):
            raise ValueError(f"state is at step {sim.nstep}, manifest says {manifest['step']}")
        return Checkpoint(sim, progress, path, seq, int(sim.nstep))
