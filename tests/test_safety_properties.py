"""Property tests (hypothesis) of the node core under random faults and random sensor garbage.

Each example runs the rig in lockstep (:mod:`hil.rig`, the ``cop-step`` sit-to-stand) from cycle 0
and injects random faults in the window [550, 900) (the start of the rise: the assist grows from
5 to 90 N m there), by editing each cycle's frames (DriveFeedback, JointEncoder, Insole) before
they go on the bus, and by the ``overrun`` fault of the rig's vocabulary. Invariants checked on
every cycle:

* the command is finite, ``|c| <= limit in force <= hard limit``, ``|c_n - c_(n-1)| <= rate
  limit * dt``;
* nothing raises out of ``cycle``; one verdict per frame the core was given, and the verdict
  counts add up to those frames;
* the command frame the node sends decodes to the command and mode it reports;
* a frame with a non-zero verdict is never used: the run equals, bit for bit, the run in which
  those frames were never sent;
* a sensor reading is placed by the SYNC it echoes (sample time, issue 11): in its own sample,
  REPEATED for an earlier sample that has its reading, WRONG_SEQUENCE for no SYNC.
"""

from __future__ import annotations

import math

import numpy as np
from hil.rig import Frame, Rig, lockstep
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import orthosis
from orthosis import _core, wire

ENC, INS, DRV = (wire.frame_id(n) for n in ("JointEncoder", "Insole", "DriveFeedback"))
ESTOP, LIMIT, RE_ENABLE = (
    wire.frame_id(n) for n in ("EStop", "TorqueLimitRequest", "ReEnableRequest")
)
COMMAND, STATUS = wire.frame_id("KneeTorqueCommand"), wire.frame_id("EstimatorStatus")
VERDICT = {name: code for code, name in enumerate(orthosis.NodeCore.VERDICTS)}
#: Every core call but the overruns' costs this much simulated time, us.
CALL_COST_US = 5.0


