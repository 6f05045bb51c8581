"""An analytic stand-in for the DEM in the calibrate tests: features = f(theta) + hidden effects.

Three "drained tests" at sigma3 = 100, 200, 300 kPa (s = 1, 2, 3), five features each
(q_peak [kPa], phi_peak [deg], eps_peak [-], dil_max [-], e50 [MPa]). Base parameters:
friction_deg in [10, 50] (lin), young in [1e8, 5e9] Pa (log). Effects (off = 0):
rolling k_r (raises phi_peak, less at high pressure, and dilatancy), cohesion c (adds a constant
to q_peak, raises phi_peak most at low pressure), viscous eta_v (raises eps_peak only) and
rolling_twin (the same signature as rolling, for the identifiability test). "hertz" is a
replacement candidate (e50 grows as s**(1/3) instead of s**(1/2)).

Seed noise: each seed multiplies every feature by (1 + REL * z) with z ~ N(0, 1) drawn from the
seed alone, the same for every parameter set (common random numbers, as DEM packings are).
"""
from __future__ import annotations

import math

import numpy as np

from liquefy.calibrate.measurements import FreeParam

SIGMAS = {"s100": 1.0, "s200": 2.0, "s300": 3.0}
VALIDATION = {"s50": 0.5, "s400": 4.0}   # held-out tests (never fitted)
FEATURES = ("q_peak", "phi_peak", "eps_peak", "dil_max", "e50")
REL = 0.02
MODEL_SEEDS = (1, 2, 3, 4)
BASE_FREE = (FreeParam("friction_deg", 10.0, 50.0), FreeParam("young", 1e8, 5e9, "log"))
EFFECT_PARAMS = {
    "rolling": (FreeParam("k_r", 0.05, 1.0, off=0.0),),
    "rolling_twin": (FreeParam("k_r2", 0.05, 1.0, off=0.0),),
    "cohesion": (FreeParam("cohesion", 0.1, 2.0, off=0.0),),
    "viscous": (FreeParam("eta_v", 0.1, 1.0, off=0.0),),
    "hertz": (),
}


def exact(params: dict, effects=(), sigmas=SIGMAS) -> dict[str, float]:
    """Noise-free features, keys 'test/feature'."""
    fr = params["friction_deg"]
    E = params["young"] / 1e9
    kr = params.get("k_r", 0.0) if "rolling" in effects else 0.0
    kr += params.get("k_r2", 0.0) if "rolling_twin" in effects else 0.0
    c = params.get("cohesion", 0.0) if "cohesion" in effects else 0.0
    ev = params.get("eta_v", 0.0) if "viscous" in effects else 0.0
    ex = 1.0 / 3.0 if "hertz" in effects else 0.5
    out = {}
    for t, s in sigmas.items():
        phi = 0.6 * fr + 12.0 + 14.0 * kr * (1.1 - 0.2 * s) + 6.0 * c / s
        out[f"{t}/phi_peak"] = phi
        out[f"{t}/q_peak"] = 100.0 * s * 2 * math.sin(math.radians(phi)) / (1 - math.sin(math.radians(phi))) + 20 * c
        out[f"{t}/eps_peak"] = 0.02 * E ** -0.3 * s ** 0.2 + 0.01 * ev
        out[f"{t}/dil_max"] = 0.2 + 0.004 * fr + 0.25 * kr * s ** 0.5
        out[f"{t}/e50"] = 50.0 * E ** 0.5 * s ** ex
    return out


def _z(seed: int, keys) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal(len(keys))


def seed_features(params: dict, seed: int, effects=(), sigmas=SIGMAS) -> dict[str, float]:
    """Features of one 'packing' (seed)."""
    f = exact(params, effects, sigmas)
    keys = sorted(f)
    z = _z(seed, keys)
    return {k: f[k] * (1.0 + REL * zi) for k, zi in zip(keys, z)}


def mean_features(params: dict, effects=(), seeds=MODEL_SEEDS, sigmas=SIGMAS) -> dict[str, float]:
    fs = [seed_features(params, s, effects, sigmas) for s in seeds]
    return {k: float(np.mean([f[k] for f in fs])) for k in fs[0]}


class Model:
    """evaluate_many of the model with ``effects``; counts calls and parameter sets."""

    def __init__(self, effects=(), seeds=MODEL_SEEDS, sigmas=SIGMAS):
        self.effects, self.seeds, self.sigmas = tuple(effects), tuple(seeds), dict(sigmas)
        self.calls, self.evals = 0, 0

    def __call__(self, plist):
        self.calls += 1
        self.evals += len(plist)
        return [mean_features(p, self.effects, self.seeds, self.sigmas) for p in plist]


def data(params: dict, effects=(), seed: int = 1001, sigmas=SIGMAS) -> dict[str, float]:
    """A 'measurement': one realisation on a packing that is none of the model's seeds."""
    return seed_features(params, seed, effects, sigmas)


