//! The one mapping of an estimator [`Sample`] onto the sensor frames that carry it: the plant of
//! the soft-HIL rig, the tools and the tests encode samples through it (via the binding's
//! `wire_encode_sample`).

use super::codec::{EncodeError, Encoded, WireFrame};
use super::e2e::AliveCounter;
use super::frames::{Insole, JointEncoder};
use crate::estimator::Sample;
use crate::grf::InsoleForces;

/// The sensor frames of one sample: the joint encoders' and the insole's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleFrames {
    /// Ankle angle and knee flexion.
    pub encoder: JointEncoder,
    /// The four insole forces.
    pub insole: Insole,
}

impl SampleFrames {
    /// The frames that carry `sample`, taken on the SYNC with counter `sync` (echoed in both
    /// frames: it tells the estimator the sample; the time itself is not sent). An input the
    /// sample marks invalid goes out with its sensor's fault flag set and its value as it is.
    pub fn new(sample: &Sample, sync: Option<AliveCounter>) -> Self {
        let InsoleForces {
            toe_normal_n,
            heel_normal_n,
            toe_shear_n,
            heel_shear_n,
        } = sample.insole;
        Self {
            encoder: JointEncoder {
                ankle_fault: !sample.valid.ankle,
                knee_fault: !sample.valid.knee,
                sync_counter: sync,
                ankle_angle_rad: sample.ankle_angle_rad,
                knee_flexion_rad: sample.knee_flexion_rad,
            },
            insole: Insole {
                fault: !sample.valid.insole,
                sync_counter: sync,
                toe_normal_n,
                heel_normal_n,
                toe_shear_n,
                heel_shear_n,
            },
        }
    }

    /// Encodes both frames with the alive counter `counter`: `[encoder, insole]`. A value
    /// outside its DBC range is clamped (reported in [`Encoded`]); a non-finite one is an error.
    pub fn encode(&self, counter: AliveCounter) -> Result<[Encoded; 2], EncodeError> {
        Ok([self.encoder.encode(counter)?, self.insole.encode(counter)?])
    }
}
