"""OpenSim ``.mot``/``.sto``: storage files in and out, with OpenSim's conventions mapped onto ours.

A storage file is a header (``name=value`` lines, ``inDegrees=yes|no``, ...) up to ``endheader``,
a line of column labels and a tab-separated table. What is mapped:

``time``
    Our ``time_s``.
``inDegrees``
    ``yes`` (OpenSim's default for coordinates): the angle columns are degrees.
``ankle_angle_r`` / ``_l`` (OpenSim's ankle coordinate, dorsiflexion positive, 0 with the foot
    at right angles to the shank)
    Our ankle angle is the shank's angle from the horizontal, the foot flat on the ground, so
    ``phi1 = 90 deg - ankle_angle`` (dorsiflexion tilts the shank forward, toward the toe).
``knee_angle_r`` / ``_l`` (OpenSim's knee coordinate: flexion negative in gait2392 and the
    Rajagopal model)
    Our knee flexion is positive: ``knee_flexion = -knee_angle``.
Ground reaction (``ground_force_vy``, ``ground_force_px``, ``ground_force_vx``; the ``_r``/``_l``
    or numbered prefixes of OpenSim's external loads files)
    A lab-frame CoP ``px`` is made foot-relative with ``ankle_x_m``, the ankle's lab x position
    (metadata line ``ankle_x_m=...`` in the header, or 0); OpenSim's +x points forward in the
    walking direction, ours toward the toe, so ``cop_m = px - ankle_x``; the vertical force
    ``vy`` is the normal force, ``vx`` the shear.

Our own names pass through unchanged, so a file written by :func:`write_sto` reads back as it was.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from orthosis.io.sources import Block, Source

__all__ = ["opensim_to_ours", "write_sto"]

_SIDES = ("_r", "_l", "")


def _find(names: tuple[str, ...], stem: str) -> str | None:
    for side in _SIDES:
        for n in names:
            if n == f"{stem}{side}" or n.endswith(f"_{stem}{side}") or n == f"{side[1:]}_{stem}":
                return n
    return None


def opensim_to_ours(source: Source) -> Source:
    """Map a storage file's OpenSim columns onto ours (the module docstring's conventions).

    Parameters
    ----------
    source : Source
        The file as read (one block).

    Returns
    -------
    Source
        The same rows under our column names.
    """
    meta = source.metadata or {}
    in_degrees = str(meta.get("inDegrees", "no")).strip().lower() == "yes"
    ankle_x = float(str(meta.get("ankle_x_m", "0")))
    names = source.names

    def convert(block: Block) -> Block:
        c = dict(block.columns)
        out: dict[str, NDArray[np.float64]] = {}
        if "time" in c:
            out["time_s"] = c.pop("time")
        ankle = _find(names, "ankle_angle") if "ankle_angle_rad" not in c else None
        knee = _find(names, "knee_angle") if "knee_flexion_rad" not in c else None
        if ankle is not None and ankle in c:
            a = c.pop(ankle)
            a = a if in_degrees else np.degrees(a)
            out["ankle_angle_deg"] = 90.0 - a
        if knee is not None and knee in c:
            k = c.pop(knee)
            k = k if in_degrees else np.degrees(k)
            out["knee_flexion_deg"] = -k
        vy = _find(names, "force_vy")
        if vy is not None and vy in c and "toe_normal_n" not in c:
            out["normal_force_n"] = c.pop(vy)
            px = _find(names, "force_px")
            if px is not None and px in c:
                out["cop_m"] = c.pop(px) - ankle_x
            vx = _find(names, "force_vx")
            if vx is not None and vx in c:
                out["shear_force_n"] = c.pop(vx)
        if in_degrees:
            for n in list(c):
                if n.endswith("_rad"):
                    c[n] = np.radians(c[n])
        out.update(c)
        return Block(out, block.first_line)

    def blocks() -> Iterator[Block]:
        for b in source.blocks:
            yield convert(b)

    first = convert(next(source.blocks))
    rest = blocks()

    def chained() -> Iterator[Block]:
        yield first
        yield from rest

    return Source(
        source.path, tuple(first.columns), chained(), line_word="line", metadata=dict(meta)
    )


def _cell(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "NaN"


def sto_header(names: list[str], rows: int, *, name: str = "orthosis") -> bytes:
    """Return a storage file's header and column labels for ``rows`` rows of ``names``.

    Parameters
    ----------
    names : list of str
        Our column names; ``time_s`` becomes OpenSim's ``time``.
    rows : int
        The row count (``nRows``).
    name : str
        The header's first line.

    Returns
    -------
    bytes
        Everything before the first row.
    """
    labels = ["time" if k == "time_s" else k for k in names]
    head = (
        f"{name}\nversion=1\nnRows={rows}\nnColumns={len(names)}\ninDegrees=no\n"
        "units=SI (angles in rad, torques in N m, forces in N)\nendheader\n"
    )
    return (head + "\t".join(labels) + "\n").encode()


def sto_rows(columns: dict[str, NDArray[Any]]) -> bytes:
    """Return the tab-separated rows of equal-length columns (a storage file's table).

    Parameters
    ----------
    columns : dict of str to ndarray
        The columns, in order.

    Returns
    -------
    bytes
        One line per row; a non-finite value is ``NaN``.
    """
    arrays = [np.asarray(v, dtype=np.float64).tolist() for v in columns.values()]
    return "".join("\t".join(map(_cell, row)) + "\n" for row in zip(*arrays, strict=True)).encode()


def write_sto(fh: IO[bytes], columns: dict[str, NDArray[Any]], *, name: str = "orthosis") -> None:
    """Write an OpenSim storage file (``.sto``): our column names, SI units, ``inDegrees=no``.

    Parameters
    ----------
    fh : binary file
        Where to write.
    columns : dict of str to ndarray
        Equal-length columns; a ``time_s`` column becomes OpenSim's ``time``.
    name : str
        The header's first line.
    """
    n = len(next(iter(columns.values()))) if columns else 0
    fh.write(sto_header(list(columns), n, name=name))
    fh.write(sto_rows(columns))
