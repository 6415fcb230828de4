"""The CAN soft-HIL rig (issue 4): accuracy over the wire, logs, replay, sidecar, assist, timing.

Lockstep runs are deterministic and asserted exactly or against the issue's bounds; wall-clock
runs assert only with margins that hold on a shared 2-core machine (the real figures go to the
benchmark).
"""

from __future__ import annotations

import io
import json
import math
import re
from contextlib import redirect_stdout
from pathlib import Path

import can
import hil.faults
import numpy as np
import pytest
from hil.__main__ import main as hil_main
from hil.faults import FAULT_HELP, FAULT_KINDS, parse_fault
from hil.plant import Drive, DriveParams
from hil.recorder import read_log, read_sidecar, sidecar_path
from hil.replay import replay
from hil.runner import RigConfig, RunResult, hf_ratio, run

from orthosis import _core, wire
from orthosis.errors import ConfigError, LogError
from orthosis.sim.scenarios import SCENARIO_NAMES

pytestmark = pytest.mark.hil

INSOLE = wire.frame_id("Insole")


@pytest.fixture(scope="module", params=SCENARIO_NAMES)
def open_loop(request: pytest.FixtureRequest) -> RunResult:
    return run(RigConfig(scenario=request.param))


def test_lockstep_over_the_wire_meets_the_accuracy_bounds(open_loop: RunResult) -> None:
    # Issue 4 item 1: each estimator's RMSE over the wire within 0.05 N m of its offline RMSE,
    # and the RMS difference between the wire and offline estimates below 0.25 N m.
    assert open_loop.cycles == 3001
    for name, a in open_loop.accuracy().items():
        assert a["rmse_difference_nm"] < 0.05, name
        assert a["rms_difference_nm"] < 0.25, name
    doc = open_loop.to_json()
    assert doc["frames"] == {"sent": 9003, "received": 9003, "rejected": 0}
    assert doc["deadline_misses"] == 0 and doc["max_consecutive_misses"] == 0
    # Four 8-byte frames per millisecond plus the 100 Hz status: 4.1 * 111 bits and 4.1 * 135
    # bits per ms at 1 Mbit/s, as DESIGN.md section 7 computes.
    frames = 9003 + 3001 + 301
    assert doc["bus_load_pct"]["nominal"] == pytest.approx(100 * frames * 111 / 3.001e6)
    assert doc["bus_load_pct"]["worst_case"] == pytest.approx(100 * frames * 135 / 3.001e6)


def test_json_output_has_exactly_the_keys_of_the_issue() -> None:
    out = io.StringIO()
    with redirect_stdout(out):
        assert hil_main(["run", "--scenario", "noise", "--json"]) == 0
    doc = json.loads(out.getvalue())
    assert set(doc) == {
        "cycles",
        "deadline_misses",
        "max_consecutive_misses",
        "latency_us",
        "cycle_call_us",
        "bus_load_pct",
        "frames",
        "estimators",
        "assist",
        "samples",
        "estimate_age_cycles",
        "states",
        "faults_raised",
        "wire_vs_decoded_max_nm",
    }
    assert doc["samples"] == {"stepped": 3001, "late_rejected": 0, "lost": 0}
    assert doc["estimate_age_cycles"] == {"p50": 0.0, "p99": 0.0, "max": 0.0}
    assert doc["states"] == {"STANDBY": 249, "ASSIST": 2752} and doc["faults_raised"] == []
    assert set(doc["wire_vs_decoded_max_nm"]) == {"ID", "GRF", "OBS"}
    assert all(v <= 1e-9 for v in doc["wire_vs_decoded_max_nm"].values())
    for key in ("latency_us", "cycle_call_us"):
        assert set(doc[key]) == {"p50", "p99", "p999", "max"}
        assert 0.0 < doc[key]["p50"] <= doc[key]["p99"] <= doc[key]["p999"] <= doc[key]["max"]
    assert set(doc["bus_load_pct"]) == {"nominal", "worst_case"}
    assert set(doc["frames"]) == {"sent", "received", "rejected"}
    assert set(doc["estimators"]) == {"ID", "GRF", "OBS"}
    assert set(doc["estimators"]["OBS"]) == {
        "rmse_nm",
        "seated_mean_nm",
        "standing_mean_nm",
        "peak_error_nm",
        "lag_ms",
        "noise_std_nm",
    }
    assert set(doc["assist"]) == {
        "ratio",
        "source",
        "wearer_peak_nm",
        "wearer_peak_unassisted_nm",
        "motor_peak_nm",
        "max_tracking_error_deg",
        "hf_ratio",
    }


