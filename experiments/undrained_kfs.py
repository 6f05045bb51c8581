"""Undrained triaxial tests on KFS against the DEM (constant-volume test), as a prediction.

The model is the one of the drained Fig. 4 comparison (the report's Table 1: linear contacts, E_c 5e8
Pa, nu_c 0.1, Coulomb 30 deg, rolling resistance k_r 0.15, eta 0.5, damping 0.2; read from
``experiments/fig4_kfs.toml``); nothing is fitted. Each KFS undrained test (``src3d.kfs.read_undrained``:
TMU2, TMU6, TMU12 from p0 ~ 200 kPa, compression and extension; TMU-AP1..3, air-pluviated, from 100,
300 and 500 kPa; TMU-MT1..9, moist-tamped, from 100, 300 and 500 kPa) becomes a test of kind
``undrained_triaxial`` (``src3d.undrained``), written into ``OUT/MEASUREMENTS.toml`` with the
``kfs = "TMUk"`` shorthand and read back with ``liquefy.calibrate.measurements`` (so ``liquefy compare
OUT/MODEL.toml OUT/MEASUREMENTS.toml`` runs the same comparison through the loop, with the loop's
compaction law for every sample).

Density. The undrained files have no void ratio (``../shared/data/kfs/README.md``: eps1, u, the
stresses; no e), and the data folder has no test programme for them. So every test is run at states
that bracket the unknown one, and no state is picked by the response (``[undrained.density_classes]``):
the three relative densities of the density classes of the drained tuning set (loose TMD2-4, medium
TMD12-14, dense TMD17-19: the mean of their programme ID0), mapped onto the DEM's own e_min / e_max
at the test's p0 and reached by REFD, exactly as Fig. 4 maps its ID0; the loosest compaction (60 deg);
and the loose preparations of ``docs/preparation.md``, moist tamping and air pluviation (the default
drop and a zero drop), whose deposits are made of the model's own grains (``prepared_with =
"model"``: rolling resistance included). ``classes_for`` runs the moist-tamped tests at the loose states
only. Every row reports the fall of p' before the phase transformation, p0 - p'_PT, against the lab's
and whether it is within a factor 2, and static liquefaction (`liquefy.features.statically_liquefied`, the same rule
for the lab and the DEM).

Samples and runs are those of the calibration loop: ``liquefy.calibrate.dem.prepared_sample`` (compaction
with linear + Coulomb, density by REFD, e_min / e_max of the same cloud at p0 with 0 and 60 deg, found
for every sample so that each reports its ID; a deposit with the model's law) and
``liquefy.calibrate.dem.run_test`` (the model's law set, re-consolidated at p0, the constant-volume
test at I = 1e-3 to ``strain_margin`` times the lab's largest |axial strain|, one history row
every 1/400 of it). ``drained_check`` runs the drained TMD18 the same way at the same size, to set
the size's effect against Fig. 4's 8000 spheres.

Size. 500 spheres by default: a 3.5 % undrained test then takes a second or two and a 30 % one a few
seconds, a deposit of rolling-resistant grains 30-60 s; two seeds of the short TMU tests and one of
the 30 % TMU-AP and TMU-MT tests (``seeds_for``) at every state finish in under an hour on the 2-core
machine. The drained check runs the Fig. 4 model at this size against Fig. 4's 8000 spheres, and the
two seeds show the scatter.

Scoring: ``liquefy.features.compare_undrained`` on each seed (NRMSE of q(eps_a), p'(eps_a) and
of the stress path in the p'-q plane, q and p' at the phase transformation = the minimum of p',
the peak q before it, the friction angle there, q and p' at the end of the common strain range).

    nice -n 10 python experiments/undrained_kfs.py                 # 500 spheres (under an hour)
    python experiments/undrained_kfs.py --n 300 --seeds 1          # quick look
    python experiments/undrained_kfs.py --tests TMU2 --classes loosest tamped   # a subset (a figure of a few)

Output: experiments/out/undrained_kfs_n<N>/ (undrained_kfs.png, errors.md, summary.json,
MEASUREMENTS.toml, MODEL.toml, runs/ (one JSON per run, reused on a re-run with the same inputs),
samples/); with the config's n and tests, errors.md is copied to docs/undrained_kfs_errors.md.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from liquefy.calibrate import dem
from liquefy.docs_figures import write_block
from liquefy.features import (compare_drained, compare_undrained, loading_sign, statically_liquefied,
                              undrained_error_table)
from liquefy.calibrate.measurements import read_measurements
from liquefy.laws import ContactModel
from liquefy.simulation import timestep_rule_inputs
from src3d import kfs

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: features of the condensed table (README): key, label, factor
BRIEF = (("q_pt", "q_PT [kPa]", 1e-3), ("p_pt", "p'_PT [kPa]", 1e-3), ("q_end", "q_end [kPa]", 1e-3),
         ("p_end", "p'_end [kPa]", 1e-3))


def load_config(path: Path) -> tuple[dict, dict, dict]:
    """(undrained settings, [model], [engine]); the model and engine come from ``model_from``."""
    with open(path, "rb") as fh:
        cfg = tomllib.load(fh)
    u = dict(cfg["undrained"])
    with open(path.parent / u["model_from"], "rb") as fh:
        base = tomllib.load(fh)
    return u, base["model"], base.get("engine", {})


def density_classes(u: dict) -> dict[str, dict]:
    """{class: density condition}: {"ID0": the mean programme ID0 of the class's drained tests} for a
    list of test names, or the table as given (e.g. {"compaction_friction_deg": 60.0})."""
    prog = kfs.test_programme()
    out = {}
    for c, v in u["density_classes"].items():
        out[c] = {"ID0": float(np.mean([prog[t].ID0 for t in v]))} if isinstance(v, list) else dict(v)
    return out


def classes_of(u: dict, classes: dict, test: str) -> dict[str, dict]:
    """The density classes and preparations ``test`` runs at: ``classes_for`` of the config (keys: a test
    name, or a prefix ending in "*"; the first that matches), else every class."""
    for k, names in u.get("classes_for", {}).items():
        if test == k.upper() or (k.endswith("*") and test.startswith(k[:-1].upper())):
            unknown = [c for c in names if c not in classes]
            if unknown:
                raise ValueError(f"classes_for {k!r}: {unknown} not in density_classes ({sorted(classes)})")
            return {c: classes[c] for c in names}
    return dict(classes)


def label(cond: dict) -> str:
    """Short text of a density condition or preparation."""
    if "prepared_with" in cond:
        rest = {k: v for k, v in cond.items() if k != "prepared_with"}
        return label(rest) + (", prepared with the model's law" if cond["prepared_with"] == "model" else "")
    if "ID0" in cond:
        return f"ID0 {cond['ID0']:.2f}"
    if "preparation" in cond:
        rest = {k: v for k, v in cond.items() if k != "preparation"}
        return cond["preparation"].replace("_", " ") + "".join(f", {k.replace('_', ' ')} {v}" for k, v in rest.items())
    return ", ".join(f"{k.replace('compaction_friction_deg', 'compacted at')} {v:g}"
                     + (" deg" if k == "compaction_friction_deg" else "") for k, v in cond.items())


def write_inputs(out: Path, u: dict, model: dict, engine: dict, classes: dict, tests: list[str], n: int,
                 seeds: list[int]) -> tuple[Path, Path]:
    """MEASUREMENTS.toml (one test per KFS test and density class; ``classes``: {test: {class: condition}})
    and MODEL.toml in ``out``."""
    lines = ['title = "KFS undrained triaxial tests (Wichtmann & Triantafyllidis 2016) at the densities of '
             'the drained tuning classes"', "[material]", f"density = {u['density']!r}", 'gsd = "kfs"',
             f"scale = {u['scale']!r}"]
    for t in tests:
        for c, cond in classes[t].items():
            lines += ["", "[[tests]]", f'name = "{t}_{c}"', f'kfs = "{t}"',
                      *(f"{k} = {v!r}" for k, v in cond.items() if k != "prepared_with"), 'role = "validation"']
    meas = out / "MEASUREMENTS.toml"
    meas.write_text("\n".join(lines) + "\n")
    params = "\n".join(f"{k} = {v!r}" for k, v in model.get("params", {}).items())
    slots = "\n".join(f'{k} = "{v}"' for k, v in model.items() if k != "params")
    mod = out / "MODEL.toml"
    mod.write_text(f"# the model of experiments/{u['model_from']} (Table 1), nothing free\n[model]\n{slots}\n"
                   f"[model.params]\n{params}\n[sample]\nn = {n}\nseeds = {list(seeds)}\n[engine]\n"
                   + "\n".join(f"{k} = {v!r}" for k, v in engine.items())
                   + f"\n[loading]\ninertial_number = {u['inertial_number']!r}\n")
    return meas, mod


def run_cached(runs: Path, tag: str, inputs: dict, fn) -> dict:
    """fn() -> dict, cached in runs/<tag>.json under a hash of ``inputs``."""
    key = hashlib.sha256(json.dumps(inputs, sort_keys=True, default=float).encode()).hexdigest()[:16]
    path = runs / f"{tag}.json"
    if path.exists():
        d = json.loads(path.read_text())
        if d.get("key") == key:
            return d
    d = {"key": key, **fn()}
    runs.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(d, default=float))
    return d


def one_run(model, kind, cond, material, n, seed, engine, loading, sample_dir, prepared_with=None) -> dict:
    """Prepare (timed) and run (timed) one test on one seed: curves, sample info, wall and CPU clocks.
    prepared_with: the law the sample is prepared with (None: the loop's compaction law)."""
    t0, c0 = time.perf_counter(), time.process_time()
    rule = engine.get("timestep_rule")  # the sample run_test takes: the same rule's
    _, info = dem.prepared_sample(material, kind, cond, n, seed, damping=float(engine.get("damping", 0.2)),
                                  sample_dir=sample_dir, timestep_rule=rule, find_limits=True,
                                  prepared_with=prepared_with)
    t1, c1 = time.perf_counter(), time.process_time()
    r = dem.run_test(model, kind, cond, material, n, seed, engine, loading, sample_dir, prepared_with=prepared_with)
    t2, c2 = time.perf_counter(), time.process_time()
    reached = float(np.max(np.abs(r["curves"]["axial_strain"])))
    if reached < loading["max_strain"] * (1 - 1e-6):  # Ctrl-C stops a test early: never cache that
        raise RuntimeError(f"the {kind} test at {cond} (seed {seed}) stopped at |eps_a| = {reached:.4g} before "
                           f"{loading['max_strain']:.4g}")
    lim = dem.limits_path(material, kind, cond, n, seed, damping=float(engine.get("damping", 0.2)),
                          sample_dir=sample_dir, timestep_rule=rule, prepared_with=prepared_with)
    limits = json.loads(lim.read_text()) if lim.exists() else {}
    return {"curves": r["curves"], "sample": info, "e_min": limits.get("e_min", math.nan),
            "e_max": limits.get("e_max", math.nan), "prepare_wall_s": t1 - t0, "prepare_cpu_s": c1 - c0,
            "test_wall_s": t2 - t1, "test_cpu_s": c2 - c1}


def plot(path, tests, labs, runs, classes, title, variant=None):
    import liquefy.plots  # noqa: F401  (first: it selects the Agg backend)

    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(tests), 2, figsize=(11, 3.4 * len(tests)), squeeze=False)
    every = list(dict.fromkeys(c for t in tests for c in classes[t]))
    colours = {c: f"C{i}" for i, c in enumerate(every)}
    for row, t in zip(axes, tests):
        lab = labs[t]
        a1, a2 = row
        for c, cond in classes[t].items():
            for k, r in enumerate(runs[t][c]):
                cv = r["curves"]
                kw = dict(color=colours[c], lw=1.3, alpha=0.9 if k == 0 else 0.55,
                          label=f"DEM {c}" if k == 0 else None)
                a1.plot(100 * np.asarray(cv["axial_strain"]), np.asarray(cv["q"]) / 1e3, **kw)
                a2.plot(np.asarray(cv["p"]) / 1e3, np.asarray(cv["q"]) / 1e3, **kw)
        for d in (variant or {}).get("rows", []):
            if d["test"].rsplit("_", 1)[0] == t:
                cv = d["run"]["curves"]
                kw = dict(color="0.45", ls="-.", lw=1.1, label=f"DEM {d['test'].rsplit('_', 1)[1]}, {variant['label']}")
                a1.plot(100 * np.asarray(cv["axial_strain"]), np.asarray(cv["q"]) / 1e3, **kw)
                a2.plot(np.asarray(cv["p"]) / 1e3, np.asarray(cv["q"]) / 1e3, **kw)
        a1.plot(100 * lab.eps1, lab.q / 1e3, "k--", lw=1.4, label=f"lab {t}")
        a2.plot(lab.p / 1e3, lab.q / 1e3, "k--", lw=1.4)
        a1.set_xlabel("axial strain [%]")
        a1.set_ylabel(f"{t}: q [kPa]")
        a2.set_xlabel("p' [kPa]")
        a2.set_ylabel("q [kPa]")
        # the stress path framed on the lab's (the DEM's may leave it: the left panel has them whole)
        qa = 1.6 * float(np.max(np.abs(lab.q))) / 1e3
        a2.set_xlim(0, 1.6 * float(np.max(lab.p)) / 1e3)
        a2.set_ylim(*((-0.1 * qa, qa) if loading_sign(lab.eps1) > 0 else (-qa, 0.1 * qa)))
        a2.set_title("effective stress path (framed on the lab's)", fontsize=8)
        for a in row:
            a.grid(alpha=0.3)
            a.axhline(0, color="k", lw=0.5)
        a1.legend(fontsize=7, framealpha=0.9)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.8 / fig.get_size_inches()[1]))  # room for the title
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def aggregate(metrics: list[dict]) -> dict:
    """Mean over seeds of every number; '<key>_min' / '<key>_max' for the scatter."""
    out = {}
    for k, v in metrics[0].items():
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            vals = [m[k] for m in metrics]
            out[k] = float(np.mean(vals))
            out[k + "_min"], out[k + "_max"] = float(np.min(vals)), float(np.max(vals))
        else:
            out[k] = v
    return out


