"""The subcommands of ``layoutopt``, one module each (listed in order in ``layoutopt.cli.COMMANDS``).

Every module has the shape of :mod:`body_models.commandline`:
``add_parser(subparsers)`` adds its parser and ``run(args) -> int`` runs it.
Library code (the layout check, the design, the scoring) lives in the
library modules of :mod:`layoutopt`; a command reads its options, calls them
and prints. Options shared by several commands (the body options) are in
:mod:`layoutopt.commands.body`.
"""
