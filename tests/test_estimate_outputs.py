"""``orthosis estimate``: bounded memory, long gaps, ``--out`` up front, CAN logs and their losses.

1. the metrics against ``reference_knee_nm`` keep running sums and the windows' samples only
   (equal to the whole-record metrics), and the ``.sto`` writer streams its rows;
2. a gap longer than :data:`orthosis.io.estimate.MAX_GAP_S` is an error naming the line;
3. ``--out`` a directory, the input itself, under a file: refused before any work;
4. an empty, garbage, truncated BLF, a candump log of other frames: one line, exit 2;
5. a CAN log's summary says the samples that lost a reading and the frames rejected;
   ``--sample-rate-hz`` and ``--columns`` are refused on a CAN log.
"""

from __future__ import annotations

import io
import json
import shutil
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from orthosis.cli import main
from orthosis.io.estimate import MAX_GAP_S
from orthosis.io.opensim import write_sto
from orthosis.io.output import BlockWriter
from orthosis.metrics import METRIC_NAMES, RunningKneeMetrics, coverage_notes, knee_metrics
from orthosis.recording import write_csv

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``simulate --scenario noise --record``: its sensor file (with ``reference_knee_nm``)."""
    out = tmp_path_factory.mktemp("sim")
    argv = ["simulate", "--scenario", "noise", "--record", "--no-figures", "--out", str(out)]
    assert main(argv) == 0
    return out / "noise-sensors.csv"


@pytest.fixture(scope="module")
def bus_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Return the rig's logs: a clean run, and one with frames dropped and corrupted."""
    from hil.__main__ import main as hil_main

    out = tmp_path_factory.mktemp("hil")
    logs = {"ok": out / "ok.blf", "faults": out / "fz.blf"}
    assert hil_main(["run", "--log", str(logs["ok"])]) == 0
    faults = ["--fault", "drop:0.05", "--fault", "corrupt:0.01"]
    assert hil_main(["run", *faults, "--log", str(logs["faults"]), "--json"]) == 0
    return logs


def _rows(path: Path) -> dict[str, np.ndarray]:
    rows = np.genfromtxt(path, delimiter=",", names=True)
    return {k: np.asarray(rows[k]) for k in rows.dtype.names}


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert err.startswith("orthosis estimate: error: ") and err.count("\n") == 1, err
    return err


# --- 1. bounded memory ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("rate", "t0_s", "seconds", "lost"),
    [(1000.0, 0.0, 3.2, 0), (1024.0, 0.0, 3.5, 40), (300.0, 0.1, 2.0, 7), (1000.0, 1.0, 4.0, 0)],
)
@pytest.mark.parametrize("block", [1, 97, 4096, 10**6])
def test_running_metrics_equal_the_whole_record_metrics(
    rate: float, t0_s: float, seconds: float, lost: int, block: int
) -> None:
    """Block by block, the metrics and the notes are those of the whole arrays (to 1e-12)."""
    rng = np.random.default_rng(int(rate) + lost)
    k = np.arange(int(seconds * rate))
    t = np.rint(1e6 * t0_s + k * 1e6 / rate).astype(np.int64)
    ref = 50.0 * np.sin(2.0 * t * 1e-6) + 20.0 * (t > 1_500_000)
    ests = {
        "id": np.interp(t - 8000, t, ref) + rng.standard_normal(t.size),
        "grf": ref + 0.5 * rng.standard_normal(t.size),
        "obs": ref + 0.3 * rng.standard_normal(t.size) + 0.1,
    }
    if lost:  # lost samples keep their row, the reference NaN (as the stream gives them)
        ref[1000 : 1000 + lost] = np.nan
        ests["obs"][2000 : 2000 + lost] = np.nan
    running = RunningKneeMetrics(ests, 1.0 / rate)
    for a in range(0, t.size, block):
        part = slice(a, a + block)
        running.add(t[part], ref[part], {n: e[part] for n, e in ests.items()})
    got = running.result()
    nan = []
    for name, est in ests.items():
        want = knee_metrics(t, ref, est, dt_s=1.0 / rate, partial=True).to_dict()
        have = got[name].to_dict()
        for m in METRIC_NAMES:
            if np.isnan(want[m]):
                assert np.isnan(have[m]), (name, m)
            else:
                assert have[m] == pytest.approx(want[m], rel=1e-12, abs=1e-12), (name, m)
    nan = [m for m in METRIC_NAMES if all(np.isnan(getattr(x, m)) for x in got.values())]
    assert running.notes(nan) == coverage_notes(t, ref, nan)


