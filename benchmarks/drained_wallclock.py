"""Wall clock and CPU time of one 1000-sphere KFS drained triaxial test, on one prepared sample.

    python benchmarks/drained_wallclock.py [--n 1000] [--sample PATH] [--max-strain 0.25] [--rule per_axis]

The sample (KFS curve, up-scaling 10, seed 1, compacted frictionless at 100 kPa, then settled
with the report's law: linear + Coulomb 30 deg + rolling 0.15 / 0.5) is prepared once and saved
at ``--sample`` (default $TMPDIR/drained_wallclock_N.npz); every later run loads the same file, so
runs of different code versions (the script imports the checkout it lies in: copy it into another
checkout to time that one) time the same test on the same fabric. The test (sigma3 = 100 kPa, I = 1e-3, one
thread) takes the step of ``--rule`` (default: the code's default rule). Prints one JSON line: dt,
steps, wall clock and CPU time of the test, q_peak and the mean |lateral stress error|.
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import liquefy  # noqa: E402
from liquefy import ContactModel, io  # noqa: E402
from liquefy.sample import prepare_sample  # noqa: E402
from liquefy.simulation import Simulation  # noqa: E402

LAW = ContactModel(rolling="rolling", params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0,
                                              "rolling_stiffness": 0.15, "rolling_coefficient": 0.5})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--sample", default=None)
    ap.add_argument("--max-strain", type=float, default=0.25)
    ap.add_argument("--rule", choices=sorted(Simulation.TIMESTEP_SAFETY), default=None,
                    help="the test's time-step rule (default: the code's default rule)")
    a = ap.parse_args(argv)
    from src3d.triaxial import drained_triaxial
    numba.set_num_threads(1)
    path = Path(a.sample or Path(tempfile.gettempdir()) / f"drained_wallclock_{a.n}.npz")
    if not path.exists():
        sim, _ = prepare_sample(3, a.n, 1e5, LAW, seed=1, scale=10.0, compaction_friction_deg=0.0)
        io.save_state(sim, path)
    sim = io.load_state(path)
    # the saved state keeps the rule it was prepared with; the test takes this code's default
    sim.timestep_rule = a.rule or Simulation.default_timestep_rule
    sim.timestep_safety = Simulation.TIMESTEP_SAFETY[sim.timestep_rule]
    sim.run(1)  # compile outside the timing
    wall, cpu = time.perf_counter(), time.process_time()
    res = drained_triaxial(sim, 1e5, max_strain=a.max_strain, inertial_number=1e-3, progress=False,
                           save_final_state=False)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    h = res.history
    err = np.abs(0.5 * (h["s_lat1"] + h["s_lat2"]) / 1e5 - 1.0)
    print(json.dumps({"code": str(Path(liquefy.__file__).parents[1]), "n": a.n, "dt": sim.dt,
                      "rule": sim.timestep_rule, "steps": res.steps, "wall_s": round(wall, 1),
                      "cpu_s": round(cpu, 1), "q_peak": float(h["q"].max()), "lateral_error_mean": float(err.mean()),
                      "load": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
