"""The ``maglab`` command. Thin: it uses only the public API of the other layers."""

from maglab.cli.main import app, main

__all__ = ["app", "main"]
