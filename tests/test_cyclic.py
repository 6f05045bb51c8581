"""Constant-volume cyclic biaxial test (2D): area, reversals, liquefaction, output as it runs."""
import json

import numpy as np
import pytest

from liquefy import config, measure
from liquefy.cyclic import cyclic_biaxial
from liquefy.history import read_history
from liquefy.laws import ContactModel
from liquefy.sample import make_sample

P0 = 30e3
LAW = ContactModel(params={"friction_deg": 30.0})
#: what made the two cached samples (a cache is reused only for the inputs that made it)
LOOSE = {"seed": 1, "compaction_friction_deg": 30.0, "model": LAW}


@pytest.fixture(scope="module")
def loose_sample(tmp_path_factory):
    """The report's 100 discs, compacted with 30 deg friction (loose)."""
    path = tmp_path_factory.mktemp("sample") / "sample.npz"
    make_sample(2, 100, P0, cache=path, **LOOSE)
    return path


def test_stress_cycles_liquefy_with_constant_area(loose_sample, tmp_path):
    sim = make_sample(2, 100, P0, cache=loose_sample, **LOOSE)
    q_amp = 10e3
    res = cyclic_biaxial(sim, mode="stress", q_amp=q_amp, max_cycles=10, post_cycles=0, outdir=tmp_path,
                         inertial_number=1e-4, progress=False)
    h = res.history
    area0 = h["area"][0]
    assert np.max(np.abs(h["area"] / area0 - 1)) < 1e-6
    assert res.liquefied, f"no liquefaction in {res.cycles_done:.1f} cycles (p min {h['p'].min():.0f} Pa)"
    # this loose sample collapses in the first quarter cycle, before q reaches q_amp: q never
    # overshoots the amplitude (the reversals are checked on the dense sample below)
    assert np.abs(h["q"]).max() <= 1.05 * q_amp
    assert h["p"][0] == pytest.approx(P0, rel=0.01)
    assert np.min(h["p"]) <= 0.05 * P0
    assert h["ru"].max() >= 0.95
    # the history on disk holds the same rows, and snapshots were written for fabric/
    disk = read_history(tmp_path / "history.csv")
    assert len(disk["p"]) == len(h["p"])
    assert len(list((tmp_path / "snapshots").glob("snap_*.npz"))) >= 2  # start and liquefaction


@pytest.fixture(scope="module")
def dense_sample(tmp_path_factory):
    """Seed 3 compacted without friction: the state that defines e_min of its cloud."""
    path = tmp_path_factory.mktemp("sample") / "dense.npz"
    make_sample(2, 100, P0, cache=path, **DENSE)
    return path


#: the densest state of seed 3's cloud; a cached sample is asked for with the inputs that made it
DENSE = {"seed": 3, "compaction_friction_deg": 0.0, "model": LAW}


def test_densest_sample_shakes_down_under_stress_cycles(dense_sample, tmp_path):
    """A dense 100-disc packing (frictionless compaction, the e_min state of its cloud) responds
    elastically to q_amp = 10 kPa: p stays at p0 and the shear strain amplitude stays small, cycle after
    cycle. The test before asserted 0.6 <= ID <= 1.0 for seed 3 compacted at 1 deg, which hinged on one
    chaotic draw (ID 0.84 on CI, 1.44 here; 0.61-1.45 over eight seeds): this state needs no ID window,
    only that it is at the dense end of the cloud's range (far denser than at 60 deg)."""
    model = ContactModel(params={"friction_deg": 30.0})
    e_loose = make_sample(2, 100, P0, seed=3, model=model, compaction_friction_deg=60.0).prepared.e0
    sim = make_sample(2, 100, P0, cache=dense_sample, **DENSE)
    assert sim.prepared.e0 == measure.void_ratio(sim) and sim.prepared.loaded_from_cache
    assert sim.prepared.e0 < e_loose - 0.01, (sim.prepared.e0, e_loose)
    res = cyclic_biaxial(sim, mode="stress", q_amp=10e3, max_cycles=8, post_cycles=0, outdir=tmp_path,
                         progress=False)
    h = res.history
    assert not res.liquefied and res.stopped_because == "max_cycles" and res.cycles_done >= 8.0
    assert np.all(np.abs(h["p"] / P0 - 1.0) < 0.1)
    assert np.abs(h["gamma"]).max() < 5e-4
    # the reversal is checked once per block (max_block steps): on this stiffest state of the cloud q
    # overshoots q_amp by up to ~9 % before the walls turn (10.9 kPa measured)
    assert np.abs(h["q"]).max() == pytest.approx(10e3, rel=0.12)


