"""liquefy: discrete element method for sand, from sample preparation to cyclic liquefaction.

Public entry points (each one's docstring gives its units and shapes)::

    from liquefy import Particles, Walls, ContactModel, Simulation, measure, io
    from liquefy.sample import make_sample, prepare_sample   # KFS cloud -> isotropic compression;
                                                       #   sim.prepared: e0, porosity, ID (SampleInfo)
    from liquefy.gsd import KFS, sample_radii          # the KFS sieve curve, seeded radii
    from liquefy.compression import cloud_simulation, isotropic_compression
    from liquefy.limits import limit_void_ratio_curve
                                                       # a cloud in a box; its compression; e_min / e_max
    from liquefy.cyclic import cyclic_biaxial          # 2D constant-volume cyclic test
    from src3d.triaxial import drained_triaxial        # drained triaxial (3D) / biaxial (2D) test
    from liquefy.plots import cyclic_figure, compression_figure, limits_figure   # the figures
    from liquefy import protocols                      # protocols.get(kind): every test kind by name
    from liquefy import units                          # units.to_unit("100 kPa", "Pa") -> 1e5
    import fabric                                      # fabric.describe(fabric.load_snapshot(path))

Every test function takes ``plot=True`` (the figure into its output folder) and returns a result
with ``.plot(path)``; strings with units work wherever a number with a unit does
(``drained_triaxial(sim, "100 kPa")``, ``cyclic_biaxial(sim, mode="strain", gamma_amp="0.08 %")``).
``experiments/example_cyclic.py``, ``example_triaxial.py`` and ``example_isotropic.py`` run one
test each with only these entry points. The config keys of every test kind: ``liquefy keys KIND``.

Every test runs on one driver (:mod:`liquefy.driver`); the engine package imports no protocol
package: :mod:`liquefy.protocols` imports the module of a kind when the kind is asked for.
"""
from .cache_folder import use_user_cache as _use_user_cache

_use_user_cache()  # before any kernel is defined: numba picks a function's cache folder then

import numba as _numba  # noqa: E402

# The engine calls short parallel kernels thousands of times per second from inside a compiled
# loop. OpenMP handles that in microseconds; TBB (picked by default when the tbb wheel is
# installed) took ~20 ms per step on two cores, so it goes last.
_numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

from .laws import ContactModel  # noqa: E402
from .simulation import Simulation  # noqa: E402
from .state import Particles  # noqa: E402
from .walls import Walls  # noqa: E402
from . import io, measure  # noqa: E402

__all__ = ["ContactModel", "Simulation", "Particles", "Walls", "io", "measure"]
