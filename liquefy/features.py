"""Characteristic values (features) of laboratory and DEM curves, and how far two curves differ.

Every function takes plain 1-D arrays in SI units, so measured and simulated curves are treated
alike whatever produced them. Conventions of the project: compression positive; volumetric
strain eps_v > 0 is contraction, < 0 dilation; triaxial p = (s1 + 2 s3)/3, q = s1 - s3; 2D
p = (s1 + s2)/2, q = s1 - s2, shear strain gamma = e1 - e2. Strains are fractions [-].

Drained triaxial compression (one curve: eps_a, q, eps_v and p or sigma3):

* :func:`drained_features`: E50, q_peak and the axial strain at it, phi_peak, the maximum
  dilatancy rate, the maximum contraction, phi_end;
* :func:`dilatancy_rate`, :func:`running_mean`, :func:`phi_from_eta`: the pieces;
* :func:`curve_nrmse`, :func:`compare_drained`, :func:`error_table`: a model curve against a
  measured one, and the markdown table of the errors.

Undrained (constant-volume) triaxial compression or extension (eps_a, q, p'):

* :func:`undrained_features`: the phase transformation (the minimum of p', where the response
  turns from contractive to dilative), the peak q before it, and the state at the end;
* :func:`stress_path_nrmse`, :func:`compare_undrained`, :func:`undrained_error_table`.

Cyclic tests (cycle, p, q, shear strain):

* :func:`cycles_to_liquefaction`, :func:`pore_pressure_ratio_per_cycle`,
  :func:`strain_amplitude_after_liquefaction`, all three in :func:`cyclic_features`.

Defaults (the Fig. 4 brief of issue 3): peaks of q and q/p after a 0.5 % moving average in axial
strain; the dilatancy rate as a least-squares slope over a 1 % window; the end friction angle
from the mean q/p over the last 1 %; sin(phi) = 3 eta / (6 + eta); the model curve interpolated
onto the measured strains over the common range, the RMSE divided by the measured range there.
Points are sorted by axial strain first (lab files step backwards now and then).
"""

from __future__ import annotations

import math
import warnings
from typing import Mapping

import numpy as np

__all__ = [
    "phi_from_eta", "running_mean", "dilatancy_rate", "drained_features", "curve_nrmse",
    "compare_drained", "error_table", "cycles_to_liquefaction", "pore_pressure_ratio_per_cycle",
    "strain_amplitude_after_liquefaction", "cyclic_features", "DRAINED_COMPARED",
    "loading_sign", "undrained_features", "stress_path_nrmse", "compare_undrained", "undrained_error_table",
    "UNDRAINED_COMPARED", "STATIC_LIQUEFACTION", "statically_liquefied", "resample", "curve_grid", "curve_points",
]


