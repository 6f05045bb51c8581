"""Air pluviation: dry grains rained under gravity into the cell, then compressed to p0.

Laboratories rain dry sand from a height into the mould; the deposition energy (drop height, fall
velocity) and the deposition intensity set the density: a low drop height gives a loose sample, a high
one a denser one, and a low intensity (grains arriving one by one) a denser one than a high intensity
(Miura & Toki 1982, Soils and Foundations 22(1):61; Vaid & Negussey 1988, ASTM STP 977; the papers'
exact figures were not checked here). The DEM analogue, one code path for discs and spheres (the
vertical axis is the last one, y in 2D, z in 3D; gravity points down it):

1. **Rain.** The grains are placed at random without overlap (:func:`liquefy.packing.random_cloud`) in a
   tall cell at the dilute solid fraction :data:`RAIN_SOLID_FRACTION`: fixed lateral walls, a floor
   and a lid far above. The cell's width is chosen so that the deposit ends about as high as wide (or
   in the proportions of ``aspect``). Every grain is held still until it is released.
2. **Deposition in layers.** The held rain is lowered as a whole until its lowest grain is
   :data:`RELEASE_GAP` mean radii above the deposit (the highest grain that has landed; the floor at
   first), and the layer of held grains whose bottoms lie within one mean diameter of the lowest is
   released with the fall velocity v0 = sqrt(2 g h), h = ``pluviation_height`` [m], straight down,
   under gravity :data:`GRAVITY`, with the dry grains' law (the test law's friction). The next layer is
   released once every grain of this one has touched the floor or another grain: the grains of a layer
   do not meet in flight and land on a deposit that is still moving from the last layer, the low-
   intensity end of pluviation (a stream in which grains interfere in flight is not built). Once all
   have landed the deposit is left to settle under gravity until every grain rests on another or on
   the floor and the unbalanced force is below :data:`SETTLE_UNBALANCED`.
3. **Compression.** Gravity is switched off, the lid is lowered onto the highest grain and the deposit
   is compressed isotropically to p0 with the test law by the servo walls, then left to reach a
   quasi-static state there (:func:`liquefy.compression.isotropic_compression`, as the saturation of
   :mod:`liquefy.tamping`).

``pluviation_height`` is a free-fall height in vacuum (no air drag): the impact velocity is
sqrt(2 g h), plus what the grain gains over the release gap and the roughness of the deposit surface
(about one grain diameter: a zero height is a drop of about one diameter; a grain held above one
that is still bouncing falls further). Real fine sand falls at most
at its terminal velocity in air; for the KFS median grain (0.137 mm quartz) that is 0.92 m/s
(:func:`terminal_velocity`, the Schiller-Naumann drag correlation, whose form is quoted from memory,
not checked), the fall velocity of a free drop of 4.3 cm: a laboratory drop from any height above about
10 cm reaches the plate at about that speed. That is the default :data:`DEFAULT_PLUVIATION_HEIGHT`
(a lab pluviation of KFS from a usual height), derived from the drag, not tuned to a density.
The up-scaled DEM grains (10 x KFS by default) fall at that velocity, not at their own terminal one.
Impacts stay shallow: with the report's law (linear, E_c = 5e8 Pa) a 1.2 mm grain landing on an equal
one at v overlaps by about v sqrt(m*/k_n) = 0.3 % of its radius per m/s (an estimate, not a measurement);
heights are allowed up to :data:`MAX_PLUVIATION_HEIGHT` (4.4 m/s).

The DEM deposition methods this follows are the gravity deposition of grains in layers used for dry
samples (e.g. the layer-wise methods compared by Jiang et al. 2003, Computers and Geotechnics 30:579,
whose multi-layer under-compaction is a compaction, not a pluviation; the exact procedures there were
not checked). Units: SI (m, m/s, Pa).

:func:`pluviate` does all three steps on the cell of :func:`rain_simulation`;
:func:`liquefy.sample.prepare_sample` calls them for ``preparation = "air_pluviation"`` (config key
``[sample] preparation``, with ``pluviation_height``; the same keys in MEASUREMENTS.toml test
conditions).
"""
from __future__ import annotations

import math

import numpy as np

from . import measure
from .compression import COMPRESSION_SKIN, CompressionResult, compression_result, isotropic_compression
from .errors import check_range
from .laws import ContactModel
from .options import option
from .packing import random_cloud
from .simulation import Simulation
from .state import Particles
from .walls import Walls

