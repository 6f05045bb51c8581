"""``liquefy compare | diagnose | calibrate MODEL.toml MEASUREMENTS.toml --out DIR``.

compare   where does the model fail? (errors per test and feature, overlays, "where it fails")
diagnose  which effect is missing? (fit, then every candidate effect ranked)
calibrate --add EFFECT | --auto: add it (or let the diagnosis choose), re-fit, watch the error fall
Each writes DIR/summary.json, DIR/report.md and PNG figures, shows a progress bar over the DEM runs
and prints a short table. User errors (a bad file, key or value, a --scheduler nobody answers at)
are one line on stderr, exit 2. SIGTERM, SIGHUP and Ctrl-C stop the command and every worker
process it started (:func:`liquefy.calibrate.executor.stop_on_signals`); finished runs stay cached.
"""
from __future__ import annotations

import argparse
import sys

from .executor import add_batch_arguments, positive_int, stop_on_signals


def _parser(cmd: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"liquefy {cmd}", description=__doc__.splitlines()[0])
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
    from . import loop
    from .measurements import MeasurementError

    args = _parser(cmd).parse_args(argv)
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
        print(f"liquefy {cmd}: {exc}", file=sys.stderr)
        return 2
    return 0
