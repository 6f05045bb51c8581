"""Every registered contact effect, HOOMD-style: tests generated from the registry.

For each sub-model of ``liquefy.effects.registry()``: a two-particle table against its analytic
force (ANALYTIC below: a new effect must add its cases there), force-energy consistency
F = dU/dx by finite differences for the effects that store energy, frame invariance (the pair
rotated) and Newton's third law (forces and moments of the pair balance). The kernel is the
generated ``pair_force``, called on two particles directly.
"""
import importlib.util
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from liquefy import effects
from liquefy.laws import ContactModel

R, E, RHO, DT = 1e-3, 5e8, 2660.0, 1e-7
RADII = (R, 0.8 * R)

EFFECTS = [(slot, name) for slot, models in effects.registry().items() for name, e in models.items()
           if not e.is_none]


def model_with(slot, name, **params):
    """The default model with sub-model ``name`` in ``slot`` (and what it requires)."""
    base = ContactModel()
    e = effects.get(slot, name)
    for other, names in e.requires.items():
        base = base.with_effect(other, names[0])
    return base.with_effect(slot, name, **params)


def dims_of(slot, name):
    return effects.get(slot, name).dims


#: every (slot, sub-model, dimension) the registry supports: each test runs on all of them
CASES = [(s, n, d) for s, n in EFFECTS for d in dims_of(s, n)]


class Pair:
    """Two particles i (at the origin) and j at distance R_i + R_j - delta along the unit normal n."""

    def __init__(self, model, dim, delta, n=None, v_rel=(0.0, 0.0, 0.0), w_i=(0.0, 0.0, 0.0),
                 w_j=(0.0, 0.0, 0.0), radii=RADII):
        self.model, self.dim = model, dim
        self.lp, self.li = model.compile(dim)
        n = np.array([1.0, 0.0, 0.0] if n is None else n, dtype=float)
        self.n = n / np.linalg.norm(n)
        self.radius = np.array(radii, dtype=float)
        self.pos = np.zeros((2, 3))
        self.pos[1] = self.n * (self.radius.sum() - delta)
        # the overlap as the kernel sees it (R_i + R_j - |x_j - x_i| rounds in the last digits)
        dist = float(np.sqrt(np.sum((self.pos[1] - self.pos[0]) ** 2)))
        self.delta = self.radius.sum() - dist
        # centre velocities count (R_i + R_j)/distance times (YADE avoidGranularRatcheting)
        self.alpha = self.radius.sum() / dist
        self.vel = np.zeros((2, 3))
        self.vel[1] = v_rel
        self.angvel = np.array([w_i, w_j], dtype=float)
        vol = 4 / 3 * np.pi * self.radius**3 if dim == 3 else np.pi * self.radius**2
        self.mass = RHO * vol
        self.fixed = np.zeros(2, dtype=np.bool_)
        self.hist = np.zeros((1, int(self.li[effects.LI_NHIST])))

    def column(self, slot):
        h, n = self.model.history_layout()[slot]
        return self.hist[0, h:h + n]

    def step(self, dt=DT):
        out = effects.kernels().pair_force(0, 0, 1, self.pos, self.vel, self.angvel, self.radius, self.mass,
                                           self.fixed, self.lp, self.li, self.hist, dt)
        return {"f_i": np.array(out[0:3]), "t_i": np.array(out[3:6]), "t_j": np.array(out[6:9]),
                "touch": out[10], "sliding": out[11], "fn": out[12]}

    def energy(self):
        k = effects.kernels()
        d = self.radius.sum() - np.linalg.norm(self.pos[1] - self.pos[0])
        fn = self.step_free()["fn"]
        return float(k.contact_energy(self.lp, self.li, self.radius[:1], self.radius[1:], np.array([d]),
                                      np.array([fn]), self.hist)[0])

    def step_free(self):
        """One evaluation that leaves the history as it was (dt = 0, so no increments)."""
        saved = self.hist.copy()
        out = self.step(dt=0.0)
        self.hist[:] = saved
        return out


