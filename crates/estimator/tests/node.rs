//! Tests of the per-cycle core call `Node::cycle` with frames built by the wire codec, and the
//! decoder fuzz: random IDs and random bytes of every length 0..=64 into `wire::decode_any` and
//! `Node::cycle`, which must never panic, never give a non-finite value and keep the command
//! within its limits.
//!
//! The wearer sits still at the `cop-step` scenario's first sample (ankle 100 deg, knee flexion
//! 95 deg, toe 24.6 N, heel 79.4 N), with the default estimator configuration.

mod common;

use common::{
    counter, drive_frame, encoder_frame, insole_frame, rx_all, rx_frame, Data, ANKLE, HEEL, KNEE,
    TOE,
};
use orthosis_estimator::node::{
    Node, NodeConfig, RxFrame, Verdict, MAX_DELAY_HORIZON_CYCLES, MAX_FRAMES_PER_CYCLE,
};
use orthosis_estimator::wire::{
    decode_any, DriveState, EstimatorState, FaultCode, WireFrame, DRIVE_FEEDBACK_ID, FRAME_LEN,
    INSOLE_ID, JOINT_ENCODER_ID, KNEE_TORQUE_COMMAND_ID,
};
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts the allocations of the current thread (tests run in parallel threads).
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

fn encoder(n: u64, ankle: f64) -> Data {
    encoder_frame(n, n, (ankle, KNEE), false, false)
}

fn insole(n: u64) -> Data {
    insole_frame(n, n, (TOE, HEEL), false)
}

fn drive(n: u64) -> Data {
    drive_frame(n, DriveState::Enabled)
}

struct Genuine {
    enc: [u8; FRAME_LEN],
    ins: [u8; FRAME_LEN],
    drv: [u8; FRAME_LEN],
}

impl Genuine {
    fn new(n: u64) -> Self {
        Self {
            enc: encoder(n, ANKLE),
            ins: insole(n),
            drv: drive(n),
        }
    }
    fn frames(&self) -> [RxFrame<'_>; 3] {
        [
            rx_frame(JOINT_ENCODER_ID, &self.enc),
            rx_frame(INSOLE_ID, &self.ins),
            rx_frame(DRIVE_FEEDBACK_ID, &self.drv),
        ]
    }
}

fn node_after(cycles: u64) -> Node {
    let mut node = Node::new(NodeConfig::default()).unwrap();
    let mut v = [Verdict::Overflow; 3];
    for n in 0..cycles {
        let g = Genuine::new(n);
        let out = node.cycle(n, &g.frames(), &mut v, 5.0, false);
        assert_eq!(v, [Verdict::Accepted; 3], "cycle {n}");
        assert!(out.command_nm.is_finite());
    }
    node
}

#[test]
fn seated_still_assists_after_startup_with_every_frame_accepted() {
    let mut node = node_after(249);
    assert_eq!(node.supervisor().state(), EstimatorState::Standby);
    let mut v = [Verdict::Overflow; 3];
    let g = Genuine::new(249);
    let out = node.cycle(249, &g.frames(), &mut v, 5.0, false);
    assert_eq!(out.state, EstimatorState::Assist);
    assert_eq!(out.fault, FaultCode::None);
    assert!(out.status.is_none() && out.command.len() == FRAME_LEN);
    assert_eq!(node.verdict_counts()[0], 3 * 250);
}

#[test]
fn verdicts_of_bad_frames() {
    let mut node = node_after(300);
    let n = 300;
    let g = Genuine::new(n);
    let mut corrupt = g.ins;
    corrupt[3] ^= 0x10;
    let short = &g.enc[..7];
    let frames = [
        RxFrame {
            id: 0x123,
            data: &[1, 2, 3],
        },
        rx_frame(KNEE_TORQUE_COMMAND_ID, &g.enc),
        rx_frame(JOINT_ENCODER_ID, short),
        rx_frame(INSOLE_ID, &corrupt),
        RxFrame {
            id: u32::from(INSOLE_ID),
            data: &g.enc, // an encoder frame on the insole's ID
        },
        g.frames()[0],
        g.frames()[0],
        g.frames()[1],
        g.frames()[2],
    ];
    let mut v = [Verdict::Accepted; 9];
    node.cycle(n, &frames, &mut v, 5.0, false);
    use Verdict::*;
    assert_eq!(
        v,
        [
            UnknownId,
            UnexpectedId,
            Length,
            Crc,
            Crc,
            Accepted,
            Repeated,
            Accepted,
            Accepted
        ]
    );
}

