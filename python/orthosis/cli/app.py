"""The plumbing shared by every command line of the project (``orthosis`` and ``python -m hil``).

A command line is a :class:`CommandLine`: a program name, a description and an explicit list of
:class:`Command` entries (name, help, an argument-adding function and a run function). It builds
one argparse sub-parser per entry, adds the global options, sets up logging and turns the errors of
the user's input into a one-line message and exit status :data:`EXIT_USAGE`.

Nothing here knows a particular command: the commands import this module, never the other way
round, so there is no import cycle. The options several commands share (``--set``, ``--subject``,
``--json``, the assist law's, ...) are added by the ``add_*`` functions at the end.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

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

    ``name``, ``help`` and ``description`` are those of :class:`Command`; ``module`` is a dotted
    module name that defines ``add_arguments(parser) -> None`` and ``run(args) -> int``. The
    command is returned, not registered anywhere.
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


# --- Options several command lines share ----------------------------------------------------------
# Each adds one option (or a group that always goes together) with the same flag, destination, type
# and metavar wherever it appears; the commands pass their own help text where the option means
# something different to them.


def add_path(
    p: argparse.ArgumentParser,
    flag: str,
    *,
    metavar: str,
    help: str,
    required: bool = False,
) -> None:
    """Add the file or directory option ``flag`` (``type=Path``, default None)."""
    p.add_argument(flag, type=Path, default=None, required=required, metavar=metavar, help=help)


def add_number(
    p: argparse.ArgumentParser,
    *flags: str,
    metavar: str,
    help: str,
    dest: str | None = None,
    kind: type[float] | type[int] = float,
) -> None:
    """Add a numeric option (``kind``: float or int), default None: the command's own applies.

    ``flags`` are the option and its aliases; ``dest`` the attribute (default: from the first).
    """
    name = dest or flags[0].lstrip("-").replace("-", "_")
    p.add_argument(*flags, dest=name, type=kind, default=None, metavar=metavar, help=help)


def add_json(p: argparse.ArgumentParser, help: str = "print the result as JSON") -> None:
    """Add ``--json``."""
    p.add_argument("--json", action="store_true", help=help)


def add_overrides(p: argparse.ArgumentParser, help: str) -> None:
    """Add ``--set KEY=VALUE`` (repeatable; stored in ``overrides``)."""
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help
    )


def add_subject(p: argparse.ArgumentParser, help: str) -> None:
    """Add ``--subject SUBJECT.toml``."""
    add_path(p, "--subject", metavar="SUBJECT.toml", help=help)


def add_sample_rate(p: argparse.ArgumentParser, help: str) -> None:
    """Add ``--sample-rate-hz HZ``."""
    add_number(p, "--sample-rate-hz", metavar="HZ", help=help)


def add_body_mass_height(
    p: argparse.ArgumentParser,
    *,
    mass_help: str,
    height_help: str,
    unit_aliases: bool = False,
) -> None:
    """Add ``--body-mass KG`` and ``--height M`` (``body_mass_kg``, ``height_m``).

    With ``unit_aliases`` also accept ``--body-mass-kg`` and ``--height-m``.
    """
    mass = ("--body-mass", "--body-mass-kg") if unit_aliases else ("--body-mass",)
    height = ("--height", "--height-m") if unit_aliases else ("--height",)
    add_number(p, *mass, dest="body_mass_kg", metavar="KG", help=mass_help)
    add_number(p, *height, dest="height_m", metavar="M", help=height_help)


def add_assist(p: argparse.ArgumentParser, *, assist_help: str, hard_limit_help: str) -> None:
    """Add the assist law's options: ``--assist A``, ``--source`` and ``--hard-limit NM``."""
    p.add_argument("--assist", type=float, default=0.5, metavar="A", help=assist_help)
    p.add_argument(
        "--source",
        default="OBS",
        choices=("ID", "GRF", "OBS"),
        help="estimate the command follows (default OBS)",
    )
    add_number(p, "--hard-limit", metavar="NM", help=hard_limit_help)


def add_close_guard(p: argparse.ArgumentParser) -> None:
    """Add ``--close-guard-us US``."""
    add_number(
        p,
        "--close-guard-us",
        kind=int,
        metavar="US",
        help="an incomplete cycle closes this long before its deadline (default 300)",
    )
