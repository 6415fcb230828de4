"""The plant node of the rig: the simulated leg, its sensors and the knee drive, on the bus.

Every cycle ``n`` the plant node sends, at the sample instant ``t_n = n dt``, the drive's
``DriveFeedback`` and the sensors' ``JointEncoder`` and ``Insole`` frames (encoded by the core's
codec with their E2E header: the sample through :func:`orthosis.wire.sample_frames`); then it
takes the knee-torque commands the node sent, and the plant integrates the step
``[t_n, t_{n+1}]``.

Two plants:

:class:`OpenLoopPlant`
    Replays the simulator's run of the scenario (the same truth and the same noisy readings as
    ``orthosis simulate``): the motor torque does not reach the
    knee (the drive runs on the bench), so the estimates over the wire can be compared with the
    offline ones sample for sample.
:class:`ClosedLoopPlant`
    Steps the leg one RK4 step at a time (DESIGN.md section 9): the knee receives the wearer's
    torque
    plus the motor torque, the latter held over the step (it arrives over CAN, through the
    :class:`Drive`'s lag and watchdog). The wearer is the simulator's computed-torque controller
    on its own model: it does not know the motor torque and feels it only through the tracking
    error, optionally after a neural delay. The stepping is the simulator's
    (:class:`orthosis.sim.Plant`, :class:`orthosis.sim.SensorStream`), all physics the core's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import can
import numpy as np
from numpy.typing import NDArray

from orthosis import _core, wire
from orthosis.errors import ConfigError, FrameError
from orthosis.node import FrameMessage
from orthosis.sim.plant import Plant
from orthosis.sim.scenarios import Scenario
from orthosis.sim.sensors import SensorStream

__all__ = [
    "ClosedLoopPlant",
    "Drive",
    "DriveParams",
    "OpenLoopPlant",
    "PlantNode",
]

KNEE = 1


@dataclass(frozen=True)
class DriveParams:
    """The knee drive: a first-order torque lag with its own command watchdog.

    Attributes
    ----------
    lag_s : float
        Time constant of the torque response, s (a current-controlled motor behind a gear:
        a few milliseconds).
    watchdog_s : float
        A command older than this is stale: the drive enters WATCHDOG and ramps its target to
        zero, s.
    watchdog_ramp_s : float
        Time the watchdog ramp takes from the hard limit to zero, s (the ramp rate is
        ``limit_nm / watchdog_ramp_s``).
    limit_nm : float
        The drive's own torque saturation, N m.
    """

    lag_s: float = 0.003
    watchdog_s: float = 0.005
    watchdog_ramp_s: float = 0.1
    limit_nm: float = 120.0

    def __post_init__(self) -> None:
        for name in ("lag_s", "watchdog_s", "watchdog_ramp_s", "limit_nm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"drive.{name} must be finite and > 0, got {value}")


class Drive:
    """The knee drive: checks the command frames, follows them with a lag, guards them by watchdog.

    The drive applies the setpoint of a valid ``KneeTorqueCommand`` in the modes ASSIST, DEGRADED
    and ZERO_TORQUE (in which the estimator ramps the setpoint to zero itself), and zero in OFF.
    A frame that fails the E2E check (CRC, repeated or out-of-sequence counter) or the decoding
    is ignored. When no valid command has come for ``watchdog_s`` the target ramps to zero at
    ``limit_nm / watchdog_ramp_s``; a new valid command ends the watchdog. The output follows
    the target through the exact discretization of the first-order lag, once per step, and is
    held over the step.

    Parameters
    ----------
    params : DriveParams
        Lag, watchdog and saturation.
    dt_s : float
        Step, s.
    """

    def __init__(self, params: DriveParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = float(dt_s)
        self.alpha = 1.0 - math.exp(-self.dt_s / params.lag_s)
        self.command_id = wire.frame_id("KneeTorqueCommand")
        self._e2e = _core.E2eState()
        self.torque_nm = 0.0
        self.target_nm = 0.0
        self.state = "DISABLED"
        self.last_counter = 15
        self.last_command_us: int | None = None
        self.accepted = 0
        self.rejected = 0

    def receive(self, can_id: int, data: bytes, t_us: int) -> bool:
        """Take one frame from the bus (only commands matter to the drive).

        Parameters
        ----------
        can_id : int
            CAN ID.
        data : bytes
            Frame data.
        t_us : int
            Arrival time, us.

        Returns
        -------
        bool
            True if it was a valid command and became the target.
        """
        if can_id != self.command_id:
            return False
        try:
            ok = self._e2e.check(can_id, data)
            signals = _core.wire_decode(can_id, data, choices=True)
        except FrameError:
            self.rejected += 1
            return False
        setpoint = float(signals["KneeTorqueSetpoint"])
        mode = str(signals["Mode"])
        target = setpoint if mode in ("ASSIST", "DEGRADED", "ZERO_TORQUE") else 0.0
        lim = self.params.limit_nm
        self.target_nm = min(lim, max(-lim, target))
        self.last_counter = int(ok["counter"])
        self.last_command_us = int(t_us)
        self.state = "ENABLED"
        self.accepted += 1
        return True

    def update(self, t_us: int) -> float:
        """Advance the drive to the step starting at `t_us`; return the torque held over it.

        Parameters
        ----------
        t_us : int
            Start of the step, us.

        Returns
        -------
        float
            Motor knee torque over the step, N m.
        """
        p = self.params
        if self.last_command_us is not None and t_us - self.last_command_us > p.watchdog_s * 1e6:
            self.state = "WATCHDOG"
            step = p.limit_nm / p.watchdog_ramp_s * self.dt_s
            if abs(self.target_nm) <= step:
                self.target_nm = 0.0
            else:
                self.target_nm -= math.copysign(step, self.target_nm)
        self.torque_nm += self.alpha * (self.target_nm - self.torque_nm)
        return self.torque_nm

    def feedback_signals(self) -> dict[str, Any]:
        """Signals of the ``DriveFeedback`` frame: the torque applied now.

        Returns
        -------
        dict
            DBC signal name to value.
        """
        return {
            "DriveState": self.state,
            "MotorTorque": self.torque_nm,
            "LastCommandCounter": self.last_counter,
        }


class OpenLoopPlant:
    """The simulator's run of a scenario, sample by sample; the motor does not reach the knee.

    The truth and the readings are those of ``orthosis simulate`` (:func:`~orthosis.sim.runner.
    simulate_truth` and :func:`~orthosis.sim.runner.sense`, the scenario's seeded noise).

    Parameters
    ----------
    scenario : orthosis.sim.scenarios.Scenario
        The scenario (its controller's ``duration_s`` sets the number of cycles).
    """

    closed_loop = False

    def __init__(self, scenario: Scenario) -> None:
        from orthosis.sim.runner import sense, simulate_truth

        self.scenario = scenario
        self.truth = simulate_truth(scenario)
        self.sensors = sense(scenario, self.truth)
        self.samples = self.sensors.samples
        self.n_cycles = int(self.samples.shape[0])
        self.dt_s = scenario.dt_s

    def sample(self, n: int) -> NDArray[np.float64]:
        """Return cycle `n`'s readings ``[ankle, knee, toe_n, heel_n, toe_s, heel_s]``."""
        row: NDArray[np.float64] = self.samples[n]
        return row

    def step(self, n: int, motor_nm: float) -> None:
        """Nothing to integrate: the run is precomputed and the motor is on the bench."""

    def record(self) -> dict[str, NDArray[Any]]:
        """Return the truth: time, angles, reference, wearer / motor / total knee torques."""
        t = self.truth
        n = t.time_us.shape[0]
        return {
            "time_us": t.time_us,
            "q": t.q,
            "q_reference": t.q_reference,
            "wearer_nm": t.torque_nm[:, KNEE],
            "motor_nm": np.zeros(n),
            "knee_torque_nm": t.torque_nm[:, KNEE],
            "samples": self.samples,
            "valid": self.sensors.valid,
        }


class DelayedController:
    """The wearer's controller seeing the state ``delay_s`` late (a neural delay).

    Wraps :class:`orthosis.sim.ComputedTorqueController`: its feedforward follows the reference at
    ``t``, its feedback (and inverse dynamics) use the state at ``t - delay_s``, interpolated
    linearly between the recorded samples (before ``t = 0`` the initial rest state).

    Parameters
    ----------
    controller : ComputedTorqueController
        The wearer's controller.
    delay_s : float
        The delay, at least one sample period, s.
    dt_s : float
        Sample period, s.
    capacity : int
        Samples to keep (the run's length).
    """

    def __init__(self, controller: Any, delay_s: float, dt_s: float, capacity: int) -> None:
        self.inner = controller
        self.reference = controller.reference
        self.model = controller.model
        self.delay_s = float(delay_s)
        self.dt_s = float(dt_s)
        self.q = np.empty((capacity, 2))
        self.qd = np.empty((capacity, 2))
        self.count = 0

    def record(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        """Store the state of the next sample instant."""
        self.q[self.count] = q
        self.qd[self.count] = qd
        self.count += 1

    def torque(self, t_s: float, q: NDArray[np.float64], qd: NDArray[np.float64]) -> Any:
        """Return the torque for the delayed state (the live `q`, `qd` only at the start)."""
        ts = t_s - self.delay_s
        if self.count == 0:
            # Before the first sample is recorded the wearer is at rest in the start posture.
            return self.inner.torque(t_s, q, qd)
        if ts <= 0.0:
            return self.inner.torque(t_s, self.q[0], self.qd[0])
        pos = ts / self.dt_s
        i = min(int(pos), self.count - 1)
        frac = pos - i
        if i >= self.count - 1 or frac <= 1e-12:
            return self.inner.torque(t_s, self.q[i], self.qd[i])
        qs = self.q[i] + frac * (self.q[i + 1] - self.q[i])
        qds = self.qd[i] + frac * (self.qd[i + 1] - self.qd[i])
        return self.inner.torque(t_s, qs, qds)


class ClosedLoopPlant:
    """The leg stepped one cycle at a time, with the motor torque added at the knee.

    The simulator's :class:`orthosis.sim.Plant` (RK4, controller at every stage, motor torque held
    over the step) and :class:`orthosis.sim.SensorStream` (the sensor model one sample at a time,
    the scenario's seeded noise).

    Parameters
    ----------
    scenario : orthosis.sim.scenarios.Scenario
        Plant, controller, foot, sensors and seed.
    neural_delay_s : float
        The wearer's controller sees the state this long ago (0: continuously, at every RK4
        stage; otherwise at least one sample period), s.
    """

    closed_loop = True

    def __init__(self, scenario: Scenario, neural_delay_s: float = 0.0) -> None:
        self.scenario = scenario
        model = scenario.plant_model()
        controller: Any = scenario.controller(model)
        self.dt_s = scenario.dt_s
        self.dt_us = round(self.dt_s * 1e6)
        c = scenario.table["controller"]
        self.n_cycles = round(c["duration_s"] / self.dt_s) + 1
        if not (math.isfinite(neural_delay_s) and neural_delay_s >= 0.0):
            raise ConfigError(f"neural delay must be >= 0 s, got {neural_delay_s}")
        if 0.0 < neural_delay_s < self.dt_s:
            raise ConfigError(
                f"neural delay must be 0 or at least one step ({self.dt_s} s), got {neural_delay_s}"
            )
        self.neural_delay_s = float(neural_delay_s)
        self.delayed: DelayedController | None = None
        if neural_delay_s > 0.0:
            self.delayed = DelayedController(controller, neural_delay_s, self.dt_s, self.n_cycles)
            controller = self.delayed
        self.reference = scenario.reference()
        foot = scenario.foot()
        self.plant = Plant(model, controller, foot, self.dt_s)
        self.sensors = SensorStream(
            scenario.sensor_settings(), foot, np.random.default_rng(scenario.seed), self.dt_s
        )
        n = self.n_cycles
        self.q = np.empty((n, 2))
        self.wearer = np.empty((n, 2))
        self.motor = np.zeros(n)
        self.samples = np.empty((n, 6))
        self._sampled = -1

    def sample(self, n: int) -> NDArray[np.float64]:
        """Record the truth at ``t_n`` and return the readings of cycle `n`.

        Parameters
        ----------
        n : int
            Cycle index; must be the plant's current step.

        Returns
        -------
        ndarray
            ``[ankle, knee_flexion, toe_n, heel_n, toe_s, heel_s]`` (rad, rad, N, N, N, N).
        """
        row: NDArray[np.float64]
        if self._sampled == n:
            row = self.samples[n]
            return row
        if n != self.plant.index:
            raise ConfigError(f"closed-loop plant is at step {self.plant.index}, not {n}")
        s = self.plant.sample()
        if self.delayed is not None:
            self.delayed.record(s.q, s.qd)
        reading = self.sensors.read(s.time_us, s.q, s.ground_force_n, s.cop_m)
        self.q[n] = s.q
        self.wearer[n] = s.torque_nm
        self.motor[n] = s.motor_torque_nm
        self.samples[n] = reading.sample
        self._sampled = n
        row = self.samples[n]
        return row

    def step(self, n: int, motor_nm: float) -> None:
        """Integrate ``[t_n, t_{n+1}]`` with `motor_nm` held at the knee.

        Parameters
        ----------
        n : int
            Current step (sampled already).
        motor_nm : float
            Motor knee torque over the step, N m.
        """
        if n != self.plant.index or self._sampled != n:
            raise ConfigError(f"closed-loop plant: step {n} out of order (at {self.plant.index})")
        if n + 1 >= self.n_cycles:
            return
        self.plant.motor_torque_nm = float(motor_nm)
        self.plant.step()

    def record(self) -> dict[str, NDArray[Any]]:
        """Return the truth of the cycles sampled so far (as :meth:`OpenLoopPlant.record`)."""
        n = self._sampled + 1
        time_us = np.arange(n, dtype=np.int64) * self.dt_us
        q_ref, _, _ = self.reference.evaluate(time_us * 1e-6)
        return {
            "time_us": time_us,
            "q": self.q[:n],
            "q_reference": q_ref,
            "wearer_nm": self.wearer[:n, KNEE],
            "motor_nm": self.motor[:n],
            "knee_torque_nm": self.wearer[:n, KNEE] + self.motor[:n],
            "samples": self.samples[:n],
            "valid": np.ones((n, 3), dtype=bool),
        }


def decoded_sample(frames: list[bytes]) -> list[float]:
    """The sample a receiver decodes from its ``[JointEncoder, Insole]`` frames' data.

    Parameters
    ----------
    frames : list of bytes
        The encoder's and the insole's frame data.

    Returns
    -------
    list of float
        ``[ankle, knee_flexion, toe_n, heel_n, toe_shear, heel_shear]`` (rad, rad, N, N, N, N).
    """
    enc = _core.wire_decode(wire.frame_id("JointEncoder"), frames[0])
    ins = _core.wire_decode(wire.frame_id("Insole"), frames[1])
    return [
        float(enc["AnkleAngle"]),
        float(enc["KneeFlexion"]),
        float(ins["ToeNormalForce"]),
        float(ins["HeelNormalForce"]),
        float(ins["ToeShearForce"]),
        float(ins["HeelShearForce"]),
    ]


class PlantNode:
    """Puts a plant and its drive on the bus.

    Parameters
    ----------
    bus : can.BusABC
        The plant's bus (its own ``Bus`` object on the rig's channel).
    plant : OpenLoopPlant or ClosedLoopPlant
        The simulated leg and sensors.
    drive : Drive
        The knee drive (receives the commands, reports the torque).
    log_timestamp : callable
        Returns the timestamp (s) to stamp sent frames with.
    """

    def __init__(self, bus: can.BusABC, plant: Any, drive: Drive, log_timestamp: Any) -> None:
        self.bus = bus
        self.plant = plant
        self.drive = drive
        self.log_timestamp = log_timestamp
        self.feedback_id = wire.frame_id("DriveFeedback")
        #: Cycles prepared so far: each sender's frame count, which gives its alive counter.
        self.prepared = 0
        self.sent = 0
        self.sent_lengths: list[int] = []
        self.sent_frames: list[tuple[int, bytes]] = []
        self.send_errors = 0
        self.motor_nm: list[float] = []
        #: The SYNC counter each prepared sample echoes (15: no SYNC yet).
        self.sample_syncs: list[int] = []
        #: Each prepared sample as its frames carry it (quantized): the readings a receiver
        #: decodes, ``[ankle, knee_flexion, toe_n, heel_n, toe_shear, heel_shear]``.
        self.decoded: list[list[float]] = []
        self._pending: list[can.Message] = []

    def prepare(self, n: int) -> list[can.Message]:
        """Sample cycle `n` and encode its frames: drive feedback, encoders, insole.

        Parameters
        ----------
        n : int
            Cycle index.

        Returns
        -------
        list of can.Message
            The frames, in sending order (also kept for :meth:`transmit`).
        """
        s = self.plant.sample(n)
        counter = wire.alive_counter(self.prepared)
        self.prepared += 1
        feedback = _core.wire_encode("DriveFeedback", self.drive.feedback_signals(), counter)
        # The sensors sample on the SYNC (the node's last command frame the drive took) and echo
        # its counter (15 before the first): the node puts the readings into their sample
        # whatever their arrival time.
        sensors = wire.sample_frames(s, counter, sync=self.drive.last_counter)
        self.sample_syncs.append(self.drive.last_counter)
        self.decoded.append(decoded_sample([data for _, data in sensors]))
        self._pending = [
            FrameMessage(arbitration_id=can_id, is_extended_id=False, data=data)
            for can_id, data in [(self.feedback_id, feedback), *sensors]
        ]
        return self._pending

    def transmit(self) -> int:
        """Send the prepared frames now.

        Returns
        -------
        int
            :func:`time.perf_counter_ns` when the last frame's ``send()`` returned.
        """
        stamp = self.log_timestamp()
        for msg in self._pending:
            msg.timestamp = stamp
            try:
                self.bus.send(msg)
            except can.CanError:
                self.send_errors += 1
                continue
            self.sent += 1
            self.sent_lengths.append(len(msg.data))
            self.sent_frames.append((int(msg.arbitration_id), bytes(msg.data)))
        self._pending = []
        return time.perf_counter_ns()

    def send_sensors(self, n: int) -> int:
        """Prepare and transmit cycle `n`'s frames (:meth:`prepare`, :meth:`transmit`).

        Parameters
        ----------
        n : int
            Cycle index.

        Returns
        -------
        int
            :func:`time.perf_counter_ns` when the last sensor frame's ``send()`` returned.
        """
        self.prepare(n)
        return self.transmit()

    def take_commands(self, t_us: int, timeout_s: float = 0.0) -> int:
        """Receive what the node sent (the drive takes the commands).

        With a timeout, waits up to it for the first command, then takes whatever else is
        queued without waiting.

        Parameters
        ----------
        t_us : int
            Current time, us (the drive's watchdog clock).
        timeout_s : float
            Longest wait for a command, s.

        Returns
        -------
        int
            Valid commands taken.
        """
        taken = 0
        wait = timeout_s
        deadline = time.perf_counter() + timeout_s
        while True:
            msg = self.bus.recv(max(0.0, wait))
            if msg is None:
                break
            if self.drive.receive(int(msg.arbitration_id), bytes(msg.data), t_us):
                taken += 1
            wait = 0.0 if taken else deadline - time.perf_counter()
        return taken

    def advance(self, n: int, t_us: int) -> float:
        """Update the drive and integrate the step ``[t_n, t_{n+1}]``.

        Parameters
        ----------
        n : int
            Cycle index.
        t_us : int
            Start of the step, us.

        Returns
        -------
        float
            The motor torque held over the step, N m.
        """
        torque = self.drive.update(t_us)
        self.motor_nm.append(torque)
        self.plant.step(n, torque)
        return torque
