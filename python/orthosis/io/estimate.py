"""Estimate a recording file end to end, block by block: read, check, estimate, write, summarize.

Memory does not grow with the recording's length: blocks of :data:`orthosis.io.sources.BLOCK_ROWS`
rows are read (polars), estimated (the estimator continues across blocks) and written (the core's
``format_csv``, polars' float format), at most :data:`PIPELINE_DEPTH` blocks in flight between the
stages; the summary keeps running sums, the figure a decimated copy of at most
:data:`FIGURE_POINTS` points. The metrics against a reference torque column
(:class:`orthosis.metrics.RunningKneeMetrics`) keep running sums for the whole-record RMS and peak
errors and only the samples of their fixed windows (seated, standing, lag: up to 3 s of file
time), on the recording's sample grid (a lost sample's reference is NaN, which the metrics leave
out).

Everything that can fail after the output file is opened (the metrics, an empty window, the
caller's ``finish``, e.g. the figure) runs before the file is renamed into place, so a failed run
leaves no output file.

The three stages run in threads, a pipeline: reading and checking block k+1 (polars parses without
the GIL), estimating block k (the core steps without the GIL) and formatting and writing block
k-1 (formatted without the GIL) overlap. The order of the blocks, the estimates and the errors are
those of the sequential loop: a stage's error is raised in the caller when it reaches that block.
"""

from __future__ import annotations

import math
import queue
import threading
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis.errors import ConfigError, PlausibilityError, ShapeError

__all__ = [
    "FIGURE_POINTS",
    "MAX_GAP_S",
    "EstimateResult",
    "check_cutoff",
    "estimate_file",
    "reuse_freed_memory",
]

#: The longest interval between two rows (s) that is estimated as lost samples; a longer one is an
#: error naming the line: the rows on either side are two recordings, each estimated on its own
#: with ``--start``/``--end`` (the lost samples of a gap are stepped and written one by one).
MAX_GAP_S = 10.0
#: The most points the figure keeps per curve (decimated by a doubling stride).
FIGURE_POINTS = 20_000
#: Blocks waiting between two stages of the pipeline (bounds the memory in flight).
PIPELINE_DEPTH = 2
_DONE = object()


class _Stage:
    """A worker thread fed through a bounded queue; its error is re-raised in the caller."""

    def __init__(self, name: str) -> None:
        self.q: queue.Queue[Any] = queue.Queue(maxsize=PIPELINE_DEPTH)
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.name = name

    def put(self, item: Any) -> None:
        """Hand an item over, waiting while the queue is full (unless the stage was stopped)."""
        while not self.stop.is_set():
            try:
                self.q.put(item, timeout=0.1)
                return
            except queue.Full:
                continue


def _read_ahead(blocks: Iterable[Any]) -> Iterator[Any]:
    """Iterate ``blocks`` in a thread, :data:`PIPELINE_DEPTH` items ahead of the caller."""
    stage = _Stage("orthosis-read")

    def work() -> None:
        try:
            for b in blocks:
                if stage.stop.is_set():
                    return
                stage.put(b)
        except BaseException as exc:  # handed to the caller
            stage.error = exc
        stage.put(_DONE)

    t = threading.Thread(target=work, name=stage.name, daemon=True)
    t.start()
    try:
        while True:
            item = stage.q.get()
            if item is _DONE:
                break
            yield item
        t.join()
        if stage.error is not None:
            raise stage.error
    finally:
        stage.stop.set()


