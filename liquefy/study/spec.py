"""A study file (STUDY.toml): the base config, the parameters to vary, the design and the seeds.

::

    [study]
    title = "E_c, nu_c, k_r and eta one at a time on TMD18"
    base = "triaxial_tmd18.toml"   # a `liquefy run` config (path relative to this file), or a [base] table
    design = "oat"                 # oat | grid | lhs | morris
    seeds = [1, 2]                 # every design point runs on each seed ([sample] seed)
    # points = 20                  # lhs: number of points
    # trajectories = 8             # morris: number of trajectories (each D + 1 points)
    # morris_levels = 4            # morris: grid levels of each parameter
    # design_seed = 0              # lhs / morris: seed of the design

    [parameters]                   # bare names: contact-law parameters ([model.params] of the base)
    young = [1.25e8, 2.5e8, 1e9, 2e9]                      # values (oat, grid)
    stiffness_ratio = { low = 0.025, high = 0.4, levels = 5, scale = "log" }   # or levels from bounds
    [parameters.loading]           # keys of another section of the base config: [sample], [loading], [engine]
    q_amp = [6e3, 9e3, 12e3]

Without ``[parameters]`` (oat or grid) a study is the base point alone on every seed: the seed
scatter of the base config. ``oat``: the base point plus each parameter alone at each of its values (the others at the base
config's values; the report's parametric study). ``grid``: every combination of the values.
``lhs``: a Latin hypercube of ``points`` points inside ``low`` / ``high`` (each parameter's
``scale``: "lin" or "log"). ``morris``: Morris trajectories on a ``morris_levels`` grid inside the
bounds. lhs and morris need ``low`` and ``high``; oat and grid need ``values`` or ``low``, ``high``
and ``levels``.

Every error names the file, the key and the value (:class:`StudyError`, a ValueError).
"""
from __future__ import annotations

import copy
import math
import numbers
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from liquefy.sizes import check_text

DESIGNS = ("oat", "grid", "lhs", "morris")
#: sections of the base config whose keys a parameter may name (besides the contact law's parameters)
SECTIONS = ("sample", "loading", "engine")
STUDY_KEYS = ("title", "base", "design", "seeds", "points", "trajectories", "morris_levels", "design_seed")
SPEC_KEYS = ("values", "low", "high", "levels", "scale")
#: keys a study sets itself or that do not change a run (dropped from every run's config)
NOT_VARIED = {("sample", "seed"): "the seeds are [study] seeds"}


class StudyError(ValueError):
    """A study file that cannot be used; the message names the file, the key and the value."""


@dataclass(frozen=True)
class Parameter:
    """One varied parameter.

    name: its column in features.csv ("young" for a contact-law parameter, "loading.q_amp" for a
    key of another section); section: "model.params", "sample", "loading" or "engine"; key: its
    key there; values: explicit values (oat, grid), else None; low / high: bounds; levels: number
    of values between the bounds (oat, grid); scale: "lin" or "log"; base: its value in the base
    config; integer: rounded to integers (an integer key such as [sample] n).
    """

    name: str
    section: str
    key: str
    values: tuple | None
    low: float | None
    high: float | None
    levels: int | None
    scale: str
    base: float
    integer: bool = False

    def value_list(self) -> tuple:
        """The values of oat / grid designs: ``values``, or ``levels`` values from low to high
        (evenly spaced, or geometrically with ``scale = "log"``), rounded for integer keys."""
        if self.values is not None:
            return self.values
        u = np.linspace(0.0, 1.0, self.levels)
        return tuple(dict.fromkeys(self.from_unit(x) for x in u))

    def from_unit(self, u: float):
        """The value at the fraction ``u`` in [0, 1] of the range (lin, or log with ``scale = "log"``)."""
        if self.scale == "log":
            v = 10.0 ** (math.log10(self.low) + float(u) * (math.log10(self.high) - math.log10(self.low)))
        else:
            v = self.low + float(u) * (self.high - self.low)
        return int(round(v)) if self.integer else float(v)

    def apply(self, cfg: dict, value) -> None:
        """Set the parameter to ``value`` in the config dict ``cfg`` (in place)."""
        if self.section == "model.params":
            cfg.setdefault("model", {}).setdefault("params", {})[self.key] = value
        else:
            cfg.setdefault(self.section, {})[self.key] = value


