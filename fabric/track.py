"""Descriptors along a test: every snapshot of a run directory, a table and plots.

A run directory OUTDIR holds ``history.csv`` (columns at least step, time, p, q in Pa, gamma
(2D) or eps_a (3D), and cycle for cyclic tests) and ``snapshots/snap_<step>.npz``.
:func:`analyse_run` computes :func:`fabric.describe.describe` on each snapshot (the first one
is the initial state for delta_MNPD and the strong-network comparison, the one before for the
cycle-to-cycle comparison), joins the history row of the same step, and writes

* ``OUTDIR/fabric/descriptors.csv``, one row per snapshot;
* ``OUTDIR/fabric/descriptors.png``, the p - q path and the descriptors against the cycle
  number (or time), with initial liquefaction marked;
* ``OUTDIR/fabric/ed_ad_plane.png``, the path in the E_d - A_d plane.

Before anything is computed :func:`check_run` makes sure the snapshots are those of the run in
``meta.json``: liquefy writes the run's id into meta.json and into every snapshot (``run_id``), and
a snapshot of another run (left in the folder by an earlier run, or copied in) is an error naming
the folder and the files, never silently mixed into the table. A folder without meta.json, or one
written before run ids, is not checked.

:func:`main` is the command line (``liquefy fabric OUTDIR`` calls it).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import math
import os
import re
import sys

import numpy as np

from .describe import COLUMNS, describe
from .snapshot import load_snapshot, read_npz
from .tessellation import tessellate
from .voids import mnpd

HISTORY_COLUMNS = (("p", "p_kPa"), ("q", "q_kPa"), ("gamma", "gamma"), ("eps_a", "eps_a"),
                   ("cycle", "cycle"))


def read_history(path) -> dict:
    """history.csv as a dict of float arrays (non-numeric cells become NaN); a file that is not
    UTF-8 text is a ValueError naming it."""
    try:
        return _read_history(path)
    except UnicodeDecodeError as exc:
        raise ValueError(f"history file {path} is not UTF-8 text (byte {exc.start} cannot be decoded)") from None


def _read_history(path) -> dict:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None:
            raise ValueError(f"history file {path} is empty")
        cols = {k.strip(): [] for k in reader.fieldnames}
        for row in reader:
            for k, v in row.items():
                if k is None:
                    continue
                try:
                    cols[k.strip()].append(float(v))
                except (TypeError, ValueError):
                    cols[k.strip()].append(float("nan"))
    out = {k: np.asarray(v, float) for k, v in cols.items()}
    # liquefy writes stresses in Pa (SI inside the code); tables and plots here use kPa
    for k in ("p", "q"):
        if k in out:
            out[k] = out[k] / 1e3
    return out


def list_snapshots(outdir) -> list:
    """Snapshot files of a run, sorted by the step number in their name."""
    files = glob.glob(os.path.join(os.fspath(outdir), "snapshots", "snap_*.npz"))

    def step_of(f):
        m = re.search(r"snap_(\d+)\.npz$", f)
        return int(m.group(1)) if m else -1

    return sorted(files, key=lambda f: (step_of(f), f))


def check_run(outdir, files) -> None:
    """ValueError if any of the snapshot ``files`` is not of the run that ``OUTDIR/meta.json``
    describes (its ``run_id`` differs, or it has none while meta.json has one). No check without
    meta.json or without a run id in it (a run written before run ids)."""
    try:
        with open(os.path.join(os.fspath(outdir), "meta.json")) as fh:
            run_id = json.load(fh).get("run_id")
    except (OSError, ValueError, AttributeError):
        return
    if not isinstance(run_id, str):
        return
    foreign = []
    for f in files:
        data = read_npz(f)
        rid = str(data["run_id"]) if "run_id" in data else None
        if rid != run_id:
            foreign.append((os.path.basename(f), rid))
    if foreign:
        names = ", ".join(f"{n} (run {r or 'unknown'})" for n, r in foreign[:3])
        more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        raise ValueError(f"{outdir}: {len(foreign)} of {len(files)} snapshots are not of the run in meta.json "
                         f"(run id {run_id}): {names}{more}; they would mix two runs. Re-run into a fresh folder "
                         "(liquefy run ... --overwrite) or remove them")


def _history_row(hist, step, time):
    """Index of the history row with this step, else the nearest time; None without history."""
    if not hist:
        return None
    if "step" in hist and step >= 0:
        hit = np.flatnonzero(hist["step"] == step)
        if hit.size:
            return int(hit[0])
    if "time" in hist and hist["time"].size:
        return int(np.nanargmin(np.abs(hist["time"] - time)))
    return None


def analyse_run(outdir, every=1, plots=True, progress=False, liquefaction_ratio=0.05,
                **describe_kwargs) -> str:
    """Compute every descriptor on every ``every``-th snapshot of a run; write table and plots.

    outdir : run directory; every : int >= 1; plots : write the PNG figures;
    progress : show a tqdm progress bar; liquefaction_ratio : initial liquefaction is marked
    where p first falls below this share of the initial p (0 < ratio < 1);
    describe_kwargs : passed on to :func:`fabric.describe.describe`.
    Returns the path of descriptors.csv.
    """
    outdir = os.fspath(outdir)
    if not os.path.isdir(outdir):
        raise FileNotFoundError(f"run directory not found: {outdir}")
    every = int(every)
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    if not 0 < float(liquefaction_ratio) < 1:
        raise ValueError(f"liquefaction_ratio must lie in (0, 1), got {liquefaction_ratio!r}")
    files = list_snapshots(outdir)
    if not files:
        raise FileNotFoundError(f"no snapshots/snap_*.npz files in {outdir}")
    check_run(outdir, files)
    files = files[::every] if files[-1] in files[::every] else files[::every] + [files[-1]]
    hpath = os.path.join(outdir, "history.csv")
    hist = read_history(hpath) if os.path.isfile(hpath) else {}

    iterator = files
    if progress:
        from tqdm import tqdm
        iterator = tqdm(files, desc="fabric", unit="snapshot")
    rows = []
    initial = previous = None
    initial_mnpd = None
    for f in iterator:
        snap = load_snapshot(f)
        if initial is None:
            initial = snap
            try:
                initial_mnpd = mnpd(tessellate(snap), snap.positions, snap.radii)
            except (ValueError, RuntimeError):
                initial_mnpd = float("nan")
        row = {"snapshot": os.path.basename(f)}
        k = _history_row(hist, snap.step, snap.time)
        for src, dst in HISTORY_COLUMNS:
            if src in hist:
                row[dst] = float(hist[src][k]) if k is not None else float("nan")
        try:
            row.update(describe(snap, initial=initial, previous=previous,
                                initial_mnpd=initial_mnpd, **describe_kwargs))
        except (ValueError, RuntimeError) as exc:
            # one broken state (e.g. a particle escaped the box) must not end the analysis
            print(f"fabric: skipping descriptors of {f}: {exc}", file=sys.stderr)
            row.update(step=snap.step, time=snap.time, dim=snap.dim,
                       n_particles=snap.n_particles, n_contacts=snap.n_contacts)
        rows.append(row)
        previous = snap

    fdir = os.path.join(outdir, "fabric")
    os.makedirs(fdir, exist_ok=True)
    header = ["snapshot"] + [dst for src, dst in HISTORY_COLUMNS if src in hist] + list(COLUMNS)
    csv_path = os.path.join(fdir, "descriptors.csv")
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in rows:
            w.writerow([_fmt(row.get(h, float("nan"))) for h in header])
    if plots:
        plot_descriptors(rows, hist, os.path.join(fdir, "descriptors.png"), liquefaction_ratio)
        plot_ed_ad(rows, os.path.join(fdir, "ed_ad_plane.png"))
    return csv_path


def _fmt(v):
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, str):
        return v
    v = float(v)
    return "nan" if math.isnan(v) else repr(v)


def read_descriptors(path) -> dict:
    """descriptors.csv back as a dict of arrays (the snapshot column as strings)."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        cols = {k: [] for k in reader.fieldnames}
        for row in reader:
            for k, v in row.items():
                cols[k].append(v)
    out = {}
    for k, v in cols.items():
        if k == "snapshot":
            out[k] = np.array(v)
        else:
            out[k] = np.array([float(x) for x in v])
    return out


