"""What an effect module declares, and the slot contracts the generated kernel calls.

An effect module (one file, e.g. ``liquefy/effects/rolling.py``) sets these module attributes:

``SLOT``        one of :data:`SLOTS`
``NAME``        the sub-model name used in a :class:`~liquefy.laws.ContactModel` (``rolling="rolling"``)
``PARAMS``      tuple of :class:`Param` (user-facing parameters, names unique over the registry)
``HISTORY``     number of float history values it keeps per contact (0 if none)
``MEANING``     one line of physical meaning, for the diagnosis report
``SOURCE``      where the formulas come from (paper, YADE class)
``COEFFICIENTS`` names of the kernel coefficients it reads from the parameter vector
``coefficients(params, dim, names)`` -> tuple of floats, one per entry of COEFFICIENTS
``force``       numba ``inline='always'`` function with the slot's signature (below)
and, depending on the slot, ``stiffness``, ``energy``, ``wall_force``, ``wall_energy``,
``holds``, ``strength``, ``shear_failed``. Optional: ``DIMS`` (dimensions it supports, default
(2, 3)), ``REQUIRES`` (``{slot: (allowed names,)}``), ``HISTORY_KIND`` (how the history
transforms under a reflection: "vector", "pseudovector" or "pseudoscalar"; see ``bench.tiled_packing``).

Every kernel function gets ``lp`` (float parameter vector) and ``o``, the offset of the effect's
first coefficient in it (a constant of the generated code). History functions get ``hist`` (M, H),
the pair ``k`` and ``h``, the offset of the effect's first history column (per model).
``g`` is the :class:`~liquefy.effects.geometry.Contact` of the pair. Lengths [m], forces [N],
moments [N m], stiffnesses [N/m] and rotational stiffnesses [N m/rad].

Slots are rows of :data:`SLOT_TABLE` (:class:`Slot`): the name, the call the pair kernel makes, the
names its results bind, and how the first of them combines into the contact: ``"normal"`` adds to
the total normal force Fntot (compression > 0, i.e. pushing the grains apart), ``"shear"`` adds a
vector to the tangential force on i, ``"moment"`` adds a moment on j (-moment on i), ``"state"``
adds nothing (its results are read by the slots after it). The generator
(:mod:`liquefy.effects.generate`), :class:`~liquefy.laws.ContactModel` and the history layout are
derived from the table, so a new slot is one row (:func:`liquefy.effects.add_slot`) and its force
is in every measurement: the kernel records Fntot and the tangential force of every contact
(as LAMMPS GranularModel's ``Fntot`` / ``forces``), which ``measure`` and the snapshots read.

The built-in rows (call signatures; the kernel runs them by ``stage``, then table order):

normal      ``force(lp, o, dim, delta, ri, rj) -> (fn, k_secant, kt)``: elastic normal force
            (compression > 0), its secant stiffness fn/delta (for the dashpot) and the tangential
            stiffness the elastic contact implies. ``stiffness(lp, o, dim, ri, rj, delta) -> (kn, kt)``
            tangent stiffnesses for the critical time step. ``energy(...)`` (common signature below).
            ``wall_force(lp, o, dim, delta, r) -> (fe, k_secant)`` and ``wall_energy(lp, o, dim, delta, r)``:
            the same law against a flat rigid wall.
cohesion    (state, after the normal force) ``holds(hist, k, h) -> bool``: the contact persists when the
            surfaces separate; ``strength(lp, o, dim, hist, k, h, fn, rmin) -> (alive, shear_strength)``:
            may break the bond (in tension) and gives extra shear strength [N];
            ``shear_failed(hist, k, h)`` is called when the tangential law slides on a live bond.
damping     ``force(lp, o, mstar, k_secant, vn) -> fd``: normal dashpot force, compression > 0
            (vn > 0: separating, so a dashpot gives fd < 0 then), called only while the grains
            overlap; also used at walls.
tangential  ``force(lp, o, hist, k, h, g, fn, kt, shear_strength, dt) -> (fx, fy, fz, sliding)``:
            tangential force on i (sliding 0/1); history columns 0-2 hold that force.
            Sliding beyond a bond's shear strength leaves friction alone.
            ``stiffness(lp, o, dim, ri, rj, kt) -> kt`` (its lever arm gives a rotational stiffness).
rolling,    ``force(lp, o, hist, k, h, g, fn, kt, dt) -> (mx, my, mz)``: moment on j (-moment on i);
twisting    rolling keeps it in history columns 0-2, twisting its component along n in column 0.
            ``stiffness(lp, o, dim, ri, rj, kt) -> k_rot``.

``fn`` is the elastic normal force of the normal law (what friction and the moment limits scale
with), not Fntot. ``energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h) -> U`` [J] (per metre in
2D): elastic energy stored in the effect at one contact (every slot whose row has ``energy``).

Reference cases: an effect module may carry ``REFERENCE_CASES``, a tuple of :class:`Case` (valid
parameters, a two-particle configuration and hand-computed forces, torques, energies);
:func:`liquefy.testing.check_effect` runs them with the generic checks (energy, objectivity,
Newton, i <-> j exchange, wall law, stiffness).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import ModuleType

from ..errors import check_range

@dataclass(frozen=True)
class Slot:
    """One row of the slot table: what the slot is and how the generated kernels call it.

    name: the [model] key; meaning: one line; combine: how the call's first result adds to the
    contact ("normal": a scalar into Fntot, compression > 0; "shear": 3 components into the
    tangential force on i; "moment": 3 components into the moment on j, minus on i; "state":
    nothing, later slots read its results); call: the pair-kernel call of a sub-model's module,
    with ``{o}`` (its coefficient offset) and ``{h}`` (its first history column) filled in;
    results: the names its results bind (read by later calls); defaults: their values where the
    slot is "none" or ``guard`` is false (default "0.0"); required: the slot cannot be "none";
    default: the sub-model a ContactModel takes when none is named; stage: the kernel runs the
    rows by stage (0 the normal law, 1 contact state, 2 normal-force additions, 3 tangential, 4
    moments; the force on i is assembled between 3 and 4); functions: what a module of the slot
    must define; history: the least number of history columns an effect of it keeps;
    stiffness: its call in ``contact_stiffness`` (results combine as the force: normal -> (kn, kt),
    shear -> kt, moment -> added to the rotational stiffness; "" none); energy: effects store energy
    (``energy`` with the common signature); wall: its call in the wall law (results: normal ->
    (force, secant stiffness), added to the wall force; "" not at walls); wall_energy: its call in
    ``wall_forces``; holds: the condition under which the pair persists when its surfaces separate
    (then, when the first result is false and the surfaces are apart, the contact ends);
    on_slide: called when the tangential law slides while the first result is true.
    """

    name: str
    meaning: str
    combine: str
    call: str
    results: tuple[str, ...]
    defaults: tuple[str, ...] = ()
    required: bool = False
    default: str = "none"
    stage: int = 2
    guard: str = ""
    functions: tuple[str, ...] = ("force",)
    history: int = 0
    stiffness: str = ""
    energy: bool = False
    wall: str = ""
    wall_energy: str = ""
    holds: str = ""
    on_slide: str = ""

    def __post_init__(self):
        width = {"normal": 1, "shear": 3, "moment": 3, "state": 0}
        if self.combine not in width:
            raise ValueError(f"slot {self.name!r}: combine = {self.combine!r} must be one of {list(width)}")
        if not self.name.isidentifier() or self.name == "params":
            raise ValueError(f"slot name {self.name!r} must be an identifier other than 'params'")
        if len(self.results) < width[self.combine]:
            raise ValueError(f"slot {self.name!r}: a {self.combine!r} slot's call gives at least "
                             f"{width[self.combine]} results, results = {self.results}")
        if self.defaults and len(self.defaults) != len(self.results):
            raise ValueError(f"slot {self.name!r}: defaults {self.defaults} must match results {self.results}")
        if (self.combine == "moment") != (self.stage >= 4):
            raise ValueError(f"slot {self.name!r}: moments run at stage 4 (after the force is assembled), "
                             f"other slots before it; got combine = {self.combine!r}, stage = {self.stage}")
        if self.required and self.default == "none":
            raise ValueError(f"slot {self.name!r} is required: give its default sub-model")

    def result_defaults(self) -> tuple[str, ...]:
        return self.defaults or ("0.0",) * len(self.results)

    @property
    def width(self) -> int:
        """Number of the call's results that combine into the contact."""
        return {"normal": 1, "shear": 3, "moment": 3, "state": 0}[self.combine]


