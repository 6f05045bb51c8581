# -*- coding: utf-8 -*-
"""YADE throughput benchmark: the reference figure for ``liquefy bench --dim 3``.

Run it BY YADE, on one thread:

    yade -n -x -j1 benchmarks/yade/bench.py [N] [STEPS]

(or env vars YADE_BENCH_N, YADE_BENCH_STEPS; YADE_BENCH_SEED (default 1), YADE_BENCH_WARMUP (default 200);
YADE_BENCH_CACHE=DIR keeps the compressed packing in DIR so that a second run skips the compression).

The packing: N spheres (default 8000) with radii uniform in [0.8, 1.2] mm (radius ratio 1.5: an up-scaled
sand-like polydisperse sample), a random cloud (yade.pack.SpherePack.makeCloud, solid fraction 0.3) in a
box of six frictionless rigid walls. It is prepared as ``liquefy bench`` prepares its own (liquefy/bench.py),
so that both codes time the same kind of packing: compressed isotropically to 100 kPa by
TriaxialStressController (internalCompaction=False) with FrictMat (E=5e8 Pa, ks/kn=0.1, density 2660) and
ZERO friction (the densest packing: about 5.4 contacts per sphere; compacting at 30 deg gives only ~3.8, below
the 4 that issue 2 asks for), Law2_ScGeom_FrictPhys_CundallStrack and NewtonIntegrator(damping=0.2), with
GlobalStiffnessTimeStepper, until the unbalanced force is < 0.01 and p is within 1 % of the target (or
200000 iterations); then the friction is set to 30 deg (sphere material and every existing contact;
walls stay frictionless) and SETTLE (default 500) steps run. Then it runs WARMUP steps and times STEPS
steps (default 2000) with the same engines (the servo stays on). YADE_BENCH_COMPACT_FRICTION=30 gives the
old recipe (compaction at 30 deg).

Its imports and engines stand again in tests/yade_scripts/isotropic.py on purpose: both scripts run in
YADE's interpreter, which cannot import a helper shared from this checkout (nor liquefy).

It prints ONE JSON line:
  {"code": "yade", "dim": 3, "n": ..., "contacts_per_particle": ..., "steps": ..., "seconds": ...,
   "particle_steps_per_s": ..., ...}
where contacts_per_particle = 2 * (real sphere-sphere interactions) / n (the coordination number), and the
extra keys are threads, dt, mean_stress [Pa, compression positive], unbalanced_force, porosity,
compress_iterations, compress_seconds, peak_rss_mb and yade_version.
"""

import json
import math
import os
import resource
import sys
import time

from yade import O, pack, utils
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


def arg(i, env, default):
    if len(sys.argv) > i:
        return int(sys.argv[i])
    return int(os.environ.get(env, default))


N = arg(1, "YADE_BENCH_N", 8000)
STEPS = arg(2, "YADE_BENCH_STEPS", 2000)
SEED = int(os.environ.get("YADE_BENCH_SEED", 1))
WARMUP = int(os.environ.get("YADE_BENCH_WARMUP", 200))
CACHE = os.environ.get("YADE_BENCH_CACHE")
COMPACT_FRICTION_DEG = float(os.environ.get("YADE_BENCH_COMPACT_FRICTION", 0.0))
SETTLE = int(os.environ.get("YADE_BENCH_SETTLE", 500))

YOUNG, KSKN, FRICTION_DEG, DENSITY, DAMPING = 5e8, 0.1, 30.0, 2660.0, 0.2
TARGET = 1e5
R_MEAN, R_FUZZ = 1e-3, 0.2  # radii uniform in [0.8, 1.2] mm: ratio 1.5
SOLID_FRACTION = 0.3
MAX_COMPRESS_ITER = 200000


def triax_engine():
    for e in O.engines:
        if isinstance(e, TriaxialStressController):
            return e
    raise RuntimeError("no TriaxialStressController in O.engines")


