"""What the calibration loop needs to know of a test kind: its adapter.

A test kind is one module. It registers a :class:`liquefy.protocols.ProtocolSpec` for ``liquefy
run`` and, in the spec's ``adapter``, a :class:`LoopAdapter` for the compare / diagnose /
calibrate loop: the conditions a measured test of the kind gives (with their units and ranges),
the curve columns it must carry, how the DEM test runs on a consolidated sample and returns its
curves, the features of a curve set (the same function for the measurement and for the model),
the abscissae of the curve points, and the axes of its figures. The loop asks the adapter and
never switches on the kind, so a new kind is its module plus one entry-point line
(``[project.entry-points."liquefy.protocols"]``); see ``docs/test_kinds.md``.

This module sits below the protocols and above :mod:`liquefy.features` (pure numpy); it imports
nothing of the loop.

Conventions (as everywhere in liquefy): SI inside (Pa, fractions), compression and contraction
positive; curve columns are named as in MEASUREMENTS.toml (``axial_strain``, ``q``, ``p``,
``volumetric_strain``, ``cycle``, ``shear_strain``, ``pore_pressure``, ``axial_stress``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .features import curve_grid, curve_points

#: Curve points per curve (a few, so autocorrelated points do not outvote the scalar features).
CURVE_POINTS = 8
#: Most points of a curve a DEM job returns (the history is thinned evenly beyond it).
MAX_CURVE_POINTS = 400
#: Keys that set a test's initial density (exactly one of them is given).
DENSITY_KEYS = ("e0", "ID0", "compaction_friction_deg")


class ConditionError(ValueError):
    """A test's conditions or curve that its kind cannot use; ``key`` names the offending key."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class Condition:
    """A condition key of a measured test: unit ("Pa", "-" or None for a choice), the open range
    (low, high] for numbers (``closed``: [low, high]), the choices of a string, one line of meaning."""

    unit: str | None
    low: float = 0.0
    high: float = math.inf
    closed: bool = False
    choices: tuple = ()
    doc: str = ""


def thin(h: dict, keys, n_max: int = MAX_CURVE_POINTS) -> dict:
    """At most ``n_max`` evenly spaced rows of the history columns ``keys``, as lists."""
    n = len(h[keys[0]])
    idx = np.unique(np.linspace(0, n - 1, min(n, n_max)).round().astype(int)) if n else np.zeros(0, int)
    return {k: np.asarray(h[k], float)[idx].tolist() for k in keys}


def pick(loading: dict, keys) -> dict:
    """The entries of ``loading`` named in ``keys`` that are set (not None)."""
    return {k: loading[k] for k in keys if loading.get(k) is not None}


#: the key ("test/outcome") of a run's outcome among its features (`LoopAdapter.features`)
OUTCOME = "outcome"


