"""The simulated leg of the rig: the open-loop replay and the closed loop stepped per cycle.

:class:`OpenLoopPlant`
    Replays the simulator's run of the scenario (the same truth and the same noisy readings as
    ``orthosis simulate``): the motor torque does not reach the knee (the drive runs on the
    bench), so the estimates over the wire can be compared with the offline ones sample for
    sample.
:class:`ClosedLoopPlant`
    Steps the leg one RK4 step at a time (DESIGN.md section 9): the knee receives the wearer's
    torque plus the motor torque, the latter held over the step (it arrives over CAN, through the
    drive's lag and watchdog, :mod:`hil.drive`). The wearer is the simulator's computed-torque
    controller on its own model: it does not know the motor torque and feels it only through the
    tracking error, optionally after a neural delay (:class:`DelayedController`). The stepping is
    the simulator's (:class:`orthosis.sim.Plant`, :class:`orthosis.sim.SensorStream`), all physics
    the core's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import ConfigError
from orthosis.sim.plant import Plant, Progress
from orthosis.sim.scenarios import Scenario
from orthosis.sim.sensors import SensorStream

__all__ = ["ClosedLoopPlant", "DelayedController", "OpenLoopPlant"]

KNEE = 1


class OpenLoopPlant:
    """The simulator's run of a scenario, sample by sample; the motor does not reach the knee.

    The truth and the readings are those of ``orthosis simulate`` (:func:`~orthosis.sim.runner.
    simulate_truth` and :func:`~orthosis.sim.runner.sense`, the scenario's seeded noise).

    Parameters
    ----------
    scenario : orthosis.sim.scenarios.Scenario
        The scenario (its controller's ``duration_s`` sets the number of cycles).
    stages : callable, optional
        ``stages(label, unit) -> progress or None`` (:data:`hil.rig.Stages`): the progress of the
        precomputation (plant, sensors).
    """

    closed_loop = False

    def __init__(
        self, scenario: Scenario, stages: Callable[[str, str], Progress | None] | None = None
    ) -> None:
        from orthosis.sim.runner import sense, simulate_truth

        def stage(what: str) -> Progress | None:
            return stages(f"{scenario.name}: {what}", "sample") if stages is not None else None

        self.scenario = scenario
        self.truth = simulate_truth(scenario, stage("plant"))
        self.sensors = sense(scenario, self.truth, stage("sensors"))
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
