"""liquefy.calibrate.fit: unit-cube mapping, batched evaluations, recovery of known parameters, history,
a fit interrupted midway resumed from the executor's cache to the same result, failed evaluations
as infeasible points, and the stop when nothing beyond the noise is left."""

import numpy as np
import pytest

import calibrate_synthetic as S
from liquefy.calibrate.executor import Executor, Failed, Job
from liquefy.calibrate.fit import InfeasibleStart, error_noise, fit, from_unit, to_unit
from liquefy.calibrate.measurements import FreeParam
from liquefy.calibrate.noise import estimate_noise


def test_unit_mapping_lin_and_log():
    ps = (FreeParam("a", 10.0, 50.0), FreeParam("E", 1e8, 1e10, "log"))
    u = to_unit({"a": 20.0, "E": 1e9}, ps)
    np.testing.assert_allclose(u, [0.25, 0.5])
    v = from_unit(u, ps)
    assert v["a"] == pytest.approx(20.0) and v["E"] == pytest.approx(1e9)
    with pytest.raises(ValueError, match="low"):
        fit(lambda ps: [], (FreeParam("a", 2.0, 1.0),), {"k": 1.0}, {"k": 1.0})


def _problem(truth):
    meas = S.data(truth, seed=1001)
    start = {"friction_deg": 30.0, "young": 5e8}
    nz = estimate_noise([S.seed_features(start, s) for s in S.MODEL_SEEDS], meas)
    return meas, nz, start


def test_fit_recovers_parameters_with_batched_evaluations():
    truth = {"friction_deg": 35.0, "young": 2e9}
    meas, nz, start = _problem(truth)
    model = S.Model()
    batches = []

    def ev(plist):
        batches.append(len(plist))
        return model(plist)

    res = fit(ev, S.BASE_FREE, meas, nz.sigma, start=start)
    assert res.params["friction_deg"] == pytest.approx(35.0, abs=1.0)
    assert res.params["young"] == pytest.approx(2e9, rel=0.15)
    assert res.history[0] > 50 * res.history[-1]          # the error falls
    assert res.error_total == pytest.approx(res.history[-1])
    assert res.error_total < 2 * len(meas)                 # down to the noise
    # the p finite-difference steps of an iteration go out as one batch (the centre is memoised); an
    # iterate whose neighbourhood the cache already spans takes its Jacobian from a local model instead
    p = len(S.BASE_FREE)
    assert max(batches) == p and batches.count(p) >= 1
    assert batches.count(p) < len(res.history), batches          # some iterates cost no differences
    assert sum(batches) == res.n_evaluations and len(batches) == res.n_calls
    assert res.jacobian.shape == (len(meas), 2) and np.all(np.isfinite(res.jacobian))


def run_model(params: dict, seed: int) -> dict:
    """One 'DEM run' (a job): the synthetic model's features on one seed."""
    return S.seed_features(params, seed)


class Interrupt(Exception):
    pass


def _evaluate_many(ex, budget=None):
    count = {"n": 0}

    def ev(plist):
        count["n"] += 1
        if budget is not None and count["n"] > budget:
            raise Interrupt
        jobs = [Job(run_model, (p, s), inputs={"params": p, "seed": s}) for p in plist for s in S.MODEL_SEEDS]
        out = ex.run(jobs)
        k = len(S.MODEL_SEEDS)
        return [{key: float(np.mean([o[key] for o in out[i * k:(i + 1) * k]])) for key in out[0]}
                for i in range(len(plist))]

    return ev


def test_interrupted_fit_resumes_from_cache_to_the_same_model(tmp_path):
    meas, nz, start = _problem({"friction_deg": 22.0, "young": 3e8})
    with Executor(workers=1, cache_dir=tmp_path, progress=False) as ex:
        with pytest.raises(Interrupt):
            fit(_evaluate_many(ex, budget=4), S.BASE_FREE, meas, nz.sigma, start=start)
        cached = len(list(tmp_path.rglob("*.npz")))
        assert cached > 0
        computed = []
        ev = _evaluate_many(ex)

        def counting(plist):
            out = ev(plist)
            computed.append(ex.computed)
            return out

        resumed = fit(counting, S.BASE_FREE, meas, nz.sigma, start=start)
    with Executor(workers=1, progress=False) as ex:
        fresh = fit(_evaluate_many(ex), S.BASE_FREE, meas, nz.sigma, start=start)
    assert resumed.params == fresh.params and resumed.history == fresh.history
    assert sum(computed) == resumed.n_evaluations * len(S.MODEL_SEEDS) - cached


