"""Conservation laws, Newton's third law, invariance, threads."""
import math

import numba
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from liquefy import measure
from liquefy.laws import ContactModel
from liquefy.packing import random_cloud
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls

R = 1e-3


def gas(dim, n, seed, model=None, walls=True, speed=0.5, gap=0.02):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.7 * R, 1.3 * R, n)
    x, r, lo, hi = random_cloud(r, dim, seed=seed, gap=gap)
    v = rng.normal(0.0, speed, (n, dim))
    p = Particles.create(x, r, 2660.0, velocities=v)
    p.angvel[:, 2] = rng.normal(0.0, speed / R, n)
    if dim == 3:
        p.angvel[:, :2] = rng.normal(0.0, speed / R, (n, 2))
    w = Walls.box(lo, hi) if walls else None
    return Simulation(p, w, model or ContactModel(), damping=0.0, dt=1.0)


@pytest.mark.parametrize("dim", [2, 3])
def test_energy_conserved_without_damping_or_friction(dim):
    sim = gas(dim, 64 if dim == 2 else 27, 3, ContactModel(params={"friction_deg": 0.0}))
    m = sim.particles.mass.min()
    kn = 5e8 * (1.3 * R if dim == 3 else 1.0)  # stiffest pair: 2 E R* (3D), 2 E rmin/(R1+R2) <= E (2D)
    sim.dt = 0.01 * math.sqrt(m / kn)
    def energy():
        # on-step kinetic energy from the two half-step velocities around x(t)
        e_el = measure.elastic_energy(sim)
        v0, w0 = sim.particles.vel.copy(), sim.particles.angvel.copy()
        sim.run(1)
        v = 0.5 * (v0 + sim.particles.vel)
        w = 0.5 * (w0 + sim.particles.angvel)
        p = sim.particles
        return e_el + 0.5 * np.sum(p.mass * np.sum(v**2, 1)) + 0.5 * np.sum(p.inertia * np.sum(w**2, 1))
    sim.run(1)
    e0 = energy()
    collisions = 0
    for _ in range(10):
        sim.run(10_000)
        collisions += int(sim.touch.sum())
    e1 = energy()
    assert collisions > 0
    assert abs(e1 - e0) / e0 < 1e-4


def lattice(dim, model, n_side=3, overlap=2e-3, speed=0.01, seed=1):
    """A square (2D) or simple cubic (3D) lattice of equal grains pressed together and against the
    walls by ``overlap`` x R, with small random velocities and spins: contacts that stay closed."""
    g = np.stack(np.meshgrid(*[np.arange(n_side)] * dim, indexing="ij"), -1).reshape(-1, dim)
    step = (2.0 - overlap) * R
    x = R * (1.0 - 0.5 * overlap) + g * step
    rng = np.random.default_rng(seed)
    p = Particles.create(x, np.full(len(x), R), 2660.0, velocities=rng.normal(0.0, speed, (len(x), dim)))
    p.angvel[:, 2] = rng.normal(0.0, speed / R, len(x))
    if dim == 3:
        p.angvel[:, :2] = rng.normal(0.0, speed / R, (len(x), 2))
    hi = (n_side - 1) * step + 2 * R * (1.0 - 0.5 * overlap)
    sim = Simulation(p, Walls.box([0.0] * dim, [hi] * dim), model, damping=0.0, dt=1.0)
    sim.dt = 0.02 * math.sqrt(p.mass.min() / (5e8 * (R if dim == 3 else 1.0)))
    return sim


def on_step_energy(sim):
    """Elastic + kinetic energy at x(t) of one step: the springs as that step's force evaluation left
    them, measured at the positions it saw (before its drift), and the kinetic energy from the two
    half-step velocities around x(t). (Measuring the springs at x(t + dt) instead errs by Fn v dt per
    contact, which a pre-stressed packing makes larger than its vibration energy.)"""
    p = sim.particles
    v0, w0 = p.vel.copy(), p.angvel.copy()
    sim.run(1)
    x1 = p.pos.copy()
    p.pos -= p.vel * sim.dt
    e_el = measure.elastic_energy(sim)
    p.pos[:] = x1
    v = 0.5 * (v0 + p.vel)
    w = 0.5 * (w0 + p.angvel)
    return e_el + 0.5 * np.sum(p.mass * np.sum(v**2, 1)) + 0.5 * np.sum(p.inertia * np.sum(w**2, 1))