# The peak resident memory of the estimate, beyond the imports (VmHWM, as test_estimate_speed's).
def _recording_with_reference(path: Path, rows: int) -> None:
    """``rows`` rows at 1 kHz of a seated leg that moves a little, with a reference column."""
    rng = np.random.default_rng(1)
    with path.open("wb") as fh:
        w = BlockWriter(fh)
        for start in range(0, rows, 100_000):
            k = np.arange(start, min(rows, start + 100_000))
            t = k * 1e-3
            w.write(
                {
                    "time_s": t,
                    "ankle_angle_rad": np.radians(100.0) + 0.05 * np.sin(2.0 * t),
                    "knee_flexion_rad": np.radians(90.0) + 0.2 * np.sin(0.7 * t),
                    "toe_normal_n": 25.0 + 5.0 * np.sin(1.3 * t) + rng.standard_normal(k.size),
                    "heel_normal_n": 80.0 + 5.0 * np.sin(0.9 * t) + rng.standard_normal(k.size),
                    "reference_knee_nm": 10.0 * np.sin(0.7 * t),
                }
            )


@pytest.mark.slow
def test_estimate_memory_with_a_reference_column_is_bounded(
    tmp_path: Path, estimate_memory_growth: Any
) -> None:
    """With reference_knee_nm, 3.6 M rows take about the memory of 1.2 M (the blocks in flight)."""
    growth = estimate_memory_growth(tmp_path, _recording_with_reference, (1_200_000, 3_600_000))
    # Keeping the reference and the estimates whole grew by 136 B a row (+330 MB here; measured
    # 748 MB against 299 MB with the running metrics).
    assert growth[3_600_000] < growth[1_200_000] + 100e6, growth


def test_sto_rows_are_streamed_not_buffered(tmp_path: Path) -> None:
    """The .sto writer's memory does not grow with the rows; the file is write_sto's."""
    rng = np.random.default_rng(3)
    block = {f"c{j}": rng.standard_normal(20_000) for j in range(8)}
    block["time_s"] = np.arange(20_000) * 1e-3
    path = tmp_path / "est.sto"
    tracemalloc.start()
    try:
        with path.open("wb") as fh:
            w = BlockWriter(fh, sto=True, name="run")
            for _ in range(40):  # 800,000 rows, 72 MB of columns
                w.write(block)
            tracemalloc.reset_peak()
            w.close()
            _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 10e6, f"{peak / 1e6:.0f} MB"
    buf = io.BytesIO()
    write_sto(buf, {k: np.tile(v, 40) for k, v in block.items()}, name="run")
    assert path.read_bytes() == buf.getvalue()
    assert list(tmp_path.iterdir()) == [path]  # the rows' temporary file is gone


# --- 2. a gap longer than MAX_GAP_S ---------------------------------------------------------------


