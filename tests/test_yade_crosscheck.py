"""Cross-check with YADE (issue 2, Validation): the same 1000-sphere packing, the same law, both codes.

A seeded cloud (liquefy.packing.random_cloud, radii uniform in [0.8, 1.2] mm) is written in YADE's
text format (io.export_yade_text) and compressed isotropically to 100 kPa

* by YADE 2023.02a, ``tests/yade_scripts/isotropic.py``: FrictMat + Law2_ScGeom_FrictPhys_CundallStrack,
  TriaxialStressController servo walls (frictionless), NewtonIntegrator(damping=0.2);
* by liquefy, ``compression.isotropic_compression(method='servo', tol=0.01, unbalanced_tol=0.01)``,

with E_c = 5e8 Pa, ks/kn = 0.1, friction 30 deg, density 2660 kg/m3, local damping 0.2, stopping in
both at unbalanced force < 0.01 and the stress within 1 % of the target. The servo speed cap is the same
in both: YADE's ``max_vel`` [m/s] is converted into liquefy's ``max_strain_per_step`` (= max_vel dt / L), and
YADE runs at a fixed time step equal to liquefy's initial estimate (which liquefy then re-estimates from the
contacts every 20 blocks; it stays within a few per cent of it).
Mean stress, porosity and coordination number (2 x sphere-sphere contacts / N, rattlers included, in
both codes) must agree within 5 %.

How close to expect: p is servo-controlled (agreement ~0.01 %). Porosity and Z of a 1000-sphere frictional
packing depend on the detailed dynamic path, which no two codes share: YADE's own Z moves by up to 5 % when
only its time step changes (GlobalStiffnessTimeStepper vs a fixed dt), and its seed-to-seed spread is 2.6 %.
Over seeds 1-6 (LIQUEFY_XCHECK_SEED) this test gave |dp| <= 0.02 %, |dn| <= 1.2 %, |dZ| <= 2.8 %, with
liquefy's Z 1.3 % below YADE's on average. A failure by a few per cent on one seed is more likely this
scatter than a bug: check other seeds before changing the tolerance.

A second test loads one dense 500-sphere packing (compacted by liquefy at zero friction) in drained
triaxial compression with rolling and twisting resistance in both codes (``tests/yade_scripts/triaxial.py``:
CohFrictMat + Law2_ScGeom6D_CohFrictPhys_CohesionMoment, incremental form; rolling alphaKr = 0.15,
etaRoll = 0.5 as in the report, twisting at YADE's defaults alphaKtw = 2, etaTwist = -1, i.e. unlimited),
and q_peak must agree within 5 % (first run: liquefy 680.0 kPa at eps_a = 3.98 %, YADE 693.2 kPa at
4.27 %, 1.9 % apart).

YADE runs in a subprocess (one thread) while liquefy compresses in this process on one numba thread (about
15 s in all on two idle cores).
The test skips, saying why, where ``yade`` is not installed.
"""
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from liquefy import io
from liquefy.laws import ContactModel
from liquefy.packing import random_cloud
from liquefy.compression import isotropic_compression
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls

YADE = shutil.which("yade")
SCRIPT = Path(__file__).parent / "yade_scripts" / "isotropic.py"

N = 1000
SEED = int(os.environ.get("LIQUEFY_XCHECK_SEED", 1))  # another seed: another packing, the same check
YOUNG, KSKN, FRICTION_DEG, DENSITY, DAMPING = 5e8, 0.1, 30.0, 2660.0, 0.2
TARGET, STRESS_TOL, UNBALANCED_TOL = 1e5, 0.01, 0.01
MAX_VEL = 1.0  # [m/s] servo speed cap (TriaxialStressController.max_vel, its default)
AGREE = 0.05


def cloud():
    rng = np.random.default_rng(SEED)
    r = rng.uniform(0.8e-3, 1.2e-3, N)
    return random_cloud(r, 3, seed=SEED)