@pytest.mark.parametrize("dim", [2, 3])
def test_energy_conserved_with_elastic_friction_rolling_and_twisting(dim):
    """Friction, rolling and twisting springs on, none at its plastic limit: the contact springs are
    elastic, so kinetic plus stored energy (every effect's energy) stays constant."""
    twist = {"twisting": "twisting"} if dim == 3 else {}    # discs have no twist (a 3D effect)
    model = ContactModel(rolling="rolling", **twist, params={"friction_deg": 89.9, "rolling_coefficient": 1e6})
    sim = lattice(dim, model)
    sim.run(1)
    e0 = on_step_energy(sim)
    slid = False
    for _ in range(20):
        sim.run(1000)
        slid |= bool(sim.slide.any())
    e1 = on_step_energy(sim)
    assert not slid
    assert np.abs(sim.hs).max() > 0 and np.abs(sim.hr).max() > 0
    if dim == 3:
        assert np.abs(sim.ht).max() > 0
    assert abs(e1 - e0) / e0 < 1e-5


@pytest.mark.parametrize("dim", [2, 3])
def test_energy_only_dissipated_by_sliding_and_rolling(dim):
    """The same lattice with weak friction and rolling limits, shaken harder: contacts slide and
    roll plastically, and the energy balance E(t) = E(0) - dissipation has dissipation >= 0 that
    grows (energy falls, never rises beyond the integration error)."""
    twist = ({"twisting": "twisting"}, {"twisting_coefficient": 0.01}) if dim == 3 else ({}, {})
    model = ContactModel(rolling="rolling", **twist[0],
                         params={"friction_deg": 2.0, "rolling_coefficient": 0.01, **twist[1]})
    sim = lattice(dim, model, speed=0.2)
    e_static = on_step_energy(lattice(dim, model, speed=0.0))  # the pre-stress alone
    sim.run(1)
    e = [on_step_energy(sim)]
    slid = False
    for _ in range(20):
        sim.run(500)
        slid |= bool(sim.slide.any())
        e.append(on_step_energy(sim))
    e = np.array(e)
    assert slid
    assert np.all(np.diff(e) <= 1e-6 * e[0])
    assert e[-1] < e[0] - 0.01 * (e[0] - e_static)


@pytest.mark.parametrize("dim", [2, 3])
def test_momentum_conserved_in_free_space(dim):
    model = ContactModel(rolling="rolling", params={"friction_deg": 30.0})
    sim = gas(dim, 50, 5, model, walls=False, gap=0.0)
    sim.dt = 0.1 * math.sqrt(sim.particles.mass.min() / (5e8 * (1.3 * R if dim == 3 else 1.0)))
    p = sim.particles

    def momenta():
        lin = np.sum(p.mass[:, None] * p.vel, axis=0)
        ang = np.sum(p.mass[:, None] * np.cross(p.pos, p.vel), axis=0) + np.sum(p.inertia[:, None] * p.angvel, axis=0)
        return lin, ang

    sim.run(1)
    l0, a0 = momenta()
    contacts = 0
    for _ in range(20):
        sim.run(100)
        contacts += int(sim.touch.sum())
    l1, a1 = momenta()
    assert contacts > 0
    scale_l = np.sum(p.mass * np.linalg.norm(p.vel, axis=1))
    scale_a = np.sum(p.mass * np.linalg.norm(p.pos, axis=1) * np.linalg.norm(p.vel, axis=1))
    assert np.abs(l1 - l0).max() < 1e-12 * scale_l
    assert np.abs(a1 - a0).max() < 1e-10 * scale_a
    # Newton's third law: forces and moments sum to zero at every step
    assert np.abs(sim.force.sum(axis=0)).max() <= 1e-12 * np.abs(sim.force).sum()  # <=: no contact at the last step is fine
    x_at_force = p.pos - p.vel * sim.dt  # the forces were computed before the last drift
    tot = np.cross(x_at_force, sim.force).sum(axis=0) + sim.torque.sum(axis=0)
    assert np.abs(tot).max() < 1e-9 * (np.abs(sim.torque).sum() + 1e-30)


