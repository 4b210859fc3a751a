"""`hands-data`: the Typer application; one module per command registers itself here."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from hands_data.errors import HandsDataError

app = typer.Typer(
    name="hands-data",
    help="Convert, split, analyse and model the 3HANDS handover dataset.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console(stderr=True)


def progress_bar(command: str) -> Progress:
    """The progress bar of a long command (on stderr): its name, bar, done/total, time, and a
    line of text per update."""
    return Progress(
        TextColumn(f"[bold]{command}[/]"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
        TextColumn("{task.description}"), console=console, transient=False,
    )
F = TypeVar("F", bound=Callable[..., Any])

#: Exit codes: 0 all good; 1 some takes failed; 2 bad input or usage.
EXIT_PARTIAL = 1
EXIT_ERROR = 2


def handle_errors(fn: F) -> F:
    """Turn a HandsDataError into one red line and exit code 2, never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except HandsDataError as e:
            console.print(f"[bold red]error:[/] {escape(str(e))}", markup=True, highlight=False, soft_wrap=True)
            raise typer.Exit(EXIT_ERROR) from None

    return wrapper  # type: ignore[return-value]


@app.callback()
def _main(verbose: bool = typer.Option(False, "--verbose", "-v", help="Log details.")) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )


def main() -> None:
    from . import commands  # noqa: F401  (registers the commands)

    app()
