"""Bad input raises the right `orthosis` exception, which also is the fitting builtin.

The tree (docs/api-contract.md): `OrthosisError(Exception)`; `ParameterError`, `ShapeError`,
`ConfigError`, `FrameError` also derive from `ValueError`; `NumericalError` from `ArithmeticError`.
Physically impossible parameters and numbers out of their range (masses, lengths, cut-off, dt,
noise densities) are `ParameterError`, an array of the wrong shape `ShapeError`, a non-finite
array value `NumericalError`, an unknown option name (seat) `ConfigError`. Each message names
what is wrong (asserted on a word of it).
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest

import orthosis
from orthosis import errors

REF = dict(m1=4.0, m2=10.3, m3=35.7, j1=0.367, j2=0.551, l1=0.5, l2=0.5)


def test_exception_tree() -> None:
    for name, builtin in [
        ("ParameterError", ValueError),
        ("ShapeError", ValueError),
        ("ConfigError", ValueError),
        ("FrameError", ValueError),
        ("NumericalError", ArithmeticError),
    ]:
        cls = getattr(errors, name)
        assert issubclass(cls, errors.OrthosisError) and issubclass(cls, builtin), name
        assert getattr(orthosis, name) is cls, f"orthosis does not re-export {name}"
    assert orthosis.OrthosisError is errors.OrthosisError
    assert issubclass(errors.OrthosisError, Exception)


def _check(info: pytest.ExceptionInfo[Exception], builtin: type[Exception], word: str) -> None:
    """Check that the error is an OrthosisError and a `builtin` and that its message names `word`.

    `word` is a regular expression that must start a word of the message (case-insensitive), so
    "cutoff" matches "cutoff_hz" but "g" alone does not match "got".
    """
    err = info.value
    assert isinstance(err, orthosis.OrthosisError)
    assert isinstance(err, builtin)
    assert re.search(rf"(?<![a-z0-9]){word}", str(err), re.IGNORECASE), (
        f"{word!r} not in message {str(err)!r}"
    )


@pytest.mark.parametrize(
    ("field", "value", "word"),
    [
        ("m1", -1.0, "m1"),
        ("m2", 0.0, "m2"),
        ("m3", -35.7, "m3"),
        ("j1", -0.1, "j1"),
        ("j2", 0.0, "j2"),
        ("l1", 0.0, "l1"),
        ("l2", -0.5, "l2"),
        ("d1", -0.1, "d1"),
        ("d2", -1.0, "d2"),
        ("g", 0.0, r"g\b"),
        ("m1", math.nan, "finite"),
        ("l2", math.inf, "finite"),
        ("j2", -math.inf, "finite"),
    ],
)
def test_body_params_rejects_impossible_values(field: str, value: float, word: str) -> None:
    kwargs: dict[str, float] = {**REF, field: value}
    with pytest.raises(orthosis.ParameterError) as info:
        orthosis.BodyParams(**kwargs)  # type: ignore[arg-type]
    _check(info, ValueError, word)
    with pytest.raises(orthosis.ParameterError) as info:
        orthosis.BodyParams.reference().replace(**{field: value})
    _check(info, ValueError, word)


def test_body_params_rejects_flat_seated_shank() -> None:
    # (19) needs cot(phi1,0): a horizontal seated shank is outside the model.
    with pytest.raises(orthosis.ParameterError) as info:
        orthosis.BodyParams(**REF, phi1_0=0.0)  # type: ignore[arg-type]
    _check(info, ValueError, "phi1_0")


@pytest.mark.parametrize(
    ("field", "value", "word"),
    [("mass", -1.45, "mass"), ("toe", math.nan, "finite"), ("ankle_height", -0.08, "ankle")],
)
def test_foot_params_rejects_impossible_values(field: str, value: float, word: str) -> None:
    with pytest.raises(orthosis.ParameterError) as info:
        orthosis.FootParams(**{field: value})
    _check(info, ValueError, word)


def test_zero_normal_force_has_no_centre_of_pressure() -> None:
    foot = orthosis.FootParams()
    with pytest.raises(orthosis.NumericalError) as info:
        foot.centre_of_pressure(0.0, 0.0)
    _check(info, ArithmeticError, "normal force")


@pytest.mark.parametrize("seat", ["balance", "Balanced ", "", "paper"])
def test_bad_seat_names(seat: str, ref_body: orthosis.BodyParams) -> None:
    with pytest.raises(orthosis.ConfigError) as info:
        orthosis.Model(ref_body, seat=seat)
    _check(info, ValueError, "seat")
    with pytest.raises(orthosis.ConfigError) as info:
        orthosis.EstimatorConfig(seat=seat)
    _check(info, ValueError, "seat")


@pytest.mark.parametrize(
    ("method", "args", "bad"),
    [
        ("mass_matrix", ([0.1, 0.2, 0.3],), "q"),
        ("mass_matrix", ([[0.1, 0.2]],), "q"),
        ("bias", ([0.1, 0.2], [0.0]), "qd"),
        ("seat_matrix", (np.zeros(4),), "q"),
        ("seat_forces", (1.0,), "q"),
        ("positions", ([1.0, 2.0, 3.0],), "q"),
        ("forward", ([1.7, 0.1], [0.0, 0.0], [1.0, 2.0, 3.0]), "u"),
        ("inverse", ([1.7, 0.1], [0.0, 0.0], np.zeros((2, 2))), "qdd"),
        ("ankle_reaction", ([1.7, 0.1], [0.0, 0.0, 0.0], [0.0, 0.0]), "qd"),
        ("energy", ([1.7], [0.0, 0.0]), "q"),
    ],
)
def test_model_wrong_shapes(
    method: str, args: tuple[Any, ...], bad: str, ref_body: orthosis.BodyParams
) -> None:
    model = orthosis.Model(ref_body)
    # The message names the argument and says "shape".
    with pytest.raises(orthosis.ShapeError) as info:
        getattr(model, method)(*args)
    _check(info, ValueError, "shape")
    with pytest.raises(orthosis.ShapeError, match=rf"\b{bad}\b"):
        getattr(model, method)(*args)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_model_non_finite_inputs(value: float, ref_body: orthosis.BodyParams) -> None:
    model = orthosis.Model(ref_body)
    with pytest.raises(orthosis.NumericalError) as info:
        model.mass_matrix([value, 0.1])
    _check(info, ArithmeticError, "finite")
    with pytest.raises(orthosis.NumericalError) as info:
        model.inverse([1.7, 0.1], [0.0, value], [0.0, 0.0])
    _check(info, ArithmeticError, "finite")
    with pytest.raises(orthosis.NumericalError) as info:
        model.forward([1.7, 0.1], [0.0, 0.0], [value, 0.0])
    _check(info, ArithmeticError, "finite")


@pytest.mark.parametrize(
    ("cutoff_hz", "dt", "word"),
    [(0.0, 1e-3, "cutoff"), (-40.0, 1e-3, "cutoff"), (40.0, 0.0, "dt"), (40.0, -1e-3, "dt"),
     (math.nan, 1e-3, "cutoff")],
)
def test_svf_rejects_bad_cutoff_and_dt(cutoff_hz: float, dt: float, word: str) -> None:
    with pytest.raises(orthosis.ParameterError) as info:
        orthosis.Svf(cutoff_hz, dt)
    _check(info, ValueError, word)


def test_svf_wrong_shape() -> None:
    with pytest.raises(orthosis.ShapeError) as info:
        orthosis.Svf().run(np.zeros((10, 2)))
    _check(info, ValueError, "shape")


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        (dict(cutoff_hz=0.0), "cutoff"),
        (dict(cutoff_hz=-1.0), "cutoff"),
        (dict(cutoff_hz=math.nan), "cutoff"),
        # Above the Nyquist frequency of the default 1 ms step the filter is meaningless.
        (dict(cutoff_hz=600.0), "cutoff"),
        (dict(dt=0.0), "dt"),
        (dict(dt=-0.001), "dt"),
        (dict(dt=math.inf), "dt"),
        (dict(seat_clearance=-0.08), "seat_clearance"),
        (dict(seat_clearance=0.0), "seat_clearance"),
        (dict(seat_calibration=True, calibration_samples=0), "calibration_samples"),
        # A negative count is as impossible as zero; it must not escape as a bare builtin error
        # (e.g. the OverflowError of an unsigned conversion) outside the OrthosisError tree.
        (dict(seat_calibration=True, calibration_samples=-1), "calibration_samples"),
        # A covariance density must be positive (S is inverted in the gain) and finite.
        (dict(process_noise=-np.ones(6)), "process_noise"),
        (dict(measurement_noise=np.array([100.0, 0.0])), "measurement_noise"),
        (dict(measurement_noise=np.array([100.0, math.nan])), "measurement_noise"),
    ],
)
def test_estimator_config_rejects_bad_values(kwargs: dict[str, Any], word: str) -> None:
    # A number outside its range is a ParameterError (an unknown option name a ConfigError).
    _config_rejects(kwargs, orthosis.ParameterError, word)


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        (dict(process_noise=np.ones(5)), "process_noise"),
        (dict(measurement_noise=np.ones(3)), "measurement_noise"),
    ],
)
def test_estimator_config_noise_shapes(kwargs: dict[str, Any], word: str) -> None:
    _config_rejects(kwargs, orthosis.ShapeError, word)


def _config_rejects(kwargs: dict[str, Any], error: type[Exception], word: str) -> None:
    with pytest.raises(error) as info:
        orthosis.EstimatorConfig(**kwargs)
    _check(info, ValueError, word)


@pytest.mark.parametrize(
    ("samples", "valid"),
    [
        (np.zeros((10, 5)), None),
        (np.zeros(6), None),
        (np.zeros((10, 6, 1)), None),
        (np.zeros((10, 6)), np.ones((10, 2), dtype=bool)),
        (np.zeros((10, 6)), np.ones((9, 3), dtype=bool)),
    ],
)
def test_estimator_run_wrong_shapes(samples: np.ndarray, valid: np.ndarray | None) -> None:
    est = orthosis.Estimator()
    with pytest.raises(orthosis.ShapeError) as info:
        est.run(samples, valid)
    _check(info, ValueError, "shape")