@pytest.mark.parametrize("dim", [2, 3])
def test_invariant_under_translation_and_rotation(dim):
    model = ContactModel(rolling="rolling")
    a = gas(dim, 40, 11, model, walls=False, gap=0.0)
    a.dt = 0.1 * math.sqrt(a.particles.mass.min() / (5e8 * (1.3 * R if dim == 3 else 1.0)))
    rot = Rotation.from_euler("xyz", [0.3, -0.7, 1.1]).as_matrix() if dim == 3 else \
        Rotation.from_euler("z", 0.9).as_matrix()
    shift = np.array([0.37, -1.3, 2.1])[:dim] if dim == 3 else np.array([0.37, -1.3])
    pa = a.particles
    x = (pa.pos @ rot.T)[:, :dim] + shift
    pb = Particles.create(x, pa.radius, pa.density, velocities=(pa.vel @ rot.T)[:, :dim])
    pb.angvel[:] = pa.angvel @ rot.T
    b = Simulation(pb, model=model, damping=0.0, dt=a.dt)
    touches = 0
    for _ in range(20):
        a.run(100)
        b.run(100)
        touches += int(a.touch.sum())
    assert touches > 0
    back = ((pb.pos - np.r_[shift, [0.0] * (3 - dim)]) @ rot)
    L = np.ptp(pa.pos, axis=0).max()
    assert np.abs(back - pa.pos).max() < 1e-9 * L
    assert np.abs(pb.vel @ rot - pa.vel).max() < 1e-7 * np.abs(pa.vel).max()


@pytest.mark.slow
@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has a single thread here (NUMBA_NUM_THREADS=1)")
def test_one_and_two_threads_agree(monkeypatch):
    monkeypatch.setattr(Simulation, "parallel_min_particles", 0)  # force the threaded path
    sims = []
    for t in (1, 2):
        numba.set_num_threads(t)
        s = gas(3, 60, 13, ContactModel(rolling="rolling"))
        s.dt = 0.1 * math.sqrt(s.particles.mass.min() / (5e8 * R))
        s.run(300)
        sims.append(s)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    a, b = sims
    assert a.touch.sum() > 0
    assert np.abs(a.particles.pos - b.particles.pos).max() < 1e-12


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("rule", ["per_axis", "bound"])
def test_energy_conserved_at_the_estimated_time_step(dim, rule):
    """The time step of :meth:`Simulation.estimate_timestep` (each rule at its default safety) on the
    pressed lattice with every spring elastic (friction, rolling and twisting): axis-aligned
    contacts are the worst case of the per-axis rule (K_x = 2 kn + 2 (dim - 1) kt exactly). The
    leapfrog stays stable: the energy only oscillates by O(dt^2), it does not grow."""
    model = ContactModel(rolling="rolling", twisting="twisting" if dim == 3 else "none",
                         params={"friction_deg": 89.9, "rolling_coefficient": 1e6})
    sim = lattice(dim, model, speed=0.05)
    sim.timestep_rule, sim.timestep_safety = rule, Simulation.TIMESTEP_SAFETY[rule]
    sim.run(1)
    sim.dt = sim.estimate_timestep()
    e0 = on_step_energy(sim)
    es = []
    for _ in range(20):
        sim.run(500)
        es.append(on_step_energy(sim))
    assert not sim.slide.any()
    assert np.all(np.isfinite(es))
    assert np.abs(np.array(es) / e0 - 1.0).max() < 0.05


def test_the_default_time_step_rule_and_the_bound_option():
    """The per-axis rule at safety 0.8 is what every protocol gets unless it asks for another (docs/performance.md,
    "The time step": why it is safe); the bound rule at safety 0.5, the rule before, is taken by a
    Simulation made in a ``using_timestep_rule`` block (this thread only)."""
    from liquefy.simulation import timestep_rule_inputs, using_timestep_rule

    sim = lattice(2, ContactModel(), speed=0.0)
    assert Simulation.default_timestep_rule == "per_axis"
    assert (sim.timestep_rule, sim.timestep_safety) == ("per_axis", 0.8)
    with using_timestep_rule("bound"):
        inner = lattice(2, ContactModel(), speed=0.0)
        assert (inner.timestep_rule, inner.timestep_safety) == ("bound", 0.5)
        assert timestep_rule_inputs(None) == {}   # the rule in force, not "the default"
    assert lattice(2, ContactModel(), speed=0.0).timestep_rule == "per_axis"
    # a cache key names the rule unless it is the one every cache made before the option was made with
    assert timestep_rule_inputs("bound") == {}
    assert timestep_rule_inputs("per_axis") == timestep_rule_inputs(None) == {"timestep_rule": "per_axis"}
    with pytest.raises(ValueError, match="timestep_rule"):
        timestep_rule_inputs("yade")
    sim.run(1)  # on the lattice's own contacts
    assert sim.estimate_timestep(rule="per_axis") > 1.5 * sim.estimate_timestep(rule="bound")


