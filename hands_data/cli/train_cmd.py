"""`hands-data train-reference` and `hands-data evaluate`: the paper's reference models."""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.markup import escape
from rich.progress import TaskID

from hands_data.domain.conventions import TASKS
from hands_data.errors import HandsDataWarning

from .app import app, console, handle_errors, progress_bar

if TYPE_CHECKING:
    from hands_data.models.folds import TrainedFolds
    from hands_data.models.run import TrainedRun
    from hands_data.models.training import EpochLog
    from hands_data.store.run_folder import FoldsMetrics, Metrics, VersusPaper

_TASKS = (*TASKS, "all")
#: Only a run carries the ``force`` remedy here (a folder of anything else is refused outright).
_HINTS = {"force": "pass --resume to continue it, or --force to replace it"}


class _Bars:
    """Progress bars, one per task (:func:`progress_bar`), drawn from the first task on: an
    error found before any work then prints its one line alone (a bar started at once leaves
    an empty line above it)."""

    def __init__(self, command: str) -> None:
        self._progress = progress_bar(command)
        self._started = False

    def __enter__(self) -> _Bars:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._started:
            self._progress.stop()

    def add(self, description: str, *, total: float | None, completed: int = 0) -> TaskID:
        """A new bar (``description`` is plain text, not markup)."""
        if not self._started:
            self._progress.start()
            self._started = True
        return self._progress.add_task(escape(description), total=total, completed=completed)

    def update(self, task: TaskID, *, completed: float | None = None, description: str | None = None) -> None:
        self._progress.update(task, completed=completed,
                              description=escape(description) if description is not None else None)


@contextmanager
def _warning_lines() -> Iterator[None]:
    """A :class:`HandsDataWarning` raised inside (the data path's eager-kernel notice) printed as
    one ``warning:`` line; any other warning as Python shows it."""
    with warnings.catch_warnings():
        shown = warnings.showwarning

        def show(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any) -> None:
            if issubclass(category, HandsDataWarning):
                console.print(f"[yellow]warning:[/] {escape(str(message))}", highlight=False, soft_wrap=True)
            else:
                shown(message, category, *args, **kwargs)

        warnings.showwarning = show
        yield


@app.command("train-reference")
@handle_errors(hints=_HINTS)
def train_reference_command(
    task: str = typer.Argument(..., metavar="TASK", help="trajectory (SVAE + latent controller), rot, timing or all."),
    split: Path = typer.Option(..., "--split", metavar="SPLIT",
                               help="Split folder (OUT/splits/NAME, from hands-data split)."),
    config: str = typer.Option("smoke", "--config", metavar="CONFIG",
                               help="smoke, paper or a .json/.yaml config file."),
    out: Path = typer.Option(..., "--out", "-o", metavar="RUN",
                             help="Run folder to write (RUNS/NAME); for a split of folds, RUN/fold-<i>/ per fold."),
    fold: int | None = typer.Option(None, "--fold", metavar="I",
                                    help="Of a split made with --folds, train fold I only (one job per fold)."),
    device: str = typer.Option("cpu", "--device", metavar="DEVICE", help="cpu or cuda[:N]."),
    seed: int | None = typer.Option(None, "--seed", metavar="N",
                                    help="Seed of weights and data order (default: the config's common.seed)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its checkpoints."),
    force: bool = typer.Option(False, "--force", help="Replace the run in --out."),
) -> None:
    """Train the 3HANDS reference models on the training side of a split (the models extra).

    common.T and svae.l are the split's window and rollout unless the config sets them. A split
    made with --folds trains one run per fold into RUN/fold-<i>/ (--fold I: that fold only)."""
    if task not in _TASKS:
        raise typer.BadParameter(f"task must be one of {', '.join(_TASKS)}, got {task!r}")
    from hands_data.models.folds import is_folds_split, train_folds
    from hands_data.models.run import train_reference

    folds = fold is not None or is_folds_split(split)
    t0 = time.perf_counter()
    with _warning_lines(), _Bars("train") as bars:
        ids: dict[str, TaskID] = {}

        def on_task(name: str, done: int, total: int) -> None:
            ids[name] = bars.add(f"{name}: resumed at epoch {done}" if done else name, total=total, completed=done)

        def on_epoch(name: str, r: EpochLog, done: int, total: int) -> None:
            stage = f" stage {r.stage}" if name.rsplit(" ", 1)[-1] == "trajectory" else ""
            bars.update(ids[name], completed=done,
                        description=f"{name}{stage} ({r.model}) epoch {r.epoch} loss {r.loss:.4g}")

        if folds:
            trained = train_folds(task, split, config, out, fold=fold, device=device, seed=seed, resume=resume,
                                  force=force, on_epoch=on_epoch, on_task=on_task)
        else:
            result = train_reference(task, split, config, out, device=device, seed=seed, resume=resume,
                                     force=force, on_epoch=on_epoch, on_task=on_task)
    dt = time.perf_counter() - t0
    if folds:
        _folds_summary(trained, dt)
        return
    _say_versus_paper(result.versus_paper)
    console.print(f"{_trained(result)} in {dt:.1f} s -> {escape(str(result.path))}", highlight=False,
                  soft_wrap=True)
    if not result.plotted:
        console.print("loss curves: not drawn (install matplotlib, the plots extra)")
    console.print(f"next: hands-data evaluate {escape(str(result.path))}", highlight=False, soft_wrap=True)


