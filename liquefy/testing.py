"""The checks every contact effect must pass, for liquefy's own effects and for a third party's.

``check_effect(module)`` registers the effect (if it is not yet) and runs, on two particles through
the generated ``pair_force`` kernel, in every dimension the effect supports:

reference   the module's own ``REFERENCE_CASES`` (:class:`liquefy.effects.base.Case`: valid
            parameters and hand-computed forces, torques, energies); an effect without any fails
energy      F = dU/dx by central differences of the stored energy (``energy``) over the effect's
            generalised displacement: the overlap (normal), a shear displacement (shear), a relative
            rotation about the bending axis and about the normal (moment)
objectivity the pair, its motion and its history rotated: forces and torques rotate with it
newton      torques and the force balance the pair's angular momentum, and the force on j computed
            by the kernel with the roles exchanged (j as i) is minus the force on i
exchange    with i <-> j the history transforms as HISTORY_KIND says (``EXCHANGE_SIGN``): the
            results and the history after the step are those of the original pair, exchanged
wall        ``wall_energy`` against ``wall_force`` (dU/ddelta), the secant stiffness it returns, and a
            wall dashpot that opposes the motion (slots whose row has a wall call)
stiffness   the ``stiffness`` of the slot (``contact_stiffness``: kn, kt, k_rot) against dF/ddelta,
            dFt/dx and -dM/dtheta by central differences

A check that does not apply (no energy stored, no wall law in the slot, a twist in 2D) is reported
as such in the returned dict, never passed silently; a failing one raises AssertionError naming the
effect, the dimension and the numbers. A third-party effect runs the same in its own suite::

    from liquefy.testing import check_effect
    import mypkg.myeffect

    def test_my_effect():
        report = check_effect(mypkg.myeffect)
        assert report["energy"].startswith("passed")

Registering an effect changes this session's kernels (they are compiled again at their next use).
"""
from __future__ import annotations

from types import ModuleType

import numpy as np

from . import effects
from .effects.base import EXCHANGE_SIGN, Case, effect_from_module, slot_row
from .laws import ContactModel

DENSITY = 2660.0
RADII = (1e-3, 0.8e-3)
DT = 1e-7


def model_with(slot: str, name: str, **params) -> ContactModel:
    """The default model with sub-model ``name`` in ``slot`` (and what it requires) and ``params``."""
    base = ContactModel()
    e = effects.get(slot, name)
    for other, names in e.requires.items():
        if getattr(base, other) not in names:
            base = base.with_effect(other, names[0])
    return base.with_effect(slot, name, **params)


