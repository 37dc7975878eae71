"""The ``sdi`` command: one console script, one module per subcommand."""
