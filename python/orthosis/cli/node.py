"""``orthosis node``: run the estimator node on a CAN bus (issue 4 item 3).

``orthosis node --interface I --channel C [--bitrate B] [--scenario NAME|PATH] [--set K=V]
[--assist A] [--source OBS] [--cycles N | --duration S] [--log FILE] [--json]``

The node opens ``can.Bus(interface=I, channel=C, ...)`` (``socketcan`` on a device, ``virtual``
inside one process, any python-can interface), runs its 1 kHz loop on the wall clock
(:class:`orthosis.node.WallClock`), its sample instants following the arrival of the input frames
(it waits for the first one; ``--no-sync`` starts the cycles at once), and stops after
``--cycles`` / ``--duration`` or on Ctrl-C. The estimators' model comes from a scenario file's
``estimator`` section (default: the paper's Table 1 "Ref." body, scenario ``noise``). At the end
it prints a summary (cycles, deadline misses, frames, core-call percentiles), as JSON with
``--json``.

The command is in :data:`orthosis.cli.COMMANDS` (this module is one entry of that explicit list).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
from pathlib import Path
from typing import Any

from orthosis.cli.app import Command, UsageError

log = logging.getLogger("orthosis.node")


def configure(p: argparse.ArgumentParser) -> None:
    """Add the ``node`` arguments to a parser.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    p.add_argument(
        "--interface",
        required=True,
        metavar="I",
        help="python-can interface: socketcan, virtual, pcan, kvaser, ...",
    )
    p.add_argument("--channel", required=True, metavar="C", help="channel, e.g. can0")
    p.add_argument(
        "--bitrate",
        type=int,
        default=None,
        metavar="BPS",
        help="bit rate for interfaces that set it (the contract is 1000000)",
    )
    p.add_argument(
        "--scenario",
        default="noise",
        metavar="NAME|PATH",
        help="scenario whose estimator section gives the estimators' model (default noise: "
        "Table 1 Ref.)",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario value (e.g. estimator.seat_calibration=true)",
    )
    p.add_argument(
        "--subject",
        type=Path,
        default=None,
        metavar="SUBJECT.toml",
        help="the estimators' model from a subject file written by `orthosis calibrate`; the "
        "node refuses one with non-physical values, an unexcited direction or no provenance",
    )
    p.add_argument(
        "--assist",
        type=float,
        default=0.5,
        metavar="A",
        help="assist ratio a = motor / wearer (default 0.5)",
    )
    p.add_argument(
        "--source",
        default="OBS",
        choices=("ID", "GRF", "OBS"),
        help="estimate the command follows (default OBS)",
    )
    p.add_argument(
        "--hard-limit",
        type=float,
        default=None,
        metavar="NM",
        help="hard torque limit, N m (default: the core's, 120)",
    )
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--cycles", type=int, default=None, metavar="N", help="stop after N cycles")
    stop.add_argument(
        "--duration", type=float, default=None, metavar="S", help="stop after S seconds"
    )
    p.add_argument(
        "--close-guard-us",
        type=int,
        default=None,
        metavar="US",
        help="an incomplete cycle closes this long before its deadline (default 300)",
    )
    p.add_argument(
        "--log",
        type=Path,
        default=None,
        metavar="FILE",
        help="log every frame received and sent (.blf, .asc or .log), written in the background",
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run the loop under SCHED_FIFO (Linux, needs the privilege): no multi-millisecond "
        "waits for a time slice on a busy machine",
    )
    p.add_argument(
        "--no-sync",
        dest="sync",
        action="store_false",
        help="run the cycles from the node's start instead of following the input frames' "
        "arrival (default: wait for the first frame, then follow the bus)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    """Run the node until its stop condition.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments (see :func:`configure`).

    Returns
    -------
    int
        Exit status (0).
    """
    import can

    from orthosis import _core
    from orthosis.node import DEFAULT_CLOSE_GUARD_US, EstimatorNode, FrameLog, WallClock
    from orthosis.sim.scenarios import load_scenario, parse_override

    if args.cycles is not None and args.cycles < 1:
        raise UsageError("--cycles needs N >= 1")
    if args.duration is not None and not args.duration > 0.0:
        raise UsageError("--duration needs S > 0")
    scenario = load_scenario(args.scenario, dict(parse_override(t) for t in args.overrides))
    kwargs: dict[str, Any] = {"assist_ratio": args.assist, "source": args.source}
    if args.hard_limit is not None:
        kwargs["hard_limit_nm"] = args.hard_limit
    estimator = scenario.estimator_config()
    if args.subject is not None:
        from orthosis.calibration.subject import check_subject, subject_config

        estimator = subject_config(check_subject(args.subject), estimator)
    config = _core.NodeConfig(estimator=estimator, **kwargs)
    cycles = args.cycles
    if args.duration is not None:
        cycles = max(1, round(args.duration / scenario.dt_s))
    bus_kwargs: dict[str, Any] = {"interface": args.interface, "channel": args.channel}
    if args.bitrate is not None:
        bus_kwargs["bitrate"] = args.bitrate
    try:
        bus = can.Bus(**bus_kwargs)
    except (can.CanError, ValueError, ImportError) as exc:
        raise UsageError(f"cannot open the bus {bus_kwargs}: {exc}") from exc
    frame_log = FrameLog(args.log) if args.log is not None else None
    stop = threading.Event()
    guard = DEFAULT_CLOSE_GUARD_US if args.close_guard_us is None else args.close_guard_us
    try:
        node = EstimatorNode(
            bus,
            _core.NodeCore(config),
            clock=WallClock(round(scenario.dt_s * 1e6)),
            listeners=[frame_log] if frame_log is not None else [],
            close_guard_us=guard,
            channel=str(args.channel),
            sync=args.sync,
            keep_history=False,
        )
        try:
            node.run(cycles=cycles, stop=stop, realtime=args.realtime)
        except KeyboardInterrupt:
            log.info("interrupted after %d cycles", node.cycles_run)
    finally:
        if frame_log is not None:
            frame_log.stop()
        bus.shutdown()
    summary = _summary(node)
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    else:
        c = summary["cycle_call_us"]
        sys.stdout.write(
            f"node: {summary['cycles']} cycles, {summary['deadline_misses']} deadline misses, "
            f"received {summary['frames']['received']} frames (rejected "
            f"{summary['frames']['rejected']}), sent {summary['frames']['sent']}; core call "
            f"p50 {c['p50']:.1f} us, p99.9 {c['p999']:.1f} us, max {c['max']:.1f} us\n"
        )
    return 0


def _summary(node: Any) -> dict[str, Any]:
    return {
        "cycles": node.cycles_run,
        "deadline_misses": node.deadline_misses,
        "max_consecutive_misses": node.max_consecutive_misses,
        "cycle_call_us": node.call_stats.summary(),
        "frames": {
            "received": node.frames_received,
            "rejected": node.frames_rejected,
            "sent": node.frames_sent,
        },
        "bus_errors": dict(node.errors),
        "realtime": node.realtime,
        "resyncs": node.resyncs,
        "states": dict(node.state_counts),
    }


COMMAND = Command(
    name="node",
    help="run the estimator node on a CAN bus (python-can interface and channel)",
    description="Run the knee-torque estimator node: receive the encoder, insole and drive "
    "frames every millisecond, send the knee-torque command and the status heartbeat.",
    configure=configure,
    run=run,
)


def register_node_command() -> Command:
    """Register ``orthosis node`` with the CLI (it is in the command list already; idempotent).

    Returns
    -------
    orthosis.cli.Command
        The subcommand.
    """
    from orthosis.cli import register  # the package imports this module: import on call

    return register(COMMAND)
