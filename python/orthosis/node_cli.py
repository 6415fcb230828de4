"""``orthosis node`` moved to :mod:`orthosis.cli.node`; this module keeps the old import path."""

from orthosis.cli.node import COMMAND, configure, register_node_command, run

__all__ = ["COMMAND", "configure", "register_node_command", "run"]
