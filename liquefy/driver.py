"""The protocol driver: one loop for every laboratory test.

A protocol (:class:`Protocol`) is only the physics of a test: how it sets the walls for the next
block of steps (:meth:`Protocol.next_block`), the history row it records and the snapshots it wants
(:class:`Outcome`), and why it stops (``Outcome.stop``). :func:`run_protocol` does the rest, the
same way for all of them:

  * the output folder (:class:`liquefy.history.RunOutput`: ``history.csv`` written row by row and
    flushed, ``snapshots/``, ``meta.json``; or rows kept in memory only when ``outdir`` is None);
  * the tqdm progress bar (position and status line from the protocol);
  * Ctrl-C: a KeyboardInterrupt stops the test cleanly; the protocol's end rows are recorded, the
    meta says ``stopped_because = "interrupted"`` and the result is returned (``interrupt="raise"``
    re-raises it instead, for compactions nested inside a preparation);
  * an exception (a blow-up, a crash) closes the history (what was computed stays on disk), writes
    ``stopped_because = "error: ..."`` into meta.json and propagates;
  * meta.json: the protocol's settings at the start, then wall clock, CPU time, steps, why it
    stopped and the protocol's summary at the end; ``final_state.npz`` on request;
  * the result: the protocol turns a :class:`RunRecord` (history as arrays, timings, stop reason,
    output folder, meta) into its own result object.

Hooks: ``on_block(sim, outcome)`` is called after every block (tests use it to interrupt a run).

Checkpoints and resume (:mod:`liquefy.checkpoint`): with ``checkpoint_every_s`` (or inside
:func:`session`, which ``liquefy run`` opens with ``[engine] checkpoint_every_s``) a top-level run
with an output folder writes a checkpoint every ``checkpoint_every_s`` of wall clock [s] at a block
boundary, and one when it stops (before the protocol's end rows), keeping the last two. With
``resume`` it continues from the newest valid checkpoint instead of calling
:meth:`Protocol.begin`: the state, the protocol's progress (:meth:`Protocol.state` /
:meth:`Protocol.restore`) and the RNG state are restored, ``history.csv`` is cut to the
checkpoint's row count and continued, snapshots written after it are removed; the history then
comes out identical to an uninterrupted run's. SIGINT (Ctrl-C) and SIGTERM ask the run to stop at
the end of the current block (a second one interrupts at once): checkpoint, history flushed,
``stopped_because = "interrupted"``. A blow-up raises with the last checkpoint kept (none is
written from a blown-up state) and named in the message.

Before a new top-level run :func:`liquefy.checks.before_run` rejects physical misuse: a time step
above the critical one, walls that cross, particles outside the walls, overlaps above
``max_start_overlap`` and, for a shear test (``Protocol.shear_test``), a sample without contacts.
After every block a particle that has left the box is a blow-up.

Output folders (:mod:`liquefy.runfolder`): a new top-level run into a folder that holds another
run's results (meta.json, history.csv, snapshots, checkpoints) refuses, naming the folder, unless
``overwrite`` (which clears it) or ``resume``. Every run gets a run id (``meta.json`` ``run_id``,
and the ``run_id`` of every snapshot) so that readers can tell its snapshots from another run's.
A protocol's ``stop_reasons`` ({reason: meaning}) give ``meta.json``'s ``stop_meaning``.
"""
from __future__ import annotations

import abc

import contextlib
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import checks, io, runfolder
from .checkpoint import Checkpointer, restore_rng
from .errors import SimulationBlowUp
from .history import MemoryOutput, RunOutput

#: settings of the runs started inside :func:`session` (``liquefy run`` opens one)
_SESSION = {"checkpoint_every_s": None, "resume": False, "overwrite": False, "run_id": None, "meta": None}
_DEPTH = [0]  # nesting of run_protocol calls (a compaction inside a test's begin is nested)
_STOP = {"signal": None}  # set by the SIGINT / SIGTERM handler: stop at the end of the block
_UNSET = object()
MAX_START_OVERLAP = 0.1  #: default largest overlap / smaller radius allowed at the start of a run


@contextlib.contextmanager
def session(checkpoint_every_s: float | None = 60.0, resume: bool = False, *, overwrite: bool = False,
            run_id: str | None = None, meta: dict | None = None):
    """Runs started inside (top-level, with an output folder) checkpoint every
    ``checkpoint_every_s`` [s] of wall clock (0: only at stops; None: never) and, with ``resume``,
    continue from their newest valid checkpoint; with ``overwrite`` a folder holding another run's
    results is cleared (else such a folder is refused). run_id: the id of the run (None: a new one,
    or the resumed run's); meta: entries added to a top-level run's meta.json (``liquefy run``
    puts the config's inputs with their units there)."""
    old = dict(_SESSION)
    _SESSION.update(checkpoint_every_s=checkpoint_every_s, resume=bool(resume), overwrite=bool(overwrite),
                    run_id=run_id, meta=meta)
    try:
        yield
    finally:
        _SESSION.update(old)


