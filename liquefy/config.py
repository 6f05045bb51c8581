"""Run a laboratory test from a TOML config: ``liquefy run experiments/cyclic_stress.toml``.

``[test] kind`` (required) names a registered test kind (:mod:`liquefy.protocols`; ``liquefy keys``
lists them with their keys): ``cyclic_biaxial`` (2D, :mod:`liquefy.cyclic`), ``drained_triaxial`` (3D;
``triaxial`` is accepted as an alias) and ``drained_biaxial`` (the same test on discs,
:mod:`src3d.triaxial`), ``isotropic_compression`` and ``limit_void_ratios``
(:mod:`liquefy.compression`, :mod:`liquefy.limits`). Every kind's sections and keys, with defaults and ranges, come from its
dataclasses (``protocols.get(kind).sections``; ``liquefy.options.describe(cls)`` lists them):

[test]     kind (required), out (output folder), title
[sample]   how the sample is made (per kind)
[model]    normal, tangential, rolling, damping, cohesion (sub-model names) and [model.params]
           (see ``liquefy.laws.describe_submodels()``)
[engine]   damping (YADE's local damping of the integrator, not the [model] dashpot), threads,
           checkpoint_every_s
[loading]  the test's parameters (the kind's ``config_class``)

``liquefy keys KIND`` prints every section and key of a kind with its type, unit, default, range
and meaning (:mod:`liquefy.keys`, from the same dataclasses). A key with a unit takes a number in
that unit (SI) or a string with its unit (``sigma3 = "100 kPa"``, ``gamma_amp = "0.08 %"``,
:mod:`liquefy.units`); a bare number implausible for its quantity (``sigma3 = 100``, 100 Pa) stops
the run before it starts unless ``[test] allow_implausible = true``.

Unknown sections or keys are errors, and so are values out of range; the message names the file,
the key, the value and the allowed range, and the closest key for a typo (a typo must not silently
fall back to a default).
"""
from __future__ import annotations

import json
import math
import time
import tomllib
from pathlib import Path

from . import protocols


def load(path) -> dict:
    """Read and type-check the top level of a TOML config: a ``[test]`` table with a string
    ``kind``. Raises FileNotFoundError, or ValueError naming the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist" if not path.exists()
                                else f"config file {path} is not a file")
    try:
        with open(path, "rb") as f:
            cfg = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path} is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not valid TOML (not UTF-8 text: {exc.reason})") from None
    test = cfg.setdefault("test", {})
    if not isinstance(test, dict):
        raise ValueError(f"{path}: [test] must be a table, got test = {test!r}")
    if "kind" not in test:
        raise ValueError(f"{path}: [test] kind is required (one of {protocols.kinds()})")
    if not isinstance(test["kind"], str):
        raise ValueError(f"{path}: [test] kind = {test['kind']!r} must be a string, one of {protocols.kinds()}")
    return cfg


def check(cfg: dict, allowed: dict | None = None) -> None:
    """Unknown sections or keys are errors. allowed: {section: keys}; default: those of the config's
    kind (``[test] kind``) in the registry."""
    if allowed is None:
        allowed = protocols.get(cfg.get("test", {}).get("kind", "")).allowed()
    protocols.check_sections(cfg, allowed)


def run(cfg: dict, outdir):
    """Run a config (dict) into ``outdir`` with the protocol its ``[test] kind`` names."""
    return protocols.get(cfg["test"]["kind"]).run(cfg, outdir)


#: config keys that may change between a run and its resumption (they do not change the physics)
RESUME_FREE = {("engine", "checkpoint_every_s")}


def _flat(cfg: dict, prefix=()) -> dict:
    out = {}
    for k, v in cfg.items():
        if isinstance(v, dict):
            out.update(_flat(v, prefix + (k,)))
        else:
            out[prefix + (k,)] = v
    return out


def config_differences(old: dict, new: dict) -> list[str]:
    """The keys (``[section] key`` with old -> new values, as written) in which two configs differ,
    except those in ``RESUME_FREE``. Keys are compared by what they mean, not how they are written:
    ``young = "500 MPa"`` and ``young = 5e8``, or a key left out and the same key at its default,
    do not differ (both configs parsed by their kind's :meth:`ProtocolSpec.parse`; where the old
    one no longer parses, by their text)."""
    a = _flat(json.loads(json.dumps(old, default=str)))
    b = _flat(json.loads(json.dumps(new, default=str)))
    pa, pb = _parsed_or_none(old), _parsed_or_none(new)
    diffs = []
    for key in sorted(set(a) | set(b), key=str):
        if key in RESUME_FREE or a.get(key, _MISSING) == b.get(key, _MISSING):
            continue
        if pa is not None and pb is not None:
            ma = _meaning(pa, key)
            if ma is not _MISSING and ma == _meaning(pb, key):
                continue
        sec = "[" + ".".join(key[:-1]) + "] " if len(key) > 1 else ""
        diffs.append(f"{sec}{key[-1]} ({a.get(key, 'not set')!r} -> {b.get(key, 'not set')!r})")
    return diffs


_MISSING = object()


def _parsed_or_none(cfg: dict):
    try:
        return protocols.get(cfg["test"]["kind"]).parse(cfg)
    except (KeyError, TypeError, ValueError):
        return None


def _meaning(parsed: dict, key: tuple):
    """The value in force for ``key`` = (section, name) or ("model", "params", name) of a parsed config."""
    from .laws import ContactModel

    if key[0] == "model":
        model = ContactModel.from_dict(parsed["model"])
        if len(key) == 3 and key[1] == "params":
            return model.params.get(key[2], _MISSING)
        return model.names().get(key[1], _MISSING) if len(key) == 2 else _MISSING
    obj = parsed.get(key[0])
    return getattr(obj, key[1], _MISSING) if obj is not None and len(key) == 2 else _MISSING


def _in_file(path, exc: ValueError) -> ValueError:
    """The error with the config file's name in front (once)."""
    msg = str(exc)
    return ValueError(msg if msg.startswith(str(path)) else f"{path}: {msg}")