def kn_linear(dim, r1, r2):
    return 2 * E * r1 * r2 / (r1 + r2) if dim == 3 else 2 * E * min(r1, r2) / (r1 + r2)


# ---------------------------------------------------------------- analytic two-particle table
def case_linear(dim):
    for delta in (1e-8, 1e-7, 1e-6):
        p = Pair(ContactModel(), dim, delta)
        out = p.step()
        kn = kn_linear(dim, *RADII)
        assert out["fn"] == pytest.approx(kn * p.delta, rel=1e-12)
        assert out["f_i"] == pytest.approx(-kn * p.delta * p.n, rel=1e-12)


def case_hertz(dim):
    nu = 0.25
    for delta in (1e-8, 1e-7, 1e-6):
        p = Pair(model_with("normal", "hertz", young=E, poisson=nu), dim, delta)
        rstar = RADII[0] * RADII[1] / sum(RADII)
        fn = 4 / 3 * E / (2 * (1 - nu**2)) * math.sqrt(rstar) * p.delta**1.5
        assert p.step()["f_i"] == pytest.approx(-fn * p.n, rel=1e-12)


def case_viscous(dim):
    e = 0.5
    for vn in (-0.1, 0.05):
        p = Pair(model_with("damping", "viscous", restitution=e), dim, 1e-7, v_rel=(vn, 0.0, 0.0))
        kn = kn_linear(dim, *RADII)
        mstar = p.mass[0] * p.mass[1] / p.mass.sum()
        c = 2 * -math.log(e) / math.sqrt(math.pi**2 + math.log(e) ** 2)
        expected = (-kn * p.delta + c * math.sqrt(mstar * kn) * vn * p.alpha) * p.n
        assert p.step()["f_i"] == pytest.approx(expected, rel=1e-12)


def case_coulomb(dim):
    delta = 1e-7
    kn = kn_linear(dim, *RADII)
    mu = math.tan(math.radians(30.0))
    for v in (1e-3, 1e-2):  # elastic: the spring grows by kt v dt
        p = Pair(ContactModel(), dim, delta, v_rel=(0.0, v, 0.0))
        out = p.step()
        assert out["f_i"][1] == pytest.approx(0.1 * kn * v * p.alpha * DT, rel=1e-9) and not out["sliding"]
    p = Pair(ContactModel(), dim, delta, v_rel=(0.0, 100.0, 0.0))  # beyond the Coulomb limit
    out = p.step()
    assert out["sliding"] and out["f_i"][1] == pytest.approx(mu * kn * p.delta, rel=1e-12)


def case_rolling(dim):
    delta, alpha, eta = 1e-7, 0.15, 0.5
    model = model_with("rolling", "rolling", rolling_stiffness=alpha, rolling_coefficient=eta)
    kr = alpha * 0.1 * kn_linear(dim, *RADII) * RADII[0] * RADII[1]
    for w in (1.0, 10.0):
        p = Pair(model, dim, delta, w_j=(0.0, 0.0, w))
        out = p.step()
        assert p.column("rolling")[2] == pytest.approx(-kr * w * DT, rel=1e-9)
        # the moment acts as +M on j and -M on i, besides the torque of the tangential force
        lever = np.cross(p.n, out["f_i"] - np.dot(out["f_i"], p.n) * p.n)
        ai, aj = RADII[0] - p.delta / 2, RADII[1] - p.delta / 2
        assert out["t_j"][2] - aj * lever[2] == pytest.approx(-kr * w * DT, rel=1e-6)
        assert out["t_i"][2] - ai * lever[2] == pytest.approx(kr * w * DT, rel=1e-6)
    p = Pair(model, dim, delta, w_j=(0.0, 0.0, 1e7))
    p.step()
    assert p.column("rolling")[2] == pytest.approx(-eta * min(RADII) * kn_linear(dim, *RADII) * p.delta, rel=1e-12)


