"""The OBS estimator (EKF, DESIGN.md section 5): disturbance recovery, u^ = u~ - z^, covariance.

Samples are generated here from the Ref model: the encoder readings of a path q(t) and the insole
forces of the ground reaction that the path implies (`Model.inverse`, `Model.ankle_reaction`,
`FootParams`). A disturbance d is put on the GRF torque input u~ (28) by moving the centre of
pressure and the shear force so that (26)-(27) give exactly u + d (checked against the Estimator's
own GRF output), which is what a misplaced insole does.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import orthosis

DT = 1e-3
DISTURBANCE_NM = np.array([4.0, -6.0])  # [z_A, z_K], N m: a few N m, as a misplaced insole gives


def disturbed_samples(
    body: orthosis.BodyParams,
    foot: orthosis.FootParams,
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    disturbance: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Build samples (N, 6) whose GRF torques (26)-(27) are the true torques + disturbance.

    With F_z kept, (26)-(27) change by dM_A = h_A dF_x - F_z ds and dM_K = dM_A + l1 sin(phi1) dF_x,
    which this solves for the shear change dF_x and the CoP shift ds.
    """
    model = orthosis.Model(body)
    rows, truth = [], []
    d_a, d_k = disturbance
    for q, qd, qdd in states:
        u = model.inverse(q, qd, qdd)
        f_x, f_z, s_cop = foot.ground_reaction(
            model.ankle_reaction(q, qd, qdd), float(u[0]), body.g
        )
        df_x = (d_k - d_a) / (body.l1 * math.sin(q[0]))
        ds = (foot.ankle_height * df_x - d_a) / f_z
        rows.append([q[0], q[0] - q[1], *foot.split(f_x + df_x, f_z, s_cop + ds)])
        truth.append(u)
    return np.array(rows), np.array(truth)


def _states(path: Any, t_start: float, t_end: float) -> list[Any]:
    return [path(t) for t in np.arange(t_start, t_end - DT / 2, DT) + 0.0]


def _seated_states(body: orthosis.BodyParams, n: int) -> list[Any]:
    q = np.array([body.phi1_0, body.phi2_0])
    return [(q, np.zeros(2), np.zeros(2))] * n


def _grf_without_inertia(body: orthosis.BodyParams, qdd1: np.ndarray) -> np.ndarray:
    """Return the GRF knee-torque error without the inertia term, (J1 - m1 l1^2/2) phi1''."""
    return (body.j1 - body.m1 * body.l1**2 / 2) * qdd1


def test_constant_disturbance_recovered_when_seated(
    ref_body: orthosis.BodyParams, foot: orthosis.FootParams
) -> None:
    samples, truth = disturbed_samples(
        ref_body, foot, _seated_states(ref_body, 3000), DISTURBANCE_NM
    )
    out = orthosis.Estimator(orthosis.EstimatorConfig(body=ref_body, foot=foot)).run(samples)
    # The samples carry exactly u + d on the GRF route (truth is 0 N m when seated, balanced seat).
    np.testing.assert_allclose(out["grf"], truth + DISTURBANCE_NM, rtol=0, atol=1e-9)
    # u^ = u~ - z^ (29), as the same floating-point subtraction.
    np.testing.assert_array_equal(out["obs"], out["grf"] - out["disturbance"])
    # At rest from the start: the observer is valid with ID, from the end of its settling window.
    config = orthosis.EstimatorConfig(body=ref_body, foot=foot)
    settle = orthosis.Estimator(config).id_settle_samples
    assert not out["valid"][: settle - 1, 2].any() and np.all(out["valid"][settle - 1 :, 2])
    assert np.all(out["obs_updated"])
    # At rest with a matched model, z^ = d is the filter's exact fixed point (the predicted angles
    # then equal the measured ones): after 2 s only rounding of the EKF's f64 states is left.
    # 1e-6 N m is far below anything that matters and far above rounding.
    z_end = out["disturbance"][-1000:]
    assert np.max(np.abs(z_end - DISTURBANCE_NM)) <= 1e-6, z_end[-1]
    assert np.max(np.abs(out["obs"][-1000:] - truth[-1000:])) <= 1e-6
    # The EKF's own state also holds z^ (x = [phi1, phi2, w1, w2, z1, z2]).
    np.testing.assert_array_equal(out["state"][:, 4:], out["disturbance"])