def test_a_long_gap_is_an_error_naming_the_line(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = _rows(recording)
    cols["time_s"][1500:] += 3 * 3600.0  # three hours between rows 1500 and 1501
    path = tmp_path / "gap.csv"
    write_csv(path, cols)
    out = tmp_path / "o.csv"
    assert main(["estimate", str(path), "--out", str(out)]) == 2
    err = _one_line_error(capsys)
    assert f"{path}:1502: time_s jumps by 10800 s after the previous row" in err
    assert f"longer than the {MAX_GAP_S:g} s" in err and "--end 1.499, --start 10801.5" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gap.csv"]
    # The windows it suggests estimate each part.
    assert main(["estimate", str(path), "--end", "1.499"]) == 0
    assert "1500 rows" in capsys.readouterr().out
    assert main(["estimate", str(path), "--start", "10801.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"] == 1501
    assert f"longer than {MAX_GAP_S:g} s" in README.read_text()


def test_a_gap_within_the_limit_is_lost_samples(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = _rows(recording)
    cols["time_s"][1500:] += MAX_GAP_S - 1.0
    path = tmp_path / "gap.csv"
    write_csv(path, cols)
    assert main(["estimate", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["lost_samples"] == round((MAX_GAP_S - 1.0) * 1000) and doc["gaps"] == 1


# --- 3. --out checked up front --------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["directory", "input", "under a file"])
def test_a_bad_out_is_refused_before_any_work(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    rec = tmp_path / "r.csv"
    shutil.copy(recording, rec)
    before = rec.read_bytes()
    out = {"directory": tmp_path / "d", "input": rec, "under a file": rec / "est.csv"}[kind]
    if kind == "directory":
        out.mkdir()
    assert main(["estimate", str(rec), "--out", str(out)]) == 2
    err = _one_line_error(capsys)
    assert f"--out {out}: " in err
    assert {"directory": "is a directory", "input": "is the input file"}.get(
        kind, "is not a directory"
    ) in err
    assert rec.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["r.csv", "d"] if kind == "directory" else ["r.csv"]
    )


def test_the_input_itself_through_another_path_is_refused(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "r.csv"
    shutil.copy(recording, rec)
    (tmp_path / "link.csv").symlink_to(rec)
    assert main(["estimate", str(rec), "--out", str(tmp_path / "link.csv")]) == 2
    assert "is the input file" in _one_line_error(capsys)


def test_a_failed_rename_leaves_no_partial_file(
    recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """Should the rename fail after all the work: one line, and the partial file removed."""
    import os

    def refuse(src: object, dst: object) -> None:
        raise IsADirectoryError(21, "Is a directory")

    monkeypatch.setattr(os, "replace", refuse)
    out = tmp_path / "o.csv"
    assert main(["estimate", str(recording), "--out", str(out)]) == 2
    assert f"--out {out}: cannot write it: Is a directory" in _one_line_error(capsys)
    assert list(tmp_path.iterdir()) == []


# --- 4. CAN logs that cannot be read or hold none of our frames ----------------------------------


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("empty.blf", b"", "not a readable CAN log: the file is empty"),
        ("bad.blf", b"garbage\n", "not a readable CAN log: "),
        ("truncated.blf", None, "not a readable CAN log: truncated (3000 of the "),
        ("empty.asc", b"", "the log holds no sample of the orthosis's sensors"),
        (
            "other.log",
            b"(0.000000) vcan0 7FF#0102\n(0.001000) vcan0 123#0102\n(0.002000) vcan0 7FF#03\n",
            "the log holds no sample of the orthosis's sensors",
        ),
    ],
)
def test_a_can_log_without_our_samples_is_one_line(
    bus_logs: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    content: bytes | None,
    message: str,
) -> None:
    path = tmp_path / name
    path.write_bytes(bus_logs["ok"].read_bytes()[:3000] if content is None else content)
    out = tmp_path / "o.csv"
    assert main(["estimate", str(path), "--out", str(out)]) == 2
    assert f"error: {path}: {message}" in _one_line_error(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


# --- 5. a CAN log's summary -----------------------------------------------------------------------


def test_a_can_log_summary_says_what_was_lost_and_rejected(
    bus_logs: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    rig = json.loads(Path(f"{bus_logs['faults']}.json").read_text())["summary"]
    assert main(["estimate", str(bus_logs["faults"]), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    lost, crc = doc["samples_reading_lost"], doc["frames_rejected"]["CRC"]
    assert lost > 0 and crc > 0 and doc["frames_rejected"] == {"CRC": crc}
    assert main(["estimate", str(bus_logs["faults"])]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert f"{lost} samples lost a reading, {crc} frames rejected (CRC {crc})" in first
    assert "no lost samples" not in first
    # The rig's own counts: the samples stepped with a reading lost, the frames rejected.
    assert (lost, crc) == (rig["samples"]["lost"], rig["frames"]["rejected"])


@pytest.mark.parametrize("option", [["--sample-rate-hz", "500"], ["--columns", "a=b"]])
def test_file_options_are_refused_on_a_can_log(
    bus_logs: dict[str, Path], capsys: pytest.CaptureFixture[str], option: list[str]
) -> None:
    assert main(["estimate", str(bus_logs["ok"]), *option]) == 2
    err = _one_line_error(capsys)
    assert f"{option[0]} does not apply to a CAN log" in err
