"""`hands-data export-lerobot`: a converted dataset as a LeRobot v3.0 dataset."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from .app import Bar, app, console, handle_errors, plural


@app.command("export-lerobot")
@handle_errors
def export_lerobot_command(
    dataset: Path = typer.Argument(..., metavar="DATASET",
                                   help="A dataset folder written by `hands-data convert` (not modified)."),
    out: Path = typer.Option(..., "--out", "-o", metavar="FOLDER", help="Folder of the LeRobot dataset to write."),
    split: str | None = typer.Option(None, "--split", metavar="SPLIT",
                                     help="A split of the dataset (its name under DATASET/splits/, "
                                          "or a split folder): train episodes first, statistics "
                                          "from them only."),
    joints: str = typer.Option("body", "--joints", metavar="JOINTS",
                               help="The primary's joints: body (29), all (69) or a file with one joint "
                                    "name per line."),
    state: str = typer.Option("positions,robot-arm", "--state", metavar="PARTS",
                              help="Parts of observation.state: positions, rot6d, "
                                   "robot-arm (comma-separated)."),
    action: str = typer.Option("position", "--action", metavar="ACTION",
                               help="position (the robot participant's right hand at t+1) or delta "
                                    "(its displacement from t to t+1)."),
    force: bool = typer.Option(False, "--force",
                               help="Replace a LeRobot dataset that export-lerobot wrote at --out "
                                    "(never another folder)."),
) -> None:
    """Write a LeRobot v3.0 dataset: one episode per take, action = the third arm's next position."""
    from hands_data.lerobot import export_lerobot

    t0 = time.perf_counter()
    with Bar("export-lerobot") as bar:

        def on_progress(done: int, total: int, what: str) -> None:
            bar.update(completed=done, total=total, description=what)

        made = export_lerobot(
            dataset, out, split=split, joints=joints if joints in ("body", "all") else Path(joints),
            state=state, action=action, force=force, progress=on_progress,
        )
    info = made.info
    console.print(
        f"{plural(made.episodes, 'episode')}, {plural(made.frames, 'frame')}, "
        f"{plural(info.total_tasks, 'task')}, splits {info.splits} "
        f"in {time.perf_counter() - t0:.1f} s -> {escape(str(out))} ({made.size_bytes / 1e6:.1f} MB, "
        f"{plural(len(made.data_files), 'data file')})",
        highlight=False, soft_wrap=True,
    )
    if info.hands_data.split is None:
        console.print(f"[yellow]note:[/] {escape(info.hands_data.stats.note)}", highlight=False, soft_wrap=True)