# --- argument checks -----------------------------------------------------------------------
def _curve_array(x, name, min_points=3):
    """x as a finite 1-D float array with at least ``min_points`` entries, else ValueError."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of numbers, got {type(x).__name__}") from None
    if a.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {a.shape}")
    if a.size < min_points:
        raise ValueError(f"{name} needs at least {min_points} points, got {a.size}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise ValueError(f"{name} has {int(bad.sum())} NaN/inf values (first at index "
                         f"{int(np.flatnonzero(bad)[0])})")
    return a


def _same_length(**arrays):
    sizes = {k: v.size for k, v in arrays.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError("arrays must have equal lengths, got "
                         + ", ".join(f"{k}: {n}" for k, n in sizes.items()))


def _curve_pair(x, y, x_name, y_name, min_points=3):
    """The curve y(x) as two checked 1-D float arrays of equal length (ValueError naming them)."""
    xa = _curve_array(x, x_name, min_points)
    ya = _curve_array(y, y_name, min_points)
    _same_length(**{x_name: xa, y_name: ya})
    return xa, ya


def _number(value, name):
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None


def _positive(value, name, allow_zero=False):
    v = _number(value, name)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rng = "[0, inf)" if allow_zero else "(0, inf)"
        raise ValueError(f"{name} must be finite and in {rng}, got {value!r}")
    return v


def _ratio(value, name):
    v = _number(value, name)
    if not 0 < v < 1:
        raise ValueError(f"{name} must lie in (0, 1), got {value!r}")
    return v


# --- small pieces ------------------------------------------------------------------------------
def phi_from_eta(eta):
    """Mobilised friction angle [deg] in triaxial compression from eta = q / p [-].

    sin(phi) = 3 eta / (6 + eta), identical to sin(phi) = (s1 - s3) / (s1 + s3) with
    s1 = p + 2q/3, s3 = p - q/3. Defined for 0 <= eta < 3 (negative eta gives a negative
    angle; NaN where |sin(phi)| > 1). Scalar in, float out; array in, array out.
    """
    eta = np.asarray(eta, dtype=float)
    s = 3.0 * eta / (6.0 + eta)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.degrees(np.arcsin(np.where(np.abs(s) <= 1.0, s, np.nan)))
    return float(out) if out.ndim == 0 else out


def running_mean(x, y, width: float):
    """Centred moving average of y over |x - x_i| <= width/2, at every x_i; shapes (N,).

    x must be sorted (e.g. axial strain [-]); width in the unit of x, >= 0; 0 returns y
    unchanged. Used to take peaks of noisy DEM curves.
    """
    x, y = _curve_pair(x, y, "x", "y", 1)
    w = _positive(width, "width", allow_zero=True)
    if np.any(np.diff(x) < 0):
        raise ValueError("x must be sorted in increasing order")
    if w == 0:
        return y.copy()
    c = np.concatenate(([0.0], np.cumsum(y - y.mean())))
    # a hair wider than w/2 on both sides, so that rounding cannot drop a point at exactly
    # x_i +- w/2 on one side only (that would shift the mean of a uniformly sampled line)
    h = 0.5 * w * (1.0 + 1e-9)
    i0 = np.searchsorted(x, x - h, side="left")
    i1 = np.searchsorted(x, x + h, side="right")
    return (c[i1] - c[i0]) / (i1 - i0) + y.mean()


def _sorted(eps_a, *ys):
    o = np.argsort(eps_a, kind="stable")
    return (eps_a[o],) + tuple(y[o] for y in ys)


def _dedupe(x, *ys):
    """Average ys over equal x (np.interp needs increasing abscissae)."""
    ux, inv = np.unique(x, return_inverse=True)
    if ux.size == x.size:
        return (x,) + ys
    cnt = np.bincount(inv)
    return (ux,) + tuple(np.bincount(inv, weights=y) / cnt for y in ys)


def dilatancy_rate(eps_a, eps_v, window: float = 0.01, step: float | None = None):
    """Smoothed dilatancy rate d eps_v / d eps_a [-] (negative = dilation).

    eps_a : (N,) axial strain [-]; eps_v : (N,) volumetric strain [-], contraction > 0.
    At centres spaced ``step`` (default window / 10) from min(eps_a) + window/2 to
    max(eps_a) - window/2, the slope of a least-squares straight line through all points
    with |eps_a - centre| <= window/2: the first-derivative Savitzky-Golay filter of order 1,
    on the raw, possibly uneven and noisy samples. window, step: axial strain [-], > 0.

    Returns centres (K,) [-] and rates (K,) [-]; NaN where a window holds fewer than 3 points.
    Raises ValueError when the window is wider than the strain range of the curve.
    """
    w = _positive(window, "window")
    h = w / 10.0 if step is None else _positive(step, "step")
    x, y = _curve_pair(eps_a, eps_v, "eps_a", "eps_v")
    x, y = _sorted(x, y)
    lo, hi = x[0] + 0.5 * w, x[-1] - 0.5 * w
    if hi < lo:
        raise ValueError(f"window={window!r} is wider than the axial strain range "
                         f"[{x[0]:.4g}, {x[-1]:.4g}] of the curve")
    centres = np.arange(lo, hi + 0.5 * h, h)
    i0 = np.searchsorted(x, centres - 0.5 * w, side="left")
    i1 = np.searchsorted(x, centres + 0.5 * w, side="right")
    rates = np.full(centres.shape, np.nan)
    for j, (a, b) in enumerate(zip(i0, i1)):
        if b - a < 3:
            continue
        xs = x[a:b] - centres[j]
        ys = y[a:b]
        xm = xs.mean()
        sxx = np.sum((xs - xm) ** 2)
        if sxx > 0:
            rates[j] = np.sum((xs - xm) * (ys - ys.mean())) / sxx
    return centres, rates


# --- drained triaxial features -------------------------------------------------------------------
def _drained_arrays(eps_a, q, eps_v, p, sigma3):
    """(eps_a, q, eps_v, p), checked, finite, equal length, sorted by eps_a."""
    ea = _curve_array(eps_a, "eps_a")
    q = _curve_array(q, "q")
    ev = _curve_array(eps_v, "eps_v")
    _same_length(eps_a=ea, q=q, eps_v=ev)
    if (p is None) == (sigma3 is None):
        raise ValueError("give exactly one of p (mean effective stress [Pa]) or sigma3 "
                         "(radial effective stress [Pa]; p = sigma3 + q/3)")
    if p is not None:
        pp = _curve_array(p, "p")
        _same_length(eps_a=ea, p=pp)
    else:
        s3 = np.asarray(sigma3, dtype=float)
        s3 = (np.full(q.shape, float(s3)) if s3.ndim == 0
              else _curve_array(s3, "sigma3"))
        if not np.all(np.isfinite(s3)):
            raise ValueError(f"sigma3 must be finite, got {sigma3!r}")
        _same_length(eps_a=ea, sigma3=s3)
        pp = s3 + q / 3.0
    if np.any(pp <= 0):
        raise ValueError(f"p must be > 0 [Pa] for the friction angle; min is {pp.min():.4g}")
    return _sorted(ea, q, ev, pp)


def drained_features(eps_a, q, eps_v, p=None, *, sigma3=None, window: float = 0.01,
                     end: float | None = None, smooth: float = 0.005) -> dict:
    """Characteristic values of one drained triaxial compression curve.

    Parameters
    ----------
    eps_a : (N,) axial strain [-]
    q : (N,) deviator stress s1 - s3 [Pa]
    eps_v : (N,) volumetric strain [-], contraction > 0
    p : (N,) mean effective stress [Pa]; or ``sigma3`` : radial effective stress [Pa], a
        scalar or (N,), giving p = sigma3 + q/3. Exactly one of the two.
    window : axial strain [-] of the dilatancy-rate fit and of the end-of-test average.
    end : axial strain [-] where the test is taken to end (default: its last point).
    smooth : axial strain [-] of the centred moving average of q and eta before their maxima
        are taken (default 0.5 %; 0 takes the raw maxima). The maximum of a noisy signal is
        biased upwards (3 % noise on q raises the raw peak by ~10 % for a 50 000-point
        history); smooth lab curves move by < 0.1 % with the default.

    Returns
    -------
    dict of floats:
      E50 [Pa] : secant stiffness to half the peak, 0.5 q_peak / (eps_a where the smoothed q
          first reaches 0.5 q_peak, interpolated, counted from the first point), NaN if the
          curve starts above half its peak;
      q_peak [Pa], eps_a_peak [-] : maximum of the smoothed q and its axial strain;
      eta_peak [-], phi_peak_deg [deg] : maximum of the smoothed q/p, its friction angle;
      dilatancy_max [-], eps_a_dilatancy_max [-] : the most dilative (smallest) d eps_v/d eps_a
          and where (NaN if the strain range is shorter than ``window``);
      eps_v_max [-], eps_a_eps_v_max [-] : the maximum contraction (largest eps_v) and where;
      eta_end [-], phi_end_deg [deg], eps_a_end [-] : mean q/p over eps_a in
          [end - window, end] (interpolated at ``end`` if no point lies there).
    """
    w = _positive(window, "window")
    sm = _positive(smooth, "smooth", allow_zero=True)
    ea, q, ev, p = _drained_arrays(eps_a, q, eps_v, p, sigma3)
    eta = q / p
    qs = running_mean(ea, q, sm)
    etas = running_mean(ea, eta, sm)
    i = int(np.argmax(qs))
    k = int(np.argmax(etas))
    q_peak = float(qs[i])
    half = 0.5 * q_peak
    rising = np.flatnonzero(qs[: i + 1] >= half)
    if q_peak > 0 and rising.size and rising[0] > 0:
        j = int(rising[0])
        e50 = np.interp(half, [qs[j - 1], qs[j]], [ea[j - 1], ea[j]]) - ea[0]
        E50 = half / e50 if e50 > 0 else float("nan")
    else:
        E50 = float("nan")
    try:
        c, r = dilatancy_rate(ea, ev, w)
        jd = int(np.nanargmin(r)) if np.isfinite(r).any() else None
    except ValueError:
        c, r, jd = None, None, None
    m = int(np.argmax(ev))
    e_end = float(ea[-1]) if end is None else _number(end, "end")
    if not math.isfinite(e_end):
        raise ValueError(f"end must be a finite axial strain, got {end!r}")
    tol = 1e-9 * w                      # rounding must not drop a point at either end
    sel = (ea >= e_end - w - tol) & (ea <= e_end + tol)
    eta_end = float(eta[sel].mean()) if sel.any() else float(np.interp(e_end, *_dedupe(ea, eta)))
    return {
        "E50": float(E50),
        "q_peak": q_peak,
        "eps_a_peak": float(ea[i]),
        "eta_peak": float(etas[k]),
        "phi_peak_deg": phi_from_eta(etas[k]),
        "dilatancy_max": float(r[jd]) if jd is not None else float("nan"),
        "eps_a_dilatancy_max": float(c[jd]) if jd is not None else float("nan"),
        "eps_v_max": float(ev[m]),
        "eps_a_eps_v_max": float(ea[m]),
        "eta_end": eta_end,
        "phi_end_deg": phi_from_eta(eta_end),
        "eps_a_end": e_end,
    }


def curve_nrmse(x_model, y_model, x_meas, y_meas) -> dict:
    """Normalised RMSE of a model curve y(x) against a measured one, on the measured points.

    x_* : (N,) / (M,) abscissae (e.g. axial strain [-]); y_* : the ordinates, any unit (the
    same for both). The model is interpolated linearly onto the measured x inside the common
    x range; the RMS of (model - measured) there is divided by the range (max - min) of the
    measured y over the same points.

    Returns dict: nrmse [-] (NaN if the measured y is constant there), x_range (lo, hi),
    n_compared (measured points in the common range).
    """
    xm, ym = _curve_pair(x_model, y_model, "x_model", "y_model", 2)
    xl, yl = _curve_pair(x_meas, y_meas, "x_meas", "y_meas", 2)
    xm, ym = _sorted(xm, ym)
    xl, yl = _sorted(xl, yl)
    lo, hi = max(xm[0], xl[0]), min(xm[-1], xl[-1])
    if not hi > lo:
        raise ValueError(f"no common axial strain range: model [{xm[0]:.4g}, {xm[-1]:.4g}], "
                         f"measured [{xl[0]:.4g}, {xl[-1]:.4g}]")
    sel = (xl >= lo) & (xl <= hi)
    if sel.sum() < 2:
        raise ValueError(f"fewer than 2 measured points in the common axial strain range "
                         f"[{lo:.4g}, {hi:.4g}]")
    d = np.interp(xl[sel], *_dedupe(xm, ym)) - yl[sel]
    span = float(yl[sel].max() - yl[sel].min())
    return {"nrmse": float(np.sqrt(np.mean(d ** 2)) / span) if span > 0 else float("nan"),
            "x_range": (float(lo), float(hi)), "n_compared": int(sel.sum())}


#: features that :func:`compare_drained` reports as model, measured and error
DRAINED_COMPARED = ("E50", "q_peak", "eps_a_peak", "phi_peak_deg", "dilatancy_max",
                    "eps_v_max", "phi_end_deg")


def _field(obj, *names):
    """The first of ``names`` that ``obj`` (a mapping, a structured array or an object with
    attributes) has, else None."""
    for n in names:
        if isinstance(obj, Mapping):
            if n in obj:
                return obj[n]
        elif isinstance(obj, np.ndarray) and obj.dtype.names:
            if n in obj.dtype.names:
                return obj[n]
        elif hasattr(obj, n):
            return getattr(obj, n)
    return None


def _sim_lab_error(out: dict, sim: dict, lab: dict, keys) -> dict:
    """Add '<key>_sim', '<key>_lab' and '<key>_error' (= sim - lab) of every key to ``out``."""
    for k in keys:
        out[f"{k}_sim"] = sim[k]
        out[f"{k}_lab"] = lab[k]
        out[f"{k}_error"] = sim[k] - lab[k]
    return out


def _curve_of(obj, label):
    """(eps_a, q, eps_v, p or None, sigma3 or None) of a curve given in one of the accepted forms."""
    if isinstance(obj, tuple):
        if len(obj) != 4:
            raise ValueError(f"{label}: a tuple must be (eps_a, q, eps_v, p), got {len(obj)} items")
        return obj[0], obj[1], obj[2], obj[3], None

    def get(*names):
        return _field(obj, *names)

    ea, q, ev = get("eps_a", "eps1"), get("q"), get("eps_v", "epsv")
    for name, v in (("eps_a (or eps1)", ea), ("q", q), ("eps_v (or epsv)", ev)):
        if v is None:
            raise ValueError(f"{label}: needs the field {name}")
    p = get("p")
    s3 = None if p is not None else get("sigma3")
    if p is None and s3 is None:
        raise ValueError(f"{label}: needs 'p' or 'sigma3' for the friction angle")
    return ea, q, ev, p, s3


def compare_drained(model, measured, *, window: float = 0.01, smooth: float = 0.005) -> dict:
    """Score a model (DEM) drained triaxial curve against a measured one.

    Parameters
    ----------
    model, measured : curve
        The arrays eps_a [-], q [Pa], eps_v [-, contraction > 0] and p [Pa] (or sigma3 [Pa],
        scalar or array), given as a tuple ``(eps_a, q, eps_v, p)``, a mapping, a structured
        array or any object with those attributes (``eps1``/``epsv`` are accepted too, so a
        ``src3d.kfs.DrainedTest`` and a ``src3d.triaxial.TriaxialResult`` work as they are).
    window, smooth : axial strains [-], as in :func:`drained_features`.

    Returns
    -------
    dict with
      eps_a_range (lo, hi) : the common axial strain range [-]; n_compared : measured points in it;
      nrmse_q, nrmse_eps_v : :func:`curve_nrmse` of q(eps_a) and eps_v(eps_a) [-];
      for each of :data:`DRAINED_COMPARED`: '<name>_sim' (model), '<name>_lab' (measured) and
      '<name>_error' (= model - measured), in the feature's unit;
      q_peak_rel_error [-] = q_peak_error / q_peak_lab;
      sim_peak_at_end : True if the model's q maximum lies in its last ``window`` of strain.
    Peaks, E50, the dilatancy rate and the contraction are taken on each whole curve; the
    end-of-test friction angle is the mean eta over the last ``window`` of the *common* range,
    so a simulation that stops early is compared with the measurement at the same strain.
    """
    ea_s, q_s, ev_s, p_s = _drained_arrays(*_curve_of(model, "model"))
    ea_l, q_l, ev_l, p_l = _drained_arrays(*_curve_of(measured, "measured"))
    if q_l.max() > 0 and q_s.max() > 0:
        ratio = q_s.max() / q_l.max()
        if ratio > 30 or ratio < 1 / 30:
            warnings.warn(f"peak q of model and measurement differ by a factor {ratio:.3g}: "
                          "both must be in Pa", stacklevel=2)
    nq = curve_nrmse(ea_s, q_s, ea_l, q_l)
    nv = curve_nrmse(ea_s, ev_s, ea_l, ev_l)
    hi = nq["x_range"][1]
    out = {"eps_a_range": nq["x_range"], "n_compared": nq["n_compared"],
           "nrmse_q": nq["nrmse"], "nrmse_eps_v": nv["nrmse"]}
    fs = drained_features(ea_s, q_s, ev_s, p_s, window=window, end=hi, smooth=smooth)
    fl = drained_features(ea_l, q_l, ev_l, p_l, window=window, end=hi, smooth=smooth)
    _sim_lab_error(out, fs, fl, DRAINED_COMPARED)
    out["q_peak_rel_error"] = (out["q_peak_error"] / fl["q_peak"] if fl["q_peak"] != 0
                               else float("nan"))
    out["sim_peak_at_end"] = bool(fs["eps_a_peak"] >= ea_s[-1] - window)
    return out


_ROWS = (
    # key, label, unit, factor
    ("E50", "secant stiffness E50", "MPa", 1e-6),
    ("q_peak", "peak q", "kPa", 1e-3),
    ("phi_peak_deg", "peak friction angle", "deg", 1.0),
    ("eps_a_peak", "axial strain at peak", "%", 100.0),
    ("dilatancy_max", "max dilatancy rate d eps_v/d eps_a", "-", 1.0),
    ("eps_v_max", "max contraction eps_v", "%", 100.0),
    ("phi_end_deg", "end-of-test friction angle", "deg", 1.0),
)


def error_table(metrics, digits: int = 3) -> str:
    """Markdown table of :func:`compare_drained` results.

    metrics : one result dict, or a mapping test name -> result dict. Rows per test: NRMSE of
    q(eps_a) and eps_v(eps_a), then DEM, lab and DEM - lab for E50 [MPa], peak q [kPa], peak
    friction angle [deg], axial strain at peak [%], max dilatancy rate [-], max contraction
    [%] and end-of-test friction angle [deg]. digits : significant digits, >= 1.
    """
    def head(name, r):
        lo, hi = r["eps_a_range"]
        return [(f"NRMSE q(eps_a), eps_a {100 * lo:.3g}-{100 * hi:.3g} %", r["nrmse_q"]),
                ("NRMSE eps_v(eps_a)", r["nrmse_eps_v"])]

    def tail(name, r):
        return [f"| {name} | note: DEM q still at its maximum at the end of the run |  |  |  |  |"] \
            if r.get("sim_peak_at_end") else []

    return _markdown_table(metrics, digits, "compare_drained", ("eps_a_range", "nrmse_q", "nrmse_eps_v"),
                           head, _ROWS, tail)


def _markdown_table(metrics, digits: int, producer: str, required: tuple, head, rows, tail=None) -> str:
    """The markdown table of :func:`error_table` and :func:`undrained_error_table`: per test the
    rows ``head(name, result)`` gives ((label, NRMSE) pairs), then DEM, lab and DEM - lab of every
    feature of ``rows`` ((key, label, unit, factor)) the result has, then ``tail(name, result)``."""
    if isinstance(metrics, Mapping) and required[-1] in metrics:
        metrics = {"": metrics}
    if not isinstance(metrics, Mapping) or not metrics:
        raise ValueError(f"metrics must be a {producer} result or a non-empty mapping name -> result")
    if int(digits) < 1:
        raise ValueError(f"digits must be >= 1, got {digits!r}")

    def fmt(v):
        return "nan" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}g}"

    lines = ["| test | quantity | unit | DEM | lab | DEM - lab |", "|---|---|---|---|---|---|"]
    for name, r in metrics.items():
        missing = [k for k in required if k not in r]
        if missing:
            raise ValueError(f"metrics[{name!r}] is not a {producer} result: no {missing}")
        lines += [f"| {name} | {label} | - |  |  | {fmt(v)} |" for label, v in head(name, r)]
        for key, label, unit, f in rows:
            if key + "_sim" in r:
                lines.append(f"| {name} | {label} | {unit} | {fmt(r[key + '_sim'] * f)} | "
                             f"{fmt(r[key + '_lab'] * f)} | {fmt(r[key + '_error'] * f)} |")
        lines += tail(name, r) if tail is not None else []
    return "\n".join(lines) + "\n"


# --- undrained (constant-volume) triaxial features ----------------------------------------------
def loading_sign(eps_a) -> float:
    """+1 for a compression test, -1 for an extension test: the sign of the axial strain [-] of
    largest magnitude (a lab file may start a little on the other side of zero)."""
    e = _curve_array(eps_a, "eps_a", 1)
    return 1.0 if e.max() >= -e.min() else -1.0


def _undrained_arrays(eps_a, q, p, sign=None):
    """(s, eps_a, q, p, sign): checked, equal length, sorted by s = sign * eps_a (the strain in the
    loading direction, >= 0 but for lab offsets)."""
    ea = _curve_array(eps_a, "eps_a")
    q = _curve_array(q, "q")
    pp = _curve_array(p, "p")
    _same_length(eps_a=ea, q=q, p=pp)
    sg = loading_sign(ea) if sign is None else float(sign)
    if sg not in (1.0, -1.0):
        raise ValueError(f"sign must be +1 (compression) or -1 (extension), got {sign!r}")
    s, ea, q, pp = _sorted(sg * ea, ea, q, pp)
    return s, ea, q, pp, sg


def _end_value(x, y, end, width):
    """y at x = end from a least-squares line through the points in [end - width, end] (unbiased for
    a curve that still rises at its end, where a one-sided moving average lags); interpolated when
    fewer than 3 points lie there."""
    sel = (x >= end - width * (1 + 1e-9)) & (x <= end + 1e-12)
    if sel.sum() < 3 or np.ptp(x[sel]) == 0:
        return float(np.interp(end, *_dedupe(x, y)))
    a, b = np.polyfit(x[sel] - end, y[sel], 1)
    return float(b)


#: static liquefaction of an undrained test: q at the end below this fraction of the peak q before the
#: phase transformation, and p' at the end below this fraction of p0 (a rule fixed before any comparison
#: with KFS, the same for a lab curve and a DEM curve)
STATIC_LIQUEFACTION = 0.1


def statically_liquefied(q_end: float, q_peak_pre_pt: float, p_end: float, p0: float) -> bool:
    """:data:`STATIC_LIQUEFACTION` of the features of one undrained curve (:func:`undrained_features`; [Pa])."""
    return bool(abs(q_end) < STATIC_LIQUEFACTION * abs(q_peak_pre_pt) and p_end < STATIC_LIQUEFACTION * p0)


def undrained_features(eps_a, q, p, *, sign: float | None = None, smooth: float = 0.002,
                       end: float | None = None, window: float = 0.0025) -> dict:
    """Characteristic values of one undrained (constant-volume) triaxial curve.

    Parameters
    ----------
    eps_a : (N,) axial strain [-] (compression positive, < 0 in extension)
    q : (N,) deviator stress s_a - s_r [Pa] (< 0 in extension)
    p : (N,) mean effective stress p' [Pa]
    sign : +1 compression, -1 extension (default :func:`loading_sign`); the features are taken
        along s = sign * eps_a.
    smooth : strain [-] of the centred moving average of p' and q before the minimum and the
        peak are taken (default 0.2 %; the phase transformation of dense KFS lies at ~0.4 %).
    end : |axial strain| [-] where the test is taken to end (default: its last point).
    window : strain [-] of the straight-line fit that gives the end values.

    Returns
    -------
    dict of floats (signed eps_a and q, as the curve):
      p0 [Pa] : p' of the first point;
      p_pt [Pa], q_pt [Pa], eps_a_pt [-] : the phase transformation, the minimum of the smoothed p'
          (the turn from contractive to dilative; Ishihara, Tatsuoka & Yasuda 1975): at the first
          point for a sample that dilates from the start, at the end for one that liquefies;
      u_max [Pa] = p0 - p_pt : the largest excess pore pressure;
      q_peak_pre_pt [Pa], eps_a_peak_pre_pt [-] : the largest |q| (smoothed) up to the phase
          transformation (the peak of a contractive, softening sample);
      phi_pt_deg [deg] : mobilised friction angle at the phase transformation, |asin(3 eta/(6 + eta))|
          with eta = q/p' (compression), and the same with the roles of s_a and s_r exchanged in
          extension, which is |3 eta / (6 + eta)| too;
      q_end [Pa], p_end [Pa], phi_end_deg [deg], eps_a_end [-] : at ``end`` (straight-line fit over
          the last ``window``).
    """
    sm = _positive(smooth, "smooth", allow_zero=True)
    w = _positive(window, "window")
    s, ea, q, pp, sg = _undrained_arrays(eps_a, q, p, sign)
    if end is not None:
        e_end = _positive(end, "end", allow_zero=True)
        keep = s <= e_end + 1e-12
        if keep.sum() < 3:
            raise ValueError(f"end = {end!r} leaves fewer than 3 points of the curve")
        s, ea, q, pp = s[keep], ea[keep], q[keep], pp[keep]
    else:
        e_end = float(s[-1])
    ps = running_mean(s, pp, sm)
    qs = running_mean(s, sg * q, sm)
    i = int(np.argmin(ps))
    j = int(np.argmax(qs[: i + 1]))
    p0 = float(pp[0])
    q_end = sg * _end_value(s, sg * q, e_end, w)
    p_end = _end_value(s, pp, e_end, w)

    def phi(qq, pv):
        return abs(phi_from_eta(qq / pv)) if pv > 0 else float("nan")

    return {
        "p0": p0,
        "p_pt": float(ps[i]), "q_pt": float(sg * qs[i]), "eps_a_pt": float(ea[i]),
        "u_max": p0 - float(ps[i]),
        "q_peak_pre_pt": float(sg * qs[j]), "eps_a_peak_pre_pt": float(ea[j]),
        "phi_pt_deg": phi(sg * qs[i], ps[i]),
        "q_end": float(q_end), "p_end": float(p_end), "phi_end_deg": phi(q_end, p_end),
        "eps_a_end": float(sg * e_end),
    }


def _distance_to_polyline(px, py, lx, ly) -> np.ndarray:
    """(M,) shortest distance of each point (px, py) to the polyline through (lx, ly) (K >= 2 points)."""
    a = np.stack([lx[:-1], ly[:-1]], axis=1)             # (K-1, 2) segment starts
    d = np.stack([lx[1:], ly[1:]], axis=1) - a           # (K-1, 2) segment vectors
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    out = np.empty(px.size)
    for lo in range(0, px.size, 2048):                   # chunks keep the (M, K) arrays small
        x = np.stack([px[lo:lo + 2048], py[lo:lo + 2048]], axis=1)[:, None, :] - a[None]
        t = np.clip(np.einsum("mkj,kj->mk", x, d) / dd, 0.0, 1.0)
        r = x - t[..., None] * d[None]
        out[lo:lo + 2048] = np.sqrt(np.einsum("mkj,mkj->mk", r, r).min(axis=1))
    return out


def stress_path_nrmse(p_model, q_model, p_meas, q_meas) -> dict:
    """How far a model's effective stress path lies from a measured one, whatever the strains.

    p_*, q_* : the paths, (K,) and (M,) [Pa], each in the order it was travelled. The distance of
    every measured point to the model path (the polyline through its points) and of every model
    point to the measured path are taken; nrmse = sqrt((mean of the first squared + mean of the
    second squared) / 2), divided by the diagonal of the measured path's bounding box,
    sqrt(range(p')^2 + range(q)^2) (0.1: a typical miss of a tenth of the path's size). Both
    directions count, so a model path that runs on along the right line far beyond the measured
    one is a miss too. The path can turn back on itself (p' falls, then rises), so it is compared
    as a curve in the p'-q plane, not as a function.

    Returns dict: nrmse [-]; meas_to_model, model_to_meas [-]: the RMS of each direction on the
    same scale; n_compared (measured points).
    """
    pm, qm = _curve_pair(p_model, q_model, "p_model", "q_model", 2)
    pl, ql = _curve_pair(p_meas, q_meas, "p_meas", "q_meas", 2)
    size = math.hypot(float(np.ptp(pl)), float(np.ptp(ql)))
    if size <= 0:
        nan = float("nan")
        return {"nrmse": nan, "meas_to_model": nan, "model_to_meas": nan, "n_compared": int(pl.size)}
    a = float(np.mean(_distance_to_polyline(pl, ql, pm, qm) ** 2))
    b = float(np.mean(_distance_to_polyline(pm, qm, pl, ql) ** 2))
    return {"nrmse": math.sqrt(0.5 * (a + b)) / size, "meas_to_model": math.sqrt(a) / size,
            "model_to_meas": math.sqrt(b) / size, "n_compared": int(pl.size)}


#: features that :func:`compare_undrained` reports as model, measured and error
UNDRAINED_COMPARED = ("q_pt", "p_pt", "eps_a_pt", "q_peak_pre_pt", "phi_pt_deg", "q_end", "p_end", "phi_end_deg")


def _undrained_curve_of(obj, label):
    def get(*names):
        return _field(obj, *names)

    ea, q, p = get("eps_a", "eps1", "axial_strain"), get("q"), get("p")
    for name, v in (("eps_a (or eps1)", ea), ("q", q), ("p", p)):
        if v is None:
            raise ValueError(f"{label}: needs the field {name}")
    return ea, q, p


def compare_undrained(model, measured, *, smooth: float = 0.002, window: float = 0.0025) -> dict:
    """Score a model (DEM) undrained triaxial curve against a measured one.

    model, measured : mappings or objects with eps_a (or eps1) [-], q [Pa] and p [Pa] (the mean
        effective stress), e.g. a ``src3d.undrained.UndrainedResult`` and a
        ``src3d.kfs.UndrainedTest``. Both must load in the same direction (compression or
        extension, :func:`loading_sign`), else ValueError.
    smooth, window : as in :func:`undrained_features`.

    Returns dict with
      eps_a_range (lo, hi) : the common axial strain range [-] (signed); n_compared;
      nrmse_q, nrmse_p : :func:`curve_nrmse` of q(eps_a) and p'(eps_a) [-];
      nrmse_path : :func:`stress_path_nrmse` of the p'-q paths over the common strain range [-];
      for each of :data:`UNDRAINED_COMPARED`: '<name>_sim', '<name>_lab', '<name>_error'
      (= model - measured), features of both curves cut at the end of the common range.
    """
    ea_m, q_m, p_m = (np.asarray(v, dtype=float) for v in _undrained_curve_of(model, "model"))
    ea_l, q_l, p_l = (np.asarray(v, dtype=float) for v in _undrained_curve_of(measured, "measured"))
    sg = loading_sign(ea_l)
    if loading_sign(ea_m) != sg:
        raise ValueError("model and measurement load in opposite directions (one compression, one extension)")
    s_m, ea_m, q_m, p_m, _ = _undrained_arrays(ea_m, q_m, p_m, sg)
    s_l, ea_l, q_l, p_l, _ = _undrained_arrays(ea_l, q_l, p_l, sg)
    nq = curve_nrmse(s_m, q_m, s_l, q_l)
    npp = curve_nrmse(s_m, p_m, s_l, p_l)
    lo, hi = nq["x_range"]
    in_m = (s_m >= lo) & (s_m <= hi)
    in_l = (s_l >= lo) & (s_l <= hi)
    path = stress_path_nrmse(p_m[in_m], q_m[in_m], p_l[in_l], q_l[in_l])
    rng = (sg * lo, sg * hi) if sg > 0 else (sg * hi, sg * lo)
    out = {"eps_a_range": rng, "n_compared": nq["n_compared"], "nrmse_q": nq["nrmse"], "nrmse_p": npp["nrmse"],
           "nrmse_path": path["nrmse"], "direction": "compression" if sg > 0 else "extension"}
    fm = undrained_features(ea_m, q_m, p_m, sign=sg, smooth=smooth, end=hi, window=window)
    fl = undrained_features(ea_l, q_l, p_l, sign=sg, smooth=smooth, end=hi, window=window)
    _sim_lab_error(out, fm, fl, UNDRAINED_COMPARED)
    out["p0_sim"], out["p0_lab"] = fm["p0"], fl["p0"]
    return out


_UNDRAINED_ROWS = (
    # key, label, unit, factor
    ("q_pt", "q at phase transformation (min p')", "kPa", 1e-3),
    ("p_pt", "p' at phase transformation (min p')", "kPa", 1e-3),
    ("eps_a_pt", "axial strain at phase transformation", "%", 100.0),
    ("q_peak_pre_pt", "peak q before phase transformation", "kPa", 1e-3),
    ("phi_pt_deg", "friction angle at phase transformation", "deg", 1.0),
    ("q_end", "q at the end", "kPa", 1e-3),
    ("p_end", "p' at the end", "kPa", 1e-3),
    ("phi_end_deg", "friction angle at the end", "deg", 1.0),
)


def undrained_error_table(metrics, digits: int = 3) -> str:
    """Markdown table of :func:`compare_undrained` results.

    metrics : one result dict, or a mapping test name -> result dict. Rows per test: the NRMSE of
    q(eps_a), p'(eps_a) and of the stress path, then DEM, lab and DEM - lab of every feature of
    :data:`UNDRAINED_COMPARED` (kPa, %, deg). digits : significant digits, >= 1.
    """
    def head(name, r):
        lo, hi = r["eps_a_range"]
        return [(f"NRMSE q(eps_a), eps_a {100 * lo:.3g} to {100 * hi:.3g} %", r["nrmse_q"]),
                ("NRMSE p'(eps_a)", r["nrmse_p"]), ("NRMSE stress path q(p')", r["nrmse_path"])]

    return _markdown_table(metrics, digits, "compare_undrained", ("eps_a_range", "nrmse_q", "nrmse_p", "nrmse_path"),
                           head, _UNDRAINED_ROWS)


# --- cyclic features -----------------------------------------------------------------------------
def _cyclic_arrays(cycle, p, min_points=2):
    c = _curve_array(cycle, "cycle", min_points)
    pp = _curve_array(p, "p", min_points)
    _same_length(cycle=c, p=pp)
    if np.any(np.diff(c) < 0):
        i = int(np.flatnonzero(np.diff(c) < 0)[0])
        raise ValueError(f"cycle must not decrease (it is the time axis); cycle[{i + 1}] = "
                         f"{c[i + 1]:.6g} < cycle[{i}] = {c[i]:.6g}")
    return c, pp


def _p0(p, p0):
    v = float(p[0]) if p0 is None else _number(p0, "p0")
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"p0 (initial mean effective stress [Pa]) must be finite and > 0, "
                         f"got {v!r}" + (" (p[0])" if p0 is None else ""))
    return v


def cycles_to_liquefaction(cycle, p, *, ratio: float = 0.05, p0: float | None = None) -> float:
    """Number of cycles to initial liquefaction: first time p <= ratio * p0 [-].

    cycle : (N,) cycle number [-], non-decreasing (a fractional count, 0 at the start);
    p : (N,) mean effective stress [Pa]; ratio in (0, 1), default 0.05 (r_u = 0.95);
    p0 [Pa] : default p[0]. The crossing is interpolated linearly between the last sample above
    and the first at or below the threshold (on a DEM history, sampled every few steps, this is
    the first sample's cycle of ``liquefy.cyclic`` within one sample). NaN if p never gets there.
    """
    c, pp = _cyclic_arrays(cycle, p)
    thr = _ratio(ratio, "ratio") * _p0(pp, p0)
    hit = np.flatnonzero(pp <= thr)
    if hit.size == 0:
        return float("nan")
    k = int(hit[0])
    if k == 0:
        return float(c[0])
    return float(np.interp(thr, [pp[k], pp[k - 1]], [c[k], c[k - 1]]))


def pore_pressure_ratio_per_cycle(cycle, p, *, p0: float | None = None) -> np.ndarray:
    """Largest pore-pressure ratio r_u = 1 - p / p0 [-] reached in each complete cycle, (K,).

    In a constant-volume (undrained-equivalent) test the drop of the mean effective stress is
    the excess pore pressure, u = p0 - p. One entry per integer k whose cycle [k - 1, k] the
    record covers completely, in order: the max of r_u over the samples with k - 1 <= cycle
    <= k (NaN if none lies there). For a record from cycle 0 that is k = 1 .. floor(cycle[-1]).
    cycle : (N,) [-] non-decreasing; p : (N,) [Pa]; p0 [Pa] default p[0]. A record shorter
    than one complete cycle gives an empty array.
    """
    c, pp = _cyclic_arrays(cycle, p)
    ru = 1.0 - pp / _p0(pp, p0)
    out = []
    for k in range(math.ceil(c[0]) + 1, math.floor(c[-1]) + 1):
        sel = (c >= k - 1) & (c <= k)
        out.append(ru[sel].max() if sel.any() else np.nan)
    return np.asarray(out, dtype=float)


def strain_amplitude_after_liquefaction(cycle, shear_strain, n_liq: float) -> np.ndarray:
    """Single shear-strain amplitude (max - min) / 2 [-] of each full cycle after liquefaction.

    cycle : (N,) [-] non-decreasing; shear_strain : (N,) gamma = e1 - e2 [-] (2D) or the
    deviatoric strain of the test; n_liq : cycles to initial liquefaction (e.g. from
    :func:`cycles_to_liquefaction`), finite and >= 0. Entry j is the amplitude over
    cycle in [n_liq + j, n_liq + j + 1], for each such window the record covers completely
    (NaN if fewer than 2 samples lie in it). Returns (M,), empty when less than one cycle
    follows liquefaction.
    """
    c, g = _cyclic_arrays(cycle, shear_strain)
    n0 = _number(n_liq, "n_liq")
    if not (math.isfinite(n0) and n0 >= 0):
        raise ValueError(f"n_liq must be finite and >= 0 (a cycle count), got {n_liq!r}")
    out = []
    j = 0
    while n0 + j + 1 <= c[-1]:
        sel = (c >= n0 + j) & (c <= n0 + j + 1)
        out.append(0.5 * (g[sel].max() - g[sel].min()) if sel.sum() >= 2 else np.nan)
        j += 1
    return np.asarray(out, dtype=float)


def cyclic_features(cycle, p, q, shear_strain, *, ratio: float = 0.05,
                    p0: float | None = None) -> dict:
    """The features of one cyclic test (stress or strain cycles), from plain arrays.

    cycle : (N,) cycle number [-], non-decreasing; p : (N,) mean effective stress [Pa];
    q : (N,) deviator stress [Pa]; shear_strain : (N,) [-]; ratio : initial liquefaction at
    p <= ratio * p0 (default 0.05); p0 [Pa] : default p[0].

    Returns dict: p0 [Pa]; cycles_done [-] (last cycle value); liquefied (bool);
    cycles_to_liquefaction [-] (NaN if not liquefied); ru_per_cycle (K,) [-]
    (:func:`pore_pressure_ratio_per_cycle`); ru_max [-] (largest r_u of the record);
    q_amplitude [Pa] (max |q| before liquefaction, or over the record if none);
    strain_amplitude_before [-] (single amplitude of gamma before liquefaction, or over the
    record); strain_amplitude_after (M,) [-] (:func:`strain_amplitude_after_liquefaction`,
    empty if not liquefied); strain_amplitude_after_mean [-] (NaN if empty or all NaN).
    """
    c, pp = _cyclic_arrays(cycle, p)
    qq = _curve_array(q, "q", 2)
    g = _curve_array(shear_strain, "shear_strain", 2)
    _same_length(cycle=c, p=pp, q=qq, shear_strain=g)
    p_0 = _p0(pp, p0)
    n_liq = cycles_to_liquefaction(c, pp, ratio=ratio, p0=p_0)
    liquefied = math.isfinite(n_liq)
    before = c <= n_liq if liquefied else np.ones(c.size, bool)
    after = (strain_amplitude_after_liquefaction(c, g, n_liq) if liquefied
             else np.zeros(0))
    return {
        "p0": p_0,
        "cycles_done": float(c[-1]),
        "liquefied": liquefied,
        "cycles_to_liquefaction": n_liq,
        "ru_per_cycle": pore_pressure_ratio_per_cycle(c, pp, p0=p_0),
        "ru_max": float(1.0 - pp.min() / p_0),
        "q_amplitude": float(np.abs(qq[before]).max()),
        "strain_amplitude_before": float(0.5 * (g[before].max() - g[before].min())),
        "strain_amplitude_after": after,
        "strain_amplitude_after_mean": (float(np.nanmean(after)) if np.isfinite(after).any()
                                        else float("nan")),
    }


# --- curve points: a curve at a few abscissae (the loop's residual keys) -------------------------
def _clean(x, y):
    """Sort by x and average duplicate x (lab files can step backwards), for np.interp."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    o = np.argsort(x, kind="stable")
    x, y = x[o], y[o]
    u, inv = np.unique(x, return_inverse=True)
    if u.size == x.size:
        return x, y
    return u, np.bincount(inv, weights=y) / np.bincount(inv)


def resample(x_model, y_model, x_at) -> tuple[np.ndarray, np.ndarray]:
    """Model curve y_model(x_model) at the points ``x_at`` (np.interp, no extrapolation).

    Returns (mask, y): mask (len(x_at),) True where x_at lies in the model's x range; y the
    interpolated values there (NaN elsewhere).
    """
    xm, ym = _clean(x_model, y_model)
    xa = np.asarray(x_at, dtype=float)
    mask = (xa >= xm[0]) & (xa <= xm[-1])
    y = np.full(xa.shape, np.nan)
    y[mask] = np.interp(xa[mask], xm, ym)
    return mask, y


def curve_grid(x_measured, n_points: int = 8, x_max: float | None = None) -> np.ndarray:
    """``n_points`` equally spaced x in the measured range (up to ``x_max`` if given), excluding
    x = start (the initial point carries no information: every curve starts at 0)."""
    x = np.asarray(x_measured, dtype=float)
    lo, hi = float(x.min()), float(x.max())
    if x_max is not None:
        hi = min(hi, x_max)
    return np.linspace(lo, hi, n_points + 1)[1:]


def curve_points(test: str, column: str, x_grid, x, y, label: str = "{}", scale: float = 1.0) -> dict[str, float]:
    """Flat residual keys of one curve: {'test/column@<x>': y(x)} for the grid points inside the
    curve's range (points outside are left out, so the caller sees which are missing). The key
    names its abscissa: ``label`` writes the number (``"{}%"`` gives ``q@2%``, q at 2 % axial strain;
    ``"N={}"`` gives ``p_ratio@N=3``), ``scale`` takes x to it (100 for "%"), with as many significant
    digits as keep the labels of the grid distinct."""
    mask, yy = resample(x, y, x_grid)
    xs = scale * np.asarray(x_grid, dtype=float)
    for digits in range(3, 10):
        labels = [f"{v:.{digits}g}" for v in xs]
        if len(set(labels)) == len(labels):
            break
    return {f"{test}/{column}@{label.format(labels[i])}": float(yy[i]) for i in np.flatnonzero(mask)}
