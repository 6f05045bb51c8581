"""The registry of contact effects: one module per sub-model, everything else generated from it.

Each sub-model (``linear``, ``hertz``, ``coulomb``, ``rolling``, ``twisting``, ``viscous``, ``bond``)
is one module of this package that declares its slot, parameters (default, range, unit,
calibration bounds and scale), history size, numba force, stiffness and energy, physical meaning
and source (contract in :mod:`liquefy.effects.base`). From the registry come

* the parameter-vector layout and the integer ids (:func:`compile_model`),
* the pair kernel, the wall law and the energy and stiffness kernels, written out as Python by
  :mod:`liquefy.effects.generate` and compiled by numba (:func:`kernels`).

Public API (the calibration loop uses it)::

    from liquefy import effects
    effects.registry()                 # {slot: {name: Effect}} ("none" included where allowed)
    effects.get("rolling", "rolling")  # one Effect: .params (Param: default, range, unit,
                                       #   calibration, scale, off), .meaning, .source
    effects.candidates(model)          # effects of other sub-models than the model has, per slot
    effects.register(module)           # add a user's effect (a module following the contract)
    effects.add_slot(Slot(...))        # add a slot (a row of base.SLOT_TABLE) before any effect of it

A user's effect can also come from an installed package through the entry-point group
``liquefy.effects`` (``[project.entry-points."liquefy.effects"] mine = "mypkg.myeffect"`` in its
pyproject.toml); those are registered the first time the registry is read.
"""
from __future__ import annotations

import importlib
import pkgutil
from importlib import metadata
from types import ModuleType

import numpy as np

from .base import REQUIRED_SLOTS, SLOT_TABLE, SLOTS, Effect, Param, Slot, effect_from_module, none_effect, slot_row

