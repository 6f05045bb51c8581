"""Regenerate the main job's numbers and figures in docs/ from the default settings (issue 25 item 3).

    python -m liquefy.docs_figures [--cold] [--skip-frequency] [--out out/docs_figures]

1. Runs the main job, ``liquefy run experiments/cyclic_stress.toml``, into a fresh folder as a user
   would (``python -m liquefy.cli``, stdout and stderr merged) and writes what it printed to
   ``docs/first_run_transcript.txt`` (the tqdm bar shown by its last frame), with a header naming the
   commit, the date, the load average and whether numba's cache was cold. ``--cold`` points
   ``NUMBA_CACHE_DIR`` and ``LIQUEFY_KERNEL_DIR`` at new empty folders, so the run compiles
   everything as on a fresh install (minutes on a busy machine); by default the caches are warm
   (the expensive part done once).
2. Runs the dense variant, ``experiments/cyclic_stress_dense.toml``, the same way, into
   ``docs/dense_run_transcript.txt``.
3. Copies both figures to ``docs/cyclic_stress.png`` and ``docs/cyclic_stress_dense.png`` and writes
   the main-job and dense-job tables of ``docs/cyclic.md`` (between their markers) from the transcripts:
   :func:`transcript_figures` reads the numbers, :func:`figures_table` writes them, and
   ``tests/test_docs_figures.py`` checks that the two agree.
4. Runs ``experiments/cyclic_seed_frequency.py --write-docs`` (samples cached in ``out/``), which
   writes the seed-frequency table of ``docs/cyclic.md``.

It needs a source checkout (``experiments/`` and ``docs/`` beside the package).
"""
from __future__ import annotations

import argparse
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
MAIN = "experiments/cyclic_stress.toml"
DENSE = "experiments/cyclic_stress_dense.toml"
TRANSCRIPT = DOCS / "first_run_transcript.txt"
DENSE_TRANSCRIPT = DOCS / "dense_run_transcript.txt"
CYCLIC_DOC = DOCS / "cyclic.md"
BEGIN = "<!-- main-job figures: written by python -m liquefy.docs_figures from docs/first_run_transcript.txt -->"
END = "<!-- end of main-job figures -->"
DENSE_BEGIN = "<!-- dense-job figures: written by python -m liquefy.docs_figures from docs/dense_run_transcript.txt -->"
DENSE_END = "<!-- end of dense-job figures -->"

#: what the transcript says, as (key, regular expression); every group is kept as printed
PATTERNS = (
    ("e0", r"sample prepared in [\d.]+ s: e0 = ([\d.]+)"),
    ("porosity", r"sample prepared in [\d.]+ s: e0 = [\d.]+, porosity = ([\d.]+)"),
    ("ID", r"sample prepared in [^\n]*?ID = (-?[\d.]+) \(e_min"),
    ("e_min", r"sample prepared in [^\n]*?\(e_min ([\d.]+), e_max"),
    ("e_max", r"sample prepared in [^\n]*?e_max ([\d.]+)\)"),
    ("outcome", r"stress cycles: (initial liquefaction after [\d.]+ cycles|no initial liquefaction[^;]*);"),
    ("N", r"stress cycles: initial liquefaction after ([\d.]+) cycles"),
    ("cycles", r"stress cycles: [^;]*; ([\d.]+) cycles, \d+ steps"),
    ("steps", r"stress cycles: [^;]*; [\d.]+ cycles, (\d+) steps"),
    ("stopped", r"stopped because: (\w+)"),
    ("test_wallclock_s", r"wall clock: test ([\d.]+) s"),
    ("total_wallclock_s", r"wall clock: test [\d.]+ s, total ([\d.]+) s"),
    ("command_wall_s", r"\[time: ([\d.]+) s wall"),
    ("command_cpu_s", r"\[time: [\d.]+ s wall, ([\d.]+) s cpu"),
    ("load_average", r"load average ([\d.]+ [\d.]+ [\d.]+)"),
)
#: the meaning of each key in docs/cyclic.md's table
MEANINGS = {
    "e0": "void ratio after preparation", "porosity": "porosity after preparation",
    "ID": "relative density against e_min / e_max of the same cloud", "e_min": "e of the cloud compacted at 0 deg",
    "e_max": "e of the cloud compacted at 60 deg", "outcome": "what the test reached",
    "N": "cycles to initial liquefaction (p <= 0.05 p0)", "cycles": "cycles run (N + post_cycles)",
    "steps": "time steps of the test", "stopped": "why the test stopped",
    "test_wallclock_s": "wall clock of the test [s]", "total_wallclock_s": "wall clock of the command as it reports it [s]",
    "command_wall_s": "wall clock of the command, process start to exit [s]",
    "command_cpu_s": "CPU time of the command, user + sys [s] (on an idle 2-core machine the wall clock is about this)",
    "load_average": "load average (1, 5, 15 min) when the transcript was made (the machine is shared)",
}


