"""A liquefaction resistance curve as a measurement (kind ``cyclic_resistance``): CSR against N.

A laboratory's cyclic resistance curve is a set of stress-controlled cyclic tests on one sand at
one density and confining stress, each reported as its cyclic stress ratio CSR = q_amp / (2 p0)
and the number of cycles N to initial liquefaction (here: p <= liquefaction_ratio x p0, the
constant-volume test's r_u criterion, :mod:`liquefy.cyclic`). As a MEASUREMENTS.toml test it has
the columns ``CSR`` and ``N`` and the conditions of the cyclic tests (p0 and the density), and
``liquefy compare`` scores the DEM's curve against it:

* the DEM runs the constant-volume cyclic biaxial test (:mod:`liquefy.cyclic`, stress cycles) at
  each measured CSR, q_amp = 2 CSR p0, on the same prepared sample of each seed (every CSR starts
  from a copy of the consolidated sample, as every lab test starts from its own specimen of the
  same preparation);
* the features are log10 N at each measured CSR (``log10_N@CSR=0.15``), N censored at the cycles run
  when the model does not liquefy within ``max_cycles`` (MODEL.toml [loading]): such a point
  counts as N = max_cycles, a lower bound, and the report says when it happens (the fit of a
  censored curve is :func:`liquefy.study.resistance.fit_censored`, used by ``liquefy study``);
* the figure of the loop is N against CSR, measured and per seed.

``liquefy run`` with ``[test] kind = "cyclic_resistance"`` runs the same sequence on one sample
(``[loading] csr = [...]`` and the keys of the cyclic test) and writes ``resistance.csv`` and
``resistance.png``; the DEM's curve over many seeds with the censored power-law fit is a study
(``liquefy study experiments/cyclic_resistance.toml``).
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from .adapters import ConditionError, LoopAdapter, pick
from .cyclic import CyclicAdapter, CyclicBiaxial, CyclicSample, cyclic_biaxial, sample_of_config
from .features import cycles_to_liquefaction
from .options import EngineSection, option
from .protocols import ProtocolSpec, register

COLUMNS = ("CSR", "N", "liquefied", "cycles_done")


@dataclass
class CyclicResistance(CyclicBiaxial):
    """The ``[loading]`` section of a resistance curve: the cyclic stress ratios, and the keys of the
    cyclic test each runs with (mode, q_amp and gamma_amp are set by the CSR: stress cycles at
    q_amp = 2 CSR p0)."""

    section: ClassVar[str] = "loading"
    csr: list = option(factory=lambda: [0.12, 0.16, 0.2, 0.25], low=0.0, high=1.0, low_open=True, high_open=True,
                       doc="cyclic stress ratios q_amp / (2 p0), one test each")

    def __post_init__(self):
        super().__post_init__()
        xs = [float(x) for x in self.csr]
        if not xs or len(set(xs)) != len(xs):
            raise ValueError(f"[loading] csr = {xs} must be a non-empty list of distinct ratios")
        self.csr = sorted(xs)


@dataclass
class ResistanceResult:
    """The DEM's answer at each CSR: history {"CSR", "N" (cycles to initial liquefaction, the
    cycles run where it did not liquefy), "liquefied" (1/0), "cycles_done"}: (K,) arrays;
    stopped_because: "done" or the first test's reason for stopping early ("interrupted")."""

    history: dict = field(default_factory=dict)
    stopped_because: str = "done"


def resistance_curve(sim, loading: CyclicResistance, *, progress: bool = False) -> ResistanceResult:
    """Stress-controlled cyclic tests on copies of the consolidated 2D sample ``sim``, one per
    cyclic stress ratio of ``loading.csr`` (q_amp = 2 CSR p0, p0 the sample's mean stress) with the
    other keys of the cyclic test (max_cycles, liquefaction_ratio, ...)."""
    from . import io, measure

    p0 = measure.mean_stress(sim)
    rows = {k: [] for k in COLUMNS}
    with tempfile.TemporaryDirectory(prefix="liquefy-csr-") as tmp:
        start = io.save_state(sim, Path(tmp) / "start.npz")
        for x in loading.csr:
            s = io.load_state(start)
            s.model, s.damping, s.dt = sim.model, sim.damping, sim.dt
            one = CyclicBiaxial(**{k: getattr(loading, k) for k in CyclicBiaxial.keys()})
            res = cyclic_biaxial(s, one.replace(mode="stress", q_amp=2.0 * float(x) * p0), outdir=None,
                                 progress=progress)
            if res.stopped_because == "interrupted":
                return ResistanceResult({k: np.asarray(v, float) for k, v in rows.items()}, "interrupted")
            h = res.history
            n = cycles_to_liquefaction(h["cycle"], h["p"], ratio=loading.liquefaction_ratio, p0=p0)
            liq = n is not None and math.isfinite(n)
            rows["CSR"].append(float(x))
            rows["N"].append(float(n) if liq else float(res.cycles_done))
            rows["liquefied"].append(1.0 if liq else 0.0)
            rows["cycles_done"].append(float(res.cycles_done))
    return ResistanceResult({k: np.asarray(v, float) for k, v in rows.items()})


