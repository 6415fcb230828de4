//! The per-cycle core call of the estimator node: decode, E2E check and plausibility of every
//! received frame, the estimator bundle, supervision, the assist law and the command shaping, and
//! the encoded command (and, every tenth cycle, status) frame: one call, no allocation, no panic,
//! bounded by [`MAX_FRAMES_PER_CYCLE`].
//!
//! Assist law (DESIGN.md section 9): all three estimators measure the total knee torque
//! `T = wearer + motor`; with the ratio `a = motor / wearer` the command is
//! `c = a / (1 + a) * T^`, which has no algebraic loop. The wearer's share is `T^` minus the
//! motor torque the drive reports.
//!
//! Sample time (docs/design.md section 3a): the node is the bus's time master. The command frame
//! that [`Node::cycle`] returns is sent at the start of the next cycle and is that cycle's SYNC:
//! the sensors sample on it and echo its counter, and the node steps the estimator bundle once
//! per sample, in sample order, as soon as all its readings are in or when it leaves the delay
//! horizon ([`NodeConfig::delay_horizon_cycles`]). The command of a cycle comes from the newest
//! stepped sample and holds (its magnitude does not grow) while no fresh, valid sample is there.
//!
//! Layout: [`config`] (the configuration), `samples` (the SYNC ring and the sample buffers), `rx`
//! (per-frame checks: E2E, plausibility, placing a reading in its sample, the drive's counter
//! clock, what a cycle's event frames carried), `cycle` (the per-cycle call: stepping the
//! samples, divergence gates, supervision, the assist law, the transmit encoding).

mod config;
mod cycle;
mod rx;
mod samples;

pub use config::{AssistSource, NodeConfig};
pub use samples::{SampleCounts, SteppedSample, MAX_DELAY_HORIZON_CYCLES, MAX_STEPS_PER_CYCLE};

use crate::estimator::{Estimates, Estimator, InputValidity};
use crate::supervisor::{CycleHealth, InputHealth, Shaper, Supervisor};
use crate::wire::{
    AliveCounter, CommandMode, E2eState, EstimatorState, FaultCode, Insole, JointEncoder, FRAME_LEN,
};
use crate::Vector2;
use samples::{InputBuffer, SteppedLog, SyncRing};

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
    /// Too late to be used: a sensor reading whose sample has already been stepped without it
    /// or lies beyond the delay horizon ([`NodeConfig::delay_horizon_cycles`]); a drive frame
    /// older than [`crate::supervisor::SupervisorConfig::max_frame_age_cycles`] by its counter
    /// clock.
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

/// Counts of received frames by verdict.
pub type VerdictCounts = [u32; 13];

/// The result of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// Cycle index.
    pub cycle: u64,
    /// The KneeTorqueCommand frame to send at the start of the next cycle, before anything else
    /// (ID `KNEE_TORQUE_COMMAND_ID`): it is the SYNC of the next sample, and the drive applies it
    /// then (a fixed one-cycle command delay). Also [`Node::sync_frame`].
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
    /// The estimates of the newest sample stepped so far (this cycle's newest, or an earlier
    /// one when this cycle stepped none).
    pub estimates: Estimates,
    /// The sample `estimates` belong to (`None` before the first step).
    pub sample: Option<u64>,
    /// Cycles between that sample's SYNC and this cycle (0 in lockstep without delay).
    pub estimate_age_cycles: u64,
    /// Samples stepped in this cycle (0 while waiting for a late reading, more on catch-up).
    pub samples_stepped: u8,
    /// The command held the last fresh source torque (no fresh sample with every input valid
    /// and a valid source estimate this cycle): its magnitude did not grow.
    pub held: bool,
    /// Which inputs the newest stepped sample had valid.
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

/// The estimator node's core.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    cfg: NodeConfig,
    estimator: Estimator,
    supervisor: Supervisor,
    shaper: Shaper,
    rx_drive: E2eState,
    rx_estop: E2eState,
    rx_limit: E2eState,
    rx_re_enable: E2eState,
    sync: SyncRing,
    encoder_buf: InputBuffer<JointEncoder>,
    insole_buf: InputBuffer<Insole>,
    /// The next sample the estimator steps (`None` before the first cycle).
    next_sample: u64,
    first_cycle: bool,
    /// The SYNC of the coming cycle went out late ([`Node::sync_late`]).
    sync_was_late: bool,
    stepped: SteppedLog,
    sample_counts: SampleCounts,
    /// The command frame to send at the start of the next cycle (its SYNC) and its counter.
    sync_frame: [u8; FRAME_LEN],
    sync_counter: AliveCounter,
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
    last_estimates: Estimates,
    last_sample: Option<u64>,
    last_inputs: InputValidity,
    /// The source torque of the last fresh sample, which a held command follows.
    held_source_nm: f64,
    /// The longest runs of bad samples (encoder, insole, source estimate) within this cycle's
    /// steps: what the supervisor judges.
    peak: (InputHealth, InputHealth, InputHealth),
}
