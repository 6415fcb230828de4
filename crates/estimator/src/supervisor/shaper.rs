//! The command shaper: magnitude, rate and end-stop limits of the command.

use crate::params::ParamError;
use crate::settings::{Field, Rule, Settings};

const DEG: f64 = core::f64::consts::PI / 180.0;

/// Magnitude and rate limits of the command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapingConfig {
    /// Hard magnitude limit (N m); a bus frame can only lower the active limit below it.
    pub hard_limit_nm: f64,
    /// Rate limit of the command and of a falling limit (N m/s).
    pub rate_limit_nm_s: f64,
    /// Knee flexion below which the extension torque (> 0) is cut linearly to zero at
    /// `extension_stop_rad` (rad): protects the knee from hyperextension near the end stop.
    pub extension_band_rad: f64,
    /// Flexion at which no extension torque remains (rad).
    pub extension_stop_rad: f64,
    /// Flexion above which the flexion torque (< 0) is cut linearly to zero at
    /// `flexion_stop_rad` (rad).
    pub flexion_band_rad: f64,
    /// Flexion at which no flexion torque remains (rad).
    pub flexion_stop_rad: f64,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self {
            hard_limit_nm: 120.0,
            rate_limit_nm_s: 2000.0,
            extension_band_rad: 10.0 * DEG,
            extension_stop_rad: -2.0 * DEG,
            flexion_band_rad: 10.0 * DEG,
            flexion_stop_rad: 130.0 * DEG,
        }
    }
}

/// The limits by name (the Python keywords of `NodeConfig`).
impl Settings for ShapingConfig {
    fn fields(&mut self, visit: &mut dyn FnMut(Field<'_>)) {
        use Rule::{Finite, Positive};
        let f = Field::float;
        let hard = "Hard magnitude limit of the command (N m); the bus can only lower it.";
        visit(f("hard_limit_nm", hard, Positive, &mut self.hard_limit_nm));
        let rate = "Rate limit of the command and of a falling limit (N m/s).";
        visit(f(
            "rate_limit_nm_per_s",
            rate,
            Positive,
            &mut self.rate_limit_nm_s,
        ));
        let band = "Flexion below which the extension torque is cut linearly (rad).";
        visit(f(
            "extension_band_rad",
            band,
            Positive,
            &mut self.extension_band_rad,
        ));
        let stop = "Flexion at which no extension torque remains (rad).";
        visit(f(
            "extension_stop_rad",
            stop,
            Finite,
            &mut self.extension_stop_rad,
        ));
        let band = "Flexion above which the flexion torque is cut linearly (rad).";
        visit(f(
            "flexion_band_rad",
            band,
            Positive,
            &mut self.flexion_band_rad,
        ));
        let stop = "Flexion at which no flexion torque remains (rad).";
        visit(f(
            "flexion_stop_rad",
            stop,
            Finite,
            &mut self.flexion_stop_rad,
        ));
    }
}

/// Clamps `x` into `[lo, hi]` without `f64::clamp` (which panics when `lo > hi` or either is
/// NaN); a NaN `x` gives `lo`.
fn bound(x: f64, lo: f64, hi: f64) -> f64 {
    let y = if x.is_nan() { lo } else { x };
    y.max(lo).min(hi)
}

/// The command shaper: `|c| <= limit in force <= hard limit`, `|dc/dt| <= rate limit`, and the
/// angle-dependent end-stop limits. Every limit falls at most at the rate limit, so that clamping
/// to it never makes the command step faster than the rate limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shaper {
    cfg: ShapingConfig,
    dt: f64,
    bus_limit_nm: f64,
    limit_nm: f64,
    ext_limit_nm: f64,
    flex_limit_nm: f64,
    command_nm: f64,
}

impl Shaper {
    /// A shaper for cycles of `dt` seconds; validates the limits.
    pub fn new(cfg: ShapingConfig, dt: f64) -> Result<Self, ParamError> {
        cfg.validate()?;
        Rule::Positive.check("dt", dt)?;
        Ok(Self {
            cfg,
            dt,
            bus_limit_nm: cfg.hard_limit_nm,
            limit_nm: cfg.hard_limit_nm,
            ext_limit_nm: 0.0,
            flex_limit_nm: 0.0,
            command_nm: 0.0,
        })
    }

