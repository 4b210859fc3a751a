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


#: The CLI's hint for each library ``remedy`` (see ``hands_data.errors.Remedy``).
REMEDY_HINTS = {"force": "pass --force to go ahead", "lenient": "--lenient accepts this"}


def error_line(e: HandsDataError, hints: dict[str, str] | None = None) -> str:
    """The message of a library error, with the CLI's hint for its remedy (if any)."""
    hint = {**REMEDY_HINTS, **(hints or {})}.get(e.remedy or "")
    return f"{e} ({hint})" if hint else str(e)


def handle_errors(fn: F | None = None, *, hints: dict[str, str] | None = None) -> Any:
    """Turn a HandsDataError into one red line (with the hint for its remedy, ``hints``
    overriding :data:`REMEDY_HINTS`) and exit code 2, never a traceback."""

    def wrap(fn: F) -> F:
        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except HandsDataError as e:
                console.print(f"[bold red]error:[/] {escape(error_line(e, hints))}", markup=True,
                              highlight=False, soft_wrap=True)
                raise typer.Exit(EXIT_ERROR) from None

        return wrapper  # type: ignore[return-value]

    return wrap(fn) if fn is not None else wrap


@app.callback()
def _main(verbose: bool = typer.Option(False, "--verbose", "-v", help="Log details.")) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )


def main() -> None:
    from . import commands  # noqa: F401  (registers the commands)

    app()
