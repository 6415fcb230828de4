"""Identification of the wearer's model from simulated calibration recordings.

Against the simulated truth (Table 1 "Ref."), with the estimators' assumed model (Table 1 "Mod.")
as the prior.

The thresholds are issue 13's: the thigh-leading calibration identifies the base parameters within
2 % and the lengths within 2 mm at 10 noise seeds; the bias check flags a calibration recording
with a CoP offset when the offset is not estimated.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthosis import BodyParams
from orthosis.calibration import (
    IDENTIFIED_BASE,
    CalibrationData,
    Identification,
    Options,
    Prior,
    base_parameters,
    bias_check,
    format_identification,
    identifiability,
    identify,
)
from orthosis.calibration.report import UNEXCITED_CONDITION
from orthosis.calibration.simulated import calibration_scenario, record_calibration
from orthosis.errors import ConfigError
from orthosis.sim.runner import sense, simulate_truth
from orthosis.sim.scenarios import Scenario, load_scenario

TRUE = BodyParams.reference()
TRUE_BASE = base_parameters(TRUE)
PRIOR = Prior(body=BodyParams.modified())


def _errors(ident: Identification) -> tuple[dict[str, float], float, float]:
    rel = {n: ident.base_parameters[n] / TRUE_BASE[n] - 1.0 for n in IDENTIFIED_BASE}
    return rel, ident.values["l1"] - TRUE.l1, ident.values["l2"] - TRUE.l2


def _data(scenario: Scenario, truth: object, seed: int | None = None) -> CalibrationData:
    if seed is not None:
        scenario = Scenario(
            scenario.name, {**scenario.table, "seed": seed}, scenario.source
        )
    s = sense(scenario, truth)  # type: ignore[arg-type]
    return CalibrationData.from_samples(
        s.samples,
        scenario.dt_s,
        valid=s.valid,
        has_shear=bool(scenario.table["sensors"]["shear"]),
        foot=scenario.foot(),
        name=f"{scenario.name} seed {scenario.seed}",
    )


@pytest.fixture(scope="module")
def thigh_leading() -> tuple[Scenario, object]:
    """Simulate the thigh-leading calibration of the mismatch scenario's wearer once."""
    sc = calibration_scenario(load_scenario("mismatch"), "calibration")
    return sc, simulate_truth(sc)


@pytest.fixture(scope="module")
def gentle() -> tuple[Scenario, object]:
    sc = calibration_scenario(load_scenario("mismatch"), "calibration-gentle")
    return sc, simulate_truth(sc)


@pytest.mark.slow
def test_thigh_leading_calibration_identifies_base_parameters_and_lengths_at_10_seeds(
    thigh_leading: tuple[Scenario, object],
) -> None:
    sc, truth = thigh_leading
    worst_rel = 0.0
    worst_len = 0.0
    for seed in range(1013, 1023):
        ident = identify(_data(sc, truth, seed), PRIOR)
        rel, e1, e2 = _errors(ident)
        worst_rel = max(worst_rel, *(abs(v) for v in rel.values()))
        worst_len = max(worst_len, abs(e1), abs(e2))
        assert all(abs(v) < 0.02 for v in rel.values()), (seed, rel)
        assert abs(e1) < 0.002 and abs(e2) < 0.002, (seed, e1, e2)
        assert identifiability(ident).all_excited, seed
    # the margin the documentation quotes (docs/calibration.md): well inside the thresholds
    assert worst_rel < 0.01 and worst_len < 0.001


def test_identification_recovers_the_seat_law_and_the_seated_pose(
    thigh_leading: tuple[Scenario, object],
) -> None:
    sc, truth = thigh_leading
    ident = identify(_data(sc, truth), PRIOR)
    true_seat = sc.plant_model().seat_coefficients
    c_v, c_h, h_so = ident.seat_law
    assert abs(c_v / true_seat[0] - 1.0) < 0.01
    assert abs(c_h / true_seat[1] - 1.0) < 0.05
    assert abs(h_so - true_seat[2]) < 0.002
    assert ident.body is not None
    assert abs(ident.body.phi1_0 - np.radians(100.0)) < 1e-3
    assert abs(ident.body.phi2_0 - np.radians(5.0)) < 1e-3
    text = format_identification(ident, identifiability(ident), truth=TRUE)
    assert "every base parameter is excited" in text and "warning" not in text