class ResistanceAdapter(LoopAdapter):
    """The calibration loop's view of a measured resistance curve (module docstring)."""

    dim = 2
    stress_key = "p0"
    columns = ("CSR", "N")
    x_column, x_label, x_scale, x_limit_key = "CSR", "CSR={}", 1.0, None
    record_column = None   # one row per test
    min_rows = 1           # each row is a test of its own: one is a comparison
    curve_columns = ("log10_N",)
    axes = (("N", "CSR", "cycles to initial liquefaction N", "CSR = q_amp / (2 p0)", 1.0, 1.0),)
    loading_keys = CyclicAdapter.loading_keys

    def check(self, conditions, curve):
        self.stress_of(conditions)
        csr, n = np.asarray(curve["CSR"], float), np.asarray(curve["N"], float)
        if np.any(csr <= 0) or np.any(csr >= 1):
            raise ConditionError("columns.CSR", f"CSR = q_amp / (2 p0) must lie in (0, 1), got {csr.min():g} to "
                                                f"{csr.max():g}: is it in per cent?")
        if np.any(n <= 0):
            raise ConditionError("columns.N", f"N must be a positive number of cycles, got {n.min():g}")
        if len(np.unique(csr)) != len(csr):
            raise ConditionError("columns.CSR", "each CSR appears once (give the mean N of repeated tests, or "
                                                "separate tests)")
        return conditions

    def loading(self, model_loading, curve, grids):
        return {**pick(model_loading, self.loading_keys), "csr": [float(x) for x in np.sort(curve["CSR"])]}

    def run(self, spec, sim, conditions, loading, stress, seed):
        h = spec.history(sim, loading)
        return {k: h[k].tolist() for k in COLUMNS}

    def nrmse_axes(self):
        return ()   # a few points, one per test: the comparison is log10 N at each CSR, not a curve

    def grids(self, curves, x_max=None, conditions=None):
        return {"log10_N": np.sort(np.asarray(curves["CSR"], float))}

    def curve_values(self, conditions, curves, column):
        return np.log10(np.asarray(curves["N"], float))


def plot_resistance(history: dict, path, title: str | None = None, lab: dict | None = None) -> Path:
    """CSR against N (log scale) of a resistance curve: liquefied tests filled, censored ones (no
    liquefaction within max_cycles: N is a lower bound) open with an arrow; ``lab``: a measured
    curve {"CSR", "N"} drawn with crosses."""
    from .plots import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    liq = np.asarray(history["liquefied"], bool)
    n, x = np.asarray(history["N"], float), np.asarray(history["CSR"], float)
    ax.semilogx(n[liq], x[liq], "o", color="C0", label="DEM: initial liquefaction")
    ax.semilogx(n[~liq], x[~liq], "o", mfc="none", color="C0", label="DEM: not liquefied (N > cycles run)")
    for ni, xi in zip(n[~liq], x[~liq]):
        ax.annotate("", xy=(ni * 1.6, xi), xytext=(ni, xi), arrowprops={"arrowstyle": "->", "color": "C0"})
    if lab is not None:
        ax.semilogx(np.asarray(lab["N"], float), np.asarray(lab["CSR"], float), "x", color="k", label="lab")
    ax.set_xlabel("cycles to initial liquefaction N (log)")
    ax.set_ylabel("CSR = q_amp / (2 p0) [-]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return save_figure(fig, path, title, dpi=120)


def run_resistance_config(cfg: dict, outdir, sec: dict) -> ResistanceResult:
    """Run the resistance curve a TOML config describes: the sample of the cyclic test
    (:func:`liquefy.cyclic.sample_of_config`), one cyclic test per CSR on copies of it,
    ``OUTDIR/resistance.csv`` (written as each test ends) and ``OUTDIR/resistance.png``."""
    import csv

    outdir = Path(outdir)
    sim, info = sample_of_config(sec, outdir)
    ld = sec["loading"]
    print(f"stress cycles at CSR = {', '.join(f'{x:g}' for x in ld.csr)}, at most {ld.max_cycles:g} cycles each ...",
          flush=True)
    res = resistance_curve(sim, ld, progress=True)
    with open(outdir / "resistance.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(zip(*(res.history[k] for k in COLUMNS)))
    png = plot_resistance(res.history, outdir / "resistance.png",
                          title=sec["test"].title or f"cyclic resistance, e0 = {info.e0:.3f}")
    for x, n, liq in zip(res.history["CSR"], res.history["N"], res.history["liquefied"]):
        print(f"  CSR {x:.3g}: " + (f"N = {n:.2f}" if liq else f"not liquefied within {n:.2f} cycles"))
    print(f"resistance curve: {outdir / 'resistance.csv'}, plot {png}")
    return res


def _run_sample(sim, loading: CyclicResistance, outdir=None, progress: bool = False) -> ResistanceResult:
    return resistance_curve(sim, loading, progress=progress)


SPEC = register(ProtocolSpec(
    kind="cyclic_resistance", config_class=CyclicResistance, run_config=run_resistance_config,
    run_sample=_run_sample, features=COLUMNS, dims=(2,),
    sections={"sample": CyclicSample, "engine": EngineSection, "loading": CyclicResistance},
    adapter=ResistanceAdapter(),
    description="cyclic resistance curve: constant-volume stress cycles at each CSR on one sample, N to liquefaction"))
