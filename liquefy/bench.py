"""Throughput benchmark: ``liquefy bench --dim {2,3} -n N [--steps S] [--threads T]``.

Builds (once, then cached) a dense packing at 100 kPa: a seeded cloud of radii uniform in
[0.8, 1.2] mm (ratio 1.5, as the YADE script in benchmarks/yade/bench.py) compressed by servo
walls with zero friction, so that it is dense (at least 4 contacts per sphere, 3 per disc), then
switched to the linear + Coulomb law with 30 deg friction and damping 0.2 (the YADE benchmark
prepares its packing the same way). It then times S steps after a warm-up (servo walls on) and
prints one JSON line (besides the keys of issue 2: ``cpu_seconds`` of this process during the timed
steps and ``other_cpu``, the cores that OTHER processes kept busy meanwhile, from /proc/stat: on a shared
machine a figure with other_cpu above ~0.1 is disturbed). The packing is cached under ``$LIQUEFY_CACHE`` (default
``~/.cache/liquefy/bench``), so a second run neither compacts nor compiles. A cache file that
cannot be read (an older state format) is rebuilt.

Very large packings (10^6 spheres) would take hours to compact from a cloud. ``tile=K`` builds
them instead from K^dim mirror images of one compacted packing of N / K^dim particles (the
tiles meet where the old walls stood, each particle facing its own mirror image, so the faces
fit exactly); the tiled sample then relaxes under the servo walls for ``relax`` steps before the
warm-up. The JSON line says how the packing was made (``prep``).
"""
from __future__ import annotations

import json
import os
import resource
import sys
import time
from pathlib import Path

import numba
import numpy as np

from . import io, measure
from .laws import ContactModel
from .packing import random_cloud
from .compression import isotropic_compression
from .simulation import Simulation, timestep_rule_inputs, using_timestep_rule
from .state import Particles
from .walls import Walls

TARGET = 1e5
CACHE_VERSION = 3  # 3: the random sequential insertion cloud (issue 14); bump when the packing recipe or the state format changes


def cache_dir() -> Path:
    return Path(os.environ.get("LIQUEFY_CACHE", Path.home() / ".cache" / "liquefy" / "bench"))


def _load_cached(path: Path, log=None):
    if not path.exists():
        return None
    try:
        return io.load_state(path)
    except (KeyError, ValueError, OSError) as e:  # written by an older version: rebuild it
        if log:
            log(f"cached packing {path} is unreadable ({e!r}); rebuilding it")
        return None


def dense_packing(dim: int, n: int, seed: int = 1, log=None) -> Simulation:
    """The benchmark packing (cached): dim, n particles at 100 kPa, 30 deg friction, damping 0.2.

    The simulation carries ``bench_prep`` (dict: how it was made, compaction steps and seconds).
    The packing is made, and stepped, with the time-step rule in force; its cache name names the rule
    unless it is "bound" (:func:`liquefy.simulation.timestep_rule_inputs`), so a warm cache and a
    fresh machine bench the same step."""
    rule = timestep_rule_inputs(None).get("timestep_rule")
    path = cache_dir() / f"packing_v{CACHE_VERSION}_{dim}d_{n}_{seed}{'_' + rule if rule else ''}.npz"
    sim = _load_cached(path, log)
    if sim is not None:
        meta = path.with_suffix(".json")
        sim.bench_prep = json.loads(meta.read_text()) if meta.exists() else {"prep": "compacted"}
        return sim
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.8e-3, 1.2e-3, n)
    x, r, lo, hi = random_cloud(r, dim, seed=seed)
    sim = Simulation(Particles.create(x, r), Walls.box(lo, hi), ContactModel(params={"friction_deg": 0.0}),
                     damping=0.2)
    t0 = time.perf_counter()
    # a benchmark needs a dense, loaded packing, not full quasi-static convergence
    res = isotropic_compression(sim, TARGET, tol=0.03, unbalanced_tol=0.05, max_steps=400_000,
                                max_strain_per_step=5e-5)
    if log:
        log(f"compacted {n} particles in {res.steps} steps: {res}")
    sim.set_params(friction_deg=30.0)
    sim.run(500)
    prep = {"prep": "compacted", "prep_steps": int(res.steps) + 500, "prep_seconds": round(time.perf_counter() - t0, 1),
            "prep_converged": bool(res.converged)}
    io.save_state(sim, path)
    path.with_suffix(".json").write_text(json.dumps(prep))
    sim.bench_prep = prep
    return sim


