"""Will it fit? Memory estimates checked before anything is allocated, and bounds on strings.

A run that cannot fit in memory should be refused in one line before it starts, not die after
minutes with a numpy ``ArrayMemoryError``. The estimates here are upper-bound-minded round
figures, not exact accounts:

* a particle costs :data:`BYTES_PER_PARTICLE` bytes: its own arrays (position, velocity, angular
  velocity, force, torque, radius, flags: about 150 B), its share of the contact arrays of a dense
  packing with the Verlet skin (about 10 candidate pairs, each two indices, up to 7 history
  columns, force and flags: about 1 kB in 3D) and of the cell list, plus the working copies of
  the generation of the cloud. tracemalloc of a 4000-particle cloud after 10 steps measured a peak
  of 6.4 kB per disc (the 2D cell grid of the loose cloud dominates) and 0.33 kB per sphere before
  compaction; the figures below leave room for the contacts of the packed state;
* a history row costs 8 B per column;
* a study design point costs :data:`BYTES_PER_DESIGN_POINT` (its run's config, a nested dict of
  a few hundred entries, and its row of the design matrix).

A check refuses when the estimate is larger than the machine's memory (:func:`machine_memory`:
``MemAvailable`` of /proc/meminfo where it exists, else the physical memory).
"""
from __future__ import annotations

import os

#: estimated bytes per particle of a running simulation, by dimension (see the module doc)
BYTES_PER_PARTICLE = {2: 8192, 3: 2048}
#: estimated bytes per design point of a study (config dict and design-matrix row)
BYTES_PER_DESIGN_POINT = 16384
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


def simulation_bytes(n: int, dim: int, history_rows: int = 0, history_columns: int = 16) -> int:
    """Estimated memory of a simulation of ``n`` particles in ``dim`` D recording ``history_rows``
    rows of ``history_columns`` columns [bytes]."""
    return int(n) * BYTES_PER_PARTICLE[3 if dim == 3 else 2] + 8 * int(history_rows) * int(history_columns)


def check_fits(key: str, value, estimate: int, what: str = "") -> None:
    """ValueError ``key = value needs about X (estimate...), more than the Y of memory this machine
    has free`` when ``estimate`` [bytes] exceeds :func:`machine_memory`."""
    free = machine_memory()
    if estimate > free:
        raise ValueError(f"{key} = {value!r} needs about {gib(estimate)} of memory{f' ({what})' if what else ''}, "
                         f"more than the {gib(free)} this machine has available: make it smaller")


def check_particles(key: str, n: int, dim: int, history_rows: int = 0) -> None:
    """:func:`check_fits` of :func:`simulation_bytes` for ``key`` = ``n`` particles."""
    check_fits(key, n, simulation_bytes(n, dim, history_rows),
               f"estimated at {BYTES_PER_PARTICLE[3 if dim == 3 else 2]} B a {'sphere' if dim == 3 else 'disc'}")


def check_text(key: str, value: str, limit: int = MAX_TEXT) -> str:
    """``value`` if it has at most ``limit`` characters, else ValueError naming ``key`` and the
    lengths (not the text)."""
    if isinstance(value, str) and len(value) > limit:
        raise ValueError(f"{key} is {len(value)} characters long; at most {limit} are allowed")
    return value