#: standard gravity [m/s^2]
GRAVITY = 9.81
#: largest pluviation_height [m]: v0 = 4.4 m/s, above the drop heights of laboratory pluviation (module docstring)
MAX_PLUVIATION_HEIGHT = 1.0
#: solid fraction of the held rain [-]: dilute, so that the grains of a released layer are apart
RAIN_SOLID_FRACTION = {2: 0.25, 3: 0.15}
#: expected solid fraction of the deposit [-], only to size the cell (the deposit about as high as wide)
DEPOSIT_SOLID_FRACTION = {2: 0.82, 3: 0.60}
#: a released grain starts this many mean radii above the point where it lands
RELEASE_GAP = 0.1
#: a layer covers this fraction of the floor in plan view (no two of its grains above one another)
LAYER_COVER = 0.4
#: the deposit is settled under gravity to this unbalanced-force ratio before it is compressed
SETTLE_UNBALANCED = 0.01
#: steps between checks of the deposition (landing of a layer, settling)
BLOCK = 20
#: a layer that has not landed within this many steps, or a deposit not settled, is an error
MAX_STEPS = 2_000_000
#: KFS median grain diameter [m] (Wichtmann & Triantafyllidis 2016, as liquefy.gsd.KFS), quartz density [kg/m3]
KFS_D50, QUARTZ_DENSITY = 0.137e-3, 2650.0


def terminal_velocity(diameter: float, density: float = QUARTZ_DENSITY, air_density: float = 1.2,
                      air_viscosity: float = 1.8e-5, g: float = GRAVITY) -> float:
    """Terminal fall velocity [m/s] of a sphere of ``diameter`` [m] and ``density`` [kg/m3] in air
    (``air_density`` [kg/m3], ``air_viscosity`` [Pa s]): the weight against the drag
    0.5 rho_a v^2 C_d pi d^2/4 with the Schiller-Naumann correlation C_d = 24/Re (1 + 0.15 Re^0.687),
    Re = rho_a v d / mu (valid for Re < 1000; form quoted from memory, not checked). Solved by
    fixed-point iteration from the Stokes velocity."""
    check_range("diameter", diameter, 0.0, 0.1, low_open=True)
    v = (density - air_density) * g * diameter**2 / (18.0 * air_viscosity)
    for _ in range(200):
        re = air_density * v * diameter / air_viscosity
        cd = 24.0 / re * (1.0 + 0.15 * re**0.687)
        v_new = math.sqrt(4.0 * (density - air_density) * g * diameter / (3.0 * air_density * cd))
        if abs(v_new - v) < 1e-12 * v:
            break
        v = 0.5 * (v + v_new)  # damped: the plain iteration oscillates at Re ~ 10
    return v


#: default pluviation_height [m]: the free drop whose velocity is the terminal velocity of the KFS
#: median grain in air (0.92 m/s, 4.3 cm), at which a lab drop of KFS from a usual height lands
DEFAULT_PLUVIATION_HEIGHT = round(terminal_velocity(KFS_D50) ** 2 / (2.0 * GRAVITY), 3)


def pluviation_height_option():
    return option(None, type=float, low=0.0, high=MAX_PLUVIATION_HEIGHT, unit="m",
                  doc=f"air pluviation: free-fall drop height, v = sqrt(2 g h) (None: {DEFAULT_PLUVIATION_HEIGHT:g} m, "
                      f"the terminal velocity of KFS grains in air)")


def check_pluviation_height(height: float | None) -> float:
    """``height`` [m] (None: :data:`DEFAULT_PLUVIATION_HEIGHT`) as a float, or a ValueError naming
    ``pluviation_height``, its value and the allowed range [0, :data:`MAX_PLUVIATION_HEIGHT`]."""
    h = DEFAULT_PLUVIATION_HEIGHT if height is None else height
    return check_range("pluviation_height", h, 0.0, MAX_PLUVIATION_HEIGHT)


