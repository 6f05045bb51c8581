"""Every registered contact effect checks itself, HOOMD-style, and a user's effect or slot is one file.

For each sub-model of ``liquefy.effects.registry()``: :func:`liquefy.testing.check_effect` runs its
own ``REFERENCE_CASES`` (hand-computed two-particle forces, torques and energies kept in the
effect's module) and the generic checks (energy, objectivity, Newton with the force computed both
ways, i <-> j exchange of the history, wall law, stiffness against finite differences). Faulty
effects written here show that each check fails when its property is broken; a user's effect, a
user's slot (a constant adhesion pull) and those faulty ones are compiled in one subprocess, so
this session's kernels stay the registry's.
"""
import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from liquefy import effects
from liquefy.effects.base import slot_row
from liquefy.laws import ContactModel
from liquefy.testing import check_effect

EFFECTS = [(slot, name) for slot, models in effects.registry().items() for name, e in models.items()
           if not e.is_none]


@pytest.mark.parametrize("slot,name", EFFECTS)
def test_every_registered_effect_passes_check_effect(slot, name):
    e = effects.get(slot, name)
    report = check_effect(e.module)
    assert report["reference"].startswith("passed (") and int(report["reference"].split("(")[1].split()[0]) >= 2
    row = slot_row(slot)
    stores = row.energy  # every built-in of an energy slot stores some: the check must run
    for dim in e.dims:
        for check in ("objectivity", "newton", "exchange"):
            assert report[f"{check} {dim}D"].startswith("passed"), (check, report)
        if stores:
            assert report[f"energy {dim}D"] == "passed" and report[f"stiffness {dim}D"] == "passed", report
        else:
            assert report[f"energy {dim}D"].startswith("not applicable"), report
        assert report[f"wall {dim}D"] == ("passed" if row.wall else "not applicable: the slot has no wall law")
    assert set(report) == {"reference"} | {f"{c} {d}D" for d in e.dims for c in
                                           ("objectivity", "newton", "exchange", "energy", "stiffness", "wall")}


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


# Each text below is a whole user's file, as a user writes one: its declarations and kernels are written
# out (like the built-ins' in liquefy/effects/), because what is tested is that such a file works alone.
USER_EFFECT = '''
"""A user's effect: a constant-coefficient viscous rolling damper, M = -c (w_j - w_i)_bend."""
import numba

from liquefy.effects import Param
from liquefy.effects.base import R1, R2, Case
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


def _case(w, dim):
    m = -1e-9 * (1 + R2 / R1) * w  # j at w, i at -R2/R1 w about z (no slip): M = -c (w_j - w_i)
    return Case(f"spin {w:g} rad/s", dim, {"rolling_viscosity": 1e-9}, w_i=(0.0, 0.0, -R2 / R1 * w),
                w_j=(0.0, 0.0, w), torque_j=(0.0, 0.0, m), torque_i=(0.0, 0.0, -m), history_after=(0.0, 0.0, m))


REFERENCE_CASES = tuple(_case(w, dim) for dim in (2, 3) for w in (1.0, 30.0))
'''

USER_SLOT = '''
"""A user's slot and its effect: a constant adhesion pull at every touching contact."""
import numba

from liquefy.effects import Param, Slot
from liquefy.effects.base import Case, case_kn
from liquefy.numba_options import KERNEL

ROW = Slot("adhesion", "a constant pull between touching grains (test slot)", "normal",
           "force(lp, {{o}}, g.delta, ri, rj)", ("fa",))
SLOT = "adhesion"
NAME = "{name}"
MEANING = "constant adhesion pull (test effect)"
SOURCE = "tests/test_effects.py"
PARAMS = (Param("pull_force", 1e-3, 0.0, 10.0, "N", "pull F_a", (1e-6, 1e-2), "log", off=0.0),)
HISTORY = 0
COEFFICIENTS = ("pull",)


def coefficients(params, dim, names):
    return (params["pull_force"],)


@numba.njit(**KERNEL, inline="always")
def force(lp, o, delta, ri, rj):
    return -lp[o] * {factor}  # compression > 0: a pull


REFERENCE_CASES = tuple(
    Case(f"pull at {{d:g}} m", dim, {{"pull_force": 0.01}}, delta=d, fn=case_kn(dim) * d,
         fntot=case_kn(dim) * d - 0.01, force=(0.01 - case_kn(dim) * d, 0.0, 0.0))
    for dim in (2, 3) for d in (1e-7, 1e-6))
'''

