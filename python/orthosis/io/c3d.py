"""C3D files (read and written with ezc3d): motion-capture points and analog channels.

Points (at the point rate, 100-200 Hz in a gait lab) give the angles, the analog channels (at the
analog rate, an integer multiple: 1-2 kHz) the insole or force-plate forces; the file is read at
the analog rate, and the point columns, filled only on every ``analog rate / point rate``-th row,
are the slower stream that :mod:`orthosis.io.stream` interpolates. Names:

* a point labelled with one of our names (``ankle_angle_deg``, ``knee_flexion_deg``, ``_rad``)
  gives that column from its first coordinate; Plug-in Gait's ``RKneeAngles``/``LKneeAngles``
  (x = flexion, deg) give ``knee_flexion_deg``, ``RAnkleAngles``/``LAnkleAngles`` (x =
  dorsiflexion, deg) give ``ankle_angle_deg = 90 - x`` (the right side first);
* an analog channel keeps its label (``toe_normal_n``, ``normal_force_n``, ``cop_m``, ...: map
  others with ``--columns``); ezc3d applies the channels' SCALE and OFFSET.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import ConfigError, ShapeError
from orthosis.io.sources import Block, Source

__all__ = ["read_c3d", "write_c3d"]

_PLUG_IN_GAIT = {
    "RKneeAngles": "knee_flexion_deg",
    "LKneeAngles": "knee_flexion_deg",
    "RAnkleAngles": "ankle_angle_deg",
    "LAnkleAngles": "ankle_angle_deg",
}
_OURS = ("ankle_angle_deg", "ankle_angle_rad", "knee_flexion_deg", "knee_flexion_rad")


def read_c3d(path: Path) -> Source:
    """Read the C3D file ``path`` into one block at the analog rate.

    Returns a :class:`Source` of its columns (``time_s``, the angles from the points, the analog
    channels).
    """
    import ezc3d

    try:
        c = ezc3d.c3d(str(path))
    except (RuntimeError, OSError) as exc:
        raise ShapeError(f"{path}: not a readable C3D file: {exc}") from None
    par = c["parameters"]
    point_rate = float(par["POINT"]["RATE"]["value"][0])
    labels = [str(x).strip() for x in par["POINT"]["LABELS"]["value"]]
    points = np.asarray(c["data"]["points"], dtype=np.float64)
    analogs = np.asarray(c["data"]["analogs"], dtype=np.float64)
    alabels = [str(x).strip() for x in par["ANALOG"]["LABELS"]["value"]] if analogs.size else []
    arate = float(par["ANALOG"]["RATE"]["value"][0]) if alabels else point_rate
    frames = points.shape[2] if points.size else 0
    ratio = round(arate / point_rate) if point_rate > 0 else 1
    if abs(ratio * point_rate - arate) > 1e-6 * arate:
        raise ShapeError(f"{path}: analog rate {arate} is not a multiple of the point rate")
    n = analogs.shape[2] if alabels else frames
    first = int(c["header"]["points"]["first_frame"]) if "header" in c else 0
    cols: dict[str, NDArray[np.float64]] = {"time_s": (first * ratio + np.arange(n)) / arate}
    taken: set[str] = set()
    for j, label in enumerate(labels):
        ours = label if label in _OURS else _PLUG_IN_GAIT.get(label)
        if ours is None or ours in taken:
            continue
        x = points[0, j, :]
        if label in ("RAnkleAngles", "LAnkleAngles"):
            x = 90.0 - x
        col = np.full(n, np.nan)
        col[::ratio][: x.size] = x[: (n + ratio - 1) // ratio]
        cols[ours] = col
        taken.add(ours)
    for j, label in enumerate(alabels):
        if label in cols:
            raise ConfigError(f"{path}: analog channel {label!r} appears twice")
        cols[label] = analogs[0, j, :].copy()
    return Source(
        Path(path),
        tuple(cols),
        iter([Block(cols, 1)]),
        line_word="frame",
        metadata={"point_rate_hz": point_rate, "analog_rate_hz": arate},
    )


def write_c3d(
    path: Path,
    points: dict[str, NDArray[np.float64]],
    point_rate_hz: float,
    analogs: dict[str, NDArray[np.float64]],
    analog_rate_hz: float,
) -> None:
    """Write a C3D file with ezc3d: each point's first coordinate from ``points``, analogs as given.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    points : dict of str to ndarray
        Point label to its first coordinate per frame (the other two are 0).
    point_rate_hz : float
        Point (frame) rate.
    analogs : dict of str to ndarray
        Analog label to its samples (``analog_rate / point_rate`` per frame).
    analog_rate_hz : float
        Analog rate.
    """
    import ezc3d

    c = ezc3d.c3d()
    frames = len(next(iter(points.values())))
    c["parameters"]["POINT"]["RATE"]["value"] = [point_rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(points)
    pts = np.zeros((4, len(points), frames))
    for j, v in enumerate(points.values()):
        pts[0, j, :] = v
    pts[3, :, :] = 1.0
    c["data"]["points"] = pts
    c["parameters"]["ANALOG"]["RATE"]["value"] = [analog_rate_hz]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(analogs)
    m = round(analog_rate_hz / point_rate_hz)
    an = np.zeros((1, len(analogs), frames * m))
    for j, v in enumerate(analogs.values()):
        an[0, j, :] = v[: frames * m]
    c["data"]["analogs"] = an
    c.write(str(path))
