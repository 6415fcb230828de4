"""What the node did: the per-cycle :class:`NodeHistory`, the bounded :class:`DurationHistogram`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis._core import CycleResult

__all__ = ["DurationHistogram", "NodeHistory"]


class DurationHistogram:
    """Percentiles of durations in bounded memory: a histogram of 0.1 us bins up to 10 ms.

    A node that runs for hours cannot keep every core-call duration; a histogram gives the
    percentiles to the bin width.
    """

    BIN_US = 0.1
    BINS = 100_000

    def __init__(self) -> None:
        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.n = 0
        self.max_us = 0.0

    def add(self, us: float) -> None:
        """Count one duration, us (above the range: the last bin; the maximum is exact)."""
        b = int(us / self.BIN_US) if us > 0.0 else 0
        self.counts[min(b, self.BINS - 1)] += 1
        self.n += 1
        if us > self.max_us:
            self.max_us = float(us)

    def percentile(self, p: float) -> float:
        """Return the `p`-th percentile (upper edge of its bin), us; NaN when empty."""
        if self.n == 0:
            return float("nan")
        rank = max(1, int(np.ceil(p / 100.0 * self.n)))
        b = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min((b + 1) * self.BIN_US, self.max_us)

    def summary(self) -> dict[str, float]:
        """Return ``{"p50", "p99", "p999", "max"}`` in us."""
        return {
            "p50": self.percentile(50.0),
            "p99": self.percentile(99.0),
            "p999": self.percentile(99.9),
            "max": self.max_us if self.n else float("nan"),
        }


@dataclass
class NodeHistory:
    """What the node did, one entry per cycle (lists while running; see :meth:`arrays`).

    Attributes
    ----------
    cycle : list of int
        Cycle index ``n``.
    call_us : list of float
        Measured duration of the core call, us.
    send_ns : list of int
        :func:`time.perf_counter_ns` when the command's ``send()`` returned (0: not sent).
    complete : list of bool
        Every input frame was in when the cycle closed.
    late : list of bool
        The command missed its deadline ``t_n + dt`` (sent at or after it, or not sent).
    rx : list of int
        Frames received in the cycle.
    rejected : list of int
        Of those, frames the core rejected (verdict != 0) or the node did not pass on.
    command_nm, id_nm, grf_nm, obs_nm, motor_nm, wearer_nm : list of float
        The command sent and the core's knee torques (N m).
    valid : list of tuple
        ``(id_valid, grf_valid, obs_valid)``.
    inputs_valid : list of tuple
        ``(ankle, knee, insole)`` validity.
    mode, state, fault : list of str
        Command mode, supervisor state and fault of the cycle.
    commands : list of bytes
        The command frames sent (8 bytes each).
    sent : list of (int, bytes)
        ID and data of every frame sent (commands and status), in order.
    sync_ns : list of int
        :func:`time.perf_counter_ns` when the cycle's SYNC (the previous command) was sent.
    sample : list of int
        The sample the cycle's estimates belong to (-1 before the first).
    age : list of int
        Cycles between that sample's SYNC and the cycle (-1 before the first).
    held : list of bool
        The command held (no fresh, valid sample in the cycle).
    stepped : list of tuple
        Every sample the core stepped, in order: ``(sample, complete, (ankle, knee, insole)
        valid, (id_nm, grf_nm, obs_nm), (id_valid, grf_valid, obs_valid))``.
    """

    cycle: list[int] = field(default_factory=list)
    call_us: list[float] = field(default_factory=list)
    send_ns: list[int] = field(default_factory=list)
    complete: list[bool] = field(default_factory=list)
    late: list[bool] = field(default_factory=list)
    rx: list[int] = field(default_factory=list)
    rejected: list[int] = field(default_factory=list)
    command_nm: list[float] = field(default_factory=list)
    id_nm: list[float] = field(default_factory=list)
    grf_nm: list[float] = field(default_factory=list)
    obs_nm: list[float] = field(default_factory=list)
    motor_nm: list[float] = field(default_factory=list)
    wearer_nm: list[float] = field(default_factory=list)
    valid: list[tuple[bool, bool, bool]] = field(default_factory=list)
    inputs_valid: list[tuple[bool, bool, bool]] = field(default_factory=list)
    mode: list[str] = field(default_factory=list)
    state: list[str] = field(default_factory=list)
    fault: list[str] = field(default_factory=list)
    commands: list[bytes] = field(default_factory=list)
    sent: list[tuple[int, bytes]] = field(default_factory=list)
    sync_ns: list[int] = field(default_factory=list)
    sample: list[int] = field(default_factory=list)
    age: list[int] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)
    stepped: list[Any] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.cycle)

    def append(
        self,
        n: int,
        res: CycleResult | None,
        call_us: float,
        send_ns: int,
        late: bool,
        complete: bool,
        rx: int,
        rejected: int,
    ) -> None:
        """Record cycle `n` (`res` None: the core raised; NaN torques, fault ``CORE_ERROR``).

        Parameters
        ----------
        n : int
            Cycle index.
        res : orthosis.CycleResult or None
            The core's result.
        call_us : float
            Duration of the core call, us.
        send_ns : int
            When the command's ``send()`` returned (0: not sent).
        late : bool
            The command missed its deadline.
        complete : bool
            Every input frame was in when the cycle closed.
        rx, rejected : int
            Frames received in the cycle, and of those rejected.
        """
        if res is not None:
            self.command_nm.append(res.command_nm)
            self.id_nm.append(res.id_nm)
            self.grf_nm.append(res.grf_nm)
            self.obs_nm.append(res.obs_nm)
            self.motor_nm.append(res.motor_nm)
            self.wearer_nm.append(res.wearer_nm)
            self.valid.append((res.id_valid, res.grf_valid, res.obs_valid))
            ankle, knee, insole = res.inputs_valid
            self.inputs_valid.append((ankle, knee, insole))
            self.mode.append(res.mode)
            self.state.append(res.state)
            self.fault.append(res.fault)
            self.commands.append(bytes(res.command))
            self.sample.append(-1 if res.sample is None else int(res.sample))
            age = res.estimate_age_cycles
            self.age.append(-1 if age is None else int(age))
            self.held.append(bool(res.held))
            self.stepped.extend(res.stepped)
        else:
            self.sample.append(-1)
            self.age.append(-1)
            self.held.append(True)
            nan = float("nan")
            for lst in (
                self.command_nm,
                self.id_nm,
                self.grf_nm,
                self.obs_nm,
                self.motor_nm,
                self.wearer_nm,
            ):
                lst.append(nan)
            self.valid.append((False, False, False))
            self.inputs_valid.append((False, False, False))
            self.mode.append("")
            self.state.append("")
            self.fault.append("CORE_ERROR")
            self.commands.append(b"")
        self.cycle.append(n)
        self.call_us.append(call_us)
        self.send_ns.append(send_ns)
        self.late.append(late)
        self.complete.append(complete)
        self.rx.append(rx)
        self.rejected.append(rejected)

    def arrays(self) -> dict[str, NDArray[Any]]:
        """Return the numeric columns as numpy arrays (strings and bytes as object arrays).

        Returns
        -------
        dict of str to ndarray
            One array per attribute, first axis the cycle.
        """
        out: dict[str, NDArray[Any]] = {
            "cycle": np.asarray(self.cycle, dtype=np.int64),
            "call_us": np.asarray(self.call_us, dtype=np.float64),
            "send_ns": np.asarray(self.send_ns, dtype=np.int64),
            "complete": np.asarray(self.complete, dtype=bool),
            "late": np.asarray(self.late, dtype=bool),
            "rx": np.asarray(self.rx, dtype=np.int64),
            "rejected": np.asarray(self.rejected, dtype=np.int64),
            "valid": np.asarray(self.valid, dtype=bool).reshape(-1, 3),
            "inputs_valid": np.asarray(self.inputs_valid, dtype=bool).reshape(-1, 3),
            "sample": np.asarray(self.sample, dtype=np.int64),
            "age": np.asarray(self.age, dtype=np.int64),
            "held": np.asarray(self.held, dtype=bool),
        }
        for name in ("command_nm", "id_nm", "grf_nm", "obs_nm", "motor_nm", "wearer_nm"):
            out[name] = np.asarray(getattr(self, name), dtype=np.float64)
        for name in ("mode", "state", "fault", "commands"):
            out[name] = np.asarray(getattr(self, name), dtype=object)
        return out
