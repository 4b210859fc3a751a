"""`hands-data`: the Typer application and its house style; one module per command registers
itself on :data:`app`, and :mod:`hands_data.cli.main` (the entry point) imports them all, so
that this module imports no command module.

The house style of every command, applied here so that a new command gets it by registering
with ``@app.command(...)``: ``-h`` and ``--help``; arguments shown by the name users type
(``DATASET``, set with ``metavar``), never as ``{out}``; no ``<bool>`` / ``<list[Path]>``
type column (an option that takes a value shows its metavar, e.g. ``N``); flags in one form
(``--force``, ``--lenient``; a feature on by default is turned off with ``--no-...``);
outputs with ``-o/--out``; replacing outputs with ``--force``. ``tests/test_cli_messages.py``
checks every registered command against it.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Iterable, Sequence
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Column
from rich.text import Text
from typer.core import TyperCommand, TyperGroup

from hands_data._version import __version__
from hands_data.errors import HandsDataError, SplitLeakageError, printable

F = TypeVar("F", bound=Callable[..., Any])

#: Exit codes: 0 all good; 1 some takes failed; 2 bad input or usage.
EXIT_PARTIAL = 1
EXIT_ERROR = 2

console = Console(stderr=True)


# --- the house style of the help --------------------------------------------------------------
def _plain_types(params: list[Any]) -> list[Any]:
    """Show an option's metavar (or nothing, for a flag or an argument) where newer Typer
    versions print a ``<type>`` column (``display_type_rich``; older ones have none)."""
    for p in params:
        if hasattr(p, "display_type_rich") and not getattr(p, "_hands_data_style", False):
            takes_value = p.param_type_name == "option" and not getattr(p, "is_flag", False)
            shown = (p.metavar or p.name.upper()) if takes_value else None
            p.display_type_rich = lambda ctx, shown=shown: shown
            p._hands_data_style = True
    return params


class Command(TyperCommand):
    """A command in the house style: usage ``[OPTIONS] DATASET [TAKE]``, no type column."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_types(super().get_params(ctx))

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for p in self.get_params(ctx):
            if p.param_type_name != "argument" or getattr(p, "hidden", False):
                continue
            name = (p.metavar or p.name.upper()) + ("..." if p.nargs != 1 else "")
            pieces.append(name if p.required else f"[{name}]")
        return pieces


#: The order of the command list: the workflow, from a synthetic or recorded session to a
#: trained model (a command not named here follows, alphabetically).
WORKFLOW = (
    "synth", "convert", "merge", "verify", "sync-report", "export-mcap", "snapshot", "render",
    "stats", "split", "export-lerobot", "train-reference", "evaluate", "schemas",
)