def test_constant_disturbance_recovered_along_sts(
    ref_body: orthosis.BodyParams, foot: orthosis.FootParams, sts_path: Any
) -> None:
    # The paper's 3 s: 0.5 s seated, 1.5 s rise, 1 s standing.
    states = _states(sts_path, -0.5, 2.5 + DT)
    assert len(states) == 3001
    samples, truth = disturbed_samples(ref_body, foot, states, DISTURBANCE_NM)
    out = orthosis.Estimator(orthosis.EstimatorConfig(body=ref_body, foot=foot)).run(samples)
    np.testing.assert_array_equal(out["obs"], out["grf"] - out["disturbance"])
    qdd1 = np.array([s[2][0] for s in states])
    # u~ = u + d + e, e = [0, (J1 - m1 l1^2/2) phi1''] from the dropped inertia term (<= 0.06 N m).
    inertia_error = _grf_without_inertia(ref_body, qdd1)
    np.testing.assert_allclose(out["grf"][:, 0], truth[:, 0] + DISTURBANCE_NM[0], atol=1e-9)
    np.testing.assert_allclose(
        out["grf"][:, 1], truth[:, 1] + DISTURBANCE_NM[1] + inertia_error, atol=1e-9
    )
    t = np.arange(len(states)) * DT - 0.5
    z_err = np.abs(out["disturbance"] - DISTURBANCE_NM)
    # The filter starts with z^ = 0, a 7 N m error that it removes with an oscillating transient
    # of some 0.1 s (measured: 0.11 N m left at 0.25 s, 7e-4 N m at 0.5 s). In the paper's seated
    # metric window [0.25, 0.5) s after the start: below 0.2 N m, 3 % of |d|; in the last 0.1 s
    # before the rise: below 0.01 N m, a tenth of the GRF route's own error bound (0.1 N m).
    assert np.max(z_err[(t >= -0.25) & (t < 0.0)]) <= 0.2
    assert np.max(z_err[(t >= -0.1) & (t < 0.0)]) <= 0.01
    # Standing at rest (e = 0 again), 0.5 s after the motion ends: the fixed point z^ = d to
    # 1e-3 N m (measured 2e-5 N m at 2.0 s, 1e-7 N m at 2.5 s).
    assert np.max(z_err[t >= 2.0]) <= 1e-3
    # During the rise z^ absorbs d + e with a lag while the knee torque sweeps 0 -> 200 -> -50 N m;
    # u^ must follow the true torque at least as well as the GRF route bound without the inertia
    # term, 0.1 N m (measured 0.02 N m).
    rise = (t >= 0.0) & (t < 1.5)
    err = np.abs(out["obs"] - truth)
    assert np.max(err[rise]) <= 0.1, np.max(err[rise], axis=0)


def _noisy_run_inputs(
    body: orthosis.BodyParams, foot: orthosis.FootParams, sts_path: Any, seed: int,
    invalid_rate: float, burst: int, n: int,
) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    states = _states(sts_path, -0.5, -0.5 + n * DT)
    samples, _ = disturbed_samples(body, foot, states, rng.uniform(-10.0, 10.0, 2))
    # DESIGN.md section 6 noise levels: 2e-5 rad on the angles, 1 N on the forces.
    samples[:, :2] += rng.normal(0.0, 2e-5, (n, 2))
    samples[:, 2:] += rng.normal(0.0, 1.0, (n, 4))
    valid = rng.random((n, 3)) >= invalid_rate
    if burst:
        start = int(rng.integers(0, n - burst))
        valid[start : start + burst, int(rng.integers(0, 3))] = False
    # Invalid inputs carry garbage, as a lost or corrupted frame would.
    samples[~valid[:, 0], 0] = np.nan
    samples[~valid[:, 1], 1] = np.inf
    samples[~valid[:, 2], 2:] = np.nan
    return samples, valid


def _assert_spd(p: np.ndarray, where: str) -> None:
    assert p.shape == (6, 6)
    assert np.all(np.isfinite(p)), where
    scale = np.max(np.abs(p))
    # Symmetric to rounding: a Joseph-form update in f64 keeps |P - P^T| at ~1e-16 of |P|;
    # 1e-10 allows for accumulation over thousands of steps.
    assert np.max(np.abs(p - p.T)) <= 1e-10 * scale, where
    # Positive definite, judged on the correlation form D^-1/2 P D^-1/2: P's diagonal spans many
    # decades (z ~ 1e5 vs q ~ 1e-5), which the scaling removes before the Cholesky factorization.
    d = np.sqrt(np.diag(p))
    assert np.all(d > 0), where
    corr = (p / d[:, None]) / d[None, :]
    np.linalg.cholesky((corr + corr.T) / 2)  # raises LinAlgError if not positive definite


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 2**32 - 1),
    invalid_rate=st.sampled_from([0.0, 0.01, 0.1, 0.3]),
    burst=st.sampled_from([0, 5, 200]),
)
def test_covariance_stays_spd(
    ref_body: orthosis.BodyParams, foot: orthosis.FootParams, sts_path: Any,
    seed: int, invalid_rate: float, burst: int,
) -> None:
    n = 3000  # the whole sit-to-stand with noise and dropped inputs, stepped one cycle at a time
    samples, valid = _noisy_run_inputs(ref_body, foot, sts_path, seed, invalid_rate, burst, n)
    est = orthosis.Estimator(orthosis.EstimatorConfig(body=ref_body, foot=foot))
    _assert_spd(est.covariance(), "initial")
    for k in range(n):
        e = est.step(k * 1000, *samples[k], *(bool(v) for v in valid[k]))
        values = (*e.id, *e.grf, *e.obs, *e.disturbance)
        assert all(math.isfinite(v) for v in values), (k, values)
        _assert_spd(est.covariance(), f"step {k}")
        if not (valid[k, 0] and valid[k, 1]):
            assert not e.id_valid, k
        if not (valid[k, 0] or valid[k, 1]):
            assert not e.obs_updated, k
    assert np.all(np.isfinite(est.state()))