def start_yade(tmp: Path, lo, hi, dt) -> subprocess.Popen:
    params = {
        "spheres": str(tmp / "spheres.txt"), "output": str(tmp / "yade.json"),
        "box_lo": [float(v) for v in lo], "box_hi": [float(v) for v in hi],
        "young": YOUNG, "poisson": KSKN, "friction_deg": FRICTION_DEG, "density": DENSITY, "damping": DAMPING,
        "target_stress": TARGET, "stress_tol": STRESS_TOL, "unbalanced_tol": UNBALANCED_TOL, "max_vel": MAX_VEL,
        "timestep": float(dt), "max_iterations": 400_000,
    }
    (tmp / "params.json").write_text(json.dumps(params, indent=1))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("DISPLAY", None)
    return subprocess.Popen([YADE, "-n", "-x", "-j1", str(SCRIPT), str(tmp / "params.json")], cwd=tmp, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def rel(ours, ref):
    return abs(ours - ref) / abs(ref)


@pytest.mark.skipif(YADE is None, reason="YADE not installed: apt-get install yade")
def test_isotropic_compression_agrees_with_yade(tmp_path):
    x, r, lo, hi = cloud()
    io.export_yade_text(Particles.create(x, r, DENSITY), tmp_path / "spheres.txt")
    # the same packing, read back from the file YADE reads
    p = io.import_yade_text(tmp_path / "spheres.txt", dim=3, density=DENSITY)
    sim = Simulation(p, Walls.box(lo, hi),
                     ContactModel(params={"young": YOUNG, "stiffness_ratio": KSKN, "friction_deg": FRICTION_DEG}),
                     damping=DAMPING)
    proc = start_yade(tmp_path, lo, hi, sim.dt)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)  # YADE has the other core; 1000 spheres gain nothing from a second thread
    try:
        length = float(np.mean(np.asarray(hi) - np.asarray(lo)))
        ours = isotropic_compression(sim, TARGET, method="servo", tol=STRESS_TOL, unbalanced_tol=UNBALANCED_TOL,
                                     max_strain_per_step=MAX_VEL * sim.dt / length, max_steps=400_000)
        out, _ = proc.communicate(timeout=600)
    finally:
        numba.set_num_threads(threads)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, f"YADE failed (status {proc.returncode}):\n{out[-3000:]}"
    yade = json.loads((tmp_path / "yade.json").read_text())
    report = (f"p [Pa]: ours {ours.p:.1f} YADE {yade['mean_stress']:.1f}; porosity: ours {ours.porosity:.4f} "
              f"YADE {yade['porosity']:.4f}; Z: ours {ours.coordination:.3f} YADE {yade['coordination']:.3f}; "
              f"steps: ours {ours.steps} YADE {yade['iterations']}")
    print(report, file=sys.stderr)
    assert yade["converged"], f"YADE did not converge: {report}"
    assert ours.converged, f"liquefy did not converge: {report}"
    assert rel(ours.p, yade["mean_stress"]) < AGREE, report
    assert rel(ours.porosity, yade["porosity"]) < AGREE, report
    assert rel(ours.coordination, yade["coordination"]) < AGREE, report


# ---------------------------------------------------------------- rolling + twisting, drained triaxial
TRIAXIAL_SCRIPT = Path(__file__).parent / "yade_scripts" / "triaxial.py"
# the report's rolling law (alphaKr = 0.15, etaRoll = 0.5) and YADE CohFrictMat's twisting defaults
# (alphaKtw = 2, etaTwist = -1: no limit)
ALPHA_KR, ETA_ROLL, ALPHA_KTW = 0.15, 0.5, 2.0
SIGMA3, STRAIN_RATE, MAX_STRAIN = 1e5, 2.0, 0.05
N_TRIAX = 500