@pytest.mark.parametrize("wall", [True, False])
def test_the_time_step_counts_a_wall_contact_along_its_axis(wall):
    """A sphere against the upper x wall (wall 1), held by two equal spheres at 33.2 deg off the x axis
    (n_x^2 = 0.7; they do not touch each other), linear law (kn = kw = E R, kt = 0.1 kn): along x
    its stiffness is kw + 2 (0.7 kn + 0.3 kt) = 2.46 E R, above the floor of 2 kn + 4 kt = 2.4 E R
    that a sphere gets without any contact; so dt = 0.8 sqrt(2) sqrt(m / 2.46 E R). The wall counted
    on the y axis instead (the index of an upper wall is not its axis) would give 1.74 E R there,
    below the floor. With the wall moved away the grains alone (1.46 E R) are below the floor too,
    and dt = 0.8 sqrt(2) sqrt(m / 2.4 E R)."""
    E = 5e8
    c, s = math.sqrt(0.7), math.sqrt(0.3)
    x0 = np.array([0.5 - R + 1e-7, 0.0, 0.0])
    x = np.array([x0, x0 - (2 * R - 1e-7) * np.array([c, s, 0.0]), x0 - (2 * R - 1e-7) * np.array([c, -s, 0.0])])
    p = Particles.create(x, [R, R, R], 2660.0)
    hi = np.array([0.5 if wall else 2.0, 1.0, 1.0])
    sim = Simulation(p, Walls.box([-1.0, -1.0, -1.0], hi), ContactModel(params={"young": E}), damping=0.0,
                     dt=1e-12)
    sim.run(1)
    assert sim.touch.sum() == 2
    k = (2.46 if wall else 2.4) * E * R
    assert sim.estimate_timestep(rule="per_axis") == pytest.approx(0.8 * math.sqrt(2 * p.mass[0] / k), rel=1e-9)


def _state(sim):
    p = sim.particles
    return [p.pos, p.vel, p.angvel, sim.force, sim.torque, sim.history, sim.touch, sim.slide, sim.fnk, sim.walls.pos]


@pytest.mark.parametrize("threads", [1, 2])
def test_two_runs_give_identical_arrays(monkeypatch, threads):
    """The pair loop groups the pairs into touching and apart ones at every step (engine._chunk): the
    result must still be the same bit for bit from run to run at a given thread count."""
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip(f"numba has {numba.config.NUMBA_NUM_THREADS} thread(s) here, the test needs {threads}")
    monkeypatch.setattr(Simulation, "parallel_min_particles", 0)  # the threaded path at 2 threads
    runs = []
    touches = 0
    numba.set_num_threads(threads)
    try:
        for _ in range(2):
            s = gas(3, 60, 17, ContactModel(rolling="rolling", twisting="twisting"), gap=0.0)
            s.dt = 0.1 * math.sqrt(s.particles.mass.min() / (5e8 * R))
            for _ in range(10):  # several calls: the per-pair records are written at each call's last step
                s.run(50)
                touches += int(s.touch.sum())
            runs.append(_state(s))
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    a, b = runs
    assert touches > 0
    for x, y in zip(a, b):
        assert np.array_equal(x, y)


