"""``liquefy study STUDY.toml --out DIR [--workers N] [--scheduler ADDRESS] [--cache DIR] [--no-progress]``.

Runs every point of the study on every seed (:func:`liquefy.study.runner.run_study`); a second invocation
with the same cache computes only the runs that are missing. A bad study file or a --scheduler nobody
answers at raises ValueError (``liquefy: error: ...``, exit status 2, printed by :mod:`liquefy.cli`).
SIGTERM, SIGHUP and Ctrl-C stop the study and every worker process it started
(:func:`liquefy.calibrate.executor.stop_on_signals`); finished runs stay cached.
"""
from __future__ import annotations

import argparse

from liquefy.calibrate.executor import add_batch_arguments, stop_on_signals
from liquefy.cliargs import Parser


def parser() -> argparse.ArgumentParser:
    """The options of ``liquefy study`` (a usage error is one line ``liquefy: error: ...``, status 2)."""
    ap = Parser(prog="liquefy study", description="run a study: a base config, the parameters "
                                 "to vary (oat, grid, lhs, morris) and the seeds, every run cached")
    ap.add_argument("study", help="STUDY.toml: [study] (base, design, seeds, ...) and [parameters]")
    return add_batch_arguments(ap, "features.csv, report.md, PNGs")


def main(argv) -> int:
    from .runner import run_study

    args = parser().parse_args(argv)
    with stop_on_signals():
        run_study(args.study, args.out, workers=args.workers, scheduler=args.scheduler, cache=args.cache,
                  progress=not args.no_progress)
    return 0
