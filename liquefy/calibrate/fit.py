"""Bounded least squares of noise-scaled residuals, with batched model evaluations.

r(theta)_i = (model_i(theta) - measured_i) / sigma_i over the residual keys i; error_total =
sum_i r_i**2 (the scalar every report uses). Parameters are mapped to u in [0, 1]^p from their
bounds, linearly or logarithmically (``scale = "log"``: u = log(x / low) / log(high / low)), so
one finite-difference step suits every parameter.

The optimiser is a bounded Gauss-Newton trust-region iteration (Conn, Gould & Toint 2000,
Trust-Region Methods, SIAM, ch. 6, with the infinity-norm region that keeps the subproblem a
box): at the iterate u the p forward-difference steps go out in ONE call of ``evaluate_many``
(an executor runs them in parallel), the step d minimises |r + J d|^2 in the box
[max(-u, -Delta), min(1 - u, Delta)] (scipy.optimize.lsq_linear, BVLS), and the trial point is
accepted when its error is lower. The radius doubles after a step the linear model predicted
well (rho > 3/4) that reached the boundary, halves after a poor one (rho < 1/4) and shrinks to
half the step after a rejected one.

Noise. DEM features are noisy, and common random numbers (every theta evaluated on the same
seeds, the caller's duty) do not make them smooth: a DEM run is chaotic, so changing a
parameter by 1e-12 changes a small sample's peak and curve points by about their seed scatter.
Each residual then carries an evaluation noise of variance v_i (in units of sigma_i^2, ``noise``;
the share of the model mean's uncertainty in sigma_i^2), and error_total one of variance
sum(4 r_i^2 v_i + 2 v_i^2) (the delta method for a sum of squares of normals). The iteration
therefore stops (1) when the linearised model predicts no decrease beyond that noise (one
standard deviation of error_total), or beyond STOP_DECREASE = 1 (a step within one standard error
of the parameters), whichever is smaller: what is left cannot be told from the noise; it then
moves to that model's optimum (one more evaluation, kept unless its error is worse by more than
that noise), which is a better estimate than the luckiest evaluation; (2) when the
radius falls below a quarter of the finite-difference step: the linear model, built from
differences over h, says nothing about the noise-level wiggles of shorter steps; (3) when
``max_iter`` trial points are spent. A
tolerance on the parameters (scipy's xtol) would instead end the fit after a few steps rejected
by noise. The step h (FD_STEP = 0.15 of the range in u) balances truncation error, growing like
h, against that noise, falling like 1 / h (More & Wild 2011, ACM TOMS 38:19, "Estimating
derivatives of noisy simulations": h ~ 2 sqrt(noise / |f''|), which is of order 0.1-0.5 for a
noise of one sigma and curvatures of 10-100 sigma per unit of u^2).

Jacobians. The first iterate takes forward differences; a later one takes a local linear model
over the cached evaluations within LOCAL_RADIUS steps when they span every direction
(`local_jacobian`), which costs no runs and averages their noise, else new differences.

Failed evaluations. ``evaluate_many`` may return a `liquefy.calibrate.executor.Failed` for a parameter
set that cannot be run (a DEM test that does not start or consolidate): that point is
infeasible. A trial point that fails is rejected (its error counts as infinite) and the region
shrinks; a finite-difference step that fails is taken the other way, and when both fail that
parameter is held for the iteration (a zero column). The start must be feasible
(`InfeasibleStart` otherwise). Failed points are listed in ``FitResult.failures``.
Evaluations are memoised by u, and the start is evaluated at exactly the given values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import linalg
from scipy.optimize import lsq_linear

from .executor import Failed

__all__ = ["FD_STEP", "RADIUS", "to_unit", "from_unit", "residuals", "error_noise", "FitResult", "fit",
           "fd_jacobian", "local_jacobian", "LOCAL_RADIUS", "InfeasibleStart", "parameter_intervals",
           "UNPINNED_SHARE", "TRADE_OFF_CORR", "STOP_DECREASE"]

FD_STEP = 0.15  #: forward-difference step in the unit cube (fraction of each parameter's range)
RADIUS = 0.25   #: initial trust-region radius in the unit cube (infinity norm)
UNPINNED_SHARE = 0.5  #: a parameter whose interval covers more of its calibration range is "not pinned"
STOP_DECREASE = 1.0  #: a predicted decrease of error_total below this ends the fit (delta chi2 = 1: one standard error)
TRADE_OFF_CORR = 0.95  #: |correlation| of two fitted parameters above which the data fix only a combination

EvaluateMany = Callable[[list[dict]], list["Mapping[str, float] | Failed"]]


class InfeasibleStart(RuntimeError):
    """The start of a fit cannot be evaluated (its runs fail)."""


def _check(params):
    for p in params:
        if not p.low < p.high:
            raise ValueError(f"parameter {p.name!r}: bound low = {p.low!r} is not below high = {p.high!r}")
        if p.scale == "log" and p.low <= 0:
            raise ValueError(f"parameter {p.name!r}: log scale needs low > 0, got {p.low!r}")
        if p.scale not in ("lin", "log"):
            raise ValueError(f"parameter {p.name!r}: scale = {p.scale!r} is not 'lin' or 'log'")


def to_unit(values: Mapping[str, float], params) -> np.ndarray:
    """Parameter values -> u in [0, 1]^p (params: objects with name, low, high, scale)."""
    u = []
    for p in params:
        x = float(values[p.name])
        if p.scale == "log":
            u.append(math.log(x / p.low) / math.log(p.high / p.low))
        else:
            u.append((x - p.low) / (p.high - p.low))
    return np.asarray(u)


def from_unit(u, params) -> dict[str, float]:
    """u in [0, 1]^p -> parameter values (inverse of `to_unit`)."""
    out = {}
    for ui, p in zip(np.asarray(u, dtype=float), params):
        if p.scale == "log":
            out[p.name] = float(p.low * (p.high / p.low) ** ui)
        else:
            out[p.name] = float(p.low + ui * (p.high - p.low))
    return out


def residuals(features: Mapping[str, float], measured: Mapping[str, float],
              sigma: Mapping[str, float]) -> np.ndarray:
    """r_i = (features_i - measured_i) / sigma_i in the key order of ``measured``, shape (n,)."""
    try:
        return np.array([(features[k] - measured[k]) / sigma[k] for k in measured], dtype=float)
    except KeyError as exc:
        raise KeyError(f"model features lack residual key {exc.args[0]!r}") from None


def fd_jacobian(u0, r0, evaluate_r: Callable[[list[np.ndarray]], list[np.ndarray | None]],
                step: float = FD_STEP) -> tuple[np.ndarray, list[int]]:
    """Forward differences in the unit cube, all p steps in one ``evaluate_r`` call.

    A coordinate within ``step`` of 1 is stepped backwards so every point stays in bounds.
    ``evaluate_r`` gives None for a point that cannot be evaluated; such a step is taken the other
    way (one more call for all of them); a parameter neither of whose steps runs gets a zero
    column. Returns J (n, p) = d r / d u and the indices of the zero (frozen) columns.
    """
    u0 = np.asarray(u0, dtype=float)
    hs = np.where(u0 + step <= 1.0, step, -step)

    def points(h):
        out = []
        for j in range(u0.size):
            u = u0.copy()
            u[j] += h[j]
            out.append(u)
        return out

    if not u0.size:
        return np.zeros((r0.size, 0)), []
    rs = list(evaluate_r(points(hs)))
    bad = [j for j, r in enumerate(rs) if r is None]
    if bad:
        other = -hs
        ok = [j for j in bad if 0.0 <= u0[j] + other[j] <= 1.0]
        again = evaluate_r([points(other)[j] for j in ok]) if ok else []
        for j, r in zip(ok, again):
            if r is not None:
                rs[j], hs[j] = r, other[j]
    frozen = [j for j, r in enumerate(rs) if r is None]
    J = np.column_stack([np.zeros(r0.size) if r is None else (r - r0) / h for r, h in zip(rs, hs)])
    return J, frozen


def error_noise(r, noise) -> float:
    """Standard deviation of error_total = sum r_i^2 when r_i carries an evaluation noise of variance
    ``noise`` (scalar or (n,), units of sigma_i^2): sqrt(sum(4 r_i^2 v_i + 2 v_i^2))."""
    r = np.asarray(r, dtype=float)
    v = np.broadcast_to(np.asarray(noise, dtype=float), r.shape)
    return float(np.sqrt(np.sum(4.0 * r**2 * v + 2.0 * v**2)))


@dataclass
class FitResult:
    """Result of `fit`.

    params : all parameter values (fixed + fitted). free : the fitted parameters' objects.
    u : fitted point in [0, 1]^p. residual : r at the fit, (n,), keys in ``keys``.
    error_total : sum r**2. jacobian : d r / d u at the fit, (n, p). features : model features
    there. history : error_total at each iterate (the "watch the error fall" curve).
    n_evaluations : parameter sets evaluated. n_calls : calls of evaluate_many.
    success : True when the fit stopped because nothing beyond the noise was left to gain;
    message : why it stopped. failures : the infeasible points met, [{"params", "error"}].
    frozen : names of parameters held at some iteration (both finite-difference steps failed).
    points : every feasible evaluation [(u (p,), r (n,))], for local models (`local_jacobian`).
    jacobian_source : "regression" when ``jacobian`` was fitted over cached points near the fit,
    "differences" (forward differences), "secant" (the caller's, Broyden-updated), "none".
    """

    params: dict
    free: tuple
    u: np.ndarray
    residual: np.ndarray
    keys: tuple
    error_total: float
    jacobian: np.ndarray
    features: dict
    history: list = field(default_factory=list)
    n_evaluations: int = 0
    n_calls: int = 0
    success: bool = True
    message: str = ""
    failures: list = field(default_factory=list)
    frozen: list = field(default_factory=list)
    points: list = field(default_factory=list)
    jacobian_source: str = "differences"


def fit(evaluate_many: EvaluateMany, free: Sequence, measured: Mapping[str, float],
        sigma: Mapping[str, float], *, start: Mapping[str, float] | None = None,
        fixed: Mapping[str, float] | None = None, step: float = FD_STEP, max_iter: int = 20,
        noise: float | Mapping[str, float] = 0.0, radius: float = RADIUS,
        jacobian: np.ndarray | None = None) -> FitResult:
    """Fit the ``free`` parameters (objects with name, low, high, scale) to ``measured``.

    evaluate_many : list of parameter dicts (fixed + free) -> list of feature dicts (mean over
        the seeds) or `Failed`, in order. start : initial values (default: the middle of u).
        fixed : values of the parameters not fitted, passed to every evaluation. max_iter :
        trial points the iteration may evaluate (the start included; each accepted step costs
        one batch of p more for its Jacobian). noise : evaluation-noise variance of each residual
        in units of sigma_i^2 (a number, or key -> number; 0: noise-free), see the module doc.
        radius : initial trust-region radius in u. jacobian : d r / d u (n, p) known near the
        start (a diagnosis's screening differences): then no finite differences are taken and the
        Jacobian is corrected after every trial point by Broyden's secant update (Broyden 1965,
        Math. Comp. 19:577), J += (dr - J du) du^T / |du|^2, so a short confirming re-fit costs its
        trial points only. Raises `InfeasibleStart` if the start fails.
    """
    free = tuple(free)
    _check(free)
    fixed = dict(fixed or {})
    keys = tuple(measured)
    v = (np.array([float(noise.get(k, 0.0)) for k in keys]) if isinstance(noise, Mapping)
         else np.full(len(keys), float(noise)))
    memo: dict[tuple, np.ndarray | None] = {}
    feats: dict[tuple, dict] = {}
    failures: dict[tuple, dict] = {}
    count = {"evals": 0, "calls": 0}
    history: list[float] = []
    u_given = np.full(len(free), 0.5) if start is None else to_unit(start, free)
    u0 = np.clip(u_given, 0.0, 1.0)
    inside = start is not None and bool(np.all(u_given == u0))      # a start outside the bounds is clipped
    exact = {tuple(u0): {k: float(start[k]) for k in (p.name for p in free)}} if inside else {}

    def values(u) -> dict:
        # the start at exactly its given values: a round trip through u may change the last digit,
        # and a chaotic DEM run then gives another result for "the same" parameters
        return {**fixed, **exact.get(tuple(u), from_unit(u, free))}

    def eval_r(us: list[np.ndarray]) -> list[np.ndarray | None]:
        us = [np.clip(u, 0.0, 1.0) for u in us]
        uniq = list({tuple(u): u for u in us if tuple(u) not in memo}.values())
        if uniq:
            out = evaluate_many([values(u) for u in uniq])
            if len(out) != len(uniq):
                raise ValueError(f"evaluate_many returned {len(out)} results for {len(uniq)} parameter sets")
            count["evals"] += len(uniq)
            count["calls"] += 1
            for u, f in zip(uniq, out):
                if isinstance(f, Failed):
                    memo[tuple(u)] = None
                    failures[tuple(u)] = {"params": values(u), "error": str(f)}
                else:
                    memo[tuple(u)] = residuals(f, measured, sigma)
                    feats[tuple(u)] = dict(f)
        return [memo[tuple(u)] for u in us]

    r = eval_r([u0])[0]
    if r is None:
        raise InfeasibleStart(f"the fit's start {values(u0)} cannot be evaluated: {failures[tuple(u0)]['error']}")
    u, e = u0, float(r @ r)
    frozen: set[str] = set()
    if not free:
        return FitResult(dict(fixed), free, u0, r, keys, e, np.zeros((r.size, 0)), feats[tuple(u0)], [e],
                         count["evals"], count["calls"], True, "nothing free")
    delta, trials = float(radius), 1
    success, message = False, f"max_iter = {max_iter} trial points spent"
    if jacobian is not None:
        J = np.array(jacobian, dtype=float)
        if J.shape != (r.size, len(free)):
            raise ValueError(f"jacobian has shape {J.shape}, expected {(r.size, len(free))}")
    else:
        J, fz = fd_jacobian(u, r, eval_r, step)
        frozen.update(free[j].name for j in fz)
    source = "secant" if jacobian is not None else "differences"
    history.append(e)

    def secant(J, du, dr):
        nu = float(du @ du)
        return J + np.outer(dr - J @ du, du) / nu if nu > 0 else J

    while trials < max_iter:
        lo, hi = np.maximum(-u, -delta), np.minimum(1.0 - u, delta)
        d = lsq_linear(J, -r, bounds=(lo, hi), method="bvls").x if np.any(hi > lo) else np.zeros_like(u)
        pred = float(np.sum((r + J @ d) ** 2))
        tol = min(error_noise(r, v), STOP_DECREASE)
        if e - pred <= tol:
            success, message = True, (f"the linearised model predicts a decrease of {e - pred:.3g}, below "
                                      f"{tol:.3g} (the noise of error_total, at most {STOP_DECREASE:g}: a step "
                                      "within one standard error of the parameters)")
            # the local model's optimum is a better estimate than the iterate, whose lower error may be a
            # lucky draw of a chaotic run: go there (one more evaluation) whatever its own error says
            u_new = np.clip(u + d, 0.0, 1.0)
            if np.any(u_new != u) and trials < max_iter:
                r_new = eval_r([u_new])[0]
                trials += 1
                # kept unless its error is worse beyond the noise (a local model that misleads)
                if r_new is not None and float(r_new @ r_new) <= e + error_noise(r, v):
                    u, r, e = u_new, r_new, float(r_new @ r_new)
                    history.append(e)
                    message += "; the fit ends at the local model's optimum"
            break
        if delta < step / 4.0:
            success, message = True, (f"trust radius {delta:.3g} below a quarter of the finite-difference step "
                                      f"{step:g}: shorter steps are not resolved against the noise")
            break
        u_new = np.clip(u + d, 0.0, 1.0)
        r_new = eval_r([u_new])[0]
        trials += 1
        size = float(np.max(np.abs(d)))
        if jacobian is not None and r_new is not None:
            J = secant(J, u_new - u, r_new - r)
        if r_new is None or float(r_new @ r_new) >= e:
            delta = size / 2.0
            continue
        e_new = float(r_new @ r_new)
        rho = (e - e_new) / (e - pred)
        if rho > 0.75 and size >= 0.99 * delta:
            delta = min(2.0 * delta, 1.0)
        elif rho < 0.25:
            delta = size / 2.0
        u, r, e = u_new, r_new, e_new
        if jacobian is None:
            # the cache often holds p + 1 points around the new iterate (the old one and its
            # differences): a local linear model over them costs no new runs (issue 26)
            Jl = local_jacobian(_points(memo), u, r, step)
            if Jl is not None:
                J, source = Jl, "regression"
            else:
                J, fz = fd_jacobian(u, r, eval_r, step)
                frozen.update(free[j].name for j in fz)
                source = "differences"
        history.append(e)
    params = {**fixed, **exact.get(tuple(u), from_unit(u, free))}
    return FitResult(params, free, u, r, keys, e, J, feats[tuple(u)], history, count["evals"], count["calls"],
                     success, message, list(failures.values()), sorted(frozen), _points(memo), source)


def _points(memo: dict) -> list:
    return [(np.array(k), v) for k, v in memo.items() if v is not None]


LOCAL_RADIUS = 2.0  #: points within LOCAL_RADIUS * step (infinity norm, in u) enter a local model


def local_jacobian(points, u0, r0, step: float = FD_STEP, radius: float | None = None) -> np.ndarray | None:
    """d r / d u at u0 by least squares over the cached evaluations near it (issue 26; LOOP.md:
    single forward differences of a chaotic objective bias J^T J upward by about 2 v n / h^2).

    points : [(u (p,), r (n,))]; those within ``radius`` (default LOCAL_RADIUS * step, infinity
    norm) of u0 other than u0 itself enter the linear model r = b + J (u - u0), with its own
    intercept b when there are at least p + 2 of them (u0's own noise is then averaged too), else
    through r0. None when they do not span every direction: fewer than p, or a smallest singular
    value of the displacements below step / 2 (a direction the cache did not explore).
    Returns J (n, p).
    """
    u0 = np.asarray(u0, dtype=float)
    p = u0.size
    rad = LOCAL_RADIUS * step if radius is None else radius
    near = [(np.asarray(u, float), np.asarray(r, float)) for u, r in points
            if np.max(np.abs(np.asarray(u) - u0)) <= rad + 1e-12 and np.any(np.asarray(u) != u0)]
    if p == 0 or len(near) < p:
        return None
    D = np.array([u - u0 for u, _ in near])
    if np.linalg.svd(D, compute_uv=False)[-1] < 0.5 * step:
        return None
    R = np.array([r for _, r in near])
    if len(near) >= p + 2:
        A = np.column_stack([np.ones(len(near) + 1), np.vstack([D, np.zeros(p)])])
        coef = np.linalg.lstsq(A, np.vstack([R, r0]), rcond=None)[0]
        return coef[1:].T
    coef = np.linalg.lstsq(D, R - r0, rcond=None)[0]
    return coef.T


def parameter_intervals(res: FitResult, level: float = 0.95, noise_dof: float = math.inf, *,
                        covariance: np.ndarray | None = None) -> dict:
    """How well the data pin each fitted parameter: linearised confidence intervals from the
    Jacobian at the fit (Bates & Watts 1988, Nonlinear Regression Analysis and Its Applications,
    Wiley, sec. 2.3: the linear approximation inference region; Seber & Wild 1989, sec. 5.1).

    The residuals are in noise units, so the curvature of error_total / 2 about the fit is about
    F = J^T J (Gauss-Newton), and cov(u) = s^2 F^-1 in the unit cube, with
    s^2 = max(1, error_total / (n - p)): a fit whose residuals exceed the noise (a missing effect)
    widens its intervals by its own misfit rather than claiming a precision the model has not
    shown. A direction of F with no curvature (an eigenvalue below 1e-10 of the largest: a
    parameter the data do not see, or a column held by failed runs) gives an infinite variance to
    every parameter it involves. The half width z sqrt(cov_ii) is taken in u and mapped back, so a
    log-scale parameter gets a multiplicative interval; it is cut at the calibration bounds. z is
    the quantile of ``level`` of Student's t with ``noise_dof`` degrees of freedom (the noise
    estimated from a few seeds is itself uncertain; inf: the normal quantile, for a known noise; 0:
    a noise of one seed, taken as known, and said so). When the misfit sets the scale (s^2 > 1) the
    quantile takes the residuals' n - p degrees of freedom where they are fewer.
    J is the finite-difference (or secant) Jacobian of the fit, over steps of FD_STEP, so the
    intervals carry its noise: they say which parameters the data pin and which they leave free,
    to within tens of percent, not to the last digit. They are conditional on the noise model:
    where another preparation of the specimen shifts the features beyond the seed scatter (the
    report's caveat), the truth can lie outside them.

    Local model. J is not the fit's last finite differences when the cache holds enough points
    near the fit: `local_jacobian` fits it over every evaluation within LOCAL_RADIUS * FD_STEP,
    which averages the evaluation noise that single differences turn into a spurious curvature.
    Correlated noise. ``covariance`` (n, n) is the covariance of the residuals in the fit's noise
    units (the synthetic likelihood's C / (sigma_i sigma_j), `liquefy.calibrate.likelihood`): the fit
    weighs keys by 1 / sigma_i only, so the covariance of u is the sandwich (Huber 1967; White
    1982, Econometrica 50:1) A+ C A+^T with A+ = (J^T J)^-1 J^T, and the misfit factor compares
    error_total with its expectation under that noise, tr((I - P) C), P the projection on J.
    A fit that stopped at its start (no step accepted) says nothing about its curvature beyond its
    differences: no parameter of it is "pinned", and a note says so.

    Returns {"level", "dof" (of the quantile), "quantile" (z), "scale_factor" (s), "jacobian" (its
    source: "regression", "differences", "secant"), "parameters": {name: {"value",
    "low", "high", "share" (of the calibration range, in u, that the interval covers), "pinned"
    (share <= UNPINNED_SHARE), "at_bound"}}, "trade_offs": [{"a", "b", "correlation"}] (pairs with
    |correlation| > TRADE_OFF_CORR), "notes": [sentences for the report]}.
    """
    from scipy.stats import t as student

    if not 0.0 < level < 1.0:
        raise ValueError(f"level = {level!r} must be in (0, 1)")
    if noise_dof < 0:
        raise ValueError(f"noise_dof = {noise_dof!r} must be >= 0 (0: not known, inf: a known noise)")
    free = tuple(res.free)
    p = len(free)
    n = len(res.residual)
    J = np.asarray(res.jacobian, dtype=float).reshape(n, p)
    source = res.jacobian_source
    Jl = local_jacobian(res.points, res.u, res.residual) if p and res.points else None
    if Jl is not None:
        J, source = Jl, "regression"
    notes = []
    s2, dof = 1.0, float(noise_dof)
    C = None if covariance is None else np.asarray(covariance, dtype=float)
    if C is not None:
        Q = linalg.orth(J) if p and np.any(J) else np.zeros((n, 0))
        expected = float(np.trace(C) - np.trace(Q.T @ C @ Q))
    else:
        expected = float(n - p)
    if n > p and res.error_total / expected > 1.0:
        # the scale is then the residuals' own, estimated from n - p degrees of freedom
        s2, dof = res.error_total / expected, min(dof, float(n - p)) if dof > 0 else float(n - p)
    elif n <= p and p:
        notes.append(f"{n} residuals for {p} parameters: no degrees of freedom are left to measure the misfit, "
                     "so it cannot widen these intervals")
    if not dof > 0:  # 0 or nan: a noise from one seed, with no degrees of freedom of its own
        dof = math.inf
        notes.append("the noise has no degrees of freedom of its own (one seed): the intervals take the normal "
                     "quantile, as if the noise were known, and are too narrow by as much as it is uncertain")
    lam, V = np.linalg.eigh(J.T @ J) if p else (np.zeros(0), np.zeros((0, 0)))
    null = lam <= 1e-10 * max(float(lam.max()) if p else 0.0, 1e-300)
    inv = np.where(null, 0.0, 1.0 / np.where(null, 1.0, lam))
    Finv = (V * inv) @ V.T
    cov = s2 * (Finv @ J.T @ C @ J @ Finv if C is not None else Finv)
    # a parameter with a share in a flat direction is not determined at all
    free_dir = (np.abs(V[:, null]) > 1e-8).any(axis=1) if null.any() else np.zeros(p, dtype=bool)
    var = np.where(free_dir, np.inf, np.diag(cov))
    z = float(student.ppf(0.5 + 0.5 * level, dof))
    hw = z * np.sqrt(var)
    u = np.asarray(res.u, dtype=float)
    lo_u, hi_u = np.clip(u - hw, 0.0, 1.0), np.clip(u + hw, 0.0, 1.0)
    lows, highs = from_unit(lo_u, free), from_unit(hi_u, free)
    out = {}
    at_start = len(res.history) <= 1
    if at_start and p:
        notes.append("the fit stopped at its start (no step was accepted): its intervals rest on the differences "
                     "there, so no parameter is called pinned; a fit from another start, or more seeds, would tell")
    for k, q in enumerate(free):
        share = float(hi_u[k] - lo_u[k])
        at_bound = bool(u[k] <= 1e-9 or u[k] >= 1.0 - 1e-9)
        out[q.name] = {"value": float(res.params[q.name]), "low": lows[q.name], "high": highs[q.name],
                       "share": share, "pinned": share <= UNPINNED_SHARE and not at_start, "at_bound": at_bound}
        if share > UNPINNED_SHARE:
            notes.append(f"{q.name} is not pinned by these data: its {100 * level:.0f} % interval "
                         f"[{lows[q.name]:.4g}, {highs[q.name]:.4g}] covers {100 * share:.0f} % of its "
                         "calibration range")
        if at_bound:
            notes.append(f"{q.name} = {res.params[q.name]:.4g} sits at a bound of its calibration range "
                         f"[{q.low:.4g}, {q.high:.4g}]: the data would take it further, so its interval is "
                         "one-sided")
    trade = []
    sd = np.sqrt(np.diag(cov))
    for a in range(p):
        for b in range(a + 1, p):
            if free_dir[a] or free_dir[b] or sd[a] == 0.0 or sd[b] == 0.0:
                continue
            c = float(cov[a, b] / (sd[a] * sd[b]))
            if abs(c) > TRADE_OFF_CORR:
                trade.append({"a": free[a].name, "b": free[b].name, "correlation": c})
                notes.append(f"{free[a].name} and {free[b].name} trade off against each other (correlation "
                             f"{c:+.2f}): these data fix a combination of the two, not each one")
    return {"level": level, "dof": dof, "quantile": z, "scale_factor": math.sqrt(s2), "jacobian": source,
            "stopped_at_start": at_start, "parameters": out, "trade_offs": trade, "notes": notes}
