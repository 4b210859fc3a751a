"""`hands-data schemas`: write or check the generated schemas."""

from __future__ import annotations

import filecmp
import tempfile
from pathlib import Path

import typer
from rich.markup import escape

from .app import EXIT_ERROR, app, console, handle_errors


@app.command("schemas")
@handle_errors
def schemas_command(
    outdir: Path = typer.Argument(Path("schemas"), metavar="FOLDER", help="Folder to write into."),
    check: bool = typer.Option(False, "--check", help="Only check that FOLDER is up to date."),
    force: bool = typer.Option(False, "--force",
                               help="Replace schema files that differ (edited, or of another version)."),
) -> None:
    """Write JSON Schemas of the data model, the Captury-69 profile and the Parquet layouts."""
    from hands_data.schema_files import write_schemas

    if not check:
        written = write_schemas(outdir, force=force)
        for p in written:
            console.print(escape(str(p)))
        if not written:
            console.print(f"{escape(str(outdir))}: up to date, nothing written")
        return
    with tempfile.TemporaryDirectory() as tmp:
        rel = [p.relative_to(tmp) for p in write_schemas(tmp)]
        stale = [
            str(r) for r in rel
            if not (outdir / r).is_file() or not filecmp.cmp(Path(tmp) / r, outdir / r, shallow=False)
        ]
    if stale:
        console.print(f"[red]stale schemas in {escape(str(outdir))}:[/] {escape(', '.join(stale))}; "
                      "run `hands-data schemas FOLDER --force`")
        raise typer.Exit(EXIT_ERROR)
    console.print(f"{escape(str(outdir))}: up to date")