#: the slot table, in the order of the parameter vector and the history columns (appended to, never
#: reordered: saved states keep their history in this order)
SLOT_TABLE: list[Slot] = [
    Slot("normal", "elastic normal contact law", "normal",
         "force(lp, {o}, dim, g.delta, ri, rj)", ("fn", "ksec", "kt"), required=True, default="linear",
         stage=0, functions=("force", "stiffness", "energy", "wall_force", "wall_energy"),
         stiffness="stiffness(lp, {o}, dim, ri[c], rj[c], delta[c])", energy=True,
         wall="wall_force(lp, {o}, dim, delta, r)", wall_energy="wall_energy(lp, {o}, dim, delta[c], r[c])"),
    Slot("damping", "contact dashpot (viscous damping at each contact); not [engine] damping, the integrator's "
         "local damping", "normal",
         "force(lp, {o}, reduced_mass(mass, fixed, i, j), ksec, g.vn)", ("fd",), guard="g.delta > 0.0",
         wall="force(lp, {o}, m, kw, sign * v)"),
    Slot("tangential", "tangential contact law (Coulomb friction)", "shear",
         "force(lp, {o}, hist, k, {h}, g, fn, kt, strength, dt)", ("sx", "sy", "sz", "sliding"), required=True,
         default="coulomb", stage=3, functions=("force", "stiffness", "energy"), history=3,
         stiffness="stiffness(lp, {o}, dim, ri[c], rj[c], b)", energy=True),
    Slot("rolling", "rolling resistance (a contact moment against relative rolling)", "moment",
         "force(lp, {o}, hist, k, {h}, g, fn, kt, dt)", ("mx", "my", "mz"), stage=4,
         functions=("force", "stiffness", "energy"), history=3,
         stiffness="stiffness(lp, {o}, dim, ri[c], rj[c], b)", energy=True),
    Slot("twisting", "twisting resistance (a moment about the contact normal)", "moment",
         "force(lp, {o}, hist, k, {h}, g, fn, kt, dt)", ("mx", "my", "mz"), stage=4,
         functions=("force", "stiffness", "energy"), history=1,
         stiffness="stiffness(lp, {o}, dim, ri[c], rj[c], b)", energy=True),
    Slot("cohesion", "bonds between grains (cementation), broken by tension or shear", "state",
         "strength(lp, {o}, dim, hist, k, {h}, fn, g.rmin)", ("alive", "strength"), ("False", "0.0"), stage=1,
         functions=("holds", "strength", "shear_failed"), history=1,
         holds="holds(hist, k, {h})", on_slide="shear_failed(hist, k, {h})"),
]


