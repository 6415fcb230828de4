//! Tests of the wire contract (`orthosis_estimator::wire`): the soundness of the layouts
//! generated from the DBC, the CRC check value, pinned frame vectors, the E2E receiver, decoder
//! errors, the sample encoder, and property tests of the codec (round trips within half an LSB;
//! arbitrary bytes never panic).
//!
//! The pinned vectors were produced independently of this crate: cantools encoding the DBC plus a
//! bitwise pure-Python CRC-8/SAE-J1850 (`tests/test_wire.py` holds the same bytes and checks them
//! against cantools again). To regenerate one, encode the physical values with
//! `cantools.database.load_file(dbc).get_message_by_name(NAME).encode({..., "CRC": 0,
//! "AliveCounter": c})` and put the CRC over `[id & 0xFF, id >> 8] + data[1:]` into byte 0.

use orthosis_estimator::wire::{
    self, crc8_sae_j1850, decode_any, e2e_crc, protect, AliveCounter, CommandMode, DecodeError,
    DriveFeedback, DriveState, E2eError, E2eState, E2eStatus, EStop, EStopSource, EncodeError,
    EstimatorState, EstimatorStatus, FaultCode, Frame, FrameSpec, Insole, JointEncoder,
    KneeTorqueCommand, ReEnableRequest, SampleFrames, SignalSpec, TorqueLimitRequest, TorqueSource,
    WireFrame, FRAMES, FRAME_LEN,
};
use proptest::prelude::*;

fn counter(raw: u8) -> AliveCounter {
    AliveCounter::new(raw).unwrap()
}

// ---------------------------------------------------------------------------------------------
// The generated descriptions (generated from the DBC by tools/gen_wire.py; tests/test_wire.py
// compares them with cantools' reading of the DBC)
// ---------------------------------------------------------------------------------------------

#[test]
fn layouts_are_sound() {
    for spec in FRAMES {
        let [crc, alive, ..] = spec.signals else {
            panic!("{}: too few signals", spec.name)
        };
        assert_eq!(*crc, wire::CRC_SIGNAL, "{}: byte 0 is the CRC", spec.name);
        assert_eq!(*alive, wire::ALIVE_COUNTER_SIGNAL, "{}: counter", spec.name);
        assert!(spec.payload().len() <= wire::MAX_PAYLOAD_SIGNALS);
        let mut used = 0u64;
        for s in spec.signals {
            assert!(
                u32::from(s.start_bit) + u32::from(s.bit_len) <= 64,
                "{}",
                s.name
            );
            let bits = s.raw_to_bits(-1);
            assert_eq!(bits.count_ones(), u32::from(s.bit_len), "{}", s.name);
            assert_eq!(used & bits, 0, "{}.{} overlaps", spec.name, s.name);
            used |= bits;
            assert!(s.min <= s.max && s.raw_min <= s.raw_max, "{}", s.name);
            // The raw limits are the DBC limits on the raw grid, and fit the bits.
            let lsb = s.factor.abs();
            assert!(
                (s.physical(s.raw_min) - s.min).abs() < 1e-6 * lsb,
                "{}",
                s.name
            );
            assert!(
                (s.physical(s.raw_max) - s.max).abs() < 1e-6 * lsb,
                "{}",
                s.name
            );
            let (lo, hi) = if s.signed {
                (-(1i64 << (s.bit_len - 1)), (1i64 << (s.bit_len - 1)) - 1)
            } else {
                (0, (1i64 << s.bit_len) - 1)
            };
            assert!(lo <= s.raw_min && s.raw_max <= hi, "{}: range fits", s.name);
        }
        assert_eq!(spec.dlc, wire::DLC, "{}", spec.name);
        assert!(spec.id <= 0x7FF, "{}: 11-bit ID", spec.name);
    }
    // In ID (priority) order, each found by its ID and its name.
    assert!(FRAMES.windows(2).all(|w| w[0].id < w[1].id));
    for spec in FRAMES {
        assert_eq!(wire::frame_spec(u32::from(spec.id)), Some(spec));
        assert_eq!(wire::frame_spec_by_name(spec.name), Some(spec));
    }
    assert_eq!(wire::frame_spec(0x7FF), None);
    assert_eq!(wire::frame_spec_by_name("Nope"), None);
}

#[test]
fn enums_match_their_tables() {
    fn check<T: Copy + PartialEq + std::fmt::Debug>(
        choices: &[(i64, &str)],
        from_raw: fn(u8) -> Option<T>,
        raw: fn(T) -> u8,
        label: fn(T) -> &'static str,
    ) {
        for (r, l) in choices {
            let v = from_raw(u8::try_from(*r).unwrap()).unwrap();
            assert_eq!(i64::from(raw(v)), *r);
            assert_eq!(label(v), *l);
        }
        let known: Vec<i64> = choices.iter().map(|(r, _)| *r).collect();
        for r in 0..=255u8 {
            assert_eq!(
                from_raw(r).is_some(),
                known.contains(&i64::from(r)),
                "raw {r}"
            );
        }
    }
    check(
        CommandMode::CHOICES,
        CommandMode::from_raw,
        CommandMode::raw,
        CommandMode::label,
    );
    check(
        FaultCode::CHOICES,
        FaultCode::from_raw,
        FaultCode::raw,
        FaultCode::label,
    );
    check(
        TorqueSource::CHOICES,
        TorqueSource::from_raw,
        TorqueSource::raw,
        TorqueSource::label,
    );
    check(
        DriveState::CHOICES,
        DriveState::from_raw,
        DriveState::raw,
        DriveState::label,
    );
    check(
        EstimatorState::CHOICES,
        EstimatorState::from_raw,
        EstimatorState::raw,
        EstimatorState::label,
    );
    check(
        EStopSource::CHOICES,
        EStopSource::from_raw,
        EStopSource::raw,
        EStopSource::label,
    );
}

