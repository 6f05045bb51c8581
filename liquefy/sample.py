"""A prepared sample in one call: KFS-graded radii -> random cloud -> isotropic compression.

Density is set in one of three ways: the contact friction during compression (0 deg: densest), a
target porosity, or a target relative density ID0 against e_min / e_max of the same cloud (both by
the REFD friction lowering of :func:`liquefy.refd.compress_to_porosity`); or the sample is made by
another preparation (``preparation``): moist tamping (:mod:`liquefy.tamping`) or air pluviation
(:mod:`liquefy.pluviation`). The test law is set
afterwards. Prepared samples can be cached to a file and reloaded (the report's Omega.save /
Omega.load), so a parametric study runs on one fabric.

What was prepared is reported as a :class:`SampleInfo` (e0, porosity, ID, or why ID is unknown):
:func:`prepare_sample` returns it beside the Simulation, and both functions attach it to the
Simulation as ``sim.prepared`` (``make_sample(...).prepared.e0``).
"""
from __future__ import annotations

import functools
import hashlib
import math
import numbers
import time
from pathlib import Path

from . import io, measure
from .errors import check_range
from .gsd import DEFAULT_SCALE, KFS, SieveCurve, sample_radii
from .laws import ContactModel
from .compression import cloud_simulation, compaction_model, isotropic_compression
from .limits import limit_void_ratio_curve, limits_inputs
from .refd import compress_to_porosity, preparation_inputs
from .void_ratio import VoidRatioLimits
from .simulation import Simulation, resolved_timestep_rule
from .tamping import PREPARATIONS, TAMPING_PRESSURE_RATIO, moist_tamp
from .pluviation import check_pluviation_height, pluviate, rain_simulation
from .sizes import check_particles
from .units import SOIL_STRESS, to_unit

#: why ID is unknown, and how to get it (the sample's e_min / e_max)
ID_UNKNOWN = ("ID unknown: it needs e_min / e_max of this grading at this pressure; give [sample] e_min and e_max "
              "(kind = \"limit_void_ratios\" on the same [sample] finds them), or ID0, which computes them "
              "(drained tests); in Python: limits= or ID0= of liquefy.sample.prepare_sample")


class SampleInfo(dict):
    """What :func:`prepare_sample` made: a dict (JSON-ready, for meta.json) with attribute access.

    e0: void ratio after preparation [-]; porosity [-]; ID: relative density
    (e_max - e0)/(e_max - e_min) [-] (NaN without e_min / e_max: :attr:`ID_text` says why);
    limits: e_min / e_max as a dict (or None); compaction_friction_deg [deg] at the end of
    compaction (for a sample loaded from its cache, as the file records it); inputs: what made the
    sample (:func:`sample_inputs`); refd_schedule: the REFD friction schedule
    (a sample at an ID0 or porosity); loaded_from_cache; cache: the file (or None);
    prepare_wallclock_s [s] (not when loaded).
    """

    def __getattr__(self, key):
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None

    @property
    def ID_text(self) -> str:
        """``ID = 0.72 (e_min 0.2470, e_max 0.2880)`` or :data:`ID_UNKNOWN`."""
        lim = self.get("limits")
        if lim is None or not math.isfinite(self.get("ID", math.nan)):
            return ID_UNKNOWN
        return f"ID = {self['ID']:.3f} (e_min {lim['e_min']:.4f}, e_max {lim['e_max']:.4f})"

    def __str__(self) -> str:
        short = self.ID_text if self.ID_text != ID_UNKNOWN else "ID unknown (needs e_min / e_max)"
        return f"e0 = {self['e0']:.4f}, porosity = {self['porosity']:.4f}, {short}"


