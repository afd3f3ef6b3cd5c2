"""The ``formation`` command line (:mod:`api.cli.main`); each module adds its commands."""

from api.cli.main import main

__all__ = ["main"]
