"""CAN logs (BLF, ASC, candump ``.log``, read with python-can) estimated offline as the node does.

Every frame goes through the node's own per-cycle core, :meth:`orthosis.NodeCore.cycle`, which
decodes it with the DBC's layout, checks its E2E protection (CRC, alive counter, data ID) frame by
frame and steps the estimators exactly as the node on the bus does; the estimates of each cycle
are the core's (``CycleResult.estimates``). Whatever the node's sample-time semantics are, this
reader follows them, because it makes the node's calls and computes nothing of its own.

Cycles
    A log that holds the node's own commands (``KneeTorqueCommand``, as ``orthosis node --log``
    and ``python -m hil run --log`` write) is cut at each command: the node sends each cycle's
    SYNC (its previous command) first, so the input frames after a command are that cycle's, as
    the node received them. A log of the sensors alone is cut every ``dt`` (the
    estimator's step) from its first frame's timestamp.
Protocol version
    The ``EstimatorStatus`` frames in the log carry the node's wire protocol version; a log with
    another version than this package's (:data:`orthosis._core.WIRE_PROTOCOL_VERSION`) is refused.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import LogError

__all__ = [
    "CycleBlock",
    "cycles_of_log",
    "estimate_can_log",
    "estimate_log",
    "rejected_frames",
    "sensor_frame_ids",
]

#: The verdict of a frame the node used; every other verdict is a rejection.
ACCEPTED = "ACCEPTED"


def rejected_frames(verdicts: dict[str, int]) -> dict[str, int]:
    """Return the rejected frames by verdict (those with a count), from the core's counts."""
    return {k: v for k, v in verdicts.items() if k != ACCEPTED and v}


class CycleBlock:
    """The estimates of consecutive cycles (columns as ``orthosis estimate`` writes them)."""

    def __init__(self, columns: dict[str, NDArray[Any]]) -> None:
        self.columns = columns


def _messages(path: Path) -> Iterator[Any]:
    """Yield the log's messages.

    A log python-can cannot read (empty, truncated, another format) is a one-line LogError.
    """
    import can

    path = Path(path)
    if not path.exists():
        raise LogError(f"cannot read {path}: No such file or directory")
    if path.is_dir():
        raise LogError(f"cannot read {path}: is a directory")
    size = path.stat().st_size
    if size == 0 and path.suffix.lower() == ".blf":
        raise LogError(f"{path}: not a readable CAN log: the file is empty")
    readers = {".blf": (can.BLFReader, "rb"), ".asc": (can.ASCReader, "r")}
    kind, mode = readers.get(path.suffix.lower(), (can.CanutilsLogReader, "r"))
    # The file is ours to close: python-can's readers leave it open when its header is bad.
    with path.open(mode) as fh:
        try:
            reader = kind(fh)
            declared = getattr(reader, "file_size", None)  # a BLF header's size of the file
            if isinstance(declared, int) and declared > size:
                raise LogError(
                    f"{path}: not a readable CAN log: truncated ({size} of the {declared} bytes "
                    "its header declares)"
                )
            yield from reader
        except LogError:
            raise
        except Exception as exc:  # python-can's readers raise struct, zlib, value errors...
            detail = str(exc) or type(exc).__name__
            raise LogError(f"{path}: not a readable CAN log: {detail}") from None


