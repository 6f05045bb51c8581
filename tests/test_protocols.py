"""The protocol driver and registry: kinds, config sections from one dataclass, errors that name
key, value and range, a 2D drained biaxial test, Ctrl-C, plug-in kinds, no import cycle."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from liquefy import ContactModel, config, io, protocols
from liquefy.cyclic import CyclicBiaxial, CyclicSample, cyclic_biaxial
from liquefy.driver import Outcome, Protocol, run_protocol
from liquefy.gsd import KFS, sample_radii
from liquefy.history import read_history
from liquefy.options import EngineSection, describe
from liquefy.compression import IsotropicCompression, cloud_simulation, isotropic_compression, with_friction
from liquefy.limits import LimitVoidRatios, limit_void_ratio_curve
from liquefy.sample import make_sample

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("cyclic_biaxial", "drained_triaxial", "triaxial", "drained_biaxial", "isotropic_compression",
         "limit_void_ratios")

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def disc_sample(tmp_path_factory):
    """300 discs compacted frictionless (dense) at 100 kPa, with the friction-30 test law."""
    import numba
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    sim = cloud_simulation(sample_radii(KFS, 300, 2, dim=2), 2, 2, with_friction(ContactModel(), 0.0))
    assert isotropic_compression(sim, 1e5).converged
    sim.model = ContactModel(params={"friction_deg": 30.0})
    assert isotropic_compression(sim, 1e5).converged
    path = tmp_path_factory.mktemp("discs") / "dense.npz"
    io.save_state(sim, path)
    numba.set_num_threads(old)
    return path


@pytest.fixture(scope="module")
def cyclic_sample(tmp_path_factory):
    path = tmp_path_factory.mktemp("cyc") / "sample.npz"
    make_sample(2, 100, 30e3, seed=3, model=ContactModel(params={"friction_deg": 30.0}),
                compaction_friction_deg=10.0, cache=path)
    return path


# ------------------------------------------------------------------------------------------ registry
def test_every_kind_is_registered_and_aliases_resolve():
    assert set(KINDS) <= set(protocols.kinds())
    assert protocols.get("triaxial") is protocols.get("drained_triaxial")
    assert protocols.get("cyclic_biaxial").config_class is CyclicBiaxial
    assert protocols.get("drained_biaxial").dims == (2,) and protocols.get("drained_triaxial").dims == (3,)
    assert protocols.get("drained_biaxial").config_class is protocols.get("drained_triaxial").config_class
    for kind in KINDS:
        spec = protocols.get(kind)
        assert callable(spec.run_config) and callable(spec.run_sample)
        assert spec.features and spec.sections["loading"] is spec.config_class
    with pytest.raises(ValueError, match=r"'torsion'.*known kinds.*cyclic_biaxial"):
        protocols.get("torsion")


@pytest.mark.parametrize("kind", KINDS)
def test_sections_round_trip(kind):
    for name, cls in protocols.get(kind).sections.items():
        default = cls()
        assert cls.from_section(default.to_section()) == default
        assert [r["key"] for r in describe(cls)] == cls.keys()
        # change every numeric key within its range: the table round-trips too
        changed = {}
        for row in describe(cls):
            v = row["default"]
            if isinstance(v, float) and row["range"] and v > 0 and not row["range"].startswith("[0, 1]"):
                changed[row["key"]] = v * 0.5
        obj = cls.from_section(changed)
        assert cls.from_section(obj.to_section()) == obj


def test_config_errors_name_key_value_and_range():
    with pytest.raises(ValueError, match=r"\[loading\] q_amp = -1(\.0)? is outside the allowed range \(0(\.0)?, inf\)"):
        CyclicBiaxial.from_section({"q_amp": -1.0})
    # the Python function checks with the same dataclass, so the message is the same
    with pytest.raises(ValueError, match=r"\[loading\] q_amp = -1(\.0)? is outside the allowed range"):
        cyclic_biaxial(None, q_amp=-1.0, outdir=None)
    with pytest.raises(ValueError, match=r"\[loading\] mode = 'torsion' must be one of \['stress', 'strain'\]"):
        CyclicBiaxial(mode="torsion")
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['q_ampl'\] in \[loading\]; did you mean 'q_amp'\? allowed: .*'q_amp'"):
        CyclicBiaxial.from_section({"q_ampl": 1.0})
    with pytest.raises(ValueError, match=r"\[sample\] n = 1.5 must be an integer"):
        CyclicSample.from_section({"n": 1.5})
    with pytest.raises(ValueError, match=r"\[engine\] damping = 1(\.0)? is outside the allowed range \[0(\.0)?, 1(\.0)?\)"):
        EngineSection(damping=1.0)
    tx = protocols.get("triaxial").config_class
    with pytest.raises(ValueError, match=r"\[loading\] max_strain = 0.95 is outside the allowed range \(0(\.0)?, 0.9\]"):
        tx.from_section({"max_strain": 0.95})
    with pytest.raises(ValueError, match=r"\[loading\] pressures = -1(\.0)? is outside"):
        LimitVoidRatios(pressures=[1e5, -1.0])
    # a whole config: unknown sections and keys, by kind
    with pytest.raises(ValueError, match=r"unknown config section \[compare\]"):
        config.check({"test": {"kind": "drained_biaxial"}, "compare": {"lab": "TMD17"}})
    with pytest.raises(ValueError, match=r"max_strian"):
        config.check({"test": {"kind": "triaxial"}, "loading": {"max_strian": 0.1}})
    with pytest.raises(ValueError, match=r"\[loading\] sigma3 = 0(\.0)? is outside"):
        protocols.get("triaxial").parse({"test": {"kind": "triaxial"}, "loading": {"sigma3": 0.0}})


def test_existing_configs_parse():
    """Every config of experiments/ parses; one that names a KFS lab test to compare with is refused,
    naming the data, where the KFS data folder is absent (it is checked before any work)."""
    import tomllib

    from src3d import kfs
    try:
        kfs.data_dir()
        have_data = True
    except FileNotFoundError:
        have_data = False
    for path in sorted((ROOT / "experiments").rglob("*.toml")):
        cfg = tomllib.loads(path.read_text())
        if "test" not in cfg:
            continue  # script configs (fig4, limit_void_ratios study, MEASUREMENTS/MODEL files) are read elsewhere
        spec = protocols.get(cfg["test"]["kind"])
        if (cfg.get("compare") or {}).get("lab") and not have_data:
            with pytest.raises(ValueError, match="KFS data folder not found"):
                spec.parse(cfg)
            continue
        sec = spec.parse(cfg)
        assert sec["loading"] == spec.config_class.from_section(cfg.get("loading"))


# ------------------------------------------------------------------------------------------ tests
@pytest.mark.slow
def test_drained_biaxial_on_discs_peaks(disc_sample, tmp_path):
    spec = protocols.get("drained_biaxial")
    sim = io.load_state(disc_sample)
    res = spec.run_on_sample(sim, {"sigma3": 1e5, "max_strain": 0.06}, outdir=tmp_path / "bx")
    h = res.history
    assert res.stopped_because == "max_strain"
    assert h["eps_a"][-1] == pytest.approx(0.06, abs=1e-6)
    err = np.abs(h["s_lat1"] / 1e5 - 1.0)  # the servo holds sigma3 (it lags a little at I = 1e-3)
    assert err.max() < 0.05 and err.mean() < 0.03
    assert np.allclose(h["p"], 0.5 * (h["s_a"] + h["s_lat1"]))  # 2D: p = (s1 + s2)/2
    q = h["q"]
    ipk = int(np.argmax(q))
    # a dense frictional disc packing: an early peak of q/sigma3 ~ 2 (mobilised friction
    # asin(q/(q + 2 sigma3)) ~ 30 deg here), then softening and dilation
    assert 0.5e5 < q[ipk] < 3e5, q[ipk]
    assert 0.002 < h["eps_a"][ipk] < 0.05
    assert q[-1] < q[ipk]
    assert h["eps_v"][-1] < 0.0  # dilation
    assert np.all(h["I"] <= 1e-3 * 1.0001)
    meta = json.loads((tmp_path / "bx" / "meta.json").read_text())
    assert meta["kind"] == "drained_biaxial" and meta["stopped_because"] == "max_strain" and meta["dim"] == 2
    assert np.allclose(read_history(tmp_path / "bx" / "history.csv")["q"], q)
    assert (tmp_path / "bx" / "final_state.npz").exists()


def test_run_on_sample_history_is_arrays_and_repeatable(cyclic_sample):
    spec = protocols.get("cyclic_biaxial")
    h1 = spec.history(io.load_state(cyclic_sample), max_cycles=0.5, post_cycles=0.0)
    h2 = spec.history(io.load_state(cyclic_sample), CyclicBiaxial(max_cycles=0.5, post_cycles=0.0))
    assert set(h1) == set(spec.features)
    assert all(isinstance(v, np.ndarray) for v in h1.values())
    assert 0.5 <= h1["cycle"][-1] < 0.6
    for k in h1:
        assert np.array_equal(h1[k], h2[k]), k


def test_ctrl_c_stops_cleanly_and_meta_says_why(cyclic_sample, tmp_path):
    sim = io.load_state(cyclic_sample)
    blocks = []

    def interrupt_after_five(sim_, outcome):
        blocks.append(sim_.nstep)
        if len(blocks) == 5:
            raise KeyboardInterrupt

    res = cyclic_biaxial(sim, max_cycles=5, outdir=tmp_path, progress=False, on_block=interrupt_after_five)
    assert res.stopped_because == "interrupted" and len(blocks) == 5
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["stopped_because"] == "interrupted" and meta["steps"] == res.steps - io.load_state(cyclic_sample).nstep
    h = read_history(tmp_path / "history.csv")
    assert h["step"][-1] == sim.nstep  # the end row is recorded
    assert len(list((tmp_path / "snapshots").glob("*.npz"))) >= 2  # start and end
    # the walls are left as they are and the sample can go on
    sim.run(10)


def test_history_of_an_interrupted_test_raises(cyclic_sample):
    """A Ctrl-C'd test's partial history must not pass for a finished one where results are cached
    (liquefy.calibrate.dem.run_test and study runs call spec.history / raise_if_interrupted)."""
    import dataclasses

    def interrupt_at_once(sim_, outcome):
        raise KeyboardInterrupt

    spec = protocols.get("cyclic_biaxial")
    hooked = dataclasses.replace(spec, run_sample=lambda sim, loading, outdir=None, progress=False: cyclic_biaxial(
        sim, loading, outdir=outdir, progress=progress, on_block=interrupt_at_once))
    with pytest.raises(KeyboardInterrupt, match="partial result is not kept"):
        hooked.history(io.load_state(cyclic_sample), max_cycles=0.5, post_cycles=0.0)
    # the same test left alone returns its history
    assert spec.history(io.load_state(cyclic_sample), max_cycles=0.5, post_cycles=0.0)["cycle"][-1] >= 0.5


def test_interrupt_raise_and_errors_are_recorded(disc_sample, tmp_path):
    def stop(sim_, oc):
        raise KeyboardInterrupt

    sim = io.load_state(disc_sample)
    from liquefy.compression import IsotropicCompressionTest
    with pytest.raises(KeyboardInterrupt):
        run_protocol(sim, IsotropicCompressionTest(IsotropicCompression(target=2e5)), tmp_path / "c",
                     interrupt="raise", on_block=stop)
    assert json.loads((tmp_path / "c" / "meta.json").read_text())["stopped_because"] == "interrupted"

    def crash(sim_, oc):
        raise RuntimeError("simulated crash")

    from src3d.triaxial import drained_triaxial
    with pytest.raises(RuntimeError, match="simulated crash"):
        drained_triaxial(io.load_state(disc_sample), 1e5, outdir=tmp_path / "t", on_block=crash, progress=False)
    meta = json.loads((tmp_path / "t" / "meta.json").read_text())
    assert meta["stopped_because"] == "error: RuntimeError: simulated crash"
    assert read_history(tmp_path / "t" / "history.csv")["eps_a"].size == 2  # start and first block


class _Toy(Protocol):
    """Counts blocks of 5 steps of a free cloud and stops after three."""

    kind = "toy"
    columns = ("step", "k")

    def begin(self, sim):
        self.k = 0
        return Outcome(rows=[{"step": sim.nstep, "k": 0}], meta={"toy": True})

    def next_block(self, sim):
        return 5

    def after_block(self, sim, n):
        self.k += 1
        return Outcome(rows=[{"step": sim.nstep, "k": self.k}], stop="three" if self.k == 3 else None)


def test_driver_in_memory_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sim = cloud_simulation(sample_radii(KFS, 20, 1, dim=2), 2, 1)
    rec = run_protocol(sim, _Toy())
    assert rec.stopped_because == "three" and rec.outdir is None and rec.steps == 15
    assert list(rec.history["k"]) == [0, 1, 2, 3] and list(rec.history["step"]) == [0, 5, 10, 15]
    assert rec.meta["toy"] and rec.meta["kind"] == "toy"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_compression_and_limit_kinds_from_toml(tmp_path):
    sample = {"dim": 2, "n": 40, "seed": 5}
    res = config.run({"test": {"kind": "isotropic_compression"}, "sample": {**sample, "friction_deg": 10.0},
                      "loading": {"target": 2e4}}, tmp_path / "iso")
    assert res.converged and res.p == pytest.approx(2e4, rel=0.02)
    h = read_history(tmp_path / "iso" / "history.csv")
    assert h["step"][-1] == res.steps and h["p"][-1] == pytest.approx(res.p)
    assert io.load_state(tmp_path / "iso" / "final_state.npz").nstep == res.steps
    lims = config.run({"test": {"kind": "limit_void_ratios"}, "sample": sample,
                       "loading": {"pressures": [2e4], "friction_max_deg": 40.0}}, tmp_path / "lim")
    # the same study as the Python function on the same cloud
    ref = limit_void_ratio_curve(sample_radii(KFS, 40, 5, dim=2), 2, [2e4], seed=5, friction_max_deg=40.0)
    assert lims[0].e_min == ref[0].e_min and lims[0].e_max == ref[0].e_max
    assert json.loads((tmp_path / "lim" / "limits.json").read_text())[0]["e_min"] == ref[0].e_min
    assert read_history(tmp_path / "lim" / "history.csv")["e"].tolist() == [ref[0].e_min, ref[0].e_max]


def test_a_plugin_registers_through_an_entry_point(tmp_path, monkeypatch):
    (tmp_path / "toy_plugin.py").write_text(textwrap.dedent("""
        from liquefy.cyclic import CyclicBiaxial
        from liquefy.protocols import ProtocolSpec, register
        register(ProtocolSpec(kind="toy_kind", config_class=CyclicBiaxial, run_config=lambda cfg, out, sec: "ran",
                              run_sample=lambda sim, c, outdir=None, progress=False: None, features=("q",)))
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(protocols, "_entry_points", lambda: {"toy_kind": "toy_plugin"})
    try:
        assert protocols.get("toy_kind").run({}, tmp_path) == "ran"
        assert "toy_kind" in protocols.kinds()
    finally:
        protocols._REGISTRY.pop("toy_kind", None)


@pytest.mark.slow
def test_no_import_cycle_and_engine_imports_no_protocol_package():
    code = ("import sys, liquefy, liquefy.config, liquefy.cli, liquefy.protocols, liquefy.cyclic, liquefy.compression, liquefy.limits, "
            "liquefy.sample, liquefy.driver; assert 'src3d' not in sys.modules, 'src3d imported'; "
            "from liquefy import protocols; assert protocols.get('triaxial').kind == 'drained_triaxial'")
    for c in (code, "import src3d.triaxial", "import src3d.kfs; import liquefy.config"):
        r = subprocess.run([sys.executable, "-c", c], cwd=ROOT, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
