"""Where the first run's time goes: numba compilation per kernel, on a cold cache and on a warm one.

Runs, in a fresh subprocess with empty NUMBA_CACHE_DIR and LIQUEFY_KERNEL_DIR, a tiny simulation
(60 discs or spheres, a few steps) and the measurements a run makes (stress, energy, time step), and
prints the wall clock of every compiled function (``liquefy.compiling.per_function``: the
outermost compilations, each including what it compiles on the way), under each the kernels it
compiled inside it that took 0.5 s or more (``liquefy.compiling.compilations``), the total
compilation and the wall clock of the whole. The same run again on the now warm cache shows what a
second run costs.

    python benchmarks/first_run_compile.py [--dim 2|3] [--threads 1]
    python benchmarks/first_run_compile.py --main-job

``--main-job`` instead runs the README's main command, ``liquefy run experiments/cyclic_stress.toml``
(into a temporary ``--out``), on empty caches as on a fresh clone, and prints its split: compilation,
sample preparation, the test, the whole, its CPU time (about the wall clock of an idle machine, whatever
else runs) and the longest time the screen stayed silent.

Say what else ran on the machine when you quote the figures (the script prints the load average).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
from liquefy import compiling
compiling.watch(say=lambda m: None, status=lambda s: None)
import numpy as np
from liquefy import measure
from liquefy.laws import ContactModel
from liquefy.packing import random_cloud
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls
dim = int(sys.argv[1])
t_import = time.perf_counter() - t0
r = np.random.default_rng(1).uniform(0.8e-3, 1.2e-3, 60)
x, r, lo, hi = random_cloud(r, dim, seed=1)
sim = Simulation(Particles.create(x, r), Walls.box(lo, hi), ContactModel(), damping=0.2)
sim.run(20)
measure.stress_tensor(sim)
measure.elastic_energy(sim)
print(json.dumps({"import_s": t_import, "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time(),
                  "compile_s": compiling.seconds(),
                  "per_function": compiling.per_function(), "compilations": compiling.compilations()}))
'''


def run(dim: int, threads: int, env: dict) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(dim)], cwd=ROOT,
                         env={**env, "NUMBA_NUM_THREADS": str(threads)}, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def inner(compilations: list, name: str, least: float = 0.5) -> list[tuple[int, str, float]]:
    """The compilations (depth >= 1, of ``least`` seconds or more) started inside the outermost
    compilations of ``name``, with their depth below it."""
    out, inside = [], False
    for depth, fn, s in compilations:
        if depth == 0:
            inside = fn == name
        elif inside and s >= least:
            out.append((depth, fn, s))
    return out


def main_job(env: dict) -> int:
    """The README's main command on empty caches: its split and its longest silence."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**env, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba"), "LIQUEFY_KERNEL_DIR": str(Path(tmp) / "kernels")}
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-u", "-m", "liquefy.cli", "run", "experiments/cyclic_stress.toml",
                                 "--out", str(Path(tmp) / "out")], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT)
        out, last, silent = b"", t0, 0.0
        # raw bytes as they come: a text stream would hold back a frame that ends in \r (the tqdm bar,
        # the live line) until the next one, to see whether \n follows
        while chunk := os.read(proc.stdout.fileno(), 65536):
            now = time.perf_counter()
            silent = max(silent, now - last)
            last = now
            out += chunk
        rc = proc.wait()
        wall = time.perf_counter() - t0
        # CPU time of the command (its only child here): about the wall clock of an idle machine, whatever
        # else runs on this one
        cpu = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = cpu.ru_utime + cpu.ru_stime
        load1 = os.getloadavg()[0]
    text = out.decode(errors="replace").replace("\r", "\n")
    if rc != 0:
        print(text)
        return rc
    found = {key: re.search(pattern, text) for key, pattern in (
        ("limits", r"e_min = \S+, e_max = \S+ \((\d+) s\)"), ("prepared", r"sample prepared in ([\d.]+) s"),
        ("test", r"wall clock: test ([\d.]+) s"), ("compiled", r"numba compiled for (\d+) s"),
        ("steps", r"cycles, (\d+) steps"))}
    got = {k: (m.group(1) if m else "?") for k, m in found.items()}
    print(f"the main job on a fresh clone (empty caches), {os.cpu_count()} cores; "
          f"load average {load0:.1f} -> {load1:.1f}")
    print(f"  total {wall:.1f} s, of which numba compiling {got['compiled']} s; e_min / e_max {got['limits']} s and "
          f"the sample's preparation {got['prepared']} s (with what they compile), the test {got['test']} s "
          f"({got['steps']} steps)")
    print(f"  CPU time of the command {cpu:.1f} s (about its wall clock on an idle machine)")
    print(f"  longest silence on screen: {silent:.1f} s")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dim", type=int, choices=(2, 3), default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--main-job", action="store_true", help="the README's main command instead, and its split")
    a = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if a.main_job:
        return main_job(env)
    with tempfile.TemporaryDirectory() as tmp:
        env.update(NUMBA_CACHE_DIR=str(Path(tmp) / "numba"), LIQUEFY_KERNEL_DIR=str(Path(tmp) / "kernels"))
        load0 = os.getloadavg()[0]
        cold = run(a.dim, a.threads, env)
        warm = run(a.dim, a.threads, env)
        load1 = os.getloadavg()[0]
    print(f"first run compile figures, {a.dim}D, {a.threads} thread(s); load average {load0:.1f} -> {load1:.1f} "
          f"on {os.cpu_count()} cores")
    print(f"{'function (and what it compiled inside, 0.5 s or more)':60s} {'cold [s]':>9s}")
    for name, s in sorted(cold["per_function"].items(), key=lambda kv: -kv[1]):
        print(f"{name:60s} {s:9.1f}")
        for depth, fn, t in inner(cold["compilations"], name):
            print(f"{'  ' * depth + fn:60s} {t:9.1f}")
    for label, r in (("cold cache", cold), ("warm cache", warm)):
        print(f"{label}: total {r['wall_s']:.1f} s, of which compiling {r['compile_s']:.1f} s, "
              f"imports {r['import_s']:.1f} s; CPU time {r['cpu_s']:.1f} s (about the wall clock of an idle machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