def case_twisting(dim):
    delta, alpha, eta = 1e-7, 2.0, 0.5
    kn = kn_linear(dim, *RADII)
    ktw = alpha * 0.1 * kn * RADII[0] * RADII[1]
    if dim == 2:  # spins normal to the plane have no component along n: no twisting in 2D
        p = Pair(model_with("twisting", "twisting"), dim, delta, w_j=(0.0, 0.0, 10.0))
        p.step()
        assert p.column("twisting")[0] == 0.0
        return
    for w in (1.0, 10.0):
        p = Pair(model_with("twisting", "twisting", twisting_stiffness=alpha), dim, delta, w_j=(w, 0.0, 0.0))
        out = p.step()
        assert p.column("twisting")[0] == pytest.approx(-ktw * w * DT, rel=1e-9)
        assert out["t_j"][0] == pytest.approx(-ktw * w * DT, rel=1e-9)
    p = Pair(model_with("twisting", "twisting", twisting_coefficient=eta), dim, delta, w_j=(1e7, 0.0, 0.0))
    p.step()
    assert p.column("twisting")[0] == pytest.approx(-eta * min(RADII) * kn * p.delta, rel=1e-12)
    p = Pair(model_with("twisting", "twisting"), dim, delta, w_j=(1e7, 0.0, 0.0))  # inf: unlimited
    p.step()
    assert p.column("twisting")[0] == pytest.approx(-ktw * 1e7 * DT, rel=1e-9)


def case_bond(dim):
    model = model_with("cohesion", "bond", normal_cohesion=1e5, shear_cohesion=1e5)
    kn = kn_linear(dim, *RADII)
    area = min(RADII) ** 2 if dim == 3 else 2 * min(RADII)
    for gap in (1e-9, 1e-8):  # surfaces apart, bond in tension below its strength
        p = Pair(model, dim, -gap)
        p.column("cohesion")[0] = 1.0
        out = p.step()
        assert out["touch"] and out["fn"] == pytest.approx(kn * p.delta, rel=1e-9)
        assert out["f_i"] == pytest.approx(-kn * p.delta * p.n, rel=1e-9)  # i is pulled towards j
    gap = 2 * 1e5 * area / kn  # twice the tensile strength: the bond breaks for good
    p = Pair(model, dim, -gap)
    p.column("cohesion")[0] = 1.0
    out = p.step()
    assert not out["touch"] and p.column("cohesion")[0] == 0.0
    assert out["f_i"] == pytest.approx(np.zeros(3))


ANALYTIC = {("normal", "linear"): case_linear, ("normal", "hertz"): case_hertz,
            ("damping", "viscous"): case_viscous, ("tangential", "coulomb"): case_coulomb,
            ("rolling", "rolling"): case_rolling, ("twisting", "twisting"): case_twisting,
            ("cohesion", "bond"): case_bond}


@pytest.mark.parametrize("slot,name,dim", CASES)
def test_two_particle_table(slot, name, dim):
    assert (slot, name) in ANALYTIC, f"{slot} {name!r} has no analytic two-particle case: add one to ANALYTIC"
    ANALYTIC[(slot, name)](dim)


# ---------------------------------------------------------------- force-energy consistency
def generalised(slot, name, dim, x):
    """(U, F): stored energy and generalised force of the effect at the generalised displacement x."""
    model = model_with(slot, name)
    if slot == "normal":
        p = Pair(model, dim, x)
        return p.energy(), p.step_free()["fn"]
    delta = 1e-6
    if slot == "tangential":
        p = Pair(model, dim, delta)
        p.vel[1, 1] = x / (DT * p.alpha)  # a shear displacement x in one step
        p.step()
        e0 = Pair(model, dim, delta).energy()  # the normal spring's share
        return p.energy() - e0, float(np.linalg.norm(p.column("tangential")))
    # a relative rotation x in one step, with R_i w_i + R_j w_j = 0 so the contact point does not slip
    axis = np.array([0.0, 0.0, 1.0] if slot == "rolling" else [1.0, 0.0, 0.0])
    wj = x / DT / (1.0 + RADII[1] / RADII[0])
    p = Pair(model, dim, delta, w_i=-RADII[1] / RADII[0] * wj * axis, w_j=wj * axis)
    p.step()
    e0 = Pair(model, dim, delta).energy()
    return p.energy() - e0, float(np.linalg.norm(p.column(slot)))


