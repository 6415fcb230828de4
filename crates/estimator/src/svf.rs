//! Third-order state-variable filter (paper section 5.1): a Butterworth low pass
//! `G(s) = w^3 / (s^3 + 2 w s^2 + 2 w^2 s + w^3)` whose states are the filtered angle and its first
//! two derivatives, discretized exactly with a first-order hold on the input (DESIGN.md section 5:
//! a zero-order hold aliases the input staircase into the second derivative).
//!
//! Continuous model (controllable canonical form), `x = [y, y', y'']`:
//! `x' = A x + B u`, `A = [[0, 1, 0], [0, 0, 1], [-w^3, -2 w^2, -2 w]]`, `B = [0, 0, w^3]`.
//! With the input linear between samples, `x[k+1] = Phi x[k] + G0 u[k] + G1 (u[k+1] - u[k])`,
//! where the blocks come from the exponential of the augmented matrix `[[A, B, 0], [0, 0, 1],
//! [0, 0, 0]] dt`: `Phi = e^{A dt}`, `G0` its (1,2) block and `G1` its (1,3) block over `dt`.

use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::linalg::expm;
use crate::params::ParamError;

/// Time constants `2 / w` a transient of the SVF is given to settle before the ID estimate it
/// feeds counts as valid again: `exp(-8) = 3.4e-4` of the transient is left. Measured on
/// `cop-step` (40 Hz): after 1 to 50 lost ankle samples mid-rise the ID estimate is within 1 N m
/// of the run without the gap from 9 to 61 samples after the gap, inside the 64-sample window.
pub const SETTLE_TIME_CONSTANTS: f64 = 8.0;

/// One channel of the state-variable filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Svf {
    phi: Matrix3<f64>,
    g0: Vector3<f64>,
    g1: Vector3<f64>,
    state: Vector3<f64>,
    last_input: f64,
    started: bool,
    cutoff_hz: f64,
    dt: f64,
}

impl Svf {
    /// A filter with cut-off `cutoff_hz` (Hz) sampled every `dt` (s); the cut-off must lie below
    /// the Nyquist frequency.
    pub fn new(cutoff_hz: f64, dt: f64) -> Result<Self, ParamError> {
        if !cutoff_hz.is_finite() {
            return Err(ParamError::NotFinite("cutoff_hz"));
        }
        if !dt.is_finite() {
            return Err(ParamError::NotFinite("dt"));
        }
        if cutoff_hz <= 0.0 {
            return Err(ParamError::NotPositive("cutoff_hz"));
        }
        if dt <= 0.0 {
            return Err(ParamError::NotPositive("dt"));
        }
        if cutoff_hz * dt >= 0.5 {
            return Err(ParamError::AboveNyquist("cutoff_hz"));
        }
        let w = 2.0 * core::f64::consts::PI * cutoff_hz;
        // Augmented generator times dt, in the balanced coordinates x' = D x,
        // D = diag(1, 1/w, 1/w^2), where every entry is of the order of w dt (the plain form has
        // entries up to w^3 dt ~ 1.6e4, which costs four digits in the exponential). Rows/cols
        // 0..3 the filter [A', B'], 3 the input, 4 the input's change per step (so the (3, 4)
        // entry is 1 and the exponential's (0..3, 4) block is G1 directly).
        let wd = w * dt;
        let z = SMatrix::<f64, 5, 5>::from_fn(|r, c| match (r, c) {
            (0, 1) | (1, 2) | (2, 3) => wd,
            (2, 0) => -wd,
            (2, 1) | (2, 2) => -2.0 * wd,
            (3, 4) => 1.0,
            _ => 0.0,
        });
        let e = expm(&z);
        // Back to x = D^-1 x': Phi = D^-1 Phi' D, G = D^-1 G'.
        let d = Vector3::new(1.0, w, w * w);
        let phi = Matrix3::from_fn(|r, c| {
            e.get((r, c)).copied().unwrap_or(0.0) * d.get(r).copied().unwrap_or(0.0)
                / d.get(c).copied().unwrap_or(1.0)
        });
        let g0 = Vector3::from_fn(|r, _| {
            e.get((r, 3)).copied().unwrap_or(0.0) * d.get(r).copied().unwrap_or(0.0)
        });
        let g1 = Vector3::from_fn(|r, _| {
            e.get((r, 4)).copied().unwrap_or(0.0) * d.get(r).copied().unwrap_or(0.0)
        });
        Ok(Self {
            phi,
            g0,
            g1,
            state: Vector3::zeros(),
            last_input: 0.0,
            started: false,
            cutoff_hz,
            dt,
        })
    }

