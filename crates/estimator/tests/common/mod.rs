//! Frame builders shared by the node tests (`node.rs`, `event_order.rs`): the wearer sitting still
//! at the `cop-step` scenario's first sample (ankle 100 deg, knee flexion 95 deg, toe 24.6 N, heel
//! 79.4 N), encoded by the wire codec with the alive and SYNC counters of sample `n`.
//!
//! Each test crate uses a part of it.
#![allow(dead_code)]

use orthosis_estimator::node::RxFrame;
use orthosis_estimator::wire::{
    AliveCounter, DriveFeedback, DriveState, Insole, JointEncoder, WireFrame, FRAME_LEN,
};

pub const ANKLE: f64 = 1.745_329_251_994_329_5;
pub const KNEE: f64 = 1.658_062_789_394_613_2;
pub const TOE: f64 = 24.605_489_433_054_16;
pub const HEEL: f64 = 79.380_510_566_946_2;

/// The bytes of one classic frame.
pub type Data = [u8; FRAME_LEN];

/// The alive (and SYNC) counter of sample `n`.
pub fn counter(n: u64) -> AliveCounter {
    AliveCounter::new((n % 15) as u8).unwrap()
}

/// The JointEncoder frame of sample `n` (its SYNC echo) sent with the alive counter of `alive`
/// (`n` for the first reading of the sample), with these angles and fault flags.
pub fn encoder_frame(
    n: u64,
    alive: u64,
    (ankle, knee): (f64, f64),
    ankle_fault: bool,
    knee_fault: bool,
) -> Data {
    JointEncoder {
        sync_counter: Some(counter(n)),
        ankle_fault,
        knee_fault,
        ankle_angle_rad: ankle,
        knee_flexion_rad: knee,
    }
    .encode(counter(alive))
    .unwrap()
    .data
}

/// The Insole frame of sample `n` sent with the alive counter of `alive`, with these normal forces
/// (no shear) and fault flag.
pub fn insole_frame(n: u64, alive: u64, (toe, heel): (f64, f64), fault: bool) -> Data {
    Insole {
        sync_counter: Some(counter(n)),
        fault,
        toe_normal_n: toe,
        heel_normal_n: heel,
        toe_shear_n: 0.0,
        heel_shear_n: 0.0,
    }
    .encode(counter(alive))
    .unwrap()
    .data
}

/// The DriveFeedback frame of cycle `n`: this state, no motor torque.
pub fn drive_frame(n: u64, state: DriveState) -> Data {
    DriveFeedback {
        state,
        motor_torque_nm: 0.0,
        last_command_counter: None,
    }
    .encode(counter(n))
    .unwrap()
    .data
}

/// A received frame with a contract ID.
pub fn rx_frame(id: u16, data: &[u8]) -> RxFrame<'_> {
    RxFrame {
        id: u32::from(id),
        data,
    }
}

/// The received frames of a cycle from (ID, bytes) pairs.
pub fn rx_all(frames: &[(u16, Data)]) -> Vec<RxFrame<'_>> {
    frames.iter().map(|(id, d)| rx_frame(*id, d)).collect()
}
