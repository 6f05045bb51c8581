"""While numba compiles, a live line says what is compiling and for how long (never silent), and
the time per compiled function is kept (benchmarks/first_run_compile.py prints it)."""
import sys
import threading
import time
from types import SimpleNamespace

import numba
import pytest

from liquefy import compiling


def _event(f):
    return SimpleNamespace(data={"dispatcher": SimpleNamespace(py_func=f)})


def test_the_live_line_names_what_compiles_while_it_compiles(monkeypatch):
    monkeypatch.setattr(compiling, "TICK", 0.02)
    said, lines = [], []
    compiling.watch(said.append, status=lines.append)

    def advance():
        pass

    listener = compiling._STATE["listener"]
    listener.on_start(_event(advance))
    deadline = time.perf_counter() + 30.0
    while not any(isinstance(s, str) for s in lines) and time.perf_counter() < deadline:
        time.sleep(0.02)  # a compilation that lasts: the ticker speaks while it runs
    listener.on_end(_event(advance))
    while lines[-1:] != [None] and time.perf_counter() < deadline:
        time.sleep(0.02)
    texts = [s for s in lines if isinstance(s, str)]
    assert said == [compiling.NOTICE]
    assert texts and all(t.startswith(f"  compiling {__name__}.{advance.__qualname__}: ") for t in texts), lines
    assert lines[-1] is None  # the line is cleared when the compilation ends
    assert compiling.per_function()[f"{__name__}.{advance.__qualname__}"] > 0


def test_a_compilation_inside_another_is_listed_under_it():
    compiling.watch(lambda m: None, status=lambda s: None)

    def outer():
        pass

    def inner():
        pass

    listener = compiling._STATE["listener"]
    listener.on_start(_event(outer))
    listener.on_start(_event(inner))
    time.sleep(0.01)
    listener.on_end(_event(inner))
    listener.on_end(_event(outer))
    (d0, n0, s0), (d1, n1, s1) = compiling.compilations()[-2:]
    assert (n0, n1) == (f"{__name__}.{outer.__qualname__}", f"{__name__}.{inner.__qualname__}")
    assert d1 == d0 + 1 and s0 >= s1 >= 0.01


def test_a_real_compilation_is_timed_by_function():
    compiling.watch(lambda m: None, status=lambda s: None)

    @numba.njit(cache=False)
    def fresh_kernel(x):
        return x * 3.0

    assert fresh_kernel(1.0) == 3.0
    assert any(k.endswith("fresh_kernel") for k in compiling.per_function())


def test_the_status_on_a_log_is_one_line_per_interval(monkeypatch):
    import io

    buf = io.StringIO()
    status = compiling._Status(buf)
    monkeypatch.setattr(compiling, "TICK_LOG", 1e9)
    status("  compiling a: 1 s")  # the first line is written, the next ones wait for the interval
    status("  compiling a: 2 s")
    status(None)
    assert buf.getvalue() == "  compiling a: 1 s\n"


def test_on_fresh_stack_returns_the_result_or_raises_the_error_of_another_thread():
    assert compiling.on_fresh_stack(lambda a, b: (a + b, threading.current_thread().name), 2, 3) == (
        5, "liquefy-compile-call")

    def fails(x):
        raise ValueError(f"x = {x} is out of range")

    with pytest.raises(ValueError, match="x = 7 is out of range"):
        compiling.on_fresh_stack(fails, 7)


def test_the_status_goes_to_stdout_as_it_is_and_a_closed_stream_drops_the_line(monkeypatch):
    """The default live line writes to the stdout of the moment (a test runner swaps it per test and
    closes the old one while a compilation's ticker may still run); a closed stream drops the line."""
    import io

    monkeypatch.setattr(compiling, "TICK_LOG", 0.0)
    status = compiling._Status()
    first, second = io.StringIO(), io.StringIO()
    monkeypatch.setattr(sys, "stdout", first)
    status("  compiling a: 1 s")
    monkeypatch.setattr(sys, "stdout", second)
    status("  compiling a: 2 s")
    assert (first.getvalue(), second.getvalue()) == ("  compiling a: 1 s\n", "  compiling a: 2 s\n")
    second.close()
    status("  compiling a: 3 s")       # no ValueError from the closed stream
    status(None)
