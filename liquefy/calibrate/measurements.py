"""Read and check the two files a user writes: MEASUREMENTS.toml (the lab tests) and MODEL.toml.

The keys are exactly those of issue 9; an unknown key, a missing column, a curve with NaN, an
unknown test kind, e0 outside (0, 5), a bound with low > high or a [free] parameter the model does
not have raises `MeasurementError` naming the file, the test and the key, with the closest key for
a typo (a typo must not fall back to a default silently). A curve or a bare condition implausible
for its declared units (a strain column in % read as a fraction, a q in kPa read as Pa,
``sigma3 = 50``, rows out of order, too few rows) is refused too, saying what was probably meant
(:mod:`liquefy.calibrate.plausible`), unless the test sets ``allow_implausible = true``.

Units on return are SI: strains are fractions [-] (a column whose ``units`` entry is "%" is
divided by 100), stresses are Pa (a column whose ``units`` entry is "kPa" is multiplied by 1e3),
``cycle`` is a count. Volumetric strain is compression positive, as in the KFS files. A test's
conditions sigma3, p0, q_amp (Pa) and gamma_amp (a fraction) may also be strings with their unit
(``sigma3 = "100 kPa"``, ``gamma_amp = "0.08 %"``), read as ``liquefy run`` reads its configs.

Test kinds: the accepted set comes from the ``kinds`` argument, else every registered kind with a
loop adapter (:mod:`liquefy.adapters`). What a test of a kind must carry (curve columns, the
consolidation stress, its own condition keys, the checks of its conditions against its curve, how
a KFS database test of the kind is read) comes from the kind's adapter; nothing here names a kind.
"""
from __future__ import annotations

import csv
import io
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np

from liquefy.errors import did_you_mean

from . import plausible
from liquefy.sizes import MAX_TEXT

__all__ = [
    "MeasurementError", "ReadOnlyDict", "allowed_kinds",
    "Material", "TestSpec", "Measurements", "FreeParam", "ModelSpec",
    "read_measurements", "read_model", "read_curve",
]


class ReadOnlyDict(dict):
    """A dict that refuses changes and pickles (``MappingProxyType`` does not pickle, and test
    specifications travel to executor workers)."""

    def _read_only(self, *args, **kwargs):
        raise TypeError("read-only mapping: build a new one instead")

    __setitem__ = __delitem__ = __ior__ = clear = pop = popitem = setdefault = update = _read_only

    def __reduce__(self):
        return (type(self), (dict(self),))


def _frozen(d: Mapping) -> ReadOnlyDict:
    out = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            v = _frozen(v)
        elif isinstance(v, np.ndarray):
            v = v.copy()
            v.setflags(write=False)
        out[k] = v
    return ReadOnlyDict(out)


class MeasurementError(ValueError):
    """A MEASUREMENTS.toml or MODEL.toml that cannot be used; the message names file, test, key."""


#: how the sample is made, the [sample] keys of `liquefy run` (liquefy.tamping, liquefy.pluviation)
_PREPARATION_KEYS = ("preparation", "tamping_pressure", "tamping_cohesion", "pluviation_height")
_STRESS_COLUMNS = {"p", "q", "sigma1", "sigma3", "u", "pore_pressure", "axial_stress"}
#: Keys every test may have (the consolidation stress and the kind's own conditions come from its adapter).
_TEST_KEYS = {"name", "kind", "role", "curve", "columns", "units", "noise", "kfs", "kfs_density",
              "e0", "ID0", "compaction_friction_deg", "allow_implausible", *_PREPARATION_KEYS}
_DENSITY_KEYS = ("e0", "ID0", "compaction_friction_deg")
_MATERIAL_KEYS = {"density", "gsd", "scale", "diameters", "passing", "by"}
_MODEL_SECTIONS = {"model", "free", "sample", "engine", "loading", "diagnose"}
#: [sample] seeds when MODEL.toml gives none: the fewest packings at which the adequacy gate holds
#: its size and the parameter intervals their coverage (measured: docs/loop_error_rates.md)
DEFAULT_SEEDS = (1, 2, 3, 4, 5, 6)
_SAMPLE_KEYS = {"n", "seeds", "prepared_with"}
#: [sample] prepared_with: the law the samples are made with, "compaction" (the loop's compaction law,
#: liquefy.calibrate.dem.COMPACTION_MODEL) or "model" (the starting model's law as MODEL.toml gives it)
PREPARED_WITH = ("compaction", "model")
_ENGINE_KEYS = {"damping", "threads", "timestep_rule"}
_LOADING_KEYS = {"inertial_number", "strain_rate", "max_strain", "max_cycles", "post_cycles",
                 "liquefaction_ratio", "gamma_limit"}
