"""`hands-data split`: leak-free windows of a converted dataset, split by participant."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.markup import escape

from hands_data.domain.conventions import TASKS
from hands_data.errors import OutputExistsError, StaleSplitError

from .app import EXIT_ERROR, Bar, app, console, handle_errors


def _list(text: str | None) -> list[str] | None:
    if text is None:
        return None
    items = [x.strip() for x in text.split(",") if x.strip()]
    if not items:
        raise typer.BadParameter(f"expected a comma-separated list, got {text!r}")
    return items


def _counts(windows: dict[str, int]) -> str:
    """``trajectory 120, rot 30, timing 140``: windows per task."""
    return ", ".join(f"{escape(task)} {n}" for task, n in windows.items())


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


@app.command("split")
@handle_errors
def split_command(
    dataset: Path = typer.Argument(..., metavar="DATASET",
                                   help="Converted dataset folder; the split goes to DATASET/splits/NAME."),
    name: str = typer.Option(..., "--name", metavar="NAME", help="Name of the split."),
    scheme: str = typer.Option("couple", "--scheme", metavar="SCHEME",
                               help="couple (whole couples held out), paper (one pairing per test couple, "
                                    "the reversed one unused) or explicit (--test)."),
    test: str | None = typer.Option(None, "--test", metavar="IDS",
                                    help="Test participants, e.g. P03,P04 (explicit scheme)."),
    test_couples: int | None = typer.Option(
        None, "--test-couples", metavar="N",
        help="Couples held out for test (couple and paper schemes); default: about a sixth of the couples, "
             "at least 1, fewer than train keeps."),
    folds: int | None = typer.Option(None, "--folds", metavar="K",
                                     help="Leave-k-couples-out folds, written to NAME/fold-<i>/."),
    seed: int = typer.Option(0, "--seed", metavar="N",
                             help="Seed that draws the test couples (same seed, same bytes)."),
    tasks: str = typer.Option(",".join(TASKS), "--tasks", metavar="TASKS", help="Tasks to make windows for."),
    joints: str = typer.Option("body", "--joints", metavar="JOINTS",
                               help="body (29 joints), all (69) or a file with one joint name per line."),
    window: int = typer.Option(25, "--window", metavar="T", help="T: frames of history (and future, for trajectory)."),
    stride: int = typer.Option(1, "--stride", metavar="N", help="Frames between consecutive windows."),
    rollout: int = typer.Option(10, "--rollout", metavar="L",
                                help="l: autoregressive steps every trajectory window must support."),
    std_floor: float = typer.Option(1e-5, "--std-floor", metavar="STD",
                                    help="A training std below this is not scaled (stored as 1)."),
    materialize: bool = typer.Option(False, "--materialize", help="Also write memory-mappable float32 arrays."),
    force: bool = typer.Option(False, "--force", help="Replace an existing split of this name."),
) -> None:
    """Split a converted dataset by participant into windows, labels and train-only statistics."""
    from hands_data.split import make_split

    t0 = time.perf_counter()
    try:
        with Bar("split") as bar:

            def on_progress(done: int, total: int, what: str) -> None:
                bar.update(completed=done, total=total, description=what)

            made = make_split(
                dataset, name, scheme=scheme, seed=seed, test_couples=test_couples,
                test_participants=_list(test), folds=folds, tasks=_list(tasks) or [],
                joints=joints if joints in ("body", "all") else Path(joints), window=window,
                stride=stride, rollout=rollout, materialize=materialize, std_floor=std_floor, force=force,
                progress=on_progress,
            )
    except (OutputExistsError, StaleSplitError) as e:
        console.print(f"[bold red]error:[/] {escape(str(e))}", highlight=False, soft_wrap=True)
        console.print("pass --force to replace it")
        raise typer.Exit(EXIT_ERROR) from None
    dt = time.perf_counter() - t0
    if made.reused:
        console.print(f"{escape(str(made.path))}: up to date (same options, same dataset.json)")
        return
    for path, m in zip(made.splits, made.manifests, strict=True):
        fold = f" fold {m.fold.index}/{m.fold.count}" if m.fold else ""
        console.print(
            f"{escape(str(path))}{fold}: test {escape(', '.join(m.test.participants))}; windows train "
            f"{_counts(m.train.windows)}; test {_counts(m.test.windows)}", highlight=False, soft_wrap=True,
        )
        for note in m.notes:  # also in split.json's notes
            if note.startswith("warning: "):
                console.print(f"[yellow]warning:[/] {escape(note.removeprefix('warning: '))}", highlight=False,
                              soft_wrap=True)
    console.print(f"done in {dt:.1f} s, {_size(made.path) / 1e6:.1f} MB")
