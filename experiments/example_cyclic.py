"""Example: a constant-volume cyclic biaxial test (stress cycles) from the Python API only.

200 discs of the up-scaled KFS grading are compressed to p0 = 30 kPa with 10 deg of contact
friction (a medium-dense sample), then cycled at q_amp = 10 kPa for at most 10 cycles. Writes
OUTDIR (default out/example_cyclic): history.csv, snapshots/, meta.json, sample.npz (the prepared
sample, reused by the next run) and cyclic.png (stress path, loops, p/p0 against cycles).

Run (from a checkout without pip install: PYTHONPATH=. first):
    python experiments/example_cyclic.py [--out DIR] [--n N] [--cycles C]
The same test from a config: liquefy run experiments/cyclic_stress.toml (keys: liquefy keys cyclic_biaxial).
"""
import argparse
from pathlib import Path

from liquefy import ContactModel
from liquefy.cyclic import cyclic_biaxial
from liquefy.sample import make_sample


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/example_cyclic")
    ap.add_argument("--n", type=int, default=200, help="number of discs")
    ap.add_argument("--cycles", type=float, default=10.0, help="most cycles")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    # the test's contact law: linear + Coulomb, E_c = 500 MPa, ks/kn = 0.1, 30 deg (the report's)
    model = ContactModel(params={"young": "500 MPa", "stiffness_ratio": 0.1, "friction_deg": 30.0})
    sim = make_sample(2, a.n, "30 kPa", seed=1, model=model, compaction_friction_deg=10.0,
                      cache=out / "sample.npz", own_cache=True, log=print)
    print(f"sample: {sim.prepared}")
    res = cyclic_biaxial(sim, mode="stress", q_amp="10 kPa", max_cycles=a.cycles, post_cycles=2.0,
                         outdir=out / "run", overwrite=True, plot=True)
    liq = (f"initial liquefaction after {res.cycles_to_liquefaction:.2f} cycles" if res.liquefied
           else "no initial liquefaction")
    print(f"{liq}; {res.cycles_done:.2f} cycles in {res.wallclock_s:.1f} s (stopped because: {res.stopped_because}); "
          f"figure {out / 'run' / 'cyclic.png'}")
    return res


if __name__ == "__main__":
    main()
