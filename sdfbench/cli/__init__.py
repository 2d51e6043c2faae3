"""The command line: `main` and the ordered command table (`commands.COMMANDS`)."""

from .main import main

__all__ = ["main"]