_DIAGNOSE_KEYS = {"candidates", "max_seeds"}


def allowed_kinds(kinds: Iterable[str] | None = None) -> frozenset[str]:
    """The test kinds accepted: ``kinds`` if given, else every registered kind with a loop adapter."""
    if kinds is not None:
        return frozenset(kinds)
    from .dem import loop_kinds
    return frozenset(loop_kinds())


def _adapter(kind: str):
    from liquefy import protocols
    return protocols.get(kind).adapter


@dataclass(frozen=True)
class Material:
    """How DEM samples for the tests are built: grain density [kg/m3] and grading.

    Either ``gsd = "kfs"`` with an up-scaling factor ``scale`` [-], or a sieve curve
    ``diameters`` [m] (increasing) with cumulative ``passing`` fractions [0, 1], ``by`` "number"|"mass".
    """

    density: float = 2660.0
    gsd: str | None = None
    scale: float | None = None
    diameters: tuple[float, ...] | None = None
    passing: tuple[float, ...] | None = None
    by: str | None = None


@dataclass(frozen=True)
class TestSpec:
    """One laboratory test.

    conditions : initial state and loading, SI (sigma3, p0, q_amp [Pa]; gamma_amp, e0, ID0 [-];
        compaction_friction_deg [deg]; mode str).
    curve : column name -> array of shape (N,), SI; at least the ``columns`` of the kind's adapter.
    role : "calibration" (fitted) or "validation" (never fitted; reported as prediction error).
    noise : feature or curve-column name -> the measurement's own standard deviation, SI.
    source : where the curve came from (CSV path or "kfs:TMD17").
    units : curve column -> the unit of the user's file ("%", "-", "kPa", "Pa"; a KFS test: its
        file's), for showing values as the user wrote them; the curve itself is SI.
    """

    __test__ = False  # not a pytest class despite the name
    name: str
    kind: str
    conditions: Mapping[str, object]
    curve: Mapping[str, np.ndarray]
    role: str = "calibration"
    noise: Mapping[str, float] = field(default_factory=dict)
    source: str = ""
    units: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class Measurements:
    """The whole MEASUREMENTS.toml: title, material and the tests (in file order)."""

    title: str
    material: Material
    tests: tuple[TestSpec, ...]
    path: Path | None = None

    def by_role(self, role: str) -> tuple[TestSpec, ...]:
        return tuple(t for t in self.tests if t.role == role)

    def test(self, name: str) -> TestSpec:
        for t in self.tests:
            if t.name == name:
                return t
        raise KeyError(f"no test named {name!r}; tests are {[t.name for t in self.tests]}")


@dataclass(frozen=True)
class FreeParam:
    """A parameter calibration may change, within [low, high]; scale "lin" or "log" (then low > 0).

    ``off`` is the value that switches an effect off (e.g. rolling stiffness 0), used by
    `liquefy.calibrate.diagnose` for nested candidates; None for base parameters.
    """

    name: str
    low: float
    high: float
    scale: str = "lin"
    off: float | None = None


@dataclass(frozen=True)
class ModelSpec:
    """The whole MODEL.toml.

    model : slots + "params" as `liquefy.laws.ContactModel.from_dict` takes it.
    free : the free parameters with their bounds. sample : n, seeds. engine, loading : settings
    passed to the protocols. candidates : effect names for diagnose (None: every engine effect
    not in the model). max_seeds : the most fresh seeds diagnose runs at its gate's second look
    (`liquefy.calibrate.diagnose`; default `liquefy.calibrate.likelihood.MAX_SEEDS`, 0: no second look).
    """

    model: Mapping[str, object]
    free: tuple[FreeParam, ...]
    sample: Mapping[str, object]
    engine: Mapping[str, object]
    loading: Mapping[str, object]
    candidates: tuple[str, ...] | None = None
    path: Path | None = None
    max_seeds: int | None = None


