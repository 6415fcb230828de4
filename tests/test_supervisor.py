"""The supervisor's latching, re-enable and self-check, the command shaper, and docs/safety.md.

Lockstep runs of the rig (:mod:`hil.rig`) on the ``cop-step`` sit-to-stand with faults of its
vocabulary (see tests/test_faults.py). The insole goes silent at 1.0 s for 50 ms: the ladder
counts bad samples as they are stepped, a sample without its insole reading H cycles after its
SYNC (the delay horizon, ``NodeConfig().delay_horizon_cycles``): SAFE_STOP INSOLE_TIMEOUT at
cycle 1000 + 10 - 1 + H (1014 at H = 5), the command at zero 299 cycles later, the inputs valid
again from sample 1050. Re-enable and e-stop frames come from the operator (``send=...``), right
after the cycle's drive feedback.
"""

from __future__ import annotations

import numpy as np
import pytest
from hil.rig import Frame, Record, lockstep, lockstep_record
from hil.safety import BEGIN, DOC, END, MID_RISE, figures, render

import orthosis
from orthosis import _core, wire

K = MID_RISE
V = {name: code for code, name in enumerate(orthosis.NodeCore.VERDICTS)}
STATUS = wire.frame_id("EstimatorStatus")
DRV, RE_ENABLE = wire.frame_id("DriveFeedback"), wire.frame_id("ReEnableRequest")
#: The delay horizon: a lost reading is counted when its sample leaves it, H cycles late.
H = orthosis.NodeConfig().delay_horizon_cycles
SAFE_STOP_AFTER = orthosis.NodeConfig().to_dict()["safe_stop_after"]
STOP = K + SAFE_STOP_AFTER - 1 + H
ZERO = STOP + 299
SELF_CHECK, STARTUP = 50, 250


def re_enable(request_id: int, at_ms: int) -> str:
    """Return the operator's re-enable frame in cycle `at_ms`, as a fault spec."""
    return f"send=ReEnableRequest,ReEnableRequestId={request_id}:drive@{at_ms}ms+1ms"


def estop(at_ms: int) -> str:
    """Return the operator's e-stop frame in cycle `at_ms`, as a fault spec."""
    return f"send=EStop:drive@{at_ms}ms+1ms"


def latched_run(*faults: str, silent_for: int = 50, **kw: object) -> Record:
    return lockstep_record(
        f"silence:insole@1s+{silent_for}ms",
        *faults,
        keep_results=True,
        **kw,  # type: ignore[arg-type]
    )


def test_safe_stop_is_latched_without_a_re_enable() -> None:
    rec = latched_run()
    assert rec.first("state", "SAFE_STOP") == STOP
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}
    assert set(rec.fault[STOP:]) == {"INSOLE_TIMEOUT"}
    assert rec.command_nm[ZERO - 1] > 0.0 and set(rec.command_nm[ZERO:]) == {0.0}


def test_re_enable_after_the_self_check_restarts_the_assist() -> None:
    at = 2100  # standing still, inputs valid for a second
    rec = latched_run(re_enable(42, at))
    assert rec.verdicts[at] == [0, 0, 0, 0]
    # Self-check: cycles at+1 .. at+50 healthy, STANDBY in cycle at + 50; the fault code stays
    # until then.
    assert set(rec.state[STOP : at + SELF_CHECK]) == {"SAFE_STOP"}
    assert rec.fault[at + SELF_CHECK - 1] == "INSOLE_TIMEOUT"
    assert rec.state[at + SELF_CHECK] == "STANDBY" and rec.fault[at + SELF_CHECK] == "NONE"
    assert rec.first("state", "ASSIST", at) == at + SELF_CHECK + STARTUP
    assert set(rec.state[at + SELF_CHECK + STARTUP :]) == {"ASSIST"}
    status = _core.wire_decode(STATUS, rec.results[at + 60].status)
    assert status["ReEnableAck"] == 42 and status["FaultCode"] == 0
    # Ramp-in: the command follows the estimate with the gain going 0 -> 1 over 100 ms.
    n = at + SELF_CHECK + STARTUP
    r = rec.results[n + 50]
    assert r.command_nm == pytest.approx(0.50 * r.obs_nm / 3.0, rel=1e-9, abs=1e-12)


