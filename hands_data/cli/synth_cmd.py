"""`hands-data synth`: a synthetic Captury-like session."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from .app import Bar, app, console, deprecated_option, handle_errors, plural


@app.command("synth")
@handle_errors(hints={"force": "pass --force to write into it"})
def synth_command(
    out: Path = typer.Argument(..., metavar="FOLDER", help="Export folder to create."),
    pairings: int = typer.Option(12, "--pairings", min=1, metavar="N",
                                 help="Participant pairings (6 couples x 2 role orders = 12)."),
    activities: int = typer.Option(13, "--activities", min=1, max=13, metavar="N",
                                   help="Activities per pairing (12 + neutral)."),
    seed: int = typer.Option(0, "--seed", metavar="N", help="Random seed (same seed, same bytes)."),
    format: str = typer.Option("bvh", "--format", metavar="FORMAT", help="Motion files: bvh, fbx or both."),
    audio_rate: int = typer.Option(48000, "--audio-rate", metavar="HZ", help="Audio sample rate (Hz)."),
    workers: int = typer.Option(0, "--workers", "-j", metavar="N", help="Worker processes (0: all cores)."),
    force: bool = typer.Option(False, "--force",
                               help="Write into a non-empty folder (the takes a session.json there lists "
                                    "are removed first)."),
    overwrite: bool = typer.Option(False, "--overwrite", hidden=True, help="Deprecated: --force."),
) -> None:
    """Generate a complete synthetic export folder (motion, audio, annotations, transcripts, truth)."""
    from hands_data.synth import generate_session

    if format not in ("bvh", "fbx", "both"):
        raise typer.BadParameter(f"format must be bvh, fbx or both, got {format!r}", param_hint="'--format'")
    if overwrite:
        deprecated_option("--overwrite", "--force")
    with Bar("synth") as bar:

        def on_progress(done: int, total: int) -> None:
            bar.update(completed=done, total=total)

        summary = generate_session(
            out, pairings=pairings, activities=activities, seed=seed, format=format,  # type: ignore[arg-type]  # format: a str, checked against the Literal above
            audio_rate=audio_rate, overwrite=force or overwrite, progress=on_progress,
            workers=workers or None,
        )
    console.print(f"{plural(len(summary.take_ids), 'take')} -> {escape(str(out))}", highlight=False,
                  soft_wrap=True)
