"""The smallest loop problem that runs real DEM jobs, and the process bookkeeping of the tests that
start `liquefy` commands and Dask processes (tests/test_workers_stop.py, tests/test_dask_cluster.py).

One drained biaxial test (2D, 100 discs, 2 % axial strain) made by liquefy itself at a friction
the model does not have, on a packing (seed 101) the model never uses; the model's seeds are 1
and 2, so `compare` is 2 sample preparations and 2 runs, and `diagnose` many more.

It also holds the TOML texts that several test files write (the loop's model, a lab's measurements,
a study's base test), so that a change of the file format is made in one place.
"""
from __future__ import annotations

import os
import signal
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil

from liquefy.calibrate.synthetic import write_measurements

ROOT = Path(__file__).resolve().parents[1]
LOADING = {"inertial_number": 3e-3, "max_strain": 0.02}
#: the model under test of the loop's problems: linear + Coulomb 30 deg (MODEL.toml's [model] sections)
LINEAR_MODEL = """[model]
normal = "linear"
[model.params]
young = 5e8
stiffness_ratio = 0.1
friction_deg = 30.0
"""
#: MODEL.toml's [sample] and [engine] of the loop's problems, one thread; placeholders n, seeds
SAMPLE_AND_ENGINE = """[sample]
n = {n}
seeds = {seeds}
[engine]
damping = 0.2
threads = 1
"""
#: MODEL.toml of the loop's problems, its friction free; placeholders n, seeds, inertial, max_strain
MODEL_TEMPLATE = (LINEAR_MODEL + "[free]\nfriction_deg = [10.0, 60.0]\n" + SAMPLE_AND_ENGINE
                  + "[loading]\ninertial_number = {inertial}\nmax_strain = {max_strain}\n")
#: the drained biaxial tests of the loop's proof (tests/test_loop.py, benchmarks/identification.py):
#: calibration at 50 and 200 kPa, validation at 100 kPa, and their loading
BIAXIAL_LOADING = {"inertial_number": 3e-3, "max_strain": 0.05}
BIAXIAL_TESTS = [{"name": "s50", "kind": "drained_biaxial", "sigma3": 50e3, "compaction_friction_deg": 10.0},
                 {"name": "s200", "kind": "drained_biaxial", "sigma3": 200e3, "compaction_friction_deg": 10.0},
                 {"name": "s100", "kind": "drained_biaxial", "sigma3": 100e3, "compaction_friction_deg": 10.0,
                  "role": "validation"}]
#: the tiny problem's MODEL.toml (`write_problem`): for the tests of the commands' plumbing (signals, Dask,
#: refusals), not of the loop's power, so two candidates keep its runs few; no test of a verdict uses it
MODEL_TOML = (MODEL_TEMPLATE.format(n=100, seeds=[1, 2], inertial=LOADING["inertial_number"], max_strain=LOADING["max_strain"])
              + '[diagnose]\ncandidates = ["rolling", "viscous"]\n')
#: MEASUREMENTS.toml of one drained triaxial lab test at 100 kPa; placeholder curve (its CSV file)
MEASUREMENTS_TEMPLATE = """title = "dense, drained"
[material]
density = 2660.0
gsd = "kfs"
scale = 10.0
[[tests]]
name = "s100"
kind = "drained_triaxial"
sigma3 = 100e3
e0 = 0.7613
curve = "{curve}"
columns = {{ axial_strain = "axial_strain", q = "q_kPa", volumetric_strain = "volumetric_strain" }}
units = {{ q = "kPa", axial_strain = "%", volumetric_strain = "%" }}
role = "calibration"
"""
#: a study's [base] test: a 60-disc drained biaxial test; placeholder max_strain
STUDY_BASE_TEMPLATE = """[base.test]
kind = "drained_biaxial"
[base.sample]
n = 60
compaction_friction_deg = 5.0
[base.model.params]
friction_deg = 25.0
[base.loading]
sigma3 = 1e5
max_strain = {max_strain}
inertial_number = 1e-2
snapshot_every = 0.0
"""


