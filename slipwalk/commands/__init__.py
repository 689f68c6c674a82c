"""The subcommands of the ``slipwalk`` command line, one module each."""