# --- helpers -------------------------------------------------------------------------------------
def _where(path, test=None, key=None) -> str:
    s = f"{path}"
    if test is not None:
        s += f": test {test!r}"
    if key is not None:
        s += f": key {key!r}"
    return s


def _fail(path, test, key, msg):
    raise MeasurementError(f"{_where(path, test, key)}: {msg}")


def _load_toml(path: Path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(read_text_file(path))
    except tomllib.TOMLDecodeError as exc:
        raise MeasurementError(f"{path}: not valid TOML: {exc}") from None
    except ValueError as exc:
        raise MeasurementError(str(exc)) from None


def read_text_file(path: Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; ValueError naming the file (never its contents) when it is
    missing, a folder, not UTF-8 text (the byte offset is named) or unreadable."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not a {what}")
    if not path.exists():
        raise ValueError(f"{path}: {what} not found")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start} cannot be decoded: {exc.reason}); save the "
                         f"{what} as UTF-8") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror or type(exc).__name__})") from None


#: what a CSV header name may look like to be shown in an error (else only their number is: an
#: error must not echo the contents of a file that is not the CSV it was meant to be)
_HEADER_NAME = re.compile(r"[A-Za-z0-9_ .%()\[\]/-]{1,40}")


def _header_text(header: list[str]) -> str:
    if len(header) <= 40 and all(_HEADER_NAME.fullmatch(h) for h in header):
        return f"header: {header}"
    return f"its first line has {len(header)} field(s) that are not column names"


def _unknown(path, test, d: Mapping, allowed: set, what: str):
    bad = sorted(set(d) - allowed)
    if bad:
        _fail(path, test, bad[0], f"unknown {what} key;{did_you_mean(bad[0], allowed)} allowed: "
                                  f"{', '.join(sorted(allowed))}")


def _number(path, test, key, v, low=-math.inf, high=math.inf, open_=True) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        _fail(path, test, key, f"must be a number, got {v!r}")
    x = float(v)
    inside = (low < x < high) if open_ else (low <= x <= high)
    if not math.isfinite(x) or not inside:
        br = ("(", ")") if open_ else ("[", "]")
        _fail(path, test, key, f"= {v!r} is outside {br[0]}{low}, {high}{br[1]}")
    return x


def _with_unit(path, test, key, v, unit: str):
    """A condition given as a string with its unit ("100 kPa", "0.08 %") in ``unit``, by the parser
    of ``liquefy run`` configs (:func:`liquefy.units.to_unit`); numbers pass unchanged."""
    from liquefy.units import to_unit
    try:
        return to_unit(v, unit, key)
    except ValueError as exc:
        _fail(path, test, key, str(exc))


def read_curve(csv_path: Path, columns: Mapping[str, str], units: Mapping[str, str],
               *, file=None, test=None) -> dict[str, np.ndarray]:
    """Read the mapped columns of a CSV (one header line; lines starting with '#' are comments).

    columns : canonical name -> CSV header name; units : canonical name -> "%" | "-" | "kPa" | "Pa".
    Returns canonical name -> float array (N,) in SI. Errors name ``file`` (the TOML) and ``test``.
    """
    file = file or csv_path
    try:
        text = read_text_file(csv_path, "curve file")
    except ValueError as exc:
        _fail(file, test, "curve", str(exc))
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        _fail(file, test, "curve", f"{csv_path} has no data lines after the header")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    out = {}
    for canon, col in columns.items():
        if col not in header:
            _fail(file, test, f"columns.{canon}", f"column {col!r} is not in {csv_path.name} ({_header_text(header)})")
        j = header.index(col)
        a = np.full(len(rows) - 1, math.nan)
        for k, r in enumerate(rows[1:]):
            try:
                a[k] = float(r[j]) if j < len(r) and r[j].strip() else math.nan
            except ValueError:   # the row number, not the cell: an error does not echo file contents
                _fail(file, test, f"columns.{canon}", f"column {col!r} of {csv_path.name} is not numeric "
                                                      f"(data row {k + 1})")
        if not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.isfinite(a))[0])
            _fail(file, test, f"columns.{canon}",
                  f"column {col!r} of {csv_path.name} has NaN or missing values (first at data row {k + 1})")
        out[canon] = a * _unit_factor(file, test, canon, units.get(canon))
    return out


