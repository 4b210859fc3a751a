"""`hands-data export-mcap` and `hands-data snapshot`."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.markup import escape

from .app import EXIT_PARTIAL, app, console, handle_errors, progress_bar

if TYPE_CHECKING:
    from hands_data.export.mcap import McapSummary


@app.command("export-mcap")
@handle_errors
def export_mcap_command(
    out: Path = typer.Argument(..., help="A dataset folder written by `hands-data convert`."),
    take: list[str] | None = typer.Option(None, "--take", "-t", help="Take id to export (repeatable; default: all)."),
    force: bool = typer.Option(False, help="Replace existing MCAP files."),
    audio: bool = typer.Option(True, help="Include /audio when the take has audio and a sync result."),
    compression: str = typer.Option("zstd", help="Chunk compression: zstd, lz4 or none."),
) -> None:
    """Write OUT/mcap/<take_id>.mcap for Foxglove (skeletons, /tf, handovers, transcript, audio)."""
    from hands_data.dataset_exports import export_dataset_mcap

    if compression not in ("zstd", "lz4", "none"):
        raise typer.BadParameter(f"compression must be zstd, lz4 or none, got {compression!r}")
    t0 = time.perf_counter()
    with progress_bar("export-mcap") as bar:
        task = bar.add_task("", total=None)

        def on_start(n: int) -> None:
            bar.update(task, total=n)

        def on_take(take_id: str, summary: McapSummary | None) -> None:
            done = "failed" if summary is None else f"{summary.size_bytes / 1e6:.1f} MB"
            bar.update(task, advance=1, description=f"{take_id} ({done})")

        report = export_dataset_mcap(
            out, take or None, overwrite=force, audio=audio, compression=compression,  # type: ignore[arg-type]
            on_start=on_start, on_take=on_take,
        )
    size = sum(s.size_bytes for s in report.written)
    console.print(
        f"{len(report.written)} MCAP files ({size / 1e6:.1f} MB), {len(report.failed)} failed "
        f"in {time.perf_counter() - t0:.1f} s -> {escape(str(out / 'mcap'))}"
    )
    for take_id, error in report.failed:
        console.print(f"[red]failed[/] {take_id}: {escape(error)}", highlight=False, soft_wrap=True)
    if not report.ok:
        raise typer.Exit(EXIT_PARTIAL)


@app.command("snapshot")
@handle_errors
def snapshot_command(
    out: Path = typer.Argument(..., help="A dataset folder written by `hands-data convert`."),
    take: str | None = typer.Argument(None, help="Take id (not with --rot)."),
    frame: int = typer.Option(0, "--frame", "-f", help="Frame to show (0-based)."),
    rot: bool = typer.Option(False, "--rot", help="Write every region of transfer as a point cloud instead."),
    output: Path = typer.Option(..., "--output", "-o", help="File to write: .glb (or .ply with --rot)."),
    force: bool = typer.Option(False, help="Replace an existing file."),
) -> None:
    """Write a GLB of both skeletons at a frame, or (--rot) the dataset's regions of transfer."""
    from hands_data.dataset import open_dataset
    from hands_data.dataset_exports import dataset_actors, write_dataset_rot_cloud
    from hands_data.export.glb import write_snapshot_glb

    ds = open_dataset(out)
    if rot:
        if take is not None:
            raise typer.BadParameter("give either TAKE (skeleton snapshot) or --rot, not both")
        n = write_dataset_rot_cloud(ds, output, overwrite=force)
        console.print(f"{n} regions of transfer -> {escape(str(output))}")
        return
    if take is None:
        raise typer.BadParameter("TAKE is required (or --rot for the regions of transfer)")
    if output.suffix.lower() != ".glb":
        raise typer.BadParameter(f"a skeleton snapshot is written as .glb, got {output.name!r}")
    write_snapshot_glb(dataset_actors(ds, take), output, frame, overwrite=force, take_id=take)
    console.print(f"{take} frame {frame} -> {escape(str(output))}")
