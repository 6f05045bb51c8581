"""Sample preparation: limit void ratios, relative density, growth and servo compression, REFD,
and save / load continuation (issue 3, sample preparation)."""

import numba
import numpy as np
import pytest

from liquefy import ContactModel, io, measure
from liquefy.gsd import KFS, sample_radii
from liquefy import compression, limits as limits_module, refd
from liquefy.compression import cloud_simulation, isotropic_compression, with_friction
from liquefy.limits import limit_void_ratios
from liquefy.refd import compress_to_porosity, preparation_inputs
from liquefy.void_ratio import VoidRatioLimits, relative_density

N = 200
P = 1e5
MODEL = ContactModel(params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0})


pytestmark = pytest.mark.usefixtures("one_thread")


def radii(n=N, seed=3):
    return sample_radii(KFS, n, seed)


@pytest.fixture(scope="module")
def limits():
    numba.set_num_threads(1)
    return limit_void_ratios(radii(), 3, P, seed=3, model=MODEL)


def test_limit_void_ratios_ordered(limits):
    assert limits.e_max > limits.e_min + 0.05
    assert 0.5 < limits.e_min < 0.9 and 0.6 < limits.e_max < 1.1
    assert limits.n == N and limits.pressure == P
    assert limits.relative_density(limits.e_min) == pytest.approx(1.0)
    assert limits.relative_density(limits.e_max) == pytest.approx(0.0)


@pytest.mark.parametrize("friction", [8.0, 12.0])
def test_samples_between_limits_have_ID_in_unit_interval(limits, friction):
    """A compaction friction between those of e_min (0 deg) and e_max (60 deg) gives an ID in [0, 1].
    Frictions below the plateau: from about 25 deg up the void ratio of 200 spheres hardly grows with
    the friction, and whether one cloud at 25 deg comes out denser than at 60 deg is chance (ID -0.52
    to 0.53 over seeds 1-6; seed 3, this one, at -0.13 once the kernels lost fastmath, inside before,
    on this CPU); at 8 and 12 deg every seed is well inside (ID 0.41-0.70:
    ``python benchmarks/id_between_limits.py 1 2 3 4 5 6``)."""
    sim = cloud_simulation(radii(), 3, 3, with_friction(MODEL, friction))
    res = isotropic_compression(sim, P, limits=limits)
    assert res.converged
    assert limits.e_min < res.void_ratio < limits.e_max
    assert 0.0 <= res.ID <= 1.0
    assert res.ID == pytest.approx((limits.e_max - res.void_ratio) / (limits.e_max - limits.e_min))
    assert res.friction_deg == friction


@pytest.mark.parametrize("method", ["servo", "growth"])
def test_compression_reaches_target_quasi_statically(method):
    r = radii()
    sim = cloud_simulation(r, 3, 3, with_friction(MODEL, 20.0), for_growth=method == "growth")
    res = isotropic_compression(sim, P, method=method)
    assert res.converged
    s = measure.wall_stresses(sim)
    assert np.all(np.abs(s / P - 1.0) < 0.01), s
    assert measure.unbalanced_force(sim) < 0.01
    assert res.unbalanced < 0.01 and abs(res.p / P - 1) < 0.01
    assert np.all(sim.walls.mode == 1) and np.all(sim.walls.target == P)
    if method == "growth":
        # growth keeps the grading and ends near the requested sizes
        ratio = np.sort(sim.particles.radius) / np.sort(r)
        assert np.ptp(ratio) < 1e-9 * ratio.mean()
        assert 0.9 < ratio.mean() < 1.1
    else:
        assert np.array_equal(np.sort(sim.particles.radius), np.sort(r))


