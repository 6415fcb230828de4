"""What a rig run is: :class:`RigConfig`, and the node core's configuration it implies."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hil.drive import DriveParams
from hil.faults import FaultSpec
from orthosis import _core
from orthosis.errors import ConfigError
from orthosis.node import DEFAULT_CLOSE_GUARD_US
from orthosis.sim.limits import check_duration
from orthosis.sim.scenarios import Scenario, load_scenario

__all__ = ["ESTIMATORS", "RigConfig", "node_config"]

#: The estimators, with the node history's column of each.
ESTIMATORS: dict[str, str] = {"ID": "id_nm", "GRF": "grf_nm", "OBS": "obs_nm"}


@dataclass(frozen=True)
class RigConfig:
    """One rig run.

    Attributes
    ----------
    scenario : str
        Scenario name or TOML path (:func:`orthosis.sim.scenarios.load_scenario`).
    overrides : tuple of (str, object)
        ``--set`` overrides of the scenario (dotted keys).
    seed : int, optional
        Overrides the scenario's seed (sensor noise; the faults' decisions use it too).
    duration_s : float, optional
        Overrides the scenario's duration, s; at most
        :data:`orthosis.sim.limits.MAX_DURATION_S` (the simulator's cap: one home).
    paced : bool
        Wall clock at 1 kHz instead of lockstep.
    closed_loop : bool
        The motor torque reaches the knee (otherwise the drive runs on the bench).
    assist_ratio : float
        ``a = motor / wearer``; the command is ``a / (1 + a) * T^``.
    source : str
        Estimate the command follows: ``"ID"``, ``"GRF"`` or ``"OBS"``.
    neural_delay_s : float
        The wearer's neural delay in the closed loop, s.
    faults : tuple of FaultSpec
        Faults (:mod:`hil.faults`): injected on the node's receiving side, ``overrun`` in the
        lockstep clock's simulated core-call cost.
    log_path : pathlib.Path, optional
        CAN log of the node's frames (``.blf``, ``.asc``, ``.log``) with its sidecar JSON.
    close_guard_us : int
        The node closes an incomplete cycle this long before its deadline, us.
    drive : DriveParams
        The drive's lag, watchdog and saturation.
    call_cost_us : float
        Lockstep only: the simulated duration of each core call given to the overrun check, us.
    node_options : tuple of (str, object)
        Further keyword arguments of :class:`orthosis.NodeConfig` (limits, thresholds).
    realtime : bool
        Paced only: run the plant's and the node's threads under SCHED_FIFO where permitted
        (:func:`orthosis.node.set_realtime_priority`); :attr:`RunResult.realtime` says whether
        they got it.
    subject : pathlib.Path, optional
        A subject file (``orthosis calibrate``) whose model the estimators use instead of the
        scenario's; checked as ``orthosis node --subject`` checks it.
    """

    scenario: str = "cop-step"
    overrides: tuple[tuple[str, Any], ...] = ()
    seed: int | None = None
    duration_s: float | None = None
    paced: bool = False
    closed_loop: bool = False
    assist_ratio: float = 0.5
    source: str = "OBS"
    neural_delay_s: float = 0.0
    faults: tuple[FaultSpec, ...] = ()
    log_path: Path | None = None
    close_guard_us: int = DEFAULT_CLOSE_GUARD_US
    drive: DriveParams = field(default_factory=DriveParams)
    call_cost_us: float = 0.0
    node_options: tuple[tuple[str, Any], ...] = ()
    realtime: bool = True
    subject: Path | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.assist_ratio) and self.assist_ratio >= 0.0):
            raise ConfigError(f"--assist must be a finite ratio >= 0, got {self.assist_ratio}")
        if self.source not in ESTIMATORS:
            raise ConfigError(f"--source must be one of {', '.join(ESTIMATORS)}, got {self.source}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0.0
        ):
            raise ConfigError(f"--duration must be > 0 s, got {self.duration_s}")
        if self.duration_s is not None:
            check_duration(self.duration_s, "--duration")
        if self.paced and self.call_cost_us != 0.0:
            raise ConfigError("call_cost_us is simulated time: lockstep only")
        if self.paced and any(f.kind == "overrun" for f in self.faults):
            raise ConfigError("--fault overrun sets the simulated call cost: lockstep only")

    def load_scenario(self) -> Scenario:
        """Resolve the scenario with the overrides, duration and seed.

        Raises
        ------
        ConfigError
            Its duration (``--set controller.duration_s``) is above the cap.
        """
        overrides = dict(self.overrides)
        if self.duration_s is not None:
            overrides["controller.duration_s"] = float(self.duration_s)
        scenario = load_scenario(self.scenario, overrides, seed=self.seed)
        check_duration(
            float(scenario.table["controller"]["duration_s"]),
            f"scenario {scenario.name}: controller.duration_s",
        )
        return scenario

    def estimator_config(self, scenario: Scenario) -> Any:
        """Build the estimators' configuration: the scenario's, or the checked subject file's."""
        if self.subject is None:
            return scenario.estimator_config()
        from orthosis.calibration.subject import check_subject, subject_config

        return subject_config(check_subject(self.subject), scenario.estimator_config())

    def node_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`orthosis.NodeConfig` besides the estimator."""
        return {"assist_ratio": self.assist_ratio, "source": self.source, **dict(self.node_options)}

    def to_dict(self) -> dict[str, Any]:
        """Return the configuration for the sidecar (JSON values)."""
        d = dataclasses.asdict(self)
        d["faults"] = [f.to_dict() for f in self.faults]
        d["log_path"] = None if self.log_path is None else str(self.log_path)
        d["overrides"] = [list(kv) for kv in self.overrides]
        d["node_options"] = [list(kv) for kv in self.node_options]
        d["subject"] = None if self.subject is None else str(self.subject)
        return d


def node_config(scenario: Scenario, kwargs: dict[str, Any], estimator: Any = None) -> Any:
    """Build the node core's configuration: the scenario's estimators and the node settings.

    Parameters
    ----------
    scenario : Scenario
        Gives the estimators' model (:meth:`Scenario.estimator_config`).
    kwargs : dict
        Keyword arguments of :class:`orthosis.NodeConfig` (assist ratio, source, limits, ...).
    estimator : orthosis.EstimatorConfig, optional
        The estimators' configuration instead of the scenario's (a subject file's).

    Returns
    -------
    orthosis.NodeConfig
    """
    if estimator is None:
        estimator = scenario.estimator_config()
    return _core.NodeConfig(estimator=estimator, **kwargs)
