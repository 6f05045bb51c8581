# -*- coding: utf-8 -*-
"""Isotropic compression of a sphere packing in YADE: the reference for liquefy's cross-check.

Run it BY YADE (plain YADE Python: it does not import liquefy). Its imports and engines stand again in
benchmarks/yade/bench.py, and its DEFAULTS in make_cloud.py, on purpose: it runs in YADE's interpreter,
which cannot import a helper shared with them.

    yade -n -x -j1 tests/yade_scripts/isotropic.py PARAMS.json [SPHERES.txt]

or set the env vars ``YADE_ISO_PARAMS`` (and ``YADE_ISO_SPHERES``). ``-n`` means no GUI, ``-x`` means exit
when the script ends, and ``-j1`` means one OpenMP thread.

What it does
------------
* reads the spheres (``x y z r`` per line in metres, YADE ``ymport.text`` format; blank lines and
  lines starting with ``#`` are skipped);
* builds six rigid box walls whose INNER faces lie on ``box_lo`` / ``box_hi``. They are frictionless
  (FrictMat with frictionAngle=0), in the order left(-x), right(+x), bottom(-y), top(+y),
  back(-z), front(+z): ids 0..5, which are TriaxialStressController's defaults;
* FrictMat + Ip2_FrictMat_FrictMat_FrictPhys + Law2_ScGeom_FrictPhys_CundallStrack, so that
  kn = 2 E r1 r2/(r1+r2), ks = poisson*kn, |Fs| <= tan(phi) Fn. A sphere-wall contact has
  kn = 2 Ew E r/(Ew + E) (= E r for equal moduli), because YADE's box-sphere geometry takes
  r1 = r2 = r;
* NewtonIntegrator(damping), no gravity;
* TriaxialStressController(internalCompaction=False, stressMask=7, goal1=goal2=goal3=-target):
  the walls are servo-controlled to the isotropic target stress;
* runs until unbalancedForce < unbalanced_tol and |p - target| < stress_tol*target (checked every
  ``check_interval`` steps), or until ``max_iterations``;
* writes a JSON result (to ``output``).

Parameter file (JSON), with defaults
------------------------------------
  box_lo, box_hi      [m] 3-lists, required: the inner faces of the walls
  spheres             path of the sphere file (or argv[2] / YADE_ISO_SPHERES)
  output              path of the result JSON (default: yade_result.json beside the params)
  young=5e8 [Pa], poisson=0.1 (it is ks/kn, not a Poisson ratio), friction_deg=30, density=2660 [kg/m3]
  damping=0.2, target_stress=1e5 [Pa, compression positive]
  wall_young=young, wall_poisson=poisson, wall_thickness=0.1*max box side [m], wall_oversize=1.5
  max_vel=1.0 [m/s] (TriaxialStressController.max_vel), stress_damping=0.25 (TSC.stressDamping)
  stiffness_update_interval=10 (TSC.stiffnessUpdateInterval)
  timestep="gsts" | "pwave" | a float [s]:
      gsts:  GlobalStiffnessTimeStepper(timestepSafetyCoefficient=timestep_safety=0.8,
             timeStepUpdateInterval=gsts_interval=100)   (the default)
      pwave: O.dt = pwave_factor(=0.5) * PWaveTimeStep()
  unbalanced_tol=0.01, stress_tol=0.01, check_interval=100, max_iterations=2000000
  final_spheres       optional path: write the final packing (x y z r) there

Result JSON (SI units; stresses are compression positive unless the key says yade_)
---------------------------------------------------------------------------------------
  code="yade", yade_version, n_spheres, converged (bool)
  mean_stress [Pa]      = -TriaxialStressController.meanStress (mean of the 6 wall stresses)
  yade_meanStress [Pa]  = the raw YADE value (negative in compression)
  wall_stress [Pa]      = [sxx, syy, szz], each the mean of its two walls
  porosity              = (V_box - V_spheres)/V_box, with V_box from the walls' inner faces
  porosity_triax        = TriaxialStressController.porosity (the same, with YADE's 1.3333333*pi)
  void_ratio            = porosity/(1 - porosity)
  coordination          = 2 * (number of real sphere-sphere interactions) / n_spheres
  n_contacts            = number of real sphere-sphere interactions (i.isReal)
  n_wall_contacts       = number of real sphere-wall interactions
  unbalanced_force      = yade.utils.unbalancedForce()
  iterations, seconds (wall clock of the compression), dt (last time step) [s]
  box_lo, box_hi [m]    = final inner faces of the walls
  wall_centers [m]      = the 6 wall centres, in the order left, right, bottom, top, back, front
  wall_thickness [m], params (the parameters used, defaults filled in)
"""

