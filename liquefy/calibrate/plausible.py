"""Is a measured test plausible for its declared units? The checks MEASUREMENTS.toml gets, as
``liquefy run`` checks a config's bare numbers (:mod:`liquefy.units`).

A lab file in the wrong unit is read without complaint by a unit table alone: a strain column in %
with no ``units`` entry reads 22.5 as 2250 %, a q column in kPa reads 372 as 372 Pa, and the loop
then reports a confident, wrong error. Each check below refuses such a test with one line naming
the file, the test, the column and (where one reading would be plausible) what was probably meant:

* a strain column (``*_strain``) whose largest magnitude exceeds 1 (100 %) as read: no strain of a
  soil test does (``did you mean units = { axial_strain = "%" }?``);
* a stress column (p, q, sigma1, sigma3) whose largest magnitude is outside
  :data:`liquefy.units.SOIL_STRESS` (1 kPa to 100 MPa, the range ``liquefy run`` takes a bare
  stress in) as read, or outside :data:`STRESS_RATIO` times the test's own stress (sigma3, else
  p0): a dense test at 400 kPa peaks at q ~ 1500 kPa, which read as Pa (1.5 kPa) is a plausible
  stress alone but not beside sigma3 = 400 kPa (``did you mean units = { q = "kPa" }?``). The
  band is two decades either side of 1, wide enough for any soil's strength (q / sigma3 =
  tan^2(45 + phi/2) - 1 is 13 at phi = 60 deg) and narrow enough to catch a factor of 1000. The
  band applies to q and sigma1, and to p of a shear or cyclic record; p of a compression curve
  grows by design (10 kPa to 5 MPa is a plausible isotropic test). Only the largest magnitude is
  checked: a curve starts near zero. The excess pore pressure is not
  checked, its magnitude can stay near zero in a test that neither contracts nor dilates;
* a bare condition (sigma3, p0, q_amp: :data:`~liquefy.units.SOIL_STRESS`; gamma_amp:
  :data:`~liquefy.units.CYCLIC_STRAIN`), by :func:`liquefy.units.implausible`, the rule of
  ``liquefy run``: ``sigma3 = 50`` is 50 Pa;
* the loading abscissa (``axial_strain`` along its loading direction, ``cycle``) falling back by
  more than :data:`JITTER_STEPS` sampling steps below the largest value before it: the rows are out
  of order (two swapped rows, a pasted block). A lab transducer jitters by about one sampling step
  (a reading one step back, as four KFS files have), which is kept. An unload-reload loop inside a
  monotonic test is refused too: the loop compares curves as functions of the axial strain, which
  such a curve is not (the override reads it, and the loop then sorts it by strain);
* too few data rows. A curve logged along its loading (an ``axial_strain`` or ``cycle`` column: a
  shear or cyclic test) needs :data:`MIN_ROWS`: the loop compares it at
  ``liquefy.calibrate.dem.CURVE_POINTS`` points after its start, and with fewer rows those points
  are straight lines between rows, counted as if they were measured (such a file is truncated or
  thinned). A curve of stages (isotropic compression: one row per pressure) needs
  :data:`MIN_STAGES`: two rows are a straight line, with no shape to compare.

``allow_implausible = true`` in a test reads it as written (the ``[test] allow_implausible`` of
``liquefy run``). A check only refuses; it never changes a value.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np

from liquefy.units import CYCLIC_STRAIN, SOIL_STRESS, Plausible, implausible

__all__ = ["OVERRIDE", "JITTER_STEPS", "MIN_ROWS", "MIN_STAGES", "STRAIN", "STRESS_RATIO",
           "STRESS_COLUMNS", "CONDITIONS", "condition_message", "curve_message"]

#: how a test is read anyway (named in every message)
OVERRIDE = "allow_implausible = true in this test"
#: a fall of the loading abscissa below its running maximum by more than this many sampling steps
#: (the median step between rows) is rows out of order, not a transducer's jitter
JITTER_STEPS = 2.0
#: the largest magnitude of a strain column as a fraction [-]
STRAIN = Plausible(None, 1.0, "a strain as a fraction (at most 1 = 100 %)", ("%",))
#: the largest magnitude of a stress column over the test's own stress (sigma3, else p0) [-]
STRESS_RATIO = (1e-2, 1e2)
#: stress columns checked against SOIL_STRESS and STRESS_RATIO (largest magnitude) [Pa]
STRESS_COLUMNS = ("p", "q", "sigma1", "sigma3", "axial_stress")
#: bare conditions and the range each must lie in ([Pa] or a fraction)
CONDITIONS = {"sigma3": ("Pa", SOIL_STRESS), "p0": ("Pa", SOIL_STRESS), "q_amp": ("Pa", SOIL_STRESS),
              "gamma_amp": ("-", CYCLIC_STRAIN)}


def _min_rows() -> int:
    from liquefy.adapters import CURVE_POINTS
    return CURVE_POINTS + 1


#: fewest data rows of a curve logged along its loading: the start and one per curve point the loop compares
MIN_ROWS = _min_rows()
#: fewest data rows of a curve of stages (a kind whose adapter names no record column): a line has no shape
MIN_STAGES = 3


def condition_message(key: str, value) -> str | None:
    """The message for a bare condition (a number, not a string with its unit) implausible for its
    quantity, or None (a string with a unit is taken as meant, as ``liquefy run`` does)."""
    if key not in CONDITIONS:
        return None
    unit, rng = CONDITIONS[key]
    return implausible(key, value, unit, rng, OVERRIDE)


def _is_strain(column: str) -> bool:
    return column.endswith("strain")


def _largest(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if a.size else 0.0


def _stress_ok(top: float, reference: float | None) -> bool:
    if not SOIL_STRESS.contains(top):
        return False
    return reference is None or STRESS_RATIO[0] <= top / reference <= STRESS_RATIO[1]


def _ok(column: str, top: float, reference: float | None) -> bool:
    """Is the largest magnitude ``top`` (SI) plausible? reference: the stress the column is bounded
    by (None: the absolute range alone)."""
    return STRAIN.contains(top) if _is_strain(column) else _stress_ok(top, reference)


def _reference_of(column: str, record: str | None, reference: float | None) -> float | None:
    """The test's stress a column's peak is bounded by: q and sigma1 by the strength, p in a shear
    or cyclic record; None for a compression curve's p (it grows by design) and other columns."""
    if column in ("q", "sigma1") or (column == "p" and record is not None):
        return reference
    return None