#[test]
fn angle_jump_is_implausible() {
    let mut node = node_after(300);
    let enc = encoder(300, ANKLE + 0.05);
    let g = Genuine::new(300);
    let frames = [
        rx_frame(JOINT_ENCODER_ID, &enc),
        g.frames()[1],
        g.frames()[2],
    ];
    let mut v = [Verdict::Accepted; 3];
    let out = node.cycle(300, &frames, &mut v, 5.0, false);
    assert_eq!(v[0], Verdict::Implausible);
    assert!(!out.inputs.ankle && !out.inputs.knee && out.inputs.insole);
}

/// The wearer rising: sample `n` of a smooth sit-to-stand-like motion (the angles move by up to
/// 1.2 rad/s, the forces with them), so that a reading used for the wrong sample shows.
fn moving(n: u64) -> (f64, f64, f64, f64) {
    let t = n as f64 * 1e-3;
    let x = (t - 0.3).max(0.0);
    (
        ANKLE - 0.1 * (1.0 - (-x * 3.0).exp()),
        KNEE - 0.4 * (1.0 - (-x * 3.0).exp()),
        TOE + 40.0 * (x * 5.0).sin(),
        HEEL + 30.0 * (x * 4.0).sin(),
    )
}

fn moving_frames(n: u64) -> [Data; 3] {
    let (a, k, toe, heel) = moving(n);
    [
        encoder_frame(n, n, (a, k), false, false),
        insole_frame(n, n, (toe, heel), false),
        drive(n),
    ]
}

const IDS: [u16; 3] = [JOINT_ENCODER_ID, INSOLE_ID, DRIVE_FEEDBACK_ID];

/// The default node with the divergence gates opened: the synthetic motion of [`moving`] is not a
/// motion of the leg model (its forces do not fit its accelerations), and these tests are about
/// sample time, not divergence.
fn moving_config() -> NodeConfig {
    let mut c = NodeConfig::default();
    c.supervisor.max_disturbance_nm = 1e9;
    c.supervisor.max_disturbance_rate_nm_s = 1e12;
    c.supervisor.innovation_gate_rad = 1.0;
    c
}

/// Runs `cycles` cycles of the moving wearer; `deliver(n)` lists, for cycle `n`, the frames
/// received as (sample, input index 0..3). Returns the node and the estimates of every stepped
/// sample, by sample index.
fn run_delivered(
    cycles: u64,
    deliver: impl Fn(u64) -> Vec<(u64, usize)>,
) -> (
    Node,
    Vec<Option<orthosis_estimator::Estimates>>,
    Vec<Verdict>,
) {
    let mut node = Node::new(moving_config()).unwrap();
    let mut per_sample = vec![None; cycles as usize];
    let mut verdicts = Vec::new();
    for n in 0..cycles {
        let frames: Vec<(u16, Data)> = deliver(n)
            .into_iter()
            .filter(|(s, _)| *s < cycles)
            .map(|(s, i)| (IDS[i], moving_frames(s)[i]))
            .collect();
        let rx = rx_all(&frames);
        let mut v = vec![Verdict::Overflow; rx.len()];
        node.cycle(n, &rx, &mut v, 5.0, false);
        verdicts.extend(v);
        for st in node.stepped_samples() {
            per_sample[st.sample as usize] = Some(st.estimates);
        }
    }
    (node, per_sample, verdicts)
}

fn on_time(n: u64) -> Vec<(u64, usize)> {
    vec![(n, 0), (n, 1), (n, 2)]
}

