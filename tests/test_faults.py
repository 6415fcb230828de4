"""Every fault kind of issue 5, injected frame by frame on the lockstep clock.

:class:`safety_figures.Rig` (tools/safety_figures.py) drives :class:`orthosis.NodeCore` with the
frames of the ``cop-step`` sit-to-stand; each test changes, drops or adds frames at chosen
cycles and asserts the verdicts, the exact state transitions and reaction times of the ladder
(supervisor/: DEGRADED after 4 invalid cycles, SAFE_STOP after 10, 1 ms per cycle), and that a
rejected frame changes nothing (the estimates equal those of a run without that frame).

Cycle ``K`` = 1000 (1.0 s) is mid-rise: knee flexion 75 deg, reference knee torque 213 N m, OBS
command about 80 N m. A reaction "at K + m" means the state is shown by cycle K + m's result;
with the fault starting at K that is a reaction time of m + 1 ms.
"""

from __future__ import annotations

import functools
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
S = sf.Rig_samples()
ENC, INS, DRV = sf.ENC, sf.INS, sf.DRV
#: Defaults of the ladder (SupervisorConfig::default, NodeConfig signature).
DEGRADE_AFTER, SAFE_STOP_AFTER, RECOVER_AFTER = 4, 10, 20
STARTUP, SELF_CHECK = 250, 50
RAMP_RISING_CYCLES, RAMP_STATIC_CYCLES = 300, 50


@functools.lru_cache(maxsize=1)
def clean() -> sf.Record:
    """Run cop-step without any fault (cached)."""
    return sf.Rig().run()


def run(inject: sf.Injector | None = None, cycles: int | None = None, **kw: object) -> sf.Record:
    return sf.Rig(**kw).run(cycles, inject)


def same_estimates(a: sf.Record, b: sf.Record, upto: int | None = None) -> bool:
    n = min(len(a.obs_nm), len(b.obs_nm)) if upto is None else upto
    return all(
        getattr(a, k)[:n] == getattr(b, k)[:n] for k in ("id_nm", "grf_nm", "obs_nm", "command_nm")
    )