CONSERVATIVE = [(s, n) for s, n in EFFECTS if hasattr(effects.get(s, n).module, "energy")]


@pytest.mark.parametrize("slot,name,dim", [c for c in CASES if c[:2] in CONSERVATIVE])
def test_force_is_minus_energy_gradient(slot, name, dim):
    scale = {"normal": 1e-7, "tangential": 1e-8}.get(slot, 1e-6)  # [m] or [rad], elastic range
    for x in (0.5 * scale, scale):
        h = 1e-3 * x
        up, _ = generalised(slot, name, dim, x + h)
        down, _ = generalised(slot, name, dim, x - h)
        _, force = generalised(slot, name, dim, x)
        assert force > 0
        assert (up - down) / (2 * h) == pytest.approx(force, rel=1e-5)


# ---------------------------------------------------------------- frame invariance, Newton
def loaded_pair(slot, name, dim, rot=None):
    """A pair with every kind of relative motion, stepped twice (so that history is carried)."""
    rot = np.eye(3) if rot is None else rot
    model = model_with(slot, name)
    rng = np.random.default_rng(7)
    n = np.array([0.6, 0.8, 0.0]) if dim == 2 else np.array([0.3, -0.5, 0.81])
    v = rng.normal(0, 1e-3, 3)
    wi, wj = rng.normal(0, 5.0, 3), rng.normal(0, 5.0, 3)
    if dim == 2:
        v[2] = 0.0
        wi[:2] = 0.0
        wj[:2] = 0.0
    p = Pair(model, dim, 1e-6, n=rot @ n, v_rel=rot @ v, w_i=rot @ wi, w_j=rot @ wj)
    if slot == "cohesion":
        p.column("cohesion")[0] = 1.0
    p.step()
    p.pos += p.vel * DT
    return p, p.step()


@pytest.mark.parametrize("slot,name,dim", CASES)
def test_frame_invariance(slot, name, dim):
    rot = Rotation.from_euler("xyz", [0.4, -1.1, 2.3]).as_matrix() if dim == 3 else \
        Rotation.from_euler("z", 1.3).as_matrix()
    _, a = loaded_pair(slot, name, dim)
    _, b = loaded_pair(slot, name, dim, rot)
    for key in ("f_i", "t_i", "t_j"):
        scale = np.abs(a[key]).max() + 1e-30
        assert np.abs(b[key] - rot @ a[key]).max() <= 1e-9 * scale, key
    assert a["fn"] == pytest.approx(b["fn"], rel=1e-12)


@pytest.mark.parametrize("slot,name,dim", CASES)
def test_newtons_third_law(slot, name, dim):
    """The kernel gives the force on i; j gets -F. Angular momentum: t_i + t_j + (x_i - x_j) x F_i = 0."""
    p, out = loaded_pair(slot, name, dim)
    f = out["f_i"]
    total = out["t_i"] + out["t_j"] + np.cross(p.pos[0] - p.pos[1], f)
    scale = np.abs(out["t_i"]).max() + np.abs(out["t_j"]).max() + np.linalg.norm(f) * R
    assert np.abs(total).max() <= 1e-12 * scale