@pytest.fixture(scope="module")
def limits500():
    """e_min / e_max of 500 spheres (seed 3): 200 spheres collapse in jumps at low friction, so
    neither schedule lands within 0.02 of a relative density there. True masses (mass_scaling 0)
    whatever LIMITS_MASS_SCALING is: the REFD tests aim at fixed targets (with mass_scaling 0.75
    e_min moves by -0.004, 0.7177 -> 0.7138, and this seed's REFD to ID 0.7 ends at 0.723: 500
    spheres still jump)."""
    numba.set_num_threads(1)
    return limit_void_ratios(radii(500), 3, P, seed=3, model=MODEL, mass_scaling=0.0)


# Where REFD stops at 500 spheres: at its first settled state within ID_tol (0.01) of the target on
# the loose side, or past it, and how far past is the packing's, not the schedule's: a friction drop
# of a few percent can set off a collapse (cloud seed 1, per-axis step: 3.04 -> 2.93 deg took ID
# 0.688 -> 0.849). Over cloud seeds 1-6 under each rule the secant schedule ended at ID 0.69-0.82
# (bound step) and 0.69-0.85 (per-axis step), the factor schedule at 0.70-0.76 under either rule
# (python benchmarks/refd_overshoot.py --seeds 1 2 3 4 5 6 --rule ...). The 0.02 of issue 12 is
# reached at 8000 spheres (benchmarks/prepare_speed.py), where one collapse moves the ID far less.
REFD_STOP = 0.7 - 0.01 - 1e-3   # never stopped short of ID_tol below the target
REFD_COLLAPSE = 0.2             # the largest overshoot a collapse gave: 0.15 (above)


@pytest.mark.slow
def test_compress_to_porosity_refd(limits500):
    """The default (secant) schedule stops at a settled state within ID_tol (0.01) of the target on
    the loose side or past it by at most a collapse (above), at a quasi-static state at the pressure."""
    target = float(limits500.porosity(0.7))
    sim = cloud_simulation(radii(500), 3, 3, with_friction(MODEL, 30.0))
    res = compress_to_porosity(sim, P, target, limits=limits500)
    assert res.converged
    assert REFD_STOP <= res.ID <= 0.7 + REFD_COLLAPSE, res
    assert res.friction_deg < 30.0
    assert res.ID == pytest.approx(limits500.relative_density(res.void_ratio))
    assert np.all(np.abs(measure.wall_stresses(sim) / P - 1) < 0.01)
    assert measure.unbalanced_force(sim) < 0.01


@pytest.mark.slow
def test_secant_friction_schedule_takes_fewer_steps(limits500):
    """REFD to ID 0.7 from 30 deg: the secant schedule (straight drops to the interpolated
    friction, settled each time) reaches the target in far fewer steps than the tutorial's 5 %
    steps, stopping by the same rule (above), at the same stress with a comparable coordination
    (the 12 seed and rule pairs of benchmarks/refd_overshoot.py: 0.20-0.33 of the factor schedule's
    steps)."""
    target = float(limits500.porosity(0.7))
    out = {}
    for schedule in ("factor", "secant"):
        sim = cloud_simulation(radii(500), 3, 3, with_friction(MODEL, 30.0))
        out[schedule] = res = compress_to_porosity(sim, P, target, limits=limits500, schedule=schedule)
        assert res.converged, res
        assert np.all(np.abs(measure.wall_stresses(sim) / P - 1) < 0.01)
    f, s = out["factor"], out["secant"]
    assert REFD_STOP <= s.ID <= 0.7 + REFD_COLLAPSE, out
    assert 0.7 - 1e-3 <= f.ID <= 0.7 + REFD_COLLAPSE, out   # factor: at or past the target porosity
    assert s.steps < 0.5 * f.steps, (s.steps, f.steps)
    assert abs(s.coordination - f.coordination) < 0.3, out
    assert s.unbalanced < 0.01 and f.unbalanced < 0.01


