#!/usr/bin/env python3
"""Wall clock of a 1000-sphere drained triaxial test in liquefy and in YADE 2023.02a, on the same cloud.

    python benchmarks/yade/drained_compare.py [-n 1000] [--seed 1] [--max-strain 0.15] [--strain-rate 2]
                                              [--repeat 1] [--yade-stepper 0.8]
                                              [--rule bound|per_axis]

Issue 12 ("Side by side"). One seeded cloud (liquefy.packing.random_cloud, radii uniform in [0.8, 1.2] mm)
is compacted by liquefy at zero friction to sigma3 = 100 kPa and written in YADE's text format; both
codes then load that file and run the same drained triaxial compression, one thread each, one after
the other (never side by side):

* the law of the report: linear + Coulomb 30 deg + rolling resistance (alpha_kr 0.15, eta_roll 0.5),
  E_c 5e8 Pa, ks/kn 0.1, rho 2660 kg/m3, local damping 0.2, no twisting resistance;
  YADE: CohFrictMat + Law2_ScGeom6D_CohFrictPhys_CohesionMoment (``tests/yade_scripts/triaxial.py``,
  the script of the YADE cross-check test), TriaxialStressController lateral servo;
* lateral walls servo-controlled to sigma3, axial walls at the true strain rate ``--strain-rate`` [1/s],
  up to ``--max-strain``;
* the time step: liquefy takes its default rule's estimate (``Simulation.estimate_timestep``; ``--rule``
  picks another); YADE runs
  (a) at that same fixed dt, which times the same number of steps, and (b) with ``--yade-stepper S``
  also with its own GlobalStiffnessTimeStepper (safety S, YADE's usual 0.8), which is how a YADE user
  would run it.

liquefy's time is that of ``src3d.triaxial.drained_triaxial`` (history rows, servo, everything; numba
compiled beforehand); YADE's is its own loop timer (``O.run`` blocks and the recording, without YADE's
start-up). Both CPU times are printed too (liquefy: process_time; YADE: the child's rusage, its start-up of
about 2 s included), which a loaded machine disturbs less than the wall clock. Prints one JSON line per run and a summary line with
the ratios YADE / liquefy (> 1: liquefy is faster) and both q_peak.
Without YADE it says so and exits with status 2.
"""
import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from liquefy import io  # noqa: E402
from liquefy.laws import ContactModel  # noqa: E402
from liquefy.packing import random_cloud  # noqa: E402
from liquefy.compression import isotropic_compression  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402
from liquefy.state import Particles  # noqa: E402
from liquefy.walls import Walls  # noqa: E402

SCRIPT = ROOT / "tests" / "yade_scripts" / "triaxial.py"
YOUNG, KSKN, FRICTION_DEG, DENSITY, DAMPING = 5e8, 0.1, 30.0, 2660.0, 0.2
ALPHA_KR, ETA_ROLL, SIGMA3 = 0.15, 0.5, 1e5


def compacted_cloud(n: int, seed: int, folder: Path):
    """The cloud compacted frictionless to SIGMA3, written to folder/spheres.txt; returns (lo, hi)."""
    rng = np.random.default_rng(seed)
    x, r, lo, hi = random_cloud(rng.uniform(0.8e-3, 1.2e-3, n), 3, seed=seed)
    prep = Simulation(Particles.create(x, r, DENSITY), Walls.box(lo, hi),
                      ContactModel(params={"young": YOUNG, "stiffness_ratio": KSKN, "friction_deg": 0.0}),
                      damping=DAMPING)
    res = isotropic_compression(prep, SIGMA3, tol=0.01, unbalanced_tol=0.01, max_steps=400_000)
    if not res.converged:
        raise RuntimeError(f"the compaction did not converge: {res}")
    io.export_yade_text(prep, folder / "spheres.txt")
    return prep.walls.lo, prep.walls.hi


def run_liquefy(folder: Path, lo, hi, strain_rate: float, max_strain: float, rule: str | None) -> dict:
    from src3d.triaxial import drained_triaxial

    model = ContactModel(rolling="rolling", params={
        "young": YOUNG, "stiffness_ratio": KSKN, "friction_deg": FRICTION_DEG, "rolling_stiffness": ALPHA_KR,
        "rolling_coefficient": ETA_ROLL})
    sim = Simulation(io.import_yade_text(folder / "spheres.txt", dim=3, density=DENSITY), Walls.box(lo, hi),
                     model, damping=DAMPING, timestep_rule=rule)
    for k in range(6):
        sim.walls.set_stress(k, SIGMA3, 1.0)
    sim.run(1)  # compiles outside the timing
    dt = sim.estimate_timestep()
    wall, cpu = time.perf_counter(), time.process_time()
    res = drained_triaxial(sim, SIGMA3, strain_rate=strain_rate, max_strain=max_strain, consolidate=False,
                           progress=False, save_final_state=False)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return {"code": "liquefy", "rule": sim.timestep_rule, "dt": dt, "steps": int(res.steps),
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "q_peak_kPa": round(float(np.max(res.q)) / 1e3, 1)}


