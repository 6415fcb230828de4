//! Per-frame checks of the node: E2E, decoding, plausibility, placing a sensor reading in its
//! sample (by the SYNC counter it echoes), the drive's counter clock, and what the event frames of
//! one cycle carried.

use super::{Node, RxFrame, Verdict};
use crate::supervisor::InputCause;
use crate::wire::{
    e2e_crc, AliveCounter, DecodeError, DriveFeedback, DriveState, E2eError, E2eState, EStop,
    Insole, JointEncoder, ReEnableRequest, TorqueLimitRequest, WireFrame, DRIVE_FEEDBACK_ID,
    ESTIMATOR_STATUS_ID, ESTOP_ID, FRAME_LEN, INSOLE_ID, JOINT_ENCODER_ID, KNEE_TORQUE_COMMAND_ID,
    RE_ENABLE_REQUEST_ID, TORQUE_LIMIT_REQUEST_ID,
};
use crate::Vector2;

/// What the drive and event frames of one cycle carried. Every event an accepted frame carries
/// acts whatever frames follow it in the cycle: a drive FAULT and an e-stop are sticky for the
/// cycle (an OR over its frames), a limit request lowers the limit at once (a minimum), and the
/// cause of an invalid drive input is the worst over its frames. The motor torque comes from the
/// newest accepted frame, which the E2E sequence check makes the one with the highest counter.
/// (Sensor readings are kept per sample, in the sample buffers, not per cycle.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pending {
    pub(super) drive: Option<DriveFeedback>,
    pub(super) drive_worst: Option<Verdict>,
    /// An accepted DriveFeedback frame of the cycle reported FAULT.
    pub(super) drive_fault: bool,
    pub(super) estop: bool,
    pub(super) re_enable: Option<u8>,
}

