"""Run a scenario end to end: plant, sensors, the three estimators, the metrics.

>>> from orthosis.sim.runner import run_scenario
>>> from orthosis.sim.scenarios import load_scenario
>>> result = run_scenario(load_scenario("noise"))      # doctest: +SKIP
>>> result.metrics["OBS"].rmse_nm                       # doctest: +SKIP
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis._core import Estimator, EstimatorConfig
from orthosis.metrics import KNEE, STANDING_WINDOW_US, TorqueMetrics, knee_metrics
from orthosis.sim.plant import PlantRecord, Progress, simulate_plant
from orthosis.sim.scenarios import Scenario
from orthosis.sim.sensors import SensorRecord, measure

#: The estimators of the bundle, with the keys of their outputs in :meth:`Estimator.run`.
ESTIMATORS: tuple[str, ...] = ("ID", "GRF", "OBS")
_RESULT_KEYS = {"ID": "id", "GRF": "grf", "OBS": "obs"}


@dataclass(frozen=True)
class ScenarioResult:
    """Everything one scenario run produced.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario.
    truth : PlantRecord
        The simulated truth.
    sensors : SensorRecord
        The readings fed to the estimators.
    estimates : dict
        The output of :meth:`orthosis.Estimator.run` (``id``, ``grf``, ``obs``: ``(N, 2)``, N m).
    metrics : dict of str to TorqueMetrics
        Knee-torque metrics per estimator (``"ID"``, ``"GRF"``, ``"OBS"``).
    seat_angles_rad : tuple of float
        The seated angles ``(phi1_0, phi2_0)`` the estimators built their seat model from, rad
        (measured at start-up with seat calibration, assumed otherwise).
    """

    scenario: Scenario
    truth: PlantRecord
    sensors: SensorRecord
    estimates: dict[str, NDArray[Any]]
    metrics: dict[str, TorqueMetrics]
    seat_angles_rad: tuple[float, float]

    def knee_estimate(self, estimator: str) -> NDArray[np.float64]:
        """Knee torque of one estimator, N m, ``(N,)``.

        Parameters
        ----------
        estimator : str
            ``"ID"``, ``"GRF"`` or ``"OBS"``.

        Returns
        -------
        ndarray
            ``M_K`` estimate at each sample.
        """
        return np.asarray(self.estimates[_RESULT_KEYS[estimator]][:, KNEE], dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        """Return the scenario's entry of ``metrics.json`` (issue 3's shape, plus extra keys)."""
        t = self.truth
        cop_step = self.scenario.table["sensors"]
        return {
            "reference_peak_nm": t.reference_peak_nm,
            "estimators": {name: m.to_dict() for name, m in self.metrics.items()},
            "figure": self.scenario.figure,
            "seed": self.scenario.seed,
            "seat_off_s": t.seat_off_s,
            "cop_offset_m": cop_step["cop_offset_m"],
            "cop_offset_time_s": cop_step["cop_offset_time_s"],
            "standing_ground_normal_force_n": standing_normal_force_n(t),
            "tracking_error_rad": t.tracking_error_rad,
            "seat_calibration": bool(self.scenario.table["estimator"]["seat_calibration"]),
            "estimator_seat_angles_deg": [float(np.degrees(a)) for a in self.seat_angles_rad],
            "config": self.scenario.table,
        }


def standing_normal_force_n(truth: PlantRecord) -> float:
    """Mean true ground normal force ``F_z`` while standing (t in [2.5, 3.0] s), N.

    Parameters
    ----------
    truth : PlantRecord
        The simulated truth.

    Returns
    -------
    float
        Mean ``F_z`` in N.
    """
    start_us, end_us = STANDING_WINDOW_US
    mask = (truth.time_us >= start_us) & (truth.time_us <= end_us)
    return float(np.mean(truth.ground_force_n[mask, 1]))


def plant_key(scenario: Scenario) -> str:
    """Identify the scenario's plant: scenarios with equal keys simulate the same truth.

    The key is a canonical text of the scenario's plant, controller and foot settings.
    """
    t = scenario.table
    return json.dumps([t["plant"], t["controller"], t["foot"]], sort_keys=True)


def simulate_truth(scenario: Scenario, progress: Progress | None = None) -> PlantRecord:
    """Simulate the scenario's plant under its human controller.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    progress : callable, optional
        ``progress(done, total)`` in samples (:func:`~orthosis.sim.plant.simulate_plant`).

    Returns
    -------
    PlantRecord
        The simulated truth.
    """
    model = scenario.plant_model()
    c = scenario.table["controller"]
    return simulate_plant(
        model,
        scenario.controller(model),
        scenario.foot(),
        duration_s=c["duration_s"],
        dt_s=c["dt_s"],
        progress=progress,
    )


def sense(
    scenario: Scenario, truth: PlantRecord, progress: Progress | None = None
) -> SensorRecord:
    """Read `truth` through the scenario's sensors, with its seeded noise.

    Parameters
    ----------
    scenario : Scenario
        The scenario (sensor settings and seed).
    truth : PlantRecord
        The simulated truth.
    progress : callable, optional
        ``progress(done, total)`` in samples (:func:`~orthosis.sim.sensors.measure`).

    Returns
    -------
    SensorRecord
        The readings.
    """
    return measure(
        truth,
        scenario.sensor_settings(),
        scenario.foot(),
        np.random.default_rng(scenario.seed),
        progress,
    )


def estimate(
    config: EstimatorConfig, sensors: SensorRecord
) -> tuple[dict[str, NDArray[Any]], tuple[float, float]]:
    """Run the estimator bundle over a whole record (one batch call into the core).

    Parameters
    ----------
    config : orthosis.EstimatorConfig
        The estimators' configuration.
    sensors : SensorRecord
        The readings.

    Returns
    -------
    estimates : dict
        The output of :meth:`orthosis.Estimator.run`.
    seat_angles_rad : tuple of float
        The seated angles the bundle's seat model was built from, rad.
    """
    bundle = Estimator(config)
    out = bundle.run(sensors.samples, sensors.valid, t0_us=int(sensors.time_us[0]))
    return out, bundle.seat_angles()


def score(truth: PlantRecord, estimates: dict[str, NDArray[Any]]) -> dict[str, TorqueMetrics]:
    """Knee-torque metrics of each estimator against the reference torque.

    Parameters
    ----------
    truth : PlantRecord
        The simulated truth (its ``torque_nm`` is the reference).
    estimates : dict
        The output of :meth:`orthosis.Estimator.run`.

    Returns
    -------
    dict of str to TorqueMetrics
        Per estimator.
    """
    ref = truth.torque_nm[:, KNEE]
    return {
        name: knee_metrics(truth.time_us, ref, estimates[_RESULT_KEYS[name]][:, KNEE])
        for name in ESTIMATORS
    }


def run_scenario(
    scenario: Scenario,
    truth: PlantRecord | None = None,
    config: EstimatorConfig | None = None,
    progress: Progress | None = None,
) -> ScenarioResult:
    """Run one scenario: plant (unless given), sensors, estimators, metrics.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    truth : PlantRecord, optional
        A plant run to reuse (it must come from the same plant and controller settings).
    config : orthosis.EstimatorConfig, optional
        The estimators' configuration instead of the scenario's (a subject file's, an
        identified model's).
    progress : callable, optional
        ``progress(done, total)`` of the sensors, in samples (for the plant's, simulate it with
        :func:`simulate_truth` and pass it as `truth`). The estimators run in one call into the
        core: about 1 % of a run's time, so they report no progress of their own.

    Returns
    -------
    ScenarioResult
        Everything the run produced.
    """
    if truth is None:
        truth = simulate_truth(scenario)
    sensors = sense(scenario, truth, progress)
    cfg = scenario.estimator_config() if config is None else config
    estimates, seat_angles = estimate(cfg, sensors)
    return ScenarioResult(
        scenario=scenario,
        truth=truth,
        sensors=sensors,
        estimates=estimates,
        metrics=score(truth, estimates),
        seat_angles_rad=seat_angles,
    )