import json
import math
import os
import sys
import time

from yade import O, utils
from yade.wrapper import (
    Bo1_Box_Aabb,
    Bo1_Sphere_Aabb,
    ForceResetter,
    FrictMat,
    GlobalStiffnessTimeStepper,
    Ig2_Box_Sphere_ScGeom,
    Ig2_Sphere_Sphere_ScGeom,
    InsertionSortCollider,
    InteractionLoop,
    Ip2_FrictMat_FrictMat_FrictPhys,
    Law2_ScGeom_FrictPhys_CundallStrack,
    NewtonIntegrator,
    TriaxialStressController,
)

DEFAULTS = {
    "young": 5e8,
    "poisson": 0.1,
    "friction_deg": 30.0,
    "density": 2660.0,
    "damping": 0.2,
    "target_stress": 1e5,
    "wall_oversize": 1.5,
    "max_vel": 1.0,
    "stress_damping": 0.25,
    "stiffness_update_interval": 10,
    "timestep": "gsts",
    "timestep_safety": 0.8,
    "gsts_interval": 100,
    "pwave_factor": 0.5,
    "unbalanced_tol": 0.01,
    "stress_tol": 0.01,
    "check_interval": 100,
    "max_iterations": 2000000,
}


def fail(msg):
    sys.stderr.write("isotropic.py: " + msg + "\n")
    sys.exit(2)


def read_params():
    path = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("YADE_ISO_PARAMS")
    if not path:
        fail("no parameter file: give it as the first argument or in YADE_ISO_PARAMS")
    with open(path) as f:
        p = json.load(f)
    for k in ("box_lo", "box_hi"):
        if k not in p or len(p[k]) != 3:
            fail("parameter %r must be a list of 3 numbers, got %r" % (k, p.get(k)))
    if len(sys.argv) > 2:
        p["spheres"] = sys.argv[2]
    elif os.environ.get("YADE_ISO_SPHERES"):
        p["spheres"] = os.environ["YADE_ISO_SPHERES"]
    if not p.get("spheres"):
        fail("no sphere file: set 'spheres' in the parameter file, argv[2] or YADE_ISO_SPHERES")
    base = os.path.dirname(os.path.abspath(path))
    if not os.path.isabs(p["spheres"]):
        p["spheres"] = os.path.join(base, p["spheres"])
    p.setdefault("output", os.path.join(base, "yade_result.json"))
    for k, v in DEFAULTS.items():
        p.setdefault(k, v)
    p.setdefault("wall_young", p["young"])
    p.setdefault("wall_poisson", p["poisson"])
    sides = [p["box_hi"][i] - p["box_lo"][i] for i in range(3)]
    if min(sides) <= 0:
        fail("box_hi must exceed box_lo on every axis, got %r %r" % (p["box_lo"], p["box_hi"]))
    p.setdefault("wall_thickness", 0.1 * max(sides))
    return p


