//! The step path allocates nothing: a counting global allocator in a test binary of its own, and a
//! thread-local switch so that only the measuring thread is counted (the harness allocates on
//! other threads).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::{
    BodyParams, Estimator, EstimatorConfig, InputValidity, Model, Sample, SeatKind,
};

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the thread-locals may be gone while a thread shuts down.
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = ALLOCATIONS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

fn allocations() -> usize {
    ALLOCATIONS.with(|a| a.get())
}

fn reset_count() {
    ALLOCATIONS.with(|a| a.set(0));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Samples that exercise every branch: valid, invalid angles, invalid insole, non-finite values,
/// time jumps.
fn branchy_samples() -> Vec<Sample> {
    (0..5000u64)
        .map(|k| {
            let t = k as f64 * 1e-3;
            Sample {
                time_us: if k == 4000 { k * 1000 + 7 } else { k * 1000 },
                ankle_angle_rad: if k % 97 == 3 { f64::NAN } else { 1.7 - 0.1 * t },
                knee_flexion_rad: 1.6 - 0.2 * t,
                insole: InsoleForces {
                    toe_normal_n: 100.0 + t,
                    heel_normal_n: if k % 89 == 5 { f64::INFINITY } else { 300.0 },
                    toe_shear_n: -3.0,
                    heel_shear_n: -9.0,
                },
                valid: InputValidity {
                    ankle: k % 13 != 0,
                    knee: k % 17 != 0,
                    insole: k % 19 != 0,
                },
            }
        })
        .collect()
}

/// Steps a bundle over the samples and its reset with the counter on; returns the allocations.
fn allocations_of(cfg: EstimatorConfig) -> usize {
    let mut est = Estimator::new(cfg).unwrap();
    let samples = branchy_samples();
    reset_count();
    COUNTING.with(|c| c.set(true));
    let mut acc = 0.0;
    for s in &samples {
        let e = est.step(s);
        acc += e.obs.y + e.id.y + e.grf.y;
    }
    est.reset();
    COUNTING.with(|c| c.set(false));
    assert!(acc.is_finite());
    allocations()
}

#[test]
fn estimator_step_allocates_nothing() {
    let cfg = EstimatorConfig {
        body: BodyParams::modified(),
        seat_calibration: true,
        grf_inertia: true,
        ..EstimatorConfig::default()
    };
    assert_eq!(allocations_of(cfg), 0);
}

#[test]
fn estimator_step_with_model_shear_and_fitted_seat_allocates_nothing() {
    let law = Model::new(BodyParams::reference(), SeatKind::Balanced, 0.08)
        .unwrap()
        .seat()
        .law();
    let cfg = EstimatorConfig {
        seat: SeatKind::Fitted,
        seat_law: law.to_array(),
        grf_shear: false,
        model_shear: true,
        ..EstimatorConfig::default()
    };
    assert_eq!(allocations_of(cfg), 0);
}

#[test]
fn counter_sees_allocations() {
    // The counter itself works (so the zero above is a measurement, not a blind spot).
    reset_count();
    COUNTING.with(|c| c.set(true));
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    COUNTING.with(|c| c.set(false));
    assert_eq!(v.len(), 3);
    assert!(allocations() >= 1);
}
