"""The knee drive of the rig: a first-order torque lag with its own command watchdog.

The drive takes the estimator's ``KneeTorqueCommand`` frames (E2E-checked), follows their setpoint
through the lag and ramps to zero on its own when the commands stop (its watchdog); it reports the
torque it applies in ``DriveFeedback`` (sent by the plant node, :mod:`hil.plant`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from orthosis import _core, wire
from orthosis.errors import ConfigError, FrameError

__all__ = ["Drive", "DriveParams"]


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