@pytest.mark.slow
def test_sample_cache_names_its_schedule(tmp_path, limits):
    """A sample cached by another REFD schedule is not reused: a cache the user named is refused
    naming the key, liquefy's own is prepared anew; one made by the same schedule is loaded."""
    from liquefy.sample import prepare_sample
    cache = tmp_path / "s.npz"
    # from the e_max friction, whose packing is ID 0, so that ID0 is reachable whatever the 30 deg
    # compaction of these 200 spheres gives under the rule in force
    kw = dict(seed=3, ID0=0.3, limits=limits, cache=cache, friction_start_deg=60.0)
    _, info = prepare_sample(3, N, P, MODEL, refd_schedule="factor", **kw)
    assert info.refd_schedule == "factor" and not info.loaded_from_cache
    _, info = prepare_sample(3, N, P, MODEL, refd_schedule="factor", **kw)
    assert info.loaded_from_cache and info.inputs["preparation"]["refd_schedule"] == "factor"
    with pytest.raises(ValueError, match=r"preparation\.refd_schedule \('factor' -> 'secant'\)"):
        prepare_sample(3, N, P, MODEL, refd_schedule="secant", **kw)
    msgs = []
    _, info = prepare_sample(3, N, P, MODEL, refd_schedule="secant", log=msgs.append, own_cache=True, **kw)
    assert not info.loaded_from_cache and info.refd_schedule == "secant"
    assert any("preparation.refd_schedule ('factor' -> 'secant')" in m and "preparing anew" in m for m in msgs), msgs
    _, info = prepare_sample(3, N, P, MODEL, refd_schedule="secant", **kw)
    assert info.loaded_from_cache


@pytest.mark.slow
def test_secant_schedule_in_2d():
    """One code path: discs reach their relative density by the same schedule (400 discs: 150
    collapse in jumps of 0.3 in ID at low friction)."""
    r = sample_radii(KFS, 400, 4, dim=2)
    lim = limit_void_ratios(r, 2, P, seed=4, model=MODEL)
    sim = cloud_simulation(r, 2, 4, with_friction(MODEL, 30.0))
    res = compress_to_porosity(sim, P, float(lim.porosity(0.5)), limits=lim, schedule="secant")
    assert res.converged and abs(res.ID - 0.5) <= 0.02, res


def test_refd_bad_input(limits):
    sim = cloud_simulation(radii(), 3, 3, with_friction(MODEL, 30.0))
    with pytest.raises(ValueError, match="schedule = 'bisect'"):
        compress_to_porosity(sim, P, 0.4, limits=limits, schedule="bisect")
    with pytest.raises(ValueError, match="ID_tol"):
        compress_to_porosity(sim, P, 0.4, limits=limits, ID_tol=0.0)
    with pytest.raises(ValueError, match="aim"):
        compress_to_porosity(sim, P, 0.4, limits=limits, aim=1.0)
    with pytest.raises(ValueError, match="schedule = 'x'"):
        preparation_inputs("x")


def test_preparation_inputs_name_the_schedule():
    """Cache keys: the old schedule adds nothing (old caches stay valid for it), the secant one is named;
    both carry how e_min / e_max were found."""
    assert preparation_inputs("factor") == limits_module.limits_inputs()
    assert preparation_inputs("secant") == {"refd_schedule": "secant"} | limits_module.limits_inputs()
    assert preparation_inputs() == preparation_inputs(refd.REFD_SCHEDULE)


def test_limits_inputs_name_the_mass_scaling(monkeypatch):
    """True masses add nothing to a key (the limits cached before stay found); a scaling is named, and
    the loop's e_min / e_max file and ID0 sample keys follow it."""
    from liquefy.calibrate import dem
    assert limits_module.limits_inputs(0.0) == {}
    assert limits_module.limits_inputs(0.5) == {"limits_mass_scaling": 0.5}
    cond = {"sigma3": 1e5, "ID0": 0.8}
    keys = {}
    for q in (0.0, 0.5):
        monkeypatch.setattr(limits_module, "LIMITS_MASS_SCALING", q)
        keys[q] = (dem.limits_path({}, "drained_triaxial", cond, 100, 1, sample_dir="d"),
                   dem.sample_inputs({}, "drained_triaxial", cond, 100, 1, 0.2))
    assert keys[0.0][0] != keys[0.5][0] and keys[0.0][1] != keys[0.5][1]
    assert "limits_mass_scaling" not in keys[0.0][1]["density"]