def unit_table(canon: str) -> dict:
    """The units a curve column may be declared in: {unit: factor to SI}, None the default (SI)."""
    if canon.endswith("strain") or canon in ("gamma", "eps"):
        return {None: 1.0, "-": 1.0, "fraction": 1.0, "%": 1e-2}
    if canon in _STRESS_COLUMNS:
        return {None: 1.0, "Pa": 1.0, "kPa": 1e3}
    return {None: 1.0, "-": 1.0}


def _unit_factor(file, test, canon, unit) -> float:
    table = unit_table(canon)
    if not (unit is None or isinstance(unit, str)) or unit not in table:
        _fail(file, test, f"units.{canon}", f"unit {unit!r} not allowed for {canon!r} "
                                           f"(allowed: {', '.join(u for u in table if u)})")
    return table[unit]


def _kfs_kind(name, kinds) -> str | None:
    """The test kind of a KFS database test name: the kind whose adapter's ``kfs_prefix`` starts it
    (the longest such prefix), None when no kind reads it."""
    best = None
    for k in sorted(kinds):
        pre = getattr(_adapter(k), "kfs_prefix", None)
        if pre and str(name).strip().upper().startswith(pre) and (best is None or len(pre) > len(best[1])):
            best = (k, pre)
    return best[0] if best else None


#: the units of the KFS files' columns (strains in %, stresses in kPa; src3d.kfs reads them to SI)
KFS_UNITS = {"axial_strain": "%", "volumetric_strain": "%", "q": "kPa", "p": "kPa", "pore_pressure": "kPa",
             "axial_stress": "kPa"}


def file_units(curve: Mapping, declared: Mapping[str, str]) -> dict[str, str]:
    """column -> the unit the file is in: the declared one, else the SI default's name."""
    return {c: declared.get(c) or next((u for u, f in unit_table(c).items() if u and f == 1.0), "")
            for c in curve}


# --- MEASUREMENTS.toml ---------------------------------------------------------------------------
def _material(path, d) -> Material:
    if not isinstance(d, dict):
        _fail(path, None, "material", "must be a table")
    _unknown(path, None, d, _MATERIAL_KEYS, "[material]")
    density = _number(path, None, "material.density", d.get("density", 2660.0), 0.0)
    if "gsd" in d:
        if any(k in d for k in ("diameters", "passing", "by")):
            _fail(path, None, "material.gsd", "give either gsd (+ scale) or diameters/passing/by, not both")
        if d["gsd"] != "kfs":
            _fail(path, None, "material.gsd", f"= {d['gsd']!r}: the built-in curve is 'kfs'")
        scale = _number(path, None, "material.scale", d.get("scale", 10.0), 0.0)
        return Material(density, "kfs", scale)
    if "scale" in d:
        _fail(path, None, "material.scale", "scale applies to gsd = 'kfs' only")
    for k in ("diameters", "passing", "by"):
        if k not in d:
            _fail(path, None, f"material.{k}", "missing: give gsd = 'kfs' or diameters, passing and by")
    dia = np.asarray(d["diameters"], dtype=float)
    pas = np.asarray(d["passing"], dtype=float)
    if dia.ndim != 1 or dia.size < 2 or dia.shape != pas.shape:
        _fail(path, None, "material.passing", "diameters and passing must be lists of equal length >= 2")
    if not (np.all(dia > 0) and np.all(np.diff(dia) > 0)):
        _fail(path, None, "material.diameters", "must be positive and increasing [m]")
    if not (np.all((pas >= 0) & (pas <= 1)) and np.all(np.diff(pas) >= 0)):
        _fail(path, None, "material.passing", "must be non-decreasing cumulative fractions in [0, 1]")
    if d["by"] not in ("number", "mass"):
        _fail(path, None, "material.by", f"= {d['by']!r}: must be 'number' or 'mass'")
    return Material(density, None, None, tuple(dia), tuple(pas), d["by"])


