"""Two-particle tests of the contact laws against hand-computed values (HOOMD-blue style)."""
import math

import numpy as np
import pytest

from liquefy.errors import SimulationBlowUp
from liquefy.laws import ContactModel
from liquefy.measure import contact_table
from liquefy.simulation import Simulation
from liquefy.state import Particles

E, RHO, R = 5e8, 2660.0, 1e-3


def pair_sim(dim, model, v0=0.1, r=(R, R), dt_frac=1e-3):
    """Two particles approaching along x at relative speed v0 (free space, no local damping)."""
    x = np.zeros((2, dim))
    x[0, 0] = -r[0] - 1e-6
    x[1, 0] = r[1] + 1e-6
    v = np.zeros((2, dim))
    v[0, 0] = 0.5 * v0
    v[1, 0] = -0.5 * v0
    p = Particles.create(x, np.array(r), RHO, velocities=v)
    sim = Simulation(p, model=model, damping=0.0, dt=1.0)
    m = p.mass
    mstar = m[0] * m[1] / (m[0] + m[1])
    return sim, mstar


def collide(sim):
    """Run until the particles separate; contact duration [s] and relative velocity after."""
    t_in = t_out = None
    for _ in range(200000):
        sim.run(1)
        touching = bool(sim.touch.any())
        if touching and t_in is None:
            t_in = sim.time - sim.dt
        if t_in is not None and not touching:
            t_out = sim.time - sim.dt
            break
    assert t_out is not None, "particles never separated"
    vrel = sim.particles.vel[1, 0] - sim.particles.vel[0, 0]
    return t_out - t_in, vrel


@pytest.mark.parametrize("dim", [2, 3])
def test_linear_contact_duration(dim):
    sim, mstar = pair_sim(dim, ContactModel())
    kn = 2 * E * R * R / (2 * R) if dim == 3 else 2 * E * R / (2 * R)  # 3D: 2E R*, 2D: 2E rmin/(R1+R2)
    tc = math.pi * math.sqrt(mstar / kn)
    sim.dt = tc / 2000
    duration, vrel = collide(sim)
    assert duration == pytest.approx(tc, rel=0.01)
    assert vrel == pytest.approx(0.1, rel=1e-3)  # elastic: the relative velocity is reversed


def test_hertz_contact_duration():
    nu = 0.25
    model = ContactModel(normal="hertz", params={"young": E, "poisson": nu})
    v0 = 0.1
    sim, mstar = pair_sim(3, model, v0=v0)
    estar = E / (2 * (1 - nu**2))
    kh = 4 / 3 * estar * math.sqrt(R / 2)
    dmax = (5 * mstar * v0**2 / (4 * kh)) ** 0.4
    tc = 2.9432 * dmax / v0  # Johnson (1985) eq. 11.24
    sim.dt = tc / 2000
    duration, vrel = collide(sim)
    assert duration == pytest.approx(tc, rel=0.01)


@pytest.mark.parametrize("normal,dim", [("linear", 2), ("linear", 3), ("hertz", 3)])
@pytest.mark.parametrize("e", [0.3, 0.8])
def test_restitution(normal, dim, e):
    params = {"restitution": e}
    if normal == "hertz":
        params.update(young=E, poisson=0.25)
    model = ContactModel(normal=normal, damping="viscous", params=params)
    sim, mstar = pair_sim(dim, model, v0=0.2)
    kn = E * R if dim == 3 else E  # equal grains: 2 E R* = E R (3D), 2 E rmin/(R1+R2) = E (2D)
    sim.dt = math.pi * math.sqrt(mstar / kn) / 2000  # ~2000 steps per contact
    _, vrel = collide(sim)
    assert vrel / 0.2 == pytest.approx(e, rel=0.01)  # approach at -0.2 m/s, separation at +e 0.2


def sliding_setup(dim, phi=30.0, overlap=1e-6, v=1e-3, model=None):
    """Particle 0 at rest, particle 1 pressed onto it with a fixed overlap and dragged along x."""
    x = np.zeros((2, dim))
    x[1, 1] = 2 * R - overlap
    vel = np.zeros((2, dim))
    vel[1, 0] = v
    p = Particles.create(x, [R, R], RHO, velocities=vel, fixed=[True, True])
    model = model or ContactModel(params={"friction_deg": phi})
    return Simulation(p, model=model, damping=0.0, dt=1e-7)


