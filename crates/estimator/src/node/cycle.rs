//! The per-cycle call: stepping the samples that are complete or leave the delay horizon, the
//! divergence gates, supervision, the assist law and the command shaping, and the transmit frames.

use super::rx::{input_cause, Pending};
use super::samples::{
    InputBuffer, SampleCounts, SteppedLog, SteppedSample, SyncRing, MAX_STEPS_PER_CYCLE,
};
use super::{
    AssistSource, CycleOutput, Node, NodeConfig, RxFrame, Verdict, VerdictCounts,
    MAX_FRAMES_PER_CYCLE, STATUS_EVERY_CYCLES,
};
use crate::estimator::{Estimates, Estimator, InputValidity, Sample};
use crate::grf::InsoleForces;
use crate::linalg::is_positive_definite;
use crate::observer::STATE_DIM;
use crate::params::ParamError;
use crate::settings::Settings;
use crate::supervisor::{
    CycleHealth, InputCause, InputHealth, Shaper, Supervisor, SupervisorAction,
};
use crate::wire::{
    AliveCounter, CommandMode, E2eState, EstimatorState, EstimatorStatus, FaultCode,
    KneeTorqueCommand, TorqueSource, WireFrame, FRAME_LEN, PROTOCOL_VERSION,
};

/// What stepping one sample gave.
struct Step {
    /// Every input valid and the source estimate valid: the command may follow it.
    fresh: bool,
    source_nm: f64,
}

impl Node {
    /// Builds the node; validates the configuration ([`Settings::validate`]).
    pub fn new(cfg: NodeConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        let estimator = Estimator::new(cfg.estimator)?;
        let dt = cfg.estimator.dt;
        let body_weight_n = crate::ranges::leg_weight_n(&cfg.estimator.body, &cfg.estimator.foot);
        let supervisor = Supervisor::new(cfg.supervisor, dt)?;
        let shaper = Shaper::new(cfg.shaping, dt)?;
        // The first SYNC: an OFF command at zero, counter 0.
        let first = KneeTorqueCommand {
            mode: CommandMode::Off,
            setpoint_nm: 0.0,
            torque_limit_nm: shaper.active_limit_nm(),
            fault: FaultCode::None,
            source: TorqueSource::None,
        };
        let sync_frame = first
            .encode(AliveCounter::ZERO)
            .map_or([0; FRAME_LEN], |e| e.data);
        Ok(Self {
            cfg,
            estimator,
            supervisor,
            shaper,
            rx_drive: E2eState::default(),
            rx_estop: E2eState::default(),
            rx_limit: E2eState::default(),
            rx_re_enable: E2eState::default(),
            sync: SyncRing::EMPTY,
            encoder_buf: InputBuffer::EMPTY,
            insole_buf: InputBuffer::EMPTY,
            next_sample: 0,
            first_cycle: true,
            sync_was_late: false,
            stepped: SteppedLog::EMPTY,
            sample_counts: SampleCounts::default(),
            sync_frame,
            sync_counter: AliveCounter::ZERO,
            tx_command: AliveCounter::ZERO.next(),
            tx_status: AliveCounter::ZERO,
            health: CycleHealth::nominal(false),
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
            last_estimates: Estimates::EMPTY,
            last_sample: None,
            last_inputs: InputValidity {
                ankle: false,
                knee: false,
                insole: false,
            },
            held_source_nm: 0.0,
            peak: (
                InputHealth::default(),
                InputHealth::default(),
                InputHealth::default(),
            ),
        })
    }

    /// The KneeTorqueCommand frame to send at the start of the next cycle: the SYNC its sensors
    /// sample on. Before the first cycle it is an OFF command at zero.
    pub fn sync_frame(&self) -> [u8; FRAME_LEN] {
        self.sync_frame
    }

    /// The caller sent the SYNC of the coming cycle too late after its sample instant for the
    /// sensors' readings to be taken at it (the caller's judgement, e.g. more than a quarter of
    /// a period): the readings that echo it are LATE and the sample is stepped without them, at
    /// once. Call before [`Self::cycle`].
    pub fn sync_late(&mut self) {
        self.sync_was_late = true;
    }

    /// The samples stepped in the last cycle, in sample order.
    pub fn stepped_samples(&self) -> impl Iterator<Item = &SteppedSample> {
        (0..self.stepped.len()).filter_map(|i| self.stepped.get(i))
    }

    /// Running totals of the samples stepped and lost.
    pub fn sample_counts(&self) -> &SampleCounts {
        &self.sample_counts
    }

