"""Read and check the two files a user writes: MEASUREMENTS.toml (the lab tests) and MODEL.toml.

The keys are exactly those of issue 9; an unknown key, a missing column, a curve with NaN, an
unknown test kind, e0 outside (0, 5) or a bound with low > high raises `MeasurementError`
naming the file, the test and the key (a typo must not fall back to a default silently).

Units on return are SI: strains are fractions [-] (a column whose ``units`` entry is "%" is
divided by 100), stresses are Pa (a column whose ``units`` entry is "kPa" is multiplied by 1e3),
``cycle`` is a count. Volumetric strain is compression positive, as in the KFS files. A test's
conditions sigma3, p0, q_amp (Pa) and gamma_amp (a fraction) may also be strings with their unit
(``sigma3 = "100 kPa"``, ``gamma_amp = "0.08 %"``), read as ``liquefy run`` reads its configs.

Test kinds: the accepted set comes from the ``kinds`` argument, else from the module-level hook
`KINDS_HOOK` (a callable returning names; the protocol registry sets it), else `DEFAULT_KINDS`.
"""
from __future__ import annotations

import csv
import io
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np

__all__ = [
    "MeasurementError", "ReadOnlyDict", "DEFAULT_KINDS", "KINDS_HOOK", "REQUIRED_COLUMNS", "allowed_kinds",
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


DEFAULT_KINDS = frozenset({"drained_triaxial", "drained_biaxial", "cyclic_biaxial", "isotropic_compression",
                           "undrained_triaxial"})
#: Set by the protocol registry to a callable returning the registered test kinds.
KINDS_HOOK: Callable[[], Iterable[str]] | None = None

#: Curve columns every test of a kind must map (`columns` table). Kinds not listed here (e.g.
#: registered later) need at least one column.
REQUIRED_COLUMNS = {
    "drained_triaxial": ("axial_strain", "q", "volumetric_strain"),
    "drained_biaxial": ("axial_strain", "q", "volumetric_strain"),
    "cyclic_biaxial": ("cycle", "p", "q", "shear_strain"),
    "isotropic_compression": ("p", "volumetric_strain"),
    "undrained_triaxial": ("axial_strain", "q", "p"),
}
_STRESS_COLUMNS = {"p", "q", "sigma1", "sigma3", "u", "pore_pressure"}
_TEST_KEYS = {"name", "kind", "role", "curve", "columns", "units", "noise", "kfs", "kfs_density",
              "e0", "ID0", "compaction_friction_deg", "sigma3", "p0", "q_amp", "gamma_amp", "mode", "direction"}
#: Keys of a test that become its ``conditions`` (SI: Pa, fractions, degrees).
CONDITION_KEYS = ("sigma3", "p0", "q_amp", "gamma_amp", "mode", "direction", "e0", "ID0", "compaction_friction_deg")
_DENSITY_KEYS = ("e0", "ID0", "compaction_friction_deg")
_MATERIAL_KEYS = {"density", "gsd", "scale", "diameters", "passing", "by"}
_MODEL_SECTIONS = {"model", "free", "sample", "engine", "loading", "diagnose"}
#: [sample] seeds when MODEL.toml gives none: the fewest packings at which the adequacy gate holds
#: its size and the parameter intervals their coverage (measured: docs/loop_error_rates.md)
DEFAULT_SEEDS = (1, 2, 3, 4, 5, 6)
_SAMPLE_KEYS = {"n", "seeds"}
_ENGINE_KEYS = {"damping", "threads", "timestep_rule"}
_LOADING_KEYS = {"inertial_number", "strain_rate", "max_strain", "max_cycles", "post_cycles",
                 "liquefaction_ratio", "gamma_limit"}
_DIAGNOSE_KEYS = {"candidates"}


def allowed_kinds(kinds: Iterable[str] | None = None) -> frozenset[str]:
    """The test kinds accepted: ``kinds`` if given, else `KINDS_HOOK()`, else `DEFAULT_KINDS`."""
    if kinds is not None:
        return frozenset(kinds)
    if KINDS_HOOK is not None:
        return frozenset(KINDS_HOOK())
    return DEFAULT_KINDS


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
    curve : column name -> array of shape (N,), SI; keys as in `REQUIRED_COLUMNS`.
    role : "calibration" (fitted) or "validation" (never fitted; reported as prediction error).
    noise : feature or curve-column name -> the measurement's own standard deviation, SI.
    source : where the curve came from (CSV path or "kfs:TMD17").
    """

    __test__ = False  # not a pytest class despite the name
    name: str
    kind: str
    conditions: Mapping[str, object]
    curve: Mapping[str, np.ndarray]
    role: str = "calibration"
    noise: Mapping[str, float] = field(default_factory=dict)
    source: str = ""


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
    not in the model).
    """

    model: Mapping[str, object]
    free: tuple[FreeParam, ...]
    sample: Mapping[str, object]
    engine: Mapping[str, object]
    loading: Mapping[str, object]
    candidates: tuple[str, ...] | None = None
    path: Path | None = None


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
    if not path.is_file():
        raise MeasurementError(f"{path}: file not found")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise MeasurementError(f"{path}: not valid TOML: {exc}") from None


def _unknown(path, test, d: Mapping, allowed: set, what: str):
    bad = sorted(set(d) - allowed)
    if bad:
        _fail(path, test, bad[0], f"unknown {what} key (allowed: {', '.join(sorted(allowed))})")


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
    if not csv_path.is_file():
        _fail(file, test, "curve", f"file {str(csv_path)!r} not found")
    lines = [ln for ln in csv_path.read_text(encoding="utf-8").splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        _fail(file, test, "curve", f"{csv_path} has no data lines after the header")
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header = [h.strip() for h in rows[0]]
    out = {}
    for canon, col in columns.items():
        if col not in header:
            _fail(file, test, f"columns.{canon}", f"column {col!r} is not in {csv_path.name} (header: {header})")
        j = header.index(col)
        try:
            a = np.array([float(r[j]) if j < len(r) and r[j].strip() else math.nan for r in rows[1:]])
        except ValueError as exc:
            _fail(file, test, f"columns.{canon}", f"column {col!r} of {csv_path.name} is not numeric ({exc})")
        if not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.isfinite(a))[0])
            _fail(file, test, f"columns.{canon}",
                  f"column {col!r} of {csv_path.name} has NaN or missing values (first at data row {k + 1})")
        out[canon] = a * _unit_factor(file, test, canon, units.get(canon))
    return out


