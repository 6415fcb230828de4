"""The ``orthosis`` command line (also ``python -m orthosis``).

The subcommands are an explicit list, one module per command:

``orthosis simulate`` (:mod:`orthosis.cli.simulate`)
    The paper's experiments (table, figures, ``OUT/metrics.json``) or a Monte Carlo study.
``orthosis estimate`` (:mod:`orthosis.cli.estimate`)
    The three estimators over a recorded CSV file.
``orthosis calibrate`` (:mod:`orthosis.cli.calibrate`)
    Identify the wearer's model from calibration recordings; write a subject file.
``orthosis node`` (:mod:`orthosis.cli.node`)
    The estimator node on a CAN bus.

The plumbing (parser construction, global options, errors to exit status) is
:mod:`orthosis.cli.app`, which ``python -m hil`` uses too. A new command is a module with a
``COMMAND`` (:class:`Command`) added to :data:`COMMANDS` below; :func:`register` and
:func:`register_module` add one at run time (a plugin, a test).

Errors in the user's input (unknown scenario keys, bad files, bad parameters) end with a one-line
message on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from orthosis.cli import calibrate, estimate, node, simulate
from orthosis.cli.app import EXIT_USAGE, Command, CommandLine, UsageError, module_command

__all__ = [
    "COMMANDS",
    "EXIT_USAGE",
    "Command",
    "UsageError",
    "build_parser",
    "main",
    "register",
    "register_module",
]

#: The ``orthosis`` command line.
CLI = CommandLine(
    "orthosis",
    "Knee-torque estimation for active knee orthoses (ID, GRF, EKF observer).",
    [simulate.COMMAND, estimate.COMMAND, calibrate.COMMAND, node.COMMAND],
)

#: The subcommands, in ``--help`` order.
COMMANDS: list[Command] = CLI.commands


def register(command: Command) -> Command:
    """Add (or replace, by name) a subcommand (:meth:`CommandLine.register`); returns it."""
    return CLI.register(command)


def register_module(name: str, help: str, description: str, module: str) -> Command:
    """Register a subcommand implemented by another module (:func:`.app.module_command`).

    The module must define ``add_arguments(parser) -> None`` and ``run(args) -> int``; it is
    imported when the parser is built (not at registration). Returns the registered command.
    """
    return CLI.register(module_command(name, help, description, module))


def build_parser() -> argparse.ArgumentParser:
    """Build the ``orthosis`` parser (:meth:`CommandLine.build_parser` over :data:`COMMANDS`)."""
    return CLI.build_parser()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``orthosis`` command line (:meth:`CommandLine.main`); returns the exit status."""
    return CLI.main(argv)
