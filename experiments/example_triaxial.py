"""Example: a drained triaxial test on spheres from the Python API only.

250 spheres of the up-scaled KFS grading are prepared at a relative density ID0 = 0.7 against
their own e_min / e_max at 100 kPa (two isotropic compressions at 0 and 60 deg of friction find
those, then the friction is lowered until the porosity is reached, REFD), and sheared at
sigma3 = 100 kPa to 10 % axial strain with the report's Table 1 law (rolling resistance included).
Writes OUTDIR (default out/example_triaxial): limits.json and sample.npz (reused by the next run),
run/history.csv, run/snapshots/, run/meta.json, run/final_state.npz, run/triaxial.png.

Run (from a checkout without pip install: PYTHONPATH=. first):
    python experiments/example_triaxial.py [--out DIR] [--n N] [--strain S]
From a config: liquefy run experiments/triaxial_tmd17.toml (keys: liquefy keys triaxial).
"""
import argparse
from pathlib import Path

from liquefy import ContactModel
from liquefy.sample import prepare_sample
from src3d.triaxial import drained_triaxial


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/example_triaxial")
    ap.add_argument("--n", type=int, default=250, help="number of spheres")
    ap.add_argument("--strain", default="10 %", help='axial strain at the end, e.g. "10 %" or 0.1')
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    model = ContactModel(rolling="rolling", params={"young": "500 MPa", "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                                    "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})
    sim, info = prepare_sample(3, a.n, "100 kPa", model, seed=1, ID0=0.7, limits_cache=out / "limits.json",
                               cache=out / "sample.npz", own_cache=True, log=print)
    print(f"sample: {info}")
    res = drained_triaxial(sim, "100 kPa", max_strain=a.strain, outdir=out / "run", overwrite=True, plot=True)
    k = res.q.argmax()
    print(f"peak q = {res.q[k] / 1e3:.1f} kPa at eps_a = {100 * res.eps_a[k]:.2f} %; eps_v at the end "
          f"{100 * res.eps_v[-1]:.2f} % (contraction > 0); {res.steps} steps in {res.wallclock_s:.1f} s; "
          f"figure {out / 'run' / 'triaxial.png'}")
    return res


if __name__ == "__main__":
    main()
