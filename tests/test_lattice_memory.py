"""Prepared samples carry no lattice memory (issue 14): their bond-orientational order is at the
level of a random packing, a lattice-born sample's is not; and two random clouds at the same void
ratio give the same peak friction angle within their seed scatter.

Reference level: the global order Q_l (psi_k) of B independent isotropic bond directions has
E[Q_l^2] = 1/B (fabric.order); ``fabric.lattice_memory`` compares a packing's Q4, Q6 and the
fourth-order fabric a4 with the 99.9 % quantile of as many isotropic directions drawn numerically.
A perfect crystal is far above it (fcc Q6 = 0.575, simple cubic Q4 = 0.764: Steinhardt, Nelson &
Ronchetti 1983); a random packing's global Q_l tends to 0 as 1/sqrt(B). Only bonds between
particles more than two mean diameters from every wall count: flat walls layer the particles next
to them, which raises Q4 of any packing in a box.
"""
import numpy as np
import pytest

import fabric
from liquefy import measure
from liquefy.laws import ContactModel
from liquefy.packing import jittered_lattice_cloud, random_cloud
from liquefy.compression import isotropic_compression
from liquefy.sample import prepare_sample
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls
from src3d.triaxial import drained_triaxial

pytestmark = pytest.mark.slow  # 1000-sphere preparations and drained tests

# seed scatter of peak_friction_angle_2d (400 discs, e0 0.235): seeds 1-5 gave 28.00, 29.23, 26.86, 25.07,
# 27.06 deg (this machine, 2026-12-15), standard deviation 1.54 deg
SD_SEEDS = 1.54
LOOSE = ContactModel(params={"friction_deg": 30.0})


def compacted(cloud, seed, n=1000):
    """Spheres of radii uniform in [0.8, 1.2] mm (a narrow grading, which orders most easily)
    compressed to 100 kPa at 30 deg friction (loose: the grains lock before they rearrange)."""
    r0 = np.random.default_rng(seed).uniform(0.8e-3, 1.2e-3, n)
    x, r, lo, hi = cloud(r0, 3, seed)
    sim = Simulation(Particles.create(x, r, 2660.0), Walls.box(lo, hi), LOOSE, damping=0.2, skin=0.2 * r0.mean())
    assert isotropic_compression(sim, 1e5).converged
    return sim


def memory(sim):
    x = sim.particles.positions
    bonds = fabric.interior_bonds(x, measure.contact_table(sim)["ids"], sim.walls.lo, sim.walls.hi,
                                  margin=4.0 * sim.particles.radius.mean())
    assert len(bonds) > 150
    return fabric.lattice_memory(x, bonds)


def test_random_cloud_sample_is_at_random_level_and_lattice_born_is_not(seed=1):
    # seed 2 gives the same picture (docs/preparation.md, "Lattice memory"): Q4 ratio 0.75 against 2.22
    new = memory(compacted(random_cloud, seed))
    old = memory(compacted(jittered_lattice_cloud, seed))
    assert new["random"], new
    assert new["Q4_ratio"] < 1.0 and new["Q6_ratio"] < 1.0 and new["a4_ratio"] < 1.0
    # the lattice-born sample keeps the cubic lattice in its contact directions (Q4, a4), measured 2.2-2.5 x
    assert not old["random"] and old["Q4_ratio"] > 1.5 and old["a4_ratio"] > 1.5


def test_prepared_kfs_sample_is_at_random_level():
    sim, _ = prepare_sample(3, 1000, 1e5, LOOSE, seed=1, compaction_friction_deg=30.0)
    m = memory(sim)
    assert m["random"], m


def peak_friction_angle_2d(seed, e0=0.235, n=400):
    """Peak mobilised friction angle [deg] (sin phi = max q / 2p) of a 2D drained biaxial test on
    ``n`` discs of the KFS curve prepared by REFD to void ratio e0 at 100 kPa."""
    sim, info = prepare_sample(2, n, 1e5, LOOSE, seed=seed, porosity=e0 / (1 + e0), method="growth")
    assert abs(info.e0 - e0) < 0.01
    tri = drained_triaxial(sim, 1e5, axis=1, max_strain=0.06, progress=False, save_final_state=False)
    return float(np.degrees(np.arcsin(np.max(tri.q / (2 * tri.p)))))


def test_two_random_clouds_give_the_same_peak_friction_angle():
    # two samples of a population with the seed scatter SD_SEEDS differ by more than 3 sqrt(2) SD_SEEDS
    # with probability < 0.3 %; the lattice-born bias issue 14 reported (2.5-4 deg) is within that at
    # 400 discs, so this checks consistency, not the absence of a small bias (experiments/cloud_strength_table.py does)
    a, b = peak_friction_angle_2d(1), peak_friction_angle_2d(2)
    assert abs(a - b) <= 3.0 * np.sqrt(2.0) * SD_SEEDS, (a, b)
