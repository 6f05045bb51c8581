"""ID of 200 KFS spheres compacted at 4, 8, 12 and 25 deg against the e_min / e_max of the same radii and
cloud, per seed
(tests/test_prepare.py::test_samples_between_limits_have_ID_in_unit_interval is seed 3):

    python benchmarks/id_between_limits.py 1 2 3 4 5 6
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numba  # noqa: E402

from liquefy import ContactModel  # noqa: E402
from liquefy.gsd import KFS, sample_radii  # noqa: E402
from liquefy.compression import cloud_simulation, isotropic_compression, with_friction  # noqa: E402
from liquefy.limits import limit_void_ratios  # noqa: E402

numba.set_num_threads(1)
MODEL = ContactModel(params={"young": 5e8, "stiffness_ratio": 0.1, "friction_deg": 30.0})
for seed in [int(s) for s in sys.argv[1:]]:
    r = sample_radii(KFS, 200, seed)
    lim = limit_void_ratios(r, 3, 1e5, seed=seed, model=MODEL)
    ids = []
    for f in (4.0, 8.0, 12.0, 25.0):
        sim = cloud_simulation(r, 3, seed, with_friction(MODEL, f))
        res = isotropic_compression(sim, 1e5, limits=lim)
        ids.append(f"{f:g}:{res.ID:.3f}")
    print(f"seed {seed}: e_min {lim.e_min:.4f} e_max {lim.e_max:.4f} ID " + " ".join(ids), flush=True)
