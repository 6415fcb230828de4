//! The per-cycle call: the sample of the cycle, the estimator step, the divergence gates,
//! supervision, the assist law and the command shaping, and the transmit frames.

use super::rx::{input_cause, CounterClock, Pending};
use super::{
    AssistSource, CycleOutput, Node, NodeConfig, RxFrame, Verdict, VerdictCounts,
    MAX_FRAMES_PER_CYCLE, STATUS_EVERY_CYCLES,
};
use crate::estimator::{Estimator, InputValidity, Sample};
use crate::grf::InsoleForces;
use crate::linalg::is_positive_definite;
use crate::observer::STATE_DIM;
use crate::params::ParamError;
use crate::settings::Settings;
use crate::supervisor::{CycleHealth, InputHealth, Shaper, Supervisor, SupervisorAction};
use crate::wire::{
    AliveCounter, CommandMode, E2eState, EstimatorState, EstimatorStatus, Insole, JointEncoder,
    KneeTorqueCommand, TorqueSource, WireFrame, FRAME_LEN, PROTOCOL_VERSION,
};
use crate::Vector2;

impl Node {
    /// Builds the node; validates the configuration ([`Settings::validate`]).
    pub fn new(cfg: NodeConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        let estimator = Estimator::new(cfg.estimator)?;
        let dt = cfg.estimator.dt;
        let b = cfg.estimator.body.values();
        let body_weight_n = (b.m1 + b.m2 + b.m3 + cfg.estimator.foot.mass_kg) * b.g;
        let supervisor = Supervisor::new(cfg.supervisor, dt)?;
        let shaper = Shaper::new(cfg.shaping, dt)?;
        Ok(Self {
            cfg,
            estimator,
            supervisor,
            shaper,
            rx_encoder: E2eState::default(),
            rx_insole: E2eState::default(),
            rx_drive: E2eState::default(),
            rx_estop: E2eState::default(),
            rx_limit: E2eState::default(),
            rx_re_enable: E2eState::default(),
            clock_encoder: CounterClock::EMPTY,
            clock_insole: CounterClock::EMPTY,
            clock_drive: CounterClock::EMPTY,
            tx_command: AliveCounter::ZERO,
            tx_status: AliveCounter::ZERO,
            health: CycleHealth {
                encoder: InputHealth::default(),
                insole: InputHealth::default(),
                drive: InputHealth::default(),
                drive_fault: false,
                estop: false,
                re_enable: false,
                observer_finite: true,
                divergence: false,
                overrun: false,
                started: false,
                calibrating: false,
            },
            last_angles: None,
            last_disturbance: None,
            innovation_run: 0,
            motor_nm: 0.0,
            re_enable_ack: 0,
            re_enable_pending: 0,
            counts: [0; 13],
            rejected_total: 0,
            deadline_misses: 0,
            body_weight_n,
            last_flexion_rad: f64::NAN,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NodeConfig {
        &self.cfg
    }

    /// The estimator bundle.
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// The supervisor.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// Received frames by verdict, indexed by the verdict's code.
    pub fn verdict_counts(&self) -> &VerdictCounts {
        &self.counts
    }

    /// One cycle: `frames` are those received for cycle `cycle` in arrival order; `verdicts`
    /// receives one verdict per frame (as many as fit). `last_call_us` is the duration of the
    /// previous call as measured by the caller (overrun check); `missed_deadline` says the
    /// previous command went out late (counted in the status frame).
    pub fn cycle(
        &mut self,
        cycle: u64,
        frames: &[RxFrame<'_>],
        verdicts: &mut [Verdict],
        last_call_us: f64,
        missed_deadline: bool,
    ) -> CycleOutput {
        let mut p = Pending::EMPTY;
        for (i, f) in frames.iter().enumerate() {
            let v = if i < MAX_FRAMES_PER_CYCLE {
                self.classify(cycle, f, &mut p)
            } else {
                Verdict::Overflow
            };
            if let Some(slot) = verdicts.get_mut(i) {
                *slot = v;
            }
            if let Some(c) = self.counts.get_mut(v as usize) {
                *c = c.wrapping_add(1);
            }
            if v != Verdict::Accepted {
                self.rejected_total = self.rejected_total.wrapping_add(1);
            }
        }
        if missed_deadline {
            self.deadline_misses = self.deadline_misses.wrapping_add(1);
        }

        // The sample of this cycle.
        let dt_us = libm::round(self.cfg.estimator.dt * 1e6) as u64;
        let (ankle_ok, knee_ok) = match p.encoder {
            Some(_) if !p.encoder_fault => p.encoder_sensor_ok,
            _ => (false, false),
        };
        let insole_ok = p.insole.is_some() && !p.insole_fault;
        let enc = p.encoder.unwrap_or(JointEncoder {
            ankle_fault: true,
            knee_fault: true,
            ankle_angle_rad: 0.0,
            knee_flexion_rad: 0.0,
        });
        let ins = p.insole.unwrap_or(Insole {
            fault: true,
            toe_normal_n: 0.0,
            heel_normal_n: 0.0,
            toe_shear_n: 0.0,
            heel_shear_n: 0.0,
        });
        let sample = Sample {
            time_us: cycle.wrapping_mul(dt_us),
            ankle_angle_rad: enc.ankle_angle_rad,
            knee_flexion_rad: enc.knee_flexion_rad,
            insole: InsoleForces {
                toe_normal_n: ins.toe_normal_n,
                heel_normal_n: ins.heel_normal_n,
                toe_shear_n: ins.toe_shear_n,
                heel_shear_n: ins.heel_shear_n,
            },
            valid: InputValidity {
                ankle: ankle_ok,
                knee: knee_ok,
                insole: insole_ok,
            },
        };
        if ankle_ok && knee_ok {
            self.last_angles = Some((
                Vector2::new(enc.ankle_angle_rad, enc.knee_flexion_rad),
                cycle,
            ));
            self.last_flexion_rad = enc.knee_flexion_rad;
        }
        let est = self.estimator.step(&sample);

        // Divergence gates (DESIGN.md section 8).
        let mut divergence = false;
        if est.obs_updated {
            let worst = libm::fabs(est.innovation.x).max(libm::fabs(est.innovation.y));
            if worst > self.cfg.supervisor.innovation_gate_rad {
                self.innovation_run = self.innovation_run.saturating_add(1);
            } else {
                self.innovation_run = 0;
            }
        }
        if self.innovation_run >= self.cfg.supervisor.innovation_cycles {
            divergence = true;
        }
        let z = est.disturbance;
        if libm::fabs(z.x).max(libm::fabs(z.y)) > self.cfg.supervisor.max_disturbance_nm {
            divergence = true;
        }
        if let Some(zp) = self.last_disturbance {
            let rate = (z - zp).abs().max() / self.cfg.estimator.dt;
            if rate > self.cfg.supervisor.max_disturbance_rate_nm_s {
                divergence = true;
            }
        }
        // Finite state; covariance symmetric (the Cholesky test reads one triangle only) and
        // positive definite.
        let cov = self.estimator.covariance();
        let mut symmetric = true;
        for r in 0..STATE_DIM {
            for c in (r + 1)..STATE_DIM {
                // the observer symmetrizes P exactly (each mirrored pair is one value)
                symmetric &= cov.get((r, c)) == cov.get((c, r));
            }
        }
        let observer_finite = symmetric
            && is_positive_definite(cov)
            && self.estimator.state().iter().all(|x| x.is_finite());
        if est.obs_valid {
            self.last_disturbance = Some(z);
        }

        // Drive.
        if let Some(d) = p.drive {
            self.motor_nm = d.motor_torque_nm;
        }
        let drive_fault = p.drive_fault;

        let h = &mut self.health;
        h.encoder
            .record(input_cause(ankle_ok && knee_ok, p.encoder_worst));
        h.insole.record(input_cause(insole_ok, p.insole_worst));
        h.drive
            .record(input_cause(p.drive.is_some(), p.drive_worst));
        h.drive_fault = drive_fault;
        h.estop = p.estop;
        h.re_enable = p.re_enable.is_some();
        h.observer_finite = observer_finite;
        h.divergence = divergence;
        // A duration that is not a number counts as an overrun (fail safe).
        h.overrun = last_call_us.is_nan() || last_call_us > self.cfg.supervisor.cycle_budget_us;
        h.started = self.estimator.started();
        h.calibrating = self.estimator.calibrating();
        let health = *h;
        if let Some(id) = p.re_enable {
            // acknowledged in the status frame once the self-check has passed
            self.re_enable_pending = id;
        }
        match self.supervisor.update(&health, self.shaper.command_nm()) {
            SupervisorAction::None => {}
            SupervisorAction::RestartFilters => {
                // The self-check judges fresh filters from the next cycle on.
                self.estimator.restart();
                self.last_disturbance = None;
                self.innovation_run = 0;
                self.last_angles = None;
            }
            SupervisorAction::Enabled => {
                self.shaper.reset_limit();
                self.re_enable_ack = self.re_enable_pending;
            }
        }

        // Assist law and shaping.
        let source_nm = match self.cfg.source {
            AssistSource::Id => est.id.y,
            AssistSource::Grf => est.grf.y,
            AssistSource::Obs => est.obs.y,
        };
        let a = self.cfg.assist_ratio;
        let state = self.supervisor.state();
        let target = a / (1.0 + a) * source_nm * self.supervisor.gain();
        let command_nm = match state {
            EstimatorState::SafeStop => self.shaper.shape(
                0.0,
                self.last_flexion_rad,
                Some(self.supervisor.safe_stop_rate_nm_s()),
            ),
            EstimatorState::Assist | EstimatorState::Degraded => {
                self.shaper.shape(target, self.last_flexion_rad, None)
            }
            _ => self.shaper.shape(0.0, self.last_flexion_rad, None),
        };
        let mode = match state {
            EstimatorState::Assist => CommandMode::Assist,
            EstimatorState::Degraded => CommandMode::Degraded,
            EstimatorState::SafeStop => CommandMode::ZeroTorque,
            _ => CommandMode::Off,
        };
        let fault = self.supervisor.fault();
        let source = match (state, self.cfg.source) {
            (EstimatorState::Assist | EstimatorState::Degraded, AssistSource::Id) => {
                TorqueSource::Id
            }
            (EstimatorState::Assist | EstimatorState::Degraded, AssistSource::Grf) => {
                TorqueSource::Grf
            }
            (EstimatorState::Assist | EstimatorState::Degraded, AssistSource::Obs) => {
                TorqueSource::Obs
            }
            _ => TorqueSource::None,
        };
        let cmd = KneeTorqueCommand {
            mode,
            setpoint_nm: command_nm,
            torque_limit_nm: self.shaper.active_limit_nm(),
            fault,
            source,
        };
        let command = cmd
            .encode(self.tx_command)
            .map_or([0; FRAME_LEN], |e| e.data);
        self.tx_command = self.tx_command.next();
        let status = if cycle.is_multiple_of(STATUS_EVERY_CYCLES) {
            let s = EstimatorStatus {
                state,
                fault,
                protocol_version: PROTOCOL_VERSION,
                rejected_frames: (self.rejected_total & 0xFFFF) as u16,
                deadline_misses: self.deadline_misses,
                re_enable_ack: self.re_enable_ack,
            };
            let out = s.encode(self.tx_status).map_or([0; FRAME_LEN], |e| e.data);
            self.tx_status = self.tx_status.next();
            Some(out)
        } else {
            None
        };
        CycleOutput {
            cycle,
            command,
            status,
            command_nm,
            mode,
            state,
            fault,
            estimates: est,
            inputs: sample.valid,
            drive_valid: p.drive.is_some(),
            motor_nm: self.motor_nm,
            source_nm,
            limit_nm: self.shaper.active_limit_nm(),
            rejected_total: self.rejected_total,
        }
    }
}