def _unit_factor(file, test, canon, unit) -> float:
    is_strain = canon.endswith("strain") or canon in ("gamma", "eps")
    if is_strain:
        table = {None: 1.0, "-": 1.0, "fraction": 1.0, "%": 1e-2}
    elif canon in _STRESS_COLUMNS:
        table = {None: 1.0, "Pa": 1.0, "kPa": 1e3}
    else:
        table = {None: 1.0, "-": 1.0}
    if unit not in table:
        _fail(file, test, f"units.{canon}", f"unit {unit!r} not allowed for {canon!r} "
                                           f"(allowed: {', '.join(u for u in table if u)})")
    return table[unit]


def _kfs_kind(name) -> str:
    """The test kind of a KFS test name: undrained_triaxial for TMU..., else drained_triaxial (TMD...)."""
    return "undrained_triaxial" if str(name).strip().upper().startswith("TMU") else "drained_triaxial"


def _kfs_default(name: str):
    """(conditions, curve) of a KFS test, read with `src3d.kfs` (imported lazily).

    Drained (TMDk): sigma3, e0 and ID0 from the test programme, the q and eps_v curves. Undrained
    (TMUk, TMU-MTk, TMU-APk): p0 (the mean effective stress of the first point) and the loading
    direction from the file, the q and p' curves and the excess pore pressure u - u0; the files
    carry no void ratio, so the test must give its density (e0, ID0 or compaction_friction_deg)."""
    from src3d import kfs  # lazy: calibrate only needs the KFS readers when a test uses them

    if _kfs_kind(name) == "undrained_triaxial":
        t = kfs.read_undrained(name)
        cond = {"p0": float(t.p[0]), "direction": "compression" if loading_direction(t.eps1) > 0 else "extension"}
        return cond, {"axial_strain": t.eps1, "q": t.q, "p": t.p, "pore_pressure": t.u - t.u[0]}
    t = kfs.read_drained(name)
    prog = kfs.test_programme()[t.name]
    cond = {"sigma3": prog.sigma3_0, "e0": prog.e0, "ID0": prog.ID0}
    curve = {"axial_strain": t.eps1, "q": t.q, "volumetric_strain": t.epsv}
    return cond, curve


