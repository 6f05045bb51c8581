"""Karlsruhe Fine Sand (KFS) laboratory data: readers, the test programme, material constants.

Data: T. Wichtmann & Th. Triantafyllidis, "An experimental database for the development,
calibration and verification of constitutive models for sand with focus to cyclic loading.
Part I: tests with monotonic loading and stress cycles", Acta Geotechnica 11(4):739-761, 2016,
doi:10.1007/s11440-015-0402-z. The `.dat` files are read directly from the data folder
(see ``README.md`` there); the test programme (e0, ID0, initial stresses) comes from the 4TU
"Sand Triaxial Test Database" (H. Wang, NGI, doi:10.4121/086847a6-ba39-4d66-973b-6b93028c7ad8).

Where the data are: `data_dir` takes an explicit path, else the environment variable
``LIQUEFY_KFS_DATA``, else ``<repo>/../shared/data/kfs`` (``Path(__file__).parents[2]``). They are not
part of liquefy (docs/data.md: where they come from); every command that needs them checks with
:func:`require` before any work.

Units on return: SI. Strains are fractions [-] (files: %), stresses [Pa] (files: kPa), void
ratio [-]. Sign convention of the files and of the project: compression positive, epsv > 0 is
contraction, dilation negative. Triaxial invariants: p = (s1 + 2 s3) / 3, q = s1 - s3.

File quirks (read as they are, nothing is dropped): TMD10 has a German header ("Porenzahl")
and no blank third header line; the void-ratio column is labelled [%] but is dimensionless;
the eta column is rounded to 0.01 in most files, so `DrainedTest.eta` is recomputed as q / p;
TMD12, TMD17, TMD18 and TMD20 each have one sample where eps1 steps backwards (TMD17: file
lines 444 and 446 both read eps1 = 22.48585712 %, line 445 22.434 %, with different epsv and
q). Sort by axial strain before use (liquefy.features does).

The curve metrics and features (dilatancy rate, E50, q_peak, phi_peak, NRMSE, the error table)
are in :mod:`liquefy.features`, which takes plain arrays; this module only reads data.
"""

from __future__ import annotations

import csv
import io
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from liquefy.void_ratio import relative_density as _relative_density

__all__ = [
    "E_MAX", "E_MIN", "GS", "PHI_CS_DEG", "D50", "CU",
    "DRAINED_TESTS", "TUNING", "CHECKING", "FIG4", "ENV_VAR", "WHERE_FROM",
    "data_dir", "require", "relative_density", "void_ratio",
    "DrainedTest", "UndrainedTest", "OedometerTest", "ProgrammeEntry",
    "read_drained", "read_undrained", "read_oedometer", "available",
    "test_programme", "index_properties",
]

# --- material constants (Wichtmann & Triantafyllidis 2016; README of the data folder) --------
E_MAX = 1.054          #: maximum void ratio [-]
E_MIN = 0.677          #: minimum void ratio [-]
GS = 2.65              #: specific gravity of the grains [-]
PHI_CS_DEG = 33.1      #: critical-state friction angle [deg]
D50 = 0.14e-3          #: median grain size [m]
CU = 1.5               #: coefficient of uniformity [-]

#: All drained triaxial compression tests TMD1..TMD25.
DRAINED_TESTS = tuple(f"TMD{k}" for k in range(1, 26))
#: Tests that may be used for anything that is tuned (issue 3): dense TMD17-19 (ID0 ~ 0.8,
#: the report's Fig. 4), medium-dense TMD12-14 (ID0 ~ 0.63) and loose TMD2-4 (ID0 ~ 0.21),
#: each at p0 ~ 100, 200, 300 kPa.
TUNING = ("TMD2", "TMD3", "TMD4", "TMD12", "TMD13", "TMD14", "TMD17", "TMD18", "TMD19")
#: Tests kept for checking predictions only: never tune on them.
CHECKING = tuple(t for t in DRAINED_TESTS if t not in TUNING)
#: The three dense tests of the report's Fig. 4 (p0 ~ 100, 200, 300 kPa).
FIG4 = ("TMD17", "TMD18", "TMD19")