class _SlotNames:
    """A live, read-only sequence of slot names drawn from :data:`SLOT_TABLE` (a slot added with
    :func:`liquefy.effects.add_slot` appears in every ``for slot in SLOTS``)."""

    def __init__(self, pick=lambda s: True):
        self._pick = pick

    def _names(self):
        return tuple(s.name for s in SLOT_TABLE if self._pick(s))

    def __iter__(self):
        return iter(self._names())

    def __len__(self):
        return len(self._names())

    def __getitem__(self, i):
        return self._names()[i]

    def __contains__(self, name):
        return name in self._names()

    def index(self, name):
        return self._names().index(name)

    def __repr__(self):
        return repr(self._names())


class _SlotMeaning:
    """{slot: meaning} read live from the table."""

    def get(self, name, default=None):
        return next((s.meaning for s in SLOT_TABLE if s.name == name), default)

    def __getitem__(self, name):
        m = self.get(name)
        if m is None:
            raise KeyError(name)
        return m

    def __iter__(self):
        return iter(SLOTS)

    def items(self):
        return [(s.name, s.meaning) for s in SLOT_TABLE]


#: slot names in table order (live); the required ones (cannot be "none"); their meanings
SLOTS = _SlotNames()
REQUIRED_SLOTS = _SlotNames(lambda s: s.required)
SLOT_MEANING = _SlotMeaning()