class Group(TyperGroup):
    """The top-level group in the house style (no type column; commands in workflow order)."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _plain_types(super().get_params(ctx))

    def list_commands(self, ctx: Any) -> list[str]:
        names = super().list_commands(ctx)
        rank = {n: i for i, n in enumerate(WORKFLOW)}
        return sorted(names, key=lambda n: (rank.get(n, len(WORKFLOW)), n))


def short_help(doc: str | None) -> str | None:
    """A command's line in the command list: the first sentence of its docstring, on one line
    (the list would otherwise keep the docstring's line breaks, mid-phrase)."""
    if not doc:
        return None
    first = " ".join(doc.strip().split("\n\n")[0].split())
    end = first.find(". ")
    return first if end < 0 else first[: end + 1]


class _App(typer.Typer):
    """A Typer app whose commands are :class:`Command` unless they name another class, each
    with its :func:`short_help` in the command list unless it gives one."""

    def command(self, name: str | None = None, *, cls: type[TyperCommand] | None = None,
                **kwargs: Any) -> Callable[[F], F]:
        def register(fn: F) -> F:
            given = {"short_help": short_help(fn.__doc__), **kwargs}
            return super(_App, self).command(name, cls=cls or Command, **given)(fn)

        return register


app = _App(
    name="hands-data",
    help="Tools for the 3HANDS handover dataset (CHI 2025): Captury exports in, typed Parquet "
    "out. `hands-data COMMAND -h` shows a command's options.",
    cls=Group,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


# --- words --------------------------------------------------------------------------------------
def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 take"``, ``"3 takes"`` (``many``: the plural when it is not ``word + "s"``)."""
    return f"{n} {word if n == 1 else many or word + 's'}"


# --- progress -----------------------------------------------------------------------------------
class _Eta(TimeRemainingColumn):
    """``eta 0:01:23``: the time remaining, labelled, in one column (so that it is never split)."""

    def render(self, task: Any) -> Text:
        return Text("eta ") + super().render(task)


def progress_bar(command: str) -> Progress:
    """The progress bar of a long command (on stderr): its name, bar, done/total, time elapsed
    and remaining, and a line of text per update. Prefer :class:`Bar`, drawn only once work
    starts."""
    def fixed(width: int) -> Column:  # the name, counts and times keep their width; the text gives way
        return Column(no_wrap=True, min_width=width)

    return Progress(
        TextColumn(f"[bold]{escape(command)}[/]", table_column=fixed(len(command))),
        BarColumn(bar_width=12, table_column=fixed(12)), MofNCompleteColumn(table_column=fixed(9)),
        TimeElapsedColumn(table_column=fixed(7)), _Eta(table_column=fixed(11)),
        TextColumn("{task.description}", table_column=Column(ratio=1, no_wrap=True, overflow="ellipsis")),
        console=console, transient=False,
    )


class Bar:
    """A command's progress bar (:func:`progress_bar`) drawn from its first update, so that
    an error found before any work (a bad argument, a missing folder) draws no empty bar.

    >>> with Bar("convert") as bar:
    ...     bar.update(total=10)                  # draws it
    ...     bar.update(advance=1, description="ok P01-P02_mount-mic")
    """

    def __init__(self, command: str) -> None:
        self._progress = progress_bar(command)
        self._task: Any = None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._task is not None:
            self._progress.stop()

    def update(self, *, total: float | None = None, completed: float | None = None,
               advance: float | None = None, description: str | None = None) -> None:
        """Set the total, the count done (or ``advance`` it) and the line of text (plain text,
        not markup)."""
        if self._task is None:
            self._progress.start()
            self._task = self._progress.add_task("", total=total)
        # rich's update leaves each field that is None as it was
        self._progress.update(self._task, total=total, completed=completed, advance=advance,
                              description=escape(printable(description, 120)) if description is not None else None)


# --- errors and notes ---------------------------------------------------------------------------
#: The CLI's hint for each library ``remedy`` (see ``hands_data.errors.Remedy``).
REMEDY_HINTS = {"force": "pass --force to go ahead", "lenient": "--lenient accepts this"}


def remedy_hint(remedy: str | None, hints: dict[str, str] | None = None) -> str | None:
    """The CLI's hint for a library ``remedy`` (``hints`` overriding :data:`REMEDY_HINTS`)."""
    return {**REMEDY_HINTS, **(hints or {})}.get(remedy or "")


def error_line(e: HandsDataError, hints: dict[str, str] | None = None) -> str:
    """The message of a library error, with the CLI's hint for its remedy (if any), safe to
    print: control characters from the data escaped, at most a few thousand characters, one
    line (:func:`hands_data.errors.printable`)."""
    hint = remedy_hint(e.remedy, hints)
    if isinstance(e, SplitLeakageError) and e.suggested_test:
        hint = f"--test {','.join(e.suggested_test)} holds out those couples whole"
    return printable(f"{e} ({hint})" if hint else str(e), _MAX_ERROR_CHARS)


#: The longest error line the CLI prints (a message quoting a huge value is cut).
_MAX_ERROR_CHARS = 2000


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

        return wrapper  # type: ignore[return-value]  # functools.wraps: the same signature as fn (an F)

    return wrap(fn) if fn is not None else wrap


def print_lines(label: str, style: str, lines: Iterable[tuple[str, str]], *, limit: int = 20,
                more: str = "") -> int:
    """Print ``label subject: text`` per line (plain text safe to print, the label styled), at most
    ``limit`` of them, then how many more and where they are (``more``); returns the count."""
    items: Sequence[tuple[str, str]] = list(lines)
    for subject, text in items[:limit]:
        console.print(f"[{style}]{label}[/] {escape(printable(subject, 200))}: "
                      f"{escape(printable(text, _MAX_ERROR_CHARS))}", highlight=False, soft_wrap=True)
    if len(items) > limit:
        console.print(f"… and {len(items) - limit} more{f' ({more})' if more else ''}", highlight=False)
    return len(items)


def deprecated_option(old: str, new: str) -> None:
    """Say on stderr that option ``old`` is deprecated in favour of ``new``."""
    console.print(f"[yellow]note:[/] {old} is deprecated and goes in the next release; use {new}",
                  highlight=False)


# --- the app ------------------------------------------------------------------------------------
def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"hands-data {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log details."),
    version: bool = typer.Option(False, "--version", callback=_show_version, is_eager=True,
                                 help="Show the version and exit."),
) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
