"""What the loop writes: summary.json, report.md, a terminal table and PNG figures.

Residual keys are flat, 'test/feature' or 'test/column@i' (see `liquefy.calibrate.noise`); an error "z"
is (model - measured) / sigma, in units of the noise. Values are SI as computed; the report
prints them as they are (the caller converts to kPa for plots of stresses, as the labels say).
The "why" sentences are built only from computed numbers (signatures, explained share, cosine,
delta BIC); there is no text that depends on which effect it is.
"""
from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from liquefy.plots import plt, save_figure

from .likelihood import verdict_of
from .noise import resample

__all__ = [
    "CAVEAT", "jsonable", "write_summary", "error_rows", "why", "markdown_table", "terminal_table",
    "write_report", "plot_overlay", "plot_where_it_fails", "plot_signatures", "plot_error_history",
]

CAVEAT = ("The model's noise is the scatter over the seeds (packings) of one preparation protocol. A sample "
          "prepared another way (another code's cloud, another lab's specimen) can shift features at equal "
          "density; a shift that no candidate explains beyond that noise is not evidence for the candidate "
          "that comes closest.")


def jsonable(obj):
    """numpy scalars/arrays, tuples, Paths and non-finite floats -> plain JSON values (NaN -> None)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_summary(out_dir, summary: Mapping) -> Path:
    """Write ``out_dir/summary.json`` (indented, plain JSON)."""
    p = Path(out_dir) / "summary.json"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(jsonable(summary), indent=2) + "\n", encoding="utf-8")
    return p


def error_rows(measured: Mapping[str, float], model: Mapping[str, float],
               sigma: Mapping[str, float]) -> list[dict]:
    """One row per key: {test, feature, measured, model, error (model - measured), sigma, z}."""
    rows = []
    for k, y in measured.items():
        test, feat = k.split("/", 1) if "/" in k else ("", k)
        e = model[k] - y
        rows.append({"test": test, "feature": feat, "measured": y, "model": model[k], "error": e,
                     "sigma": sigma[k], "z": e / sigma[k]})
    return rows


def _group(key: str) -> str:
    return key.split("/", 1)[-1].split("@", 1)[0]


def why(entry: Mapping, n_features: int = 3) -> str:
    """The sentence of one ranking entry, from its numbers, e.g. 'rolling: raises phi_peak,
    dil_max; lowers e50; explains 90 % of the residual; cos = 0.95; delta BIC = -41 (very strong)'.

    Directions: the signature summed per feature over the tests (noise units), the features it
    fixes first. explained = 1 - error after / error before (achieved if re-fitted, else predicted).
    """
    sig = entry.get("signature", {})
    by = defaultdict(float)
    for k, g in sig.items():
        by[_group(k)] += g
    fixed_groups = {_group(k) for k in entry.get("fixes", [])}
    order = sorted(by, key=lambda f: (f not in fixed_groups, -abs(by[f])))[:n_features]
    up = [f for f in order if by[f] > 0]
    down = [f for f in order if by[f] < 0]
    parts = []
    if up:
        parts.append("raises " + ", ".join(up))
    if down:
        parts.append("lowers " + ", ".join(down))
    how = "re-fitted" if entry.get("confirmed") else "predicted"
    ex = entry.get("explained", 0.0)
    parts.append(f"explains {100 * ex:.0f} % of the residual ({how})" if ex > 0
                 else f"does not reduce the residual ({how}: error {100 * -ex:.0f} % higher)")
    parts.append(f"cos = {entry.get('cos', 0.0):.2f}")
    if entry.get("delta_bic") is not None:
        parts.append(f"delta BIC = {entry['delta_bic']:.1f} ({entry.get('evidence', '?')})")
    if entry.get("fixes"):
        parts.append("fixes " + ", ".join(entry["fixes"][:4]) + (" ..." if len(entry["fixes"]) > 4 else ""))
    if entry.get("cannot_fix"):
        parts.append("cannot fix " + ", ".join(entry["cannot_fix"][:4])
                     + (" ..." if len(entry["cannot_fix"]) > 4 else ""))
    return f"{entry['effect']}: " + "; ".join(parts)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(map(str, v)) or "-"
    return str(v)


def markdown_table(rows: Sequence[Mapping], columns: Sequence[str]) -> str:
    """A GitHub-markdown table of the given columns."""
    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(out)


def terminal_table(rows: Sequence[Mapping], columns: Sequence[str]) -> str:
    """A fixed-width text table (what the commands print at the end)."""
    cells = [[_fmt(r.get(c)) for c in columns] for r in rows]
    w = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    line = "  ".join(c.ljust(w[i]) for i, c in enumerate(columns))
    out = [line, "  ".join("-" * x for x in w)]
    out += ["  ".join(row[i].rjust(w[i]) if i else row[i].ljust(w[i]) for i in range(len(columns)))
            for row in cells]
    return "\n".join(out)


RANK_COLUMNS = ("effect", "predicted_error", "achieved_error", "delta_bic", "evidence", "p_holm", "cos", "explained")


def write_report(out_dir, *, title: str, rows: Sequence[Mapping] | None = None,
                 adequacy: Mapping | None = None, diagnosis: Mapping | None = None,
                 versions: Sequence[Mapping] | None = None, validation_rows: Sequence[Mapping] | None = None,
                 parameters: Mapping[str, Mapping] | None = None, figures: Sequence[str] = (),
                 notes: Sequence[str] = ()) -> Path:
    """Write ``out_dir/report.md``.

    rows : `error_rows` of the calibration tests; validation_rows : those of the validation tests
    (prediction errors). adequacy : `liquefy.calibrate.noise.adequacy` dict. diagnosis : the dict of
    `liquefy.calibrate.diagnose.diagnose`. versions : calibrate's versions ({"added", "error_total",
    "validation_error", "iterations", "dem_runs"}). parameters : label -> `liquefy.calibrate.fit.parameter_intervals`
    of that fit (how well the data pin each fitted parameter). figures : PNG file names in out_dir.
    """
    md = [f"# {title}", ""]
    if rows:
        total = sum(r["z"] ** 2 for r in rows)
        md += ["## Errors per test and feature", "",
               f"error_total = sum of squared errors in noise units = {total:.4g} over {len(rows)} residuals.", "",
               markdown_table(rows, ("test", "feature", "measured", "model", "error", "sigma", "z")), ""]
    if validation_rows:
        md += ["## Prediction errors on the validation tests (never fitted)", "",
               markdown_table(validation_rows, ("test", "feature", "measured", "model", "error", "sigma", "z")), ""]
    if adequacy:
        said = verdict_of(adequacy)
        md += ["## Adequacy", "", f"{said[:1].upper() + said[1:]}. The gate: {adequacy['note']}.", ""]
    if diagnosis:
        md += ["## Which effect is missing", "",
               f"**{diagnosis.get('verdict') or 'missing: ' + diagnosis['missing']}** (error_total of the fitted "
               f"model {diagnosis['error_total']:.4g}).",
               "", markdown_table(diagnosis["ranking"], RANK_COLUMNS), ""]
        md += [f"- {why(e)}" for e in diagnosis["ranking"]] + [""]
        for it in diagnosis.get("identifiability", []):
            md += [f"- identifiability: {it['message']}"]
        for n in diagnosis.get("notes", []):
            md += [f"- {n}"]
        md += [""]
    if versions:
        md += ["## Model versions", "", markdown_table(
            versions, ("added", "error_total", "validation_error", "iterations", "dem_runs")), ""]
    for label, iv in (parameters or {}).items():
        prm = [{"parameter": k, **v} for k, v in iv["parameters"].items()]
        if not prm:
            continue
        md += [f"## Fitted parameters: {label}", "",
               f"{100 * iv['level']:.0f} % intervals from the Jacobian at the fit ({iv.get('jacobian', 'differences')}; "
               "linearised, the covariance of the synthetic likelihood where known; "
               + (f"Student's t quantile {iv['quantile']:.3g} for {iv['dof']:.3g} degrees of freedom"
                  if math.isfinite(iv["dof"]) else f"normal quantile {iv['quantile']:.3g}")
               + f"; widened by the misfit factor {iv['scale_factor']:.3g}); share: of the calibration range. They "
               "hold under the noise model (the seed scatter): see the caveat.", "",
               markdown_table(prm, ("parameter", "value", "low", "high", "share", "pinned", "at_bound")), ""]
        md += [f"- {n}" for n in iv["notes"]] + ([""] if iv["notes"] else [])
    for f in figures:
        md += [f"![{Path(f).stem}]({f})", ""]
    md += ["## Caveat", "", CAVEAT, ""] + [f"- {n}" for n in notes]
    p = Path(out_dir) / "report.md"
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(md).rstrip() + "\n", encoding="utf-8")
    return p


# --- figures -----------------------------------------------------------------------------------
def plot_overlay(path, measured: tuple, seed_curves: Sequence[tuple], *, xlabel: str, ylabel: str,
                 title: str = "", n_grid: int = 200) -> Path:
    """Measured curve, the model's mean over seeds and its seed band (min to max).

    measured : (x, y) arrays (N,); seed_curves : one (x, y) per seed. The model curves are
    resampled (np.interp) onto n_grid points of the range all seeds cover.
    """
    xs = [np.asarray(x, dtype=float) for x, _ in seed_curves]
    lo, hi = max(x.min() for x in xs), min(x.max() for x in xs)
    grid = np.linspace(lo, hi, n_grid)
    ys = np.array([resample(x, y, grid)[1] for x, y in seed_curves])
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.fill_between(grid, ys.min(axis=0), ys.max(axis=0), color="C0", alpha=0.25,
                    label=f"model, {len(seed_curves)} seeds (min-max)")
    ax.plot(grid, ys.mean(axis=0), color="C0", label="model mean")
    ax.plot(*measured, color="k", lw=1.2, label="measured")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path, title)


def plot_where_it_fails(path, rows: Sequence[Mapping], conditions: Mapping[str, Mapping[str, float]],
                        condition: str = "sigma3", *, scale: float = 1.0, xlabel: str | None = None,
                        title: str = "") -> Path:
    """Each feature's error z (noise units) against a test condition (e.g. sigma3), one line per
    feature; the band |z| <= 2 is the noise. rows : `error_rows`; conditions : test -> dict."""
    by = defaultdict(list)
    for r in rows:
        if "@" in r["feature"]:
            continue   # curve points: their NRMSE is in the table, not a trend over conditions
        c = conditions.get(r["test"], {}).get(condition)
        if c is not None:
            by[r["feature"]].append((float(c) * scale, r["z"]))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.axhspan(-2, 2, color="0.85", label="|z| <= 2 (noise)")
    for i, (f, pts) in enumerate(sorted(by.items())):
        pts.sort()
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color=f"C{i % 10}", label=f)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel(xlabel or condition)
    ax.set_ylabel("error z = (model - measured) / noise")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save_figure(fig, path, title)


MAX_SIGNATURE_BARS = 40  #: residual keys above which `plot_signatures` shows one bar per feature


def plot_signatures(path, residual: Mapping[str, float], ranking: Sequence[Mapping], *,
                    n_candidates: int = 4, title: str = "") -> Path:
    """Bars per residual key: what the model must change (-r0, noise units) beside each
    candidate's signature g_k (the change it makes when switched on). With more than
    ``MAX_SIGNATURE_BARS`` keys (many tests) the bars are per feature (q_peak, the q curve points,
    ...), each the mean over the tests of its keys, so the figure stays readable."""
    keys = list(residual)
    ents = [e for e in ranking if e.get("signature")][:n_candidates]
    grouped = len(keys) > MAX_SIGNATURE_BARS
    curve_groups = set()
    if grouped:
        groups = defaultdict(list)
        for k in keys:
            groups[_group(k)].append(k)
            if "@" in k:
                curve_groups.add(_group(k))

        def mean_of(values: Mapping[str, float]) -> dict:
            return {g: float(np.mean([values.get(k, 0.0) for k in ks])) for g, ks in groups.items()}
        residual = mean_of(residual)
        ents = [{**e, "signature": mean_of(e["signature"])} for e in ents]
        keys = list(groups)
    n = 1 + len(ents)
    w = 0.8 / n
    x = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(keys)), 4.4))
    ax.bar(x - 0.4 + w / 2, [-residual[k] for k in keys], w, color="k", label="needed: -residual")
    for i, e in enumerate(ents, start=1):
        ax.bar(x - 0.4 + w / 2 + i * w, [e["signature"].get(k, 0.0) for k in keys], w, color=f"C{i - 1}",
               label=f"{e['effect']} (cos = {e.get('cos', 0.0):.2f})")
    ax.axhline(0, color="k", lw=0.6)
    # grouped, a curve's points are one bar: say so in its tick label
    ticks = [f"{k} (curve)" if grouped and k in curve_groups else k for k in keys] if grouped else keys
    ax.set_xticks(x, ticks, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("change [noise units]" + ("\n(mean over the tests)" if grouped else ""))
    ax.legend(fontsize=8)
    _title_inside(fig, ax, title)
    return save_figure(fig, path)


def _title_inside(fig, ax, title: str) -> None:
    """The title as the axes' own (tight_layout keeps it inside the canvas), wrapped to the figure's
    width (about 11 characters per inch at 10 pt)."""
    if title:
        import textwrap
        ax.set_title(textwrap.fill(title, max(30, int(11 * fig.get_figwidth()))), fontsize=10)


def plot_error_history(path, histories: Mapping[str, Sequence[float]], *, title: str = "") -> Path:
    """error_total against fit iteration, one line per model version ("watch the error fall").

    The versions follow each other on the iteration axis: a version's first point (its error when
    the effect is added) is one iteration after the last of the version before, joined to it by a
    dashed line, so a version with one evaluation is a visible step, not a dot on top of the last
    one. Integer iteration ticks; each version's last error written beside its last point."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    start, last = 0, None
    for i, (label, h) in enumerate(histories.items()):
        h = [float(v) for v in h]
        if not h:
            continue
        xs = list(range(start, start + len(h)))
        color = f"C{i % 10}"
        if last is not None:
            ax.semilogy([last[0], xs[0]], [last[1], h[0]], "--", color=color, lw=1.0)
        ax.semilogy(xs, h, "o-", color=color, label=label, ms=4 if len(h) > 1 else 7)
        ax.annotate(f"{h[-1]:.4g}", (xs[-1], h[-1]), textcoords="offset points", xytext=(5, 4), fontsize=8,
                    color=color)
        last = (xs[-1], h[-1])
        start = xs[-1] + 1
    ax.margins(y=0.12)   # room for the value written beside the highest and lowest points
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlim(-0.5, max(start - 0.5, 1.5))
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))   # labelled ticks within a decade too
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("fit iteration (the versions one after another; dashed: an effect added)")
    ax.set_ylabel("error_total (sum of z^2, noise units)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _title_inside(fig, ax, title)
    return save_figure(fig, path)