class LoopAdapter:
    """The loop's view of one test kind (module docstring). Subclasses set the class attributes
    and override :meth:`run` and :meth:`features`; the rest has defaults that fit most kinds.

    Attributes
    ----------
    dim : dimension of its samples (None: ``conditions['dim']``, default ``default_dim``).
    stress_key : the condition that is the consolidation stress [Pa] ("sigma3" or "p0").
    columns : curve columns every measured test must carry; extra_columns : columns it may carry
        (written by :mod:`liquefy.calibrate.synthetic` too when the run returns them).
    conditions : kind-specific condition keys {name: :class:`Condition`} besides the stress and
        the density keys.
    residual_keys : the scalar features that enter the residual (each piece of information once).
    x_column, x_label, x_scale : the abscissa of the curve points, how a point's key writes it
        (``"{}%"``: ``q@2.5%``; ``"N={}"``: ``p_ratio@N=3``) and the factor from SI to the number
        written; x_limit_key : the MODEL.toml ``[loading]`` key that bounds it.
    curve_columns : the columns compared as curve points along ``x_column``.
    axes : figures of the loop, ((x column, y column, x label, y label, x scale, y scale), ...).
    loading_keys : the MODEL.toml ``[loading]`` keys a run of this kind takes.
    record_column : the column a measured test of the kind is logged along, which must advance
        with the loading (the axial strain of a shear test, the cycle count; None for a curve of
        stages such as an isotropic compression); checked by the reader with :meth:`record`.
    kfs_prefix : names of KFS database tests of this kind start with it (None: none).
    kfs_has_density : the KFS files of this kind give the initial density (e0, ID0).
    outcome_name : a response that either happens or not in a run of the kind ("liquefies"), with
        :meth:`outcome`; None for none. A model whose packings disagree on it spreads its features in two
        clusters, which the loop's normal likelihood cannot represent (`liquefy.calibrate.likelihood.
        with_outcomes`).
    """

    dim: int | None = 3
    default_dim: int = 3
    stress_key: str = "sigma3"
    columns: tuple = ()
    extra_columns: tuple = ()
    conditions: dict = {}
    residual_keys: tuple = ()
    x_column: str = "axial_strain"
    x_label: str = "{}%"
    x_scale: float = 100.0
    x_limit_key: str | None = "max_strain"
    curve_columns: tuple = ()
    axes: tuple = ()
    loading_keys: tuple = ("inertial_number", "strain_rate", "max_strain")
    kfs_prefix: str | None = None
    kfs_has_density: bool = False
    record_column: str | None = "axial_strain"
    #: fewest rows of a measured curve (None: the reader's rule for a record or a curve of stages)
    min_rows: int | None = None
    outcome_name: str | None = None

    # --- what a test of the kind is -------------------------------------------------------------
    def dim_of(self, conditions=None) -> int:
        """The sample dimension (``conditions['dim']`` where the kind takes it from the test)."""
        if self.dim is not None:
            return self.dim
        return int((conditions or {}).get("dim", self.default_dim))

    def stress_of(self, conditions) -> float:
        """The consolidation stress [Pa] of a test (its ``stress_key`` condition)."""
        if self.stress_key not in conditions:
            raise ConditionError(self.stress_key, f"missing: this test kind needs {self.stress_key} [Pa]")
        return float(conditions[self.stress_key])

    def check(self, conditions: dict, curve: dict) -> dict:
        """Kind-specific checks of a measured test's conditions against its curve; returns the
        conditions with what follows from the curve added. Raises :class:`ConditionError`."""
        self.stress_of(conditions)
        return conditions

    def record(self, curve: dict) -> dict:
        """The part of a measured curve the loop compares (all of it; an oedometer test: its first
        loading branch), {column: (M,) array}."""
        return curve

    def read_kfs(self, name: str) -> tuple[dict, dict]:
        """(conditions, curve) of the KFS database test ``name`` (SI), for ``kfs = "..."``."""
        raise ConditionError("kfs", f"the KFS database has no tests of this kind ({name!r})")

    # --- the DEM run ----------------------------------------------------------------------------
    def loading(self, model_loading: dict, curve: dict, grids: dict) -> dict:
        """The ``loading`` of a DEM job for a measured test: the MODEL.toml ``[loading]`` keys
        this kind takes, the strain bounded by the measured curve's (1 % beyond it)."""
        ld = pick(model_loading, self.loading_keys)
        if "max_strain" in self.loading_keys and self.x_column in curve:
            top = float(np.max(np.abs(curve[self.x_column])))   # extension strains are negative
            ld["max_strain"] = min(top, ld.get("max_strain", math.inf)) * 1.01
        return ld

    def cache_inputs(self) -> dict:
        """What a cached run of this kind depends on besides its arguments (a protocol default
        that changed what it computes); {} for none."""
        return {}

    def run(self, spec, sim, conditions: dict, loading: dict, stress: float, seed: int) -> dict:
        """The test on the consolidated sample ``sim`` (its law set, at ``stress`` [Pa]); returns
        {column: list} of the curves (at most :data:`MAX_CURVE_POINTS` rows)."""
        raise NotImplementedError(f"{type(self).__name__} does not say how its DEM test runs")

    def nrmse_axes(self) -> tuple:
        """The (x column, y column) pairs whose curve NRMSE the loop reports (default: every
        figure's axes)."""
        return tuple((a[0], a[1]) for a in self.axes)

    # --- features -------------------------------------------------------------------------------
    def x_of(self, conditions, curves) -> np.ndarray:
        """The abscissa of the curve points along the test (SI)."""
        return np.asarray(curves[self.x_column], float)

    def grids(self, curves: dict, x_max: float | None = None, conditions=None) -> dict:
        """Abscissae of the curve points of a measured test: {column: (CURVE_POINTS,) array}, within
        the measured range and up to ``x_max`` (the MODEL.toml bound of the run)."""
        g = curve_grid(self.x_of(None, curves), CURVE_POINTS, x_max)
        return {c: g for c in self.curve_columns}

    def curve_values(self, conditions, curves, column) -> np.ndarray:
        """The y values of the curve points of ``column`` (SI)."""
        return np.asarray(curves[column], float)

    def scalar_features(self, conditions, curves) -> dict:
        """Every scalar feature of a curve set {name: value} (reported and residual ones)."""
        return {}

    def outcome(self, scalars: dict) -> bool:
        """Whether a run shows :attr:`outcome_name`, from its :meth:`scalar_features` (only kinds that
        set it)."""
        raise NotImplementedError(f"{type(self).__name__} has no outcome")

    def features(self, name: str, conditions, curves: dict, grid: dict | None = None, outcome: bool = False) -> dict:
        """Flat features {"name/feature": value, "name/column@x": value} of one curve set (SI):
        the :attr:`residual_keys` of :meth:`scalar_features` and the curve points on ``grid``
        ({column: abscissae}, from :meth:`grids` of the measurement; None: none). Features not
        defined for a curve (NaN) are left out. outcome: also "name/outcome" (:data:`OUTCOME`, 1.0 or
        0.0: :meth:`outcome`) for a kind with an :attr:`outcome_name`; for a model run, never for a
        measurement (it is not compared)."""
        f = self.scalar_features(conditions, curves)
        out = {f"{name}/{k}": float(f[k]) for k in self.residual_keys
               if f.get(k) is not None and math.isfinite(f[k])}
        if grid:
            out.update(self.curve_features(name, conditions, curves, grid, f))
        if outcome and self.outcome_name:
            out[f"{name}/{OUTCOME}"] = float(self.outcome(f))
        return out

    def curve_features(self, name: str, conditions, curves: dict, grid: dict, scalars: dict) -> dict:
        """The curve points {"name/column@x": value} of :attr:`curve_columns` on ``grid``; scalars: the
        same curves' :meth:`scalar_features` (computed once, for a kind whose curve depends on them)."""
        x = self.x_of(conditions, curves)
        out = {}
        for col in self.curve_columns:
            if col in grid:
                out.update(curve_points(name, col, grid[col], x, self.curve_values(conditions, curves, col),
                                        self.x_label, self.x_scale))
        return out


def phi_2d(eta) -> float:
    """The friction angle [deg] of a stress ratio eta = q/p of discs: sin phi = eta / 2 (the Mohr
    circle of the in-plane stresses, p = (s1 + s2)/2, q = s1 - s2)."""
    return math.degrees(math.asin(min(1.0, max(-1.0, eta / 2.0))))