ENV_VAR = "LIQUEFY_KFS_DATA"
_KPA = 1e3
_PCT = 1e-2


# --- locating the data -------------------------------------------------------------------------
def data_dir(path=None) -> Path:
    """Folder of the KFS data.

    Order: ``path`` if given; else ``$LIQUEFY_KFS_DATA``; else
    ``Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'kfs'`` (the repository's
    sibling ``../shared/data/kfs``). Raises FileNotFoundError naming what was tried.
    """
    if path is not None:
        p = Path(path).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"KFS data folder path={str(path)!r} does not exist or is not a folder")
        return p
    env = os.environ.get(ENV_VAR)
    if env:
        p = Path(env).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"KFS data folder not found: {ENV_VAR}={env!r} does not exist or is not a folder; "
                                    f"{WHERE_FROM}")
        return p
    p = Path(__file__).resolve().parents[2] / "shared" / "data" / "kfs"
    if not p.is_dir():
        raise FileNotFoundError(
            f"KFS data folder not found: {ENV_VAR} is unset and the default {p} does not exist; {WHERE_FROM}")
    return p


#: what an error about missing data tells the user (the data are not part of an install)
WHERE_FROM = ("the KFS measurements (Wichtmann & Triantafyllidis 2016) are not part of liquefy: docs/data.md says "
              f"where to get them; then set {ENV_VAR}=/path/to/kfs")


def kind_of(name) -> str:
    """The kind of a KFS test by its name: 'undrained' (TMUk, TMU-MTk, TMU-APk), 'oedometer' (OEk)
    or 'drained' (TMDk)."""
    n = str(name).strip().upper()
    return "undrained" if n.startswith("TMU") else "oedometer" if n.startswith("OE") else "drained"


def require(names=(), kind: str = "drained", path=None) -> Path:
    """The data folder (:func:`data_dir`) with each test of ``names`` present, checked before any
    work (a command that needs the data says so at once, not after preparing a sample). kind:
    'drained', 'undrained' or 'oedometer'. Raises FileNotFoundError in one line: what was tried,
    the tests that are there, where the data come from."""
    root = data_dir(path)
    have = set(available(kind, root))
    prefix = {"drained": "TMD", "undrained": "TMU", "oedometer": "OE"}[kind]
    missing = [n for n in (_norm_name(x, prefix) for x in names) if n not in have]
    if missing:
        raise FileNotFoundError(f"no KFS {kind} test {', '.join(missing)} in {root} (there: "
                                f"{', '.join(sorted(have, key=_sort_key)) or 'none'})")
    return root


# --- small soil-mechanics helpers ----------------------------------------------------------------
def relative_density(e, e_min: float = E_MIN, e_max: float = E_MAX):
    """Relative density ID = (e_max - e) / (e_max - e_min) [-] (report Eq. 1), by default against the
    KFS lab limits E_MIN / E_MAX: :func:`liquefy.void_ratio.relative_density` (same argument order)."""
    return _relative_density(e, e_min, e_max)


def void_ratio(ID, e_max: float = E_MAX, e_min: float = E_MIN):
    """Void ratio e = e_max - ID (e_max - e_min) [-] for a relative density ID [-]."""
    if not e_max > e_min:
        raise ValueError(f"e_max must be > e_min, got e_max={e_max!r}, e_min={e_min!r}")
    out = e_max - np.asarray(ID, dtype=float) * (e_max - e_min)
    return float(out) if out.ndim == 0 else out


# --- readers ---------------------------------------------------------------------------------------
_NUM = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _read_table(path: Path):
    """(header line, data array (rows, cols)) of a whitespace-separated `.dat` file."""
    text = path.read_text(encoding="latin-1")
    lines = text.splitlines()
    rows = []
    for ln in lines:
        tok = ln.split()
        if tok and all(_NUM.match(t) for t in tok):
            rows.append([float(t) for t in tok])
    if not rows:
        raise ValueError(f"{path}: no numeric rows found")
    ncol = {len(r) for r in rows}
    if len(ncol) != 1:
        raise ValueError(f"{path}: rows have different numbers of columns {sorted(ncol)}")
    return lines[0], np.array(rows, dtype=float)


