"""The supervisor's latching, re-enable and self-check, the command shaper, and docs/safety.md.

Lockstep runs of :class:`orthosis.NodeCore` on the ``cop-step`` sit-to-stand through the harness
of tools/safety_figures.py (see tests/test_faults.py). The insole goes silent at 1.0 s for 50 ms:
SAFE_STOP INSOLE_TIMEOUT at cycle 1009, the command at zero from cycle 1308 on, the inputs valid
again from cycle 1050.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis import _core

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import safety_figures as sf

K = sf.MID_RISE
V = sf.VERDICT
STOP = K + 9
ZERO = STOP + 299
SELF_CHECK, STARTUP = 50, 250


def latched_run(extra: dict[int, list[sf.Frame]], silent_for: int = 50, **kw: object) -> sf.Record:
    def inject(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        frames = sf.silence(sf.INS, K, silent_for)(n, frames)
        return frames + extra.get(n, [])

    return sf.Rig(keep_results=True, **kw).run(None, inject)


def test_safe_stop_is_latched_without_a_re_enable() -> None:
    rec = latched_run({})
    assert rec.first("state", "SAFE_STOP") == STOP
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}
    assert set(rec.fault[STOP:]) == {"INSOLE_TIMEOUT"}
    assert rec.command_nm[ZERO - 1] > 0.0 and set(rec.command_nm[ZERO:]) == {0.0}


def test_re_enable_after_the_self_check_restarts_the_assist() -> None:
    at = 2100  # standing still, inputs valid for a second
    rec = latched_run({at: [sf.re_enable_frame(42)]})
    assert rec.verdicts[at][-1] == 0
    # Self-check: cycles at+1 .. at+50 healthy, STANDBY in cycle at + 50; the fault code stays
    # until then.
    assert set(rec.state[STOP : at + SELF_CHECK]) == {"SAFE_STOP"}
    assert rec.fault[at + SELF_CHECK - 1] == "INSOLE_TIMEOUT"
    assert rec.state[at + SELF_CHECK] == "STANDBY" and rec.fault[at + SELF_CHECK] == "NONE"
    assert rec.first("state", "ASSIST", at) == at + SELF_CHECK + STARTUP
    assert set(rec.state[at + SELF_CHECK + STARTUP :]) == {"ASSIST"}
    status = _core.wire_decode(sf.STATUS, rec.results[at + 60].status)
    assert status["ReEnableAck"] == 42 and status["FaultCode"] == 0
    # Ramp-in: the command follows the estimate with the gain going 0 -> 1 over 100 ms.
    n = at + SELF_CHECK + STARTUP
    r = rec.results[n + 50]
    assert r.command_nm == pytest.approx(0.50 * r.obs_nm / 3.0, rel=1e-9, abs=1e-12)


def test_re_enable_with_a_wrong_key_is_rejected() -> None:
    rec = latched_run({2100: [sf.re_enable_frame(42, key=0x12345678)]})
    assert rec.verdicts[2100][-1] == V["RANGE"]
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}
    assert set(rec.fault[STOP:]) == {"INSOLE_TIMEOUT"}


def test_re_enable_while_an_input_is_still_bad_fails_the_self_check() -> None:
    rec = latched_run({1400: [sf.re_enable_frame(7)]}, silent_for=1000)
    assert rec.fault[1400] == "INSOLE_TIMEOUT"
    assert rec.fault[1401] == "SELF_CHECK_FAILED"
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}
    status = _core.wire_decode(sf.STATUS, rec.results[1410].status, choices=True)
    assert status["FaultCode"] == "SELF_CHECK_FAILED" and status["ReEnableAck"] == 0


def test_self_check_waits_for_the_ramp_to_end() -> None:
    # A safe stop standing with a 300 ms static ramp (configured), re-enable 20 ms later: the
    # self-check counts only cycles at zero command, so STANDBY comes 50 cycles after the ramp
    # reached 0 (before issue 9's fix it came the cycle after: 1 cycle at zero).
    def inject(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        frames = sf.silence(sf.INS, 2100, 20)(n, frames)
        return [*frames, sf.re_enable_frame(3)] if n == 2130 else frames

    rec = sf.Rig(safe_stop_ramp_static_s=0.3).run(None, inject)
    stop = rec.first("state", "SAFE_STOP")
    assert stop == 2109
    c = rec.array("command_nm")
    assert c[stop - 1] != 0.0 and c[stop + 298] > 0.0 if c[stop - 1] > 0 else True
    zero = stop + int(np.nonzero(c[stop:] == 0.0)[0][0])
    assert zero == stop + 299
    assert rec.first("state", "STANDBY", stop) == zero + SELF_CHECK


def test_estop_during_the_self_check_aborts_it() -> None:
    rec = latched_run({2100: [sf.re_enable_frame(1)], 2120: [sf.estop_frame()]})
    assert rec.fault[2120] == "ESTOP"
    assert set(rec.state[STOP:]) == {"SAFE_STOP"}


def test_divergence_can_be_re_enabled_because_the_filters_restart() -> None:
    # A plausible knee-encoder drift (2 rad/s for 30 ms) drives the observer off: DIVERGENCE.
    # The filters restart on re-enable, so the self-check judges fresh ones and passes.
    def inject(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if K <= n < K + 30:
            frames = sf.knee_drift(2.0)(n, frames)
        return [*frames, sf.re_enable_frame(9)] if n == 2100 else frames

    rec = sf.Rig().run(None, inject)
    assert rec.fault[K + 7] == "DIVERGENCE"
    assert rec.state[2100 + SELF_CHECK] == "STANDBY"
    assert rec.state[-1] == "ASSIST"


def test_rate_limit_bounds_every_step() -> None:
    rec = sf.Rig(rate_limit_nm_per_s=200.0).run()
    steps = np.abs(np.diff(rec.array("command_nm")))
    assert steps.max() == pytest.approx(0.2, abs=1e-12)
    assert (steps <= 0.2 + 1e-12).all()
    # The command lags the law a / (1 + a) T^ where that rises faster than 200 N m/s.
    c, law = rec.array("command_nm"), rec.array("obs_nm") / 3.0
    assert (law[700:800] - c[700:800]).max() > 5.0


def test_hard_limit_is_never_exceeded() -> None:
    rec = sf.Rig(hard_limit_nm=30.0).run()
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
    rec = sf.Rig(assist_ratio=50.0).run(2300)
    flex = np.degrees(sf.samples()[:2300, 1])
    c = rec.array("command_nm")
    limit = 120.0 * np.clip((flex + 2.0) / 10.0, 0.0, 1.0)
    standing = slice(2100, 2300)
    assert (c[standing] <= limit[standing] + 1e-9).all()


def test_safety_doc_matches_the_measured_figures() -> None:
    text = sf.render(sf.figures())
    doc = sf.DOC.read_text()
    a = doc.index(sf.BEGIN) + len(sf.BEGIN)
    b = doc.index(sf.END)
    assert doc[a:b] == "\n" + text, (
        "docs/safety.md is stale: python tools/safety_figures.py --write"
    )


def test_estop_during_the_300_ms_ramp_finishes_it_within_50_ms() -> None:
    rec = latched_run({STOP + 100: [sf.estop_frame()]})
    assert rec.fault[STOP + 100] == "ESTOP"
    c = rec.array("command_nm")
    assert c[STOP + 99] > 30.0
    zero = STOP + 100 + int(np.nonzero(c[STOP + 100 :] == 0.0)[0][0])
    assert zero == STOP + 100 + 49


def test_a_drive_fault_stops_the_node_whatever_drive_frame_follows_it() -> None:
    # Issue 9, defect 1: encoder, insole, DriveFeedback FAULT (counter c) and DriveFeedback
    # ENABLED (counter c + 1) in one cycle. Today's fix: every accepted frame's event acts.
    at = K

    def inject(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n != at:
            return frames
        enc, ins, drv = frames
        fault = (sf.DRV, sf.drive_fault_frame(drv[1], n))
        enabled = (sf.DRV, sf.drive_frame(0.0, n + 1, state=1))
        return [enc, ins, fault, enabled]

    rec = sf.Rig().run(None, inject)
    assert rec.verdicts[at] == [0, 0, 0, 0]
    assert rec.state[at - 1] == "ASSIST"
    assert rec.state[at] == "SAFE_STOP" and rec.fault[at] == "DRIVE_FAULT"
    assert set(rec.state[at:]) == {"SAFE_STOP"}


def test_the_self_check_needs_50_consecutive_cycles_at_zero_command() -> None:
    # Issue 9, defect 2: insole silent from cycle 1700 for 10 cycles, SAFE_STOP at 1709 from
    # -7.4 N m, re-enable at 1712 while the 50 ms ramp still runs. The check counts only cycles
    # whose previous command is zero: STANDBY exactly 50 cycles after the first zero command.
    def inject(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        frames = sf.silence(sf.INS, 1700, 10)(n, frames)
        return [*frames, sf.re_enable_frame(3)] if n == 1712 else frames

    rec = sf.Rig().run(None, inject)
    assert rec.first("state", "SAFE_STOP") == 1709
    assert rec.command_nm[1712] != 0.0
    zero = next(n for n in range(1712, 2000) if rec.command_nm[n] == 0.0)
    assert zero > 1712 + 4, "the ramp outlasts the re-enable"
    assert rec.first("state", "STANDBY", 1712) == zero + SELF_CHECK
    assert set(rec.state[1709 : zero + SELF_CHECK]) == {"SAFE_STOP"}
    assert set(rec.command_nm[zero : zero + SELF_CHECK]) == {0.0}