def _implausible(path, name, d, cond, curve, units, describe, ad) -> None:
    """Refuse a bare condition, then a curve, implausible for its units (:mod:`.plausible`); after
    the ranges and the required keys, as a value out of range is wrong in any unit. ad: the kind's
    adapter (the part of the curve it compares, the column it is logged along, its stress)."""
    for k in (ad.stress_key, *ad.conditions):
        msg = plausible.condition_message(k, d[k]) if k in d else None
        if msg:
            _fail(path, name, None, msg)
    curve = ad.record(curve)
    msg = plausible.curve_message(curve, units, {c: unit_table(c) for c in curve}, describe, cond,
                                  record=ad.record_column, reference_key=ad.stress_key, min_rows=ad.min_rows)
    if msg:
        _fail(path, name, None, msg)


def _test(path: Path, i: int, d, kinds, names, kfs_reader) -> TestSpec:
    from liquefy.adapters import ConditionError
    if not isinstance(d, dict):
        _fail(path, f"#{i + 1}", None, "each [[tests]] entry must be a table")
    name = d.get("name")
    if not isinstance(name, str) or not name:
        _fail(path, f"#{i + 1}", "name", "missing or not a string")
    if name in names:
        _fail(path, name, "name", "duplicate test name")
    kind = d.get("kind", _kfs_kind(d["kfs"], kinds) if "kfs" in d else None)
    if not isinstance(kind, str) or kind not in kinds:
        _fail(path, name, "kind", f"unknown kind {kind!r};{did_you_mean(str(kind), kinds)} known: "
                                  f"{', '.join(sorted(kinds))}")
    ad = _adapter(kind)
    _unknown(path, name, d, _TEST_KEYS | {ad.stress_key} | set(ad.conditions), f"{kind} test")
    role = d.get("role", "calibration")
    if role not in ("calibration", "validation"):
        _fail(path, name, "role", f"= {role!r}: must be 'calibration' or 'validation'")

    cond: dict[str, object] = {}
    if "kfs" in d:
        of_file = _kfs_kind(d["kfs"], kinds)   # the kind the KFS file is a test of
        if of_file != kind:
            _fail(path, name, "kind", f"= {kind!r}: KFS test {d['kfs']!r} is {of_file}")
        given = ("curve", "columns", "units", ad.stress_key, *ad.conditions,
                 *(_DENSITY_KEYS if ad.kfs_has_density else ()))
        clash = [k for k in given if k in d]
        if clash:
            _fail(path, name, clash[0], "kfs = ... gives the curve and conditions itself; remove this key")
        try:
            kcond, curve = (kfs_reader or ad.read_kfs)(str(d["kfs"]))
        except (FileNotFoundError, ValueError, KeyError) as exc:
            _fail(path, name, "kfs", f"cannot load {d['kfs']!r}: {exc}")
        if ad.kfs_has_density:
            # A drained KFS test's sample is built at the lab's void ratio (kfs_density = "e0", the
            # default) or at the lab's relative density measured against the DEM cloud's own
            # e_min / e_max ("ID0"): spheres of the KFS grading pack only within e ~ 0.62-0.80, so the
            # loose and medium tests (e0 0.82-1.0) have no DEM sample at their e0.
            basis = d.get("kfs_density", "e0")
            if basis not in ("e0", "ID0"):
                _fail(path, name, "kfs_density", f"= {basis!r}: must be 'e0' (the lab void ratio) or 'ID0' (the "
                                                 "lab relative density, against the DEM cloud's e_min / e_max)")
            if basis not in kcond:
                _fail(path, name, "kfs_density", f"= {basis!r}: the KFS reader gives no {basis} for {d['kfs']!r}")
            kcond = {k: v for k, v in kcond.items() if k not in _DENSITY_KEYS or k == basis}
        elif "kfs_density" in d:
            _fail(path, name, "kfs_density", f"the KFS {kind} files carry no void ratio: give e0, ID0 or "
                                             "compaction_friction_deg instead")
        cond.update(kcond)
        curve = {k: np.asarray(v, dtype=float) for k, v in curve.items()}
        source = f"kfs:{d['kfs']}"
    else:
        if "kfs_density" in d:
            _fail(path, name, "kfs_density", "applies to kfs = ... tests only")
        for k in ("curve", "columns"):
            if k not in d:
                _fail(path, name, k, "missing (or use kfs = 'TMDk')")
        cols, units = d["columns"], d.get("units", {})
        if not isinstance(cols, dict) or not all(isinstance(v, str) for v in cols.values()):
            _fail(path, name, "columns", "must be a table of name = 'CSV header'")
        if not isinstance(units, dict):
            _fail(path, name, "units", "must be a table of name = unit")
        for k in units:
            if k not in cols:
                _fail(path, name, f"units.{k}", "unit given for a column not in columns")
        if not isinstance(d["curve"], str) or not d["curve"]:
            _fail(path, name, "curve", f"= {str(d['curve'])[:40]!r}: must be the path of a CSV file (a string)")
        csv_path = (path.parent / d["curve"]).resolve()
        curve = read_curve(csv_path, cols, units, file=path, test=name)
        source = str(csv_path)
    for c in ad.columns:
        if c not in curve:
            _fail(path, name, f"columns.{c}", f"missing column {c!r} (kind {kind} needs {', '.join(ad.columns)})")
    if not curve:
        _fail(path, name, "columns", "no curve columns")
    n = {v.size for v in curve.values()}
    if len(n) != 1 or n.pop() < 2:
        _fail(path, name, "curve", "columns must have the same length >= 2")
    for c, v in curve.items():
        if not np.all(np.isfinite(v)):
            _fail(path, name, f"columns.{c}", "curve has NaN or infinite values")
    allow = d.get("allow_implausible", False)
    if not isinstance(allow, bool):
        _fail(path, name, "allow_implausible", f"= {allow!r} must be true or false")
    shown = KFS_UNITS if "kfs" in d else units

    if ad.stress_key in d:
        k = ad.stress_key
        cond[k] = _number(path, name, k, _with_unit(path, name, k, d[k], "Pa"), 0.0)
    for k, c in ad.conditions.items():
        if k not in d:
            continue
        if c.choices:
            if d[k] not in c.choices:
                _fail(path, name, k, f"= {d[k]!r}: must be one of {', '.join(repr(x) for x in c.choices)}")
            cond[k] = d[k]
        else:
            cond[k] = _number(path, name, k, _with_unit(path, name, k, d[k], c.unit), c.low, c.high,
                              open_=not c.closed)
    if "e0" in d:
        cond["e0"] = _number(path, name, "e0", d["e0"], 0.0, 5.0)
    if "ID0" in d:
        cond["ID0"] = _number(path, name, "ID0", d["ID0"], 0.0, 1.0, open_=False)
    if "compaction_friction_deg" in d:
        cond["compaction_friction_deg"] = _number(path, name, "compaction_friction_deg",
                                                  d["compaction_friction_deg"], 0.0, 90.0, open_=False)
    if "preparation" in d:
        from liquefy.tamping import PREPARATIONS
        if d["preparation"] not in PREPARATIONS:
            _fail(path, name, "preparation", f"= {d['preparation']!r}: must be one of {list(PREPARATIONS)}")
        cond["preparation"] = d["preparation"]
    for k in ("tamping_pressure", "tamping_cohesion"):
        if k in d:
            if cond.get("preparation") != "moist_tamping":
                _fail(path, name, k, "applies to preparation = \"moist_tamping\" only")
            cond[k] = _number(path, name, k, _with_unit(path, name, k, d[k], "Pa"), 0.0)
    if "pluviation_height" in d:
        from liquefy.pluviation import MAX_PLUVIATION_HEIGHT
        if cond.get("preparation") != "air_pluviation":
            _fail(path, name, "pluviation_height", "applies to preparation = \"air_pluviation\" only")
        cond["pluviation_height"] = _number(path, name, "pluviation_height",
                                            _with_unit(path, name, "pluviation_height", d["pluviation_height"], "m"),
                                            0.0, MAX_PLUVIATION_HEIGHT, open_=False)
    dens = [k for k in _DENSITY_KEYS if k in cond]
    if cond.get("preparation") == "moist_tamping":
        if dens:
            _fail(path, name, dens[0], "preparation = \"moist_tamping\" sets the density itself (tamping_pressure, "
                                       "tamping_cohesion): give no e0, ID0 or compaction_friction_deg")
        dens = ["preparation"]
    if cond.get("preparation") == "air_pluviation":
        if dens:
            _fail(path, name, dens[0], "preparation = \"air_pluviation\" sets the density itself (pluviation_height): "
                                       "give no e0, ID0 or compaction_friction_deg")
        dens = ["preparation"]
    if len(dens) != 1:
        extra = "" if ad.kfs_has_density or "kfs" not in d else f" (the KFS {kind} files carry no void ratio)"
        _fail(path, name, "e0", f"give exactly one of e0, ID0, compaction_friction_deg (got {dens or 'none'}){extra}")
    try:
        cond = ad.check(cond, curve)
    except ConditionError as exc:
        _fail(path, name, exc.key, str(exc))

    if not allow:
        _implausible(path, name, d, cond, curve, {} if "kfs" in d else units,
                     (lambda c: f"column {c!r} of KFS test {d['kfs']!r}") if "kfs" in d else
                     (lambda c: f"column {c!r} ({cols[c]!r} of {csv_path.name})"), ad)

    noise = d.get("noise", {})
    if not isinstance(noise, dict):
        _fail(path, name, "noise", "must be a table of feature = standard deviation (SI)")
    noise = {k: _number(path, name, f"noise.{k}", v, 0.0) for k, v in noise.items()}
    return TestSpec(name, kind, _frozen(cond), _frozen(curve), role, _frozen(noise), source,
                    _frozen(file_units(curve, shown)))