#: what ``liquefy run`` says to do about an output folder that holds another run's results
FOLDER_IN_USE = "run with --overwrite to clear it, with --resume to continue that run, or give another --out"


def main(args) -> int:
    """``liquefy run CONFIG [--out DIR] [--resume | --overwrite]``: check the config (every section,
    units and plausibility; errors name the file), check the output folder (one holding another
    run's results is refused unless ``--overwrite`` clears it or ``--resume`` continues it), echo
    the keys as read with their units, then run in a checkpointing session
    (:func:`liquefy.driver.session`) and print the summary (stop reason, e0 and ID, wall clock).
    A fresh run writes ``DIR/config.json``; ``--resume`` refuses a config that differs from it,
    naming the keys. Nothing heavy (sample preparation, compilation) starts before these checks."""
    from . import compiling, driver, keys, runfolder

    t_start = time.perf_counter()
    path = Path(args.config)
    cfg = load(path)
    try:
        spec = protocols.get(cfg["test"]["kind"])
        parsed = spec.parse(cfg)  # every section checked before any work is done
    except ValueError as exc:
        raise _in_file(path, exc) from None
    _check_sizes(path, spec, parsed)
    outdir = Path(args.out) if args.out is not None else Path(parsed["test"].out or Path("out") / path.stem)
    every = parsed["engine"].checkpoint_every_s if "engine" in parsed else 60.0
    threads = parsed["engine"].threads if "engine" in parsed else None
    if threads is not None:
        import numba
        if threads > numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"{path}: [engine] threads = {threads} is more than the {numba.config.NUMBA_NUM_THREADS} "
                             "threads numba can start here (NUMBA_NUM_THREADS; the number of cores by default)")
    resume = bool(getattr(args, "resume", False))
    overwrite = bool(getattr(args, "overwrite", False))
    if resume and overwrite:
        raise ValueError("--resume continues the run in the output folder and --overwrite clears it: give one")
    saved = outdir / "config.json"
    run_id = None
    before = {p.name for p in outdir.iterdir()} if outdir.is_dir() else set()
    if resume and saved.exists():
        diffs = config_differences(json.loads(saved.read_text()), cfg)
        if diffs:
            raise ValueError(f"cannot resume {outdir}: the config differs from the one the run started with in "
                             + ", ".join(diffs))
        print(f"resuming the run in {outdir}", flush=True)
    else:
        if resume:
            print(f"nothing to resume in {outdir} (no config.json): starting a new run", flush=True)
        held = runfolder.results_in(outdir)
        runfolder.claim(outdir, overwrite=overwrite, how=FOLDER_IN_USE)
        if held:
            print(f"cleared {outdir} (--overwrite): {', '.join(held)} of the run before", flush=True)
        outdir.mkdir(parents=True, exist_ok=True)
        before = {p.name for p in outdir.iterdir()}
        run_id = runfolder.new_run_id()
        tmp = saved.with_name("config.json.tmp")
        tmp.write_text(json.dumps(cfg, indent=1, default=str))
        tmp.replace(saved)
    print(f"{path}: {spec.kind} into {outdir}", flush=True)
    notes = {("test", "out"): f"(--out {outdir} instead)"} if args.out is not None else {}
    for line in keys.echo(cfg, parsed, notes):
        print(f"  {line}", flush=True)
    compiling.watch()
    try:
        with driver.session(checkpoint_every_s=every, resume=resume, run_id=run_id,
                            meta={"inputs": keys.inputs(spec, parsed)}):
            spec.run(cfg, outdir, parsed)
    finally:   # meta.json lists what this run wrote: what a later --overwrite may remove
        runfolder.record_written(outdir, before)
    for line in summary(outdir, time.perf_counter() - t_start, compiling.seconds()):
        print(line, flush=True)
    return 0


