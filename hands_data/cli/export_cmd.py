"""`hands-data export-mcap` and `hands-data snapshot`."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.markup import escape

from .app import EXIT_PARTIAL, Bar, app, console, deprecated_option, handle_errors, plural

if TYPE_CHECKING:
    from hands_data.export.mcap import McapSummary


@app.command("export-mcap")
@handle_errors
def export_mcap_command(
    dataset: Path = typer.Argument(..., metavar="DATASET", help="A dataset folder written by `hands-data convert`."),
    take: list[str] | None = typer.Option(None, "--take", "-t", metavar="TAKE",
                                          help="Take id to export (repeatable; default: all)."),
    force: bool = typer.Option(False, "--force", help="Replace existing MCAP files."),
    no_audio: bool = typer.Option(False, "--no-audio",
                                  help="Leave out /audio (included when the take has audio and a sync result)."),
    compression: str = typer.Option("zstd", "--compression", metavar="CODEC",
                                    help="Chunk compression: zstd, lz4 or none."),
) -> None:
    """Write DATASET/mcap/<take_id>.mcap for Foxglove (skeletons, /tf, handovers, transcript, audio)."""
    from hands_data.export.from_dataset import export_dataset_mcap

    if compression not in ("zstd", "lz4", "none"):
        raise typer.BadParameter(f"compression must be zstd, lz4 or none, got {compression!r}",
                                 param_hint="'--compression'")
    t0 = time.perf_counter()
    with Bar("export-mcap") as bar:

        def on_start(n: int) -> None:
            bar.update(total=n)

        def on_take(take_id: str, summary: McapSummary | None) -> None:
            done = "failed" if summary is None else f"{summary.size_bytes / 1e6:.1f} MB"
            bar.update(advance=1, description=f"{take_id} ({done})")

        report = export_dataset_mcap(
            dataset, take or None, overwrite=force, audio=not no_audio, compression=compression,  # type: ignore[arg-type]  # compression: a str, checked against the Literal above
            on_start=on_start, on_take=on_take,
        )
    size = sum(s.size_bytes for s in report.written)
    console.print(
        f"{plural(len(report.written), 'MCAP file')} ({size / 1e6:.1f} MB), {len(report.failed)} failed "
        f"in {time.perf_counter() - t0:.1f} s -> {escape(str(dataset / 'mcap'))}", highlight=False,
        soft_wrap=True,
    )
    for take_id, error in report.failed:
        console.print(f"[red]failed[/] {take_id}: {escape(error)}", highlight=False, soft_wrap=True)
    if not report.ok:
        raise typer.Exit(EXIT_PARTIAL)


@app.command("snapshot")
@handle_errors
def snapshot_command(
    dataset: Path = typer.Argument(..., metavar="DATASET", help="A dataset folder written by `hands-data convert`."),
    take: str | None = typer.Argument(None, metavar="TAKE", help="Take id (not with --rot)."),
    frame: int = typer.Option(0, "--frame", "-f", metavar="N", help="Frame to show (0-based)."),
    rot: bool = typer.Option(False, "--rot", help="Write every region of transfer as a point cloud instead."),
    out: Path | None = typer.Option(None, "--out", "-o", metavar="FILE",
                                    help="File to write (required): .glb, or .ply with --rot."),
    output: Path | None = typer.Option(None, "--output", hidden=True, help="Deprecated: --out."),
    force: bool = typer.Option(False, "--force", help="Replace an existing file."),
) -> None:
    """Write a GLB of both skeletons at a frame, or (--rot) the dataset's regions of transfer."""
    from hands_data.export.from_dataset import dataset_actors, write_dataset_rot_cloud
    from hands_data.export.glb import write_snapshot_glb
    from hands_data.store.dataset import open_dataset

    if output is not None:
        deprecated_option("--output", "--out (-o)")
        if out is not None:
            raise typer.BadParameter("give --out only (--output is its deprecated name)", param_hint="'--out'")
        out = output
    if out is None:
        raise typer.BadParameter("the file to write is required", param_hint="'--out' / '-o'")
    if rot and take is not None:
        raise typer.BadParameter("give either TAKE (skeleton snapshot) or --rot, not both")
    if not rot and take is None:
        raise typer.BadParameter("TAKE is required (or --rot for the regions of transfer)")
    if not rot and out.suffix.lower() != ".glb":
        raise typer.BadParameter(f"a skeleton snapshot is written as .glb, got {out.name!r}", param_hint="'--out'")
    ds = open_dataset(dataset)
    if rot:
        n = write_dataset_rot_cloud(ds, out, overwrite=force)
        console.print(f"{plural(n, 'region')} of transfer -> {escape(str(out))}", highlight=False, soft_wrap=True)
        return
    assert take is not None
    write_snapshot_glb(dataset_actors(ds, take), out, frame, overwrite=force, take_id=take)
    console.print(f"{escape(take)} frame {frame} -> {escape(str(out))}", highlight=False, soft_wrap=True)
