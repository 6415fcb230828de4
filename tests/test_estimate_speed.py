"""``orthosis estimate`` on long recordings: the exact CSV format, chunked reads, speed, memory."""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest

from orthosis._core import format_csv, write_csv
from orthosis.cli import main
from orthosis.io import sources
from orthosis.io.output import BlockWriter, format_block
from orthosis.recording import sensor_columns


def _recording(path: Path, rows: int, seed: int = 0) -> None:
    """Write ``rows`` rows at 1 kHz of a seated leg that moves a little (plausible everywhere)."""
    rng = np.random.default_rng(seed)
    with path.open("wb") as fh:
        w = BlockWriter(fh)
        for start in range(0, rows, 100_000):
            k = np.arange(start, min(rows, start + 100_000))
            t = k * 1e-3
            s = np.empty((k.size, 6))
            s[:, 0] = (
                np.radians(100.0) + 0.05 * np.sin(2.0 * t) + 1e-4 * rng.standard_normal(k.size)
            )
            s[:, 1] = np.radians(90.0) + 0.2 * np.sin(0.7 * t) + 1e-4 * rng.standard_normal(k.size)
            s[:, 2] = 25.0 + 5.0 * np.sin(1.3 * t) + rng.standard_normal(k.size)
            s[:, 3] = 80.0 + 5.0 * np.sin(0.9 * t) + rng.standard_normal(k.size)
            s[:, 4:] = 0.5 * rng.standard_normal((k.size, 2))
            w.write(sensor_columns(k * 1000, s, np.ones((k.size, 3), dtype=bool)))


def _polars_csv(cols: dict[str, np.ndarray], header: bool) -> bytes:
    buf = io.BytesIO()
    pl.DataFrame(
        {k: (v.astype(np.int8) if v.dtype == np.bool_ else v) for k, v in cols.items()}
    ).write_csv(buf, include_header=header)
    return buf.getvalue()


def test_format_csv_writes_what_polars_writes(tmp_path: Path) -> None:
    """The core's float format is polars' to the byte: random bit patterns, every magnitude."""
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**64, 200_000, dtype=np.uint64).view(np.float64)
    scaled = rng.standard_normal(200_000) * 10.0 ** rng.integers(-30, 30, 200_000)
    edges = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1e-5, 1e-6, 1e15, 1e16, 0.1])
    for v in (bits, scaled, edges, np.round(scaled, 3)):
        cols = {"a": v, "b": v[::-1], "flag": v > 0, "small": (v > 0).astype(np.int8)}
        assert format_block(cols, header=True) == _polars_csv(cols, header=True)
        assert format_csv(list(cols.values())) == _polars_csv(cols, header=False)
        path = tmp_path / "w.csv"
        with path.open("wb") as fh:
            write_csv(fh.fileno(), list(cols.values()))
        assert path.read_bytes() == _polars_csv(cols, header=False)
    strided = np.arange(12.0).reshape(6, 2)
    assert format_csv([strided[:, 1]]) == b"1.0\n3.0\n5.0\n7.0\n9.0\n11.0\n"


def test_chunks_cut_at_lines(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Small chunks (a row across every boundary), a blank line, no line end: the same blocks."""
    path = tmp_path / "rec.csv"
    _recording(path, 5_000)
    text = path.read_bytes()
    lines = text.split(b"\n")
    lines.insert(3000, b"")
    path.write_bytes(b"\n".join(lines).rstrip(b"\n"))

    def read(chunk: int) -> dict[str, np.ndarray]:
        monkeypatch.setattr(sources, "CHUNK_BYTES", chunk)
        blocks = list(sources.csv_source(path, block_rows=1_024).blocks)
        assert [len(b.columns["time_s"]) for b in blocks[:-1]] == [1_024] * (len(blocks) - 1)
        return {k: np.concatenate([b.columns[k] for b in blocks]) for k in blocks[0].columns}

    whole = read(1 << 24)
    assert len(whole["time_s"]) == 5_001  # the blank line is a row of empty cells, as in polars
    expected = pl.read_csv(path, schema_overrides={"time_s": pl.Float64})
    np.testing.assert_array_equal(whole["time_s"], expected["time_s"].to_numpy())
    for chunk in (997, 4_096, 65_536):
        small = read(chunk)
        for k, v in whole.items():
            np.testing.assert_array_equal(small[k], v)


@pytest.mark.wallclock
def test_estimate_speed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """At least 0.3e6 rows/s end to end on 200,000 rows (about 1e6 on an idle 2-core machine)."""
    path = tmp_path / "rec.csv"
    _recording(path, 200_000)
    out = tmp_path / "est.csv"
    assert main(["estimate", str(path), "--out", str(out)]) == 0  # warm: imports, page cache
    best = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        assert main(["estimate", str(path), "--out", str(out)]) == 0
        best = max(best, 200_000 / (time.perf_counter() - t0))
    capsys.readouterr()
    assert best >= 0.3e6, f"{best:,.0f} rows/s"


# The peak resident memory of this process image: VmHWM (ru_maxrss would also count the RSS that
# the forking parent, pytest, had).
@pytest.mark.slow
def test_estimate_memory_is_bounded(tmp_path: Path, estimate_memory_growth: Any) -> None:
    """The peak memory for 1.2 M rows is far below 6x that for 200,000 (each beyond the imports)."""
    growth = estimate_memory_growth(tmp_path, _recording, (200_000, 1_200_000))
    # Proportional growth would be 6x; the blocks in flight (a few, of 131,072 rows) bound it.
    assert growth[1_200_000] < 2.0 * growth[200_000] + 50e6, growth
