"""Honest limits of the subject calibration (issue 13 item 6; docs/calibration.md, "Limits").

Each case puts into the simulation what the estimators' model does not know (a CoP offset in the
calibration recording, wrong foot geometry, a seat of another law, and two structural errors the
model cannot represent: an orthosis hinge off the knee's axis and a foot that rolls), calibrates
from the thigh-leading recording and evaluates ``mismatch`` with the identified model. The
assertions pin the measured behaviour with margins, including where the method fails: a test that
says "fails" fails the day the method stops failing there, so the documentation is revisited.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import pytest

from orthosis import BodyParams, EstimatorConfig, FootParams
from orthosis.calibration import (
    IDENTIFIED_BASE,
    CalibrationData,
    Identification,
    Options,
    base_parameters,
    bias_check,
    identify,
)
from orthosis.calibration.simulated import calibration_scenario, prior_for
from orthosis.sim.plant import PlantRecord
from orthosis.sim.runner import plant_key, run_scenario, sense, simulate_truth
from orthosis.sim.scenarios import Scenario, load_scenario

TRUE_BASE = base_parameters(BodyParams.reference())
_TRUTHS: dict[str, PlantRecord] = {}


def _truth(sc: Scenario) -> PlantRecord:
    key = plant_key(sc)
    if key not in _TRUTHS:
        _TRUTHS[key] = simulate_truth(sc)
    return _TRUTHS[key]


@dataclass(frozen=True)
class Case:
    """One calibrated evaluation of mismatch under a condition."""

    ident: Identification
    before: dict[str, Any]
    after: dict[str, Any] | None

    @property
    def worst_base_rel(self) -> float:
        return max(
            abs(self.ident.base_parameters[n] / TRUE_BASE[n] - 1.0) for n in IDENTIFIED_BASE
        )

    @property
    def worst_length_m(self) -> float:
        return max(abs(self.ident.values["l1"] - 0.5), abs(self.ident.values["l2"] - 0.5))


def _case(
    scenario: dict[str, Any] | None = None,
    calibration: dict[str, Any] | None = None,
    options: Options | None = None,
    foot: FootParams | None = None,
) -> Case:
    """Calibrate mismatch's wearer under the condition and evaluate mismatch."""
    sc = load_scenario("mismatch", scenario or {})
    cs = calibration_scenario(sc, "calibration", calibration)
    s = sense(cs, _truth(cs))
    data = CalibrationData.from_samples(
        s.samples, cs.dt_s, has_shear=False, foot=foot or cs.foot(), name="calibration"
    )
    ident = identify(data, prior_for(sc), options)
    before = run_scenario(sc, _truth(sc))
    after = None
    if ident.physical:
        cfg = ident.estimator_config(sc.estimator_config(), has_shear=False)
        if foot is not None:
            cfg = EstimatorConfig(**{**_kwargs(cfg), "foot": foot})
        after = run_scenario(sc, before.truth, cfg).metrics["OBS"].to_dict()
    return Case(ident, before.metrics["OBS"].to_dict(), after)


def _kwargs(cfg: EstimatorConfig) -> dict[str, Any]:
    d = cfg.to_dict()
    return {
        "body": cfg.body,
        "seat": d["seat"],
        "seat_law": cfg.seat_law,
        "grf_shear": d["grf_shear"],
        "model_shear": d["model_shear"],
    }


def test_a_cop_offset_in_the_calibration_recording() -> None:
    offset = {"sensors.cop_offset_m": 0.015, "sensors.cop_offset_time_s": 0.0}
    estimated = _case(calibration=offset)
    assert abs(estimated.ident.cop_offsets_m[0] - 0.015) < 0.001
    assert estimated.worst_base_rel < 0.02 and estimated.after is not None
    assert estimated.after["peak_error_nm"] < 5.0
    ignored = _case(calibration=offset, options=Options(estimate_cop_offset=False))
    assert ignored.worst_base_rel > 0.15  # measured: a22 +21 %, l2 -28 mm
    assert ignored.after is not None and ignored.after["peak_error_nm"] > 8.0


@pytest.mark.parametrize(
    ("foot", "peak_limit", "base_limit"),
    [
        # both insole cells 10 mm further toward the toe than assumed: a CoP offset, absorbed
        (FootParams(toe=0.16, heel=0.04), 5.0, 0.02),
        # the ankle 10 mm higher above the sole than assumed: the shear's lever arm
        (FootParams(ankle_height=0.09), 5.0, 0.02),
        # the toe cell 10 mm further than assumed (the span 5 % long): a CoP error that grows
        # with the CoP, not absorbed: a22 +8 %, l2 +17 mm, yet OBS within the mismatch threshold
        (FootParams(toe=0.16), 12.0, 0.10),
    ],
)
def test_foot_geometry_errors(foot: FootParams, peak_limit: float, base_limit: float) -> None:
    case = _case(foot=foot)
    assert case.after is not None
    assert case.after["peak_error_nm"] < peak_limit
    assert case.worst_base_rel < base_limit
    assert abs(case.after["seated_mean_nm"]) < 0.05 and abs(case.after["standing_mean_nm"]) < 0.05


