//! Every event a frame carries acts when its frame is accepted, whatever the order of the frames
//! of its cycle (issue "Two live safety defects"): a drive FAULT followed by an ENABLED drive
//! frame in the same cycle still stops the node; the state reached depends only on the set of
//! accepted events, not on their order; the re-enable self-check needs `self_check_cycles`
//! consecutive cycles at zero command.
//!
//! The wearer sits still at the `cop-step` scenario's first sample, with the default node
//! configuration (start-up 250 cycles, so cycle 300 assists).

mod common;

use common::{
    counter, drive_frame, encoder_frame, insole_frame, rx_all, Data, ANKLE, HEEL, KNEE, TOE,
};
use orthosis_estimator::node::{Node, NodeConfig, Verdict};
use orthosis_estimator::wire::{
    DriveFeedback, DriveState, EStop, EStopSource, EstimatorState, FaultCode, JointEncoder,
    ReEnableRequest, TorqueLimitRequest, WireFrame, DRIVE_FEEDBACK_ID, ESTOP_ID, FRAME_LEN,
    INSOLE_ID, JOINT_ENCODER_ID, RE_ENABLE_REQUEST_ID, TORQUE_LIMIT_REQUEST_ID,
};
use proptest::prelude::*;

fn encoder(n: u64, ankle_fault: bool, knee_fault: bool) -> Data {
    encoder_frame(n, n, (ANKLE, KNEE), ankle_fault, knee_fault)
}

fn insole(n: u64, fault: bool) -> Data {
    insole_frame(n, n, (TOE, HEEL), fault)
}

fn drive(n: u64, state: DriveState) -> Data {
    drive_frame(n, state)
}

fn estop(n: u64) -> Data {
    EStop {
        source: EStopSource::Button,
    }
    .encode(counter(n))
    .unwrap()
    .data
}

fn limit(n: u64, nm: f64) -> Data {
    TorqueLimitRequest {
        torque_limit_nm: nm,
    }
    .encode(counter(n))
    .unwrap()
    .data
}

fn re_enable(n: u64, request_id: u8) -> Data {
    ReEnableRequest { request_id }
        .encode(counter(n))
        .unwrap()
        .data
}

/// One frame of a cycle: the CAN ID and its bytes.
type Frame = (u16, Data);

fn genuine(n: u64) -> Vec<Frame> {
    vec![
        (JOINT_ENCODER_ID, encoder(n, false, false)),
        (INSOLE_ID, insole(n, false)),
        (DRIVE_FEEDBACK_ID, drive(n, DriveState::Enabled)),
    ]
}

fn run(node: &mut Node, n: u64, frames: &[Frame]) -> (Vec<Verdict>, f64) {
    let rx = rx_all(frames);
    let mut v = vec![Verdict::Overflow; rx.len()];
    let out = node.cycle(n, &rx, &mut v, 5.0, false);
    (v, out.command_nm)
}

/// A node after `cycles` genuine cycles (assisting from cycle 250 on).
fn node_after(cycles: u64) -> Node {
    let mut node = Node::new(NodeConfig::default()).unwrap();
    for n in 0..cycles {
        let (v, _) = run(&mut node, n, &genuine(n));
        assert!(v.iter().all(|v| *v == Verdict::Accepted), "cycle {n}");
    }
    node
}

#[test]
fn a_drive_fault_acts_whatever_drive_frame_follows_it_in_the_cycle() {
    for later in [
        DriveState::Enabled,
        DriveState::Disabled,
        DriveState::Watchdog,
    ] {
        let mut node = node_after(300);
        assert_eq!(node.supervisor().state(), EstimatorState::Assist);
        let n = 300;
        let frames = vec![
            (JOINT_ENCODER_ID, encoder(n, false, false)),
            (INSOLE_ID, insole(n, false)),
            (DRIVE_FEEDBACK_ID, drive(n, DriveState::Fault)),
            (DRIVE_FEEDBACK_ID, drive(n + 1, later)),
        ];
        let (v, _) = run(&mut node, n, &frames);
        assert_eq!(v, vec![Verdict::Accepted; 4], "{later:?}");
        assert_eq!(node.supervisor().state(), EstimatorState::SafeStop);
        assert_eq!(node.supervisor().fault(), FaultCode::DriveFault);
    }
}

