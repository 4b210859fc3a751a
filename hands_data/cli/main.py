"""`hands-data`'s entry point (``[project.scripts]``): the app with every command registered.

The imports go one way: this module imports :mod:`hands_data.cli.commands`, which imports each
command module, which registers its command on the app of :mod:`hands_data.cli.app` (the Typer
app and the house style, importing no command). Code that needs the whole CLI (``main``, or a
test invoking ``app``) imports it from here.
"""

from __future__ import annotations

from hands_data.cli import commands  # noqa: F401  (registers the commands)
from hands_data.cli.app import app

__all__ = ["app", "main"]


def main() -> None:
    """Run the command line (``hands-data``)."""
    app()