@pytest.mark.parametrize("dim", [2, 3])
def test_forces_do_not_depend_on_the_particle_order(dim):
    """The same grains listed in another order give the same forces (permuted), up to round-off, and
    the same motion over many steps: neither the neighbour list's order nor the grouping of its pairs
    into touching and apart ones changes the physics."""
    model = ContactModel(rolling="rolling")
    rng = np.random.default_rng(5)
    x, r, _, _ = random_cloud(rng.uniform(0.7 * R, 1.3 * R, 60), dim, seed=5, gap=0.0,
                              solid_fraction=0.4 if dim == 3 else 0.7)
    # pressed: the close neighbours overlap
    a = Simulation(Particles.create((0.95 if dim == 3 else 0.97) * x, r, 2660.0, velocities=rng.normal(0.0, 0.05, (60, dim))), model=model,
                   damping=0.0, dt=1.0)
    a.dt = 0.1 * math.sqrt(a.particles.mass.min() / (5e8 * (1.3 * R if dim == 3 else 1.0)))
    a.run(20)  # contact history
    pa = a.particles
    perm = np.random.default_rng(2).permutation(pa.n)

    def copy(order):
        p = Particles.create(pa.pos[order, :dim], pa.radius[order], pa.density, velocities=pa.vel[order, :dim])
        p.angvel[:] = pa.angvel[order]
        return Simulation(p, model=model, damping=0.0, dt=a.dt)

    b, c = copy(np.arange(pa.n)), copy(perm)
    b.run(1)
    c.run(1)
    assert b.touch.sum() > 10
    scale = np.abs(b.force).max()
    assert np.abs(c.force - b.force[perm]).max() < 1e-12 * scale
    assert np.abs(c.torque - b.torque[perm]).max() < 1e-12 * np.abs(b.torque).max()
    b.run(500)
    c.run(500)
    L = np.ptp(b.particles.pos, axis=0).max()
    assert np.abs(c.particles.pos - b.particles.pos[perm]).max() < 1e-9 * L


@pytest.mark.parametrize("dim", [2, 3])
def test_many_short_runs_step_as_one_long_run(dim):
    """The neighbour list is rebuilt on the same steps however a run is cut into calls: a rebuild the
    last step of one call asks for is done first in the next (engine.advance returns the flag).
    Dropped, a loop of run(1) calls would never rebuild and particles would pass through each other."""
    def fresh():
        s = gas(dim, 60, 5, speed=5.0)
        s.dt = s.estimate_timestep()
        return s

    one, many = fresh(), fresh()
    one.run(400)
    for _ in range(400):
        many.run(1)
    assert one.rebuilds >= 3 and many.rebuilds == one.rebuilds
    for name in ("pos", "vel", "angvel"):
        assert np.array_equal(getattr(one.particles, name), getattr(many.particles, name)), name


@pytest.mark.parametrize("dim", [2, 3])
def test_a_strong_dashpot_shortens_the_time_step_so_that_a_packing_settles(dim, monkeypatch):
    """A viscous dashpot of restitution 0.1 (damping ratio 0.59): at the step of the springs alone the
    damped leapfrog is past its stability limit and the packing vibrates for ever (unbalanced-force
    ratio near 1); the step shortened by sqrt(1 + zeta^2) - zeta = 0.57 settles it at the stress in
    a few hundred steps. Checked both ways, so the test fails if the factor is lost."""
    import liquefy.simulation as simulation
    from liquefy.compression import isotropic_compression

    n = 100 if dim == 2 else 80
    r = np.random.default_rng(4).uniform(0.8e-3, 1.2e-3, n)
    x, r, lo, hi = random_cloud(r, dim, seed=4)
    base = Simulation(Particles.create(x, r), Walls.box(lo, hi), ContactModel(params={"friction_deg": 20.0}),
                      damping=0.2)
    assert isotropic_compression(base, 1e5, max_steps=300_000).converged
    state = (base.particles.pos.copy(), base.walls.pos.copy())
    strong = ContactModel(damping="viscous", params={"friction_deg": 20.0, "restitution": 0.1})
    le = math.log(0.1)
    zeta = -le / math.sqrt(math.pi**2 + le**2)
    assert simulation.damped_step_factor(strong, dim) == pytest.approx(math.sqrt(1 + zeta**2) - zeta)
    assert simulation.damped_step_factor(ContactModel(), dim) == 1.0

    def settle():
        base.particles.pos[:], base.walls.pos[:] = state
        base.particles.vel[:] = 0.0
        base.model = strong
        base.dt = base.estimate_timestep()
        return isotropic_compression(base, 2e5, max_steps=20_000)

    res = settle()
    assert res.converged and res.steps < 5_000, res
    monkeypatch.setattr(simulation, "damped_step_factor", lambda model, dim: 1.0)
    res = settle()
    assert not res.converged and res.unbalanced > 0.1, res
