"""Contact laws composed from named sub-models: the serialisable :class:`ContactModel`.

A :class:`ContactModel` is a plain description: one sub-model name per slot (normal, damping,
tangential, rolling, twisting, cohesion) plus a flat dict of parameters. The same description goes
in a TOML config, can be compared with another one, extended by one effect
(:meth:`ContactModel.with_effect`) and re-run. The sub-models, their parameters, formulas and
sources live in :mod:`liquefy.effects` (one module each); :func:`describe_submodels` lists them.
"""
from __future__ import annotations

import math
import numpy as np

from . import effects
from .effects import SLOTS
from .errors import did_you_mean


def describe_submodels() -> str:
    """Human-readable list of every slot, sub-model and parameter with default, unit and range."""
    return effects.describe()


class ContactModel:
    """A contact law: one sub-model per slot plus their parameters.

    Example: ``ContactModel(rolling="rolling", params={"young": 5e8, "friction_deg": 30})``.
    The slots are the rows of the slot table (:data:`liquefy.effects.base.SLOT_TABLE`; one keyword
    and one attribute each, ``model.rolling``); a slot not named takes its row's default sub-model
    ("none" for an optional one). Parameters not given take the sub-model's default; unknown names,
    unknown sub-models and out-of-range values raise ValueError naming the offender.
    ``stiffness_ratio`` is YADE's poisson for FrictMat (nu_c = ks/kn), a parameter of the
    ``linear`` normal law (``hertz`` takes the Mindlin stiffness from its ``poisson``).
    Immutable: :meth:`with_effect` gives a changed copy.
    """

    __slots__ = ("_names", "params")

    def __init__(self, params: dict | None = None, **slots):
        unknown = [k for k in slots if k not in SLOTS]
        if unknown:
            raise ValueError(f"unknown contact-model slot(s) {unknown};{did_you_mean(unknown[0], list(SLOTS))} "
                             f"slots are {list(SLOTS)}")
        names = {slot: slots.get(slot, effects.slot_row(slot).default) for slot in SLOTS}
        object.__setattr__(self, "_names", names)
        object.__setattr__(self, "params", dict(params or {}))
        self._check()

    def __getattr__(self, name):
        # slot names (model.rolling); the guard keeps unpickling and copying from recursing
        if name.startswith("_"):
            raise AttributeError(name)
        names = self._names
        if name in names:
            return names[name]
        if name in SLOTS:  # a slot added after this model was made: it takes the slot's default
            return effects.slot_row(name).default
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def __setattr__(self, name, value):
        raise AttributeError(f"a ContactModel is immutable (use with_effect or from_dict); cannot set {name!r}")

    def __eq__(self, other):
        if not isinstance(other, ContactModel):
            return NotImplemented
        return self.names() == other.names() and self.params == other.params

    __hash__ = None  # params is a dict

    def __repr__(self):
        slots = ", ".join(f"{k}={v!r}" for k, v in self.names().items())
        return f"ContactModel({slots}, params={self.params!r})"

    def __reduce__(self):
        return (_model_from_dict, (self.to_dict(),))

    def _check(self):
        allowed = {}
        for slot in SLOTS:
            e = effects.get(slot, getattr(self, slot))
            for p in e.params:
                allowed[p.name] = p
            for other, names in e.requires.items():
                if getattr(self, other) not in names:
                    raise ValueError(f"{slot} = {e.name!r} needs {other} = one of {list(names)}, "
                                     f"got {other} = {getattr(self, other)!r}")
        for key in self.params:
            if key not in allowed:
                everywhere = {p.name: (s, e.name) for s, models in effects.registry().items()
                              for e in models.values() for p in e.params}
                needs = (f" it is a parameter of {everywhere[key][0]} = {everywhere[key][1]!r}, which this model "
                         f"does not use;"
                         if key in everywhere else did_you_mean(key, [*allowed, *everywhere]))
                raise ValueError(
                    f"parameter {key!r} is not used by this model ({self.names()});{needs} "
                    f"its parameters are {sorted(allowed)}")
        full = {key: p.check(self.params.get(key, p.default)) for key, p in allowed.items()}
        object.__setattr__(self, "params", full)

    def names(self) -> dict:
        """{slot: sub-model name} over every slot of the table."""
        return {slot: getattr(self, slot) for slot in SLOTS}

    def sub_models(self) -> dict:
        """{slot: Effect} of the model's sub-models (see :mod:`liquefy.effects`)."""
        return {slot: effects.get(slot, name) for slot, name in self.names().items()}

    def to_dict(self) -> dict:
        """Plain dict (slots + params), the form written to TOML configs and snapshots."""
        return {**self.names(), "params": dict(self.params)}

    @classmethod
    def from_dict(cls, d: dict) -> "ContactModel":
        d = dict(d)
        params = dict(d.pop("params", {}))
        unknown = set(d) - set(SLOTS)
        if unknown:
            raise ValueError(f"unknown contact-model keys {sorted(unknown)};{did_you_mean(unknown, [*SLOTS, 'params'])} "
                             f"slots are {list(SLOTS)} and 'params'")
        return cls(**d, params=params)

    def with_effect(self, slot: str, name: str, **params) -> "ContactModel":
        """The same model with sub-model ``name`` in ``slot`` (e.g. add rolling resistance)."""
        if slot not in SLOTS:
            raise ValueError(f"slot = {slot!r} is not one of {list(SLOTS)}")
        d = self.to_dict()
        d[slot] = name
        keep = {p.name for s in SLOTS for p in effects.get(s, d[s]).params}
        d["params"] = {k: v for k, v in d["params"].items() if k in keep}
        d["params"].update(params)
        return ContactModel.from_dict(d)

    @property
    def friction_param(self) -> str:
        """The name of the parameter that is the tangential law's friction angle [deg] (its module's
        ``FRICTION``): what density control by friction (REFD, :mod:`liquefy.refd`) sets.
        ValueError when the tangential law declares none."""
        name = getattr(effects.get("tangential", self.tangential).module, "FRICTION", None)
        if name is None:
            raise ValueError(f"the tangential law {self.tangential!r} declares no friction parameter (FRICTION in its "
                             "module): the density cannot be controlled by the contact friction")
        return name

    @property
    def friction(self) -> float:
        """Coulomb coefficient tan(phi) [-] of the tangential law's friction angle."""
        return math.tan(math.radians(self.params[self.friction_param]))

    def compile(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        """Vectors for the kernels: float coefficients lp and integer ids and history offsets li
        (layout generated from the registry, see :func:`liquefy.effects.compile_model`)."""
        return effects.compile_model(self.names(), self.params, dim)

    def history_layout(self) -> dict:
        """{slot: (first column, columns)} of this model's per-contact history."""
        return effects.history_layout(self.names())


def _model_from_dict(d: dict) -> ContactModel:
    return ContactModel.from_dict(d)