def test_scaled_masses_make_small_grains_heavier_and_restore():
    """Inside the block every grain below the radius quantile weighs (R_q / R)^2 times more (3D), the
    others as before, and the step grows; on exit the true masses and the step come back."""
    sim = cloud_simulation(radii(), 3, 3, with_friction(MODEL, 0.0))
    isotropic_compression(sim, P, max_steps=3000)  # some contacts, so the step comes from them
    r = sim.particles.radius
    m0, i0, dt0 = sim.particles.mass.copy(), sim.particles.inertia.copy(), sim.dt
    rq = np.quantile(r, 0.5)
    with limits_module.scaled_masses(sim, 0.5):
        f = sim.particles.mass / m0
        small = r < rq
        np.testing.assert_allclose(f[small], (rq / r[small]) ** 2)
        np.testing.assert_allclose(f[~small], 1.0)
        np.testing.assert_allclose(sim.particles.inertia / i0, f)
        assert sim.dt > 1.3 * sim.estimate_timestep() / f.max() ** 0.5
        assert sim.dt > 1.3 * dt0
    np.testing.assert_array_equal(sim.particles.mass, m0)
    np.testing.assert_array_equal(sim.particles.inertia, i0)
    assert sim.dt == pytest.approx(sim.estimate_timestep())
    with pytest.raises(ValueError, match="radius_quantile"):
        with limits_module.scaled_masses(sim, 1.5):
            pass


@pytest.mark.slow
def test_mass_scaling_moves_e_min_only_by_its_scatter():
    """The density scaling is applied to the frictionless compression only: e_max is the same to the
    last bit; e_min moves by less than the scatter of 200 spheres, whose frictionless creep the
    unbalanced-force test can end anywhere within ~0.03 (seed 3: 0.799 with true masses, 0.774 scaled;
    benchmarks/limits_seeds.py gives the statistics at 1000)."""
    r = radii()
    plain = limit_void_ratios(r, 3, P, seed=3, model=MODEL, mass_scaling=0.0)
    scaled = limit_void_ratios(r, 3, P, seed=3, model=MODEL, mass_scaling=0.5)
    assert scaled.e_max == plain.e_max
    assert abs(scaled.e_min - plain.e_min) < 0.04
    assert scaled.extra.get("mass_scaling") == 0.5 and "mass_scaling" not in plain.extra


def test_loop_sample_keys_follow_the_schedule(monkeypatch):
    """The loop's sample key (liquefy.calibrate.dem.sample_inputs) changes with the schedule for an ID0
    sample and stays as before for a compaction-friction sample; e_min / e_max keep their key."""
    from liquefy.calibrate import dem
    cond_id, cond_phi = {"sigma3": 1e5, "ID0": 0.8}, {"sigma3": 1e5, "compaction_friction_deg": 10.0}
    keys = {}
    for schedule in ("factor", "secant"):
        monkeypatch.setattr(refd, "REFD_SCHEDULE", schedule)
        keys[schedule] = [dem.sample_inputs({}, "drained_triaxial", c, 100, 1, 0.2) for c in (cond_id, cond_phi)]
        keys[schedule].append(dem.limits_path({}, "drained_triaxial", cond_id, 100, 1, sample_dir="d"))
    assert keys["factor"][0] != keys["secant"][0] and "refd_schedule" not in keys["factor"][0]["density"]
    assert keys["factor"][1] == keys["secant"][1]
    assert keys["factor"][2] == keys["secant"][2]


