//! # orthosis-estimator
//!
//! The real-time core of orthosis: the planar double-inverted-pendulum leg model with seat forces
//! of Hollstein et al. ("Observer Based Method for Joint Torque Estimation in Active Orthoses"),
//! and the three knee-torque estimators it compares:
//!
//! * **ID**: a third-order Butterworth state-variable filter ([`svf`]) followed by inverse dynamics
//!   (eq. 20, [`model::Model::inverse`]);
//! * **GRF**: statics of the foot and the shank from insole forces (eqs. 21-27, [`grf`]);
//! * **OBS**: an extended Kalman filter whose two extra, piecewise-constant states estimate the
//!   error of the GRF torques (eqs. 28-36 with the errata of DESIGN.md section 4, [`observer`]).
//!
//! [`estimator::Estimator`] bundles the three behind one fixed-step `step`.
//!
//! ## Conventions
//! * `q = [phi1, phi2]`: absolute shank and thigh angles from the horizontal x axis toward z
//!   (rad); the ankle is fixed at the origin; sitting is about (100 deg, 5 deg), standing
//!   (90 deg, 90 deg); the subject faces -x.
//! * `u = [M_A, M_K]` (N m): ankle and knee torques, `W_u = M_A phi1 + M_K (phi2 - phi1)`; `M_K > 0`
//!   extends the knee.
//! * `f_seat = [F_v, F_h]` (N): vertical seat force at the hip, horizontal seat force at the knee
//!   acting toward -x for `F_h > 0`.
//! * The encoders give the ankle angle `phi1` and the knee flexion `kappa = phi1 - phi2`.
//! * Units are SI; timestamps are integer microseconds.
//!
//! ## Real time
//! Nothing on the step path allocates, panics or loops without a static bound; everything that
//! iterates (the steady-state Riccati solution, the matrix exponential of the filter) runs at
//! construction. The crate is `no_std` without its default `std` feature.
#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]
#![cfg_attr(
    test,
    allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod estimator;
pub mod grf;
pub mod linalg;
pub mod model;
pub mod node;
pub mod observer;
pub mod params;
pub mod ranges;
pub mod seat;
pub mod settings;
pub mod supervisor;
pub mod svf;
pub mod wire;

pub use estimator::{
    Estimates, Estimator, EstimatorConfig, InputValidity, Sample, StepError, STEP_JITTER_FRACTION,
};
pub use grf::{FootParams, GrfEstimator};
pub use linalg::{Matrix2, Vector2};
pub use model::Model;
pub use observer::{Observer, ObserverConfig};
pub use params::{BodyParams, BodyValues, ParamError};
pub use seat::{SeatKind, SeatLaw, SeatModel};
pub use settings::{Labelled, Settings};
pub use svf::Svf;