def slot_row(name: str) -> Slot:
    """The row of slot ``name``; ValueError naming the slots otherwise."""
    for s in SLOT_TABLE:
        if s.name == name:
            return s
    raise ValueError(f"slot = {name!r} is not one of {list(SLOTS)}")


HISTORY_KINDS = ("vector", "pseudovector", "pseudoscalar", "flag")


@dataclass(frozen=True)
class Param:
    """One user-facing parameter of an effect.

    name (unique over the registry); default; [low, high] allowed range (open ends with
    low_open/high_open); unit; meaning (one line); calibration: (low, high) bounds the calibration
    loop searches, with ``scale`` "lin" or "log"; off: the value that switches the effect off while
    keeping it in the model (None where there is no such value).
    """

    name: str
    default: float
    low: float
    high: float
    unit: str
    meaning: str
    calibration: tuple[float, float]
    scale: str = "lin"
    off: float | None = None
    low_open: bool = False
    high_open: bool = False

    def __post_init__(self):
        if self.scale not in ("lin", "log"):
            raise ValueError(f"parameter {self.name}: scale = {self.scale!r} must be 'lin' or 'log'")
        lo, hi = self.calibration
        if not (self.low <= lo < hi <= self.high):
            raise ValueError(f"parameter {self.name}: calibration bounds {self.calibration} must lie inside "
                             f"the allowed range [{self.low}, {self.high}] with low < high")
        if self.scale == "log" and lo <= 0:
            raise ValueError(f"parameter {self.name}: log-scale calibration bounds must be > 0, got {lo}")

    def check(self, value) -> float:
        """The value as float; ValueError naming parameter, value and allowed range if outside it.
        A string with a unit (``"500 MPa"``) is converted to ``unit`` (:func:`liquefy.units.to_unit`)."""
        from ..units import to_unit
        return check_range(self.name, to_unit(value, self.unit, self.name), self.low, self.high, self.low_open,
                           self.high_open)


@dataclass(frozen=True)
class Effect:
    """A registered sub-model: the metadata of its module plus the module itself."""

    slot: str
    name: str
    params: tuple[Param, ...]
    history: int
    meaning: str
    source: str
    coefficient_names: tuple[str, ...]
    module: ModuleType | None = field(default=None, compare=False, repr=False)
    history_kind: str = "vector"
    dims: tuple[int, ...] = (2, 3)
    requires: dict = field(default_factory=dict, compare=False)

    @property
    def is_none(self) -> bool:
        return self.module is None

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(f"{self.slot} {self.name!r} has no parameter {name!r}; it has {[p.name for p in self.params]}")

    def coefficients(self, params: dict, dim: int, names: dict) -> tuple[float, ...]:
        """Kernel coefficients (len(coefficient_names),) from the model's full parameter dict."""
        if self.module is None:
            return ()
        c = tuple(float(v) for v in self.module.coefficients(params, dim, names))
        if len(c) != len(self.coefficient_names):
            raise ValueError(f"{self.slot} {self.name!r}: coefficients() gave {len(c)} values for "
                             f"COEFFICIENTS = {self.coefficient_names}")
        return c

    def describe(self) -> str:
        ps = ", ".join(f"{p.name}={p.default:g} [{p.unit}] in [{p.low:g}, {p.high:g}]" for p in self.params)
        return f"{self.slot:10s} {self.name:9s} {ps}" + (f"  -- {self.meaning}" if self.meaning else "")


def none_effect(slot: str) -> Effect:
    """The "none" sub-model of a slot that may be empty."""
    return Effect(slot, "none", (), 0, f"no {slot} effect", "", ())


