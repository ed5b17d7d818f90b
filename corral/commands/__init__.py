"""The ``corral`` command line: the shell (:mod:`corral.commands.cli`, with the table of
subcommands) and one module per subcommand, each with ``add_arguments(parser)`` and
``run(args)``. A subcommand parses, calls the package that does the work, and prints.
"""