// ---------------------------------------------------------------------------------------------
// CRC
// ---------------------------------------------------------------------------------------------

#[test]
fn crc_check_value() {
    assert_eq!(crc8_sae_j1850(b"123456789"), 0x4B);
    assert_eq!(wire::CRC8_CHECK, 0x4B);
    // Catalogue parameters: the CRC of nothing is init ^ xorout.
    assert_eq!(crc8_sae_j1850(&[]), 0x00);
}

/// Bitwise reference, written from the definition (MSB first, no reflection).
fn crc_bitwise(data: &[u8]) -> u8 {
    let mut reg = 0xFFu8;
    for &b in data {
        reg ^= b;
        for _ in 0..8 {
            reg = if reg & 0x80 != 0 {
                (reg << 1) ^ 0x1D
            } else {
                reg << 1
            };
        }
    }
    reg ^ 0xFF
}

#[test]
fn e2e_crc_covers_the_data_id_then_bytes_1_to_7() {
    let frame = [0xAA, 0x13, 0x00, 0xFF, 0x5A, 0xA5, 0x01, 0x80];
    for id in [0x000u16, 0x020, 0x110, 0x7FF, 0x1234] {
        let mut covered = vec![(id & 0xFF) as u8, (id >> 8) as u8];
        covered.extend_from_slice(&frame[1..]);
        assert_eq!(e2e_crc(id, &frame), crc_bitwise(&covered), "id 0x{id:X}");
    }
}

#[test]
fn every_single_and_double_bit_error_is_detected() {
    let cmd = KneeTorqueCommand {
        mode: CommandMode::Assist,
        setpoint_nm: 42.37,
        torque_limit_nm: 120.0,
        fault: FaultCode::None,
        source: TorqueSource::Obs,
    };
    let good = cmd.encode(counter(5)).unwrap().data;
    let word = u64::from_le_bytes(good);
    for i in 0..64 {
        for j in i..64 {
            let flipped = (word ^ (1u64 << i) ^ (1u64 << j)).to_le_bytes();
            if flipped == good {
                continue;
            }
            let mut rx = E2eState::default();
            assert!(
                matches!(rx.check(0x020, &flipped), Err(E2eError::Crc { .. })),
                "bits {i},{j} undetected"
            );
        }
    }
}

#[test]
fn three_bit_errors_escape_at_about_the_rate_of_a_random_8_bit_check() {
    let good = encoder_frame(7);
    let word = u64::from_le_bytes(good);
    let (mut total, mut undetected) = (0u32, 0u32);
    for i in 0..64 {
        for j in (i + 1)..64 {
            for k in (j + 1)..64 {
                let bad = (word ^ (1u64 << i) ^ (1u64 << j) ^ (1u64 << k)).to_le_bytes();
                total += 1;
                if E2eState::default().check(0x100, &bad).is_ok() {
                    undetected += 1;
                }
            }
        }
    }
    assert_eq!(total, 41_664);
    // An ideal 8-bit check lets 1/256 (0.39 %) through; the polynomial is close to that.
    let rate = f64::from(undetected) / f64::from(total);
    assert!(
        undetected > 0 && rate < 0.006,
        "{undetected} of {total} undetected"
    );
}

// ---------------------------------------------------------------------------------------------
// Pinned vectors
// ---------------------------------------------------------------------------------------------

fn assert_close(a: f64, b: f64, spec: &SignalSpec) {
    assert!(
        (a - b).abs() <= spec.factor / 2.0 + 1e-9 * spec.factor,
        "{}: {a} vs {b} (LSB {})",
        spec.name,
        spec.factor
    );
}

/// Encodes `frame` with counter `ctr`, checks the bytes against the pinned ones, and decodes them
/// back to every payload value within half an LSB (integers exactly).
fn pinned(frame: Frame, ctr: u8, bytes: [u8; 8]) {
    let spec = frame.spec();
    let enc = frame.encode(counter(ctr)).unwrap();
    assert_eq!(enc.data, bytes, "{} encodes to the pinned bytes", spec.name);
    assert!(!enc.is_saturated());
    let mut rx = E2eState::default();
    assert_eq!(rx.check(spec.id, &bytes).unwrap().counter.get(), ctr);
    let back = decode_any(u32::from(spec.id), &bytes).unwrap();
    let (sent, got) = (frame.values(), back.values());
    assert_eq!(sent.as_slice().len(), spec.payload().len());
    for ((s, a), b) in spec
        .payload()
        .iter()
        .zip(sent.as_slice())
        .zip(got.as_slice())
    {
        assert_close(*a, *b, s);
    }
}

