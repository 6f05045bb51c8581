"""Measurements on a Simulation: stresses, strains, p and q, void ratio, coordination, energies,
and the contact list exported for ``fabric/``.

Sign convention (soil mechanics): compression positive, contraction positive.
3D: p = (s1 + s2 + s3)/3, q = s1 - s3; 2D: p = (s1 + s2)/2, q = s1 - s2 (s_i principal stresses,
s1 the largest). Per-effect parts (wall forces, stored energies) come from the kernels generated
from the effect registry (``liquefy.effects``).
"""
from __future__ import annotations

import numpy as np


def _contact_forces(sim):
    """The contacts' geometry and forces, as :func:`contact_table` gives them: touching mask (M,),
    i, j (C,) int64, branch d (C, 3) [m], distance (C,) [m], unit normal n (C, 3), Fntot (C,) [N],
    tangential force on j (C, 3) [N], force by i on j (C, 3) [N]."""
    p = sim.particles
    mask = sim.touching()
    i = sim.pi[mask].astype(np.int64)
    j = sim.pj[mask].astype(np.int64)
    d = p.pos[j] - p.pos[i]
    dist = np.linalg.norm(d, axis=1)
    n = d / dist[:, None]
    fn = sim.fck[mask, 0].copy()
    ft_on_j = -sim.fck[mask, 1:4]
    force = fn[:, None] * n + ft_on_j
    return mask, i, j, d, dist, n, fn, ft_on_j, force


def contact_table(sim) -> dict:
    """Particle-particle contacts after the last step, as plain arrays (keys of the snapshot format).

    ids (C, 2) int64 (i < j); normal (C, dim) unit i -> j; branch (C, dim) x_j - x_i [m];
    force (C, dim) force by i on j [N]; fn (C,) total normal force Fntot [N] (compression > 0);
    ft (C, dim) tangential force on j [N]; sliding (C,) bool; rolling_moment (C, 3) moment on j [N m];
    twisting_moment (C,) moment on j along the normal [N m]; overlap (C,) [m]; bonded (C,) bool.
    The forces are those the kernel applied at the last step (``Simulation.fck``: every slot that
    adds to the normal or the tangential force, as LAMMPS GranularModel's Fntot and forces), so an
    added effect is in the stress and the snapshots without a change here.
    """
    p = sim.particles
    mask, i, j, d, dist, n, fn, ft_on_j, force = _contact_forces(sim)
    delta = p.radius[i] + p.radius[j] - dist
    dim = sim.dim
    return {
        "ids": np.stack([i, j], axis=1),
        "normal": n[:, :dim],
        "branch": d[:, :dim],
        "force": force[:, :dim],
        "fn": fn,
        "ft": ft_on_j[:, :dim],
        "sliding": sim.slide[mask].astype(bool),
        "rolling_moment": sim.hr[mask].copy(),
        "twisting_moment": sim.ht[mask].copy(),
        "overlap": delta,
        "bonded": sim.hb[mask].astype(bool),
    }


