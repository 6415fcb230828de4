"""The recording pipeline: the file's columns to the estimator's samples, in blocks.

Columns
    ``--columns ours=theirs,...`` renames the file's columns to ours first. Ours (units in the
    name):
    ``time_s`` (or ``time_ms``, ``time_us``; optional with a given rate), ``ankle_angle_rad`` or
    ``_deg``, ``knee_flexion_rad`` or ``_deg``, the insole as ``toe_normal_n`` + ``heel_normal_n``
    or as ``normal_force_n`` + ``cop_m`` (the centre of pressure along the foot, m, positive toward
    the toe, from the ankle), the shear as ``toe_shear_n`` + ``heel_shear_n`` or ``shear_force_n``
    (optional: GRF without shear), the flags ``ankle_valid``, ``knee_valid``, ``insole_valid``,
    and ``reference_knee_nm`` (the metrics); :data:`OUR_NAMES` lists them, and ``--columns``
    maps only onto these (other columns keep the file's names and are carried along). Each input
    has one form: one time column, each angle in rad or deg, the insole as cells or as a total
    (its shear in the same form); a column of ours that the chosen form does not use (say
    ``shear_force_n`` beside ``toe_normal_n``) is an error, not dropped; so is an input column
    empty in every row. A total force and CoP are split onto the two cells of the foot geometry
    (``FootParams`` ``toe``, ``heel``): ``F_toe = F (s + heel) / (toe + heel)``, ``F_heel = F (toe
    - s) / (toe + heel)``, the shear in the same shares; the two forms give the same GRF torque.

The rate
    The sample period ``dt`` comes from the first block's timestamps (up to 131,072 rows; any
    positive rate, not only whole microseconds): their median interval places the rows on sample
    indices, and the least-squares slope of time over index refines it (the median of jittered
    intervals is off by about jitter / sqrt(N), which the grid would accumulate); it is fixed for
    the run. Every row is
    placed on the grid ``t0 + k dt`` by its interval to the previous row: an interval within
    +-45 % of a whole number ``n >= 1`` of periods is jitter (``n = 1``) or ``n - 1`` lost samples
    (stepped with every input invalid and flagged ``lost``); anything else is an error naming the
    line (a non-increasing time, two rows in one period, jitter beyond 45 %, a gap longer than
    ``orthosis.io.estimate.MAX_GAP_S``). The 45 % is the
    core's ``INPUT_RANGES["jitter_fraction"]``, the tolerance of ``Estimator.run(time_s=...)``
    too. The estimates carry the grid's times, which start at 0 or later: a negative time (a
    trigger-aligned export) is an error naming its line; ``--start 0`` estimates from the trigger
    on. A ``time_s`` that advances by 0.5 or more per row is in another unit: by 20 or more,
    microseconds (a rate of at most 50 kHz), else milliseconds (at least 50 Hz); a ``time_ms``
    by 500 or more, microseconds.

Several rates in one file
    A column filled in fewer than 60 % of the first block's rows (angles from motion capture at
    100-200 Hz beside insoles at 1-2 kHz, the empty cells in between) whose samples are regular
    is a slower stream: its median interval is at least 1.5 periods and at least 90 % of its
    intervals lie within ``max(1 + 0.45, 0.1 * median)`` periods of that median (a 300 Hz stream
    on 1 kHz rows: 3 or 4 rows apart). It is interpolated linearly in time onto every row between
    two of its own samples that lie at most 1.5 of its median intervals apart; beyond that its
    input is invalid. Empty cells at random (dropouts: their intervals spread) are not a stream:
    each marks its input invalid on its row, as everywhere else. Everything else is at the file's
    (fastest) rate.

Plausibility
    Each block is checked against physical ranges (:mod:`orthosis.io.checks`) before it is
    estimated.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orthosis import _core
from orthosis.errors import ConfigError, SampleTimeError, ShapeError
from orthosis.io.estimate import MAX_GAP_S, REFERENCE_COLUMN
from orthosis.io.sources import Block, Source

# The sample columns in the core's order and the validity flag that covers each: the recording
# format's (one definition).
from orthosis.recording import SAMPLE_COLUMNS, VALID_COLUMNS, VALID_OF_COLUMN

__all__ = [
    "JITTER_FRACTION",
    "OUR_NAMES",
    "SLOW_STREAM_FILL",
    "StreamBlock",
    "StreamOptions",
    "open_stream",
    "parse_columns",
]

#: An interval may differ from a whole number of periods by this fraction of the period (the
#: core's, shared with ``Estimator.run(time_s=...)``).
JITTER_FRACTION = float(_core.INPUT_RANGES["jitter_fraction"])  # type: ignore[arg-type]
#: The highest sample rate (sample times are whole microseconds).
MAX_RATE_HZ = 1e6
#: A column filled in fewer of the first block's rows than this is a slower stream.
SLOW_STREAM_FILL = 0.6
#: A slower stream is interpolated across gaps of up to this many of its own intervals.
SLOW_STREAM_GAP = 1.5
#: A slower stream's median interval is at least this many periods ...
SLOW_STREAM_MIN_PERIODS = 1.5
#: ... and this share of its intervals lie near the median (see the module docstring) ...
SLOW_STREAM_STEADY_SHARE = 0.9
#: ... within this fraction of the median (or 1 + JITTER_FRACTION periods, the larger).
SLOW_STREAM_SPREAD = 0.1
#: A ``time_s`` advancing by this much per row or more is microseconds, below it milliseconds.
MICROSECONDS_FROM = 20.0

_TIME_SCALES = {"time_s": 1.0, "time_ms": 1e-3, "time_us": 1e-6}
_ANGLES = tuple((n, n.replace("_rad", "_deg")) for n in SAMPLE_COLUMNS[:2])
_CELLS = ("toe_normal_n", "heel_normal_n")
_CELL_SHEAR = ("toe_shear_n", "heel_shear_n")
_TOTAL = ("normal_force_n", "cop_m")
_TOTAL_SHEAR = ("shear_force_n",)
#: Every column name the reader knows: the ``ours`` side of ``--columns``.
OUR_NAMES: tuple[str, ...] = (
    *_TIME_SCALES,
    *(n for pair in _ANGLES for n in pair),
    *_CELLS,
    *_CELL_SHEAR,
    *_TOTAL,
    *_TOTAL_SHEAR,
    *VALID_COLUMNS,
    REFERENCE_COLUMN,
)


def _snap(dt: float) -> float:
    """Snap to the period of a rate in whole micro-hertz where the interval is that to rounding.

    Timestamps written in decimal (``0.001 * k``) differ by the period only up to the last bits;
    snapping keeps ``1 kHz`` exactly ``0.001`` s, so a file read back estimates bit for bit as the
    run that wrote it.
    """
    rate = round(1.0 / dt, 6)
    return 1.0 / rate if rate > 0 and abs(1.0 / rate - dt) <= 1e-9 * dt else dt


def parse_columns(text: str | None) -> dict[str, str]:
    """Parse ``--columns ours=theirs,...`` into ``{theirs: ours}``.

    Parameters
    ----------
    text : str or None
        Comma-separated ``ours=theirs`` pairs.

    Returns
    -------
    dict of str to str
        The file's name to ours.
    """
    out: dict[str, str] = {}
    if not text:
        return out
    for part in text.split(","):
        ours, sep, theirs = part.partition("=")
        ours, theirs = ours.strip(), theirs.strip()
        if not sep or not ours or not theirs:
            raise ConfigError(
                f"--columns expects ours=theirs pairs separated by commas, got {part!r}"
            )
        if theirs in out:
            raise ConfigError(f"--columns maps {theirs!r} twice")
        out[theirs] = ours
    return out


@dataclass(frozen=True)
class StreamOptions:
    """How to read a recording.

    Attributes
    ----------
    sample_rate_hz : float, optional
        The rate, required without a time column; with one it must agree (0.1 %).
    columns : mapping of str to str
        The file's column names to ours (see :func:`parse_columns`).
    start_s, end_s : float, optional
        Keep the rows with ``start_s <= time <= end_s`` (file time, s).
    toe_m, heel_m : float
        The insole cells' positions for a total force and CoP (FootParams ``toe``, ``heel``).
    leg_weight_n : float, optional
        The weight on one foot when standing (the subject's leg share, N) for the force check.
    check : bool
        Check the physical ranges.
    """

    sample_rate_hz: float | None = None
    columns: Mapping[str, str] = field(default_factory=dict)
    start_s: float | None = None
    end_s: float | None = None
    toe_m: float = 0.15
    heel_m: float = 0.05
    leg_weight_n: float | None = None
    check: bool = True


@dataclass
class StreamBlock:
    """Samples on the grid, ready for :meth:`orthosis.Estimator.run`.

    Attributes
    ----------
    samples : ndarray
        ``(N, 6)`` in the core's order; lost or invalid cells are 0.
    valid : ndarray of bool
        ``(N, 3)``.
    lost : ndarray of bool
        ``(N,)``: no row in the file for this sample.
    index : ndarray of int64
        Grid index ``k`` of each sample.
    line : ndarray of int64
        The file line of each sample (-1 for a lost one).
    extra : dict of str to ndarray
        Other numeric columns on the grid (NaN on lost samples).
    """

    samples: NDArray[np.float64]
    valid: NDArray[np.bool_]
    lost: NDArray[np.bool_]
    index: NDArray[np.int64]
    line: NDArray[np.int64]
    extra: dict[str, NDArray[np.float64]]


@dataclass
class StreamStats:
    """What the pipeline found (for the summary)."""

    rows: int = 0
    samples: int = 0
    lost: int = 0
    gaps: int = 0
    largest_gap_samples: int = 0
    slow_columns: dict[str, float] = field(default_factory=dict)


class RecordingStream:
    """The samples of a recording, block by block (see the module docstring).

    Parameters
    ----------
    source : Source
        The opened file.
    options : StreamOptions
        How to read it.
    """

    def __init__(self, source: Source, options: StreamOptions) -> None:
        self.source = source
        self.options = options
        self.path = source.path
        self.stats = StreamStats()
        self._blocks = source.blocks
        rate = options.sample_rate_hz
        if rate is not None and not (math.isfinite(rate) and rate > 0):
            raise ConfigError(f"--sample-rate-hz must be a positive, finite number, got {rate}")
        if rate is not None and rate > MAX_RATE_HZ:
            raise ConfigError(
                f"--sample-rate-hz {rate:g} is above {MAX_RATE_HZ:g} Hz: sample times are whole "
                "microseconds"
            )
        self._check_targets()
        first = self._next_raw()
        if first is None:
            raise ShapeError(f"{self.path}: expected a header row and at least one data row")
        self._first = first
        cols = first.columns
        self._resolve(tuple(cols))
        self._slow: dict[str, float] = {}
        self._anchor: dict[str, tuple[float, float]] = {}
        self._held: Block | None = None
        self._time_s(first)  # validates the time column early
        self.dt_s, self._t_first = self._rate(first)
        self.t0_us = round(self._t_first * 1e6)
        if self._t_first < 0 and options.start_s is None:
            self._negative_time(first, 0)
        self._k_last = -1
        self._t_last = math.nan
        self._rows_read = 0
        self._empty = list(self.inputs)
        self._find_slow(first)
        from orthosis.io.checks import Checker

        self._checker = Checker(self) if options.check else None

    # --- columns --------------------------------------------------------------------------

    def _check_targets(self) -> None:
        """Every ``--columns`` target is one of our names (a typo would be carried along)."""
        import difflib

        for theirs, ours in self.options.columns.items():
            if ours not in OUR_NAMES:
                close = difflib.get_close_matches(ours, OUR_NAMES, n=1)
                guess = f"did you mean {close[0]!r}? " if close else ""
                raise ConfigError(
                    f"{self.path}: --columns {ours}={theirs}: {ours!r} is not one of our column "
                    f"names ({guess}ours are: {', '.join(OUR_NAMES)}); a column under the "
                    "file's own name needs no mapping"
                )

    def _their(self, ours: str) -> str:
        """Return a column's name for messages: ours, and the file's if mapped."""
        theirs = next((t for t, o in self.options.columns.items() if o == ours), None)
        return f"{ours!r} (the file's {theirs!r})" if theirs else repr(ours)

    def _unused(self, have: set[str], name: str, why: str) -> None:
        if name in have:
            raise ShapeError(f"{self.path}: column {self._their(name)} is not used: {why}")

    def _next_raw(self) -> Block | None:
        rename = dict(self.options.columns)
        for block in self._blocks:
            if block.rows == 0:
                continue
            if rename:
                missing = [t for t in rename if t not in block.columns]
                if missing:
                    raise ConfigError(
                        f"{self.path}: --columns names {missing[0]!r}, which the file does not "
                        f"have (it has: {', '.join(block.columns)})"
                    )
                cols = {rename.get(k, k): v for k, v in block.columns.items()}
                if len(cols) != len(block.columns):
                    raise ConfigError(f"{self.path}: --columns maps two columns onto one name")
                block = Block(cols, block.first_line)
            return block
        return None

    def _resolve(self, names: tuple[str, ...]) -> None:
        have = set(names)
        times = [n for n in _TIME_SCALES if n in have]
        self.time_column = times[0] if times else None
        for other in times[1:]:
            self._unused(have, other, f"the file has {times[0]!r} too: give one of them")
        self.angle_columns: list[tuple[str, bool]] = []
        for name, deg in _ANGLES:
            if name in have and deg in have:
                self._unused(have, deg, f"the file has {name!r} too: give one of them")
            if name in have:
                self.angle_columns.append((name, False))
            elif deg in have:
                self.angle_columns.append((deg, True))
            else:
                raise ShapeError(
                    f"{self.path}: missing column {name!r} or {deg!r} (the file has: "
                    f"{', '.join(names)}); map yours with --columns {deg}=NAME"
                )
        cells = "toe_normal_n + heel_normal_n"
        total = "normal_force_n + cop_m"
        self.total_form = not (have & set(_CELLS)) and "normal_force_n" in have
        if self.total_form:
            for name in _CELL_SHEAR:
                self._unused(
                    have,
                    name,
                    f"the cells' shear goes with {cells}; with {total} give the total shear "
                    "as shear_force_n",
                )
            if "cop_m" not in have:
                raise ShapeError(
                    f"{self.path}: normal_force_n needs cop_m (the centre of pressure)"
                )
            self.has_shear = "shear_force_n" in have
        else:
            for name in _TOTAL:
                self._unused(
                    have,
                    name,
                    f"it goes with {total}, the file has {cells}: give one insole form",
                )
            self._unused(
                have,
                "shear_force_n",
                f"the total shear goes with {total}; with {cells} give toe_shear_n and "
                "heel_shear_n",
            )
            for name in _CELLS:
                if name not in have:
                    raise ShapeError(
                        f"{self.path}: missing column {name!r} (or normal_force_n and cop_m; "
                        f"the file has: {', '.join(names)})"
                    )
            if ("toe_shear_n" in have) != ("heel_shear_n" in have):
                raise ShapeError(f"{self.path}: give both toe_shear_n and heel_shear_n, or neither")
            self.has_shear = "toe_shear_n" in have
        used = {self.time_column, *(c for c, _ in self.angle_columns), *VALID_COLUMNS}
        used |= {"normal_force_n", "cop_m", "shear_force_n", *SAMPLE_COLUMNS}
        self.extra_columns = tuple(n for n in names if n not in used)
        self.inputs = tuple(
            [c for c, _ in self.angle_columns]
            + (
                ["normal_force_n", "cop_m"] + (["shear_force_n"] if self.has_shear else [])
                if self.total_form
                else ["toe_normal_n", "heel_normal_n"]
                + (["toe_shear_n", "heel_shear_n"] if self.has_shear else [])
            )
        )

    # --- time -----------------------------------------------------------------------------

    def _time_s(self, block: Block) -> NDArray[np.float64] | None:
        if self.time_column is None:
            return None
        t = block.columns[self.time_column] * _TIME_SCALES[self.time_column]
        bad = ~np.isfinite(t)
        if bad.any():
            i = int(np.argmax(bad))
            raise ShapeError(
                f"{self.path}:{block.first_line + i}: {self.time_column} is empty or not a number"
            )
        return t

    def _rate(self, first: Block) -> tuple[float, float]:
        rate = self.options.sample_rate_hz
        t = self._time_s(first)
        if t is None:
            if rate is None:
                raise ConfigError(
                    f"{self.path}: no time_s column: give the sample rate (--sample-rate-hz)"
                )
            return 1.0 / rate, 0.0
        if t.size < 2:
            raise ShapeError(
                f"{self.path}: need at least two rows to know the sample rate from time_s"
            )
        d = np.diff(t)
        self._check_increasing(d, first.first_line + 1)
        dt = _snap(float(np.median(d)))
        if rate is not None and abs(rate * dt - 1.0) > 1e-3:
            raise ConfigError(
                f"{self.path}: --sample-rate-hz {rate} disagrees with {self.time_column} "
                f"({1.0 / dt:.6g} Hz)"
            )
        if self.time_column in ("time_s", "time_ms") and dt >= 0.5:
            per_row = dt / _TIME_SCALES[self.time_column]
            us = self.time_column == "time_ms" or per_row >= MICROSECONDS_FROM
            unit, name = ("microseconds", "time_us") if us else ("milliseconds", "time_ms")
            rate_there = 1.0 / (per_row * _TIME_SCALES[name])
            raise SampleTimeError(
                f"{self.path}: {self.time_column} advances by {per_row:g} per row "
                f"({1.0 / dt:.3g} Hz): the times look like {unit} ({rate_there:.4g} Hz); name "
                f"the column {name} (or --columns {name}=NAME)"
            )
        if 1.0 / dt > MAX_RATE_HZ:
            raise SampleTimeError(
                f"{self.path}: {self.time_column} advances by {dt:g} per row, a rate above "
                f"{MAX_RATE_HZ:g} Hz: sample times are whole microseconds (is the unit right?)"
            )
        if rate is not None:
            return 1.0 / rate, float(t[0])
        # Refine: the least-squares slope of time over sample index in the first block (the
        # median of jittered intervals is off by about jitter / sqrt(N), which the grid would
        # accumulate over the run).
        steps = np.rint(d / dt)
        if np.all(steps >= 1) and np.all(np.abs(d - steps * dt) <= JITTER_FRACTION * dt):
            k = np.concatenate(([0.0], np.cumsum(steps)))
            if k[-1] >= 2:
                kc, tc = k - k.mean(), t - t.mean()
                slope = float((kc * tc).sum() / (kc * kc).sum())  # not np.dot: see _rate
                if abs(slope - dt) < 0.05 * dt:
                    dt = _snap(slope)
        return dt, float(t[0])

    def _check_increasing(self, d: NDArray[np.float64], line0: int) -> None:
        bad = d <= 0.0
        if bad.any():
            i = int(np.argmax(bad))
            raise SampleTimeError(
                f"{self.path}:{line0 + i}: {self.time_column} does not increase "
                f"({'repeats' if d[i] == 0 else 'goes back by'} {abs(d[i]):.6g} s after the "
                "previous row): sort the rows, or split the recording"
            )

    def _place(self, block: Block) -> NDArray[np.int64]:
        """Grid index of each row (see the module docstring)."""
        t = self._time_s(block)
        n = block.rows
        if t is None:
            k = np.arange(self._k_last + 1, self._k_last + 1 + n, dtype=np.int64)
            self._k_last += n
            return k
        prev = self._t_last
        full = t if math.isnan(prev) else np.concatenate(([prev], t))
        d = np.diff(full)
        line0 = block.first_line if not math.isnan(prev) else block.first_line + 1
        self._check_increasing(d, line0)
        long = d > MAX_GAP_S
        if long.any():
            i = int(np.argmax(long))
            raise SampleTimeError(
                f"{self.path}:{line0 + i}: {self.time_column} jumps by {d[i]:.6g} s after the "
                f"previous row, a gap longer than the {MAX_GAP_S:g} s estimated as lost samples: "
                f"two recordings; estimate each on its own (--end {full[i]:g}, --start "
                f"{full[i + 1]:g})"
            )
        steps = np.rint(d / self.dt_s)
        resid = np.abs(d - steps * self.dt_s)
        bad = (steps < 1) | (resid > JITTER_FRACTION * self.dt_s)
        if bad.any():
            i = int(np.argmax(bad))
            raise SampleTimeError(
                f"{self.path}:{line0 + i}: {self.time_column} jumps by {d[i] * 1e3:.4g} ms, "
                f"{d[i] / self.dt_s:.2f} sample periods of {self.dt_s * 1e3:.4g} ms: neither one "
                f"period nor whole lost periods within the +-{JITTER_FRACTION:.0%} jitter tolerance"
            )
        s = steps.astype(np.int64)
        if math.isnan(prev):
            k = np.concatenate(([0], np.cumsum(s))).astype(np.int64)
        else:
            k = (self._k_last + np.cumsum(s)).astype(np.int64)
        self._k_last = int(k[-1])
        self._t_last = float(t[-1])
        gaps = s[s > 1] - 1
        self.stats.gaps += int(gaps.size)
        self.stats.lost += int(gaps.sum())
        if gaps.size:
            self.stats.largest_gap_samples = max(self.stats.largest_gap_samples, int(gaps.max()))
        return k

    # --- several rates --------------------------------------------------------------------

    def _find_slow(self, first: Block) -> None:
        t = self._time_s(first)
        if t is None or first.rows < 10:
            return
        for name in self.inputs:
            ok = np.isfinite(first.columns[name])
            fill = float(ok.mean())
            if 0.0 < fill < SLOW_STREAM_FILL and ok.sum() >= 3:
                d = np.diff(t[ok])
                spacing = float(np.median(d))
                near = max((1.0 + JITTER_FRACTION) * self.dt_s, SLOW_STREAM_SPREAD * spacing)
                steady = float(np.mean(np.abs(d - spacing) <= near))
                if spacing < SLOW_STREAM_MIN_PERIODS * self.dt_s:
                    continue  # dropouts: each empty cell marks its input invalid
                if steady < SLOW_STREAM_STEADY_SHARE:
                    continue  # irregular: dropouts, not a slower stream
                self._slow[name] = spacing
                self.stats.slow_columns[name] = 1.0 / spacing

    def _interpolate(self, t: NDArray[np.float64], cols: dict[str, NDArray[np.float64]]) -> None:
        for name, spacing in self._slow.items():
            v = cols[name]
            ok = np.isfinite(v)
            kt, kv = t[ok], v[ok]
            if name in self._anchor:
                at, av = self._anchor[name]
                kt, kv = np.concatenate(([at], kt)), np.concatenate(([av], kv))
            if kt.size == 0:
                continue
            out = np.interp(t, kt, kv, left=np.nan, right=np.nan)
            # No interpolation across a gap of the slow stream itself.
            j = np.searchsorted(kt, t, side="right")
            lo = np.clip(j - 1, 0, kt.size - 1)
            hi = np.clip(j, 0, kt.size - 1)
            wide = (kt[hi] - kt[lo]) > SLOW_STREAM_GAP * spacing
            exact = np.isin(t, kt)
            out[wide & ~exact] = np.nan
            cols[name] = out
            self._anchor[name] = (float(kt[-1]), float(kv[-1]))

    def _hold_back(self, block: Block, final: bool) -> Block:
        """Keep the rows after a slow stream's last sample for the next block."""
        if self._held is not None:
            block = Block(
                {k: np.concatenate((self._held.columns[k], v)) for k, v in block.columns.items()},
                self._held.first_line,
            )
            self._held = None
        if final or not self._slow:
            return block
        last = min(
            int(np.flatnonzero(np.isfinite(block.columns[n]))[-1])
            if np.isfinite(block.columns[n]).any()
            else -1
            for n in self._slow
        )
        cut = last + 1
        if cut <= 0 or cut >= block.rows:
            return block
        self._held = Block({k: v[cut:] for k, v in block.columns.items()}, block.first_line + cut)
        return Block({k: v[:cut] for k, v in block.columns.items()}, block.first_line)

    # --- blocks ---------------------------------------------------------------------------

    def _rows(self) -> Iterator[Block]:
        block: Block | None = self._first
        while block is not None:
            if not self._slow:
                # Nothing is held back: the block goes on before the next one is parsed (that
                # parse would otherwise delay the first estimate).
                yield block
                block = self._next_raw()
                continue
            nxt = self._next_raw()
            yield self._hold_back(block, final=nxt is None)
            block = nxt
        if self._held is not None:
            held, self._held = self._held, None
            yield held

    def _negative_time(self, block: Block, i: int) -> None:
        assert self.time_column is not None
        raw = float(block.columns[self.time_column][i])
        shift = -raw * _TIME_SCALES[self.time_column]
        raise SampleTimeError(
            f"{self.path}:{block.first_line + i}: {self.time_column} is {raw:g}, before 0 (a "
            "trigger-aligned export?): the estimates' times start at 0: give --start 0 to "
            f"estimate from the trigger on, or shift the times by +{shift:g} s"
        )

    def _check_filled(self) -> None:
        """Refuse an input column that was empty in every row read."""
        if not (self._empty and self.stats.rows):
            return
        name = self._empty[0]
        window = " of --start/--end" if self.options.start_s or self.options.end_s else ""
        fix = (
            "fill it, or leave the shear columns out (GRF without shear)"
            if name in (*_CELL_SHEAR, *_TOTAL_SHEAR)
            else "the estimators need it: fill it, or map the right column with --columns"
        )
        raise ShapeError(
            f"{self.path}: column {self._their(name)} is empty in every row{window}: {fix}"
        )

    def __iter__(self) -> Iterator[StreamBlock]:
        yield from self._iter_blocks()
        self._check_filled()

    def _iter_blocks(self) -> Iterator[StreamBlock]:
        start, end = self.options.start_s, self.options.end_s
        for block in self._rows():
            if block.rows == 0:
                continue
            cols = dict(block.columns)
            lines = np.arange(block.first_line, block.first_line + block.rows, dtype=np.int64)
            t = self._time_s(block)
            read_before = self._rows_read
            self._rows_read += block.rows
            if start is not None or end is not None:
                # Without a time column a row's time is its index in the file (rows read, not
                # rows kept) times the period.
                tt = t if t is not None else (read_before + np.arange(block.rows)) * self.dt_s
                keep = np.ones(block.rows, dtype=bool)
                if start is not None:
                    keep &= tt >= start
                if end is not None:
                    keep &= tt <= end
                if not keep.all():
                    cols = {k: v[keep] for k, v in cols.items()}
                    lines = lines[keep]
                    t = None if t is None else t[keep]
                    block = Block(cols, int(lines[0]) if lines.size else block.first_line)
                    if lines.size == 0:
                        if end is not None and tt[0] > end:
                            return
                        continue
                if self.stats.rows == 0 and self._k_last < 0:
                    self._t_first = float(t[0]) if t is not None else float(tt[keep][0])
                    self.t0_us = round(self._t_first * 1e6)
                    if self._t_first < 0:
                        self._negative_time(block, 0)
            if self._empty:
                self._empty = [n for n in self._empty if not np.isfinite(cols[n]).any()]
            self.stats.rows += block.rows
            if t is not None:
                self._interpolate(t, cols)
            k = self._place(block)
            yield self._to_samples(cols, k, lines)

    def _to_samples(
        self, cols: dict[str, NDArray[np.float64]], k: NDArray[np.int64], lines: NDArray[np.int64]
    ) -> StreamBlock:
        n = int(k[-1] - k[0] + 1)
        pos = k - k[0]
        raw = np.empty((len(pos), 6))  # every column is set below
        for j, (name, deg) in enumerate(self.angle_columns):
            raw[:, j] = np.radians(cols[name]) if deg else cols[name]
        if self.total_form:
            f = cols["normal_force_n"]
            s = cols["cop_m"]
            span = self.options.toe_m + self.options.heel_m
            toe_share = (s + self.options.heel_m) / span
            heel_share = (self.options.toe_m - s) / span
            raw[:, 2] = f * toe_share
            raw[:, 3] = f * heel_share
            if self.has_shear:
                raw[:, 4] = cols["shear_force_n"] * toe_share
                raw[:, 5] = cols["shear_force_n"] * heel_share
            else:
                raw[:, 4:] = 0.0
        else:
            raw[:, 2] = cols["toe_normal_n"]
            raw[:, 3] = cols["heel_normal_n"]
            if self.has_shear:
                raw[:, 4] = cols["toe_shear_n"]
                raw[:, 5] = cols["heel_shear_n"]
            else:
                raw[:, 4:] = 0.0
        ok = np.ones((len(pos), 3), dtype=bool)
        finite = np.isfinite(raw)
        for j, v in enumerate(VALID_OF_COLUMN):
            ok[:, v] &= finite[:, j]
        for j, name in enumerate(VALID_COLUMNS):
            if name in cols:
                flags = cols[name]
                good = (flags == 0.0) | (flags == 1.0)
                if not good.all():
                    i = int(np.argmax(~good))
                    raise ShapeError(
                        f"{self.path}:{lines[i]}: column {name!r} must hold 0 or 1, "
                        f"got {flags[i]!r}"
                    )
                ok[:, j] &= flags == 1.0
        extra = {}
        if n == len(pos):
            # No lost sample (the rows are the grid): the arrays as they are, without a scatter.
            np.copyto(raw, 0.0, where=~finite)
            samples, valid, lost, line = raw, ok, np.zeros(n, dtype=bool), lines
            for name in self.extra_columns:
                extra[name] = np.array(cols[name], dtype=np.float64)
        else:
            samples = np.zeros((n, 6))
            valid = np.zeros((n, 3), dtype=bool)
            present = np.zeros(n, dtype=bool)
            present[pos] = True
            lost = ~present
            line = np.full(n, -1, dtype=np.int64)
            line[pos] = lines
            samples[pos] = np.where(finite, raw, 0.0)
            valid[pos] = ok
            for name in self.extra_columns:
                e = np.full(n, np.nan)
                e[pos] = cols[name]
                extra[name] = e
        out = StreamBlock(
            samples=samples,
            valid=valid,
            lost=lost,
            index=np.arange(k[0], k[-1] + 1, dtype=np.int64),
            line=line,
            extra=extra,
        )
        self.stats.samples += n
        if self._checker is not None:
            self._checker.check(out)
        return out

    def describe(self) -> dict[str, Any]:
        """Return the facts for the summary: rate, rows, gaps, slower streams."""
        s = self.stats
        return {
            "rows": s.rows,
            "samples": s.samples,
            "rate_hz": 1.0 / self.dt_s,
            "lost_samples": s.lost,
            "gaps": s.gaps,
            "largest_gap_samples": s.largest_gap_samples,
            "resampled_columns_hz": dict(s.slow_columns),
        }


def open_stream(source: Source, options: StreamOptions | None = None) -> RecordingStream:
    """Open the pipeline over a source.

    Parameters
    ----------
    source : Source
        The opened file.
    options : StreamOptions, optional
        How to read it.

    Returns
    -------
    RecordingStream
        Iterate it for :class:`StreamBlock` s; ``dt_s``, ``t0_us`` and ``has_shear`` are known at
        once.
    """
    return RecordingStream(source, options or StreamOptions())