def write_problem(folder: Path) -> tuple[Path, Path]:
    """MODEL.toml and MEASUREMENTS.toml of the tiny problem in ``folder`` (one DEM run here)."""
    folder.mkdir(parents=True, exist_ok=True)
    meas = write_measurements(folder / "data", {"normal": "linear", "params": {"friction_deg": 25.0}},
                              [{"name": "s100", "kind": "drained_biaxial", "sigma3": 100e3,
                                "compaction_friction_deg": 10.0}],
                              n=100, seed=101, engine={"threads": 1}, loading=LOADING)
    model = folder / "MODEL.toml"
    model.write_text(MODEL_TOML)
    return model, meas


def env(*extra_paths) -> dict:
    """The environment of a child process that imports this checkout (and ``extra_paths``)."""
    paths = [str(ROOT), *map(str, extra_paths)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


def start(argv, log: Path, extra_paths=()) -> subprocess.Popen:
    """Start ``argv`` in a session of its own (its processes are found by session id), output to ``log``
    (a file, not a pipe: a process left behind must not block the test on a read), with SIGINT at its
    default, as a terminal starts a command: a suite started in the background by a non-interactive shell
    runs with SIGINT ignored (POSIX shells ignore it for asynchronous commands), an ignored signal stays
    ignored across fork and exec, and Ctrl-C would then never reach the command under test."""
    with open(log, "wb") as f:
        return subprocess.Popen(argv, cwd=ROOT, env=env(*extra_paths), stdin=subprocess.DEVNULL, stdout=f,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def live_in_session(sid: int) -> list[psutil.Process]:
    """The processes of session ``sid`` that are not zombies (a zombie computes nothing)."""
    out = []
    for p in psutil.process_iter(["status"]):
        try:
            if os.getsid(p.pid) == sid and p.info["status"] != psutil.STATUS_ZOMBIE:
                out.append(p)
        except (ProcessLookupError, PermissionError, psutil.Error):
            pass
    return out


def wait_until(cond, timeout: float, what: str, poll: float = 0.25):
    """cond()'s first true value within ``timeout`` seconds, else AssertionError naming ``what``."""
    end = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within {timeout:g} s")
        time.sleep(poll)


def end_session(sid: int) -> None:
    """SIGKILL what is left of session ``sid`` (the processes a test started), one by one by id."""
    for p in live_in_session(sid):
        try:
            p.send_signal(signal.SIGKILL)
        except psutil.Error:
            pass


def liquefy(*args) -> list[str]:
    return [sys.executable, "-m", "liquefy.cli", *map(str, args)]


#: MEASUREMENTS.toml of one cyclic biaxial lab test on a stated preparation (tests/test_tamping.py,
#: tests/test_pluviation.py); placeholder prep: its preparation keys, one per line
CYCLIC_PREPARATION_MEASUREMENTS = """
[material]
gsd = "kfs"
[[tests]]
name = "cyc"
kind = "cyclic_biaxial"
p0 = "30 kPa"
q_amp = "10 kPa"
mode = "stress"
{prep}
curve = "c.csv"
columns = {{ cycle = "cycle", p = "p", q = "q", shear_strain = "gamma" }}
units = {{ p = "Pa", q = "Pa" }}
"""


def read_cyclic_preparation(tmp_path: Path, prep: str):
    """The measurements of :data:`CYCLIC_PREPARATION_MEASUREMENTS` with the keys ``prep``, read as the loop reads
    them (a 12-row decaying curve beside them)."""
    from liquefy.calibrate.measurements import read_measurements

    (tmp_path / "c.csv").write_text("cycle,p,q,gamma\n" + "\n".join(f"{c},{30e3 - 1e3 * c},{1e4 * (-1) ** c},{0.0}"
                                                                    for c in range(12)))
    p = tmp_path / "MEASUREMENTS.toml"
    p.write_text(CYCLIC_PREPARATION_MEASUREMENTS.format(prep=prep))
    return read_measurements(p)