@pytest.mark.parametrize("dim", [2, 3])
def test_sliding_starts_at_coulomb_limit(dim):
    phi, overlap, v, dt = 30.0, 1e-6, 1e-3, 1e-7
    sim = sliding_setup(dim, phi, overlap, v)
    kn = 2 * E * R / 2 if dim == 3 else E
    ks = 0.1 * kn
    fn = kn * overlap
    limit = math.tan(math.radians(phi)) * fn
    mu = math.tan(math.radians(phi))
    sim.run(10)
    # elastic branch: the force on particle 1 (j) opposes its motion and grows by ks v dt per step
    assert contact_table(sim)["ft"][0, 0] == pytest.approx(-10 * ks * v * dt, rel=1e-3)
    onset = limit / (ks * v * dt)  # steps to reach the Coulomb limit (Fn nearly constant)
    block = 50
    rows = []
    while sim.nstep < 2 * onset:
        sim.run(block)
        c = contact_table(sim)
        rows.append((sim.nstep, np.linalg.norm(c["ft"][0]), c["fn"][0], bool(c["sliding"][0])))
    steps, ft, fn_now, slide = (np.array(a) for a in zip(*rows))
    first = int(np.argmax(slide))
    assert 0 < first and slide[first:].all() and not slide[:first].any()
    # below the limit before sliding; sliding starts when the elastic force reaches tan(phi) Fn, with
    # the current Fn (dragging 1 along x lengthens the centre distance, unloading the contact by <1 %)
    assert np.all(ft[:first] < mu * fn_now[:first])
    assert ft[first - 1] > mu * fn_now[first - 1] - block * ks * v * dt
    assert steps[first] == pytest.approx(onset, rel=0.02)
    # and stays on the limit
    assert ft[first:] == pytest.approx(mu * fn_now[first:], rel=1e-9)
    assert fn_now[0] == pytest.approx(fn, rel=1e-2)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_frictionless_contact_slides_when_dragged_and_carries_no_shear(dim):
    """Friction 0 (every e_min compression) takes the short path of the Coulomb law: no shear force,
    no spring, and the contact slides exactly when it is dragged (as the full update says: a
    non-zero trial spring scaled back to a zero limit); a spring left from a frictional state is
    cleared on the first step at friction 0."""
    sim = sliding_setup(dim, phi=0.0)
    sim.run(20)
    c = contact_table(sim)
    assert c["fn"][0] > 0 and np.all(c["ft"][0] == 0.0) and bool(c["sliding"][0])
    assert np.all(sim.history == 0.0) and np.all(sim.particles.angvel == 0.0)
    still = sliding_setup(dim, phi=0.0, v=0.0)
    still.run(20)
    assert not contact_table(still)["sliding"][0] and np.all(contact_table(still)["ft"][0] == 0.0)
    loaded = sliding_setup(dim, phi=30.0)
    loaded.run(20)
    assert np.linalg.norm(contact_table(loaded)["ft"][0]) > 0
    loaded.particles.vel[:] = 0.0
    loaded.set_params(friction_deg=0.0)
    loaded.run(1)
    c = contact_table(loaded)
    assert bool(c["sliding"][0]) and np.all(c["ft"][0] == 0.0) and np.all(loaded.history == 0.0)
    loaded.run(1)
    assert not contact_table(loaded)["sliding"][0]


@pytest.mark.parametrize("dim", [2, 3])
def test_rolling_moment_saturates(dim):
    eta, kr_alpha, overlap, dt = 0.5, 0.15, 1e-6, 1e-7
    model = ContactModel(rolling="rolling", params={"friction_deg": 89.0, "rolling_stiffness": kr_alpha,
                                                    "rolling_coefficient": eta})
    sim = sliding_setup(dim, overlap=overlap, v=0.0, model=model)
    w = 20.0  # particle 1 spins about z (a rolling axis: normal is along y)
    sim.particles.angvel[1, 2] = w
    kn = 2 * E * R / 2 if dim == 3 else E
    kr = kr_alpha * 0.1 * kn * R * R
    limit = eta * R * kn * overlap
    sim.run(5)
    assert contact_table(sim)["rolling_moment"][0, 2] == pytest.approx(-5 * kr * w * dt, rel=1e-3)  # resists j's spin
    mz = []
    while sim.nstep < 3 * limit / (kr * w * dt):
        sim.run(50)
        mz.append(contact_table(sim)["rolling_moment"][0, 2])
    mz = np.array(mz)
    assert np.max(np.abs(mz)) <= limit * (1 + 1e-9)
    assert abs(mz[-1]) == pytest.approx(limit, rel=1e-6)


