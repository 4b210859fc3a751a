"""Runs of a split made with folds (``hands-data split --folds K``): one ordinary run per fold.

``train_folds(task, SPLIT, config, RUN)`` trains fold ``i`` of ``SPLIT/fold-<i>/`` into
``RUN/fold-<i>/``, a complete run folder (``hands_data.models.run``); ``fold=i`` trains that
one only. Each fold is an independent job, as ``convert --shard`` is: a cluster array runs
them in parallel, one ``--fold`` each. A fold's job writes its own folder and, at the root,
only the run marker and ``folds.json`` (``hands_data.store.run_folder.FoldsManifest``), the
same bytes from every job and written only when they are missing or differ; no job takes a
lock on the root, so jobs never refuse each other. ``force`` replaces a fold's run, and only
the files the tool made: the root's own (an ordinary run there, an earlier evaluation's
``metrics.json`` and ``report.md``) and each trained fold's run files.

``evaluate_folds(RUN)`` evaluates every fold that is trained (``evaluate_run`` of its folder:
its own ``metrics.json`` and ``report.md``), says which are missing and why (not trained, a
run of another split, interrupted, being written), and writes ``RUN/metrics.json``
(``FoldsMetrics``) and ``RUN/report.md``: the headline metrics of every fold, their mean and
sample standard deviation over folds beside the paper's numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text
from hands_data.errors import RunError, SplitError
from hands_data.models.config import ModelsConfig
from hands_data.models.data import split_hash
from hands_data.models.evaluate import evaluate_run
from hands_data.models.paper import PAPER, paper_column
from hands_data.models.run import (
    RunInputs,
    TrainedRun,
    check_run_inputs,
    check_run_place,
    run_checked,
    run_lock,
)
from hands_data.models.training import EpochLog
from hands_data.split import Split, open_folds
from hands_data.store.dataset import Dataset
from hands_data.store.layout import SPLIT_FOLD_GLOB, SPLIT_JSON
from hands_data.store.outputs import MARKER_NAME, marker_json
from hands_data.store.run_folder import (
    CHECKPOINTS,
    CONFIG_JSON,
    FOLDS_JSON,
    HEADLINES,
    LOG_CSV,
    LOSS_PNG,
    METRICS_JSON,
    REPORT_MD,
    RUN_JSON,
    EpochsRun,
    FoldEntry,
    FoldResult,
    FoldsManifest,
    FoldsMetrics,
    FoldsSplitRef,
    FoldStat,
    Metrics,
    VersusPaper,
    check_fold_folder,
    check_folds_folder,
    fold_dir,
    fold_stats,
    headline_metrics,
    is_folds_run,
    read_folds_manifest,
    read_run_manifest,
    render_folds_report,
)

__all__ = ["TrainedFolds", "evaluate_folds", "is_folds_split", "open_split_folds", "train_folds"]

#: The files of a run at the root of a run of folds that ``force`` removes (an ordinary run there,
#: an earlier evaluation of the folds); nothing else at the root is touched.
_ROOT_FILES = (RUN_JSON, CONFIG_JSON, LOG_CSV, LOSS_PNG, METRICS_JSON, REPORT_MD, *CHECKPOINTS.values())


@dataclass
class TrainedFolds:
    """What ``train_folds`` did: the run of folds, the fold count, each trained fold's run."""

    path: Path
    count: int
    runs: dict[int, TrainedRun] = field(default_factory=dict)


def is_folds_split(path: str | Path) -> bool:
    """Whether ``path`` is the folder of a split made with folds: no ``split.json`` of its own,
    a ``fold-<i>/split.json`` at least."""
    p = Path(path)
    return not (p / SPLIT_JSON).is_file() and any(p.glob(f"{SPLIT_FOLD_GLOB}/{SPLIT_JSON}"))


def open_split_folds(path: str | Path) -> list[Split]:
    """Every fold of the split of folds at ``path``, fold ``i`` at index ``i``; ``SplitError``
    when a fold of the ``K`` its ``split.json`` files record is missing or is another split's."""
    folds = open_folds(path)
    count = folds[0].manifest.fold.count if folds[0].manifest.fold is not None else 0
    found = [f.manifest.fold.index if f.manifest.fold is not None else -1 for f in folds]
    if found != list(range(count)) or any(f.manifest.fold is None or f.manifest.fold.count != count for f in folds):
        raise SplitError(f"holds folds {', '.join(map(str, found))}, not the folds 0..{count - 1} its split.json "
                         "files record; make the split again with --force", path=Path(path))
    return folds


