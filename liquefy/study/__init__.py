"""Studies: ensembles of independent DEM runs around a base config (``liquefy study STUDY.toml --out DIR``).

A study is a base `liquefy run` config plus the parameters to vary (one at a time, a full grid, a
Latin hypercube or Morris trajectories) on a set of seeds. Every run is a job on the executor of
the calibration loop (:mod:`liquefy.calibrate.executor`: local processes or Dask, each run cached by the
hash of its config); prepared samples are shared by every point. Modules: :mod:`liquefy.study.spec` (the
study file), :mod:`liquefy.study.design` (points and runs), :mod:`liquefy.study.runs` (samples, one run, its
features), :mod:`liquefy.study.runner` (the whole study and its outputs), :mod:`liquefy.study.plots`,
:mod:`liquefy.study.tables`, :mod:`liquefy.study.sensitivity` (SALib), :mod:`liquefy.study.resistance` (the cyclic
resistance curve), :mod:`liquefy.study.cli`.
"""
from .runner import run_study
from .spec import Parameter, Study, StudyError, read_study

__all__ = ["run_study", "read_study", "Study", "Parameter", "StudyError"]