#[test]
fn a_late_or_reordered_reading_within_the_horizon_changes_no_estimate() {
    let cycles = 1200;
    let (ref_node, reference, _) = run_delivered(cycles, on_time);
    assert_eq!(ref_node.sample_counts().lost, 0);
    for (name, deliver) in [
        // the encoder 2 cycles late from cycle 600 on (a latency step)
        (
            "latency step",
            Box::new(|n: u64| {
                let e = if n >= 602 {
                    vec![(n - 2, 0usize)]
                } else if n >= 600 {
                    vec![]
                } else {
                    vec![(n, 0)]
                };
                [e, vec![(n, 1), (n, 2)]].concat()
            }) as Box<dyn Fn(u64) -> Vec<(u64, usize)>>,
        ),
        // a constant latency of 3 cycles on every input
        (
            "constant latency",
            Box::new(|n: u64| {
                if n >= 3 {
                    vec![(n - 3, 0), (n - 3, 1), (n, 2)]
                } else {
                    vec![(n, 2)]
                }
            }),
        ),
        // every 7th pair of samples swapped across cycles, and the frames of a cycle reversed
        (
            "reordered",
            Box::new(|n: u64| {
                let mut f = if n % 7 == 3 {
                    vec![(n, 2)]
                } else if n % 7 == 4 {
                    vec![(n, 0), (n, 1), (n - 1, 1), (n - 1, 0), (n, 2)]
                } else {
                    on_time(n)
                };
                if n.is_multiple_of(5) {
                    f.reverse();
                }
                f
            }),
        ),
    ] {
        let (node, got, verdicts) = run_delivered(cycles, deliver);
        assert!(
            verdicts.iter().all(|v| *v == Verdict::Accepted),
            "{name}: {:?}",
            verdicts.iter().find(|v| **v != Verdict::Accepted)
        );
        assert_eq!(node.sample_counts().lost, 0, "{name}");
        assert_eq!(node.supervisor().state(), EstimatorState::Assist, "{name}");
        // every sample stepped, with exactly the estimates of the on-time run
        let last = node.next_sample() as usize;
        assert!(last + 5 >= cycles as usize, "{name}: stepped up to {last}");
        for s in 0..last {
            assert_eq!(got[s], reference[s], "{name}: sample {s}");
        }
    }
}

#[test]
fn a_reading_beyond_the_horizon_is_late_and_its_sample_is_stepped_without_it() {
    let h = u64::from(NodeConfig::default().delay_horizon_cycles);
    // the encoder reading of sample 500 comes h + 1 cycles late, the others on time
    let (node, got, verdicts) = run_delivered(700, |n| {
        let mut f = vec![(n, 1), (n, 2)];
        if n != 500 {
            f.push((n, 0));
        }
        if n == 500 + h + 1 {
            f.push((500, 0));
        }
        f
    });
    let late: Vec<_> = verdicts
        .iter()
        .filter(|v| **v != Verdict::Accepted)
        .collect();
    assert_eq!(late, vec![&Verdict::Late]);
    assert_eq!(node.sample_counts().lost_encoder, 1);
    assert_eq!(node.sample_counts().lost, 1);
    let e = got[500].unwrap();
    assert!(
        !e.id_valid && !e.obs_updated,
        "predict-only without the angles"
    );
    assert_eq!(node.supervisor().state(), EstimatorState::Assist);
}

#[test]
fn a_second_reading_of_a_sample_is_repeated_and_an_older_one_late() {
    let (_, _, verdicts) = run_delivered(400, |n| {
        let mut f = if n == 310 {
            vec![(n, 1), (n, 2)]
        } else {
            on_time(n)
        };
        if n == 300 {
            f.push((300, 0)); // again in the same cycle
        }
        if n == 302 {
            f.push((301, 1)); // again, after its sample was stepped
        }
        if n == 320 {
            f.push((310, 0)); // 10 cycles old: its sample was stepped without it
        }
        f
    });
    use Verdict::*;
    let bad: Vec<_> = verdicts.into_iter().filter(|v| *v != Accepted).collect();
    assert_eq!(bad, vec![Repeated, Repeated, Late]);
}