#[test]
fn pinned_vectors() {
    use Frame as F;
    let sync = AliveCounter::new(3);
    let cases = [
        (
            F::EStop(EStop {
                source: EStopSource::Test,
            }),
            0,
            [0xB4, 0x30, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00],
        ),
        (
            F::KneeTorqueCommand(KneeTorqueCommand {
                mode: CommandMode::Assist,
                setpoint_nm: 42.37,
                torque_limit_nm: 120.0,
                fault: FaultCode::None,
                source: TorqueSource::Obs,
            }),
            5,
            [0x22, 0x15, 0x8D, 0x10, 0xE0, 0x2E, 0x00, 0x02],
        ),
        (
            F::KneeTorqueCommand(KneeTorqueCommand {
                mode: CommandMode::ZeroTorque,
                setpoint_nm: -7.5,
                torque_limit_nm: 35.25,
                fault: FaultCode::InsoleTimeout,
                source: TorqueSource::None,
            }),
            13,
            [0x9B, 0x3D, 0x12, 0xFD, 0xC5, 0x0D, 0x02, 0x03],
        ),
        (
            F::TorqueLimitRequest(TorqueLimitRequest {
                torque_limit_nm: 80.5,
            }),
            14,
            [0x2D, 0x0E, 0x72, 0x1F, 0x00, 0x00, 0x00, 0x00],
        ),
        // Bytes 2..5 spell the key "RENA".
        (
            F::ReEnableRequest(ReEnableRequest { request_id: 7 }),
            3,
            [0x1C, 0x03, b'R', b'E', b'N', b'A', 0x07, 0x00],
        ),
        (
            F::DriveFeedback(DriveFeedback {
                state: DriveState::Enabled,
                motor_torque_nm: -12.34,
                last_command_counter: Some(counter(4)),
            }),
            9,
            [0x05, 0x19, 0x2E, 0xFB, 0x04, 0x00, 0x00, 0x00],
        ),
        (
            F::JointEncoder(JointEncoder {
                sync_counter: sync,
                ankle_fault: false,
                knee_fault: false,
                ankle_angle_rad: 1.7453292,
                knee_flexion_rad: 1.6580628,
            }),
            1,
            [0x64, 0xC1, 0xEC, 0x50, 0x0A, 0xAB, 0xA5, 0xA4],
        ),
        (
            F::JointEncoder(JointEncoder {
                sync_counter: sync,
                ankle_fault: true,
                knee_fault: true,
                ankle_angle_rad: 1.5707964,
                knee_flexion_rad: -0.0123456,
            }),
            10,
            [0x0E, 0xFA, 0x3C, 0xAF, 0xEF, 0x80, 0x34, 0x25],
        ),
        // Every force lies on its signal's grid (0.25 N, 0.5 N for the toe shear).
        (
            F::Insole(Insole {
                sync_counter: sync,
                fault: false,
                toe_normal_n: -905.5,
                heel_normal_n: 1467.25,
                toe_shear_n: 111.5,
                heel_shear_n: -177.0,
            }),
            11,
            [0x25, 0x6B, 0x54, 0x4C, 0x83, 0xFE, 0x86, 0xA7],
        ),
        (
            F::Insole(Insole {
                sync_counter: sync,
                fault: true,
                toe_normal_n: 24.5,
                heel_normal_n: 79.5,
                toe_shear_n: -2.5,
                heel_shear_n: -9.5,
            }),
            6,
            [0xC3, 0x76, 0x64, 0xA9, 0x17, 0xD9, 0x5F, 0xFB],
        ),
        (
            F::EstimatorStatus(EstimatorStatus {
                state: EstimatorState::Assist,
                fault: FaultCode::None,
                protocol_version: wire::PROTOCOL_VERSION,
                rejected_frames: 513,
                deadline_misses: 2,
                re_enable_ack: 7,
            }),
            12,
            [0x2E, 0x3C, 0x00, 0x02, 0x01, 0x02, 0x02, 0x07],
        ),
    ];
    for (frame, ctr, bytes) in cases {
        pinned(frame, ctr, bytes);
    }
    // On the grid the decode is exact.
    let exact = Insole {
        sync_counter: sync,
        fault: false,
        toe_normal_n: -905.5,
        heel_normal_n: 1467.25,
        toe_shear_n: 111.5,
        heel_shear_n: -177.0,
    };
    let bytes = exact.encode(counter(11)).unwrap().data;
    assert_eq!(Insole::decode(0x110, 8, &bytes).unwrap(), exact);
}

// ---------------------------------------------------------------------------------------------
// E2E receiver
// ---------------------------------------------------------------------------------------------

fn encoder_frame(ctr: u8) -> [u8; 8] {
    JointEncoder {
        sync_counter: AliveCounter::new(3),
        ankle_fault: false,
        knee_fault: false,
        ankle_angle_rad: 1.6,
        knee_flexion_rad: 0.8,
    }
    .encode(counter(ctr))
    .unwrap()
    .data
}