def build():
    O.reset()
    smat = FrictMat(young=YOUNG, poisson=KSKN, frictionAngle=math.radians(COMPACT_FRICTION_DEG), density=DENSITY)
    wmat = FrictMat(young=YOUNG, poisson=KSKN, frictionAngle=0.0, density=0)
    O.materials.append([smat, wmat])
    rmean3 = R_MEAN ** 3 * (1 + R_FUZZ ** 2)  # E[r^3] for uniform r in [rm(1-f), rm(1+f)]
    side = (N * 4.0 / 3.0 * math.pi * rmean3 / SOLID_FRACTION) ** (1.0 / 3.0)
    lo, hi = (0, 0, 0), (side, side, side)
    O.bodies.append(utils.aabbWalls([lo, hi], thickness=0.1 * side, material=wmat))  # ids 0..5
    sp = pack.SpherePack()
    placed = sp.makeCloud(lo, hi, rMean=R_MEAN, rRelFuzz=R_FUZZ, num=N, seed=SEED)
    sp.toSimulation(material=smat)
    triax = TriaxialStressController(internalCompaction=False, stressMask=7,
                                     goal1=-TARGET, goal2=-TARGET, goal3=-TARGET, thickness=-1)
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
        InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                        [Ip2_FrictMat_FrictMat_FrictPhys()],
                        [Law2_ScGeom_FrictPhys_CundallStrack()]),
        GlobalStiffnessTimeStepper(active=True, timeStepUpdateInterval=100, timestepSafetyCoefficient=0.8),
        triax,
        NewtonIntegrator(damping=DAMPING),
    ]
    t0 = time.time()
    while O.iter < MAX_COMPRESS_ITER:
        O.run(200, True)
        unb = utils.unbalancedForce()
        if not math.isnan(unb) and unb < 0.01 and abs(-triax.meanStress - TARGET) < 0.01 * TARGET:
            break
    set_friction(FRICTION_DEG)
    O.run(SETTLE, True)
    return placed, O.iter, time.time() - t0


def set_friction(deg):
    """Sphere friction for new contacts (material) and for every existing sphere-sphere contact; the
    walls' material keeps 0, so sphere-wall contacts stay frictionless (Ip2 takes the min of the two)."""
    O.materials[0].frictionAngle = math.radians(deg)
    t = math.tan(math.radians(deg))
    for i in O.interactions:
        if i.isReal and i.id1 >= 6 and i.id2 >= 6:
            i.phys.tangensOfFrictionAngle = t


def contact_friction_deg():
    """Friction angle of the sphere-sphere contacts (all equal; checked here rather than assumed)."""
    vals = set(round(math.degrees(math.atan(i.phys.tangensOfFrictionAngle)), 6)
               for i in O.interactions if i.isReal and i.id1 >= 6 and i.id2 >= 6)
    return vals.pop() if len(vals) == 1 else sorted(vals)


def sphere_contacts():
    return sum(1 for i in O.interactions if i.isReal and i.id1 >= 6 and i.id2 >= 6)


def main():
    cache = None
    if CACHE:
        os.makedirs(CACHE, exist_ok=True)
        cache = os.path.join(CACHE, "yade_bench_n%d_seed%d_phi%g.xml.bz2" % (N, SEED, COMPACT_FRICTION_DEG))
    if cache and os.path.exists(cache):
        O.load(cache)
        info = json.load(open(cache + ".json"))
        comp_iter, comp_sec = info["compress_iterations"], info["compress_seconds"]
    else:
        placed, comp_iter, comp_sec = build()
        if placed != N:
            sys.stderr.write("bench.py: makeCloud placed %d of %d spheres\n" % (placed, N))
        if cache:
            O.save(cache)
            json.dump({"compress_iterations": comp_iter, "compress_seconds": comp_sec}, open(cache + ".json", "w"))
    triax = triax_engine()
    n = sum(1 for b in O.bodies if b.isStandalone and b.dynamic)
    O.run(WARMUP, True)
    t0 = time.time()
    O.run(STEPS, True)
    sec = time.time() - t0
    nss = sphere_contacts()
    import yade.config
    res = {
        "code": "yade",
        "dim": 3,
        "n": n,
        "contacts_per_particle": 2.0 * nss / n,
        "steps": STEPS,
        "seconds": sec,
        "particle_steps_per_s": n * STEPS / sec,
        "threads": O.numThreads,
        "dt": O.dt,
        "mean_stress": -triax.meanStress,
        "unbalanced_force": utils.unbalancedForce(),
        "porosity": triax.porosity,
        "compress_iterations": comp_iter,
        "compress_seconds": comp_sec,
        "compact_friction_deg": COMPACT_FRICTION_DEG,
        "friction_deg": contact_friction_deg(),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "yade_version": getattr(yade.config, "version", "?"),
    }
    sys.stdout.flush()
    print(json.dumps(res))
    sys.stdout.flush()


main()