@pytest.mark.parametrize("dim", [2, 3])
def test_rolling_on_plane_decelerates(dim):
    """A ball rolling on a plane (a huge fixed grain) under gravity, rolling moment at its plastic
    limit: a = -eta g / (1 + I/(m r^2)), i.e. 5/7 eta g for a sphere, 2/3 eta g for a disc."""
    eta, g, big = 0.05, 9.81, 1e4 * R
    model = ContactModel(rolling="rolling", params={"friction_deg": 60.0, "rolling_stiffness": 0.15,
                                                    "rolling_coefficient": eta})
    x = np.zeros((2, dim))
    x[0, 1] = -big
    x[1, 1] = R - 2e-8
    p = Particles.create(x, [big, R], RHO, fixed=[True, False])
    v0 = 0.05
    p.vel[1, 0] = v0
    p.angvel[1, 2] = -v0 / R  # rolling without slip to the right
    sim = Simulation(p, model=model, damping=0.0, gravity=[0.0, -g] + ([0.0] if dim == 3 else []), dt=2e-7)
    sim.run(20000)  # settle the elastic parts of the springs
    v1, t1 = p.vel[1, 0], sim.time
    sim.run(50000)
    a = (p.vel[1, 0] - v1) / (sim.time - t1)
    expected = -eta * g / (1 + (0.4 if dim == 3 else 0.5))
    assert a == pytest.approx(expected, rel=0.03)
    assert not sim.slide.any()  # still rolling, not sliding
    assert abs(p.vel[1, 0] + R * p.angvel[1, 2]) < 0.02 * v0


def test_bond_breaks_in_tension():
    model = ContactModel(cohesion="bond", params={"normal_cohesion": 1e5, "shear_cohesion": 1e5})
    sim = sliding_setup(3, overlap=1e-7, v=0.0, model=model)
    assert sim.bond_contacts() == 1
    sim.particles.vel[1, 1] = 1e-3  # pull apart
    strength = 1e5 * R * R
    kn = E * R
    forces = []
    for _ in range(5000):
        sim.run(1)
        c = contact_table(sim)
        forces.append(c["fn"][0] if c["fn"].size else None)
    tension = [f for f in forces if f is not None and f < 0]
    assert tension, "the bond never carried tension"
    assert min(tension) >= -strength * (1 + 1e-9)
    assert min(tension) <= -strength + kn * 1e-3 * 1e-7 * 1.01
    assert forces[-1] is None  # broken for good, particles apart
    assert not sim.hb.any()


def test_parameter_errors_name_the_parameter():
    with pytest.raises(ValueError, match=r"friction_deg = 95.*\[0.0, 89.9\]"):
        ContactModel(params={"friction_deg": 95})
    with pytest.raises(ValueError, match="rolling_stiffness"):
        ContactModel(params={"rolling_stiffness": 0.1})  # rolling sub-model not selected
    with pytest.raises(ValueError, match="normal = 'spring'"):
        ContactModel(normal="spring")
    with pytest.raises(ValueError, match="restitution"):
        ContactModel(damping="viscous", params={"restitution": 0.0})


def test_model_round_trip_and_effect():
    m = ContactModel(params={"friction_deg": 25.0})
    assert ContactModel.from_dict(m.to_dict()) == m
    m2 = m.with_effect("rolling", "rolling", rolling_stiffness=0.2)
    assert m2.rolling == "rolling" and m2.params["rolling_stiffness"] == 0.2
    assert m2.params["friction_deg"] == 25.0


def test_blow_up_is_reported():
    """A confined cubic lattice of overlapping grains with a step four times the critical one: the
    oscillations grow until an overlap exceeds a radius or values overflow, and the error says
    which particles and what to change."""
    from liquefy.walls import Walls
    n = 4
    g = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * 1.98 * R
    p = Particles.create(x, np.full(len(x), R), RHO)
    dt = 4 * math.sqrt(p.mass[0] / (E * R))
    sim = Simulation(p, Walls.box([0.0] * 3, [n * 1.98 * R] * 3), damping=0.0, dt=dt)
    with pytest.raises(SimulationBlowUp, match=r"(particles \d+ and \d+ overlap|particle \d+ has a non-finite).*lower dt"):
        sim.run(2000)


