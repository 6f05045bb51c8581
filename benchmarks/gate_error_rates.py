"""Error rates of the loop's statistics, measured by Monte Carlo on an analytic stand-in.

The stand-in (tests/calibrate_synthetic.py, `DEMLike`) has the 46-key layout of tests/test_loop.py
(two drained tests, 7 features and two 8-point curves each) and DEM-like noise: curve points
correlated 0.9 apart by one grid step, a packing mode shared by every key of both tests (half the
variance), half of the noise redrawn for every parameter set (chaos), 3 % of each key's scale. The
model fits one parameter (friction_deg) from a start 0.1 of its range away from the truth, exactly
as the loop does: noise at the start (`estimate_noise`), `fit`, the synthetic likelihood on S
fresh seeds at the fit (`synthetic_likelihood`), the gate (`gate`) and the intervals
(`parameter_intervals` with the likelihood's covariance).

Measured, per number of seeds S (every trial: its own data packing and its own model seeds):
* false alarms: the right model called inadequate, at nominal 5 % (goal <= 7 %), for the new gate
  and for the old chi-square/F test on the diagonal noise (`noise.adequacy`), for comparison;
* power: the model lacking a rolling-like effect (k_r > 0 in the data) called inadequate;
* the same two with diagnose's second look (sequential seeds, `liquefy.calibrate.diagnose.second_look`):
  when the first look cannot decide, the gate is taken again on the seeds `seeds_to_decide` names (at
  most ``--max-seeds``), and the mean number of fresh seeds that costs;
* coverage of the 95 % interval of friction_deg (goal 90-99 %).

    python benchmarks/gate_error_rates.py [--trials 300] [--power-trials 200] [--draws 299]

prints the table and writes docs/loop_error_rates.md. The rates carry a binomial standard error of
sqrt(p (1 - p) / trials) (1.3 % at 5 % and 300 trials).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import calibrate_synthetic as CS  # noqa: E402
from liquefy.calibrate.fit import fit, parameter_intervals, to_unit, from_unit  # noqa: E402
from liquefy.calibrate.diagnose import second_look  # noqa: E402
from liquefy.calibrate.likelihood import MAX_SEEDS, gate, synthetic_likelihood  # noqa: E402
from liquefy.calibrate.noise import adequacy, estimate_noise  # noqa: E402

TRUTH = {"friction_deg": 30.0}
FREE = (CS.FRICTION,)


def trial(model: CS.DEMLike, S: int, t: int, k_r: float = 0.0, draws: int = 499, max_seeds: int = MAX_SEEDS) -> dict:
    """One data set and one pass of the loop's statistics on it."""
    base = 100_000 * (t + 1) + 1000 * S
    fit_seeds, fresh_seeds = range(base, base + S), range(base + S, base + 2 * S)
    effects = ("rolling",) if k_r > 0 else ()
    meas = model.data({**TRUTH, "k_r": k_r}, base + 999, effects)
    start = from_unit(to_unit(TRUTH, FREE) + 0.1, FREE)
    nz = estimate_noise(model.per_seed(start, fit_seeds), meas)
    sig = np.array([nz.sigma[k] for k in meas])
    ev_noise = {k: nz.seed[k] ** 2 / S / nz.sigma[k] ** 2 for k in meas}
    res = fit(model.evaluate_many(fit_seeds), FREE, meas, nz.sigma, start=start, noise=ev_noise)
    sl = synthetic_likelihood(model.per_seed(res.params, fresh_seeds), meas)
    from liquefy.calibrate.likelihood import GATE_MIN_SEEDS
    J, w = res.jacobian * sig[:, None], 1.0 / sig
    fit_feats = model.per_seed(res.params, fit_seeds)
    g = gate(sl, jacobian=J, weights=w, n_fit_seeds=S, n_draws=draws, seed=t,
             fit_seed_features=fit_feats) if S >= GATE_MIN_SEEDS else {"adequate": math.nan}
    # sequential seeds: diagnose's second look (liquefy.calibrate.diagnose.second_look) on more fresh seeds
    g2, s2 = g, S
    if S >= GATE_MIN_SEEDS:
        s2 = second_look(g, sl, J, w, max_seeds=max_seeds) or S
        if s2 != S:
            sl2 = synthetic_likelihood(model.per_seed(res.params, range(base + S, base + S + s2)), meas)
            g2 = gate(sl2, jacobian=J, weights=w, n_fit_seeds=S, n_draws=draws, seed=t, fit_seed_features=fit_feats)
    old = adequacy(res.residual, len(FREE), noise_dof=nz.dof)
    iv = parameter_intervals(res, noise_dof=S - 1, covariance=sl.cov_full / np.outer(sig, sig)
                             if S >= GATE_MIN_SEEDS else None)["parameters"]
    q = iv["friction_deg"]
    return {"reject": math.nan if g["adequate"] is math.nan else not g["adequate"], "reject_old": not old["adequate"],
            "reject_seq": math.nan if g2["adequate"] is math.nan else not g2["adequate"], "fresh_seeds": s2,
            "second_look": s2 != S, "covered": q["low"] <= TRUTH["friction_deg"] <= q["high"],
            "moved": len(res.history) > 1}


