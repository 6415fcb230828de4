"""The estimator node (orthosis.node): any python-can bus, bad frames, bus errors, deadlines, logs.

The node is run here on buses of the test's own (``can.BusABC`` subclasses), on the rig's simulated
lockstep clock where the result must be exact, and on the wall clock where only timing with
margins for a shared 2-core machine is asserted.
"""

from __future__ import annotations

import collections
import heapq
import json
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from hil.clock import LockstepClock

import orthosis
from orthosis import _core, wire
from orthosis.errors import ConfigError
from orthosis.node import (
    DurationHistogram,
    EstimatorNode,
    FrameLog,
    WallClock,
    frames_of,
)
from orthosis.sim.runner import sense, simulate_truth
from orthosis.sim.scenarios import load_scenario

ENCODER, INSOLE, DRIVE = (wire.frame_id(n) for n in ("JointEncoder", "Insole", "DriveFeedback"))
COMMAND, STATUS = wire.frame_id("KneeTorqueCommand"), wire.frame_id("EstimatorStatus")


class ScriptBus(can.BusABC):
    """The test's own bus: frames are queued per cycle by the test, sends are collected.

    ``recv`` returns the queued frames in order and then None, as a bus with nothing more to
    deliver does; it can be told to raise receive and send errors every ``fail_every`` calls.
    """

    def __init__(self, fail_every: int = 0) -> None:
        self.queue: collections.deque[can.Message] = collections.deque()
        self.sent: list[can.Message] = []
        self.fail_every = fail_every
        self.calls = 0
        super().__init__(channel="script")

    def _maybe_fail(self, what: str) -> None:
        self.calls += 1
        if self.fail_every and self.calls % self.fail_every == 0:
            raise can.CanOperationError(f"scripted {what} failure")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._maybe_fail("receive")
        if self.queue:
            return self.queue.popleft(), False
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._maybe_fail("send")
        self.sent.append(msg)


def _sensor_frames(n_cycles: int) -> list[list[can.Message]]:
    """Encode the noise scenario's first cycles (feedback, encoder, insole frames)."""
    sc = load_scenario("noise")
    samples = sense(sc, simulate_truth(sc)).samples[:n_cycles]
    out = []
    for n, s in enumerate(samples):
        c = wire.alive_counter(n)
        feedback = _core.wire_encode(
            "DriveFeedback",
            {"DriveState": "ENABLED", "MotorTorque": 0.0, "LastCommandCounter": 15},
            c,
        )
        out.append(
            [
                can.Message(arbitration_id=can_id, is_extended_id=False, data=data)
                for can_id, data in [(DRIVE, feedback), *wire.sample_frames(s, c)]
            ]
        )
    return out


@pytest.fixture(scope="module")
def frames_600() -> list[list[can.Message]]:
    return _sensor_frames(600)


def _config() -> orthosis.NodeConfig:
    return orthosis.NodeConfig(estimator=load_scenario("noise").estimator_config())


def test_node_on_a_bus_of_its_own_matches_the_core(frames_600: list[list[can.Message]]) -> None:
    bus = ScriptBus()
    node = EstimatorNode(bus, _config(), clock=LockstepClock(1000))
    reference = orthosis.NodeCore(_config())
    reference_first = reference.sync_frame()
    expected = []
    for n, frames in enumerate(frames_600):
        bus.queue.extend(frames)
        node.run_cycle(n)
        expected.append(
            bytes(reference.cycle(n, [(m.arbitration_id, bytes(m.data)) for m in frames]).command)
        )
    bus.shutdown()
    commands = [m for m in bus.sent if m.arbitration_id == COMMAND]
    status = [m for m in bus.sent if m.arbitration_id == STATUS]
    # One command per cycle, sent as the next cycle's SYNC (the first an OFF command), and a
    # status every tenth: exactly what the core gave, bit for bit.
    assert [bytes(m.data) for m in commands] == [bytes(reference_first), *expected[:-1]]
    assert len(status) == 60
    h = node.history.arrays()
    assert h["cycle"].tolist() == list(range(600))
    assert h["complete"].all() and not h["late"].any()
    assert node.frames_received == 1800 and node.frames_rejected == 0
    # After the 250-cycle start-up the node assists (the noise scenario sits still until 0.5 s).
    assert set(h["state"][300:]) == {"ASSIST"}
    # The last command sent is the SYNC of the last cycle: the command of the one before.
    decoded = _core.wire_decode(COMMAND, bytes(commands[-1].data), choices=True)
    assert decoded["Mode"] == "ASSIST"
    assert decoded["KneeTorqueSetpoint"] == pytest.approx(h["command_nm"][-2], abs=0.005)


