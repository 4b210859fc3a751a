"""`hands-data synth`: a synthetic Captury-like session."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from .app import app, console, handle_errors, progress_bar


@app.command("synth")
@handle_errors(hints={"force": "pass --overwrite to write into it"})
def synth_command(
    out: Path = typer.Argument(..., help="Export folder to create."),
    pairings: int = typer.Option(12, min=1, help="Participant pairings (6 couples x 2 role orders = 12)."),
    activities: int = typer.Option(13, min=1, max=13, help="Activities per pairing (12 + neutral)."),
    seed: int = typer.Option(0, help="Random seed (same seed, same bytes)."),
    format: str = typer.Option("bvh", "--format", help="Motion files: bvh, fbx or both."),
    audio_rate: int = typer.Option(48000, help="Audio sample rate (Hz)."),
    workers: int = typer.Option(0, "--workers", "-j", help="Worker processes (0: all cores)."),
    overwrite: bool = typer.Option(False, help="Write into a non-empty folder."),
) -> None:
    """Generate a complete synthetic export folder (motion, audio, annotations, transcripts, truth)."""
    from hands_data.synth import generate_session

    if format not in ("bvh", "fbx", "both"):
        raise typer.BadParameter(f"format must be bvh, fbx or both, got {format!r}")
    with progress_bar("synth") as bar:
        task = bar.add_task("", total=None)

        def on_progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        summary = generate_session(
            out, pairings=pairings, activities=activities, seed=seed, format=format,  # type: ignore[arg-type]
            audio_rate=audio_rate, overwrite=overwrite, progress=on_progress,
            workers=workers or None,
        )
    console.print(f"{len(summary.take_ids)} takes -> {escape(str(out))}")
