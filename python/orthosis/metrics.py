"""Accuracy metrics of a knee-torque estimate against the reference (DESIGN.md section 6).

All metrics are on the knee torque ``M_K`` (index 1 of ``[M_A, M_K]``), with the error defined as
``estimate - reference`` over the whole run (3001 samples, t = 0..3 s, in the paper's experiments):

``rmse_nm``
    root mean square error over the run;
``seated_mean_nm``
    mean error while seated, t in [0.25, 0.5) s (after the observer's start-up transient);
``standing_mean_nm``
    mean error while standing, t in [2.5, 3.0] s;
``peak_error_nm``
    largest ``|error|``;
``lag_ms``
    the shift within +-100 ms that maximizes the normalized (Pearson) cross-correlation between the
    estimate and the reference on the window t in [0.3, 2.3] s, refined to a fraction of a sample by
    the parabola through the best shift and its neighbours; positive means the estimate is late
    (in the mismatched scenarios this is a shape figure, not a pure delay);
``noise_std_nm``
    standard deviation of the error while standing, t in [2.5, 3.0] s.

The windows are selected on integer microsecond times, so no rounding of ``n * dt`` can move a
sample across a boundary. The times are a sample grid ``t0 + round(k dt)`` at any rate, one row per
sample (a recording's, :mod:`orthosis.io.estimate`); a sample whose reference or estimate is NaN
(lost) is left out of every metric, and the lag's shifts are whole samples of that grid. With
``partial=True`` (a recording that need not span 0..3 s) a metric whose window is not there is NaN
and :func:`coverage_notes` says so.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orthosis.errors import ShapeError

#: Knee torque column of ``[M_A, M_K]``.
KNEE = 1
#: Seated window [start, end) in microseconds.
SEATED_WINDOW_US = (250_000, 500_000)
#: Standing window [start, end] in microseconds.
STANDING_WINDOW_US = (2_500_000, 3_000_000)
#: Lag window [start, end] in microseconds and the largest shift searched.
LAG_WINDOW_US = (300_000, 2_300_000)
LAG_MAX_SHIFT_US = 100_000
#: The metric names, in table order.
METRIC_NAMES: tuple[str, ...] = (
    "rmse_nm",
    "seated_mean_nm",
    "standing_mean_nm",
    "peak_error_nm",
    "lag_ms",
    "noise_std_nm",
)


@dataclass(frozen=True)
class TorqueMetrics:
    """The metrics of one estimator's knee torque (see the module docstring).

    Attributes
    ----------
    rmse_nm : float
        RMS error over the run, N m.
    seated_mean_nm : float
        Mean error while seated, N m.
    standing_mean_nm : float
        Mean error while standing, N m.
    peak_error_nm : float
        Largest absolute error, N m.
    lag_ms : float
        Lag of the estimate behind the reference, ms (positive = late).
    noise_std_nm : float
        Standard deviation of the error while standing, N m.
    """

    rmse_nm: float
    seated_mean_nm: float
    standing_mean_nm: float
    peak_error_nm: float
    lag_ms: float
    noise_std_nm: float

    def to_dict(self) -> dict[str, float]:
        """Return the metrics as a plain dict, keys as in :data:`METRIC_NAMES`."""
        return asdict(self)


#: Each window's metrics, their window (us), whether the end is included, and how far beyond the
#: window the metric reads (the lag's search range): what :func:`coverage_notes` reports on.
WINDOWS: dict[str, tuple[tuple[str, ...], tuple[int, int], bool, int]] = {
    "seated": (("seated_mean_nm",), SEATED_WINDOW_US, False, 0),
    "standing": (("standing_mean_nm", "noise_std_nm"), STANDING_WINDOW_US, True, 0),
    "lag": (("lag_ms",), LAG_WINDOW_US, True, LAG_MAX_SHIFT_US),
}


def _window(
    time_us: NDArray[np.int64],
    start_us: int,
    end_us: int,
    closed: bool,
    present: NDArray[np.bool_] | None = None,
    partial: bool = False,
) -> NDArray[np.bool_]:
    upper = time_us <= end_us if closed else time_us < end_us
    mask = (time_us >= start_us) & upper
    if present is not None:
        mask &= present
    if not partial and not np.any(mask):
        raise ShapeError(f"no samples in the window [{start_us}, {end_us}] us")
    return mask


def grid_period_us(time_us: ArrayLike, dt_s: float | None = None) -> float:
    """Return the period of times on a sample grid ``t0 + round(k dt)``, one row per sample.

    A recording at any rate carries such times (whole microseconds, each rounded on its own, so
    at 1024 Hz the intervals are 976 or 977 us); a lost sample keeps its row (its values NaN).

    Parameters
    ----------
    time_us : array_like of int
        The sample times, ``(N,)``, ``N >= 2``.
    dt_s : float, optional
        The grid's period; by default the span over ``N - 1``.

    Returns
    -------
    float
        The period in microseconds (not necessarily whole).
    """
    t = np.asarray(time_us, dtype=np.int64)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError("the sample times must be 1-D with at least two samples")
    dt_us = float(t[-1] - t[0]) / (t.size - 1) if dt_s is None else 1e6 * float(dt_s)
    off = (t - t[0]) - np.arange(t.size) * dt_us
    if not (math.isfinite(dt_us) and dt_us > 0.0) or np.any(np.abs(off) > 1.0):
        raise ShapeError(
            "the times must be a sample grid t0 + k dt, one row per sample (give a lost sample "
            "its row, with NaN values)"
        )
    return dt_us


def lag_s(
    time_us: ArrayLike,
    reference: ArrayLike,
    estimate: ArrayLike,
    window_us: tuple[int, int] = LAG_WINDOW_US,
    max_shift_us: int = LAG_MAX_SHIFT_US,
    *,
    dt_s: float | None = None,
    partial: bool = False,
) -> float:
    """Lag of `estimate` behind `reference` by normalized cross-correlation, in s.

    For each shift ``k`` of whole samples within ``+-max_shift_us`` the Pearson correlation
    between ``reference[i]`` and ``estimate[i + k]`` over the samples ``i`` of the window is
    computed, over the pairs where both are finite (a NaN is a lost sample); the best ``k`` is
    refined by the vertex of the parabola through it and its two neighbours (when it is not at
    the edge of the search range).

    Parameters
    ----------
    time_us : array_like of int
        Sample times on a grid ``t0 + round(k dt)`` (see :func:`grid_period_us`), ``(N,)``.
    reference, estimate : array_like
        The two signals, ``(N,)``; NaN marks a sample left out.
    window_us : tuple of int
        Window [start, end] (inclusive) over which the correlation is taken, microseconds.
    max_shift_us : int
        Largest shift searched, microseconds.
    dt_s : float, optional
        The grid's period (by default from the times).
    partial : bool
        Correlate over the part of the window (and of the shifted window) the record has; NaN
        when the window has no sample. Otherwise both must lie in the record (ShapeError).

    Returns
    -------
    float
        The lag in s; positive when the estimate is late.
    """
    t = np.asarray(time_us, dtype=np.int64)
    r = np.asarray(reference, dtype=np.float64)
    e = np.asarray(estimate, dtype=np.float64)
    if not (t.ndim == r.ndim == e.ndim == 1 and t.shape == r.shape == e.shape) or (
        t.size < 3 and not partial
    ):
        raise ShapeError("lag_s: time, reference and estimate must be 1-D of equal length >= 3")
    if t.size < 3:
        return float("nan")
    try:
        dt_us = grid_period_us(t, dt_s)
    except ShapeError as exc:
        raise ShapeError(f"lag_s: {exc}") from None
    rok, eok = np.isfinite(r), np.isfinite(e)
    idx = np.flatnonzero(_window(t, window_us[0], window_us[1], True, rok, partial))
    if idx.size == 0:
        return float("nan")
    i0, i1 = int(idx[0]), int(idx[-1]) + 1
    kmax = int(max_shift_us // dt_us)
    if not partial and (i0 - kmax < 0 or i1 + kmax > t.size):
        raise ShapeError("lag_s: the window shifted by the search range leaves the record")
    width = i1 - i0
    # The estimate over the shifted windows, NaN beyond the record (a sample that is not there).
    lo, hi = i0 - kmax, i1 + kmax
    span = np.full(hi - lo, np.nan)
    span[max(0, -lo) : span.size - max(0, hi - t.size)] = np.where(eok, e, np.nan)[
        max(0, lo) : min(hi, t.size)
    ]
    m_e = np.isfinite(span)
    if not m_e.any():
        return float("nan")
    m_r = rok[i0:i1].astype(np.float64)
    x = np.where(rok[i0:i1], r[i0:i1] - np.mean(r[i0:i1][rok[i0:i1]]), 0.0)
    y = np.where(m_e, span - np.mean(span[m_e]), 0.0)
    # Row j of each view is the estimate's window shifted by shifts[j]; sums over the pairs
    # where both samples are there (all of them without a lost sample).
    win = np.lib.stride_tricks.sliding_window_view
    m, yw, y2 = win(m_e.astype(np.float64), width), win(y, width), win(y * y, width)
    n = m @ m_r
    sx, sxx = m @ x, m @ (x * x)
    sy, syy, sxy = yw @ m_r, y2 @ m_r, yw @ x
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sxy - sx * sy / n
        var = (sxx - sx * sx / n) * (syy - sy * sy / n)
        corr = np.where(n >= 3, cov / np.sqrt(var), np.nan)
    if not np.any(np.isfinite(corr)):
        return float("nan")
    shifts = np.arange(-kmax, kmax + 1)
    j = int(np.nanargmax(corr))
    frac = 0.0
    if 0 < j < corr.size - 1:
        c_m, c_0, c_p = corr[j - 1], corr[j], corr[j + 1]
        denom = c_m - 2.0 * c_0 + c_p
        if denom < 0.0:
            frac = 0.5 * (c_m - c_p) / denom
    return (float(shifts[j]) + frac) * dt_us * 1e-6


def knee_metrics(
    time_us: ArrayLike,
    reference_nm: ArrayLike,
    estimate_nm: ArrayLike,
    *,
    dt_s: float | None = None,
    partial: bool = False,
) -> TorqueMetrics:
    """All metrics of one knee-torque estimate.

    A sample whose reference or estimate is NaN (a lost sample of a recording) is left out of
    every metric.

    Parameters
    ----------
    time_us : array_like of int
        Sample times in microseconds, ``(N,)``, on a grid ``t0 + round(k dt)`` (any rate; see
        :func:`grid_period_us`).
    reference_nm : array_like
        Reference knee torque, N m, ``(N,)``.
    estimate_nm : array_like
        Estimated knee torque, N m, ``(N,)``.
    dt_s : float, optional
        The grid's period (by default from the times).
    partial : bool
        A metric whose window the record does not reach is NaN (:func:`coverage_notes` says
        which), and the lag is taken over the part of its window there is. Otherwise that is a
        ShapeError (a simulated run covers every window).

    Returns
    -------
    TorqueMetrics
        The metrics of the module docstring.
    """
    t = np.asarray(time_us, dtype=np.int64)
    ref = np.asarray(reference_nm, dtype=np.float64)
    est = np.asarray(estimate_nm, dtype=np.float64)
    if not (t.shape == ref.shape == est.shape and t.ndim == 1):
        raise ShapeError(
            f"knee_metrics: shapes differ or are not 1-D: {t.shape}, {ref.shape}, {est.shape}"
        )
    err = est - ref
    ok = np.isfinite(err)
    if not partial and not ok.any():
        raise ShapeError("knee_metrics: no sample has both a reference and an estimate")
    seated = _window(t, *SEATED_WINDOW_US, closed=False, present=ok, partial=partial)
    standing = _window(t, *STANDING_WINDOW_US, closed=True, present=ok, partial=partial)

    def mean(x: NDArray[np.float64]) -> float:
        return float(np.mean(x)) if x.size else math.nan

    def std(x: NDArray[np.float64]) -> float:
        return float(np.std(x)) if x.size else math.nan

    valid = err[ok]
    return TorqueMetrics(
        rmse_nm=math.sqrt(mean(valid**2)),
        seated_mean_nm=mean(err[seated]),
        standing_mean_nm=mean(err[standing]),
        peak_error_nm=float(np.max(np.abs(valid))) if valid.size else math.nan,
        lag_ms=1e3 * lag_s(t, ref, est, dt_s=dt_s, partial=partial),
        noise_std_nm=std(err[standing]),
    )


def coverage_notes(
    time_us: ArrayLike,
    reference_nm: ArrayLike,
    unavailable: Iterable[str] = (),
    *,
    dt_us: float | None = None,
) -> list[str]:
    """Say which metrics' windows (:data:`WINDOWS`) a record misses or covers only in part.

    Parameters
    ----------
    time_us : array_like of int
        Sample times in microseconds, ``(N,)``.
    reference_nm : array_like
        Reference knee torque, ``(N,)``; NaN marks a sample without one (lost).
    unavailable : iterable of str
        Metrics that came out NaN (:func:`knee_metrics` with ``partial=True``): where part of
        their window is there, the note says they are undefined on it (a constant reference has
        no lag).
    dt_us : float, optional
        The sample interval of the whole record (by default the median of ``time_us``; give it
        when ``time_us`` is only the part of a record around the windows, as
        :class:`RunningKneeMetrics` keeps).

    Returns
    -------
    list of str
        One line per window that is not wholly there (or whose metrics are unavailable), naming
        its metrics (not available, NaN, when none of its window is there).
    """
    nan = set(unavailable)
    t = np.asarray(time_us, dtype=np.int64)
    ok = np.isfinite(np.asarray(reference_nm, dtype=np.float64))
    have = t[ok]
    if dt_us is None:
        dt_us = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    notes = []
    for what, (names, (a, b), closed, reach) in WINDOWS.items():
        metrics = ", ".join(names)
        shown = f"[{a / 1e6:g}, {b / 1e6:g}{']' if closed else ')'} s"
        inside = have[(have >= a) & ((have <= b) if closed else (have < b))]
        if inside.size == 0:
            notes.append(f"{metrics}: not available (no sample in the {what} window {shown})")
            continue
        first, last = int(inside[0]), int(inside[-1])
        need_a, need_b = a - reach, b + reach
        lo = int(have[have >= need_a][0]) if reach else first
        hi = int(have[have <= need_b][-1]) if reach else last
        extra = f" and +-{reach / 1e3:g} ms" if reach else ""
        if nan.issuperset(names):
            notes.append(
                f"{metrics}: not available (undefined on the samples from {lo / 1e6:g} to "
                f"{hi / 1e6:g} s of the {what} window {shown}{extra})"
            )
        elif lo > need_a + dt_us or hi < need_b - dt_us - (0 if closed else dt_us):
            notes.append(
                f"{metrics}: over {lo / 1e6:g} to {hi / 1e6:g} s only (the {what} window is "
                f"{shown}{extra})"
            )
    return notes


def kept_span_us(dt_us: float) -> tuple[float, float]:
    """Return the times every windowed metric reads, with their reach and a margin of samples.

    The seated, standing and lag windows (:data:`WINDOWS`, the lag's with its search range) and
    two sample periods either side: the samples :class:`RunningKneeMetrics` keeps.
    """
    lo = min(a - reach for _, (a, _b), _c, reach in WINDOWS.values())
    hi = max(b + reach for _, (_a, b), _c, reach in WINDOWS.values())
    margin = 2.0 * dt_us + 2.0
    return lo - margin, hi + margin


class RunningKneeMetrics:
    """:func:`knee_metrics` and :func:`coverage_notes` of a record given block by block.

    Memory does not grow with the record: the RMS and peak errors are over the whole record,
    kept as running sums; the windowed metrics (seated, standing, lag) read only the samples
    within :func:`kept_span_us` of the windows, which are kept; the notes' sample interval is the
    grid's period (every sample has a row, a lost one NaN). :meth:`result` equals
    ``knee_metrics(..., partial=True)`` and ``coverage_notes`` over the whole record (to the
    rounding of the running sum of squares).

    Parameters
    ----------
    names : sequence of str
        The estimates' names.
    dt_s : float
        The sample grid's period (see :func:`grid_period_us`).
    """

    def __init__(self, names: Iterable[str], dt_s: float) -> None:
        self.names = tuple(names)
        self.dt_s = float(dt_s)
        self._span = kept_span_us(1e6 * self.dt_s)
        self._sq = dict.fromkeys(self.names, 0.0)
        self._n = dict.fromkeys(self.names, 0)
        self._peak = dict.fromkeys(self.names, -math.inf)
        self._t: list[NDArray[np.int64]] = []
        self._ref: list[NDArray[np.float64]] = []
        self._est: dict[str, list[NDArray[np.float64]]] = {k: [] for k in self.names}

    def add(
        self,
        time_us: NDArray[np.int64],
        reference_nm: NDArray[np.float64],
        estimates_nm: dict[str, NDArray[np.float64]],
    ) -> None:
        """Take the next samples of the record (consecutive, on the grid).

        Parameters
        ----------
        time_us : ndarray of int
            Their times, ``(n,)``.
        reference_nm : ndarray
            The reference, NaN where a sample has none.
        estimates_nm : dict of str to ndarray
            Each estimate's knee torque.
        """
        t = np.asarray(time_us, dtype=np.int64)
        if t.size == 0:
            return
        ref = np.asarray(reference_nm, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            for key in self.names:
                err = np.asarray(estimates_nm[key], dtype=np.float64) - ref
                valid = err[np.isfinite(err)]
                if valid.size:
                    self._sq[key] += float(np.sum(valid**2))
                    self._n[key] += int(valid.size)
                    self._peak[key] = max(self._peak[key], float(np.max(np.abs(valid))))
        inside = (t >= self._span[0]) & (t <= self._span[1])
        if inside.any():
            self._t.append(t[inside])
            self._ref.append(ref[inside])
            for key in self.names:
                self._est[key].append(np.asarray(estimates_nm[key], dtype=np.float64)[inside])

    def _kept(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        t = np.concatenate(self._t) if self._t else np.zeros(0, dtype=np.int64)
        ref = np.concatenate(self._ref) if self._ref else np.zeros(0)
        return t, ref

    def result(self) -> dict[str, TorqueMetrics]:
        """Return each estimate's metrics, as :func:`knee_metrics` with ``partial=True``."""
        t, ref = self._kept()
        out = {}
        for key in self.names:
            est = np.concatenate(self._est[key]) if self._est[key] else np.zeros(0)
            m = knee_metrics(t, ref, est, dt_s=self.dt_s, partial=True)
            n = self._n[key]
            out[key] = TorqueMetrics(
                **{
                    **m.to_dict(),
                    "rmse_nm": math.sqrt(self._sq[key] / n) if n else math.nan,
                    "peak_error_nm": self._peak[key] if n else math.nan,
                }
            )
        return out

    def notes(self, unavailable: Iterable[str] = ()) -> list[str]:
        """Return :func:`coverage_notes` of the whole record."""
        t, ref = self._kept()
        return coverage_notes(t, ref, unavailable, dt_us=1e6 * self.dt_s)


def percentiles(values: ArrayLike) -> dict[str, float]:
    """Compute the 5th, 50th and 95th percentiles of a sample (the Monte Carlo summary).

    Parameters
    ----------
    values : array_like
        The sample.

    Returns
    -------
    dict
        ``{"p5": ..., "p50": ..., "p95": ...}``.
    """
    v = np.asarray(values, dtype=np.float64)
    p5, p50, p95 = np.percentile(v, [5.0, 50.0, 95.0])
    return {"p5": float(p5), "p50": float(p50), "p95": float(p95)}
