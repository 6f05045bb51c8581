"""Will it fit? Memory estimates checked before anything is allocated, and bounds on strings.

A run that cannot fit in memory should be refused in one line before it starts, not die after
minutes with a numpy ``ArrayMemoryError``. The estimates here are upper-bound-minded round
figures, not exact accounts:

* a particle costs :data:`BYTES_PER_PARTICLE` bytes, in 2D and 3D alike.
  ``python benchmarks/memory_estimates.py`` measured (after numba's one-time allocations):
  tracemalloc's peak while a cloud of 4000 is made and run 10 steps, 319 B a disc and 327 B a
  sphere; the arrays of a compacted sample of 400 (friction 0, the most contacts), 293 B a disc
  and 383 B a sphere. The estimate is the largest of these with a margin of 2.7: 1 kB;
* a study run costs :data:`BYTES_PER_DESIGN_POINT`: its design point and config (measured by the
  same script: 1.5 kB a run of a 2000-point Latin hypercube) and its result, whose thinned curves
  (:data:`liquefy.study.runs.MAX_CURVE_POINTS`, 600 points of 4 columns, as Python lists of floats
  at about 32 B an entry) take about 77 kB: 80 kB in all.

A check refuses when the estimate is larger than the machine's memory (:func:`machine_memory`:
``MemAvailable`` of /proc/meminfo where it exists, else the physical memory).
"""
from __future__ import annotations

import os

#: estimated bytes per particle of a running simulation (see the module doc)
BYTES_PER_PARTICLE = 1024
#: estimated bytes per run of a study (design point, config and result; see the module doc)
BYTES_PER_DESIGN_POINT = 80 * 1024
#: longest title, path or other string option accepted, in characters
MAX_TEXT = 1000


def machine_memory() -> int:
    """The memory a new allocation can use here [bytes]: ``MemAvailable`` of /proc/meminfo, else
    the physical memory (``os.sysconf``)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 1 << 62  # unknown: nothing is refused


def gib(nbytes: float) -> str:
    """``12.3 GiB`` (or MiB below one GiB)."""
    return f"{nbytes / 2**30:.3g} GiB" if nbytes >= 2**30 else f"{nbytes / 2**20:.3g} MiB"


def simulation_bytes(n: int) -> int:
    """Estimated memory of a simulation of ``n`` particles [bytes]."""
    return int(n) * BYTES_PER_PARTICLE


def check_fits(key: str, value, estimate: int, what: str = "") -> None:
    """ValueError ``key = value needs about X (estimate...), more than the Y of memory this machine
    has free`` when ``estimate`` [bytes] exceeds :func:`machine_memory`."""
    free = machine_memory()
    if estimate > free:
        raise ValueError(f"{key} = {value!r} needs about {gib(estimate)} of memory{f' ({what})' if what else ''}, "
                         f"more than the {gib(free)} this machine has available: make it smaller")


def check_particles(key: str, n: int, dim: int) -> None:
    """:func:`check_fits` of :func:`simulation_bytes` for ``key`` = ``n`` particles (``dim`` names
    them discs or spheres)."""
    check_fits(key, n, simulation_bytes(n),
               f"estimated at {BYTES_PER_PARTICLE} B a {'sphere' if dim == 3 else 'disc'}")


def check_text(key: str, value: str, limit: int = MAX_TEXT) -> str:
    """``value`` if it has at most ``limit`` characters, else ValueError naming ``key`` and the
    lengths (not the text)."""
    if isinstance(value, str) and len(value) > limit:
        raise ValueError(f"{key} is {len(value)} characters long; at most {limit} are allowed")
    return value