def transcript_figures(text: str) -> dict:
    """The main-job figures of a transcript of ``liquefy run``: {key: the text printed} for every key of
    :data:`PATTERNS` that the first run (the part before the second ``$`` command) shows."""
    head, _, rest = text.partition("\n$ ")
    first = head + "\n$ " + rest.split("\n$ ")[0] if rest else text  # the header and the first command
    out = {}
    for key, pattern in PATTERNS:
        m = re.search(pattern, first)
        if m:
            out[key] = m.group(1)
    return out


def figures_table(fig: dict) -> str:
    """The markdown table of docs/cyclic.md: one row per figure, its value as the transcript printed it."""
    rows = ["| figure | value | meaning |", "|---|---|---|"]
    rows += [f"| {k} | {fig[k]} | {MEANINGS[k]} |" for k, _ in PATTERNS if k in fig]
    return "\n".join(rows)


def quoted_figures(doc_text: str, begin: str = BEGIN, end: str = END) -> dict:
    """The figures docs/cyclic.md quotes in its main-job table (or the table between ``begin`` and
    ``end``): {key: value}."""
    m = re.search(re.escape(begin) + "(.*?)" + re.escape(end), doc_text, flags=re.S)
    if m is None:
        raise ValueError(f"docs/cyclic.md has no table between the markers {begin!r} and {end!r}")
    out = {}
    for line in m.group(1).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] in MEANINGS:
            out[cells[0]] = cells[1]
    return out


def write_block(doc: Path, begin: str, end: str, body: str) -> None:
    """Replace the text between ``begin`` and ``end`` in ``doc`` (or append both)."""
    text = doc.read_text()
    block = f"{begin}\n{body}\n{end}"
    if begin in text:
        text = re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S)
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    doc.write_text(text)


#: a frame of the tqdm bar ("  6%|▌   | 2.21/40.0 cycles [...]")
_BAR = re.compile(r"^\s*\d+%\|")


def _last_frames(text: str) -> str:
    """The text as a terminal shows it at the end: of the frames of the progress bar (separated by
    carriage returns, or by newlines when the output is not a terminal) the last, blank lines dropped."""
    lines = [line.split("\r")[-1] if line.rstrip("\r") else line for line in text.replace("\r\n", "\n").split("\n")]
    out = []
    for line in lines:
        if _BAR.match(line) and out and (_BAR.match(out[-1]) or not out[-1].strip()):
            out[-1] = line
        elif line.strip() or not out or not _BAR.match(out[-1]):
            out.append(line)
    return "\n".join(x for x in out if x.strip())