def _mirror(v: np.ndarray, axes, pseudo: bool) -> np.ndarray:
    """Reflect (M, 3) vectors across the planes normal to ``axes``: a true vector flips its
    component along each axis, a pseudovector (angular velocity, moment) the other components."""
    out = v.copy()
    for a in axes:
        if pseudo:
            out[:, [b for b in range(3) if b != a]] *= -1.0
        else:
            out[:, a] *= -1.0
    return out


def _mirror_history(sim: Simulation, axes) -> np.ndarray:
    """The (M, H) contact history reflected across the planes normal to ``axes``, column block by
    column block as each effect declares (``HISTORY_KIND``: vector, pseudovector, pseudoscalar, flag)."""
    out = sim.history.copy()
    for slot, effect in sim.model.sub_models().items():
        h, n = sim.model.history_layout()[slot]
        if n == 0 or effect.history_kind == "flag":
            continue
        if effect.history_kind in ("vector", "pseudovector"):
            out[:, h:h + 3] = _mirror(out[:, h:h + 3], axes, pseudo=effect.history_kind == "pseudovector")
        elif len(axes) % 2:  # a pseudoscalar (a moment along the normal) flips under each reflection
            out[:, h:h + n] *= -1.0
    return out


def tiled_packing(base: Simulation, k: int, relax: int = 500, log=None) -> Simulation:
    """A packing of k^dim mirror images of ``base`` (its walls removed where the tiles meet).

    Tile (t_0, .., t_dim-1) holds base reflected across every axis a with t_a odd, so that two
    neighbouring tiles are mirror images across their common face: the particles that touched
    the old wall now touch their own image (contact history of the base pairs is kept; the new
    pairs across the faces start without). The outer walls are servo-controlled at the base
    target with the velocity cap scaled by k. Then ``relax`` steps let the faces settle.
    """
    dim = base.dim
    p, w = base.particles, base.walls
    lo, L = w.lo, w.lengths
    n0 = p.n
    tiles = [np.array(t) for t in np.ndindex(*([k] * dim))]
    pos, vel, ang = [], [], []
    for t in tiles:
        odd = [a for a in range(dim) if t[a] % 2]
        u = p.pos.copy()
        for a in range(dim):
            loc = u[:, a] - lo[a]
            u[:, a] = lo[a] + (t[a] + 1) * L[a] - loc if t[a] % 2 else lo[a] + t[a] * L[a] + loc
        pos.append(u)
        vel.append(_mirror(p.vel, odd, pseudo=False))
        ang.append(_mirror(p.angvel, odd, pseudo=True))
    x = np.concatenate(pos)
    parts = Particles.create(x[:, :dim], np.tile(p.radius, len(tiles)), p.density)
    parts.pos[:] = x
    parts.vel[:] = np.concatenate(vel)
    parts.angvel[:] = np.concatenate(ang)
    walls = Walls.box(lo, lo + k * L)
    for wk in range(2 * dim):
        if w.mode[wk] == 1:
            walls.set_stress(wk, float(w.target[wk]), float(w.max_vel[wk]) * k)
    sim = Simulation(parts, walls, base.model, damping=base.damping, dt=base.dt, skin=base.skin,
                     timestep_safety=base.timestep_safety, overlap_limit=base.overlap_limit,
                     timestep_rule=base.timestep_rule)
    # the base neighbour list, shifted per tile, is sorted by (i, j): it carries the history over
    m0 = base.pi.size
    sim.pi = np.concatenate([base.pi + q * n0 for q in range(len(tiles))]).astype(np.int32)
    sim.pj = np.concatenate([base.pj + q * n0 for q in range(len(tiles))]).astype(np.int32)
    sim.istart = np.concatenate([[0]] + [base.istart[1:] + q * m0 for q in range(len(tiles))]).astype(np.int64)
    sim.history = np.concatenate([_mirror_history(base, [a for a in range(dim) if t[a] % 2]) for t in tiles])
    sim._must_rebuild = True
    t0 = time.perf_counter()
    sim.run(relax)
    if log:
        log(f"tiled {len(tiles)} x {n0} particles, relaxed {relax} steps in {time.perf_counter() - t0:.1f} s")
    return sim