    /// The next sample the estimator will step.
    pub fn next_sample(&self) -> u64 {
        self.next_sample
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
        // SYNC `cycle` went out at the start of this cycle: the last command frame.
        if self.first_cycle {
            self.first_cycle = false;
            self.next_sample = cycle;
        }
        let late = core::mem::take(&mut self.sync_was_late);
        self.sync.record(cycle, self.sync_counter, late);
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

        // Step every sample that is complete, or leaves the delay horizon, in sample order.
        let horizon = u64::from(self.cfg.delay_horizon_cycles);
        self.stepped.clear();
        // The longest runs reached by this cycle's steps (their values after each step).
        self.peak = (InputHealth::OK, InputHealth::OK, InputHealth::OK);
        let mut divergence = false;
        let mut newest: Option<Step> = None;
        for _ in 0..MAX_STEPS_PER_CYCLE {
            let s = self.next_sample;
            if s > cycle {
                break;
            }
            let enc = self.encoder_buf.get(s).is_some();
            let ins = self.insole_buf.get(s).is_some();
            if !(enc && ins) && cycle - s < horizon && !self.sync.late(s) {
                break; // wait for the rest of it (a sample of a late SYNC waits for nothing)
            }
            newest = Some(self.step_sample(s, &mut divergence));
            self.next_sample = s.saturating_add(1);
        }
        let samples_stepped = self.stepped.len() as u8;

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

        // Drive.
        if let Some(d) = p.drive {
            self.motor_nm = d.motor_torque_nm;
        }
        let drive_fault = p.drive_fault;

        let h = &mut self.health;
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
        // The supervisor judges the cycle by the longest run of bad samples it saw: a cycle that
        // steps a run of lost samples and then the first good one must not hide the run.
        // A cycle that steps no sample keeps the runs as they were.
        let mut health = *h;
        if samples_stepped > 0 {
            health.encoder = self.peak.0;
            health.insole = self.peak.1;
            health.estimate = self.peak.2;
        }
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
                self.held_source_nm = 0.0;
            }
            SupervisorAction::Enabled => {
                self.shaper.reset_limit();
                self.re_enable_ack = self.re_enable_pending;
            }
        }

        // Assist law and shaping: the command follows the newest fresh sample; otherwise it holds
        // the last fresh source torque, with a magnitude that does not grow.
        let fresh = newest.as_ref().is_some_and(|n| n.fresh);
        let source_nm = match &newest {
            Some(n) => n.source_nm,
            None => self.source_of(&self.last_estimates).0,
        };
        if fresh {
            self.held_source_nm = source_nm;
        }
        let a = self.cfg.assist_ratio;
        let state = self.supervisor.state();
        let mut target = a / (1.0 + a) * self.held_source_nm * self.supervisor.gain();
        if !fresh {
            let prev = self.shaper.command_nm();
            target = if target * prev > 0.0 {
                libm::copysign(libm::fabs(target).min(libm::fabs(prev)), prev)
            } else {
                0.0
            };
        }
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
        // Sent at the start of the next cycle: the SYNC of the next sample.
        self.sync_frame = command;
        self.sync_counter = self.tx_command;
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
            estimates: self.last_estimates,
            sample: self.last_sample,
            estimate_age_cycles: self
                .last_sample
                .map_or(u64::MAX, |s| cycle.saturating_sub(s)),
            samples_stepped,
            held: !fresh,
            inputs: self.last_inputs,
            drive_valid: p.drive.is_some(),
            motor_nm: self.motor_nm,
            source_nm,
            limit_nm: self.shaper.active_limit_nm(),
            rejected_total: self.rejected_total,
        }
    }

    /// The assist source's knee torque in `e` and its validity.
    fn source_of(&self, e: &Estimates) -> (f64, bool) {
        match self.cfg.source {
            AssistSource::Id => (e.id.y, e.id_valid),
            AssistSource::Grf => (e.grf.y, e.grf_valid),
            AssistSource::Obs => (e.obs.y, e.obs_valid),
        }
    }

    /// Steps the estimator bundle on sample `s` with the readings buffered for it (a missing one
    /// is invalid: predict-only for angles, hold for forces), records each input's health for
    /// the sample, and runs the divergence gates on its estimates.
    fn step_sample(&mut self, s: u64, divergence: &mut bool) -> Step {
        let enc = self.encoder_buf.get(s);
        let ins = self.insole_buf.get(s);
        let dt_us = libm::round(self.cfg.estimator.dt * 1e6) as u64;
        let (ankle_ok, knee_ok, ankle, knee) = match enc {
            Some(e) if e.verdict == Verdict::Accepted => (
                !e.reading.ankle_fault,
                !e.reading.knee_fault,
                e.reading.ankle_angle_rad,
                e.reading.knee_flexion_rad,
            ),
            _ => (false, false, 0.0, 0.0),
        };
        let (insole_ok, forces) = match ins {
            Some(i) if i.verdict == Verdict::Accepted => (
                true,
                InsoleForces {
                    toe_normal_n: i.reading.toe_normal_n,
                    heel_normal_n: i.reading.heel_normal_n,
                    toe_shear_n: i.reading.toe_shear_n,
                    heel_shear_n: i.reading.heel_shear_n,
                },
            ),
            _ => (
                false,
                InsoleForces {
                    toe_normal_n: 0.0,
                    heel_normal_n: 0.0,
                    toe_shear_n: 0.0,
                    heel_shear_n: 0.0,
                },
            ),
        };
        let inputs = InputValidity {
            ankle: ankle_ok,
            knee: knee_ok,
            insole: insole_ok,
        };
        let sample = Sample {
            time_us: s.wrapping_mul(dt_us),
            ankle_angle_rad: ankle,
            knee_flexion_rad: knee,
            insole: forces,
            valid: inputs,
        };
        let est = self.estimator.step(&sample);
        if ankle_ok && knee_ok {
            self.last_flexion_rad = knee;
        }

        // Health of each input for this sample: a reading that came is judged by its verdict, a
        // missing one by the frames of that input that could not be placed (a timeout if none).
        let enc_cause = match enc {
            Some(e) => input_cause(ankle_ok && knee_ok, Some(e.verdict)),
            None => input_cause(false, self.encoder_buf.unplaced.take()),
        };
        let ins_cause = match ins {
            Some(i) => input_cause(insole_ok, Some(i.verdict)),
            None => input_cause(false, self.insole_buf.unplaced.take()),
        };
        self.health.encoder.record(enc_cause);
        self.health.insole.record(ins_cause);
        let worst = |peak: &mut InputHealth, now: InputHealth| {
            if now.bad_cycles > peak.bad_cycles {
                *peak = now;
            }
        };
        worst(&mut self.peak.0, self.health.encoder);
        worst(&mut self.peak.1, self.health.insole);
        let (source_nm, source_valid) = self.source_of(&est);
        // The command never follows an invalid estimate (settling after a lost input): such
        // samples count toward DEGRADED like an invalid input.
        self.health.estimate.record(if source_valid {
            None
        } else {
            Some(InputCause::Invalid)
        });
        if self.health.estimate.bad_cycles > self.peak.2.bad_cycles {
            self.peak.2 = self.health.estimate;
        }

        // Divergence gates (docs/design.md section 8), in sample time.
        if est.obs_updated {
            let worst = libm::fabs(est.innovation.x).max(libm::fabs(est.innovation.y));
            if worst > self.cfg.supervisor.innovation_gate_rad {
                self.innovation_run = self.innovation_run.saturating_add(1);
            } else {
                self.innovation_run = 0;
            }
        }
        if self.innovation_run >= self.cfg.supervisor.innovation_cycles {
            *divergence = true;
        }
        let z = est.disturbance;
        if libm::fabs(z.x).max(libm::fabs(z.y)) > self.cfg.supervisor.max_disturbance_nm {
            *divergence = true;
        }
        if let Some(zp) = self.last_disturbance {
            let rate = (z - zp).abs().max() / self.cfg.estimator.dt;
            if rate > self.cfg.supervisor.max_disturbance_rate_nm_s {
                *divergence = true;
            }
        }
        // The rate gate compares consecutive valid samples only: a sample the observer is not
        // valid in (its start window, a restart after a long loss, held forces) may move z^ by
        // any amount, which is no divergence.
        self.last_disturbance = if est.obs_valid { Some(z) } else { None };

        let complete = enc.is_some() && ins.is_some();
        let c = &mut self.sample_counts;
        c.stepped = c.stepped.wrapping_add(1);
        c.lost_encoder = c.lost_encoder.wrapping_add(u64::from(enc.is_none()));
        c.lost_insole = c.lost_insole.wrapping_add(u64::from(ins.is_none()));
        c.lost = c.lost.wrapping_add(u64::from(!complete));
        self.stepped.push(SteppedSample {
            sample: s,
            complete,
            inputs,
            estimates: est,
        });
        self.last_estimates = est;
        self.last_sample = Some(s);
        self.last_inputs = inputs;
        Step {
            fresh: ankle_ok && knee_ok && insole_ok && source_valid,
            source_nm,
        }
    }
}
