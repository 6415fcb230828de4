"""Replay a recorded run through a fresh node core, offline (issue 4 item 4).

The log holds, in order, every frame the node received and every frame it sent; each cycle's
received frames come before its command. Replaying feeds each cycle's received frames (in their
order) to a new :class:`orthosis.NodeCore` built from the sidecar's scenario and node settings,
with the lockstep clock's simulated call cost and the recorded deadline misses, and compares the
command (and status) frames it returns with those in the log. A lockstep log replays bit for bit; a
paced one does not have to (the real call durations fed the overrun check and are not recorded).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hil.recorder import read_log, read_sidecar
from hil.runner import node_config
from orthosis import _core, wire
from orthosis.errors import LogError
from orthosis.node import frames_of
from orthosis.sim.scenarios import Scenario

__all__ = ["ReplayResult", "replay"]


@dataclass
class ReplayResult:
    """What a replay found.

    Attributes
    ----------
    cycles : int
        Cycles replayed (commands in the log).
    commands : list of bytes
        The commands the replayed core produced.
    logged_commands : list of bytes
        The commands in the log.
    command_mismatches : list of int
        Cycles whose command differs.
    status_mismatches : list of int
        Cycles whose status frame differs.
    clock : str
        ``"lockstep"`` or ``"paced"`` (the run's clock).
    """

    cycles: int = 0
    commands: list[bytes] = field(default_factory=list)
    logged_commands: list[bytes] = field(default_factory=list)
    command_mismatches: list[int] = field(default_factory=list)
    status_mismatches: list[int] = field(default_factory=list)
    clock: str = "lockstep"

    @property
    def identical(self) -> bool:
        """Every command and status frame is the same, bit for bit."""
        return not self.command_mismatches and not self.status_mismatches


def replay(log_path: str | Path) -> ReplayResult:
    """Replay a log (with its sidecar ``<log>.json``) through a new node core.

    Parameters
    ----------
    log_path : str or pathlib.Path
        The log written by ``python -m hil run --log``.

    Returns
    -------
    ReplayResult
        The replayed commands and the cycles where they differ from the log.

    Raises
    ------
    orthosis.errors.LogError
        Missing, truncated or corrupt log or sidecar, or a log whose frames do not form cycles.
    """
    doc = read_sidecar(log_path)
    try:
        sc = doc["scenario"]
        scenario = Scenario(name=sc["name"], table=sc["table"], source=sc["source"])
        kwargs: dict[str, Any] = dict(doc["parameters"]["node_config_kwargs"])
        clock = doc["clock"]
        call_cost = float(clock["call_cost_us"])
        overruns = {int(c): float(us) for c, us in clock.get("overrun_calls_us", [])}
        late = {int(c) for c in doc["late_cycles"]}
        expected = int(doc["log"]["frames"])
        first = int(doc.get("first_cycle", 0))
        subject = doc["parameters"].get("rig", {}).get("subject")
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise LogError(f"{log_path}: sidecar lacks what a replay needs: {exc!r}") from exc
    messages = read_log(log_path, expected=expected)
    estimator = None
    if subject is not None:
        # the run's estimators came from a subject file (`python -m hil run --subject`)
        from orthosis.calibration.subject import check_subject, subject_config

        estimator = subject_config(check_subject(Path(subject)), scenario.estimator_config())
    core = _core.NodeCore(node_config(scenario, kwargs, estimator))
    command_id = wire.frame_id("KneeTorqueCommand")
    status_id = wire.frame_id("EstimatorStatus")
    out = ReplayResult(clock=str(clock["kind"]))
    # The node sends each cycle's SYNC (the previous cycle's command) first, then receives the
    # cycle's frames and sends its status: a cycle is a SYNC and what follows it up to the next.
    pending: list[Any] = []
    statuses: list[bytes] = []
    n: int | None = None

    def close_cycle(sync: bytes | None) -> None:
        # Run cycle n on its frames; its command must be the next SYNC (if there is one).
        assert n is not None
        res = core.cycle(
            n,
            frames_of(pending),
            last_call_us=overruns.get(n - 1, call_cost) if n > first else 0.0,
            missed_deadline=(n - 1) in late,
        )
        status = None if res.status is None else bytes(res.status)
        if statuses != ([] if status is None else [status]):
            out.status_mismatches.append(n)
        if sync is not None:
            out.commands.append(bytes(res.command))
            out.logged_commands.append(sync)
            if bytes(res.command) != sync:
                out.command_mismatches.append(n)

    for msg in messages:
        if msg.is_rx:
            if n is None:
                raise LogError(f"{log_path}: a received frame before the node's first SYNC")
            pending.append(msg)
            continue
        data = bytes(msg.data)
        if msg.arbitration_id == command_id:
            if n is None:
                n = first
                if data != bytes(core.sync_frame()):
                    out.command_mismatches.append(first - 1)
            else:
                close_cycle(data)
                n += 1
            pending, statuses = [], []
        elif msg.arbitration_id == status_id:
            statuses.append(data)
        else:
            raise LogError(
                f"{log_path}: the node sent a frame 0x{msg.arbitration_id:03X} that is neither "
                "a command nor a status"
            )
    if n is None:
        raise LogError(f"{log_path}: no SYNC (command frame) in the log")
    # The last cycle: its command was never sent (the run ended).
    close_cycle(None)
    n += 1
    out.cycles = n - first
    return out