#[test]
fn silence_degrades_and_stops_h_cycles_later_than_at_h_0() {
    let cfg = moving_config();
    let h = u64::from(cfg.delay_horizon_cycles);
    let (deg, stop) = (
        u64::from(cfg.supervisor.degrade_after),
        u64::from(cfg.supervisor.safe_stop_after),
    );
    for horizon in [0, h, u64::from(MAX_DELAY_HORIZON_CYCLES)] {
        let mut c = cfg;
        c.delay_horizon_cycles = horizon as u8;
        let mut node = Node::new(c).unwrap();
        let mut first = (None, None);
        for n in 0..700u64 {
            let f = moving_frames(n);
            let mut rx = vec![rx_frame(DRIVE_FEEDBACK_ID, &f[2])];
            rx.push(rx_frame(JOINT_ENCODER_ID, &f[0]));
            if n < 500 {
                rx.push(rx_frame(INSOLE_ID, &f[1]));
            }
            let mut v = vec![Verdict::Overflow; rx.len()];
            let out = node.cycle(n, &rx, &mut v, 5.0, false);
            if first.0.is_none() && out.state == EstimatorState::Degraded {
                first.0 = Some(n);
            }
            if first.1.is_none() && out.state == EstimatorState::SafeStop {
                first.1 = Some(n);
                assert_eq!(out.fault, FaultCode::InsoleTimeout);
            }
        }
        // the insole's last sample is 499: sample 500 + k - 1 is the k-th lost one, stepped
        // `horizon` cycles after its SYNC
        assert_eq!(
            first,
            (
                Some(500 + deg - 1 + horizon),
                Some(500 + stop - 1 + horizon)
            ),
            "H = {horizon}"
        );
    }
}

#[test]
fn a_delay_that_grows_past_the_horizon_is_a_fault_once_it_leaves_it() {
    let h = u64::from(NodeConfig::default().delay_horizon_cycles);
    // the encoder delay grows by 1 ms per second (one cycle every 1000 cycles) from cycle 300 on
    let delay = |n: u64| n.saturating_sub(300) / 1000;
    let mut node = Node::new(moving_config()).unwrap();
    let mut stop = None;
    for n in 0..7000u64 {
        let mut frames = vec![];
        let f = moving_frames(n);
        frames.push((INSOLE_ID, f[1]));
        frames.push((DRIVE_FEEDBACK_ID, f[2]));
        // the encoder readings whose delay makes them arrive now
        for s in n.saturating_sub(20)..=n {
            if s + delay(s) == n {
                frames.push((JOINT_ENCODER_ID, moving_frames(s)[0]));
            }
        }
        let rx = rx_all(&frames);
        let mut v = vec![Verdict::Overflow; rx.len()];
        let out = node.cycle(n, &rx, &mut v, 5.0, false);
        if delay(n) <= h {
            assert_ne!(
                out.state,
                EstimatorState::SafeStop,
                "cycle {n}, delay {}",
                delay(n)
            );
            assert_ne!(
                out.state,
                EstimatorState::Degraded,
                "cycle {n}, delay {}",
                delay(n)
            );
        }
        if stop.is_none() && out.state == EstimatorState::SafeStop {
            stop = Some((n, out.fault));
        }
    }
    // the delay reaches h + 1 for the samples from 300 + 1000 (h + 1) on: they are LATE
    let first_late = 300 + 1000 * (h + 1);
    let stop_after = u64::from(NodeConfig::default().supervisor.safe_stop_after);
    assert_eq!(
        stop,
        Some((first_late + stop_after - 1 + h, FaultCode::EncoderTimeout))
    );
}