@dataclass(frozen=True)
class Study:
    """A study read by :func:`read_study`. base: the base config (a `liquefy run` config dict,
    without [test] out); kind: its test kind; parameters: the varied ones in file order; seeds;
    points (lhs), trajectories and morris_levels (morris), design_seed; measurement: the KFS test
    the base names in ``[compare] lab`` (None: none)."""

    path: Path
    title: str
    base: dict
    kind: str
    design: str
    parameters: tuple
    seeds: tuple
    points: int | None = None
    trajectories: int | None = None
    morris_levels: int = 4
    design_seed: int = 0
    measurement: str | None = None

    def names(self) -> list[str]:
        return [p.name for p in self.parameters]


def _err(path, msg) -> StudyError:
    return StudyError(f"{path}: {msg}")


def _int(path, key, value, low):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise _err(path, f"[study] {key} = {value!r} must be an integer >= {low}")
    return int(value)


def _num(path, where, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise _err(path, f"{where} = {value!r} must be a finite number")
    return value


def read_study(path) -> Study:
    """Read and check a study file; every design point's config is checked by :func:`check_points`
    when the design is made. Raises FileNotFoundError or :class:`StudyError`."""
    from liquefy import config, protocols

    path = Path(path)
    if path.is_dir():
        raise _err(path, "is a folder, not a study file")
    if not path.is_file():
        raise FileNotFoundError(f"study file {path} does not exist")
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise _err(path, f"not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise _err(path, f"not UTF-8 text (byte {exc.start} cannot be decoded: {exc.reason})") from None
    bad = sorted(set(doc) - {"study", "parameters", "base"})
    if bad:
        raise _err(path, f"unknown section(s) {bad}; sections are [study], [parameters] and [base]")
    st = doc.get("study")
    if not isinstance(st, dict):
        raise _err(path, "a [study] table is required")
    bad = sorted(set(st) - set(STUDY_KEYS))
    if bad:
        raise _err(path, f"unknown key(s) {bad} in [study]; allowed: {sorted(STUDY_KEYS)}")

    # the base config: a file or an inline [base] table, checked as `liquefy run` checks it
    if ("base" in st) == ("base" in doc):
        raise _err(path, "give the base config either as [study] base = \"FILE.toml\" or as a [base] table (one of them)")
    if "base" in st:
        if not isinstance(st["base"], str):
            raise _err(path, f"[study] base = {str(st['base'])[:40]!r} must be the path of a config file")
        try:
            bpath = (path.parent / check_text("[study] base", st["base"])).resolve()
            found = bpath.is_file()
        except (ValueError, OSError) as exc:
            raise _err(path, f"[study] base: {exc}") from None
        if not found:
            raise _err(path, f"[study] base = {st['base']!r}: no such file {bpath}")
        try:
            base = config.load(bpath)
        except ValueError as exc:
            raise _err(path, f"[study] base = {st['base']!r}: {exc}") from None
    else:
        base = copy.deepcopy(doc["base"])
        if not isinstance(base, dict) or not isinstance(base.get("test"), dict) or "kind" not in base["test"]:
            raise _err(path, "[base] needs a [base.test] table with kind = one of " + str(protocols.kinds()))
    try:
        spec = protocols.get(base["test"]["kind"])
        # [compare] lab is checked against the KFS data by liquefy run; a study draws the measurement
        # when the data are there and notes it when they are not (runner._measurement)
        cmp_ = base.get("compare")
        parsed = spec.parse({**base, "compare": {k: v for k, v in cmp_.items() if k != "lab"}}
                            if isinstance(cmp_, dict) else base)
    except ValueError as exc:
        raise _err(path, f"base config: {exc}") from None
    base.get("test", {}).pop("out", None)
    measurement = None
    if "compare" in base:
        measurement = base["compare"].get("lab")

    design = st.get("design", "oat")
    if design not in DESIGNS:
        raise _err(path, f"[study] design = {design!r} is not one of {list(DESIGNS)}")
    seeds = st.get("seeds", [parsed["sample"].seed] if "sample" in parsed else [1])
    if not isinstance(seeds, list) or not seeds:
        raise _err(path, f"[study] seeds = {seeds!r} must be a non-empty list of integers")
    seeds = tuple(_int(path, "seeds", s, 0) for s in seeds)
    if len(set(seeds)) != len(seeds):
        raise _err(path, f"[study] seeds = {list(seeds)} has repeated seeds")
    points = trajectories = None
    if design == "lhs":
        if "points" not in st:
            raise _err(path, "[study] design = 'lhs' needs points = N (the number of points)")
        points = _int(path, "points", st["points"], 2)
    if design == "morris":
        if "trajectories" not in st:
            raise _err(path, "[study] design = 'morris' needs trajectories = R (each one D + 1 points)")
        trajectories = _int(path, "trajectories", st["trajectories"], 2)
    for k in ("points", "trajectories"):
        if k in st and not (k == "points" and design == "lhs" or k == "trajectories" and design == "morris"):
            raise _err(path, f"[study] {k} = {st[k]!r} is for design = "
                             f"{'lhs' if k == 'points' else 'morris'}, not {design!r}")
    morris_levels = _int(path, "morris_levels", st.get("morris_levels", 4), 2)
    design_seed = _int(path, "design_seed", st.get("design_seed", 0), 0)

    params = _parameters(path, doc.get("parameters"), base, spec, parsed, design)
    title = st.get("title", path.stem)
    if not isinstance(title, str):
        raise _err(path, f"[study] title = {title!r} must be a string")
    _check_design_size(path, design, params, seeds, points, trajectories)
    try:
        check_text("[study] title", title)
    except ValueError as exc:
        raise _err(path, str(exc)) from None
    return Study(path, title, base, spec.kind, design, params, seeds, points, trajectories, morris_levels,
                 design_seed, measurement)


def design_size(design: str, params, points: int | None, trajectories: int | None) -> int:
    """The number of design points, counted without making them: oat 1 + sum(K_i - 1) (at most),
    grid prod(K_i), lhs ``points``, morris ``trajectories`` * (D + 1)."""
    counts = [len(p.values) if p.values is not None else int(p.levels or 1) for p in params]
    if design == "oat":
        return 1 + sum(k - 1 for k in counts)
    if design == "grid":
        return math.prod(counts) if counts else 1
    if design == "lhs":
        return int(points)
    return int(trajectories) * (len(params) + 1)


def _check_design_size(path, design, params, seeds, points, trajectories) -> None:
    """Refuse a design whose runs cannot fit in memory (:mod:`liquefy.sizes`), before it is made."""
    from liquefy.sizes import BYTES_PER_DESIGN_POINT, check_fits

    size = design_size(design, params, points, trajectories)
    key = {"lhs": ("[study] points", points), "morris": ("[study] trajectories", trajectories)}.get(design)
    if key is None:
        key = ("[parameters] levels / values", " x ".join(str(len(p.values) if p.values is not None else p.levels)
                                                          for p in params) or "1")
    try:
        check_fits(key[0], key[1], size * len(seeds) * BYTES_PER_DESIGN_POINT,
                   f"{size:.4g} design points x {len(seeds)} seeds, {BYTES_PER_DESIGN_POINT} B a run")
    except ValueError as exc:
        raise _err(path, str(exc)) from None


def _parameters(path, table, base, spec, parsed, design) -> tuple:
    from liquefy.laws import ContactModel

    if table is None or table == {}:
        if design in ("lhs", "morris"):
            raise _err(path, f"design = {design!r} needs a [parameters] table with at least one parameter and its bounds")
        return ()   # the base point alone on every seed: the seed scatter of the base config
    if not isinstance(table, dict):
        raise _err(path, f"[parameters] must be a table, got parameters = {table!r}")
    model = ContactModel.from_dict(parsed["model"])
    entries = []
    for name, value in table.items():
        if name in SECTIONS and isinstance(value, dict) and not set(value) <= set(SPEC_KEYS):
            entries.extend((name, k, v) for k, v in value.items())
        else:
            entries.append(("model.params", name, value))
    out = []
    for section, key, value in entries:
        where = f"[parameters] {key}" if section == "model.params" else f"[parameters.{section}] {key}"
        if section == "model.params":
            if key not in model.params:
                raise _err(path, f"{where} = {value!r}: {key!r} is not a parameter of the base model "
                                 f"({', '.join(f'{s} = {n}' for s, n in model.names().items() if n != 'none')}); "
                                 f"its parameters are {sorted(model.params)}, other sections' keys go in "
                                 f"[parameters.sample], [parameters.loading] or [parameters.engine]")
            base_value = model.params[key]
        else:
            if section not in parsed:
                raise _err(path, f"{where}: a {spec.kind} config has no [{section}] section")
            if key not in parsed[section].keys():
                raise _err(path, f"{where} = {value!r}: [{section}] has no key {key!r}; "
                                 f"its keys are {sorted(parsed[section].keys())}")
            if (section, key) in NOT_VARIED:
                raise _err(path, f"{where}: cannot be varied ({NOT_VARIED[(section, key)]})")
            base_value = getattr(parsed[section], key)
        name = key if section == "model.params" else f"{section}.{key}"
        if any(p.name == name for p in out):
            raise _err(path, f"{where} is given twice")
        out.append(_parameter(path, where, name, section, key, value, base_value, design))
    return tuple(out)


def _parameter(path, where, name, section, key, value, base_value, design) -> Parameter:
    if isinstance(base_value, bool) or not isinstance(base_value, numbers.Real):
        raise _err(path, f"{where}: the base config's value {base_value!r} is not a number; "
                         f"set [{section}] {key} in the base config")
    integer = isinstance(base_value, numbers.Integral)
    if isinstance(value, list):
        spec = {"values": value}
    elif isinstance(value, dict):
        spec = dict(value)
        bad = sorted(set(spec) - set(SPEC_KEYS))
        if bad:
            raise _err(path, f"{where} has unknown key(s) {bad}; allowed: {list(SPEC_KEYS)}")
    else:
        raise _err(path, f"{where} = {value!r} must be a list of values or a table "
                         "{ low = .., high = .., levels = .., scale = \"lin\" | \"log\" }")
    scale = spec.get("scale", "lin")
    if scale not in ("lin", "log"):
        raise _err(path, f"{where}: scale = {scale!r} must be 'lin' or 'log'")
    values = low = high = levels = None
    if "values" in spec:
        if any(k in spec for k in ("low", "high", "levels")):
            raise _err(path, f"{where}: give values or low / high / levels, not both")
        if design in ("lhs", "morris"):
            raise _err(path, f"{where}: design = {design!r} samples inside bounds: give low and high, not values")
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise _err(path, f"{where}: values = {vals!r} must be a non-empty list of numbers")
        vals = [_num(path, f"{where} values", v) for v in vals]
        if integer and any(float(v) != int(v) for v in vals):
            raise _err(path, f"{where}: values = {vals!r} must be integers ([{section}] {key} is an integer)")
        vals = [int(v) if integer else float(v) for v in vals]
        if len(set(vals)) != len(vals):
            raise _err(path, f"{where}: values = {vals!r} has repeated values")
        if scale == "log" and min(vals) <= 0:
            raise _err(path, f"{where}: scale = 'log' needs positive values, got {vals!r}")
        values = tuple(vals)
    else:
        for k in ("low", "high"):
            if k not in spec:
                raise _err(path, f"{where} needs {k} (or a list of values)")
        low = float(_num(path, f"{where} low", spec["low"]))
        high = float(_num(path, f"{where} high", spec["high"]))
        if not low < high:
            raise _err(path, f"{where}: low = {spec['low']!r} must be < high = {spec['high']!r}")
        if scale == "log" and low <= 0:
            raise _err(path, f"{where}: scale = 'log' needs low > 0, got low = {spec['low']!r}")
        if design in ("oat", "grid"):
            if "levels" not in spec:
                raise _err(path, f"{where}: design = {design!r} needs levels = K with low / high (or a list of values)")
            lv = spec["levels"]
            if isinstance(lv, bool) or not isinstance(lv, numbers.Integral) or lv < 2:
                raise _err(path, f"{where}: levels = {lv!r} must be an integer >= 2")
            levels = int(lv)
        elif "levels" in spec:
            raise _err(path, f"{where}: levels is for oat / grid designs (morris uses [study] morris_levels)")
    return Parameter(name, section, key, values, low, high, levels, scale,
                     int(base_value) if integer else float(base_value), integer)
