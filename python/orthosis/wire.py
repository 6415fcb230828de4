"""The CAN wire contract from Python: the core's codec and constants, and the DBC for cantools.

The DBC (``orthosis/data/orthosis.dbc``) is the contract between the plant, the estimator node
and the drive: frame names, IDs, scaling, units, plausible ranges, cycle times and value tables
(DESIGN.md section 7; the tables are in ``docs/frames.md``). The Rust core's frame code is
generated from it (``tools/gen_wire.py``), and everything here comes from the core
(``orthosis._core.wire_*``): the IDs, the cycle times, the bit timing, the alive counter and the
one encoder of a sample into its frames. Nothing outside it hard-codes a frame ID: look IDs up
here by name. :func:`load_database` gives the DBC through cantools, an implementation
independent of the core (the tests check one against the other).

Examples
--------
>>> from orthosis import wire
>>> hex(wire.frame_id("KneeTorqueCommand"))
'0x20'
>>> wire.frame_name(0x100)
'JointEncoder'
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, cast

from orthosis import _core

if TYPE_CHECKING:
    from cantools.database.can import Database, Message

__all__ = [
    "BIT_RATE_BPS",
    "alive_counter",
    "bus_load_pct",
    "cyclic_frames",
    "dbc_path",
    "dbc_sha256",
    "frame_bits_nominal",
    "frame_bits_worst_case",
    "frame_id",
    "frame_name",
    "load_database",
    "message",
    "periodic_bits_per_s",
    "sample_frames",
]

#: Nominal bit rate of the bus (bit/s): the DBC's ``Baudrate`` attribute, from the core.
BIT_RATE_BPS: int = _core.WIRE_BIT_RATE_BPS


def dbc_path() -> Path:
    """Path of the DBC file shipped in the package.

    Returns
    -------
    pathlib.Path
        ``.../orthosis/data/orthosis.dbc``.
    """
    return Path(str(resources.files("orthosis") / "data" / "orthosis.dbc"))


def dbc_sha256() -> str:
    """SHA-256 of the DBC file, for run metadata (which contract a log was recorded with).

    Returns
    -------
    str
        Lower-case hex digest of the file's bytes.
    """
    return hashlib.sha256(dbc_path().read_bytes()).hexdigest()


@functools.cache
def load_database() -> Database:
    """Load the DBC with cantools (strict: overlapping or out-of-frame signals are errors).

    Returns
    -------
    cantools.database.can.Database
        Loaded once and cached; treat it as read-only.
    """
    import cantools  # deferred: only the tools that need cantools pay for the import

    db = cantools.database.load_file(str(dbc_path()), database_format="dbc", strict=True)
    return cast("Database", db)


def message(frame: str | int) -> Message:
    """Look up the cantools message of a frame.

    Parameters
    ----------
    frame : str or int
        DBC frame name (e.g. ``"Insole"``) or CAN ID.

    Returns
    -------
    cantools.database.can.Message

    Raises
    ------
    orthosis.errors.FrameError
        If no frame of the contract has that name or ID.
    """
    from orthosis.errors import FrameError

    db = load_database()
    try:
        if isinstance(frame, str):
            return db.get_message_by_name(frame)
        return db.get_message_by_frame_id(int(frame))
    except KeyError:
        shown = frame if isinstance(frame, str) else f"0x{int(frame):03X}"
        raise FrameError(f"no frame {shown!r} in the DBC") from None


#: CAN ID of the frame called ``name`` in the DBC (``FrameError`` if none): the core's.
frame_id = _core.wire_frame_id


#: DBC name of the frame with CAN ID ``can_id`` (``FrameError`` if none): the core's.
frame_name = _core.wire_frame_name


def cyclic_frames() -> dict[str, float]:
    """List the periodic frames and their cycle times (``GenMsgCycleTime``), not the events.

    Returns
    -------
    dict of str to float
        Frame name -> cycle time (ms), in ID order.
    """
    return {f["name"]: float(f["cycle_time_ms"]) for f in _core.wire_frames() if f["cycle_time_ms"]}


#: Bits of a classic 11-bit-ID data frame of ``data_len`` bytes without stuffing (111 for 8).
frame_bits_nominal = _core.wire_frame_bits_nominal


#: Bits of the same frame with worst-case bit stuffing (135 for 8 bytes).
frame_bits_worst_case = _core.wire_frame_bits_worst_case


def periodic_bits_per_s() -> dict[str, tuple[float, float, float]]:
    """Bus occupancy of each periodic frame of the DBC (the event frames are not counted).

    Returns
    -------
    dict
        Frame name -> ``(frames/s, bits/s nominal, bits/s worst case)``, in ID order.
    """
    out = {}
    for f in _core.wire_frames():
        if f["cycle_time_ms"]:
            rate_hz = 1000.0 / float(f["cycle_time_ms"])
            out[f["name"]] = (
                rate_hz,
                rate_hz * frame_bits_nominal(f["dlc"]),
                rate_hz * frame_bits_worst_case(f["dlc"]),
            )
    return out


def bus_load_pct(bit_rate_bps: float = BIT_RATE_BPS) -> dict[str, float]:
    """Bus load of the periodic frames of the DBC (event frames come on top, rarely).

    Parameters
    ----------
    bit_rate_bps : float
        Bus bit rate (bit/s), default the DBC's.

    Returns
    -------
    dict
        ``{"nominal": %, "worst_case": %}``: the share of the bus the periodic frames occupy,
        without and with worst-case stuffing.
    """
    rows = periodic_bits_per_s().values()
    return {
        "nominal": 100.0 * sum(r[1] for r in rows) / bit_rate_bps,
        "worst_case": 100.0 * sum(r[2] for r in rows) / bit_rate_bps,
    }


#: Alive counter of a sender's frame number ``n`` (0 for the first): 0, 1, ..., 14, 0, ...
alive_counter = _core.wire_alive_counter


def sample_frames(
    sample: Sequence[float],
    counter: int,
    valid: tuple[bool, bool, bool] = (True, True, True),
    strict: bool = False,
    sync: int | None = None,
) -> list[tuple[int, bytes]]:
    """Encode one sample into the sensor frames that carry it (the core's one mapping).

    Parameters
    ----------
    sample : sequence of 6 float
        ``[ankle, knee_flexion, toe_normal, heel_normal, toe_shear, heel_shear]`` (rad, rad, N,
        N, N, N): a row of :meth:`orthosis.Estimator.run`'s input.
    counter : int
        Alive counter of both frames, 0..14 (see :func:`alive_counter`).
    valid : tuple of 3 bool
        ``(ankle, knee, insole)``: an invalid input goes out with its sensor's fault flag set.
    strict : bool
        Raise instead of clamping a value outside its DBC range.
    sync : int, optional
        Alive counter of the SYNC (the node's KneeTorqueCommand) the sample was taken on, 0..14,
        echoed in both frames as ``SyncCounter``; it tells the node the sample whatever the
        arrival time. Default: ``counter`` (sensors that count their frames from the first
        SYNC, as the rig's and the tests' do).

    Returns
    -------
    list of (int, bytes)
        ``[(JointEncoder ID, data), (Insole ID, data)]``.

    Raises
    ------
    orthosis.errors.FrameError
        For a non-finite value, a counter outside 0..14, or (``strict``) a value out of range.
    """
    return _core.wire_encode_sample([float(x) for x in sample], counter, valid, strict, sync)
