"""Fault injection on the node's receiving side (issue 5 item 4): a wrapper around any bus.

:class:`FaultInjectingBus` sits between the bus and the estimator node: the node receives
through it, and it drops, repeats, delays, reorders, corrupts, masquerades, freezes, inserts or
silences the frames it passes on, by rate, in bursts or on a schedule. What the node sends goes
to the wrapped bus untouched. Decisions come from one seeded generator per fault, so a lockstep
run is the same every time. Together the kinds cover the eight error classes of IEC 61784-3:

========== ====================================================== =========================
kind       what happens to a selected frame                        IEC 61784-3 class
========== ====================================================== =========================
drop       removed                                                 loss
silence    removed (meant with a schedule: the sender goes quiet)  loss, unacceptable delay
repeat     delivered, then ``VALUE`` copies (default 1)            repetition
delay      delivered ``VALUE`` later (default 2ms)                 unacceptable delay
reorder    held back and delivered after the next frame            incorrect sequence
corrupt    ``VALUE`` random bits of the data flipped (default 1)   corruption
masquerade sent on with CAN ID ``VALUE`` (default: the next input  masquerade, addressing
           frame's ID; an ID outside the contract is addressing)
freeze     alive counter stuck at its first frozen value, CRC      repetition (stuck sender)
           recomputed (only the counter check can catch it)
insert     delivered, then an extra frame with the next counter    insertion
           and a valid CRC (the next genuine frame looks repeated)
========== ====================================================== =========================

Grammar of one ``--fault`` (repeatable; :func:`parse_fault`)::

    KIND[=VALUE][:TARGET]:RATE            each selected frame with probability RATE (0..1)
    KIND[=VALUE][:TARGET]:RATE*BURST      with probability RATE a burst of BURST frames starts
    KIND[=VALUE][:TARGET]@START[+LENGTH]  every frame from START for LENGTH (default: to the end)

``TARGET`` is ``encoder``, ``insole``, ``drive`` (= ``feedback``), a DBC frame name, a CAN ID
(``0x110``) or ``all`` (default: every frame). Times take a unit: ``1.2s``, ``30ms``, ``500us``.
Examples: ``drop:0.05``, ``corrupt:0.01``, ``silence:insole@1.2s+30ms``, ``delay=3ms:encoder:0.02``,
``drop:insole:0.01*5``, ``masquerade=0x123:encoder@2s+10ms``.
"""

from __future__ import annotations

import heapq
import re
from collections import deque
from dataclasses import dataclass
from typing import Any

import can
import numpy as np

from orthosis import _core, wire
from orthosis.errors import ConfigError
from orthosis.node import copy_frame

__all__ = ["FAULT_KINDS", "FaultInjectingBus", "FaultSpec", "parse_fault"]

FAULT_KINDS: tuple[str, ...] = (
    "drop",
    "silence",
    "repeat",
    "delay",
    "reorder",
    "corrupt",
    "masquerade",
    "freeze",
    "insert",
)

_TARGET_ALIASES = {
    "encoder": "JointEncoder",
    "insole": "Insole",
    "drive": "DriveFeedback",
    "feedback": "DriveFeedback",
}

#: A reordered frame whose successor does not come is delivered after this long, us.
REORDER_TIMEOUT_US = 2000


def _parse_time_us(text: str, what: str) -> int:
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(s|ms|us)\s*", text)
    if m is None and re.fullmatch(r"\s*-\s*[0-9.].*", text):
        raise ConfigError(f"--fault: {what} {text!r} must not be negative")
    if m is None:
        raise ConfigError(f"--fault: {what} {text!r} needs a unit (s, ms or us), e.g. 30ms")
    scale = {"s": 1e6, "ms": 1e3, "us": 1.0}[m.group(2)]
    return round(float(m.group(1)) * scale)


def _parse_target(text: str) -> int | None:
    t = text.strip()
    if t in ("", "all"):
        return None
    if re.fullmatch(r"0[xX][0-9a-fA-F]+|[0-9]+", t):
        return int(t, 0)
    name = _TARGET_ALIASES.get(t.lower(), t)
    try:
        return wire.frame_id(name)
    except Exception as exc:  # FrameError: no such frame
        raise ConfigError(
            f"--fault: unknown target {text!r} (encoder, insole, drive, a DBC frame name, "
            "a CAN ID or all)"
        ) from exc


@dataclass(frozen=True)
class FaultSpec:
    """One fault: what to do, to which frames, when.

    Attributes
    ----------
    kind : str
        One of :data:`FAULT_KINDS`.
    value : str
        The kind's parameter as written (``""``: its default).
    target : int or None
        CAN ID of the frames it applies to (None: all).
    rate : float
        Probability per selected frame (random trigger), 0..1.
    burst : int
        Frames per triggered burst (1: independent frames).
    start_us, length_us : int or None
        Schedule window ``[start, start + length)`` in us (None: random trigger; length None:
        to the end).
    text : str
        The spec as given.
    """

    kind: str
    value: str
    target: int | None
    rate: float
    burst: int
    start_us: int | None
    length_us: int | None
    text: str

    def active_at(self, t_us: int) -> bool:
        """Whether a scheduled fault's window contains `t_us`."""
        if self.start_us is None:
            return False
        if t_us < self.start_us:
            return False
        return self.length_us is None or t_us < self.start_us + self.length_us

    def to_dict(self) -> dict[str, Any]:
        """Return the spec for run metadata."""
        return {
            "text": self.text,
            "kind": self.kind,
            "value": self.value,
            "target": self.target,
            "rate": self.rate,
            "burst": self.burst,
            "start_us": self.start_us,
            "length_us": self.length_us,
        }


