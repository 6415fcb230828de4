//! The per-cycle core call of the estimator node: decode, E2E check and plausibility of every
//! received frame, the estimator bundle, supervision, the assist law and the command shaping, and
//! the encoded command (and, every tenth cycle, status) frame: one call, no allocation, no panic,
//! bounded by [`MAX_FRAMES_PER_CYCLE`].
//!
//! Assist law (DESIGN.md section 9): all three estimators measure the total knee torque
//! `T = wearer + motor`; with the ratio `a = motor / wearer` the command is
//! `c = a / (1 + a) * T^`, which has no algebraic loop. The wearer's share is `T^` minus the
//! motor torque the drive reports.

use crate::estimator::{Estimates, Estimator, EstimatorConfig, InputValidity, Sample};
use crate::grf::InsoleForces;
use crate::linalg::is_positive_definite;
use crate::observer::STATE_DIM;
use crate::params::ParamError;
use crate::supervisor::{
    CycleHealth, InputCause, InputHealth, Shaper, ShapingConfig, Supervisor, SupervisorAction,
    SupervisorConfig,
};
use crate::wire::{
    AliveCounter, CommandMode, DecodeError, DriveFeedback, DriveState, E2eError, E2eState, EStop,
    EstimatorState, EstimatorStatus, FaultCode, Insole, JointEncoder, KneeTorqueCommand,
    ReEnableRequest, TorqueLimitRequest, TorqueSource, WireFrame, DRIVE_FEEDBACK_ID,
    ESTIMATOR_STATUS_ID, ESTOP_ID, FRAME_LEN, INSOLE_ID, JOINT_ENCODER_ID, KNEE_TORQUE_COMMAND_ID,
    PROTOCOL_VERSION, RE_ENABLE_REQUEST_ID, TORQUE_LIMIT_REQUEST_ID,
};
use crate::Vector2;

/// Frames processed per cycle at most; further frames are rejected as [`Verdict::Overflow`].
pub const MAX_FRAMES_PER_CYCLE: usize = 32;
/// The status frame goes out every this many cycles (10 ms at 1 kHz).
pub const STATUS_EVERY_CYCLES: u64 = 10;
/// Added to the angle-change bound of the plausibility check (rad): five times the noise
/// (2e-5 rad) is far below it, the 24-bit LSB (2e-7 rad) even more so.
pub const ANGLE_CHECK_MARGIN_RAD: f64 = 1e-3;

/// What the node did with one received frame. Only [`Verdict::Accepted`] frames are used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Verdict {
    /// Passed every check and used.
    Accepted = 0,
    /// No frame of the contract has this ID (addressing / insertion).
    UnknownId = 1,
    /// A frame the node sends itself (command, status): someone else is masquerading as it.
    UnexpectedId = 2,
    /// Not 8 bytes.
    Length = 3,
    /// CRC mismatch: corruption, or a frame protected for another data ID (masquerade).
    Crc = 4,
    /// Alive counter 15.
    InvalidCounter = 5,
    /// Same alive counter as the last accepted frame (repetition).
    Repeated = 6,
    /// Counter out of sequence (reordering, insertion).
    WrongSequence = 7,
    /// A signal outside its DBC range, or an unknown table value.
    Range = 8,
    /// The sensor itself reports a fault.
    SensorFault = 9,
    /// Fails a cross-signal check (angle change faster than possible, normal force against the
    /// body weight).
    Implausible = 10,
    /// More than [`MAX_FRAMES_PER_CYCLE`] frames this cycle.
    Overflow = 11,
    /// Sent in an earlier cycle than the one it arrived in (unacceptable delay): its counter
    /// is behind the sender's counter-to-cycle offset by more than
    /// [`SupervisorConfig::max_frame_age_cycles`]. A stale angle used as the current one is a
    /// step into the SVF (hundreds of N m in ID), so a late frame counts as a lost one.
    Late = 12,
}

impl Verdict {
    /// All verdicts in code order.
    pub const ALL: [Verdict; 13] = [
        Verdict::Accepted,
        Verdict::UnknownId,
        Verdict::UnexpectedId,
        Verdict::Length,
        Verdict::Crc,
        Verdict::InvalidCounter,
        Verdict::Repeated,
        Verdict::WrongSequence,
        Verdict::Range,
        Verdict::SensorFault,
        Verdict::Implausible,
        Verdict::Overflow,
        Verdict::Late,
    ];