/// A second reading of the same sample (same SYNC echo, next alive counter): REPEATED.
fn encoder_again(n: u64, alive: u64, ankle_fault: bool) -> Data {
    encoder_frame(n, alive, (ANKLE, KNEE), ankle_fault, false)
}

fn insole_again(n: u64, alive: u64, fault: bool) -> Data {
    insole_frame(n, alive, (TOE, HEEL), fault)
}

#[test]
fn a_sensor_fault_acts_whatever_frame_follows_it_in_the_cycle() {
    // Two readings of one sample, the first flags the ankle (the insole): the second is a
    // REPEATED reading of a sample the node already has, and the flag acts: the ankle (the insole)
    // is invalid for the sample, ID flagged and the EKF predict-only.
    for order in [false, true] {
        let mut node = node_after(300);
        let n = 300;
        let mut frames = [
            (JOINT_ENCODER_ID, encoder(n, true, false)),
            (JOINT_ENCODER_ID, encoder_again(n, n + 1, false)),
            (INSOLE_ID, insole(n, true)),
            (INSOLE_ID, insole_again(n, n + 1, false)),
            (DRIVE_FEEDBACK_ID, drive(n, DriveState::Enabled)),
        ];
        if order {
            frames.swap(0, 1);
            frames.swap(2, 3);
        }
        let rx = rx_all(&frames);
        let mut v = vec![Verdict::Overflow; rx.len()];
        let out = node.cycle(n, &rx, &mut v, 5.0, false);
        let first = [Verdict::Accepted, Verdict::Repeated];
        let ins_first = [Verdict::SensorFault, Verdict::Repeated];
        if !order {
            assert_eq!(
                v,
                [
                    first[0],
                    first[1],
                    ins_first[0],
                    ins_first[1],
                    Verdict::Accepted
                ]
            );
            assert!(
                !out.inputs.ankle,
                "the ankle fault of the first reading acts"
            );
            assert!(
                !out.inputs.insole,
                "the insole fault of the first reading acts"
            );
            assert!(!out.estimates.id_valid);
        } else {
            // the unflagged reading came first: it is the sample's reading
            assert_eq!(
                v,
                [
                    Verdict::Accepted,
                    Verdict::Repeated,
                    Verdict::Accepted,
                    Verdict::Repeated,
                    Verdict::Accepted
                ]
            );
            assert!(out.inputs.ankle && out.inputs.insole);
        }
    }
}

/// The node in a latched SAFE_STOP after an e-stop at cycle 300, its command at zero since.
fn stopped_node() -> (Node, u64) {
    let mut node = node_after(300);
    let mut frames = genuine(300);
    // counter 14: the property's e-stop frames (0, 1, ...) follow it in sequence
    frames.push((ESTOP_ID, estop(14)));
    run(&mut node, 300, &frames);
    assert_eq!(node.supervisor().state(), EstimatorState::SafeStop);
    let mut n = 301;
    loop {
        let (_, c) = run(&mut node, n, &genuine(n));
        n += 1;
        if c == 0.0 {
            break;
        }
    }
    (node, n)
}

#[test]
fn a_re_enable_in_a_cycle_with_a_drive_fault_starts_no_self_check() {
    let (mut node, n) = stopped_node();
    let mut frames = genuine(n);
    frames[2].1 = drive(n, DriveState::Fault);
    frames.push((RE_ENABLE_REQUEST_ID, re_enable(0, 9)));
    let (v, _) = run(&mut node, n, &frames);
    assert!(v.iter().all(|v| *v == Verdict::Accepted));
    assert!(!node.supervisor().self_check_running());
    for k in n + 1..n + 200 {
        run(&mut node, k, &genuine(k));
    }
    assert_eq!(node.supervisor().state(), EstimatorState::SafeStop);
}

/// A frame from the pool of events one cycle may carry.
#[derive(Debug, Clone, Copy)]
enum Event {
    EncoderFlags(bool, bool),
    InsoleFault(bool),
    Drive(u8),
    SecondDrive(u8),
    Estop,
    Limit(u16),
    ReEnable(u8),
}

fn drive_state(code: u8) -> DriveState {
    match code % 4 {
        0 => DriveState::Disabled,
        1 => DriveState::Enabled,
        2 => DriveState::Watchdog,
        _ => DriveState::Fault,
    }
}

