"""`hands-data verify`: every file of a converted dataset against its manifest."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from .app import EXIT_PARTIAL, Bar, app, console, handle_errors, plural


@app.command("verify")
@handle_errors
def verify_command(
    out: Path = typer.Argument(..., metavar="DATASET", help="A dataset folder written by `hands-data convert`."),
    threads: int = typer.Option(2, "--threads", min=1, metavar="N", help="Files hashed at once."),
) -> None:
    """Hash every file dataset.json lists and compare; name what differs (exit 1), what is
    missing, and files it does not list."""
    from hands_data.errors import DatasetError, DatasetLockedError
    from hands_data.integrity import listed_files, read_manifest, verify_dataset
    from hands_data.locking import lock_is_held, read_holder

    manifest = read_manifest(out)
    if manifest is None:
        raise DatasetError(f"{out}: no dataset.json; not a converted dataset", path=out)
    if lock_is_held(out):  # its files are changing: differences would mean nothing
        raise DatasetLockedError(out, read_holder(out))
    files = listed_files(manifest)
    t0 = time.perf_counter()
    with Bar("verify") as bar:

        def on_file(rel: str, size: int) -> None:
            bar.update(total=len(files), advance=1, description=rel)

        problems = verify_dataset(out, manifest, threads=threads, on_file=on_file)
    dt = time.perf_counter() - t0
    for rel, what in problems:
        console.print(f"[red]differs[/] {escape(rel)}: {escape(what)}", highlight=False, soft_wrap=True)
    total = sum(f.size for f in files.values())
    console.print(f"{plural(len(files), 'file')} ({total / 1e6:.1f} MB) hashed in {dt:.1f} s: "
                  f"{plural(len(problems), 'problem')} -> {escape(str(out))}", highlight=False)
    if problems:
        raise typer.Exit(EXIT_PARTIAL)
