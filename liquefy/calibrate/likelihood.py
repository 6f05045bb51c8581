"""Synthetic likelihood over the model's seeds, and the adequacy gate whose null is simulated.

A parameter point of the DEM model gives one feature vector per seed (packing): x_1..x_S, each
(K,) over the residual keys. The synthetic likelihood (Wood 2010, Nature 466:1102; Price, Drovandi,
Lee & Nott 2018, J. Comput. Graph. Stat. 27:1) takes their mean and covariance as the mean and
covariance of the model's features at that point and scores the measurement y under them.

Covariance, step by step (`synthetic_likelihood`):

1. Each key i gets the scale s_i of `liquefy.calibrate.noise.estimate_noise` (the seed scatter
   pooled over the keys of its group, in relative terms, without its floor), so that keys of
   different units are comparable.
2. The standardised deviations z_ji = (x_ji - mean_i) / s_i get a Ledoit-Wolf shrinkage
   covariance (Ledoit & Wolf 2004, J. Multivar. Anal. 88:365; the formula of
   sklearn.covariance.ledoit_wolf, batched here so the gate can simulate thousands of them; the
   tests check it against sklearn): with S seeds and K > S keys the sample covariance is singular,
   and shrinkage towards the pooled diagonal keeps it invertible while it keeps the correlations
   the seeds do show (a curve's neighbouring points, a packing mode shared by every test). Its
   sample covariance divides by S; it is rescaled by S / (S - 1) so its diagonal is the usual
   ddof = 1 estimate.
3. Sigma = D R D + diag((REL_FLOOR scale_i)^2): the floor of `noise` (a key that never scatters
   keeps a finite weight).
4. The predictive covariance of (model mean - measured): C = Sigma / S (the mean's own
   uncertainty) + Sigma_spec (the measured specimen is one more packing: Sigma, with the rows and
   columns of keys whose measurement noise is known set to zero) + diag(m_i^2) (the measurement's
   own noise: a test's ``noise`` table or `liquefy.calibrate.noise.repeat_noise` of repeated tests).
5. The covariance is estimated, from S - 1 degrees of freedom: the predictive is a multivariate t
   with nu = S - 1 and scale C (the posterior predictive of a normal with a covariance known only
   up to an inverse-Wishart uncertainty; Gelman et al. 2013, Bayesian Data Analysis, 3rd ed.,
   sec. 3.6; the exact nu for a shrunk covariance is not derived, S - 1 counts the independent
   packings). log L includes -1/2 log det C, so a model that raises the scatter pays for it.

The adequacy gate (`gate`). Its statistic is the Mahalanobis distance d2 = r^T C^-1 r of the fitted
residual. Its null distribution is simulated, not assumed (LOOP.md: a chi-square on 46
correlated keys from two seeds calls the right model inadequate 19-38 % of the time): draws
from the fitted noise model N(0, Sigma) give S pseudo-seeds for the fit, S more for the fresh
evaluation and one pseudo-measurement; the fit is replayed in its linearisation (its weighted
projection on the Jacobian removes what the fitted parameters can absorb), the covariance is
re-estimated from the fresh pseudo-seeds exactly as above, and the same d2 is computed. The
p-value is (1 + #{d2* >= d2}) / (B + 1). The error rates this gate reaches are measured by
``benchmarks/gate_error_rates.py`` (docs/loop_error_rates.md).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy import linalg
from scipy.special import gammaln

from .noise import ALPHA, REL_FLOOR, estimate_noise

__all__ = ["ledoit_wolf", "SyntheticLikelihood", "synthetic_likelihood", "gate", "gate_power", "gross_error_power",
           "with_power", "with_outcomes", "verdict_of", "seeds_to_decide", "N_DRAWS", "MIN_GATE_SEEDS", "GATE_MIN_SEEDS"]

N_DRAWS = 999        #: simulated null draws of the gate (p-values resolved to 1e-3)
#: the fewest seeds at which benchmarks/gate_error_rates.py measured the gate's false-alarm rate at its
#: goal (<= 7 % at nominal 5 %; 3 seeds not measured): docs/loop_error_rates.md, docs/loop_statistics.md
MIN_GATE_SEEDS = 4
GATE_MIN_SEEDS = 3   #: seeds the gate needs at all (with 2, Ledoit-Wolf's shrinkage is identically 0)


def ledoit_wolf(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ledoit-Wolf shrinkage covariance of centred samples X (..., S, K), batched over leading axes.

    The formula of sklearn.covariance.ledoit_wolf(X, assume_centered=True) (Ledoit & Wolf 2004):
    cov = (1 - a) E + a mu I with E = X^T X / S, mu = tr E / K and the shrinkage a in [0, 1].
    Returns (cov (..., K, K), a (...,)).
    """
    X = np.asarray(X, dtype=float)
    S, K = X.shape[-2], X.shape[-1]
    emp = np.einsum("...si,...sj->...ij", X, X) / S
    tr = np.einsum("...ii->...i", emp)
    mu = tr.sum(-1) / K
    X2 = X**2
    beta_ = np.einsum("...si,...sj->...", X2, X2) if K <= 64 else (
        np.einsum("...si,...sj->...ij", X2, X2).sum((-1, -2)))
    delta_ = np.sum(emp**2, axis=(-1, -2))
    beta = (beta_ / S - delta_) / (K * S)
    delta = (delta_ - 2.0 * mu * tr.sum(-1) + K * mu**2) / K
    beta = np.minimum(beta, delta)
    a = np.where(delta > 0, beta / np.where(delta > 0, delta, 1.0), 0.0)
    cov = (1.0 - a)[..., None, None] * emp + (a * mu)[..., None, None] * np.eye(K)
    return cov, a