class _WriteBehind:
    """Format and write blocks in a thread, behind the caller (``write`` then ``close``)."""

    def __init__(self, write: Callable[[Any], None], close: Callable[[], None]) -> None:
        self._stage = _Stage("orthosis-write")
        self._write, self._close = write, close
        self._thread = threading.Thread(target=self._work, name=self._stage.name, daemon=True)
        self._thread.start()

    def _work(self) -> None:
        stage = self._stage
        try:
            while True:
                item = stage.q.get()
                if item is _DONE:
                    self._close()
                    return
                self._write(item)
        except BaseException as exc:  # handed to the caller
            stage.error = exc
            stage.stop.set()

    def _raise(self) -> None:
        if self._stage.error is not None:
            raise self._stage.error

    def write(self, cols: Any) -> None:
        """Queue one block (raises the writer's error, if it had one)."""
        self._raise()
        self._stage.put(cols)
        self._raise()

    def close(self) -> None:
        """Write what is queued, finish the file and wait (raises the writer's error)."""
        self._raise()
        self._stage.put(_DONE)
        self._thread.join()
        self._raise()

    def abandon(self) -> None:
        """Stop the thread without finishing the file (an error upstream)."""
        self._stage.stop.set()
        while True:
            try:
                self._stage.q.get_nowait()
            except queue.Empty:
                break
        if self._thread.is_alive():
            self._stage.q.put(_DONE)
        self._thread.join()


REFERENCE_COLUMN = "reference_knee_nm"


def reuse_freed_memory() -> None:
    """Let glibc's malloc keep and reuse the blocks' buffers instead of mapping them anew.

    Every block allocates arrays of a few MB, above glibc's mmap threshold: each would be mapped,
    page-faulted in and unmapped again, which cost about a quarter of the CPU time of a run
    (measured: 345,000 minor faults for 3.6 M rows, 113,000 with this). Freed buffers are kept for
    the next block instead (the memory in use is the same few blocks in flight). A no-op where the
    C library has no ``mallopt`` (not glibc).
    """
    import ctypes

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError):
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    mallopt(m_mmap_threshold, 1 << 28)
    mallopt(m_trim_threshold, 1 << 28)


def _at_file_line(
    exc: PlausibilityError, path: object, lines: NDArray[np.int64]
) -> PlausibilityError:
    """Return the core's refusal of a block with the file line of the row it names.

    The file's own checks (:mod:`orthosis.io.checks`) run first; what the core still refuses is an
    angle that jumps and stays (two recordings joined, a sensor that jumps for good), which only
    the estimator's continuity check sees, also across two blocks.
    """
    row = getattr(exc, "row", None)
    if row is None or not 0 <= row < len(lines) or lines[row] < 0:
        return PlausibilityError(f"{path}: {exc}")
    detail = getattr(exc, "detail", None)
    if detail is None:
        return PlausibilityError(f"{path}:{lines[row]}: {exc}")
    return PlausibilityError(
        f"{path}:{lines[row]}: {detail}: not one continuous recording (a faulty sensor: flag its "
        "rows invalid; recordings joined: estimate each on its own)"
    )


def check_cutoff(cutoff_hz: float, dt_s: float, path: object) -> None:
    """Raise a ConfigError that says how to fix an SVF cutoff at or above Nyquist.

    Parameters
    ----------
    cutoff_hz : float
        The SVF cutoff.
    dt_s : float
        The recording's sample period.
    path : object
        The recording (for the message).
    """
    nyquist = 0.5 / dt_s
    if cutoff_hz >= nyquist:
        raise ConfigError(
            f"{path}: the SVF cutoff {cutoff_hz:g} Hz is not below the Nyquist frequency "
            f"{nyquist:.4g} Hz of this {1.0 / dt_s:.4g} Hz recording: give --cutoff-hz below "
            f"{nyquist:.4g} (for example {0.4 * nyquist:.3g}), or check that time_s is in seconds"
        )


@dataclass
class _Decimated:
    stride: int = 1
    cols: dict[str, list[NDArray[Any]]] = field(default_factory=dict)
    count: int = 0
    offset: int = 0

    def add(self, columns: dict[str, NDArray[Any]]) -> None:
        n = len(next(iter(columns.values())))
        idx = np.arange((-self.offset) % self.stride, n, self.stride)
        self.offset = (self.offset + n) % self.stride
        for k, v in columns.items():
            self.cols.setdefault(k, []).append(v[idx])
        self.count += idx.size
        if self.count > FIGURE_POINTS:
            for k in self.cols:
                self.cols[k] = [np.concatenate(self.cols[k])[::2]]
            self.count = len(self.cols[next(iter(self.cols))][0])
            self.stride *= 2

    def arrays(self) -> dict[str, NDArray[Any]]:
        return {k: np.concatenate(v) for k, v in self.cols.items()}