def _check_sizes(path, spec, parsed: dict) -> None:
    """Refuse a ``[sample] n`` whose simulation cannot fit in this machine's memory (one line naming
    the key, the estimate and the memory; :mod:`liquefy.sizes`), before anything is allocated."""
    from .sizes import check_particles

    n = getattr(parsed.get("sample"), "n", None)
    if isinstance(n, int):
        try:
            check_particles("[sample] n", n, max(spec.dims))
        except ValueError as exc:
            raise _in_file(path, exc) from None


def summary(outdir, total_s: float, compile_s: float = 0.0) -> list[str]:
    """The closing lines of ``liquefy run``, from the run's meta.json: why it stopped, the sample's
    e0 and ID (or why ID is unknown), the wall clock of the test and of the whole command."""
    from .sample import SampleInfo

    try:
        meta = json.loads((Path(outdir) / "meta.json").read_text())
    except (OSError, ValueError):
        return [f"total wall clock {total_s:.1f} s"]
    stop = meta.get("stopped_because")
    meaning = meta.get("stop_meaning")
    lines = [f"stopped because: {stop}" + (f" ({meaning})" if meaning else "")]
    sample = meta.get("sample")
    prep = ""
    if isinstance(sample, dict) and "e0" in sample:
        info = SampleInfo(sample)
        lines.append(f"sample: e0 = {info.e0:.4f}, porosity = {info.porosity:.4f}, {info.ID_text}")
        prep = ("sample loaded from its cache" if info.get("loaded_from_cache")
                else f"sample prepared in {info.get('prepare_wallclock_s', math.nan):.1f} s")
    parts = [p for p in (prep, f"numba compiled for {compile_s:.0f} s" if compile_s >= 0.5 else "") if p]
    test_s = meta.get("wallclock_s", math.nan)
    lines.append(f"wall clock: test {test_s:.1f} s, total {total_s:.1f} s" + (f" ({'; '.join(parts)})" if parts else ""))
    lines.append(f"results in {outdir}: {', '.join(_listing(Path(outdir)))}")
    return lines


def _listing(d: Path) -> list[str]:
    """The entries of an output folder: files by name, folders with their number of entries."""
    return [f"{p.name}/ ({sum(1 for _ in p.iterdir())})" if p.is_dir() else p.name
            for p in sorted(d.iterdir(), key=lambda p: p.name)]
