"""The cyclic resistance curve: CSR against the cycles to initial liquefaction, CSR = a N^-b.

CSR = q_amp / (2 p0) for the stress-controlled cyclic biaxial test (q the deviator s_v - s_h, p0
the mean effective stress before cycling). Laboratory resistance curves of clean sands are fitted
by the power law CSR = a N^-b; Idriss & Boulanger (2008, "Soil liquefaction during earthquakes",
EERI MNO-12) take b = 0.34 for clean sand in their magnitude scaling factor.

The fit regresses log10 N on log10 CSR, because CSR is set by the test and N is what scatters
(from seed to seed): log10 N_i = c0 + c1 log10 CSR_i + e_i, e_i ~ Normal(0, s^2); then
b = -1 / c1 and a = 10^(-c0 / c1). A test that did not liquefy within its max_cycles is
**right-censored**: all we know is N > cycles_done. :func:`fit_censored` keeps those tests in the
likelihood through the probability of lying above the censoring point (a Tobit regression,
Tobin 1958): L = prod_liquefied phi((y_i - mu_i)/s)/s * prod_censored (1 - Phi((y_c - mu_i)/s)),
maximised with scipy. :func:`fit_liquefied` fits the liquefied tests only (least squares; it is
biased towards too few cycles at the low amplitudes where tests were censored), for comparison.
Confidence intervals of b come from a bootstrap of the tests within each amplitude (percentile,
95 %).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def csr(q_amp, p0):
    """Cyclic stress ratio q_amp / (2 p0) [-] (q_amp, p0 [Pa])."""
    return np.asarray(q_amp, float) / (2.0 * np.asarray(p0, float))


@dataclass
class PowerFit:
    """CSR = a N^-b. method: "censored" (Tobit maximum likelihood) or "liquefied only" (least
    squares); sigma: scatter of log10 N about the line; n: tests used; n_censored: of them
    right-censored; b_ci: bootstrap 95 % interval of b (NaN when not computed); ok: False with a
    reason in ``note`` when the data cannot give a slope."""

    a: float
    b: float
    sigma: float
    n: int
    n_censored: int
    method: str
    b_ci: tuple = (math.nan, math.nan)
    ok: bool = True
    note: str = ""
    bootstrap: int = 0
    samples: list = field(default_factory=list, repr=False)

    def csr_at(self, n_cycles):
        """CSR of the fitted curve at ``n_cycles`` cycles."""
        return self.a * np.asarray(n_cycles, float) ** (-self.b)


def _arrays(csr_values, n_values, censored):
    x = np.log10(np.asarray(csr_values, float))
    y = np.log10(np.asarray(n_values, float))
    c = np.asarray(censored, bool)
    if not (x.shape == y.shape == c.shape) or x.ndim != 1:
        raise ValueError(f"csr, n and censored must be 1-D of equal length, got {x.shape}, {y.shape}, {c.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("csr and n must be finite and > 0 (n: cycles to liquefaction, or cycles done if censored)")
    return x, y, c


def _identifiable(x, c) -> str:
    levels = np.unique(x[~c])
    if levels.size < 2:
        return f"liquefaction at {levels.size} amplitude(s): a slope needs at least 2"
    return ""


def _ols(x, y):
    A = np.stack([np.ones_like(x), x], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    dof = max(1, x.size - 2)
    return coef, float(np.sqrt(np.sum(r ** 2) / dof)) if x.size > 2 else float(np.std(r) or 0.1)


def _to_power(c0, c1):
    return 10.0 ** (-c0 / c1), -1.0 / c1


#: log sqrt(2 pi), as scipy.stats.norm writes its log density
_LOG_SQRT_2PI = np.log(np.sqrt(2 * np.pi))


def _tobit(x, y, c):
    from scipy import optimize, special

    coef, s = _ols(x[~c], y[~c])
    s = max(s, 0.02)
    xl, yl, xc, yc = x[~c], y[~c], x[c], y[c]

    def nll(theta):
        # the standard normal's log density and log survival function written out as
        # scipy.stats.norm computes them (-z^2/2 - log sqrt(2 pi); log_ndtr(-z)): the same numbers
        # without its per-call argument checks, which were 90 % of a study's resistance fit
        c0, c1, ls = theta
        sd = math.exp(ls)
        zl = (yl - (c0 + c1 * xl)) / sd
        zc = (yc - (c0 + c1 * xc)) / sd
        return -(np.sum((-zl ** 2 / 2.0 - _LOG_SQRT_2PI) - ls) + np.sum(special.log_ndtr(-zc)))

    best = None
    for start in ([coef[0], coef[1], math.log(s)], [coef[0], coef[1], math.log(2 * s)]):
        r = optimize.minimize(nll, start, method="Nelder-Mead",
                              options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 20000, "maxfev": 40000})
        if best is None or r.fun < best.fun:
            best = r
    c0, c1, ls = best.x
    return c0, c1, math.exp(ls)


def _fit(x, y, c, method):
    if method == "censored":
        return _tobit(x, y, c)
    coef, s = _ols(x[~c], y[~c])
    return coef[0], coef[1], s


def _power_fit(csr_values, n_values, censored, method, bootstrap, seed) -> PowerFit:
    x, y, c = _arrays(csr_values, n_values, censored)
    if method == "liquefied only":
        n_used, n_cens = int((~c).sum()), 0
    else:
        n_used, n_cens = int(x.size), int(c.sum())
    why = _identifiable(x, c)
    if why:
        return PowerFit(math.nan, math.nan, math.nan, n_used, n_cens, method, ok=False, note=why)
    c0, c1, s = _fit(x, y, c, method)
    if not c1 < 0:
        return PowerFit(math.nan, math.nan, s, n_used, n_cens, method, ok=False,
                        note=f"N does not fall with CSR (slope d log N / d log CSR = {c1:.3g} >= 0)")
    a, b = _to_power(c0, c1)
    bs = []
    if bootstrap:
        rng = np.random.default_rng(seed)
        groups = [np.flatnonzero(x == lv) for lv in np.unique(x)]
        for _ in range(int(bootstrap)):
            idx = np.concatenate([rng.choice(g, size=g.size, replace=True) for g in groups])
            xb, yb, cb = x[idx], y[idx], c[idx]
            if _identifiable(xb, cb):
                continue
            b0, b1, _ = _fit(xb, yb, cb, method)
            if b1 < 0:
                bs.append(-1.0 / b1)
    ci = (float(np.percentile(bs, 2.5)), float(np.percentile(bs, 97.5))) if len(bs) >= 20 else (math.nan, math.nan)
    return PowerFit(float(a), float(b), float(s), n_used, n_cens, method, ci, bootstrap=len(bs), samples=bs)


def fit_censored(csr_values, n_values, censored, *, bootstrap: int = 300, seed: int = 0) -> PowerFit:
    """CSR = a N^-b by Tobit maximum likelihood (module docstring). csr_values (K,) [-];
    n_values (K,): cycles to liquefaction, or the cycles done for a censored test; censored (K,)
    bool: the test did not liquefy (its N is larger than n_values). bootstrap: resamples for the
    interval of b (0: none)."""
    return _power_fit(csr_values, n_values, censored, "censored", bootstrap, seed)


def fit_liquefied(csr_values, n_values, censored, *, bootstrap: int = 300, seed: int = 0) -> PowerFit:
    """CSR = a N^-b by least squares on the liquefied tests only (the censored ones left out)."""
    return _power_fit(csr_values, n_values, censored, "liquefied only", bootstrap, seed)


def figure(groups: dict, path, title: str = "", max_cycles: float | None = None):
    """CSR against N (log axis) per group: every test (filled: liquefied; open with an arrow:
    did not liquefy within the cycles done, drawn at that count), the geometric mean of the liquefied
    tests at each amplitude with their range, the censored fit (dashed below the lowest amplitude at
    which a test liquefied) and, at the right edge, how many of the tests at each amplitude liquefied.

    groups: {label: {"csr": (K,), "n": (K,), "censored": (K,), "fit": PowerFit}}. Writes a PNG."""
    from liquefy.plots import save_figure  # first: it selects the Agg backend

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 5.6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    nmin, nmax = math.inf, 0.0
    ng = len(groups)
    for i, (label, g) in enumerate(groups.items()):
        col = colours[i % len(colours)]
        x, n, cen = np.asarray(g["csr"], float), np.asarray(g["n"], float), np.asarray(g["censored"], bool)
        nmin, nmax = min(nmin, n.min()), max(nmax, n.max())
        shift = 1.0 + 0.12 * i          # groups' censored markers side by side (they share cycles_done)
        ax.scatter(n[~cen], x[~cen], s=14, color=col, alpha=0.55, lw=0)
        if cen.any():
            ax.scatter(n[cen] * shift, x[cen], s=30, facecolors="none", edgecolors=col, marker="o", lw=1.0)
            for nc, xc in zip(n[cen] * shift, x[cen]):
                ax.annotate("", xy=(nc * 1.5, xc), xytext=(nc, xc),
                            arrowprops={"arrowstyle": "->", "color": col, "lw": 0.9})
        for lv in np.unique(x):
            sel = (x == lv) & ~cen
            k, m = int(sel.sum()), int((x == lv).sum())
            if k:
                gm = 10 ** np.mean(np.log10(n[sel]))
                ax.errorbar([gm], [lv], xerr=[[gm - n[sel].min()], [n[sel].max() - gm]], fmt="s", color=col,
                            ms=6, capsize=3, lw=1.2)
            # k of m liquefied: one column per group at the right edge
            ax.text(0.90 + 0.05 * i - 0.05 * (ng - 1), lv, f"{k}/{m}", transform=ax.get_yaxis_transform(),
                    fontsize=7, color=col, va="center")
        fit = g.get("fit")
        lab = label
        if fit is not None and fit.ok:
            # the fitted curve: solid over the amplitudes where tests liquefied, dashed down to the lowest tested
            n_of = lambda c: (c / fit.a) ** (-1.0 / fit.b)  # noqa: E731
            lo_liq = x[~cen].min()
            nn = np.geomspace(n_of(x.max()), n_of(lo_liq), 50)
            ax.plot(nn, fit.csr_at(nn), color=col, lw=1.5)
            if x.min() < lo_liq:
                nn = np.geomspace(n_of(lo_liq), n_of(x.min()), 20)
                ax.plot(nn, fit.csr_at(nn), "--", color=col, lw=1.0)
            ci = "" if not np.isfinite(fit.b_ci[0]) else f" [{fit.b_ci[0]:.2f}, {fit.b_ci[1]:.2f}]"
            lab = f"{label}: CSR = {fit.a:.3f} N^-{fit.b:.3f}{ci}"
        ax.plot([], [], "s-", color=col, label=lab)
    if max_cycles:
        ax.axvline(max_cycles, color="0.5", ls=":", lw=1, label=f"max_cycles = {max_cycles:g}")
    ax.set_xscale("log")
    ax.set_xlim(max(0.1, nmin / 2), nmax * 12)
    ax.set_xlabel("cycles to initial liquefaction N (p <= 0.05 p0) [-]")
    ax.set_ylabel("CSR = q_amp / (2 p0) [-]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=1,
              title="dots: liquefied (squares: geometric mean, bar: range); open ->: not liquefied within the "
                    "cycles run; k/m: liquefied of run", title_fontsize=6.5)
    return save_figure(fig, path, title, dpi=130)


def write(study, rows: list[dict], out) -> tuple[str, dict, object]:
    """The resistance curves of a cyclic study with a varied ``[loading] q_amp``: one curve per
    combination of the other varied parameters (e.g. the compaction friction, i.e. the density).
    Writes ``resistance.png`` and ``resistance.md`` into ``out``; returns (markdown, summary, png)."""
    from pathlib import Path

    out = Path(out)
    others = [p for p in study.parameters if p.name != "loading.q_amp"]
    groups: dict = {}
    for r in rows:
        key = tuple(r[p.name] for p in others)
        groups.setdefault(key, []).append(r)
    lines = ["| group | e0 (mean +/- sd) | runs | liquefied | a | b, censored fit [95 %] | sigma log10 N "
             "| b, liquefied only [95 %] | note |", "|---|---|---|---|---|---|---|---|---|"]
    fig_groups, summary = {}, []
    for key in sorted(groups):
        g = groups[key]
        label = ", ".join(f"{p.key} = {v:g}" for p, v in zip(others, key)) or "all"
        x = np.array([r["CSR"] for r in g], float)
        cen = np.array([r["liquefied"] == 0.0 for r in g])
        n = np.where(cen, [r["cycles_done"] for r in g], [r["N_liq"] for r in g]).astype(float)
        e0 = np.array([r["e0"] for r in g], float)
        fc = fit_censored(x, n, cen)
        fl = fit_liquefied(x, n, cen)
        flow = sum(1 for r in g if r.get("stopped_because") == "gamma_limit" and r["liquefied"] == 0.0)

        def b_cell(f):
            if not f.ok:
                return "-"
            ci = f" [{f.b_ci[0]:.3f}, {f.b_ci[1]:.3f}]" if math.isfinite(f.b_ci[0]) else ""
            return f"**{f.b:.3f}**{ci}" if f.method == "censored" else f"{f.b:.3f}{ci}"

        note = "; ".join(m for m in (fc.note, f"{flow} stopped at gamma_limit before p <= 0.05 p0 (censored)"
                                     if flow else "") if m)
        lines.append(f"| {label} | {np.nanmean(e0):.4f} +/- {np.nanstd(e0, ddof=1) if e0.size > 1 else 0:.4f} | "
                     f"{len(g)} | {int((~cen).sum())} | {fc.a:.3f} | {b_cell(fc)} | {fc.sigma:.3f} | {b_cell(fl)} | "
                     f"{note} |")
        fig_groups[f"{label} (e0 {np.nanmean(e0):.3f})"] = {"csr": x, "n": n, "censored": cen, "fit": fc}
        summary.append({"group": label, "runs": len(g), "liquefied": int((~cen).sum()), "e0_mean": float(np.nanmean(e0)),
                        "a": fc.a, "b": fc.b, "b_ci": list(fc.b_ci), "sigma_log10N": fc.sigma,
                        "b_liquefied_only": fl.b, "b_liquefied_only_ci": list(fl.b_ci), "note": note})
    max_cycles = study.base.get("loading", {}).get("max_cycles")
    png = figure(fig_groups, out / "resistance.png", title=study.title, max_cycles=max_cycles)
    md = ("CSR = q_amp / (2 p0); CSR = a N^-b fitted per group with log10 N regressed on log10 CSR. The censored "
          "fit (Tobit maximum likelihood) keeps the tests that did not liquefy within max_cycles as N > cycles done; "
          "'liquefied only' leaves them out. Intervals: bootstrap of the tests within each amplitude.\n\n"
          + "\n".join(lines) + "\n")
    (out / "resistance.md").write_text(md)
    return md, {"groups": summary}, png
