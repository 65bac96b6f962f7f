"""The subcommands of ``labeler``, one module each (listed in order in ``labeler.cli.COMMANDS``).

Every module has the shape of :mod:`body_models.commandline`:
``add_parser(subparsers)`` adds its parser and ``run(args) -> int`` runs it.
A command imports the library at its top, reads its options, calls the
library and prints. The online options shared by ``label`` and ``evaluate``
are in :mod:`labeler.commands.label`.
"""

GROUPS_HELP = "a preset (cmu41, pig, gait2392) or a groups YAML file"
"""Help of ``--groups`` (``fit``, ``evaluate``)."""
