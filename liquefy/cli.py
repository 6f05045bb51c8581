"""The ``liquefy`` command line: ``run CONFIG.toml [--out DIR] [--resume | --overwrite]``,
``keys [KIND]`` (alias ``kinds``), ``bench``, ``fabric OUTDIR``, ``export OUTDIR --vtk``, and the
loop: ``compare``, ``diagnose``, ``calibrate`` (``MODEL.toml MEASUREMENTS.toml --out DIR``, package
``calibrate``), and ``study STUDY.toml --out DIR``
(package ``study``).

Errors of the user (a bad config, option or file, physical misuse of a sample) are printed as one
line ``liquefy: error: ...`` on stderr, without a traceback, and the exit status is 2; a run that
fails on its way (a blow-up, a preparation that does not converge) prints one such line too and
exits with 1; Ctrl-C outside a test, and SIGTERM or SIGHUP to a command that runs a batch, exits
with 130. ``--debug`` (anywhere on the command line)
shows the traceback instead. Anything else is a bug and keeps its traceback.
"""
from __future__ import annotations

import os
import sys

USER_ERROR, RUN_FAILED, INTERRUPTED = 2, 1, 130


from .cliargs import Parser as _Parser, UsageError


#: the compare / diagnose / calibrate loop (package ``calibrate``, above the engine: imported by name
#: only when one of its commands runs, so the engine never imports it)
LOOP_COMMANDS = {"compare": "where does the model fail against measurements",
                 "diagnose": "which physical effect is missing",
                 "calibrate": "add an effect (--add EFFECT or --auto), re-fit, error history"}


def main(argv=None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    from .errors import SimulationBlowUp

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    try:
        return _main(argv)
    except BrokenPipeError:  # the output went to a pipe that closed (liquefy keys triaxial | head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's documented way out
        return 0
    except (UsageError, ValueError, OSError) as exc:
        if debug:
            raise
        return _fail(exc, USER_ERROR)
    except (SimulationBlowUp, RuntimeError) as exc:
        if debug:
            raise
        return _fail(exc, RUN_FAILED)
    except KeyboardInterrupt as exc:
        sig = str(exc.args[0]) if exc.args and str(exc.args[0]).startswith("SIG") else ""
        print(f"liquefy: interrupted{f' ({sig})' if sig else ''}", file=sys.stderr, flush=True)
        return INTERRUPTED


def _fail(exc, status: int) -> int:
    msg = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in msg:
        msg = f"{msg}: {exc.filename}"
    print(f"liquefy: error: {msg}", file=sys.stderr, flush=True)
    return status


def _main(argv) -> int:
    ap = _Parser(prog="liquefy", description="DEM laboratory for sand: run tests, benchmark, analyse fabric")
    sub = ap.add_subparsers(dest="cmd", required=True)

    from . import bench
    bench.add_arguments(sub.add_parser("bench", help="time the solver on a dense packing at 100 kPa; prints one JSON line"))

    r = sub.add_parser("run", help="run a laboratory test from a TOML config",
                       description="Run the laboratory test a TOML config describes ([test] kind = ...).",
                       epilog="Every section and key of a kind, with type, unit, default, range and meaning: "
                              "liquefy keys KIND (e.g. liquefy keys cyclic_biaxial). A key with a unit takes a "
                              "number in that unit (SI) or a string such as \"100 kPa\" or \"0.08 %\". "
                              "Add --debug for a traceback on errors.")
    r.add_argument("config", help="the TOML config (see liquefy keys KIND for its keys)")
    r.add_argument("--out", default=None, help="output folder (default: [test] out, else out/<config name>)")
    mode = r.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true",
                      help="continue the run in the output folder from its newest valid checkpoint")
    mode.add_argument("--overwrite", action="store_true",
                      help="clear an output folder that holds another run's results (else it is refused)")

    e = sub.add_parser("export", help="write the snapshots of a run for ParaView / VisIt: liquefy export OUTDIR --vtk")
    e.add_argument("outdir", help="output folder of a run (with snapshots/)")
    e.add_argument("--vtk", action="store_true", required=True, help="VTK files (.vtu) and .pvd time series")
    e.add_argument("--dest", default=None, help="folder for the files (default: OUTDIR/vtk)")

    k = sub.add_parser("keys", aliases=["kinds"],
                       help="the registered test kinds; with KIND every section and key of it (type, unit, "
                            "default, range, meaning)")
    k.add_argument("kind", nargs="?", default=None, help="show every section and key of this kind")

    sub.add_parser("fabric", help="fabric descriptors of every snapshot of a run: liquefy fabric OUTDIR "
                               "[--every K] [--no-plots] (see liquefy fabric --help)")

    for cmd, what in LOOP_COMMANDS.items():
        sub.add_parser(cmd, help=f"{what}: liquefy {cmd} MODEL.toml MEASUREMENTS.toml --out DIR "
                                 f"(see liquefy {cmd} --help)")
    sub.add_parser("study", help="an ensemble of runs around a base config: liquefy study STUDY.toml --out DIR "
                                 "(see liquefy study --help)")

    if argv[:1] and argv[0] in LOOP_COMMANDS:  # the loop package sits above the engine: found by name
        import importlib
        return importlib.import_module("liquefy.calibrate.cli").main(argv[0], argv[1:])
    if argv[:1] == ["study"]:  # the study package sits above the loop's executor: found by name as well
        import importlib
        return importlib.import_module("liquefy.study.cli").main(argv[1:])
    if argv[:1] == ["fabric"]:  # fabric has its own options (--every, --no-plots, ...)
        from fabric import track
        return track.main(argv[1:]) or 0
    args = ap.parse_args(argv)
    if args.cmd == "bench":
        return bench.main(args)
    if args.cmd == "run":
        from . import config
        return config.main(args)
    if args.cmd in ("keys", "kinds"):
        from . import keys
        print(keys.kinds_list() if args.kind is None else keys.reference(args.kind))
        return 0
    if args.cmd == "export":
        from .vtk_export import export_vtk
        res = export_vtk(args.outdir, args.dest)
        print(f"{res['snapshots']} snapshots -> {res['dest']} (open {res['pvd']['particles']} in ParaView)")
        return 0
    return USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