__all__ = ["SLOTS", "SLOT_TABLE", "Slot", "Effect", "Param", "registry", "get", "candidates", "register",
           "add_slot", "slot_row", "compile_model", "describe", "kernels", "history_layout", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "liquefy.effects"
_NOT_EFFECTS = {"base", "geometry", "generate"}

_registry: dict[str, dict[str, Effect]] = {}
_entry_points_loaded = False
_version = 0  # bumped by every registration: the generated kernels depend on it


def registry_version() -> int:
    """A number that changes whenever an effect is registered (cheap: every run call asks)."""
    _init()
    _load_entry_points()
    return _version


def _add(effect: Effect) -> None:
    global _version
    slot = _registry.setdefault(effect.slot, {})
    if effect.name in slot:
        if slot[effect.name].module is effect.module:
            return
        raise ValueError(f"{effect.slot} sub-model {effect.name!r} is already registered "
                         f"(by {slot[effect.name].module.__name__})")
    # a model has one sub-model per slot, so alternatives of one slot may share a name ("young")
    taken = {p.name: (e.slot, e.name) for s in _registry.values() for e in s.values() for p in e.params
             if e.slot != effect.slot}
    for p in effect.params:
        if p.name in taken:
            raise ValueError(f"parameter {p.name!r} of {effect.slot} {effect.name!r} is already used by "
                             f"{taken[p.name][0]} {taken[p.name][1]!r}: names must be unique across slots")
    slot[effect.name] = effect
    _version += 1


def _init() -> None:
    if _registry:
        return
    for slot in SLOTS:
        _registry[slot] = {} if slot in REQUIRED_SLOTS else {"none": none_effect(slot)}
    # every module of this package that declares a SLOT is a built-in effect: a new one is one file
    found = []
    for info in pkgutil.iter_modules(__path__):
        if info.name not in _NOT_EFFECTS and not info.name.startswith("_"):
            module = importlib.import_module(f"{__name__}.{info.name}")
            if hasattr(module, "SLOT"):
                found.append(effect_from_module(module))
    for effect in sorted(found, key=lambda e: (SLOTS.index(e.slot), e.name)):
        _add(effect)


def _load_entry_points() -> None:
    global _entry_points_loaded
    if _entry_points_loaded:
        return
    _entry_points_loaded = True
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        module = ep.load()
        if not isinstance(module, ModuleType):
            raise ValueError(f"entry point {ep.name} = {ep.value} in group {ENTRY_POINT_GROUP} must name a module")
        register(module)


def register(module: ModuleType) -> Effect:
    """Register the effect a module declares (see :mod:`liquefy.effects.base`); returns its Effect.

    Raises ValueError naming what is missing or clashes. Registering the same module twice is a
    no-op. Simulations created afterwards (and running ones, at their next ``run``) use kernels
    compiled with the new effect.
    """
    _init()
    effect = effect_from_module(module)
    _add(effect)
    return effect


def add_slot(row: Slot) -> Slot:
    """Add a slot (a row: name, call, how its result combines; see :class:`~liquefy.effects.base.Slot`).

    The slot is appended to :data:`SLOT_TABLE` with the sub-model "none" (its effects are then
    registered with :func:`register`); models that name no sub-model for it take "none", so they
    stay as they were. Adding the same row twice is a no-op; another row under a taken name is a
    ValueError. The kernels of the extended registry are generated and compiled at their next use.
    """
    global _version
    if not isinstance(row, Slot):
        raise TypeError(f"add_slot takes a Slot row, got {type(row).__name__}")
    _init()
    for old in SLOT_TABLE:
        if old.name == row.name:
            if old == row:
                return old
            raise ValueError(f"slot {row.name!r} exists already: {old}")
    if row.required:
        raise ValueError(f"slot {row.name!r}: an added slot cannot be required (models written before it "
                         f"name no sub-model for it)")
    SLOT_TABLE.append(row)
    _registry[row.name] = {"none": none_effect(row.name)}
    _version += 1
    return row


def registry() -> dict[str, dict[str, Effect]]:
    """{slot: {name: Effect}} in kernel order (a copy: changing it changes nothing)."""
    _init()
    _load_entry_points()
    return {slot: dict(models) for slot, models in _registry.items()}


def get(slot: str, name: str) -> Effect:
    """The Effect of sub-model ``name`` in ``slot``; ValueError naming the choices otherwise."""
    reg = registry()
    if slot not in reg:
        raise ValueError(f"slot = {slot!r} is not one of {list(SLOTS)}")
    if name not in reg[slot]:
        from ..errors import did_you_mean
        raise ValueError(f"{slot} = {name!r} is not a known sub-model;{did_you_mean(str(name), reg[slot])} "
                         f"choose one of {sorted(reg[slot])}")
    return reg[slot][name]


def candidates(model, dim: int | None = None) -> list[Effect]:
    """Effects the model does not use, slot by slot ("none" left out): what the loop may add or swap in.

    model: a ContactModel (or anything with one attribute per slot); dim: keep only effects that
    work in that dimension (None: all)."""
    out = []
    for slot, models in registry().items():
        current = getattr(model, slot)
        for name, effect in models.items():
            if name not in ("none", current) and (dim is None or dim in effect.dims):
                out.append(effect)
    return out


def describe() -> str:
    """One line per slot and sub-model: parameters with default, unit and range, and meaning."""
    return "\n".join(e.describe() for models in registry().values() for e in models.values())


def ids() -> dict[str, dict[str, int]]:
    """{slot: {name: integer id}}: registry order, "none" first (id 0) where a slot may be empty."""
    return {slot: {name: i for i, name in enumerate(models)} for slot, models in registry().items()}


def coefficient_offsets() -> dict[tuple[str, str], int]:
    """{(slot, name): offset of its first coefficient in the parameter vector}; lp[0] holds dim."""
    out, o = {}, 1
    for slot, models in registry().items():
        for name, e in models.items():
            out[(slot, name)] = o
            o += len(e.coefficient_names)
    return out


def n_coefficients() -> int:
    return 1 + sum(len(e.coefficient_names) for models in registry().values() for e in models.values())


# Layout of the integer vector li: li[0] the number of history columns H of the model, then per
# slot s (table order) its sub-model id at 1 + 2 s and its first history column at 2 + 2 s, so that
# an added slot leaves every index of the others where it was.
LI_NHIST = 0


def li_id(s: int) -> int:
    """Index in li of the sub-model id of slot number s."""
    return 1 + 2 * s


def li_hist(s: int) -> int:
    """Index in li of the first history column of slot number s."""
    return 2 + 2 * s


def n_li() -> int:
    return 1 + 2 * len(SLOTS)


def history_layout(names: dict) -> dict[str, tuple[int, int]]:
    """{slot: (first column, number of columns)} of the per-contact history of a model (slot -> name)."""
    out, h = {}, 0
    for slot in SLOTS:
        e = get(slot, names[slot])
        out[slot] = (h, e.history)
        h += e.history
    return out


def compile_model(names: dict, params: dict, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Kernel vectors of a model: lp (float coefficients, lp[0] = dim) and li (n_li(),) int64.

    names: {slot: sub-model}; params: the model's full parameter dict."""
    lp = np.zeros(n_coefficients())
    lp[0] = dim
    li = np.zeros(n_li(), dtype=np.int64)
    offsets, idmap = coefficient_offsets(), ids()
    layout = history_layout(names)
    for s, slot in enumerate(SLOTS):
        name = names[slot]
        e = get(slot, name)
        if dim not in e.dims:
            raise ValueError(f"{slot} = {name!r} works in {' and '.join(map(str, e.dims))}D only, "
                             f"not in {dim}D")
        c = e.coefficients(params, dim, names)
        o = offsets[(slot, name)]
        lp[o:o + len(c)] = c
        li[li_id(s)] = idmap[slot][name]
        li[li_hist(s)] = layout[slot][0]
    li[LI_NHIST] = sum(n for _, n in layout.values())
    return lp, li


def kernels(names: dict | None = None):
    """The numba kernels generated for the current registry (a module; see generate.py): of the
    effects of a model (names {slot: sub-model}, ``ContactModel.names()``), or of every registered
    one (None)."""
    from .generate import kernels as _kernels

    return _kernels(names)
