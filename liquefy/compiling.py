"""Say so while numba compiles: the first run compiles the kernels (about half a minute for the
main job, longer on a loaded machine), later runs load them from numba's cache and compile
nothing.

:func:`watch` registers a listener on numba's compile events (``numba.core.event``, kind
``numba:compile``), which numba emits only when it really compiles, not when it loads a cached
function; so the messages appear exactly when the cache is cold (first run, a new effect, an
edited kernel) and never on a warm run. While a compilation runs, a live line says what is being
compiled and for how long (refreshed every :data:`TICK` seconds on a terminal, a new line every
:data:`TICK_LOG` seconds otherwise), so the screen is never silent for long. :func:`seconds` is the
wall clock spent compiling so far, :func:`per_function` the same per compiled function, and
:func:`compilations` every compilation with the ones it started inside it (what a kernel's time is
made of). :func:`on_fresh_stack` runs a call that compiles on a thread of its own (why: its docstring).
"""
from __future__ import annotations

import sys
import threading
import time

#: measured with benchmarks/first_run_compile.py --main-job: 30-42 s of compilation for the main job on an idle
#: 2-core machine (the one-thread step ``_step`` of the engine loop most of it)
NOTICE = ("compiling numba kernels (first run only: about half a minute on an idle machine, longer on a "
          "busy one; later runs load them from the cache; what compiles is shown as it goes) ...")
#: seconds between refreshes of the live line on a terminal, and between lines in a log
TICK = 1.0
TICK_LOG = 5.0

_STATE = {"listener": None, "depth": 0, "t0": 0.0, "seconds": 0.0, "count": 0, "said": False, "say": None,
          "status": None, "stack": [], "per": {}, "log": [], "ticker": None}
_LOCK = threading.Lock()


def _say(msg: str) -> None:
    try:
        from tqdm import tqdm
        tqdm.write(msg, file=sys.stdout)  # above a running progress bar, not through it
    except ImportError:
        print(msg, flush=True)
    sys.stdout.flush()


class _Status:
    """The live line: rewritten in place on a terminal, one line per TICK_LOG seconds otherwise.

    stream: where it goes (default: ``sys.stdout`` as it is at each write, so a stream replaced since
    :func:`watch`, a closed capture of a test runner, is never written to). The line is advisory: a
    stream that is closed or fails drops it rather than stopping the compilation's ticker."""

    def __init__(self, stream=None):
        self._stream = stream
        self.last = -float("inf")
        self.width = 0

    @property
    def stream(self):
        return self._stream if self._stream is not None else sys.stdout

    def __call__(self, text: str | None) -> None:
        try:
            self._show(text)
        except (ValueError, OSError):   # closed or gone: the live line is dropped, the compilation goes on
            self.width = 0

    def _show(self, text: str | None) -> None:
        stream = self.stream
        tty = bool(getattr(stream, "isatty", lambda: False)())
        if text is None:  # compilation over: clear the line
            if tty and self.width:
                stream.write("\r" + " " * self.width + "\r")
                stream.flush()
            self.width = 0
            return
        now = time.perf_counter()
        if tty:
            stream.write("\r" + text.ljust(self.width))
            self.width = max(self.width, len(text))
        elif now - self.last >= TICK_LOG:
            stream.write(text + "\n")
        else:
            return
        self.last = now
        stream.flush()


def _name(ev) -> str:
    d = getattr(ev, "data", None) or {}
    disp = d.get("dispatcher")
    f = getattr(disp, "py_func", None)
    mod = getattr(f, "__module__", "") or ""
    # generated kernel modules are named by a hash: say "kernels" rather than the hash
    mod = "kernels" if mod.startswith("liquefy_kernels_") else mod
    return f"{mod}.{f.__qualname__}" if f is not None else "a numba function"


def status_line(name: str, elapsed: float, total: float, count: int) -> str:
    """The live line's text: what is compiling, for how long, and the total so far."""
    return f"  compiling {name}: {elapsed:.0f} s (compilation so far {total:.0f} s, {count} function(s))"


