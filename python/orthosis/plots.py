"""Figures in the manner of the paper's Figs. 7-10, and the Monte Carlo box plot.

matplotlib's object API (:class:`matplotlib.figure.Figure`, rendered by the Agg canvas) is used
without pyplot, so no GUI backend and no global figure state are involved. Each figure is written
as PNG and SVG.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from orthosis.metrics import METRIC_NAMES

if TYPE_CHECKING:
    from orthosis.sim.montecarlo import MonteCarloResult
    from orthosis.sim.runner import ScenarioResult

#: Line styles per signal, chosen to stay distinguishable in grey scale.
STYLES: dict[str, dict[str, object]] = {
    "reference": {"color": "black", "linewidth": 2.2, "label": "reference"},
    "ID": {"color": "tab:red", "linewidth": 1.0, "linestyle": "--", "label": "ID"},
    "GRF": {"color": "tab:blue", "linewidth": 1.2, "linestyle": "-.", "label": "GRF"},
    "OBS": {"color": "tab:green", "linewidth": 1.4, "linestyle": "-", "label": "OBS"},
}
_METRIC_LABELS = {
    "rmse_nm": "RMSE (N m)",
    "seated_mean_nm": "mean error seated (N m)",
    "standing_mean_nm": "mean error standing (N m)",
    "peak_error_nm": "peak |error| (N m)",
    "lag_ms": "lag (ms)",
    "noise_std_nm": "error std standing (N m)",
}


def _save(fig: Figure, stem: Path) -> list[Path]:
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        path = stem.with_suffix(f".{ext}")
        fig.savefig(path, dpi=150 if ext == "png" else None)
        paths.append(path)
    return paths


def scenario_figure(result: ScenarioResult, calibrated: ScenarioResult | None = None) -> Figure:
    """Plot the knee torques of one scenario over time, and their errors below.

    Parameters
    ----------
    result : ScenarioResult
        A scenario run.
    calibrated : ScenarioResult, optional
        The same scenario with the identified model (``simulate --calibrate``): drawn in a second
        column beside `result`, on the same axes.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels sharing the time axis (per column); seat-off (dashed) and the CoP step (dotted)
        marked.
    """
    if calibrated is None:
        fig = Figure(figsize=(8.0, 6.0), layout="constrained")
        top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[2.0, 1.0])
        _draw_scenario(result, top, bottom)
        title = f"{result.scenario.name}"
        if result.scenario.figure:
            title += f" (paper {result.scenario.figure})"
        top.set_title(title)
        return fig
    fig = Figure(figsize=(13.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey="row", height_ratios=[2.0, 1.0])
    _draw_scenario(result, axes[0, 0], axes[1, 0])
    _draw_scenario(calibrated, axes[0, 1], axes[1, 1])
    paper = f" (paper {result.scenario.figure})" if result.scenario.figure else ""
    axes[0, 0].set_title(f"{result.scenario.name}{paper}: the estimators' assumed model")
    axes[0, 1].set_title(f"{result.scenario.name}: identified model (calibrated)")
    axes[0, 1].set_ylabel("")
    axes[1, 1].set_ylabel("")
    return fig


def _draw_scenario(result: ScenarioResult, top: Any, bottom: Any) -> None:
    t = result.truth.time_s
    ref = result.truth.torque_nm[:, 1]
    top.plot(t, ref, **STYLES["reference"])
    for name in ("ID", "GRF", "OBS"):
        top.plot(t, result.knee_estimate(name), **STYLES[name])
        bottom.plot(t, result.knee_estimate(name) - ref, **STYLES[name])
    bottom.axhline(0.0, color="black", linewidth=0.6)
    marks = []
    seat_off = result.truth.seat_off_s
    if seat_off is not None:
        marks.append((seat_off, "--", "seat-off"))
    sensors = result.scenario.table["sensors"]
    if sensors["cop_offset_m"] != 0.0:
        label = f"CoP {1e3 * sensors['cop_offset_m']:+.0f} mm"
        marks.append((sensors["cop_offset_time_s"], ":", label))
    for ax in (top, bottom):
        for x, style, _ in marks:
            ax.axvline(x, color="grey", linestyle=style, linewidth=1.0)
        ax.grid(True, alpha=0.3)
    for i, (x, _, label) in enumerate(marks):
        top.annotate(
            label,
            (x, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, -12 - 12 * i),
            textcoords="offset points",
            fontsize=8,
            color="dimgrey",
        )
    top.set_ylabel("knee torque $M_K$ (N m)")
    bottom.set_ylabel("error (N m)")
    bottom.set_xlabel("time (s)")
    bottom.set_xlim(float(t[0]), float(t[-1]))
    top.legend(loc="upper right", fontsize=8)


def save_scenario_figure(
    result: ScenarioResult, out_dir: Path, calibrated: ScenarioResult | None = None
) -> list[Path]:
    """Write the scenario's figure as ``OUT_DIR/NAME.png`` and ``.svg``.

    Parameters
    ----------
    result : ScenarioResult
        A scenario run.
    out_dir : pathlib.Path
        Output directory (created if missing).
    calibrated : ScenarioResult, optional
        The calibrated run, drawn beside it.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    return _save(scenario_figure(result, calibrated), Path(out_dir) / result.scenario.name)


