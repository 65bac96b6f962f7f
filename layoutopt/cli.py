"""Command-line entry point ``layoutopt``: the subcommands of :mod:`layoutopt.commands`.

Verbosity and errors as every asymmark command (:mod:`body_models.commandline`):
``-v`` logs progress, ``-vv`` debug details; bad input (any project error or
``OSError``) prints ``layoutopt: error: <message>`` on stderr and exits with
status 2, without a traceback (``-vv`` shows it); anything else is a bug and
keeps its traceback.
"""
from __future__ import annotations

import argparse

from body_models.commandline import build_parser as _build_parser
from body_models.commandline import run_command_line
from body_models.errors import BodyModelError
from labeler.errors import LabelerError
from layoutopt.commands import body, check, design, export, plot, score, sheet
from layoutopt.errors import CommandLineError, LayoutoptError

__all__ = ["CommandLineError", "PROG", "build_parser", "main"]

PROG = "layoutopt"

COMMANDS = (body, design, check, score, sheet, plot, export)
"""The subcommand modules, in the order of ``--help``."""

ERRORS = (BodyModelError, LabelerError, LayoutoptError)
"""The project's errors ``layoutopt`` prints as one line."""


def build_parser() -> argparse.ArgumentParser:
    """The ``layoutopt`` parser with every subcommand registered."""
    return _build_parser(PROG, "Design asymmetric motion-capture marker layouts on a human body.", COMMANDS)


def main(argv: list[str] | None = None) -> int:
    """Run ``layoutopt`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    return run_command_line(build_parser(), argv, ERRORS)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