    /// Upper-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Verdict::Accepted => "ACCEPTED",
            Verdict::UnknownId => "UNKNOWN_ID",
            Verdict::UnexpectedId => "UNEXPECTED_ID",
            Verdict::Length => "LENGTH",
            Verdict::Crc => "CRC",
            Verdict::InvalidCounter => "INVALID_COUNTER",
            Verdict::Repeated => "REPEATED",
            Verdict::WrongSequence => "WRONG_SEQUENCE",
            Verdict::Range => "RANGE",
            Verdict::SensorFault => "SENSOR_FAULT",
            Verdict::Implausible => "IMPLAUSIBLE",
            Verdict::Overflow => "OVERFLOW",
            Verdict::Late => "LATE",
        }
    }
}

/// A received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxFrame<'a> {
    /// CAN ID.
    pub id: u32,
    /// Data bytes (any length).
    pub data: &'a [u8],
}

/// Assist source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AssistSource {
    /// Inverse dynamics.
    Id,
    /// Ground reaction forces.
    Grf,
    /// The observer (default).
    Obs,
}

/// Node configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// The estimators.
    pub estimator: EstimatorConfig,
    /// Assist ratio `a = motor / wearer` (>= 0).
    pub assist_ratio: f64,
    /// Which estimate the command follows.
    pub source: AssistSource,
    /// Supervisor thresholds.
    pub supervisor: SupervisorConfig,
    /// Command limits.
    pub shaping: ShapingConfig,
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            estimator: EstimatorConfig::default(),
            assist_ratio: 0.5,
            source: AssistSource::Obs,
            supervisor: SupervisorConfig::default(),
            shaping: ShapingConfig::default(),
        }
    }
}

/// Counts of received frames by verdict.
pub type VerdictCounts = [u32; 13];

/// The result of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// Cycle index.
    pub cycle: u64,
    /// The KneeTorqueCommand frame to send now (ID [`KNEE_TORQUE_COMMAND_ID`]).
    pub command: [u8; FRAME_LEN],
    /// The EstimatorStatus frame to send now, every [`STATUS_EVERY_CYCLES`] cycles.
    pub status: Option<[u8; FRAME_LEN]>,
    /// Command (N m), > 0 extends the knee.
    pub command_nm: f64,
    /// Command mode.
    pub mode: CommandMode,
    /// Supervisor state.
    pub state: EstimatorState,
    /// Fault code.
    pub fault: FaultCode,
    /// The estimates of this cycle.
    pub estimates: Estimates,
    /// Which inputs were valid this cycle.
    pub inputs: InputValidity,
    /// Drive feedback valid this cycle.
    pub drive_valid: bool,
    /// Last valid motor torque from the drive (N m).
    pub motor_nm: f64,
    /// Knee torque of the assist source (N m).
    pub source_nm: f64,
    /// Active torque limit (N m).
    pub limit_nm: f64,
    /// Frames rejected so far.
    pub rejected_total: u64,
}

/// What the frames of one cycle carried. Every event an accepted frame carries acts whatever
/// frames follow it in the cycle: fault flags, a drive FAULT, an e-stop and a sensor fault are
/// sticky for the cycle (an OR over its frames), a limit request lowers the limit at once (a
/// minimum), and the cause of an invalid input is the worst over its frames. Values (angles,
/// forces, motor torque) come from the newest accepted frame, which the E2E sequence check makes
/// the one with the highest counter, whatever the arrival order.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    encoder: Option<JointEncoder>,
    /// Worst verdict over the cycle's encoder frames (None: no frame).
    encoder_worst: Option<Verdict>,
    /// No accepted encoder frame of the cycle flagged the ankle (knee) sensor.
    encoder_sensor_ok: (bool, bool),
    /// An encoder frame of the cycle reported both sensors faulty.
    encoder_fault: bool,
    insole: Option<Insole>,
    insole_worst: Option<Verdict>,
    /// An insole frame of the cycle reported a sensor fault.
    insole_fault: bool,
    drive: Option<DriveFeedback>,
    drive_worst: Option<Verdict>,
    /// An accepted DriveFeedback frame of the cycle reported FAULT.
    drive_fault: bool,
    estop: bool,
    re_enable: Option<u8>,
}

