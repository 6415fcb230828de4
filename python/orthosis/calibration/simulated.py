"""Calibration in the simulator (``orthosis simulate --calibrate``).

A calibration recording of a scenario's wearer, identified, and the scenario evaluated with the
identified model.

The calibration recording is the packaged scenario ``calibration`` (or ``calibration-gentle``, or a
scenario file) run on the evaluated scenario's plant and foot: the same wearer and insole, with the
scenario's shear sensing, but the calibration's own motion, duration, noise and seed. The CoP step
and any other sensor event of the evaluated scenario are not copied: they belong to that run. The
prior is the evaluated scenario's estimator body (its assumed model: Table 1 "Mod." in the
mismatched scenarios, a draw in the Monte Carlo study).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from orthosis._core import BodyParams
from orthosis.calibration.data import CalibrationData, Smoothing
from orthosis.calibration.identify import Identification, Options, Prior, identify
from orthosis.sim.plant import PlantRecord
from orthosis.sim.runner import ScenarioResult, run_scenario, sense, simulate_truth
from orthosis.sim.scenarios import Scenario, load_scenario


def calibration_scenario(
    scenario: Scenario,
    calibration: str = "calibration",
    overrides: dict[str, Any] | None = None,
) -> Scenario:
    """Build the calibration recording's scenario for the wearer of `scenario`.

    Parameters
    ----------
    scenario : Scenario
        The evaluated scenario (its plant, foot and shear sensing are taken over).
    calibration : str
        ``"calibration"``, ``"calibration-gentle"`` or a scenario file.
    overrides : dict, optional
        Dotted overrides of the calibration scenario (``{"sensors.cop_offset_m": 0.01}``), applied
        after the wearer's tables.

    Returns
    -------
    Scenario
        The calibration run.
    """
    base = load_scenario(calibration)
    table = copy.deepcopy(base.table)
    table["plant"] = copy.deepcopy(scenario.table["plant"])
    table["foot"] = copy.deepcopy(scenario.table["foot"])
    table["sensors"]["shear"] = bool(scenario.table["sensors"]["shear"])
    table["name"] = f"{base.name} ({scenario.name}'s wearer)"
    out = Scenario(name=base.name, table=table, source=base.source)
    if overrides:
        from orthosis.sim.scenarios import resolve

        out = Scenario(name=out.name, table=resolve(table, overrides), source=out.source)
    return out


@dataclass(frozen=True)
class CalibrationRun:
    """A simulated calibration recording and its preparation.

    Attributes
    ----------
    scenario : Scenario
        The calibration scenario.
    truth : PlantRecord
        Its simulated truth.
    data : CalibrationData
        The prepared recording.
    """

    scenario: Scenario
    truth: PlantRecord
    data: CalibrationData


def record_calibration(
    scenario: Scenario, smoothing: Smoothing | None = None
) -> CalibrationRun:
    """Simulate and prepare one calibration recording.

    Parameters
    ----------
    scenario : Scenario
        A calibration scenario (:func:`calibration_scenario`).
    smoothing : Smoothing, optional
        Preparation settings.

    Returns
    -------
    CalibrationRun
        The recording.
    """
    truth = simulate_truth(scenario)
    sensors = sense(scenario, truth)
    data = CalibrationData.from_samples(
        sensors.samples,
        scenario.dt_s,
        valid=sensors.valid,
        has_shear=bool(scenario.table["sensors"]["shear"]),
        foot=scenario.foot(),
        smoothing=smoothing,
        name=f"{scenario.name} (seed {scenario.seed})",
    )
    return CalibrationRun(scenario=scenario, truth=truth, data=data)


def prior_for(scenario: Scenario, body: BodyParams | None = None) -> Prior:
    """Build the prior of a scenario: its estimators' assumed body (or `body`)."""
    return Prior(body=scenario.estimator_body() if body is None else body)


def run_calibrated(
    scenario: Scenario,
    ident: Identification,
    truth: PlantRecord | None = None,
) -> ScenarioResult:
    """Evaluate `scenario` with the identified model in place of its estimators' body and seat.

    Parameters
    ----------
    scenario : Scenario
        The evaluated scenario (its sensors, SVF and observer settings are kept).
    ident : Identification
        The identified model.
    truth : PlantRecord, optional
        The scenario's plant run, to reuse.

    Returns
    -------
    ScenarioResult
        Its run with the identified model (and the model shear where the insole has no shear).
    """
    config = ident.estimator_config(
        scenario.estimator_config(), has_shear=bool(scenario.table["sensors"]["shear"])
    )
    return run_scenario(scenario, truth, config)


def calibrate(
    scenario: Scenario,
    calibration: str = "calibration",
    options: Options | None = None,
    body: BodyParams | None = None,
) -> tuple[CalibrationRun, Identification]:
    """Record a calibration of `scenario`'s wearer and identify the model from it.

    Parameters
    ----------
    scenario : Scenario
        The evaluated scenario.
    calibration : str
        The calibration scenario (name or file).
    options : Options, optional
        Identification settings.
    body : BodyParams, optional
        The prior's body (default the scenario's estimator body).

    Returns
    -------
    run : CalibrationRun
        The calibration recording.
    ident : Identification
        The identified model.
    """
    run = record_calibration(calibration_scenario(scenario, calibration))
    return run, identify(run.data, prior_for(scenario, body), options)