def rates(S: int, trials: int, draws: int, k_r: float = 0.0, max_seeds: int = MAX_SEEDS) -> dict:
    model = CS.DEMLike()
    rows = [trial(model, S, t, k_r, draws, max_seeds) for t in range(trials)]
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def misfit_of(k_r: float, S: int) -> float:
    """The effect's size in noise units: error_total of the noise-free model fitted (friction) to
    noise-free data made with k_r, each key's noise the stand-in's seed scatter times sqrt(1 + 1/S)."""
    model = CS.DEMLike()
    truth = CS.layout_exact({**TRUTH, "k_r": k_r}, ("rolling",))
    sc = CS._layout_scale(truth)
    sig = dict(zip(truth, model.rel * sc * math.sqrt(1 + 1 / S)))
    ev = lambda plist: [CS.layout_exact(p) for p in plist]  # noqa: E731
    return fit(ev, FREE, truth, sig, start=TRUTH).error_total


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--power-trials", type=int, default=200)
    ap.add_argument("--draws", type=int, default=299)
    ap.add_argument("--seeds", type=int, nargs="+", default=[2, 4, 6, 8])
    ap.add_argument("--effects", type=float, nargs="+", default=[0.1, 0.2])
    ap.add_argument("--max-seeds", type=int, default=MAX_SEEDS, help="fresh seeds of a second look at most")
    ap.add_argument("--out", default=str(ROOT / "docs" / "loop_error_rates.md"))
    a = ap.parse_args(argv)
    from liquefy.calibrate.measurements import DEFAULT_SEEDS
    se = lambda p, n: math.sqrt(max(p * (1 - p), 1e-12) / n)  # noqa: E731
    t0 = time.time()
    rows = []
    for S in a.seeds:
        r = rates(S, a.trials, a.draws, max_seeds=a.max_seeds)
        line = (f"S = {S}: false alarms {r['reject'] * 100:.1f} % (old test {100 * r['reject_old']:.1f} %; "
                f"with a second look {100 * r['reject_seq']:.1f} %, {r['fresh_seeds']:.1f} fresh seeds), "
                f"coverage {100 * r['covered']:.1f} %")
        pw = []
        for k in a.effects:
            q = rates(S, a.power_trials, a.draws, k_r=k, max_seeds=a.max_seeds)
            pw.append((q["reject"], q["reject_old"], q["reject_seq"], q["fresh_seeds"]))
            line += (f"; power at k_r = {k}: {100 * q['reject']:.0f} % (old {100 * q['reject_old']:.0f} %, "
                     f"second look {100 * q['reject_seq']:.0f} %)")
        rows.append((S, r, pw))
        print(line, flush=True)
    sizes = ", ".join(f"k_r = {k}: error_total {misfit_of(k, 6):.0f} over 46 keys at S = 6" for k in a.effects)
    md = ["# Error rates of the loop's adequacy gate and parameter intervals", "",
          "Written by `python benchmarks/gate_error_rates.py` "
          f"(--trials {a.trials} --power-trials {a.power_trials} --draws {a.draws}; {time.time() - t0:.0f} s). "
          "Analytic stand-in with DEM-like noise on the 46-key layout of tests/test_loop.py (see the script's "
          "docstring); nominal level 5 %, intervals at 95 %; binomial standard error about "
          f"{100 * se(0.05, a.trials):.1f} % at 5 % and {100 * se(0.95, a.trials):.1f} % at 95 % "
          f"({a.trials} trials), {100 * se(0.5, a.power_trials):.1f} % at 50 % power ({a.power_trials} trials). "
          f"Effect sizes (the misfit they leave after the friction is re-fitted, noise-free): {sizes}. "
          f"The loop's default: {len(DEFAULT_SEEDS)} seeds.", "",
          "| seeds S | false alarms, simulated gate | false alarms, old chi-square/F | coverage of friction_deg | "
          + " | ".join(f"power at k_r = {k} (old test)" for k in a.effects) + " |",
          "|---|---|---|---|" + "---|" * len(a.effects)]
    pc = lambda x, d=1: "not run (needs 3 seeds)" if math.isnan(x) else f"{100 * x:.{d}f} %"  # noqa: E731
    md += [f"| {S} | {pc(r['reject'])} | {100 * r['reject_old']:.1f} % | {100 * r['covered']:.1f} % | "
           + " | ".join(f"{pc(p, 0)} ({100 * o:.0f} %)" for p, o, _, _ in pw) + " |" for S, r, pw in rows]
    md += ["", f"**Sequential seeds** (diagnose's second look: when the first look cannot decide, p in (5 %, 10 %] or "
           f"fewer than 4 seeds, the gate is taken again on the fresh seeds `seeds_to_decide` names, at most "
           f"{a.max_seeds}, the first look's among them; mean fresh seeds per trial in brackets):", "",
           "| seeds S | false alarms, one look | false alarms, two looks | "
           + " | ".join(f"power at k_r = {k}, one look / two looks" for k in a.effects) + " |",
           "|---|---|---|" + "---|" * len(a.effects)]
    md += [f"| {S} | {pc(r['reject'])} | {pc(r['reject_seq'])} ({r['fresh_seeds']:.1f}) | "
           + " | ".join(f"{pc(p, 0)} / {pc(q2, 0)} ({f2:.1f})" for p, _, q2, f2 in pw) + " |" for S, r, pw in rows]
    Path(a.out).write_text("\n".join(md) + "\n", encoding="utf-8")
    print("\n".join(md))


if __name__ == "__main__":
    main()