# --- a stand-in with DEM-like noise on the 46-key layout of tests/test_loop.py -----------------
# Two drained tests (s50, s200), each with 7 features and two curves (q, volumetric_strain) at 8
# grid points: 2 x (7 + 16) = 46 residual keys, in SI units as a DEM run gives them (q and e50 in Pa,
# strains as fractions: variances up to 20 orders apart, as the loop's covariances must handle).
# Noise per seed (packing), in units of REL_DEM of each key's scale: correlation CURVE_CORR ** |i - j|
# between points i, j of one curve, a packing mode shared by every key of both tests (one cloud
# consolidated at each pressure) carrying MODE_SHARE of the variance; a share CHAOTIC of it is redrawn for every parameter set (a DEM run is chaotic: a
# change of 1e-12 in a parameter changes a small sample's curve by its seed scatter), the rest is the
# packing's own (common random numbers).
LAYOUT_TESTS = {"s50": 0.5, "s200": 2.0}
LAYOUT_FEATURES = ("q_peak", "eps_peak", "dil_max", "e50", "q_end", "dil_end", "eps_dil")
LAYOUT_CURVES = ("q", "volumetric_strain")
N_GRID = 8
REL_DEM, CURVE_CORR, MODE_SHARE, CHAOTIC = 0.03, 0.9, 0.5, 0.5
FRICTION = FreeParam("friction_deg", 10.0, 60.0)
ROLLING = FreeParam("k_r", 0.05, 1.0, off=0.0)
DECOY = FreeParam("k_d", 0.05, 1.0, off=0.0)


def layout_exact(params: dict, effects=(), tests=LAYOUT_TESTS) -> dict[str, float]:
    """Noise-free features of the 46-key layout. friction_deg: the base's parameter; "rolling"
    (k_r) raises strength most at low pressure and the dilatancy; "decoy" (k_d) raises the stiffness
    and the peak strain (a signature of its own, partly like friction's)."""
    fr = params["friction_deg"]
    kr = params.get("k_r", 0.0) if "rolling" in effects else 0.0
    kd = params.get("k_d", 0.0) if "decoy" in effects else 0.0
    out = {}
    for t, s in tests.items():
        phi = math.radians(0.6 * fr + 12.0 + 8.0 * kr * (1.1 - 0.3 * s))
        K = (1 + math.sin(phi)) / (1 - math.sin(phi))
        q_peak = 100e3 * s * (K - 1.0)          # Pa, as the loop sees a DEM run's q
        eps_peak = 0.02 * s**0.2 * (1.0 + 0.5 * kd)
        dil = 0.2 + 0.004 * fr + 0.25 * kr * s**0.5
        f = {"q_peak": q_peak, "eps_peak": eps_peak, "dil_max": dil, "e50": 50e6 * s**0.5 * (1 + 0.4 * kd),
             "q_end": 0.8 * q_peak * (1 - 0.2 * kr), "dil_end": 0.5 * dil, "eps_dil": 0.01 + 0.0002 * fr}
        out.update({f"{t}/{k}": v for k, v in f.items()})
        for i in range(N_GRID):
            e = 0.05 * (i + 1) / N_GRID
            out[f"{t}/q@{i}"] = q_peak * math.tanh(e / eps_peak)
            out[f"{t}/volumetric_strain@{i}"] = 0.004 * math.tanh(e / 0.005) - 0.1 * dil * e
    return out


def _layout_scale(f: dict) -> np.ndarray:
    """A key's noise scale: |value| for a feature, its curve's largest |value| for a curve point."""
    keys = list(f)
    sc = np.array([abs(f[k]) for k in keys])
    curve = [k.split("@")[0] if "@" in k else None for k in keys]
    for c in set(curve) - {None}:
        sel = np.array([x == c for x in curve])
        sc[sel] = sc[sel].max()
    return sc


def layout_correlation(keys, curve_corr=CURVE_CORR, mode_share=MODE_SHARE) -> np.ndarray:
    """Correlation of the seed noise over ``keys`` (see above)."""
    n = len(keys)
    R = np.eye(n)
    for a in range(n):
        for b in range(n):
            ka, kb = keys[a], keys[b]
            if a != b and "@" in ka and ka.split("@")[0] == kb.split("@")[0]:
                R[a, b] = curve_corr ** abs(int(ka.split("@")[1]) - int(kb.split("@")[1]))
    return mode_share + (1.0 - mode_share) * R


class DEMLike:
    """The 46-key stand-in with DEM-like noise; ``per_seed`` and ``evaluate_many`` as the loop's."""

    def __init__(self, rel=REL_DEM, curve_corr=CURVE_CORR, mode_share=MODE_SHARE, chaotic=CHAOTIC):
        self.rel, self.chaotic = rel, chaotic
        self.keys = list(layout_exact({"friction_deg": 30.0}))
        self.L = np.linalg.cholesky(layout_correlation(self.keys, curve_corr, mode_share))
        self.runs = 0

    def _z(self, *entropy) -> np.ndarray:
        return self.L @ np.random.default_rng(list(entropy)).standard_normal(len(self.keys))

    def seed(self, params: dict, seed: int, effects=()) -> dict[str, float]:
        f = layout_exact(params, effects)
        # the chaotic part is keyed by the parameter values themselves, as a DEM run would be
        h = [int(abs(hash(round(float(params[k]), 12))) % 2**31) for k in sorted(params)]
        z = math.sqrt(1 - self.chaotic) * self._z(seed) + math.sqrt(self.chaotic) * self._z(seed, *h)
        sc = _layout_scale(f)
        self.runs += 1
        return {k: f[k] + self.rel * s * zi for k, s, zi in zip(self.keys, sc, z)}

    def per_seed(self, params: dict, seeds, effects=()) -> list[dict]:
        return [self.seed(params, s, effects) for s in seeds]

    def evaluate_many(self, seeds, effects=()):
        def ev(plist):
            out = []
            for p in plist:
                fs = self.per_seed(p, seeds, effects)
                out.append({k: float(np.mean([f[k] for f in fs])) for k in self.keys})
            return out
        return ev

    def data(self, params: dict, seed: int, effects=()) -> dict[str, float]:
        """A 'measurement': one packing the model never uses, its chaotic part its own."""
        return self.seed(params, seed, effects)
