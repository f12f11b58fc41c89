"""The ``frsnet`` command line: one module per subcommand, shared options in :mod:`frsnet.cli.common`."""