@dataclass
class Outcome:
    """What a protocol reports after a block (or at the start / end of a test).

    rows: history rows to record now, in order (dicts with the protocol's columns);
    snapshots: one dict of extra fields per snapshot to write now (state of ``sim``);
    stop: why the test stops (None: go on); progress: bar position (None: leave it);
    status: bar status line; meta: entries for meta.json (at the start).
    """

    rows: list = field(default_factory=list)
    snapshots: list = field(default_factory=list)
    stop: str | None = None
    progress: float | None = None
    status: str = ""
    meta: dict = field(default_factory=dict)


@dataclass
class RunRecord:
    """What the driver hands to :meth:`Protocol.result`. history: {column: (K,) float array};
    steps: time steps of the test; wallclock_s, cpu_s [s]; outdir (None: nothing written)."""

    history: dict
    stopped_because: str
    steps: int
    wallclock_s: float
    cpu_s: float
    outdir: str | None
    meta: dict


class Protocol(abc.ABC):
    """Base class of a laboratory test. Subclasses set ``kind`` and ``columns`` and implement
    :meth:`begin`, :meth:`next_block` and :meth:`after_block`; :meth:`finish`, :meth:`summary` and
    :meth:`result` have defaults. The bar shows ``bar_total`` units of ``bar_unit``."""

    kind: str = ""
    columns: tuple = ()
    bar_total: float | None = None
    bar_unit: str = "it"
    bar_format: str | None = None

    @abc.abstractmethod
    def begin(self, sim) -> Outcome:
        """Check the inputs against ``sim``, take over its walls; the start rows and snapshots and the
        settings for meta.json (``Outcome.meta``). Raise ValueError for bad input."""

    @abc.abstractmethod
    def next_block(self, sim) -> int:
        """Set the wall controls for the next block; return the number of steps to run."""

    @abc.abstractmethod
    def after_block(self, sim, nsteps: int) -> Outcome:
        """Bookkeeping after ``nsteps`` steps: rows, snapshots, stop reason, progress."""

    def finish(self, sim, stopped: str) -> Outcome:
        """Rows and snapshots at the end (normal stop or interrupt); leave the walls at rest."""
        return Outcome()

    def summary(self, wallclock_s: float) -> dict:
        """Entries for meta.json at the end (``wallclock_s``: the run's wall clock so far)."""
        return {}

    def result(self, run: RunRecord):
        return run

    #: a shear test needs a sample with contacts at its start (checked before :meth:`begin`)
    shear_test: bool = False
    #: {stop reason: what it means}, for meta.json's ``stop_meaning`` and the summary of ``liquefy run``
    stop_reasons: dict = {}

    def state(self) -> dict:
        """The protocol's progress for a checkpoint (plain data, :mod:`liquefy.plainfile`: numbers,
        strings, lists, dicts, numpy arrays, dataclasses of them): by default every attribute (cycle
        counter, direction, next record / snapshot, ...). They come back as copies, so a protocol
        must not keep references into the simulation (its walls or arrays) between blocks: it gets
        ``sim`` in every call. Override together with :meth:`restore` for a protocol that holds
        something that is not plain data."""
        return dict(self.__dict__)

    def restore(self, state: dict) -> None:
        """Continue from :meth:`state` (the protocol object is fresh, built from the same config)."""
        self.__dict__.update(state)


#: meanings of the stop reasons the driver itself gives
STOP_REASONS = {"interrupted": "Ctrl-C or SIGTERM; `liquefy run ... --resume` continues from the last checkpoint"}