def prepare_sample(dim: int, n: int, p0: float, model: ContactModel | None = None, *, seed: int = 1,
                   scale: float = DEFAULT_SCALE, by: str = "mass", density: float = 2660.0, damping: float = 0.2,
                   method: str = "servo", ID0: float | None = None, porosity: float | None = None,
                   limits: VoidRatioLimits | None = None, compaction_friction_deg: float = 0.0,
                   friction_start_deg: float = 30.0, friction_min_deg: float = 0.0, friction_max_deg: float = 60.0,
                   compaction_rolling: bool = False, settle: bool = True, aspect=None, cache=None,
                   limits_cache=None, progress=None, log=None, gsd: SieveCurve = KFS,
                   refd_schedule: str | None = None, find_limits: bool = False, preparation: str = "compaction",
                   tamping_pressure: float | None = None,
                   tamping_cohesion: float | None = None, pluviation_height: float | None = None,
                   own_cache: bool = False) -> tuple[Simulation, dict]:
    """``n`` particles (discs for dim 2, spheres for 3) of the sieve curve ``gsd`` (default KFS)
    up-scaled by ``scale``, at p0 [Pa] (or a string with its unit, "30 kPa"; density likewise).

    model: the test law (default ContactModel()). Density control: ``ID0`` (needs e_min / e_max:
    ``limits``, else loaded from ``limits_cache``, else computed by
    :func:`liquefy.limits.limit_void_ratio_curve` at p0 with friction ``friction_min_deg`` /
    ``friction_max_deg`` and saved there), or a target ``porosity`` (both by REFD from
    ``friction_start_deg``, lowering the friction by ``refd_schedule``: "secant" or "factor", None:
    :data:`liquefy.refd.REFD_SCHEDULE`; see :func:`liquefy.refd.compress_to_porosity`), or
    plain compression at ``compaction_friction_deg``. find_limits: without ``limits``, find e_min /
    e_max of the same cloud as ``ID0`` does (from ``limits_cache`` or computed and saved there), so
    that a sample compacted at a friction reports its ID. preparation: "compaction" (the above) or
    "moist_tamping", the loose, metastable analogue of :mod:`liquefy.tamping` (compression to
    ``tamping_pressure`` [Pa] with a temporary cohesion ``tamping_cohesion`` [Pa] and the test law's
    friction, then to p0 without it; defaults there; not with ``ID0`` or ``porosity``, and
    ``compaction_friction_deg`` is not used), or "air_pluviation", the dry deposition under gravity
    of :mod:`liquefy.pluviation` (grains rained from ``pluviation_height`` [m], default there, with
    the test law's friction, then compressed to p0 by servo walls; not with ``ID0`` or ``porosity``,
    ``method`` must be 'servo'). The compaction law
    is ``model`` with that friction and, unless ``compaction_rolling``, no rolling resistance.
    method: 'servo' walls or 'growth' of the radii. settle: after compaction, set the test law and
    re-equilibrate at p0 (else only set it: the state is the compacted one). cache: .npz loaded if
    it exists and was made of the same inputs (:func:`sample_inputs`, recorded in the file: grading,
    n, seed, p0, compaction law, method and its parameters, time-step rule, preparation code
    version), written otherwise; a cache made of other inputs, or one saved before samples recorded
    their inputs, is a ValueError naming the keys that differ, unless ``own_cache`` (the file is
    liquefy's own, e.g. a default path under the output folder): then it is prepared anew and
    overwritten. A ``limits_cache`` names its time-step rule, ``extra["timestep_rule"]``, and is
    recomputed under another. progress: passed to the compressions (a tqdm bar); log: a
    callable for one-line messages (None: silent).

    Returns (sim, info), info a :class:`SampleInfo` (also ``sim.prepared``): e0, porosity, ID
    (NaN without limits), compaction_friction_deg at the end of compaction (a cached sample's as
    recorded), refd_schedule (REFD densities only), inputs (:func:`sample_inputs`), limits (dict or None),
    loaded_from_cache, cache, prepare_wallclock_s. ``log`` gets "sample loaded from cache (path)"
    or "sample prepared in N s" with e0, porosity and ID.
    Raises RuntimeError if a compression does not reach a quasi-static state (naming p0).
    """
    p0, density = to_unit(p0, "Pa", "p0"), to_unit(density, "kg/m3", "density")  # "30 kPa" as 30e3
    _check_arguments(dim, n, p0, seed, scale, density, damping, method, by)
    if preparation not in PREPARATIONS:
        raise ValueError(f"preparation = {preparation!r} must be one of {list(PREPARATIONS)}")
    tamped = preparation == "moist_tamping"
    if tamped and (ID0 is not None or porosity is not None):
        raise ValueError("preparation = 'moist_tamping' sets the density by tamping_pressure and tamping_cohesion: "
                         "give neither ID0 nor porosity")
    if not tamped and (tamping_pressure is not None or tamping_cohesion is not None):
        raise ValueError(f"tamping_pressure / tamping_cohesion apply to preparation = 'moist_tamping' only "
                         f"(preparation = {preparation!r})")
    pluviated = preparation == "air_pluviation"
    if pluviated:
        if ID0 is not None or porosity is not None:
            raise ValueError("preparation = 'air_pluviation' sets the density by pluviation_height: "
                             "give neither ID0 nor porosity")
        if method != "servo":
            raise ValueError(f"preparation = 'air_pluviation' compresses the deposit by servo walls: method = "
                             f"{method!r} must be 'servo'")
        pluviation_height = check_pluviation_height(pluviation_height)
    elif pluviation_height is not None:
        raise ValueError(f"pluviation_height applies to preparation = 'air_pluviation' only "
                         f"(preparation = {preparation!r})")
    model = model or ContactModel()
    say = log or (lambda msg: None)
    cache = Path(cache) if cache is not None else None
    if (ID0 is not None or find_limits) and limits is None:
        if limits_cache is not None and Path(limits_cache).exists():
            limits = VoidRatioLimits.load(limits_cache)
            # limits saved before the rule was an option name none: they were found with the legacy rule
            made_under = limits.extra.get("timestep_rule", Simulation.LEGACY_TIMESTEP_RULE)
            made = limits_inputs(limits.extra.get("mass_scaling", 0.0))
            if abs(limits.pressure / p0 - 1.0) > 1e-6 or limits.n != n:
                say(f"limits in {limits_cache} are for {limits.n} particles at {limits.pressure:g} Pa: recomputing")
                limits = None
            elif made_under != resolved_timestep_rule():
                say(f"limits in {limits_cache} were found under the {made_under!r} time-step rule: recomputing")
                limits = None
            elif made != limits_inputs():
                say(f"limits in {limits_cache} were found with {made or 'true masses'}, not {limits_inputs() or 'true masses'}: "
                    "recomputing")
                limits = None
        if limits is None:
            say(f"e_min / e_max of {n} particles at {p0 / 1e3:g} kPa (friction {friction_min_deg:g} and "
                f"{friction_max_deg:g} deg) ...")
            t = time.perf_counter()
            r = sample_radii(gsd, n, seed, scale=scale, by=by, dim=dim)
            limits = limit_void_ratio_curve(r, dim, [p0], seed=seed, model=compaction_model(model, 0.0),
                                            friction_min_deg=friction_min_deg, friction_max_deg=friction_max_deg,
                                            method=method, damping=damping, density=density)[0]
            limits.extra["wallclock_s"] = time.perf_counter() - t
            limits.extra["timestep_rule"] = resolved_timestep_rule()
            if limits_cache is not None:
                limits.save(limits_cache)
            say(f"  e_min = {limits.e_min:.4f}, e_max = {limits.e_max:.4f} ({time.perf_counter() - t:.0f} s)")
    refd = ID0 is not None or porosity is not None
    if refd:  # the schedule REFD will use: without e_min / e_max (a bare porosity) it is "factor"
        schedule = preparation_inputs(refd_schedule).get("refd_schedule", "factor") \
            if (limits is not None or ID0 is not None) else "factor"
    inputs = sample_inputs(dim, n, p0, model, seed=seed, scale=scale, by=by, density=density, damping=damping,
                           method=method, ID0=ID0, porosity=porosity, limits=limits,
                           compaction_friction_deg=compaction_friction_deg, friction_start_deg=friction_start_deg,
                           compaction_rolling=compaction_rolling, settle=settle, aspect=aspect, gsd=gsd,
                           refd_schedule=schedule if refd else None, preparation=preparation,
                           tamping_pressure=tamping_pressure, tamping_cohesion=tamping_cohesion,
                           pluviation_height=pluviation_height)
    sim, made = _cached_sample(cache, inputs, own_cache, say) if cache is not None and cache.exists() else (None, None)
    if sim is not None:
        sim.model = model
        e = measure.void_ratio(sim)
        info = SampleInfo(e0=e, porosity=measure.porosity(sim),
                          ID=limits.relative_density(e) if limits is not None else math.nan,
                          compaction_friction_deg=made.get("compaction_friction_deg"),
                          limits=limits.to_dict() if limits is not None else None, loaded_from_cache=True,
                          cache=str(cache), inputs=inputs)
        if refd:
            info["refd_schedule"] = schedule
        say(f"sample loaded from cache ({cache}): {info}")
        sim.prepared = info
        return sim, info
    r = sample_radii(gsd, n, seed, scale=scale, by=by, dim=dim)
    t = time.perf_counter()
    start = friction_start_deg if (ID0 is not None or porosity is not None) else compaction_friction_deg
    if tamped or pluviated:
        start = model.params["friction_deg"]  # moist or dry grains keep their own friction
    if pluviated:
        sim = rain_simulation(r, dim, seed, compaction_model(model, start, compaction_rolling), damping=damping,
                              density=density, aspect=aspect)
    else:
        sim = cloud_simulation(r, dim, seed, compaction_model(model, start, compaction_rolling), damping=damping,
                               density=density, aspect=aspect, for_growth=method == "growth")
    if pluviated:
        say(f"air pluviation of {n} particles from {pluviation_height:g} m, then to {p0 / 1e3:g} kPa ...")
        laid, res = pluviate(sim, p0, compaction_model(model, start, compaction_rolling),
                             pluviation_height=pluviation_height, limits=limits, progress=progress)
    elif tamped:
        say(f"moist tamping {n} particles (to {(tamping_pressure or TAMPING_PRESSURE_RATIO * p0) / 1e3:g} kPa with "
            f"a temporary cohesion), then to {p0 / 1e3:g} kPa without it ...")
        moist, res = moist_tamp(sim, p0, compaction_model(model, start, compaction_rolling),
                            tamping_pressure=tamping_pressure, tamping_cohesion=tamping_cohesion, method=method,
                            limits=limits, progress=progress)
    elif ID0 is not None or porosity is not None:
        target_n = float(limits.porosity(ID0)) if ID0 is not None else float(porosity)
        say(f"compressing {n} particles to {p0 / 1e3:g} kPa and porosity {target_n:.4f} (REFD from {start:g} deg) ...")
        res = compress_to_porosity(sim, p0, target_n, method=method, limits=limits, progress=progress,
                                   schedule=schedule)
    else:
        say(f"compressing {n} particles to {p0 / 1e3:g} kPa at friction {start:g} deg ...")
        res = isotropic_compression(sim, p0, method=method, limits=limits, progress=progress)
    if not res.converged:
        asked = f"ID0 = {ID0:g}, " if ID0 is not None else ""
        if refd and res.porosity < res.target_porosity and res.friction_deg == start:
            raise RuntimeError(f"sample preparation: the compression at the start friction {start:g} deg already "
                               f"gives porosity {res.porosity:.4f}, denser than asked for ({asked}porosity "
                               f"{res.target_porosity:.4f}) at p0 = {p0 / 1e3:g} kPa; start from a higher "
                               f"friction_start_deg (the e_max friction, {friction_max_deg:g} deg, reaches any ID0)")
        if refd and res.porosity > res.target_porosity:
            raise RuntimeError(f"sample preparation did not reach the porosity asked for ({asked}porosity "
                               f"{res.target_porosity:.4f}) at p0 = {p0 / 1e3:g} kPa: with the friction lowered to "
                               f"{res.friction_deg:.3g} deg it stayed at {res.porosity:.4f}; ask for a looser sample "
                               f"or use more particles")
        unit_hint = "" if SOIL_STRESS.contains(p0) else '; is p0 in Pa? e.g. p0 = "30 kPa"'
        raise RuntimeError(f"sample preparation did not reach a quasi-static state at p0 = {p0:g} Pa "
                           f"({p0 / 1e3:g} kPa) within {res.steps} steps (p = {res.p:.4g} Pa, unbalanced force "
                           f"{res.unbalanced:.3g}){unit_hint}")
    friction_end = res.friction_deg
    sim.model = model
    if settle:
        res = isotropic_compression(sim, p0, limits=limits, progress=progress)
        if not res.converged:
            raise RuntimeError(f"the sample did not settle at p0 = {p0:g} Pa with the test law: {res}")
    info = SampleInfo(e0=res.void_ratio, porosity=res.porosity, ID=res.ID, compaction_friction_deg=friction_end,
                      preparation=preparation,
                      limits=limits.to_dict() if limits is not None else None, loaded_from_cache=False,
                      prepare_wallclock_s=time.perf_counter() - t, cache=str(cache) if cache else None,
                      inputs=inputs)
    if refd:
        info["refd_schedule"] = schedule
    if tamped:  # the fabric as tamped, before saturation
        info.update(moist_e=moist.void_ratio, moist_Z=moist.coordination)
    if pluviated:  # the deposit under gravity, before the compression to p0
        info.update(deposit_e=laid.void_ratio, deposit_Z=laid.coordination)
    if cache is not None:
        io.save_state(sim, cache, made_of={"inputs": inputs, "compaction_friction_deg": friction_end})
    say(f"sample prepared in {info.prepare_wallclock_s:.1f} s: {info}; compaction friction {friction_end:.3g} deg, "
        f"Z = {res.coordination:.2f}" + (f"; cached in {cache}" if cache is not None else ""))
    sim.prepared = info
    return sim, info


