"""The CAN wire contract: the DBC, the codec against cantools, the CRC, E2E, resolution, docs.

The core's codec is compared with cantools, the CRC with an independent implementation; the E2E
receiver, the resolution on the sit-to-stand and the generated frames document are checked too.

The pinned vectors below are the same bytes as in ``crates/estimator/tests/wire.rs``; they were
produced by cantools plus the pure-Python CRC of this file (see :func:`cantools_frame`), so the
Rust test and this one check the core against an implementation that does not share its code.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from typing import Any

import cantools
import numpy as np
import pytest

from orthosis import _core, wire
from orthosis.errors import FrameError

ROOT = Path(__file__).resolve().parent.parent
DB = wire.load_database()
MESSAGES = sorted(DB.messages, key=lambda m: m.frame_id)
HEADER = ("CRC", "AliveCounter")


def crc8_reference(data: bytes) -> int:
    """Compute CRC-8/SAE-J1850 from its definition, independently of the core.

    Bitwise, MSB first, poly 0x1D, init 0xFF, xorout 0xFF, no reflection (shares nothing with the
    core's table-driven code).
    """
    reg = 0xFF
    for byte in data:
        reg ^= byte
        for _ in range(8):
            reg = ((reg << 1) ^ 0x1D) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
    return reg ^ 0xFF


def e2e_crc_reference(data_id: int, data: bytes) -> int:
    """Compute the E2E CRC of DESIGN.md section 7: data ID low, high byte, then bytes 1..7."""
    return crc8_reference(bytes([data_id & 0xFF, (data_id >> 8) & 0xFF]) + bytes(data[1:8]))


def cantools_frame(name: str, signals: dict[str, Any], counter: int) -> bytes:
    """Encode with cantools (strict ranges) and protect with the reference CRC."""
    m = DB.get_message_by_name(name)
    data = bytearray(m.encode({**signals, "CRC": 0, "AliveCounter": counter}, strict=True))
    data[0] = e2e_crc_reference(m.frame_id, bytes(data))
    return bytes(data)


def payload(m: cantools.database.can.Message) -> list[cantools.database.can.Signal]:
    return [s for s in m.signals if s.name not in HEADER]


def lsb(s: cantools.database.can.Signal) -> float:
    return float(s.scale)


def random_signals(m: cantools.database.can.Message, rng: np.random.Generator) -> dict[str, Any]:
    """Random valid physical values of every payload signal (uniform in the DBC range)."""
    out: dict[str, Any] = {}
    for s in payload(m):
        if s.choices:
            out[s.name] = int(rng.choice([int(k) for k in s.choices]))
        elif s.scale == 1 and s.offset == 0:
            out[s.name] = int(rng.integers(int(s.minimum), int(s.maximum) + 1))
        else:
            out[s.name] = float(rng.uniform(s.minimum, s.maximum))
    return out


# -------------------------------------------------------------------------------------------
# The DBC itself
# -------------------------------------------------------------------------------------------


def test_dbc_is_the_classic_can_contract() -> None:
    assert wire.dbc_path().is_file()
    assert len(wire.dbc_sha256()) == 64
    assert [m.name for m in MESSAGES] == [
        "EStop",
        "KneeTorqueCommand",
        "TorqueLimitRequest",
        "ReEnableRequest",
        "DriveFeedback",
        "JointEncoder",
        "Insole",
        "EstimatorStatus",
    ]
    for m in MESSAGES:
        assert not m.is_extended_frame and m.frame_id <= 0x7FF, m.name
        assert m.length == 8, m.name
        assert not m.is_fd, m.name
        assert m.comment, m.name
        assert [(s.name, s.start, s.length) for s in m.signals[:2]] == [
            ("CRC", 0, 8),
            ("AliveCounter", 8, 4),
        ], m.name
        for s in m.signals:
            assert s.byte_order == "little_endian", f"{m.name}.{s.name}"
            assert s.comment, f"{m.name}.{s.name}"
    # At most four frames per millisecond; the status at 100 Hz; the rest are events.
    cycles = {m.name: m.cycle_time for m in MESSAGES}
    assert [n for n, c in cycles.items() if c == 1] == [
        "KneeTorqueCommand",
        "DriveFeedback",
        "JointEncoder",
        "Insole",
    ]
    assert cycles["EstimatorStatus"] == 10
    assert all(cycles[n] is None for n in ("EStop", "TorqueLimitRequest", "ReEnableRequest"))
    # Command and e-stop outrank the sensors; the status is last.
    ids = {m.name: m.frame_id for m in MESSAGES}
    assert ids["EStop"] < ids["KneeTorqueCommand"] < min(ids["JointEncoder"], ids["Insole"])
    assert ids["EstimatorStatus"] == max(ids.values())
    assert DB.dbc is not None
    assert DB.dbc.attributes["ProtocolVersion"].value == _core.WIRE_PROTOCOL_VERSION


def test_helper_lookups_come_from_the_dbc() -> None:
    for m in MESSAGES:
        assert wire.frame_id(m.name) == m.frame_id
        assert wire.frame_name(m.frame_id) == m.name
        assert _core.wire_frame_name(m.frame_id) == m.name
    with pytest.raises(FrameError, match="no frame"):
        wire.frame_id("Nope")
    with pytest.raises(FrameError, match="0x7FF"):
        wire.frame_name(0x7FF)
    with pytest.raises(FrameError, match="unknown CAN ID"):
        _core.wire_frame_name(0x7FF)


def test_core_specs_equal_the_dbc() -> None:
    """The core's frame descriptions, generated from the DBC, equal cantools' reading of it.

    cantools parses the DBC independently of tools/gen_wire.py (which also uses cantools, but
    only to read the file: the layout, scaling and ranges the core carries are compared here).
    """
    specs = _core.wire_frames()
    assert [f["name"] for f in specs] == [m.name for m in MESSAGES]
    for f, m in zip(specs, MESSAGES, strict=True):
        assert (f["id"], f["dlc"], f["sender"]) == (m.frame_id, m.length, m.senders[0])
        assert f["cycle_time_ms"] == (m.cycle_time or 0)
        assert [s["name"] for s in f["signals"]] == [s.name for s in m.signals]
        for fs, s in zip(f["signals"], m.signals, strict=True):
            assert (fs["start_bit"], fs["bit_len"], fs["signed"]) == (
                s.start,
                s.length,
                s.is_signed,
            )
            assert (fs["factor"], fs["offset"]) == (s.scale, s.offset)
            assert (fs["minimum"], fs["maximum"]) == (s.minimum, s.maximum)
            assert fs["unit"] == (s.unit or "")
            assert fs["choices"] == {int(k): str(v) for k, v in (s.choices or {}).items()}


def test_ranges_cover_every_scenario_with_margin(sts_sensors: dict[str, Any]) -> None:
    """Every sensor reading of the four scenarios lies inside the DBC range, with margin.

    At least 10 % of the reading's largest magnitude is to spare at both ends (DESIGN.md section
    7: the ranges cover the whole STS with margin).
    """
    enc = DB.get_message_by_name("JointEncoder")
    ins = DB.get_message_by_name("Insole")
    columns = [
        enc.get_signal_by_name("AnkleAngle"),
        enc.get_signal_by_name("KneeFlexion"),
        ins.get_signal_by_name("ToeNormalForce"),
        ins.get_signal_by_name("HeelNormalForce"),
        ins.get_signal_by_name("ToeShearForce"),
        ins.get_signal_by_name("HeelShearForce"),
    ]
    for name, sensors in sts_sensors.items():
        x = sensors.samples
        for col, s in enumerate(columns):
            lo, hi = float(x[:, col].min()), float(x[:, col].max())
            need = 0.1 * max(abs(lo), abs(hi))
            assert s.minimum + need <= lo and hi <= s.maximum - need, (
                f"{name}: {s.name} spans [{lo:.4g}, {hi:.4g}], DBC [{s.minimum}, {s.maximum}]"
            )


# -------------------------------------------------------------------------------------------
# CRC
# -------------------------------------------------------------------------------------------


def test_crc_check_value() -> None:
    assert crc8_reference(b"123456789") == 0x4B
    assert _core.wire_crc8(b"123456789") == 0x4B
    assert _core.wire_crc8(bytearray(b"123456789")) == 0x4B


def test_crc_equals_an_independent_implementation_on_random_data() -> None:
    rng = np.random.default_rng(20261213)
    for _ in range(3000):
        data = rng.integers(0, 256, size=int(rng.integers(0, 65)), dtype=np.uint8).tobytes()
        assert _core.wire_crc8(data) == crc8_reference(data), data.hex()
    for _ in range(3000):
        data = rng.integers(0, 256, size=8, dtype=np.uint8).tobytes()
        data_id = int(rng.integers(0, 0x10000))
        assert _core.wire_e2e_crc(data_id, data) == e2e_crc_reference(data_id, data)
        counter = int(rng.integers(0, 15))
        protected = _core.wire_protect(data_id, counter, data)
        assert protected[1] == (data[1] & 0xF0) | counter
        assert protected[2:] == data[2:]
        assert protected[0] == e2e_crc_reference(data_id, protected)


# -------------------------------------------------------------------------------------------
# Pinned vectors (the same bytes as the Rust test)
# -------------------------------------------------------------------------------------------

PINNED: list[tuple[str, int, dict[str, Any], str]] = [
    ("EStop", 0, {"EStopSource": 3}, "b430000000000000"),
    (
        "KneeTorqueCommand",
        5,
        {
            "Mode": 1,
            "KneeTorqueSetpoint": 42.37,
            "TorqueLimit": 120.0,
            "FaultCode": 0,
            "TorqueSource": 2,
        },
        "22158d10e02e0002",
    ),
    (
        "KneeTorqueCommand",
        13,
        {
            "Mode": 3,
            "KneeTorqueSetpoint": -7.5,
            "TorqueLimit": 35.25,
            "FaultCode": 2,
            "TorqueSource": 3,
        },
        "9b3d12fdc50d0203",
    ),
    ("TorqueLimitRequest", 14, {"TorqueLimitRequested": 80.5}, "2d0e721f00000000"),
    (
        "ReEnableRequest",
        3,
        {"ReEnableKey": 0x414E4552, "ReEnableRequestId": 7},
        "1c0352454e410700",
    ),
    (
        "DriveFeedback",
        9,
        {"DriveState": 1, "MotorTorque": -12.34, "LastCommandCounter": 4},
        "05192efb04000000",
    ),
    (
        "JointEncoder",
        1,
        {
            "AnkleEncoderFault": 0,
            "KneeEncoderFault": 0,
            "SyncCounter": 3,
            "AnkleAngle": 1.7453292,
            "KneeFlexion": 1.6580628,
        },
        "64c1ec500aaba5a4",
    ),
    (
        "JointEncoder",
        10,
        {
            "AnkleEncoderFault": 1,
            "KneeEncoderFault": 1,
            "SyncCounter": 3,
            "AnkleAngle": 1.5707964,
            "KneeFlexion": -0.0123456,
        },
        "0efa3cafef803425",
    ),
    (
        "Insole",
        11,
        {
            "InsoleFault": 0,
            "SyncCounter": 3,
            "ToeNormalForce": -905.5,
            "HeelNormalForce": 1467.25,
            "ToeShearForce": 111.5,
            "HeelShearForce": -177.0,
        },
        "256b544c83fe86a7",
    ),
    (
        "Insole",
        6,
        {
            "InsoleFault": 1,
            "SyncCounter": 3,
            "ToeNormalForce": 24.5,
            "HeelNormalForce": 79.5,
            "ToeShearForce": -2.5,
            "HeelShearForce": -9.5,
        },
        "c37664a917d95ffb",
    ),
    (
        "EstimatorStatus",
        12,
        {
            "EstimatorState": 3,
            "FaultCode": 0,
            "ProtocolVersion": 1,
            "RejectedFrameCount": 513,
            "DeadlineMissCount": 2,
            "ReEnableAck": 7,
        },
        "903c000101020207",
    ),
]


@pytest.mark.parametrize(("name", "counter", "signals", "hexbytes"), PINNED)
def test_pinned_vectors(name: str, counter: int, signals: dict[str, Any], hexbytes: str) -> None:
    expected = bytes.fromhex(hexbytes)
    assert cantools_frame(name, signals, counter) == expected
    core_signals = {k: v for k, v in signals.items() if k != "ReEnableKey"}
    if name == "ReEnableRequest":
        core_signals["ReEnableKey"] = _core.WIRE_RE_ENABLE_KEY
    assert _core.wire_encode(name, core_signals, counter, strict=True) == expected
    m = DB.get_message_by_name(name)
    decoded = _core.wire_decode(m.frame_id, expected)
    assert decoded["CRC"] == expected[0]
    assert decoded["AliveCounter"] == counter
    for s in payload(m):
        assert abs(decoded[s.name] - signals[s.name]) <= lsb(s) / 2 + 1e-9 * lsb(s), s.name
    assert _core.E2eState().check(m.frame_id, expected)["counter"] == counter


# -------------------------------------------------------------------------------------------
# Core against cantools
# -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("m", MESSAGES, ids=lambda m: m.name)
def test_core_and_cantools_decode_the_same_bytes(m: cantools.database.can.Message) -> None:
    """The core decodes cantools-encoded frames to cantools' own values, every signal.

    And the core's encoding of the same values is byte for byte cantools' (both round to
    nearest).
    """
    rng = np.random.default_rng(m.frame_id)
    for i in range(300):
        values = random_signals(m, rng)
        counter = i % 15
        data = cantools_frame(m.name, values, counter)
        ours = _core.wire_decode(m.frame_id, data)
        theirs = m.decode(data, decode_choices=False, scaling=True)
        assert set(ours) == set(theirs)
        for s in m.signals:
            # Both compute raw * factor + offset in IEEE double: equal far below the LSB.
            assert abs(ours[s.name] - theirs[s.name]) <= 1e-6 * lsb(s), (s.name, data.hex())
            if s.name not in HEADER:
                assert abs(ours[s.name] - values[s.name]) <= lsb(s) / 2 + 1e-9 * lsb(s)
        assert _core.wire_encode(m.name, values, counter, strict=True) == data
        labels = _core.wire_decode(m.frame_id, data, choices=True)
        for s in payload(m):
            if s.choices:
                assert labels[s.name] == str(s.choices[values[s.name]])


@pytest.mark.parametrize("m", MESSAGES, ids=lambda m: m.name)
def test_core_rejects_exactly_what_the_dbc_rules_out(m: cantools.database.can.Message) -> None:
    """The core rejects a random payload exactly when the DBC rules it out.

    Random payloads with a valid header: the core decodes exactly those whose every raw value
    cantools finds inside the DBC range and value table, and agrees on the values.
    """
    rng = np.random.default_rng(1000 + m.frame_id)
    accepted = rejected = 0
    for _ in range(2000):
        data = bytearray(rng.integers(0, 256, size=8, dtype=np.uint8).tobytes())
        data[1] = (data[1] & 0xF0) | int(rng.integers(0, 15))
        data[0] = e2e_crc_reference(m.frame_id, bytes(data))
        theirs = m.decode(bytes(data), decode_choices=False, scaling=True)
        plausible = all(
            s.minimum - 1e-9 <= theirs[s.name] <= s.maximum + 1e-9
            and (not s.choices or theirs[s.name] in s.choices)
            for s in m.signals
        )
        if plausible:
            accepted += 1
            ours = _core.wire_decode(m.frame_id, bytes(data))
            for s in m.signals:
                assert abs(ours[s.name] - theirs[s.name]) <= 1e-6 * lsb(s)
        else:
            rejected += 1
            with pytest.raises(FrameError):
                _core.wire_decode(m.frame_id, bytes(data))
    assert rejected > 0
    if m.name != "ReEnableRequest":  # a random 32-bit key is never the key
        assert accepted > 0


def test_decode_never_raises_anything_but_frame_error() -> None:
    rng = np.random.default_rng(7)
    ids = [m.frame_id for m in MESSAGES] + [0, 0x7FF, 0x1FFFFFFF, 0x111]
    for _ in range(5000):
        data = rng.integers(0, 256, size=int(rng.integers(0, 17)), dtype=np.uint8).tobytes()
        try:
            _core.wire_decode(int(rng.choice(ids)), data)
        except FrameError:
            pass


# -------------------------------------------------------------------------------------------
# The sample encoder and the alive counter
# -------------------------------------------------------------------------------------------


def test_sample_frames_equal_cantools_frames_of_the_same_signals() -> None:
    """The one sample-to-frames mapping, against cantools given the signals by name."""
    rng = np.random.default_rng(11)
    enc, ins = DB.get_message_by_name("JointEncoder"), DB.get_message_by_name("Insole")
    for n in range(300):
        row = [
            rng.uniform(0.8, 2.3),
            rng.uniform(-0.3, 2.4),
            rng.uniform(-1100, 650),
            rng.uniform(-150, 1800),
            rng.uniform(-240, 240),
            rng.uniform(-240, 240),
        ]
        valid = (bool(rng.integers(2)), bool(rng.integers(2)), bool(rng.integers(2)))
        counter = n % 15
        frames = wire.sample_frames(np.asarray(row), counter, valid=valid, strict=True)
        expected_enc = cantools_frame(
            "JointEncoder",
            {
                "AnkleEncoderFault": int(not valid[0]),
                "KneeEncoderFault": int(not valid[1]),
                "SyncCounter": counter,
                "AnkleAngle": row[0],
                "KneeFlexion": row[1],
            },
            counter,
        )
        expected_ins = cantools_frame(
            "Insole",
            {
                "InsoleFault": int(not valid[2]),
                "SyncCounter": counter,
                "ToeNormalForce": row[2],
                "HeelNormalForce": row[3],
                "ToeShearForce": row[4],
                "HeelShearForce": row[5],
            },
            counter,
        )
        assert frames == [(enc.frame_id, expected_enc), (ins.frame_id, expected_ins)]
        # The SYNC a sample was taken on is echoed in both frames (15: none seen yet).
        sync = int(rng.integers(16))
        for can_id, data in wire.sample_frames(np.asarray(row), counter, valid, True, sync):
            assert DB.decode_message(can_id, data)["SyncCounter"] == sync


def test_sample_frames_clamp_or_reject() -> None:
    seated = [1.745, 1.658, 100.0, 300.0, 1.0, -1.0]
    (_, enc), _ = wire.sample_frames([3.0, *seated[1:]], 0)
    assert _core.wire_decode(0x100, enc)["AnkleAngle"] == pytest.approx(2.4)
    with pytest.raises(FrameError, match="outside the DBC range, first AnkleAngle"):
        wire.sample_frames([3.0, *seated[1:]], 0, strict=True)
    with pytest.raises(FrameError, match="HeelShearForce: value is not finite"):
        wire.sample_frames([*seated[:5], math.nan], 0)
    with pytest.raises(FrameError, match=r"alive counter must be 0\.\.14"):
        wire.sample_frames(seated, 15)
    with pytest.raises((TypeError, ValueError)):
        wire.sample_frames(seated[:5], 0)


def test_alive_counter_steps_through_0_to_14() -> None:
    assert [wire.alive_counter(n) for n in range(32)] == [n % 15 for n in range(32)]
    assert wire.alive_counter(10**18) == 10**18 % 15


# -------------------------------------------------------------------------------------------
# Encoding errors and saturation
# -------------------------------------------------------------------------------------------


def _command(**changes: Any) -> dict[str, Any]:
    base: dict[str, Any] = {
        "Mode": "ASSIST",
        "KneeTorqueSetpoint": 10.0,
        "TorqueLimit": 50.0,
        "FaultCode": "NONE",
        "TorqueSource": "OBS",
    }
    return {**base, **changes}


def test_encode_clamps_or_rejects_out_of_range() -> None:
    data = _core.wire_encode("KneeTorqueCommand", _command(KneeTorqueSetpoint=1e4), 0)
    assert _core.wire_decode(0x20, data)["KneeTorqueSetpoint"] == 300.0
    with pytest.raises(FrameError, match="outside the DBC range, first KneeTorqueSetpoint"):
        _core.wire_encode("KneeTorqueCommand", _command(KneeTorqueSetpoint=-1e4), 0, strict=True)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(FrameError, match="KneeTorqueSetpoint: value is not finite"):
            _core.wire_encode("KneeTorqueCommand", _command(KneeTorqueSetpoint=bad), 0)


@pytest.mark.parametrize(
    ("signals", "counter", "match"),
    [
        (_command(Mode="TURBO"), 0, "not in its value table"),
        (_command(Mode=9), 0, "Mode: value cannot be carried"),
        (_command(FaultCode=2.5), 0, "FaultCode: value cannot be carried"),
        ({k: v for k, v in _command().items() if k != "TorqueLimit"}, 0, "TorqueLimit missing"),
        ({**_command(), "Extra": 1.0}, 0, 'no payload signal "Extra"'),
        ({**_command(), "CRC": 0}, 0, 'no payload signal "CRC"'),
        (_command(KneeTorqueSetpoint="high"), 0, "not in its value table"),
        (_command(), 15, "alive counter must be 0..14"),
    ],
)
def test_encode_errors(signals: dict[str, Any], counter: int, match: str) -> None:
    with pytest.raises(FrameError, match=match):
        _core.wire_encode("KneeTorqueCommand", signals, counter)


def test_unknown_frames_and_lengths() -> None:
    with pytest.raises(FrameError, match="no frame named"):
        _core.wire_encode("Nope", {}, 0)
    with pytest.raises(FrameError, match="unknown CAN ID 0x7FF"):
        _core.wire_encode(0x7FF, {}, 0)
    with pytest.raises(FrameError, match="unknown CAN ID"):
        _core.wire_decode(0x7FF, bytes(8))
    with pytest.raises(FrameError, match="DLC 7"):
        _core.wire_decode(0x100, bytes(7))
    with pytest.raises(FrameError, match="8 bytes"):
        _core.wire_e2e_crc(0x100, bytes(9))
    good = _core.wire_encode(
        "ReEnableRequest", {"ReEnableKey": _core.WIRE_RE_ENABLE_KEY, "ReEnableRequestId": 1}, 0
    )
    with pytest.raises(FrameError, match="ReEnableKey"):
        _core.wire_encode("ReEnableRequest", {"ReEnableKey": 1, "ReEnableRequestId": 1}, 0)
    wrong_key = bytearray(good)
    wrong_key[3] ^= 0xFF
    with pytest.raises(FrameError, match="ReEnableKey: raw value"):
        _core.wire_decode(0x40, bytes(wrong_key))


# -------------------------------------------------------------------------------------------
# E2E receiver
# -------------------------------------------------------------------------------------------


def _encoder(counter: int) -> bytes:
    return cantools_frame(
        "JointEncoder",
        {
            "AnkleEncoderFault": 0,
            "KneeEncoderFault": 0,
            "SyncCounter": counter,
            "AnkleAngle": 1.6,
            "KneeFlexion": 0.7,
        },
        counter,
    )


def _kind(rx: Any, data_id: int, data: bytes) -> str:
    with pytest.raises(FrameError) as info:
        rx.check(data_id, data)
    return str(info.value.kind)  # type: ignore[attr-defined]


def test_e2e_detects_every_error_class() -> None:
    rx = _core.E2eState()
    assert rx.max_delta == 7 and rx.last_counter is None
    assert rx.check(0x100, _encoder(13)) == {"counter": 13, "lost": 0, "status": "INITIAL"}
    assert rx.check(0x100, _encoder(14))["status"] == "OK"
    assert rx.check(0x100, _encoder(0))["status"] == "OK"  # wraps 14 -> 0
    assert _kind(rx, 0x100, _encoder(0)) == "REPEATED"
    assert rx.check(0x100, _encoder(3)) == {"counter": 3, "lost": 2, "status": "OK_SOME_LOST"}
    assert _kind(rx, 0x100, _encoder(2)) == "WRONG_SEQUENCE"  # a late frame
    assert rx.check(0x100, _encoder(4))["status"] == "OK"
    assert _kind(rx, 0x110, _encoder(5)) == "CRC"  # masquerade: encoder bytes on the insole ID
    flipped = bytearray(_encoder(5))
    flipped[6] ^= 0x04
    assert _kind(rx, 0x100, bytes(flipped)) == "CRC"  # corruption
    assert _kind(rx, 0x100, _encoder(5)[:6]) == "LENGTH"
    bad_counter = bytearray(_encoder(5))
    bad_counter[1] |= 0x0F
    bad_counter[0] = e2e_crc_reference(0x100, bytes(bad_counter))
    assert _kind(rx, 0x100, bytes(bad_counter)) == "INVALID_COUNTER"
    assert _kind(rx, 0x100, _encoder(12)) == "WRONG_SEQUENCE"  # the sender jumped
    assert rx.check(0x100, _encoder(13))["status"] == "RESYNC"
    assert rx.last_counter == 13
    assert rx.stats == {
        "accepted": 6,
        "lost": 2,
        "length": 1,
        "crc": 2,
        "invalid_counter": 1,
        "repeated": 1,
        "wrong_sequence": 2,
        "rejected": 7,
    }
    rx.reset()
    assert rx.check(0x100, _encoder(1))["status"] == "INITIAL"
    with pytest.raises(FrameError, match="max_delta"):
        _core.E2eState(max_delta=0)


# -------------------------------------------------------------------------------------------
# Resolution: the wire changes nothing the estimators can see
# -------------------------------------------------------------------------------------------

SCENARIOS = ("noise", "mismatch", "cop-step", "initial-angles")


@pytest.fixture(scope="module")
def sts_sensors() -> dict[str, Any]:
    """Simulate the sensor records of the four scenarios of DESIGN.md section 6."""
    from orthosis.sim import runner
    from orthosis.sim.scenarios import load_scenario

    out = {}
    for name in SCENARIOS:
        scenario = load_scenario(name)
        out[name] = runner.sense(scenario, runner.simulate_truth(scenario))
    return out


def over_the_wire(samples: np.ndarray) -> np.ndarray:
    """Every sample row through the core's sample encoder and decoder (strict: no clamping)."""
    out = np.empty_like(samples)
    for n, row in enumerate(samples):
        (enc_id, enc), (ins_id, ins) = wire.sample_frames(row, wire.alive_counter(n), strict=True)
        e = _core.wire_decode(enc_id, enc)
        i = _core.wire_decode(ins_id, ins)
        out[n] = (
            e["AnkleAngle"],
            e["KneeFlexion"],
            i["ToeNormalForce"],
            i["HeelNormalForce"],
            i["ToeShearForce"],
            i["HeelShearForce"],
        )
    return out


