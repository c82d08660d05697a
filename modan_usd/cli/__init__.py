"""The ``modan`` command: one module per subcommand group, wired in :mod:`modan_usd.cli.main`."""
