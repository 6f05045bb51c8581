"""Noise of the comparison, the adequacy test, and curve resampling.

Everything here works on *flat* mappings ``key -> float`` where a key names one residual:
``"s100/q_peak"`` (test / feature) or ``"s100/q@3"`` (test / curve column @ grid point). The group
of a key (`group_of`: ``"q_peak"``, ``"q"``) is what its noise is pooled over.

Noise model (per key i, SI units of the feature):

* seed scatter s_i: standard deviation (ddof = 1) of the feature over the model's seeds
  (packings). Seeds are few (2-4), so s_i alone has 1-3 degrees of freedom; by default the
  *relative* scatter s_i / scale_i is pooled over every key of the same group (the same feature in
  every test: pooled variance, dof = sum(n - 1)), which is the standard way to get a usable
  variance estimate from small replicates.
* floor: s_i <- sqrt(s_i**2 + (REL_FLOOR * scale_i)**2), with scale_i = max(|measured|,
  |model mean|) for features and the largest of those over the curve for a curve point
  ('test/column@i'), or what the caller passes in ``scales``. A feature with zero scatter (a peak that always sits at the same strain
  increment) would otherwise get zero noise and an infinite weight. REL_FLOOR = 1 % is a fixed
  convention (the order of the resolution of lab stresses and strains), never tuned to a data set.
* degrees of freedom of the noise: each group's pooled variance has nu_g = (n_seeds - 1) k_g
  (k_g keys); the chi-square sums residuals of every group, so its noise dof is the
  Welch-Satterthwaite combination (sum k_g)^2 / sum(k_g^2 / nu_g), not the smallest nu_g (which
  would make every misfit look consistent with the noise when one group has two keys).
* measurement noise m_i: given in the test's ``noise`` table, or estimated from repeated tests
  (`repeat_noise`). The lab specimen is itself one packing; when m_i is known it already holds
  that specimen scatter, so sigma_i**2 = m_i**2 + s_i**2 / n_seeds (the second term: uncertainty
  of the model mean). When m_i is unknown the lab specimen's scatter is estimated by the seeds:
  sigma_i**2 = s_i**2 (1 + 1 / n_seeds).

Curves: points of a curve are strongly autocorrelated; hundreds of points would inflate the
chi-square's degrees of freedom and outvote the features. Curves enter the residual at a few
points (`curve_grid`, default 8) on the common strain range.

Adequacy (`adequacy`): chi2 = sum r_i**2 with r_i = (model_i - measured_i) / sigma_i, dof =
residuals - fitted parameters. With a known noise chi2 ~ chi-square(dof); with a noise
estimated from nu degrees of freedom, (chi2 / dof) ~ F(dof, nu) (ratio of two independent
chi-squares over their dof), which is the robust default: a small nu widens the acceptance
instead of declaring every model inadequate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy import stats

from ..features import curve_grid, curve_points, resample  # noqa: F401 (the curve layer; re-exported)

__all__ = [
    "REL_FLOOR", "ALPHA", "Noise", "group_of", "estimate_noise", "declared_noise", "repeat_groups", "repeat_noise",
    "adequacy", "curve_grid", "resample", "nrmse", "curve_points",
]

REL_FLOOR = 0.01   #: noise floor relative to a key's scale (fixed convention, see module doc)
ALPHA = 0.05       #: significance level of the adequacy test and of "improves beyond the noise"


def group_of(key: str) -> str:
    """Pooling group of a residual key: 's100/q_peak' -> 'q_peak', 's100/q@3' -> 'q'."""
    return key.split("/", 1)[-1].split("@", 1)[0]


@dataclass(frozen=True)
class Noise:
    """Noise per residual key (SI units of the key's feature).

    sigma : total standard deviation used to scale residuals. seed : floored seed scatter.
    measurement : the measurement's own noise where known. mean : model mean over seeds.
    dof : degrees of freedom of the estimated variance (the smallest over groups; inf when every
    key's variance is known; 0 when there is one seed and the floor alone is used).
    n_seeds : seeds the scatter came from. scale : the key's scale of the floor (and of the pooling).
    """

    sigma: Mapping[str, float]
    seed: Mapping[str, float]
    measurement: Mapping[str, float]
    mean: Mapping[str, float]
    dof: float
    n_seeds: int
    scale: Mapping[str, float] | None = None


def estimate_noise(seed_features: Sequence[Mapping[str, float]], measured: Mapping[str, float],
                   measurement_noise: Mapping[str, float] | None = None, *,
                   scales: Mapping[str, float] | None = None, rel_floor: float = REL_FLOOR,
                   pool: bool = True, group: Callable[[str], str] = group_of) -> Noise:
    """Noise of every key of ``measured`` from the model's features on each seed.

    seed_features : one mapping per seed (same seeds for every evaluation: common random numbers).
    measured : key -> measured value. measurement_noise : key -> m_i (optional, partial).
    scales : key -> scale for the floor (default max(|measured|, |mean|), for curve points the
    maximum of that over their curve). pool : pool the
    relative seed variance per `group`. Returns `Noise` (see the module doc for the formulas).
    """
    n = len(seed_features)
    if n < 1:
        raise ValueError("estimate_noise needs the features of at least one seed")
    keys = list(measured)
    for k in keys:
        for j, f in enumerate(seed_features):
            if k not in f or not math.isfinite(f[k]):
                raise ValueError(f"seed {j}: feature {k!r} missing or not finite")
    vals = np.array([[f[k] for k in keys] for f in seed_features])  # (n_seeds, n_keys)
    mean = vals.mean(axis=0)
    var = vals.var(axis=0, ddof=1) if n > 1 else np.zeros(len(keys))
    meas = np.array([measured[k] for k in keys], dtype=float)
    scale = np.maximum(np.abs(meas), np.abs(mean))
    # a curve point's scale is its curve's amplitude, not its own value (near the start of a
    # curve every value is ~0 and a pointwise floor would give those points a huge weight)
    curve = np.array([k.split("@", 1)[0] if "@" in k else "" for k in keys])
    for c in set(curve) - {""}:
        sel = curve == c
        scale[sel] = scale[sel].max()
    if scales:
        scale = np.array([scales.get(k, s) for k, s in zip(keys, scale)])
    # a key with zero scale takes its group's median scale (then 1 in its SI unit if all are 0)
    groups = np.array([group(k) for k in keys])
    for g in set(groups):
        sel = groups == g
        nz = scale[sel][scale[sel] > 0]
        fill = float(np.median(nz)) if nz.size else 1.0
        scale[sel & (scale == 0)] = fill
    dof = math.inf if n > 1 else 0.0
    if pool and n > 1:
        rel = var / scale**2
        k_g, nu_g = [], []
        for g in set(groups):
            sel = groups == g
            var[sel] = rel[sel].mean() * scale[sel] ** 2   # equal n per key: pooled = mean
            k_g.append(int(sel.sum()))
            nu_g.append((n - 1) * int(sel.sum()))
        # the chi-square sums k_g residuals over each group's variance estimate (nu_g dof): its
        # effective noise dof is Welch-Satterthwaite's (Satterthwaite 1946, Biometrics Bull. 2:110)
        # for that combination, (sum k_g)^2 / sum(k_g^2 / nu_g); between the smallest nu_g (one
        # group dominates) and sum nu_g (all groups alike)
        k_g, nu_g = np.array(k_g, float), np.array(nu_g, float)
        dof = float(k_g.sum() ** 2 / np.sum(k_g**2 / nu_g))
    elif n > 1:
        dof = n - 1
    seed = np.sqrt(var + (rel_floor * scale) ** 2)
    mnoise = dict(measurement_noise or {})
    sig = np.empty(len(keys))
    for i, k in enumerate(keys):
        if k in mnoise:
            sig[i] = math.sqrt(mnoise[k] ** 2 + seed[i] ** 2 / n)
        else:
            sig[i] = seed[i] * math.sqrt(1.0 + 1.0 / n)
    if all(k in mnoise for k in keys):
        dof = math.inf  # the seed part only enters through the mean's uncertainty
    return Noise(dict(zip(keys, sig)), dict(zip(keys, seed)), {k: mnoise[k] for k in keys if k in mnoise},
                 dict(zip(keys, mean)), float(dof), n, dict(zip(keys, map(float, scale))))


def declared_noise(tests, keys) -> dict[str, float]:
    """Measurement noise the tests declare (their ``noise`` tables), for the residual ``keys``:
    'test/feature' takes noise[feature], a curve point 'test/column@i' takes noise[column].
    ``tests``: objects with name and noise (`liquefy.calibrate.measurements.TestSpec`)."""
    by = {t.name: t.noise for t in tests}
    out = {}
    for k in keys:
        test, _, rest = k.partition("/")
        name = rest.split("@", 1)[0]
        if name in by.get(test, {}):
            out[k] = float(by[test][name])
    return out


def repeat_groups(tests, rtol: float = 0.05) -> list[list[str]]:
    """Groups (>= 2 tests) of repeated tests: same kind, numeric conditions within ``rtol``
    (relative), equal non-numeric conditions. ``tests``: objects with name, kind, conditions."""
    groups: list[list] = []
    for t in tests:
        for g in groups:
            r = g[0]
            if r.kind != t.kind or set(r.conditions) != set(t.conditions):
                continue
            same = True
            for k, v in t.conditions.items():
                w = r.conditions[k]
                if isinstance(v, (int, float)) and isinstance(w, (int, float)):
                    same &= abs(v - w) <= rtol * max(abs(v), abs(w), 1e-300)
                else:
                    same &= v == w
            if same:
                g.append(t)
                break
        else:
            groups.append([t])
    return [[t.name for t in g] for g in groups if len(g) > 1]


def repeat_noise(groups: Sequence[Sequence[str]],
                 features: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """Measurement noise from repeated tests: for each group of test names, the standard
    deviation (ddof = 1) of each feature over the group, given to every test of the group.

    features : test name -> feature -> measured value. Returns flat keys 'test/feature' -> std.
    """
    out = {}
    for g in groups:
        common = set.intersection(*(set(features[t]) for t in g))
        for f in sorted(common):
            s = float(np.std([features[t][f] for t in g], ddof=1))
            for t in g:
                out[f"{t}/{f}"] = s
    return out


def adequacy(residuals, n_params: int, *, noise_dof: float = math.inf, alpha: float = ALPHA) -> dict:
    """Is the fit consistent with the noise? residuals : (n,) noise-scaled, r_i = (model - data)/sigma.

    Returns {"chi2", "dof", "p_value", "test" ("chi2" | "F"), "adequate" (p > alpha), "alpha",
    "weak" (the evidence either way is weak: p within [alpha/10, 2 alpha] or a noise estimate
    with fewer than 3 dof), "note"}. The chi-square's dof = n - n_params (>= 1).
    """
    r = np.asarray(residuals, dtype=float).ravel()
    dof = r.size - int(n_params)
    if dof < 1:
        raise ValueError(f"{r.size} residuals and {n_params} fitted parameters leave no degree of freedom")
    chi2 = float(r @ r)
    if math.isfinite(noise_dof) and noise_dof > 0:
        p, test = float(stats.f.sf(chi2 / dof, dof, noise_dof)), "F"
    else:
        p, test = float(stats.chi2.sf(chi2, dof)), "chi2"
    weak = bool(alpha / 10 <= p <= 2 * alpha or noise_dof < 3)
    verdict = "consistent with the noise" if p > alpha else "not consistent with the noise"
    note = (f"chi2 = {chi2:.1f} on {dof} dof ({test} test"
            + (f", noise dof {noise_dof:g}" if test == "F" else "") + f"): p = {p:.3g}, {verdict}")
    if noise_dof < 3:
        note += "; the noise rests on fewer than 3 dof (few seeds or the floor alone): evidence is weak"
    elif weak:
        note += f"; p is near alpha = {alpha}: evidence is weak"
    return {"chi2": chi2, "dof": dof, "p_value": p, "test": test, "adequate": bool(p > alpha),
            "alpha": alpha, "weak": weak, "note": note}


# --- curves ------------------------------------------------------------------------------------
def nrmse(y_model, y_measured) -> float:
    """Root-mean-square of (model - measured) divided by the measured range max - min [-]."""
    a = np.asarray(y_model, dtype=float)
    b = np.asarray(y_measured, dtype=float)
    rng = float(b.max() - b.min())
    if rng <= 0:
        raise ValueError("the measured curve has zero range: NRMSE undefined")
    return float(np.sqrt(np.mean((a - b) ** 2)) / rng)
