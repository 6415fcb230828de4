"""The plant node of the rig: the simulated leg, its sensors and the knee drive, on the bus.

Every cycle ``n`` the plant node sends, at the sample instant ``t_n = n dt``, the drive's
``DriveFeedback`` and the sensors' ``JointEncoder`` and ``Insole`` frames (encoded by the core's
codec with their E2E header: the sample through :func:`orthosis.wire.sample_frames`); then it
takes the knee-torque commands the node sent, and the plant integrates the step
``[t_n, t_{n+1}]``.

The leg (:class:`OpenLoopPlant`, :class:`ClosedLoopPlant`) is in :mod:`hil.leg`, the drive
(:class:`Drive`, :class:`DriveParams`) in :mod:`hil.drive`; both are importable from here too.
"""

from __future__ import annotations

import time
from typing import Any

import can

from hil.drive import Drive, DriveParams
from hil.leg import ClosedLoopPlant, OpenLoopPlant
from orthosis import _core, wire
from orthosis.node import FrameMessage

__all__ = [
    "ClosedLoopPlant",
    "Drive",
    "DriveParams",
    "OpenLoopPlant",
    "PlantNode",
]


def decoded_sample(frames: list[bytes]) -> list[float]:
    """Return the sample a receiver decodes from its ``[JointEncoder, Insole]`` frames' data.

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

    def prepare(self, n: int, synced: bool = True) -> list[can.Message]:
        """Sample cycle `n` and encode its frames: drive feedback, encoders, insole.

        Parameters
        ----------
        n : int
            Cycle index.
        synced : bool
            The SYNC of sample `n` came (:meth:`take_sync`): the sensors sample on it and echo its
            counter. Without it they take no sample this cycle (a sensor samples on a SYNC, not
            on its own clock), and only the drive's feedback goes out.

        Returns
        -------
        list of can.Message
            The frames, in sending order (also kept for :meth:`transmit`).
        """
        s = self.plant.sample(n)
        counter = wire.alive_counter(self.prepared)
        self.prepared += 1
        feedback = _core.wire_encode("DriveFeedback", self.drive.feedback_signals(), counter)
        # The node puts the readings into the sample whose SYNC they echo, whatever their
        # arrival time.
        sync = wire.alive_counter(n)
        sensors = wire.sample_frames(s, counter, sync=sync)
        self.sample_syncs.append(sync if synced else 15)
        self.decoded.append(decoded_sample([data for _, data in sensors]))
        frames = [(self.feedback_id, feedback), *(sensors if synced else [])]
        self._pending = [
            FrameMessage(arbitration_id=can_id, is_extended_id=False, data=data)
            for can_id, data in frames
        ]
        return self._pending

    def take_sync(self, n: int, t_us: int, timeout_s: float = 0.0) -> bool:
        """Receive what the node sent until the SYNC of sample `n` has come, or `timeout_s`.

        The SYNC of sample `n` is the node's `n`-th command frame (counting from 0): its alive
        counter is ``wire.alive_counter(n)``. The drive takes every command on the way; what else
        is queued is taken without waiting.

        Parameters
        ----------
        n : int
            Cycle index.
        t_us : int
            Current time, us (the drive's watchdog clock).
        timeout_s : float
            Longest wait for the SYNC, s.

        Returns
        -------
        bool
            Whether the SYNC of sample `n` came.
        """
        want = wire.alive_counter(n)
        seen = self.drive.last_counter == want and self.drive.accepted > n
        deadline = time.perf_counter() + timeout_s
        while True:
            wait = 0.0 if seen else max(0.0, deadline - time.perf_counter())
            msg = self.bus.recv(wait)
            if msg is None:
                if seen or time.perf_counter() >= deadline:
                    return seen
                continue
            if self.drive.receive(int(msg.arbitration_id), bytes(msg.data), t_us):
                seen = seen or self.drive.last_counter == want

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

        Returns :func:`time.perf_counter_ns` when the last sensor frame's ``send()`` returned.
        """
        self.prepare(n)
        return self.transmit()

    def take_commands(self, t_us: int, timeout_s: float = 0.0) -> int:
        """Receive what the node sent (the drive takes the commands).

        With a timeout, waits up to it for the first command, then takes whatever else is
        queued without waiting. ``t_us`` and ``timeout_s`` are those of :meth:`take_sync` (the
        wait is for any command); returns the number of valid commands taken.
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
