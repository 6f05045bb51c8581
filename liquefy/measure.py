"""Measurements on a Simulation: stresses, strains, p and q, void ratio, coordination, energies,
and the contact list exported for ``fabric/``.

Sign convention (soil mechanics): compression positive, contraction positive.
3D: p = (s1 + s2 + s3)/3, q = s1 - s3; 2D: p = (s1 + s2)/2, q = s1 - s2 (s_i principal stresses,
s1 the largest). For a box loaded along its axes, ``axial_q`` gives the signed q of the protocol
(stress along the loading axis minus the lateral stress).
"""
from __future__ import annotations

import numpy as np

from .laws import ContactModel, normal_stiffness, wall_stiffness


def contact_table(sim) -> dict:
    """Particle-particle contacts after the last step, as plain arrays (keys of the snapshot format).

    ids (C, 2) int64 (i < j); normal (C, dim) unit i -> j; branch (C, dim) x_j - x_i [m];
    force (C, dim) force by i on j [N]; fn (C,) = force . normal [N] (compression > 0);
    ft (C, dim) tangential force [N]; sliding (C,) bool; rolling_moment (C, 3) moment on j [N m];
    overlap (C,) [m]; bonded (C,) bool.
    """
    p = sim.particles
    mask = sim.touching()
    i = sim.pi[mask].astype(np.int64)
    j = sim.pj[mask].astype(np.int64)
    d = p.pos[j] - p.pos[i]
    dist = np.linalg.norm(d, axis=1)
    n = d / dist[:, None]
    delta = p.radius[i] + p.radius[j] - dist
    # normal force as the last step computed it (consistent with the stored tangential force)
    fn = sim.fnk[mask].copy()
    ft_on_j = -sim.hs[mask]
    force = fn[:, None] * n + ft_on_j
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
        "overlap": delta,
        "bonded": sim.hb[mask].astype(bool),
    }


