"""Issue 14's table: peak strength of samples born from a jittered lattice and from a random cloud.

1000 spheres with diameters uniform in [0.04, 0.075] m (Cu ~ 1.5; radii drawn with the cloud's
seed), compacted by radius growth and friction lowering (REFD: growth at 30 deg, then friction x 0.95
per step, :func:`liquefy.refd.compress_to_porosity`) to e0 = 0.761 at 100 kPa, settled with the
test law (linear, E_c 5e8 Pa, nu_c 0.1, friction 30 deg, no rolling resistance; damping 0.2), then
drained triaxial compression at sigma3 = 100 kPa to 20 % axial strain (I = 1e-3).

Two starting clouds, everything else equal:
  lattice   :func:`liquefy.packing.jittered_lattice_cloud` (the cloud of every sample before issue 14)
  random    :func:`liquefy.packing.random_cloud` (random sequential insertion, the default now)

Prints a markdown table (peak q [kPa], phi_peak [deg], e0, the compaction friction at the end, and
the bond-orientational order Q4 / Q6 of the prepared sample from :mod:`fabric.order`) and writes
OUT/table.md, OUT/results.json and each prepared sample (OUT/<cloud>_s<seed>.npz).

    PYTHONPATH=. python experiments/cloud_strength_table.py [--lattice-seeds 1 2] [--random-seeds 1 2 3 4 5]
        [--method growth|servo]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import fabric
from liquefy import io, measure
from liquefy.laws import ContactModel
from liquefy.packing import cloud_porosity, jittered_lattice_cloud, random_cloud
from liquefy.compression import isotropic_compression
from liquefy.refd import compress_to_porosity
from liquefy.simulation import Simulation
from liquefy.state import Particles
from liquefy.walls import Walls
from src3d import kfs
from src3d.triaxial import drained_triaxial

HERE = Path(__file__).resolve().parent
CLOUDS = {"lattice": jittered_lattice_cloud, "random": random_cloud}
N, D_MIN, D_MAX = 1000, 0.04, 0.075
E0, P0, MAX_STRAIN = 0.761, 1e5, 0.20
SOLID_FRACTION_END = 0.60  # growth: the cloud starts scaled so that the radii end near their size


def make_cloud_sim(cloud: str, seed: int, model: ContactModel, method: str = "growth") -> Simulation:
    """The cloud ``cloud`` of N spheres (radii from ``seed``) in a box of walls; for ``growth`` the
    whole cloud is scaled down so that the radii end near their size (as compression.cloud_simulation)."""
    r0 = np.random.default_rng(seed).uniform(D_MIN / 2, D_MAX / 2, N)
    x, r, lo, hi = CLOUDS[cloud](r0, 3, seed)
    f = ((1.0 - cloud_porosity(r, lo, hi, 3)) / SOLID_FRACTION_END) ** (1.0 / 3.0) if method == "growth" else 1.0
    return Simulation(Particles.create(x * f, r * f, 2660.0), Walls.box(lo * f, hi * f), model, damping=0.2,
                      skin=0.2 * float(r0.mean()))


def order_of(sim) -> dict:
    c = measure.contact_table(sim)
    return fabric.bond_order(sim.particles.positions, c["ids"], radii=sim.particles.radius)


def run_one(cloud: str, seed: int, out: Path, method: str = "growth") -> dict:
    test = ContactModel(params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0})
    t = time.perf_counter()
    sim = make_cloud_sim(cloud, seed, test, method)
    res = compress_to_porosity(sim, P0, E0 / (1.0 + E0), friction_start_deg=30.0, method=method)
    if not res.converged:
        raise RuntimeError(f"{cloud} seed {seed}: REFD did not reach e0 = {E0}: {res}")
    friction_end = res.friction_deg
    sim.model = test
    res = isotropic_compression(sim, P0)
    if not res.converged:
        raise RuntimeError(f"{cloud} seed {seed}: did not settle at {P0:g} Pa with the test law: {res}")
    io.save_state(sim, out / f"{cloud}_s{seed}.npz")
    order = order_of(sim)
    t_prep = time.perf_counter() - t
    tri = drained_triaxial(sim, P0, max_strain=MAX_STRAIN, inertial_number=1e-3, progress=False,
                           save_final_state=False)
    feat = kfs.drained_features(tri)
    return {"cloud": cloud, "seed": seed, "e0": res.void_ratio, "compaction_friction_deg": friction_end,
            "Z0": res.coordination, "q_peak_kPa": feat["q_peak"] / 1e3, "phi_peak_deg": feat["phi_peak_deg"],
            "eps_a_peak": feat["eps_a_peak"], "phi_end_deg": feat["phi_end_deg"],
            "Q4": order["Q4"], "Q6": order["Q6"], "Q4_local": order["Q4_local"], "Q6_local": order["Q6_local"],
            "prepare_s": t_prep, "triaxial_s": tri.wallclock_s}


def table(rows) -> str:
    head = ("| starting cloud | seed | e0 | compaction friction [deg] | peak q [kPa] | phi_peak [deg] | "
            "Q4 | Q6 | mean local Q6 |\n|---|---|---|---|---|---|---|---|---|\n")
    body = "".join(f"| {r['cloud']} | {r['seed']} | {r['e0']:.4f} | {r['compaction_friction_deg']:.3g} | "
                   f"{r['q_peak_kPa']:.1f} | {r['phi_peak_deg']:.2f} | {r['Q4']:.3f} | {r['Q6']:.3f} | "
                   f"{r['Q6_local']:.3f} |\n" for r in rows)
    summary = ""
    for cloud in CLOUDS:
        sel = [r for r in rows if r["cloud"] == cloud]
        if sel:
            q = [r["q_peak_kPa"] for r in sel]
            phi = [r["phi_peak_deg"] for r in sel]
            summary += (f"\n{cloud}: {len(sel)} seeds, peak q {min(q):.1f}-{max(q):.1f} kPa "
                        f"(mean {np.mean(q):.1f}), phi_peak {min(phi):.2f}-{max(phi):.2f} deg "
                        f"(mean {np.mean(phi):.2f})")
    return head + body + summary + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lattice-seeds", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--random-seeds", type=int, nargs="*", default=[1, 2, 3, 4, 5])
    ap.add_argument("--method", choices=("growth", "servo"), default="growth",
                    help="compaction: radius growth (the issue's recipe) or servo walls")
    ap.add_argument("--out", default=None, help="output folder (default experiments/out/cloud_strength_<method>)")
    a = ap.parse_args()
    out = Path(a.out) if a.out else HERE / "out" / f"cloud_strength_{a.method}"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for cloud, seeds in (("lattice", a.lattice_seeds), ("random", a.random_seeds)):
        for s in seeds:
            rows.append(run_one(cloud, s, out, a.method))
            r = rows[-1]
            print(f"{cloud} seed {s}: e0 {r['e0']:.4f}, q_peak {r['q_peak_kPa']:.1f} kPa, phi_peak "
                  f"{r['phi_peak_deg']:.2f} deg, Q6 {r['Q6']:.3f} ({r['prepare_s']:.0f} + {r['triaxial_s']:.0f} s)",
                  flush=True)
            (out / "results.json").write_text(json.dumps(rows, indent=2))
    md = table(rows)
    (out / "table.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
