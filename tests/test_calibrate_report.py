"""liquefy.calibrate.report: summary.json, report.md with numbers-built "why" sentences, tables, PNGs."""
import json

import numpy as np
import pytest

import calibrate_synthetic as S
from liquefy.calibrate import report as R
from liquefy.calibrate.diagnose import Candidate, diagnose
from liquefy.calibrate.fit import fit
from liquefy.calibrate.noise import estimate_noise

PNG = b"\x89PNG\r\n\x1a\n"


def test_why_sentence_from_numbers():
    e = {"effect": "rolling", "signature": {"s100/phi_peak": 3.0, "s200/phi_peak": 2.0, "s100/e50": -1.0,
                                            "s100/q@2": 0.1},
         "fixes": ["s100/phi_peak"], "cannot_fix": ["s300/e50"], "explained": 0.904, "cos": 0.951,
         "delta_bic": -41.23, "evidence": "very strong", "confirmed": True}
    s = R.why(e)
    assert s.startswith("rolling: raises phi_peak, q; lowers e50; explains 90 % of the residual (re-fitted)")
    assert "cos = 0.95" in s and "delta BIC = -41.2 (very strong)" in s
    assert "fixes s100/phi_peak" in s and "cannot fix s300/e50" in s
    e2 = dict(e, signature={"s100/phi_peak": -3.0}, explained=0.2, confirmed=False)
    assert R.why(e2).startswith("rolling: lowers phi_peak; explains 20 % of the residual (predicted)")


def test_tables():
    rows = [{"effect": "rolling", "x": 1.23456, "ok": True}, {"effect": "cohesion_long", "x": None, "ok": False}]
    t = R.terminal_table(rows, ("effect", "x", "ok"))
    lines = t.splitlines()
    assert len(lines) == 4 and len({len(l) for l in lines}) == 1
    assert "1.235" in lines[2] and "-" in lines[3].split()[1] and lines[3].endswith("no")
    md = R.markdown_table(rows, ("effect", "x"))
    assert md.splitlines()[0] == "| effect | x |" and "| cohesion_long | - |" in md


@pytest.mark.slow
def test_summary_report_and_figures(tmp_path):
    truth = {"friction_deg": 25.0, "young": 1e9, "k_r": 0.6}
    meas = S.data(truth, ("rolling",))
    start = {"friction_deg": 30.0, "young": 5e8}
    nz = estimate_noise([S.seed_features(start, s) for s in S.MODEL_SEEDS], meas)
    base = fit(S.Model(), S.BASE_FREE, meas, nz.sigma, start=start)
    cands = [Candidate(n, S.EFFECT_PARAMS[n], S.Model((n,))) for n in ("rolling", "cohesion")]
    d = diagnose(base, meas, nz.sigma, cands, noise_dof=nz.dof)
    rows = R.error_rows(meas, base.features, nz.sigma)
    assert sum(r["z"] ** 2 for r in rows) == pytest.approx(base.error_total)

    p = R.write_summary(tmp_path, {"diagnose": {k: d[k] for k in ("adequate", "missing", "error_total", "ranking")},
                                   "arr": np.arange(3), "nan": float("nan")})
    js = json.loads(p.read_text())
    assert js["diagnose"]["missing"] == "rolling" and js["arr"] == [0, 1, 2] and js["nan"] is None
    assert js["diagnose"]["ranking"][0]["effect"] == "rolling"

    figs = [
        R.plot_overlay(tmp_path / "overlay.png", (np.linspace(0, 0.1, 20), np.linspace(0, 1, 20) ** 0.5),
                       [(np.linspace(0, 0.1, 30), np.linspace(0, 1, 30) ** 0.4),
                        (np.linspace(0, 0.12, 25), np.linspace(0, 1.2, 25) ** 0.6)],
                       xlabel="axial strain [-]", ylabel="q [kPa]"),
        R.plot_where_it_fails(tmp_path / "where.png", rows, {t: {"sigma3": s * 1e5} for t, s in S.SIGMAS.items()},
                              scale=1e-3, xlabel="sigma3 [kPa]"),
        R.plot_signatures(tmp_path / "signatures.png", d["residual"], d["ranking"]),
        R.plot_error_history(tmp_path / "history.png", {"linear + coulomb": base.history,
                                                         "+ rolling": d["ranking"][0]["history"]}),
    ]
    for f in figs:
        assert f.read_bytes()[:8] == PNG and f.stat().st_size > 5000
    md = R.write_report(tmp_path, title="hidden rolling", rows=rows, adequacy=d["adequacy"], diagnosis=d,
                        versions=[{"added": None, "error_total": base.error_total, "iterations": len(base.history)},
                                  {"added": "rolling", "error_total": d["ranking"][0]["achieved_error"]}],
                        figures=[f.name for f in figs]).read_text()
    assert "**missing: rolling (delta BIC" in md and "Inadequate. The gate:" in md
    assert f"p = {d['adequacy']['p_value']:.3g}" in md
    assert R.why(d["ranking"][0]) in md and "explains" in md
    assert "![signatures](signatures.png)" in md and R.CAVEAT in md
    assert md.count("| s100 |") == len(S.FEATURES)


def test_signatures_of_many_tests_are_shown_per_feature(tmp_path):
    from liquefy.calibrate.report import MAX_SIGNATURE_BARS, plot_signatures
    keys = [f"t{i}/{f}" for i in range(MAX_SIGNATURE_BARS) for f in ("q_peak", "E50")]
    residual = {k: (-2.0 if k.endswith("q_peak") else 1.0) for k in keys}
    ranking = [{"effect": "rolling", "cos": 0.9, "signature": {k: 2.0 for k in keys if k.endswith("q_peak")}}]
    import matplotlib.pyplot as plt
    seen = {}
    orig = plt.Axes.bar

    def spy(self, x, height, *a, **kw):
        seen.setdefault(kw.get("label"), list(height))
        return orig(self, x, height, *a, **kw)
    plt.Axes.bar = spy
    try:
        plot_signatures(tmp_path / "s.png", residual, ranking)
    finally:
        plt.Axes.bar = orig
    assert seen["needed: -residual"] == [2.0, -1.0]          # one bar per feature: the mean of -r over tests
    assert seen["rolling (cos = 0.90)"] == [2.0, 0.0]
    assert (tmp_path / "s.png").exists()