@pytest.fixture(scope="module")
def faulty_logged(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[RunResult, Path]]:
    out = {}
    faults = tuple(parse_fault(f) for f in ("drop:0.05", "corrupt:0.01", "repeat:encoder:0.01"))
    for fmt in ("blf", "asc", "log"):
        path = tmp_path_factory.mktemp("hil") / f"run.{fmt}"
        res = run(RigConfig(scenario="cop-step", closed_loop=True, faults=faults, log_path=path))
        out[fmt] = (res, path)
    return out


@pytest.mark.parametrize("fmt", ["blf", "asc", "log"])
def test_the_log_holds_every_frame_received_and_sent(
    faulty_logged: dict[str, tuple[RunResult, Path]], fmt: str
) -> None:
    res, path = faulty_logged[fmt]
    messages = read_log(path)
    rx = [m for m in messages if m.is_rx]
    tx = [m for m in messages if not m.is_rx]
    assert len(rx) == res.frames_received
    assert len(tx) == res.node_frames_sent == res.cycles + math.ceil(res.cycles / 10)
    # The faults changed what arrived: frames were dropped and repeated, some rejected.
    assert res.frames_received != res.frames_sent
    assert res.frames_rejected > 0
    # Each cycle's SYNC is the previous cycle's command (the first an OFF command); the last
    # cycle's command is never sent.
    commands = [bytes(m.data) for m in tx if m.arbitration_id == wire.frame_id("KneeTorqueCommand")]
    assert commands[1:] == list(res.history["commands"])[:-1]
    assert commands[0] == bytes(_core.NodeCore().sync_frame())


@pytest.mark.parametrize("fmt", ["blf", "asc", "log"])
def test_lockstep_replay_gives_identical_commands(
    faulty_logged: dict[str, tuple[RunResult, Path]], fmt: str
) -> None:
    res, path = faulty_logged[fmt]
    out = replay(path)
    assert out.cycles == res.cycles
    assert out.identical
    assert out.commands == list(res.history["commands"])[:-1]


def test_replay_of_a_run_with_overruns_is_identical(tmp_path: Path) -> None:
    # Slow core calls (the overrun fault, simulated time) stop the node; the sidecar records
    # which calls were slow, so the replay reports the same durations and stops the same way.
    path = tmp_path / "overrun.blf"
    faults = (parse_fault("overrun=800us@1s+6ms"),)
    res = run(RigConfig(scenario="cop-step", faults=faults, duration_s=1.2, log_path=path))
    assert res.injected == {"overrun=800us@1s+6ms": 6}
    assert res.history["fault"][1005] == "OVERRUN" and res.history["state"][1004] == "ASSIST"
    slow = [[n, 800.0] for n in range(1000, 1006)]
    assert read_sidecar(path)["clock"]["overrun_calls_us"] == slow
    assert replay(path).identical
    # Without the slow calls the replay differs.
    doc = read_sidecar(path)
    doc["clock"]["overrun_calls_us"] = []
    sidecar_path(path).write_text(json.dumps(doc))
    assert not replay(path).identical


def test_replay_detects_a_different_node(
    faulty_logged: dict[str, tuple[RunResult, Path]], tmp_path: Path
) -> None:
    # The comparison can fail: the same log replayed with another assist ratio differs.
    _, path = faulty_logged["blf"]
    copy = tmp_path / "other.blf"
    copy.write_bytes(path.read_bytes())
    doc = read_sidecar(path)
    doc["parameters"]["node_config_kwargs"]["assist_ratio"] = 0.8
    sidecar_path(copy).write_text(json.dumps(doc))
    out = replay(copy)
    assert not out.identical
    assert len(out.command_mismatches) > 1000


