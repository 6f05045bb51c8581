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