@pytest.mark.parametrize("dim", [2, 3])
def test_a_bond_keeps_its_pair_when_pulled_open_wider_than_the_skin(dim):
    """The neighbour list holds every bonded pair however far apart its grains are pulled: a pair
    dropped from it at a rebuild would lose its bond (and the force holding the grains) silently.
    Two free grains bonded at contact fly apart at a speed that stretches the bond to three skins;
    the bond, far too strong to break, pulls them back: after one period of the bonded spring they
    are back at contact, separating again at the speed they started with."""
    model = ContactModel(cohesion="bond", params={"normal_cohesion": 1e12, "shear_cohesion": 1e12})
    x = np.zeros((2, dim))
    x[1, 1] = 2 * R * (1 - 1e-9)  # touching, with no force to speak of
    p = Particles.create(x, [R, R], RHO)
    mstar = 0.5 * p.mass[0]
    kn = E * R if dim == 3 else E
    omega = math.sqrt(kn / mstar)
    skin = 0.02 * R
    v = 3.0 * skin * omega  # amplitude of the stretch: v / omega = 3 skins
    period = 2 * math.pi / omega
    sim = Simulation(p, model=model, damping=0.0, dt=period / 4000, skin=skin)
    assert sim.bond_contacts() == 1
    p.vel[0, 1] = -0.5 * v
    p.vel[1, 1] = 0.5 * v
    gaps = []
    for _ in range(400):
        sim.run(10)
        gaps.append(p.pos[1, 1] - p.pos[0, 1] - 2 * R)
    assert max(gaps) > 2.9 * skin  # the pair left the skin, and rebuilds happened out there
    assert sim.rebuilds > 2
    assert sim.hb.sum() == 1  # still bonded
    assert abs(gaps[-1]) < 0.02 * v / omega
    assert p.vel[1, 1] - p.vel[0, 1] == pytest.approx(v, rel=1e-3)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("direction,v0", [((0.0, 1.0, 0.0), 50.0), ((1.0, 1.0, 0.0), 5.0), ((1.0, 0.7, 0.4), 5.0)])
def test_a_head_on_collision_carries_no_shear(dim, direction, v0):
    """Two grains meeting head on have no tangential relative velocity, only its rounding noise
    (v - (v.n) n is not exactly zero). The shear spring must stay at that noise. Carrying the spring
    into the new tangent plane rescales it to keep its length; applied to noise lying along n, that
    rescale blew it up to the Coulomb limit (|Ft| = tan(30 deg) Fn) within the collision, along an
    axis and along a diagonal alike, before the carry left such vectors unscaled. The skew line is
    the control: there the old carry kept the noise at 1e-15 Fn too."""
    d = np.array(direction[:dim])
    d /= np.linalg.norm(d)
    x = np.array([-(R + 1e-6) * d, (R + 1e-6) * d])
    p = Particles.create(x, [R, R], RHO, velocities=np.array([0.5 * v0 * d, -0.5 * v0 * d]))
    sim = Simulation(p, model=ContactModel(params={"friction_deg": 30.0}), damping=0.0, dt=1e-9)
    fn, ft = [], []
    for _ in range(60):
        sim.run(100)
        c = contact_table(sim)
        if c["fn"].size and c["fn"][0] > 0:
            fn.append(c["fn"][0])
            ft.append(np.linalg.norm(c["ft"][0]))
    assert len(fn) > 50  # the contact lasted
    assert max(ft) < 1e-12 * max(fn)


