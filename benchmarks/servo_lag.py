"""The lateral servo's stress error against the time step: a 300-disc drained biaxial test on one sample.

    python benchmarks/servo_lag.py

The sample (300 KFS discs, seed 2, compacted frictionless at 100 kPa, then friction 30 deg; as the
disc sample of tests/test_protocols.py) is prepared under each rule, and the test (sigma3 = 100 kPa,
6 % axial strain, I = 1e-3) runs on it with each rule's step, with YADE's servo alone
(``servo_follow = false``) and with the feed-forward of the walls' motion (the default). YADE's servo
lags a wall moving at v by a force error 0.2 k v dt / (1 - wall_damping), so without the feed-forward
the lateral stress strays from sigma3 (signed mean: the lag) in proportion to dt; with it the lag is
gone at either step (``liquefy/walls.py``), and what is left is the scatter of the instantaneous wall
force about sigma3 (std), which a servo that corrects within a few steps lets grow with the step.
"""
import sys
from pathlib import Path
import tempfile

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from liquefy import ContactModel, io, protocols  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.compression import cloud_simulation, isotropic_compression, with_friction  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402


def main():
    numba.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        for prep in ("bound", "per_axis"):
            Simulation.default_timestep_rule = prep
            sim = cloud_simulation(sample_radii(KFS, 300, 2, dim=2), 2, 2, with_friction(ContactModel(), 0.0))
            isotropic_compression(sim, 1e5)
            sim.model = ContactModel(params={"friction_deg": 30.0})
            isotropic_compression(sim, 1e5)
            io.save_state(sim, Path(tmp) / "disc.npz")
            for follow in (False, True):
                for rule in ("bound", "per_axis"):
                    s = io.load_state(Path(tmp) / "disc.npz")
                    s.timestep_rule, s.timestep_safety = rule, Simulation.TIMESTEP_SAFETY[rule]
                    s.dt = s.estimate_timestep()
                    h = protocols.get("drained_biaxial").run_on_sample(
                        s, {"sigma3": 1e5, "max_strain": 0.06, "servo_follow": follow}, outdir=None).history
                    e = h["s_lat1"] / 1e5 - 1.0
                    err = np.abs(e)
                    print(f"sample prepared with {prep:8s} servo {'+ feed-forward' if follow else 'YADE alone   '} "
                          f"test step {rule:8s} (dt {s.dt:.3g} s): lateral stress error max {err.max():.4f} "
                          f"mean {err.mean():.4f} (signed mean {e.mean():+.4f}, std {e.std():.4f}); q_peak {h['q'].max():.4g} Pa", flush=True)


if __name__ == "__main__":
    main()
