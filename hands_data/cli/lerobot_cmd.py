"""`hands-data export-lerobot`: a converted dataset as a LeRobot v3.0 dataset."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from .app import app, console, handle_errors, progress_bar


@app.command("export-lerobot")
@handle_errors
def export_lerobot_command(
    dataset: Path = typer.Argument(..., help="A dataset folder written by `hands-data convert` (not modified)."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder of the LeRobot dataset to write."),
    split: str | None = typer.Option(None, "--split", help="A split of the dataset (its name under DATASET/splits/, "
                                                           "or a split folder): train episodes first, statistics "
                                                           "from them only."),
    joints: str = typer.Option("body", help="The primary's joints: body (29), all (69) or a file with one joint "
                                            "name per line."),
    state: str = typer.Option("positions,robot-arm", help="Parts of observation.state: positions, rot6d, "
                                                          "robot-arm (comma-separated)."),
    action: str = typer.Option("position", help="position (the robot participant's right hand at t+1) or delta "
                                                "(its displacement from t to t+1)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing LeRobot dataset at --out."),
) -> None:
    """Write a LeRobot v3.0 dataset: one episode per take, action = the third arm's next position."""
    from hands_data.lerobot import export_lerobot

    t0 = time.perf_counter()
    with progress_bar("export-lerobot") as bar:
        task = bar.add_task("", total=None)

        def on_progress(done: int, total: int, what: str) -> None:
            bar.update(task, completed=done, total=total, description=escape(what))

        made = export_lerobot(
            dataset, out, split=split, joints=joints if joints in ("body", "all") else Path(joints),
            state=state, action=action, force=force, progress=on_progress,
        )
    info = made.info
    console.print(
        f"{made.episodes} episodes, {made.frames} frames, {info.total_tasks} tasks, splits {info.splits} "
        f"in {time.perf_counter() - t0:.1f} s -> {escape(str(out))} ({made.size_bytes / 1e6:.1f} MB, "
        f"{len(made.data_files)} data file{'s' if len(made.data_files) != 1 else ''})",
        highlight=False, soft_wrap=True,
    )
    if info.hands_data.split is None:
        console.print(f"[yellow]note:[/] {escape(info.hands_data.stats.note)}", highlight=False, soft_wrap=True)