def loading_direction(axial_strain) -> float:
    """+1 (compression) or -1 (extension): the sign of the axial strain of largest magnitude
    (``liquefy.features.loading_sign``; a lab file may start a little on the other side of zero)."""
    from ..features import loading_sign
    return loading_sign(axial_strain)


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


def _test(path: Path, i: int, d, kinds, names, kfs_reader) -> TestSpec:
    if not isinstance(d, dict):
        _fail(path, f"#{i + 1}", None, "each [[tests]] entry must be a table")
    name = d.get("name")
    if not isinstance(name, str) or not name:
        _fail(path, f"#{i + 1}", "name", "missing or not a string")
    if name in names:
        _fail(path, name, "name", "duplicate test name")
    _unknown(path, name, d, _TEST_KEYS, "test")
    kind = d.get("kind", _kfs_kind(d["kfs"]) if "kfs" in d else None)
    if kind not in kinds:
        _fail(path, name, "kind", f"unknown kind {kind!r} (known: {', '.join(sorted(kinds))})")
    role = d.get("role", "calibration")
    if role not in ("calibration", "validation"):
        _fail(path, name, "role", f"= {role!r}: must be 'calibration' or 'validation'")

    cond: dict[str, object] = {}
    if "kfs" in d:
        if kind != _kfs_kind(d["kfs"]):
            _fail(path, name, "kind", f"= {kind!r}: KFS test {d['kfs']!r} is {_kfs_kind(d['kfs'])}")
        given = ("curve", "columns", "units", "sigma3", *_DENSITY_KEYS) if kind == "drained_triaxial" else (
            "curve", "columns", "units", "p0", "direction")
        clash = [k for k in given if k in d]
        if clash:
            _fail(path, name, clash[0], "kfs = ... gives the curve and conditions itself; remove this key")
        reader = kfs_reader or _kfs_default
        try:
            kcond, curve = reader(str(d["kfs"]))
        except (FileNotFoundError, ValueError, KeyError) as exc:
            _fail(path, name, "kfs", f"cannot load {d['kfs']!r}: {exc}")
        if kind == "undrained_triaxial" and "kfs_density" in d:
            _fail(path, name, "kfs_density", "the KFS undrained files carry no void ratio: give e0, ID0 or "
                                             "compaction_friction_deg instead")
        # A drained KFS test's sample is built at the lab's void ratio (kfs_density = "e0", the
        # default) or at the lab's relative density measured against the DEM cloud's own
        # e_min / e_max ("ID0"): spheres of the KFS grading pack only within e ~ 0.62-0.80, so the
        # loose and medium tests (e0 0.82-1.0) have no DEM sample at their e0.
        basis = d.get("kfs_density", "e0")
        if basis not in ("e0", "ID0"):
            _fail(path, name, "kfs_density", f"= {basis!r}: must be 'e0' (the lab void ratio) or 'ID0' (the lab "
                                             "relative density, against the DEM cloud's e_min / e_max)")
        if kind != "undrained_triaxial":
            if basis not in kcond:
                _fail(path, name, "kfs_density", f"= {basis!r}: the KFS reader gives no {basis} for {d['kfs']!r}")
            kcond = {k: v for k, v in kcond.items() if k not in _DENSITY_KEYS or k == basis}
        cond.update(kcond)
        curve = {k: np.asarray(v, dtype=float) for k, v in curve.items()}
        source = f"kfs:{d['kfs']}"
    else:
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
        csv_path = (path.parent / d["curve"]).resolve()
        curve = read_curve(csv_path, cols, units, file=path, test=name)
        source = str(csv_path)
    need = REQUIRED_COLUMNS.get(kind, ())
    for c in need:
        if c not in curve:
            _fail(path, name, f"columns.{c}", f"missing column {c!r} (kind {kind} needs {', '.join(need)})")
    if not curve:
        _fail(path, name, "columns", "no curve columns")
    n = {v.size for v in curve.values()}
    if len(n) != 1 or n.pop() < 2:
        _fail(path, name, "curve", "columns must have the same length >= 2")
    for c, v in curve.items():
        if not np.all(np.isfinite(v)):
            _fail(path, name, f"columns.{c}", "curve has NaN or infinite values")

    for k in ("sigma3", "p0", "q_amp"):
        if k in d:
            cond[k] = _number(path, name, k, _with_unit(path, name, k, d[k], "Pa"), 0.0)
    if "gamma_amp" in d:
        cond["gamma_amp"] = _number(path, name, "gamma_amp", _with_unit(path, name, "gamma_amp", d["gamma_amp"], "-"),
                                    0.0, 1.0)
    if "mode" in d:
        if d["mode"] not in ("stress", "strain"):
            _fail(path, name, "mode", f"= {d['mode']!r}: must be 'stress' or 'strain'")
        cond["mode"] = d["mode"]
    if "e0" in d:
        cond["e0"] = _number(path, name, "e0", d["e0"], 0.0, 5.0)
    if "ID0" in d:
        cond["ID0"] = _number(path, name, "ID0", d["ID0"], 0.0, 1.0, open_=False)
    if "compaction_friction_deg" in d:
        cond["compaction_friction_deg"] = _number(path, name, "compaction_friction_deg",
                                                  d["compaction_friction_deg"], 0.0, 90.0, open_=False)
    dens = [k for k in _DENSITY_KEYS if k in cond]
    if "kfs" in d and kind == "undrained_triaxial" and not dens:
        _fail(path, name, "e0", "the KFS undrained files carry no void ratio: give the test's density as one of "
                                "e0, ID0 or compaction_friction_deg")
    if "direction" in d and kind != "undrained_triaxial":
        _fail(path, name, "direction", f"applies to undrained_triaxial tests only (this test is {kind})")
    if len(dens) != 1:
        _fail(path, name, "e0", f"give exactly one of e0, ID0, compaction_friction_deg (got {dens or 'none'})")
    if kind == "cyclic_biaxial":
        if "p0" not in cond:
            _fail(path, name, "p0", "missing: a cyclic test needs p0 [Pa]")
        if ("q_amp" in cond) == ("gamma_amp" in cond):
            _fail(path, name, "q_amp", "give exactly one of q_amp (stress cycles) or gamma_amp (strain cycles)")
    elif kind in ("drained_triaxial", "drained_biaxial") and "sigma3" not in cond:
        _fail(path, name, "sigma3", "missing: a drained test needs sigma3 [Pa]")
    elif kind == "undrained_triaxial":
        if "p0" not in cond:
            _fail(path, name, "p0", "missing: an undrained test needs p0 [Pa] (the effective stress it is "
                                    "sheared from)")
        sign = loading_direction(curve["axial_strain"])
        measured = "compression" if sign > 0 else "extension"
        if "direction" in d:
            if d["direction"] not in ("compression", "extension"):
                _fail(path, name, "direction", f"= {d['direction']!r}: must be 'compression' or 'extension'")
            if d["direction"] != measured:
                _fail(path, name, "direction", f"= {d['direction']!r}, but the curve's axial strain is a {measured} "
                                               "(compression positive)")
        cond["direction"] = cond.get("direction", measured)

    noise = d.get("noise", {})
    if not isinstance(noise, dict):
        _fail(path, name, "noise", "must be a table of feature = standard deviation (SI)")
    noise = {k: _number(path, name, f"noise.{k}", v, 0.0) for k, v in noise.items()}
    return TestSpec(name, kind, _frozen(cond), _frozen(curve), role, _frozen(noise), source)


def read_measurements(path, *, kinds: Iterable[str] | None = None,
                      kfs_reader: Callable[[str], tuple[Mapping, Mapping]] | None = None) -> Measurements:
    """Read and check MEASUREMENTS.toml (curve paths are relative to it).

    kinds : accepted test kinds (default `allowed_kinds()`).
    kfs_reader : name -> (conditions, curve) for ``kfs = "TMDk"`` tests (default: `src3d.kfs`).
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
    return Measurements(str(d.get("title", path.stem)), material, tuple(out), path)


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
    free = tuple(_free(path, k, v) for k, v in d.get("free", {}).items())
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
    rule = sections["engine"].get("timestep_rule")
    if rule is not None and rule not in ("per_axis", "bound"):
        _fail(path, None, "engine.timestep_rule", f"must be 'per_axis' or 'bound', got {rule!r}")
    cands = sections["diagnose"].get("candidates")
    if cands is not None and not (isinstance(cands, list) and all(isinstance(c, str) for c in cands)):
        _fail(path, None, "diagnose.candidates", "must be a list of effect names")
    return ModelSpec(_frozen(model), free, _frozen(sample), _frozen(sections["engine"]),
                     _frozen(sections["loading"]), None if cands is None else tuple(cands), path)
