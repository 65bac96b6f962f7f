"""Command-line entry point ``labeler``: the subcommands of :mod:`labeler.commands`.

Subcommands::

    labeler fit TRIAL --groups PRESET|groups.yaml --out markerset.yaml [--json]
    labeler label INPUT --markers markerset.yaml|layout.yaml --out OUT.c3d|OUT.trc
                  [--report report.json] [--tracking] [--frame-independent] [--json]
                  [--online [--lag L]]
    labeler evaluate TRIAL --groups PRESET|groups.yaml [--fit-frames N] [--dropout R]
                  [--ghosts G] [--noise-mm X] [--seed S] [--tracking] [--frame-independent]
                  [--online [--lag L]] [--json] [--per-group]

Trials are read in mm, Z up (a Y-up file is rotated, see :mod:`labeler.trials`);
the labeled output is written back in the input's own axes, unit and frame
numbers (a C3D output of a C3D input keeps its analog data, events and
parameter groups), atomically. Every output is checked before the work starts
(an existing, writable folder; not the input). ``labeler --version`` prints
the version. Verbosity and errors as every asymmark command
(:mod:`body_models.commandline`): ``-v`` logs progress, ``-vv`` debug details;
bad input (any project error or ``OSError``) ends with ``labeler: error: ...``
on stderr and exit status 2, without a traceback (``-vv`` shows it); anything
else is a bug and keeps its traceback.
"""
from __future__ import annotations

import argparse

from body_models.commandline import build_parser as _build_parser
from body_models.commandline import run_command_line
from body_models.errors import BodyModelError
from labeler.commands import evaluate, fit, label
from labeler.errors import LabelerError

__all__ = ["build_parser", "main"]

PROG = "labeler"

COMMANDS = (fit, label, evaluate)
"""The subcommand modules, in the order of ``--help``."""

ERRORS = (BodyModelError, LabelerError)
"""The project's errors ``labeler`` prints as one line."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``labeler`` (for documentation and tests)."""
    return _build_parser(PROG, "Label motion-capture points by polyhedron search.", COMMANDS)


def main(argv=None) -> int:
    """Run ``labeler``; returns the exit status (0 ok, 2 bad input)."""
    return run_command_line(build_parser(), argv, ERRORS)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
