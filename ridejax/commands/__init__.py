"""One module per ``ridejax`` subcommand: each has ``add_parser(subparsers)`` and ``run(args)``.

The CLI (:mod:`ridejax.cli`) imports the modules listed in ``COMMANDS``; add a command by
writing its module and adding its name here.
"""

COMMANDS = ["ride", "catalog"]
COMMANDS += ["create", "check", "level", "analyze"]
COMMANDS += ["obstacle", "surface"]
COMMANDS += ["sensitivity", "tune", "pareto"]
COMMANDS += ["bench"]