class Pair:
    """Two particles: i at the origin, j at distance R_i + R_j - delta along the unit normal n.

    Arrays as the engine keeps them (pos, vel, angvel (2, 3), radius, mass (2,), hist (1, H)); the
    kernel is the generated ``pair_force`` of the current registry."""

    def __init__(self, model: ContactModel, dim: int, delta: float, n=None, v_rel=(0.0, 0.0, 0.0),
                 w_i=(0.0, 0.0, 0.0), w_j=(0.0, 0.0, 0.0), radii=RADII):
        self.model, self.dim = model, dim
        self.lp, self.li = model.compile(dim)
        n = np.array([1.0, 0.0, 0.0] if n is None else n, dtype=float)
        self.n = n / np.linalg.norm(n)
        self.radius = np.array(radii, dtype=float)
        self.pos = np.zeros((2, 3))
        self.pos[1] = self.n * (self.radius.sum() - delta)
        self.vel = np.zeros((2, 3))
        self.vel[1] = v_rel
        self.angvel = np.array([w_i, w_j], dtype=float)
        vol = 4 / 3 * np.pi * self.radius**3 if dim == 3 else np.pi * self.radius**2
        self.mass = DENSITY * vol
        self.fixed = np.zeros(2, dtype=np.bool_)
        self.hist = np.zeros((1, int(self.li[effects.LI_NHIST])))

    @property
    def delta(self) -> float:
        """The overlap as the kernel sees it [m]."""
        return float(self.radius.sum() - np.sqrt(np.sum((self.pos[1] - self.pos[0]) ** 2)))

    def column(self, slot: str) -> np.ndarray:
        """View of the history columns of the model's sub-model in ``slot``."""
        h, n = self.model.history_layout()[slot]
        return self.hist[0, h:h + n]

    def step(self, dt: float = DT) -> dict:
        out = effects.kernels().pair_force(0, 0, 1, self.pos, self.vel, self.angvel, self.radius, self.mass,
                                           self.fixed, self.lp, self.li, self.hist, dt)
        return {"force": np.array(out[0:3]), "torque_i": np.array(out[3:6]), "torque_j": np.array(out[6:9]),
                "touching": bool(out[10]), "sliding": bool(out[11]), "fn": out[12], "fntot": out[13],
                "ft": np.array(out[14:17])}

    def step_free(self) -> dict:
        """One evaluation that leaves the history as it was (dt = 0: no increments)."""
        saved = self.hist.copy()
        out = self.step(dt=0.0)
        self.hist[:] = saved
        return out

    def energy(self) -> float:
        """Energy stored in the contact [J] by every effect of the model (``contact_energy``)."""
        fn = self.step_free()["fn"]
        return float(effects.kernels().contact_energy(self.lp, self.li, self.radius[:1], self.radius[1:],
                                                      np.array([self.delta]), np.array([fn]), self.hist)[0])

    def stiffness(self) -> tuple[float, float, float]:
        """(kn, kt, k_rot) of ``contact_stiffness`` at the current overlap."""
        kn, kt, kr = effects.kernels().contact_stiffness(self.lp, self.li, self.radius[:1], self.radius[1:],
                                                         np.array([self.delta]))
        return float(kn[0]), float(kt[0]), float(kr[0])

    def exchanged(self, sign: np.ndarray) -> "Pair":
        """The same pair with i and j exchanged, its history multiplied column by column by ``sign``."""
        q = object.__new__(Pair)
        q.model, q.dim, q.lp, q.li = self.model, self.dim, self.lp, self.li
        q.radius, q.mass, q.fixed = self.radius[::-1].copy(), self.mass[::-1].copy(), self.fixed.copy()
        q.pos, q.vel, q.angvel = self.pos[::-1].copy(), self.vel[::-1].copy(), self.angvel[::-1].copy()
        q.n = -self.n
        q.hist = self.hist * sign
        return q


def exchange_signs(model: ContactModel) -> np.ndarray:
    """(H,) the factor of every history column of the model under i <-> j (``EXCHANGE_SIGN``)."""
    layout = model.history_layout()
    out = np.ones(sum(n for _, n in layout.values()))
    for slot, (h, n) in layout.items():
        if n:
            out[h:h + n] = EXCHANGE_SIGN[effects.get(slot, getattr(model, slot)).history_kind]
    return out


# ------------------------------------------------------------------------------------------ helpers
class _Fail(AssertionError):
    pass


def _close(what: str, got, want, rel: float, abs_: float = 0.0) -> None:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    tol = rel * np.abs(want) + abs_
    if got.shape != want.shape or not np.all(np.abs(got - want) <= tol):
        raise _Fail(f"{what}: got {got.tolist()}, expected {want.tolist()} (rel {rel:g}, abs {abs_:g})")


def _prepare(p: Pair, e) -> None:
    """Put the effect in its working state before it is loaded (a bond is formed)."""
    if hasattr(e.module, "form"):
        e.module.form(p.column(e.slot))


def _loaded_pair(e, dim: int, rot=None, second: bool = True) -> tuple[Pair, dict | None]:
    """A pair with every kind of relative motion, stepped twice (so that history is carried);
    second=False: stepped once and moved on, ready for the second step."""
    rot = np.eye(3) if rot is None else rot
    model = model_with(e.slot, e.name)
    rng = np.random.default_rng(7)
    n = np.array([0.6, 0.8, 0.0]) if dim == 2 else np.array([0.3, -0.5, 0.81])
    v = rng.normal(0, 1e-3, 3)
    wi, wj = rng.normal(0, 5.0, 3), rng.normal(0, 5.0, 3)
    if dim == 2:
        v[2] = 0.0
        wi[:2] = 0.0
        wj[:2] = 0.0
    p = Pair(model, dim, 1e-6, n=rot @ n, v_rel=rot @ v, w_i=rot @ wi, w_j=rot @ wj)
    _prepare(p, e)
    p.step()
    p.pos += p.vel * DT
    return p, (p.step() if second else None)