# ---------------------------------------------------------------- the registry as the loop sees it
def test_registry_declares_everything_the_loop_needs():
    for slot, name in EFFECTS:
        e = effects.get(slot, name)
        assert e.meaning and e.source, f"{slot} {name!r} lacks its meaning or source"
        for p in e.params:
            assert p.unit and p.meaning and p.scale in ("lin", "log")
            lo, hi = p.calibration
            assert p.low <= lo < hi <= p.high
            assert p.low <= p.default <= p.high
    names = {(e.slot, e.name) for e in effects.candidates(ContactModel())}
    assert ("rolling", "rolling") in names and ("twisting", "twisting") in names
    assert ("normal", "linear") not in names  # the model has it already
    assert ("normal", "hertz") not in {(e.slot, e.name) for e in effects.candidates(ContactModel(), dim=2)}
    with pytest.raises(ValueError, match=r"twisting_stiffness = -1.*\[0.0, 1000000.0\]"):
        ContactModel(twisting="twisting", params={"twisting_stiffness": -1})


def test_register_rejects_incomplete_modules(tmp_path):
    spec = importlib.util.spec_from_loader("half_effect", loader=None)
    module = importlib.util.module_from_spec(spec)
    module.SLOT, module.NAME = "rolling", "half"
    with pytest.raises(ValueError, match="lacks PARAMS"):
        effects.register(module)


USER_EFFECT = '''
"""A user's effect: a constant-coefficient viscous rolling damper, M = -c (w_j - w_i)_bend."""
import numba

from liquefy.effects import Param
from liquefy.numba_options import KERNEL

SLOT = "rolling"
NAME = "rolling_damper"
MEANING = "viscous rolling resistance (test effect)"
SOURCE = "tests/test_effects.py"
PARAMS = (Param("rolling_viscosity", 1e-9, 0.0, 1.0, "N m s", "c", (1e-12, 1e-6), "log", off=0.0),)
HISTORY = 3
HISTORY_KIND = "pseudovector"
COEFFICIENTS = ("c",)


def coefficients(params, dim, names):
    return (params["rolling_viscosity"],)


@numba.njit(**KERNEL, inline="always")
def force(lp, o, hist, k, h, g, fn, kt, dt):
    on = g.ox * g.nx + g.oy * g.ny + g.oz * g.nz
    mx = -lp[o] * (g.ox - on * g.nx)
    my = -lp[o] * (g.oy - on * g.ny)
    mz = -lp[o] * (g.oz - on * g.nz)
    hist[k, h] = mx
    hist[k, h + 1] = my
    hist[k, h + 2] = mz
    return mx, my, mz


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, kt):
    return 0.0


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    return 0.0
'''

USER_RUN = '''
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import my_effect
from liquefy import effects
from liquefy.laws import ContactModel
from liquefy.simulation import Simulation
from liquefy.state import Particles

effects.register(my_effect)
model = ContactModel(rolling="rolling_damper", params={"rolling_viscosity": 1e-9})
x = np.array([[0.0, 0.0], [2e-3 - 1e-7, 0.0]])
p = Particles.create(x, [1e-3, 1e-3], fixed=[True, False])
p.angvel[1, 2] = 10.0
sim = Simulation(p, model=model, damping=0.0, dt=1e-7)
sim.run(10)
print(sim.hr[0, 2], p.angvel[1, 2])
'''


@pytest.mark.slow
def test_user_effect_from_its_own_file(tmp_path):
    """A user's effect in a file of its own is registered, compiled and run (a subprocess, so the
    extra effect does not change this session's kernels)."""
    (tmp_path / "my_effect.py").write_text(textwrap.dedent(USER_EFFECT))
    (tmp_path / "run.py").write_text(USER_RUN)
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(tmp_path / "run.py"), str(tmp_path)], cwd=root, text=True,
                         capture_output=True, timeout=600, env={**__import__("os").environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0, out.stderr[-3000:]
    moment, spin = map(float, out.stdout.split())
    assert moment == pytest.approx(-1e-9 * spin, rel=1e-2)  # the damper resists the spin
    assert 0 < spin < 10.0
