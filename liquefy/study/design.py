"""Design points of a study: one at a time, full grid, Latin hypercube, Morris trajectories.

A design is a list of :class:`Point` (the values of every varied parameter); each point runs on
every seed of the study (:func:`runs`), so all points share the same prepared samples (common
random numbers: a difference between two points is not a difference of packings).

* ``oat``: the base point (every parameter at the base config's value), then each parameter
  alone at each of its values (values equal to the base value are the base point, not repeated);
  ``1 + sum(K_i)`` points for K_i non-base values of parameter i.
* ``grid``: every combination of the values, ``prod(K_i)`` points.
* ``lhs``: ``points`` points of a Latin hypercube (McKay, Beckman & Conover 1979) in the unit cube,
  ``scipy.stats.qmc.LatinHypercube``, mapped to each parameter's bounds and scale.
* ``morris``: ``trajectories`` one-at-a-time trajectories on a ``morris_levels`` grid (Morris 1991;
  ``SALib.sample.morris``, its default jump of levels / (2 (levels - 1))), ``trajectories (D + 1)``
  points; the elementary effects need the points in this order.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .spec import Study


@dataclass(frozen=True)
class Point:
    """One design point. index: its number in the design; values: {parameter name: value};
    varied: the parameter an oat point changes ("base" for the base point, None for other
    designs); unit: its coordinates in the unit cube (lhs, morris; None otherwise)."""

    index: int
    values: dict
    varied: str | None = None
    unit: tuple | None = None


@dataclass(frozen=True)
class Run:
    """One DEM run: a design point on one seed. run_id: "<point>-s<seed>"."""

    point: Point
    seed: int

    @property
    def run_id(self) -> str:
        return f"{self.point.index:04d}-s{self.seed}"


def points(study: Study) -> list[Point]:
    """The design points of a study (module docstring)."""
    ps = study.parameters
    base = {p.name: p.base for p in ps}
    if study.design == "oat":
        out = [Point(0, dict(base), "base")]
        for p in ps:
            for v in p.value_list():
                if v != p.base:
                    out.append(Point(len(out), {**base, p.name: v}, p.name))
        return out
    if study.design == "grid":
        combos = itertools.product(*(p.value_list() for p in ps))
        return [Point(i, dict(zip([p.name for p in ps], c))) for i, c in enumerate(combos)]
    if study.design == "lhs":
        from scipy.stats import qmc
        u = qmc.LatinHypercube(d=len(ps), seed=study.design_seed).random(study.points)
    else:
        from SALib.sample import morris
        problem = {"num_vars": len(ps), "names": [p.name for p in ps], "bounds": [[0.0, 1.0]] * len(ps)}
        u = morris.sample(problem, study.trajectories, num_levels=study.morris_levels, seed=study.design_seed)
    return [Point(i, {p.name: p.from_unit(x) for p, x in zip(ps, row)}, None, tuple(float(x) for x in row))
            for i, row in enumerate(u)]


def runs(study: Study, pts: list[Point] | None = None) -> list[Run]:
    """Every (point, seed) pair, point by point."""
    pts = points(study) if pts is None else pts
    return [Run(pt, s) for pt in pts for s in study.seeds]


def run_config(study: Study, run: Run) -> dict:
    """The `liquefy run` config of one run: the base with the point's values and the seed, without
    the keys that do not change the physics (output folder, title, cache paths, checkpoints,
    the [compare] measurement), so that its hash identifies the run."""
    import copy

    cfg = copy.deepcopy(study.base)
    for p in study.parameters:
        p.apply(cfg, run.point.values[p.name])
    cfg.setdefault("sample", {})["seed"] = int(run.seed)
    for sec, key in (("test", "out"), ("test", "title"), ("sample", "cache"), ("sample", "limits_cache"),
                     ("engine", "checkpoint_every_s")):
        cfg.get(sec, {}).pop(key, None)
    cfg.pop("compare", None)
    return cfg


def check_points(study: Study, rs: list[Run]) -> None:
    """Check every run's config as `liquefy run` would, before any work is done; an error names
    the study file, the design point and the value."""
    from liquefy import protocols

    from .spec import StudyError

    spec = protocols.get(study.kind)
    seen = set()
    for r in rs:
        if r.point.index in seen:
            continue
        seen.add(r.point.index)
        try:
            spec.parse(run_config(study, r))
        except ValueError as exc:
            vals = ", ".join(f"{k} = {v:g}" for k, v in r.point.values.items())
            raise StudyError(f"{study.path}: design point {r.point.index} ({vals}): {exc}") from None


def unit_matrix(study: Study, pts: list[Point]) -> np.ndarray:
    """(P, D) coordinates of lhs / morris points in the unit cube."""
    return np.array([pt.unit for pt in pts], float)
