"""One module per ``studiocap`` subcommand: ``add_parser(subparsers)`` and ``run(args)``."""