#[test]
fn e2e_accepts_a_clean_stream_across_the_wrap() {
    let mut rx = E2eState::default();
    let first = rx.check(0x100, &encoder_frame(12)).unwrap();
    assert_eq!(first.status, E2eStatus::Initial);
    for c in [13, 14, 0, 1, 2] {
        let ok = rx.check(0x100, &encoder_frame(c)).unwrap();
        assert_eq!(
            (ok.counter.get(), ok.lost, ok.status),
            (c, 0, E2eStatus::Ok)
        );
    }
    assert_eq!(rx.stats().accepted, 6);
    assert_eq!(rx.stats().rejected(), 0);
}

#[test]
fn e2e_detects_repetition_loss_and_wrong_sequence() {
    let mut rx = E2eState::default();
    rx.check(0x100, &encoder_frame(3)).unwrap();
    assert_eq!(
        rx.check(0x100, &encoder_frame(3)),
        Err(E2eError::Repeated { counter: 3 })
    );
    // 4 and 5 lost: the jump 3 -> 6 reports two lost frames.
    let ok = rx.check(0x100, &encoder_frame(6)).unwrap();
    assert_eq!((ok.lost, ok.status), (2, E2eStatus::OkSomeLost));
    // Largest tolerated jump: max_delta = 7 (six lost), across the wrap 6 -> 13.
    let ok = rx.check(0x100, &encoder_frame(13)).unwrap();
    assert_eq!(ok.lost, 6);
    // A late (reordered) frame is a wrong sequence and does not disturb the stream.
    assert_eq!(
        rx.check(0x100, &encoder_frame(12)),
        Err(E2eError::WrongSequence { delta: 14 })
    );
    assert_eq!(
        rx.check(0x100, &encoder_frame(14)).unwrap().status,
        E2eStatus::Ok
    );
    assert_eq!(rx.last_counter(), Some(counter(14)));
    let s = *rx.stats();
    assert_eq!(
        (s.repeated, s.wrong_sequence, s.lost, s.accepted),
        (1, 1, 8, 4)
    );
}

#[test]
fn e2e_resynchronises_on_a_sender_that_jumped() {
    let mut rx = E2eState::default();
    rx.check(0x100, &encoder_frame(0)).unwrap();
    // The sender restarts at 9: delta 9 > 7 is rejected, the next consecutive frame resyncs.
    assert_eq!(
        rx.check(0x100, &encoder_frame(9)),
        Err(E2eError::WrongSequence { delta: 9 })
    );
    assert_eq!(
        rx.check(0x100, &encoder_frame(10)).unwrap().status,
        E2eStatus::Resync
    );
    assert_eq!(
        rx.check(0x100, &encoder_frame(11)).unwrap().status,
        E2eStatus::Ok
    );
    // After a reset (the supervisor's timeout) any counter is initial.
    rx.reset();
    assert_eq!(
        rx.check(0x100, &encoder_frame(2)).unwrap().status,
        E2eStatus::Initial
    );
}

#[test]
fn e2e_detects_masquerade_corruption_length_and_the_invalid_counter() {
    let mut rx = E2eState::default();
    let good = encoder_frame(4);
    // The encoder's frame presented as the insole's (wrong data ID).
    assert!(matches!(rx.check(0x110, &good), Err(E2eError::Crc { .. })));
    let mut corrupt = good;
    corrupt[5] ^= 0x10;
    assert!(matches!(
        rx.check(0x100, &corrupt),
        Err(E2eError::Crc { .. })
    ));
    assert_eq!(
        rx.check(0x100, &good[..7]),
        Err(E2eError::Length { len: 7 })
    );
    let mut long = good.to_vec();
    long.push(0);
    assert_eq!(rx.check(0x100, &long), Err(E2eError::Length { len: 9 }));
    // Counter 15 with a correct CRC.
    let mut bad = good;
    bad[1] |= 0x0F;
    let crc = e2e_crc(0x100, &bad);
    bad[0] = crc;
    assert_eq!(rx.check(0x100, &bad), Err(E2eError::InvalidCounter));
    // None of the rejected frames started the sequence.
    assert_eq!(rx.last_counter(), None);
    assert_eq!(rx.stats().rejected(), 5);
    assert_eq!(rx.check(0x100, &good).unwrap().status, E2eStatus::Initial);
}

#[test]
fn the_nth_counter_is_n_steps_from_zero() {
    let mut c = AliveCounter::ZERO;
    for n in 0..100u64 {
        assert_eq!(AliveCounter::nth(n), c, "frame {n}");
        c = c.next();
    }
    assert_eq!(AliveCounter::nth(u64::MAX).get(), (u64::MAX % 15) as u8);
}

#[test]
fn e2e_names() {
    let kinds = [
        (E2eError::Length { len: 3 }, "LENGTH"),
        (
            E2eError::Crc {
                computed: 1,
                received: 2,
            },
            "CRC",
        ),
        (E2eError::InvalidCounter, "INVALID_COUNTER"),
        (E2eError::Repeated { counter: 4 }, "REPEATED"),
        (E2eError::WrongSequence { delta: 9 }, "WRONG_SEQUENCE"),
    ];
    for (e, kind) in kinds {
        assert_eq!(e.kind(), kind);
    }
    let labels = [
        (E2eStatus::Initial, "INITIAL"),
        (E2eStatus::Ok, "OK"),
        (E2eStatus::OkSomeLost, "OK_SOME_LOST"),
        (E2eStatus::Resync, "RESYNC"),
    ];
    for (s, label) in labels {
        assert_eq!(s.label(), label);
    }
}

