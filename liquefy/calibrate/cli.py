"""``liquefy compare | diagnose | calibrate MODEL.toml MEASUREMENTS.toml --out DIR``.

compare   where does the model fail? (errors per test and feature, overlays, "where it fails")
diagnose  which effect is missing? (fit, then every candidate effect ranked)
calibrate --add EFFECT | --auto: add it (or let the diagnosis choose), re-fit, watch the error fall
Each writes DIR/summary.json, DIR/report.md and PNG figures, shows a progress bar over the DEM runs
and prints a short table. User errors (a bad file, key or value, a --scheduler nobody answers at)
are one line ``liquefy: error: ...`` on stderr, exit 2, as everywhere in liquefy. SIGTERM, SIGHUP
and Ctrl-C stop the command and every worker process it started
(:func:`liquefy.calibrate.executor.stop_on_signals`); finished runs stay cached.
"""
from __future__ import annotations

import argparse
import sys

from .executor import add_batch_arguments, positive_int, stop_on_signals


#: what each command does, as --help says it (plain text: argparse shows it as written)
DESCRIPTIONS = {
    "compare": "Where does the model fail? Runs MODEL.toml on every test of MEASUREMENTS.toml and writes the "
               "errors per test and feature, overlays and report.md to --out; prints the worst features and "
               "the verdict.",
    "diagnose": "Which effect is missing? Fits the free parameters, then ranks every candidate effect.",
    "calibrate": "Add an effect (--add EFFECT) or let the diagnosis choose (--auto), re-fit, and watch the "
                 "error fall (error_history.png, model.toml).",
}


def _parser(cmd: str) -> argparse.ArgumentParser:
    from liquefy.cliargs import Parser   # a usage error is one line "liquefy: error: ...", status 2

    ap = Parser(prog=f"liquefy {cmd}", description=DESCRIPTIONS[cmd],
                 epilog="A mistake in either file (a bad key, value or unit, a curve implausible for its units) "
                        "is one line liquefy: error: ... and exit status 2, before any DEM run.")
    ap.add_argument("model", help="MODEL.toml: [model], [free], [sample], [engine], [loading], [diagnose]")
    ap.add_argument("measurements", help="MEASUREMENTS.toml: [material] and [[tests]]")
    add_batch_arguments(ap, "summary.json, report.md, PNGs")
    if cmd == "calibrate":
        g = ap.add_mutually_exclusive_group(required=True)
        g.add_argument("--add", metavar="EFFECT", help="the effect to add (a registered sub-model name)")
        g.add_argument("--auto", action="store_true", help="diagnose -> add -> fit until adequate or nothing helps")
        ap.add_argument("--max-effects", type=positive_int, default=3,
                        help="--auto adds at most this many effects (default 3)")
    return ap


def main(cmd: str, argv) -> int:
    from liquefy.cliargs import UsageError

    from . import loop
    from .measurements import MeasurementError

    try:
        args = _parser(cmd).parse_args(argv)
    except UsageError as exc:
        print(f"liquefy: error: {exc}", file=sys.stderr)
        return 2
    kw = {"workers": args.workers, "scheduler": args.scheduler, "cache": args.cache,
          "progress": not args.no_progress}
    try:
        with stop_on_signals():
            if cmd == "compare":
                loop.compare(args.model, args.measurements, args.out, **kw)
            elif cmd == "diagnose":
                loop.diagnose(args.model, args.measurements, args.out, **kw)
            else:
                loop.calibrate(args.model, args.measurements, args.out, add=args.add, auto=args.auto,
                               max_versions=args.max_effects, **kw)
    except (MeasurementError, ValueError, FileNotFoundError) as exc:
        print(f"liquefy: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0