def test_one_time_law_leaves_a11_against_a22_unexcited_and_the_prior_pins_it(
    gentle: tuple[Scenario, object], thigh_leading: tuple[Scenario, object]
) -> None:
    """One time law for both joints (the paper's motion, here slow) cannot separate a11, a22.

    The report says so; the prior pins that direction (base parameters within 2 %), plain least
    squares (a prior a thousand times wider) does not. The thigh-leading motion needs no prior.
    """
    sc, truth = gentle
    data = _data(sc, truth)
    ident = identify(data, PRIOR)
    report = identifiability(ident)
    assert report.condition_number > UNEXCITED_CONDITION
    assert len(report.unexcited) == 1
    weak = report.unexcited[0].components
    assert abs(weak["a11"]) > 0.5 and abs(weak["a22"]) > 0.5
    assert all(abs(v) < 0.1 for n, v in weak.items() if n not in ("a11", "a22"))
    assert np.isinf(report.std_rel["a11"]) and np.isinf(report.std_rel["a22"])
    assert "warning: unexcited direction" in format_identification(ident, report)
    rel, _, _ = _errors(ident)
    assert all(abs(v) < 0.02 for v in rel.values()), rel
    plain = dataclasses.replace(PRIOR, mass_rel=250.0, inertia_rel=300.0, length_rel=100.0)
    rel_plain, _, _ = _errors(identify(data, plain))
    assert max(abs(v) for v in rel_plain.values()) > 0.03, rel_plain

    sc, truth = thigh_leading
    data = _data(sc, truth)
    report = identifiability(identify(data, PRIOR))
    assert report.condition_number < 0.5 * UNEXCITED_CONDITION and report.all_excited
    rel_plain, _, _ = _errors(identify(data, plain))
    assert max(abs(v) for v in rel_plain.values()) < 0.02, rel_plain


def test_cop_offset_is_estimated_and_the_bias_check_flags_it_when_it_is_not() -> None:
    wearer = load_scenario("mismatch")
    offset = {"sensors.cop_offset_m": 0.015, "sensors.cop_offset_time_s": 0.0}
    clean = record_calibration(calibration_scenario(wearer, "calibration", {"seed": 5})).data
    biased = record_calibration(calibration_scenario(wearer, "calibration", offset)).data
    other = record_calibration(calibration_scenario(wearer, "calibration", {"seed": 6})).data

    estimated = identify(biased, PRIOR)
    assert abs(estimated.cop_offsets_m[0] - 0.015) < 0.001
    rel, e1, e2 = _errors(estimated)
    assert all(abs(v) < 0.02 for v in rel.values()) and max(abs(e1), abs(e2)) < 0.002
    assert bias_check(identify(clean, PRIOR), estimated).consistent

    fixed = Options(estimate_cop_offset=False)
    a, b = identify(clean, PRIOR, fixed), identify(biased, PRIOR, fixed)
    rel_b, _, _ = _errors(b)
    assert max(abs(v) for v in rel_b.values()) > 0.05  # the offset biases the parameters
    check = bias_check(a, b)
    assert not check.consistent and any("differs" in f for f in check.flagged)
    # two clean recordings agree: the check does not cry wolf
    assert bias_check(a, identify(other, PRIOR, fixed)).consistent


def test_two_recordings_identified_together(thigh_leading: tuple[Scenario, object]) -> None:
    sc, truth = thigh_leading
    together = identify([_data(sc, truth, 1013), _data(sc, truth, 1014)], PRIOR)
    rel, e1, e2 = _errors(together)
    assert len(together.cop_offsets_m) == 2 and len(together.recordings) == 2
    assert all(abs(v) < 0.02 for v in rel.values()) and max(abs(e1), abs(e2)) < 0.002


def test_gaps_in_a_recording_are_dropped_not_filled(thigh_leading: tuple[Scenario, object]) -> None:
    sc, truth = thigh_leading
    s = sense(sc, truth)  # type: ignore[arg-type]
    valid = s.valid.copy()
    valid[1500:1520, 2] = False  # 20 ms of insole lost mid-rise
    samples = s.samples.copy()
    samples[1500:1520, 2:] = 1e6  # garbage where the insole is invalid
    data = CalibrationData.from_samples(
        samples, sc.dt_s, valid=valid, has_shear=False, foot=sc.foot()
    )
    assert not np.any((data.time_s > 1.45) & (data.time_s < 1.57))
    assert data.notes and "invalid" in data.notes[0]
    rel, e1, e2 = _errors(identify(data, PRIOR))
    assert all(abs(v) < 0.02 for v in rel.values()) and max(abs(e1), abs(e2)) < 0.002


def test_recordings_that_cannot_calibrate_are_refused(
    thigh_leading: tuple[Scenario, object],
) -> None:
    sc, truth = thigh_leading
    s = sense(sc, truth)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="too short"):
        CalibrationData.from_samples(s.samples[:1000], sc.dt_s, has_shear=False)
    with pytest.raises(ConfigError, match="Nyquist"):
        CalibrationData.from_samples(s.samples[::100], 0.1, has_shear=False)
    with pytest.raises(ConfigError, match="valid"):
        CalibrationData.from_samples(
            s.samples, sc.dt_s, valid=np.zeros((s.samples.shape[0], 3), bool), has_shear=False
        )
