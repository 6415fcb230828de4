"""Subject files from a calibration.

Written with their provenance, read back by the API and the commands, and refused by the node
(``orthosis node --subject``, ``python -m hil run --subject``) with one line saying why:
non-physical values, inconsistent values, an unexcited direction, no provenance.
"""

from __future__ import annotations

import copy
import json
import math
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from orthosis import EstimatorConfig
from orthosis.calibration import (
    SubjectError,
    check_subject,
    identifiability,
    subject_config,
    subject_table,
    write_subject,
)
from orthosis.calibration.simulated import calibrate
from orthosis.cli import main
from orthosis.sim.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
Tables = dict[str, dict[str, Any]]


def _tables(calibration: str) -> Tables:
    _, ident = calibrate(load_scenario("mismatch"), calibration)
    source = {"file": f"{calibration}.csv", "sha256": "ab" * 32, "samples": 4001}
    return subject_table(ident, identifiability(ident), [source], date="2025-05-01T10:00:00+00:00")


@pytest.fixture(scope="module")
def good() -> Tables:
    return _tables("calibration")


@pytest.fixture(scope="module")
def gentle() -> Tables:
    return _tables("calibration-gentle")


def _node(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    status = main(
        ["node", "--interface", "virtual", "--channel", f"subj-{path.stem}", "--subject",
         str(path), "--no-sync", "--cycles", "3"]
    )
    return status, capsys.readouterr().err


def test_written_subject_file_round_trips_and_carries_its_provenance(
    good: Tables, tmp_path: Path
) -> None:
    path = write_subject(tmp_path / "s.toml", good)
    with path.open("rb") as fh:
        table = tomllib.load(fh)
    assert set(table) == {"body", "foot", "estimator", "calibration"}
    cal = table["calibration"]
    assert cal["sources"][0]["sha256"] == "ab" * 32 and cal["date"] and cal["orthosis_version"]
    assert cal["unexcited"] == [] and cal["condition_number"] < 100
    spec = check_subject(path)
    cfg = subject_config(spec, EstimatorConfig(), has_shear=False)
    assert cfg.seat == "fitted" and cfg.model_shear and not cfg.grf_shear
    assert np.array_equal(cfg.seat_law, good["estimator"]["seat_law"])
    assert math.isclose(cfg.body.m3, good["body"]["m3"])


def _edit(tables: Tables, fn: Callable[[Tables], None]) -> Tables:
    t = copy.deepcopy(tables)
    fn(t)
    return t


def _set(section: str, key: str, value: Any) -> Callable[[Tables], None]:
    def fn(t: Tables) -> None:
        t[section][key] = value

    return fn


def _drop(section: str, key: str | None = None) -> Callable[[Tables], None]:
    def fn(t: Tables) -> None:
        if key is None:
            del t[section]
        else:
            del t[section][key]

    return fn


def _consistent(**values: float) -> Callable[[Tables], None]:
    """Change body values and the recorded base parameters with them (so only they are bad)."""

    def fn(t: Tables) -> None:
        from orthosis.calibration import IDENTIFIED_BASE
        from orthosis.calibration.identify import base_from_values

        t["body"].update(values)
        base = base_from_values(t["body"], t["body"]["g"])
        t["calibration"]["base_parameters"] = {n: base[n] for n in IDENTIFIED_BASE}

    return fn


def _seat_times(factor: float) -> Callable[[Tables], None]:
    def fn(t: Tables) -> None:
        law = list(t["estimator"]["seat_law"])
        t["estimator"]["seat_law"] = [law[0] * factor, law[1], law[2]]

    return fn


BAD: dict[str, tuple[Callable[[Tables], None], str]] = {
    "no calibration table": (_drop("calibration"), "no provenance"),
    "no sources": (_set("calibration", "sources", []), "no provenance"),
    "no hash": (_set("calibration", "sources", [{"file": "x.csv"}]), "no provenance"),
    "no date": (_drop("calibration", "date"), "no provenance"),
    "bad date": (_set("calibration", "date", "yesterday"), "no provenance"),
    "no version": (_drop("calibration", "orthosis_version"), "no provenance"),
    "negative mass": (_consistent(m2=-3.0), "non-physical"),
    "heavy shank": (_consistent(m1=20.0), "outside the human range"),
    "long shank": (_consistent(l1=0.9), "outside the human range"),
    "tiny inertia": (_consistent(j1=0.001), "outside the human range"),
    "seated pose": (_set("body", "phi2_0_deg", 60.0), "outside the human range"),
    "edited after calibration": (_set("body", "m3", 40.0), "inconsistent"),
    "shank heavier than thigh": (_consistent(m1=11.0, j1=1.0), "inconsistent"),
    "seat does not carry the body": (_seat_times(2.0), "inconsistent"),
    "seat not active seated": (
        lambda t: t["estimator"].__setitem__(
            "seat_law", [*t["estimator"]["seat_law"][:2], 0.3]
        ),
        "outside the human range",
    ),
    "bias check failed": (
        _set(
            "calibration",
            "bias_check",
            {"recordings": ["a", "b"], "consistent": False, "flagged": ["a22 differs by +21 %"]},
        ),
        "bias check",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_node_refuses_a_bad_subject_file_with_one_line(
    case: str, good: Tables, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    edit, reason = BAD[case]
    path = write_subject(tmp_path / "bad.toml", _edit(good, edit))
    with pytest.raises(SubjectError, match=reason):
        check_subject(path)
    status, err = _node(path, capsys)
    assert status == 2
    assert err.count("\n") == 1 and reason in err and err.startswith("orthosis node: error:")


def test_node_refuses_an_unexcited_direction_unless_the_prior_is_accepted(
    gentle: Tables, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert gentle["calibration"]["unexcited"]
    path = write_subject(tmp_path / "gentle.toml", gentle)
    status, err = _node(path, capsys)
    assert status == 2 and "unexcited direction" in err and err.count("\n") == 1
    accepted = _edit(gentle, _set("calibration", "prior_accepted", True))
    path = write_subject(tmp_path / "accepted.toml", accepted)
    status, err = _node(path, capsys)
    assert status == 0, err


def test_node_runs_with_a_good_subject_file(
    good: Tables, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_subject(tmp_path / "good.toml", good)
    status, err = _node(path, capsys)
    assert status == 0, err


def test_calibrate_accept_prior_and_the_bias_check_of_two_recordings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "rec"
    offset = ["--set", "sensors.cop_offset_m=0.015", "--set", "sensors.cop_offset_time_s=0.0"]
    for name, extra in (("calibration-gentle", []), ("calibration", offset)):
        args = ["simulate", "--scenario", name, "--record", "--no-figures", "--out", str(rec)]
        assert main([*args, *extra]) == 0
    capsys.readouterr()
    out = tmp_path / "g.toml"
    assert main(["calibrate", str(rec / "calibration-gentle-sensors.csv"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "warning: unexcited direction" in text and "node refuses" in text
    with pytest.raises(SubjectError, match="unexcited"):
        check_subject(out)
    cmd = ["calibrate", str(rec / "calibration-gentle-sensors.csv"), "--accept-prior"]
    assert main([*cmd, "--out", str(out)]) == 0
    assert check_subject(out).calibration["prior_accepted"] is True  # type: ignore[index]
    capsys.readouterr()
    # two recordings: the bias check runs; the offset estimated, both agree
    both = [str(rec / "calibration-sensors.csv"), str(rec / "calibration-gentle-sensors.csv")]
    assert main(["calibrate", *both, "--out", str(tmp_path / "b.toml"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["bias_checks"]) == 1 and doc["bias_checks"][0]["consistent"]
    assert abs(doc["identification"]["cop_offsets_m"][0] - 0.015) < 0.001


@pytest.mark.hil
def test_hil_run_with_a_subject_file(good: Tables, gentle: Tables, tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT)) if str(ROOT) not in sys.path else None
    from hil.runner import RigConfig, run

    path = write_subject(tmp_path / "good.toml", good)
    result = run(RigConfig(scenario="mismatch", subject=path))
    doc = result.to_json()
    assert doc["estimators"]["OBS"]["peak_error_nm"] <= 12.0
    assert doc["estimators"]["OBS"]["peak_error_nm"] < 0.5 * 48.7
    with pytest.raises(SubjectError, match="unexcited"):
        run(RigConfig(scenario="mismatch", subject=write_subject(tmp_path / "g.toml", gentle)))