def run_yade(yade: str, folder: Path, lo, hi, strain_rate: float, max_strain: float, dt: float,
             stepper: float | None) -> dict:
    params = {"spheres": str(folder / "spheres.txt"), "output": str(folder / "yade_triax.json"),
              "box_lo": [float(v) for v in lo], "box_hi": [float(v) for v in hi], "young": YOUNG, "poisson": KSKN,
              "friction_deg": FRICTION_DEG, "density": DENSITY, "damping": DAMPING, "alpha_kr": ALPHA_KR,
              "eta_roll": ETA_ROLL, "alpha_ktw": 0.0, "eta_twist": 0.0, "sigma3": SIGMA3,
              "strain_rate": strain_rate, "max_strain": max_strain, "timestep": dt, "timestepper_safety": stepper}
    (folder / "triax.json").write_text(json.dumps(params))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("DISPLAY", None)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([yade, "-n", "-x", "-j1", str(SCRIPT), str(folder / "triax.json")], cwd=folder, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=7200)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"YADE failed (status {proc.returncode}):\n{proc.stdout[-3000:]}")
    out = json.loads((folder / "yade_triax.json").read_text())
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return {"code": "yade", "version": out["yade_version"], "stepper": stepper, "dt": dt if stepper is None else None,
            "dt_final": out["dt_final"], "steps": out["iterations"], "wall_s": round(out["seconds"], 2),
            "cpu_s_process": round(cpu, 2), "q_peak_kPa": round(out["q_peak"] / 1e3, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-strain", type=float, default=0.15)
    ap.add_argument("--strain-rate", type=float, default=2.0, help="[1/s]")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each (the fastest wall clock is kept)")
    ap.add_argument("--yade-stepper", type=float, default=None,
                    help="also run YADE with GlobalStiffnessTimeStepper at this safety coefficient")
    ap.add_argument("--rule", choices=sorted(Simulation.TIMESTEP_SAFETY), default=None,
                    help="liquefy's time-step rule (default: the code's default)")
    a = ap.parse_args(argv)
    for name, v, ok in (("-n", a.n, a.n >= 50), ("--max-strain", a.max_strain, 0 < a.max_strain <= 0.5),
                        ("--strain-rate", a.strain_rate, a.strain_rate > 0), ("--repeat", a.repeat, a.repeat >= 1)):
        if not ok:
            ap.error(f"{name} = {v} is out of range (n >= 50, 0 < max-strain <= 0.5, strain-rate > 0, repeat >= 1)")
    yade = os.environ.get("YADE") or shutil.which("yade")
    numba.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        lo, hi = compacted_cloud(a.n, a.seed, folder)
        if yade is None:
            print(json.dumps(run_liquefy(folder, lo, hi, a.strain_rate, a.max_strain, a.rule)))
            print("YADE is not installed (apt-get install yade): no comparison", file=sys.stderr)
            return 2
        runs = {"liquefy": [], "yade_same_dt": [], "yade_stepper": []}
        for _ in range(a.repeat):  # interleaved, so a change of machine load hits both
            ours = run_liquefy(folder, lo, hi, a.strain_rate, a.max_strain, a.rule)
            runs["liquefy"].append(ours)
            print(json.dumps(ours), flush=True)
            runs["yade_same_dt"].append(run_yade(yade, folder, lo, hi, a.strain_rate, a.max_strain, ours["dt"], None))
            print(json.dumps(runs["yade_same_dt"][-1]), flush=True)
            if a.yade_stepper is not None:
                runs["yade_stepper"].append(run_yade(yade, folder, lo, hi, a.strain_rate, a.max_strain, ours["dt"],
                                                     a.yade_stepper))
                print(json.dumps(runs["yade_stepper"][-1]), flush=True)
    best = {k: min(v, key=lambda r: r["wall_s"]) for k, v in runs.items() if v}
    summary = {"n": a.n, "seed": a.seed, "max_strain": a.max_strain, "strain_rate": a.strain_rate,
               "liquefy_wall_s": best["liquefy"]["wall_s"], "liquefy_steps": best["liquefy"]["steps"],
               "yade_same_dt_wall_s": best["yade_same_dt"]["wall_s"],
               "ratio_yade_over_liquefy_same_dt": round(best["yade_same_dt"]["wall_s"] / best["liquefy"]["wall_s"], 2),
               "cpu_ratio_yade_over_liquefy_same_dt": round(best["yade_same_dt"]["cpu_s_process"]
                                                            / best["liquefy"]["cpu_s"], 2),
               "q_peak_kPa": {k: r["q_peak_kPa"] for k, r in best.items()}, "load": round(os.getloadavg()[0], 1)}
    if "yade_stepper" in best:
        summary["yade_stepper_wall_s"] = best["yade_stepper"]["wall_s"]
        summary["yade_stepper_steps"] = best["yade_stepper"]["steps"]
        summary["ratio_yade_over_liquefy_own_steps"] = round(best["yade_stepper"]["wall_s"]
                                                             / best["liquefy"]["wall_s"], 2)
        summary["cpu_ratio_yade_over_liquefy_own_steps"] = round(best["yade_stepper"]["cpu_s_process"]
                                                                 / best["liquefy"]["cpu_s"], 2)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