def _scale(out: dict) -> float:
    torques = np.abs(out["torque_i"]).max() + np.abs(out["torque_j"]).max()
    return float(np.abs(out["force"]).max() + torques / RADII[1])


# ------------------------------------------------------------------------------------------ checks
def _reference(e, cases, dims) -> str:
    ran = 0
    for case in cases:
        if not isinstance(case, Case):
            raise _Fail(f"REFERENCE_CASES must hold Case objects, got {case!r}")
        if case.dim not in dims:
            continue
        p = Pair(model_with(e.slot, e.name, **case.params), case.dim, case.delta, n=case.normal, v_rel=case.v_rel,
                 w_i=case.w_i, w_j=case.w_j, radii=case.radii)
        if case.history:
            p.column(e.slot)[:] = case.history
        out = p.step(dt=case.dt)
        where = f"case {case.name!r} ({case.dim}D)"
        for key in ("force", "torque_i", "torque_j", "fn", "fntot"):
            want = getattr(case, key)
            if want is not None:
                _close(f"{where} {key}", out[key], want, case.rel, 1e-12 * (_scale(out) + abs(out["fntot"])))
        if case.history_after is not None:
            _close(f"{where} history_after", p.column(e.slot), case.history_after, case.rel, 1e-30)
        if case.energy is not None:
            _close(f"{where} energy", p.energy(), case.energy, case.rel)
        for key in ("touching", "sliding"):
            want = getattr(case, key)
            if want is not None and out[key] != want:
                raise _Fail(f"{where} {key}: got {out[key]}, expected {want}")
        ran += 1
    if ran == 0:
        raise _Fail(f"no reference case in {sorted(dims)}D: add Case(...) entries to REFERENCE_CASES")
    return f"passed ({ran} cases)"


def _objectivity(e, dim) -> str:
    from scipy.spatial.transform import Rotation

    rot = (Rotation.from_euler("xyz", [0.4, -1.1, 2.3]) if dim == 3 else Rotation.from_euler("z", 1.3)).as_matrix()
    _, a = _loaded_pair(e, dim)
    _, b = _loaded_pair(e, dim, rot)
    for key in ("force", "torque_i", "torque_j"):
        _close(f"{dim}D rotated {key}", b[key], rot @ a[key], 0.0, 1e-9 * np.abs(a[key]).max() + 1e-300)
    _close(f"{dim}D rotated fn", b["fntot"], a["fntot"], 1e-12, 1e-300)
    return "passed"


def _exchange_pair(e, dim) -> tuple[Pair, Pair, dict, dict, np.ndarray, float]:
    """The loaded pair and the same pair with i <-> j, both stepped once from the same state."""
    p, _ = _loaded_pair(e, dim, second=False)
    sign = exchange_signs(p.model)
    q = p.exchanged(sign)
    a = p.step()
    b = q.step()
    scale = _scale(a)
    if scale == 0.0:
        raise _Fail(f"{dim}D: the loaded pair gives no force or torque: nothing to check")
    return p, q, a, b, sign, scale


def _newton(e, dim) -> str:
    p, q, a, b, sign, scale = _exchange_pair(e, dim)
    # angular momentum about any point: t_i + t_j + (x_i - x_j) x F_i = 0
    total = a["torque_i"] + a["torque_j"] + np.cross(p.pos[0] - p.pos[1], a["force"])
    _close(f"{dim}D angular momentum (t_i + t_j + r_ij x F_i)", total, np.zeros(3), 0.0, 1e-12 * scale * RADII[1])
    # the force on j computed with j as i must be -F_i (the engine gives j -F_i by construction: this
    # is the law's own answer)
    _close(f"{dim}D force on j computed from j (Newton's third law)", b["force"], -a["force"], 0.0, 1e-9 * scale)
    return "passed"


def _exchange(e, dim) -> str:
    p, q, a, b, sign, scale = _exchange_pair(e, dim)
    # each quantity to its own scale: a small moment law beside a large friction torque still counts
    for got, want, what in ((b["torque_i"], a["torque_j"], "torque on i"),
                            (b["torque_j"], a["torque_i"], "torque on j")):
        _close(f"{dim}D exchanged {what}", got, want, 0.0, 1e-9 * np.abs(want).max() + 1e-300)
    _close(f"{dim}D exchanged fntot", b["fntot"], a["fntot"], 1e-9, 1e-300)
    for slot, (h, n) in p.model.history_layout().items():
        if n:
            cols = p.hist[0, h:h + n]
            _close(f"{dim}D exchanged {slot} history after the step (HISTORY_KIND "
                   f"{effects.get(slot, getattr(p.model, slot)).history_kind!r})", (q.hist * sign)[0, h:h + n], cols,
                   0.0, 1e-9 * np.abs(cols).max() + 1e-300)
    return "passed" if e.history else "passed (no history)"


