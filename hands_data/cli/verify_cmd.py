"""`hands-data verify`: every file of a converted dataset against its manifest, or whether a
hands-data output (a stats report, a LeRobot export, a run) is up to date with its dataset."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from .app import EXIT_PARTIAL, Bar, app, console, handle_errors, plural


@app.command("verify")
@handle_errors
def verify_command(
    out: Path = typer.Argument(..., metavar="FOLDER", help="A dataset folder written by `hands-data convert`, "
                               "or an output of hands-data (a stats report, a LeRobot export, a run)."),
    threads: int = typer.Option(2, "--threads", min=1, metavar="N", help="Files hashed at once."),
) -> None:
    """Hash every file dataset.json lists and compare; name what differs (exit 1), what is
    missing, files it does not list, takes or files it lists twice, and what the readers'
    checks refuse. Given an output of hands-data, say whether the dataset it was made from
    has changed since (exit 1 when it has, or cannot be read)."""
    from hands_data.errors import DatasetError, printable
    from hands_data.store.integrity import listed_files, read_manifest, verify_dataset
    from hands_data.store.locking import reader_lock
    from hands_data.store.outputs import MARKER_NAME, output_status

    manifest = read_manifest(out)
    if manifest is None:
        status = output_status(out)
        if status is None:
            raise DatasetError(f"{out}: no dataset.json and no {MARKER_NAME}; neither a converted dataset "
                               "nor an output of hands-data", path=out)
        console.print(f"{escape(printable(str(out)))}: {escape(printable(status.describe()))}",
                      highlight=False, soft_wrap=True)
        if status.stale or (status.stale is None and status.dataset is not None):
            raise typer.Exit(EXIT_PARTIAL)
        return
    files = listed_files(manifest)
    t0 = time.perf_counter()
    with reader_lock(out, "verify"), Bar("verify") as bar:  # no writer changes the files meanwhile

        def on_file(rel: str, size: int) -> None:
            bar.update(total=len(files), advance=1, description=rel)

        problems = verify_dataset(out, manifest, threads=threads, on_file=on_file)
        invalid = None if problems else _readers_refusal(out)
    dt = time.perf_counter() - t0
    for rel, what in problems:
        console.print(f"[red]differs[/] {escape(rel)}: {escape(what)}", highlight=False, soft_wrap=True)
    if invalid is not None:
        console.print(f"[red]invalid[/] {escape(invalid)}", highlight=False, soft_wrap=True)
    total = sum(f.size for f in files.values())
    n = len(problems) + (invalid is not None)
    console.print(f"{plural(len(files), 'file')} ({total / 1e6:.1f} MB) hashed in {dt:.1f} s: "
                  f"{plural(n, 'problem')} -> {escape(str(out))}", highlight=False)
    if n:
        raise typer.Exit(EXIT_PARTIAL)


def _readers_refusal(out: Path) -> str | None:
    """What :func:`hands_data.store.checks.check_dataset` (every reader's checks) refuses in
    a dataset whose files are what its manifest says, or ``None``."""
    from hands_data.errors import DatasetError, printable
    from hands_data.store.checks import check_dataset
    from hands_data.store.dataset import open_dataset

    try:
        check_dataset(open_dataset(out))
    except DatasetError as e:
        return printable(str(e))
    return None
