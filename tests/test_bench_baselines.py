"""The benchmark baselines (benchmarks/baselines/) compute what the core computes.

The numpy and filterpy EKFs are timed against the core in ``make bench``; a speed ratio means
something only if they do the same work, so here they run on the `noise` scenario's readings with
the core's GRF torques as ``u~`` and must reproduce the core's OBS estimate and EKF state.

Tolerance, 1e-6 N m on the torque estimate (peak about 230 N m): the baselines differ from the
core only by rounding: a two-row update instead of two scalar rows (equal for a diagonal ``R`` in
exact arithmetic), ``numpy.linalg.solve`` for ``M^-1``, and ``P0`` from scipy's DARE instead of
the iterated Riccati recursion (4.7e-11 relative apart). Measured: 1.3e-11 N m. The smallest
modelling difference that matters, holding ``u~`` over the step instead of interpolating it
(DESIGN.md section 5: a bias of about ``(du~/dt) dt / 2``), moves the estimate by far more than
1e-6 N m; the last test checks that this tolerance does see it.
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import orthosis

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from baselines.filterpy_ekf import FilterpyEkf  # noqa: E402
from baselines.leg_model import LegModel  # noqa: E402
from baselines.numpy_ekf import NumpyEkf  # noqa: E402
from orthosis import Estimator  # noqa: E402
from orthosis.sim.runner import sense, simulate_truth  # noqa: E402
from orthosis.sim.scenarios import load_scenario  # noqa: E402

TORQUE_TOL_NM = 1e-6


@cache
def _scenario() -> tuple[Any, np.ndarray, dict[str, np.ndarray], np.ndarray]:
    scenario = load_scenario("noise")
    sensors = sense(scenario, simulate_truth(scenario))
    cfg = scenario.estimator_config()
    est = Estimator(cfg)
    p0 = est.covariance()
    out = est.run(sensors.samples, sensors.valid, t0_us=int(sensors.time_us[0]))
    return cfg, sensors.samples, out, p0


def _run(filt: NumpyEkf | FilterpyEkf, samples: np.ndarray, u: np.ndarray) -> tuple[Any, Any]:
    filt.start(samples[0, 0], samples[0, 1], u[0])
    obs = np.empty((len(samples), 2))
    state = np.empty((len(samples), 6))
    for k in range(len(samples)):
        obs[k] = filt.step(u[k], samples[k, 0], samples[k, 1])
        state[k] = filt.x
    return obs, state


@pytest.mark.slow
@pytest.mark.parametrize("kind", [NumpyEkf, FilterpyEkf], ids=["numpy", "filterpy"])
def test_baseline_reproduces_core_estimates(kind: type[NumpyEkf] | type[FilterpyEkf]) -> None:
    cfg, samples, out, p0_core = _scenario()
    # every reading valid: the baselines implement the all-valid path only (ID and, the start
    # being at rest, the observer are flagged valid only after the SVF's settling window; the
    # flags are the core's, the estimates compared below are every sample's)
    settle = orthosis.Estimator(cfg).id_settle_samples
    assert out["valid"][settle - 1 :, ::2].all() and not out["valid"][: settle - 1, ::2].any()
    assert out["valid"][:, 1].all() and out["obs_updated"].all()
    model = LegModel.from_body(cfg.body.to_dict(), cfg.seat_clearance)
    filt = kind(model, cfg.dt, tuple(cfg.process_noise), tuple(cfg.measurement_noise))
    scale = np.sqrt(np.outer(np.diag(p0_core), np.diag(p0_core)))
    assert np.max(np.abs(filt.p0 - p0_core) / scale) < 1e-8
    obs, state = _run(filt, samples, out["grf"])
    np.testing.assert_allclose(obs, out["obs"], rtol=0, atol=TORQUE_TOL_NM)
    # angles to 1e-12 rad, rates to 1e-9 rad/s, disturbances to the torque tolerance
    np.testing.assert_allclose(state[:, 0:2], out["state"][:, 0:2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(state[:, 2:4], out["state"][:, 2:4], rtol=0, atol=1e-9)
    np.testing.assert_allclose(state[:, 4:6], out["state"][:, 4:6], rtol=0, atol=TORQUE_TOL_NM)


@pytest.mark.slow
def test_tolerance_sees_a_held_input() -> None:
    cfg, samples, out, _ = _scenario()
    model = LegModel.from_body(cfg.body.to_dict(), cfg.seat_clearance)

    class HeldInput(NumpyEkf):
        def step(self, u_tilde: np.ndarray, ankle_angle: float, knee_flexion: float) -> Any:
            self.u_prev = np.asarray(u_tilde, dtype=np.float64)  # u~ held over the step
            return super().step(u_tilde, ankle_angle, knee_flexion)

    obs, _ = _run(HeldInput(model, cfg.dt), samples, out["grf"])
    worst = np.max(np.abs(obs - out["obs"]))
    assert worst > 1e3 * TORQUE_TOL_NM, worst