/// The frames of cycle `n` for a set of events (the genuine encoder, insole and drive frames,
/// modified or joined by the events); each event's frame carries its sender's next counter.
fn frames_of(n: u64, events: &[Event]) -> Vec<Frame> {
    let mut enc = (false, false);
    let mut ins = false;
    let mut drv = DriveState::Enabled;
    let mut extra = Vec::new();
    let (mut n_estop, mut n_limit, mut n_re) = (0u64, 0u64, 0u64);
    for e in events {
        match *e {
            Event::EncoderFlags(a, k) => enc = (a, k),
            Event::InsoleFault(f) => ins = f,
            Event::Drive(s) => drv = drive_state(s),
            Event::SecondDrive(s) => {
                extra.push((DRIVE_FEEDBACK_ID, drive(n + 1, drive_state(s))));
            }
            Event::Estop => {
                extra.push((ESTOP_ID, estop(n_estop)));
                n_estop += 1;
            }
            Event::Limit(l) => {
                extra.push((TORQUE_LIMIT_REQUEST_ID, limit(n_limit, f64::from(l))));
                n_limit += 1;
            }
            Event::ReEnable(id) => {
                extra.push((RE_ENABLE_REQUEST_ID, re_enable(n_re, id)));
                n_re += 1;
            }
        }
    }
    let mut frames = vec![
        (JOINT_ENCODER_ID, encoder(n, enc.0, enc.1)),
        (INSOLE_ID, insole(n, ins)),
        (DRIVE_FEEDBACK_ID, drive(n, drv)),
    ];
    frames.extend(extra);
    frames
}

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        (any::<bool>(), any::<bool>()).prop_map(|(a, k)| Event::EncoderFlags(a, k)),
        any::<bool>().prop_map(Event::InsoleFault),
        (0u8..4).prop_map(Event::Drive),
        (0u8..4).prop_map(Event::SecondDrive),
        Just(Event::Estop),
        (0u16..130).prop_map(Event::Limit),
        any::<u8>().prop_map(Event::ReEnable),
    ]
}