def test_invalid_angles_predict_only(
    ref_body: orthosis.BodyParams, foot: orthosis.FootParams, sts_path: Any
) -> None:
    n = 1500
    samples, _ = disturbed_samples(ref_body, foot, _states(sts_path, -0.2, -0.2 + n * DT),
                                   np.zeros(2))
    valid = np.ones((n, 3), dtype=bool)
    valid[300:310, 0] = False  # ankle encoder lost for 10 cycles
    valid[600:601, 1] = False  # knee encoder, one cycle
    valid[900:950, :2] = False  # both, 50 cycles mid-rise
    valid[1200:1220, 2] = False  # insole lost
    samples[~valid[:, 0], 0] = np.nan
    samples[~valid[:, 1], 1] = np.nan
    samples[~valid[:, 2], 2:] = np.nan
    out = orthosis.Estimator(orthosis.EstimatorConfig(body=ref_body, foot=foot)).run(samples, valid)
    angle_bad = ~(valid[:, 0] & valid[:, 1])
    both_bad = ~(valid[:, 0] | valid[:, 1])
    assert not np.any(out["obs_updated"][both_bad])  # no encoder: predict only
    assert np.all(out["obs_updated"][~angle_bad])
    assert not np.any(out["valid"][angle_bad, 0])  # ID flagged whenever an angle is missing
    # ... and until the SVF has settled again: valid exactly when both angles were valid for
    # the last id_settle_samples samples (the start included).
    config = orthosis.EstimatorConfig(body=ref_body, foot=foot)
    settle = orthosis.Estimator(config).id_settle_samples
    run = 0
    expected = np.zeros(n, dtype=bool)
    for k in range(n):
        run = 0 if angle_bad[k] else run + 1
        expected[k] = run >= settle
    np.testing.assert_array_equal(out["valid"][:, 0], expected)
    # The observer starts at rest (valid with ID, from the end of its settling window); it stays
    # valid through at most 5 predict-only samples; after a longer run it is invalid for as many
    # valid samples as the run was long (10 after the 10 lost ankle samples, 50 after the 50
    # mid-rise).
    expected_obs = np.ones(n, dtype=bool)
    gap = recover = 0
    for k in range(n):
        if angle_bad[k]:
            gap += 1
        else:
            if gap > 5:
                recover = min(gap, 100)
            elif recover:
                recover -= 1
            gap = 0
        expected_obs[k] = gap <= 5 and recover == 0 and k >= settle - 1
    # The forces held through more than 5 samples (insole lost at 1200-1219, mid-rise): invalid
    # from the 6th held sample on, and once they are back the observer restarts on them; the leg
    # moving, its 0.5 s start window outlasts this run.
    expected_obs[1205:] = False
    np.testing.assert_array_equal(out["valid"][:, 2], expected_obs)
    assert out["valid"][1204, 2]
    assert not out["valid"][305:320, 2].any() and out["valid"][320, 2]
    assert not out["valid"][905:1000, 2].any() and out["valid"][1000, 2]

    for key in ("id", "grf", "obs", "disturbance", "state", "svf"):
        assert np.all(np.isfinite(out[key])), key
    # Invalid forces: the GRF torque holds its last valid value (DESIGN.md section 3a).
    np.testing.assert_array_equal(out["grf"][1200:1220], np.broadcast_to(out["grf"][1199], (20, 2)))
    # Single steps agree with the batch, including the invalid cycles.
    est = orthosis.Estimator(orthosis.EstimatorConfig(body=ref_body, foot=foot))
    for k in range(n):
        e = est.step(k * 1000, *samples[k], *(bool(v) for v in valid[k]))
        assert e.obs_updated == out["obs_updated"][k]
        assert e.id_valid == out["valid"][k, 0]
        assert e.obs == tuple(out["obs"][k]), k


@pytest.mark.parametrize("which", [0, 1])
def test_single_invalid_angle_predicts_only(ref_body: orthosis.BodyParams, which: int) -> None:
    est = orthosis.Estimator(orthosis.EstimatorConfig(body=ref_body))
    seated = [ref_body.phi1_0, ref_body.phi1_0 - ref_body.phi2_0]
    forces = [60.0, 44.0, -5.0, -3.0]
    settle = est.id_settle_samples
    for k in range(settle):
        e = est.step(k * 1000, *seated, *forces)
        assert e.obs_updated and e.id_valid == (k + 1 >= settle)
    bad = list(seated)
    bad[which] = float("nan")
    flags = [True, True, True]
    flags[which] = False
    e = est.step(settle * 1000, *bad, *forces, *flags)
    # DESIGN.md section 3a: "with an invalid angle the EKF predicts without an update".
    assert not e.id_valid
    assert not e.obs_updated
    values = (*e.id, *e.grf, *e.obs, *e.disturbance)
    assert all(math.isfinite(v) for v in values), values
    assert np.all(np.isfinite(est.state())) and np.all(np.isfinite(est.covariance()))