#: the modules whose code makes a sample: their source hash is the preparation's code version
PREPARATION_MODULES = ("gsd", "packing", "void_ratio", "compression", "refd", "limits", "sample", "tamping",
                       "pluviation")


def preparation_code_version() -> str:
    """SHA-256 (16 hex digits) of the source of :data:`PREPARATION_MODULES`: a sample made by other
    preparation code is another sample."""
    return _code_version(PREPARATION_MODULES)


@functools.lru_cache(maxsize=None)
def _code_version(names: tuple) -> str:
    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in names:
        h.update(name.encode() + b"\0" + (here / f"{name}.py").read_bytes())
    return h.hexdigest()[:16]


def sample_inputs(dim: int, n: int, p0: float, model: ContactModel, *, seed: int, scale: float, by: str,
                  density: float, damping: float, method: str, ID0, porosity, limits, compaction_friction_deg: float,
                  friction_start_deg: float, compaction_rolling: bool, settle: bool, aspect, gsd: SieveCurve,
                  refd_schedule: str | None, preparation: str = "compaction", tamping_pressure: float | None = None,
                  tamping_cohesion: float | None = None, pluviation_height: float | None = None) -> dict:
    """What makes a prepared sample (plain JSON data; arguments as :func:`prepare_sample` takes them,
    SI units): grading (sieve curve, scale, by mass or number), n, seed, p0 [Pa], dimension, grain
    density and damping, the compaction law, the preparation method and its parameters (the
    compaction friction, or the REFD target, start friction and schedule, with the e_min / e_max it
    aims by, or the pluviation height, None as its default), the time-step rule and
    :func:`preparation_code_version`. Two samples with equal
    inputs are the same sample; :func:`prepare_sample` keeps them in its cache file."""
    if preparation == "moist_tamping":
        prep = {"density_by": "moist_tamping", "tamping_pressure": tamping_pressure, "tamping_cohesion": tamping_cohesion}
    elif preparation == "air_pluviation":
        prep = {"density_by": "air_pluviation", "pluviation_height": check_pluviation_height(pluviation_height)}
    elif ID0 is not None or porosity is not None:
        prep = {"density_by": "REFD", "ID0": ID0, "porosity": porosity, "friction_start_deg": friction_start_deg,
                "refd_schedule": refd_schedule}
        if ID0 is not None:
            prep["limits"] = [limits.e_min, limits.e_max] if limits is not None else None
    else:
        prep = {"density_by": "compaction_friction", "compaction_friction_deg": float(compaction_friction_deg)}
    return {"dim": int(dim), "n": int(n), "seed": int(seed), "p0": float(p0),
            "grading": {"sieve_diameters": [float(d) for d in gsd.diameters],
                        "percent_finer": [float(x) for x in gsd.percent_finer], "scale": float(scale), "by": by},
            "density": float(density), "damping": float(damping), "aspect": None if aspect is None else
            [float(a) for a in aspect], "model": model.to_dict(), "compaction_rolling": bool(compaction_rolling),
            "settle": bool(settle), "method": method, "preparation": prep,
            "timestep_rule": resolved_timestep_rule(), "preparation_code": preparation_code_version()}