#[test]
fn protect_keeps_the_high_nibble() {
    let mut frame = [0u8, 0xA0, 1, 2, 3, 4, 5, 6];
    protect(0x200, counter(9), &mut frame);
    assert_eq!(frame[1], 0xA9);
    assert_eq!(frame[0], e2e_crc(0x200, &frame));
    assert!(E2eState::new(0).is_none() && E2eState::new(15).is_none());
    assert_eq!(E2eState::new(14).unwrap().max_delta(), 14);
    assert!(AliveCounter::new(15).is_none());
    assert_eq!(counter(14).next(), counter(0));
    assert_eq!(counter(1).delta_from(counter(14)), 2);
}

// ---------------------------------------------------------------------------------------------
// Encoder and decoder errors
// ---------------------------------------------------------------------------------------------

#[test]
fn encode_clamps_and_reports_and_rejects_non_finite() {
    let enc = JointEncoder {
        sync_counter: AliveCounter::new(3),
        ankle_fault: false,
        knee_fault: false,
        ankle_angle_rad: 3.0,
        knee_flexion_rad: -1.0,
    }
    .encode(counter(0))
    .unwrap();
    assert_eq!(enc.saturated, 2);
    assert_eq!(enc.first_saturated, Some("AnkleAngle"));
    let d = JointEncoder::decode(0x100, 8, &enc.data).unwrap();
    assert_eq!(
        d.ankle_angle_rad,
        JointEncoder::ANKLE_ANGLE.physical(6_000_000)
    );
    assert!((d.ankle_angle_rad - 2.4).abs() < 1e-12);
    assert!((d.knee_flexion_rad + 0.35).abs() < 1e-12);

    let cmd = KneeTorqueCommand {
        mode: CommandMode::Assist,
        setpoint_nm: 1e9,
        torque_limit_nm: -5.0,
        fault: FaultCode::None,
        source: TorqueSource::Obs,
    };
    let enc = cmd.encode(counter(1)).unwrap();
    assert_eq!(enc.saturated, 2);
    let d = KneeTorqueCommand::decode(0x20, 8, &enc.data).unwrap();
    assert_eq!((d.setpoint_nm, d.torque_limit_nm), (300.0, 0.0));

    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let cmd = KneeTorqueCommand {
            setpoint_nm: bad,
            ..cmd
        };
        assert_eq!(
            cmd.encode(counter(1)),
            Err(EncodeError::NonFinite {
                signal: "KneeTorqueSetpoint"
            })
        );
        let ins = Insole {
            sync_counter: AliveCounter::new(3),
            fault: false,
            toe_normal_n: 0.0,
            heel_normal_n: 0.0,
            toe_shear_n: 0.0,
            heel_shear_n: bad,
        };
        assert_eq!(
            ins.encode(counter(1)),
            Err(EncodeError::NonFinite {
                signal: "HeelShearForce"
            })
        );
    }
}

#[test]
fn decode_rejects_bad_frames() {
    let good = encoder_frame(0);
    assert_eq!(
        JointEncoder::decode(0x110, 8, &good),
        Err(DecodeError::WrongId {
            expected: 0x100,
            received: 0x110
        })
    );
    assert_eq!(
        JointEncoder::decode(0x100, 7, &good),
        Err(DecodeError::Dlc { dlc: 7 })
    );
    assert_eq!(
        JointEncoder::decode(0x100, 8, &good[..6]),
        Err(DecodeError::Length { len: 6 })
    );
    assert_eq!(
        decode_any(0x7FF, &good),
        Err(DecodeError::UnknownId { id: 0x7FF })
    );
    assert_eq!(
        decode_any(0x1000_0100, &good),
        Err(DecodeError::UnknownId { id: 0x1000_0100 })
    );
    assert_eq!(
        decode_any(0x100, &good[..3]),
        Err(DecodeError::Dlc { dlc: 3 })
    );

    // Raw ankle angle 0 (0 rad) lies outside the DBC range [0.75, 2.4] rad.
    let mut low = good;
    low[2..5].copy_from_slice(&[0, 0, 0]);
    assert_eq!(
        decode_any(0x100, &low),
        Err(DecodeError::OutOfRange {
            signal: "AnkleAngle",
            raw: 0
        })
    );
    // Counter 15.
    let mut c15 = good;
    c15[1] |= 0x0F;
    assert!(matches!(
        decode_any(0x100, &c15),
        Err(DecodeError::OutOfRange {
            signal: "AliveCounter",
            ..
        })
    ));
    // Mode 7 is not in the table.
    let mut cmd = KneeTorqueCommand {
        mode: CommandMode::Assist,
        setpoint_nm: 0.0,
        torque_limit_nm: 10.0,
        fault: FaultCode::None,
        source: TorqueSource::Obs,
    }
    .encode(counter(0))
    .unwrap()
    .data;
    cmd[1] = (cmd[1] & 0x0F) | 0x70;
    assert_eq!(
        decode_any(0x020, &cmd),
        Err(DecodeError::InvalidValue {
            signal: "Mode",
            raw: 7
        })
    );
    // A re-enable without the key.
    let mut re = ReEnableRequest { request_id: 1 }
        .encode(counter(0))
        .unwrap()
        .data;
    re[2] ^= 1;
    assert!(matches!(
        decode_any(0x040, &re),
        Err(DecodeError::OutOfRange {
            signal: "ReEnableKey",
            ..
        })
    ));
    // Toe normal force raw 8191 (747.75 N) is above the DBC maximum 700 N.
    let mut ins = Insole {
        sync_counter: AliveCounter::new(3),
        fault: false,
        toe_normal_n: 0.0,
        heel_normal_n: 0.0,
        toe_shear_n: 0.0,
        heel_shear_n: 0.0,
    }
    .encode(counter(0))
    .unwrap()
    .data;
    let word = u64::from_le_bytes(ins) | (0x1FFF << 16);
    ins = word.to_le_bytes();
    assert_eq!(
        decode_any(0x110, &ins),
        Err(DecodeError::OutOfRange {
            signal: "ToeNormalForce",
            raw: 8191
        })
    );
}

