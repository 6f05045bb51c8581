"""Saving and loading states, snapshots for ``fabric/``, and YADE's sphere text format.

``save_state`` / ``load_state`` are lossless: particles, walls (with servo memory), contact model,
neighbour list with contact history, time step and counters go into one ``.npz``; a loaded
state continues bit for bit as the original would have (the report's Omega.save / Omega.load).

``write_snapshot`` writes what ``fabric.load_snapshot`` reads: positions, radii, box and the
contact list (keys in ``fabric/snapshot.py`` and ``liquefy.measure.contact_table``), and the
velocities (for ``liquefy export --vtk``).

YADE text format (``yade.export.text`` / ``ymport.text``): one particle per line, ``x y z r``
(3D) or ``x y r`` (2D), lines starting with ``#`` are comments.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import measure
from .laws import ContactModel
from .simulation import Simulation
from .state import Particles
from .walls import Walls

_PARTICLE = ("pos", "vel", "angvel", "radius", "fixed")
_WALL = ("pos", "vel", "mode", "target", "max_vel", "shift", "feed", "force", "stiffness", "contacts")
_SIM = ("force", "torque", "_pos_ref", "pi", "pj", "istart", "history", "touch", "slide", "fnk", "fck")
# states of format 1 kept the history in three arrays, one per slot: (array, slot, columns)
_OLD_HISTORY = (("hs", "tangential", 3), ("hr", "rolling", 3), ("hb", "cohesion", 1))


def save_state(sim: Simulation, path, made_of: dict | None = None) -> Path:
    """Write the complete state of ``sim`` to ``path`` (.npz), atomically (a temporary file renamed).
    made_of: what made the state (a prepared sample's inputs, plain JSON data), read back by
    :func:`state_made_of`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {f"particle_{k}": getattr(sim.particles, k) for k in _PARTICLE}
    data.update({f"wall_{k}": getattr(sim.walls, k) for k in _WALL})
    data.update({f"sim_{k}": getattr(sim, k) for k in _SIM})
    meta = {
        "dim": sim.dim, "density": sim.particles.density, "model": sim.model.to_dict(), "damping": sim.damping,
        "dt": sim.dt, "time": sim.time, "nstep": sim.nstep, "rebuilds": sim.rebuilds, "skin": sim.skin,
        "gravity": sim.gravity.tolist(), "timestep_safety": sim.timestep_safety,
        "timestep_rule": sim.timestep_rule,
        "overlap_limit": sim.overlap_limit, "must_rebuild": sim._must_rebuild,
        "wall_damping": sim.walls.wall_damping, "format": "liquefy-state-2",
    }
    if made_of is not None:
        meta["made_of"] = made_of
    data["meta"] = np.array(json.dumps(meta))
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **data)
    tmp.replace(path)
    return path


def state_made_of(path) -> dict | None:
    """What made the state in ``path`` (the ``made_of`` given to :func:`save_state`), or None for a
    state saved without it (before samples recorded their inputs)."""
    with np.load(Path(path), allow_pickle=False) as z:
        made = json.loads(str(z["meta"])).get("made_of")
    return made if isinstance(made, dict) else None