#: an elastic rolling spring, and copies of it each broken in one way (placeholders below)
SPRING = '''
"""An elastic rolling spring (test effect): M <- rotate(M) - k w_bend dt, U = |M|^2 / (2 k)."""
import numba

from liquefy.effects import Param
from liquefy.effects.base import R1, R2, Case
from liquefy.effects.geometry import onto_plane
from liquefy.numba_options import KERNEL

SLOT = "rolling"
NAME = "{name}"
MEANING = "elastic rolling spring (test effect)"
SOURCE = "tests/test_effects.py"
PARAMS = (Param("spring_kr", 1e-4, 0.0, 1.0, "N m/rad", "k", (1e-6, 1e-2), "log"),)
HISTORY = 3
HISTORY_KIND = "{kind}"
COEFFICIENTS = ("k",)


def coefficients(params, dim, names):
    return (params["spring_kr"],)


@numba.njit(**KERNEL, inline="always")
def force(lp, o, hist, k, h, g, fn, kt, dt):
    mx, my, mz = onto_plane(hist[k, h], hist[k, h + 1], hist[k, h + 2], g)
    on = g.ox * g.nx + g.oy * g.ny + g.oz * g.nz
    kr = lp[o] * {asym}
    mx -= kr * (g.ox - on * g.nx) * dt
    my -= kr * (g.oy - on * g.ny) * dt
    mz -= kr * (g.oz - on * g.nz) * dt
    hist[k, h] = mx
    hist[k, h + 1] = my
    hist[k, h + 2] = mz
    return mx, my, mz


@numba.njit(**KERNEL, inline="always")
def stiffness(lp, o, dim, ri, rj, kt):
    return {stiff} * lp[o]


@numba.njit(**KERNEL, inline="always")
def energy(lp, o, dim, ri, rj, delta, fn, kt, hist, k, h):
    return {energy} * 0.5 * (hist[k, h] ** 2 + hist[k, h + 1] ** 2 + hist[k, h + 2] ** 2) / lp[o]


def _case(w, dim):
    m = -1e-4 * {ref} * (1 + R2 / R1) * w * 1e-7  # one step of dt = 1e-7 s bending (no slip)
    return Case(f"bend {{w:g}} rad/s", dim, {{"spring_kr": 1e-4}}, w_i=(0.0, 0.0, -R2 / R1 * w), w_j=(0.0, 0.0, w),
                torque_j=(0.0, 0.0, m), torque_i=(0.0, 0.0, -m), history_after=(0.0, 0.0, m))


REFERENCE_CASES = tuple(_case(w, dim) for dim in (2, 3) for w in (1.0, 10.0))
'''

GOOD = dict(kind="pseudovector", asym="1.0", stiff="1.0", energy="1.0", ref="1.0")
#: name: (what is broken, the check that must catch it)
FAULTS = {
    "spring_bad_reference": (dict(ref="1.01"), "reference"),
    "spring_bad_energy": (dict(energy="2.0"), "energy"),
    "spring_bad_stiffness": (dict(stiff="2.0"), "stiffness"),
    "spring_bad_kind": (dict(kind="pseudoscalar"), "exchange"),
    "spring_one_sided": (dict(asym="(g.ri / g.rj)", ref="(R1 / R2)"), "exchange"),
}

USER_RUN = '''
import json
import sys

import numpy as np

sys.path.insert(0, sys.argv[1])
import importlib

from fabric import load_snapshot
from liquefy import effects, io, measure
from liquefy.laws import ContactModel
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.testing import check_effect
from liquefy.walls import Walls

names = json.loads(sys.argv[2])
modules = {name: importlib.import_module(name) for name in names}
effects.add_slot(modules["pull"].ROW)
for m in modules.values():
    effects.register(m)
out = {"checks": {}}
# a third party's effects run liquefy's checks in their own suite; the broken ones must fail them
for name, m in modules.items():
    try:
        out["checks"][name] = check_effect(m)
    except AssertionError as e:
        out["checks"][name] = {"failed": str(e)}

# the rolling damper resists the spin of a free grain on a fixed one
model = ContactModel(rolling="rolling_damper", params={"rolling_viscosity": 1e-9})
x = np.array([[0.0, 0.0], [2e-3 - 1e-7, 0.0]])
p = Particles.create(x, [1e-3, 1e-3], fixed=[True, False])
p.angvel[1, 2] = 10.0
sim = Simulation(p, model=model, damping=0.0, dt=1e-7)
sim.run(10)
out["damper"] = [float(sim.hr[0, 2]), float(p.angvel[1, 2])]

# a 3 x 3 x 3 lattice of overlapping spheres pressed by the walls, every grain held (nothing moves):
# the stress with the pull minus the stress without it is the pull's own sum
r, gap = 1e-3, 1e-6
g = np.arange(3) * (2 * r - gap)
x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
p = Particles.create(x, np.full(27, r), fixed=np.ones(27, bool))
walls = Walls.box(x.min(0) - r + gap, x.max(0) + r - gap)
sim = Simulation(p, walls, ContactModel(), damping=0.0, dt=1e-7)
sim.run(1)
before = measure.stress_tensor(sim)
fn_before = measure.contact_table(sim)["fn"]
pull = 0.05
sim.model = ContactModel(adhesion="pull", params={"pull_force": pull})
sim.run(1)
c = measure.contact_table(sim)
after = measure.stress_tensor(sim)
own = -pull * np.einsum("ka,kb->ab", c["normal"], c["branch"]) / measure.volume(sim)
io.write_snapshot(sim, sys.argv[1] + "/snap.npz")
snap = load_snapshot(sys.argv[1] + "/snap.npz")
out["stress"] = {"before": before.tolist(), "after": after.tolist(), "own": (0.5 * (own + own.T)).tolist(),
                 "fn_before": fn_before.tolist(), "fn_after": c["fn"].tolist(),
                 "snapshot_fn": np.asarray(snap.contact_fn).tolist(), "contacts": int(c["fn"].size)}
print(json.dumps(out))
'''


