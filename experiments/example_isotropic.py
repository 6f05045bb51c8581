"""Example: isotropic compression and the limit void ratios from the Python API only.

A seeded cloud of 300 discs of the up-scaled KFS grading is compressed by servo walls to
100 kPa with 20 deg of contact friction; then e_min / e_max of the same grading (compressions at
0 and 60 deg of friction, report section 3.1.1) at 50 and 100 kPa give the sample's relative
density ID = (e_max - e) / (e_max - e_min). Writes OUTDIR (default out/example_isotropic):
compression/{history.csv, meta.json, final_state.npz, compression.png} and
limits/{history.csv, meta.json, limits.png}.

Run (from a checkout without pip install: PYTHONPATH=. first):
    python experiments/example_isotropic.py [--out DIR] [--n N]
From a config: [test] kind = "isotropic_compression" or "limit_void_ratios" (liquefy keys KIND).
"""
import argparse
from pathlib import Path

from liquefy import ContactModel
from liquefy.gsd import KFS, sample_radii
from liquefy.compression import cloud_simulation, isotropic_compression
from liquefy.limits import limit_void_ratio_curve


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/example_isotropic")
    ap.add_argument("--n", type=int, default=300, help="number of discs")
    a = ap.parse_args(argv)
    out = Path(a.out)
    radii = sample_radii(KFS, a.n, 1, scale=10.0, dim=2)  # (n,) [m]
    sim = cloud_simulation(radii, 2, 1, ContactModel(params={"friction_deg": 20.0}))
    res = isotropic_compression(sim, "100 kPa", outdir=out / "compression", plot=True, overwrite=True)
    print(f"compressed: {'converged' if res.converged else 'NOT converged'}, p = {res.p / 1e3:.1f} kPa, "
          f"e = {res.void_ratio:.4f} after {res.steps} steps")
    limits = limit_void_ratio_curve(radii, 2, ["50 kPa", "100 kPa"], seed=1, outdir=out / "limits", plot=True,
                                    overwrite=True)
    for lim in limits:
        print(f"{lim.pressure / 1e3:g} kPa: e_min = {lim.e_min:.4f}, e_max = {lim.e_max:.4f}")
    print(f"ID of the compressed sample at 100 kPa = {limits[-1].relative_density(res.void_ratio):.2f}; "
          f"figures {out / 'compression' / 'compression.png'}, {out / 'limits' / 'limits.png'}")
    return res, limits


if __name__ == "__main__":
    main()