def test_compress_to_porosity_reports_unreachable_targets():
    sim = cloud_simulation(radii(), 3, 3, with_friction(MODEL, 0.0))
    with pytest.warns(UserWarning, match="already below"):
        res = compress_to_porosity(sim, P, 0.6)  # looser than a frictionless packing
    assert not res.converged
    with pytest.warns(UserWarning, match="floor"):
        res = compress_to_porosity(sim, P, 0.2)  # denser than any packing of spheres
    assert not res.converged and res.friction_deg == 0.0


def test_void_ratio_limits_algebra(tmp_path):
    lim = VoidRatioLimits(0.6, 0.9, 1e5, 100)
    assert lim.void_ratio(0.8) == pytest.approx(0.66)
    assert lim.relative_density(lim.void_ratio(0.37)) == pytest.approx(0.37)
    assert lim.porosity(1.0) == pytest.approx(0.6 / 1.6)
    assert relative_density(0.75, 0.6, 0.9) == pytest.approx(0.5)
    back = VoidRatioLimits.load(lim.save(tmp_path / "l.json"))
    assert back == lim
    with pytest.raises(ValueError, match="e_max"):
        VoidRatioLimits(0.9, 0.6, 1e5)


def test_save_load_gives_identical_continuation(tmp_path):
    sim = cloud_simulation(radii(150, 5), 3, 5, ContactModel(rolling="rolling", params={"friction_deg": 30.0}))
    res = isotropic_compression(sim, P, tol=0.05, unbalanced_tol=0.05)
    assert res.converged
    # a moving wall and servo memory must survive the round trip too
    sim.walls.set_velocity(5, -1e-3)
    sim.run(50)
    path = io.save_state(sim, tmp_path / "sample.npz")
    twin = io.load_state(path)
    sim.run(700)
    twin.run(700)
    assert np.array_equal(sim.particles.pos, twin.particles.pos)
    assert np.array_equal(sim.particles.angvel, twin.particles.angvel)
    assert np.array_equal(sim.walls.pos, twin.walls.pos)
    assert np.array_equal(sim.hs, twin.hs) and np.array_equal(sim.hr, twin.hr)
    assert sim.nstep == twin.nstep and sim.time == twin.time


@pytest.mark.slow
def test_the_compression_skin_changes_no_result_only_the_rebuilds(monkeypatch):
    """The compression widens the Verlet skin while it runs (compression.COMPRESSION_SKIN) and gives it
    back; a frictionless KFS packing compressed under the thin skin and under the wide one ends
    in the same state bit for bit, with fewer neighbour-list rebuilds under the wide one."""
    r = sample_radii(KFS, 300, 2, scale=10.0, by="mass", dim=3)
    runs = {}
    for ratio in (0.2, compression.COMPRESSION_SKIN):
        monkeypatch.setattr(compression, "COMPRESSION_SKIN", ratio)
        sim = cloud_simulation(r, 3, 2, ContactModel(params={"friction_deg": 0.0}))
        skin = sim.skin
        res = isotropic_compression(sim, 1e5)
        assert res.converged and sim.skin == skin
        runs[ratio] = sim
    thin, wide = runs.values()
    assert thin.nstep == wide.nstep
    for name in ("pos", "vel", "angvel"):
        assert np.array_equal(getattr(thin.particles, name), getattr(wide.particles, name)), name
    assert wide.rebuilds < 0.7 * thin.rebuilds, (wide.rebuilds, thin.rebuilds)
    # giving the skin back asks for no rebuild, so bonding right after the compression takes no extra step
    steps = wide.nstep
    wide.model = ContactModel(cohesion="bond", params={"friction_deg": 0.0, "normal_cohesion": 1e6,
                                                      "shear_cohesion": 1e6})
    assert wide.bond_contacts() > 0 and wide.nstep == steps
    with pytest.raises(ValueError, match="skin"):
        wide.set_skin(-1.0)