def monte_carlo_figure(result: MonteCarloResult) -> Figure:
    """Box plots of every metric over the Monte Carlo draws, one panel per metric.

    Parameters
    ----------
    result : MonteCarloResult
        The robustness study.

    Returns
    -------
    matplotlib.figure.Figure
        Six panels; boxes span p25-p75, whiskers p5-p95, the line is the median.
    """
    fig = Figure(figsize=(10.0 if result.calibrated is None else 13.0, 6.0), layout="constrained")
    axes = np.asarray(fig.subplots(2, 3)).ravel()
    names = list(result.values)
    for ax, metric in zip(axes, METRIC_NAMES, strict=True):
        data = [result.values[name][metric] for name in names]
        labels = list(names)
        if result.calibrated is not None:
            data += [result.calibrated[name][metric] for name in names]
            labels += [f"{name}\ncal." for name in names]
        ax.boxplot(data, tick_labels=labels, whis=(5, 95), showfliers=True)
        ax.set_title(_METRIC_LABELS[metric], fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    cal = "" if result.calibrated is None else "; cal.: each model as the prior of a calibration"
    fig.suptitle(
        f"Monte Carlo: {result.draws} estimator models, masses/inertias/lengths "
        f"U(0.8, 1.2) x Ref., scenario {result.scenario.name}, seed {result.seed}{cal}",
        fontsize=10,
    )
    return fig


def save_monte_carlo_figure(result: MonteCarloResult, out_dir: Path) -> list[Path]:
    """Write the box plot as ``OUT_DIR/monte-carlo-SCENARIO.png`` and ``.svg``.

    Parameters
    ----------
    result : MonteCarloResult
        The robustness study.
    out_dir : pathlib.Path
        Output directory (created if missing).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    return _save(monte_carlo_figure(result), Path(out_dir) / f"monte-carlo-{result.scenario.name}")


def save_recording_figure(curves: dict[str, np.ndarray], path: Path) -> Path:
    """Plot a recording's knee-torque estimates over time, lost samples shaded.

    Parameters
    ----------
    curves : dict of str to ndarray
        ``time_s``, ``id``, ``grf``, ``obs`` (decimated knee torques, N m), ``gap_start_s`` and
        ``gap_end_s`` (the lost spans), as :func:`orthosis.io.estimate.estimate_file` keeps them.
    path : pathlib.Path
        The image file (its suffix picks the format: .png, .svg, .pdf).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    fig = Figure(figsize=(9.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for key in ("ID", "GRF", "OBS"):
        ax.plot(curves["time_s"], curves[key.lower()], **STYLES[key])  # type: ignore[arg-type]
    for a, b in zip(curves["gap_start_s"], curves["gap_end_s"], strict=True):
        ax.axvspan(a, b, color="0.85", zorder=0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("knee torque M_K (N m)")
    ax.set_title("knee torque estimates (grey: lost samples)")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path