impl Pending {
    const EMPTY: Self = Self {
        encoder: None,
        encoder_worst: None,
        encoder_sensor_ok: (true, true),
        encoder_fault: false,
        insole: None,
        insole_worst: None,
        insole_fault: false,
        drive: None,
        drive_worst: None,
        drive_fault: false,
        estop: false,
        re_enable: None,
    };
}

/// Rank of a verdict for the cause of an invalid input: an implausible frame outranks any other
/// rejection, which outranks a late frame (a timeout), which outranks an accepted one.
fn cause_rank(v: Verdict) -> u8 {
    match v {
        Verdict::Accepted => 0,
        Verdict::Late => 1,
        Verdict::Implausible => 3,
        _ => 2,
    }
}

/// The worse of two verdicts (see [`cause_rank`]); the first one on a tie.
fn worse(a: Option<Verdict>, b: Verdict) -> Option<Verdict> {
    match a {
        Some(x) if cause_rank(x) >= cause_rank(b) => Some(x),
        _ => Some(b),
    }
}

/// Age of a periodic sender's frames in cycles, from its alive counter.
///
/// A sender of a periodic frame sends one frame per cycle, so its counter is
/// `(c0 + sending cycle) mod 15` for a constant `c0`; a lost, delayed or inserted frame does not
/// change `c0`. The offset `(counter - cycle) mod 15` of each frame that passed the E2E check
/// votes for `c0` (the votes halve every [`Self::HALVE_EVERY`] frames, so the reference follows
/// a slow drift); a frame whose offset is behind the reference by 1..=7 is that many cycles
/// old. A frame ahead of it (an inserted one) counts as on time, and so does every frame while
/// no offset holds the majority of the votes (a sender and the node not yet in step).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct CounterClock {
    votes: [u16; 15],
    total: u16,
    frames: u16,
    reference: Option<u8>,
}

impl CounterClock {
    const EMPTY: Self = Self {
        votes: [0; 15],
        total: 0,
        frames: 0,
        reference: None,
    };
    const HALVE_EVERY: u16 = 32;

    /// Votes with a frame of `counter` received in `cycle`; returns its age (cycles).
    fn age(&mut self, cycle: u64, counter: AliveCounter) -> u8 {
        let modulus = u64::from(AliveCounter::MODULUS);
        let offset = ((u64::from(counter.get()) + modulus - cycle % modulus) % modulus) as u8;
        if let Some(v) = self.votes.get_mut(usize::from(offset)) {
            *v = v.saturating_add(1);
        }
        self.total = self.total.saturating_add(1);
        self.frames = self.frames.saturating_add(1);
        if self.frames >= Self::HALVE_EVERY {
            let mut total = 0u16;
            for v in &mut self.votes {
                *v /= 2;
                total = total.saturating_add(*v);
            }
            self.total = total;
            self.frames = 0;
        }
        let votes = |i: u8| self.votes.get(usize::from(i)).copied().unwrap_or(0);
        // Only the bin just incremented can overtake the reference (halving keeps the order;
        // a tie keeps the reference).
        let reference = match self.reference {
            Some(r) if votes(offset) <= votes(r) => r,
            _ => offset,
        };
        self.reference = Some(reference);
        // Judge only against a reference that holds the majority of the votes: while a sender
        // and the node are not yet in step (a start-up backlog, a stall), no frame is late.
        if 2 * u32::from(votes(reference)) <= u32::from(self.total) {
            return 0;
        }
        let age = (reference + AliveCounter::MODULUS - offset) % AliveCounter::MODULUS;
        if age <= AliveCounter::MODULUS / 2 {
            age
        } else {
            0
        }
    }
}

/// The cause an input was invalid this cycle, or `None` when it was valid: no frame is a
/// timeout; the worst verdict of the cycle's frames says implausible or otherwise invalid (an
/// accepted frame of an input that is nevertheless invalid reports a sensor fault).
fn input_cause(valid: bool, last: Option<Verdict>) -> Option<InputCause> {
    if valid {
        return None;
    }
    Some(match last {
        None => InputCause::Missing,
        Some(Verdict::Implausible) => InputCause::Implausible,
        Some(Verdict::Late) => InputCause::Missing,
        Some(_) => InputCause::Invalid,
    })
}

