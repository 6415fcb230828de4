//! Proof that the estimator core builds, links and runs without std.
//!
//! A `#![no_std]` binary with its own panic handler, linked against the core with its default
//! features off. If std reaches the core (an `extern crate std`, a dependency's `std` feature), std's
//! panic handler collides with ours (`duplicate lang item panic_impl`) and the build fails. The
//! program also runs a few real core computations and exits non-zero if one gives a wrong answer;
//! the C runtime (not Rust's std) starts the process and receives the exit code.
//!
//! Exit codes: 0 all checks passed; 1 CRC check value; 2 seat balance; 3 estimator construction;
//! 4 estimates at rest; 5 wire round trip.
#![no_std]
#![no_main]

use core::panic::PanicInfo;

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::wire::{self, AliveCounter, Frame, JointEncoder};
use orthosis_estimator::{
    BodyParams, Estimator, EstimatorConfig, InputValidity, Model, Sample, SeatKind, Vector2,
};

/// Without std nothing can print or unwind: a panic aborts the process.
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    extern "C" {
        fn abort() -> !;
    }
    // SAFETY: `abort` from the C library takes no arguments and never returns.
    unsafe { abort() }
}

/// The host's precompiled `core` is built with unwinding and refers to Rust's personality routine,
/// which std would define. With `panic = "abort"` (this crate's profiles) it is never called.
#[no_mangle]
pub extern "C" fn rust_eh_personality() {}

// The C library provides the process entry (`_start` calls `main`) and `abort`.
#[link(name = "c")]
extern "C" {}

/// Number of 1 ms cycles stepped at rest in the seated pose.
const STEPS_AT_REST: u64 = 500;

#[no_mangle]
pub extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    match run() {
        Ok(()) => 0,
        Err(code) => code,
    }
}

fn run() -> Result<(), i32> {
    // CRC-8/SAE-J1850 check value (DESIGN.md section 7).
    if wire::crc8_sae_j1850(b"123456789") != 0x4B {
        return Err(1);
    }

    // With the balanced seat (corrected eq. 19) the seated pose at rest needs no joint torque.
    let body = BodyParams::reference();
    let model = Model::new(body, SeatKind::Balanced, 0.08).map_err(|_| 2)?;
    let v = body.values();
    let q0 = Vector2::new(v.phi1_0, v.phi2_0);
    let u0 = model.inverse(&q0, &Vector2::zeros(), &Vector2::zeros());
    if !(u0.x.abs() < 1e-9 && u0.y.abs() < 1e-9) {
        return Err(2);
    }

    // The bundle at rest in the seated pose: the SVF starts at rest on the first sample, so ID
    // reads the (zero) seated torque; every estimate stays finite and valid (ID once the SVF has
    // settled from its start, `id_settle_samples`, and OBS with it: the start is at rest).
    let mut estimator = Estimator::new(EstimatorConfig::default()).map_err(|_| 3)?;
    let knee_flexion = v.phi1_0 - v.phi2_0;
    let settle = u64::from(estimator.id_settle_samples());
    for n in 0..STEPS_AT_REST {
        let sample = Sample {
            time_us: n * 1000,
            ankle_angle_rad: v.phi1_0,
            knee_flexion_rad: knee_flexion,
            insole: InsoleForces {
                toe_normal_n: 60.0,
                heel_normal_n: 40.0,
                toe_shear_n: 0.0,
                heel_shear_n: 0.0,
            },
            valid: InputValidity::ALL,
        };
        let e = estimator.step(&sample);
        let finite =
            e.id.iter()
                .chain(e.grf.iter())
                .chain(e.obs.iter())
                .all(|x| x.is_finite());
        let id_valid_expected = n + 1 >= settle;
        if !(finite
            && e.id_valid == id_valid_expected
            && e.grf_valid
            && e.obs_valid == id_valid_expected)
        {
            return Err(4);
        }
        if !(e.id.x.abs() < 1e-6 && e.id.y.abs() < 1e-6) {
            return Err(4);
        }
    }

    // The wire codec: encode a joint-encoder frame (E2E protected) and decode it back.
    let frame = Frame::JointEncoder(JointEncoder {
        sync_counter: AliveCounter::new(3),
        ankle_fault: false,
        knee_fault: false,
        ankle_angle_rad: v.phi1_0,
        knee_flexion_rad: knee_flexion,
    });
    let encoded = frame.encode(AliveCounter::ZERO).map_err(|_| 5)?;
    match wire::decode_any(u32::from(JointEncoder::ID), &encoded.data) {
        Ok(Frame::JointEncoder(back))
            if (back.ankle_angle_rad - v.phi1_0).abs() <= 2e-7
                && (back.knee_flexion_rad - knee_flexion).abs() <= 2e-7 => {}
        _ => return Err(5),
    }
    Ok(())
}
