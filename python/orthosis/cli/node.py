"""``orthosis node``: run the estimator node on a CAN bus (issue 4 item 3).

``orthosis node --interface I --channel C [--bitrate B] [--scenario NAME|PATH] [--set K=V]
[--assist A] [--source OBS] [--cycles N | --duration S] [--log FILE] [--json]``

The node opens ``can.Bus(interface=I, channel=C, ...)`` (``socketcan`` on a device, ``virtual``
inside one process, any python-can interface) and runs its 1 kHz loop on the wall clock
(:class:`orthosis.node.WallClock`) as the bus's time master: at every sample instant it sends the
SYNC (its command frame), the sensors sample on it and echo its counter (docs/design.md section
3a). ``--sync`` instead follows the arrival phase of the input frames (for sensors that do not
sample on the SYNC). It stops after ``--cycles`` / ``--duration`` or on Ctrl-C. Ctrl-C (SIGINT)
is the operator's way to stop a node that runs until told, so it is a normal end, as for ``ping``
or ``tcpdump``: one line on stderr (``node: stopped by Ctrl-C after N cycles``), the summary, and
exit status 0 (the other commands, interrupted before their work is done, exit 130). The estimators'
model comes from a scenario file's ``estimator`` section (default: the paper's Table 1 "Ref."
body, scenario ``noise``). It says on stderr what it listens on and which frames it waits for,
and when each input starts and stops arriving; at the end it prints a summary (cycles, deadline
misses, frames, core-call percentiles, the states and the fault codes), as JSON with ``--json``.
An interface that does not exist on this machine is one line and exit status 2.

The command is in :data:`orthosis.cli.COMMANDS` (this module is one entry of that explicit list).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
from typing import Any

import orthosis.cli.app as app
from orthosis.cli.app import Command, UsageError

log = logging.getLogger("orthosis.node")


def configure(p: argparse.ArgumentParser) -> None:
    """Add the ``node`` arguments to the subcommand's parser (:attr:`Command.configure`)."""
    p.add_argument(
        "--interface",
        required=True,
        metavar="I",
        help="python-can interface: socketcan, virtual, pcan, kvaser, ...",
    )
    p.add_argument("--channel", required=True, metavar="C", help="channel, e.g. can0")
    app.add_number(
        p,
        "--bitrate",
        kind=int,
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
    app.add_overrides(p, "override a scenario value (e.g. estimator.seat_calibration=true)")
    app.add_subject(
        p,
        "the estimators' model from a subject file written by `orthosis calibrate`; the "
        "node refuses one with non-physical values, an unexcited direction or no provenance",
    )
    app.add_assist(
        p,
        assist_help="assist ratio a = motor / wearer (default 0.5)",
        hard_limit_help="hard torque limit, N m (default: the core's, 120)",
    )
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--cycles", type=int, default=None, metavar="N", help="stop after N cycles")
    stop.add_argument(
        "--duration", type=float, default=None, metavar="S", help="stop after S seconds"
    )
    app.add_close_guard(p)
    app.add_path(
        p,
        "--log",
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
        "--sync",
        dest="sync",
        action="store_true",
        default=False,
        help="follow the input frames' arrival phase (wait for the first frame) instead of "
        "being the bus's time master (sensors that do not sample on the SYNC)",
    )
    p.add_argument(
        "--no-sync",
        dest="sync",
        action="store_false",
        help="be the bus's time master: run the cycles from the node's start (the default)",
    )
    app.add_json(p, "print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    """Run the node until its stop condition (:attr:`Command.run`); returns the exit status."""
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
    except (can.CanError, ValueError, ImportError, OSError) as exc:
        reason = str(exc).strip() or type(exc).__name__
        if isinstance(exc, OSError) and exc.errno == 97:
            reason = "this machine has no such CAN interface (address family not supported)"
        raise UsageError(
            f"cannot open the CAN bus: interface {args.interface!r}, channel {args.channel!r}: "
            f"{reason}"
        ) from None
    frame_log = FrameLog(args.log) if args.log is not None else None
    stop = threading.Event()
    guard = DEFAULT_CLOSE_GUARD_US if args.close_guard_us is None else args.close_guard_us
    watch = InputWatch(config)
    try:
        node = EstimatorNode(
            bus,
            _core.NodeCore(config),
            clock=WallClock(round(scenario.dt_s * 1e6)),
            listeners=[watch, *([frame_log] if frame_log is not None else [])],
            close_guard_us=guard,
            channel=str(args.channel),
            sync=args.sync,
            keep_history=False,
        )
        names = ", ".join(sorted(watch.names[i] for i in node.input_ids))
        try:  # from the first line on, Ctrl-C is the operator's stop
            sys.stderr.write(
                f"node: interface {args.interface}, channel {args.channel}; sends the SYNC "
                f"(KneeTorqueCommand) every {scenario.dt_s * 1e3:g} ms and waits for {names}\n"
            )
            watch.start()
            node.run(cycles=cycles, stop=stop, realtime=args.realtime)
        except KeyboardInterrupt:
            # The operator's stop: a normal end (the module's docstring), summary and status 0.
            sys.stderr.write(f"node: stopped by Ctrl-C after {node.cycles_run} cycles\n")
    finally:
        watch.stop()
        if frame_log is not None:
            frame_log.stop()
        bus.shutdown()
    summary = _summary(node)
    if args.json:
        sys.stdout.write(json.dumps(summary, indent=2) + "\n")
    else:
        c = summary["cycle_call_us"]
        states = ", ".join(f"{k} {v}" for k, v in summary["states"].items()) or "none"
        faults = ", ".join(summary["faults_raised"]) or "none"
        sys.stdout.write(
            f"node: {summary['cycles']} cycles, {summary['deadline_misses']} deadline misses, "
            f"received {summary['frames']['received']} frames (rejected "
            f"{summary['frames']['rejected']}), sent {summary['frames']['sent']}; core call "
            f"p50 {c['p50']:.1f} us, p99.9 {c['p999']:.1f} us, max {c['max']:.1f} us\n"
            f"node: states (cycles): {states}; faults raised: {faults}\n"
        )
    return 0


class InputWatch:
    """Says on stderr when each input frame starts and stops arriving (a listener of the node).

    Parameters
    ----------
    config : orthosis.NodeConfig
        The node's configuration (which inputs it waits for).
    quiet_s : float
        An input that has sent nothing for this long has stopped, s.
    """

    def __init__(self, config: Any, quiet_s: float = 0.1) -> None:
        import time

        from orthosis import wire

        self._time = time.monotonic
        self.names = {wire.frame_id(n): n for n in ("JointEncoder", "Insole", "DriveFeedback")}
        self.quiet_s = float(quiet_s)
        self.last: dict[int, float] = {}
        self.arriving: set[int] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="input-watch", daemon=True)

    def on_message_received(self, msg: Any) -> None:
        """Note an input frame (the node passes every frame received and sent)."""
        can_id = int(msg.arbitration_id)
        if not getattr(msg, "is_rx", True) or can_id not in self.names:
            return
        now = self._time()
        with self._lock:
            self.last[can_id] = now
            if can_id not in self.arriving:
                self.arriving.add(can_id)
                sys.stderr.write(f"node: {self.names[can_id]} frames arriving\n")

    def _loop(self) -> None:
        while not self._stop.wait(self.quiet_s / 2):
            now = self._time()
            with self._lock:
                for can_id in sorted(self.arriving):
                    if now - self.last[can_id] > self.quiet_s:
                        self.arriving.discard(can_id)
                        name, quiet_ms = self.names[can_id], self.quiet_s * 1e3
                        sys.stderr.write(f"node: {name} frames stopped ({quiet_ms:g} ms without)\n")

    def start(self) -> None:
        """Start watching for silence."""
        self._thread.start()

    def stop(self) -> None:
        """Stop watching."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)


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
        "faults_raised": list(node.faults_raised),
    }


COMMAND = Command(
    name="node",
    help="run the estimator node on a CAN bus (python-can interface and channel)",
    description="Run the knee-torque estimator node: receive the encoder, insole and drive "
    "frames every millisecond, send the knee-torque command and the status heartbeat.",
    configure=configure,
    run=run,
    epilog="It runs until --cycles or --duration, or until Ctrl-C: the operator's stop is a "
    "normal end\n(the summary, exit status 0).",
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
