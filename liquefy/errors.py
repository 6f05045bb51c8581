"""Errors raised by liquefy and the parameter check every module uses."""
from __future__ import annotations

import difflib
import math
import numbers

import numpy as np


class SimulationBlowUp(RuntimeError):
    """The integration produced non-finite values or an unphysical overlap."""


class RunFailed(RuntimeError):
    """A DEM test that could not be completed for its inputs (a consolidation that did not converge)."""


def check_range(name: str, value, low: float, high: float, low_open: bool = False, high_open: bool = False):
    """Raise ValueError naming ``name``, its value and the allowed range if value is outside it.

    A value must be a real number (an int, a float or a numpy scalar; not a bool or a string).
    NaN is outside every range; +/-inf only inside a range that is closed at that infinite bound
    (``high=math.inf`` with ``high_open=False``: the parameter means "unlimited" there, as YADE's
    etaTwist < 0 does); ranges of parameters for which infinity means nothing are open there.
    Returns the value as float when it is inside.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) and not ((v == high and not high_open) or (v == low and not low_open)):
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise ValueError(f"{name} = {value!r} is not finite; allowed range {lb}{low}, {high}{hb}")
    lo_ok = v > low if low_open else v >= low
    hi_ok = v < high if high_open else v <= high
    if math.isnan(v) or not (lo_ok and hi_ok):
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {lb}{low}, {high}{hb}")
    return v


def did_you_mean(words, choices) -> str:
    """" did you mean 'x'?" for the closest of ``choices`` to each of ``words`` (a string or a list;
    difflib's ratio >= 0.6), or "" when none is close. For the one-line errors of unknown keys,
    sections, kinds and names."""
    words = [words] if isinstance(words, str) else list(words)
    choices = [str(c) for c in choices]
    close = []
    for w in words:
        hit = difflib.get_close_matches(str(w), choices, n=1, cutoff=0.6)
        if hit and hit[0] not in close:
            close.append(hit[0])
    return f" did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