def test_find_limits_reports_the_id_of_the_same_cloud(tmp_path):
    """[sample] find_limits: e_min / e_max of the sample's own cloud (0 / 60 deg) are found, cached beside
    the sample and used for its ID; e_min / e_max given as well is refused."""
    from liquefy.config import run as run_cyclic_config   # the whole config, parsed once
    cfg = {"test": {"kind": "cyclic_biaxial"},
           "sample": {"n": 40, "seed": 2, "p0": P0, "compaction_friction_deg": 20.0, "find_limits": True},
           "model": {"params": {"friction_deg": 30.0}}, "loading": {"max_cycles": 0.25, "post_cycles": 0.0}}
    res = run_cyclic_config(cfg, tmp_path)
    meta = json.loads((tmp_path / "meta.json").read_text())
    lim, e0 = meta["sample"]["limits"], meta["sample"]["e0"]
    assert len(list(tmp_path.glob("limits_*.json"))) == 1
    # the limits of this cloud (the same radii and seed), as limit_void_ratio_curve finds them
    from liquefy.gsd import KFS, sample_radii
    from liquefy.compression import compaction_model
    from liquefy.limits import limit_void_ratio_curve
    model = ContactModel(params={"friction_deg": 30.0})
    ref = limit_void_ratio_curve(sample_radii(KFS, 40, 2, dim=2), 2, [P0], seed=2, model=compaction_model(model, 0.0))[0]
    assert lim["e_min"] == pytest.approx(ref.e_min, rel=1e-12) and lim["e_max"] == pytest.approx(ref.e_max, rel=1e-12)
    assert lim["e_min"] < lim["e_max"]
    assert meta["sample"]["ID"] == pytest.approx((lim["e_max"] - e0) / (lim["e_max"] - lim["e_min"]))
    assert res.cycles_done > 0
    cfg["sample"].update(e_min=0.2, e_max=0.3)
    with pytest.raises(ValueError, match="find_limits"):
        run_cyclic_config(cfg, tmp_path / "both")


def test_figure_tick_labels_do_not_overlap(tmp_path):
    """Every panel of the cyclic figure keeps its tick labels at least one em apart (closer, "-0.015" and
    "-0.010" read as one number: matplotlib's default locator left 10 px at 10 pt on a shakedown's strain
    axis), at a shakedown's tiny strain range and at a liquefied run's large one."""
    from liquefy.plots import cyclic_panels
    t = np.linspace(0.0, 40.0, 4000)
    for g_amp, p_end in ((1.6e-4, 1.0), (0.02, 0.0)):
        hist = {"cycle": t, "q": 1e4 * np.sin(2 * np.pi * t), "gamma": g_amp * np.sin(2 * np.pi * t) * (1 + t / 40),
                "p": P0 * (1.0 - (1.0 - p_end) * t / 40.0)}
        fig = cyclic_panels(hist, P0, 4.0)
        fig.set_size_inches(14, 4.2)
        fig.tight_layout()
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            for axis in (ax.xaxis, ax.yaxis):
                boxes = [lab.get_window_extent(renderer) for lab in axis.get_ticklabels()
                         if lab.get_visible() and lab.get_text()]
                assert len(boxes) >= 3
                em = axis.get_ticklabels()[0].get_fontsize() * fig.dpi / 72.0  # px
                for a, b in zip(boxes, boxes[1:]):
                    gap = (b.x0 - a.x1) if axis is ax.xaxis else (b.y0 - a.y1)
                    assert gap >= em, f"tick labels {gap:.1f} px apart (< {em:.1f}) on {ax.get_xlabel()}"
        import matplotlib.pyplot as plt
        plt.close(fig)