def _meant(column: str, raw: float, declared, factors: Mapping, reference: float | None) -> str:
    """A "did you mean" for the unit in which the column's largest magnitude ``raw`` (as written
    in the file) would be plausible, or "". factors: {unit: factor to SI}, None the default."""
    for unit, f in factors.items():
        if unit is None or f == factors[declared]:
            continue   # the default has a name of its own ("-", "Pa"); the declared reading is wrong
        if _ok(column, raw * f, reference):
            return f' did you mean units = {{ {column} = "{unit}" }}?'
    return ""


def curve_message(curve: Mapping[str, np.ndarray], units: Mapping[str, str | None],
                  unit_tables: Mapping[str, Mapping], describe, conditions: Mapping | None = None,
                  record: str | None = None, reference_key: str | None = None,
                  min_rows: int | None = None) -> str | None:
    """The message for the first implausible column of a measured curve, or None.

    curve : column -> (N,) array in SI as read (the part the loop compares: the kind adapter's
    ``record``); units : column -> the unit declared for it (None: the SI default); unit_tables :
    column -> {unit: factor to SI} (None is the default unit); describe(column) -> how the message
    names the column (e.g. "column 'q' ('q_kPa' of a.csv)"); conditions : the test's conditions in
    SI; record : the column the test is logged along (the adapter's ``record_column``: axial strain,
    cycle, axial stress; None for a curve of stages); reference_key : the condition that is the
    test's stress (sigma3, p0, sigma0), the stress columns' reference; min_rows : the kind's own
    fewest rows (None: :data:`MIN_ROWS` for a record, :data:`MIN_STAGES` for stages).
    """
    n = min((np.asarray(v).size for v in curve.values()), default=0)
    if min_rows is not None:
        if n < min_rows:
            return f"the curve has {n} data rows, fewer than the {min_rows} a test of this kind needs"
    elif record is not None and record in curve and n < MIN_ROWS:
        return (f"the curve has {n} data rows along its {record}, fewer than the {MIN_ROWS} the loop needs (its "
                f"start and the {MIN_ROWS - 1} curve points it compares): the points between rows would be "
                f"straight lines counted as measurements; give the full record, or set {OVERRIDE} to read it "
                "anyway")
    elif n < MIN_STAGES:
        return (f"the curve has {n} data rows, fewer than {MIN_STAGES}: a straight line has no shape to compare; "
                f"give every stage, or set {OVERRIDE} to read it anyway")
    conditions = conditions or {}
    ref_key = reference_key if isinstance(conditions.get(reference_key), (int, float)) else None
    reference = float(conditions[ref_key]) if ref_key else None
    for col, a in curve.items():
        if not (_is_strain(col) or col in STRESS_COLUMNS) or col not in unit_tables:
            continue
        top = _largest(np.asarray(a, dtype=float))
        ref = _reference_of(col, record, reference)
        if _ok(col, top, ref):
            continue
        declared = units.get(col)
        raw = top / unit_tables[col][declared]
        as_read = f"{100 * top:.4g} %" if _is_strain(col) else f"{top:.4g} Pa"
        written = f'{raw:.4g} "{declared}"' if declared else f"{raw:.4g} with no unit"
        what = STRAIN.what if _is_strain(col) else (
            "the peak of a stress in Pa (a soil test: 1 kPa to 100 MPa"
            + (f", and {STRESS_RATIO[0]:g} to {STRESS_RATIO[1]:g} times its {ref_key} = {ref / 1e3:g} kPa)"
               if ref else ")"))
        meant = _meant(col, raw, declared, unit_tables[col], ref)
        return (f"{describe(col)} reaches {written}, read as {as_read}: implausible for {what}:"
                + (meant or " check the file's unit;") + f" (or set {OVERRIDE} to read it anyway)")
    if record is not None and record in curve:
        # a strain may run either way (extension is negative); a cycle count or a stress rises
        sign = None if _is_strain(record) else 1.0
        return _out_of_order(np.asarray(curve[record], dtype=float), sign, describe(record), _is_strain(record))
    return None


def _out_of_order(x: np.ndarray, sign: float | None, name: str, percent: bool) -> str | None:
    """A fall of ``x`` (along ``sign``; None: the sign of its largest magnitude) below its running
    maximum by more than JITTER_STEPS sampling steps (median nonzero step), or None."""
    if sign is None:
        from ..features import loading_sign
        sign = loading_sign(x)
    s = sign * x
    steps = np.abs(np.diff(s))
    steps = steps[steps > 0]
    if steps.size == 0:
        return None
    step = float(np.median(steps))
    run = np.maximum.accumulate(s)
    fall = run - s
    k = int(np.argmax(fall))
    if fall[k] <= JITTER_STEPS * step:
        return None
    f = 100.0 if percent else 1.0
    u = " %" if percent else ""
    j = int(np.argmax(s[:k + 1]))
    return (f"{name} falls back from {f * sign * run[k]:.4g}{u} (data row {j + 1}) to {f * x[k]:.4g}{u} (data row "
            f"{k + 1}), {fall[k] / step:.0f} sampling steps ({f * step:.3g}{u} each) against the loading: rows out "
            f"of order (swapped or pasted)? sort them in the order they were measured, or set {OVERRIDE} to read "
            "it anyway")
