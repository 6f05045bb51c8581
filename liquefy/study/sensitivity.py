"""Global sensitivity of every feature to the varied parameters, with SALib, for the two designs
that support it.

* ``lhs`` -> **RBD-FAST first-order indices** S1 (the first-order Sobol index, the share of a
  feature's variance explained by one parameter alone; Tarantola, Gatelli & Mara 2006, with the
  bias correction of Tissot & Prieur 2012; ``SALib.analyze.rbd_fast``). RBD-FAST works on any
  sample, so it reads the Latin hypercube as it is (at least 8 points); the Sobol estimator proper (Saltelli sampling,
  N (2 D + 2) runs for S1 and ST) would need its own design, too many DEM runs here. S1_conf is
  SALib's bootstrap 95 % interval half-width. The number of harmonics M is min(10, max(1, P // 10))
  for P points (SALib's default of 10 needs P well above 2 M).
* ``morris`` -> **Morris elementary effects** (Morris 1991; mu*, the mean absolute effect, of
  Campolongo, Cariboni & Saltelli 2007; ``SALib.analyze.morris``): mu_star, mu (signed mean),
  sigma (spread: interaction or non-linearity) and mu_star_conf. The trajectories are built in the
  unit cube, so an effect is the change of the feature per full range of the parameter (its
  units are the feature's).

A feature enters with the mean over the seeds of each point; points where it is NaN (a cyclic
sample that did not liquefy has no N_liq; that feature is read as its censored value
cycles_done, which the table says) are left out, for morris together with their trajectory.
"""
from __future__ import annotations

import numpy as np

METHODS = {"lhs": "RBD-FAST first-order index S1 (SALib)", "morris": "Morris elementary effects mu* (SALib)"}


def harmonics(n_points: int) -> int:
    """RBD-FAST's interference parameter M for ``n_points`` points (module docstring)."""
    return int(min(10, max(1, n_points // 10)))


def analyse(design: str, names: list[str], unit: np.ndarray, y: np.ndarray, *, morris_levels: int = 4,
            seed: int = 0) -> list[dict]:
    """Sensitivity of one output y (P,) to the parameters at the unit-cube points ``unit`` (P, D).

    Returns one dict per parameter: name, and S1, S1_conf (lhs) or mu_star, mu_star_conf, mu,
    sigma (morris); ``n`` = points used. Raises ValueError for another design or too few finite
    points (lhs: 8; morris: one whole trajectory).
    """
    unit = np.asarray(unit, float)
    y = np.asarray(y, float)
    if unit.ndim != 2 or unit.shape[0] != y.size or unit.shape[1] != len(names):
        raise ValueError(f"unit must be (P, D) = ({y.size}, {len(names)}), got {unit.shape}")
    d = len(names)
    problem = {"num_vars": d, "names": list(names), "bounds": [[0.0, 1.0]] * d}
    if design == "lhs":
        from SALib.analyze import rbd_fast
        ok = np.isfinite(y)
        if ok.sum() < 8:
            raise ValueError(f"RBD-FAST needs at least 8 points with a finite value, got {int(ok.sum())}")
        if np.ptp(y[ok]) == 0:
            return [{"name": n, "S1": 0.0, "S1_conf": 0.0, "n": int(ok.sum())} for n in names]
        with np.errstate(invalid="ignore", divide="ignore"):   # a bootstrap half may be constant: NaN conf
            si = rbd_fast.analyze(problem, unit[ok], y[ok], M=harmonics(int(ok.sum())), seed=seed)
        return [{"name": n, "S1": float(si["S1"][i]), "S1_conf": float(si["S1_conf"][i]), "n": int(ok.sum())}
                for i, n in enumerate(names)]
    if design == "morris":
        from SALib.analyze import morris
        if y.size % (d + 1):
            raise ValueError(f"a Morris design has trajectories of D + 1 = {d + 1} points; got {y.size} points")
        traj = np.isfinite(y).reshape(-1, d + 1).all(axis=1)
        if not traj.any():
            raise ValueError("no Morris trajectory has a finite value at all of its points")
        keep = np.repeat(traj, d + 1)
        si = morris.analyze(problem, unit[keep], y[keep], num_levels=morris_levels, seed=seed)
        return [{"name": n, "mu_star": float(si["mu_star"][i]), "mu_star_conf": float(si["mu_star_conf"][i]),
                 "mu": float(si["mu"][i]), "sigma": float(si["sigma"][i]), "n": int(keep.sum())}
                for i, n in enumerate(names)]
    raise ValueError(f"design {design!r} has no global sensitivity analysis; designs: {sorted(METHODS)}")


def table(design: str, names: list[str], unit: np.ndarray, outputs: dict, units: dict | None = None, *,
          morris_levels: int = 4, seed: int = 0) -> tuple[list[dict], str]:
    """The sensitivity of every output to every parameter: rows (feature, parameter, indices) and
    a markdown table. outputs: {feature: (P,) seed means}; units: {feature: (label, factor)} to
    print mu* in display units (Morris)."""
    rows, lines = [], []
    units = units or {}
    if design == "lhs":
        lines += ["| feature | " + " | ".join(f"S1 {n}" for n in names) + " | points |",
                  "|---|" + "---|" * (len(names) + 1)]
    else:
        lines += ["| feature | unit | " + " | ".join(f"mu* {n} (sigma)" for n in names) + " | points |",
                  "|---|---|" + "---|" * (len(names) + 1)]
    notes = []
    for feat, y in outputs.items():
        try:
            res = analyse(design, names, unit, y, morris_levels=morris_levels, seed=seed)
        except ValueError as exc:
            notes.append(f"{feat}: not analysed ({exc})")
            continue
        for r in res:
            rows.append({"feature": feat, "parameter": r.pop("name"), **r})
        n = res[0]["n"]
        if design == "lhs":
            cells = [f"{r['S1']:.2f} +/- {r['S1_conf']:.2f}" for r in res]
            lines.append(f"| {feat} | " + " | ".join(cells) + f" | {n} |")
        else:
            label, f = units.get(feat, ("", 1.0))
            cells = [f"{r['mu_star'] * f:.3g} ({r['sigma'] * f:.3g})" for r in res]
            lines.append(f"| {feat} | {label} | " + " | ".join(cells) + f" | {n} |")
    text = "\n".join(lines) + "\n"
    if notes:
        text += "\n" + "\n".join(f"- {m}" for m in notes) + "\n"
    return rows, text