def rain_simulation(radii, dim: int, seed: int, model: ContactModel | None = None, *, damping: float = 0.2,
                    density: float = 2660.0, aspect=None) -> Simulation:
    """The held rain of step 1 (module docstring): the grains of ``radii`` (N,) [m] at random without
    overlap at :data:`RAIN_SOLID_FRACTION` in a cell whose width makes the deposit about as high as wide
    (``aspect``: (dim,) relative sides of the deposit, default all 1), every grain fixed at rest, the
    floor at 0; gravity off (:func:`pluviate` sets it). model: the dry grains' law; damping: YADE
    local damping; density [kg/m3]. Seeded: the same seed, the same rain."""
    r0 = np.asarray(radii, dtype=float)
    asp = np.ones(dim) if aspect is None else np.asarray(aspect, dtype=float)
    if asp.shape != (dim,) or not np.all(asp > 0):
        raise ValueError(f"aspect must be {dim} positive numbers, got {aspect!r}")
    rain_aspect = asp.copy()
    rain_aspect[-1] *= DEPOSIT_SOLID_FRACTION[dim] / RAIN_SOLID_FRACTION[dim]  # the rain is taller by this
    x, r, lo, hi = random_cloud(r0, dim, seed=seed, aspect=rain_aspect, solid_fraction=RAIN_SOLID_FRACTION[dim])
    sim = Simulation(Particles.create(x, r, density), Walls.box(lo, hi), model or ContactModel(), damping=damping,
                     skin=0.2 * float(r0.mean()))
    sim.particles.fixed[:] = True  # held (after the time step, which needs free grains, was estimated)
    return sim


def _touching(sim, floor: float) -> np.ndarray:
    """(N,) bool: touching another grain or the floor now."""
    mask = sim.touching()
    out = np.bincount(np.concatenate([sim.pi[mask], sim.pj[mask]]), minlength=sim.particles.n) > 0
    p = sim.particles
    return out | (p.pos[:, sim.dim - 1] - p.radius <= floor)


def _landed(sim, floor: float) -> np.ndarray:
    """(N,) bool: touching another grain or the floor now, or moving up (it has bounced: a contact lasts
    a few steps, and a check every :data:`BLOCK` steps would miss most of them)."""
    return _touching(sim, floor) | (sim.particles.vel[:, sim.dim - 1] > 0.0)


def _next_layer(p, held: np.ndarray, dim: int, width: np.ndarray) -> np.ndarray:
    """Indices of the next layer: held grains, lowest in the rain first, taken while they overlap no grain
    already taken in plan view (so that none lands on another of its layer) until they cover
    :data:`LAYER_COVER` of the floor."""
    v = dim - 1
    cand = np.nonzero(held)[0]
    cand = cand[np.argsort(p.pos[cand, v] - p.radius[cand], kind="stable")]
    floor_area = float(np.prod(width))
    taken, covered = [], 0.0
    for i in cand:
        if taken:
            t = np.asarray(taken)
            s = np.linalg.norm(p.pos[t, :v] - p.pos[i, :v], axis=1)
            if np.any(s < p.radius[t] + p.radius[i]):
                continue
        taken.append(i)
        covered += 2.0 * p.radius[i] if dim == 2 else math.pi * p.radius[i] ** 2
        if covered >= LAYER_COVER * floor_area:
            break
    return np.asarray(taken, dtype=np.int64)


def _landing_height(p, i: int, free: np.ndarray, v: int, floor: float) -> float:
    """Height [m] of the centre of grain i when it first touches, falling straight down, the floor or a
    free grain (free: (N,) bool)."""
    z = floor + p.radius[i]
    j = np.nonzero(free)[0]
    if j.size:
        s = np.linalg.norm(p.pos[j, :v] - p.pos[i, :v], axis=1)
        reach = p.radius[j] + p.radius[i]
        under = s < reach
        if np.any(under):
            z = max(z, float(np.max(p.pos[j[under], v] + np.sqrt(reach[under] ** 2 - s[under] ** 2))))
    return z