def test_strain_cycles_reverse_at_gamma_amp(dense_sample, tmp_path):
    # the dense sample: the loose one liquefies within the first quarter cycle, before any reversal
    sim = make_sample(2, 100, P0, cache=dense_sample, **DENSE)
    g = 5e-4
    res = cyclic_biaxial(sim, mode="strain", gamma_amp=g, max_cycles=2, post_cycles=0, outdir=tmp_path,
                         inertial_number=1e-4, progress=False)
    h = res.history
    assert h["gamma"].max() == pytest.approx(g, rel=0.05)
    assert h["gamma"].min() == pytest.approx(-g, rel=0.05)
    assert np.max(np.abs(h["area"] / h["area"][0] - 1)) < 1e-6
    if res.liquefied:  # post_cycles = 0: the run stops at initial liquefaction
        assert res.stopped_because == "post_cycles" and h["p"][-1] <= 0.05 * P0
        assert h["q"][-1] == pytest.approx(0.0, abs=0.05 * P0)  # strain cycles: q shrinks with p
    else:
        assert res.cycles_done == pytest.approx(2.0, abs=0.05)


def test_progress_bar_is_shown(loose_sample, tmp_path, capsys):
    """progress=True shows the tqdm bar (a local variable once shadowed the argument and hid it)."""
    sim = make_sample(2, 100, P0, cache=loose_sample, **LOOSE)
    cyclic_biaxial(sim, mode="stress", max_cycles=0.3, post_cycles=0, outdir=tmp_path, progress=True)
    err = capsys.readouterr().err
    assert "/0.3 cycles" in err and "p=" in err, err
    cyclic_biaxial(sim, mode="stress", max_cycles=0.3, post_cycles=0, outdir=tmp_path / "quiet", progress=False)
    assert "cycles" not in capsys.readouterr().err


def test_bad_input_is_named(loose_sample, tmp_path):
    sim = make_sample(2, 100, P0, cache=loose_sample, **LOOSE)
    with pytest.raises(ValueError, match="q_amp"):
        cyclic_biaxial(sim, q_amp=-1.0, outdir=tmp_path, progress=False)
    with pytest.raises(ValueError, match="mode"):
        cyclic_biaxial(sim, mode="torsion", outdir=tmp_path, progress=False)


def test_config_rejects_unknown_keys():
    with pytest.raises(ValueError, match=r"q_ampl"):
        config.check({"test": {"kind": "cyclic_biaxial"}, "loading": {"q_ampl": 1.0}})
    with pytest.raises(ValueError, match=r"\[sampel\]"):
        config.check({"test": {"kind": "cyclic_biaxial"}, "sampel": {}})


def test_the_loops_p_ratio_is_the_envelope_and_a_run_that_liquefied_and_stopped_scores_every_cycle():
    """The loop compares the decay of p/p0 as its envelope (the lowest p/p0 so far): monotone, so the
    dilatancy swing inside a cycle does not make it phase-dependent; a model run that liquefied and
    stopped before the data's last cycle still gives every grid point (at liquefaction), while a run that
    stopped without liquefying leaves the points past its end out."""
    from liquefy.cyclic import CyclicAdapter
    a = CyclicAdapter()
    c = np.linspace(0.0, 4.0, 401)
    swing = 1.0 + 0.2 * np.sin(4 * np.pi * c)                      # dilatancy: p rises and falls each half cycle
    p = 30e3 * np.clip(1.0 - c / 3.0, 0.0, 1.0) * swing
    zeros = np.zeros_like(c)
    grid = {"p_ratio": np.linspace(0.0, 15.0, 9)[1:]}              # the data ran 15 cycles
    f = a.features("t", {"p0": 30e3}, {"cycle": c, "p": p, "q": zeros, "shear_strain": zeros}, grid)
    env = [f[k] for k in sorted((k for k in f if "p_ratio" in k), key=lambda k: float(k.split("=")[1]))]
    assert len(env) == 8 and all(b <= a_ + 1e-15 for a_, b in zip(env, env[1:])), env
    assert env[0] == pytest.approx(np.min(p[c <= 1.875]) / 30e3, rel=1e-2) and max(env[1:]) <= 0.05
    assert "t/ru_max" not in f            # reported, not compared again: it is the envelope's last point
    stable = 30e3 * (1.0 - 0.02 * c) * swing                       # 4 cycles run, no liquefaction
    g = a.features("t", {"p0": 30e3}, {"cycle": c, "p": stable, "q": zeros, "shear_strain": zeros}, grid)
    assert [k for k in g if "p_ratio" in k] == ["t/p_ratio@N=1.88", "t/p_ratio@N=3.75"]


