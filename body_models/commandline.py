"""The one shape of asymmark's command lines (``labeler``, ``layoutopt``).

Each package keeps its commands in a ``commands`` subpackage, one module per
subcommand; a module exposes ``add_parser(subparsers)``, which adds its parser
and sets ``parser.set_defaults(func=run)``, where ``run(args) -> int`` returns
the exit status. :func:`build_parser` registers them in order and
:func:`run_command_line` runs the one chosen, with the same verbosity and
error policy in every command:

- ``-v`` logs progress (INFO), ``-vv`` debug details and the traceback of
  any error; warnings are always logged (``WARNING name: message``);
- the project's own errors (each package's base class, passed as
  ``errors``) and ``OSError`` (a file that cannot be read or written) print
  one line, ``PROG: error: MESSAGE``, on stderr and exit with status 2;
  argparse's own errors read the same;
- anything else is a bug and keeps its traceback;
- no subcommand prints the help on stderr and exits with status 2.

It lives in the lowest layer so that both command lines import it.
"""
from __future__ import annotations

import argparse
import importlib.metadata
import logging
import math
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["EXIT_USAGE", "build_parser", "json_value", "run_command_line", "software_version"]

EXIT_USAGE = 2
"""Exit status of bad input (argparse's own)."""


def software_version() -> str:
    """The installed ``asymmark`` version, or ``'unknown'`` when not installed.

    >>> isinstance(software_version(), str)
    True
    """
    try:
        return importlib.metadata.version("asymmark")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line: ``PROG: error: MESSAGE``, exit status 2."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog.split()[0]}: error: {message}\n")


def build_parser(prog: str, description: str, commands: Sequence) -> argparse.ArgumentParser:
    """The parser of a command line with the subcommands of ``commands``.

    Parameters
    ----------
    prog : str
        The program name (``labeler``, ``layoutopt``).
    description : str
    commands : sequence of modules
        The command modules (each with ``add_parser(subparsers)``), in the
        order of ``--help``.
    """
    parser = _Parser(prog=prog, description=description)
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log progress (-v) or debug details and tracebacks (-vv)")
    parser.add_argument("--version", action="version", version=f"{prog} {software_version()}")
    subparsers = parser.add_subparsers(dest="command", parser_class=_Parser)
    for command in commands:
        command.add_parser(subparsers)
    return parser


def process_started() -> float:
    """``time.perf_counter()`` at this process's start (Linux ``/proc``; elsewhere: now).

    A command's time limit is the wall clock a user measures around it: the
    interpreter's start and the imports (seconds on a loaded machine) are part
    of it. At most 600 s back.
    """
    now = time.perf_counter()
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime", encoding="ascii") as f:
            uptime_s = float(f.read().split()[0])
        age = uptime_s - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return now
    return now - min(max(age, 0.0), 600.0)


def run_command_line(parser: argparse.ArgumentParser, argv: Sequence[str] | None,
                     errors: tuple[type[BaseException], ...]) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run its subcommand; returns the exit status.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        From :func:`build_parser`.
    argv : sequence of str, optional
    errors : tuple of exception classes
        The project's own errors (each package's base class): printed as one
        line with status 2, like ``OSError``. Anything else keeps its traceback.
    """
    # the command's clock (``args.command_started``, ``time.perf_counter()`` seconds): from the
    # process's start for the real command line; from now when called with ``argv`` from a
    # longer-lived program (a notebook, a test), whose age is not the command's
    started = process_started() if argv is None else time.perf_counter()
    args = parser.parse_args(argv)
    args.command_started = started
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2),
                        format="%(levelname)s %(name)s: %(message)s")
    run = getattr(args, "func", None)
    if run is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        return int(run(args) or 0)
    except (*errors, OSError) as exc:
        if args.verbose >= 2:  # -vv: show where it came from
            raise
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


def json_value(value):
    """``value`` ready for :func:`json.dumps`: a numpy scalar as Python, a non-finite float as None.

    >>> json_value(float("nan")) is None, json_value(np.int64(3))
    (True, 3)
    """
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