def cycles_of_log(path: Path, dt_s: float) -> Iterator[list[tuple[int, bytes]]]:
    """Yield the log's input frames, cycle by cycle (the module docstring's rule).

    Parameters
    ----------
    path : pathlib.Path
        The log.
    dt_s : float
        The step, for a log without the node's commands.

    Yields
    ------
    list of (int, bytes)
        One cycle's input frames, in log order.
    """
    from orthosis import _core, wire

    command = wire.frame_id("KneeTorqueCommand")
    status = wire.frame_id("EstimatorStatus")
    outputs = {command, status}
    pending: list[tuple[int, bytes]] = []
    seen_command = False
    by_command: bool | None = None
    t0: float | None = None
    n = 0
    buffered: list[Any] = []
    source = _messages(path)
    # Look ahead for a command to choose the rule (the first 10,000 frames).
    for msg in source:
        buffered.append(msg)
        if msg.arbitration_id == command and not msg.is_error_frame:
            by_command = True
            break
        if len(buffered) >= 10_000:
            break
    if by_command is None:
        by_command = False

    def all_messages() -> Iterator[Any]:
        yield from buffered
        yield from source

    for msg in all_messages():
        if msg.is_error_frame or msg.is_remote_frame or getattr(msg, "is_fd", False):
            continue
        can_id, data = int(msg.arbitration_id), bytes(msg.data)
        if can_id == status:
            fields = _core.wire_decode(can_id, data)
            version = int(fields["ProtocolVersion"])
            if version != _core.WIRE_PROTOCOL_VERSION:
                raise LogError(
                    f"{path}: the node that wrote this log speaks wire protocol version {version}, "
                    f"this orthosis speaks {_core.WIRE_PROTOCOL_VERSION}: decode it with the "
                    "matching release"
                )
            continue
        if by_command:
            # The node sends each cycle's SYNC (its previous command) first: a command frame
            # starts a cycle, and the frames after it are that cycle's.
            if can_id == command:
                if seen_command:
                    yield pending
                pending = []
                seen_command = True
            elif can_id not in outputs:
                pending.append((can_id, data))
            continue
        t = float(msg.timestamp)
        if t0 is None:
            t0 = t
        k = int((t - t0) // dt_s)
        while n < k:
            yield pending
            pending = []
            n += 1
        pending.append((can_id, data))
    if pending:
        yield pending


def estimate_log(
    path: Path,
    node_config: Any,
    *,
    block_cycles: int = 65_536,
    verdicts: dict[str, int] | None = None,
    counts: dict[str, int] | None = None,
) -> Iterator[CycleBlock]:
    """Estimate a CAN log through a fresh node core, cycle by cycle.

    Parameters
    ----------
    path : pathlib.Path
        The log.
    node_config : orthosis.NodeConfig
        The node's configuration (its ``estimator`` is the estimators' model).
    block_cycles : int
        Cycles per yielded block.
    verdicts : dict, optional
        Filled at the end with the core's count of each frame verdict (``OK``, ``CRC``, ...).
    counts : dict, optional
        Filled at the end with the core's sample counts (``stepped``, ``lost``: stepped with a
        reading missing, ``lost_encoder``, ``lost_insole``) and ``sensor_frames``, the frames
        in the log with one of the sensors' IDs (0: the log holds no sample of ours).

    Yields
    ------
    CycleBlock
        Columns ``time_s``, ``{id,grf,obs}_{ankle,knee}_nm``, ``obs_disturbance_*``, the valid
        flags, ``sample_lost`` (no input frame in the cycle), and ``_state`` (the supervisor's) and
        ``_reading_lost`` (samples stepped this cycle without one of their readings), which are
        not written.
    """
    from orthosis import _core

    core = _core.NodeCore(node_config)
    dt = float(node_config.estimator.dt)
    rows: dict[str, list[Any]] = {}
    sensors = sensor_frame_ids()
    sensor_frames = 0

    def flush() -> CycleBlock:
        cols: dict[str, NDArray[Any]] = {}
        for k, v in rows.items():
            cols[k] = np.asarray(v)
        rows.clear()
        return CycleBlock(cols)

    for n, frames in enumerate(cycles_of_log(path, dt)):
        sensor_frames += sum(can_id in sensors for can_id, _ in frames)
        res = core.cycle(n, frames)
        e = res.estimates
        values = {
            "time_s": e.time_us / 1e6,
            "id_ankle_nm": e.id[0],
            "id_knee_nm": e.id[1],
            "grf_ankle_nm": e.grf[0],
            "grf_knee_nm": e.grf[1],
            "obs_ankle_nm": e.obs[0],
            "obs_knee_nm": e.obs[1],
            "obs_disturbance_ankle_nm": e.disturbance[0],
            "obs_disturbance_knee_nm": e.disturbance[1],
            "id_valid": e.id_valid,
            "grf_valid": e.grf_valid,
            "obs_valid": e.obs_valid,
            "sample_lost": not frames,
        }
        for k, v in values.items():
            rows.setdefault(k, []).append(v)
        rows.setdefault("_state", []).append(res.state)
        # Samples stepped in this cycle with a reading that never came (the core's "lost").
        rows.setdefault("_reading_lost", []).append(sum(not row[1] for row in res.stepped))
        if len(rows["time_s"]) >= block_cycles:
            yield flush()
    if rows:
        yield flush()
    if verdicts is not None:
        verdicts.update(core.verdict_counts())
    if counts is not None:
        counts.update(core.sample_counts())
        counts["sensor_frames"] = sensor_frames


def sensor_frame_ids() -> frozenset[int]:
    """Return the CAN IDs of the frames that carry a sample (the core's mapping)."""
    from orthosis import wire

    return frozenset(can_id for can_id, _ in wire.sample_frames([0.0] * 6, 0))


def estimate_can_log(
    path: Path,
    out: Path | str | None,
    *,
    config_for: Any,
    cutoff_hz: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    node_config: Any = None,
    finish: Any = None,
) -> Any:
    """Estimate a CAN log and write the estimates (``orthosis estimate LOG``).

    Parameters
    ----------
    path : pathlib.Path
        The log.
    out : pathlib.Path or "-" or None
        Where the estimates go.
    config_for : callable
        ``config_for(dt_s, has_shear, cutoff_hz) -> EstimatorConfig`` for the node's estimators
        (the bus's 1 kHz step, with shear).
    cutoff_hz : float, optional
        The SVF cutoff.
    start_s, end_s : float, optional
        The time window of the estimates written (the core runs from the log's start).
    node_config : orthosis.NodeConfig, optional
        The node's whole configuration (default: the defaults with ``config_for``'s estimators).
    finish : callable, optional
        ``finish(result)``, called before the output is renamed into place (as in
        :func:`orthosis.io.estimate.estimate_file`).

    Returns
    -------
    orthosis.io.estimate.EstimateResult
        Summary (with the core's verdict counts) and figure data.
    """
    from orthosis import _core
    from orthosis.io.estimate import EstimateResult, _Decimated
    from orthosis.io.output import AtomicOutput, BlockWriter

    if node_config is None:
        node_config = _core.NodeConfig(estimator=config_for(1e-3, True, cutoff_hz))
    names = ("id", "grf", "obs")
    n_total = 0
    valid = np.zeros(3, dtype=np.int64)
    lost = 0
    reading_lost = 0
    peak = dict.fromkeys(names, 0.0)
    states: dict[str, int] = {}
    fig = _Decimated()
    verdicts: dict[str, int] = {}
    counts: dict[str, int] = {}
    span = [math.inf, math.nan]

    def run(writer: BlockWriter | None) -> None:
        nonlocal n_total, lost, reading_lost
        for block in estimate_log(path, node_config, verdicts=verdicts, counts=counts):
            cols = block.columns
            for name in cols.pop("_state"):
                states[str(name)] = states.get(str(name), 0) + 1
            t = cols["time_s"]
            if t.size:
                span[0] = min(span[0], float(t[0]))
                span[1] = float(t[-1])
            keep = np.ones(t.size, dtype=bool)
            if start_s is not None:
                keep &= t >= start_s
            if end_s is not None:
                keep &= t <= end_s
            cols = {k: v[keep] for k, v in cols.items()}
            reading_lost += int(cols.pop("_reading_lost").sum())
            if cols["time_s"].size == 0:
                continue
            if writer is not None:
                writer.write(cols)
            n_total += cols["time_s"].size
            lost += int(cols["sample_lost"].sum())
            for i, k in enumerate(names):
                ok = cols[f"{k}_valid"]
                valid[i] += int(ok.sum())
                if ok.any():
                    peak[k] = max(peak[k], float(np.max(np.abs(cols[f"{k}_knee_nm"][ok]))))
            fig.add(
                {
                    "time_s": cols["time_s"],
                    "id": cols["id_knee_nm"],
                    "grf": cols["grf_knee_nm"],
                    "obs": cols["obs_knee_nm"],
                    "lost": cols["sample_lost"],
                }
            )
        if writer is not None:
            writer.close()

    def result() -> EstimateResult:
        """Build the summary (raises on an empty window: inside the atomic output)."""
        if n_total == 0 or not counts.get("sensor_frames"):
            window = " ".join(
                f"{flag} {v:g}"
                for flag, v in (("--start", start_s), ("--end", end_s))
                if v is not None
            )
            if not window or not math.isfinite(span[0]) or not counts.get("sensor_frames"):
                raise LogError(f"{path}: the log holds no sample of the orthosis's sensors")
            raise LogError(
                f"{path}: no samples in the window {window} s (the log's samples span "
                f"{span[0]:g} to {span[1]:g} s): give a window inside the recording"
            )
        est = node_config.estimator
        summary = {
            "input": str(path),
            "rows": n_total,
            "samples": n_total,
            "rate_hz": 1.0 / float(est.dt),
            "lost_samples": lost,
            "gaps": 0,
            "largest_gap_samples": 0,
            "valid_fraction": {
                k.upper(): float(valid[i] / max(1, n_total)) for i, k in enumerate(names)
            },
            "peak_knee_nm": {k.upper(): peak[k] for k in names},
            "shear": bool(est.grf_shear),
            "seat_calibration": bool(est.seat_calibration),
            "cutoff_hz": float(est.cutoff_hz),
            "dt_s": float(est.dt),
            "out": None if out is None else str(out),
            "node_states": states,
            "frame_verdicts": verdicts,
            "samples_reading_lost": reading_lost,
            "frames_rejected": rejected_frames(verdicts),
        }
        figure = fig.arrays()
        figure["gap_start_s"] = np.zeros(0)
        figure["gap_end_s"] = np.zeros(0)
        r = EstimateResult(summary=summary, figure=figure, metrics=None)
        if finish is not None:
            finish(r)
        return r

    if out is None:
        run(None)
        return result()
    with AtomicOutput(out) as fh:
        run(BlockWriter(fh, sto=str(out).lower().endswith(".sto"), name=Path(path).stem))
        return result()
