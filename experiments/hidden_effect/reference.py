"""What the right answer scores: the hidden model itself (make_data.HIDDEN), run on the model under
test's seeds, in the error units of the walk-through (noise from the starting model's seeds).
Its calibration and validation errors are the floor the calibrated model is compared against:
a calibrated error below it is fitting the data's own packing noise.

    python experiments/hidden_effect/reference.py [DATA] [CACHE]   # defaults out/hidden_effect/data, out/hidden_effect/cache
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_data import HIDDEN  # noqa: E402

from liquefy.calibrate import loop  # noqa: E402


def main() -> None:
    data = Path(sys.argv[1] if len(sys.argv) > 1 else "out/hidden_effect/data")
    cache = Path(sys.argv[2] if len(sys.argv) > 2 else "out/hidden_effect/cache")
    here = Path(__file__).resolve().parent
    lp = loop.Loop.open(here / "MODEL.toml", data / "MEASUREMENTS.toml", cache.parent / "reference", cache=cache,
                        workers=2, progress=False)
    loop._start(lp)
    cal, val = lp.keys("calibration"), lp.keys("validation")
    per_seed = lp.evaluate_one(HIDDEN, lp.measurements.tests, what="the hidden model")
    mean = lp.mean_features(per_seed, cal + val)
    print(f"hidden model {HIDDEN['params']} on the model's seeds: error_total {lp.errors(mean, cal):.4g} over "
          f"{len(cal)} residuals, validation_error {lp.errors(mean, val):.4g}")
    lp.executor.close()


if __name__ == "__main__":
    main()