def _generalised(e, dim, kind, x, axis=None) -> tuple[float, float, float]:
    """(U, F, stiffness) at the generalised displacement x of the effect's slot.

    normal: x = overlap, F = Fntot, k = kn; shear: x = shear displacement along the tangent (in one
    step), F = the tangential force on i along it, k = kt; moment: x = rotation of the pair about
    ``axis`` (R_i w_i + R_j w_j = 0, so the contact point does not slip), F = -M_j . axis, k = k_rot."""
    model = model_with(e.slot, e.name)
    if kind == "normal":
        p = Pair(model, dim, x)
        _prepare(p, e)
        return p.energy(), p.step_free()["fntot"], p.stiffness()[0]
    # a light normal load: the normal spring's energy, subtracted below, then leaves many digits of
    # the effect's own (small) energy; the shear spring needs a Coulomb limit above its force
    delta = 1e-8 if kind == "shear" else 1e-10
    base = Pair(model, dim, delta)
    _prepare(base, e)
    e0 = base.energy()
    if kind == "shear":
        p = Pair(model, dim, delta)
        _prepare(p, e)
        alpha = p.radius.sum() / (p.radius.sum() - p.delta)  # centre velocities count (R1 + R2)/distance times
        p.vel[1, 1] = x / (DT * alpha)
        out = p.step()
        return p.energy() - e0, float(out["ft"][1]), p.stiffness()[1]
    wj = x / DT / (1.0 + RADII[1] / RADII[0])
    p = Pair(model, dim, delta, w_i=-RADII[1] / RADII[0] * wj * axis, w_j=wj * axis)
    _prepare(p, e)
    out = p.step()
    return p.energy() - e0, float(-out["torque_j"] @ axis), p.stiffness()[2]


def _coordinates(e, dim) -> list[tuple[str, float, object]]:
    """The generalised displacements of the effect's slot: (kind, scale, axis)."""
    kind = slot_row(e.slot).combine
    if kind == "normal":
        return [("normal", 1e-7, None)]
    if kind == "shear":
        return [("shear", 1e-8, None)]
    if kind == "moment":
        axes = [np.array([0.0, 0.0, 1.0])]  # bending (n = x)
        if dim == 3:
            axes.append(np.array([1.0, 0.0, 0.0]))  # twist about n
        return [("moment", 1e-6, a) for a in axes]
    return []


def _springs(e, dim):
    """[(kind, x, h, U, U(x + h), U(x - h), F, F(x + h), F(x - h), stiffness)] along each
    generalised displacement of the effect's slot, or the reason there is nothing to check."""
    row = slot_row(e.slot)
    coords = _coordinates(e, dim)
    if not row.energy:
        return "not applicable: the slot stores no energy"
    if not coords:
        return "not applicable: a state slot"
    rows = []
    for kind, scale, axis in coords:
        for x in (0.5 * scale, scale):
            h = 1e-3 * x
            up, f_up, _ = _generalised(e, dim, kind, x + h, axis)
            down, f_down, _ = _generalised(e, dim, kind, x - h, axis)
            u, f, k = _generalised(e, dim, kind, x, axis)
            rows.append((kind, x, h, u, up, down, f, f_up, f_down, k))
    if all(r[4] == r[5] for r in rows):
        return "not applicable: stores no energy (a viscous or constant law)"
    return rows


def _energy(e, dim) -> str:
    rows = _springs(e, dim)
    if isinstance(rows, str):
        return rows
    largest = max(abs(r[6]) for r in rows)
    for kind, x, h, u, up, down, f, f_up, f_down, k in rows:
        if up == down and kind != "normal":
            # no spring along this coordinate (a rolling law about the normal): no force either
            _close(f"{dim}D {kind} force without stored energy", f, 0.0, 0.0, 1e-9 * largest + 1e-300)
            continue
        if not f > 0.0:
            raise _Fail(f"{dim}D {kind}: the force {f:g} at x = {x:g} does not resist the displacement")
        _close(f"{dim}D {kind} F = dU/dx at x = {x:g}", (up - down) / (2 * h), f, 1e-5)
    return "passed"