#[test]
fn catch_up_steps_at_most_the_horizon_plus_one_samples_in_a_cycle() {
    // everything delayed by h cycles for a while, then on time again: one cycle catches up
    let h = u64::from(NodeConfig::default().delay_horizon_cycles);
    let mut node = Node::new(moving_config()).unwrap();
    let mut most = 0;
    for n in 0..600u64 {
        let samples: Vec<u64> = if n < 400 {
            vec![n]
        } else if n < 500 {
            if n >= 400 + h {
                vec![n - h]
            } else {
                vec![]
            }
        } else if n == 500 {
            (500 - h..=500).collect()
        } else {
            vec![n]
        };
        let data: Vec<[[u8; FRAME_LEN]; 3]> = samples.iter().map(|s| moving_frames(*s)).collect();
        let mut rx = vec![];
        for d in &data {
            rx.push(rx_frame(JOINT_ENCODER_ID, &d[0]));
            rx.push(rx_frame(INSOLE_ID, &d[1]));
        }
        let drv = drive(n);
        rx.push(rx_frame(DRIVE_FEEDBACK_ID, &drv));
        let mut v = vec![Verdict::Overflow; rx.len()];
        let out = node.cycle(n, &rx, &mut v, 5.0, false);
        assert!(
            v.iter().all(|v| *v == Verdict::Accepted),
            "cycle {n}: {v:?}"
        );
        most = most.max(out.samples_stepped);
        if (400..500).contains(&n) {
            assert_eq!(
                out.estimate_age_cycles,
                if n < 400 + h { n - 399 } else { h },
                "cycle {n}"
            );
        }
    }
    assert_eq!(u64::from(most), h + 1);
    assert_eq!(node.sample_counts().lost, 0);
    assert_eq!(node.supervisor().state(), EstimatorState::Assist);
}

#[test]
fn a_held_command_never_grows() {
    // the insole goes silent mid-motion: while the samples wait for it (h cycles) and while
    // they are lost, the command holds with a magnitude that does not grow
    let mut node = Node::new(moving_config()).unwrap();
    let mut last = 0.0f64;
    for n in 0..560u64 {
        let f = moving_frames(n);
        let mut rx = vec![
            rx_frame(JOINT_ENCODER_ID, &f[0]),
            rx_frame(DRIVE_FEEDBACK_ID, &f[2]),
        ];
        if n < 520 {
            rx.push(rx_frame(INSOLE_ID, &f[1]));
        }
        let mut v = vec![Verdict::Overflow; rx.len()];
        let out = node.cycle(n, &rx, &mut v, 5.0, false);
        if n >= 520 {
            assert!(out.held, "cycle {n}");
            assert!(
                out.command_nm.abs() <= last.abs() + 1e-12,
                "cycle {n}: {} after {last}",
                out.command_nm
            );
        } else if n > 300 {
            assert!(!out.held, "cycle {n}");
        }
        last = out.command_nm;
    }
    assert!(last.abs() > 0.0 || node.supervisor().state() == EstimatorState::SafeStop);
}

#[test]
fn too_many_frames_overflow_and_a_short_verdict_buffer_is_fine() {
    let mut node = node_after(10);
    let g = Genuine::new(10);
    let junk = [0u8; 8];
    let mut frames = vec![
        RxFrame {
            id: 0x7FF,
            data: &junk
        };
        40
    ];
    frames.splice(0..3, g.frames());
    let mut v = [Verdict::Accepted; 40];
    node.cycle(10, &frames, &mut v, 5.0, false);
    assert!(v[..3].iter().all(|x| *x == Verdict::Accepted));
    assert!(v[3..MAX_FRAMES_PER_CYCLE]
        .iter()
        .all(|x| *x == Verdict::UnknownId));
    assert!(v[MAX_FRAMES_PER_CYCLE..]
        .iter()
        .all(|x| *x == Verdict::Overflow));
    let mut short = [Verdict::Accepted; 1];
    let g = Genuine::new(11);
    node.cycle(11, &g.frames(), &mut short, 5.0, false);
    let total: u32 = node.verdict_counts().iter().sum();
    assert_eq!(total, 3 * 10 + 40 + 3);
}