def _norm_name(name, prefix: str) -> str:
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        return f"{prefix}{int(name)}"
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"test name must be a non-empty string like '{prefix}17' or an int, got {name!r}")
    s = name.strip()
    if s.lower().endswith(".dat"):
        s = s[:-4]
    return s.upper()


def _sort_key(name: str):
    m = re.match(r"^(.*?)(\d+)$", name)
    return (m.group(1), int(m.group(2))) if m else (name, 0)


def available(kind: str = "drained", path=None) -> tuple[str, ...]:
    """Names of the tests present, naturally sorted. kind: 'drained', 'undrained', 'oedometer'."""
    root = data_dir(path)
    sub = {"drained": ("drained_triaxial",), "undrained": ("undrained_triaxial", "undrained_triaxial_mt_ap"),
           "oedometer": ("oedometer",)}
    if kind not in sub:
        raise ValueError(f"kind must be one of {tuple(sub)!r}, got {kind!r}")
    names = [f.stem.upper() for s in sub[kind] for f in (root / s).glob("*.dat")]
    return tuple(sorted(names, key=_sort_key))


def _find(name: str, folders, root: Path, kind: str) -> Path:
    for sub in folders:
        for f in (root / sub).glob("*.dat"):
            if f.stem.upper() == name:
                return f
    raise FileNotFoundError(
        f"no {kind} test named {name!r} in {root}; available: {', '.join(available(kind, root))}")


@dataclass(frozen=True)
class DrainedTest:
    """A drained triaxial compression test (constant sigma3), arrays of shape (N,).

    eps1, epsv, eps3, epsq : axial, volumetric (> 0 contraction), radial and deviatoric
        strain [-] (epsq = 2/3 (eps1 - eps3)).
    e : void ratio [-];  q = s1 - s3, p = (s1 + 2 s3)/3 : [Pa] (effective stresses);
    eta : q / p [-] (recomputed; the file's column is rounded).
    """

    name: str
    eps1: np.ndarray
    epsv: np.ndarray
    eps3: np.ndarray
    epsq: np.ndarray
    e: np.ndarray
    q: np.ndarray
    p: np.ndarray
    eta: np.ndarray
    path: Path | None = field(default=None, compare=False, repr=False)

    @property
    def eps_a(self) -> np.ndarray:
        """Axial strain [-] (alias of eps1)."""
        return self.eps1

    @property
    def eps_v(self) -> np.ndarray:
        """Volumetric strain [-], contraction positive (alias of epsv)."""
        return self.epsv

    @property
    def sigma3(self) -> np.ndarray:
        """Radial effective stress s3 = p - q/3 [Pa]."""
        return self.p - self.q / 3.0

    @property
    def sigma1(self) -> np.ndarray:
        """Axial effective stress s1 = p + 2q/3 [Pa]."""
        return self.p + 2.0 * self.q / 3.0

    def __len__(self) -> int:
        return int(self.eps1.size)


def read_drained(name, path=None) -> DrainedTest:
    """Read ``drained_triaxial/TMDk.dat``.

    name : 'TMD17', 'tmd17', 'TMD17.dat' or 17. path : data folder (see `data_dir`).
    Columns of the file: eps1, epsv, eps3, epsq [%], void ratio [-], q, p [kPa], eta [-].
    Returns SI values (strains as fractions, stresses in Pa).
    """
    nm = _norm_name(name, "TMD")
    root = data_dir(path)
    f = _find(nm, ("drained_triaxial",), root, "drained")
    header, a = _read_table(f)
    if a.shape[1] != 8:
        raise ValueError(f"{f}: expected 8 columns (eps1 epsv eps3 epsq e q p eta), got {a.shape[1]}")
    low = header.lower()
    if not all(k in low for k in ("eps1", "epsv", "eps3", "epsq")):
        raise ValueError(f"{f}: unexpected header {header!r}")
    q = a[:, 5] * _KPA
    p = a[:, 6] * _KPA
    return DrainedTest(nm, a[:, 0] * _PCT, a[:, 1] * _PCT, a[:, 2] * _PCT, a[:, 3] * _PCT,
                       a[:, 4].copy(), q, p, q / p, f)


