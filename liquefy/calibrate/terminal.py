"""What ``liquefy compare`` prints: a screenful (at most ~20 lines), in the user's units.

The report (report.md, summary.json) keeps every residual in SI under its key ('test/q@2.5%'); the
terminal shows the tests, the worst features, one chi-square per line with what it measures, the
verdict and where the report is. A curve point's key names its abscissa (``q@2.5%``: the deviator
at 2.5 % axial strain; ``p_ratio@N=3``: the lowest p/p0 up to 3 cycles; ``volumetric_strain@p=200kPa``: the
kind adapter writes it), and values are shown in the unit of the user's file (``TestSpec.units``:
kPa and % for the KFS files).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

from .likelihood import verdict_of

__all__ = ["WORST", "shown", "compare_lines"]

#: features listed by the terminal (the largest |z|); every one is in report.md
WORST = 8
#: the curve column whose unit a feature is shown in (features not listed are unit-free or degrees)
_QUANTITY = {"q_peak": "q", "E50": "q", "q_pt": "q", "q_peak_pre_pt": "q", "p_pt": "p",
             "eps_a_peak": "axial_strain", "eps_a_pt": "axial_strain", "eps_v_max": "volumetric_strain",
             "strain_amplitude_after": "shear_strain"}
def _unit_of(units: Mapping[str, str], column: str) -> tuple[str, float]:
    """(unit label, factor SI -> that unit) of a column in the user's file."""
    u = units.get(column, "")
    if u == "%":
        return "%", 100.0
    if u == "kPa":
        return "kPa", 1e-3
    if u == "Pa":
        return "Pa", 1.0
    return "", 1.0


def _g(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}" if math.isfinite(x) else str(x)


def shown(feature: str, value: float, units: Mapping[str, str]) -> str:
    """A feature's value in the unit of the user's file ('372.6 kPa', '4.12 %', '38.2 deg')."""
    col = feature.split("@", 1)[0]
    if col.endswith("_deg"):
        return f"{_g(value)} deg"
    unit, f = _unit_of(units, _QUANTITY.get(col, col))
    if unit == "Pa":   # a file in Pa: exponents in steps of 3 (202.6e3 Pa), as liquefy run echoes bare numbers
        from liquefy.units import engineering
        return f"{engineering(value)} Pa"
    return f"{_g(value * f)}{' ' + unit if unit else ''}"


def _conditions(t) -> str:
    """A test's stresses (as ``liquefy run`` echoes them: 100 kPa) and density, e.g. 'sigma3 100 kPa, e0 0.7'."""
    from liquefy.units import format_quantity
    c = t.conditions
    parts = [f"{k} {format_quantity(c[k], 'Pa')}" for k in ("sigma3", "p0", "q_amp")
             if isinstance(c.get(k), (int, float))]
    parts += [f"{k} {_g(c[k], 3)}" for k in ("e0", "ID0") if isinstance(c.get(k), (int, float))]
    return ", ".join(parts)


def _ranges(tests) -> str:
    """'; sigma3 100-300 kPa' over the tests' stresses (each key the tests give)."""
    out = ""
    for k in ("sigma3", "p0"):
        v = [float(t.conditions[k]) / 1e3 for t in tests if isinstance(t.conditions.get(k), (int, float))]
        if v:
            out += f"; {k} {_g(min(v))}" + (f"-{_g(max(v))}" if max(v) > min(v) else "") + " kPa"
    return out


def _table(rows: Sequence[Sequence[str]]) -> list[str]:
    w = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  " + "  ".join(c.rjust(w[i]) if i >= 2 else c.ljust(w[i]) for i, c in enumerate(r)).rstrip()
            for r in rows]


def compare_lines(*, title: str, tests: Sequence, rows: Sequence[Mapping],
                  validation_rows: Sequence[Mapping], adequacy: Mapping, error_total: float,
                  validation_error: float | None, n_seeds: int, dem_runs: int, out: Path,
                  n_notes: int = 0, worst: int = WORST) -> list[str]:
    """The lines ``liquefy compare`` ends with (at most ~20): tests, the ``worst`` features by |z|,
    the chi-squares, the verdict, the report.

    tests: the TestSpecs compared; rows / validation_rows:
    `liquefy.calibrate.report.error_rows` of the calibration / validation keys; adequacy: the dict of
    `liquefy.calibrate.noise.adequacy` (chi2, dof, p_value, adequate, test); error_total /
    validation_error: sums of z^2; out: the output folder.
    """
    by_name = {t.name: t for t in tests}
    cached = len(tests) * n_seeds - dem_runs
    lines = [f"compare: {title}: {len(tests)} tests x {n_seeds} seed(s), {dem_runs} DEM runs"
             + (f" ({cached} more from the cache)" if cached > 0 else "")]
    for role in ("calibration", "validation"):
        ts = [t for t in tests if t.role == role]
        if not ts:
            continue
        if len(ts) <= 3:
            text = "; ".join(f"{t.name} ({_conditions(t)})" if _conditions(t) else t.name for t in ts)
        else:
            names = [t.name for t in ts]
            text = f"{len(ts)} tests: " + ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
            text += _ranges(ts)
        lines.append(f"  {role}: {text}")
    everything = [(r, "") for r in rows] + [(r, "validation") for r in validation_rows]
    everything.sort(key=lambda rr: -abs(rr[0]["z"]))
    if everything:
        lines.append(f"worst {min(worst, len(everything))} of {len(everything)} features, z = (model - measured) "
                     "/ noise (|z| <= 2 is within the noise):")
        table = [("test", "feature", "measured", "model", "z")]
        for r, role in everything[:worst]:
            t = by_name.get(r["test"])
            units = dict(t.units) if t is not None else {}
            table.append((r["test"] + (" (val.)" if role else ""), r["feature"], shown(r["feature"], r["measured"], units),
                          shown(r["feature"], r["model"], units), f"{r['z']:+.1f}"))
        lines += _table(table)
    lines.append(f"chi2 = {_g(error_total)}: sum of z^2 over the {len(rows)} calibration features (error_total; "
                 "noise: the model's seed scatter)")
    if validation_error is not None:
        lines.append(f"chi2 = {_g(validation_error)}: sum of z^2 over the {len(validation_rows)} validation features "
                     "(never fitted: the prediction error)")
    ok = bool(adequacy.get("adequate"))
    words = verdict_of(adequacy)
    if words in ("adequate", "inadequate"):
        words = (f"the model is {'consistent' if ok else 'not consistent'} with the noise on the calibration tests "
                 f"(p = {_g(adequacy.get('p_value', math.nan), 3)}, {adequacy.get('test', 'chi2')} test on "
                 f"{adequacy.get('dof')} dof)" + ("" if ok else "; liquefy diagnose names the effect that is missing"))
    lines.append(f"verdict: {words}")     # a pass that could not have seen a gross error says so instead
    lines.append(f"report: {Path(out) / 'report.md'} (every feature, overlays and figures)"
                 + (f"; {n_notes} note(s) there" if n_notes else ""))
    return lines