#[test]
fn cycle_allocates_nothing_whatever_the_frames() {
    use orthosis_estimator::wire::{EStop, EStopSource, ReEnableRequest, TorqueLimitRequest};
    let mut node = node_after(300);
    let estop = EStop {
        source: EStopSource::Test,
    }
    .encode(counter(0))
    .unwrap()
    .data;
    let limit = TorqueLimitRequest {
        torque_limit_nm: 30.0,
    }
    .encode(counter(0))
    .unwrap()
    .data;
    let re_enable = ReEnableRequest { request_id: 5 }
        .encode(counter(0))
        .unwrap()
        .data;
    let late = encoder(298, ANKLE);
    let junk = [0xA5u8; 64];
    let mut v = [Verdict::Accepted; 48];
    // Build every cycle's frames first, then count only the calls.
    let gens: Vec<Genuine> = (300..400).map(Genuine::new).collect();
    let before = allocations();
    for (k, g) in gens.iter().enumerate() {
        let n = 300 + k as u64;
        let mut corrupt = g.ins;
        corrupt[2] ^= 1;
        let frames = [
            g.frames()[0],
            rx_frame(INSOLE_ID, &corrupt),
            g.frames()[1],
            g.frames()[2],
            rx_frame(JOINT_ENCODER_ID, &late),
            RxFrame {
                id: 0x7FF,
                data: &junk[..(k % 65)],
            },
            RxFrame {
                id: 0x030,
                data: &limit,
            },
            RxFrame {
                id: if k == 50 { 0x010 } else { 0x3FF },
                data: &estop,
            },
            RxFrame {
                id: if k == 80 { 0x040 } else { 0x3FE },
                data: &re_enable,
            },
        ];
        let out = node.cycle(n, &frames, &mut v, f64::from(k as u32) * 10.0, k % 7 == 0);
        assert!(out.command_nm.is_finite());
    }
    assert_eq!(allocations() - before, 0, "Node::cycle allocated");
    assert_eq!(node.supervisor().state(), EstimatorState::SafeStop);
    // the counter does see an allocation
    let b = std::hint::black_box(Box::new([0u8; 32]));
    assert_eq!(allocations() - before, 1);
    drop(b);
}

#[test]
fn the_sample_time_paths_allocate_nothing() {
    // Waiting for late readings, a catch-up of H + 1 samples in one cycle, samples leaving the
    // horizon without a reading, a late SYNC: no allocation in any of them.
    let h = u64::from(NodeConfig::default().delay_horizon_cycles);
    let mut node = Node::new(moving_config()).unwrap();
    let data: Vec<[[u8; FRAME_LEN]; 3]> = (0..700).map(moving_frames).collect();
    for n in 0..300u64 {
        let d = &data[n as usize];
        let rx = [
            rx_frame(JOINT_ENCODER_ID, &d[0]),
            rx_frame(INSOLE_ID, &d[1]),
            rx_frame(DRIVE_FEEDBACK_ID, &d[2]),
        ];
        node.cycle(n, &rx, &mut [Verdict::Overflow; 3], 5.0, false);
    }
    let mut v = [Verdict::Overflow; 32];
    let before = allocations();
    let mut most = 0;
    for n in 300..600u64 {
        let mut rx = [rx_frame(DRIVE_FEEDBACK_ID, &data[n as usize][2]); 32];
        let mut k = 1;
        let first = if (400..400 + h).contains(&n) {
            None // the readings wait
        } else if n == 400 + h {
            Some(400) // all of them at once: a catch-up of h + 1 samples
        } else if (500..510).contains(&n) {
            None // silence: the samples leave the horizon without readings
        } else {
            Some(n)
        };
        if let Some(first) = first {
            for s in first..=n {
                let d = &data[s as usize];
                rx[k] = rx_frame(JOINT_ENCODER_ID, &d[0]);
                rx[k + 1] = rx_frame(INSOLE_ID, &d[1]);
                k += 2;
            }
        }
        if n == 550 {
            node.sync_late();
        }
        let out = node.cycle(n, &rx[..k], &mut v[..k], 5.0, false);
        most = most.max(out.samples_stepped);
    }
    assert_eq!(allocations() - before, 0, "the sample-time paths allocated");
    assert_eq!(u64::from(most), h + 1);
    assert!(node.sample_counts().lost >= 10);
}