def _say_versus_paper(v: VersusPaper | None) -> None:
    """The config and the epochs against the paper's schedule, and whether this is a reproduction."""
    from hands_data.store.run_folder import versus_paper_lines

    for line in versus_paper_lines(v):
        console.print(escape(line), highlight=False, soft_wrap=True)


def _trained(result: TrainedRun) -> str:
    resumed = [t for t, r in result.resumed.items() if r]
    return f"{', '.join(result.tasks)} trained" + (f" (resumed: {', '.join(resumed)})" if resumed else "")


def _folds_summary(trained: TrainedFolds, dt: float) -> None:
    first = next(iter(trained.runs.values()))
    _say_versus_paper(first.versus_paper)
    for i, result in trained.runs.items():
        console.print(f"fold {i} of {trained.count}: {_trained(result)} -> {escape(str(result.path))}",
                      highlight=False, soft_wrap=True)
    if not all(r.plotted for r in trained.runs.values()):
        console.print("loss curves: not drawn (install matplotlib, the plots extra)")
    left = trained.count - len(trained.runs)
    console.print(f"done in {dt:.1f} s" + (f"; {left} other fold{'s' if left > 1 else ''} to train (--fold I)"
                                          if left else ""), highlight=False, soft_wrap=True)
    console.print(f"next: hands-data evaluate {escape(str(trained.path))}", highlight=False, soft_wrap=True)


@app.command("evaluate")
@handle_errors
def evaluate_command(
    run: Path = typer.Argument(..., metavar="RUN", help="Run folder written by train-reference."),
    split: Path | None = typer.Option(None, "--split", metavar="SPLIT",
                                      help="Split to evaluate on (default: the run's own); "
                                           "it must have the same split.json."),
    dataset: Path | None = typer.Option(None, "--dataset", metavar="DATASET",
                                        help="Converted dataset of the split, for the Kalman "
                                             "baseline's palm track (default: the one it sits in)."),
    device: str = typer.Option("cpu", "--device", metavar="DEVICE", help="cpu or cuda[:N]."),
) -> None:
    """Evaluate a trained run on its split's test side: metrics.json and report.md, no retraining.

    A run of folds: every trained fold (its own metrics.json and report.md), then RUN/metrics.json
    and RUN/report.md with the mean and sd over folds."""
    from hands_data.models.evaluate import evaluate_run
    from hands_data.models.folds import evaluate_folds
    from hands_data.store.run_folder import is_folds_run

    folds = is_folds_run(run)
    if folds and split is not None:
        raise typer.BadParameter("a run of folds is evaluated on each fold's own split; leave --split out",
                                 param_hint="--split")
    t0 = time.perf_counter()
    with _Bars("evaluate") as bars:
        ids: list[TaskID] = []

        def progress(msg: str) -> None:
            if not ids:
                ids.append(bars.add("", total=None))
            bars.update(ids[0], description=msg)

        if folds:
            summary = evaluate_folds(run, dataset=dataset, device=device, progress=progress)
        else:
            metrics = evaluate_run(run, split, dataset=dataset, device=device, progress=progress)
    dt = time.perf_counter() - t0
    if folds:
        _say_folds(summary)
    else:
        _say_metrics(metrics)
    console.print(f"evaluated in {dt:.1f} s -> {escape(str(run / 'metrics.json'))}, "
                  f"{escape(str(run / 'report.md'))}", highlight=False, soft_wrap=True)


def _say_folds(m: FoldsMetrics) -> None:
    _say_versus_paper(m.versus_paper)
    for st in m.summary.values():
        if st.mean is None:
            continue
        sd = f" ± {st.sd:.3g}" if st.sd is not None else ""
        paper = f" (paper {st.paper.split(' (', 1)[0]})" if st.paper else ""
        console.print(f"{st.label}: {st.mean:.3g}{sd} {st.unit} over {st.n} fold{'s' if st.n > 1 else ''}{paper}",
                      highlight=False, soft_wrap=True)
    for f in m.folds:
        if f.status != "evaluated":
            console.print(f"fold {f.index}: missing: {escape(f.problem or '')}", highlight=False, soft_wrap=True)


def _say_metrics(metrics: Metrics) -> None:
    _say_versus_paper(metrics.versus_paper)
    parts = []
    if metrics.trajectory is not None:
        t = metrics.trajectory
        # the LC mean, unless svae.eval.latent left it out: then the first latent evaluated
        latent = "lc_mean" if "lc_mean" in t.ar else next(k for k in t.ar if k not in ("hold", "kalman"))
        said = "" if latent == "lc_mean" else f" ({latent})"
        parts.append(f"trajectory MAE{said} non-AR {t.non_ar[latent].mae_cm.overall_micro:.2f} cm "
                     f"(copy-last {t.non_ar['copy_last'].mae_cm.overall_micro:.2f}), AR "
                     f"{t.ar[latent].mae_cm.overall_micro:.2f} cm")
    if metrics.rot is not None:
        r = metrics.rot
        parts.append(f"ROT MAE {r.model.mae_cm.overall_micro:.2f} cm "
                     f"(train mean {r.train_mean.mae_cm.overall_micro:.2f})")
    if metrics.timing is not None:
        parts.append(f"timing event acc {metrics.timing.model.overall_micro.event_acc_kn} "
                     f"(majority {metrics.timing.majority.overall_micro.event_acc_kn})")
    for p in parts:
        console.print(p, highlight=False, soft_wrap=True)