def run_protocol(sim, protocol: Protocol, outdir=None, *, progress: bool = False, meta: dict | None = None,
                 save_final_state: bool = False, interrupt: str = "stop", on_block=None,
                 checkpoint_every_s=_UNSET, resume=None, max_start_overlap: float = MAX_START_OVERLAP,
                 overwrite: bool | None = None):
    """Run ``protocol`` on ``sim`` (a :class:`liquefy.Simulation`, or None for a protocol that makes
    its own samples) and return ``protocol.result(record)``.

    outdir: output folder (history.csv, snapshots/, meta.json[, final_state.npz], checkpoints/) or
    None (history in memory only); progress: show the tqdm bar; meta: extra entries for meta.json
    (after the protocol's); save_final_state: write ``final_state.npz`` (:func:`liquefy.io.load_state`);
    interrupt: 'stop' (Ctrl-C ends the test cleanly) or 'raise'; on_block: callable(sim, Outcome);
    checkpoint_every_s: wall clock between checkpoints [s] (0: only at stops, None: none; default:
    the :func:`session`'s, none outside one); resume: continue from the newest valid checkpoint
    in ``outdir`` (default: the session's); max_start_overlap: largest overlap / smaller radius
    allowed at the start (:func:`liquefy.checks.before_run`); overwrite: clear an ``outdir`` that
    holds another run's results (default: the session's; without it such a folder is refused).
    """
    if interrupt not in ("stop", "raise"):
        raise ValueError(f"interrupt = {interrupt!r} must be 'stop' or 'raise'")
    top = _DEPTH[0] == 0
    every = _SESSION["checkpoint_every_s"] if checkpoint_every_s is _UNSET else checkpoint_every_s
    resume = _SESSION["resume"] if resume is None else bool(resume)
    overwrite = _SESSION["overwrite"] if overwrite is None else bool(overwrite)
    run_id = None
    if top and outdir is not None:
        if not resume:  # before anything is computed: a used folder is refused at once
            runfolder.claim(outdir, overwrite=overwrite)
        run_id = _SESSION["run_id"] or (runfolder.run_id_of(outdir) if resume else None) or runfolder.new_run_id()
        meta = {**(_SESSION["meta"] or {}), **(meta or {})}
    ck = Checkpointer(outdir, every) if (top and outdir is not None and sim is not None and every is not None) else None
    _DEPTH[0] += 1
    handlers = _install_signal_handlers() if top else None
    try:
        return _run(sim, protocol, outdir, progress, meta, save_final_state, interrupt, on_block, ck,
                    resume and ck is not None, max_start_overlap if top else None, run_id)
    finally:
        _DEPTH[0] -= 1
        if handlers is not None:
            _restore_signal_handlers(handlers)


