"""The ``formation`` command line: :mod:`api.cli.main` builds the parser; each module adds its
commands (plan, sim, batch, serve)."""
