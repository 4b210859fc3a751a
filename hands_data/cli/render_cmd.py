"""`hands-data render`: a GIF or MP4 of a take (both skeletons, the handover phases, the transcript)."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from .app import Bar, app, console, handle_errors


@app.command("render")
@handle_errors
def render_command(
    dataset: Path = typer.Argument(..., metavar="DATASET", help="A dataset folder written by `hands-data convert`."),
    take: str = typer.Argument(..., metavar="TAKE", help="Take id, e.g. P01-P02_mount-mic."),
    out: Path = typer.Option(..., "--out", "-o", metavar="FILE",
                             help="File to write: .gif, or .mp4 (needs ffmpeg)."),
    fps: float | None = typer.Option(None, "--fps", metavar="N",
                                     help="Frames per second, at most the take's rate (default: the take's rate, "
                                          "25); fewer skip frames, the speed stays the same."),
    size: str = typer.Option("640x480", "--size", metavar="WxH", help="Width and height in pixels."),
    start: str | None = typer.Option(None, "--start", metavar="T",
                                     help="Where to begin: seconds (12.5 or 12.5s) or a frame (300f)."),
    end: str | None = typer.Option(None, "--end", metavar="T",
                                   help="Where to stop (included), as --start (default: the take's end)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing file."),
) -> None:
    """Draw a take from a fixed camera: both skeletons on the floor, the robot participant's
    arm coloured by handover phase with a caption, the transfer marked, the utterances as
    subtitles and a timeline (matplotlib, from the plots extra)."""
    from hands_data.stats.render import parse_moment, parse_size, render_take

    def parsed(value: str | None, flag: str):  # Moment | None, imported lazily
        if value is None:
            return None
        try:
            return parse_moment(value)
        except ValueError as e:
            raise typer.BadParameter(str(e), param_hint=f"'{flag}'") from None

    try:
        pixels = parse_size(size)
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="'--size'") from None
    begin, stop = parsed(start, "--start"), parsed(end, "--end")
    t0 = time.perf_counter()
    with Bar("render") as bar:
        result = render_take(dataset, take, out, fps=fps, size=pixels, start=begin, end=stop, force=force,
                             progress=lambda done, total: bar.update(completed=done, total=total))
    plan = result.plan
    span = f"{plan.frames[0] / plan.rate_hz:.2f}-{plan.frames[-1] / plan.rate_hz:.2f} s"
    console.print(
        f"{escape(take)} ({span}) -> {escape(str(out))}: {result.n_frames} frames at {plan.fps:g} fps, "
        f"{pixels[0]}x{pixels[1]}, {result.size_bytes / 1e6:.2f} MB in {time.perf_counter() - t0:.1f} s",
        highlight=False, soft_wrap=True,
    )
