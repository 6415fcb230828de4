"""The plumbing shared by every command line of the project (``orthosis`` and ``python -m hil``).

A command line is a :class:`CommandLine`: a program name, a description and an explicit list of
:class:`Command` entries (name, help, an argument-adding function and a run function). It builds
one argparse sub-parser per entry, adds the global options, sets up logging and turns the errors of
the user's input into a one-line message and exit status :data:`EXIT_USAGE`.

Nothing here knows a particular command: the commands import this module, never the other way
round, so there is no import cycle.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from orthosis.errors import OrthosisError

#: Exit status for errors in the user's input.
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130


class UsageError(OrthosisError, ValueError):
    """A command-line usage error found after parsing (reported like every OrthosisError)."""


@dataclass(frozen=True)
class Command:
    """One subcommand.

    Attributes
    ----------
    name : str
        The subcommand's name.
    help : str
        One line for ``PROG --help``.
    description : str
        Text for ``PROG NAME --help``.
    configure : callable
        Adds the subcommand's arguments to its parser.
    run : callable
        Runs it with the parsed arguments; returns the exit status.
    epilog : str
        Text after the options in ``PROG NAME --help`` (printed as written).
    """

    name: str
    help: str
    description: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    epilog: str = ""


def module_command(name: str, help: str, description: str, module: str) -> Command:
    """Make a subcommand implemented by another module, imported when the parser is built.

    Parameters
    ----------
    name : str
        The subcommand's name.
    help : str
        One line for ``PROG --help``.
    description : str
        Text for ``PROG NAME --help``.
    module : str
        Dotted module name; it must define ``add_arguments(parser) -> None`` and
        ``run(args) -> int``.

    Returns
    -------
    Command
        The command (not registered anywhere).
    """

    def configure(parser: argparse.ArgumentParser) -> None:
        importlib.import_module(module).add_arguments(parser)

    def run(args: argparse.Namespace) -> int:
        return int(importlib.import_module(module).run(args))

    return Command(name, help, description, configure, run)


def add_global_options(
    parser: argparse.ArgumentParser, *, top: bool = True, prog: str | None = None
) -> None:
    """Add the options every command line has (before or after the subcommand).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The top-level parser, or a subcommand's (``top=False``: its defaults do not override
        what was given before the subcommand).
    top : bool
        Whether this is the top-level parser.
    prog : str, optional
        The program's name for ``--version`` (default: the parser's).
    """
    parser.add_argument(
        "-v",
        "--verbose",
        action="store_true",
        default=False if top else argparse.SUPPRESS,
        help="log progress to stderr",
    )
    from orthosis import __version__

    parser.add_argument(
        "--version",
        action="version",
        version=f"{prog or parser.prog} {__version__}",
        help="print the version and exit",
    )


class CommandLine:
    """A program with subcommands.

    Parameters
    ----------
    prog : str
        The program's name as the user types it (``orthosis``, ``python -m hil``); it prefixes
        the error messages.
    description : str
        Text for ``PROG --help``.
    commands : sequence of Command
        The subcommands, in ``--help`` order.
    """

    def __init__(self, prog: str, description: str, commands: Sequence[Command]) -> None:
        self.prog = prog
        self.description = description
        #: The subcommands, in ``--help`` order (a list: :meth:`register` edits it in place).
        self.commands: list[Command] = list(commands)

    def __repr__(self) -> str:
        names = ", ".join(c.name for c in self.commands)
        return f"CommandLine(prog={self.prog!r}, commands=[{names}])"

    def register(self, command: Command) -> Command:
        """Add (or replace, by name) a subcommand.

        Parameters
        ----------
        command : Command
            The subcommand.

        Returns
        -------
        Command
            The same command.
        """
        self.commands[:] = [c for c in self.commands if c.name != command.name]
        self.commands.append(command)
        return command

    def build_parser(self) -> argparse.ArgumentParser:
        """Build the argument parser, one sub-parser per command.

        Returns
        -------
        argparse.ArgumentParser
            The parser.
        """
        parser = argparse.ArgumentParser(
            prog=self.prog,
            description=self.description,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        add_global_options(parser, prog=self.prog)
        sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
        for command in self.commands:
            p = sub.add_parser(
                command.name,
                help=command.help,
                description=command.description,
                epilog=command.epilog or None,
                formatter_class=argparse.RawDescriptionHelpFormatter,
            )
            command.configure(p)
            add_global_options(p, top=False, prog=self.prog)
            p.set_defaults(_run=command.run)
        return parser

    def main(self, argv: Sequence[str] | None = None) -> int:
        """Parse the arguments and run the chosen subcommand.

        Parameters
        ----------
        argv : sequence of str, optional
            Arguments without the program name (default: ``sys.argv[1:]``).

        Returns
        -------
        int
            The subcommand's exit status, or :data:`EXIT_USAGE` on an error in the user's input
            (an :class:`orthosis.OrthosisError` or an ``OSError``), reported in one line on stderr,
            or :data:`EXIT_INTERRUPTED` after Ctrl-C (one line, no traceback).
        """
        args = self.build_parser().parse_args(argv)
        logging.basicConfig(
            level=logging.INFO if args.verbose else logging.WARNING,
            format="%(name)s: %(message)s",
        )
        try:
            status: int = args._run(args)
        except (OrthosisError, OSError) as exc:
            sys.stderr.write(f"{self.prog} {args.command}: error: {exc}\n")
            return EXIT_USAGE
        except KeyboardInterrupt:
            sys.stderr.write(f"{self.prog} {args.command}: interrupted\n")
            return EXIT_INTERRUPTED
        return status
