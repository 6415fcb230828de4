"""The plumbing shared by every command line of the project (``orthosis`` and ``python -m hil``).

A command line is a :class:`CommandLine`: a program name, a description and an explicit list of
:class:`Command` entries (name, help, an argument-adding function and a run function). It builds
one argparse sub-parser per entry, adds the global options, sets up logging and turns the errors of
the user's input into a one-line message and exit status :data:`EXIT_USAGE`.

Every way a command line ends, in one place (:meth:`CommandLine.main`):

* an argument the parser refuses (a bad value, a missing one, an unknown option): one line on
  stderr, ``PROG CMD: error: MESSAGE (PROG CMD --help)``, exit status :data:`EXIT_USAGE` (2),
  without the usage block (:class:`ArgumentParser`);
* an error in the user's input found later (an :class:`orthosis.OrthosisError`, an ``OSError``):
  ``PROG CMD: error: MESSAGE``, exit status 2;
* Ctrl-C: ``PROG CMD: interrupted``, exit status :data:`EXIT_INTERRUPTED` (130);
* standard output closed by its reader (``... --out - | head``): no message, exit status
  :data:`EXIT_BROKEN_PIPE` (141, what a shell reports for a Unix tool that SIGPIPE ended), and
  stdout is pointed at ``os.devnull`` so that nothing fails again at interpreter exit.

Nothing here knows a particular command: the commands import this module, never the other way
round, so there is no import cycle. The options several commands share (``--set``, ``--subject``,
``--json``, the assist law's, ...) are added by the ``add_*`` functions at the end.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import logging
import os
import select
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

from orthosis.errors import OrthosisError

#: Exit status for errors in the user's input.
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130
#: Exit status when standard output's reader has gone (128 + SIGPIPE, as a shell reports a tool
#: that SIGPIPE ended): quietly, as ``cat``, ``grep`` and ``yes`` end in ``... | head``.
EXIT_BROKEN_PIPE = 141


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line: ``PROG: error: MESSAGE (PROG --help)``.

    argparse prints the whole usage block before the error; the usage stays in ``--help``. The
    sub-parsers of :meth:`CommandLine.build_parser` are of this class too (argparse gives
    sub-parsers their parent's class), so ``PROG`` names the subcommand.
    """

    def error(self, message: str) -> NoReturn:
        """Write the one-line error and exit with :data:`EXIT_USAGE`."""
        text = " ".join(message.split())
        self.exit(EXIT_USAGE, f"{self.prog}: error: {text} ({self.prog} --help)\n")


def _stdout_reader_gone() -> bool:
    """Whether standard output is a pipe whose reader has closed it (poll reports POLLERR)."""
    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        events = poller.poll(0)
    except (AttributeError, OSError, ValueError):
        return False
    return any(ev & select.POLLERR for _, ev in events)


def _is_broken_pipe(exc: BaseException) -> bool:
    """Whether `exc` (or what caused it) is a write to a closed standard output.

    An ``EPIPE`` errno says so; an ``OSError`` that lost its errno (the text of a native
    writer's error) counts when stdout's reader has indeed gone.
    """
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, BrokenPipeError) or getattr(seen, "errno", None) == errno.EPIPE:
            return True
        seen = seen.__cause__ or seen.__context__
    return isinstance(exc, OSError) and exc.errno is None and _stdout_reader_gone()


def _silence_stdout() -> None:
    """Point stdout at os.devnull (the Python docs' advice after a BrokenPipeError).

    The interpreter flushes stdout at exit; with the pipe closed that flush would fail again
    and print ``Exception ignored ... BrokenPipeError``.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (AttributeError, OSError, ValueError):
        pass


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
        parser = ArgumentParser(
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
            :data:`EXIT_INTERRUPTED` after Ctrl-C (one line, no traceback), or
            :data:`EXIT_BROKEN_PIPE` when stdout's reader has gone (no message). A refused
            argument exits (``SystemExit``) with :data:`EXIT_USAGE` after one line.
        """
        args = self.build_parser().parse_args(argv)
        logging.basicConfig(
            level=logging.INFO if args.verbose else logging.WARNING,
            format="%(name)s: %(message)s",
        )
        try:
            status: int = args._run(args)
            # Inside the try: a write buffered until now fails here, not at interpreter exit.
            sys.stdout.flush()
        except (OrthosisError, OSError) as exc:
            if _is_broken_pipe(exc):
                _silence_stdout()
                return EXIT_BROKEN_PIPE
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


def out_dir(text: str) -> Path:
    """``--out DIR`` of a command that writes a directory: a path, never ``-`` (stdout).

    Raises
    ------
    argparse.ArgumentTypeError
        For ``-``: the parser reports it in one line, exit status 2.
    """
    if text == "-":
        raise argparse.ArgumentTypeError(
            "this command writes a directory, not a stream: give a directory "
            "(`--out -`, standard output, is `orthosis estimate`'s)"
        )
    return Path(text)


def add_out_dir(p: argparse.ArgumentParser, *, help: str, default: Path | None = None) -> None:
    """Add ``--out DIR`` (:func:`out_dir`: ``-`` is refused), default `default`."""
    p.add_argument("--out", type=out_dir, default=default, metavar="DIR", help=help)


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
