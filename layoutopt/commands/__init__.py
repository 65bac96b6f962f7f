"""The subcommands of ``layoutopt``, one module each, in the order of ``--help``.

Every module has the shape of :mod:`body_models.commandline`:
``add_parser(subparsers)`` adds its parser and ``run(args) -> int`` runs it.
Library code (the layout check, the design, the scoring) lives in the
library modules of :mod:`layoutopt`; a command reads its options, calls them
and prints. Options shared by several commands (the body options) are in
:mod:`layoutopt.commands.body`.
"""

COMMAND_MODULES = tuple(f"layoutopt.commands.{name}" for name in
                        ("body", "design", "check", "score", "sheet", "plot", "export"))
"""Modules providing subcommands, in the order they are listed in ``--help``."""