def run_command(args: list[str], env: dict) -> tuple[str, int, float, float]:
    """Run ``python -m liquefy.cli ARGS`` in the checkout; (what it printed, exit status, wall clock [s],
    CPU time user + sys [s]). On a shared machine the CPU time is the figure that carries over to an idle
    one (the wall clock there is about the CPU time, less with two threads)."""
    t = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([sys.executable, "-m", "liquefy.cli", *args], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return _last_frames(p.stdout), p.returncode, time.perf_counter() - t, cpu


def _header(cold: bool) -> str:
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    cache = ("an empty numba cache and kernel folder (--cold: compiles everything, as a fresh install)" if cold
             else "numba's cache warm (kernels compiled by an earlier run; --cold measures a first compilation)")
    return (f"# Transcript of the README's main command, written by python -m liquefy.docs_figures.\n"
            f"# Commit {commit}{' with uncommitted changes' if dirty else ''}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
            f"{os.cpu_count()} cores, load average {load} (1, 5, 15 min) at the start; {cache}.\n"
            f"# stdout and stderr merged; the tqdm bar is one line that updates in place, shown by its last frame.\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m liquefy.docs_figures", description=__doc__.split("\n")[0])
    ap.add_argument("--cold", action="store_true", help="empty numba cache and kernel folder: a first compilation")
    ap.add_argument("--skip-frequency", action="store_true", help="do not re-run experiments/cyclic_seed_frequency.py")
    ap.add_argument("--out", default=str(ROOT / "out" / "docs_figures"))
    a = ap.parse_args(argv)
    if not (ROOT / MAIN).is_file() or not CYCLIC_DOC.is_file():
        print(f"liquefy: error: docs_figures needs a source checkout: {ROOT / MAIN} or {CYCLIC_DOC} is missing",
              file=sys.stderr)
        return 2
    out = Path(a.out)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    tmp = None
    if a.cold:
        tmp = tempfile.mkdtemp(prefix="liquefy_cold_")
        env.update(NUMBA_CACHE_DIR=str(Path(tmp) / "numba"), LIQUEFY_KERNEL_DIR=str(Path(tmp) / "kernels"))
    header = _header(a.cold)
    parts = []
    main_out = out / "first_run"
    if main_out.exists():
        shutil.rmtree(main_out)  # a fresh folder, as a new user's
    shown = str(main_out.relative_to(ROOT) if main_out.is_relative_to(ROOT) else main_out)
    for args in (["run", MAIN, "--out", shown], ["run", MAIN, "--out", shown]):  # the second is refused
        text, rc, wall, cpu = run_command(args, env)
        parts.append(f"$ python -m liquefy.cli {' '.join(args)}\n{text.rstrip()}\n"
                     f"[time: {wall:.2f} s wall, {cpu:.2f} s cpu (user + sys)]\n[exit status {rc}]\n")
        print(parts[-1], flush=True)
    TRANSCRIPT.write_text(header + "\n" + "\n".join(parts))
    fig = transcript_figures(TRANSCRIPT.read_text())
    missing = [k for k, _ in PATTERNS if k not in fig and k != "N"]
    if missing:
        print(f"liquefy: error: the transcript in {TRANSCRIPT} lacks {missing}: did the main job fail?", file=sys.stderr)
        return 1
    shutil.copyfile(main_out / "cyclic.png", DOCS / "cyclic_stress.png")
    dense_out = out / "dense"
    args = ["run", DENSE, "--out", str(dense_out.relative_to(ROOT) if dense_out.is_relative_to(ROOT) else dense_out),
            "--overwrite"]
    text, rc, wall, cpu = run_command(args, env)
    print(text, flush=True)
    if rc != 0:
        print(f"liquefy: error: {DENSE} exited with {rc}", file=sys.stderr)
        return 1
    shutil.copyfile(dense_out / "cyclic.png", DOCS / "cyclic_stress_dense.png")
    DENSE_TRANSCRIPT.write_text(header.replace("the README's main command", DENSE) + "\n"
                                + f"$ python -m liquefy.cli {' '.join(args)}\n{text.rstrip()}\n"
                                  f"[time: {wall:.2f} s wall, {cpu:.2f} s cpu (user + sys)]\n[exit status {rc}]\n")
    write_block(CYCLIC_DOC, BEGIN, END, figures_table(fig))
    write_block(CYCLIC_DOC, DENSE_BEGIN, DENSE_END, figures_table(transcript_figures(DENSE_TRANSCRIPT.read_text())))
    print(f"wrote {TRANSCRIPT}, {DENSE_TRANSCRIPT}, {DOCS / 'cyclic_stress.png'}, {DOCS / 'cyclic_stress_dense.png'} "
          f"and the two tables of {CYCLIC_DOC}")
    if not a.skip_frequency:
        p = subprocess.run([sys.executable, str(ROOT / "experiments" / "cyclic_seed_frequency.py"), "--write-docs"],
                           cwd=ROOT, env=env)
        if p.returncode != 0:
            return p.returncode
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