/// What the node is after a cycle and 60 more genuine cycles: state, fault, command, limit, the
/// self-check flag, and the validity of the inputs in the cycle itself.
fn outcome(mut node: Node, n: u64, frames: &[Frame]) -> (Vec<(u16, Data)>, String) {
    let rx = rx_all(frames);
    let mut v = vec![Verdict::Overflow; rx.len()];
    let out = node.cycle(n, &rx, &mut v, 5.0, false);
    let mut accepted: Vec<(u16, Data)> = frames
        .iter()
        .zip(&v)
        .filter(|(_, v)| **v == Verdict::Accepted)
        .map(|(f, _)| *f)
        .collect();
    accepted.sort();
    let mut trace = format!(
        "{:?} {:?} {:?} {:?} {} {} {:?}",
        out.state,
        out.fault,
        out.command_nm,
        out.limit_nm,
        node.supervisor().self_check_running(),
        out.drive_valid,
        out.inputs
    );
    for k in n + 1..n + 60 {
        let (_, c) = run(&mut node, k, &genuine(k));
        trace.push_str(&format!(
            " | {:?} {:?} {c:?}",
            node.supervisor().state(),
            node.supervisor().fault()
        ));
    }
    (accepted, trace)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Any reordering of a cycle's frames that keeps each sender's frames in its own send order
    /// (one sender's frames cannot overtake each other on CAN) accepts the same frames and reaches
    /// the same state; a reordering that does not is judged by the frames it accepted.
    #[test]
    fn state_depends_only_on_the_accepted_events(
        stopped in any::<bool>(),
        events in proptest::collection::vec(event(), 0..7),
        order in Just((0usize..12).collect::<Vec<_>>()).prop_shuffle(),
    ) {
        let (base, n) = if stopped { stopped_node() } else { (node_after(300), 300) };
        let frames = frames_of(n, &events);
        let keys: Vec<usize> = order.into_iter().filter(|&i| i < frames.len()).collect();
        let shuffled: Vec<Frame> = keys.iter().map(|&i| frames[i]).collect();
        // The same permutation, with each ID's frames put back in their original order.
        let mut by_sender = shuffled.clone();
        let mut slots: Vec<usize> = Vec::new();
        for id in [
            JOINT_ENCODER_ID,
            INSOLE_ID,
            DRIVE_FEEDBACK_ID,
            ESTOP_ID,
            TORQUE_LIMIT_REQUEST_ID,
            RE_ENABLE_REQUEST_ID,
        ] {
            slots.clear();
            slots.extend(by_sender.iter().enumerate().filter(|(_, f)| f.0 == id).map(|(i, _)| i));
            let mut own: Vec<Frame> = frames.iter().filter(|f| f.0 == id).copied().collect();
            own.reverse();
            for &s in &slots {
                if let Some(f) = own.pop() {
                    by_sender[s] = f;
                }
            }
        }
        // Every accepted event acts: a drive FAULT or an e-stop among the accepted frames stops
        // the node in this cycle (the e-stop's code first), a flagged sensor is invalid.
        let (acc_a, a) = outcome(base.clone(), n, &frames);
        let mut probe = base.clone();
        let (v, _) = run(&mut probe, n, &frames);
        let accepted = |id: u16, f: &dyn Fn(&Data) -> bool| {
            frames.iter().zip(&v).any(|(fr, v)| *v == Verdict::Accepted && fr.0 == id && f(&fr.1))
        };
        let drive_fault = accepted(DRIVE_FEEDBACK_ID, &|d| {
            DriveFeedback::decode(u32::from(DRIVE_FEEDBACK_ID), FRAME_LEN as u8, d)
                .map(|f| f.state == DriveState::Fault)
                .unwrap_or(false)
        });
        let estop_seen = accepted(ESTOP_ID, &|_| true);
        if drive_fault || estop_seen {
            prop_assert_eq!(probe.supervisor().state(), EstimatorState::SafeStop);
            prop_assert!(!probe.supervisor().self_check_running());
        }
        if !stopped && estop_seen {
            prop_assert_eq!(probe.supervisor().fault(), FaultCode::Estop);
        } else if !stopped && drive_fault {
            prop_assert_eq!(probe.supervisor().fault(), FaultCode::DriveFault);
        }
        let (acc_b, b) = outcome(base.clone(), n, &by_sender);
        prop_assert_eq!(&acc_a, &acc_b);
        prop_assert_eq!(&a, &b);
        let (acc_c, c) = outcome(base, n, &shuffled);
        if acc_c == acc_a {
            prop_assert_eq!(&a, &c);
        }
    }
}

/// `innovation_cycles` (3) consecutive updated cycles with the innovation above the gate are a
/// divergence: after 2 the node still assists, the 3rd stops it.
#[test]
fn divergence_after_innovation_cycles_consecutive_cycles_not_before() {
    let mut cfg = NodeConfig::default();
    let need = u64::from(cfg.supervisor.innovation_cycles);
    // Only the innovation gate: the disturbance gates (which an angle step also trips) are off.
    cfg.supervisor.max_disturbance_nm = 1e12;
    cfg.supervisor.max_disturbance_rate_nm_s = 1e12;
    // 0.0125 rad: inside the angle-change check (15 rad/s * 1 ms + 1 mrad), above the 10 mrad
    // gate.
    let offset = 0.0125;
    let mut node = Node::new(cfg).unwrap();
    for n in 0..300 {
        run(&mut node, n, &genuine(n));
    }
    assert_eq!(node.supervisor().state(), EstimatorState::Assist);
    for k in 0..need {
        let n = 300 + k;
        let mut frames = genuine(n);
        frames[0].1 = JointEncoder {
            sync_counter: Some(counter(n)),
            ankle_fault: false,
            knee_fault: false,
            ankle_angle_rad: ANKLE + offset,
            knee_flexion_rad: KNEE,
        }
        .encode(counter(n))
        .unwrap()
        .data;
        let (v, _) = run(&mut node, n, &frames);
        assert!(
            v.iter().all(|v| *v == Verdict::Accepted),
            "cycle {n}: {v:?}"
        );
        let want = if k + 1 < need {
            EstimatorState::Assist
        } else {
            EstimatorState::SafeStop
        };
        assert_eq!(node.supervisor().state(), want, "{} cycles off", k + 1);
    }
    assert_eq!(node.supervisor().fault(), FaultCode::Divergence);
}
