"""The frame log: the frames the node received and sent, in a file CAN tools read."""

from __future__ import annotations

import queue
import threading
from pathlib import Path
from typing import Any

import can

from orthosis.errors import ConfigError

__all__ = ["FrameLog"]


class FrameLog(can.Listener):
    """Writes every frame it is given to a log file that python-can and other CAN tools read.

    The format follows the suffix (python-can's :class:`can.Logger`): ``.blf`` (Vector binary
    logging), ``.asc`` (Vector ASCII) or ``.log`` (candump); each keeps the direction (received /
    sent). The writing is off the node's real-time path: either in a background thread
    (``deferred=False``, for long runs on a device) or all at once in :meth:`stop`
    (``deferred=True``, the rig's choice: a run of seconds fits in memory, and a writer that
    compresses a BLF block cannot then delay a cycle).

    Parameters
    ----------
    path : str or pathlib.Path
        The log file (``.blf``, ``.asc`` or ``.log``).
    deferred : bool
        Keep the frames in memory and write them in :meth:`stop`.
    log_channel : int
        The channel number every frame is logged on (the given frames' ``channel`` is set to it).

    Attributes
    ----------
    received, sent : int
        Frames logged in each direction.
    """

    SUFFIXES = (".blf", ".asc", ".log")

    def __init__(self, path: str | Path, deferred: bool = False, log_channel: int = 1) -> None:
        self.path = Path(path)
        self.log_channel = int(log_channel)
        if self.path.suffix.lower() not in self.SUFFIXES:
            raise ConfigError(
                f"log {self.path}: the format follows the suffix, one of {', '.join(self.SUFFIXES)}"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.deferred = bool(deferred)
        self.received = 0
        self.sent = 0
        self._buffer: list[can.Message] = []
        self._queue: queue.SimpleQueue[can.Message | None] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._stopped = False
        if not self.deferred:
            self._writer: Any = can.Logger(str(self.path))
            self._thread = threading.Thread(target=self._drain, name="frame-log", daemon=True)
            self._thread.start()

    def _drain(self) -> None:
        while True:
            msg = self._queue.get()
            if msg is None:
                break
            self._writer.on_message_received(msg)

    def on_message_received(self, msg: can.Message) -> None:
        """Log one frame (``msg.is_rx`` tells the direction)."""
        if self._stopped:
            return
        # The log files number their channels (BLF: 1..65535); a python-can channel name like
        # "can0" or "orthosis-hil-3f2a" is not one, so every frame goes to the log's channel.
        msg.channel = self.log_channel
        if msg.is_rx:
            self.received += 1
        else:
            self.sent += 1
        if self.deferred:
            self._buffer.append(msg)
        else:
            self._queue.put(msg)

    def stop(self) -> None:
        """Write what is pending and close the file (idempotent)."""
        if self._stopped:
            return
        self._stopped = True
        if self.deferred:
            writer = can.Logger(str(self.path))
            try:
                for msg in self._buffer:
                    writer.on_message_received(msg)
            finally:
                writer.stop()
            self._buffer = []
        else:
            self._queue.put(None)
            if self._thread is not None:
                self._thread.join()
            self._writer.stop()