def parse_fault(text: str) -> FaultSpec:
    """Parse one ``--fault`` argument (grammar in the module docstring).

    Parameters
    ----------
    text : str
        E.g. ``"drop:0.05"`` or ``"silence:insole@1.2s+30ms"``.

    Returns
    -------
    FaultSpec
        The parsed fault.

    Raises
    ------
    orthosis.errors.ConfigError
        With a message that says what is wrong.
    """
    s = text.strip()
    m = re.fullmatch(r"([a-z]+)(?:=([^:@]+))?(.*)", s)
    if m is None:
        raise ConfigError(f"--fault {text!r}: expected KIND[=VALUE][:TARGET](:RATE|@START[+LEN])")
    kind, value, rest = m.group(1), (m.group(2) or "").strip(), m.group(3)
    if kind not in FAULT_KINDS:
        raise ConfigError(
            f"--fault {text!r}: unknown kind {kind!r} (known: {', '.join(FAULT_KINDS)})"
        )
    target: int | None = None
    rate, burst = 0.0, 1
    start_us: int | None = None
    length_us: int | None = None
    if "@" in rest:
        before, _, when = rest.partition("@")
        if before and not before.startswith(":"):
            raise ConfigError(f"--fault {text!r}: expected ':' before the target")
        target = _parse_target(before[1:]) if before else None
        when_start, plus, when_len = when.partition("+")
        start_us = _parse_time_us(when_start, "start")
        length_us = _parse_time_us(when_len, "length") if plus else None
    else:
        if not rest.startswith(":"):
            raise ConfigError(f"--fault {text!r}: needs :RATE or @START (e.g. {kind}:0.05)")
        parts = rest[1:].split(":")
        if len(parts) == 2:
            target = _parse_target(parts[0])
            trigger = parts[1]
        elif len(parts) == 1:
            trigger = parts[0]
        else:
            raise ConfigError(f"--fault {text!r}: too many ':' fields")
        rate_text, star, burst_text = trigger.partition("*")
        try:
            rate = float(rate_text)
            burst = int(burst_text) if star else 1
        except ValueError:
            raise ConfigError(
                f"--fault {text!r}: RATE must be a number in [0, 1] and BURST a whole number"
            ) from None
        if not 0.0 <= rate <= 1.0:
            raise ConfigError(f"--fault {text!r}: rate {rate} outside [0, 1]")
        if burst < 1:
            raise ConfigError(f"--fault {text!r}: burst must be >= 1")
    if value:
        _check_value(kind, value, text)
    return FaultSpec(kind, value, target, rate, burst, start_us, length_us, s)


def _check_value(kind: str, value: str, text: str) -> None:
    if kind == "delay":
        _parse_time_us(value, "delay")
    elif kind in ("repeat", "corrupt"):
        if not value.isdigit() or int(value) < 1:
            raise ConfigError(f"--fault {text!r}: {kind}=N needs a whole number N >= 1")
    elif kind == "masquerade":
        if not re.fullmatch(r"0[xX][0-9a-fA-F]+|[0-9]+", value) or int(value, 0) > 0x7FF:
            raise ConfigError(f"--fault {text!r}: masquerade=ID needs an 11-bit CAN ID")
    else:
        raise ConfigError(f"--fault {text!r}: {kind} takes no value")


class _Fault:
    """A parsed fault with its generator and burst state."""

    def __init__(self, spec: FaultSpec, seed: int, index: int) -> None:
        self.spec = spec
        self.rng = np.random.default_rng([seed, index, 0x0F4])
        self.burst_left = 0
        self.frozen: dict[int, int] = {}
        self.injected = 0

    def selects(self, msg: can.Message, t_us: int) -> bool:
        s = self.spec
        if s.target is not None and msg.arbitration_id != s.target:
            return False
        if s.start_us is not None:
            return s.active_at(t_us)
        if self.burst_left > 0:
            self.burst_left -= 1
            return True
        if s.rate > 0.0 and self.rng.random() < s.rate:
            self.burst_left = s.burst - 1
            return True
        return False


