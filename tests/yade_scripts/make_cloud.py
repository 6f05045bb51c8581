"""Make a random, non-overlapping sphere cloud and a parameter file for ``isotropic.py``.

Plain Python (standard library only): it needs neither YADE nor liquefy, so the same input
can be fed to both codes.

    python3 tests/yade_scripts/make_cloud.py --n 1000 --seed 1 --out /tmp/iso

writes ``/tmp/iso/spheres.txt`` (YADE ``ymport.text`` format: a ``#`` header, then ``x y z r``
per line, metres) and ``/tmp/iso/params.json`` (the box, the contact law, the target stress and
the output path, as ``isotropic.py`` reads them).

Radii are uniform in [rmin, rmax]. The cubic box is sized so that the spheres fill
``solid_fraction`` of it. Spheres are placed by random sequential addition, and every sphere lies
entirely inside the box.
"""

import argparse
import json
import math
import os
import random


def make_cloud(n, rmin, rmax, solid_fraction, seed, max_tries=2000):
    """Return (spheres, box_lo, box_hi).

    spheres: list of (x, y, z, r) tuples [m]. box_lo, box_hi: 3-lists [m].
    Raises RuntimeError if the cloud cannot be placed (solid_fraction too high).
    """
    rng = random.Random(seed)
    radii = sorted((rng.uniform(rmin, rmax) for _ in range(n)), reverse=True)
    vs = sum(4.0 / 3.0 * math.pi * r ** 3 for r in radii)
    side = (vs / solid_fraction) ** (1.0 / 3.0)
    lo, hi = [0.0, 0.0, 0.0], [side, side, side]
    cell = 2.0 * rmax
    nc = max(1, int(side / cell))
    cell = side / nc
    grid = {}
    placed = []
    for r in radii:  # largest first: easier to place
        for _ in range(max_tries):
            p = [rng.uniform(lo[k] + r, hi[k] - r) for k in range(3)]
            c = tuple(min(nc - 1, int(p[k] / cell)) for k in range(3))
            ok = True
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        for j in grid.get((c[0] + dx, c[1] + dy, c[2] + dz), ()):
                            q = placed[j]
                            d2 = (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2
                            if d2 < (r + q[3]) ** 2:
                                ok = False
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                grid.setdefault(c, []).append(len(placed))
                placed.append((p[0], p[1], p[2], r))
                break
        else:
            raise RuntimeError(
                f"could not place sphere {len(placed) + 1}/{n} after {max_tries} tries: "
                f"solid_fraction={solid_fraction} is too high for random addition (try <= 0.35)")
    rng.shuffle(placed)
    return placed, lo, hi


def write_spheres(path, spheres):
    with open(path, "w") as f:
        f.write("# x y z r  [m]  (YADE ymport.text format)\n")
        for x, y, z, r in spheres:
            f.write(f"{x:.12e} {y:.12e} {z:.12e} {r:.12e}\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--rmin", type=float, default=0.1e-3, help="min radius [m]")
    ap.add_argument("--rmax", type=float, default=0.2e-3, help="max radius [m]")
    ap.add_argument("--solid-fraction", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", required=True, help="output folder")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    spheres, lo, hi = make_cloud(a.n, a.rmin, a.rmax, a.solid_fraction, a.seed)
    sph = os.path.join(a.out, "spheres.txt")
    write_spheres(sph, spheres)
    params = {
        "spheres": os.path.abspath(sph),
        "output": os.path.abspath(os.path.join(a.out, "yade_result.json")),
        "box_lo": lo,
        "box_hi": hi,
        # the contact law written out (isotropic.py's DEFAULTS), so that the file alone says what both codes
        # run: isotropic.py runs in YADE's interpreter, and importing it here would need YADE and run it
        "young": 5e8,
        "poisson": 0.1,
        "friction_deg": 30.0,
        "density": 2660.0,
        "damping": 0.2,
        "target_stress": 1e5,
    }
    with open(os.path.join(a.out, "params.json"), "w") as f:
        json.dump(params, f, indent=2)
    print(json.dumps({"spheres": sph, "n": len(spheres), "box_lo": lo, "box_hi": hi}))


if __name__ == "__main__":
    main()