def test_re_enable_with_a_wrong_key_is_rejected() -> None:
    # The contract's encoder cannot write another key (the DBC range is the key itself): the
    # frame is the good one with other key bytes, protected again.
    good = _core.wire_encode(
        "ReEnableRequest", {"ReEnableKey": _core.WIRE_RE_ENABLE_KEY, "ReEnableRequestId": 42}, 0
    )
    data = bytearray(good)
    data[2:6] = (0x12345678).to_bytes(4, "little")
    wrong = (RE_ENABLE, _core.wire_protect(RE_ENABLE, 0, bytes(data)))

    def add(n: int, frames: list[Frame]) -> list[Frame]:
        return [*frames, wrong] if n == 2100 else frames

    rec = latched_run(edit=add)
    assert rec.verdicts[2100][-1] == V["RANGE"]
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}
    assert set(rec.fault[STOP:]) == {"INSOLE_TIMEOUT"}


def test_re_enable_while_an_input_is_still_bad_fails_the_self_check() -> None:
    rec = latched_run(re_enable(7, 1400), silent_for=1000)
    assert rec.fault[1400] == "INSOLE_TIMEOUT"
    assert rec.fault[1401] == "SELF_CHECK_FAILED"
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}
    status = _core.wire_decode(STATUS, rec.results[1410].status, choices=True)
    assert status["FaultCode"] == "SELF_CHECK_FAILED" and status["ReEnableAck"] == 0


def test_self_check_waits_for_the_ramp_to_end() -> None:
    # A safe stop standing with a 300 ms static ramp (configured), re-enable at 2130 (16 ms after
    # the stop at H = 5): the self-check counts only cycles at zero command, so STANDBY comes 50
    # cycles after the ramp reached 0 (before issue 9's fix it came the cycle after: 1 cycle at
    # zero).
    rec = lockstep_record(
        "silence:insole@2.1s+20ms", re_enable(3, 2130), safe_stop_ramp_static_s=0.3
    )
    stop = rec.first("state", "SAFE_STOP")
    assert stop == 2100 + SAFE_STOP_AFTER - 1 + H < 2130
    c = rec.array("command_nm")
    assert c[stop - 1] != 0.0 and c[stop + 298] > 0.0 if c[stop - 1] > 0 else True
    zero = stop + int(np.nonzero(c[stop:] == 0.0)[0][0])
    assert zero == stop + 299
    assert rec.first("state", "STANDBY", stop) == zero + SELF_CHECK


def test_estop_during_the_self_check_aborts_it() -> None:
    rec = latched_run(re_enable(1, 2100), estop(2120))
    assert rec.fault[2120] == "ESTOP"
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}


def test_divergence_can_be_re_enabled_because_the_filters_restart() -> None:
    # A plausible knee-encoder drift (2 rad/s for 30 ms) drives the observer off: DIVERGENCE.
    # The filters restart on re-enable, so the self-check judges fresh ones and passes.
    rec = lockstep_record("drift=KneeFlexion+2/s:encoder@1s+30ms", re_enable(9, 2100))
    assert rec.fault[K + 7] == "DIVERGENCE"
    assert rec.state[2100 + SELF_CHECK] == "STANDBY"
    assert rec.state[-1] == "ASSIST"


def test_rate_limit_bounds_every_step() -> None:
    rec = lockstep_record(rate_limit_nm_per_s=200.0)
    steps = np.abs(np.diff(rec.array("command_nm")))
    assert steps.max() == pytest.approx(0.2, abs=1e-12)
    assert (steps <= 0.2 + 1e-12).all()
    # The command lags the law a / (1 + a) T^ where that rises faster than 200 N m/s.
    c, law = rec.array("command_nm"), rec.array("obs_nm") / 3.0
    assert (law[700:800] - c[700:800]).max() > 5.0


def test_hard_limit_is_never_exceeded() -> None:
    rec = lockstep_record(hard_limit_nm=30.0)
    c = rec.array("command_nm")
    assert np.abs(c).max() == pytest.approx(30.0)
    assert set(rec.limit_nm) == {30.0}


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"hard_limit_nm": 0.0}, "hard_limit_nm"),
        ({"hard_limit_nm": 301.0}, "hard_limit_nm"),
        ({"hard_limit_nm": float("nan")}, "hard_limit_nm"),
        ({"rate_limit_nm_per_s": -1.0}, "rate_limit_nm_per_s"),
        ({"cycle_budget_us": float("inf")}, "cycle_budget_us"),
        ({"assist_ratio": -0.5}, "assist_ratio"),
        ({"assist_ratio": float("nan")}, "assist_ratio"),
        ({"degrade_after": 10, "safe_stop_after": 10}, "degrade_after"),
        ({"degrade_after": 0}, "degrade_after"),
        ({"self_check_cycles": 0}, "self_check_cycles"),
        ({"safe_stop_ramp_rising_s": 0.0}, "safe_stop_ramp_rising_s"),
        ({"innovation_gate_rad": float("nan")}, "innovation_gate_rad"),
    ],
)
def test_node_config_rejects_bad_values(kw: dict[str, float], match: str) -> None:
    with pytest.raises(orthosis.ParameterError, match=match):
        orthosis.NodeConfig(**kw)