def test_bad_frames_never_raise_and_are_counted(frames_600: list[list[can.Message]]) -> None:
    rng = np.random.default_rng(7)
    bus = ScriptBus()
    node = EstimatorNode(bus, _config(), clock=LockstepClock(1000))
    bad_total = 0
    for n, frames in enumerate(frames_600[:300]):
        junk = []
        for _ in range(int(rng.integers(0, 4))):
            length = int(rng.integers(0, 9))
            junk.append(
                can.Message(
                    arbitration_id=int(rng.choice([ENCODER, INSOLE, DRIVE, COMMAND, 0x7FF, 0x123])),
                    is_extended_id=False,
                    data=rng.integers(0, 256, length, dtype=np.uint8).tobytes(),
                )
            )
        junk.append(
            can.Message(arbitration_id=ENCODER, is_remote_frame=True, dlc=8, is_extended_id=False)
        )
        junk.append(
            can.Message(arbitration_id=ENCODER, is_extended_id=True, data=bytes(frames[1].data))
        )
        junk.append(can.Message(is_error_frame=True))
        bad_total += len(junk)
        # Garbage first: the cycle's good frames still come after it.
        bus.queue.extend(junk + frames)
        node.run_cycle(n)
    bus.shutdown()
    h = node.history.arrays()
    assert h["cycle"].size == 300
    assert sum(1 for m in bus.sent if m.arbitration_id == COMMAND) == 300
    # Every junk frame is rejected; a random 8-byte frame passes a CRC-8 check with probability
    # 1/256 only, and then its counter and range checks too: allow none of them through here.
    assert node.frames_rejected == bad_total
    assert np.all(np.isfinite(h["command_nm"]))
    assert np.all(np.abs(h["command_nm"]) <= 120.0)


def test_bus_errors_are_counted_not_raised(frames_600: list[list[can.Message]]) -> None:
    bus = ScriptBus(fail_every=7)
    node = EstimatorNode(bus, _config(), clock=LockstepClock(1000))
    for n, frames in enumerate(frames_600[:100]):
        bus.queue.extend(frames)
        node.run_cycle(n)
    bus.shutdown()
    assert node.errors["recv"] > 0 and node.errors["send"] > 0
    assert len(node.history) == 100
    # A failed send is a cycle without a command: it counts as a deadline miss.
    assert int(node.history.arrays()["late"].sum()) == sum(
        1 for m in range(100) if node.history.send_ns[m] == 0
    )


def test_configuration_errors() -> None:
    bus = ScriptBus()
    with pytest.raises(ConfigError, match="close_guard_us"):
        EstimatorNode(bus, _config(), clock=LockstepClock(1000), close_guard_us=1000)
    with pytest.raises(ConfigError, match="period"):
        EstimatorNode(bus, _config(), clock=LockstepClock(500))
    with pytest.raises(ConfigError, match="NodeCore or a NodeConfig"):
        EstimatorNode(bus, object())
    with pytest.raises(ConfigError, match="suffix"):
        FrameLog("run.txt")
    bus.shutdown()


class SilentBus(can.BusABC):
    """A bus on which nothing ever arrives: ``recv`` waits out its timeout (the test's own)."""

    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        super().__init__(channel="silent")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if timeout:
            time.sleep(timeout)
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


@pytest.mark.wallclock
def test_wall_clock_closes_an_incomplete_cycle_before_its_deadline() -> None:
    bus = SilentBus()
    clock = WallClock(1000)
    node = EstimatorNode(bus, _config(), clock=clock, close_guard_us=300)
    node.run(cycles=500, realtime=True)
    bus.shutdown()
    h = node.history.arrays()
    send_us = (h["send_ns"] - clock.t0_ns) / 1000.0 - h["cycle"] * 1000.0
    # Every cycle waits for its inputs until t_n + 700 us, then sends: never before the close
    # time, and (with margins for a loaded machine) most of them before the deadline.
    assert np.all(send_us >= 700.0 - 1.0)
    assert np.median(send_us) < 950.0
    assert np.mean(h["late"]) <= 0.10
    assert sum(1 for m in bus.sent if m.arbitration_id == COMMAND) == 500