def test_quantization_is_far_below_the_sensor_noise(sts_sensors: dict[str, Any]) -> None:
    enc = DB.get_message_by_name("JointEncoder")
    ins = DB.get_message_by_name("Insole")
    cmd = DB.get_message_by_name("KneeTorqueCommand")
    angle_lsb = max(lsb(enc.get_signal_by_name(n)) for n in ("AnkleAngle", "KneeFlexion"))
    force_lsbs = [lsb(s) for s in payload(ins) if s.unit == "N"]
    force_lsb = max(force_lsbs)
    torque_lsb = max(lsb(s) for s in payload(cmd) if s.unit == "Nm")
    # Uniform rounding error: standard deviation LSB / sqrt(12).
    assert angle_lsb / math.sqrt(12) < 2e-5 / 100  # encoder noise of `noise`: 2e-5 rad
    # Force noise 1 N. Protocol 2 gave the toe shear's lowest bit to the SYNC echo (0.25 ->
    # 0.5 N): its rounding adds 1.0 % to that channel's noise (sqrt(1 + 0.144^2)), the other
    # forces' 0.26 %.
    assert force_lsb <= 0.5 and all(math.hypot(1.0, x / math.sqrt(12)) < 1.011 for x in force_lsbs)
    assert torque_lsb / 2 <= 0.25 / 50  # wire-vs-offline bound: 0.25 N m RMS
    x = sts_sensors["noise"].samples
    err = over_the_wire(x) - x
    assert np.all(np.abs(err[:, :2]) <= angle_lsb / 2 + 1e-12)
    for col, x in enumerate(force_lsbs, start=2):
        assert np.all(np.abs(err[:, col]) <= x / 2 + 1e-9)
    # The measured rounding error is what a uniform error predicts (within 10 %).
    assert np.std(err[:, 0]) == pytest.approx(angle_lsb / math.sqrt(12), rel=0.1)
    for col, x in enumerate(force_lsbs, start=2):
        assert np.std(err[:, col]) == pytest.approx(x / math.sqrt(12), rel=0.1)


