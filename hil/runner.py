"""Run the soft-HIL rig once and analyse the run: :func:`run`.

:func:`run` builds the rig (:class:`hil.rig.Rig`: plant node and drive, the estimator node behind
the fault injector, the recorder, the lockstep or paced clock), runs the scenario, and returns a
:class:`~hil.result.RunResult` with the accuracy over the wire against the offline estimates (the
same readings through :meth:`orthosis.Estimator.run`), the timing, the bus load, the frame counts
and the assist figures; :meth:`RunResult.to_json` is the ``--json`` document of issue 4 item 7.
With a log path it writes the frame log and its sidecar (:mod:`hil.recorder`).

The configuration (:class:`RigConfig`, :func:`node_config`) is in :mod:`hil.config`, the result
(:class:`RunResult`, :func:`hf_ratio`) in :mod:`hil.result`; both are importable from here.
"""

from __future__ import annotations

import time
from datetime import UTC, datetime
from typing import Any, cast

import numpy as np

from hil.config import ESTIMATORS, RigConfig, node_config
from hil.recorder import run_metadata, write_sidecar
from hil.result import HF_CUTOFF_HZ as HF_CUTOFF_HZ
from hil.result import HF_LIMIT as HF_LIMIT
from hil.result import RunResult, hf_ratio
from hil.result import _finite as _finite
from hil.rig import Rig, Stages
from orthosis import _core
from orthosis.sim.scenarios import Scenario

__all__ = ["ESTIMATORS", "RigConfig", "RunResult", "hf_ratio", "node_config", "run"]


def _unassisted_peak(scenario: Scenario, plant: Any, stages: Stages | None = None) -> float:
    if not plant.closed_loop:
        return float(np.max(np.abs(plant.record()["wearer_nm"])))
    from orthosis.sim.runner import simulate_truth

    progress = stages(f"{scenario.name}: plant without assist", "sample") if stages else None
    return simulate_truth(scenario, progress).reference_peak_nm


def _overrun_calls(rig: Rig) -> list[list[float]]:
    """Return the cycles an ``overrun`` fault made slow, with their call cost (for a replay)."""
    charged = getattr(rig.clock, "charged", {})
    return [[int(n), float(cost)] for n, cost in sorted(charged.items())]


def run(config: RigConfig, progress: Stages | None = None) -> RunResult:
    """Run the rig once.

    Parameters
    ----------
    config : RigConfig
        What to run.
    progress : hil.rig.Stages, optional
        ``progress(label, unit) -> callback or None`` for each long stage (the precomputed plant,
        the cycles, the closed loop's run without assist), e.g.
        :meth:`orthosis.cli.progress.Bars.stage`.

    Returns
    -------
    RunResult
        Histories, truth, offline estimates, counts; the log and its sidecar are written when
        ``config.log_path`` is set.
    """
    rig = Rig(config, stages=progress)
    scenario = rig.scenario
    wall0 = time.perf_counter()
    realtime = False
    try:
        if config.paced:
            realtime = rig.run_paced()
        else:
            rig.run()
    finally:
        wall_s = time.perf_counter() - wall0
        rig.close()

    plant, node, plant_node = rig.plant, rig.node, rig.plant_node
    truth = plant.record()
    offline = _core.Estimator(rig.estimator_config).run(
        truth["samples"], truth["valid"], t0_us=0
    )
    history = node.history.arrays()
    # Every stepped sample, in order (tuples; see orthosis.node.NodeHistory.stepped).
    history["stepped"] = cast(Any, node.history.stepped)
    result = RunResult(
        config=config,
        scenario=scenario,
        history=history,
        truth=truth,
        drive_nm=np.asarray(plant_node.motor_nm, dtype=np.float64),
        offline=offline,
        plant_send_ns=rig.plant_send_ns,
        frames_sent=plant_node.sent,
        frames_received=node.frames_received,
        frames_rejected=node.frames_rejected,
        node_frames_sent=node.frames_sent,
        sent_lengths=plant_node.sent_lengths + [len(d) for _, d in node.history.sent],
        sent_frames=plant_node.sent_frames + node.history.sent,
        unassisted_peak_nm=_unassisted_peak(scenario, plant, progress),
        injected=rig.injected,
        log_path=config.log_path,
        wall_s=wall_s,
        node_errors=dict(node.errors),
        realtime=realtime,
        sample_counts=dict(rig.core.sample_counts()),
        verdict_counts=dict(rig.core.verdict_counts()),
        decoded=np.asarray(plant_node.decoded, dtype=np.float64).reshape(-1, 6),
        decoded_valid=np.asarray(truth["valid"], dtype=bool)[: len(plant_node.decoded)],
    )
    log = rig.log
    if config.log_path is not None and log is not None:
        late_cycles = [int(c) for c in history["cycle"][history["late"]]]
        write_sidecar(
            config.log_path,
            {
                "kind": "orthosis soft-HIL run",
                "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
                "scenario": {
                    "name": scenario.name,
                    "source": scenario.source,
                    "table": scenario.table,
                },
                "seed": scenario.seed,
                "parameters": {
                    "rig": config.to_dict(),
                    "node_config_kwargs": rig.node_kwargs,
                    "node_config": rig.core.config.to_dict(),
                },
                "clock": {
                    "kind": "paced" if config.paced else "lockstep",
                    "dt_us": rig.dt_us,
                    "call_cost_us": config.call_cost_us,
                    "close_guard_us": config.close_guard_us,
                    "epoch_s": getattr(rig.clock, "epoch_s", None),
                    "overrun_calls_us": _overrun_calls(rig),
                    "realtime": realtime,
                },
                "log": {
                    "file": config.log_path.name,
                    "format": config.log_path.suffix.lower().lstrip("."),
                    "received": log.received,
                    "sent": log.sent,
                    "frames": log.received + log.sent,
                },
                "cycles": result.cycles,
                "first_cycle": 0,
                "late_cycles": late_cycles,
                "summary": result.to_json(),
                **run_metadata(),
            },
        )
    return result