@dataclass(frozen=True)
class UndrainedTest:
    """An undrained triaxial test, arrays of shape (N,).

    eps1 : axial strain [-]; u : pore pressure [Pa]; sigma3, sigma1 : total stresses [Pa];
    sigma3_eff, sigma1_eff : effective stresses [Pa]; p : effective mean stress
    (s1' + 2 s3')/3 [Pa]; q = s1 - s3 [Pa] (< 0 in extension: TMU7-12).
    """

    name: str
    eps1: np.ndarray
    u: np.ndarray
    sigma3: np.ndarray
    sigma3_eff: np.ndarray
    sigma1: np.ndarray
    sigma1_eff: np.ndarray
    p: np.ndarray
    q: np.ndarray
    path: Path | None = field(default=None, compare=False, repr=False)

    @property
    def eps_a(self) -> np.ndarray:
        """Axial strain [-] (alias of eps1)."""
        return self.eps1

    def __len__(self) -> int:
        return int(self.eps1.size)


_UNDRAINED_COLS = {"eps1": "eps1", "u": "u", "sigma3": "sigma3", "sigma3'": "sigma3_eff",
                   "sigma1": "sigma1", "sigma1'": "sigma1_eff", "p": "p", "q": "q"}


def read_undrained(name, path=None) -> UndrainedTest:
    """Read an undrained triaxial test: ``undrained_triaxial/TMUk.dat`` (k = 2, 6, 12 present)
    or ``undrained_triaxial_mt_ap/TMU-MTk.dat``, ``TMU-APk.dat``.

    The two folders order the columns differently; columns are matched by their header names
    (eps1 [%]; u, sigma3, sigma3', sigma1, sigma1', p, q [kPa]). Returns SI values.
    """
    nm = _norm_name(name, "TMU")
    root = data_dir(path)
    f = _find(nm, ("undrained_triaxial", "undrained_triaxial_mt_ap"), root, "undrained")
    header, a = _read_table(f)
    cols = header.split()
    if sorted(cols) != sorted(_UNDRAINED_COLS) or a.shape[1] != len(cols):
        raise ValueError(f"{f}: unexpected header {header!r}")
    data = {}
    for i, c in enumerate(cols):
        key = _UNDRAINED_COLS[c]
        data[key] = a[:, i] * (_PCT if key == "eps1" else _KPA)
    return UndrainedTest(nm, path=f, **data)


@dataclass(frozen=True)
class OedometerTest:
    """An oedometric compression test, arrays (N,): sigma1 [Pa], eps1 [-], e [-]."""

    name: str
    sigma1: np.ndarray
    eps1: np.ndarray
    e: np.ndarray
    path: Path | None = field(default=None, compare=False, repr=False)

    def __len__(self) -> int:
        return int(self.eps1.size)


def read_oedometer(name, path=None) -> OedometerTest:
    """Read ``oedometer/OEk.dat`` (sigma1 [kPa], eps1 [%], e [-]); returns SI values."""
    nm = _norm_name(name, "OE")
    root = data_dir(path)
    f = _find(nm, ("oedometer",), root, "oedometer")
    header, a = _read_table(f)
    if a.shape[1] != 3 or not header.split()[:2] == ["sigma1", "eps1"]:
        raise ValueError(f"{f}: unexpected layout, header {header!r}, {a.shape[1]} columns")
    return OedometerTest(nm, a[:, 0] * _KPA, a[:, 1] * _PCT, a[:, 2].copy(), f)


# --- test programme ------------------------------------------------------------------------------
def _sections(text: str) -> dict[str, list[str]]:
    """Sections '# ===== [k] NAME =====' of the 4TU compilation -> their non-comment lines."""
    out: dict[str, list[str]] = {}
    cur = None
    for ln in text.splitlines():
        m = re.match(r"^#\s*=+\s*\[\d+\]\s*(\w+)\s*=+", ln)
        if m:
            cur = m.group(1)
            out[cur] = []
        elif cur is not None and ln.strip() and not ln.startswith("#"):
            out[cur].append(ln)
    return out