def wall_contact_forces(sim) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elastic particle-wall forces: (particle ids (K,), wall index (K,), force on particle (K, 3))."""
    p, w = sim.particles, sim.walls
    ids, walls, forces = [], [], []
    for k in range(2 * sim.dim):
        a, sign = k // 2, (1.0 if k % 2 == 0 else -1.0)
        delta = p.radius - sign * (p.pos[:, a] - w.pos[k])
        hit = np.nonzero(delta > 0)[0]
        if hit.size == 0:
            continue
        r, dl = p.radius[hit], delta[hit]
        k = wall_stiffness(sim.model, sim.dim, r)
        f = k * dl if sim.model.normal == "linear" else k * np.sqrt(dl) * dl
        vec = np.zeros((hit.size, 3))
        vec[:, a] = sign * f
        ids.append(hit)
        walls.append(np.full(hit.size, k))
        forces.append(vec)
    if not ids:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    return np.concatenate(ids), np.concatenate(walls), np.concatenate(forces)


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
            for k in range(2 * sim.dim):
                sel = walls == k
                a = k // 2
                arm[sel, a] = sim.walls.pos[k] - p.pos[ids[sel], a]
            # force by the particle on the wall is -f, branch from particle to wall is arm
            s += np.einsum("ka,kb->ab", -f[:, : sim.dim], arm[:, : sim.dim])
    s = 0.5 * (s + s.T)
    return s / volume(sim)


def wall_stresses(sim) -> np.ndarray:
    """(dim,) mean normal stress on the walls of each axis [Pa], compression positive."""
    return sim.walls.stresses()


def p_q(sigma: np.ndarray) -> tuple[float, float]:
    """Mean stress p and deviator q [Pa] of a (dim, dim) stress tensor (principal values)."""
    s = np.linalg.eigvalsh(np.asarray(sigma))
    return float(np.mean(s)), float(s[-1] - s[0])


def axial_q(stress_axes: np.ndarray, axis: int) -> float:
    """Signed deviator [Pa]: stress on ``axis`` minus the mean of the others (triaxial and biaxial q)."""
    s = np.asarray(stress_axes, dtype=np.float64)
    others = np.delete(s, axis)
    return float(s[axis] - others.mean())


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
    c = contact_table(sim)
    mags = [np.linalg.norm(c["force"], axis=1)]
    _, _, fw = wall_contact_forces(sim)
    mags.append(np.linalg.norm(fw, axis=1))
    m = np.concatenate(mags)
    if m.size == 0 or m.mean() == 0:
        return 0.0
    return float(fres / m.mean())


def kinetic_energy(sim) -> float:
    """Translational + rotational kinetic energy [J] (per metre in 2D), with the mid-step velocities."""
    p = sim.particles
    return float(0.5 * np.sum(p.mass * np.sum(p.vel**2, axis=1)) + 0.5 * np.sum(p.inertia * np.sum(p.angvel**2, axis=1)))


def elastic_energy(sim) -> float:
    """Energy stored in the contact springs [J]: normal (linear 1/2 kn d^2, Hertz 2/5 Fn d), tangential
    1/2 |Ft|^2 / kt, rolling 1/2 |M|^2 / kr, and wall contacts."""
    p = sim.particles
    model: ContactModel = sim.model
    prm = model.params
    c = contact_table(sim)
    i, j = c["ids"][:, 0], c["ids"][:, 1]
    r = p.radius
    rstar = r[i] * r[j] / (r[i] + r[j])
    d = c["overlap"]
    fn = c["fn"]
    if model.normal == "linear":
        kn = normal_stiffness(model, sim.dim, r[i], r[j], d)
        en = 0.5 * fn * d
        kt = prm["stiffness_ratio"] * kn
    else:
        nu = prm["poisson"]
        en = 0.4 * fn * d
        g = prm["young"] / (2 * (1 + nu)) / (2 * (2 - nu))
        kt = 8 * g * np.sqrt(rstar * np.maximum(d, 0))
    ft2 = np.sum(c["ft"] ** 2, axis=1)
    et = np.where(kt > 0, 0.5 * ft2 / np.where(kt > 0, kt, 1.0), 0.0)
    e = float(en.sum() + et.sum())
    if model.rolling == "rolling" and prm["rolling_stiffness"] > 0:
        kr = prm["rolling_stiffness"] * kt * r[i] * r[j]
        m2 = np.sum(c["rolling_moment"] ** 2, axis=1)
        e += float(np.sum(np.where(kr > 0, 0.5 * m2 / np.where(kr > 0, kr, 1.0), 0.0)))
    ids, walls, fw = wall_contact_forces(sim)
    if ids.size:
        f = np.abs(fw).sum(axis=1)
        k = wall_stiffness(model, sim.dim, r[ids])
        if model.normal == "linear":
            e += float(np.sum(0.5 * f**2 / k))
        else:
            e += float(np.sum(0.4 * f * (f / k) ** (2.0 / 3.0)))
    return e


def strains(sim, reference_lengths) -> np.ndarray:
    """(dim,) logarithmic-free engineering strains of the box, compression positive:
    eps_a = (L0_a - L_a) / L0_a."""
    l0 = np.asarray(reference_lengths, dtype=np.float64)
    return (l0 - sim.walls.lengths) / l0


def state_summary(sim) -> dict:
    """One row of the run history: time, wall stresses, p, q (principal, from the walls), porosity,
    void ratio, coordination, unbalanced force, kinetic energy."""
    s = wall_stresses(sim)
    ss = np.sort(s)
    return {
        "step": sim.nstep,
        "time": sim.time,
        **{f"s{'xyz'[a]}": float(s[a]) for a in range(sim.dim)},
        "p": float(s.mean()),
        "q": float(ss[-1] - ss[0]),
        "porosity": porosity(sim),
        "e": void_ratio(sim),
        "Z": coordination(sim),
        "unbalanced": unbalanced_force(sim),
        "kinetic": kinetic_energy(sim),
    }