def _cpu_times():
    """(idle, total) jiffies of the whole machine from /proc/stat (None where there is none)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return None
    return v[3] + (v[4] if len(v) > 4 else 0), sum(v)


def _other_cpu(c0, c1, own_cpu, wall):
    """Cores used by OTHER processes during the timed run (machine busy cores minus ours)."""
    if c0 is None or c1 is None or c1[1] <= c0[1]:
        return None
    ncpu = os.cpu_count() or 1
    busy = (1.0 - (c1[0] - c0[0]) / (c1[1] - c0[1])) * ncpu
    return round(max(0.0, busy - own_cpu / wall), 2)


def run(dim: int, n: int, steps: int, threads: int, warmup: int = 200, seed: int = 1, tile: int = 1,
        relax: int = 500, rule: str | None = None) -> dict:
    """Time ``steps`` steps of the benchmark packing; returns the JSON record (see module doc).
    rule: the time-step rule of the packing and of the timed steps (None: the code's default;
    :func:`liquefy.simulation.using_timestep_rule`)."""
    with using_timestep_rule(rule):
        return _run(dim, n, steps, threads, warmup, seed, tile, relax)


def _run(dim, n, steps, threads, warmup, seed, tile, relax) -> dict:
    numba.set_num_threads(threads)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    if tile > 1:
        n0 = n // tile**dim
        if n0 * tile**dim != n:
            raise ValueError(f"-n {n} is not divisible by tile^dim = {tile ** dim}")
        base = dense_packing(dim, n0, seed, log=log)
        sim = tiled_packing(base, tile, relax=relax, log=log)
        prep = {"prep": f"tiled {tile ** dim} mirror images of a compacted packing of {n0}",
                "relax_steps": relax, "tile_prep": base.bench_prep}
    else:
        sim = dense_packing(dim, n, seed, log=log)
        prep = dict(sim.bench_prep)
    t_prep = time.perf_counter() - t0
    sim.run(warmup)
    r0 = sim.rebuilds
    c0, p0 = _cpu_times(), time.process_time()
    t = time.perf_counter()
    sim.run(steps)
    seconds = time.perf_counter() - t
    own, c1 = time.process_time() - p0, _cpu_times()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux
    return {
        "code": "liquefy", "dim": dim, "n": n, "threads": threads,
        "contacts_per_particle": round(measure.coordination(sim), 3),
        "steps": steps, "seconds": round(seconds, 4),
        "particle_steps_per_s": round(n * steps / seconds, 1),
        "ns_per_particle_step": round(1e9 * seconds / (n * steps), 2),
        "mean_stress": round(measure.mean_stress(sim), 1), "porosity": round(measure.porosity(sim), 4),
        "dt": sim.dt, "timestep_rule": sim.timestep_rule, "pairs_per_particle": round(sim.pi.size / n, 3),
        "rebuilds": sim.rebuilds - r0,
        "setup_seconds": round(t_prep, 2), "peak_rss_mb": round(peak, 1),
        "cpu_seconds": round(own, 4), "other_cpu": _other_cpu(c0, c1, own, seconds),
        "loadavg_before": round(load0, 2), "loadavg_after": round(os.getloadavg()[0], 2),
        **prep,
    }


def add_arguments(b) -> None:
    """The options of ``liquefy bench`` (and ``python -m liquefy.bench``) on the parser ``b``."""
    from .cliargs import number, positive
    b.add_argument("--dim", type=int, choices=(2, 3), default=3)
    b.add_argument("-n", type=positive(int), default=8000, help="number of particles")
    b.add_argument("--steps", type=positive(int), default=2000)
    b.add_argument("--threads", type=positive(int), default=1)
    b.add_argument("--seed", type=number(int, 0), default=1)
    b.add_argument("--tile", type=positive(int), default=1,
                   help="K: build the packing from K^dim mirror images of a compacted one of N/K^dim (for 10^6)")
    b.add_argument("--relax", type=positive(int), default=500, help="steps to settle a tiled packing")
    b.add_argument("--warmup", type=positive(int), default=200, help="untimed steps before the timed ones")
    b.add_argument("--rule", choices=("per_axis", "bound"), default=None,
                   help="time-step rule of the packing and the timed steps (default: the code's, per_axis); "
                        "each rule has its own cached packing")


def main(args) -> int:
    out = run(args.dim, args.n, args.steps, args.threads, seed=args.seed, tile=args.tile, warmup=args.warmup,
              relax=args.relax, rule=args.rule)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":  # python -m liquefy.bench takes the arguments of liquefy bench
    from .cliargs import Parser, UsageError

    parser = Parser(prog="python -m liquefy.bench", description="time the solver on a dense packing at 100 kPa")
    add_arguments(parser)
    try:
        parsed = parser.parse_args()
    except UsageError as exc:
        print(f"liquefy: error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(parsed))