fn contract_id() -> impl Strategy<Value = u32> {
    prop_oneof![
        3 => prop::sample::select(vec![0x010u32, 0x020, 0x030, 0x040, 0x080, 0x100, 0x110, 0x200]),
        1 => any::<u32>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Any ID, any bytes of any length 0..=64: an error or a frame whose values are all finite.
    #[test]
    fn decode_any_never_panics_and_values_are_finite(
        id in contract_id(),
        data in proptest::collection::vec(any::<u8>(), 0..=64),
    ) {
        if let Ok(frame) = decode_any(id, &data) {
            prop_assert_eq!(data.len(), FRAME_LEN);
            prop_assert!(frame.values().as_slice().iter().all(|x| x.is_finite()));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Cycles of random frames (any ID, 0..=64 bytes, 0..=40 per cycle) after a healthy start:
    /// never a panic, one verdict per frame, the command finite and within the hard limit, its
    /// step within the rate limit.
    #[test]
    fn node_cycle_with_random_frames(
        cycles in proptest::collection::vec(
            proptest::collection::vec(
                (contract_id(), proptest::collection::vec(any::<u8>(), 0..=64)),
                0..=40,
            ),
            1..30,
        ),
        keep_genuine in any::<bool>(),
        call_us in prop_oneof![0.0..2000.0f64, Just(f64::NAN)],
    ) {
        let cfg = NodeConfig::default();
        let mut node = node_after(260);
        // seated still, the command of cycle 259 is within 1e-3 N m of zero
        let mut prev = 0.0;
        let mut fed = 3u32 * 260;
        for (k, frames) in cycles.iter().enumerate() {
            let n = 260 + k as u64;
            let g = Genuine::new(n);
            let mut rx: Vec<RxFrame<'_>> = frames
                .iter()
                .map(|(id, d)| RxFrame { id: *id, data: d.as_slice() })
                .collect();
            if keep_genuine {
                rx.extend_from_slice(&g.frames());
            }
            let mut v = vec![Verdict::Overflow; rx.len()];
            let out = node.cycle(n, &rx, &mut v, call_us, false);
            fed += rx.len() as u32;
            prop_assert!(out.command_nm.is_finite());
            prop_assert!(out.command_nm.abs() <= out.limit_nm + 1e-12);
            prop_assert!(out.limit_nm <= cfg.shaping.hard_limit_nm);
            prop_assert!((out.command_nm - prev).abs() <= cfg.shaping.rate_limit_nm_s * 1e-3 + 1e-9);
            prop_assert!(out.estimates.obs.iter().all(|x| x.is_finite()));
            prev = out.command_nm;
        }
        let total: u32 = node.verdict_counts().iter().sum();
        prop_assert_eq!(total, fed);
    }
}

#[test]
fn a_run_of_lost_samples_degrades_even_when_the_next_good_one_is_stepped_in_its_cycle() {
    // The encoder is silent for exactly `degrade_after` cycles: its lost samples leave the
    // horizon one per cycle, and the last one is stepped together with the complete samples that
    // waited behind it. The run of 4 must still degrade; 3 must not.
    let cfg = moving_config();
    let h = u64::from(cfg.delay_horizon_cycles);
    let deg = u64::from(cfg.supervisor.degrade_after);
    for silent in [deg - 1, deg] {
        let mut node = Node::new(cfg).unwrap();
        let mut degraded = None;
        for n in 0..700u64 {
            let f = moving_frames(n);
            let mut rx = vec![
                rx_frame(INSOLE_ID, &f[1]),
                rx_frame(DRIVE_FEEDBACK_ID, &f[2]),
            ];
            if !(500..500 + silent).contains(&n) {
                rx.push(rx_frame(JOINT_ENCODER_ID, &f[0]));
            }
            let mut v = vec![Verdict::Overflow; rx.len()];
            let out = node.cycle(n, &rx, &mut v, 5.0, false);
            if degraded.is_none() && out.state == EstimatorState::Degraded {
                degraded = Some(n);
            }
        }
        let want = (silent >= deg).then_some(500 + deg - 1 + h);
        assert_eq!(degraded, want, "{silent} silent cycles");
    }
}

#[test]
fn the_readings_of_a_late_sync_are_late_and_its_sample_does_not_hold_the_others_up() {
    let mut node = Node::new(moving_config()).unwrap();
    let mut lost_at = None;
    for n in 0..700u64 {
        let f = moving_frames(n);
        let rx = [
            rx_frame(JOINT_ENCODER_ID, &f[0]),
            rx_frame(INSOLE_ID, &f[1]),
            rx_frame(DRIVE_FEEDBACK_ID, &f[2]),
        ];
        if n == 500 {
            node.sync_late();
        }
        let mut v = [Verdict::Overflow; 3];
        let out = node.cycle(n, &rx, &mut v, 5.0, false);
        if n == 500 {
            assert_eq!(v, [Verdict::Late, Verdict::Late, Verdict::Accepted]);
            lost_at = Some(out.samples_stepped);
        } else {
            assert_eq!(v, [Verdict::Accepted; 3], "cycle {n}");
            assert_eq!(out.estimate_age_cycles, 0, "cycle {n}");
        }
    }
    // sample 500 is stepped (lost) in its own cycle, nothing waits for it
    assert_eq!(lost_at, Some(1));
    assert_eq!(node.sample_counts().lost, 1);
    assert_eq!(node.supervisor().state(), EstimatorState::Assist);
}

#[test]
fn a_stuck_sensor_repeating_its_last_frame_is_repeated_for_ever() {
    // Every encoder frame from cycle 400 on is the frame of cycle 399 again: its SYNC echo names
    // sample 384 + 15 k every 15 cycles, so only its repeated alive counter tells it is stale.
    // Before: accepted as fresh every 15 cycles (with safe_stop_after >= 15 no stop at all).
    let mut cfg = moving_config();
    cfg.supervisor.safe_stop_after = 20;
    let mut node = Node::new(cfg).unwrap();
    let stuck = moving_frames(399)[0];
    let mut accepted_after = 0;
    for n in 0..700u64 {
        let f = moving_frames(n);
        let enc = if n >= 400 { stuck } else { f[0] };
        let rx = [
            rx_frame(JOINT_ENCODER_ID, &enc),
            rx_frame(INSOLE_ID, &f[1]),
            rx_frame(DRIVE_FEEDBACK_ID, &f[2]),
        ];
        let mut v = [Verdict::Overflow; 3];
        node.cycle(n, &rx, &mut v, 5.0, false);
        if n >= 400 {
            assert_eq!(v[0], Verdict::Repeated, "cycle {n}");
            accepted_after += usize::from(v[0] == Verdict::Accepted);
        }
    }
    assert_eq!(accepted_after, 0);
    assert_eq!(node.supervisor().state(), EstimatorState::SafeStop);
    assert_eq!(node.supervisor().fault(), FaultCode::EncoderInvalid);
}

#[test]
fn a_drive_frame_is_late_by_the_command_it_echoes_up_to_fourteen_cycles() {
    // The drive echoes the last command it took (LastCommandCounter = that SYNC's counter): a
    // drive frame is as old as that command, and older than the horizon is LATE, for any H.
    use orthosis_estimator::wire::DriveFeedback;
    for h in [5u8, 8] {
        let mut cfg = moving_config();
        cfg.delay_horizon_cycles = h;
        for lag in [u64::from(h), u64::from(h) + 1, 14] {
            let mut node = Node::new(cfg).unwrap();
            let mut last = Verdict::Overflow;
            for n in 0..400u64 {
                let f = moving_frames(n);
                // from cycle 300 the drive has taken only the command of `lag` cycles ago
                let took = if n >= 300 { n - lag } else { n };
                let drv = DriveFeedback {
                    state: DriveState::Enabled,
                    motor_torque_nm: 0.0,
                    last_command_counter: Some(counter(took)),
                }
                .encode(counter(n))
                .unwrap()
                .data;
                let rx = [
                    rx_frame(JOINT_ENCODER_ID, &f[0]),
                    rx_frame(INSOLE_ID, &f[1]),
                    rx_frame(DRIVE_FEEDBACK_ID, &drv),
                ];
                let mut v = [Verdict::Overflow; 3];
                node.cycle(n, &rx, &mut v, 5.0, false);
                last = v[2];
            }
            let want = if lag <= u64::from(h) {
                Verdict::Accepted
            } else {
                Verdict::Late
            };
            assert_eq!(last, want, "H {h}, the drive {lag} cycles behind");
            if want == Verdict::Late {
                assert_eq!(
                    node.supervisor().fault(),
                    FaultCode::DriveTimeout,
                    "H {h} lag {lag}"
                );
            }
        }
    }
}
