"""The Love-Weber stress of the contacts equals the wall stresses at equilibrium (2D and 3D)."""
import numpy as np
import pytest

from liquefy import measure
from liquefy.laws import ContactModel
from liquefy.packing import random_cloud
from liquefy.compression import isotropic_compression
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls

P = 1e5


@pytest.fixture(scope="module", params=[2, 3])
def packed(request):
    """A small packing compressed to P by servo walls, close to static equilibrium."""
    dim = request.param
    n = 100 if dim == 2 else 80
    rng = np.random.default_rng(4)
    r = rng.uniform(0.8e-3, 1.2e-3, n)
    x, r, lo, hi = random_cloud(r, dim, seed=4)
    sim = Simulation(Particles.create(x, r), Walls.box(lo, hi), ContactModel(params={"friction_deg": 20.0}),
                     damping=0.2)
    res = isotropic_compression(sim, P, tol=0.005, unbalanced_tol=0.002, max_steps=300_000)
    assert res.converged, res
    return sim


def boundary_stress(sim):
    """(1/V) sum over wall contacts of (force on the wall) (x) (contact point): the average stress
    the boundary tractions imply (its off-diagonal terms are the first moments of the wall pressure)."""
    ids, walls, f = measure.wall_contact_forces(sim)
    xc = sim.particles.pos[ids].copy()
    xc[np.arange(ids.size), walls // 2] = sim.walls.pos[walls]
    d = sim.dim
    s = np.einsum("ka,kb->ab", -f[:, :d], xc[:, :d])
    return 0.5 * (s + s.T) / measure.volume(sim)


def test_contact_stress_equals_wall_stress(packed):
    sim = packed
    sigma = measure.stress_tensor(sim)
    assert np.diag(sigma) == pytest.approx(measure.wall_stresses(sim), rel=0.01)
    assert np.abs(sigma - boundary_stress(sim)).max() < 0.005 * P
    # the wall contacts carry a share of the stress (the term the loop-variable bug dropped)
    inner = measure.stress_tensor(sim, include_walls=False)
    assert np.abs(np.diag(inner) - measure.wall_stresses(sim)).max() > 0.02 * P


def test_wall_contact_forces_name_their_walls(packed):
    sim = packed
    # a step records each wall's force at the positions it starts from, then moves them (by a
    # displacement that grows with dt): measure at those positions, where the two must agree exactly
    x, wx = sim.particles.pos.copy(), sim.walls.pos.copy()
    sim.run(1)
    x1, wx1 = sim.particles.pos.copy(), sim.walls.pos.copy()
    sim.particles.pos[:], sim.walls.pos[:] = x, wx
    try:
        ids, walls, f = measure.wall_contact_forces(sim)
    finally:
        sim.particles.pos[:], sim.walls.pos[:] = x1, wx1
    assert ids.size > 0 and set(np.unique(walls)) <= set(range(2 * sim.dim))
    for k in range(2 * sim.dim):
        total = f[walls == k, k // 2].sum()
        # the elastic force on the particles of wall k balances what the wall records (no dashpot here)
        assert abs(total) == pytest.approx(sim.walls.force[k], rel=1e-9)
