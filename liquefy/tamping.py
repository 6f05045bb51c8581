"""Loose, metastable samples: a moist-tamping analogue (under-compaction with a temporary cohesion).

Laboratories make their loosest sand samples by moist tamping: damp sand, held together by capillary
menisci at the grain contacts, is placed and lightly tamped, so that it stands at a void ratio no
dry deposition reaches; saturation removes the menisci, and the honeycomb fabric survives at low
confining stress, to collapse (contract, liquefy) when sheared. The DEM analogue here follows the
idea of Jiang et al. (1998, Computers and Geotechnics 23:197; under-compaction with a temporary
inter-particle cohesion; the paper's exact procedure, its layering and its parameter values were not
checked here):

1. **Moist compaction.** The seeded cloud of :func:`liquefy.compression.cloud_simulation` is compressed
   isotropically to a low ``tamping_pressure`` with the test law plus a capillary-like cohesion: the
   ``bond`` cohesion effect (:mod:`liquefy.effects.bond`, YADE's fragile CohFrictPhys) with normal and
   shear strength ``tamping_cohesion`` [Pa], and every contact that touches is bonded after every block
   (a meniscus forms at first touch; a bond that breaks forms again when its grains touch again).
2. **Saturation.** The cohesion is removed (the test law alone: every bond is gone) and the sample is
   compressed to p0 with the test law, then left to reach a quasi-static state there
   (:func:`liquefy.compression.isotropic_compression`).

The density is set by ``tamping_cohesion`` against ``tamping_pressure`` (the strength of a bond
against the contact force at the tamping stress: more cohesion, a looser honeycomb) and by the test
friction, which holds the honeycomb once the cohesion is gone. One layer: the sample is compacted as a
whole, not in layers. Units: SI (Pa). One code path for discs and spheres.

:func:`moist_tamp` does both steps on a cloud; :func:`liquefy.sample.prepare_sample` calls it for
``preparation = "moist_tamping"`` (config key ``[sample] preparation``, with ``tamping_pressure`` and
``tamping_cohesion``; the same keys in MEASUREMENTS.toml test conditions).
"""
from __future__ import annotations

import math

from .driver import run_protocol
from .errors import check_range
from .laws import ContactModel
from .options import option
from .compression import CompressionResult, IsotropicCompression, IsotropicCompressionTest, isotropic_compression

#: the preparations :func:`liquefy.sample.prepare_sample` knows: "compaction" (isotropic compression at a
#: friction, :mod:`liquefy.compression`, or by REFD, :mod:`liquefy.refd`), "moist_tamping" (this module)
#: and "air_pluviation" (:mod:`liquefy.pluviation`)
PREPARATIONS = ("compaction", "moist_tamping", "air_pluviation")
#: default tamping stress as a fraction of p0 [-] and cohesion as a multiple of the tamping stress [-]
TAMPING_PRESSURE_RATIO = 0.1
TAMPING_COHESION_RATIO = 10.0


# the [sample] keys of every kind that prepares its sample (the same in MEASUREMENTS.toml test conditions):
# one definition, so that the kinds cannot drift apart
def preparation_option():
    return option("compaction", choices=PREPARATIONS,
                  doc="compaction: isotropic compression at compaction_friction_deg (or REFD to ID0 / porosity); "
                      "moist_tamping: the loose analogue of liquefy.tamping (a temporary cohesion, then p0 without it); "
                      "air_pluviation: dry grains rained under gravity from pluviation_height (liquefy.pluviation), "
                      "then p0")


def tamping_pressure_option():
    return option(None, type=float, low=0.0, low_open=True, unit="Pa",
                  doc=f"moist tamping: stress of the cohesive compaction (None: {TAMPING_PRESSURE_RATIO:g} p0)")


def tamping_cohesion_option():
    return option(None, type=float, low=0.0, low_open=True, unit="Pa",
                  doc=f"moist tamping: strength of the temporary bonds (None: {TAMPING_COHESION_RATIO:g} x tamping_pressure)")


def tamping_model(model: ContactModel, cohesion: float) -> ContactModel:
    """The test law ``model`` with the ``bond`` cohesion of normal and shear strength ``cohesion`` [Pa]."""
    check_range("tamping_cohesion", cohesion, 0.0, math.inf, low_open=True, high_open=True)
    if model.cohesion != "none":
        raise ValueError(f"moist tamping adds its own temporary cohesion: the test law must have cohesion = 'none', "
                         f"got {model.cohesion!r}")
    return model.with_effect("cohesion", "bond", normal_cohesion=cohesion, shear_cohesion=cohesion)


def moist_tamp(sim, p0: float, model: ContactModel, *, tamping_pressure: float | None = None,
               tamping_cohesion: float | None = None, method: str = "servo", limits=None,
               progress=None) -> tuple[CompressionResult, CompressionResult]:
    """Moist-tamping analogue on a cloud ``sim`` (module docstring): compress to ``tamping_pressure`` [Pa]
    (default :data:`TAMPING_PRESSURE_RATIO` x p0) with ``model`` plus a cohesion of ``tamping_cohesion``
    [Pa] (default :data:`TAMPING_COHESION_RATIO` x the tamping pressure) re-formed on every touching
    contact after every block, then remove it and compress to ``p0`` [Pa] with ``model``.

    Returns (the moist compaction's result, the saturated compression's result); the sample ends
    stress-controlled at p0 with ``sim.model = model``. Raises ValueError for a tamping pressure not
    below p0 or a cohesion <= 0, RuntimeError naming the step that did not reach a quasi-static state.
    """
    pt = TAMPING_PRESSURE_RATIO * p0 if tamping_pressure is None else float(tamping_pressure)
    check_range("tamping_pressure", pt, 0.0, p0, low_open=True, high_open=True)
    c = TAMPING_COHESION_RATIO * pt if tamping_cohesion is None else float(tamping_cohesion)
    sim.model = tamping_model(model, c)
    test = IsotropicCompressionTest(IsotropicCompression(target=pt, method=method), progress, limits)
    # menisci form at first touch: bond every touching contact after each block
    moist = run_protocol(sim, test, None, interrupt="raise", on_block=lambda s, _: s.bond_contacts())
    if not moist.converged:
        raise RuntimeError(f"moist tamping: the compression to the tamping pressure {pt:g} Pa with cohesion {c:g} Pa "
                           f"did not reach a quasi-static state within {moist.steps} steps (p = {moist.p:.4g} Pa)")
    sim.model = model  # saturation: the cohesion and every bond are gone
    wet = isotropic_compression(sim, p0, method="servo", limits=limits, progress=progress)
    if not wet.converged:
        raise RuntimeError(f"moist tamping: after the cohesion was removed the sample did not reach a quasi-static "
                           f"state at p0 = {p0:g} Pa within {wet.steps} steps (p = {wet.p:.4g} Pa)")
    return moist, wet