def _named_errors(reader):
    """A reader whose type errors on malformed values (a list where a name belongs, a table where a
    number does) are a :class:`MeasurementError` of one line naming the file, not a traceback."""
    import functools

    @functools.wraps(reader)
    def read(path, *args, **kwargs):
        try:
            return reader(path, *args, **kwargs)
        except (TypeError, AttributeError, KeyError, IndexError, OverflowError) as exc:
            raise MeasurementError(f"{path}: a value has the wrong type or form ({type(exc).__name__}: "
                                   f"{str(exc)[:80]})") from None
    return read


@_named_errors
def read_measurements(path, *, kinds: Iterable[str] | None = None,
                      kfs_reader: Callable[[str], tuple[Mapping, Mapping]] | None = None) -> Measurements:
    """Read and check MEASUREMENTS.toml (curve paths are relative to it).

    kinds : accepted test kinds (default `allowed_kinds()`).
    kfs_reader : name -> (conditions, curve) for ``kfs = "TMDk"`` tests (default: the kind adapter's
        ``read_kfs``, the readers of :mod:`src3d.kfs`).
    Raises `MeasurementError` naming file, test and key.
    """
    path = Path(path)
    d = _load_toml(path)
    _unknown(path, None, d, {"title", "material", "tests"}, "top-level")
    tests = d.get("tests")
    if not isinstance(tests, list) or not tests:
        _fail(path, None, "tests", "no [[tests]] entries")
    kinds = allowed_kinds(kinds)
    material = _material(path, d.get("material", {}))
    out, names = [], set()
    for i, t in enumerate(tests):
        spec = _test(path, i, t, kinds, names, kfs_reader)
        names.add(spec.name)
        out.append(spec)
    title = d.get("title", path.stem)
    if not isinstance(title, str) or len(title) > MAX_TEXT:
        _fail(path, None, "title", f"must be a string of at most {MAX_TEXT} characters"
              + (f", got {len(title)}" if isinstance(title, str) else f", got a {type(title).__name__}"))
    return Measurements(title, material, tuple(out), path)