def _manifest(path: Path, folds: list[Split]) -> FoldsManifest:
    return FoldsManifest(
        split=FoldsSplitRef(path=str(path.resolve()), name=folds[0].manifest.name, folds=len(folds)),
        folds=[FoldEntry(index=i, dir=fold_dir(i), split_sha256=split_hash(sp)) for i, sp in enumerate(folds)],
    )


def _write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` (atomically) unless the file holds it already: every fold's job writes the
    same bytes, so a job that finds them leaves the file alone."""
    try:
        if path.read_text(encoding="utf-8") == text:
            return
    except (OSError, UnicodeDecodeError):
        pass
    atomic_write_text(path, text)


def _prepare_root(out: Path, manifest: FoldsManifest, text: str, first: Split, *, force: bool) -> None:
    """Refuse a root that holds the folds of another split (unless ``force``), then write its
    marker and ``folds.json`` and, with ``force``, remove the run files the tool made there."""
    if (out / FOLDS_JSON).is_file():
        old = read_folds_manifest(out)
        if old.model_dump(exclude={"schema_version"}) != manifest.model_dump(exclude={"schema_version"}) and not force:
            raise RunError(f"holds the runs of the folds of {old.split.path} ({old.split.folds} folds), not of "
                           f"{manifest.split.path} as it is now; train into another folder, or replace them",
                           path=out, remedy="force")
    try:
        out.mkdir(parents=True, exist_ok=True)
        if force:
            for name in _ROOT_FILES:
                (out / name).unlink(missing_ok=True)
    except OSError as e:
        raise RunError(f"cannot be made or written ({e.strerror or e})", path=out) from None
    _write_if_changed(out / MARKER_NAME, marker_json("run", out, dataset=first.dataset_path,
                                                     manifest=first.manifest.dataset.manifest_sha256))
    _write_if_changed(out / FOLDS_JSON, text)


def train_folds(
    task: str,
    split: str | Path,
    config: str | Path | ModelsConfig,
    out: str | Path,
    *,
    fold: int | None = None,
    device: str = "cpu",
    seed: int | None = None,
    resume: bool = False,
    force: bool = False,
    on_epoch: Callable[[str, EpochLog, int, int], None] | None = None,
    on_task: Callable[[str, int, int], None] | None = None,
) -> TrainedFolds:
    """Train ``task`` on every fold of the split of folds ``split`` (or on fold ``fold`` only)
    into ``out/fold-<i>/``, one ordinary run per fold (``train_reference``'s arguments).

    Every check of every fold asked for is made before anything is written (``train_reference``
    raises the same errors), then the root's marker and ``folds.json``, then each fold is
    trained in turn. The callbacks' task names are ``fold-<i> <task>``. Raises, besides:
    ``SplitError`` (``split`` is not a split of folds, a fold is missing), ``RunError`` (no fold
    ``fold``; ``out`` holds the folds of another split, without ``force``),
    ``OutputPlaceError`` / ``OutputExistsError`` (``out`` is not a place for a run of folds:
    ``hands_data.store.run_folder.check_folds_folder``).
    """
    if resume and force:
        raise RunError("resume continues a run and force replaces it; ask for one of them")
    split = Path(split)
    if not is_folds_split(split):
        raise SplitError("is not a split made with folds (no fold-<i>/split.json); train it without --fold",
                         path=split)
    folds = open_split_folds(split)
    count = len(folds)
    if fold is not None and not 0 <= fold < count:
        raise RunError(f"--fold {fold}: the split has the folds 0..{count - 1}", path=split)
    chosen = [fold] if fold is not None else list(range(count))
    inputs: dict[int, RunInputs] = {i: check_run_inputs(task, folds[i], config, device=device, seed=seed)
                                    for i in chosen}
    out = Path(out)
    check_folds_folder(out, force=force)
    manifest = _manifest(split, folds)
    for i in chosen:  # each fold's place, as the root will be (its folds.json may not be there yet)
        check_fold_folder(out / fold_dir(i), inputs[i].split_hash, replace=force or resume, manifest=manifest)
    _prepare_root(out, manifest, manifest.model_dump_json(indent=2) + "\n", folds[0], force=force)
    places = {i: check_run_place(inputs[i], out / fold_dir(i), resume=resume, force=force) for i in chosen}
    done = TrainedFolds(out, count)
    for i in chosen:
        name = fold_dir(i)
        task_cb = None if on_task is None else (lambda t, d, n, name=name: on_task(f"{name} {t}", d, n))
        epoch_cb = None if on_epoch is None else (lambda t, r, d, n, name=name: on_epoch(f"{name} {t}", r, d, n))
        done.runs[i] = run_checked(inputs[i], places[i], resume=resume, force=force, on_epoch=epoch_cb,
                                   on_task=task_cb)
    return done


def _combined(found: list[VersusPaper | None]) -> tuple[VersusPaper | None, list[str]]:
    """What the evaluated folds are beside the paper's: their config when they share one, each
    model's fewest epochs, the union of the keys that differ; with notes where folds differ."""
    if not found or any(v is None for v in found):
        return None, []
    vs = [v for v in found if v is not None]
    notes = []
    configs = {None if v.config is None else v.config.model_dump_json() for v in vs}
    config = vs[0].config if len(configs) == 1 else None
    if len(configs) > 1:
        notes.append("the folds were trained with different configs: "
                     + ", ".join(sorted({v.config.label() if v.config else "not recorded" for v in vs})))
    epochs: dict[str, EpochsRun] = {}
    for v in vs:
        for m, e in v.epochs.items():
            had = epochs.get(m)
            epochs[m] = e if had is None or e.run < had.run else had
    below = [m for m, e in epochs.items() if e.run < e.paper]
    differs = list(dict.fromkeys(k for v in vs for k in v.config_differs))
    return VersusPaper(config=config, epochs=epochs, below_schedule=below, config_differs=differs,
                       reproduction=all(v.reproduction for v in vs)), notes


def _prefixed(say: Callable[[str], None], prefix: str) -> Callable[[str], None]:
    return lambda msg: say(prefix + msg)


def evaluate_folds(
    run: str | Path,
    *,
    dataset: str | Path | Dataset | None = None,
    device: str = "cpu",
    progress: Callable[[str], None] | None = None,
) -> FoldsMetrics:
    """Evaluate every trained fold of the run of folds ``run`` (each with ``evaluate_run``: its
    own ``metrics.json`` and ``report.md``) and write ``run/metrics.json`` (``FoldsMetrics``)
    and ``run/report.md``: the headline metrics per fold, their mean and sample sd over the
    evaluated folds, the paper's numbers, the missing folds and why.

    A fold is missing when it has no ``run.json`` (not trained), was trained on another split
    than ``folds.json`` records, or ``evaluate_run`` refuses it with a ``RunError`` (interrupted
    before a checkpoint, stale, being written by another process); other errors (a damaged
    checkpoint, a damaged split) stop the evaluation. Raises ``RunError`` when ``run`` is not a
    run of folds, when another process evaluates it, and when no fold could be evaluated.
    """
    say = progress or (lambda _msg: None)
    run = Path(run)
    if not is_folds_run(run):
        raise RunError(f"is not a run of folds (no {FOLDS_JSON} beside a run marker)", path=run)
    man = read_folds_manifest(run)
    with run_lock(run, "evaluate"):
        results: list[FoldResult] = []
        evaluated: dict[int, Metrics] = {}
        for entry in man.folds:
            d = run / entry.dir
            problem = None
            if not (d / RUN_JSON).is_file():
                problem = f"not trained (no {entry.dir}/{RUN_JSON}): train-reference ... --fold {entry.index}"
            elif read_run_manifest(d).split.sha256 != entry.split_sha256:
                problem = (f"trained on another split than fold {entry.index} of {man.split.path}: train it again "
                           f"with --fold {entry.index} --force")
            else:
                try:
                    evaluated[entry.index] = evaluate_run(d, dataset=dataset, device=device,
                                                          progress=_prefixed(say, f"fold {entry.index}: "))
                except RunError as e:
                    problem = e.problem
            if problem is not None:
                results.append(FoldResult(index=entry.index, dir=entry.dir, status="missing", problem=problem))
                continue
            m = evaluated[entry.index]
            results.append(FoldResult(index=entry.index, dir=entry.dir, status="evaluated",
                                      test_participants=list(m.run.test_participants), headline=headline_metrics(m)))
        if not evaluated:
            why = "; ".join(f"fold {r.index}: {r.problem}" for r in results)
            raise RunError(f"has no fold to evaluate ({why})", path=run)
        summary = {}
        for name, (label, unit) in HEADLINES.items():
            values, mean, sd = fold_stats([r.headline.get(name) for r in results if r.status == "evaluated"])
            summary[name] = FoldStat(label=label, unit=unit, values=values, n=len(values), mean=mean, sd=sd,
                                     paper=paper_column(name))
        versus, notes = _combined([m.versus_paper for m in evaluated.values()])
        metrics = FoldsMetrics(
            tool_version=__version__, split=man.split, folds=results,
            missing=[r.index for r in results if r.status != "evaluated"], summary=summary, versus_paper=versus,
            paper={k: paper_column(k) for k in PAPER.__dataclass_fields__ if k != "per_activity"}, notes=notes,
        )
        atomic_write_text(run / METRICS_JSON, metrics.model_dump_json(indent=2) + "\n")
        atomic_write_text(run / REPORT_MD, render_folds_report(metrics))
        return metrics