def _column(rows, key):
    return np.array([float(r.get(key, np.nan)) for r in rows], float)


def _liquefaction_x(hist, xkey, ratio):
    """x (cycle or time) where p first drops below ratio * p0, from the history; else None."""
    if "p" not in hist or xkey not in hist or hist["p"].size == 0:
        return None
    p = hist["p"]
    p0 = p[np.isfinite(p)][0] if np.isfinite(p).any() else np.nan
    if not p0 > 0:
        return None
    hit = np.flatnonzero(p < ratio * p0)
    return float(hist[xkey][hit[0]]) if hit.size else None


def plot_descriptors(rows, hist, path, liquefaction_ratio=0.05):
    """Figure: p - q path and every descriptor against the cycle number (or time)."""
    from matplotlib.figure import Figure

    has_cycle = "cycle" in hist and np.isfinite(_column(rows, "cycle")).any()
    if has_cycle:
        xkey, xlab = "cycle", "cycle number N [-]"
        x = _column(rows, "cycle")
        # a fractional cycle coordinate: interpolate the history's cycle on time
        if "time" in hist and hist["time"].size > 1:
            x = np.interp(_column(rows, "time"), hist["time"], hist["cycle"])
    else:
        xkey, xlab = "time", "time t [s]"
        x = _column(rows, "time")
    liq = _liquefaction_x(hist, xkey, liquefaction_ratio)

    fig = Figure(figsize=(13, 10.5), layout="constrained")
    axes = fig.subplots(3, 3)
    ax = axes[0, 0]
    if "p" in hist and "q" in hist:
        ax.plot(hist["p"], hist["q"], color="0.6", lw=0.7)
        sc = ax.scatter(_column(rows, "p_kPa"), _column(rows, "q_kPa"), c=x, s=14,
                        cmap="viridis", zorder=3)
        fig.colorbar(sc, ax=ax, label=xlab)
    ax.set_xlabel("p = (s1 + s2)/2 (2D) or (s1+s2+s3)/3 (3D) [kPa]")
    ax.set_ylabel("q = s1 - s2 (2D) or s1 - s3 (3D) [kPa]")
    ax.set_title("stress path (snapshots as dots)")

    ax = axes[0, 1]
    hx = hist.get(xkey)
    for key, col, lab in (("p", "p_kPa", "p"), ("q", "q_kPa", "q")):
        if key in hist and hx is not None:
            line, = ax.plot(hx, hist[key], lw=0.8, label=f"{lab} (history)")
            ax.plot(x, _column(rows, col), "o", ms=3, color=line.get_color())
    ax.set_ylabel("stress [kPa]")
    panels = [
        (ax, [], "stress [kPa]", None),
        (axes[0, 2], [("Z", "Z = 2C/N"), ("Zm", "Zm (rattlers out)")], "coordination [-]", None),
        (axes[1, 0], [("I_R", "I_R")], "redundancy index [-]", 1.0),
        (axes[1, 1], [("MNPD", "MNPD"), ("delta_MNPD", "Delta MNPD")], "MNPD / D_mean [-]", None),
        (axes[1, 2], [("centroid_distance_mean", "mean"), ("centroid_distance_p90", "90%")],
         "centroid distance / R_mean [-]", None),
        (axes[2, 0], [("E_d", "E_d"), ("A_d", "A_d")], "particle-void descriptors [-]", None),
        (axes[2, 1], [("fabric_a", "all"), ("fabric_a_strong", "strong"),
                      ("fabric_a_weak", "weak")], "contact-normal anisotropy a [-]", None),
        (axes[2, 2], [("chain_particle_fraction", "in force chains"),
                      ("strong_cluster_fraction", "largest strong cluster"),
                      ("strong_kept_previous", "strong kept since last"),
                      ("sliding_fraction", "sliding contacts")], "share [-]", None),
    ]
    for ax, series, ylab, hline in panels:
        for key, lab in series:
            y = _column(rows, key)
            if np.isfinite(y).any():
                ax.plot(x, y, ".-", ms=3, lw=0.9, label=lab)
        if hline is not None:
            ax.axhline(hline, color="k", lw=0.6, ls=":")
        if liq is not None:
            ax.axvline(liq, color="crimson", lw=0.8, ls="--")
        ax.set_xlabel(xlab)
        ax.set_ylabel(ylab)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    if liq is not None:
        axes[0, 1].text(liq, axes[0, 1].get_ylim()[1], " initial liquefaction\n"
                        f" (p < {liquefaction_ratio:.0%} p0)", color="crimson", fontsize=7,
                        va="top")
    fig.suptitle("particle-scale descriptors along the test")
    fig.savefig(path, dpi=110)
    return path


