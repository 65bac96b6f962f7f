"""Command-line entry point ``layoutopt``: a dispatcher over subcommand modules.

Each subcommand lives in its own module, listed in :data:`SUBCOMMAND_MODULES`.
A module exposes ``add_parser(subparsers)``, which adds its parser with
``subparsers.add_parser(name, ...)`` and sets ``parser.set_defaults(func=run)``,
where ``run(args) -> int`` returns the exit status. Bad input is raised as a
``ValueError`` (or ``OSError``) subclass, e.g. :class:`CommandLineError` for
options that do not fit together; :func:`main` prints it as
``layoutopt: error: <message>`` on stderr and exits with status 2.
Add a subcommand by appending its module to :data:`SUBCOMMAND_MODULES`.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

from layoutopt.layout_file import software_version

SUBCOMMAND_MODULES = (
    "layoutopt.body_command",
    "layoutopt.design_command",
    "layoutopt.check_command",
    "layoutopt.score_command",
    "layoutopt.sheet_command",
    "layoutopt.plot_command",
    "layoutopt.export_command",
)
"""Modules providing subcommands, in the order they are listed in ``--help``.
Modules not present yet are skipped."""

PROG = "layoutopt"


class CommandLineError(ValueError):
    """Arguments that do not fit together (names the option, what was expected and what arrived)."""


def build_parser() -> argparse.ArgumentParser:
    """The ``layoutopt`` parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(prog=PROG, description="Design asymmetric motion-capture marker layouts on a human body.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="log more (repeat for debug)")
    parser.add_argument("--version", action="version", version=f"{PROG} {software_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # that subcommand does not exist (yet)
                continue
            raise
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``layoutopt`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Bad input (``ValueError``, ``OSError``) prints ``layoutopt: error: <message>``
    on stderr and returns 2, without a traceback (``-vv`` shows the traceback).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(name)s: %(message)s")
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        if args.verbose >= 2:  # -vv: show where it came from
            raise
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