@dataclass
class EstimateResult:
    """What :func:`estimate_file` found.

    Attributes
    ----------
    summary : dict
        Rows, rate, gaps, valid fractions, peak knee torques, the settings (JSON-ready).
    figure : dict of str to ndarray
        The decimated curves for :func:`orthosis.plots.recording_figure`.
    metrics : dict or None
        Per estimator, the metrics of :mod:`orthosis.metrics` against ``reference_knee_nm`` (NaN
        where the recording does not reach a metric's window).
    metric_notes : list of str
        Which metrics' windows the recording misses or covers in part
        (:func:`orthosis.metrics.coverage_notes`).
    """

    summary: dict[str, Any]
    figure: dict[str, NDArray[Any]]
    metrics: dict[str, dict[str, float]] | None
    metric_notes: list[str] = field(default_factory=list)


def estimate_file(
    path: Path,
    out: Path | str | None,
    *,
    config_for: Any,
    options: Any,
    cutoff_hz: float | None = None,
    sto: bool = False,
    finish: Callable[[EstimateResult], None] | None = None,
) -> EstimateResult:
    """Estimate a CSV, ``.mot``/``.sto`` or C3D recording.

    Parameters
    ----------
    path : pathlib.Path
        The recording.
    out : pathlib.Path or "-" or None
        Where the estimates go (CSV, or ``.sto`` with ``sto``); None writes nothing.
    config_for : callable
        ``config_for(dt_s, has_shear, cutoff_hz) -> EstimatorConfig``.
    options : orthosis.io.stream.StreamOptions
        How to read the file.
    cutoff_hz : float, optional
        The SVF cutoff (None: the configuration's).
    sto : bool
        Write OpenSim's ``.sto`` instead of CSV.
    finish : callable, optional
        ``finish(result)``, called before the output file is renamed into place (e.g. to draw
        the figure): an error there leaves no output file either.

    Returns
    -------
    EstimateResult
        Summary, figure data and metrics.
    """
    from orthosis._core import Estimator
    from orthosis.io.output import AtomicOutput, BlockWriter
    from orthosis.io.sources import open_source
    from orthosis.io.stream import open_stream
    from orthosis.recording import estimate_columns

    stream = open_stream(open_source(path), options)
    config = config_for(stream.dt_s, stream.has_shear, cutoff_hz)
    check_cutoff(config.cutoff_hz, stream.dt_s, path)
    est = Estimator(config)
    names = ("id", "grf", "obs")
    valid_counts = np.zeros(3, dtype=np.int64)
    peak = dict.fromkeys(names, 0.0)
    fig = _Decimated()
    running = None  # the metrics against a reference column, if the file has one
    gap_spans: list[tuple[float, float]] = []
    n_total = 0

    def run(writer: BlockWriter | None) -> None:
        first = True
        behind = None if writer is None else _WriteBehind(writer.write, writer.close)
        try:
            for block in _read_ahead(stream):
                try:
                    e = est.run(
                        block.samples,
                        block.valid,
                        t0_us=stream.t0_us if first else None,
                        full=False,
                    )
                except PlausibilityError as exc:
                    raise _at_file_line(exc, path, block.line) from None
                first = False
                if behind is not None:
                    cols = estimate_columns(e)
                    cols["sample_lost"] = block.lost
                    behind.write(cols)
                summarize(block, e)
            if behind is not None:
                behind.close()
                behind = None
        finally:
            if behind is not None:
                behind.abandon()

    def summarize(block: Any, e: dict[str, NDArray[Any]]) -> None:
        nonlocal n_total, running
        n = block.samples.shape[0]
        n_total += n
        valid_counts[:] += e["valid"].sum(axis=0)
        for key in names:
            knee = e[key][:, 1]
            ok = e["valid"][:, names.index(key)]
            if ok.any():
                peak[key] = max(peak[key], float(np.max(np.abs(knee[ok]))))
        t_s = e["time_us"] / 1e6
        fig.add(
            {
                "time_s": t_s,
                "id": e["id"][:, 1],
                "grf": e["grf"][:, 1],
                "obs": e["obs"][:, 1],
                "lost": block.lost,
            }
        )
        if block.lost.any() and len(gap_spans) < 1000:
            edges = np.flatnonzero(np.diff(np.concatenate(([0], block.lost.view(np.int8), [0]))))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                gap_spans.append((float(t_s[a]), float(t_s[b - 1])))
        if REFERENCE_COLUMN in block.extra:
            if running is None:
                from orthosis.metrics import RunningKneeMetrics

                running = RunningKneeMetrics(names, stream.dt_s)
            running.add(
                e["time_us"], block.extra[REFERENCE_COLUMN], {k: e[k][:, 1] for k in names}
            )

    def result() -> EstimateResult:
        """Build the summary and the metrics (raises on an empty window: inside the output)."""
        if n_total == 0:
            raise ShapeError(_empty_window(path, options, stream))
        summary: dict[str, Any] = {
            "input": str(path),
            **stream.describe(),
            "valid_fraction": {
                k.upper(): float(valid_counts[i] / n_total) for i, k in enumerate(names)
            },
            "peak_knee_nm": {k.upper(): peak[k] for k in names},
            "shear": bool(config.grf_shear),
            "seat_calibration": bool(config.seat_calibration),
            "cutoff_hz": float(config.cutoff_hz),
            "dt_s": stream.dt_s,
            "out": None if out is None else str(out),
        }
        metrics: dict[str, dict[str, float]] | None = None
        notes: list[str] = []
        if running is not None:
            metrics, notes = _metrics(running)
        figure = fig.arrays()
        figure["gap_start_s"] = np.asarray([a for a, _ in gap_spans])
        figure["gap_end_s"] = np.asarray([b for _, b in gap_spans])
        r = EstimateResult(summary=summary, figure=figure, metrics=metrics, metric_notes=notes)
        if finish is not None:
            finish(r)
        return r

    if out is None:
        run(None)
        return result()
    with AtomicOutput(out) as fh:
        run(BlockWriter(fh, sto=sto, name=Path(path).stem))
        return result()