def flip_bits(data: bytes, bits: list[int]) -> bytes:
    """Invert the given bit positions (0 = LSB of byte 0) of ``data``."""
    out = bytearray(data)
    for bit in bits:
        out[bit // 8] ^= 1 << (bit % 8)
    return bytes(out)


def operator_frame(name: str, signals: dict[str, float | int | str], counter: int) -> Frame:
    """Build a frame of the operator's (HMI) with its E2E header."""
    return wire.frame_id(name), _core.wire_encode(name, signals, wire.alive_counter(counter))


def with_echo(can_id: int, payload: bytes, echo_of: bytes) -> bytes:
    """Return `payload` with the SYNC echo (``SyncCounter``) of the sensor frame `echo_of`.

    A frame without the signal (the drive feedback) is returned unchanged.
    """
    msg = wire.message(can_id)
    if "SyncCounter" not in [sig.name for sig in msg.signals]:
        return payload
    sig = msg.get_signal_by_name("SyncCounter")
    mask = ((1 << sig.length) - 1) << sig.start
    word = int.from_bytes(payload, "little") & ~mask
    word |= int.from_bytes(echo_of, "little") & mask
    return word.to_bytes(len(payload), "little")


def given_to_core(frame: Frame) -> bool:
    """Whether the node gives the frame to the core (an ID above 0x7FF goes out extended)."""
    return frame[0] <= 0x7FF


WINDOW = (550, 900)
END = WINDOW[1] + 20
HARD_LIMIT_NM = 120.0
STEP_NM = 2000.0 * 1e-3
SETTINGS = settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
MODES = {0: "OFF", 1: "ASSIST", 2: "DEGRADED", 3: "ZERO_TORQUE"}

cycles = st.integers(WINDOW[0], WINDOW[1] - 1)
input_index = st.integers(0, 2)
byte_strings = st.binary(min_size=0, max_size=64)
any_id = st.one_of(
    st.sampled_from([ENC, INS, DRV, ESTOP, LIMIT, RE_ENABLE, COMMAND, STATUS]),
    st.integers(0, 0x1FFFFFFF),
)
event = st.one_of(
    st.tuples(st.just("drop"), cycles, input_index),
    st.tuples(st.just("corrupt"), cycles, input_index, st.integers(0, 63)),
    st.tuples(st.just("duplicate"), cycles, input_index),
    st.tuples(st.just("reorder"), cycles, input_index),
    st.tuples(st.just("delay"), cycles, input_index, st.integers(1, 3)),
    st.tuples(st.just("garbage"), cycles, any_id, byte_strings),
    st.tuples(st.just("valid_garbage"), cycles, input_index, st.binary(min_size=6, max_size=6)),
    st.tuples(st.just("limit"), cycles, st.floats(0.0, 300.0)),
    st.tuples(st.just("estop"), cycles),
    st.tuples(st.just("re_enable"), cycles, st.integers(0, 255)),
    st.tuples(st.just("overrun"), cycles, st.floats(0.0, 5000.0, allow_nan=False)),
)


class Faulty:
    """Applies a list of events to the genuine frames of each cycle (the rig's edit)."""

    def __init__(self, events: list[tuple]) -> None:
        self.by_cycle: dict[int, list[tuple]] = {}
        for e in events:
            self.by_cycle.setdefault(e[1], []).append(e)
        self.later: dict[int, list[Frame]] = {}
        self.counter = 0

    def overruns(self) -> list[str]:
        """Return the overrun events as faults (cycle n reports the call of cycle n - 1)."""
        return [
            f"overrun={round(e[2])}us@{e[1] - 1}ms+1ms"
            for events in self.by_cycle.values()
            for e in events
            if e[0] == "overrun"
        ]

    def __call__(self, n: int, frames: list[Frame]) -> list[Frame]:
        frames = list(frames)
        extra: list[Frame] = []
        for e in self.by_cycle.get(n, []):
            kind = e[0]
            if kind in (
                "drop",
                "corrupt",
                "duplicate",
                "reorder",
                "delay",
                "valid_garbage",
                "synced_garbage",
            ):
                i = e[2]
                if i >= len(frames):
                    continue
                cid, data = frames[i]
                if kind == "drop":
                    frames.pop(i)
                elif kind == "corrupt":
                    frames[i] = (cid, flip_bits(data, [e[3]]))
                elif kind == "duplicate":
                    frames.insert(i + 1, (cid, data))
                elif kind == "reorder" and i + 1 < len(frames):
                    frames[i], frames[i + 1] = frames[i + 1], frames[i]
                elif kind == "delay":
                    self.later.setdefault(n + e[3], []).append(frames.pop(i))
                elif kind in ("valid_garbage", "synced_garbage"):
                    # random payload, correct CRC and counter: passes the E2E check and meets
                    # the range and plausibility checks; synced: with the genuine frame's SYNC
                    # echo (a sensor in step with the node), else a partly random one
                    payload = data[:2] + e[3]
                    if kind == "synced_garbage":
                        payload = with_echo(cid, payload, data)
                    frames[i] = (cid, _core.wire_protect(cid, data[1] & 0x0F, payload))
            elif kind == "garbage":
                extra.append((e[2], e[3]))
            elif kind == "limit":
                limit = {"TorqueLimitRequested": e[2]}
                extra.append(operator_frame("TorqueLimitRequest", limit, self.counter))
                self.counter += 1
            elif kind == "estop":
                extra.append(operator_frame("EStop", {"EStopSource": 0}, self.counter))
                self.counter += 1
            elif kind == "re_enable":
                key = {"ReEnableKey": _core.WIRE_RE_ENABLE_KEY, "ReEnableRequestId": e[2]}
                extra.append(operator_frame("ReEnableRequest", key, self.counter))
                self.counter += 1
        return self.later.pop(n, []) + frames + extra


def check_invariants(rig: Rig) -> None:
    rec = rig.record
    c = rec.array("command_nm")
    lim = rec.array("limit_nm")
    assert np.isfinite(c).all()
    assert (lim <= HARD_LIMIT_NM).all() and (lim >= 0.0).all()
    assert (np.abs(c) <= lim + 1e-9).all()
    assert (np.abs(np.diff(np.r_[0.0, c])) <= STEP_NM + 1e-9).all()
    for name in ("id_nm", "grf_nm", "obs_nm"):
        assert np.isfinite(rec.array(name)).all()
    counts = rig.core.verdict_counts()
    assert sum(counts.values()) == rec.frames_in == sum(len(v) for v in rec.verdicts)
    assert set(counts) == set(orthosis.NodeCore.VERDICTS)
    for n, r in enumerate(rec.results):
        cmd = _core.wire_decode(r.command_id, r.command)
        assert math.isclose(cmd["KneeTorqueSetpoint"], r.command_nm, abs_tol=0.005 + 1e-9)
        assert MODES[int(cmd["Mode"])] == r.mode
        assert (r.status is not None) == (n % 10 == 0)


@SETTINGS
@given(st.lists(event, min_size=1, max_size=40))
def test_random_faults_keep_the_command_finite_limited_and_rate_limited(
    events: list[tuple],
) -> None:
    faulty = Faulty(events)
    with lockstep(
        *faulty.overruns(), edit=faulty, keep_results=True, call_cost_us=CALL_COST_US
    ) as rig:
        rig.run(END)
    check_invariants(rig)
    # Every state is one of the contract's, and a safe stop is latched without a re-enable.
    states = rig.record.state
    assert set(states) <= {"INIT", "CALIBRATING", "STANDBY", "ASSIST", "DEGRADED", "SAFE_STOP"}
    if not any(e[0] == "re_enable" for e in events) and "SAFE_STOP" in states:
        first = states.index("SAFE_STOP")
        assert set(states[first:]) == {"SAFE_STOP"}


rejected_event = st.one_of(
    st.tuples(st.just("corrupt"), cycles, input_index, st.integers(0, 63)),
    st.tuples(st.just("duplicate"), cycles, input_index),
    st.tuples(
        st.just("garbage"),
        cycles,
        st.one_of(st.sampled_from([COMMAND, STATUS]), st.integers(0x201, 0x1FFFFFFF)),
        byte_strings,
    ),
    st.tuples(st.just("short"), cycles, input_index, st.integers(0, 7)),
)


@SETTINGS
@given(st.lists(rejected_event, min_size=1, max_size=30))
def test_a_frame_with_a_nonzero_verdict_is_never_used(events: list[tuple]) -> None:
    # Run A gets the faulty frames; run B the same cycles without every frame A rejected.
    # Corrupting, repeating, truncating and inserting frames is then the same as losing them.
    by_cycle: dict[int, list[tuple]] = {}
    for e in events:
        by_cycle.setdefault(e[1], []).append(e)

    def faulty(n: int, frames: list[Frame]) -> list[tuple[Frame, bool]]:
        # entries [frame, genuine, index of the original frame or -1]
        out: list[list] = [[f, True, k] for k, f in enumerate(frames)]
        # Corrupt and truncate first, then duplicate: a copy of an intact frame is a repetition,
        # a copy of a corrupted one is corrupted too.
        order = {"corrupt": 0, "short": 0, "duplicate": 1, "garbage": 2}
        for e in sorted(by_cycle.get(n, []), key=lambda e: order[e[0]]):
            if e[0] == "garbage":
                out.insert(0, [(e[2], e[3]), False, -1])
                continue
            at = [k for k, x in enumerate(out) if x[2] == e[2]]
            if not at:
                continue
            k = at[0]
            cid, data = out[k][0]
            if e[0] in ("corrupt", "short") and not out[k][1]:
                continue  # one fault per frame (two flips of one bit would undo each other)
            if e[0] == "corrupt":
                out[k] = [(cid, flip_bits(data, [e[3]])), False, e[2]]
            elif e[0] == "short":
                out[k] = [(cid, data[: e[3]]), False, e[2]]
            elif e[0] == "duplicate":
                out.insert(k + 1, [(cid, data), False, -1])
        return [(x[0], x[1]) for x in out]

    # The frames of each cycle as sent, marked genuine or not; the core is given the contract
    # frames of them (an extended ID the node rejects itself), one verdict each, in order.
    marked: dict[int, list[tuple[Frame, bool]]] = {}

    def edit_a(n: int, frames: list[Frame]) -> list[Frame]:
        marked[n] = faulty(n, frames)
        return [f for f, _ in marked[n]]

    with lockstep(edit=edit_a, keep_results=True) as a:
        a.run(END)
    check_invariants(a)
    passed = {n: [(f, g) for f, g in fs if given_to_core(f)] for n, fs in marked.items()}
    used = {
        n: [f for (f, _), code in zip(passed[n], a.record.verdicts[n], strict=True) if code == 0]
        for n in passed
    }
    # Every faulty frame was rejected (a single flipped bit always fails the CRC) ...
    assert all(
        code != 0
        for n in passed
        for (_, genuine), code in zip(passed[n], a.record.verdicts[n], strict=True)
        if not genuine
    )

    # ... and without them the run is the same, bit for bit.
    def edit_b(n: int, frames: list[Frame]) -> list[Frame]:
        return used[n]

    with lockstep(edit=edit_b) as b:
        b.run(END)
    for name in ("id_nm", "grf_nm", "obs_nm", "command_nm", "limit_nm", "state", "fault"):
        assert getattr(a.record, name) == getattr(b.record, name), name


@SETTINGS
@given(
    st.lists(
        st.tuples(cycles, input_index, st.binary(min_size=6, max_size=6)), min_size=1, max_size=60
    )
)
def test_random_sensor_garbage_with_valid_protection(garbage: list[tuple]) -> None:
    # Random payloads with a correct CRC and counter, and (sensor frames) the SYNC echo of the
    # genuine frame: they pass the E2E check and are placed in their own sample, so only the DBC
    # range, the value tables and the plausibility checks stand between them and the filters.
    faulty = Faulty([("synced_garbage", n, i, p) for n, i, p in garbage])
    with lockstep(edit=faulty, keep_results=True) as rig:
        rig.run(END)
    check_invariants(rig)
    allowed = {VERDICT[v] for v in ("ACCEPTED", "RANGE", "SENSOR_FAULT", "IMPLAUSIBLE")}
    # The drive's frame is as old as the command it echoes (LastCommandCounter): a random echo
    # may name an old one, LATE (the drive has not taken the recent commands).
    drive_allowed = allowed | {VERDICT["LATE"]}
    for n, i, _ in garbage:
        ok = drive_allowed if i == 0 else allowed  # the plant sends its drive feedback first
        assert rig.record.verdicts[n][i] in ok


#: Cycles between two garbage frames of the echo test: more than the 15 samples an echo can
#: name, so every sample an echo names has its genuine readings.
ECHO_SPACING = 16


@SETTINGS
@given(
    st.lists(
        st.tuples(cycles, st.integers(1, 2), st.binary(min_size=6, max_size=6), st.integers(0, 15)),
        min_size=1,
        max_size=20,
    )
)
def test_random_sensor_garbage_is_placed_by_the_sync_it_echoes(garbage: list[tuple]) -> None:
    # A sensor frame replaced by a random payload with a correct CRC and alive counter and a
    # random SYNC echo (15: none). Decoded first (a value out of its DBC range: RANGE); then the
    # echo places it: in its own sample it meets the sensor-fault and plausibility checks; an
    # echo of an earlier sample (which has its reading) is REPEATED; no echo, WRONG_SEQUENCE.
    events: list[tuple] = []
    for e in sorted(garbage):
        if not events or e[0] >= events[-1][0] + ECHO_SPACING:
            events.append(e)
    by_cycle = {e[0]: e for e in events}
    sent: dict[int, tuple[Frame, int]] = {}

    def edit_a(n: int, frames: list[Frame]) -> list[Frame]:
        if n not in by_cycle:
            return frames
        _, i, payload, echo = by_cycle[n]
        cid, data = frames[i]
        own = int(_core.wire_decode(cid, data)["SyncCounter"])
        signal = wire.message(cid).get_signal_by_name("SyncCounter")
        word = int.from_bytes(data[:2] + payload, "little")
        word &= ~(((1 << signal.length) - 1) << signal.start)
        word |= echo << signal.start
        frame = (cid, _core.wire_protect(cid, data[1] & 0x0F, word.to_bytes(8, "little")))
        sent[n] = (frame, own)
        return [frame if k == i else f for k, f in enumerate(frames)]

    with lockstep(edit=edit_a, keep_results=True) as a:
        a.run(END)
    check_invariants(a)
    placed = {VERDICT[v] for v in ("ACCEPTED", "SENSOR_FAULT", "IMPLAUSIBLE")}
    for n, i, _, echo in events:
        (cid, data), own = sent[n]
        try:
            _core.wire_decode(cid, data)
        except orthosis.FrameError:
            expected = {VERDICT["RANGE"]}
        else:
            if echo == 15:
                expected = {VERDICT["WRONG_SEQUENCE"]}
            elif echo == own:
                expected = placed
            else:
                expected = {VERDICT["REPEATED"]}
        assert a.record.verdicts[n][i] in expected, (n, i, echo, own)

    # A frame that was not placed is never used: without those frames the run is the same, bit
    # for bit (a placed one, even invalid, makes its sample complete: it stays).
    def edit_b(n: int, frames: list[Frame]) -> list[Frame]:
        if n not in by_cycle:
            return frames
        i = by_cycle[n][1]
        if a.record.verdicts[n][i] in placed:
            return [sent[n][0] if k == i else f for k, f in enumerate(frames)]
        return [f for k, f in enumerate(frames) if k != i]

    with lockstep(edit=edit_b) as b:
        b.run(END)
    for name in ("id_nm", "grf_nm", "obs_nm", "command_nm", "limit_nm", "state", "fault"):
        assert getattr(a.record, name) == getattr(b.record, name), name


@settings(max_examples=400, deadline=None, derandomize=True)
@given(any_id, byte_strings)
def test_decoder_fuzz_random_ids_and_bytes(can_id: int, data: bytes) -> None:
    # Any ID, any length 0..64: a FrameError or a dict of finite numbers, nothing else.
    try:
        sig = _core.wire_decode(can_id, data)
    except orthosis.FrameError:
        return
    assert len(data) == 8
    assert all(math.isfinite(float(v)) for v in sig.values())


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.tuples(any_id, byte_strings), min_size=0, max_size=40))
def test_one_cycle_of_arbitrary_frames_never_raises(frames: list[tuple[int, bytes]]) -> None:
    core = orthosis.NodeCore()
    res = core.cycle(0, frames)
    assert len(res.verdicts) == len(frames)
    assert math.isfinite(res.command_nm) and res.command_nm == 0.0
    assert sum(core.verdict_counts().values()) == len(frames)
    if len(frames) > 32:
        assert set(res.verdicts[32:]) == {orthosis.NodeCore.VERDICTS.index("OVERFLOW")}