    /// The settings.
    pub fn config(&self) -> &ShapingConfig {
        &self.cfg
    }

    /// Lowers the requested limit (a request above it changes nothing); the limit in force
    /// follows at the rate limit.
    pub fn request_limit(&mut self, limit_nm: f64) {
        if limit_nm.is_finite() && limit_nm >= 0.0 {
            self.bus_limit_nm = self.bus_limit_nm.min(limit_nm);
        }
    }

    /// Back to the hard limit (on re-enable).
    pub fn reset_limit(&mut self) {
        self.bus_limit_nm = self.cfg.hard_limit_nm;
        self.limit_nm = self.cfg.hard_limit_nm;
    }

    /// The limit requested over the bus (N m), at most the hard limit.
    pub fn requested_limit_nm(&self) -> f64 {
        self.bus_limit_nm.min(self.cfg.hard_limit_nm)
    }

    /// The magnitude limit in force (N m): follows the requested limit down at the rate limit;
    /// `|command| <=` it always.
    pub fn active_limit_nm(&self) -> f64 {
        self.limit_nm
    }

    /// The last command (N m).
    pub fn command_nm(&self) -> f64 {
        self.command_nm
    }

    /// Shapes `target_nm` at knee flexion `flexion_rad`; `zero_rate_nm_s`, when given, is the
    /// safe-stop ramp (the command moves toward zero at that rate, never away from it, and
    /// never faster than the rate limit).
    pub fn shape(&mut self, target_nm: f64, flexion_rad: f64, zero_rate_nm_s: Option<f64>) -> f64 {
        let c = &self.cfg;
        let fall = c.rate_limit_nm_s * self.dt;
        self.limit_nm = self
            .requested_limit_nm()
            .max(self.limit_nm - fall)
            .min(c.hard_limit_nm)
            .max(0.0);
        let lim = self.limit_nm;
        let ext_scale = bound(
            (flexion_rad - c.extension_stop_rad) / c.extension_band_rad,
            0.0,
            1.0,
        );
        let flex_scale = bound(
            (c.flexion_stop_rad - flexion_rad) / c.flexion_band_rad,
            0.0,
            1.0,
        );
        let (ext_target, flex_target) = if flexion_rad.is_finite() {
            (lim * ext_scale, lim * flex_scale)
        } else {
            (0.0, 0.0)
        };
        self.ext_limit_nm = ext_target.max(self.ext_limit_nm - fall).min(lim).max(0.0);
        self.flex_limit_nm = flex_target.max(self.flex_limit_nm - fall).min(lim).max(0.0);
        let prev = self.command_nm;
        let next = match zero_rate_nm_s {
            Some(rate) => {
                let r = if rate.is_finite() { rate } else { fall };
                let step = (r * self.dt).max(0.0).min(fall);
                // Snap the last step to zero: rounding must not leave a residue of 1e-14 N m
                // that takes an extra cycle.
                if libm::fabs(prev) <= step * (1.0 + 1e-9) {
                    0.0
                } else if prev > 0.0 {
                    prev - step
                } else {
                    prev + step
                }
            }
            None => {
                let t = if target_nm.is_finite() {
                    target_nm
                } else {
                    0.0
                };
                bound(t, prev - fall, prev + fall)
            }
        };
        self.command_nm = bound(next, -self.flex_limit_nm, self.ext_limit_nm);
        self.command_nm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_handles_nan_and_inverted() {
        assert_eq!(bound(f64::NAN, -1.0, 1.0), -1.0);
        assert_eq!(bound(5.0, -1.0, 1.0), 1.0);
        assert_eq!(bound(-5.0, -1.0, 1.0), -1.0);
        // inverted bounds: no panic, hi wins
        assert_eq!(bound(0.0, 1.0, -1.0), -1.0);
    }
}
