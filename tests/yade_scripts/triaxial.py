# -*- coding: utf-8 -*-
"""Drained triaxial compression of a sphere packing in YADE with rolling and twisting resistance.

Run it BY YADE (plain YADE Python, it does not import liquefy):

    yade -n -x -j1 tests/yade_scripts/triaxial.py PARAMS.json

The reference of liquefy's rolling + twisting cross-check (tests/test_yade_crosscheck.py):

* spheres (``x y z r`` per line [m]) in six frictionless rigid box walls whose inner faces lie on
  ``box_lo`` / ``box_hi`` (ids 0-5: left, right, bottom, top, back, front, TSC's defaults);
* CohFrictMat for the spheres (young, poisson = ks/kn, frictionAngle, density, alphaKr, etaRoll,
  alphaKtw, etaTwist, momentRotationLaw=True, not cohesive) and for the walls (frictionless,
  momentRotationLaw=False, so wall contacts carry no moment);
* Ig2_Sphere_Sphere_ScGeom6D / Ig2_Box_Sphere_ScGeom6D, Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
  Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True, always_use_moment_law=True):
  kn = 2 E r1 r2/(r1 + r2), ks = poisson kn, kr = alphaKr ks r1 r2, ktw = alphaKtw ks r1 r2,
  |M_roll| <= etaRoll min(r) |Fn|, |M_twist| <= etaTwist min(r) |Fn| (no limit for a negative eta);
* TriaxialStressController(stressMask=3): x and y walls servo-controlled to sigma3, z walls at the
  true strain rate ``strain_rate`` [1/s] (goal3 = -strain_rate, compression);
* NewtonIntegrator(damping), a fixed time step ``timestep`` [s], or, with ``timestepper_safety`` set,
  YADE's own GlobalStiffnessTimeStepper(timestepSafetyCoefficient=timestepper_safety) (dynamic dt,
  updated every 100 iterations, started from ``timestep``);
* runs until the axial strain (H0 - H)/H0 reaches ``max_strain``, recording (eps_a, q) every
  ``record_every`` iterations, q = s_z - (s_x + s_y)/2 [Pa] (compression positive).

Parameters (JSON): spheres, output, box_lo, box_hi, young, poisson, friction_deg, density, damping,
alpha_kr, eta_roll, alpha_ktw, eta_twist (a negative eta: no limit), sigma3 [Pa], strain_rate [1/s],
max_strain, timestep [s], record_every (100), max_vel (1.0 m/s), stress_damping (0.25),
timestepper_safety (none: the fixed step).
Result (JSON): code, yade_version, eps_a, q (lists), q_peak [Pa], eps_at_peak, iterations, seconds, dt_final [s].
"""

import json
import math
import sys
import time

from yade import O, utils
from yade.wrapper import (
    Bo1_Box_Aabb,
    Bo1_Sphere_Aabb,
    CohFrictMat,
    ForceResetter,
    GlobalStiffnessTimeStepper,
    Ig2_Box_Sphere_ScGeom6D,
    Ig2_Sphere_Sphere_ScGeom6D,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_CohFrictMat_CohFrictMat_CohFrictPhys,
    Law2_ScGeom6D_CohFrictPhys_CohesionMoment,
    NewtonIntegrator,
    TriaxialStressController,
)


def main():
    with open(sys.argv[1]) as f:
        p = json.load(f)
    p.setdefault("record_every", 100)
    p.setdefault("max_vel", 1.0)
    p.setdefault("stress_damping", 0.25)
    spheres = []
    with open(p["spheres"]) as f:
        for line in f:
            s = line.strip()
            if s and not s.startswith("#"):
                spheres.append(tuple(float(v) for v in s.split()[:4]))
    lo, hi = p["box_lo"], p["box_hi"]
    O.reset()
    smat = O.materials.append(CohFrictMat(
        young=p["young"], poisson=p["poisson"], density=p["density"], frictionAngle=math.radians(p["friction_deg"]),
        alphaKr=p["alpha_kr"], etaRoll=p["eta_roll"], alphaKtw=p["alpha_ktw"], etaTwist=p["eta_twist"],
        momentRotationLaw=True, isCohesive=False, label="spheres"))
    wmat = O.materials.append(CohFrictMat(
        young=p["young"], poisson=p["poisson"], density=0, frictionAngle=0.0, alphaKr=0.0, alphaKtw=0.0,
        momentRotationLaw=False, isCohesive=False, label="walls"))
    t = 0.1 * max(hi[i] - lo[i] for i in range(3))
    walls = []
    for axis in range(3):
        center = [(lo[i] + hi[i]) / 2.0 for i in range(3)]
        ext = [0.75 * (hi[i] - lo[i]) for i in range(3)]
        ext[axis] = t / 2.0
        for j, face in enumerate((lo[axis], hi[axis])):
            c = list(center)
            c[axis] = face + (j - 0.5) * t
            walls.append(utils.box(center=c, extents=ext, fixed=True, material=O.materials[wmat]))
    assert O.bodies.append(walls) == list(range(6))
    O.bodies.append([utils.sphere((x, y, z), r, material=O.materials[smat]) for x, y, z, r in spheres])
    s3 = float(p["sigma3"])
    triax = TriaxialStressController(
        internalCompaction=False, stressMask=3, goal1=-s3, goal2=-s3, goal3=-float(p["strain_rate"]),
        max_vel=p["max_vel"], stressDamping=p["stress_damping"], thickness=-1, label="triax")
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom6D(), Ig2_Box_Sphere_ScGeom6D()],
                        [Ip2_CohFrictMat_CohFrictMat_CohFrictPhys()],
                        [Law2_ScGeom6D_CohFrictPhys_CohesionMoment(useIncrementalForm=True,
                                                                   always_use_moment_law=True)]),
        triax,
        NewtonIntegrator(damping=p["damping"], gravity=(0, 0, 0)),
    ]
    O.dt = float(p["timestep"])
    if p.get("timestepper_safety") is not None:
        O.engines = O.engines[:3] + [GlobalStiffnessTimeStepper(
            timestepSafetyCoefficient=float(p["timestepper_safety"]), timeStepUpdateInterval=100)] + O.engines[3:]
        O.dynDt = True

    def height():
        return (O.bodies[5].state.pos[2] - O.bodies[4].state.pos[2]) - t

    h0 = height()
    eps, q = [], []
    t0 = time.time()
    while True:
        O.run(int(p["record_every"]), True)
        st = [triax.stress(i) for i in range(6)]
        s = [-0.5 * (st[2 * k][k] + st[2 * k + 1][k]) for k in range(3)]
        eps.append((h0 - height()) / h0)
        q.append(s[2] - 0.5 * (s[0] + s[1]))
        if eps[-1] >= p["max_strain"] or O.iter > 5000000:
            break
    k = max(range(len(q)), key=lambda i: q[i])
    import yade.config
    res = {"code": "yade", "yade_version": getattr(yade.config, "version", "?"), "eps_a": eps, "q": q,
           "q_peak": q[k], "eps_at_peak": eps[k], "iterations": O.iter, "seconds": time.time() - t0,
           "dt_final": O.dt}
    with open(p["output"], "w") as f:
        json.dump(res, f)
    print("TRIAXIAL_RESULT " + json.dumps({k: res[k] for k in ("q_peak", "eps_at_peak", "iterations", "seconds")}))


main()