@pytest.mark.parametrize("name", SCENARIOS)
def test_estimates_over_the_wire_match_offline(name: str, sts_sensors: dict[str, Any]) -> None:
    """Issue 4's accuracy bound holds for the wire's scaling alone.

    Each estimator's knee RMSE moves by less than 0.05 N m and the RMS wire-vs-offline difference
    stays below 0.25 N m.
    """
    from orthosis.sim import runner
    from orthosis.sim.scenarios import load_scenario

    scenario = load_scenario(name)
    truth = runner.simulate_truth(scenario)
    sensors = sts_sensors[name]
    config = scenario.estimator_config()
    offline, _ = runner.estimate(config, sensors)
    bundle = _core.Estimator(config)
    wired = bundle.run(over_the_wire(sensors.samples), sensors.valid, t0_us=int(sensors.time_us[0]))
    ref = truth.torque_nm[:, 1]
    for key in ("id", "grf", "obs"):
        off, wir = offline[key][:, 1], wired[key][:, 1]
        rmse_off = float(np.sqrt(np.mean((off - ref) ** 2)))
        rmse_wire = float(np.sqrt(np.mean((wir - ref) ** 2)))
        diff = float(np.sqrt(np.mean((wir - off) ** 2)))
        assert abs(rmse_wire - rmse_off) < 0.05, f"{name} {key}: {rmse_off} -> {rmse_wire}"
        assert diff < 0.25, f"{name} {key}: RMS difference {diff} N m"


