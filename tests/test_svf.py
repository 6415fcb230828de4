"""State-variable filter: 3rd-order Butterworth G(s) = w^3 / (s^3 + 2 w s^2 + 2 w^2 s + w^3).

`Svf(cutoff_hz, dt).run(x)` returns (N, 3): the filtered angle, its rate and its acceleration, i.e.
the responses G, s G and s^2 G. Exact first-order-hold (FOH) discretization, started at rest on the
first sample (state [x0, 0, 0]).

Expectations computed here: G(jw) at the cut-off is 1 / (-1 + j): magnitude 1/sqrt(2), phase -135
deg (s G: w/sqrt(2), -45 deg; s^2 G: w^2/sqrt(2), +45 deg). At low frequency G ~ 1 - 2 s / w: a
ramp lags by exactly 2/w in steady state (for a 40 Hz cut-off 7.96 ms). The FOH interpolates the
samples linearly; the fundamental of a linearly interpolated sinusoid is scaled by sinc^2(f dt)
(0.9947 at 40 Hz and 1 ms) with no phase shift, the aliased images pass G at >= 960 Hz and add
< 1e-4 relative; so the sampled response is G(jw) sinc^2(f dt) to 1e-4.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import orthosis

DT = 1e-3


def butterworth(s: complex, w: float) -> complex:
    return w**3 / (s**3 + 2 * w * s**2 + 2 * w**2 * s + w**3)


def steady_response(y: np.ndarray, t: np.ndarray, omega: float) -> complex:
    """Complex gain of y relative to sin(omega t): least squares on sin, cos and an offset."""
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)])
    (a, b, _c), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(a, b)


def test_output_shape() -> None:
    out = orthosis.Svf(40.0, DT).run(np.zeros(17))
    assert out.shape == (17, 3)
    assert out.dtype == np.float64


def test_starts_at_rest_constant_input() -> None:
    """Started at rest on the first sample, a constant input passes with no transient."""
    c = 1.745  # rad, about the seated ankle angle
    w = 2 * math.pi * 40.0
    out = orthosis.Svf(40.0, DT).run(np.full(2000, c))
    # [c, 0, 0] is the filter's equilibrium; only rounding remains, ~1e-16 relative per step on
    # states of size c, c w, c w^2: 1e-12 relative to those scales is a wide margin.
    np.testing.assert_allclose(out[:, 0], c, rtol=1e-12)
    assert np.max(np.abs(out[:, 1])) <= 1e-12 * c * w
    assert np.max(np.abs(out[:, 2])) <= 1e-12 * c * w**2
    assert out[0, 0] == c


def test_dc_gain_is_one() -> None:
    w = 2 * math.pi * 40.0
    x = np.where(np.arange(1000) < 100, 0.0, 1.0)
    out = orthosis.Svf(40.0, DT).run(x)
    # 0.9 s after the step the slowest mode (decay rate w/2 = 126/s) is down by e^-113: what is
    # left is rounding.
    np.testing.assert_allclose(out[-1], [1.0, 0.0, 0.0], atol=1e-12 * w**2)
    assert out[-1, 0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("cutoff_hz", [40.0, 10.0])
def test_response_at_cutoff_matches_butterworth(cutoff_hz: float) -> None:
    w = 2 * math.pi * cutoff_hz
    n = 4000
    t = np.arange(n) * DT
    out = orthosis.Svf(cutoff_hz, DT).run(np.sin(w * t))
    # Fit over the last 2 s (an integer number of periods); the start-up transient has decayed by
    # e^-(w/2)(2 s) by then.
    window = slice(n - 2000, n)
    fir = np.sinc(cutoff_hz * DT) ** 2  # FOH fundamental factor (np.sinc(x) = sin(pi x)/(pi x))
    for k, name in enumerate(("angle", "rate", "acceleration")):
        measured = steady_response(out[window, k], t[window], w)
        analytic = (1j * w) ** k * butterworth(1j * w, w)
        # The requirement: magnitude and phase within 1 % of the analytic Butterworth.
        assert abs(measured) == pytest.approx(abs(analytic), rel=0.01), name
        phase, phase_expected = np.angle(measured), np.angle(analytic)
        assert abs(phase - phase_expected) <= 0.01 * abs(phase_expected), name
        # Sharper: the exact FOH response G sinc^2 to the 1e-4 aliasing bound of the module
        # docstring (1e-3 allowed); a zero-order hold or a one-sample delay misses this by > 5 %.
        assert abs(measured / (fir * analytic) - 1) <= 1e-3, name
    # The analytic values themselves (the module docstring's numbers).
    g = butterworth(1j * w, w)
    assert abs(g) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert math.degrees(np.angle(g)) == pytest.approx(-135.0, abs=1e-9)


def test_ramp_rate_and_delay() -> None:
    """A ramp: rate = slope, acceleration = 0, angle lags by exactly 2/w (low-frequency delay)."""
    cutoff_hz = 40.0
    w = 2 * math.pi * cutoff_hz
    slope = 0.7  # rad/s
    n = 1500
    t = np.arange(n) * DT
    x = 0.3 + slope * t
    out = orthosis.Svf(cutoff_hz, DT).run(x)
    # After 0.5 s the start-up transient (started at rest, the true rate is 0.7 rad/s) is down by
    # e^-63. The FOH reproduces a ramp exactly, so the steady state is the continuous one to
    # rounding: 1e-9 relative to the signal's scales.
    tail = slice(500, n)
    np.testing.assert_allclose(out[tail, 1], slope, rtol=1e-9)
    assert np.max(np.abs(out[tail, 2])) <= 1e-9 * slope * w
    delay = 2.0 / w
    np.testing.assert_allclose(out[tail, 0], 0.3 + slope * (t[tail] - delay), rtol=0, atol=1e-9)
    # Equivalently, the lag read off the output: (x - y) / slope = 2/w = 7.96 ms.
    lag = (x[tail] - out[tail, 0]) / slope
    assert np.max(np.abs(lag - delay)) <= 1e-8
    assert delay == pytest.approx(7.958e-3, rel=1e-3)


def test_low_frequency_group_delay() -> None:
    """A slow sine (1 Hz) is delayed by 2/w to within 1 %."""
    cutoff_hz = 40.0
    w = 2 * math.pi * cutoff_hz
    omega = 2 * math.pi * 1.0
    n = 5000
    t = np.arange(n) * DT
    out = orthosis.Svf(cutoff_hz, DT).run(np.sin(omega * t))
    measured = steady_response(out[1000:, 0], t[1000:], omega)
    delay = -np.angle(measured) / omega
    # The exact phase delay of G at w/40 differs from 2/w by O((omega/w)^2) ~ 1e-3 relative.
    assert delay == pytest.approx(2.0 / w, rel=0.01)
    assert abs(measured) == pytest.approx(1.0, abs=1e-3)


def test_bundle_svf_and_id_use_this_filter(make_path: Any) -> None:
    """The Estimator's SVF is this filter on [phi1, phi2]; its ID is (20) on the SVF output."""
    body = orthosis.BodyParams.reference()
    model = orthosis.Model(body)
    path = make_path(np.array([body.phi1_0, body.phi2_0]), np.deg2rad([90.0, 90.0]), 1.5)
    q = np.array([path(t)[0] for t in np.arange(-0.2, 1.8, DT)])
    # 250 N per cell: a plausible stance load (the API refuses a kg-like one)
    samples = np.column_stack([q[:, 0], q[:, 0] - q[:, 1], np.full((len(q), 4), 250.0)])
    out = orthosis.Estimator().run(samples)
    svf = out["svf"]
    # Same filter, same inputs (phi2 = phi1 - kappa is recomputed from the encoder readings, one
    # rounding): agreement to 1e-12 relative to each channel's scale.
    for k in range(2):
        ref = orthosis.Svf(40.0, DT).run(samples[:, 0] - (samples[:, 1] if k else 0.0))
        scale = np.max(np.abs(ref), axis=0)
        assert np.all(np.abs(svf[:, k, :] - ref) <= 1e-12 * scale + 1e-15), k
    id_expected = np.array(
        [model.inverse(svf[n, :, 0], svf[n, :, 1], svf[n, :, 2]) for n in range(len(q))]
    )
    # (20) evaluated by the same core on the same numbers: rounding only, torques <= 300 N m.
    np.testing.assert_allclose(out["id"], id_expected, rtol=0, atol=1e-9)
    # ID is flagged valid once the filter has settled from its start: 8 of its slowest time
    # constants 2 / w (64 samples at 40 Hz, 1 kHz).
    settle = math.ceil(8 * 2 / (2 * math.pi * 40.0) / DT)
    assert settle == 64
    assert not out["valid"][: settle - 1, 0].any() and np.all(out["valid"][settle - 1 :, 0])