def load_state(path) -> Simulation:
    """Rebuild the Simulation saved by :func:`save_state`."""
    with np.load(Path(path), allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        if meta.get("format") not in ("liquefy-state-1", "liquefy-state-2"):
            raise ValueError(f"{path} is not a liquefy state file (format {meta.get('format')!r})")
        dim = meta["dim"]
        pos = z["particle_pos"]
        particles = Particles.create(pos[:, :dim], z["particle_radius"], meta["density"], fixed=z["particle_fixed"])
        particles.pos[:] = pos
        particles.vel[:] = z["particle_vel"]
        particles.angvel[:] = z["particle_angvel"]
        # states saved before the servo's feed-forward velocity existed: none (YADE's servo)
        walls = Walls(dim, *(np.array(z[f"wall_{k}"]) if f"wall_{k}" in z.files else np.zeros(2 * dim)
                             for k in _WALL), meta["wall_damping"])
        sim = Simulation(particles, walls, ContactModel.from_dict(meta["model"]), damping=meta["damping"],
                         dt=meta["dt"], gravity=meta["gravity"][:dim], skin=meta["skin"],
                         timestep_safety=meta["timestep_safety"], overlap_limit=meta["overlap_limit"],
                         # states saved before the per-axis rule continue with the step rule they had
                         timestep_rule=meta.get("timestep_rule", Simulation.LEGACY_TIMESTEP_RULE))
        for k in _SIM:
            if f"sim_{k}" in z.files:
                setattr(sim, k, np.array(z[f"sim_{k}"]))
            elif k == "history" and "sim_hs" in z.files:
                sim.history = _history_from_format_1(sim, z)
            elif k == "fnk":  # states saved before the per-pair normal force was stored
                sim.fnk = np.zeros(sim.pi.shape[0])
                meta["must_rebuild"] = True
            elif k == "fck":
                # states saved before the contact force was recorded: the elastic normal force and the
                # shear spring, which is what measure read then
                sim.fck = np.concatenate([sim.fnk[:, None], sim.hs], axis=1)
            else:
                raise ValueError(f"{path} lacks the array sim_{k}; it is not a complete liquefy state")
        sim.time, sim.nstep, sim.rebuilds = meta["time"], meta["nstep"], meta["rebuilds"]
        sim._must_rebuild = meta["must_rebuild"]
    return sim


def _history_from_format_1(sim: Simulation, z) -> np.ndarray:
    """The flat (M, H) history of a format-1 state (separate hs, hr, hb arrays)."""
    m = z["sim_hs"].shape[0]
    layout = sim.model.history_layout()
    hist = np.zeros((m, sum(n for _, n in layout.values())))
    for key, slot, columns in _OLD_HISTORY:
        h, n = layout[slot]
        if n:
            old = np.asarray(z[f"sim_{key}"], dtype=np.float64).reshape(m, -1)
            hist[:, h:h + columns] = old[:, :columns]
    return hist


def write_snapshot(sim: Simulation, path, **extra) -> Path:
    """Write the snapshot ``fabric/`` reads (positions, radii, box, contacts); ``extra`` scalars
    (e.g. p, q, cycle) are stored as well."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    c = measure.contact_table(sim)
    w = sim.walls
    data = {
        "dim": sim.dim, "time": sim.time, "step": sim.nstep,
        "positions": sim.particles.positions.copy(), "radii": sim.particles.radius.copy(),
        "velocities": sim.particles.velocities.copy(),
        "box_lo": w.lo, "box_hi": w.hi,
        "rolling_active": sim.model.rolling != "none", "friction": sim.model.friction,
        "wall_contacts": w.contacts.copy(),
    }
    if "rolling_coefficient" in sim.model.params:
        data["eta_roll"] = sim.model.params["rolling_coefficient"]
    for k in ("ids", "normal", "branch", "force", "fn", "ft", "sliding", "rolling_moment"):
        data[f"contact_{k}"] = c[k]
    for k, v in extra.items():
        data[k] = v
    np.savez_compressed(path, **data)
    return path


def export_yade_text(sim_or_particles, path) -> Path:
    """Write particles as YADE text (``x y z r``; ``x y r`` in 2D)."""
    p = sim_or_particles.particles if isinstance(sim_or_particles, Simulation) else sim_or_particles
    path = Path(path)
    cols = "x y z r" if p.dim == 3 else "x y r"
    np.savetxt(path, np.column_stack([p.positions, p.radius]), fmt="%.17g", header=cols)
    return path


def read_yade_spheres(path, dim: int = 3) -> dict:
    """Parse YADE sphere text: ``yade.export.text`` / ``ymport.text`` (``x y z r``; ``x y r`` for
    dim=2, liquefy's own 2D export) and ``SpherePack.save`` (``x y z r clumpId``, clumpId -1 for a
    sphere in no clump, and an optional first line ``##PERIODIC:: Lx Ly Lz`` for a periodic cell;
    YADE's ``SpherePack::toFile``). Lines starting with ``#`` (``##USER-DATA::`` too) are skipped;
    every data line must have the same number of columns, as YADE's own loader requires.

    Returns {positions (N, dim) [m], radii (N,) [m], clump_ids (N,) int (-1 without the column),
    cell_size (3,) [m] or None}.
    """
    path = Path(path)
    if dim not in (2, 3):
        raise ValueError(f"dim = {dim} must be 2 or 3")
    cell = None
    rows, ncols = [], None
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a YADE sphere file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start} cannot be decoded)") from None
    for k, line in enumerate(text.splitlines(), start=1):
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "##PERIODIC::":
            if len(tok) != 4:
                raise ValueError(f"{path}:{k}: malformed ##PERIODIC:: line (needs three cell sizes, has {len(tok) - 1})")
            cell = np.array([float(t) for t in tok[1:]])
            continue
        if tok[0].startswith("#"):
            continue
        allowed = (dim + 1, 5) if dim == 3 else (dim + 1,)
        if len(tok) not in allowed:
            raise ValueError(f"{path}:{k}: {len(tok)} columns; expected {' or '.join(map(str, allowed))} for "
                             f"dim = {dim} (x y{' z' if dim == 3 else ''} r{' [clumpId]' if dim == 3 else ''})")
        if ncols is None:
            ncols = len(tok)
        elif len(tok) != ncols:
            raise ValueError(f"{path}:{k}: {len(tok)} columns where the lines above have {ncols}")
        try:
            rows.append([float(t) for t in tok])
        except ValueError:
            raise ValueError(f"{path}:{k}: not a number in the {len(tok)} columns of this line") from None
    if not rows:
        raise ValueError(f"{path}: no particles found")
    a = np.array(rows)
    r = a[:, dim]
    if not np.all(r > 0):
        raise ValueError(f"{path}: radius must be > 0, found {r.min()!r} at line {int(np.argmin(r)) + 1} of the data")
    clump = a[:, dim + 1].astype(np.int64) if a.shape[1] == dim + 2 else np.full(len(a), -1, dtype=np.int64)
    return {"positions": a[:, :dim].copy(), "radii": r.copy(), "clump_ids": clump, "cell_size": cell}


def import_yade_text(path, dim: int = 3, density: float = 2660.0, clumps: str = "error") -> Particles:
    """Read YADE sphere text into :class:`Particles`: ``x y z r`` (``x y r`` with dim=2), or a
    ``SpherePack.save`` file (``x y z r clumpId``, optional ``##PERIODIC::`` line); see
    :func:`read_yade_spheres`. density [kg/m3].

    liquefy has no clumps: a file with clumpId >= 0 raises ValueError unless ``clumps="separate"``
    (each member becomes a free sphere). A periodic cell size is ignored (liquefy boxes have walls);
    read it with :func:`read_yade_spheres` if needed.
    """
    if clumps not in ("error", "separate"):
        raise ValueError(f"clumps = {clumps!r} must be 'error' or 'separate'")
    d = read_yade_spheres(path, dim)
    member = d["clump_ids"] >= 0
    if clumps == "error" and np.any(member):
        raise ValueError(f"{path}: {int(member.sum())} spheres belong to clumps (clumpId >= 0, e.g. line "
                         f"{int(np.argmax(member)) + 1} of the data); liquefy has no clumps: pass "
                         f"clumps='separate' to read them as free spheres")
    return Particles.create(d["positions"], d["radii"], density)
