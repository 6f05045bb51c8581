"""The same seed gives the same sample on any machine: numba compiles every kernel for the CPU it
runs on, and the results must not depend on which one (numba_options: no fastmath, so no FMA
contraction on a CPU that has FMA and none on one that lacks it)."""
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from liquefy.packing import random_cloud

ROOT = Path(__file__).resolve().parents[1]

# RSA alone and RSA + growth (the overlap-removal sweeps), discs and spheres
CLOUDS = ((2, 0.3), (2, 0.7), (3, 0.15), (3, 0.45))

SCRIPT = """
import hashlib, sys
import numpy as np
from liquefy.packing import random_cloud
for dim, phi in {clouds!r}:
    x, r, lo, hi = random_cloud(np.random.default_rng(1).uniform(0.8e-3, 1.2e-3, 300), dim, seed=4, gap=0.0,
                                solid_fraction=phi)
    print(hashlib.sha256(x.tobytes() + r.tobytes()).hexdigest())
"""


def _digests():
    out = []
    for dim, phi in CLOUDS:
        x, r, lo, hi = random_cloud(np.random.default_rng(1).uniform(0.8e-3, 1.2e-3, 300), dim, seed=4, gap=0.0,
                                    solid_fraction=phi)
        out.append(hashlib.sha256(x.tobytes() + r.tobytes()).hexdigest())
    return out


def test_the_cloud_is_the_same_bit_for_bit_compiled_for_another_cpu(tmp_path):
    """The packing kernels compiled for a generic x86-64 (or generic CPU of this architecture: no
    FMA, no AVX; numba's NUMBA_CPU_NAME) in a fresh cache give the clouds of this process, compiled
    for this CPU, bit for bit. With fastmath 'contract' and 'arcp' every one of these four clouds
    differed on an FMA machine (AMD EPYC, numba 0.68.1)."""
    env = dict(os.environ, NUMBA_CPU_NAME="generic", NUMBA_CACHE_DIR=str(tmp_path / "numba_cache"),
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    env.pop("NUMBA_CPU_FEATURES", None)
    if os.environ.get("NUMBA_CPU_NAME") == "generic":  # this process is the generic one: the other is the host
        env.pop("NUMBA_CPU_NAME")
    r = subprocess.run([sys.executable, "-c", SCRIPT.format(clouds=CLOUDS)], env=env, cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == _digests()