def drop_at(target: int, cycles: set[int]) -> sf.Injector:
    def inject(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        return [f for f in frames if not (n in cycles and f[0] == target)]

    return inject


def assert_ladder(rec: sf.Record, start: int, fault: str) -> None:
    """DEGRADED at the 4th invalid cycle, SAFE_STOP with ``fault`` at the 10th, latched."""
    assert rec.state[start - 1] == "ASSIST"
    assert rec.state[start : start + DEGRADE_AFTER - 1] == ["ASSIST"] * (DEGRADE_AFTER - 1)
    assert rec.first("state", "DEGRADED", start) == start + DEGRADE_AFTER - 1
    stop = rec.first("state", "SAFE_STOP", start)
    assert stop == start + SAFE_STOP_AFTER - 1
    assert rec.fault[stop] == fault
    assert rec.mode[stop] == "ZERO_TORQUE"
    assert set(rec.state[stop:]) == {"SAFE_STOP"}, "a safe stop is latched"


# --- No fault ----------------------------------------------------------------------------------


def test_clean_run_assists_after_startup_and_uses_every_frame() -> None:
    rec = clean()
    assert rec.state[0] == "STANDBY"
    assert rec.first("state", "ASSIST") == STARTUP - 1
    assert set(rec.state[STARTUP - 1 :]) == {"ASSIST"}
    assert set(rec.fault) == {"NONE"}
    assert all(v == [0, 0, 0] for v in rec.verdicts)
    # The assist law a / (1 + a) T^ with a = 0.5 on the OBS estimate, mid-rise.
    assert rec.command_nm[K + 50] == pytest.approx(rec.obs_nm[K + 50] / 3.0, abs=1e-9)


# --- Loss (drop, silence) ------------------------------------------------------------------------


def test_one_lost_encoder_frame_predicts_only_and_keeps_assisting() -> None:
    rig = sf.Rig(keep_results=True)
    rec = rig.run(K + 50, drop_at(ENC, {K}))
    r = rec.results[K]
    assert r.inputs_valid == (False, False, True)
    assert not r.id_valid and not r.estimates.obs_updated
    assert r.obs_valid and r.grf_valid is False  # GRF needs a fresh ankle angle
    assert set(rec.state[K - 5 :]) == {"ASSIST"}
    # Predict-only for one cycle: the OBS estimate moves by far less than 1 N m.
    assert abs(rec.obs_nm[K] - clean().obs_nm[K]) < 0.5


def test_three_lost_insole_frames_hold_the_forces_without_degrading() -> None:
    rec = run(drop_at(INS, {K, K + 1, K + 2}), K + 100)
    assert set(rec.state[K - 1 :]) == {"ASSIST"}
    # Held forces: the GRF estimate stays at its last valid value while the insole is missing.
    assert rec.grf_nm[K] == rec.grf_nm[K - 1] == rec.grf_nm[K + 2]


def test_four_lost_insole_frames_degrade_then_recover() -> None:
    rec = run(drop_at(INS, set(range(K, K + DEGRADE_AFTER))), K + 200)
    assert rec.first("state", "DEGRADED", K) == K + DEGRADE_AFTER - 1
    # 20 consecutive all-valid cycles from K + 4 on: ASSIST again in cycle K + 4 + 19.
    assert rec.first("state", "ASSIST", K + DEGRADE_AFTER) == K + DEGRADE_AFTER + RECOVER_AFTER - 1
    assert "SAFE_STOP" not in rec.state
    # DEGRADED ramps the gain down: the command falls below the clean one, then returns.
    c, c0 = rec.array("command_nm"), clean().array("command_nm")[: K + 200]
    assert (c[K + 10 : K + 30] < c0[K + 10 : K + 30]).all()


@pytest.mark.parametrize(
    ("target", "fault"),
    [(INS, "INSOLE_TIMEOUT"), (ENC, "ENCODER_TIMEOUT"), (DRV, "DRIVE_TIMEOUT")],
)
def test_silent_input_degrades_after_4_ms_and_stops_after_10_ms(target: int, fault: str) -> None:
    rec = run(sf.silence(target, K, 50), K + 600)
    assert_ladder(rec, K, fault)
    # The input is back after 50 ms: still latched 550 ms later.
    assert rec.state[-1] == "SAFE_STOP" and rec.fault[-1] == fault


def test_silent_drive_feedback_is_ignored_when_not_required() -> None:
    rec = run(sf.silence(DRV, K, 100), K + 200, require_drive_feedback=False)
    assert set(rec.state[STARTUP:]) == {"ASSIST"}


def test_safe_stop_ramps_the_command_to_zero_in_300_ms_mid_rise() -> None:
    rec = run(sf.silence(INS, K), K + 400)
    stop = K + SAFE_STOP_AFTER - 1
    c = rec.array("command_nm")
    c0 = c[stop - 1]
    assert c0 > 60.0  # well above the 10 N m support threshold: the rising ramp
    steps = np.diff(c[stop - 1 : stop + RAMP_RISING_CYCLES])
    np.testing.assert_allclose(steps, -c0 / RAMP_RISING_CYCLES, rtol=1e-9)
    assert c[stop + RAMP_RISING_CYCLES - 2] > 0.0
    assert c[stop + RAMP_RISING_CYCLES - 1] == 0.0
    assert (c[stop + RAMP_RISING_CYCLES - 1 :] == 0.0).all()


@pytest.mark.parametrize("start", [sf.SEATED, sf.STANDING])
def test_safe_stop_seated_or_standing_uses_the_50_ms_ramp(start: int) -> None:
    rec = run(sf.silence(INS, start), start + 200)
    stop = start + SAFE_STOP_AFTER - 1
    assert rec.state[stop] == "SAFE_STOP"
    c = rec.array("command_nm")
    assert abs(c[stop - 1]) < 10.0
    zero = int(np.nonzero(c[stop:] == 0.0)[0][0]) + 1
    assert zero <= RAMP_STATIC_CYCLES


def test_status_frame_reports_state_fault_and_protocol_version() -> None:
    rig = sf.Rig(keep_results=True)
    rec = rig.run(K + 40, sf.silence(INS, K))
    status = [r.status for r in rec.results]
    assert all((s is not None) == (n % 10 == 0) for n, s in enumerate(status))
    sig = _core.wire_decode(sf.STATUS, status[K + 30], choices=True)
    assert sig["EstimatorState"] == "SAFE_STOP"
    assert sig["FaultCode"] == "INSOLE_TIMEOUT"
    assert sig["ProtocolVersion"] == _core.WIRE_PROTOCOL_VERSION == 1
    assert sig["RejectedFrameCount"] == 0
    cmd = _core.wire_decode(sf.COMMAND, rec.results[K + 30].command, choices=True)
    assert cmd["Mode"] == "ZERO_TORQUE" and cmd["FaultCode"] == "INSOLE_TIMEOUT"
    assert cmd["KneeTorqueSetpoint"] == pytest.approx(rec.command_nm[K + 30], abs=0.005)


# --- Repetition, delay, reordering, stuck counter -----------------------------------------------


def test_repeated_frame_in_the_same_cycle_is_rejected_and_changes_nothing() -> None:
    def dup(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        return frames[:1] + frames[:1] + frames[1:] if n == K else frames

    rec = run(dup, K + 100)
    assert rec.verdicts[K] == [0, V["REPEATED"], 0, 0]
    assert same_estimates(rec, clean(), K + 100)


def test_old_frame_instead_of_the_new_one_is_a_repetition() -> None:
    def rep(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n == K + 1:
            old = sf.Rig().genuine(K)[0]
            return [old, *frames[1:]]
        return frames

    rec = run(rep, K + 50)
    assert rec.verdicts[K + 1][0] == V["REPEATED"]
    assert rec.inputs[K + 1] == (False, False, True)
    assert set(rec.state[K:]) == {"ASSIST"}


def test_delayed_frame_behind_a_newer_one_is_out_of_sequence() -> None:
    held: list[sf.Frame] = []

    def delay(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n == K:
            held.append(frames[0])
            return frames[1:]
        if n == K + 2:
            return frames + held
        return frames

    rec = run(delay, K + 50)
    assert rec.inputs[K] == (False, False, True)
    assert rec.verdicts[K + 2] == [0, 0, 0, V["WRONG_SEQUENCE"]]
    assert set(rec.state[K:]) == {"ASSIST"}


def test_sustained_delay_is_late_and_stops_like_a_timeout() -> None:
    # Every encoder frame from K on arrives two cycles late, in order: the counters follow each
    # other, only their age against the cycle shows the delay. Used as current, these stale
    # angles gave ID +714 N m; rejected as LATE they count as lost.
    held: dict[int, list[sf.Frame]] = {}

    def delay(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        out = []
        for f in frames:
            if f[0] == ENC and n >= K:
                held.setdefault(n + 2, []).append(f)
            else:
                out.append(f)
        return held.pop(n, []) + out

    rec = run(delay, K + 100)
    assert rec.verdicts[K] == [0, 0] and rec.verdicts[K + 1] == [0, 0]
    late = [n for n in range(K, K + 100) if rec.verdicts[n][0] == V["LATE"]]
    # Late from the first delayed frame on, until the new counter offset has out-voted the old
    # one (a latency that stays constant is learnt, like the one of the test below); by then
    # the safe stop has long latched.
    assert late == list(range(K + 2, late[-1] + 1)) and late[-1] >= K + 2 * SAFE_STOP_AFTER
    assert_ladder(rec, K, "ENCODER_TIMEOUT")
    ok = slice(0, K + SAFE_STOP_AFTER - 1)
    assert np.abs(rec.array("id_nm")[ok] - clean().array("id_nm")[ok]).max() < 5.0


def test_one_cycle_of_constant_latency_from_the_start_is_not_late() -> None:
    # A sender whose frames always arrive one cycle after their counter says: the offset is
    # learnt, nothing is late (a constant latency cannot be told from a counter offset).
    rig = sf.Rig()

    def shifted(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        a, k, *_ = S[max(n - 1, 0)]
        return [(ENC, sf.encoder_frame(a, k, n - 1 if n else 14)), *frames[1:]]

    rec = rig.run(600, shifted)
    assert all(v[0] == 0 for v in rec.verdicts)
    assert rec.state[-1] == "ASSIST"


def test_reordered_pair_accepts_the_newer_and_rejects_the_older() -> None:
    held: list[sf.Frame] = []

    def reorder(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n == K:
            held.append(frames[0])
            return frames[1:]
        if n == K + 1:
            return frames[:1] + held + frames[1:]
        return frames

    rec = run(reorder, K + 50)
    assert rec.verdicts[K + 1] == [0, V["WRONG_SEQUENCE"], 0, 0]
    assert rec.inputs[K + 1] == (True, True, True)
    assert set(rec.state[K:]) == {"ASSIST"}


def test_stuck_counter_is_repetition_and_stops_after_10_ms() -> None:
    frozen = (K - 1) % 15
    rec = run(sf.replace(ENC, K, lambda n, d: _core.wire_protect(ENC, frozen, d)), K + 100)
    assert all(v[0] == V["REPEATED"] for v in rec.verdicts[K : K + 100])
    assert_ladder(rec, K, "ENCODER_INVALID")


def test_invalid_counter_15_is_rejected() -> None:
    def bad(n: int, d: bytes) -> bytes:
        b = bytearray(d)
        b[1] = (b[1] & 0xF0) | 0x0F
        b[0] = _core.wire_e2e_crc(ENC, bytes(b))
        return bytes(b)

    rec = run(sf.replace(ENC, K, bad, length=1), K + 20)
    assert rec.verdicts[K][0] == V["INVALID_COUNTER"]


# --- Corruption, masquerade, insertion, addressing -----------------------------------------------


def test_every_single_bit_flip_is_a_crc_error_and_the_frame_is_never_used() -> None:
    # 64 cycles, one flipped bit each (bit b at cycle K + 2 b); the run must equal the one where
    # these frames were simply dropped.
    cycles = {K + 2 * b: b for b in range(64)}

    def corrupt(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n in cycles:
            return [(ENC, sf.flip_bits(frames[0][1], [cycles[n]])), *frames[1:]]
        return frames

    a = run(corrupt, K + 200)
    b = run(drop_at(ENC, set(cycles)), K + 200)
    assert all(a.verdicts[n][0] == V["CRC"] for n in cycles)
    assert same_estimates(a, b)


def test_every_double_bit_flip_fails_the_crc() -> None:
    # CRC-8/SAE-J1850 over 72 protected bits has Hamming distance 4: no 2-bit error passes.
    data = sf.Rig().genuine(K)[0][1]
    missed = [
        (i, j)
        for i in range(64)
        for j in range(i + 1, 64)
        if (lambda d: d[0] == _core.wire_e2e_crc(ENC, d))(sf.flip_bits(data, [i, j]))
    ]
    assert missed == []


@pytest.mark.parametrize(
    ("can_id", "make", "verdict"),
    [
        # an insole frame on the encoder's ID (masquerade): protected for another data ID
        (ENC, lambda n: sf.Rig().genuine(n)[1][1], "CRC"),
        # an encoder frame on the insole's ID (misrouting)
        (INS, lambda n: sf.Rig().genuine(n)[0][1], "CRC"),
        # someone sending the node's own command and status
        (
            sf.COMMAND,
            lambda n: _core.wire_encode(
                "KneeTorqueCommand",
                {
                    "Mode": 1,
                    "KneeTorqueSetpoint": 50.0,
                    "TorqueLimit": 120.0,
                    "FaultCode": 0,
                    "TorqueSource": 2,
                },
                n % 15,
            ),
            "UNEXPECTED_ID",
        ),
        (sf.STATUS, lambda n: bytes(8), "UNEXPECTED_ID"),
        # IDs outside the contract (insertion, addressing), any length
        (0x123, lambda n: bytes(8), "UNKNOWN_ID"),
        (0x7FF, lambda n: bytes(range(8)), "UNKNOWN_ID"),
        (0x000, lambda n: b"", "UNKNOWN_ID"),
        (0x1FFFFFFF, lambda n: bytes(64), "UNKNOWN_ID"),
        # the right ID, the wrong length
        (ENC, lambda n: sf.Rig().genuine(n)[0][1][:7], "LENGTH"),
        (INS, lambda n: sf.Rig().genuine(n)[1][1] + b"\x00", "LENGTH"),
    ],
)
def test_masquerade_insertion_and_length_are_rejected_and_change_nothing(
    can_id: int, make: object, verdict: str
) -> None:
    # The extra frame comes before the genuine ones, every 7th cycle from K - 100 on.
    def insert(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n >= K - 100 and n % 7 == 0:
            return [(can_id, make(n)), *frames]  # type: ignore[operator]
        return frames

    rec = run(insert, K + 100)
    extra = [n for n in range(K - 100, K + 100) if n % 7 == 0]
    assert all(rec.verdicts[n][0] == V[verdict] for n in extra)
    assert all(v[1:] == [0, 0, 0] for n, v in enumerate(rec.verdicts) if n in extra)
    assert same_estimates(rec, clean(), K + 100)


def test_inserted_frame_with_the_next_counter_costs_one_genuine_frame() -> None:
    # A valid frame with the next counter (a babbling or duplicated sender): accepted, and the
    # genuine frame of the next cycle then looks repeated; the stream resumes after that.
    def insert(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n == K:
            a, k, *_ = S[n]
            return [*frames, (ENC, sf.encoder_frame(a, k, n + 1))]
        return frames

    rec = run(insert, K + 50)
    assert rec.verdicts[K] == [0, 0, 0, 0]
    assert rec.verdicts[K + 1][0] == V["REPEATED"]
    assert all(v == [0, 0, 0] for v in rec.verdicts[K + 2 :])
    assert set(rec.state[K:]) == {"ASSIST"}


# --- Range, plausibility, sensor faults, NaN -----------------------------------------------------


def _with_raw(
    data: bytes, start_bit: int, length: int, raw: int, can_id: int, counter: int
) -> bytes:
    word = int.from_bytes(data, "little")
    mask = ((1 << length) - 1) << start_bit
    word = (word & ~mask) | ((raw << start_bit) & mask)
    return _core.wire_protect(can_id, counter, word.to_bytes(8, "little"))


@pytest.mark.parametrize(
    ("can_id", "index", "start", "length", "raw"),
    [
        (ENC, 0, 16, 24, 1_000_000),  # AnkleAngle 0.2 rad < 0.75 rad
        (ENC, 0, 40, 24, 0),  # KneeFlexion -0.5 rad < -0.35 rad
        (INS, 1, 16, 13, 0),  # ToeNormalForce -1300 N < -1200 N
        (DRV, 2, 12, 4, 7),  # DriveState 7: not in the value table
    ],
)
def test_dbc_range_violation_is_rejected(
    can_id: int, index: int, start: int, length: int, raw: int
) -> None:
    def bad(n: int, frames: list[sf.Frame]) -> list[sf.Frame]:
        if n == K:
            f = list(frames)
            f[index] = (can_id, _with_raw(f[index][1], start, length, raw, can_id, n % 15))
            return f
        return frames

    rec = run(bad, K + 30)
    assert rec.verdicts[K][index] == V["RANGE"]
    assert set(rec.state[K:]) == {"ASSIST"}


def test_angle_jump_is_implausible_for_one_frame_and_the_next_is_used() -> None:
    rec = run(
        sf.replace(ENC, K, lambda n, d: sf.encoder_frame(S[n, 0] + 0.05, S[n, 1], n), length=1),
        K + 30,
    )
    assert rec.verdicts[K][0] == V["IMPLAUSIBLE"]
    assert rec.verdicts[K + 1][0] == 0
    assert set(rec.state[K:]) == {"ASSIST"}


def test_sustained_angle_offset_is_caught_by_plausibility_then_divergence() -> None:
    # A 0.1 rad offset: rejected while it exceeds what 15 rad/s can explain since the last valid
    # reading (DEGRADED at 4 ms), accepted once the bound has grown past it, and then the
    # observer's innovation gate stops the node.
    rec = run(sf.replace(ENC, K, lambda n, d: sf.encoder_frame(S[n, 0] + 0.1, S[n, 1], n)), K + 50)
    assert rec.verdicts[K][0] == V["IMPLAUSIBLE"]
    assert rec.first("state", "DEGRADED", K) == K + DEGRADE_AFTER - 1
    stop = rec.first("state", "SAFE_STOP", K)
    assert stop is not None and stop <= K + SAFE_STOP_AFTER - 1
    assert rec.fault[stop] == "DIVERGENCE"


@pytest.mark.parametrize("forces", [(700.0, 1800.0, 0.0, 0.0), (-900.0, -200.0, 0.0, 0.0)])
def test_normal_force_against_body_weight(forces: tuple[float, ...]) -> None:
    # 2500 N = 5.1 body weights, -1100 N = -2.3 body weights: inside the DBC ranges, not a body.
    rec = run(sf.replace(INS, K, lambda n, d: sf.insole_frame(forces, n)), K + 30)
    assert all(v[1] == V["IMPLAUSIBLE"] for v in rec.verdicts[K : K + 30])
    assert_ladder(rec, K, "IMPLAUSIBLE_INPUT")


def test_insole_fault_flag_holds_the_forces_and_stops_after_10_ms() -> None:
    rec = run(sf.replace(INS, K, lambda n, d: sf.insole_frame(S[n, 2:], n, fault=1)), K + 30)
    assert all(v[1] == V["SENSOR_FAULT"] for v in rec.verdicts[K : K + 30])
    assert rec.grf_nm[K] == rec.grf_nm[K - 1]
    assert_ladder(rec, K, "INSOLE_INVALID")


def test_both_encoder_faults_reject_the_frame() -> None:
    rec = run(
        sf.replace(ENC, K, lambda n, d: sf.encoder_frame(S[n, 0], S[n, 1], n, (1, 1)), length=1),
        K + 5,
    )
    assert rec.verdicts[K][0] == V["SENSOR_FAULT"]


def test_one_encoder_fault_makes_the_angles_invalid_and_stops_after_10_ms() -> None:
    rig = sf.Rig(keep_results=True)
    rec = rig.run(
        K + 30, sf.replace(ENC, K, lambda n, d: sf.encoder_frame(S[n, 0], S[n, 1], n, (0, 1)))
    )
    assert rec.verdicts[K][0] == 0  # the frame itself is fine; the knee channel is flagged
    assert rec.inputs[K] == (True, False, True)
    assert not rec.results[K].id_valid and not rec.results[K].estimates.obs_updated
    assert_ladder(rec, K, "ENCODER_INVALID")


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_nan_cannot_be_put_on_the_wire(value: float) -> None:
    with pytest.raises(orthosis.FrameError, match="not finite"):
        sf.encoder_frame(value, 1.0, 0)
    with pytest.raises(orthosis.FrameError, match="not finite"):
        sf.insole_frame((value, 0.0, 0.0, 0.0), 0)


def test_decoded_values_of_any_bytes_are_finite() -> None:
    # Signals are integers times a factor plus an offset: whatever the bytes, a decoded value is
    # finite (or the frame is rejected). 3000 random frames per input ID, seeded.
    rng = np.random.default_rng(0)
    for can_id in (ENC, INS, DRV, sf.ESTOP, sf.LIMIT, sf.RE_ENABLE):
        ok = 0
        for data in rng.integers(0, 256, size=(3000, 8), dtype=np.uint8):
            try:
                sig = _core.wire_decode(can_id, bytes(data))
            except orthosis.FrameError:
                continue
            ok += 1
            assert all(np.isfinite(float(v)) for v in sig.values()), sig
        assert ok > 0 or can_id == sf.RE_ENABLE  # the re-enable key makes random bytes fail


# --- Drive fault, e-stop, torque limit, overrun, divergence -------------------------------------


def test_drive_fault_stops_in_the_same_cycle() -> None:
    rec = run(sf.replace(DRV, K, lambda n, d: sf.drive_fault_frame(d, n), length=1), K + 400)
    assert rec.state[K - 1] == "ASSIST" and rec.state[K] == "SAFE_STOP"
    assert rec.fault[K] == "DRIVE_FAULT"
    assert rec.command_nm[K + RAMP_RISING_CYCLES] == 0.0
    assert set(rec.state[K:]) == {"SAFE_STOP"}


def test_estop_stops_at_once_with_the_50_ms_ramp_even_mid_rise() -> None:
    rec = run(sf.add_frames(K, [sf.estop_frame()]), K + 600)
    assert rec.verdicts[K][-1] == 0
    assert rec.state[K] == "SAFE_STOP" and rec.fault[K] == "ESTOP"
    c = rec.array("command_nm")
    assert c[K - 1] > 60.0
    # 50 cycles unless the 2 N m per cycle rate limit is slower (|c| > 100 N m)
    assert c[K + RAMP_STATIC_CYCLES - 1] == 0.0 and c[K + RAMP_STATIC_CYCLES - 2] > 0.0
    assert np.abs(np.diff(c)).max() <= 2.0 + 1e-12
    assert set(rec.state[K:]) == {"SAFE_STOP"}


def test_torque_limit_request_can_only_lower_the_limit() -> None:
    frames = {
        K: [sf.limit_frame(20.0, 0)],
        K + 100: [sf.limit_frame(200.0, 1)],
        K + 150: [sf.limit_frame(50.0, 2)],
    }

    def inject(n: int, f: list[sf.Frame]) -> list[sf.Frame]:
        return f + frames.get(n, [])

    rec = run(inject, K + 300)
    lim, c = rec.array("limit_nm"), rec.array("command_nm")
    assert (lim[:K] == 120.0).all()
    # The limit in force falls at the rate limit, 2 N m per cycle, from 120 to 20 N m.
    np.testing.assert_allclose(lim[K : K + 50], 120.0 - 2.0 * np.arange(1, 51))
    assert (lim[K + 50 :] == 20.0).all(), "a request above the limit in force changes nothing"
    assert (np.abs(c) <= lim + 1e-12).all()
    assert (np.abs(c[K + 50 :]) <= 20.0).all()
    assert set(rec.state[K:]) == {"ASSIST"}


def test_request_above_the_hard_limit_has_no_effect() -> None:
    rec = run(sf.add_frames(K, [sf.limit_frame(300.0)]), K + 10, hard_limit_nm=60.0)
    assert set(rec.limit_nm) == {60.0}
    assert max(rec.command_nm) <= 60.0


def test_five_overruns_stop_the_node() -> None:
    rec = run(None, K + 20)  # reference
    r4 = sf.Rig().run(K + 20, call_us=lambda n: 800.0 if K <= n < K + 4 else 5.0)
    assert "SAFE_STOP" not in r4.state, "4 overruns are tolerated"
    r5 = sf.Rig().run(K + 20, call_us=lambda n: 800.0 if n >= K else 5.0)
    assert r5.first("state", "SAFE_STOP") == K + 4 and r5.fault[K + 4] == "OVERRUN"
    # Every other call over budget: the 5th overrun within 64 cycles stops too.
    alt = sf.Rig().run(K + 20, call_us=lambda n: 800.0 if n >= K and (n - K) % 2 == 0 else 5.0)
    assert alt.first("state", "SAFE_STOP") == K + 8
    # A duration that is not a number is an overrun.
    nan = sf.Rig().run(K + 20, call_us=lambda n: float("nan") if n >= K else 5.0)
    assert nan.first("state", "SAFE_STOP") == K + 4
    assert rec.state[-1] == "ASSIST"


@pytest.mark.parametrize(("rate_rad_s", "reaction_ms"), [(2.0, 8), (10.0, 2)])
def test_plausible_drift_that_drives_the_observer_off_is_divergence(
    rate_rad_s: float, reaction_ms: int
) -> None:
    # The knee encoder drifts away from the truth at 2 or 10 rad/s: every frame is within the
    # DBC range and the speed bound, but the observer's innovation leaves the 0.01 rad gate.
    rec = run(
        sf.replace(
            ENC,
            K,
            lambda n, d: sf.encoder_frame(S[n, 0], S[n, 1] + rate_rad_s * (n - K + 1) * 1e-3, n),
        ),
        K + 50,
    )
    assert all(v[0] == 0 for v in rec.verdicts[K : K + reaction_ms])
    assert rec.first("state", "SAFE_STOP", K) == K + reaction_ms - 1
    assert rec.fault[K + reaction_ms - 1] == "DIVERGENCE"


# --- 5 % loss and 1 % corruption (issue 5, Tests) ------------------------------------------------


@pytest.mark.parametrize("seed", [5, 11, 2024])
def test_cop_step_keeps_assisting_under_5_percent_loss_and_1_percent_corruption(seed: int) -> None:
    f = sf.loss_and_corruption(seed=seed)
    assert not f["safe_stop"], f
    assert f["frames_received"] < 0.96 * f["frames_sent"]  # the loss really happened
    assert f["frames_rejected"] > 40  # and the corruption (1 % of ~8550 frames)
    assert f["grf_rms_nm"] < 0.5 and f["obs_rms_nm"] < 0.5
    assert f["obs_max_nm"] < 5.0
    assert f["id_max_nm"] < 10.0 and f["grf_max_nm"] < 10.0


def test_loss_and_corruption_through_the_hil_fault_bus() -> None:
    # The same figures with the rig's fault-injecting bus (hil/faults.py, seeded) in lockstep:
    # plant node, python-can virtual bus, FaultInjectingBus, EstimatorNode.
    root = str(Path(__file__).resolve().parent.parent)
    if root not in sys.path:
        sys.path.insert(0, root)
    runner = pytest.importorskip("hil.runner")
    faults = pytest.importorskip("hil.faults")
    spec = (faults.parse_fault("drop:0.05"), faults.parse_fault("corrupt:0.01"))
    a = runner.run(runner.RigConfig(scenario="cop-step"))
    b = runner.run(runner.RigConfig(scenario="cop-step", faults=spec))
    assert b.injected["drop:0.05"] > 300 and b.injected["corrupt:0.01"] > 40
    assert b.frames_rejected >= b.injected["corrupt:0.01"] * 0.9
    assert "SAFE_STOP" not in set(b.history["state"])
    d = {k: b.history[k] - a.history[k] for k in ("id_nm", "grf_nm", "obs_nm")}
    rms = {k: float(np.sqrt(np.mean(v**2))) for k, v in d.items()}
    peak = {k: float(np.abs(v).max()) for k, v in d.items()}
    assert rms["grf_nm"] < 0.5 and rms["obs_nm"] < 0.5, rms
    assert peak["obs_nm"] < 5.0 and peak["id_nm"] < 10.0 and peak["grf_nm"] < 10.0, peak


@pytest.mark.parametrize(
    ("fault", "degraded", "stop", "code"),
    [
        ("silence:insole@1.0s+30ms", K + 3, K + 9, "INSOLE_TIMEOUT"),
        ("drop:drive@1.0s", K + 3, K + 9, "DRIVE_TIMEOUT"),
        ("corrupt:insole@1.0s", K + 3, K + 9, "INSOLE_INVALID"),
        ("masquerade=0x123:encoder@1.0s", K + 3, K + 9, "ENCODER_TIMEOUT"),
        ("delay=2ms:encoder@1.0s", K + 3, K + 9, "ENCODER_TIMEOUT"),
        # the first frozen frame is the genuine one of cycle K: repetitions from K + 1
        ("freeze:encoder@1.0s", K + 4, K + 10, "ENCODER_INVALID"),
        ("repeat:encoder@1.0s+5ms", None, None, None),
        ("reorder:encoder@1.0s+1ms", None, None, None),
        ("insert:encoder@1.0s+1ms", None, None, None),
    ],
)
def test_the_rig_fault_bus_gives_the_documented_reactions(
    fault: str, degraded: int | None, stop: int | None, code: str | None
) -> None:
    # The same ladder through hil's FaultInjectingBus (lockstep rig, plant node, python-can).
    root = str(Path(__file__).resolve().parent.parent)
    if root not in sys.path:
        sys.path.insert(0, root)
    runner = pytest.importorskip("hil.runner")
    faults = pytest.importorskip("hil.faults")
    r = runner.run(runner.RigConfig(scenario="cop-step", faults=(faults.parse_fault(fault),)))
    state, codes = list(r.history["state"]), list(r.history["fault"])
    first = {
        s: next((n for n in range(K, len(state)) if state[n] == s), None)
        for s in ("DEGRADED", "SAFE_STOP")
    }
    assert first["DEGRADED"] == degraded
    assert first["SAFE_STOP"] == stop
    if stop is not None:
        assert codes[stop] == code and set(state[stop:]) == {"SAFE_STOP"}
