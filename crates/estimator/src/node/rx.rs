//! Per-frame checks of the node: E2E, decoding, the counter clock, plausibility, and what the
//! frames of one cycle carried.

use super::{Node, RxFrame, Verdict, ANGLE_CHECK_MARGIN_RAD};
use crate::supervisor::InputCause;
use crate::wire::{
    AliveCounter, DecodeError, DriveFeedback, DriveState, E2eError, E2eState, EStop, Insole,
    JointEncoder, ReEnableRequest, TorqueLimitRequest, WireFrame, DRIVE_FEEDBACK_ID,
    ESTIMATOR_STATUS_ID, ESTOP_ID, FRAME_LEN, INSOLE_ID, JOINT_ENCODER_ID, KNEE_TORQUE_COMMAND_ID,
    RE_ENABLE_REQUEST_ID, TORQUE_LIMIT_REQUEST_ID,
};

/// What the frames of one cycle carried. Every event an accepted frame carries acts whatever
/// frames follow it in the cycle: fault flags, a drive FAULT, an e-stop and a sensor fault are
/// sticky for the cycle (an OR over its frames), a limit request lowers the limit at once (a
/// minimum), and the cause of an invalid input is the worst over its frames. Values (angles,
/// forces, motor torque) come from the newest accepted frame, which the E2E sequence check makes
/// the one with the highest counter, whatever the arrival order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pending {
    pub(super) encoder: Option<JointEncoder>,
    /// Worst verdict over the cycle's encoder frames (None: no frame).
    pub(super) encoder_worst: Option<Verdict>,
    /// No accepted encoder frame of the cycle flagged the ankle (knee) sensor.
    pub(super) encoder_sensor_ok: (bool, bool),
    /// An encoder frame of the cycle reported both sensors faulty.
    pub(super) encoder_fault: bool,
    pub(super) insole: Option<Insole>,
    pub(super) insole_worst: Option<Verdict>,
    /// An insole frame of the cycle reported a sensor fault.
    pub(super) insole_fault: bool,
    pub(super) drive: Option<DriveFeedback>,
    pub(super) drive_worst: Option<Verdict>,
    /// An accepted DriveFeedback frame of the cycle reported FAULT.
    pub(super) drive_fault: bool,
    pub(super) estop: bool,
    pub(super) re_enable: Option<u8>,
}

impl Pending {
    pub(super) const EMPTY: Self = Self {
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
pub(super) struct CounterClock {
    votes: [u16; 15],
    total: u16,
    frames: u16,
    reference: Option<u8>,
}

impl CounterClock {
    pub(super) const EMPTY: Self = Self {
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
}