# -------------------------------------------------------------------------------------------
# Bus load and the generated document
# -------------------------------------------------------------------------------------------


def test_bus_load() -> None:
    assert wire.BIT_RATE_BPS == DB.dbc.attributes["Baudrate"].value  # type: ignore[union-attr]
    assert wire.frame_bits_nominal(8) == 111
    assert wire.frame_bits_worst_case(8) == 135
    assert wire.frame_bits_nominal(0) == 47 and wire.frame_bits_worst_case(0) == 55
    load = wire.bus_load_pct()
    # Four 1 kHz frames (44.4 % / 54.0 %) plus the 100 Hz status (1.11 % / 1.35 %).
    assert load["nominal"] == pytest.approx(44.4 + 1.11)
    assert load["worst_case"] == pytest.approx(54.0 + 1.35)
    assert wire.cyclic_frames() == {m.name: float(m.cycle_time) for m in MESSAGES if m.cycle_time}
    assert wire.periodic_bits_per_s()["EstimatorStatus"] == (100.0, 11_100.0, 13_500.0)


def _tool(name: str) -> Any:
    """Import ``tools/<name>.py`` by its path (tools/ is not a package), once."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_frames_doc_is_generated_from_the_dbc() -> None:
    gen = _tool("gen_frames_doc")
    committed = (ROOT / "docs" / "frames.md").read_text(encoding="utf-8")
    assert committed == gen.render(), "docs/frames.md is stale: run python tools/gen_frames_doc.py"
    # The package ships the repository's DBC (installed or not).
    assert wire.dbc_path().read_bytes() == gen.DBC.read_bytes()
    for m in MESSAGES:
        assert f"| 0x{m.frame_id:03X} | [{m.name}]" in committed
    assert "**45.51 %** | **55.35 %**" in committed


def test_rust_frames_are_generated_from_the_dbc() -> None:
    """crates/estimator/src/wire/frames.rs is what tools/gen_wire.py makes of the DBC now."""
    gen = _tool("gen_wire")
    committed = gen.OUT.read_text(encoding="utf-8")
    assert committed.startswith("// @generated by tools/gen_wire.py")
    assert committed == gen.render(), "frames.rs is stale: run python tools/gen_wire.py"
    assert gen.DBC.read_bytes() == wire.dbc_path().read_bytes()
    # The command line checks both generated files.
    assert set(gen.outputs()) == {gen.OUT, ROOT / "docs" / "frames.md"}
    assert gen.main(["--check"]) == 0


def test_the_staleness_check_fails_on_a_changed_dbc(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gen = _tool("gen_wire")
    # A comment: it shows in the frames document and in the docs of the generated code.
    dbc = _edited_dbc(
        tmp_path, ('EstimatorState "Supervisor state."', 'EstimatorState "The supervisor state."')
    )
    assert gen.main(["--check", "--dbc", str(dbc)]) == 1
    err = capsys.readouterr().err
    assert "frames.rs is out of date" in err and "frames.md is out of date" in err


def _edited_dbc(tmp_path: Path, *edits: tuple[str, str]) -> Path:
    text = wire.dbc_path().read_text(encoding="utf-8")
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "edited.dbc"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_new_frame_and_signal_are_one_dbc_edit(tmp_path: Path) -> None:
    """A new signal in bits 40-43 of the drive frame and a new frame: the code follows."""
    gen = _tool("gen_wire")
    dbc = _edited_dbc(
        tmp_path,
        (
            ' SG_ LastCommandCounter : 32|4@1+ (1,0) [0|15] "" ESTIMATOR\n',
            ' SG_ LastCommandCounter : 32|4@1+ (1,0) [0|15] "" ESTIMATOR\n'
            ' SG_ SyncEcho : 40|2@1+ (1,0) [0|3] "" ESTIMATOR\n',
        ),
        (
            "BO_ 512 EstimatorStatus: 8 ESTIMATOR",
            'BO_ 8 Sync: 8 ESTIMATOR\n SG_ CRC : 0|8@1+ (1,0) [0|255] "" ENCODER\n'
            ' SG_ AliveCounter : 8|4@1+ (1,0) [0|14] "" ENCODER\n\n'
            "BO_ 512 EstimatorStatus: 8 ESTIMATOR",
        ),
    )
    text = gen.render(dbc)
    assert "pub sync_echo: u8," in text
    assert "let sync_echo = r.uint(&Self::SYNC_ECHO)?;" in text
    assert "pub const SYNC_ID: u16 = 0x008;" in text
    assert "pub struct Sync {}" in text
    assert "Ok(SYNC_ID) => Sync::decode(id, dlc, data).map(Frame::Sync)," in text
    assert "pub const FRAMES: [&FrameSpec; 9]" in text


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("AnkleAngle : 18|23@1+", "AnkleAngle : 13|23@1+", "overlapping"),
        ("[0.75|2.4]", "[0.75000001|2.4]", "not on the raw grid"),
        ('VAL_ 32 Mode 3 "ZERO_TORQUE"', 'VAL_ 32 Mode 3 "ZERO"', "exactly one VAL_TABLE_"),
        (
            'SG_ AliveCounter : 8|4@1+ (1,0) [0|14] "" HMI,DRIVE',
            'SG_ AliveCounter : 8|4@1+ (1,0) [0|13] "" HMI,DRIVE',
            "E2E header",
        ),
        (
            'SG_ 128 LastCommandCounter "CounterEcho"',
            'SG_ 128 LastCommandCounter "Echo"',
            "GenSigKind",
        ),
    ],
)
def test_the_generator_refuses_what_it_cannot_map(
    tmp_path: Path, old: str, new: str, match: str
) -> None:
    gen = _tool("gen_wire")
    with pytest.raises(gen.DbcError, match=match):
        gen.load(_edited_dbc(tmp_path, (old, new)))