class FaultInjectingBus(can.BusABC):
    """A python-can bus that injects faults into the frames received from another bus.

    Parameters
    ----------
    bus : can.BusABC
        The wrapped bus (not shut down with the wrapper).
    faults : sequence of FaultSpec
        The faults, applied in order to every received frame.
    clock : object
        Has ``now_us()`` (the lockstep or paced clock): times of the schedules and delays.
    seed : int
        Seed of the faults' random decisions.
    """

    def __init__(self, bus: can.BusABC, faults: Any, clock: Any, seed: int = 0) -> None:
        self.inner = bus
        self.clock = clock
        self.faults = [_Fault(f, seed, i) for i, f in enumerate(faults)]
        self._ready: deque[can.Message] = deque()
        self._delayed: list[tuple[int, int, can.Message]] = []
        self._held: tuple[int, can.Message] | None = None
        self._seq = 0
        self.channel_info = f"faults on {getattr(bus, 'channel_info', bus)}"
        self._input_ids = [wire.frame_id(n) for n in ("JointEncoder", "Insole", "DriveFeedback")]
        super().__init__(channel=getattr(bus, "channel", None) or "faults")

    @property
    def injected(self) -> dict[str, int]:
        """Frames each fault acted on, by its spec text."""
        return {f.spec.text: f.injected for f in self.faults}

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send on the wrapped bus, untouched."""
        self.inner.send(msg, timeout)

    def shutdown(self) -> None:
        """Close the wrapper (the wrapped bus stays open)."""
        super().shutdown()

    # --- the faults -------------------------------------------------------------------------------

    def _apply(self, msg: can.Message, now: int) -> None:
        out: list[can.Message] = [msg]
        for f in self.faults:
            nxt: list[can.Message] = []
            for m in out:
                if not f.selects(m, now):
                    nxt.append(m)
                    continue
                f.injected += 1
                nxt.extend(self._act(f, m, now))
            out = nxt
            if not out:
                break
        for m in out:
            if self._held is not None:
                _, held = self._held
                self._held = None
                self._ready.append(m)
                self._ready.append(held)
            else:
                self._ready.append(m)

    def _act(self, f: _Fault, m: can.Message, now: int) -> list[can.Message]:
        kind, value = f.spec.kind, f.spec.value
        if kind in ("drop", "silence"):
            return []
        if kind == "repeat":
            copies = int(value) if value else 1
            return [m] + [_copy(m) for _ in range(copies)]
        if kind == "delay":
            d = _parse_time_us(value, "delay") if value else 2000
            self._seq += 1
            heapq.heappush(self._delayed, (now + d, self._seq, m))
            return []
        if kind == "reorder":
            if self._held is not None:
                return [m]
            self._held = (now, m)
            return []
        if kind == "corrupt":
            flips = int(value) if value else 1
            data = bytearray(m.data)
            if data:
                for bit in f.rng.choice(
                    8 * len(data), size=min(flips, 8 * len(data)), replace=False
                ):
                    data[int(bit) // 8] ^= 1 << (int(bit) % 8)
            c = _copy(m)
            c.data = data
            return [c]
        if kind == "masquerade":
            if value:
                new_id = int(value, 0)
            else:
                ids = self._input_ids
                new_id = (
                    ids[(ids.index(m.arbitration_id) + 1) % len(ids)]
                    if (m.arbitration_id in ids)
                    else ids[0]
                )
            c = _copy(m)
            c.arbitration_id = new_id
            return [c]
        if kind == "freeze":
            if len(m.data) != 8:
                return [m]
            counter = f.frozen.setdefault(m.arbitration_id, m.data[1] & 0x0F)
            if counter > 14:
                return [m]
            data = bytearray(m.data)
            data[1] = (data[1] & 0xF0) | counter
            c = _copy(m)
            c.data = bytearray(_core.wire_protect(m.arbitration_id, counter, bytes(data)))
            return [c]
        if kind == "insert":
            if len(m.data) != 8 or (m.data[1] & 0x0F) > 14:
                return [m]
            counter = wire.alive_counter((m.data[1] & 0x0F) + 1)  # the next one
            c = _copy(m)
            c.data = bytearray(_core.wire_protect(m.arbitration_id, counter, bytes(m.data)))
            return [m, c]
        raise ConfigError(f"unknown fault kind {kind!r}")  # pragma: no cover

    # --- receiving --------------------------------------------------------------------------------

    def _release_due(self, now: int) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            _, _, m = heapq.heappop(self._delayed)
            self._ready.append(m)
        if self._held is not None and now - self._held[0] >= REORDER_TIMEOUT_US:
            self._ready.append(self._held[1])
            self._held = None

    def _next_event_us(self) -> int | None:
        times = []
        if self._delayed:
            times.append(self._delayed[0][0])
        if self._held is not None:
            times.append(self._held[0] + REORDER_TIMEOUT_US)
        return min(times) if times else None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        now = self.clock.now_us()
        end = None if timeout is None else now + timeout * 1e6
        while True:
            now = self.clock.now_us()
            self._release_due(now)
            if self._ready:
                return self._ready.popleft(), False
            wait: float | None = None if end is None else max(0.0, (end - now) * 1e-6)
            event = self._next_event_us()
            if event is not None:
                until_event = max(0.0, (event - now) * 1e-6)
                wait = until_event if wait is None else min(wait, until_event)
            msg = self.inner.recv(wait)
            if msg is not None:
                self._apply(msg, self.clock.now_us())
                continue
            if end is not None and self.clock.now_us() >= end:
                return None, False
            if getattr(self.clock, "simulated", False):
                return None, False


def _copy(m: can.Message) -> can.Message:
    return copy_frame(m)