@pytest.mark.skipif(YADE is None, reason="YADE not installed: apt-get install yade")
def test_drained_triaxial_with_rolling_and_twisting_agrees_with_yade(tmp_path):
    """The same dense 500-sphere packing (compacted at zero friction to 100 kPa by liquefy), loaded
    in drained triaxial compression with linear + Coulomb (30 deg) + rolling + twisting resistance by
    both codes (YADE: CohFrictMat + Law2_ScGeom6D_CohFrictPhys_CohesionMoment, incremental form):
    q_peak must agree within 5 %."""
    from src3d.triaxial import drained_triaxial

    rng = np.random.default_rng(SEED)
    x, r, lo, hi = random_cloud(rng.uniform(0.8e-3, 1.2e-3, N_TRIAX), 3, seed=SEED)
    prep = Simulation(Particles.create(x, r, DENSITY), Walls.box(lo, hi),
                      ContactModel(params={"young": YOUNG, "stiffness_ratio": KSKN, "friction_deg": 0.0}),
                      damping=DAMPING)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        res = isotropic_compression(prep, SIGMA3, tol=STRESS_TOL, unbalanced_tol=UNBALANCED_TOL, max_steps=400_000)
        assert res.converged, res
        io.export_yade_text(prep, tmp_path / "spheres.txt")
        lo, hi = prep.walls.lo, prep.walls.hi
        model = ContactModel(rolling="rolling", twisting="twisting", params={
            "young": YOUNG, "stiffness_ratio": KSKN, "friction_deg": FRICTION_DEG, "rolling_stiffness": ALPHA_KR,
            "rolling_coefficient": ETA_ROLL, "twisting_stiffness": ALPHA_KTW, "twisting_coefficient": math.inf})
        sim = Simulation(io.import_yade_text(tmp_path / "spheres.txt", dim=3, density=DENSITY), Walls.box(lo, hi),
                         model, damping=DAMPING)
        for k in range(6):
            sim.walls.set_stress(k, SIGMA3, 1.0)
        sim.run(1)
        dt = sim.estimate_timestep()  # what drained_triaxial will take
        params = {"spheres": str(tmp_path / "spheres.txt"), "output": str(tmp_path / "yade_triax.json"),
                  "box_lo": [float(v) for v in lo], "box_hi": [float(v) for v in hi], "young": YOUNG,
                  "poisson": KSKN, "friction_deg": FRICTION_DEG, "density": DENSITY, "damping": DAMPING,
                  "alpha_kr": ALPHA_KR, "eta_roll": ETA_ROLL, "alpha_ktw": ALPHA_KTW, "eta_twist": -1.0,
                  "sigma3": SIGMA3, "strain_rate": STRAIN_RATE, "max_strain": MAX_STRAIN, "timestep": dt}
        (tmp_path / "triax.json").write_text(json.dumps(params))
        env = dict(os.environ, OMP_NUM_THREADS="1")
        env.pop("DISPLAY", None)
        proc = subprocess.Popen([YADE, "-n", "-x", "-j1", str(TRIAXIAL_SCRIPT), str(tmp_path / "triax.json")],
                                cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            ours = drained_triaxial(sim, SIGMA3, strain_rate=STRAIN_RATE, max_strain=MAX_STRAIN, consolidate=False,
                                    progress=False, save_final_state=False)
            out, _ = proc.communicate(timeout=1200)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    finally:
        numba.set_num_threads(threads)
    assert proc.returncode == 0, f"YADE failed (status {proc.returncode}):\n{out[-3000:]}"
    yade = json.loads((tmp_path / "yade_triax.json").read_text())
    q_peak = float(np.max(ours.q))
    report = (f"q_peak [kPa]: ours {q_peak / 1e3:.2f} at eps_a {ours.eps_a[np.argmax(ours.q)]:.4f}, YADE "
              f"{yade['q_peak'] / 1e3:.2f} at {yade['eps_at_peak']:.4f}; dt {dt:.3g} s; torsion moments "
              f"{np.abs(sim.ht).max():.3g} N m")
    print(report, file=sys.stderr)
    assert np.abs(sim.ht).max() > 0, "the twisting law never acted"
    assert rel(q_peak, yade["q_peak"]) < AGREE, report