@dataclass(frozen=True)
class SyntheticLikelihood:
    """The synthetic likelihood at one parameter point (module doc).

    keys : residual keys, in order. mean : (K,) model mean over the seeds. sigma : (K, K) seed
    covariance (shrunk, floored). cov : (K, K) predictive covariance C of (mean - measured).
    measured : (K,). nu : degrees of freedom of the multivariate t (S - 1; inf for one seed: the
    floor alone, taken as known). shrinkage : Ledoit-Wolf's a. n_seeds : S. spec : (K,) True
    where the specimen's scatter enters C (no measurement noise known). measurement : (K,) m_i (0
    where unknown). scale : (K,) the keys' scales (of the floor and of the pooling).
    groups : (K,) pooling group of each key. sigma_null : (K, K) the covariance the gate draws
    its null from (`_null_sigma`). seeds : (S, K) the seeds' features.
    """

    keys: tuple
    mean: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray
    measured: np.ndarray
    nu: float
    shrinkage: float
    n_seeds: int
    spec: np.ndarray
    measurement: np.ndarray
    scale: np.ndarray
    groups: np.ndarray
    sigma_null: np.ndarray | None = None
    seeds: np.ndarray | None = None
    rel_floor: float = REL_FLOOR

    @property
    def residual(self) -> np.ndarray:
        """mean - measured, (K,)."""
        return self.mean - self.measured

    @property
    def cov_full(self) -> np.ndarray:
        """The predictive covariance built on ``sigma_null`` (every packing mode the seeds show at its
        full, unbiased size): the covariance for parameter intervals, whose direction (a parameter
        that moves every key) is often a packing mode that shrinkage would understate."""
        return _predictive(self.sigma_null, self.n_seeds, self.spec, self.measurement)

    @property
    def logdet(self) -> float:
        """log det C (raw units), computed as log det of D^-1 C D^-1 plus 2 sum log d (`scaled_cholesky`)."""
        return float(2.0 * np.sum(np.log(np.diag(scaled_cholesky(self.cov, self.scale))))
                     + 2.0 * np.sum(np.log(self.scale)))

    def whitened(self, r: np.ndarray | None = None) -> np.ndarray:
        """L^-1 (r / d) with D^-1 C D^-1 = L L^T, D = diag(scale) (r default: the residual); its
        squared norm is d2 = r^T C^-1 r."""
        r = self.residual if r is None else np.asarray(r, dtype=float)
        return linalg.solve_triangular(scaled_cholesky(self.cov, self.scale), r / self.scale, lower=True)

    def mahalanobis(self, r: np.ndarray | None = None) -> float:
        """d2 = r^T C^-1 r (r default: the residual mean - measured)."""
        w = self.whitened(r)
        return float(w @ w)

    def loglik(self, r: np.ndarray | None = None) -> float:
        """log of the multivariate-t (nu, 0, C) density of r (Gaussian for nu = inf), log det included."""
        K = len(self.keys)
        d2 = self.mahalanobis(r)
        if not math.isfinite(self.nu):
            return float(-0.5 * (d2 + self.logdet + K * math.log(2 * math.pi)))
        nu = self.nu
        return float(gammaln(0.5 * (nu + K)) - gammaln(0.5 * nu) - 0.5 * K * math.log(nu * math.pi)
                     - 0.5 * self.logdet - 0.5 * (nu + K) * math.log1p(d2 / nu))


