"""Which physical effect is missing? Statistics on callables only (no DEM, no rules).

Inputs: the fitted base model (`liquefy.calibrate.fit.FitResult`: residual r0 = (model - data) / sigma,
shape (n,), and its Jacobian J_theta = d r / d u over the base's free parameters in the unit
cube), and candidates, each with its parameters (bounds, scale, "off" value) and an
``evaluate_many`` of the extended model. For every candidate k:

1. Signature (screening, 1 + m_k evaluations in one batch). The candidate is switched on at
   phi_on (its ``start``, default the middle of its calibration range in u) with the base
   parameters at their fit. Its signature is the residual change g_k = r(theta_hat, phi_on) - r0
   (a finite difference from the off value into the calibration range for nested candidates; the
   jump caused by replacing a sub-model for replacement candidates), and J_phi = d r / d u_phi at
   phi_on by forward differences.
2. Predicted error: the linearised least squares min || r_on + J_theta d_theta + J_phi d_phi ||^2
   within the bounds (scipy.optimize.lsq_linear). J_theta is the base's, assumed to change
   little when the effect is switched on (the re-fit checks it).
3. The cosine between the residual and the signature, cos = -r0 . g / (|r0| |g|): +1 when the
   effect moves every feature exactly toward the data. The "why" a user reads.
4. Which features it fixes: keys whose residual exceeds the noise (|r0_i| > 1) and falls within
   it or by at least half (|r_i| <= max(1, |r0_i| / 2)); the rest of those it cannot fix.
5. Identifiability: signatures with the part the base parameters can already produce projected
   out (orthogonal to span J_theta); two candidates whose projected signatures have
   |cos| > PARALLEL_COS cannot be told apart by these data.
6. Screening rule (`screen_out`): a candidate is ruled out only when its signature and each of its
   parameters' screening steps change the residual by less than the evaluation noise can (squared
   norm below the 95 % quantile of chi-square(n) times twice the mean evaluation variance): the
   data cannot see it. The linearised prediction ranks, it never rules out (LOOP.md: it put the
   true effect below a wrong one).
7. Confirmation: a short real re-fit (`liquefy.calibrate.fit.fit`) of EVERY candidate the screening
   keeps, with base and effect parameters free, from the best of the linearised optimum and a
   small Latin hypercube (p + 1 points, one batch for all candidates): a base parameter that stood
   in for the missing effect (friction raised to the bound for a missing rolling resistance) must
   be able to come back down, which a local step from the base's fit does not do. From the
   linearised optimum its Jacobian is the screening's [J_theta, J_phi], corrected by Broyden
   updates (``refit_iter`` evaluations at most); from a design point it takes finite differences.
8. Evidence on fresh packings (``per_seed``): the base's fitted point and every re-fit's final
   point are evaluated on seeds no fit used, before any difference is computed (the minimum over
   chaotic evaluations is biased low); at each the synthetic likelihood is re-estimated
   (`liquefy.calibrate.likelihood`: mean, shrunk covariance, multivariate t, log det), and the gate
   (simulated null) says whether that point is consistent with its own noise.
9. Ranking by BIC (Schwarz 1978, Ann. Stat. 6:461) on those likelihoods: delta_bic = -LR / c +
   m_k ln n with LR = 2 (log L_k - log L_0), c = max(1, d2_k / E0[d2_k]) the Birge ratio (Birge
   1932, Phys. Rev. 40:207) of the candidate's fresh misfit against its simulated null mean: a
   shift no candidate explains must not make a small improvement look decisive. The evidence
   grade follows Kass & Raftery (1995, JASA 90:773): -delta_bic < 2 "none", 2-6 "positive", 6-10
   "strong", > 10 "very strong". The improvement's p-value (chi-square(m_k) of LR / c, or F(m_k,
   dof_k) when c > 1) is corrected over the confirmed candidates by Holm's step-down (`holm`).
   Without ``per_seed`` (an analytic model) the fits' own chi2 take the place of the likelihoods:
   delta_bic = (chi2_k - chi2_base) / c_k + m_k ln n with c_k = max(1, chi2_k / dof_k).
10. ``missing``: the confirmed candidate with the lowest delta_bic among those with delta_bic < 0,
   a Holm-adjusted p < alpha and a model that passes the gate with it (``adequate_after``: on fresh
   seeds where they were run), when the base is inadequate; otherwise "none". A candidate that
   lowers the misfit significantly but leaves the model inadequate has taken up part of a
   difference it does not explain (a preparation shift, another code's servo: the false
   "viscous" of such data); it is said to come closest, never named.
11. The verdict, exactly one sentence of four kinds: "adequate"; "missing: X (its evidence)";
   "inadequate, and no candidate explains it: <where the residual sits>" (`describe_residual`);
   "these data cannot decide: ..." when the gate's p is within a factor 2 above alpha (with the
   seeds that would decide, `liquefy.calibrate.likelihood.seeds_to_decide`), when the base looks
   inadequate (alpha / 5 < p <= alpha) with fewer seeds than the gate was shown to hold its size at,
   or when the gate passes a model that it could not have failed: its power against an error of
   `liquefy.calibrate.likelihood.GROSS_ERROR` (25 %) of every measured feature is below
   ``MIN_POWER`` (0.5; `gross_error_power`), the model's own scatter between packings being as large
   as the data (a sample that collapses on some seeds and dilates on others), or when the model's
   packings disagree in kind (``mixed_outcomes``: it liquefies on some and not on others), a spread in
   two clusters that the synthetic likelihood's normal model cannot represent. The gate's second look
   (`second_look`, sequential seeds) is taken before any of this.

Failed evaluations (``evaluate_many`` or ``batch`` returning a `liquefy.calibrate.executor.Failed`):
a candidate whose on point fails is dropped (listed in "dropped" with the reason); a
finite-difference step that fails drops that parameter's direction from the linearised
prediction (the parameter stays at its on value); a re-fit that cannot start leaves the
candidate unconfirmed. Each is a note ("rolling: 1 of 3 design points failed: ...").

"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import linalg, stats
from scipy.optimize import lsq_linear

from .executor import Failed
from .fit import FD_STEP, EvaluateMany, FitResult, InfeasibleStart, fit, from_unit, residuals, to_unit
from .likelihood import (GROSS_ERROR, MAX_SEEDS, MIN_GATE_SEEDS, MIN_POWER, N_DRAWS, gate, seeds_to_decide,
                         synthetic_likelihood, with_outcomes, with_power)
from .noise import ALPHA, adequacy, group_of

__all__ = ["PARALLEL_COS", "Candidate", "diagnose", "evidence_grade", "holm", "screen_out", "describe_residual"]

PARALLEL_COS = 0.95  #: |cos| of projected signatures above which two candidates are not identifiable


@dataclass(frozen=True)
class Candidate:
    """An effect that could be added.

    name : effect name (e.g. "rolling"). params : its parameters (objects with name, low, high,
    scale, off). evaluate_many : list of parameter dicts (base + effect parameters) -> list of
    feature dicts of the extended model, on the same seeds as the base (common random numbers).
    nested : True when the effect at its off values is the base model (rolling stiffness 0);
    False for a replacement (Hertz instead of linear). start : the "on" point of the signature
    (default the middle of each parameter's range in the unit cube).
    """

    name: str
    params: tuple
    evaluate_many: EvaluateMany
    nested: bool = True
    start: Mapping[str, float] | None = None


def evidence_grade(delta_bic: float) -> str:
    """Kass & Raftery (1995) grade of the evidence for the effect from -delta_bic."""
    d = -delta_bic
    if d < 2:
        return "none"
    if d < 6:
        return "positive"
    if d < 10:
        return "strong"
    return "very strong"


def _cos(a, b) -> float:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return float(np.clip(a @ b / (na * nb), -1.0, 1.0)) if na > 0 and nb > 0 else 0.0


def _fixes(keys, r0, r) -> tuple[list[str], list[str]]:
    bad = [i for i in range(len(keys)) if abs(r0[i]) > 1.0]
    fixed = [i for i in bad if abs(r[i]) <= max(1.0, abs(r0[i]) / 2)]
    order = sorted(fixed, key=lambda i: -(r0[i] ** 2 - r[i] ** 2))
    return [keys[i] for i in order], [keys[i] for i in bad if i not in fixed]


def _misfit_scale(e_new: float, dof: int) -> float:
    """c = max(1, chi2 / dof) of the extended model: the Birge ratio squared (Birge 1932)."""
    return max(1.0, e_new / dof) if dof > 0 else 1.0


def _compare(e_base: float, e_new: float, m: int, n: int, dof_new: int, noise_dof: float) -> tuple[float, float]:
    """(delta_bic, p_value) of an extension with m parameters that moves chi2 from e_base to e_new.

    The change in chi2 is measured against the larger of the noise and the misfit the extended
    model leaves (c = `_misfit_scale`): the nested-model F-test, F = (delta chi2 / m) / c with
    (m, dof_new) dof when c > 1 (the residual mean square is then the variance estimate), else
    against the noise: F(m, noise_dof), or chi-square(m) when the noise is known. The BIC uses the
    same scaled chi2. Without this a shift that no candidate explains (another lab's preparation)
    makes any candidate that removes a few per cent of it look "very strong".
    """
    c = _misfit_scale(e_new, dof_new)
    d = max(e_base - e_new, 0.0) / c
    mm = max(m, 1)
    if c > 1.0:
        p = float(stats.f.sf(d / mm, mm, dof_new))
    elif math.isfinite(noise_dof) and noise_dof > 0:
        p = float(stats.f.sf(d / mm, mm, noise_dof))
    else:
        p = float(stats.chi2.sf(d, mm))
    return (e_new - e_base) / c + m * math.log(n), p


def _base_columns(base: FitResult, cand: Candidate) -> list[int]:
    """The base's free parameters the candidate does not redefine (a replacement's parameter of
    the same name, Hertz's ``young``, is the candidate's own and takes the base's place)."""
    own = {p.name for p in cand.params}
    return [j for j, p in enumerate(base.free) if p.name not in own]


def _screen_points(base: FitResult, cand: Candidate, step: float):
    """The on point and its forward steps in u (the last coordinates stepped backwards at 1)."""
    params = tuple(cand.params)
    u_on = np.full(len(params), 0.5) if cand.start is None else np.clip(to_unit(cand.start, params), 0, 1)
    pts = [u_on]
    hs = np.where(u_on + step <= 1.0, step, -step)
    for j in range(len(params)):
        u = u_on.copy()
        u[j] += hs[j]
        pts.append(u)
    return u_on, hs, pts, [{**base.params, **from_unit(u, params)} for u in pts]


def _screen(base: FitResult, measured, sigma, cand: Candidate, u_on, hs, out) -> dict:
    """Signature and linearised prediction of one candidate from its screening results ``out``
    (on point first, then one step per parameter; a `Failed` step drops that direction)."""
    r0 = base.residual
    params = tuple(cand.params)
    rs = [None if isinstance(f, Failed) else residuals(f, measured, sigma) for f in out]
    r_on = rs[0]
    g = r_on - r0
    live = [j for j in range(len(params)) if rs[1 + j] is not None]
    J_phi = np.zeros((r0.size, len(params)))
    for j in live:
        J_phi[:, j] = (rs[1 + j] - r_on) / hs[j]
    cols = _base_columns(base, cand)
    p = len(cols)
    A = np.hstack([base.jacobian[:, cols], J_phi[:, live]])
    lo = np.concatenate([-base.u[cols], -u_on[live]])
    hi = np.concatenate([1.0 - base.u[cols], 1.0 - u_on[live]])
    dx = lsq_linear(A, -r_on, bounds=(lo, hi), method="bvls").x if A.shape[1] else np.zeros(0)
    r_pred = r_on + A @ dx
    d_phi = np.zeros(len(params))
    d_phi[live] = dx[p:]
    return {"r_on": r_on, "g": g, "J_phi": J_phi, "r_pred": r_pred, "predicted": float(r_pred @ r_pred),
            "u_theta": np.clip(base.u[cols] + dx[:p], 0, 1), "u_phi": np.clip(u_on + d_phi, 0, 1),
            "n_evals": len(out), "cols": cols}


def _design(p: int, n_points: int | None, seed: int = 0) -> np.ndarray:
    """A seeded Latin hypercube of ``n_points`` (default p + 1) points in [0, 1]^p (scipy.stats.qmc)."""
    from scipy.stats import qmc
    k = p + 1 if n_points is None else int(n_points)
    return qmc.LatinHypercube(d=p, seed=seed).random(k) if k > 0 and p > 0 else np.zeros((0, p))


def _failure_note(name: str, out, what: str = "design points") -> str | None:
    bad = [f for f in out if isinstance(f, Failed)]
    return f"{name}: {len(bad)} of {len(out)} {what} failed: {bad[0]}" if bad else None


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (Holm 1979, Scand. J. Stat. 6:65), in the given order:
    sorted ascending, p_(j) (m - j) for j = 0.. m-1, made monotone and capped at 1."""
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    out = np.empty(m)
    run = 0.0
    for j, i in enumerate(np.argsort(p, kind="stable")):
        run = max(run, min(1.0, (m - j) * p[i]))
        out[i] = run
    return out.tolist()


def screen_out(g, steps, noise) -> bool:
    """The screening rule: True (ruled out) when the candidate's signature g (n,) and every column
    of ``steps`` (n, m: the residual change of each parameter's screening step) have a squared norm
    below the 95 % quantile of chi-square(n) times twice the mean evaluation noise (``noise``: the
    variance of one residual's evaluation, (n,) or scalar, noise units): the difference of two
    evaluations is then all the data see of it. A noise-free model rules out only an exact zero."""
    g = np.asarray(g, dtype=float)
    v = float(np.mean(np.broadcast_to(np.asarray(noise, dtype=float), g.shape)))
    thr = float(stats.chi2.ppf(0.95, g.size)) * 2.0 * v
    cols = [np.asarray(steps)[:, j] for j in range(np.asarray(steps).shape[1])] if np.size(steps) else []
    return all(float(x @ x) <= thr for x in [g, *cols])


def second_look(adeq: dict, fresh, jacobian, weights, alpha: float = ALPHA, max_seeds: int = MAX_SEEDS) -> int | None:
    """Sequential seeds: the fresh seeds S' of the gate's second look, or None for none.

    A second look is taken only when the first cannot decide (``adeq["weak"]``: p in (alpha,
    2 alpha], or fewer seeds than `liquefy.calibrate.likelihood.MIN_GATE_SEEDS`), on the seeds
    `liquefy.calibrate.likelihood.seeds_to_decide` estimates (the first look's seeds among them),
    when they are at most ``max_seeds``. Two looks at the same alpha raise the false-alarm rate above
    one look's; what the rule gives is measured by `benchmarks/gate_error_rates.py`
    (docs/loop_error_rates.md), not assumed."""
    if not adeq.get("weak") or max_seeds <= adeq["n_seeds"]:
        return None
    s2 = seeds_to_decide(fresh, jacobian=jacobian, weights=weights, alpha=alpha)
    if s2 is None:   # no count up to 64 decides: the gate can still reach its size
        s2 = MIN_GATE_SEEDS if adeq["n_seeds"] < MIN_GATE_SEEDS else None
    return s2 if s2 is not None and s2 <= max_seeds else None


def describe_residual(keys: Sequence[str], r, n_groups: int = 3) -> str:
    """What a misfit looks like, in words from its numbers: the features (curves) that carry the
    largest share of sum r^2, each with its sign, and the share of each test."""
    r = np.asarray(r, dtype=float)
    tot = float(r @ r)
    if tot <= 0:
        return "the residual is zero"
    by_g, by_t, sign = {}, {}, {}
    for k, x in zip(keys, r):
        g, t = group_of(k), k.split("/", 1)[0]
        by_g[g] = by_g.get(g, 0.0) + x * x
        by_t[t] = by_t.get(t, 0.0) + x * x
        sign.setdefault(g, {})[t] = sign.get(g, {}).get(t, 0.0) + x
    top = sorted(by_g, key=lambda g: -by_g[g])[:n_groups]

    def where(g):
        signs = {t: "above" if v > 0 else "below" for t, v in sign[g].items()}
        if len(set(signs.values())) == 1:
            return f"model {next(iter(signs.values()))} the data"
        return "model " + ", ".join(f"{w} the data in {t}" for t, w in sorted(signs.items()))
    curves = {group_of(k) for k in keys if "@" in k}
    parts = [f"{g}{' (curve)' if g in curves else ''}: {where(g)}, {100 * by_g[g] / tot:.0f} %" for g in top]
    tests = ", ".join(f"{t} {100 * v / tot:.0f} %" for t, v in sorted(by_t.items(), key=lambda kv: -kv[1]))
    return "largest in " + "; ".join(parts) + f" of the misfit (by test: {tests})"


def _evidence(fits: Sequence[tuple[str | None, FitResult]], measured, sig_vec, per_seed, measurement_noise,
              alpha: float, n_draws: int, mixed: Callable[[list], list[str]] | None = None) -> list:
    """For each (candidate name or None, fit): its final point on fresh seeds ->
    (synthetic likelihood, simulated gate), or the `Failed` / reason why it cannot be had. mixed: the
    fresh seeds' features -> the outcomes the packings disagree on (`diagnose`'s ``mixed_outcomes``)."""
    pairs = [(name, res.params) for name, res in fits]
    fresh = list(per_seed(pairs, True))
    own = list(per_seed(pairs, False))
    out = []
    for (name, res), fr, ow in zip(fits, fresh, own):
        if isinstance(fr, Failed):
            out.append(fr)
            continue
        try:
            sl = synthetic_likelihood(fr, measured, measurement_noise)
        except ValueError as exc:      # a key the model does not reach on a fresh seed
            out.append(Failed("UndefinedFeature", str(exc)))
            continue
        J = np.asarray(res.jacobian, dtype=float) * sig_vec[:, None]
        inside = [j for j in range(J.shape[1]) if 1e-9 < res.u[j] < 1 - 1e-9]   # a parameter at a bound cannot move
        own_ok = None if isinstance(ow, Failed) else ow
        if own_ok is not None and not all(k in f and math.isfinite(f[k]) for f in own_ok for k in measured):
            own_ok = None
        g = gate(sl, jacobian=J[:, inside], weights=1.0 / sig_vec, n_fit_seeds=len(own_ok) if own_ok else None,
                 n_draws=n_draws, alpha=alpha, fit_seed_features=own_ok)
        # what passing this gate is worth: could it have failed a gross error?
        g = with_power(g, sl, jacobian=J[:, inside], weights=1.0 / sig_vec)
        out.append((sl, with_outcomes(g, mixed(fr)) if mixed is not None else g))
    return out


def _compare_likelihoods(base_sl, sl, gate_after: dict, m: int, n: int) -> tuple[float, float, dict]:
    """(delta_bic, p_value, numbers) of a candidate against the base, both on the same fresh seeds.

    Each point's own likelihood (its covariance, log det included) judges that point (its gate);
    the difference between the two points is measured against ONE covariance, the pooled Sigma of
    both points' fresh seeds: the log det of two covariances estimated from S seeds each differs
    by far more than any effect (measured on the 46-key stand-in at S = 6: a likelihood ratio of 17
    from that noise alone). The improvement I = d2_0 - d2_k under the pooled C is a paired
    comparison (the fresh seeds are common random numbers of both points): its standard error is
    the delta method's, sqrt(4 w^T V w) with w = C^-1 r_k and V the Ledoit-Wolf covariance of the
    per-seed differences x_kj - x_0j over S, widened by the 2 m of chi-square(m) that fitting m more
    parameters to the same data gains on average (its expectation m is subtracted). A misfit the
    candidate leaves divides I by the Birge ratio c = max(1, d2_k / E0[d2_k]) (its simulated null
    mean). p = 1 - Phi((I / c - m) / se); delta_bic = -I / c + m ln n. The size of this test at
    few seeds is not derived; benchmarks/gate_error_rates.py does not measure it."""
    from .likelihood import _predictive, ledoit_wolf, scaled_cholesky
    S = sl.n_seeds
    pooled = 0.5 * (base_sl.sigma + sl.sigma)
    C = _predictive(pooled, S, sl.spec, sl.measurement)
    d = sl.scale                                        # everything below in z = x / scale (scaled_cholesky)
    L = scaled_cholesky(C, d)

    def d2(r):
        w = linalg.solve_triangular(L, r / d, lower=True)
        return float(w @ w)
    r0, rk = base_sl.residual, sl.residual
    imp = d2(r0) - d2(rk)
    diff = sl.seeds - base_sl.seeds                      # (S, K): paired over the same fresh seeds
    sc = np.sqrt(np.diag(pooled))
    V, _ = ledoit_wolf((diff - diff.mean(axis=0)) / sc) if S > 1 else (np.zeros((sc.size, sc.size)), 0)
    V = V * (S / max(S - 1, 1)) * np.outer(sc / d, sc / d) / S
    w = linalg.cho_solve((L, True), rk / d)
    se = math.sqrt(max(4.0 * float(w @ V @ w), 0.0) + 2.0 * m)
    c = max(1.0, gate_after["statistic"] / gate_after["null_mean"]) if gate_after["null_mean"] > 0 else 1.0
    p = float(stats.norm.sf((imp / c - m) / se)) if se > 0 else float(imp / c <= m)
    return -imp / c + m * math.log(n), p, {"improvement": imp, "improvement_se": se, "birge": c}


def _verdict(adeq: dict, missing: str, ranking, r0, keys, n_more: int | None, closest: dict | None = None) -> str:
    """Exactly one of: "adequate"; "missing: X (...)"; "inadequate, and no candidate explains it:
    ..."; "these data cannot decide: ..." (module doc, step 11). closest: the ranking entry that
    lowers the misfit significantly but leaves the model inadequate (said after the residual)."""
    p, alpha = adeq["p_value"], adeq["alpha"]
    if adeq["adequate"]:
        if adeq.get("mixed_outcomes"):       # more seeds cannot make two clusters one: said first
            return adeq["verdict"]
        if p <= 2 * alpha and adeq.get("test") == "simulated":
            more = (f"about {n_more} seeds would" if n_more else
                    "more model seeds would not (the measured specimen's own scatter dominates); repeated "
                    "tests, which measure it, would")
            return f"these data cannot decide: the gate's p = {p:.3g} is within a factor 2 of alpha; {more}"
        return adeq.get("verdict", "adequate")
    if missing != "none":
        e = next(x for x in ranking if x["effect"] == missing)
        on = "on fresh seeds; " if "improvement" in e else ""
        return (f"missing: {missing} (delta BIC {e['delta_bic']:.1f}, {e['evidence']}; {on}Holm-adjusted "
                f"p = {e['p_holm']:.2g})")
    if not adeq.get("size_ok", True) and p > alpha / 5:     # a clear rejection stands even with few seeds
        return (f"these data cannot decide: with {adeq['n_seeds']} seeds the gate's false-alarm rate is not shown "
                f"to hold (p = {p:.3g}); about {MIN_GATE_SEEDS} seeds would")
    text = "inadequate, and no candidate explains it: " + describe_residual(keys, r0)
    if closest is not None:
        text += (f"; {closest['effect']} comes closest ({100 * closest['explained']:.0f} % of the misfit) "
                 "but leaves the model inconsistent with the noise")
    return text


def diagnose(base: FitResult, measured: Mapping[str, float], sigma: Mapping[str, float],
             candidates: Sequence[Candidate], *, noise_dof: float = math.inf, alpha: float = ALPHA,
             step: float = FD_STEP, refit_iter: int = 8,
             refit_when_adequate: bool = False, noise: float | Mapping[str, float] = 0.0,
             n_design: int | None = None, confirm_all: bool = False,
             batch: Callable[[list[tuple[str, dict]]], list[Mapping[str, float]]] | None = None,
             per_seed: Callable[[list[tuple[str | None, dict]], bool], list] | None = None,
             measurement_noise: Mapping[str, float] | None = None, n_draws: int = N_DRAWS,
             extend_fresh: Callable[[int], None] | None = None, max_seeds: int = MAX_SEEDS,
             mixed_outcomes: Callable[[list], list[str]] | None = None) -> dict:
    """Rank the candidates (see the module doc). measured, sigma : the keys of the base fit.

    batch : evaluates (candidate name, parameter dict) pairs in ONE call, so the screening runs of
    every candidate go to the executor together; default: one call of each candidate's
    ``evaluate_many``. The re-fits use the candidates' own ``evaluate_many``.
    per_seed : (pairs of (candidate name or None for the base, parameter dict), fresh) -> for each
    pair its features on every seed, a list of dicts (or a `Failed`): on seeds the fits never used
    when ``fresh`` is True, on the fits' own seeds (cached runs) when False. With it the evidence is
    the synthetic likelihood on fresh seeds and the gate is simulated (module doc, steps 8-10);
    without it the fits' own residuals and the chi-square/F gate are used (an analytic model whose
    noise is known). measurement_noise : key -> the measurement's own noise (declared, or from
    repeated tests). n_draws : simulated draws of each gate. extend_fresh : (S') -> None, makes
    ``per_seed``'s fresh seeds S' from then on; with it an undecided gate takes a second look
    (:func:`second_look`) on up to ``max_seeds`` fresh seeds before anything is compared.
    mixed_outcomes : a point's fresh per-seed features -> the outcomes its packings disagree on
    ("liquefies on 2 of 4 packings in q25"); a pass with any is "these data cannot decide"
    (`liquefy.calibrate.likelihood.with_outcomes`).

    Returns the summary.json "diagnose" dict: {"verdict" (the sentence), "adequate", "missing",
    "error_total", "ranking": [{"effect", "params", "predicted_error", "achieved_error",
    "delta_bic", "p_holm", "fixes", ...}], plus "adequacy", "identifiability", "residual",
    "evaluations", "notes", "screened_out", "seeds_to_decide", "likelihood" (the base's
    `liquefy.calibrate.likelihood.SyntheticLikelihood` on fresh seeds, or None; not for JSON)}.
    ``achieved_error`` is None for candidates not re-fitted; their delta_bic uses the predicted
    error and "confirmed" is False. noise : evaluation-noise variance of each residual, passed to
    the re-fits (`liquefy.calibrate.fit.fit`) and to the screening rule. confirm_all : re-fit every
    candidate even when the base is adequate or the screening rules it out (``calibrate --add``:
    the user chose the effect). n_design : Latin-hypercube starts tried per re-fit beside the
    linearised optimum (default p + 1 for p free parameters of the extended model). "dropped":
    [{"effect", "reason"}] for candidates whose on point could not be evaluated.
    """
    keys = list(measured)
    if tuple(keys) != tuple(base.keys):
        raise ValueError("measured keys differ from the base fit's keys")
    r0 = base.residual
    n = r0.size
    e0 = float(r0 @ r0)
    p_base = base.jacobian.shape[1]
    sig_vec = np.array([float(sigma[k]) for k in keys])
    v_eval = (np.array([float(noise.get(k, 0.0)) for k in keys]) if isinstance(noise, Mapping)
              else np.full(n, float(noise)))
    base_sl = None
    notes: list[str] = []   # the adequacy verdict is in adeq["note"]
    if per_seed is not None:
        ev0 = _evidence([(None, base)], measured, sig_vec, per_seed, measurement_noise, alpha, n_draws,
                        mixed_outcomes)[0]
        if isinstance(ev0, tuple) and extend_fresh is not None:
            S2 = second_look(ev0[1], ev0[0], base.jacobian * sig_vec[:, None], 1.0 / sig_vec, alpha, max_seeds)
            if S2 is not None:
                first = {"n_seeds": ev0[1]["n_seeds"], "p_value": ev0[1]["p_value"]}
                extend_fresh(S2)
                ev1 = _evidence([(None, base)], measured, sig_vec, per_seed, measurement_noise, alpha, n_draws,
                                mixed_outcomes)[0]
                if isinstance(ev1, tuple):
                    ev0 = ev1
                    ev0[1]["first_look"] = first
                    notes.append(f"the gate could not decide on {first['n_seeds']} fresh seeds (p = "
                                 f"{first['p_value']:.3g}): it looked again on {S2} (p = {ev0[1]['p_value']:.3g}); "
                                 "every candidate is judged on those")
                else:    # the extra seeds cannot be run: judge on the first look's, as without it
                    extend_fresh(first["n_seeds"])
                    notes.append(f"the gate's second look on {S2} fresh seeds could not be run ({ev1}): the first "
                                 f"look's {first['n_seeds']} seeds are used")
        if isinstance(ev0, tuple):
            base_sl, adeq = ev0
        else:
            notes.append(f"the fitted base model cannot be judged on fresh seeds ({ev0}): the evidence is that of "
                         "the fits' own evaluations and the chi-square/F gate, not on fresh packings")
            per_seed = None
            adeq = adequacy(r0, p_base, noise_dof=noise_dof, alpha=alpha)
    else:
        adeq = adequacy(r0, p_base, noise_dof=noise_dof, alpha=alpha)
    evaluations = 0
    if len({c.name for c in candidates}) != len(candidates):
        raise ValueError(f"candidate names must be distinct, got {[c.name for c in candidates]}")
    plan = {c.name: _screen_points(base, c, step) for c in candidates}
    if batch is not None:
        pairs = [(c.name, d) for c in candidates for d in plan[c.name][3]]
        flat = list(batch(pairs))
        if len(flat) != len(pairs):
            raise ValueError(f"batch returned {len(flat)} results for {len(pairs)} evaluations")
        outs, i = {}, 0
        for c in candidates:
            k = len(plan[c.name][3])
            outs[c.name], i = flat[i:i + k], i + k
    else:
        outs = {c.name: list(c.evaluate_many(plan[c.name][3])) for c in candidates}
    screens, dropped = {}, []
    screens_steps = {c.name: plan[c.name][1] for c in candidates}
    for c in candidates:
        u_on, hs, pts, _ = plan[c.name]
        if len(outs[c.name]) != len(pts):
            raise ValueError(f"candidate {c.name!r}: {len(outs[c.name])} results for {len(pts)} evaluations")
        evaluations += len(pts)
        note = _failure_note(c.name, outs[c.name])
        if note:
            notes.append(note + (": the candidate is dropped (its on point cannot be run)"
                                 if isinstance(outs[c.name][0], Failed) else
                                 ": those directions are left out of its prediction"))
        if isinstance(outs[c.name][0], Failed):
            dropped.append({"effect": c.name, "reason": str(outs[c.name][0])})
            continue
        screens[c.name] = _screen(base, measured, sigma, c, u_on, hs, outs[c.name])
    candidates = [c for c in candidates if c.name in screens]

    # identifiability: signatures beyond what the base parameters already produce
    Q = linalg.orth(base.jacobian) if p_base else np.zeros((n, 0))
    proj = {k: s["g"] - Q @ (Q.T @ s["g"]) for k, s in screens.items()}
    tests = sorted({k.split("/", 1)[0] for k in keys})
    ident = []
    names = [c.name for c in candidates]
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            cab = _cos(proj[a], proj[b])
            if abs(cab) > PARALLEL_COS:
                per_test = {}
                for t in tests:
                    sel = np.array([k.split("/", 1)[0] == t for k in keys])
                    per_test[t] = _cos(proj[a][sel], proj[b][sel])
                best_t = min(per_test, key=lambda t: abs(per_test[t]))
                ident.append({"effects": [a, b], "cos": cab, "per_test_cos": per_test, "message": (
                    f"{a} and {b} have nearly parallel signatures (cos = {cab:.2f}): these data cannot tell "
                    f"them apart; the test that separates them best is {best_t} (cos = {per_test[best_t]:.2f}): "
                    f"add tests like it at another pressure or density, or a cyclic test")})
                notes.append(ident[-1]["message"])

    entries = []
    for c in candidates:
        s = screens[c.name]
        m = len(c.params) - (p_base - len(s["cols"]))   # parameters added (a shared name replaces one)
        fx, cant = _fixes(keys, r0, s["r_pred"])
        dof_new = n - p_base - m
        dbic, pval = _compare(e0, s["predicted"], m, n, dof_new, noise_dof)
        entries.append({
            "effect": c.name, "params": from_unit(s["u_phi"], c.params), "predicted_error": s["predicted"],
            "achieved_error": None, "delta_bic": dbic, "fixes": fx,
            "cannot_fix": cant, "cos": _cos(-r0, s["g"]), "explained": 1.0 - s["predicted"] / e0 if e0 > 0 else 0.0,
            "signature": dict(zip(keys, map(float, s["g"]))), "n_params": m, "confirmed": False,
            "p_value": pval, "misfit_scale": _misfit_scale(s["predicted"], dof_new), "adequate_after": None,
        })

    by_pred = sorted(entries, key=lambda e: e["predicted_error"])
    # screening: a candidate is ruled out only when switching it on, and moving each of its
    # parameters, changes no residual beyond the evaluation noise (the data cannot see it)
    screened_out = []
    for e in entries:
        s_ = screens[e["effect"]]
        if screen_out(s_["g"], s_["J_phi"] * screens_steps[e["effect"]], v_eval):
            screened_out.append(e["effect"])
            notes.append(f"{e['effect']}: ruled out by the screening: switching it on changes no residual beyond "
                         "the evaluation noise (chi-square(n) 95 % quantile of twice that noise)")
    if not adeq["adequate"] or refit_when_adequate or confirm_all:
        cmap = {c.name: c for c in candidates}
        chosen = [e for e in by_pred if confirm_all or e["effect"] not in screened_out]
        # starts of the re-fits: the linearised optimum and a small Latin hypercube over the
        # extended model's free parameters, all candidates' points in one batch; the best is kept,
        # so a base parameter that stood in for the missing effect can come back down
        plans = {}
        for e in chosen:
            c, s_ = cmap[e["effect"]], screens[e["effect"]]
            kept = tuple(base.free[j] for j in s_["cols"])
            allp = kept + tuple(c.params)
            start = {**from_unit(s_["u_theta"], kept), **from_unit(s_["u_phi"], c.params)}
            pts = [start] + [from_unit(u, allp) for u in _design(len(allp), n_design)]
            plans[c.name] = (kept, allp, pts)
        pairs = [(name, {**base.params, **pt}) for name, (_, _, pts) in plans.items() for pt in pts]
        if batch is not None and pairs:
            flat = list(batch(pairs))
        else:
            flat = [f for name, (_, _, pts) in plans.items()
                    for f in cmap[name].evaluate_many([{**base.params, **pt} for pt in pts])]
        evaluations += len(pairs)
        starts, i = {}, 0
        for name, (_, _, pts) in plans.items():
            errs = [math.inf if isinstance(f, Failed) else float(np.sum(residuals(f, measured, sigma) ** 2))
                    for f in flat[i:i + len(pts)]]
            i += len(pts)
            starts[name] = (int(np.argmin(errs)), errs)
        refits = {}
        for e in chosen:
            c, s_ = cmap[e["effect"]], screens[e["effect"]]
            kept, allp, pts = plans[c.name]
            best, errs = starts[c.name]
            if not math.isfinite(errs[best]):
                notes.append(f"{c.name}: no start of its re-fit can be run, so it is not confirmed")
                continue
            start = pts[best]
            fixed = {k: v for k, v in base.params.items() if k not in start}
            # from the linearised optimum the screening's differences are the re-fit's Jacobian
            # (Broyden-updated, no new finite-difference batches); from a design point, new ones
            J0 = np.hstack([base.jacobian[:, s_["cols"]], s_["J_phi"]]) if best == 0 else None
            try:
                res = fit(c.evaluate_many, allp, measured, sigma, start=start,
                          fixed=fixed, step=step, max_iter=refit_iter, noise=noise, jacobian=J0)
            except InfeasibleStart as exc:
                notes.append(f"{c.name}: the re-fit cannot start, so it is not confirmed: {exc}")
                continue
            evaluations += res.n_evaluations - 1      # its start was evaluated with the design
            if res.failures:
                notes.append(f"{c.name}: {len(res.failures)} of {res.n_evaluations} re-fit evaluations failed and "
                             f"were treated as infeasible: {res.failures[0]['error']}")
            refits[c.name] = res
        # evidence: every final point on fresh seeds, the likelihood and the gate re-estimated there
        fresh = {}
        if per_seed is not None and refits:
            got = _evidence(list(refits.items()), measured, sig_vec, per_seed, measurement_noise, alpha, n_draws,
                            mixed_outcomes)
            fresh = dict(zip(refits, got))
        for e in chosen:
            if e["effect"] not in refits:
                continue
            res = refits[e["effect"]]
            m = e["n_params"]
            dof_new = n - p_base - m
            fx, cant = _fixes(keys, r0, res.residual)
            if base_sl is not None and isinstance(fresh.get(e["effect"]), tuple):
                sl, ad = fresh[e["effect"]]
                dbic, pval, nums = _compare_likelihoods(base_sl, sl, ad, m, n)
                ev_note = {"d2_after": ad["statistic"], "p_after": ad["p_value"], "loglik_base": base_sl.loglik(),
                           "loglik_after": sl.loglik(), **nums}
            else:
                if base_sl is not None:
                    notes.append(f"{e['effect']}: its fitted point cannot be run on fresh seeds "
                                 f"({fresh.get(e['effect'])}), so it is not confirmed")
                    continue
                dbic, pval = _compare(e0, res.error_total, m, n, dof_new, noise_dof)
                ad = adequacy(res.residual, p_base + e["n_params"], noise_dof=noise_dof, alpha=alpha)
                ev_note = {}
            e.update(params={p.name: res.params[p.name] for p in cmap[e["effect"]].params},
                     achieved_error=res.error_total, delta_bic=dbic, fixes=fx, cannot_fix=cant,
                     explained=1.0 - res.error_total / e0 if e0 > 0 else 0.0, confirmed=True, p_value=pval,
                     misfit_scale=_misfit_scale(res.error_total, dof_new),
                     # a pass of packings that disagree in kind is no pass (likelihood.with_outcomes)
                     adequate_after=bool(ad["adequate"] and not ad.get("mixed_outcomes")),
                     power_after=ad.get("gross_error_power"), mixed_after=ad.get("mixed_outcomes") or [],
                     fit_params=res.params, history=res.history, **ev_note)
    for e in entries:
        e["evidence"] = evidence_grade(e["delta_bic"])
    conf = [e for e in entries if e["confirmed"]]
    for e, q in zip(conf, holm([e["p_value"] for e in conf])):
        e["p_holm"] = q
    ranking = sorted(entries, key=lambda e: (not e["confirmed"], e["delta_bic"] if e["confirmed"]
                                             else e["predicted_error"]))
    missing, closest = "none", None
    if not adeq["adequate"]:
        better = [e for e in ranking if e["confirmed"] and e["delta_bic"] < 0 and e["p_holm"] < alpha]
        # a candidate explains the misfit only if the model with it passes the gate: one that removes part
        # of a shift it does not explain (another preparation, another code) is the closest, not the missing
        ok = [e for e in better if e["adequate_after"]]
        for e in better:
            if e.get("mixed_after"):
                notes.append(f"{e['effect']}: its gate passes only on packings that disagree in kind "
                             f"({'; '.join(e['mixed_after'])}), which is not counted as a pass")
        if better and not ok:
            closest = better[0]
            notes.append(f"{closest['effect']} lowers the misfit most (delta BIC = {closest['delta_bic']:.1f}, "
                         f"{100 * closest['explained']:.0f} % of error_total) but the model with it is still not "
                         "consistent with the noise: it is not named, since it does not explain the difference")
        if ok:
            best = ok[0]
            missing = best["effect"]
            if best["evidence"] in ("none", "positive"):
                notes.append(f"evidence for {missing} is weak (delta BIC = {best['delta_bic']:.1f})")
            if best.get("power_after") is not None and best["power_after"] < MIN_POWER:
                notes.append(f"the model with {missing} passes its gate, but that gate would see an error of "
                             f"{100 * GROSS_ERROR:.0f} % on every feature only with probability "
                             f"{best['power_after']:.2f}: {missing} explains what the base misses, not necessarily "
                             "all that is missing")
            twins = [x for pair in ident if missing in pair["effects"] for x in pair["effects"] if x != missing]
            if twins:
                notes.append(f"{missing} is not identifiable from {', '.join(twins)} with these data: "
                             "either may be the missing effect")
        elif closest is None:
            notes.append("the model is not consistent with the noise, but no candidate improves it beyond the "
                         "noise: the shift is not evidence for the candidate that comes closest")
    n_more = None
    if base_sl is not None and adeq.get("weak") and missing == "none":
        J = base.jacobian * sig_vec[:, None]
        n_more = seeds_to_decide(base_sl, jacobian=J, weights=1.0 / sig_vec, alpha=alpha)
    verdict = _verdict(adeq, missing, ranking, r0, keys, n_more, closest)
    return {"verdict": verdict, "adequate": adeq["adequate"], "missing": missing, "error_total": e0,
            "closest": None if closest is None else closest["effect"],
            "ranking": ranking, "adequacy": adeq, "identifiability": ident,
            "residual": dict(zip(keys, map(float, r0))), "evaluations": evaluations, "notes": notes,
            "dropped": dropped, "screened_out": screened_out, "seeds_to_decide": n_more, "likelihood": base_sl}