@pytest.mark.parametrize("deferred", [True, False])
def test_frame_log_counts_and_directions(
    tmp_path: Path, deferred: bool, frames_600: list[list[can.Message]]
) -> None:
    path = tmp_path / f"node-{deferred}.blf"
    log = FrameLog(path, deferred=deferred)
    bus = ScriptBus()
    node = EstimatorNode(bus, _config(), clock=LockstepClock(1000), listeners=[log])
    for n, frames in enumerate(frames_600[:50]):
        bus.queue.extend(frames)
        node.run_cycle(n)
    log.stop()
    bus.shutdown()
    back = list(can.LogReader(str(path)))
    assert log.received == node.frames_received == 150
    assert log.sent == node.frames_sent == 55
    assert sum(m.is_rx for m in back) == 150
    assert sum(not m.is_rx for m in back) == 55
    assert [bytes(m.data) for m in back if not m.is_rx][:1] == [bytes(bus.sent[0].data)]
    assert frames_of(m for m in back if m.is_rx)[:3] == [
        (m.arbitration_id, bytes(m.data)) for m in frames_600[0]
    ]


def test_orthosis_node_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import orthosis.node_cli  # noqa: F401  (registers the subcommand)
    from orthosis.cli import main

    path = tmp_path / "node.log"
    channel = f"test-node-{uuid.uuid4().hex[:8]}"
    status = main(
        [
            "node",
            "--interface",
            "virtual",
            "--channel",
            channel,
            "--cycles",
            "100",
            "--no-sync",
            "--log",
            str(path),
            "--json",
        ]
    )
    assert status == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["cycles"] == 100
    assert doc["frames"] == {"received": 0, "rejected": 0, "sent": 110}
    back = list(can.LogReader(str(path)))
    assert len(back) == 110 and not any(m.is_rx for m in back)
    # No input at all: the node stays in INIT and commands zero torque.
    assert doc["states"] == {"INIT": 100}
    assert main(["node", "--interface", "virtual", "--channel", channel, "--cycles", "0"]) == 2


def test_sync_follows_the_arrival_phase() -> None:
    # The phase filter, fed synthetic arrival offsets (us after t_n): a slow drift moves the
    # origin once it exceeds the tolerance, a stall is left out, a lasting jump is re-acquired.
    bus = ScriptBus()
    clock = WallClock(1000, t0_ns=0)
    node = EstimatorNode(bus, _config(), clock=clock, sync=True)
    for k in range(400):
        node.phase.follow(50.0 + 0.5 * k)  # the sender's clock runs 500 ppm slow
    assert node.resyncs >= 1
    assert clock.t0_ns != 0
    moved_us = clock.t0_ns / 1000.0
    assert 100.0 < moved_us < 200.0 * node.resyncs
    before = (node.resyncs, clock.t0_ns, node.phase_us)
    node.phase.follow(3000.0)  # a 3 ms stall: an outlier, ignored
    assert (node.resyncs, clock.t0_ns, node.phase_us) == before
    for _ in range(60):  # the sender restarted 400 us later: re-acquired, origin follows
        node.phase.follow(450.0 + node.phase_us - before[2])
    assert node.resyncs > before[0]
    bus.shutdown()


def test_sync_waits_for_the_first_input_frame(frames_600: list[list[can.Message]]) -> None:
    bus = ScriptBus()
    clock = WallClock(1000)
    node = EstimatorNode(bus, _config(), clock=clock, sync=True)
    # Junk and a non-input frame before the first input frame do not start the cycles.
    bus.queue.append(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"12345678"))
    bus.queue.extend(frames_600[0])
    start = time.perf_counter_ns()
    node.run(cycles=1)
    assert clock.t0_ns is not None and clock.t0_ns >= start - 50_000
    # The frame that set the origin is cycle 0's, with the two that followed it.
    h = node.history.arrays()
    assert h["rx"].tolist() == [3] and h["complete"].tolist() == [True]
    with pytest.raises(ConfigError, match="sync needs a WallClock"):
        EstimatorNode(bus, _config(), clock=LockstepClock(1000), sync=True)
    bus.shutdown()


def test_duration_histogram_percentiles() -> None:
    rng = np.random.default_rng(3)
    values = rng.exponential(20.0, 100_000)
    hist = DurationHistogram()
    for v in values:
        hist.add(float(v))
    exact = np.percentile(values, [50.0, 99.0, 99.9])
    got = [hist.percentile(p) for p in (50.0, 99.0, 99.9)]
    # To the bin width (0.1 us) plus the rank rounding of a 100 000-sample percentile.
    assert got == pytest.approx(exact, abs=0.25)
    assert hist.summary()["max"] == values.max()
    assert np.isnan(DurationHistogram().percentile(50.0))


class TimedBus(can.BusABC):
    """The test's own bus on the lockstep clock: each frame can be received from its time on.

    ``recv`` returns the earliest frame that is due at the clock's ``now_us()`` (in the order the
    test queued them), else None at once, as a bus with nothing (yet) to deliver does.
    """

    def __init__(self, clock: LockstepClock) -> None:
        self.clock = clock
        self.pending: list[tuple[int, int, can.Message]] = []
        self.sent: list[can.Message] = []
        super().__init__(channel="timed")

    def at(self, t_us: int, msg: can.Message) -> None:
        heapq.heappush(self.pending, (t_us, len(self.sent) + 10**6 + len(self.pending), msg))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.pending and self.pending[0][0] <= self.clock.now_us():
            return heapq.heappop(self.pending)[2], False
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