#[test]
fn generic_values_round_trip_every_frame() {
    for spec in FRAMES {
        // Mid-range values of every payload signal.
        let values: Vec<f64> = spec
            .payload()
            .iter()
            .map(|s| {
                if s.choices.is_empty() && s.factor != 1.0 {
                    (s.min + s.max) / 2.0 + 0.3 * s.factor
                } else {
                    s.raw_max as f64
                }
            })
            .collect();
        let frame = Frame::from_values(u32::from(spec.id), &values).unwrap();
        assert_eq!(frame.id(), spec.id);
        let enc = frame.encode(counter(2)).unwrap();
        let back = decode_any(u32::from(spec.id), &enc.data).unwrap();
        for ((s, a), b) in spec
            .payload()
            .iter()
            .zip(&values)
            .zip(back.values().as_slice())
        {
            assert_close(*a, *b, s);
        }
        assert_eq!(
            Frame::from_values(u32::from(spec.id), &values[1..]),
            Err(EncodeError::SignalCount {
                expected: values.len(),
                received: values.len() - 1
            })
        );
    }
    assert!(matches!(
        Frame::from_values(0x020, &[9.0, 0.0, 0.0, 0.0, 0.0]),
        Err(EncodeError::InvalidValue { signal: "Mode" })
    ));
    assert!(matches!(
        Frame::from_values(0x020, &[1.5, 0.0, 0.0, 0.0, 0.0]),
        Err(EncodeError::InvalidValue { signal: "Mode" })
    ));
    assert!(matches!(
        Frame::from_values(0x040, &[1.0, 0.0]),
        Err(EncodeError::InvalidValue {
            signal: "ReEnableKey"
        })
    ));
    assert_eq!(
        Frame::from_values(0x7FF, &[]),
        Err(EncodeError::UnknownId { id: 0x7FF })
    );
}

#[test]
fn a_sample_goes_out_as_its_encoder_and_insole_frames() {
    use orthosis_estimator::grf::InsoleForces;
    use orthosis_estimator::{InputValidity, Sample};
    let mut sample = Sample {
        time_us: 7_000,
        ankle_angle_rad: 1.7453292,
        knee_flexion_rad: 1.6580628,
        insole: InsoleForces {
            toe_normal_n: -905.5,
            heel_normal_n: 1467.25,
            toe_shear_n: 111.5,
            heel_shear_n: -177.0,
        },
        valid: InputValidity {
            ankle: true,
            knee: true,
            insole: true,
        },
    };
    // The pinned vectors above (the counters differ: both frames carry the one given).
    let [enc, ins] = SampleFrames::new(&sample, AliveCounter::new(3))
        .encode(counter(1))
        .unwrap();
    assert_eq!(enc.data, [0x64, 0xC1, 0xEC, 0x50, 0x0A, 0xAB, 0xA5, 0xA4]);
    let ins_frame = Insole::decode(0x110, 8, &ins.data).unwrap();
    assert_eq!(
        ins_frame,
        Insole {
            fault: false,
            sync_counter: AliveCounter::new(3),
            toe_normal_n: -905.5,
            heel_normal_n: 1467.25,
            toe_shear_n: 111.5,
            heel_shear_n: -177.0,
        }
    );
    assert_eq!(ins.data[1] & 0x0F, 1);
    // Invalid inputs set their sensor's fault flag and keep the value.
    sample.valid = InputValidity {
        ankle: false,
        knee: true,
        insole: false,
    };
    let frames = SampleFrames::new(&sample, AliveCounter::new(3));
    assert!(frames.encoder.ankle_fault && !frames.encoder.knee_fault && frames.insole.fault);
    let [enc, ins] = frames.encode(counter(14)).unwrap();
    let e = JointEncoder::decode(0x100, 8, &enc.data).unwrap();
    assert!(e.ankle_fault && !e.knee_fault);
    assert!((e.ankle_angle_rad - 1.7453292).abs() < 1e-7);
    assert!(Insole::decode(0x110, 8, &ins.data).unwrap().fault);
    // A non-finite value is an error, a value out of range is clamped and reported.
    sample.knee_flexion_rad = f64::NAN;
    assert_eq!(
        SampleFrames::new(&sample, AliveCounter::new(3)).encode(counter(0)),
        Err(EncodeError::NonFinite {
            signal: "KneeFlexion"
        })
    );
    sample.knee_flexion_rad = 9.0;
    let [enc, _] = SampleFrames::new(&sample, AliveCounter::new(3))
        .encode(counter(0))
        .unwrap();
    assert_eq!(enc.first_saturated, Some("KneeFlexion"));
}

