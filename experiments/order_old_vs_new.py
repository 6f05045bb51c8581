"""Bond-orientational order of samples born from the old (jittered lattice) and the new (random) cloud.

Samples: (a) 1000 spheres, radii uniform in [0.8, 1.2] mm, compressed to 100 kPa at 0 and 30 deg
friction; (b) the cyclic experiments' 100 discs of the KFS curve at 30 kPa (compaction friction 1 and
10 deg); seeds 1 and 2 (and 3 for the discs). Bonds are contacts between particles more than two mean
diameters from every wall (fabric.interior_bonds). Printed: Q4, Q6 (3D) or psi4, psi6 (2D), the
fourth-order fabric a4, each also as a ratio to the 99.9 % quantile of as many isotropic random
directions (fabric.lattice_memory: <= 1 is the level of a random packing), and the mean local q6.

    PYTHONPATH=. python experiments/order_old_vs_new.py
"""
from __future__ import annotations

import numpy as np

import fabric
from liquefy import measure
from liquefy.gsd import KFS, sample_radii
from liquefy.laws import ContactModel
from liquefy.packing import jittered_lattice_cloud, random_cloud
from liquefy.compression import isotropic_compression
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls

CLOUDS = {"lattice (old)": jittered_lattice_cloud, "random (new)": random_cloud}


def sample(cloud, r0, dim, seed, friction, p0):
    x, r, lo, hi = cloud(r0, dim, seed)
    sim = Simulation(Particles.create(x, r, 2660.0), Walls.box(lo, hi),
                     ContactModel(params={"friction_deg": friction}), damping=0.2, skin=0.2 * r0.mean())
    if not isotropic_compression(sim, p0).converged:
        raise RuntimeError(f"compression did not converge (seed {seed}, friction {friction})")
    return sim


def row(name, what, seed, friction, sim):
    x = sim.particles.positions
    b = fabric.interior_bonds(x, measure.contact_table(sim)["ids"], sim.walls.lo, sim.walls.hi,
                              4.0 * sim.particles.radius.mean())
    m = fabric.lattice_memory(x, b)
    k = "Q" if sim.dim == 3 else "psi"
    return (f"| {what} | {name} | {seed} | {friction:g} | {measure.void_ratio(sim):.4f} | {len(b)} | "
            f"{m[k + '4']:.3f} ({m[k + '4_ratio']:.2f}) | {m[k + '6']:.3f} ({m[k + '6_ratio']:.2f}) | "
            f"{m['a4']:.3f} ({m['a4_ratio']:.2f}) | {m[k + '6_local']:.3f} |")


def main():
    print("| sample | cloud | seed | friction [deg] | e | interior bonds | Q4 or psi4 (ratio) | Q6 or psi6 (ratio) "
          "| a4 (ratio) | mean local q6 / psi6 |\n|---|---|---|---|---|---|---|---|---|---|")
    for friction in (30.0, 0.0):
        for seed in (1, 2):
            r0 = np.random.default_rng(seed).uniform(0.8e-3, 1.2e-3, 1000)
            for name, cloud in CLOUDS.items():
                print(row(name, "1000 spheres, narrow", seed, friction, sample(cloud, r0, 3, seed, friction, 1e5)),
                      flush=True)
    for friction in (10.0, 1.0):
        for seed in (1, 2, 3):
            r0 = sample_radii(KFS, 100, seed, dim=2)
            for name, cloud in CLOUDS.items():
                print(row(name, "100 discs, KFS", seed, friction, sample(cloud, r0, 2, seed, friction, 30e3)),
                      flush=True)


if __name__ == "__main__":
    main()