def read_spheres(path):
    out = []
    with open(path) as f:
        for ln, line in enumerate(f, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            v = s.split()
            if len(v) < 4:
                fail("%s:%d: expected 'x y z r', got %r" % (path, ln, s))
            out.append(tuple(float(x) for x in v[:4]))
    if not out:
        fail("no sphere in %s" % path)
    return out


def make_walls(lo, hi, t, oversize, mat):
    """Six boxes with inner faces on lo/hi: ids left, right, bottom, top, back, front."""
    walls = []
    for axis in range(3):
        center = [(lo[i] + hi[i]) / 2.0 for i in range(3)]
        ext = [0.5 * oversize * (hi[i] - lo[i]) for i in range(3)]
        ext[axis] = t / 2.0
        for j, face in enumerate((lo[axis], hi[axis])):
            c = list(center)
            c[axis] = face + (j - 0.5) * t
            b = utils.box(center=c, extents=ext, fixed=True, material=mat)
            b.shape.wire = True
            walls.append(b)
    return walls


def count_contacts(nwalls):
    nss = nsw = 0
    for i in O.interactions:
        if not i.isReal:
            continue
        if i.id1 < nwalls or i.id2 < nwalls:
            nsw += 1
        else:
            nss += 1
    return nss, nsw


def main():
    p = read_params()
    spheres = read_spheres(p["spheres"])
    O.reset()
    smat = O.materials.append(FrictMat(young=p["young"], poisson=p["poisson"], density=p["density"],
                                       frictionAngle=math.radians(p["friction_deg"]), label="spheres"))
    wmat = O.materials.append(FrictMat(young=p["wall_young"], poisson=p["wall_poisson"], density=0,
                                       frictionAngle=0.0, label="walls"))
    walls = make_walls(p["box_lo"], p["box_hi"], p["wall_thickness"], p["wall_oversize"], O.materials[wmat])
    wall_ids = O.bodies.append(walls)
    assert wall_ids == list(range(6))
    O.bodies.append([utils.sphere((x, y, z), r, material=O.materials[smat]) for x, y, z, r in spheres])
    n = len(spheres)
    vs = sum(4.0 / 3.0 * math.pi * s[3] ** 3 for s in spheres)

    target = float(p["target_stress"])
    triax = TriaxialStressController(
        internalCompaction=False, stressMask=7, goal1=-target, goal2=-target, goal3=-target,
        max_vel=p["max_vel"], stressDamping=p["stress_damping"], thickness=-1,
        stiffnessUpdateInterval=int(p["stiffness_update_interval"]), label="triax")
    engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                        [Ip2_FrictMat_FrictMat_FrictPhys()],
                        [Law2_ScGeom_FrictPhys_CundallStrack()]),
    ]
    ts = p["timestep"]
    if ts == "gsts":
        engines.append(GlobalStiffnessTimeStepper(active=True, timeStepUpdateInterval=int(p["gsts_interval"]),
                                                  timestepSafetyCoefficient=p["timestep_safety"]))
    elif ts == "pwave":
        O.dt = p["pwave_factor"] * utils.PWaveTimeStep()
    else:
        try:
            O.dt = float(ts)
        except (TypeError, ValueError):
            fail("parameter 'timestep' must be 'gsts', 'pwave' or a number of seconds, got %r" % (ts,))
    engines += [triax, NewtonIntegrator(damping=p["damping"], gravity=(0, 0, 0))]
    O.engines = engines

    tol_u, tol_s = p["unbalanced_tol"], p["stress_tol"]
    every, maxit = int(p["check_interval"]), int(p["max_iterations"])
    converged = False
    unb = float("nan")
    t0 = time.time()
    while O.iter < maxit:
        O.run(every, True)
        unb = utils.unbalancedForce()
        ps = -triax.meanStress
        if not math.isnan(unb) and unb < tol_u and abs(ps - target) < tol_s * target:
            converged = True
            break
    seconds = time.time() - t0

    centers = [list(O.bodies[i].state.pos) for i in range(6)]
    t = p["wall_thickness"]
    lo = [centers[0][0] + t / 2, centers[2][1] + t / 2, centers[4][2] + t / 2]
    hi = [centers[1][0] - t / 2, centers[3][1] - t / 2, centers[5][2] - t / 2]
    vbox = (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2])
    por = (vbox - vs) / vbox
    nss, nsw = count_contacts(6)
    # TSC internal wall order: left, right, bottom, top, back, front; stress(i) is tension positive
    st = [triax.stress(i) for i in range(6)]
    # each stress(i) is the wall force / face area, tension positive (see computeStressStrain)
    wall_stress = [-0.5 * (st[2 * k][k] + st[2 * k + 1][k]) for k in range(3)]
    import yade.config
    res = {
        "code": "yade",
        "yade_version": getattr(yade.config, "version", "?"),
        "n_spheres": n,
        "converged": converged,
        "mean_stress": -triax.meanStress,
        "yade_meanStress": triax.meanStress,
        "wall_stress": wall_stress,
        "porosity": por,
        "porosity_triax": triax.porosity,
        "void_ratio": por / (1.0 - por),
        "coordination": 2.0 * nss / n,
        "n_contacts": nss,
        "n_wall_contacts": nsw,
        "unbalanced_force": unb,
        "iterations": O.iter,
        "seconds": seconds,
        "dt": O.dt,
        "box_lo": lo,
        "box_hi": hi,
        "wall_centers": centers,
        "wall_thickness": t,
        "params": p,
    }
    if p.get("final_spheres"):
        with open(p["final_spheres"], "w") as f:
            f.write("# x y z r [m], final state of isotropic.py\n")
            for b in O.bodies:
                if b.id >= 6:
                    x = b.state.pos
                    f.write("%.12e %.12e %.12e %.12e\n" % (x[0], x[1], x[2], b.shape.radius))
    with open(p["output"], "w") as f:
        json.dump(res, f, indent=2)
    print("ISOTROPIC_RESULT " + json.dumps({k: res[k] for k in (
        "converged", "mean_stress", "porosity", "coordination", "unbalanced_force", "iterations", "seconds", "dt")}))
    if not converged:
        sys.stderr.write("isotropic.py: NOT converged after %d iterations (unbalanced=%g, p=%g Pa)\n"
                         % (O.iter, unb, -triax.meanStress))


main()
