"""Plots of a cyclic biaxial run (the report's Fig. 6 panels) from its history."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def cyclic_figure(hist: dict, path, title: str = "", p0: float | None = None,
                  liquefaction_cycle: float | None = None) -> Path:
    """Three panels: q - p stress path, gamma - q loops, p/p0 against cycles (kPa, %).

    hist: history columns (p, q, gamma, cycle) in Pa and [-]. Writes a PNG to ``path``.
    """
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
    return save_figure(fig, path, title, dpi=120)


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
