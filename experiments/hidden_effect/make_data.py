"""Data for the hidden-effect walk-through: drained biaxial tests (2D, 400 discs) made by liquefy
with rolling resistance switched on, on a packing (seed 101) the model under test never uses.

    python experiments/hidden_effect/make_data.py [OUT]       # default out/hidden_effect/data
    liquefy diagnose  experiments/hidden_effect/MODEL.toml OUT/MEASUREMENTS.toml --out out/hidden_effect/diagnose
    liquefy calibrate experiments/hidden_effect/MODEL.toml OUT/MEASUREMENTS.toml --add rolling --out out/hidden_effect/calibrate
"""
import sys

from liquefy.calibrate.synthetic import write_measurements

HIDDEN = {"normal": "linear", "rolling": "rolling",
          "params": {"friction_deg": 25.0, "rolling_stiffness": 0.5, "rolling_coefficient": 0.3}}
TESTS = [{"name": f"s{p}", "kind": "drained_biaxial", "sigma3": p * 1e3, "compaction_friction_deg": 10.0,
          "role": "validation" if p == 100 else "calibration"} for p in (50, 200, 100)]

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "out/hidden_effect/data"
    path = write_measurements(out, HIDDEN, TESTS, n=400, seed=101, engine={"threads": 1},
                              loading={"inertial_number": 2e-3, "max_strain": 0.1},
                              title="drained biaxial tests with hidden rolling resistance")
    print(path)
