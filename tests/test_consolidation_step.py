"""The loop's re-consolidation leaves a time step the test's start check accepts."""
from liquefy.calibrate import dem
from liquefy.checks import critical_timestep


def test_a_consolidation_that_ends_above_the_critical_step_leaves_the_test_a_valid_one(tmp_path, monkeypatch):
    """The servo refreshes the step every 20 checks; a law whose stiffness grows with the overlap (Hertz)
    can end it just above the critical step (1.324e-6 s against 1.312e-6 s was seen at 200 kPa, and the
    run failed its start check). load_consolidated re-estimates such a step and leaves a valid one alone."""
    import liquefy.compression as compression
    material = {"gsd": "kfs", "scale": 10.0, "density": 2660.0}
    cond = {"sigma3": 1e5, "compaction_friction_deg": 10.0}
    path, _ = dem.prepared_sample(material, "drained_biaxial", cond, 60, 1, sample_dir=tmp_path)
    real = compression.isotropic_compression
    # Hertz is 3D only; the rule does not depend on the law
    model = {"normal": "linear", "params": {"young": 5e8, "friction_deg": 30.0}}

    def stale(sim, stress, **kw):        # a consolidation whose last refresh came before the stiffening
        res = real(sim, stress, **kw)
        sim.dt = 1.01 * critical_timestep(sim)
        return res
    monkeypatch.setattr(compression, "isotropic_compression", stale)
    sim = dem.load_consolidated(path, model, 0.2, 1e5, "the test sample")
    assert sim.dt <= critical_timestep(sim)
    assert sim.dt == sim.estimate_timestep()

    def fine(sim, stress, **kw):
        res = real(sim, stress, **kw)
        sim.dt = 0.9 * critical_timestep(sim)
        return res
    monkeypatch.setattr(compression, "isotropic_compression", fine)
    sim = dem.load_consolidated(path, model, 0.2, 1e5, "the test sample")
    assert sim.dt == 0.9 * critical_timestep(sim)        # a valid step is left as it is