def wall_contact_forces(sim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elastic particle-wall forces: (particle ids (K,), wall index (K,), force on particle (K, 3) [N])."""
    ids, walls, delta = sim.walls.overlaps(sim.particles.pos, sim.particles.radius)
    fe, _, _ = sim.kernels().wall_forces(sim._lp, sim._li, delta, sim.particles.radius[ids])
    vec = np.zeros((ids.size, 3))
    axis = walls // 2
    vec[np.arange(ids.size), axis] = np.where(walls % 2 == 0, 1.0, -1.0) * fe
    return ids, walls, vec


def volume(sim) -> float:
    """Volume enclosed by the walls [m^3] (2D: area x 1 m)."""
    return sim.walls.volume()


def porosity(sim) -> float:
    v = volume(sim)
    return (v - sim.particles.solid_volume()) / v


def void_ratio(sim) -> float:
    v = volume(sim)
    vs = sim.particles.solid_volume()
    return (v - vs) / vs


def stress_tensor(sim, include_walls: bool = True) -> np.ndarray:
    """Love-Weber average stress (dim, dim) [Pa], compression positive:
    sigma = (1/V) sum_c f_c (x) l_c over particle-particle contacts (f by i on j, l = x_j - x_i)
    plus, with include_walls, the wall contacts (l = particle centre -> contact point, f on the wall),
    V the box volume. In equilibrium this equals the wall stresses."""
    c = contact_table(sim)
    s = np.einsum("ka,kb->ab", c["force"], c["branch"])
    if include_walls:
        ids, walls, f = wall_contact_forces(sim)
        if ids.size:
            p = sim.particles
            arm = np.zeros((ids.size, 3))
            for wk in range(2 * sim.dim):
                sel = walls == wk
                arm[sel, wk // 2] = sim.walls.pos[wk] - p.pos[ids[sel], wk // 2]
            # force by the particle on the wall is -f, branch from particle to wall is arm
            s += np.einsum("ka,kb->ab", -f[:, : sim.dim], arm[:, : sim.dim])
    s = 0.5 * (s + s.T)
    return s / volume(sim)


def wall_stresses(sim) -> np.ndarray:
    """(dim,) mean normal stress on the walls of each axis [Pa], compression positive."""
    return sim.walls.stresses()


def mean_stress(sim) -> float:
    """Mean wall stress p [Pa] (trace/dim of the wall stresses)."""
    return float(np.mean(wall_stresses(sim)))


def coordination(sim) -> float:
    """Coordination number Z = 2 C / N (particle-particle contacts, all particles counted)."""
    n = sim.particles.n
    return 2.0 * int(np.count_nonzero(sim.touch)) / n if n else 0.0


def unbalanced_force(sim) -> float:
    """YADE's unbalanced force: mean |resultant force| on free particles / mean |contact force|
    over all contacts (walls included). Needs at least one step run. 0 if there are no contacts."""
    p = sim.particles
    free = ~p.fixed
    if not np.any(free):
        return 0.0
    fres = np.linalg.norm(sim.force[free], axis=1).mean()
    # the contact forces of contact_table, without its history columns (a cyclic test asks every block)
    force = _contact_forces(sim)[-1]
    mags = [np.linalg.norm(force[:, : sim.dim], axis=1)]
    # a wall force lies along the wall's axis: its norm is |fe| (as the norm of wall_contact_forces' vector)
    ids, _, delta = sim.walls.overlaps(p.pos, p.radius)
    mags.append(np.abs(sim.kernels().wall_forces(sim._lp, sim._li, delta, p.radius[ids])[0]))
    m = np.concatenate(mags)
    if m.size == 0 or m.mean() == 0:
        return 0.0
    return float(fres / m.mean())


def kinetic_energy(sim) -> float:
    """Translational + rotational kinetic energy [J] (per metre in 2D), with the mid-step velocities."""
    p = sim.particles
    return float(0.5 * np.sum(p.mass * np.sum(p.vel**2, axis=1)) + 0.5 * np.sum(p.inertia * np.sum(p.angvel**2, axis=1)))


def elastic_energy(sim) -> float:
    """Energy stored in the contact springs [J] (per metre in 2D): every effect of the model at every
    particle contact (normal, tangential, rolling, twisting springs; ``energy`` of each module in
    ``liquefy/effects/``) plus the wall contacts."""
    p = sim.particles
    k = sim.kernels()
    mask = sim.touching()
    i = sim.pi[mask].astype(np.int64)
    j = sim.pj[mask].astype(np.int64)
    r = p.radius
    delta = r[i] + r[j] - np.linalg.norm(p.pos[j] - p.pos[i], axis=1)
    e = float(k.contact_energy(sim._lp, sim._li, r[i], r[j], delta, sim.fnk[mask],
                               np.ascontiguousarray(sim.history[mask])).sum())
    ids, _, dw = sim.walls.overlaps(sim.particles.pos, r)
    _, ew, _ = k.wall_forces(sim._lp, sim._li, dw, r[ids])
    return e + float(ew.sum())
