"""Limit void ratios and relative density (report section 3.1.1, Eq. 1).

:class:`VoidRatioLimits` holds e_min / e_max of a sample type at a confining pressure (found by
:mod:`liquefy.limits`) and gives ID = (e_max - e) / (e_max - e_min) and its inverse; pass
``limits=`` to the compression functions (:mod:`liquefy.compression`, :mod:`liquefy.refd`) and ID
appears in every :class:`liquefy.compression.CompressionResult`.

Units: void ratio e = V_voids / V_solid [-], porosity n = e / (1 + e) [-], pressure [Pa].
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class VoidRatioLimits:
    """Limit void ratios of a sample type from isotropic compression (report section 3.1.1).

    e_min: void ratio after compression with friction ``friction_min_deg`` (0: densest) [-];
    e_max: after compression with friction ``friction_max_deg`` (loosest) [-];
    pressure: confining pressure of both [Pa]; n: number of particles; extra: free-form notes
    (seed, method, grading).
    """

    e_min: float
    e_max: float
    pressure: float
    n: int = 0
    friction_min_deg: float = 0.0
    friction_max_deg: float = 60.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.e_max > self.e_min:
            raise ValueError(f"e_max = {self.e_max} must exceed e_min = {self.e_min}")

    def relative_density(self, e):
        """ID = (e_max - e) / (e_max - e_min) [-] (report Eq. 1); arrays allowed."""
        return relative_density(e, self.e_min, self.e_max)

    def void_ratio(self, ID):
        """Void ratio of relative density ID: e = e_max - ID (e_max - e_min)."""
        return self.e_max - np.asarray(ID, dtype=float) * (self.e_max - self.e_min)

    def porosity(self, ID):
        """Porosity n = e / (1 + e) of relative density ID."""
        e = self.void_ratio(ID)
        return e / (1.0 + e)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "VoidRatioLimits":
        return cls(**d)

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=float))
        return path

    @classmethod
    def load(cls, path) -> "VoidRatioLimits":
        return cls.from_dict(json.loads(Path(path).read_text()))


def relative_density(e, e_min: float, e_max: float):
    """ID = (e_max - e) / (e_max - e_min) [-]; float for a scalar e."""
    if not e_max > e_min:
        raise ValueError(f"e_max = {e_max} must exceed e_min = {e_min}")
    out = (e_max - np.asarray(e, dtype=float)) / (e_max - e_min)
    return float(out) if out.ndim == 0 else out