def _run(sim, protocol, outdir, progress, meta, save_final_state, interrupt, on_block, ck, resume, max_overlap,
         run_id):
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    wall_before = cpu_before = 0.0
    step0 = sim.nstep if sim is not None else 0
    restored = ck.latest() if resume else None
    if resume and restored is None:
        ck.log(f"no valid checkpoint in {ck.dir}: starting the test from the beginning")
        _drop_snapshots_not_in(Path(outdir), [], 0)  # the run starts over: none of its snapshots stays
    if restored is not None:
        prog = restored.progress
        if prog.get("protocol_class") != type(protocol).__name__:
            raise ValueError(f"the checkpoint {restored.path} is of a {prog.get('protocol_class')} test, "
                             f"not of {type(protocol).__name__}: cannot resume it")
        sim.__dict__.update(restored.sim.__dict__)  # the caller's object continues as the checkpoint
        protocol.restore(prog["protocol"])
        restore_rng(prog.get("rng"))
        info = dict(prog["info"])
        info["resumed_at_steps"] = list(info.get("resumed_at_steps", [])) + [restored.step]
        info.setdefault("run_id", run_id)
        wall_before, cpu_before, step0 = prog["wallclock_s"], prog["cpu_s"], prog["step0"]
        out = RunOutput(outdir, protocol.columns, meta=info, resume_rows=prog["rows"], run_id=info["run_id"])
        _drop_snapshots_not_in(Path(outdir), prog.get("snapshots"), restored.step)
        stopped = prog["stopped"] if prog["stopped"] != "interrupted" else None
        first = Outcome()
        ck.log(f"resuming from {restored.path} (step {restored.step}, {prog['rows']} history rows)")
    else:
        if sim is not None and max_overlap is not None:
            checks.before_run(sim, shear=protocol.shear_test, max_overlap=max_overlap)
        first = protocol.begin(sim)  # bad input raises here, before any output exists
        info = {"kind": protocol.kind, **({"run_id": run_id} if run_id else {}), **first.meta, **(meta or {})}
        out = (RunOutput(outdir, protocol.columns, meta=info, run_id=run_id) if outdir is not None
               else MemoryOutput(protocol.columns))
        stopped = first.stop
    bar = None
    boundary = True  # the protocol and the state are consistent (between blocks)

    def apply(oc: Outcome):
        for row in oc.rows:
            out.append(row)
        if sim is not None:
            for extra in oc.snapshots:
                out.snapshot(sim, **extra)
        if bar is not None and oc.progress is not None:
            bar.n = oc.progress
            if oc.status:
                bar.set_postfix_str(oc.status, refresh=False)
            bar.update(0)

    def checkpoint(why):
        if not checks.state_is_finite(sim):  # never keep a blown-up state as the one to resume
            ck.log(f"step {sim.nstep}: the state is not finite; no checkpoint written, the last one is kept")
            return
        ck.write(sim, {"protocol": protocol.state(), "protocol_class": type(protocol).__name__,
                       "rows": len(out.rows), "stopped": why, "info": info, "step0": step0,
                       "snapshots": sorted(p.name for p in (Path(outdir) / "snapshots").glob("snap_*.npz")),
                       "wallclock_s": wall_before + time.perf_counter() - t0,
                       "cpu_s": cpu_before + time.process_time() - cpu0})

    def timing():
        return wall_before + time.perf_counter() - t0, cpu_before + time.process_time() - cpu0

    try:
        apply(first)
        if progress:
            from tqdm import tqdm
            # miniters=0: redrawn at every update a second or more after the last one; tqdm's default
            # (miniters from the rate so far) waited 25-30 s when the cycles slowed after liquefaction
            bar = tqdm(total=protocol.bar_total, unit=protocol.bar_unit, mininterval=1.0, miniters=0,
                       bar_format=protocol.bar_format)
        while stopped is None:
            if _STOP["signal"] is not None:
                if interrupt == "raise":
                    raise KeyboardInterrupt(_STOP["signal"])
                stopped = "interrupted"
                break
            boundary = False
            n = protocol.next_block(sim)
            if n:
                sim.run(n)
            if sim is not None:
                checks.inside_box(sim)
            oc = protocol.after_block(sim, n)
            apply(oc)
            stopped = oc.stop
            boundary = True
            if on_block is not None:
                on_block(sim, oc)
            if ck is not None and stopped is None and ck.due():
                checkpoint(None)
    except KeyboardInterrupt:
        if interrupt == "raise":
            _close(out, bar, info, "interrupted", *timing())
            raise
        stopped = "interrupted"
        if not boundary and ck is not None:
            ck.log("interrupted inside a block: no checkpoint of this point; the last one is kept")
            ck = None
    except BaseException as exc:
        if isinstance(exc, SimulationBlowUp) and ck is not None:
            last = ck.latest_step()
            kept = (f"; the last checkpoint (step {last}) is kept in {ck.dir}" if last is not None
                    else "; no checkpoint had been written yet")
            exc.args = (f"{exc.args[0] if exc.args else exc}{kept}",)
        _close(out, bar, info, f"error: {type(exc).__name__}: {exc}", *timing())
        raise
    if bar is not None:
        bar.close()
        bar = None
    if ck is not None:
        checkpoint(stopped)
    apply(protocol.finish(sim, stopped))
    wall, cpu = timing()
    extra = protocol.summary(wall)
    steps = (sim.nstep - step0) if sim is not None else int(extra.get("steps", 0))
    info.update({"wallclock_s": wall, "cpu_s": cpu, "steps": steps, "stopped_because": stopped,
                 "stop_meaning": {**STOP_REASONS, **protocol.stop_reasons}.get(stopped, ""), **extra})
    if ck is not None:
        info.update({"checkpoints_written": ck.written, "checkpoint_s": ck.seconds})
    if outdir is not None and save_final_state and sim is not None:
        io.save_state(sim, Path(outdir) / "final_state.npz")
    out.write_meta(info)
    out.close()
    hist = {c: np.array([r[c] for r in out.rows], dtype=float) for c in protocol.columns}
    return protocol.result(RunRecord(hist, stopped, steps, wall, cpu, str(outdir) if outdir is not None else None,
                                     info))


def _drop_snapshots_not_in(outdir: Path, keep, step: int) -> None:
    """Remove the snapshots written after the checkpoint (those not in ``keep``, its list; without
    a list, those after its ``step``): the resumed run writes them again."""
    for p in (outdir / "snapshots").glob("snap_*.npz"):
        stem = p.stem[5:]
        if (p.name not in keep) if keep is not None else (stem.isdigit() and int(stem) > step):
            p.unlink()


def _install_signal_handlers():
    """SIGINT and SIGTERM set the stop flag (the run stops at the end of the block); a second one
    raises KeyboardInterrupt at once. Only in the main thread; returns the old handlers."""
    _STOP["signal"] = None
    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        if _STOP["signal"] is not None:
            raise KeyboardInterrupt(signal.Signals(signum).name)
        _STOP["signal"] = signal.Signals(signum).name
        print(f"\n{signal.Signals(signum).name}: stopping at the end of this block (again to stop at once)",
              file=sys.stderr, flush=True)

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, handler)
        except (ValueError, OSError):
            pass
    return old


def _restore_signal_handlers(old) -> None:
    for sig, h in old.items():
        signal.signal(sig, h)
    _STOP["signal"] = None


def _close(out, bar, info, why, wall, cpu):
    if bar is not None:
        bar.close()
    info.update({"wallclock_s": wall, "cpu_s": cpu, "stopped_because": why})
    out.write_meta(info)
    out.close()