def scaled_cholesky(C: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of D^-1 C D^-1, D = diag(scale) (K,): C (K, K) in raw units.

    The residual keys mix stresses (variances ~1e10 Pa^2) and strains (~1e-8): in raw units C's
    eigenvalues span some 18 orders, beyond float64, so a raw factorisation turns the strain keys'
    variances into rounding noise (negative eigenvalues, d2 of 1e8 for a residual of a few sigma).
    Every factorisation, solve and draw of this module and of the candidates' comparison
    (`liquefy.calibrate.diagnose`) works on the standardised covariance instead."""
    return linalg.cholesky(C / np.outer(scale, scale), lower=True)


def _pooled_scale(X: np.ndarray, scale: np.ndarray, groups: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Per-key scatter s (..., K) of seeds X (..., S, K): the relative variance var / scale^2 pooled
    (averaged) over each group's keys, as `liquefy.calibrate.noise.estimate_noise` pools it; where it
    is zero, the floor (then 1)."""
    var = X.var(axis=-2, ddof=1)
    rel = var / scale**2
    out = np.empty_like(var)
    for g in np.unique(groups):
        sel = groups == g
        out[..., sel] = rel[..., sel].mean(axis=-1, keepdims=True) * scale[sel] ** 2
    s = np.sqrt(out)
    return np.where(s > 0, s, np.where(floor > 0, floor, 1.0))


def _seed_sigma(X: np.ndarray, scale: np.ndarray, groups: np.ndarray, rel_floor: float):
    """(Sigma (..., K, K), a (...)): steps 1-3 of the module doc for seeds X (..., S, K)."""
    S, K = X.shape[-2], X.shape[-1]
    floor = rel_floor * scale
    if S < 2:
        return np.broadcast_to(np.diag(floor**2), X.shape[:-2] + (K, K)).copy(), np.ones(X.shape[:-2])
    s = _pooled_scale(X, scale, groups, floor)
    Z = (X - X.mean(axis=-2, keepdims=True)) / s[..., None, :]
    R, a = ledoit_wolf(Z)
    R = R * (S / (S - 1.0))
    return s[..., :, None] * R * s[..., None, :] + np.diag(floor**2), a


def _null_sigma(Xs: Sequence[np.ndarray], scale: np.ndarray, groups: np.ndarray, rel_floor: float) -> np.ndarray:
    """The covariance the gate draws its null from, (K, K): the unbiased sample covariance (every
    mode the seeds show, at its full size) plus Ledoit-Wolf's shrinkage target times its weight
    (for the directions they do not show). Xs : sets of seeds at the same point (the fresh ones,
    and the fit's own where given), each centred on its own mean, pooled (sum of S_j - 1 dof).
    The shrunk estimate itself would draw a world whose packing modes are weaker than the real
    ones, and the gate would call the right model inadequate too often (docs/loop_error_rates.md)."""
    K = scale.size
    floor = rel_floor * scale
    Xs = [np.asarray(X, dtype=float) for X in Xs if len(X) > 1]
    if not Xs:
        return np.diag(floor**2)
    D = np.vstack([X - X.mean(axis=0) for X in Xs])
    dof = sum(len(X) - 1 for X in Xs)
    s = np.sqrt(np.maximum(_pooled_scale(D, scale, groups, floor) ** 2 * (len(D) - 1) / dof, 0.0))
    s = np.where(s > 0, s, np.where(floor > 0, floor, 1.0))
    Z = D / s
    _, a = ledoit_wolf(Z)
    E = Z.T @ Z / dof
    R = E + float(a) * float(np.trace(E)) / K * np.eye(K)
    return s[:, None] * R * s[None, :] + np.diag(floor**2)


def _predictive(sigma: np.ndarray, S: int, spec: np.ndarray, m: np.ndarray) -> np.ndarray:
    """C = Sigma / S + Sigma_spec + diag(m^2) (step 4), batched over sigma's leading axes."""
    return sigma / S + sigma * np.outer(spec, spec) + np.diag(m**2)


def synthetic_likelihood(seed_features: Sequence[Mapping[str, float]], measured: Mapping[str, float],
                         measurement_noise: Mapping[str, float] | None = None, *,
                         scales: Mapping[str, float] | None = None, rel_floor: float = REL_FLOOR
                         ) -> SyntheticLikelihood:
    """The synthetic likelihood of ``measured`` (key -> value) at one parameter point.

    seed_features : one mapping per seed (the model at that point on each packing), every key of
    ``measured`` finite in each. measurement_noise : key -> m_i (declared or from repeated tests,
    `liquefy.calibrate.noise.repeat_noise`; partial). scales : key -> scale of the floor (as
    `liquefy.calibrate.noise.estimate_noise`, whose default scales it takes). See the module doc.
    """
    from .noise import group_of
    keys = tuple(measured)
    S = len(seed_features)
    if S < 1:
        raise ValueError("synthetic_likelihood needs the features of at least one seed")
    # estimate_noise checks every key on every seed and sets the scales by the noise module's rules
    nz = estimate_noise(seed_features, measured, measurement_noise, scales=scales, rel_floor=rel_floor)
    X = np.array([[f[k] for k in keys] for f in seed_features], dtype=float)
    y = np.array([measured[k] for k in keys], dtype=float)
    m = dict(measurement_noise or {})
    mvec = np.array([float(m.get(k, 0.0)) for k in keys])
    spec = np.array([k not in m for k in keys])
    scale = np.array([nz.scale[k] for k in keys])
    groups = np.array([group_of(k) for k in keys])
    sigma, a = _seed_sigma(X, scale, groups, rel_floor)
    C = _predictive(sigma, S, spec, mvec)
    return SyntheticLikelihood(keys, X.mean(axis=0), sigma, C, y, float(S - 1) if S > 1 else math.inf,
                               float(a), S, spec, mvec, scale, groups, _null_sigma([X], scale, groups, rel_floor),
                               X, rel_floor)


def _fit_projection(jac: np.ndarray | None, weights: np.ndarray) -> np.ndarray:
    """H (K, K): the linearised fit removes H e from e = model - data (raw units), H the weighted
    least-squares projection on the Jacobian's columns (weights 1 / sigma of the fit's residuals)."""
    K = weights.size
    if jac is None or jac.size == 0 or not np.any(jac):
        return np.zeros((K, K))
    Q = linalg.orth(jac * weights[:, None])
    return (Q @ Q.T) * (weights[None, :] / weights[:, None])


def _draws(like: SyntheticLikelihood, H: np.ndarray, n_fit: int, n_fresh: int, n_draws: int, rng,
           refit: bool, shift: np.ndarray | None = None) -> np.ndarray:
    """d2 of ``n_draws`` replays of fit + fresh evaluation under N(shift, Sigma) (module doc), drawn
    in standardised units z = x / scale (`scaled_cholesky`; d2 does not depend on the units)."""
    K = len(like.keys)
    d = like.scale
    sn = like.sigma_null / np.outer(d, d)
    jitter = 1e-12 * float(np.trace(sn)) / K
    L = linalg.cholesky(sn + jitter * np.eye(K), lower=True)
    m = like.measurement / d
    Hz = H * d[None, :] / d[:, None]          # the same projection acting on z
    Xf = rng.standard_normal((n_draws, n_fresh, K)) @ L.T
    ey = (rng.standard_normal((n_draws, K)) @ L.T) * like.spec + rng.standard_normal((n_draws, K)) * m
    if shift is not None:
        ey = ey - shift / d      # the data sit at mean - shift: the model misses them by ``shift``
    if refit:
        e_fit = rng.standard_normal((n_draws, n_fit, K)) @ L.T
        e = Xf.mean(axis=1) - ey - (e_fit.mean(axis=1) - ey) @ Hz.T
    else:
        e0 = Xf.mean(axis=1) - ey
        e = e0 - e0 @ Hz.T
    sig, _ = _seed_sigma(Xf, np.ones(K), like.groups, like.rel_floor)
    C = _predictive(sig, n_fresh, like.spec, m)
    w = np.linalg.solve(np.linalg.cholesky(C), e[..., None])[..., 0]
    return np.sum(w**2, axis=-1)


def gate(fresh: SyntheticLikelihood, *, jacobian: np.ndarray | None = None, weights: np.ndarray | None = None,
         n_fit_seeds: int | None = None, refit: bool = True, n_draws: int = N_DRAWS, alpha: float = ALPHA,
         seed: int = 0, fit_seed_features: Sequence[Mapping[str, float]] | None = None) -> dict:
    """Is the fit consistent with the noise? The simulated-null test of the module doc.

    fresh : the synthetic likelihood at the fitted point from seeds the fit never used (``refit``
    True), or from the fit's own seeds (``refit`` False). jacobian : (K, p) d model / d u of the
    fitted parameters in raw units (None: nothing fitted). weights : (K,) 1 / sigma of the fit's
    residuals (default 1). n_fit_seeds : seeds the fit averaged (default fresh.n_seeds).
    fit_seed_features : the fit's own seeds at the fitted point (cached runs), which join the fresh
    ones in the covariance the null is drawn from (more degrees of freedom for its modes).
    Returns {"statistic" (d2), "p_value", "adequate" (p > alpha), "weak" (alpha < p <= 2 alpha or
    too few seeds), "alpha", "null_mean", "null_q95", "n_draws", "n_seeds", "size_ok" (n_seeds >=
    MIN_GATE_SEEDS), "test": "simulated", "dof" (keys), "note"}.
    """
    K = len(fresh.keys)
    S = fresh.n_seeds
    if S < GATE_MIN_SEEDS:
        # two centred seeds are opposite vectors: their covariance has one direction and Ledoit-Wolf's
        # shrinkage is then exactly 0, so C is that direction plus the floor and d2 is meaningless
        raise ValueError(f"the gate needs at least {GATE_MIN_SEEDS} seeds (two give a degenerate covariance), "
                         f"got {S}")
    w = np.ones(K) if weights is None else np.asarray(weights, dtype=float)
    H = _fit_projection(None if jacobian is None else np.asarray(jacobian, dtype=float), w)
    d2 = fresh.mahalanobis()
    if fit_seed_features:
        Xfit = np.array([[f[k] for k in fresh.keys] for f in fit_seed_features], dtype=float)
        fresh = dataclasses.replace(fresh, sigma_null=_null_sigma(
            [fresh.seeds, Xfit], fresh.scale, fresh.groups, fresh.rel_floor))
    null = _draws(fresh, H, int(n_fit_seeds or S), S, n_draws, np.random.default_rng(seed), refit)
    p = float((1 + np.sum(null >= d2)) / (n_draws + 1))
    size_ok = S >= MIN_GATE_SEEDS
    verdict = "consistent with the noise" if p > alpha else "not consistent with the noise"
    note = (f"d2 = {d2:.1f} over {K} residuals against {n_draws} simulated draws of the fitted noise model "
            f"(mean {null.mean():.1f}, 95 % quantile {np.quantile(null, 0.95):.1f}): p = {p:.3g}, {verdict}")
    if not size_ok:
        note += (f"; with {S} seeds this gate's false-alarm rate is not shown to stay near its nominal "
                 f"{100 * alpha:g} % (measured from {MIN_GATE_SEEDS} seeds on: docs/loop_error_rates.md)")
    weak = bool(alpha < p <= 2 * alpha or not size_ok)
    return {"statistic": d2, "p_value": p, "adequate": bool(p > alpha), "weak": weak, "alpha": alpha,
            "null_mean": float(null.mean()), "null_q95": float(np.quantile(null, 0.95)), "n_draws": n_draws,
            "n_seeds": S, "size_ok": size_ok, "test": "simulated", "dof": K, "chi2": d2, "note": note}


#: the error an "adequate" verdict must be able to see: the model off by this fraction of every measured
#: feature (a gross error for any of these tests), and the least probability of seeing it; a choice of
#: what "adequate" promises, not tuned to any data set
GROSS_ERROR = 0.25
MIN_POWER = 0.5


def gate_power(fresh: SyntheticLikelihood, shift: np.ndarray, *, jacobian: np.ndarray | None = None,
               weights: np.ndarray | None = None, alpha: float = ALPHA, n_draws: int = 400,
               n_seeds: int | None = None, seed: int = 2, refit: bool = True) -> float:
    """The probability that the gate rejects a model that misses the data by ``shift`` (K,) in raw units
    (the part of it the fitted parameters can absorb, along the Jacobian, is absorbed first, as a fit would),
    with ``n_seeds`` fit and fresh seeds (default the present S); simulated by the gate's replay. refit:
    as `gate`'s (False for a model judged on its own seeds, nothing fitted: ``liquefy compare``)."""
    K = len(fresh.keys)
    w = np.ones(K) if weights is None else np.asarray(weights, dtype=float)
    H = _fit_projection(None if jacobian is None else np.asarray(jacobian, dtype=float), w)
    rng = np.random.default_rng(seed)
    S = int(n_seeds or fresh.n_seeds)
    null = _draws(fresh, H, S, S, n_draws, rng, refit)
    alt = _draws(fresh, H, S, S, n_draws, rng, refit, shift=np.asarray(shift, dtype=float))
    return float(np.mean(alt > np.quantile(null, 1 - alpha)))


def gross_error_power(fresh: SyntheticLikelihood, **kw) -> float:
    """`gate_power` against :data:`GROSS_ERROR` of every measured feature: the model above the data on
    half the keys and below on the other half (alternating, so the error is not a common scale that a
    parameter absorbs). Low (below :data:`MIN_POWER`) when the model's own scatter between packings is as
    large as the data: then "adequate" would say nothing."""
    sign = np.where(np.arange(len(fresh.keys)) % 2 == 0, 1.0, -1.0)
    return gate_power(fresh, GROSS_ERROR * np.abs(fresh.measured) * sign, **kw)


def with_power(g: dict, fresh: SyntheticLikelihood, **kw) -> dict:
    """The gate dict ``g`` with what its pass is worth: for a pass, "gross_error_power"
    (`gross_error_power` of ``fresh``, keywords as `gate_power`'s) and a "verdict" of "these data
    cannot decide" instead of "adequate" when that power is below :data:`MIN_POWER` (the reason in its
    note too) or when the gate's p is within a factor 2 above alpha. Every command (compare, diagnose,
    calibrate) says a pass in these words; diagnose adds how many seeds would decide."""
    g = dict(g)
    if not g["adequate"]:
        g["verdict"] = "inadequate"
        return g
    alpha = g.get("alpha", ALPHA)
    g["gross_error_power"] = power = gross_error_power(fresh, alpha=alpha, **kw)
    if g["p_value"] <= 2 * alpha:      # as diagnose says it (liquefy diagnose also estimates the seeds)
        g["verdict"] = (f"these data cannot decide: the gate's p = {g['p_value']:.3g} is within a factor 2 of "
                        "alpha; liquefy diagnose estimates the seeds that would decide")
    elif power < MIN_POWER:
        g["verdict"] = (f"these data cannot decide: the model's scatter between packings is so large that the gate "
                        f"would see an error of {100 * GROSS_ERROR:.0f} % on every feature only with probability "
                        f"{power:.2f} (p = {g['p_value']:.3g}); more particles per sample, which narrow that "
                        "scatter, would")
        g["note"] += (f"; but it would see an error of {100 * GROSS_ERROR:.0f} % on every feature only with "
                      f"probability {power:.2f}: the model's scatter between packings is too large for a pass to "
                      "say much")
    else:
        g["verdict"] = "adequate"
    return g


def with_outcomes(g: dict, mixed: Sequence[str]) -> dict:
    """The gate dict ``g`` with the model's split outcomes ``mixed`` (e.g. "liquefies on 2 of 4 packings
    in q25", `liquefy.calibrate.loop.mixed_outcomes`): a pass then becomes "these data cannot decide".
    The synthetic likelihood is a normal model of the features' spread between packings; a test that
    liquefies on some packings and not on others spreads them in two clusters, whose wide covariance
    lets data anywhere between them pass (a model that liquefies on half its packings "fits" data that
    never liquefy). A failed gate stands: it rejects even the wide spread."""
    g = dict(g)
    g["mixed_outcomes"] = list(mixed)
    if g["adequate"] and mixed:
        g["verdict"] = ("these data cannot decide: the model's packings disagree in kind (" + "; ".join(mixed)
                        + "), a spread in two clusters that the likelihood's normal model cannot represent; larger "
                        "samples, whose packings disagree less, or tests where the outcome is not in doubt, would")
        g["note"] += "; but the model's packings disagree in kind (" + "; ".join(mixed) + ")"
    return g


def verdict_of(adeq: Mapping) -> str:
    """An adequacy dict in words: its "verdict" (`with_power`), else "adequate" / "inadequate" (the
    chi-square/F test of too few seeds, whose pass has no power attached)."""
    return adeq.get("verdict") or ("adequate" if adeq["adequate"] else "inadequate")


SEED_LADDER = (4, 6, 8, 12, 16, 24, 32, 48, 64)   #: seed counts `seeds_to_decide` tries
#: the most fresh seeds diagnose runs at the gate's second look (MODEL.toml [diagnose] max_seeds): the
#: cost cap of a look, four times the four seeds of the examples; not a statistical threshold
MAX_SEEDS = 16


def seeds_to_decide(fresh: SyntheticLikelihood, *, jacobian: np.ndarray | None = None,
                    weights: np.ndarray | None = None, alpha: float = ALPHA, power: float = 0.8,
                    n_draws: int = 400, seed: int = 1) -> int | None:
    """About how many seeds would let the gate decide the misfit at hand: the smallest S' of
    SEED_LADDER above the present S at which the gate rejects with probability ``power`` when the
    model misses the data by the observed misfit's systematic part.

    The systematic part is the observed residual shrunk so that its d2 is the observed d2 less the
    null's mean (the plug-in effect; a post-hoc power of this kind is itself uncertain, so the
    answer is "about"). Simulated with `gate`'s replay at each S'. None when no S' up to 64 reaches
    the power: the measured specimen's own scatter (one packing), which more model seeds do not
    reduce, then dominates; repeated tests (measurement noise) would decide instead.
    """
    K = len(fresh.keys)
    w = np.ones(K) if weights is None else np.asarray(weights, dtype=float)
    H = _fit_projection(None if jacobian is None else np.asarray(jacobian, dtype=float), w)
    rng = np.random.default_rng(seed)
    S = fresh.n_seeds
    null0 = _draws(fresh, H, S, S, n_draws, rng, True)
    d2 = fresh.mahalanobis()
    excess = max(d2 - float(null0.mean()), 0.0)
    if excess <= 0:
        return None
    shift = fresh.residual * math.sqrt(excess / d2)
    for s2 in (s for s in SEED_LADDER if s > S):
        null = _draws(fresh, H, s2, s2, n_draws, rng, True)
        alt = _draws(fresh, H, s2, s2, n_draws, rng, True, shift=shift)
        if np.mean(alt > np.quantile(null, 1 - alpha)) >= power:
            return s2
    return None