def input_differences(made: dict, asked: dict, prefix: str = "") -> list[str]:
    """The keys in which two :func:`sample_inputs` differ, ``key (made -> asked)`` (long values by
    their key alone), dotted for nested ones (``preparation.compaction_friction_deg``)."""
    out = []
    for k in sorted(set(made) | set(asked)):
        a, b = made.get(k, "not set"), asked.get(k, "not set")
        if isinstance(a, dict) and isinstance(b, dict):
            out += input_differences(a, b, f"{prefix}{k}.")
        elif a != b:
            shown = f" ({a!r} -> {b!r})" if len(repr(a)) + len(repr(b)) < 60 else ""
            out.append(f"{prefix}{k}{shown}")
    return out


def _cached_sample(cache: Path, inputs: dict, own: bool, say):
    """(sim, what made it: ``{"inputs", "compaction_friction_deg"}``) of the sample in ``cache`` if it
    was made of ``inputs``; else, for liquefy's own cache (``own``), (None, None) after removing it
    (it is prepared anew), and for a cache the user named a ValueError that names the keys that
    differ. A file that is not a readable liquefy state is a ValueError naming it (own: prepared anew)."""
    import zipfile
    try:
        made = io.state_made_of(cache)
        sim = io.load_state(cache)
    except (zipfile.BadZipFile, EOFError, KeyError, ValueError, OSError, RuntimeError, NotImplementedError) as exc:
        if own:
            say(f"the sample cache {cache} is not a readable liquefy state ({type(exc).__name__}): preparing anew")
            cache.unlink()
            return None, None
        raise ValueError(f"the sample cache {cache} is not a readable liquefy state ({type(exc).__name__}); "
                         "delete it or point [sample] cache elsewhere") from None
    if made is None or not isinstance(made.get("inputs"), dict):
        why = "holds no record of the inputs that made it (it was saved before samples recorded them)"
    else:
        diffs = input_differences(made["inputs"], inputs)
        if not diffs:
            return sim, made
        why = f"was made with other inputs than asked for: {', '.join(diffs)}"
    if own:
        say(f"the sample in {cache} {why}: preparing anew")
        cache.unlink()
        return None, None
    raise ValueError(f"the sample cache {cache} {why}; delete it or point [sample] cache elsewhere")