def test_a_cyclic_run_says_whether_it_liquefied_and_the_loop_counts_packings_that_disagree():
    """The kind's outcome (liquefies or not) comes from the same rule as the features; the loop's
    ``mixed_outcomes`` names a test whose packings disagree on it, and a gate's pass is then "these data
    cannot decide" (a two-cluster spread the normal likelihood cannot represent), a failure stays one."""
    from types import SimpleNamespace

    from liquefy.calibrate.likelihood import verdict_of, with_outcomes
    from liquefy.adapters import OUTCOME
    from liquefy.calibrate.loop import mixed_outcomes
    from liquefy.cyclic import CyclicAdapter
    a = CyclicAdapter()
    c = np.linspace(0.0, 4.0, 401)
    zeros = np.zeros_like(c)
    falls = {"cycle": c, "p": 30e3 * np.clip(1.0 - c / 3.0, 0.0, 1.0), "q": zeros, "shear_strain": zeros}
    holds = {"cycle": c, "p": 30e3 * (1.0 - 0.02 * c), "q": zeros, "shear_strain": zeros}
    assert a.outcome_name == "liquefies"
    assert a.outcome(a.scalar_features({"p0": 30e3}, falls)) and not a.outcome(a.scalar_features({"p0": 30e3}, holds))
    # a model run's features carry it (the loop's), a measurement's never do: it is not compared
    assert a.features("q25", {"p0": 30e3}, falls, outcome=True)[f"q25/{OUTCOME}"] == 1.0
    assert not any(k.endswith(OUTCOME) for k in a.features("q25", {"p0": 30e3}, falls))
    tests = [SimpleNamespace(name="q25", kind="cyclic_biaxial", role="calibration"),
             SimpleNamespace(name="q20", kind="cyclic_biaxial", role="calibration"),
             SimpleNamespace(name="q16", kind="cyclic_biaxial", role="validation")]
    loop = SimpleNamespace(measurements=SimpleNamespace(
        tests=tests, by_role=lambda role: [t for t in tests if t.role == role]))
    seeds = [{f"q25/{OUTCOME}": x, f"q20/{OUTCOME}": 1.0} for x in (1.0, 0.0, 0.0, 1.0)]
    assert mixed_outcomes(loop)(seeds) == ["liquefies on 2 of 4 packings in q25"]
    # the gates judge the calibration tests: a validation test's split counts only when asked for
    split_val = [{**f, f"q16/{OUTCOME}": x} for f, x in zip(seeds, (0.0, 1.0, 1.0, 1.0))]
    assert mixed_outcomes(loop)(split_val) == ["liquefies on 2 of 4 packings in q25"]
    assert mixed_outcomes(loop, None)(split_val)[-1] == "liquefies on 3 of 4 packings in q16"
    assert mixed_outcomes(loop)([{f"q25/{OUTCOME}": 0.0, f"q20/{OUTCOME}": 1.0}] * 4) == []
    passed = {"adequate": True, "p_value": 0.98, "note": "p = 0.98", "verdict": "adequate"}
    said = verdict_of(with_outcomes(passed, mixed_outcomes(loop)(seeds)))
    assert said.startswith("these data cannot decide: the model's packings disagree in kind (liquefies on 2 of 4 "
                           "packings in q25)"), said
    assert verdict_of(with_outcomes(passed, [])) == "adequate"
    assert verdict_of(with_outcomes({**passed, "adequate": False, "verdict": "inadequate"}, ["x"])) == "inadequate"
