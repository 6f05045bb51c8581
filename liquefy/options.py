"""Config sections as dataclasses: one dataclass gives a section's keys, defaults, types and ranges.

A protocol's parameters are one dataclass whose fields are declared with :func:`option`. The same
class checks a Python call (``CyclicBiaxial(q_amp=-1)`` raises in ``__post_init__``) and a TOML
section (:func:`from_section`), so the runner and the functions cannot drift apart. An error
names the section, the key, the value and the allowed range or choices, e.g.
``[loading] q_amp = -1.0 is outside the allowed range (0.0, inf)``.

Use::

    @dataclass
    class MyLoading(Options):
        section: ClassVar[str] = "loading"
        rate: float = option(1.0, low=0.0, low_open=True, unit="1/s", doc="axial strain rate")

    MyLoading.from_section({"rate": 2.0})      # from a TOML table
    MyLoading(rate="2 1/s")                    # a key with a unit also takes a string with its unit
    MyLoading(rate=2.0).to_section()           # back to a table (round trip)
    describe(MyLoading)                        # keys, defaults, ranges, units, docs

Units: a field with a ``unit`` takes a number in that unit (SI; degrees for ``_deg`` keys; a
fraction for ``-``) or a string with its unit (``"100 kPa"``, ``"0.08 %"``), parsed by
:func:`liquefy.units.to_unit`. A field with ``plausible`` (:class:`liquefy.units.Plausible`) rejects
a bare number outside that range when the section is read from a config
(``from_section(..., check_plausible=True)``, as ``liquefy run`` does unless
``[test] allow_implausible = true``): ``sigma3 = 100`` is 100 Pa, almost surely meant as 100 kPa.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .errors import check_range, did_you_mean
from .sizes import check_text
from .units import CYCLIC_STRAIN, SOIL_STRESS, Plausible, implausible, to_unit

__all__ = ["Options", "option", "describe", "TestSection", "EngineSection", "MODEL_KEYS", "check_model_table",
           "SOIL_STRESS", "CYCLIC_STRAIN", "IMPLAUSIBLE_OVERRIDE"]

#: how a config runs anyway with a bare number its key finds implausible
IMPLAUSIBLE_OVERRIDE = "[test] allow_implausible = true"


def option(default=None, *, low: float | None = None, high: float | None = None, low_open: bool = False,
           high_open: bool = False, choices=None, type=None, unit: str = "", doc: str = "", factory=None,
           plausible: Plausible | None = None):
    """A dataclass field with its range (``low``/``high``, open or closed ends), or ``choices``, its
    value ``type`` (default: the type of ``default``; needed when the default is None), ``unit``
    (the unit a number is read in; a string with a unit is converted to it; "-" for a fraction) and
    one-line ``doc``. ``factory`` makes a mutable default (a list). ``plausible``: the range a bare
    number in a config must lie in (:data:`liquefy.units.SOIL_STRESS`, ...), else it is taken for
    a number in the wrong unit."""
    meta = {"low": low, "high": high, "low_open": low_open, "high_open": high_open,
            "choices": tuple(choices) if choices is not None else None,
            "type": type if type is not None else (None if default is None and factory is None
                                                    else builtins_type(default if factory is None else factory())),
            "unit": unit, "doc": doc, "plausible": plausible}
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def builtins_type(value):
    return bool if isinstance(value, bool) else value.__class__


def _coerce(where: str, name: str, value, meta):
    kind = meta.get("type")
    if value is None or kind is None:
        return value
    unit = meta.get("unit", "")
    if unit and kind is float:
        value = to_unit(value, unit, f"{where}{name}")
    elif unit and kind is list and not isinstance(value, (str, bytes)) and hasattr(value, "__iter__"):
        value = [to_unit(v, unit, f"{where}{name}") for v in value]
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{where}{name} = {value!r} must be true or false")
        return value
    if kind is int:
        if (isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real)
                or not math.isfinite(float(value)) or not float(value).is_integer()):
            raise ValueError(f"{where}{name} = {value!r} must be an integer")
        return int(value)
    if kind is float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ValueError(f"{where}{name} = {value!r} must be a number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            if hasattr(value, "__fspath__"):
                return str(value)
            raise ValueError(f"{where}{name} = {value!r} must be a string")
        return check_text(f"{where}{name}", value)
    if kind is list:
        if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
            raise ValueError(f"{where}{name} = {value!r} must be a list")
        return list(value)
    return value


@dataclass
class Options:
    """Base of every config section: checks and converts its fields after construction."""

    section: ClassVar[str] = ""

    def __post_init__(self):
        where = f"[{self.section}] " if self.section else ""
        for f in dataclasses.fields(self):
            meta = f.metadata
            if not meta:
                continue
            v = _coerce(where, f.name, getattr(self, f.name), meta)
            if v is not None:
                if meta["choices"] is not None and v not in meta["choices"]:
                    hint = did_you_mean(str(v), meta["choices"])
                    raise ValueError(f"{where}{f.name} = {v!r} must be one of {list(meta['choices'])}"
                                     + (f";{hint}" if hint else ""))
                if meta["low"] is not None or meta["high"] is not None:
                    lo = -math.inf if meta["low"] is None else meta["low"]
                    hi = math.inf if meta["high"] is None else meta["high"]
                    for x in (v if isinstance(v, list) else [v]):
                        check_range(f"{where}{f.name}", x, lo, hi, meta["low_open"], meta["high_open"])
            object.__setattr__(self, f.name, v)

    @classmethod
    def keys(cls) -> list[str]:
        return [f.name for f in dataclasses.fields(cls)]

    @classmethod
    def from_section(cls, table: dict | None, *, check_plausible: bool = False, **overrides):
        """The section from a TOML table; unknown keys are errors that list the allowed ones (and the
        closest one). check_plausible: a bare number outside its key's ``plausible`` range is an
        error (:meth:`implausible`)."""
        table = dict(table or {})
        table.update(overrides)
        bad = sorted(set(table) - set(cls.keys()))
        if bad:
            raise ValueError(f"unknown key(s) {bad} in [{cls.section}];{did_you_mean(bad, cls.keys())} "
                             f"allowed: {sorted(cls.keys())}")
        obj = cls(**table)  # types and ranges first: a value out of range is wrong in any unit
        if check_plausible:
            msg = cls.implausible(table)
            if msg:
                raise ValueError(msg)
        return obj

    @classmethod
    def implausible(cls, table: dict) -> str | None:
        """The message for the first bare number of ``table`` outside its key's ``plausible``
        range (a list: any of its numbers), or None."""
        for f in dataclasses.fields(cls):
            p = f.metadata.get("plausible") if f.metadata else None
            if p is None or f.name not in table:
                continue
            value = table[f.name]
            for v in (value if isinstance(value, list) else [value]):
                msg = implausible(f"[{cls.section}] {f.name}", v, f.metadata["unit"], p, IMPLAUSIBLE_OVERRIDE)
                if msg:
                    return msg
        return None

    def to_section(self) -> dict:
        """The section as a TOML-ready table (None values left out: they are the defaults)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)


