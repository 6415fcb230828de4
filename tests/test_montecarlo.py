"""The Monte Carlo robustness study."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

import orthosis
from orthosis.cli import main
from orthosis.metrics import METRIC_NAMES
from orthosis.sim.montecarlo import PERTURBED, SPREAD, draw_bodies, run_monte_carlo
from orthosis.sim.runner import run_scenario
from orthosis.sim.scenarios import load_scenario


def test_draws_perturb_only_masses_inertias_lengths() -> None:
    base = orthosis.BodyParams.modified()  # its initial angles must be kept
    bodies, factors = draw_bodies(base, 50, seed=3)
    assert factors.shape == (50, len(PERTURBED))
    assert np.all((factors >= 1 - SPREAD) & (factors <= 1 + SPREAD))
    # Uniform over +-20 %: the sample spans most of the range.
    assert factors.min() < 0.82 and factors.max() > 1.18
    ref = orthosis.BodyParams.reference().to_dict()
    for body, row in zip(bodies, factors, strict=True):
        d = body.to_dict()
        for name, f in zip(PERTURBED, row, strict=True):
            assert d[name] == pytest.approx(ref[name] * f, rel=1e-15)
        for name in ("g", "d1", "d2", "phi1_0", "phi2_0"):
            assert d[name] == base.to_dict()[name]
    _, factors2 = draw_bodies(base, 50, seed=3)
    assert np.array_equal(factors, factors2)
    assert not np.array_equal(factors, draw_bodies(base, 50, seed=4)[1])


def test_small_monte_carlo_is_deterministic_and_consistent() -> None:
    sc = load_scenario("mismatch")
    calls: list[tuple[int, int]] = []
    a = run_monte_carlo(sc, 8, seed=1, progress=lambda d, n: calls.append((d, n)))
    b = run_monte_carlo(sc, 8, seed=1)
    assert calls == [(i, 8) for i in range(1, 9)]
    assert a.to_json() == b.to_json()
    for name in ("ID", "GRF", "OBS"):
        for metric in METRIC_NAMES:
            assert np.array_equal(a.values[name][metric], b.values[name][metric])
            p = a.summary()[name][metric]
            assert p["p5"] <= p["p50"] <= p["p95"]
    # Each draw is the ordinary scenario run with that body.
    bodies, _ = draw_bodies(sc.estimator_body(), 8, seed=1)
    from orthosis.sim.runner import estimate, score

    single = run_scenario(sc)
    est, _ = estimate(sc.estimator_config(bodies[3]), single.sensors)
    m = score(single.truth, est)
    assert a.values["OBS"]["rmse_nm"][3] == m["OBS"].rmse_nm
    # The paper's qualitative result holds over the draws: GRF reads a seated torque, OBS not.
    assert np.all(a.values["GRF"]["seated_mean_nm"] > 5.0)
    assert np.all(np.abs(a.values["OBS"]["seated_mean_nm"]) < 0.1)


@pytest.mark.wallclock
def test_cli_monte_carlo_200_draws_json_progress_and_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    t0 = time.perf_counter()
    argv = ["simulate", "--monte-carlo", "200", "--seed", "2", "--out", str(tmp_path), "--json"]
    argv.append("--progress")  # stderr is not a terminal here: the bar only when asked
    assert main(argv) == 0
    elapsed = time.perf_counter() - t0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    mc = doc["monte_carlo"]
    assert (mc["scenario"], mc["draws"], mc["seed"]) == ("mismatch", 200, 2)
    for name in ("ID", "GRF", "OBS"):
        for metric in METRIC_NAMES:
            assert set(mc["estimators"][name][metric]) == {"p5", "p50", "p95"}
    assert "200/200" in captured.err  # the progress bar
    assert json.loads((tmp_path / "monte-carlo.json").read_text()) == doc
    assert (tmp_path / "monte-carlo-mismatch.png").stat().st_size > 10_000
    assert (tmp_path / "monte-carlo-mismatch.svg").exists()
    # Issue 3: 200 draws within a few minutes on 2 cores (measured: about 3 s including the figure).
    assert elapsed < 180.0