def _tick() -> None:
    while True:
        time.sleep(TICK)
        with _LOCK:
            if _STATE["depth"] == 0:
                _STATE["ticker"] = None
                _STATE["status"](None)
                return
            name, t_start, _ = _STATE["stack"][-1]
            now = time.perf_counter()
            total = _STATE["seconds"] + now - _STATE["t0"]
            _STATE["status"](status_line(name, now - t_start, total, _STATE["count"]))


def watch(say=None, status=None) -> None:
    """Print :data:`NOTICE` (through ``say``, default: above any tqdm bar on stdout) when numba
    next starts a compilation (once per call of :func:`watch`), show the live line (through
    ``status``: a callable taking the line's text, or None when the compilation ends; default:
    stdout) while it runs, and count the time spent compiling."""
    from numba.core import event

    _STATE["say"] = say or _say
    _STATE["status"] = status or _Status()
    _STATE["said"] = False
    if _STATE["listener"] is not None:
        return

    class _Listener(event.Listener):
        def on_start(self, ev):
            with _LOCK:
                now = time.perf_counter()
                if _STATE["depth"] == 0:
                    _STATE["t0"] = now
                    if not _STATE["said"]:
                        _STATE["said"] = True
                        _STATE["say"](NOTICE)
                    if _STATE["ticker"] is None:
                        _STATE["ticker"] = threading.Thread(target=_tick, daemon=True, name="liquefy-compiling")
                        _STATE["ticker"].start()
                _STATE["count"] += 1
                name = _name(ev)
                _STATE["log"].append([_STATE["depth"], name, 0.0])
                _STATE["stack"].append((name, now, len(_STATE["log"]) - 1))
                _STATE["depth"] += 1

        def on_end(self, ev):
            with _LOCK:
                now = time.perf_counter()
                name, t_start, at = _STATE["stack"].pop()
                _STATE["log"][at][2] = now - t_start
                _STATE["depth"] -= 1
                if not _STATE["stack"]:  # time of the outermost compilation (it includes the ones it starts)
                    _STATE["per"][name] = _STATE["per"].get(name, 0.0) + now - t_start
                if _STATE["depth"] == 0:
                    _STATE["seconds"] += now - _STATE["t0"]

    _STATE["listener"] = _Listener()
    event.register("numba:compile", _STATE["listener"])


def on_fresh_stack(fn, *args):
    """``fn(*args)`` in a new thread, waited for: its result, or its exception raised here.

    For a call that compiles. CPython 3.11 keeps its frames in 16 KiB chunks, maps a new chunk
    when a call crosses the end of the last one and unmaps it as soon as the calls return below
    it; numba's compiler recurses deeply (``copy.deepcopy`` of its IR at every inlining), and at
    the depth ``liquefy run`` reaches the engine loop its recursion crossed one such boundary back
    and forth: 528 000 mmap/munmap pairs of 16 KiB in a short run (``strace``), 620 000 page faults
    while ``_step`` compiled (``getrusage``) against about 90 000 on a fresh stack, and 23.4-29.1 s
    of CPU time for it instead of 17.4-19.4 s (the same kernel and signature). A new thread starts
    its own frame stack, at the depth of a bare script's call."""
    out = {}

    def call():
        try:
            out["value"] = fn(*args)
        except BaseException as exc:  # raised again in the caller's thread
            out["error"] = exc

    t = threading.Thread(target=call, name="liquefy-compile-call", daemon=True)
    t.start()
    t.join()
    if "error" in out:
        raise out["error"]
    return out.get("value")


def seconds() -> float:
    """Wall clock [s] spent in numba compilations since :func:`watch` (0 on a warm cache)."""
    return _STATE["seconds"]


def per_function() -> dict[str, float]:
    """{function: wall clock [s] of its compilations since :func:`watch`} (outermost ones: a kernel's
    time includes the functions it compiles on the way)."""
    return dict(_STATE["per"])


def compilations() -> list[tuple[int, str, float]]:
    """Every compilation since the first :func:`watch`, in the order they started: (depth, function,
    wall clock [s]). Depth 0 is an outermost one (:func:`per_function` sums those); one of depth
    d + 1 ran inside the depth d one listed before it, and its time is part of that one's."""
    return [tuple(r) for r in _STATE["log"]]