def _stiffness(e, dim) -> str:
    if not slot_row(e.slot).stiffness:
        return "not applicable: the slot declares no stiffness"
    rows = _springs(e, dim)
    if isinstance(rows, str):
        return rows
    for kind, x, h, u, up, down, f, f_up, f_down, k in rows:
        if up == down and kind != "normal":
            continue
        _close(f"{dim}D {kind} stiffness against the derivative of its force at x = {x:g}", k,
               (f_up - f_down) / (2 * h), 1e-5)
    return "passed"


def _wall(e, dim) -> str:
    row = slot_row(e.slot)
    if not row.wall:
        return "not applicable: the slot has no wall law"
    k = effects.kernels()
    model = model_with(e.slot, e.name)
    lp, li = model.compile(dim)
    r = RADII[0]
    if row.wall_energy:  # the elastic law: force, energy and stiffness against each other
        for d in (1e-8, 1e-7, 1e-6):
            h = 1e-3 * d
            delta = np.array([d - h, d, d + h])
            fe, u, kt = k.wall_forces(lp, li, delta, np.full(3, r))
            if not (fe[1] > 0 and u[1] > 0 and fe[2] > fe[0]):
                raise _Fail(f"{dim}D wall law at overlap {d:g} m: force {fe[1]:g} N and energy {u[1]:g} J must be "
                            f"> 0 and the force must grow with the overlap")
            _close(f"{dim}D wall_energy' = wall_force at overlap {d:g} m", (u[2] - u[0]) / (2 * h), fe[1], 1e-5)
            _close(f"{dim}D wall stiffness = dF/ddelta at {d:g} m", kt[1], (fe[2] - fe[0]) / (2 * h), 1e-5)
            f, kw, fel = k.wall_contact(r - d, r, 1.0, 0.0, 0.0, 1.0, lp, li)
            _close(f"{dim}D wall_contact elastic force", fel, fe[1], 1e-9)  # its overlap r - (r - d) rounds
            _close(f"{dim}D wall secant stiffness", kw, fe[1] / d, 1e-8)
        return "passed"
    # a slot that adds to the wall force (a dashpot): it must oppose the grain's motion
    m, d = 1e-5, 1e-7
    rest = k.wall_contact(r - d, r, m, 0.0, 0.0, 1.0, lp, li)[0]
    for v in (-1e-3, 1e-3):
        for sign in (1.0, -1.0):
            f = k.wall_contact(sign * (r - d), r, m, v, 0.0, sign, lp, li)[0]
            if not (f - sign * rest) * v < 0.0:
                raise _Fail(f"{dim}D wall: the {e.slot} force {f - sign * rest:g} N does not oppose the velocity "
                            f"{v:g} m/s (wall side {sign:+g})")
    return "passed"


def check_effect(module: ModuleType, dims=None) -> dict[str, str]:
    """Run every generic check and the module's reference cases on an effect (registered if needed).

    module: an effect module (contract in :mod:`liquefy.effects.base`); dims: the dimensions to
    check (default: every one the effect supports). Returns {check: "passed ..." or "not
    applicable: why"}; raises AssertionError naming the effect, the check and the numbers on a
    failure."""
    e = effect_from_module(module)
    registered = effects.registry().get(e.slot, {}).get(e.name)
    if registered is None or registered.module is not module:
        e = effects.register(module)
    dims = tuple(e.dims if dims is None else dims)
    report: dict[str, str] = {}
    checks = [("reference", lambda: _reference(e, getattr(module, "REFERENCE_CASES", ()), dims))]
    for dim in dims:
        checks += [(f"{name} {dim}D", lambda dim=dim, run=run: run(e, dim))
                   for name, run in (("objectivity", _objectivity), ("newton", _newton), ("exchange", _exchange),
                                     ("energy", _energy), ("stiffness", _stiffness), ("wall", _wall))]
    for name, run in checks:
        try:
            result = run()
        except _Fail as err:
            raise AssertionError(f"{e.slot} {e.name!r} ({module.__name__}): {name}: {err}") from None
        report[name] = result
    return report