#[test]
fn bus_load_bits() {
    assert_eq!(wire::frame_bits_nominal(8), 111);
    assert_eq!(wire::frame_bits_worst_case(8), 135);
    // Four 1 kHz frames at 1 Mbit/s: 44.4 % nominal, 54 % worst case.
    let per_ms: u32 = FRAMES.iter().filter(|f| f.cycle_time_ms == 1).count() as u32;
    assert_eq!(per_ms, 4);
    assert_eq!(per_ms * wire::frame_bits_nominal(8), 444);
    assert_eq!(per_ms * wire::frame_bits_worst_case(8), 540);
}

// ---------------------------------------------------------------------------------------------
// Property tests
// ---------------------------------------------------------------------------------------------

fn in_range(s: &'static SignalSpec) -> impl Strategy<Value = f64> {
    s.min..=s.max
}

fn alive() -> impl Strategy<Value = AliveCounter> {
    (0u8..=14).prop_map(counter)
}

fn spec_of(id: u16) -> &'static FrameSpec {
    wire::frame_spec(u32::from(id)).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn encoder_round_trip_within_half_an_lsb(
        a in in_range(&JointEncoder::ANKLE_ANGLE),
        k in in_range(&JointEncoder::KNEE_FLEXION),
        af in any::<bool>(), kf in any::<bool>(), c in alive(),
    ) {
        let f = JointEncoder { ankle_fault: af, knee_fault: kf, sync_counter: Some(c), ankle_angle_rad: a, knee_flexion_rad: k };
        let enc = f.encode(c).unwrap();
        prop_assert!(!enc.is_saturated());
        let mut rx = E2eState::default();
        prop_assert_eq!(rx.check(0x100, &enc.data).unwrap().counter, c);
        let d = JointEncoder::decode(0x100, 8, &enc.data).unwrap();
        let lsb = JointEncoder::ANKLE_ANGLE.factor;
        prop_assert!((d.ankle_angle_rad - a).abs() <= lsb / 2.0 + 1e-12);
        prop_assert!((d.knee_flexion_rad - k).abs() <= lsb / 2.0 + 1e-12);
        prop_assert_eq!((d.ankle_fault, d.knee_fault), (af, kf));
    }

    #[test]
    fn insole_round_trip_within_half_an_lsb(
        tn in in_range(&Insole::TOE_NORMAL), hn in in_range(&Insole::HEEL_NORMAL),
        ts in in_range(&Insole::TOE_SHEAR), hs in in_range(&Insole::HEEL_SHEAR),
        fault in any::<bool>(), c in alive(),
    ) {
        let f = Insole { fault, sync_counter: Some(c), toe_normal_n: tn, heel_normal_n: hn, toe_shear_n: ts, heel_shear_n: hs };
        let enc = f.encode(c).unwrap();
        prop_assert!(!enc.is_saturated());
        let d = Insole::decode(0x110, 8, &enc.data).unwrap();
        for (x, y, lsb) in [
            (d.toe_normal_n, tn, Insole::TOE_NORMAL.factor),
            (d.heel_normal_n, hn, Insole::HEEL_NORMAL.factor),
            (d.toe_shear_n, ts, Insole::TOE_SHEAR.factor),
            (d.heel_shear_n, hs, Insole::HEEL_SHEAR.factor),
        ] {
            prop_assert!((x - y).abs() <= lsb / 2.0 + 1e-9);
        }
        prop_assert_eq!(d.sync_counter, Some(c));
        prop_assert_eq!(d.fault, fault);
    }

    #[test]
    fn torque_frames_round_trip_within_half_an_lsb(
        sp in in_range(&KneeTorqueCommand::SETPOINT), lim in in_range(&KneeTorqueCommand::LIMIT),
        mt in in_range(&DriveFeedback::TORQUE), req in in_range(&TorqueLimitRequest::LIMIT),
        mode in 0u8..=3, fault in 0u8..=13, source in 0u8..=3, ds in 0u8..=3, last in 0u8..=15,
        c in alive(),
    ) {
        let cmd = KneeTorqueCommand {
            mode: CommandMode::from_raw(mode).unwrap(), setpoint_nm: sp, torque_limit_nm: lim,
            fault: FaultCode::from_raw(fault).unwrap(), source: TorqueSource::from_raw(source).unwrap(),
        };
        let d = KneeTorqueCommand::decode(0x20, 8, &cmd.encode(c).unwrap().data).unwrap();
        prop_assert!((d.setpoint_nm - sp).abs() <= 0.005 + 1e-9);
        prop_assert!((d.torque_limit_nm - lim).abs() <= 0.005 + 1e-9);
        prop_assert_eq!((d.mode, d.fault, d.source), (cmd.mode, cmd.fault, cmd.source));

        let fb = DriveFeedback {
            state: DriveState::from_raw(ds).unwrap(), motor_torque_nm: mt,
            last_command_counter: AliveCounter::new(last),
        };
        let d = DriveFeedback::decode(0x80, 8, &fb.encode(c).unwrap().data).unwrap();
        prop_assert!((d.motor_torque_nm - mt).abs() <= 0.005 + 1e-9);
        prop_assert_eq!((d.state, d.last_command_counter), (fb.state, fb.last_command_counter));

        let r = TorqueLimitRequest { torque_limit_nm: req };
        let d = TorqueLimitRequest::decode(0x30, 8, &r.encode(c).unwrap().data).unwrap();
        prop_assert!((d.torque_limit_nm - req).abs() <= 0.005 + 1e-9);
    }

    #[test]
    fn integer_frames_round_trip_exactly(
        state in 0u8..=5, fault in 0u8..=13, version in any::<u8>(), rejected in any::<u16>(),
        misses in any::<u8>(), ack in any::<u8>(), source in 0u8..=3, rid in any::<u8>(),
        c in alive(),
    ) {
        let st = EstimatorStatus {
            state: EstimatorState::from_raw(state).unwrap(), fault: FaultCode::from_raw(fault).unwrap(),
            protocol_version: version, rejected_frames: rejected, deadline_misses: misses, re_enable_ack: ack,
        };
        prop_assert_eq!(EstimatorStatus::decode(0x200, 8, &st.encode(c).unwrap().data).unwrap(), st);
        let e = EStop { source: EStopSource::from_raw(source).unwrap() };
        prop_assert_eq!(EStop::decode(0x10, 8, &e.encode(c).unwrap().data).unwrap(), e);
        let r = ReEnableRequest { request_id: rid };
        prop_assert_eq!(ReEnableRequest::decode(0x40, 8, &r.encode(c).unwrap().data).unwrap(), r);
    }

    #[test]
    fn out_of_range_values_saturate_to_the_range(
        v in prop::num::f64::ANY, c in alive(),
    ) {
        let f = KneeTorqueCommand {
            mode: CommandMode::Assist, setpoint_nm: v, torque_limit_nm: v,
            fault: FaultCode::None, source: TorqueSource::Obs,
        };
        match f.encode(c) {
            Ok(enc) => {
                let d = KneeTorqueCommand::decode(0x20, 8, &enc.data).unwrap();
                prop_assert!((-300.0..=300.0).contains(&d.setpoint_nm));
                prop_assert!((0.0..=300.0).contains(&d.torque_limit_nm));
                prop_assert_eq!(enc.is_saturated(), !(0.0..=300.0).contains(&v));
            }
            Err(e) => {
                prop_assert!(!v.is_finite());
                prop_assert_eq!(e, EncodeError::NonFinite { signal: "KneeTorqueSetpoint" });
            }
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic(
        id in prop_oneof![0u32..0x800, Just(0x10u32), Just(0x20), Just(0x30), Just(0x40),
                          Just(0x80), Just(0x100), Just(0x110), Just(0x200), any::<u32>()],
        data in prop::collection::vec(any::<u8>(), 0..=16),
    ) {
        let mut rx = E2eState::default();
        let e2e = rx.check(id as u16, &data);
        if let Ok(frame) = decode_any(id, &data) {
            // A frame that decodes re-encodes to a frame that decodes to the same values.
            let ctr = AliveCounter::new(data[1] & 0x0F).unwrap();
            let enc = frame.encode(ctr).unwrap();
            prop_assert!(!enc.is_saturated());
            let again = decode_any(id, &enc.data).unwrap();
            prop_assert_eq!(again, frame);
            prop_assert_eq!(spec_of(frame.id()).id as u32, id);
            // Its header is canonical: the E2E check agrees with a fresh receiver.
            let mut rx2 = E2eState::default();
            prop_assert!(rx2.check(frame.id(), &enc.data).is_ok());
        }
        if e2e.is_ok() {
            prop_assert_eq!(data.len(), FRAME_LEN);
        }
    }

    #[test]
    fn corrupted_frames_are_never_accepted(
        sp in in_range(&KneeTorqueCommand::SETPOINT), c in alive(),
        flips in prop::collection::vec((0usize..8, 0u8..8), 1..=2),
    ) {
        let cmd = KneeTorqueCommand {
            mode: CommandMode::Assist, setpoint_nm: sp, torque_limit_nm: 100.0,
            fault: FaultCode::None, source: TorqueSource::Obs,
        };
        let good = cmd.encode(c).unwrap().data;
        let mut bad = good;
        for (byte, bit) in &flips {
            bad[*byte] ^= 1 << bit;
        }
        prop_assume!(bad != good);
        let mut rx = E2eState::default();
        // One or two flipped bits anywhere in the frame (CRC byte included) are always caught:
        // the Hamming distance of CRC-8/SAE-J1850 at this length is 3 (see the 3-bit count).
        let result = rx.check(0x020, &bad);
        prop_assert!(matches!(result, Err(E2eError::Crc { .. })), "accepted: {:?}", result);
    }
}
