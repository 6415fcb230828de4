"""``orthosis node`` says what it does (issue 11 item 6).

The interface, the channel and the frames it waits for; when each input starts and stops
arriving; the states and fault codes at the end; one line for an interface this machine does not
have.
"""

from __future__ import annotations

import json
import time
import uuid

import can
import pytest

from orthosis import _core, wire
from orthosis.cli import main
from orthosis.cli.node import InputWatch


def test_the_node_names_its_bus_and_inputs_and_reports_states_and_faults(
    capsys: pytest.CaptureFixture[str],
) -> None:
    channel = f"test-node-cli-{uuid.uuid4().hex[:8]}"
    assert main(["node", "--interface", "virtual", "--channel", channel, "--cycles", "50"]) == 0
    out, err = capsys.readouterr()
    assert f"interface virtual, channel {channel}" in err
    assert "waits for DriveFeedback, Insole, JointEncoder" in err
    assert "node: states (cycles): INIT 50; faults raised: none" in out
    assert main(
        ["node", "--interface", "virtual", "--channel", channel, "--cycles", "20", "--json"]
    ) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["states"] == {"INIT": 20} and doc["faults_raised"] == []


def test_an_interface_this_machine_lacks_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    # No SocketCAN here (no vcan module): before, the node printed "[Errno 97] Address family
    # not supported by protocol". Any interface that cannot be opened gives one line and exit 2.
    for interface in ("socketcan", "no-such-interface"):
        assert main(["node", "--interface", interface, "--channel", "can0", "--cycles", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert f"cannot open the CAN bus: interface {interface!r}, channel 'can0'" in err[0]


def test_the_watch_says_when_an_input_arrives_and_when_it_stops(
    capsys: pytest.CaptureFixture[str],
) -> None:
    watch = InputWatch(_core.NodeConfig(), quiet_s=0.05)
    watch.start()
    enc = can.Message(arbitration_id=wire.frame_id("JointEncoder"), data=bytes(8))
    other = can.Message(arbitration_id=0x123, data=bytes(8))
    try:
        for _ in range(5):
            watch.on_message_received(enc)
            watch.on_message_received(other)
            time.sleep(0.01)
        time.sleep(0.3)
    finally:
        watch.stop()
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "node: JointEncoder frames arriving",
        "node: JointEncoder frames stopped (50 ms without)",
    ]