    /// Cut-off frequency (Hz).
    pub fn cutoff_hz(&self) -> f64 {
        self.cutoff_hz
    }

    /// Samples after which a transient of the filter (its start from rest, or the error an
    /// extrapolated input left) has decayed to `exp(-SETTLE_TIME_CONSTANTS)` of its size:
    /// [`SETTLE_TIME_CONSTANTS`] times the slowest time constant `2 / w` of the third-order
    /// Butterworth (poles `-w` and `-w/2 +- j w sqrt(3)/2`); 64 samples at 40 Hz and 1 kHz.
    pub fn settle_samples(&self) -> u32 {
        let w = 2.0 * core::f64::consts::PI * self.cutoff_hz;
        let n = libm::ceil(SETTLE_TIME_CONSTANTS * 2.0 / w / self.dt - 1e-9);
        if n.is_finite() && n >= 1.0 && n < f64::from(u32::MAX) {
            n as u32
        } else {
            u32::MAX
        }
    }

    /// Sample period (s).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Forgets the history; the next input starts the filter at rest.
    pub fn reset(&mut self) {
        self.started = false;
        self.state = Vector3::zeros();
        self.last_input = 0.0;
    }

    /// True once the filter has seen its first input.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Feeds the next input sample and returns `[y, y', y'']` (units of the input per s^k).
    /// The first sample starts the filter at rest, state `[u0, 0, 0]`.
    #[inline]
    pub fn update(&mut self, u: f64) -> Vector3<f64> {
        if self.started {
            self.state =
                self.phi * self.state + self.g0 * self.last_input + self.g1 * (u - self.last_input);
        } else {
            self.state = Vector3::new(u, 0.0, 0.0);
            self.started = true;
        }
        self.last_input = u;
        self.state
    }

    /// The input to use when the measurement is missing: the last input advanced by the filtered
    /// rate over one step (no step is injected, unlike holding the last value).
    #[inline]
    pub fn extrapolated_input(&self) -> f64 {
        self.last_input + self.state.y * self.dt
    }

    /// Filter state `[y, y', y'']`.
    pub fn state(&self) -> Vector3<f64> {
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dc_gain_and_start_at_rest() {
        let mut f = Svf::new(40.0, 1e-3).unwrap();
        let first = f.update(1.25);
        assert_eq!(first, Vector3::new(1.25, 0.0, 0.0));
        let mut x = first;
        for _ in 0..2000 {
            x = f.update(1.25);
        }
        assert!((x.x - 1.25).abs() < 1e-12 && x.y.abs() < 1e-9 && x.z.abs() < 1e-6);
    }

    #[test]
    fn ramp_rate_and_delay() {
        // A ramp of slope 2 rad/s: rate -> 2, lag -> 2/w (low-frequency group delay).
        let dt = 1e-3;
        let mut f = Svf::new(40.0, dt).unwrap();
        let mut x = Vector3::zeros();
        for k in 0..2000 {
            x = f.update(2.0 * k as f64 * dt);
        }
        let t = 1999.0 * dt;
        let w = 2.0 * core::f64::consts::PI * 40.0;
        assert!((x.y - 2.0).abs() < 1e-9);
        let lag = (2.0 * t - x.x) / 2.0;
        assert!((lag - 2.0 / w).abs() < 1e-9, "lag {lag}");
    }

    #[test]
    fn rejects_bad_settings() {
        assert_eq!(
            Svf::new(0.0, 1e-3),
            Err(ParamError::NotPositive("cutoff_hz"))
        );
        assert_eq!(
            Svf::new(600.0, 1e-3),
            Err(ParamError::AboveNyquist("cutoff_hz"))
        );
        assert_eq!(Svf::new(40.0, f64::NAN), Err(ParamError::NotFinite("dt")));
    }
}