def test_keep_pairs_puts_missing_held_pairs_back_in_order_with_their_history():
    """The merge of neighbours.keep_pairs on hand-made lists: held old pairs the new list lacks come
    back between the new row's pairs, sorted by j, with their old history; pairs in both lists keep
    the new list's history; a held pair the new list has is not doubled; nothing held: the same arrays."""
    from liquefy.neighbours import keep_pairs

    def csr(pairs, n):
        pi = np.array([i for i, _ in pairs], np.int32)
        pj = np.array([j for _, j in pairs], np.int32)
        istart = np.searchsorted(pi, np.arange(n + 1)).astype(np.int64)
        return pi, pj, istart

    n = 6
    old = [(0, 2), (0, 4), (1, 5), (2, 3), (3, 5)]
    new = [(0, 1), (0, 3), (0, 5), (2, 3), (4, 5)]
    opi, opj, oistart = csr(old, n)
    npi, npj, nistart = csr(new, n)
    ohist = np.array([[10.0 * k + c for c in range(2)] for k in range(len(old))])
    nhist = -np.array([[10.0 * k + c for c in range(2)] for k in range(len(new))])
    held = np.array([True, True, True, True, False])  # (3, 5) not held: it stays out
    pi, pj, istart, hist = keep_pairs(npi, npj, nistart, nhist, opi, opj, oistart, ohist, held)
    got = list(zip(pi.tolist(), pj.tolist()))
    assert got == [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (1, 5), (2, 3), (4, 5)]
    assert istart.tolist() == [0, 5, 6, 7, 7, 8, 8] and pi.dtype == np.int32 and pj.dtype == np.int32
    want = {(0, 2): ohist[0], (0, 4): ohist[1], (1, 5): ohist[2], (2, 3): nhist[3], (0, 1): nhist[0]}
    for pair, h in want.items():
        np.testing.assert_array_equal(hist[got.index(pair)], h)
    same = keep_pairs(npi, npj, nistart, nhist, opi, opj, oistart, ohist, np.zeros(len(old), np.bool_))
    assert all(a is b for a, b in zip(same, (npi, npj, nistart, nhist)))


def _shaken_box(model, use_all_effects):
    """40 discs of a random cloud in a closed box, shot off at up to 1 m/s for 3000 steps in blocks of 10: impacts,
    sliding, rolling, wall contacts and neighbour rebuilds. use_all_effects: run on the kernels of
    every registered effect instead of those of the model's own effects (what a Simulation uses)."""
    from liquefy import effects, engine
    from liquefy.packing import random_cloud
    from liquefy.walls import Walls

    rng = np.random.default_rng(4)
    x, r, lo, hi = random_cloud(rng.uniform(0.8 * R, 1.2 * R, 40), 2, seed=4)
    p = Particles.create(x, r, RHO, velocities=rng.uniform(-1.0, 1.0, (40, 2)))
    sim = Simulation(p, Walls.box(lo, hi), model=model, damping=0.0)
    # set either way: engine.kernels goes over to every effect's once a process has run a second law
    sim.kernels = (lambda: engine.kernels()) if use_all_effects else (lambda: effects.kernels(model.names()))
    seen = {"wall contacts": 0, "sliding contacts": 0}
    for _ in range(300):    # a wall contact is counted when a block ends on one: short blocks
        sim.run(10)
        seen["wall contacts"] += int(sim.walls.contacts.sum())
        seen["sliding contacts"] += int(np.count_nonzero(sim.slide))
    return sim, seen


@pytest.mark.slow
@pytest.mark.parametrize("slots", [{}, {"rolling": "rolling", "damping": "viscous"}])
def test_the_kernels_of_a_models_own_effects_give_the_all_effects_kernels_bits(slots):
    """A Simulation compiles only its model's effects (Simulation.kernels): the result must be the
    registry-wide kernels' bit for bit (the same operations in the same order, only the branches of
    other sub-models left out). The main job's law, and one with an optional slot's effect on."""
    model = ContactModel(params={"young": E, "friction_deg": 30.0}, **slots)
    (own, seen), (every, _) = _shaken_box(model, False), _shaken_box(model, True)
    assert own.kernels() is not every.kernels()  # two modules ran
    assert own.rebuilds > 1 and min(seen.values()) > 0, (own.rebuilds, seen)
    for name in ("pos", "vel", "angvel"):
        np.testing.assert_array_equal(getattr(own.particles, name), getattr(every.particles, name))
    for name in ("force", "torque", "history", "pi", "pj", "fck", "touch", "slide"):
        np.testing.assert_array_equal(getattr(own, name), getattr(every, name))
    np.testing.assert_array_equal(own.walls.force, every.walls.force)


def test_a_process_compiles_its_first_laws_own_effects_and_every_effect_from_its_second_law(monkeypatch):
    """engine.kernels: the kernels of the first law's own effects (the main job's case), and from a second
    law on every registered effect's (one compilation for all the laws of a loop worker or a suite)."""
    from liquefy import effects, engine

    monkeypatch.setattr(engine, "_LAWS", set())
    plain, rolling = ContactModel(), ContactModel(rolling="rolling")
    own = engine.kernels(plain)
    assert own is effects.kernels(plain.names()) and own is not effects.kernels()
    assert engine.kernels(ContactModel(params={"friction_deg": 10.0})) is own   # the same law, other values
    assert engine.kernels(rolling) is effects.kernels()
    assert engine.kernels(plain) is effects.kernels()
