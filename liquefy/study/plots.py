"""Figures of a study: every feature against every parameter with the seed scatter, and the curves
of the one-at-a-time runs overlaid on the measurement."""
from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

#: display unit and factor of a feature (SI in features.csv)
UNITS = {
    "e0": ("-", 1.0), "E50": ("MPa", 1e-6), "q_peak": ("kPa", 1e-3), "phi_peak_deg": ("deg", 1.0),
    "eps_a_peak": ("%", 100.0), "dilatancy_max": ("-", 1.0), "eps_v_max": ("%", 100.0),
    "phi_end_deg": ("deg", 1.0), "N_liq": ("cycles", 1.0), "liquefied": ("0/1", 1.0),
    "cycles_done": ("cycles", 1.0), "ru_max": ("-", 1.0), "strain_amplitude_after": ("%", 100.0),
    "e": ("-", 1.0), "porosity": ("-", 1.0), "Z": ("-", 1.0), "p": ("kPa", 1e-3), "converged": ("0/1", 1.0),
}


def unit_of(feature: str) -> tuple[str, float]:
    return UNITS.get(feature, ("-", 1.0))


def _log_axis(param) -> bool:
    return param.scale == "log"


def features_figure(study, rows: list[dict], features: list[str], path, reference: dict | None = None,
                    reference_label: str = "") -> Path:
    """A grid of panels, one row per feature and one column per parameter: each run as a dot (the
    seed scatter), and for oat designs the seed mean of each value joined by a line (only the runs
    that vary that parameter, and the base point, enter its column). A cyclic sample that did not
    liquefy is drawn in the N_liq panels as an open triangle at its cycles done (N is larger).
    reference: {feature: value (SI)} of a measurement, drawn as a dashed line (``reference_label``)."""
    import liquefy.plots  # noqa: F401  first: it selects the Agg backend

    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    params = study.parameters
    nr, nc = len(features), len(params)
    fig, axes = plt.subplots(nr, nc, figsize=(3.1 * nc + 0.6, 2.15 * nr + 0.6), squeeze=False)
    seeds = list(study.seeds)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    lab_drawn = False
    for j, p in enumerate(params):
        sel = [r for r in rows if study.design != "oat" or r["varied"] in (p.name, "base")]
        x = np.array([r[p.name] for r in sel], float)
        for i, f in enumerate(features):
            ax = axes[i, j]
            label, fac = unit_of(f)
            y = np.array([r.get(f, math.nan) for r in sel], float) * fac
            cen = np.zeros(len(sel), bool)
            if f == "N_liq":
                cen = np.array([r.get("liquefied", 1.0) == 0.0 for r in sel])
                y = np.where(cen, np.array([r.get("cycles_done", math.nan) for r in sel], float), y)
            for k, s in enumerate(seeds):
                m = np.array([r["seed"] == s for r in sel])
                col = colours[k % len(colours)]
                ax.scatter(x[m & ~cen], y[m & ~cen], s=12, color=col, alpha=0.7, lw=0,
                           label=f"seed {s}" if i == 0 and j == 0 else None)
                if (m & cen).any():
                    ax.scatter(x[m & cen], y[m & cen], s=22, marker="^", facecolors="none", edgecolors=col,
                               label="not liquefied (N >)" if i == 0 and j == 0 and k == 0 else None)
            if study.design == "oat":
                xs = np.unique(x)
                mean = [np.nanmean(y[(x == v) & ~cen]) if ((x == v) & ~cen & np.isfinite(y)).any() else math.nan
                        for v in xs]
                ax.plot(xs, mean, "-", color="k", lw=1.1, label="seed mean" if i == 0 and j == 0 else None)
                ax.axvline(p.base, color="0.6", ls=":", lw=0.9)
            if reference and f in reference:
                ax.axhline(reference[f] * fac, color="k", ls="--", lw=1.0,
                           label=None if lab_drawn else f"lab {reference_label}")
                if not lab_drawn:
                    ax.legend(fontsize=6)
                lab_drawn = True
            if _log_axis(p):
                ax.set_xscale("log")
            if study.design in ("oat", "grid"):
                # ticks at the values run, labelled plainly (log axes would crowd their minor labels)
                ticks = sorted(set(p.value_list()) | {p.base}) if study.design == "oat" else list(p.value_list())
                ax.xaxis.set_minor_formatter(NullFormatter())
                ax.set_xticks(ticks)
                ax.set_xticklabels([f"{t:g}" for t in ticks], rotation=30 if len(ticks) > 3 else 0)
            if i == nr - 1:
                ax.set_xlabel(p.name)
            if j == 0:
                ax.set_ylabel(f"{f} [{label}]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=6)
    title = (f"{study.title}: features against parameters ({study.design}, {len(seeds)} seed(s)"
             + ("; dotted: base value)" if study.design == "oat" else ")"))
    fig.suptitle(textwrap.fill(title, int(12 * (3.1 * nc + 0.6))))
    # room for the title above a tall grid (save_figure's plain tight layout lets it overlap the first row)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.45 / fig.get_figheight()))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _curve_panels(kind):
    """(x column, y column, x label, y label, x factor, y factor) of the two curve panels of a kind."""
    if kind in ("drained_triaxial", "drained_biaxial"):
        return [("eps_a", "q", "axial strain eps_a [%]", "q [kPa]", 100.0, 1e-3),
                ("eps_a", "eps_v", "axial strain eps_a [%]", "eps_v [%] (contraction > 0)", 100.0, 100.0)]
    if kind == "cyclic_biaxial":
        return [("cycle", "p", "cycle [-]", "p = (s_v + s_h)/2 [kPa]", 1.0, 1e-3),
                ("p", "q", "p [kPa]", "q = s_v - s_h [kPa]", 1e-3, 1e-3)]
    return []


def curves_figure(study, rows: list[dict], curves: dict, path, measurement=None) -> Path | None:
    """One row per parameter of an oat design: the curves of the base run and of every value of
    that parameter (a colour per value, every seed drawn), and the measurement (dashed black)
    when the base config names one. curves: {run_id: {column: list}}; measurement: a curve with
    eps_a, q, eps_v (SI) or None. Returns None for kinds without curves."""
    panels = _curve_panels(study.kind)
    if not panels or study.design != "oat" or not study.parameters:
        return None
    from liquefy.plots import save_figure

    import matplotlib.pyplot as plt

    params = study.parameters
    fig, axes = plt.subplots(len(params), len(panels), figsize=(5.4 * len(panels), 3.3 * len(params)),
                             squeeze=False)
    cmap = plt.get_cmap("viridis")
    for i, p in enumerate(params):
        sel = [r for r in rows if r["varied"] in (p.name, "base") and r["run_id"] in curves]
        values = sorted({r[p.name] for r in sel})
        for r in sel:
            v = r[p.name]
            k = values.index(v)
            col = "k" if v == p.base else cmap(k / max(1, len(values) - 1) * 0.9)
            c = curves[r["run_id"]]
            for j, (xc, yc, *_rest, fx, fy) in enumerate(panels):
                if xc not in c or yc not in c:
                    continue
                first = r["seed"] == study.seeds[0]
                axes[i, j].plot(np.asarray(c[xc]) * fx, np.asarray(c[yc]) * fy, color=col,
                                lw=1.4 if v == p.base else 1.0, alpha=0.85,
                                label=f"{p.name} = {v:g}{' (base)' if v == p.base else ''}" if first else None)
        if measurement is not None:
            for j, (xc, yc, *_rest, fx, fy) in enumerate(panels):
                xm = getattr(measurement, xc, None)
                ym = getattr(measurement, yc, None)
                if xm is not None and ym is not None:
                    axes[i, j].plot(np.asarray(xm) * fx, np.asarray(ym) * fy, "--", color="k", lw=1.3,
                                    label=f"lab {measurement.name}")
        for j, (xc, yc, xl, yl, *_f) in enumerate(panels):
            ax = axes[i, j]
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
            if yc == "eps_v":
                ax.invert_yaxis()
        axes[i, 0].legend(fontsize=7, title=p.name, title_fontsize=7)
    return save_figure(fig, path, f"{study.title}: one parameter at a time "
                                  f"({len(study.seeds)} seed(s) per value)", dpi=90)