impl Pending {
    pub(super) const EMPTY: Self = Self {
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
pub(super) fn worse(a: Option<Verdict>, b: Verdict) -> Option<Verdict> {
    match a {
        Some(x) if cause_rank(x) >= cause_rank(b) => Some(x),
        _ => Some(b),
    }
}

/// The cause an input was invalid this cycle, or `None` when it was valid: no frame is a
/// timeout; the worst verdict of the cycle's frames says implausible or otherwise invalid (an
/// accepted frame of an input that is nevertheless invalid reports a sensor fault).
pub(super) fn input_cause(valid: bool, last: Option<Verdict>) -> Option<InputCause> {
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

impl Node {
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

    pub(super) fn classify(&mut self, cycle: u64, f: &RxFrame<'_>, p: &mut Pending) -> Verdict {
        match u16::try_from(f.id) {
            Ok(JOINT_ENCODER_ID) => {
                let v = self.classify_encoder(cycle, f);
                if !matches!(
                    v,
                    Verdict::Accepted | Verdict::SensorFault | Verdict::Implausible
                ) {
                    let u = &mut self.encoder_buf.unplaced;
                    *u = worse(*u, v);
                }
                v
            }
            Ok(INSOLE_ID) => {
                let v = self.classify_insole(cycle, f);
                if !matches!(
                    v,
                    Verdict::Accepted | Verdict::SensorFault | Verdict::Implausible
                ) {
                    let u = &mut self.insole_buf.unplaced;
                    *u = worse(*u, v);
                }
                v
            }
            Ok(DRIVE_FEEDBACK_ID) => {
                let v = match Self::check::<DriveFeedback>(&mut self.rx_drive, f) {
                    Err(v) => v,
                    Ok((d, _)) => {
                        // The drive's state is not part of a sample: a frame is its newest
                        // state while the command it last took (LastCommandCounter, the SYNC
                        // it echoes) is no older than the delay horizon (or the configured
                        // floor); else LATE (its own timeout then counts). Before it took any
                        // command its state is current.
                        let max_age = u64::from(
                            self.cfg
                                .supervisor
                                .max_frame_age_cycles
                                .max(self.cfg.delay_horizon_cycles),
                        );
                        let age = match d.last_command_counter {
                            None => Some(0),
                            Some(c) => self.sync.sample_of(cycle, c).map(|(s, _)| cycle - s),
                        };
                        if age.is_some_and(|a| a <= max_age) {
                            p.drive_fault |= d.state == DriveState::Fault;
                            p.drive = Some(d);
                            Verdict::Accepted
                        } else {
                            Verdict::Late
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

    /// The E2E header of a sensor frame: its length, CRC (data ID = CAN ID) and a valid alive
    /// counter. The alive counter's sequence is not judged for sensor frames: the SYNC counter
    /// they echo says which sample they belong to, so a reordered frame is put back in order and
    /// a second frame for a sample is REPEATED.
    fn check_sensor<F: WireFrame>(f: &RxFrame<'_>) -> Result<(F, u8), Verdict> {
        let id16 = u16::try_from(f.id).map_err(|_| Verdict::UnknownId)?;
        let frame: &[u8; FRAME_LEN] = f.data.try_into().map_err(|_| Verdict::Length)?;
        let [crc, status, ..] = *frame;
        if e2e_crc(id16, frame) != crc {
            return Err(Verdict::Crc);
        }
        let alive = status & 0x0F;
        if AliveCounter::new(alive).is_none() {
            return Err(Verdict::InvalidCounter);
        }
        F::decode(f.id, FRAME_LEN as u8, f.data)
            .map(|frame| (frame, alive))
            .map_err(|e| match e {
                DecodeError::UnknownId { .. } => Verdict::UnknownId,
                _ => Verdict::Range,
            })
    }

    /// The sample a sensor reading echoing SYNC `counter` belongs to, received in `cycle`:
    /// WRONG_SEQUENCE when it names no SYNC of the last 15 cycles (not in step with this node),
    /// REPEATED when that sample already has this input's reading (buffered or stepped), LATE
    /// when the sample has been stepped without it, is older than the delay horizon, or was
    /// taken on a SYNC the node sent late ([`Node::sync_late`]).
    fn place(
        &self,
        cycle: u64,
        counter: Option<AliveCounter>,
        held: impl Fn(u64) -> bool,
    ) -> Result<u64, Verdict> {
        let (s, late_sync) = counter
            .and_then(|c| self.sync.sample_of(cycle, c))
            .ok_or(Verdict::WrongSequence)?;
        if held(s) {
            return Err(Verdict::Repeated);
        }
        if late_sync {
            // Sampled on a SYNC the node sent late: taken at an unknown time, not at the sample
            // instant (a second derivative of it would be wrong by hundreds of N m).
            return Err(Verdict::Late);
        }
        let horizon = u64::from(self.cfg.delay_horizon_cycles);
        if s < self.next_sample || cycle - s > horizon {
            return Err(Verdict::Late);
        }
        Ok(s)
    }

    fn classify_encoder(&mut self, cycle: u64, f: &RxFrame<'_>) -> Verdict {
        let (e, alive) = match Self::check_sensor::<JointEncoder>(f) {
            Err(v) => return v,
            Ok(x) => x,
        };
        // A sender repeating its last frame (a stuck sensor) repeats its alive counter: the
        // 4-bit SYNC echo alone would take it as fresh again 15 cycles later.
        if self.encoder_buf.last_alive == Some(alive) {
            return Verdict::Repeated;
        }
        let s = match self.place(cycle, e.sync_counter, |s| self.encoder_buf.get(s).is_some()) {
            Err(v) => return v,
            Ok(s) => s,
        };
        let verdict = if e.ankle_fault && e.knee_fault {
            Verdict::SensorFault
        } else if self.implausible_angles(s, &e) {
            Verdict::Implausible
        } else {
            if !e.ankle_fault && !e.knee_fault {
                self.last_angles = Some((Vector2::new(e.ankle_angle_rad, e.knee_flexion_rad), s));
            }
            Verdict::Accepted
        };
        self.encoder_buf.put(s, e, verdict);
        self.encoder_buf.last_alive = Some(alive);
        verdict
    }

    /// Angle change against the largest plausible joint speed, from the nearest valid reading in
    /// sample time (bit errors that pass the CRC, jumping sensors, inserted frames).
    fn implausible_angles(&self, s: u64, e: &JointEncoder) -> bool {
        let Some((q, n)) = self.last_angles else {
            return false;
        };
        let gap = s.abs_diff(n).max(1) as f64 * self.cfg.estimator.dt;
        let max =
            crate::ranges::angle_change_bound_rad(self.cfg.supervisor.max_joint_speed_rad_s, gap);
        let da = libm::fabs(e.ankle_angle_rad - q.x);
        let dk = libm::fabs(e.knee_flexion_rad - q.y);
        (!e.ankle_fault && da > max) || (!e.knee_fault && dk > max)
    }

    fn classify_insole(&mut self, cycle: u64, f: &RxFrame<'_>) -> Verdict {
        let (i, alive) = match Self::check_sensor::<Insole>(f) {
            Err(v) => return v,
            Ok(x) => x,
        };
        if self.insole_buf.last_alive == Some(alive) {
            return Verdict::Repeated;
        }
        let s = match self.place(cycle, i.sync_counter, |s| self.insole_buf.get(s).is_some()) {
            Err(v) => return v,
            Ok(s) => s,
        };
        // Total normal force against the body weight (the ground can only push, and no
        // sit-to-stand of this model exceeds 1.18 body weights).
        let total = i.toe_normal_n + i.heel_normal_n;
        let (lo, hi) = self.cfg.supervisor.normal_force_body_weights;
        let verdict = if i.fault {
            Verdict::SensorFault
        } else if total < lo * self.body_weight_n || total > hi * self.body_weight_n {
            Verdict::Implausible
        } else {
            Verdict::Accepted
        };
        self.insole_buf.put(s, i, verdict);
        self.insole_buf.last_alive = Some(alive);
        verdict
    }
}