def test_node_config_rejects_an_unknown_source() -> None:
    with pytest.raises(orthosis.ConfigError, match="assist source"):
        orthosis.NodeConfig(source="EMG")


def test_end_stop_limit_cuts_extension_near_full_extension() -> None:
    # Standing (flexion 0 deg) the extension limit is 120 N m * (0 + 2) / 10 = 24 N m: with a
    # gain large enough to ask for more, the command is held at it.
    with lockstep(assist_ratio=50.0) as rig:
        rec = rig.run(2300)
        flex = np.degrees(rig.plant.record()["samples"][:2300, 1])
    c = rec.array("command_nm")
    limit = 120.0 * np.clip((flex + 2.0) / 10.0, 0.0, 1.0)
    standing = slice(2100, 2300)
    assert (c[standing] <= limit[standing] + 1e-9).all()


def test_safety_doc_matches_the_measured_figures() -> None:
    text = render(figures())
    doc = DOC.read_text()
    a = doc.index(BEGIN) + len(BEGIN)
    b = doc.index(END)
    assert doc[a:b] == "\n" + text, (
        "docs/safety.md is stale: python tools/safety_figures.py --write"
    )


def test_estop_during_the_300_ms_ramp_finishes_it_within_50_ms() -> None:
    rec = latched_run(estop(STOP + 100))
    assert rec.fault[STOP + 100] == "ESTOP"
    c = rec.array("command_nm")
    assert c[STOP + 99] > 30.0
    zero = STOP + 100 + int(np.nonzero(c[STOP + 100 :] == 0.0)[0][0])
    assert zero == STOP + 100 + 49


def test_a_drive_fault_stops_the_node_whatever_drive_frame_follows_it() -> None:
    # Issue 9, defect 1: encoder, insole, DriveFeedback FAULT (counter c) and DriveFeedback
    # ENABLED (counter c + 1) in one cycle. Today's fix: every accepted frame's event acts.
    at = K

    def encode(signals: dict[str, float | int | str], counter: int) -> bytes:
        payload = {k: v for k, v in signals.items() if k not in ("CRC", "AliveCounter")}
        return _core.wire_encode("DriveFeedback", payload, counter)

    def edit(n: int, frames: list[Frame]) -> list[Frame]:
        if n != at:
            return frames
        drv, enc, ins = frames
        sig = _core.wire_decode(DRV, drv[1])
        counter = int(sig["AliveCounter"])
        fault = (DRV, encode({**sig, "DriveState": "FAULT"}, counter))
        enabled = (DRV, encode({**sig, "DriveState": "ENABLED"}, wire.alive_counter(counter + 1)))
        return [enc, ins, fault, enabled]

    rec = lockstep_record(edit=edit)
    assert rec.verdicts[at] == [0, 0, 0, 0]
    assert rec.state[at - 1] == "ASSIST"
    assert rec.state[at] == "SAFE_STOP" and rec.fault[at] == "DRIVE_FAULT"
    assert set(rec.state[at:]) == {"SAFE_STOP"}


def test_the_self_check_needs_50_consecutive_cycles_at_zero_command() -> None:
    # Issue 9, defect 2: insole silent from cycle 1700 for 10 cycles (samples 1700..1709 lost),
    # SAFE_STOP when the 10th leaves the horizon, at 1709 + H, from -7.6 N m; re-enable 3 cycles
    # later while the 50 ms ramp still runs. The check counts only cycles whose previous command
    # is zero: STANDBY exactly 50 cycles after the first zero command.
    stop = 1700 + SAFE_STOP_AFTER - 1 + H
    at = stop + 3
    rec = lockstep_record("silence:insole@1.7s+10ms", re_enable(3, at))
    assert rec.first("state", "SAFE_STOP") == stop
    assert rec.command_nm[stop - 1] == pytest.approx(-7.6, abs=0.05)
    assert rec.command_nm[at] != 0.0
    zero = next(n for n in range(at, 2000) if rec.command_nm[n] == 0.0)
    assert zero > at + 4, "the ramp outlasts the re-enable"
    assert rec.first("state", "STANDBY", at) == zero + SELF_CHECK
    assert set(rec.state[stop : zero + SELF_CHECK]) == {"SAFE_STOP"}
    assert set(rec.command_nm[zero : zero + SELF_CHECK]) == {0.0}
