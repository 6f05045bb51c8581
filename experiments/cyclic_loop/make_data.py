"""Data for the cyclic hidden-effect proof: constant-volume cyclic biaxial tests (2D) made by liquefy with
rolling resistance switched on, on another packing than the model's (150 discs, seed 1001; the model has
100 discs on seeds 1-6), and the loop on them.

    python experiments/cyclic_loop/make_data.py [--design small|large] [OUT]   # default out/cyclic_loop/<design>/data
    liquefy diagnose  experiments/cyclic_loop/MODEL.toml OUT/MEASUREMENTS.toml --out out/cyclic_loop/<design>/diagnose
    liquefy calibrate experiments/cyclic_loop/MODEL.toml OUT/MEASUREMENTS.toml --add rolling --out out/cyclic_loop/<design>/calibrate

The tests: p0 = 30 kPa, the main job's medium preparation (compaction friction 10 deg), stress cycles;
hidden: rolling stiffness 0.5 and coefficient 0.1 beside friction 30 deg (the middle of the
identification benchmark's dose-response). Two designs, both kept:
* ``small``: q_amp = 8 and 12 kPa (calibration), 10 kPa (validation), the main job's amplitude range. It
  was fixed first, from a probe of the data at coefficients 0.03, 0.1 and 0.3 (none of them liquefied
  within 15 cycles, r_u at most 0.08).
* ``large``: q_amp = 20 and 25 kPa (calibration), 16 kPa (validation), chosen after the loop called the
  small design adequate (a stiffer friction angle alone keeps the model from liquefying there): at these
  amplitudes a probe showed the model without rolling liquefying at friction 60 deg while the data,
  with rolling, built up r_u 0.55 without liquefying.
"""
import argparse

from liquefy.calibrate.synthetic import write_measurements

HIDDEN = {"normal": "linear", "rolling": "rolling",
          "params": {"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                     "rolling_stiffness": 0.5, "rolling_coefficient": 0.1}}
DESIGNS = {"small": (8, 12, 10), "large": (20, 25, 16)}   # calibration, calibration, validation q_amp [kPa]
LOADING = {"inertial_number": 1e-4, "max_cycles": 15, "post_cycles": 1}


def tests(design: str) -> list[dict]:
    qs = DESIGNS[design]
    return [{"name": f"q{q}", "kind": "cyclic_biaxial", "p0": 30e3, "q_amp": q * 1e3, "mode": "stress",
             "compaction_friction_deg": 10.0, "role": "validation" if q == qs[-1] else "calibration"} for q in qs]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design", choices=sorted(DESIGNS), default="small")
    ap.add_argument("out", nargs="?")
    a = ap.parse_args()
    out = a.out or f"out/cyclic_loop/{a.design}/data"
    path = write_measurements(out, HIDDEN, tests(a.design), n=150, seed=1001, engine={"threads": 1}, loading=LOADING,
                              title=f"cyclic biaxial tests with hidden rolling resistance ({a.design} amplitudes)")
    print(path)