def effect_from_module(module: ModuleType) -> Effect:
    """Validate an effect module (see the module docstring) and describe it as an :class:`Effect`."""
    where = getattr(module, "__name__", repr(module))
    for attr in ("SLOT", "NAME", "PARAMS", "HISTORY", "MEANING", "SOURCE", "COEFFICIENTS", "coefficients"):
        if not hasattr(module, attr):
            raise ValueError(f"effect module {where} lacks {attr}")
    slot, name = module.SLOT, module.NAME
    if slot not in SLOTS:
        raise ValueError(f"effect module {where}: SLOT = {slot!r} is not one of {list(SLOTS)}")
    if not (isinstance(name, str) and name.isidentifier() and name != "none"):
        raise ValueError(f"effect module {where}: NAME = {name!r} must be an identifier other than 'none'")
    row = slot_row(slot)
    for fn in row.functions:
        if not callable(getattr(module, fn, None)):
            raise ValueError(f"effect module {where} ({slot} {name!r}) lacks the function {fn}() its slot needs")
    params = tuple(module.PARAMS)
    for p in params:
        if not isinstance(p, Param):
            raise ValueError(f"effect module {where}: PARAMS must hold Param objects, got {p!r}")
    history = int(module.HISTORY)
    if history < 0:
        raise ValueError(f"effect module {where}: HISTORY = {history} must be >= 0")
    kind = getattr(module, "HISTORY_KIND", "vector")
    if kind not in HISTORY_KINDS:
        raise ValueError(f"effect module {where}: HISTORY_KIND = {kind!r} is not one of {list(HISTORY_KINDS)}")
    if history < row.history:
        raise ValueError(f"effect module {where}: a {slot} effect keeps its state in history columns "
                         f"0-{row.history - 1} (HISTORY >= {row.history}), got {history}")
    return Effect(slot, name, params, history, str(module.MEANING), str(module.SOURCE),
                  tuple(module.COEFFICIENTS), module, kind, tuple(getattr(module, "DIMS", (2, 3))),
                  dict(getattr(module, "REQUIRES", {})))


INF = math.inf


#: how a history kind changes when the pair's particles exchange roles (i <-> j): a vector or a
#: pseudovector of the ordered pair (the shear force on i, the rolling moment on j) changes sign; a
#: scalar along the normal (the twisting moment M_t, for M_t n on j) and a flag stay
EXCHANGE_SIGN = {"vector": -1.0, "pseudovector": -1.0, "pseudoscalar": 1.0, "flag": 1.0}

R1, R2 = 1e-3, 0.8e-3  # the radii of the reference cases' pair [m] (Case.radii), for the hand formulas


def case_kn(dim, young=5e8):
    """Linear kn [N/m] of the reference cases' pair, by hand: 2 E R1 R2/(R1 + R2) (3D), 2 E min(R)/(R1 + R2)
    (2D: discs of unit thickness); young [Pa]."""
    return 2 * young * R1 * R2 / (R1 + R2) if dim == 3 else 2 * young * min(R1, R2) / (R1 + R2)


@dataclass(frozen=True)
class Case:
    """A two-particle reference case an effect module carries in ``REFERENCE_CASES`` (as HOOMD's
    ``test_pair.py`` keeps valid parameters and reference forces with each potential), run by
    :func:`liquefy.testing.check_effect`.

    The model is the default one with the effect in its slot (and what it requires) and ``params``.
    Particle i (radius radii[0]) sits at the origin, j (radii[1]) at distance radii[0] + radii[1] -
    delta along ``normal``; j moves with ``v_rel`` [m/s], i is at rest; spins w_i, w_j [rad/s];
    density 2660 kg/m^3 (discs of 1 m thickness in 2D); ``history``: the effect's history columns
    before the one step of ``dt`` [s]. Expected values, each checked where given (to ``rel``):
    force on i (3,) [N], torque_i, torque_j (3,) [N m], fn elastic normal force [N], fntot total
    normal force [N], history_after (the effect's columns after the step), energy: the model's
    stored energy after the step [J], touching, sliding (bool). ``note``: how the numbers were
    computed (the formula, by hand, not by the kernel).
    """

    name: str
    dim: int
    params: dict = field(default_factory=dict)
    delta: float = 1e-7
    normal: tuple = (1.0, 0.0, 0.0)
    radii: tuple = (R1, R2)
    v_rel: tuple = (0.0, 0.0, 0.0)
    w_i: tuple = (0.0, 0.0, 0.0)
    w_j: tuple = (0.0, 0.0, 0.0)
    history: tuple = ()
    dt: float = 1e-7
    force: tuple | None = None
    torque_i: tuple | None = None
    torque_j: tuple | None = None
    fn: float | None = None
    fntot: float | None = None
    history_after: tuple | None = None
    energy: float | None = None
    touching: bool | None = None
    sliding: bool | None = None
    rel: float = 1e-9
    note: str = ""
