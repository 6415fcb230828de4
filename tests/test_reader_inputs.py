"""The readers' audit: what ``orthosis estimate`` did with real-world files, and what it does now.

1. a typo on our side of ``--columns`` is an error listing our names (the metrics vanished);
2. one of our input columns the chosen form does not use is an error naming its form (dropped);
3. random empty cells are invalid samples, only a regular sparse column is a slower stream;
4. an input column empty in every row is an error (it estimated zeros);
5. semicolon/tab separators, decimal commas and cp1252 headers are read (or a precise hint);
6. the unit, sign and negative-time hints say what is wrong;
7. the jitter tolerance is one number, the core's, in the CLI and in ``run(time_s=...)``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis import _core
from orthosis.cli import main
from orthosis.recording import write_csv

INPUTS = ("time_s", *orthosis.recording.SAMPLE_COLUMNS)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, noise_record: Path) -> dict:
    """``simulate --scenario noise --record``: its sensor file, columns and plain estimate."""
    out = tmp_path_factory.mktemp("sim")
    for name in ("noise-sensors.csv", "metrics.json"):
        shutil.copy(noise_record / name, out / name)
    path = out / "noise-sensors.csv"
    rows = np.genfromtxt(path, delimiter=",", names=True)
    cols = {n: np.asarray(rows[n], dtype=np.float64) for n in (*INPUTS, "reference_knee_nm")}
    base = out / "base.csv"
    plain = out / "plain.csv"
    write_csv(plain, cols)
    assert main(["estimate", str(plain), "--out", str(base)]) == 0
    return {"path": path, "cols": cols, "plain": plain, "est": base.read_bytes()}


def _estimate(
    path: Path, capsys: pytest.CaptureFixture[str], *extra: str
) -> tuple[int, str, dict | None, Path]:
    out = path.with_name(path.stem + "-est.csv")
    try:
        status = main(["estimate", str(path), "--out", str(out), "--json", *extra])
    except SystemExit as exc:
        status = int(exc.code or 0)
    cap = capsys.readouterr()
    doc = json.loads(cap.out) if status == 0 else None
    return status, cap.err, doc, out


def _refused(
    path: Path, capsys: pytest.CaptureFixture[str], *extra: str, parts: tuple[str, ...]
) -> str:
    status, err, _, out = _estimate(path, capsys, *extra)
    assert status == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    for p in parts:
        assert p in err, err
    assert not out.exists(), "nothing is written for a rejected input"
    return err


# --- 1. our side of --columns -------------------------------------------------------------------


def test_a_typo_on_our_side_of_columns_is_an_error_listing_our_names(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _refused(
        recorded["plain"],
        capsys,
        "--columns",
        "reference_knee=reference_knee_nm",
        parts=("'reference_knee'", "reference_knee_nm", "knee_flexion_deg", "normal_force_n"),
    )
    assert "did you mean 'reference_knee_nm'" in err


def test_columns_onto_our_names_still_work(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = dict(recorded["cols"])
    cols["Ref"] = cols.pop("reference_knee_nm")
    cols["extra_theirs"] = cols["Ref"] * 0.0
    path = tmp_path / "own.csv"
    write_csv(path, cols)
    status, err, doc, out = _estimate(path, capsys, "--columns", "reference_knee_nm=Ref")
    assert status == 0, err
    assert doc is not None and doc["metrics"], "the reference column gives the metrics"
    assert out.read_bytes() == recorded["est"]


# --- 2. a column of ours that the chosen form does not use -------------------------------------


def _total_shear_beside_cells(c: dict) -> None:
    c["shear_force_n"] = c.pop("toe_shear_n") + c.pop("heel_shear_n")


def _both_insole_forms(c: dict) -> None:
    c["normal_force_n"] = c["toe_normal_n"] + c["heel_normal_n"]
    c["cop_m"] = np.zeros_like(c["toe_normal_n"])


def _cop_without_total(c: dict) -> None:
    c["cop_m"] = np.zeros_like(c["toe_normal_n"])


def _rad_and_deg(c: dict) -> None:
    c["ankle_angle_deg"] = np.degrees(c["ankle_angle_rad"])


def _two_times(c: dict) -> None:
    c["time_ms"] = c["time_s"] * 1e3


@pytest.mark.parametrize(
    ("change", "parts"),
    [
        (
            _total_shear_beside_cells,
            ("'shear_force_n'", "normal_force_n + cop_m", "toe_shear_n and heel_shear_n"),
        ),
        (
            _both_insole_forms,
            ("'normal_force_n'", "toe_normal_n + heel_normal_n", "one insole form"),
        ),
        (_cop_without_total, ("'cop_m'", "normal_force_n + cop_m")),
        (_rad_and_deg, ("'ankle_angle_deg'", "'ankle_angle_rad'", "one of them")),
        (_two_times, ("'time_ms'", "'time_s'", "one of them")),
    ],
    ids=[
        "shear-total-beside-cells",
        "both-insole-forms",
        "cop-without-total",
        "rad-and-deg",
        "two-times",
    ],
)
def test_an_input_column_the_form_does_not_use_is_an_error(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], change: object, parts: tuple
) -> None:
    cols = dict(recorded["cols"])
    change(cols)  # type: ignore[operator]
    path = tmp_path / "extra.csv"
    write_csv(path, cols)
    _refused(path, capsys, parts=parts)


def test_total_shear_with_the_cells_shear_is_an_error(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    c = dict(recorded["cols"])
    c["normal_force_n"] = c.pop("toe_normal_n") + c.pop("heel_normal_n")
    c["cop_m"] = np.full_like(c["normal_force_n"], 0.05)
    path = tmp_path / "total.csv"
    write_csv(path, c)
    _refused(path, capsys, parts=("'toe_shear_n'", "toe_normal_n + heel_normal_n", "shear_force_n"))


# --- 3. random empty cells are invalid samples ---------------------------------------------------


@pytest.mark.parametrize("empty", [0.45, 0.7])
def test_random_empty_cells_are_invalid_not_a_slower_stream(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], empty: float
) -> None:
    cols = dict(recorded["cols"])
    rng = np.random.default_rng(3)
    hole = rng.random(cols["toe_normal_n"].size) < empty
    cols["toe_normal_n"] = np.where(hole, np.nan, cols["toe_normal_n"])
    path = tmp_path / "holes.csv"
    write_csv(path, cols)
    status, err, doc, out = _estimate(path, capsys)
    assert status == 0, err
    assert doc is not None and doc["resampled_columns_hz"] == {}
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert not rows["grf_valid"][hole].any(), "an empty cell marks the insole invalid"
    assert doc["valid_fraction"]["GRF"] == pytest.approx(1 - hole.mean(), abs=0.01)


def test_a_regular_slower_stream_is_still_interpolated(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Angles at 300 Hz on 1 kHz rows: intervals of 3 or 4 rows, a steady stream.
    cols = dict(recorded["cols"])
    n = cols["time_s"].size
    on = np.zeros(n, dtype=bool)
    on[np.unique(np.rint(np.arange(0, n, 1000 / 300)).astype(int))] = True
    for name in ("ankle_angle_rad", "knee_flexion_rad"):
        cols[name] = np.where(on, cols[name], np.nan)
    path = tmp_path / "300hz.csv"
    write_csv(path, cols)
    status, err, doc, _ = _estimate(path, capsys)
    assert status == 0, err
    assert doc is not None
    assert doc["resampled_columns_hz"]["ankle_angle_rad"] == pytest.approx(300, rel=0.2)
    assert doc["valid_fraction"]["OBS"] > 0.95


# --- 4. a column empty in every row ---------------------------------------------------------------


@pytest.mark.parametrize("name", ["knee_flexion_rad", "heel_normal_n", "toe_shear_n"])
def test_an_input_column_empty_in_every_row_is_an_error(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    cols = dict(recorded["cols"])
    cols[name] = np.full(cols[name].size, np.nan)
    path = tmp_path / "empty.csv"
    write_csv(path, cols)
    _refused(path, capsys, parts=(f"'{name}'", "empty in every row"))


def test_an_empty_column_is_named_as_the_file_calls_it(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = dict(recorded["cols"])
    cols["Heel"] = np.full(cols["heel_normal_n"].size, np.nan)
    del cols["heel_normal_n"]
    path = tmp_path / "empty.csv"
    write_csv(path, cols)
    _refused(
        path, capsys, "--columns", "heel_normal_n=Heel", parts=("'Heel'", "empty in every row")
    )


# --- 5. other spreadsheet exports -----------------------------------------------------------------


def _text(cols: dict[str, np.ndarray], sep: str, decimal: str = ".") -> str:
    names = list(cols)
    lines = [sep.join(names)]
    for i in range(cols[names[0]].size):
        lines.append(sep.join(repr(float(cols[n][i])).replace(".", decimal) for n in names))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("sep", "decimal"),
    [(";", "."), (";", ","), ("\t", "."), ("\t", ",")],
    ids=["semicolon", "semicolon-decimal-comma", "tab", "tab-decimal-comma"],
)
def test_semicolon_and_tab_files_with_either_decimal_mark_are_read(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str], sep: str, decimal: str
) -> None:
    path = tmp_path / "europe.csv"
    path.write_text(_text(recorded["cols"], sep, decimal))
    status, err, _, out = _estimate(path, capsys)
    assert status == 0, err
    assert out.read_bytes() == recorded["est"], "the same estimates as the comma file"


def test_a_bad_cell_in_a_semicolon_file_is_located(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = _text({k: v[:50] for k, v in recorded["cols"].items()}, ";", ",").splitlines()
    text[7] = text[7].replace(";", ";x", 1)
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(text) + "\n")
    _refused(path, capsys, parts=(":8:", "column 'ankle_angle_rad'", "not a number"))
    text[7] = text[7] + ";1"
    path.write_text("\n".join(text) + "\n")
    _refused(path, capsys, parts=(":8:", "9 fields, the header has 8", "';'"))


def test_decimal_commas_in_a_comma_file_get_a_hint(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "comma.csv"
    path.write_text(_text({k: v[:50] for k, v in recorded["cols"].items()}, ",", ","))
    _refused(path, capsys, parts=(":2:", "decimal comma", "';'"))


def test_a_cp1252_header_is_read(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = dict(recorded["cols"])
    cols["Kniewinkel (°)"] = np.degrees(cols.pop("knee_flexion_rad"))
    path = tmp_path / "latin.csv"
    path.write_bytes(_text(cols, ";", ",").encode("cp1252"))
    status, err, _, out = _estimate(path, capsys, "--columns", "knee_flexion_deg=Kniewinkel (°)")
    assert status == 0, err
    # degrees and back: the same estimates to rounding
    a = np.genfromtxt(out, delimiter=",", names=True)
    b = np.genfromtxt(recorded["est"].splitlines(), delimiter=",", names=True)
    assert np.abs(a["obs_knee_nm"] - b["obs_knee_nm"]).max() < 1e-6


def test_a_binary_file_is_still_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "book.csv"
    path.write_bytes(b"PK\x03\x04\x14\x00\x00\x00\x08\x00" + bytes(range(256)))
    _refused(path, capsys, parts=("not a text (CSV) file",))


# --- 6. hints -------------------------------------------------------------------------------------


def test_microseconds_in_time_s_are_told_from_milliseconds(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = dict(recorded["cols"])
    cols["time_s"] = np.rint(cols["time_s"] * 1e6)
    path = tmp_path / "us.csv"
    write_csv(path, cols)
    _refused(path, capsys, parts=("microseconds", "time_us"))
    status, err, _, out = _estimate(path, capsys, "--columns", "time_us=time_s")
    assert status == 0, err
    assert out.read_bytes() == recorded["est"], "the hint's fix works"
    out.unlink()
    cols["time_s"] = cols["time_s"] * 1e-3
    write_csv(path, cols)
    _refused(path, capsys, parts=("milliseconds", "time_ms"))
    cols["time_ms"] = cols.pop("time_s") * 1e3
    write_csv(path, cols)
    _refused(path, capsys, parts=("microseconds", "time_us"))


def test_negated_forces_are_called_negative_not_kg(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = dict(recorded["cols"])
    for name in orthosis.recording.SAMPLE_COLUMNS[2:]:
        cols[name] = -cols[name]
    path = tmp_path / "plate.csv"
    write_csv(path, cols)
    err = _refused(path, capsys, parts=("negative", "negate"))
    assert "kg" not in err


def test_negative_times_name_the_line_and_start_0_estimates_from_the_trigger(
    recorded: dict, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cols = dict(recorded["cols"])
    cols["time_s"] = cols["time_s"] - 0.5
    path = tmp_path / "trigger.csv"
    write_csv(path, cols)
    _refused(path, capsys, parts=(":2:", "time_s is -0.5", "--start 0"))
    status, err, doc, out = _estimate(path, capsys, "--start", "0")
    assert status == 0, err
    assert doc is not None and doc["rows"] == 2501
    out.unlink()
    first = int(np.argmax(cols["time_s"] >= -0.1))
    _refused(path, capsys, "--start", "-0.1", parts=(f":{first + 2}:", "--start 0"))


# --- 7. one jitter tolerance ----------------------------------------------------------------------


def test_the_jitter_tolerance_is_the_cores_in_the_cli_and_the_api(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from orthosis.io import stream

    f = _core.INPUT_RANGES["jitter_fraction"]
    assert stream.JITTER_FRACTION == f
    samples = np.tile([np.radians(100), np.radians(95), 25.0, 80.0, 0.0, 0.0], (20, 1))
    t = np.arange(20) * 1e-3
    for excess, ok in ((f - 0.02, True), (f + 0.02, False)):
        tt = t.copy()
        tt[10:] += excess * 1e-3
        est = orthosis.Estimator(orthosis.EstimatorConfig(dt=1e-3))
        if ok:
            est.run(samples, time_s=tt)
        else:
            with pytest.raises(orthosis.SampleTimeError, match=f"{100 * f:.0f} %"):
                est.run(samples, time_s=tt)
        path = tmp_path / "j.csv"
        cols = {"time_s": tt}
        for j, name in enumerate(orthosis.recording.SAMPLE_COLUMNS[:4]):
            cols[name] = samples[:, j]
        write_csv(path, cols)
        status, err, _, _ = _estimate(path, capsys)
        assert (status == 0) == ok, err
