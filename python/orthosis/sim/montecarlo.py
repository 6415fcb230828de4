"""Robustness study beyond the paper: many randomly perturbed estimator models against one plant.

The paper drew one random parameter set ("Mod.", each value off by up to +-20 %). Here ``N`` models
are drawn: each of the masses ``m1 m2 m3``, inertias ``j1 j2`` and lengths ``l1 l2`` of Table 1
"Ref." is multiplied by an independent factor uniform in [0.8, 1.2]; ``g``, the damping and the
initial angles (the scenario's) are untouched. The plant is simulated and sensed once (the
scenario's sensor conditions, by default those of ``mismatch``: no shear, no noise) and the ``N``
estimator bundles run over the same readings. Each run is one batch call into the core, a few
milliseconds, so 200 draws take seconds on one core and no worker processes are needed.

With ``calibration`` (``orthosis simulate --monte-carlo N --calibrate``) each drawn model is also
the prior of an identification from one calibration recording of the same plant
(:mod:`orthosis.calibration.simulated`, simulated once), and the identified model is evaluated on
the same readings: :attr:`MonteCarloResult.calibrated` holds those metrics, so the distributions
with and without calibration come from the same draws.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis._core import BodyParams
from orthosis.metrics import METRIC_NAMES, percentiles
from orthosis.sim.plant import PlantRecord
from orthosis.sim.runner import ESTIMATORS, estimate, score, sense, simulate_truth
from orthosis.sim.scenarios import Scenario

#: The perturbed parameters, in the column order of :attr:`MonteCarloResult.factors`.
PERTURBED: tuple[str, ...] = ("m1", "m2", "m3", "j1", "j2", "l1", "l2")
#: Half-width of the uniform relative perturbation.
SPREAD = 0.20
#: Mixed into the seed so the parameter draws are independent of the sensor noise of the same seed.
_DRAW_STREAM = 0x4D43


@dataclass(frozen=True)
class MonteCarloResult:
    """The outcome of the robustness study.

    Attributes
    ----------
    scenario : Scenario
        The scenario whose plant and sensor conditions were used.
    seed : int
        Seed of the parameter draws.
    factors : ndarray
        ``(N, 7)`` relative factors, columns as :data:`PERTURBED`.
    values : dict
        ``values[estimator][metric]`` is the ``(N,)`` array of that metric over the draws.
    truth : PlantRecord
        The one plant run.
    calibrated : dict or None
        As :attr:`values` for the models identified with each draw as the prior (None without
        calibration).
    calibration : str
        The calibration scenario ("" without).
    """

    scenario: Scenario
    seed: int
    factors: NDArray[np.float64]
    values: dict[str, dict[str, NDArray[np.float64]]]
    truth: PlantRecord
    calibrated: dict[str, dict[str, NDArray[np.float64]]] | None = None
    calibration: str = ""

    @property
    def draws(self) -> int:
        """Number of draws."""
        return int(self.factors.shape[0])

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """``p5``, ``p50``, ``p95`` per estimator and metric."""
        return {
            name: {metric: percentiles(v) for metric, v in per.items()}
            for name, per in self.values.items()
        }

    def summary_calibrated(self) -> dict[str, dict[str, dict[str, float]]] | None:
        """As :meth:`summary` for the calibrated models (None without calibration)."""
        if self.calibrated is None:
            return None
        return {
            name: {metric: percentiles(v) for metric, v in per.items()}
            for name, per in self.calibrated.items()
        }

    def to_json(self) -> dict[str, Any]:
        """Return the ``monte-carlo.json`` document's ``monte_carlo`` entry."""
        doc: dict[str, Any] = {
            "scenario": self.scenario.name,
            "draws": self.draws,
            "seed": self.seed,
            "spread": SPREAD,
            "perturbed": list(PERTURBED),
            "reference_peak_nm": self.truth.reference_peak_nm,
            "estimators": self.summary(),
        }
        cal = self.summary_calibrated()
        if cal is not None:
            doc["calibration"] = self.calibration
            doc["estimators_calibrated"] = cal
        return doc


def draw_bodies(
    base: BodyParams, n: int, seed: int
) -> tuple[list[BodyParams], NDArray[np.float64]]:
    """Draw `n` perturbed bodies around Table 1 "Ref." with the initial angles of `base`.

    Parameters
    ----------
    base : orthosis.BodyParams
        Supplies ``g``, the damping and the initial angles (kept as they are).
    n : int
        Number of draws.
    seed : int
        Seed of the draws.

    Returns
    -------
    bodies : list of orthosis.BodyParams
        The drawn bodies.
    factors : ndarray
        ``(n, 7)`` relative factors, columns as :data:`PERTURBED`.
    """
    rng = np.random.default_rng([seed, _DRAW_STREAM])
    factors = rng.uniform(1.0 - SPREAD, 1.0 + SPREAD, size=(n, len(PERTURBED)))
    ref = BodyParams.reference().to_dict()
    bodies = [
        base.replace(**{name: ref[name] * float(f) for name, f in zip(PERTURBED, row, strict=True)})
        for row in factors
    ]
    return bodies, factors


def run_monte_carlo(
    scenario: Scenario,
    draws: int,
    seed: int,
    progress: Callable[[int, int], None] | None = None,
    calibration: str | None = None,
) -> MonteCarloResult:
    """Run the robustness study.

    Parameters
    ----------
    scenario : Scenario
        Plant, sensor conditions and estimator settings (its estimator body supplies only the
        initial angles; the masses, inertias and lengths are drawn).
    draws : int
        Number of estimator models, >= 1.
    seed : int
        Seed of the parameter draws (the sensor noise uses the scenario's seed).
    progress : callable, optional
        Called as ``progress(done, total)`` after each draw.
    calibration : str, optional
        A calibration scenario (``"calibration"``): each draw is also the prior of an
        identification from it, and the identified model is evaluated too.

    Returns
    -------
    MonteCarloResult
        Per-draw metrics and their percentiles.
    """
    if draws < 1:
        raise ValueError(f"draws must be >= 1, got {draws}")
    truth = simulate_truth(scenario)
    sensors = sense(scenario, truth)
    bodies, factors = draw_bodies(scenario.estimator_body(), draws, seed)
    values = {name: {m: np.empty(draws) for m in METRIC_NAMES} for name in ESTIMATORS}
    calibrated = None
    if calibration is not None:
        from orthosis.calibration.identify import identify
        from orthosis.calibration.simulated import (
            calibration_scenario,
            prior_for,
            record_calibration,
        )

        run = record_calibration(calibration_scenario(scenario, calibration))
        calibrated = {name: {m: np.empty(draws) for m in METRIC_NAMES} for name in ESTIMATORS}
        has_shear = bool(scenario.table["sensors"]["shear"])
    for i, body in enumerate(bodies):
        estimates, _ = estimate(scenario.estimator_config(body), sensors)
        for name, metrics in score(truth, estimates).items():
            for metric, value in metrics.to_dict().items():
                values[name][metric][i] = value
        if calibrated is not None:
            ident = identify(run.data, prior_for(scenario, body))
            config = ident.estimator_config(scenario.estimator_config(body), has_shear=has_shear)
            estimates, _ = estimate(config, sensors)
            for name, metrics in score(truth, estimates).items():
                for metric, value in metrics.to_dict().items():
                    calibrated[name][metric][i] = value
        if progress is not None:
            progress(i + 1, draws)
    return MonteCarloResult(
        scenario=scenario,
        seed=seed,
        factors=factors,
        values=values,
        truth=truth,
        calibrated=calibrated,
        calibration=calibration or "",
    )
