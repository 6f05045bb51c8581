"""Tables of a study: the seed means of every design point, and which parameter moves which
feature by how much in a one-at-a-time design."""
from __future__ import annotations

import math

import numpy as np

from .plots import unit_of


def _fmt(v, digits=3) -> str:
    return "nan" if v is None or not math.isfinite(v) else f"{v:.{digits}g}"


def point_means(study, rows: list[dict], features: list[str]) -> list[dict]:
    """One row per design point: the parameters, and the mean, standard deviation and number of
    finite values over the seeds of every feature (SI)."""
    out = []
    for idx in sorted({r["point"] for r in rows}):
        sel = [r for r in rows if r["point"] == idx]
        row = {"point": idx, "varied": sel[0]["varied"], **{p.name: sel[0][p.name] for p in study.parameters},
               "seeds": len(sel)}
        for f in features:
            v = np.array([r.get(f, math.nan) for r in sel], float)
            ok = np.isfinite(v)
            row[f"{f}_mean"] = float(v[ok].mean()) if ok.any() else math.nan
            row[f"{f}_sd"] = float(v[ok].std(ddof=1)) if ok.sum() > 1 else math.nan
            row[f"{f}_n"] = int(ok.sum())
        out.append(row)
    return out


def oat_effects(study, rows: list[dict], features: list[str]) -> tuple[list[dict], str]:
    """For each parameter of an oat design, the change of every feature from its lowest to its
    highest value, seed by seed (common random numbers: both on the same sample), and its mean.

    Returns records (parameter, low, high, feature, base_mean, delta (mean of the per-seed
    changes, SI), delta_min / delta_max over the seeds, relative = delta / |base_mean|,
    agree: every seed changes it with the same sign) and a markdown table: one row per parameter,
    one column per feature, cells "change (change in % of the base)", "~" where the seeds disagree
    in sign (the change is not resolved by these seeds). A cyclic run that did not liquefy has no
    N_liq: cells with such a run say "censored".
    """
    recs = []
    base = [r for r in rows if r["varied"] == "base"]
    for p in study.parameters:
        sel = [r for r in rows if r["varied"] in (p.name, "base")]
        values = sorted({r[p.name] for r in sel})
        lo, hi = values[0], values[-1]
        for f in features:
            b = np.array([r.get(f, math.nan) for r in base], float)
            base_mean = float(np.nanmean(b)) if np.isfinite(b).any() else math.nan
            d = []
            censored = False
            for s in study.seeds:
                a = [r for r in sel if r[p.name] == lo and r["seed"] == s]
                z = [r for r in sel if r[p.name] == hi and r["seed"] == s]
                if not a or not z:
                    continue
                if f == "N_liq" and (a[0].get("liquefied") == 0.0 or z[0].get("liquefied") == 0.0):
                    censored = True
                d.append(z[0].get(f, math.nan) - a[0].get(f, math.nan))
            d = np.array(d, float)
            ok = np.isfinite(d)
            delta = float(d[ok].mean()) if ok.any() else math.nan
            recs.append({"parameter": p.name, "low": lo, "high": hi, "feature": f, "base_mean": base_mean,
                         "delta": delta, "delta_min": float(d[ok].min()) if ok.any() else math.nan,
                         "delta_max": float(d[ok].max()) if ok.any() else math.nan,
                         "relative": delta / abs(base_mean) if base_mean and math.isfinite(base_mean) else math.nan,
                         "agree": bool(ok.any() and (np.all(d[ok] > 0) or np.all(d[ok] < 0))),
                         "censored": censored, "seeds": int(ok.sum())})
    head = ["parameter (low -> high)"] + [f"{f} [{unit_of(f)[0]}]" for f in features]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for p in study.parameters:
        cells = []
        for f in features:
            r = next(x for x in recs if x["parameter"] == p.name and x["feature"] == f)
            if r["censored"]:
                cells.append("censored")
                continue
            fac = unit_of(f)[1]
            rel = f" ({100 * r['relative']:+.0f} %)" if math.isfinite(r["relative"]) else ""
            mark = "" if r["agree"] else "~"
            cells.append(f"{mark}{r['delta'] * fac:+.3g}{rel}" if math.isfinite(r["delta"]) else "nan")
        lo = next(x for x in recs if x["parameter"] == p.name)
        lines.append(f"| {p.name} ({_fmt(lo['low'])} -> {_fmt(lo['high'])}) | " + " | ".join(cells) + " |")
    return recs, "\n".join(lines) + "\n"


def point_table(study, means: list[dict], features: list[str]) -> str:
    """Markdown: one row per design point, seed mean +/- standard deviation of every feature in
    display units."""
    head = ["point"] + [p.name for p in study.parameters] + [f"{f} [{unit_of(f)[0]}]" for f in features]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for m in means:
        cells = [str(m["point"])] + [_fmt(m[p.name]) for p in study.parameters]
        for f in features:
            fac = unit_of(f)[1]
            mean, sd = m[f"{f}_mean"], m[f"{f}_sd"]
            cells.append(_fmt(mean * fac) + (f" +/- {_fmt(sd * fac, 2)}" if math.isfinite(sd) else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