class SendTimes(can.Listener):
    """Records the clock's time at every frame the node sends."""

    def __init__(self, clock: LockstepClock) -> None:
        self.clock = clock
        self.us: list[int] = []

    def on_message_received(self, msg: can.Message) -> None:
        if not msg.is_rx:
            self.us.append(self.clock.now_us())


def _fd_copy(msg: can.Message) -> can.Message:
    return can.Message(
        arbitration_id=msg.arbitration_id, is_extended_id=False, is_fd=True, data=bytes(msg.data)
    )


def test_an_fd_frame_with_an_input_id_neither_ends_the_wait_nor_reaches_the_core(
    frames_600: list[list[can.Message]],
) -> None:
    # Issue 10, item 7: the node's wait for its inputs and its input list for the core disagreed
    # on FD frames. In cycle K an FD copy of the encoder frame arrives at t_K, the classic
    # encoder frame 400 us later (before the 700 us close time). The FD frame is not a contract
    # frame: the cycle waits on for the classic one, which the core gets in cycle K (before the
    # fix, the FD frame ended the wait at t_K, cycle K had no encoder frame and the classic one
    # went into cycle K + 1).
    k = 300
    clock = LockstepClock(1000)
    bus = TimedBus(clock)
    node = EstimatorNode(bus, _config(), clock=clock)
    reference = orthosis.NodeCore(_config())
    expected = []
    for n, (drv, enc, ins) in enumerate(frames_600[: k + 20]):
        t = n * 1000
        if n == k:
            for msg in (drv, _fd_copy(enc), ins):
                bus.at(t, msg)
            bus.at(t + 400, enc)
        else:
            for msg in (drv, enc, ins):
                bus.at(t, msg)
        node.run_cycle(n)
        classic = [(m.arbitration_id, bytes(m.data)) for m in (drv, enc, ins)]
        expected.append(bytes(reference.cycle(n, classic).command))
    bus.shutdown()
    h = node.history.arrays()
    assert h["complete"].all()
    assert h["rx"][k] == 4 and h["rx"][k + 1] == 3
    assert h["rejected"][k] == 1 and h["rejected"].sum() == 1  # the FD frame, by the node
    assert h["inputs_valid"][k].tolist() == [True, True, True]
    # The core got exactly the classic frames of every cycle: the same commands, bit for bit.
    assert [bytes(c) for c in h["commands"]] == expected


@pytest.mark.parametrize("required", [False, True])
def test_a_node_without_a_drive_does_not_wait_for_drive_feedback(
    frames_600: list[list[can.Message]], required: bool
) -> None:
    # Issue 10, item 7: require_drive_feedback=False is read from the NodeConfig (it was always
    # taken as True). On a bus without a drive, the node closes each cycle as soon as the encoder
    # and insole frames are in (its status goes out at t_n); a node that requires the feedback
    # waits for it until the close time t_n + 700 us in every cycle. Either sends its SYNC (the
    # previous command) at t_n.
    clock = LockstepClock(1000)
    bus = TimedBus(clock)
    config = orthosis.NodeConfig(
        estimator=load_scenario("noise").estimator_config(), require_drive_feedback=required
    )
    sends = SendTimes(clock)
    node = EstimatorNode(bus, config, clock=clock, listeners=[sends])
    assert (DRIVE in node.input_ids) is required
    for n, (_, enc, ins) in enumerate(frames_600):
        bus.at(n * 1000, enc)
        bus.at(n * 1000, ins)
        node.run_cycle(n)
    bus.shutdown()
    h = node.history.arrays()
    sent = zip(sends.us, bus.sent, strict=True)
    sent = list(sent)
    commands_at = [t for t, m in sent if m.arbitration_id == COMMAND]
    status_at = [t for t, m in sent if m.arbitration_id == STATUS]
    assert len(commands_at) == 600 and not h["late"].any()
    assert commands_at == [n * 1000 for n in range(600)]
    if required:
        assert not h["complete"].any()
        assert status_at == [n * 1000 + 700 for n in range(0, 600, 10)]
        assert h["state"][-1] == "SAFE_STOP" and h["fault"][-1] == "DRIVE_TIMEOUT"
    else:
        assert h["complete"].all()
        assert status_at == [n * 1000 for n in range(0, 600, 10)]
        assert set(h["state"][300:]) == {"ASSIST"}
