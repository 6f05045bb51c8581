"""Figures of the tests from their histories: the cyclic biaxial test (the report's Fig. 6 panels,
:func:`cyclic_figure`), an isotropic compression (:func:`compression_figure`) and the limit void
ratios (:func:`limits_figure`). The drained test's figure is :func:`src3d.triaxial.plot_triaxial`
(the engine imports no protocol package). Every result object of a test has ``.plot(path)``."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

#: most major ticks on an axis of a test figure: a 4.7-inch panel holds 6 labels such as "-0.015" apart
MAX_TICKS = 6


def cyclic_figure(hist: dict, path, title: str = "", p0: float | None = None,
                  liquefaction_cycle: float | None = None) -> Path:
    """Three panels: q - p stress path, gamma - q loops, p/p0 against cycles (kPa, %).

    hist: history columns (p, q, gamma, cycle) in Pa and [-]. Writes a PNG to ``path``.
    """
    fig = cyclic_panels(hist, p0, liquefaction_cycle)
    return save_figure(fig, path, title, dpi=120)


def cyclic_panels(hist: dict, p0: float | None = None, liquefaction_cycle: float | None = None):
    """The open matplotlib figure of :func:`cyclic_figure` (not laid out, not saved)."""
    p = np.asarray(hist["p"]) / 1e3
    q = np.asarray(hist["q"]) / 1e3
    g = np.asarray(hist["gamma"]) * 100
    c = np.asarray(hist["cycle"])
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    ax[0].plot(p, q, lw=0.8)
    ax[0].set_xlabel("p = (s_v + s_h)/2 [kPa]")
    ax[0].set_ylabel("q = s_v - s_h [kPa]")
    ax[0].set_title("stress path")
    ax[0].set_xlim(left=0)
    ax[1].plot(g, q, lw=0.8)
    ax[1].set_xlabel("shear strain gamma = eps_v - eps_h [%]")
    ax[1].set_ylabel("q [kPa]")
    ax[1].set_title("stress-strain loops")
    p_ref = (p0 / 1e3) if p0 else p[0]
    ax[2].plot(c, p / p_ref, lw=0.8, label="p/p0")
    ax[2].set_xlabel("cycles")
    ax[2].set_ylabel("p / p0 = 1 - u/p0")
    ax[2].set_ylim(bottom=0)
    if liquefaction_cycle is not None:
        for a in (ax[2],):
            a.axvline(liquefaction_cycle, color="r", ls="--", lw=0.8, label=f"initial liquefaction, N = {liquefaction_cycle:.2f}")
        ax[2].legend(loc="upper right", fontsize=8)
    for a in ax:
        a.grid(alpha=0.3)
        # matplotlib's default locator puts 7 labels of "-0.010" width on the strain axis of a shakedown,
        # which touch: fewer ticks keep the labels apart at any range
        a.xaxis.set_major_locator(MaxNLocator(nbins=MAX_TICKS, steps=[1, 2, 2.5, 5, 10]))
        a.yaxis.set_major_locator(MaxNLocator(nbins=MAX_TICKS, steps=[1, 2, 2.5, 5, 10]))
    return fig


def save_figure(fig, path, title: str | None = None, dpi: int = 120) -> Path:
    """Give ``fig`` its title, lay it out, write it as a PNG to ``path`` (folders made) and close it."""
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def compression_figure(hist: dict, path, title: str = "") -> Path:
    """Two panels of an isotropic compression: mean stress p [kPa] against time steps, and void
    ratio e against p (log axis). hist: history columns step, p [Pa], e [-]. Writes a PNG."""
    step = np.asarray(hist["step"], float)
    p = np.asarray(hist["p"], float) / 1e3
    e = np.asarray(hist["e"], float)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(step, p, lw=0.9)
    ax[0].set_xlabel("time step")
    ax[0].set_ylabel("p = mean wall stress [kPa]")
    ax[0].set_title("pressure")
    ok = p > 0
    ax[1].plot(p[ok], e[ok], lw=0.9)
    ax[1].set_xscale("log")
    ax[1].set_xlabel("p [kPa]")
    ax[1].set_ylabel("void ratio e")
    ax[1].set_title("compression curve")
    for a in ax:
        a.grid(alpha=0.3)
    return save_figure(fig, path, title, dpi=120)


def limits_figure(limits, path, title: str = "") -> Path:
    """e_min and e_max against the confining pressure [kPa] (log axis) from a list of
    :class:`liquefy.void_ratio.VoidRatioLimits`. Writes a PNG."""
    p = np.array([lim.pressure for lim in limits], float) / 1e3
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(p, [lim.e_max for lim in limits], "o-", label=f"e_max (friction {limits[0].friction_max_deg:g} deg)")
    ax.plot(p, [lim.e_min for lim in limits], "s-", label=f"e_min (friction {limits[0].friction_min_deg:g} deg)")
    ax.set_xscale("log")
    ax.set_xlabel("confining pressure p [kPa]")
    ax.set_ylabel("void ratio e")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path, title, dpi=120)
