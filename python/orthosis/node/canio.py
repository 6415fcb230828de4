"""The node's CAN I/O: which frames are the contract's, cheap frame copies, receive and send.

:func:`is_contract_frame` is the one place that says which received frames the core is given: a
classic CAN data frame with an 11-bit ID. Remote, error, extended-ID and CAN FD frames are not part
of the contract (docs/frames.md); the node counts them as rejected, and they neither end a cycle's
wait for an input nor start a synchronised node. Every use (the loop's wait, the first-frame wait
of ``sync``, the core's input list, :func:`frames_of` for logs) goes through it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Sequence
from typing import Any, Protocol

import can

from orthosis.node.clock import CycleClock

__all__ = [
    "NOT_A_CONTRACT_FRAME",
    "FrameListener",
    "FrameMessage",
    "NodeBus",
    "copy_frame",
    "frames_of",
    "is_contract_frame",
]

log = logging.getLogger("orthosis.node")

class FrameListener(Protocol):
    """What the node gives its frames to: a :class:`can.Listener`, or anything with this method."""

    def on_message_received(self, msg: can.Message) -> None:
        """Take one frame received or sent by the node (sent frames: ``is_rx = False``)."""


#: Node-level verdict for a frame the core is never given (remote, error, extended-ID or FD frame).
NOT_A_CONTRACT_FRAME = -1


def is_contract_frame(msg: can.Message) -> bool:
    """Whether a received frame can be a frame of the contract (the core is given only these).

    Parameters
    ----------
    msg : can.Message
        A received frame.

    Returns
    -------
    bool
        True for a classic (not FD) data frame with an 11-bit ID; False for remote, error,
        extended-ID and FD frames.
    """
    return not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd)


def frames_of(messages: Iterable[can.Message]) -> list[tuple[int, bytes]]:
    """Convert python-can messages to the core's ``(can_id, data)`` input list.

    Parameters
    ----------
    messages : iterable of can.Message
        Received messages.

    Returns
    -------
    list of (int, bytes)
        The contract frames (:func:`is_contract_frame`), in order: what the node gives the core.
    """
    return [(int(m.arbitration_id), bytes(m.data)) for m in messages if is_contract_frame(m)]


class FrameMessage(can.Message):
    """A :class:`can.Message` that copies cheaply.

    python-can's ``virtual`` interface deep-copies every frame once per receiving bus; the generic
    :func:`copy.deepcopy` of a message (its channel and data through the copy machinery) was the
    largest single cost of a soft-HIL cycle. The data are copied as a new ``bytearray`` and the
    channel (a str or int, immutable) is shared; everything else is a plain value.
    """

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any] | None) -> FrameMessage:
        """Copy the frame (see the class docstring)."""
        return copy_frame(self)


def copy_frame(m: can.Message) -> FrameMessage:
    """Copy a frame as a :class:`FrameMessage`: new data, shared (immutable) channel.

    Parameters
    ----------
    m : can.Message
        The frame.

    Returns
    -------
    FrameMessage
    """
    return FrameMessage(
        timestamp=m.timestamp,
        arbitration_id=m.arbitration_id,
        is_extended_id=m.is_extended_id,
        is_remote_frame=m.is_remote_frame,
        is_error_frame=m.is_error_frame,
        channel=m.channel,
        dlc=m.dlc,
        data=bytearray(m.data),
        is_fd=m.is_fd,
        is_rx=m.is_rx,
        bitrate_switch=m.bitrate_switch,
        error_state_indicator=m.error_state_indicator,
    )


class NodeBus:
    """The node's side of a python-can bus: receive and send, errors counted, frames to listeners.

    The node never raises out of its loop for what the bus does: a receive or send error is
    counted in ``errors["recv"]`` / ``errors["send"]`` and logged.

    Parameters
    ----------
    bus : can.BusABC
        The bus (not shut down here).
    clock : CycleClock
        The node's clock: receive timeouts, and the timestamps of frames received in simulated
        time and of every frame sent.
    listeners : sequence of FrameListener
        Every frame the node takes and sends is given to each (sent frames: ``is_rx = False``).
    channel : str, optional
        Channel written into the sent frames.
    errors : dict of str to int
        The counters to count ``"recv"`` and ``"send"`` errors in (shared with the node).
    """

    def __init__(
        self,
        bus: can.BusABC,
        clock: CycleClock,
        listeners: Sequence[FrameListener],
        channel: str | None,
        errors: dict[str, int],
    ) -> None:
        self.bus = bus
        self.clock = clock
        self.listeners = listeners
        self.channel = channel
        self.errors = errors
        #: The last :meth:`receive` ended in a bus error.
        self.failed = False

    def emit(self, msg: can.Message) -> None:
        """Give a frame to every listener."""
        for listener in self.listeners:
            listener.on_message_received(msg)

    def receive(self, timeout_s: float, context: str) -> can.Message | None:
        """One ``recv`` from the bus: a frame another node sent, or None.

        Echoes of the node's own transmissions (``receive_own_messages``) are returned too
        (``is_rx`` False); the caller skips them. A frame received on a simulated clock is
        stamped with the simulated time. The frame is not given to the listeners (:meth:`emit`
        does that when the node takes it).

        Parameters
        ----------
        timeout_s : float
            Longest wait, s.
        context : str
            Prefix of the warning logged on a receive error.

        Returns
        -------
        can.Message or None
            None when nothing came in time or the bus raised (then :attr:`failed` is True).
        """
        self.failed = False
        try:
            msg = self.bus.recv(timeout_s)
        except can.CanError as exc:
            self.errors["recv"] += 1
            self.failed = True
            log.warning("%sreceive error: %s", context, exc)
            return None
        if msg is not None and msg.is_rx and self.clock.simulated:
            msg.timestamp = self.clock.log_timestamp()
        return msg

    def send(self, n: int, can_id: int, data: bytes) -> int:
        """Send one frame of cycle `n` and give it to the listeners.

        Parameters
        ----------
        n : int
            Cycle index (for the warning on a send error).
        can_id : int
            CAN ID (11 bits).
        data : bytes
            Frame data.

        Returns
        -------
        int
            :func:`time.perf_counter_ns` when ``send()`` returned; 0 if it failed.
        """
        msg = FrameMessage(
            timestamp=self.clock.log_timestamp(),
            arbitration_id=int(can_id),
            is_extended_id=False,
            data=bytes(data),
            is_rx=False,
            channel=self.channel,
        )
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            self.errors["send"] += 1
            log.warning("cycle %d: send of 0x%03X failed: %s", n, can_id, exc)
            return 0
        done = time.perf_counter_ns()
        self.emit(msg)
        return done