def _check_arguments(dim, n, p0, seed, scale, density, damping, method, by) -> None:
    """Types and ranges of the numbers :func:`prepare_sample` takes (errors name the argument, the
    value and the allowed range)."""
    if dim not in (2, 3) or isinstance(dim, bool):
        raise ValueError(f"dim = {dim!r} must be 2 (discs) or 3 (spheres)")
    for name, v, lo in (("n", n, 2), ("seed", seed, 0)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
            raise ValueError(f"{name} = {v!r} must be an integer >= {lo}")
    check_particles("n", n, dim)   # before any array of n particles is made
    check_range("p0", p0, 0.0, math.inf, low_open=True, high_open=True)
    check_range("scale", scale, 0.0, math.inf, low_open=True, high_open=True)
    check_range("density", density, 0.0, math.inf, low_open=True, high_open=True)
    check_range("damping", damping, 0.0, 1.0, high_open=True)
    if method not in ("servo", "growth"):
        raise ValueError(f"method = {method!r} must be one of ['servo', 'growth']")
    if by not in ("mass", "number"):
        raise ValueError(f"by = {by!r} must be one of ['mass', 'number']")


def make_sample(dim: int, n: int, p0: float, seed: int = 1, model: ContactModel | None = None,
                compaction_friction_deg: float = 0.0, method: str = "servo", scale: float = DEFAULT_SCALE,
                by: str = "mass", density: float = 2660.0, damping: float = 0.2, aspect=None,
                cache=None, progress=None, limits: VoidRatioLimits | None = None, log=None,
                own_cache: bool = False) -> Simulation:
    """The simple form of :func:`prepare_sample`: compression at ``compaction_friction_deg`` with the
    test law ``model`` (rolling included), which is then set without re-settling. Returns the
    Simulation; ``sim.prepared`` is its :class:`SampleInfo` (e0, porosity, ID: give ``limits``,
    the e_min / e_max of this cloud, for ID). log: callable for one-line messages (e.g. print).
    own_cache: the cache file is the caller's own (prepared anew when made of other inputs; see
    :func:`prepare_sample`)."""
    return prepare_sample(dim, n, p0, model, seed=seed, scale=scale, by=by, density=density, damping=damping,
                          method=method, compaction_friction_deg=compaction_friction_deg, compaction_rolling=True,
                          settle=False, aspect=aspect, cache=cache, progress=progress, limits=limits, log=log,
                          own_cache=own_cache)[0]