# --- MODEL.toml ----------------------------------------------------------------------------------
def _free(path, name, v) -> FreeParam:
    key = f"free.{name}"
    if isinstance(v, dict):
        _unknown(path, None, v, {"bounds", "scale"}, f"[{key}]")
        bounds, scale = v.get("bounds"), v.get("scale", "lin")
    else:
        bounds, scale = v, "lin"
    if not (isinstance(bounds, list) and len(bounds) == 2):
        _fail(path, None, key, "bounds must be [low, high]")
    lo = _number(path, None, key, bounds[0])
    hi = _number(path, None, key, bounds[1])
    if not lo < hi:
        _fail(path, None, key, f"bound low = {lo!r} is not below high = {hi!r}")
    if scale not in ("lin", "log"):
        _fail(path, None, f"{key}.scale", f"= {scale!r}: must be 'lin' or 'log'")
    if scale == "log" and lo <= 0:
        _fail(path, None, key, f"log scale needs low > 0, got {lo!r}")
    return FreeParam(name, lo, hi, scale)


@_named_errors
def read_model(path, *, check_model: bool = True) -> ModelSpec:
    """Read and check MODEL.toml: [model] (+ [model.params]), [free], [sample], [engine],
    [loading], [diagnose]. ``check_model`` builds `liquefy.laws.ContactModel.from_dict` to reject
    unknown slots or sub-model names early."""
    path = Path(path)
    d = _load_toml(path)
    _unknown(path, None, d, _MODEL_SECTIONS, "section")
    model = d.get("model")
    if not isinstance(model, dict):
        _fail(path, None, "model", "missing [model] table")
    if check_model:
        from liquefy.laws import ContactModel

        try:
            ContactModel.from_dict(model)
        except (ValueError, TypeError, KeyError) as exc:
            _fail(path, None, "model", str(exc))
    if not isinstance(d.get("free", {}), dict):
        _fail(path, None, "free", "must be a table of parameter = [low, high] or { bounds = [low, high], scale = ... }")
    free = tuple(_free(path, k, v) for k, v in d.get("free", {}).items())
    if check_model:
        params = sorted(ContactModel.from_dict(model).params)
        for p in free:
            if p.name not in params:
                _fail(path, None, f"free.{p.name}", f"is not a parameter of the model;{did_you_mean(p.name, params)} "
                                                    f"its parameters are {params}")
    sections = {}
    for sec, allowed in (("sample", _SAMPLE_KEYS), ("engine", _ENGINE_KEYS), ("loading", _LOADING_KEYS),
                         ("diagnose", _DIAGNOSE_KEYS)):
        s = d.get(sec, {})
        if not isinstance(s, dict):
            _fail(path, None, sec, "must be a table")
        _unknown(path, None, s, allowed, f"[{sec}]")
        sections[sec] = s
    sample = dict(sections["sample"])
    if "n" in sample:
        if isinstance(sample["n"], bool) or not isinstance(sample["n"], int) or sample["n"] < 2:
            _fail(path, None, "sample.n", f"must be an integer >= 2, got {sample['n']!r}")
    seeds = sample.get("seeds", list(DEFAULT_SEEDS))
    if (not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds)
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
        _fail(path, None, "sample.seeds", f"must be a list of distinct integers, got {seeds!r}")
    sample["seeds"] = tuple(seeds)
    if sample.get("prepared_with", "compaction") not in PREPARED_WITH:
        _fail(path, None, "sample.prepared_with", f"must be one of {list(PREPARED_WITH)}, got "
                                                  f"{sample['prepared_with']!r}")
    rule = sections["engine"].get("timestep_rule")
    if rule is not None and rule not in ("per_axis", "bound"):
        _fail(path, None, "engine.timestep_rule", f"must be 'per_axis' or 'bound', got {rule!r}")
    cands = sections["diagnose"].get("candidates")
    if cands is not None and not (isinstance(cands, list) and all(isinstance(c, str) for c in cands)):
        _fail(path, None, "diagnose.candidates", "must be a list of effect names")
    max_seeds = sections["diagnose"].get("max_seeds")
    if max_seeds is not None and (isinstance(max_seeds, bool) or not isinstance(max_seeds, int)
                                  or not 0 <= max_seeds <= 256):
        _fail(path, None, "diagnose.max_seeds", f"must be an integer in [0, 256] (0: no second look), got {max_seeds!r}")
    return ModelSpec(_frozen(model), free, _frozen(sample), _frozen(sections["engine"]),
                     _frozen(sections["loading"]), None if cands is None else tuple(cands), path, max_seeds)