def test_the_sidecar_describes_the_run(faulty_logged: dict[str, tuple[RunResult, Path]]) -> None:
    res, path = faulty_logged["blf"]
    doc = read_sidecar(path)
    assert doc["scenario"]["name"] == "cop-step"
    assert doc["scenario"]["table"] == res.scenario.table
    assert doc["seed"] == res.scenario.seed
    assert doc["dbc_sha256"] == wire.dbc_sha256()
    rev = doc["git"]["revision"]
    assert rev is None or re.fullmatch(r"[0-9a-f]{40}", rev)
    assert set(doc["versions"]) >= {"orthosis", "python", "python-can", "numpy", "cantools"}
    assert doc["versions"]["python-can"] == can.__version__
    assert doc["clock"]["kind"] == "lockstep" and doc["clock"]["dt_us"] == 1000
    rig = doc["parameters"]["rig"]
    assert rig["closed_loop"] is True and rig["assist_ratio"] == 0.5 and rig["source"] == "OBS"
    assert [f["text"] for f in rig["faults"]] == [
        "drop:0.05",
        "corrupt:0.01",
        "repeat:encoder:0.01",
    ]
    assert doc["parameters"]["node_config"]["assist_ratio"] == 0.5
    assert doc["log"] == {
        "file": "run.blf",
        "format": "blf",
        "received": res.frames_received,
        "sent": res.node_frames_sent,
        "frames": res.frames_received + res.node_frames_sent,
    }
    assert doc["cycles"] == res.cycles
    assert doc["summary"]["frames"]["received"] == res.frames_received


