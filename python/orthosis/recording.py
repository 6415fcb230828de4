"""Recordings as CSV: encoder and insole signals in, torque estimates out.

Input columns (a header row, comma-separated, one row per sample at a fixed rate):

======================================  =====  ===============================================
column                                  unit   meaning
======================================  =====  ===============================================
``time_s`` (optional)                   s      sample time; uniform; gives the rate if present
``ankle_angle_rad`` or ``_deg``         rad    ankle encoder: shank angle ``phi1`` from the
                                               horizontal, 90 deg upright, > 90 deg seated
``knee_flexion_rad`` or ``_deg``        rad    knee encoder: flexion ``phi1 - phi2``, 0 straight
``toe_normal_n``, ``heel_normal_n``     N      insole normal forces, signed (compression > 0)
``toe_shear_n``, ``heel_shear_n``       N      insole shear forces, signed (optional: zero and
                                               the GRF estimator without shear if absent)
``ankle_valid``, ``knee_valid``,        0/1    optional validity flags; an empty or NaN value
``insole_valid``                               also marks that input invalid on that row
======================================  =====  ===============================================

Any other column is ignored (the simulator's recordings add the reference torques and the true
angles). Output columns: ``time_s``; ``id_ankle_nm``, ``id_knee_nm``, ``grf_ankle_nm``,
``grf_knee_nm``, ``obs_ankle_nm``, ``obs_knee_nm`` (N m, ``M_K > 0`` extends the knee);
``obs_disturbance_ankle_nm``, ``obs_disturbance_knee_nm`` (the observer's ``z^``, N m);
``id_valid``, ``grf_valid``, ``obs_valid`` (0/1). Numbers are written with 17 significant digits so
a recording read back is bit-identical.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import ShapeError

#: The core's sample columns, in order, and their CSV names (radian variants).
SAMPLE_COLUMNS: tuple[str, ...] = (
    "ankle_angle_rad",
    "knee_flexion_rad",
    "toe_normal_n",
    "heel_normal_n",
    "toe_shear_n",
    "heel_shear_n",
)
VALID_COLUMNS: tuple[str, ...] = ("ankle_valid", "knee_valid", "insole_valid")
#: Which validity flag covers which sample column.
VALID_OF_COLUMN: tuple[int, ...] = (0, 1, 2, 2, 2, 2)
ESTIMATE_COLUMNS: tuple[str, ...] = (
    "time_s",
    "id_ankle_nm",
    "id_knee_nm",
    "grf_ankle_nm",
    "grf_knee_nm",
    "obs_ankle_nm",
    "obs_knee_nm",
    "obs_disturbance_ankle_nm",
    "obs_disturbance_knee_nm",
    "id_valid",
    "grf_valid",
    "obs_valid",
    "sample_lost",
)


@dataclass(frozen=True)
class Recording:
    """Encoder and insole signals read from a CSV file.

    Attributes
    ----------
    samples : ndarray
        ``(N, 6)`` in the core's order (rad, rad, N, N, N, N); invalid cells are 0.
    valid : ndarray of bool
        ``(N, 3)`` ``[ankle, knee, insole]``.
    dt_s : float
        Sample period, s.
    t0_us : int
        Time of the first sample, microseconds.
    has_shear : bool
        Whether the file had shear columns.
    extra : dict of str to ndarray
        The other numeric columns (e.g. ``reference_knee_nm`` in simulated recordings).
    lost : ndarray of bool, optional
        ``(N,)``: samples with no row in the file (stepped with every input invalid).
    """

    samples: NDArray[np.float64]
    valid: NDArray[np.bool_]
    dt_s: float
    t0_us: int
    has_shear: bool
    extra: dict[str, NDArray[np.float64]]
    lost: NDArray[np.bool_] | None = None

    @property
    def time_us(self) -> NDArray[np.int64]:
        """Sample times, microseconds (the grid ``t0 + round(k dt)``, as ``Estimator.run``)."""
        n = self.samples.shape[0]
        grid: NDArray[np.int64] = np.rint(np.arange(n) * (self.dt_s * 1e6)).astype(np.int64)
        return self.t0_us + grid


def _fmt(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else "nan"


def write_csv(path: Path, columns: dict[str, NDArray[Any]]) -> None:
    """Write equal-length 1-D columns to a CSV file with a header row.

    Parameters
    ----------
    path : pathlib.Path
        Output file (its directory must exist).
    columns : dict of str to ndarray
        Column name to values; booleans are written as 0/1, floats with 17 significant digits.
    """
    names = list(columns)
    arrays = [np.asarray(columns[k]) for k in names]
    n = {a.shape for a in arrays}
    if len(n) != 1 or any(a.ndim != 1 for a in arrays):
        raise ShapeError(f"write_csv: columns must be 1-D of one length, got shapes {n}")
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        conv = []
        for a in arrays:
            if a.dtype == np.bool_:
                conv.append([str(int(v)) for v in a])
            elif np.issubdtype(a.dtype, np.integer):
                conv.append([str(int(v)) for v in a])
            else:
                conv.append([_fmt(v) for v in a])
        writer.writerows(zip(*conv, strict=True))


def read_recording(
    path: Path,
    sample_rate_hz: float | None = None,
    *,
    columns: dict[str, str] | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    check: bool = True,
    leg_weight_n: float | None = None,
) -> Recording:
    """Read a recording whole (CSV, OpenSim ``.mot``/``.sto`` or C3D; columns above).

    The sample period is the median interval of the timestamps (any positive rate); rows are
    placed on that grid with jitter up to +-45 % of a period, and a longer interval is lost
    samples, stepped invalid (see :mod:`orthosis.io.stream`). For long files,
    ``orthosis estimate`` (:func:`orthosis.io.estimate.estimate_file`) streams instead.

    Parameters
    ----------
    path : pathlib.Path
        The file.
    sample_rate_hz : float, optional
        Sample rate in Hz. Required without a time column; with one, it must agree with the
        times (to 0.1 %).
    columns : dict of str to str, optional
        The file's column names to ours.
    start_s, end_s : float, optional
        Keep the rows in this time window (s).
    check : bool
        Check the physical ranges (:mod:`orthosis.io.checks`).
    leg_weight_n : float, optional
        The leg's share of the body weight, for the standing-load check.

    Returns
    -------
    Recording
        The signals, ready for :meth:`orthosis.Estimator.run` (``t0_us=rec.t0_us``).
    """
    from orthosis.io.sources import open_source
    from orthosis.io.stream import StreamOptions, open_stream

    stream = open_stream(
        open_source(path),
        StreamOptions(
            sample_rate_hz=sample_rate_hz,
            columns=columns or {},
            start_s=start_s,
            end_s=end_s,
            check=check,
            leg_weight_n=leg_weight_n,
        ),
    )
    blocks = list(stream)
    if not blocks:
        raise ShapeError(f"{path}: no rows in the time window")
    extra_names = blocks[0].extra.keys()
    return Recording(
        samples=np.concatenate([b.samples for b in blocks]),
        valid=np.concatenate([b.valid for b in blocks]),
        dt_s=stream.dt_s,
        t0_us=int(stream.t0_us),
        has_shear=stream.has_shear,
        extra={k: np.concatenate([b.extra[k] for b in blocks]) for k in extra_names},
        lost=np.concatenate([b.lost for b in blocks]),
    )


def estimate_columns(estimates: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """Build the output columns of ``orthosis estimate`` from :meth:`orthosis.Estimator.run`.

    Parameters
    ----------
    estimates : dict
        The result of :meth:`orthosis.Estimator.run`.

    Returns
    -------
    dict of str to ndarray
        Columns named as :data:`ESTIMATE_COLUMNS`.
    """
    out: dict[str, NDArray[Any]] = {"time_s": np.asarray(estimates["time_us"]) * 1e-6}
    for key in ("id", "grf", "obs"):
        out[f"{key}_ankle_nm"] = estimates[key][:, 0]
        out[f"{key}_knee_nm"] = estimates[key][:, 1]
    out["obs_disturbance_ankle_nm"] = estimates["disturbance"][:, 0]
    out["obs_disturbance_knee_nm"] = estimates["disturbance"][:, 1]
    for j, key in enumerate(("id", "grf", "obs")):
        out[f"{key}_valid"] = np.asarray(estimates["valid"][:, j], dtype=bool)
    return out


def sensor_columns(
    time_us: NDArray[np.int64], samples: NDArray[np.float64], valid: NDArray[np.bool_]
) -> dict[str, NDArray[Any]]:
    """Input-format columns for a set of samples (what ``orthosis estimate`` reads).

    Parameters
    ----------
    time_us : ndarray of int64
        Sample times, microseconds.
    samples : ndarray
        ``(N, 6)`` in the core's order.
    valid : ndarray of bool
        ``(N, 3)`` validity.

    Returns
    -------
    dict of str to ndarray
        ``time_s``, the six sample columns, the three validity columns.
    """
    out: dict[str, NDArray[Any]] = {"time_s": time_us * 1e-6}
    for k, name in enumerate(SAMPLE_COLUMNS):
        out[name] = samples[:, k]
    for k, name in enumerate(VALID_COLUMNS):
        out[name] = valid[:, k]
    return out