def deposit(sim, height: float | None = None) -> dict:
    """Steps 1-2 (module docstring) on a held rain ``sim`` (:func:`rain_simulation`) with its own law:
    release the layers at v0 = sqrt(2 g ``height``) and settle the deposit under gravity. Leaves
    gravity on and the lid above the deposit. Returns {"layers", "v0" [m/s], "steps" (all),
    "laying_steps" (until the last layer landed)}. Raises RuntimeError if a layer does not land, or
    the deposit does not settle, within :data:`MAX_STEPS` steps."""
    h = check_pluviation_height(height)
    v0 = math.sqrt(2.0 * GRAVITY * h)
    p, w, dim = sim.particles, sim.walls, sim.dim
    v = dim - 1                                  # the vertical axis
    floor = float(w.pos[2 * v])
    lid = 2 * v + 1
    width = w.lengths[:v]
    rmean, rmax = float(np.mean(p.radius)), float(np.max(p.radius))
    own_skin = sim.skin
    # falling grains cross the default skin (0.2 mean radii) in a step or two; a wider one rebuilds the
    # neighbour list less often and changes no result (Simulation.set_skin)
    sim.set_skin(max(sim.skin, COMPRESSION_SKIN * rmean))
    sim.gravity[:] = 0.0
    sim.gravity[v] = -GRAVITY
    held = p.fixed.copy()
    start = sim.nstep
    layers = 0
    while np.any(held):
        layer = _next_layer(p, held, dim, width)
        # each grain of the layer is held RELEASE_GAP mean radii above the point where it will land (held
        # grains touch nothing and do not move: placing them is bookkeeping, not motion)
        for i in layer:
            p.pos[i, v] = _landing_height(p, i, ~held, v, floor) + RELEASE_GAP * rmean
        p.fixed[layer] = False
        p.vel[layer] = 0.0
        p.vel[layer, v] = -v0
        p.angvel[layer] = 0.0
        held[layer] = False
        # the rest of the rain waits out of reach: above the highest bounce (below the drop height,
        # the restitution being below 1)
        top = float(np.max(p.pos[~held, v] + p.radius[~held]))
        if np.any(held):
            p.pos[held, v] += top + h + 4.0 * rmax - float(np.min(p.pos[held, v] - p.radius[held]))
        w.pos[lid] = float(np.max(p.pos[:, v] + p.radius)) + h + 4.0 * rmax
        sim._must_rebuild = True  # positions were set by hand: rebuild the neighbour list (as io.load_state)
        sim.dt = sim.estimate_timestep()
        layers += 1
        t0 = sim.nstep
        landed = np.zeros(p.n, dtype=bool)
        while True:
            sim.run(BLOCK)
            landed |= _landed(sim, floor)
            if np.all(landed[layer]):
                break
            if sim.nstep - t0 > MAX_STEPS:
                raise RuntimeError(f"air pluviation: layer {layers} ({layer.size} grains) did not land within "
                                   f"{MAX_STEPS} steps")
    laid = sim.nstep - start
    t0 = sim.nstep
    while True:
        sim.run(BLOCK)
        # the mean force balance alone passes with a few grains still bouncing (a grain in flight adds
        # its weight to a mean over all): every grain must also rest on another or on the floor
        if measure.unbalanced_force(sim) < SETTLE_UNBALANCED and np.all(_touching(sim, floor)):
            break
        if sim.nstep - t0 > MAX_STEPS:
            raise RuntimeError(f"air pluviation: the deposit did not settle under gravity within {MAX_STEPS} steps "
                               f"(unbalanced force {measure.unbalanced_force(sim):.3g}, asked < {SETTLE_UNBALANCED})")
        if (sim.nstep - t0) % (20 * BLOCK) == 0:
            sim.dt = sim.estimate_timestep()
    sim.set_skin(own_skin)
    return {"layers": layers, "v0": v0, "steps": sim.nstep - start, "laying_steps": laid}


def pluviate(sim, p0: float, model: ContactModel, *, pluviation_height: float | None = None, limits=None,
             progress=None) -> tuple[CompressionResult, CompressionResult]:
    """Air-pluviation analogue on a held rain ``sim`` (:func:`rain_simulation`; module docstring):
    deposit it with ``model`` from ``pluviation_height`` [m] (default :data:`DEFAULT_PLUVIATION_HEIGHT`),
    switch gravity off, lower the lid onto the highest grain and compress to ``p0`` [Pa] with ``model``
    by the servo walls. limits: :class:`liquefy.void_ratio.VoidRatioLimits` (to report ID); progress:
    passed to the compression.

    Returns (the deposit as it stands under gravity, in the cell closed at its highest grain: e, Z,
    steps of the deposition; the compression's result); the sample ends stress-controlled at p0 with
    ``sim.model = model`` and no gravity. Raises ValueError for a height outside
    [0, :data:`MAX_PLUVIATION_HEIGHT`] m, RuntimeError naming the step that did not reach its state.
    """
    check_range("p0", p0, 0.0, math.inf, low_open=True, high_open=True)
    check_pluviation_height(pluviation_height)
    sim.model = model
    start = sim.nstep
    deposit(sim, pluviation_height)
    v = sim.dim - 1
    sim.gravity[:] = 0.0
    p = sim.particles
    sim.walls.pos[2 * v + 1] = float(np.max(p.pos[:, v] + p.radius))  # the lid, just touching the top grain
    laid = compression_result(sim, True, start, limits)
    sim.dt = sim.estimate_timestep()
    res = isotropic_compression(sim, p0, method="servo", limits=limits, progress=progress)
    if not res.converged:
        raise RuntimeError(f"air pluviation: the deposit did not reach a quasi-static state at p0 = {p0:g} Pa within "
                           f"{res.steps} steps (p = {res.p:.4g} Pa)")
    return laid, res