def _metrics(running: Any) -> tuple[dict[str, dict[str, float]], list[str]]:
    """Each estimator's metrics on the recording's grid, and what their windows miss.

    ``running`` is the :class:`orthosis.metrics.RunningKneeMetrics` the blocks were given to.
    """
    from orthosis.metrics import METRIC_NAMES

    metrics = {}
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        for key, m in running.result().items():
            metrics[key.upper()] = {
                k: (float(v) if math.isfinite(v) else math.nan) for k, v in m.to_dict().items()
            }
        nan = [k for k in METRIC_NAMES if all(math.isnan(m[k]) for m in metrics.values())]
        return metrics, running.notes(nan)


def _empty_window(path: Path, options: Any, stream: Any) -> str:
    """Say that a --start/--end holds no row, with the window and the file's time span."""
    import dataclasses

    from orthosis.errors import OrthosisError
    from orthosis.io.sources import open_source
    from orthosis.io.stream import open_stream

    window = " ".join(
        f"{flag} {v:g}"
        for flag, v in (("--start", options.start_s), ("--end", options.end_s))
        if v is not None
    )
    try:  # the rows' times, read again without the window (only on this error's path)
        whole_options = dataclasses.replace(options, start_s=None, end_s=None, check=False)
        whole = open_stream(open_source(path), whole_options)
        last = 0
        for block in whole:
            last = int(block.index[-1])
        t0 = whole.t0_us * 1e-6
        span = f"its rows span {t0:g} to {t0 + last * whole.dt_s:g} s"
    except OrthosisError:
        span = f"it starts at {stream.t0_us * 1e-6:g} s"
    return f"{path}: no rows in the window {window} s ({span}): give a window inside the recording"
