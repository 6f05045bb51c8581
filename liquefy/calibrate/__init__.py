"""calibrate: compare a DEM model with measurements, see where it fails, find the missing effect.

The loop above every protocol. It imports the protocols (src3d, liquefy) and fabric; none of them
imports it. The curve features it compares (:mod:`liquefy.features`) sit below the protocols.

measurements : read and check MEASUREMENTS.toml and MODEL.toml.
noise        : model noise from the seed scatter, measurement noise, chi-square adequacy, curves.
fit          : bounded least squares of noise-scaled residuals with batched evaluations.
diagnose     : which effect is missing: signatures, predicted and confirmed errors, BIC ranking.
executor     : batches of independent jobs through a process pool or Dask, cached on disk.
report       : summary.json, report.md, the terminal table and the PNG figures (import
               ``liquefy.calibrate.report`` itself: it loads matplotlib).
"""
from .diagnose import Candidate, diagnose
from .executor import Executor, Job, job_key
from .fit import FitResult, fit, from_unit, to_unit
from .measurements import (FreeParam, Measurements, MeasurementError, ModelSpec, TestSpec,
                           read_measurements, read_model)
from .noise import Noise, adequacy, estimate_noise, nrmse, resample

__all__ = [
    "Candidate", "diagnose", "Executor", "Job", "job_key", "FitResult", "fit", "from_unit", "to_unit", "FreeParam", "Measurements",
    "MeasurementError", "ModelSpec", "TestSpec", "read_measurements", "read_model", "Noise", "adequacy",
    "estimate_noise", "nrmse", "resample",
]