def describe(cls) -> list[dict]:
    """Keys of a section: name, default, type, range or choices, unit and doc, in declaration order."""
    rows = []
    for f in dataclasses.fields(cls):
        m = f.metadata
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        rng = None
        if m.get("low") is not None or m.get("high") is not None:
            lo = -math.inf if m["low"] is None else m["low"]
            hi = math.inf if m["high"] is None else m["high"]
            rng = f"{'(' if m['low_open'] else '['}{lo:g}, {hi:g}{')' if m['high_open'] else ']'}"
        t = m.get("type")
        p = m.get("plausible")
        rows.append({"key": f.name, "default": default, "type": t.__name__ if t else None, "range": rng,
                     "choices": list(m["choices"]) if m.get("choices") else None, "unit": m.get("unit", ""),
                     "doc": m.get("doc", ""), "plausible": p})
    return rows


@dataclass
class TestSection(Options):
    """[test]: which test, where its output goes, the plot title."""

    section: ClassVar[str] = "test"
    kind: str = option("", type=str, doc="registered test kind (liquefy.protocols.kinds())")
    out: str | None = option(None, type=str, doc="output folder (default out/<config name>)")
    title: str | None = option(None, type=str, doc="plot title")
    allow_implausible: bool = option(False, doc="run even with a bare number implausible for its unit "
                                                "(e.g. a stress below 1 kPa: sigma3 = 100 is 100 Pa)")


@dataclass
class EngineSection(Options):
    """[engine]: integrator settings shared by every test."""

    section: ClassVar[str] = "engine"
    damping: float = option(0.2, low=0.0, high=1.0, high_open=True,
                            doc="YADE local (non-viscous) damping of the integrator; not the contact "
                                "dashpot, which is [model] damping")
    threads: int | None = option(None, type=int, low=1, high=4096, doc="numba threads")
    checkpoint_every_s: float = option(60.0, low=0.0, high=1e9, unit="s",
                                       doc="wall clock between checkpoints of `liquefy run` (0: only at stops)")
    timestep_rule: str | None = option(None, type=str, choices=("per_axis", "bound"),
                                       doc="critical time-step rule of every Simulation of the run (None: the default, "
                                           "per_axis; bound: the rule before, of the figures measured before the switch)")

    def apply_threads(self) -> None:
        """Set numba's thread count to ``threads`` (None: leave it as it is)."""
        if self.threads is not None:
            import numba
            numba.set_num_threads(self.threads)


def _model_keys() -> tuple:
    from .effects import SLOTS
    return (*SLOTS, "params")


#: keys of the [model] section: one per sub-model slot of the effect registry, and params
MODEL_KEYS = _model_keys()


def check_model_table(table) -> dict:
    """The ``[model]`` section checked for types before :class:`liquefy.laws.ContactModel` checks the
    names and ranges: a table whose slots (``MODEL_KEYS`` but ``params``) are strings and whose
    ``[model.params]`` is a table of numbers (not bools) or strings with a unit (``young = "500 MPa"``,
    converted to the parameter's unit). Returns it as a plain dict (params in their units)."""
    from . import effects

    if table is None:
        return {}
    if not isinstance(table, dict):
        raise ValueError(f"[model] must be a table, got {table!r}")
    bad = sorted(set(table) - set(MODEL_KEYS))
    if bad:
        raise ValueError(f"unknown key(s) {bad} in [model];{did_you_mean(bad, MODEL_KEYS)} "
                         f"allowed: {sorted(MODEL_KEYS)}")
    units = {p.name: p.unit for models in effects.registry().values() for e in models.values() for p in e.params}
    out = {}
    for key, value in table.items():
        if key == "params":
            if not isinstance(value, dict):
                raise ValueError(f"[model] params = {value!r} must be a table ([model.params])")
            params = {}
            for p, v in value.items():
                if isinstance(v, str) and p in units:
                    v = to_unit(v, units[p], f"[model.params] {p}")
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
                    raise ValueError(f"[model.params] {p} = {v!r} must be a number"
                                     + (f" in {units[p]} or a string with its unit" if p in units else ""))
                params[p] = v
            out[key] = params
        else:
            if not isinstance(value, str):
                raise ValueError(f"[model] {key} = {value!r} must be a sub-model name (a string)")
            out[key] = value
    return out