@pytest.fixture(scope="module")
def user_extensions(tmp_path_factory):
    """A user's effect in an existing slot, a user's slot with its effect, an elastic spring and
    broken copies of it, each in a file of its own, registered, checked, compiled and run in one
    subprocess (the extra effects do not change this session's kernels, and the extended registry
    compiles once). Returns its JSON results."""
    tmp = tmp_path_factory.mktemp("user_effects")
    files = {"rolling_damper": USER_EFFECT, "pull": USER_SLOT.format(name="pull", factor="1.0"),
             "pull_one_sided": USER_SLOT.format(name="pull_one_sided", factor="(ri / 1e-3)"),
             "spring": SPRING.format(name="spring", **GOOD)}
    for name, (fault, _) in FAULTS.items():
        files[name] = SPRING.format(name=name, **{**GOOD, **fault})
    for name, text in files.items():
        (tmp / f"{name}.py").write_text(textwrap.dedent(text))
    (tmp / "run.py").write_text(USER_RUN)
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, str(tmp / "run.py"), str(tmp), json.dumps(list(files))], cwd=root,
                         text=True, capture_output=True, timeout=3600, env={**os.environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_user_effect_from_its_own_file(user_extensions):
    moment, spin = user_extensions["damper"]
    assert moment == pytest.approx(-1e-9 * spin, rel=1e-2)  # the damper resists the spin
    assert 0 < spin < 10.0


@pytest.mark.slow
def test_a_third_party_effect_runs_check_effect_in_its_own_suite(user_extensions):
    checks = user_extensions["checks"]
    for name in ("rolling_damper", "pull", "spring"):
        report = checks[name]
        assert "failed" not in report, report
        assert report["reference"].startswith("passed") and report["newton 3D"] == "passed"
    assert checks["spring"]["energy 3D"] == checks["spring"]["stiffness 2D"] == "passed"
    # a viscous law and a constant pull store no energy: said so, not passed
    assert checks["rolling_damper"]["energy 3D"].startswith("not applicable")
    assert checks["pull"]["energy 2D"].startswith("not applicable: the slot stores no energy")


@pytest.mark.slow
@pytest.mark.parametrize("name, check", [(n, c) for n, (_, c) in FAULTS.items()] + [("pull_one_sided", "newton")])
def test_each_check_fails_on_the_effect_that_breaks_it(user_extensions, name, check):
    report = user_extensions["checks"][name]
    assert "failed" in report, f"{name} passed every check: {report}"
    assert f"({name}): {check}" in report["failed"], report["failed"]


@pytest.mark.slow
def test_a_new_slot_that_adds_a_normal_force_moves_the_stress_by_its_sum(user_extensions):
    """The slot is one row (no edit of the generator); the kernel records the contact force whole,
    so the stress, the contact table and the snapshot all carry the pull."""
    r = {k: np.array(v) for k, v in user_extensions["stress"].items()}
    assert r["contacts"] >= 50  # the lattice's 54 contacts touch
    assert np.abs(r["own"]).max() > 0.01 * np.abs(r["before"]).max()  # the pull is no rounding error
    change = r["after"] - r["before"]
    assert change == pytest.approx(r["own"], rel=1e-9, abs=1e-12 * np.abs(r["before"]).max())
    assert r["fn_after"] - r["fn_before"] == pytest.approx(np.full(r["fn_after"].size, -0.05), rel=1e-9)
    assert r["snapshot_fn"] == pytest.approx(r["fn_after"], rel=1e-15)