def with_contraction(m: dict) -> dict:
    """``m`` (:func:`liquefy.features.compare_undrained`) with the fall of p' before the phase
    transformation, p0 - p'_PT [Pa] (``p_fall_sim`` / ``p_fall_lab``; ``fall_ratio`` DEM / lab) and
    static liquefaction (``liquefied_sim`` / ``liquefied_lab``, 1 or 0: `liquefy.features.statically_liquefied`)."""
    out = dict(m)
    for w in ("sim", "lab"):
        out[f"p_fall_{w}"] = m[f"p0_{w}"] - m[f"p_pt_{w}"]
        out[f"liquefied_{w}"] = float(statically_liquefied(m[f"q_end_{w}"], m[f"q_peak_pre_pt_{w}"], m[f"p_end_{w}"],
                                                           m[f"p0_{w}"]))
    out["fall_ratio"] = fall_ratio(out)
    return out


def fall_ratio(m: dict) -> float:
    """The DEM's fall of p' before the phase transformation over the lab's (NaN where the lab does not
    fall); of a seed's features or of the mean over seeds (the tables: the ratio of the mean falls)."""
    return m["p_fall_sim"] / m["p_fall_lab"] if m["p_fall_lab"] > 0 else math.nan


def brief_table(agg: dict, tests, classes) -> str:
    """Condensed table: per test and density class the NRMSEs, the fall of p' before the phase
    transformation (DEM / lab and their ratio, within a factor 2 or not), static liquefaction (seeds that
    liquefy / the lab) and the PT / end states (mean of the seeds)."""
    head = ("| test | density | NRMSE q(eps_a) | NRMSE path | p0 - p'_PT [kPa] DEM / lab | ratio | "
            "statically liquefied DEM / lab | "
            + " | ".join(f"{lbl} DEM / lab" for _, lbl, _ in BRIEF) + " |")
    lines = [head, "|" + "---|" * (7 + len(BRIEF))]
    for t in tests:
        for c, cond in classes[t].items():
            m = agg[t][c]
            cells = [f"{m[k + '_sim'] * f:.0f} / {m[k + '_lab'] * f:.0f}" for k, _, f in BRIEF]
            nr = [f"{m[k]:.2f} ({m[k + '_min']:.2f}-{m[k + '_max']:.2f})" for k in ("nrmse_q", "nrmse_path")]
            ratio = fall_ratio(m)
            within = "within 2x" if 0.5 <= ratio <= 2.0 else "not within 2x"
            liq = f"{m['liquefied_sim']:.0%} / {'yes' if m['liquefied_lab'] else 'no'}"
            lines.append(f"| {t} | {c} ({label(cond)}) | {nr[0]} | {nr[1]} | {m['p_fall_sim'] / 1e3:.0f} / "
                         f"{m['p_fall_lab'] / 1e3:.0f} | {ratio:.2f} ({within}) | {liq} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: the block of docs/undrained.md this script writes (with the config's n and tests)
DOC_BEGIN = "<!-- contraction table: written by python experiments/undrained_kfs.py -->"
DOC_END = "<!-- end of the contraction table -->"
FABRIC_BEGIN = "<!-- deposit fabric table: written by python experiments/undrained_kfs.py -->"
FABRIC_END = "<!-- end of the deposit fabric table -->"
#: the fabric table is of the samples of these tests (p0 ~ 200 kPa, every state): one pressure, so the
#: states differ by their preparation only
FABRIC_TESTS = ("TMU2", "TMU6", "TMU12")


def sample_fabric(path) -> dict:
    """Fabric of a prepared sample (a `liquefy.io` state file, as prepared at p0, before the shear), by
    the package's own rules (`fabric.describe`: Z, the rattler-free mechanical Z_m with the walls' contacts
    counted, the redundancy index I_R), the Steinhardt bond order of the contact bonds (`fabric.order`:
    global Q6, of the order of 1 / sqrt(bonds) for a random packing, and the mean local q6, which
    depends on a particle's few contacts more than on the packing, Mickel et al. 2013, so states are
    compared with each other), and the Satake fabric tensor F of the contact normals (`fabric.tensors`):
    its deviatoric anisotropy a (3D convention) beside "a_random", the mean a of as many isotropic
    normals (a finite sample is never exactly isotropic), and its vertical component F_zz (1/3 when
    isotropic; above 1/3 when contacts point along gravity)."""
    import tempfile

    from fabric.describe import describe
    from fabric.order import bond_order
    from fabric.snapshot import load_snapshot
    from fabric.tensors import anisotropy, fabric_tensor
    from liquefy import io
    with tempfile.TemporaryDirectory() as tmp:
        snap = load_snapshot(io.write_snapshot(io.load_state(path), Path(tmp) / "snapshot.npz"))
    d = describe(snap)
    F = fabric_tensor(snap.contact_normal)
    order = bond_order(snap.positions, snap.contact_ids)
    rng = np.random.default_rng(0)
    iso = rng.standard_normal((200, len(snap.contact_normal), snap.dim))
    iso /= np.linalg.norm(iso, axis=2)[:, :, None]
    a_random = float(np.mean([anisotropy(fabric_tensor(x))["a"] for x in iso]))
    return {"Z": d["Z"], "Z_m": d["Zm"], "I_R": d["I_R"], "Q6": order["Q6"], "q6_local": order["Q6_local"],
            "random_level": order["random_level"], "a": anisotropy(F)["a"], "a_random": a_random,
            "F_zz": float(F[-1, -1])}


def fabric_table(rows: dict) -> str:
    """Markdown table of ``rows`` {state: [(e0, ID, sample_fabric dict), ...]}: mean (range) per state."""
    def cell(v, digits):
        v = np.asarray(v, float)
        return f"{np.nanmean(v):.{digits}f} ({np.nanmin(v):.{digits}f} to {np.nanmax(v):.{digits}f})"
    out = ["| state | samples | e0 | ID | Z | Z_m | I_R | Q6 global (random level) | q6 local | "
           "anisotropy a (random level) | F_zz |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c, rs in rows.items():
        f = [r[2] for r in rs]
        out.append(f"| {c} | {len(rs)} | {cell([r[0] for r in rs], 3)} | {cell([r[1] for r in rs], 2)} | "
                   f"{cell([x['Z'] for x in f], 2)} | {cell([x['Z_m'] for x in f], 2)} | {cell([x['I_R'] for x in f], 2)} | "
                   f"{cell([x['Q6'] for x in f], 3)} ({np.mean([x['random_level'] for x in f]):.3f}) | "
                   f"{cell([x['q6_local'] for x in f], 3)} | {cell([x['a'] for x in f], 3)} "
                   f"({np.mean([x['a_random'] for x in f]):.3f}) | "
                   f"{cell([x['F_zz'] for x in f], 3)} |")
    return "\n".join(out) + "\n"


def contraction_table(agg: dict, tests, classes) -> str:
    """Per test (rows) and state (columns): the DEM's fall of p' before the phase transformation, its ratio
    to the lab's (bold within a factor 2), and "SL" where the DEM liquefies statically on every seed ("sl"
    on some); the lab's fall and static liquefaction in the first columns."""
    states = list(dict.fromkeys(c for t in tests for c in classes[t]))
    lines = ["| test | p0 [kPa] | lab: p0 - p'_PT [kPa] | lab SL | " + " | ".join(states) + " |",
             "|" + "---|" * (4 + len(states))]
    for t in tests:
        first = agg[t][next(iter(classes[t]))]
        cells = []
        for c in states:
            if c not in classes[t]:
                cells.append("-")
                continue
            m = agg[t][c]
            ratio = fall_ratio(m)
            r = f"**{ratio:.2f}**" if 0.5 <= ratio <= 2.0 else f"{ratio:.2f}"
            sl = " SL" if m["liquefied_sim"] == 1.0 else (" sl" if m["liquefied_sim"] > 0 else "")
            cells.append(f"{m['p_fall_sim'] / 1e3:.0f} ({r}){sl}")
        lines.append(f"| {t} | {first['p0_lab'] / 1e3:.0f} | {first['p_fall_lab'] / 1e3:.0f} | "
                     f"{'yes' if first['liquefied_lab'] else 'no'} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _id(run: dict) -> float:
    """ID of the prepared sample against the DEM's e_min / e_max at p0 (NaN without them)."""
    e, lo, hi = run["sample"]["e0"], run["e_min"], run["e_max"]
    return (hi - e) / (hi - lo) if hi > lo else math.nan


def main(argv=None):
    ap = argparse.ArgumentParser(description="KFS undrained triaxial tests against the DEM (a prediction)")
    ap.add_argument("--config", default=HERE / "undrained_kfs.toml", type=Path)
    ap.add_argument("--n", type=int, default=None, help="number of spheres (default: the config's)")
    ap.add_argument("--seeds", type=int, nargs="*", default=None)
    ap.add_argument("--tests", nargs="*", default=None, help="subset of the config's tests")
    ap.add_argument("--classes", nargs="*", default=None,
                    help="subset of the config's density classes and preparations (e.g. for a figure of a few)")
    ap.add_argument("--out", default=None, help="output folder (default experiments/out/undrained_kfs_n<N>)")
    ap.add_argument("--no-docs", action="store_true", help="do not copy the error table to docs/")
    ap.add_argument("--rule", choices=("per_axis", "bound"), default=None,
                    help="time-step rule of every run (default: [engine] timestep_rule of the model's config, else "
                         "the code's default; the README's figures were made with bound)")
    args = ap.parse_args(argv)
    u, model, engine = load_config(args.config)
    ContactModel.from_dict(model)
    n = int(args.n or u["n"])
    seeds = [int(s) for s in (args.seeds or u["seeds"])]
    # the long tests may run on fewer seeds (``seeds_for``), never on seeds outside ``seeds``
    # (keys: a test name, or a prefix ending in "*")
    fewer = {k.upper(): [int(x) for x in v if int(x) in seeds] for k, v in u.get("seeds_for", {}).items()}

    def seeds_of(test):
        for k, v in fewer.items():
            if v and (test == k or (k.endswith("*") and test.startswith(k[:-1]))):
                return v
        return seeds
    tests = [t.upper() for t in (args.tests or u["tests"])]
    try:
        kfs.require(tests, "undrained")    # the data are outside liquefy (docs/data.md): before any work
    except FileNotFoundError as exc:
        print(f"liquefy: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else HERE / "out" / f"undrained_kfs_n{n}"
    out.mkdir(parents=True, exist_ok=True)
    classes = density_classes(u)
    # ``prepared_with = "model"``: the class's samples are prepared with the model's law (a deposit of the
    # grains it is sheared as), not with the loop's compaction law; not a test condition
    law_of = {c: (model if cond.get("prepared_with") == "model" else None) for c, cond in classes.items()}
    # a test may run at fewer density classes and preparations (``classes_for``, a test name or a prefix
    # ending in "*"), never at one outside ``density_classes``
    per_test = {t: classes_of(u, classes, t) for t in tests}
    if args.classes:
        unknown = sorted(set(args.classes) - set(classes))
        if unknown:
            print(f"liquefy: error: --classes {unknown}: not in density_classes ({sorted(classes)})", file=sys.stderr)
            return 2
        per_test = {t: {c: v for c, v in cs.items() if c in args.classes} for t, cs in per_test.items()}
    meas_path, model_path = write_inputs(out, u, model, engine, per_test, tests, n, seeds)
    meas = read_measurements(meas_path)
    material = {"density": float(u["density"]), "gsd": "kfs", "scale": float(u["scale"]), "by": u["by"]}
    engine = {**engine, "threads": int(engine.get("threads", 1))}
    if args.rule:
        engine["timestep_rule"] = args.rule
    # what a run's cache key holds of the engine: the rule that runs, named unless it is "bound" (the
    # rule of every run cached before the option), never "the default"
    keyed = {**{k: v for k, v in engine.items() if k != "timestep_rule"},
             **timestep_rule_inputs(engine.get("timestep_rule"))}
    sample_dir = out / "samples"
    t_start = time.perf_counter()

    labs = {t: kfs.read_undrained(t) for t in tests}
    runs = {t: {c: [] for c in per_test[t]} for t in tests}
    metrics = {t: {c: [] for c in per_test[t]} for t in tests}
    fabric: dict = {}     # state -> [(e0, ID, sample_fabric)] of the FABRIC_TESTS' samples
    for spec in meas.tests:
        t, c = spec.name.rsplit("_", 1)
        top = float(np.max(np.abs(spec.curve["axial_strain"])))
        loading = {"inertial_number": float(u["inertial_number"]), "max_strain": top * float(u["strain_margin"])}
        for s in seeds_of(t):
            inputs = {"model": model, "cond": dict(spec.conditions), "material": material, "n": n, "seed": s,
                      "engine": keyed, "loading": loading, **({"prepared_with": law_of[c]} if law_of[c] else {})}
            print(f"{spec.name} seed {s}: p0 = {spec.conditions['p0'] / 1e3:.1f} kPa, {spec.conditions['direction']}, "
                  f"{label(classes[c])}, to |eps_a| = {100 * loading['max_strain']:.2f} % ...", flush=True)
            r = run_cached(out / "runs", f"{spec.name}_s{s}", inputs, lambda: one_run(
                model, spec.kind, dict(spec.conditions), material, n, s, engine, loading, sample_dir, law_of[c]))
            runs[t][c].append(r)
            if t in FABRIC_TESTS:     # the sample the run sheared, found by its key (never prepared here)
                path = dem.sample_path(material, spec.kind, dict(spec.conditions), n, s,
                                       damping=float(engine.get("damping", 0.2)), sample_dir=sample_dir,
                                       timestep_rule=engine.get("timestep_rule"), prepared_with=law_of[c])
                if path.exists():
                    fabric.setdefault(c, []).append((r["sample"]["e0"], _id(r), sample_fabric(path)))
                else:
                    print(f"  fabric table: the sample of {spec.name} seed {s} is not in {sample_dir} (the run was "
                          "read from runs/): left out of the table", flush=True)
            m = with_contraction(compare_undrained(r["curves"], labs[t]))
            metrics[t][c].append(m)
            print(f"  e0 = {r['sample']['e0']:.4f} (ID {_id(r):.3f}); prepared in {r['prepare_wall_s']:.0f} s, "
                  f"test {r['test_wall_s']:.0f} s wall / {r['test_cpu_s']:.0f} s CPU; NRMSE q {m['nrmse_q']:.2f}, "
                  f"path {m['nrmse_path']:.2f}; p' falls {m['p_fall_sim'] / 1e3:.0f} kPa before the PT (lab "
                  f"{m['p_fall_lab'] / 1e3:.0f})", flush=True)

    drained = None
    if u.get("drained_check"):
        name = u["drained_check"]
        prog = kfs.test_programme()[name]
        cond = {"sigma3": prog.sigma3_0, "ID0": prog.ID0}
        lab = kfs.read_drained(name)
        loading = {"inertial_number": float(u["inertial_number"]), "max_strain": float(np.max(lab.eps1)) * 1.01}
        drained = {"test": name, "seeds": [], "runs": []}
        for s in seeds:
            print(f"drained check {name} seed {s} ...", flush=True)
            inputs = {"model": model, "cond": cond, "material": material, "n": n, "seed": s, "engine": keyed,
                      "loading": loading}
            r = run_cached(out / "runs", f"drained_{name}_s{s}", inputs, lambda: one_run(
                model, "drained_triaxial", cond, material, n, s, engine, loading, sample_dir))
            drained["runs"].append(r)
            cv = r["curves"]
            m = compare_drained({"eps_a": np.asarray(cv["axial_strain"]), "q": np.asarray(cv["q"]),
                                 "eps_v": np.asarray(cv["volumetric_strain"]), "p": np.asarray(cv["p"])}, lab)
            drained["seeds"].append({"seed": s, "q_peak_sim": m["q_peak_sim"], "q_peak_lab": m["q_peak_lab"],
                                     "phi_peak_sim": m["phi_peak_deg_sim"], "phi_peak_lab": m["phi_peak_deg_lab"],
                                     "nrmse_q": m["nrmse_q"], "e0": r["sample"]["e0"], "test_wall_s": r["test_wall_s"]})

    def in_run(names, what):
        """The names of ``names`` that this run has (a --tests / --classes subset leaves some out)."""
        have = {t.name for t in meas.tests}
        for name in names:
            if name not in have:
                print(f"{what} {name}: not in this subset of tests and classes, skipped", flush=True)
        return [name for name in names if name in have]

    def run_again(name, mdl, inertial, key_tail, what, where=""):
        """Test ``name`` once more on its first seed, with model ``mdl`` at inertial number ``inertial``
        (cached under the test's key + ``key_tail``): (test, density class, seed, run)."""
        spec = meas.test(name)
        t, c = name.rsplit("_", 1)
        s = seeds_of(t)[0]
        top = float(np.max(np.abs(spec.curve["axial_strain"])))
        loading = {"inertial_number": inertial, "max_strain": top * float(u["strain_margin"])}
        print(f"{what} {name} seed {s}{where} ...", flush=True)
        inputs = {"model": mdl, "cond": dict(spec.conditions), "material": material, "n": n, "seed": s,
                  "engine": keyed, "loading": loading, **({"prepared_with": law_of[c]} if law_of[c] else {})}
        return t, c, s, run_cached(out / "runs", f"{name}_s{s}{key_tail}", inputs, lambda: one_run(
            mdl, spec.kind, dict(spec.conditions), material, n, s, engine, loading, sample_dir, law_of[c]))

    rate = None
    if u.get("rate_check"):
        # the same samples sheared ten times slower: is the missing contraction an inertial effect?
        rc = u["rate_check"]
        rate = []
        inertial = float(rc["inertial_number"])
        for name in in_run(rc["tests"], "rate check"):
            t, c, s, r = run_again(name, model, inertial, f"_I{inertial:g}", "rate check", f" at I = {inertial:g}")
            rate.append({"test": name, "seed": s, "I": inertial, "run": r,
                         "slow": compare_undrained(r["curves"], labs[t]), "fast": metrics[t][c][0]})
    variant = None
    if u.get("variant"):
        # a diagnosis, not a fit: the same samples with one sub-model of the law replaced (e.g. no
        # rolling resistance), to see which part of the model makes every sample dilate
        va = dict(u["variant"])
        slots = {k: v for k, v in va.items() if k not in ("label", "tests")}
        vm = ContactModel.from_dict(model)
        for slot, name in slots.items():
            vm = vm.with_effect(slot, name)
        vmodel = vm.to_dict()
        variant = {"label": va["label"], "model": vmodel, "rows": []}
        for name in in_run(va["tests"], "variant"):
            t, c, s, r = run_again(name, vmodel, float(u["inertial_number"]), "_variant", f"variant ({va['label']})")
            variant["rows"].append({"test": name, "seed": s, "run": r, "base": metrics[t][c][0],
                                    "metrics": compare_undrained(r["curves"], labs[t]), "base_run": runs[t][c][0]})
    total = time.perf_counter() - t_start

    agg = {t: {c: aggregate(metrics[t][c]) for c in per_test[t]} for t in tests}
    title = (f"KFS undrained triaxial vs DEM (Table 1 model, prediction): {n} spheres, seeds {seeds}\n"
             "DEM at the drained density classes and loose preparations")

    png = plot(out / "undrained_kfs.png", tests, labs, runs, per_test, title, variant)

    # --- tables -----------------------------------------------------------------------------
    head = [f"KFS undrained triaxial tests against the DEM: {n} spheres (KFS x{u['scale']:g}), seeds {seeds}, "
            f"I = {u['inertial_number']:g} at p0, model of experiments/{u['model_from']} (nothing fitted).",
            "Values are the mean over the seeds (the NRMSEs of the first table with the seeds' range in brackets; "
            "every seed's value is in summary.json)"
            + (": " + ", ".join(f"{t} on seed(s) {seeds_of(t)}" for t in tests if seeds_of(t) != seeds)
               if any(seeds_of(t) != seeds for t in tests) else "") + ".", "",
            "| test | direction | p0 [kPa] | lab max. axial strain [%] | density class | target | DEM e0 (per seed) | "
            "DEM ID0 | DEM e_min / e_max | prepare wall [s] | test wall / CPU [s] |", "|" + "---|" * 11]
    for t in tests:
        for c, cond in per_test[t].items():
            rs = runs[t][c]
            spec = meas.test(f"{t}_{c}")
            e_lim = ", ".join(f"{r['e_min']:.4f} / {r['e_max']:.4f}" for r in rs)
            head.append(f"| {t} | {spec.conditions['direction']} | {spec.conditions['p0'] / 1e3:.1f} | "
                        f"{100 * np.max(np.abs(spec.curve['axial_strain'])):.1f} | {c} | {label(cond)} | "
                        + ", ".join(f"{r['sample']['e0']:.4f}" for r in rs) + " | "
                        + ", ".join(f"{_id(r):.2f}" for r in rs) + f" | {e_lim} | "
                        + ", ".join(f"{r['prepare_wall_s']:.0f}" for r in rs) + " | "
                        + ", ".join(f"{r['test_wall_s']:.0f} / {r['test_cpu_s']:.0f}" for r in rs) + " |")
    brief = brief_table(agg, tests, per_test)
    fabrics = fabric_table(fabric) if fabric else ""
    contraction = contraction_table(agg, tests, per_test)
    long = []
    for t in tests:
        for c in per_test[t]:
            long.append(f"\n**{t}, {c}**\n\n" + undrained_error_table({t: agg[t][c]}))
    text = ("\n".join(head) + "\n\nThe fall of p' before the phase transformation, DEM (ratio to the lab's; bold: "
            "within a factor 2), SL: statically liquefied on every seed (sl: on some):\n\n" + contraction + "\n"
            + brief + "\n" + "".join(long))
    if fabrics:
        text += ("\n**Fabric of the samples as prepared at p0** (those of "
                 f"{', '.join(t for t in FABRIC_TESTS if t in tests)}, every seed; mean and range):\n\n" + fabrics)
    if drained:
        text += (f"\n**Drained check, {drained['test']} at {n} spheres** (same model, preparation and rate; Fig. 4 "
                 "used 8000 spheres):\n\n| seed | e0 | peak q DEM / lab [kPa] | peak friction angle DEM / lab [deg] | "
                 "NRMSE q(eps_a) | test wall [s] |\n|---|---|---|---|---|---|\n")
        for d in drained["seeds"]:
            text += (f"| {d['seed']} | {d['e0']:.4f} | {d['q_peak_sim'] / 1e3:.0f} / {d['q_peak_lab'] / 1e3:.0f} | "
                     f"{d['phi_peak_sim']:.1f} / {d['phi_peak_lab']:.1f} | {d['nrmse_q']:.3f} | "
                     f"{d['test_wall_s']:.0f} |\n")
    if rate:
        text += ("\n**Rate check** (the same sample sheared at a ten times lower inertial number; DEM values):\n\n"
                 "| test | seed | I | p'_min [kPa] | q_PT [kPa] | q_end [kPa] | p'_end [kPa] | NRMSE q(eps_a) | "
                 "test wall / CPU [s] |\n|---|---|---|---|---|---|---|---|---|\n")
        for d in rate:
            fast = runs[d["test"].rsplit("_", 1)[0]][d["test"].rsplit("_", 1)[1]][0]
            for tag, m, r, i_num in (("fast", d["fast"], fast, float(u["inertial_number"])),
                                     ("slow", d["slow"], d["run"], d["I"])):
                text += (f"| {d['test']} | {d['seed']} | {i_num:g} | {min(r['curves']['p']) / 1e3:.1f} | "
                         f"{m['q_pt_sim'] / 1e3:.0f} | {m['q_end_sim'] / 1e3:.0f} | {m['p_end_sim'] / 1e3:.0f} | "
                         f"{m['nrmse_q']:.2f} | {r['test_wall_s']:.0f} / {r['test_cpu_s']:.0f} |\n")
    if variant:
        text += (f"\n**Model variant: {variant['label']}** (a diagnosis on the same samples, first seed; "
                 f"{json.dumps(variant['model'])}):\n\n| test | model | p'_min [kPa] DEM / lab | "
                 "q_PT [kPa] DEM / lab | "
                 "q_end [kPa] DEM / lab | p'_end [kPa] DEM / lab | NRMSE q(eps_a) | NRMSE path |\n"
                 "|---|---|---|---|---|---|---|---|\n")
        for d in variant["rows"]:
            lab = labs[d["test"].rsplit("_", 1)[0]]
            for tag, m, r in (("Table 1", d["base"], d["base_run"]), (variant["label"], d["metrics"], d["run"])):
                text += (f"| {d['test']} | {tag} | {min(r['curves']['p']) / 1e3:.1f} / {lab.p.min() / 1e3:.1f} | "
                         f"{m['q_pt_sim'] / 1e3:.0f} / {m['q_pt_lab'] / 1e3:.0f} | {m['q_end_sim'] / 1e3:.0f} / "
                         f"{m['q_end_lab'] / 1e3:.0f} | {m['p_end_sim'] / 1e3:.0f} / {m['p_end_lab'] / 1e3:.0f} | "
                         f"{m['nrmse_q']:.2f} | {m['nrmse_path']:.2f} |\n")
    every = [r for t in tests for c in per_test[t] for r in runs[t][c]] + (drained["runs"] if drained else []) + [
        d["run"] for d in rate or []] + [d["run"] for d in (variant or {}).get("rows", [])]
    wall = sum(r["prepare_wall_s"] + r["test_wall_s"] for r in every)
    cpu = sum(r["prepare_cpu_s"] + r["test_cpu_s"] for r in every)
    text += (f"\n{len(every)} DEM runs (sample preparation + test; each timed when it ran, a re-run reads them "
             f"from runs/): {wall / 3600:.2f} h of wall clock, {cpu / 3600:.2f} h of CPU, on the 2-core machine "
             f"shared with other jobs (this script's own wall clock now: {total:.0f} s).\n")
    (out / "errors.md").write_text(text)
    (out / "summary.json").write_text(json.dumps({"n": n, "seeds": seeds, "classes": classes, "metrics": agg,
                                                  "metrics_per_seed": metrics,
                                                  "drained_check": {k: v for k, v in (drained or {}).items()
                                                                    if k != "runs"},
                                                  "rate_check": [{k: v for k, v in d.items() if k != "run"}
                                                                 for d in rate or []],
                                                  "variant": None if variant is None else {
                                                      "label": variant["label"], "model": variant["model"],
                                                      "metrics": {d["test"]: d["metrics"] for d in variant["rows"]}},
                                                  "dem_wall_s": wall, "dem_cpu_s": cpu}, indent=1, default=float))
    print(text)
    print(f"figure {png}\nmeasurements {meas_path}, model {model_path}")
    if n == int(u["n"]) and set(tests) == {t.upper() for t in u["tests"]} and not args.classes and not args.no_docs:
        shutil.copy(out / "errors.md", ROOT / "docs" / "undrained_kfs_errors.md")
        write_block(ROOT / "docs" / "undrained.md", DOC_BEGIN, DOC_END, contraction)
        if fabrics:
            write_block(ROOT / "docs" / "undrained.md", FABRIC_BEGIN, FABRIC_END, fabrics)
        print(f"copied the tables to {ROOT / 'docs' / 'undrained_kfs_errors.md'} and the contraction table to "
              f"{ROOT / 'docs' / 'undrained.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