/// The estimator node's core.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    cfg: NodeConfig,
    estimator: Estimator,
    supervisor: Supervisor,
    shaper: Shaper,
    rx_encoder: E2eState,
    rx_insole: E2eState,
    rx_drive: E2eState,
    rx_estop: E2eState,
    rx_limit: E2eState,
    rx_re_enable: E2eState,
    clock_encoder: CounterClock,
    clock_insole: CounterClock,
    clock_drive: CounterClock,
    tx_command: AliveCounter,
    tx_status: AliveCounter,
    health: CycleHealth,
    last_angles: Option<(Vector2, u64)>,
    last_disturbance: Option<Vector2>,
    innovation_run: u16,
    motor_nm: f64,
    re_enable_ack: u8,
    re_enable_pending: u8,
    counts: VerdictCounts,
    rejected_total: u64,
    deadline_misses: u8,
    body_weight_n: f64,
    last_flexion_rad: f64,
}

impl Node {
    /// Builds the node; validates the configuration.
    pub fn new(cfg: NodeConfig) -> Result<Self, ParamError> {
        if !cfg.assist_ratio.is_finite() {
            return Err(ParamError::NotFinite("assist_ratio"));
        }
        if cfg.assist_ratio < 0.0 {
            return Err(ParamError::Negative("assist_ratio"));
        }
        let s = &cfg.shaping;
        for (n, x) in [
            ("hard_limit_nm", s.hard_limit_nm),
            ("rate_limit_nm_per_s", s.rate_limit_nm_s),
            ("cycle_budget_us", cfg.supervisor.cycle_budget_us),
        ] {
            if !x.is_finite() {
                return Err(ParamError::NotFinite(n));
            }
            if x <= 0.0 {
                return Err(ParamError::NotPositive(n));
            }
        }
        if s.hard_limit_nm > 300.0 {
            // the command frame carries +-300 N m
            return Err(ParamError::OutOfRange("hard_limit_nm"));
        }
        let estimator = Estimator::new(cfg.estimator)?;
        let dt = cfg.estimator.dt;
        let b = cfg.estimator.body.values();
        let body_weight_n = (b.m1 + b.m2 + b.m3 + cfg.estimator.foot.mass_kg) * b.g;
        Ok(Self {
            cfg,
            estimator,
            supervisor: Supervisor::new(cfg.supervisor, dt),
            shaper: Shaper::new(cfg.shaping, dt),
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

    fn check<F: WireFrame>(
        rx: &mut E2eState,
        f: &RxFrame<'_>,
    ) -> Result<(F, AliveCounter), Verdict> {
        let id16 = u16::try_from(f.id).map_err(|_| Verdict::UnknownId)?;
        if f.data.len() != FRAME_LEN {
            return Err(Verdict::Length);
        }
        let ok = rx.check(id16, f.data).map_err(|e| match e {
            E2eError::Length { .. } => Verdict::Length,
            E2eError::Crc { .. } => Verdict::Crc,
            E2eError::InvalidCounter => Verdict::InvalidCounter,
            E2eError::Repeated { .. } => Verdict::Repeated,
            E2eError::WrongSequence { .. } => Verdict::WrongSequence,
        })?;
        let frame = F::decode(f.id, FRAME_LEN as u8, f.data).map_err(|e| match e {
            DecodeError::UnknownId { .. } => Verdict::UnknownId,
            _ => Verdict::Range,
        })?;
        Ok((frame, ok.counter))
    }

    fn classify(&mut self, cycle: u64, f: &RxFrame<'_>, p: &mut Pending) -> Verdict {
        match u16::try_from(f.id) {
            Ok(JOINT_ENCODER_ID) => {
                let v = self.classify_encoder(cycle, f, p);
                p.encoder_worst = worse(p.encoder_worst, v);
                v
            }
            Ok(INSOLE_ID) => {
                let v = self.classify_insole(cycle, f, p);
                p.insole_worst = worse(p.insole_worst, v);
                v
            }
            Ok(DRIVE_FEEDBACK_ID) => {
                let v = match Self::check::<DriveFeedback>(&mut self.rx_drive, f) {
                    Err(v) => v,
                    Ok((d, counter)) => {
                        if self.clock_drive.age(cycle, counter)
                            > self.cfg.supervisor.max_frame_age_cycles
                        {
                            Verdict::Late
                        } else {
                            p.drive_fault |= d.state == DriveState::Fault;
                            p.drive = Some(d);
                            Verdict::Accepted
                        }
                    }
                };
                p.drive_worst = worse(p.drive_worst, v);
                v
            }
            Ok(ESTOP_ID) => match Self::check::<EStop>(&mut self.rx_estop, f) {
                Err(v) => v,
                Ok(_) => {
                    p.estop = true;
                    Verdict::Accepted
                }
            },
            Ok(TORQUE_LIMIT_REQUEST_ID) => {
                match Self::check::<TorqueLimitRequest>(&mut self.rx_limit, f) {
                    Err(v) => v,
                    Ok((r, _)) => {
                        self.shaper.request_limit(r.torque_limit_nm);
                        Verdict::Accepted
                    }
                }
            }
            Ok(RE_ENABLE_REQUEST_ID) => {
                match Self::check::<ReEnableRequest>(&mut self.rx_re_enable, f) {
                    Err(v) => v,
                    Ok((r, _)) => {
                        p.re_enable = Some(r.request_id);
                        Verdict::Accepted
                    }
                }
            }
            Ok(KNEE_TORQUE_COMMAND_ID) | Ok(ESTIMATOR_STATUS_ID) => Verdict::UnexpectedId,
            _ => Verdict::UnknownId,
        }
    }

    fn classify_encoder(&mut self, cycle: u64, f: &RxFrame<'_>, p: &mut Pending) -> Verdict {
        let e = match Self::check::<JointEncoder>(&mut self.rx_encoder, f) {
            Err(v) => return v,
            Ok((e, counter)) => {
                if self.clock_encoder.age(cycle, counter) > self.cfg.supervisor.max_frame_age_cycles
                {
                    return Verdict::Late;
                }
                e
            }
        };
        if e.ankle_fault && e.knee_fault {
            p.encoder_fault = true;
            return Verdict::SensorFault;
        }
        // Angle change against the largest plausible joint speed, from the last valid reading
        // (bit errors that pass the CRC, jumping sensors, inserted frames with other values).
        if let Some((q, n)) = self.last_angles {
            let gap = cycle.saturating_sub(n).max(1) as f64 * self.cfg.estimator.dt;
            let max = self.cfg.supervisor.max_joint_speed_rad_s * gap + ANGLE_CHECK_MARGIN_RAD;
            let da = libm::fabs(e.ankle_angle_rad - q.x);
            let dk = libm::fabs(e.knee_flexion_rad - q.y);
            if (!e.ankle_fault && da > max) || (!e.knee_fault && dk > max) {
                return Verdict::Implausible;
            }
        }
        p.encoder_sensor_ok.0 &= !e.ankle_fault;
        p.encoder_sensor_ok.1 &= !e.knee_fault;
        p.encoder = Some(e);
        Verdict::Accepted
    }

    fn classify_insole(&mut self, cycle: u64, f: &RxFrame<'_>, p: &mut Pending) -> Verdict {
        let s = match Self::check::<Insole>(&mut self.rx_insole, f) {
            Err(v) => return v,
            Ok((s, counter)) => {
                if self.clock_insole.age(cycle, counter) > self.cfg.supervisor.max_frame_age_cycles
                {
                    return Verdict::Late;
                }
                s
            }
        };
        if s.fault {
            p.insole_fault = true;
            return Verdict::SensorFault;
        }
        // Total normal force against the body weight (the ground can only push, and no
        // sit-to-stand of this model exceeds 1.18 body weights).
        let total = s.toe_normal_n + s.heel_normal_n;
        let (lo, hi) = self.cfg.supervisor.normal_force_body_weights;
        if total < lo * self.body_weight_n || total > hi * self.body_weight_n {
            return Verdict::Implausible;
        }
        p.insole = Some(s);
        Verdict::Accepted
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
