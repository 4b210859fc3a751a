"""`hands-data convert` and `hands-data merge`."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from hands_data.conventions import CLAP_WINDOW_S

from .app import EXIT_PARTIAL, app, console, handle_errors, progress_bar


def _parse_shard(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise typer.BadParameter(f"expected i/n such as 0/4, got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise typer.BadParameter(f"expected 0 <= i < n, got {text!r}")
    return i, n


@app.command("convert")
@handle_errors
def convert_command(
    src: Path = typer.Argument(..., help="Export folder (documented layout or index file) or one BVH/FBX file."),
    out: Path = typer.Option(..., "--out", "-o", help="Dataset folder to write."),
    workers: int = typer.Option(0, "--workers", "-j", help="Worker processes (0: all cores)."),
    unit: str = typer.Option("auto", help="Length unit of the sources: auto, m, cm or mm."),
    lenient: bool = typer.Option(False, help="Accept recoverable problems (recorded in the notes)."),
    mcap: bool = typer.Option(False, "--mcap", help="Also write mcap/<take>.mcap for Foxglove."),
    clap_window: float = typer.Option(
        CLAP_WINDOW_S, min=0, help="Seconds at each end of the audio searched for claps (0: the whole track)."
    ),
    shard: str | None = typer.Option(None, help="Convert only shard i of n (i/n), for cluster array jobs."),
    force: bool = typer.Option(False, help="Write into a non-empty folder or replace another dataset."),
) -> None:
    """Convert Captury exports into typed Parquet (+ manifest, skeletons, dataset card)."""
    from hands_data.conversion import convert

    if unit not in ("auto", "m", "cm", "mm"):
        raise typer.BadParameter(f"unit must be auto, m, cm or mm, got {unit!r}")
    t0 = time.perf_counter()
    with progress_bar("convert") as bar:
        task = bar.add_task("", total=None)

        def on_discovered(n: int) -> None:
            bar.update(task, total=n)

        def on_progress(status: str, take_id: str) -> None:
            bar.update(task, advance=1, description=f"{status} {take_id}")

        report = convert(
            src, out, workers=workers or None, unit=unit, lenient=lenient, mcap=mcap,
            clap_window_s=clap_window or None,
            shard=_parse_shard(shard), force=force, progress=on_progress,
            on_discovered=on_discovered,
        )
    dt = time.perf_counter() - t0
    m = report.manifest
    console.print(
        f"{len(report.converted)} converted, {len(report.skipped)} unchanged, "
        f"{len(report.failed)} failed in {dt:.1f} s -> {escape(str(out))} "
        f"({m.counts['frames'] if m else 0} actor-frames)"
    )
    for f in report.failed:
        console.print(f"[red]failed[/] {f.take_id}: {escape(f.error)}", highlight=False, soft_wrap=True)
    if not report.ok:
        raise typer.Exit(EXIT_PARTIAL)


@app.command("merge")
@handle_errors
def merge_command(
    shards: list[Path] = typer.Argument(..., help="Dataset folders written with --shard i/n."),
    out: Path = typer.Option(..., "--out", "-o", help="Merged dataset folder."),
    force: bool = typer.Option(False, help="Merge into a non-empty folder."),
) -> None:
    """Merge sharded conversions into one dataset (equal to one unsharded run)."""
    from hands_data.conversion import merge

    m = merge(shards, out, force=force)
    console.print(f"merged {len(shards)} shards: {m.counts['takes']} takes -> {escape(str(out))}")