def plot_ed_ad(rows, path):
    """Figure: the path of the run in the E_d - A_d plane, coloured by cycle (or snapshot)."""
    from matplotlib.figure import Figure

    from .voids import ed_ad_plane

    cyc = _column(rows, "cycle")
    color = cyc if np.isfinite(cyc).any() else None
    fig = Figure(figsize=(5, 4.2), layout="constrained")
    ax = fig.subplots()
    ed_ad_plane({"E_d": _column(rows, "E_d"), "A_d": _column(rows, "A_d")}, ax=ax,
                color_by=color)
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    """Command line: ``liquefy fabric OUTDIR [--every K] [--no-plots] [--quiet]``."""
    parser = argparse.ArgumentParser(
        prog="liquefy fabric",
        description="Compute particle-scale descriptors on every snapshot of a run directory "
                    "and write OUTDIR/fabric/descriptors.csv and plots.")
    parser.add_argument("outdir", help="run directory with history.csv and snapshots/")
    parser.add_argument("--every", type=int, default=1, help="use every K-th snapshot (default 1)")
    parser.add_argument("--no-plots", action="store_true", help="write the table only")
    parser.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    parser.add_argument("--liquefaction-ratio", type=float, default=0.05,
                        help="mark initial liquefaction where p < ratio * p0 (default 0.05)")
    parser.add_argument("--chain-angle", type=float, default=45.0,
                        help="force-chain angle criterion in degrees (default 45)")
    args = parser.parse_args(argv)
    for flag, value, ok, allowed in (("--every", args.every, args.every >= 1, "an integer >= 1"),
                                     ("--liquefaction-ratio", args.liquefaction_ratio,
                                      0.0 < args.liquefaction_ratio < 1.0, "in (0, 1)"),
                                     ("--chain-angle", args.chain_angle, 0.0 < args.chain_angle <= 90.0,
                                      "in (0, 90] degrees")):
        if not ok:   # NaN fails every comparison above too
            print(f"liquefy fabric: error: {flag} {value:g} is outside the allowed range: {allowed}", file=sys.stderr)
            return 2
    try:
        path = analyse_run(args.outdir, every=args.every, plots=not args.no_plots,
                           progress=not args.quiet, liquefaction_ratio=args.liquefaction_ratio,
                           chain_angle_deg=args.chain_angle)
    except (FileNotFoundError, ValueError) as exc:
        print(f"liquefy fabric: error: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        table = read_descriptors(path)
        print(f"wrote {path} ({len(table['snapshot'])} snapshots)")
        if not args.no_plots:
            print(f"wrote {os.path.join(os.path.dirname(path), 'descriptors.png')}")
            print(f"wrote {os.path.join(os.path.dirname(path), 'ed_ad_plane.png')}")
    return 0