def test_the_span_error_biases_the_parameters() -> None:
    case = _case(foot=FootParams(toe=0.16))
    assert case.worst_base_rel > 0.05 and case.worst_length_m > 0.01


@pytest.mark.parametrize("plant", [{"plant.seat": "literal"}, {"plant.seat_clearance_m": 0.12}])
def test_a_seat_of_another_law_is_fitted_not_assumed(plant: dict[str, Any]) -> None:
    fitted = _case(scenario=plant)
    assert fitted.before["peak_error_nm"] > 50.0
    assert fitted.after is not None and fitted.after["peak_error_nm"] < 5.0
    assert abs(fitted.after["seated_mean_nm"]) < 0.05
    assumed = _case(scenario=plant, options=Options(fit_seat=False))
    assert assumed.after is not None
    assert assumed.after["peak_error_nm"] > 25.0 or abs(assumed.after["seated_mean_nm"]) > 5.0


def test_structural_error_hinge_off_the_knee_axis() -> None:
    """The orthosis's hinge 10 mm from the knee's axis, its thigh cuff 0.2 m up.

    The knee encoder reads the bar's angle, not the knee's. The estimators without calibration are
    far off (the wrong angle enters the model: 205 N m peak); calibrated, the identified parameters
    absorb part of it but are biased by 20 %, and OBS stays near the 12 N m threshold along the
    shank. A hinge off the axis toward the front shifts the standing angle: OBS's standing mean is
    off by 10 N m, the method fails there (docs/calibration.md).
    """
    along = _case(
        scenario={"sensors.knee_axis_offset_m": [0.01, 0.0]},
        calibration={"sensors.knee_axis_offset_m": [0.01, 0.0]},
    )
    assert along.before["peak_error_nm"] > 100.0
    assert along.after is not None and 8.0 < along.after["peak_error_nm"] < 15.0
    assert along.worst_base_rel > 0.1
    front = _case(
        scenario={"sensors.knee_axis_offset_m": [0.0, 0.01]},
        calibration={"sensors.knee_axis_offset_m": [0.0, 0.01]},
    )
    assert front.after is not None
    assert front.after["standing_mean_nm"] > 5.0  # fails the 0.05 N m of the scenarios
    assert front.after["peak_error_nm"] > 12.0


def test_structural_error_a_rolling_foot() -> None:
    """The ankle rolls over the sole by 50 mm per radian of shank rotation.

    The CoP relative to the ankle drifts with the pose. The parameters absorb it with a bias (a11 +5
    %, l1 +25 mm, beyond the calibration's 2 % and 2 mm), while OBS keeps its accuracy (4.2 N m
    peak).
    """
    case = _case(
        scenario={"sensors.foot_roll_radius_m": 0.05},
        calibration={"sensors.foot_roll_radius_m": 0.05},
    )
    assert case.worst_base_rel > 0.03 and case.worst_length_m > 0.01
    assert case.after is not None and case.after["peak_error_nm"] < 6.0
    assert json.dumps(case.after)  # plain numbers


def test_the_bias_check_catches_a_structural_error_with_two_different_motions() -> None:
    """Two different motions reveal a structural error that two recordings of one motion hide.

    Two recordings of one motion share the error's bias and agree; the thigh-leading and the gentle
    motion are biased differently by it, and the bias check flags them. Without the error the two
    motions agree (no false alarm).
    """
    wearer = load_scenario("mismatch")
    prior = prior_for(wearer)

    def ident(calibration: str, overrides: dict[str, Any]) -> Identification:
        cs = calibration_scenario(wearer, calibration, overrides)
        s = sense(cs, _truth(cs))
        data = CalibrationData.from_samples(s.samples, cs.dt_s, has_shear=False, foot=cs.foot())
        return identify(data, prior)

    hinge = {"sensors.knee_axis_offset_m": [0.005, 0.0]}
    different = bias_check(ident("calibration", hinge), ident("calibration-gentle", hinge))
    assert not different.consistent
    same = bias_check(ident("calibration", hinge), ident("calibration", {**hinge, "seed": 77}))
    assert same.consistent
    assert bias_check(ident("calibration", {}), ident("calibration-gentle", {})).consistent