def index_properties(path=None) -> dict[str, float]:
    """Index properties of KFS from ``index_properties_and_programme.csv``, by symbol.

    Keys: 'd50' [m], 'Cu' [-], 'Gs' [-], 'e_max' [-], 'e_min' [-], 'phi_c' [deg].
    """
    f = data_dir(path) / "index_properties_and_programme.csv"
    sec = _sections(f.read_text(encoding="utf-8"))
    if "INDEX_PROPERTIES" not in sec:
        raise ValueError(f"{f}: no INDEX_PROPERTIES section")
    out = {}
    for r in csv.DictReader(io.StringIO("\n".join(sec["INDEX_PROPERTIES"]))):
        v = float(r["value"])
        out[r["symbol"]] = v * 1e-3 if r["unit"].strip() == "mm" else v
    return out


@dataclass(frozen=True)
class ProgrammeEntry:
    """Initial state of one drained test, SI units.

    sigma3_0, sigma1_0 : radial and axial effective stress after consolidation [Pa]
        (the 4TU programme's sigma_r0, sigma_v0); p0 = (sigma1_0 + 2 sigma3_0)/3 [Pa];
    e0 : void ratio [-]; ID0 : relative density [-] (the programme's Dr_0 / 100);
    summary : the row of ``drained_triaxial_summary.csv`` in SI: columns ending in _kPa are
        converted to Pa and those ending in _pct to fractions, with the suffix dropped
        (e.g. 'q_peak' [Pa], 'eps1_at_peak' [-], 'phi_peak_deg' [deg]).
    """

    name: str
    sigma3_0: float
    sigma1_0: float
    p0: float
    e0: float
    ID0: float
    summary: Mapping[str, float] = field(default_factory=dict, compare=False)


def _read_summary(f: Path) -> dict[str, dict[str, float]]:
    lines = [ln for ln in f.read_text(encoding="utf-8").splitlines() if ln.strip() and not ln.startswith("#")]
    out = {}
    for r in csv.DictReader(io.StringIO("\n".join(lines))):
        row = {}
        for k, v in r.items():
            if k == "test":
                continue
            x = float(v)
            if k.endswith("_kPa"):
                row[k[:-4]] = x * _KPA
            elif k.endswith("_pct"):
                row[k[:-4]] = x * _PCT
            else:
                row[k] = x
        out[r["test"].strip().upper()] = row
    return out


def test_programme(path=None) -> dict[str, ProgrammeEntry]:
    """p0, e0, ID0 (and initial stresses, summary results) of every drained test, by name.

    Initial state from section [5] TEST_PROGRAMME of ``index_properties_and_programme.csv``
    (sigma_r0, sigma_v0 [kPa], e_0 [-], Dr_0 [%]); results from
    ``drained_triaxial_summary.csv``. The two agree (p0 within 0.2 kPa, e0 and ID0 exactly)
    except TMD10, whose programme sigma_v0 = 414 kPa gives p0 = 405.0 kPa while its .dat
    file starts at p = 401.3 kPa.
    """
    root = data_dir(path)
    f = root / "index_properties_and_programme.csv"
    sec = _sections(f.read_text(encoding="utf-8"))
    if "TEST_PROGRAMME" not in sec:
        raise ValueError(f"{f}: no TEST_PROGRAMME section")
    summ = _read_summary(root / "drained_triaxial_summary.csv")
    out = {}
    for r in csv.DictReader(io.StringIO("\n".join(sec["TEST_PROGRAMME"]))):
        nm = r["test_id"].strip().upper()
        s3 = float(r["sigma_r0[kPa]"]) * _KPA
        s1 = float(r["sigma_v0[kPa]"]) * _KPA
        out[nm] = ProgrammeEntry(nm, s3, s1, (s1 + 2.0 * s3) / 3.0, float(r["e_0[-]"]),
                                 round(float(r["Dr_0[%]"]) / 100.0, 10), summ.get(nm, {}))
    return out
