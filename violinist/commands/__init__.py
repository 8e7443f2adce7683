"""One module per subcommand. Each defines ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``, and imports heavy packages inside ``run`` so ``--help`` stays fast."""