def test_a_truncated_or_missing_log_is_reported(
    faulty_logged: dict[str, tuple[RunResult, Path]], tmp_path: Path
) -> None:
    for fmt in ("blf", "asc"):
        _, path = faulty_logged[fmt]
        cut = tmp_path / f"cut.{fmt}"
        data = path.read_bytes()
        cut.write_bytes(data[: len(data) // 2])
        sidecar_path(cut).write_bytes(sidecar_path(path).read_bytes())
        with pytest.raises(LogError):
            replay(cut)
    with pytest.raises(LogError, match="no such log"):
        read_log(tmp_path / "absent.blf")
    with pytest.raises(LogError, match="sidecar"):
        replay(tmp_path / "absent.blf")


def test_silence_on_a_schedule_removes_exactly_its_frames() -> None:
    res = run(RigConfig(scenario="noise", faults=(parse_fault("silence:insole@1.2s+30ms"),)))
    assert res.injected == {"silence:insole@1.2s+30ms": 30}
    assert res.frames_received == res.frames_sent - 30
    # Samples 1200..1229 have no insole reading; it is valid just before and just after. The node
    # steps each of those samples once it leaves the delay horizon (H cycles after its SYNC).
    default_h = _core.NodeConfig().delay_horizon_cycles
    h = res.config.node_kwargs().get("delay_horizon_cycles", default_h)
    insole_valid = {s: inputs[2] for s, _c, inputs, _nm, _ok in res.history["stepped"]}
    assert not any(insole_valid[k] for k in range(1200, 1230))
    assert all(insole_valid[k] for k in range(1190, 1200)) and insole_valid[1230]
    # While the insole is silent the newest stepped sample is h cycles old: the node waits h
    # cycles for each reading before it steps the sample without it; then it is back to 0.
    assert set(res.history["age"][1200 + h : 1230]) == {h}
    assert set(res.history["age"][1240:1300]) == {0}
    assert res.samples() == {"stepped": res.cycles, "late_rejected": 0, "lost": 30}


def test_random_faults_are_deterministic_and_at_their_rate() -> None:
    faults = (parse_fault("drop:0.05"),)
    a = run(RigConfig(scenario="noise", faults=faults))
    b = run(RigConfig(scenario="noise", faults=faults))
    dropped = a.injected["drop:0.05"]
    # Binomial(9003, 0.05): mean 450, sigma 20.7; 5 sigma either side.
    assert abs(dropped - 450.15) < 5 * 20.7
    assert a.frames_received == 9003 - dropped
    assert b.injected == a.injected
    assert list(a.history["commands"]) == list(b.history["commands"])


def test_fault_grammar() -> None:
    f = parse_fault("silence:insole@1.2s+30ms")
    assert (f.kind, f.target, f.start_us, f.length_us) == ("silence", INSOLE, 1_200_000, 30_000)
    f = parse_fault("drop:0.05")
    assert (f.kind, f.target, f.rate, f.burst, f.start_us) == ("drop", None, 0.05, 1, None)
    f = parse_fault("delay=3ms:encoder:0.02*4")
    assert (f.value, f.target, f.rate, f.burst) == ("3ms", wire.frame_id("JointEncoder"), 0.02, 4)
    f = parse_fault("masquerade=0x123:0x100@2s")
    assert (f.value, f.target, f.start_us, f.length_us) == ("0x123", 0x100, 2_000_000, None)
    f = parse_fault("set=ToeNormalForce=700,DriveState=FAULT@1s")
    assert (f.kind, f.value, f.target) == ("set", "ToeNormalForce=700,DriveState=FAULT", None)
    f = parse_fault("drift=KneeFlexion-0.5/s:encoder@1s+700ms")
    assert (f.kind, f.start_us, f.length_us) == ("drift", 1_000_000, 700_000)
    f = parse_fault("overrun=800us@999ms")
    assert (f.kind, f.value, f.target, f.start_us) == ("overrun", "800us", None, 999_000)
    # Every kind is documented: in the module's tables and in the command line's help.
    assert all(f"\n{k} " in hil.faults.__doc__ for k in FAULT_KINDS)  # type: ignore[operator]
    assert all(re.search(rf"\b{k}\b", FAULT_HELP) for k in FAULT_KINDS)
    for bad, message in [
        ("explode:0.1", "unknown kind"),
        ("drop:1.5", "outside"),
        ("drop", "needs :RATE"),
        ("silence:insole@1.2", "unit"),
        ("drop:toe:0.1", "unknown target"),
        ("reorder=3:0.1", "takes no value"),
        ("masquerade=0x900:0.1", "11-bit"),
        ("set:insole@1s", "needs a value"),
        ("set=AnkleAngle=1.0:insole@1s", "no signal 'AnkleAngle'"),
        ("set=DriveState=BROKEN@1s", "no label 'BROKEN'"),
        ("set=AnkleAngle=nan@1s", "no label .nan."),
        ("set=AnkleAngle=-inf@1s", "expected set=SIGNAL=V"),
        ("offset=AnkleAngle*2@1s", "expected offset=SIGNAL"),
        ("drift=KneeFlexion+2:encoder@1s", "expected drift=SIGNAL"),
        ("send=KneeTorque@1s", "unknown target"),
        ("send=EStop,EStopSource=HOLD@1s", "no label 'HOLD'"),
        ("overrun=800:0.1", "unit"),
        ("overrun=800us:encoder@1s", "core calls, not a frame"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_fault(bad)


#: A random-rate example of every fault kind (the kinds that need a value with one).
RATE_EXAMPLES = {
    "set": "set=InsoleFault=1:0.02",
    "offset": "offset=AnkleAngle+0.01:0.02",
    "drift": "drift=KneeFlexion+1/s:0.02",
    "send": "send=TorqueLimitRequest,TorqueLimitRequested=100:drive:0.02",
    "overrun": "overrun=600us:0.02",
}


def test_every_fault_kind_runs_without_raising() -> None:
    faults = tuple(parse_fault(RATE_EXAMPLES.get(k, f"{k}:0.02")) for k in FAULT_KINDS)
    res = run(RigConfig(scenario="cop-step", closed_loop=True, faults=faults, duration_s=1.0))
    assert res.cycles == 1001
    assert all(v > 0 for v in res.injected.values()), res.injected
    cmd = res.history["command_nm"]
    assert np.all(np.isfinite(cmd)) and np.all(np.abs(cmd) <= 120.0)


def test_hf_ratio_of_known_signals() -> None:
    t = np.arange(3001) * 1e-3
    slow = np.sin(2 * np.pi * t / 3.0)
    fast = 0.05 * np.sin(2 * np.pi * 100.0 * t)
    # RMS of the 100 Hz part over the RMS of the sum: 0.05 / sqrt(1 + 0.05^2).
    assert hf_ratio(slow + fast, 1e-3) == pytest.approx(0.05 / math.sqrt(1.0025), rel=2e-3)
    assert hf_ratio(slow, 1e-3) < 1e-3


@pytest.mark.parametrize("ratio", [0.5, 1.0])
def test_assist_is_stable_and_takes_its_share(ratio: float) -> None:
    # The noise scenario: the estimators' model is the plant's, so T^ ~ T and the wearer's share
    # is T / (1 + a). Tolerance 0.03: the OBS error at the peak (a few N m of 231 N m) and the
    # wearer's tracking error shift the peaks a little.
    res = run(RigConfig(scenario="noise", closed_loop=True, assist_ratio=ratio))
    a = res.assist()
    assert a["hf_ratio"] < 0.01
    share = a["wearer_peak_nm"] / a["wearer_peak_unassisted_nm"]
    assert share == pytest.approx(1.0 / (1.0 + ratio), abs=0.03)
    assert 200.0 < a["wearer_peak_unassisted_nm"] < 260.0
    assert a["motor_peak_nm"] == pytest.approx(ratio / (1.0 + ratio) * 231.3, rel=0.08)
    assert 0.5 < a["max_tracking_error_deg"] < 5.0
    assert set(res.history["state"][300:]) == {"ASSIST"}


def test_default_closed_loop_is_stable_with_a_neural_delay() -> None:
    res = run(RigConfig(scenario="cop-step", closed_loop=True, neural_delay_s=0.02))
    a = res.assist()
    assert a["hf_ratio"] < 0.01
    assert a["wearer_peak_nm"] < a["wearer_peak_unassisted_nm"]


@pytest.mark.slow
@pytest.mark.wallclock
def test_core_call_p999_over_100000_cycles() -> None:
    res = run(RigConfig(scenario="noise", duration_s=100.0))
    assert res.cycles == 100_001
    doc = res.to_json()
    # Below 10 % of the 1 ms period at the 99.9th percentile.
    assert doc["cycle_call_us"]["p999"] < 100.0, doc["cycle_call_us"]


@pytest.mark.wallclock
def test_paced_run_meets_its_deadlines() -> None:
    # The rig's default paced run (open loop: the plant replays the simulated sit-to-stand on the
    # wall clock). The closed loop adds the simulator's RK4 and controller to every cycle of the
    # same interpreter (about 0.7 ms of CPU per 1 ms cycle under the GIL, measured), which makes
    # the miss count a measure of the machine's load rather than of the node; its figures go to
    # the benchmark and to `make run`.
    #
    # Margin for a shared 2-core VM: up to three 5 s runs, and at least one must miss at most 2 %
    # of its deadlines. A run misses 0.2-1 % (isolated misses; measured in the full test session,
    # where a start-up that lost ~100 cycles to a garbage collection was the cause of earlier
    # failures, fixed in hil/runner.py); a stall of the whole VM can still cost tens of
    # consecutive cycles, which no node can avoid. A node that really misses its
    # deadlines fails all three. Every attempt's figures are in the assertion message.
    attempts = []
    for _ in range(3):
        res = run(RigConfig(scenario="cop-step", paced=True, closed_loop=False, duration_s=5.0))
        doc = res.to_json()
        assert doc["cycles"] == 5001
        assert doc["frames"]["received"] >= 0.98 * doc["frames"]["sent"]
        attempts.append((doc["deadline_misses"], doc["max_consecutive_misses"]))
        if doc["deadline_misses"] <= 0.02 * 5001:
            break
    assert min(m for m, _ in attempts) <= 0.02 * 5001, attempts


def _command(setpoint_nm: float, mode: str, counter: int) -> bytes:
    return _core.wire_encode(
        "KneeTorqueCommand",
        {
            "Mode": mode,
            "KneeTorqueSetpoint": setpoint_nm,
            "TorqueLimit": 120.0,
            "FaultCode": "NONE",
            "TorqueSource": "OBS",
        },
        counter,
    )


def test_drive_lag_watchdog_and_e2e() -> None:
    cmd_id = wire.frame_id("KneeTorqueCommand")
    p = DriveParams(lag_s=0.003, watchdog_s=0.005, watchdog_ramp_s=0.1, limit_nm=120.0)
    drive = Drive(p, 1e-3)
    assert drive.state == "DISABLED" and drive.feedback_signals()["LastCommandCounter"] == 15
    assert drive.receive(cmd_id, _command(60.0, "ASSIST", 0), 0)
    torques = [drive.update(k * 1000) for k in range(5)]
    # First-order lag, exact discretization: 60 (1 - exp(-k dt / lag)) after k steps.
    expected = [60.0 * (1.0 - math.exp(-(k + 1) / 3.0)) for k in range(5)]
    assert torques == pytest.approx(expected, abs=0.01)
    # A repeated frame (same counter) and a corrupted one are ignored.
    assert not drive.receive(cmd_id, _command(10.0, "ASSIST", 0), 5000)
    bad = bytearray(_command(10.0, "ASSIST", 1))
    bad[3] ^= 0x10
    assert not drive.receive(cmd_id, bytes(bad), 5000)
    assert drive.rejected == 2 and drive.target_nm == 60.0
    # No valid command for more than 5 ms: WATCHDOG, the target ramps at 120 N m / 0.1 s.
    drive.update(5000)
    assert drive.state == "ENABLED"
    drive.update(6000)
    assert drive.state == "WATCHDOG"
    assert drive.target_nm == pytest.approx(60.0 - 1.2)
    for k in range(7, 70):
        drive.update(k * 1000)
    assert drive.target_nm == 0.0
    assert abs(drive.torque_nm) < 0.5
    # A valid command ends the watchdog; OFF commands zero torque.
    assert drive.receive(cmd_id, _command(30.0, "OFF", 1), 70_000)
    assert drive.state == "ENABLED" and drive.target_nm == 0.0
    assert drive.receive(cmd_id, _command(-30.0, "ZERO_TORQUE", 2), 71_000)
    assert drive.target_nm == -30.0


def test_rig_command_line_errors_and_replay(tmp_path: Path) -> None:
    assert hil_main(["run", "--fault", "explode:0.1"]) == 2
    assert hil_main(["run", "--assist", "-1"]) == 2
    assert hil_main(["run", "--scenario", "no-such-scenario"]) == 2
    assert hil_main(["replay", str(tmp_path / "absent.blf")]) == 2
    log = tmp_path / "run.log"
    out = io.StringIO()
    with redirect_stdout(out):
        assert hil_main(["run", "--scenario", "noise", "--duration", "1", "--log", str(log)]) == 0
        assert hil_main(["replay", str(log), "--json"]) == 0
    doc = json.loads(out.getvalue()[out.getvalue().index("{") :])
    assert doc == {
        "cycles": 1001,
        "clock": "lockstep",
        "identical": True,
        "command_mismatches": [],
        "status_mismatches": [],
    }


def _crc15_by_division(bits: list[int]) -> int:
    # Independent of the shift register: the remainder of M(x) x^15 divided by the generator
    # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1 (0xC599 with its x^15 term).
    value = int("".join(map(str, bits)) or "0", 2) << 15
    generator = 0xC599
    for shift in range(value.bit_length() - 16, -1, -1):
        if value >> (shift + 15) & 1:
            value ^= generator << shift
    return value


def test_can_crc15_and_actual_stuffing() -> None:
    from hil.timing import _frame_bits, can_crc15, stuffed_frame_bits

    rng = np.random.default_rng(11)
    for _ in range(200):
        can_id = int(rng.integers(0, 0x800))
        data = rng.integers(0, 256, int(rng.integers(0, 9)), dtype=np.uint8).tobytes()
        bits = _frame_bits(can_id, data)
        assert can_crc15(bits) == _crc15_by_division(bits)
        n = stuffed_frame_bits(can_id, data)
        assert wire.frame_bits_nominal(len(data)) <= n <= wire.frame_bits_worst_case(len(data))
        assert n == wire.frame_bits_nominal(len(data)) + _stuff_count_reference(can_id, data)
    # Hand-counted: ID 0 with no data is 19 zero bits, and its CRC is 15 more zeros: 34 equal
    # bits take a stuff bit after every five, 6 in all.
    assert stuffed_frame_bits(0, b"") == wire.frame_bits_nominal(0) + 6


def _stuff_count_reference(can_id: int, data: bytes) -> int:
    # Stuff bits by rewriting the sequence: after five equal bits insert the complement.
    from hil.timing import _frame_bits, can_crc15

    bits = _frame_bits(can_id, data)
    crc = can_crc15(bits)
    seq = "".join(map(str, bits + [(crc >> i) & 1 for i in range(14, -1, -1)]))
    out, run, last = [], 0, ""
    for b in seq:
        out.append(b)
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            stuffed = "1" if b == "0" else "0"
            out.append(stuffed)
            last, run = stuffed, 1
    stuffed_seq = "".join(out)
    assert "000000" not in stuffed_seq and "111111" not in stuffed_seq
    return len(stuffed_seq) - len(seq)