def _failing_above(model, name, limit):
    """evaluate_many that returns Failed for parameter sets with ``name`` above ``limit``."""
    def ev(plist):
        out = model(plist)
        return [Failed("PhysicalMisuse", f"{name} = {p[name]:.3g} > {limit}") if p[name] > limit else f
                for p, f in zip(plist, out)]
    return ev


def test_failed_trial_points_are_infeasible_and_the_fit_goes_on():
    truth = {"friction_deg": 35.0, "young": 2e9}
    meas, nz, start = _problem(truth)
    res = fit(_failing_above(S.Model(), "friction_deg", 37.0), S.BASE_FREE, meas, nz.sigma,
              start={"friction_deg": 20.0, "young": 5e8})
    assert res.failures and all("friction_deg" in f["error"] for f in res.failures)
    assert all(f["params"]["friction_deg"] > 37.0 for f in res.failures)
    assert res.params["friction_deg"] == pytest.approx(35.0, abs=1.0)
    assert res.error_total < 2 * len(meas)


def test_a_failed_finite_difference_step_is_taken_the_other_way():
    truth = {"friction_deg": 35.0, "young": 2e9}
    meas, nz, _ = _problem(truth)
    # the forward step of friction (0.15 of its 40 deg range = 6 deg) crosses the limit at 38 deg
    res = fit(_failing_above(S.Model(), "friction_deg", 38.0), S.BASE_FREE, meas, nz.sigma,
              start={"friction_deg": 34.0, "young": 1.5e9})
    assert res.failures and not res.frozen
    phi = [i for i, k in enumerate(res.keys) if k.endswith("/phi_peak")]
    assert np.all(res.jacobian[phi, 0] > 0)        # the backward difference still sees friction raise phi
    assert res.params["friction_deg"] == pytest.approx(35.0, abs=1.0)


def test_a_failed_start_raises_and_a_programming_error_is_not_a_failure():
    meas, nz, _ = _problem({"friction_deg": 35.0, "young": 2e9})
    with pytest.raises(InfeasibleStart, match="friction_deg = 45"):
        fit(_failing_above(S.Model(), "friction_deg", 40.0), S.BASE_FREE, meas, nz.sigma,
            start={"friction_deg": 45.0, "young": 5e8})

    def broken(plist):
        raise TypeError("a bug")
    with pytest.raises(TypeError, match="a bug"):
        fit(broken, S.BASE_FREE, meas, nz.sigma, start={"friction_deg": 30.0, "young": 5e8})


def test_the_fit_stops_when_nothing_beyond_the_noise_is_left():
    meas, nz, start = _problem({"friction_deg": 35.0, "young": 2e9})
    quiet = fit(S.Model(), S.BASE_FREE, meas, nz.sigma, start=start, max_iter=40)
    noisy = fit(S.Model(), S.BASE_FREE, meas, nz.sigma, start=start, max_iter=40, noise=0.5)
    assert noisy.success and "noise" in noisy.message
    assert noisy.n_evaluations <= quiet.n_evaluations
    # it stopped where the error left is within the noise of error_total
    assert noisy.error_total - quiet.error_total < 3 * error_noise(noisy.residual, 0.5)


def test_a_known_jacobian_is_secant_updated_and_no_differences_are_taken():
    truth = {"friction_deg": 35.0, "young": 2e9}
    meas, nz, start = _problem(truth)
    ref = fit(S.Model(), S.BASE_FREE, meas, nz.sigma, start=start)
    near = fit(S.Model(), S.BASE_FREE, meas, nz.sigma, start=start, max_iter=1)   # the start's FD Jacobian
    batches = []

    def ev(plist):
        batches.append(len(plist))
        return S.Model()(plist)
    res = fit(ev, S.BASE_FREE, meas, nz.sigma, start=start, jacobian=near.jacobian, max_iter=12)
    assert set(batches) == {1}                                   # trial points only
    assert res.n_evaluations <= 12 < ref.n_evaluations
    assert res.params["friction_deg"] == pytest.approx(35.0, abs=1.5)
    assert res.error_total < 3 * len(meas)
