"""The core's part of the subject calibration, through the binding.

The regressor against the inverse dynamics and the ankle reaction, the fitted seat, and the model
shear in the GRF input.
"""

from __future__ import annotations

import numpy as np
import pytest

import orthosis
from orthosis import BodyParams, Estimator, EstimatorConfig, Model
from orthosis.calibration import BASE_PARAMETER_NAMES
from orthosis.errors import ConfigError, ParameterError
from orthosis.sim.runner import score, sense, simulate_truth
from orthosis.sim.scenarios import load_scenario


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = np.column_stack([rng.uniform(1.2, 2.0, n), rng.uniform(-0.2, 1.7, n)])
    return q, rng.uniform(-4.0, 4.0, (n, 2)), rng.uniform(-40.0, 40.0, (n, 2))


@pytest.mark.parametrize("seat", ["balanced", "literal", "none"])
@pytest.mark.parametrize("body", [BodyParams.reference(), BodyParams.modified()])
def test_regressor_reproduces_inverse_dynamics_and_ankle_reaction(
    seat: str, body: BodyParams
) -> None:
    body = body.replace(d1=0.3, d2=0.7)
    model = Model(body, seat=seat)
    q, qd, qdd = _states(400, 1)
    y = model.regressor(q, qd, qdd)
    s = model.seat_regressor(q)
    assert y.shape == (400, 4, len(BASE_PARAMETER_NAMES)) and s.shape == (400, 4, 2)
    c_v, c_h, _ = model.seat_coefficients
    wrench = y @ model.base_parameters() + s @ np.array([c_v, c_h])
    for k in range(q.shape[0]):
        u = model.inverse(q[k], qd[k], qdd[k])
        f = model.ankle_reaction(q[k], qd[k], qdd[k])
        direct = np.concatenate([u, f])
        assert np.allclose(wrench[k], direct, rtol=0.0, atol=1e-9 * (1 + np.abs(direct).max()))


def test_regressor_depends_on_the_configuration_only() -> None:
    q, qd, qdd = _states(20, 2)
    a = Model(BodyParams.reference()).regressor(q, qd, qdd)
    b = Model(BodyParams.modified(), seat="literal").regressor(q, qd, qdd)
    assert np.array_equal(a, b)
    with pytest.raises(orthosis.ShapeError):
        Model(BodyParams.reference()).regressor(q, qd[:5], qdd)


def test_fitted_seat_equals_the_derived_one_with_the_same_coefficients() -> None:
    derived = Model(BodyParams.reference())
    c_v, c_h, h_so = derived.seat_coefficients
    fitted = Model(BodyParams.reference(), seat="fitted", seat_law=(c_v, c_h, h_so))
    assert fitted.seat == "fitted" and fitted.seat_coefficients == (c_v, c_h, h_so)
    q, qd, qdd = _states(50, 3)
    for k in range(q.shape[0]):
        a = derived.inverse(q[k], qd[k], qdd[k])
        assert np.array_equal(a, fitted.inverse(q[k], qd[k], qdd[k]))
    with pytest.raises(ConfigError):
        Model(BodyParams.reference(), seat="fitted")
    with pytest.raises(ConfigError):
        Model(BodyParams.reference(), seat_law=(c_v, c_h, h_so))
    with pytest.raises(ParameterError):
        Model(BodyParams.reference(), seat="fitted", seat_law=(-1.0, c_h, h_so))


def test_estimator_config_carries_the_fitted_seat_and_the_model_shear() -> None:
    law = Model(BodyParams.reference()).seat_coefficients
    cfg = EstimatorConfig(seat="fitted", seat_law=law, grf_shear=False, model_shear=True)
    d = cfg.to_dict()
    assert d["seat"] == "fitted" and tuple(d["seat_law"]) == law
    assert d["model_shear"] is True and d["model_shear_cutoff_hz"] == 15.0
    assert not np.any(EstimatorConfig().seat_law) and EstimatorConfig().model_shear is False
    for bad in (
        {"seat": "fitted"},
        {"seat_law": law},
        {"seat": "fitted", "seat_law": law, "seat_calibration": True},
        {"model_shear": True, "model_shear_cutoff_hz": 600.0},
    ):
        with pytest.raises((ConfigError, ParameterError)):
            EstimatorConfig(**bad)


@pytest.fixture(scope="module")
def mismatch_true_model() -> tuple[object, object, object]:
    """Simulate the mismatch scenario's plant and readings, with the estimators' true body."""
    scenario = load_scenario("mismatch", {"estimator.body": "reference"})
    truth = simulate_truth(scenario)
    return scenario, truth, sense(scenario, truth)


def test_model_shear_removes_the_missing_shear(mismatch_true_model: tuple) -> None:
    """With the true model, the model shear replaces what the insole misses.

    The GRF seated error of the missing shear (7.1 N m) vanishes and OBS's peak error falls from 9.8
    N m.
    """
    scenario, truth, sensors = mismatch_true_model
    base = scenario.estimator_config()
    without = EstimatorConfig(body=base.body, grf_shear=False)
    with_shear = EstimatorConfig(body=base.body, grf_shear=False, model_shear=True)
    m0 = score(truth, Estimator(without).run(sensors.samples, sensors.valid))
    m1 = score(truth, Estimator(with_shear).run(sensors.samples, sensors.valid))
    assert m0["GRF"].seated_mean_nm > 5.0
    assert abs(m1["GRF"].seated_mean_nm) < 0.05
    assert m0["OBS"].peak_error_nm > 9.0
    assert m1["OBS"].peak_error_nm < 0.5 * m0["OBS"].peak_error_nm
    assert abs(m1["OBS"].seated_mean_nm) < 0.01 and abs(m1["OBS"].standing_mean_nm) < 0.01


def test_model_shear_only_where_the_insole_has_no_shear(mismatch_true_model: tuple) -> None:
    scenario, _, sensors = mismatch_true_model
    samples = sensors.samples.copy()
    samples[:, 4] = 3.0  # the insole's own shear readings
    measured = EstimatorConfig(body=scenario.estimator_config().body)
    also = EstimatorConfig(body=measured.body, model_shear=True)
    a = Estimator(measured).run(samples, sensors.valid)
    b = Estimator(also).run(samples, sensors.valid)
    for key in ("id", "grf", "obs"):
        assert np.array_equal(a[key], b[key])
