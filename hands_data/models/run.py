"""``hands-data train-reference``: train the reference models on a split into a run folder.

``train_reference(task, split, config, out)`` checks everything it can before the first epoch
and before anything is written (the split has the task's windows, its rows lie in its arrays
and it fits the config; each model's size is in bounds; ``out`` may hold a run; an existing
run or checkpoint fits the split, config, seed and feature layout; the device exists), takes
the run folder's writer lock (one writer per run: a second ``train-reference`` or an
``evaluate`` of the same folder is refused at once), writes the output marker, ``config.json``
and ``run.json``, then trains each task with the resumable loops of ``training``: the
checkpoint is rewritten after every epoch, ``log.csv`` too, and ``loss.png`` is drawn at the
end when matplotlib is installed. ``resume=True`` continues every task from its checkpoint (a
task without one starts from scratch); the final weights equal an uninterrupted run's.

Where a run may go is ``hands_data.store.outputs``' rule: never inside a dataset, a split or another
output, never through a symbolic link; ``force`` replaces only a run (a folder with a run
marker, or with a valid ``run.json`` of a hands-data that wrote no marker), and a folder of
anything else is refused, naming its files. The run folder's layout is in ``hands_data.store.run_folder``.
"""

from __future__ import annotations

import dataclasses
import os
import stat
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text
from hands_data.bounded import read_bounded
from hands_data.errors import DatasetLockedError, OutputPlaceError, RunError, shorten
from hands_data.models.checkpoint import read_checkpoint_meta
from hands_data.models.config import (
    MAX_CONFIG_BYTES,
    MAX_SEED,
    PRESETS,
    ModelsConfig,
    config_json,
    resolve_config,
)
from hands_data.models.data import (
    Task,
    check_split_for,
    config_for_split,
    split_hash,
    split_layout,
)
from hands_data.models.device_data import DeviceTrajectorySource, DeviceWindowSource
from hands_data.models.layout import FeatureLayout
from hands_data.models.paper import versus_paper
from hands_data.models.training import (
    EpochLog,
    RunSpec,
    apply_threads,
    build_rot,
    build_timing,
    build_trajectory,
    check_model_size,
    check_resumable,
    train_rot,
    train_timing,
    train_trajectory,
    training_state,
)
from hands_data.split import Split, open_split
from hands_data.store.locking import writer_lock
from hands_data.store.outputs import check_output_folder, container_of, read_marker, write_marker
from hands_data.store.run_folder import (
    CHECKPOINTS,
    CONFIG_JSON,
    LOG_CSV,
    LOSS_PNG,
    METRICS_JSON,
    REPORT_MD,
    RUN_JSON,
    TASKS,
    ConfigSource,
    RunManifest,
    SplitRef,
    VersusPaper,
    check_fold_folder,
    plot_losses,
    read_run_manifest,
    write_log,
)

__all__ = ["NORM_GROUPS", "RunInputs", "TrainedRun", "check_device", "check_run_inputs", "check_run_place",
           "check_seed", "epochs_by_model", "resolve_tasks", "run_checked", "run_lock", "task_epochs",
           "train_reference"]

#: The split's normalisation groups each task's checkpoint stores (``extra/norm/<group>/mean|std``).
NORM_GROUPS: dict[str, tuple[str, ...]] = {
    "trajectory": ("trajectory.human", "trajectory.robot"),
    "rot": ("rot.human", "rot.robot", "rot.p"),
    "timing": ("timing.human",),
}

#: Files of a run folder that ``force`` replaces (nothing else in the folder is touched).
_RUN_FILES = (RUN_JSON, CONFIG_JSON, LOG_CSV, LOSS_PNG, METRICS_JSON, REPORT_MD, *CHECKPOINTS.values())


@dataclass
class TrainedRun:
    """What ``train_reference`` did: the run folder, the tasks, the whole log (one dict per
    epoch, ``log.csv``'s columns), which tasks were resumed, whether ``loss.png`` was drawn,
    the config it was given and what the run is beside the paper's (its epochs per model
    against the paper's schedule)."""

    path: Path
    tasks: tuple[str, ...]
    log: list[dict[str, Any]]
    resumed: dict[str, bool] = field(default_factory=dict)
    plotted: bool = False
    config: ConfigSource | None = None
    versus_paper: VersusPaper | None = None


@dataclass(frozen=True)
class RunInputs:
    """What a run trains, checked (:func:`check_run_inputs`): the tasks, the split and its
    ``split.json`` sha256 and layout, the config resolved for the split (its ``T`` and ``l``
    in it), where the config came from, the seed and the device."""

    tasks: tuple[Task, ...]
    split: Split
    split_hash: str
    layout: FeatureLayout
    config: ModelsConfig
    source: ConfigSource
    seed: int
    device: str


def epochs_by_model(log: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Epochs in a run's log (``log.csv``'s rows) per model: svae, lc, rot, timing."""
    out: dict[str, int] = {}
    for r in log:
        out[str(r["model"])] = out.get(str(r["model"]), 0) + 1
    return out


def resolve_tasks(task: str) -> tuple[Task, ...]:
    """``trajectory``, ``rot``, ``timing`` or ``all`` (the three)."""
    if task == "all":
        return TASKS
    if task not in TASKS:
        raise RunError(f"unknown task {task!r}; expected one of {', '.join(TASKS)} or all")
    return (task,)


def task_epochs(task: str, config: ModelsConfig) -> int:
    """Epochs of a task's whole schedule (both SVAE stages for ``trajectory``)."""
    if task == "trajectory":
        return config.svae.stage1.epochs + config.svae.stage2.epochs
    return config.rot.epochs if task == "rot" else config.timing.epochs


def check_device(device: str) -> str:
    """``cpu`` or ``cuda[:N]``, refused (``RunError``, one line) when this torch has no such
    device: no CUDA at all, or no device ``N`` (``0 .. torch.cuda.device_count() - 1``)."""
    if device == "cpu":
        return device
    if device == "cuda" or device.startswith("cuda:"):
        index = device[5:]
        if index and not (index.isascii() and index.isdigit()):
            raise RunError(f"unknown device {shorten(device)}; expected cpu or cuda[:N], N a device number")
        if not torch.cuda.is_available():
            raise RunError(f"device {device!r}: this torch build ({torch.__version__}) sees no CUDA device")
        count = torch.cuda.device_count()
        if index and int(index) >= count:
            raise RunError(f"device {device!r}: this machine has {count} CUDA device{'s' if count != 1 else ''} "
                           f"(cuda:0 .. cuda:{count - 1})")
        return device
    raise RunError(f"unknown device {shorten(device)}; expected cpu or cuda[:N]")


def _norm_tensors(split: Split, task: str) -> dict[str, torch.Tensor]:
    out = {}
    for g in NORM_GROUPS[task]:
        mean, std = split.stats(g)
        out[f"norm/{g}/mean"] = torch.from_numpy(mean)
        out[f"norm/{g}/std"] = torch.from_numpy(std)
    return out


def check_seed(seed: object, where: str = "seed", *, path: Path | None = None) -> int:
    """``seed`` as an int in ``0..MAX_SEED`` (a bool is no seed); ``RunError`` (naming ``path``,
    the file it was read from) otherwise."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise RunError(f"{where} {shorten(seed)}: expected 0..{MAX_SEED} (a 32-bit seed)", path=path)
    return seed


@contextmanager
def run_lock(run: Path, operation: str) -> Iterator[None]:
    """Hold the run folder's writer lock for the block (``run/.hands-data/lock``; the folder is
    made when missing). Another ``train-reference`` or ``evaluate`` of the folder is refused at
    once (``RunError`` naming the holder), as the dataset's writers are."""
    with ExitStack() as stack:
        try:
            stack.enter_context(writer_lock(run, operation))
        except DatasetLockedError as e:
            h = e.holder
            who = (f"pid {h.get('pid', '?')} on {h.get('host', '?')}, "
                   f"running {shorten(str(h.get('command', '?')), 200)} "
                   f"since {h.get('started', '?')}") if h else "a process that has not yet said who it is"
            raise RunError(f"another hands-data process is writing this run ({who}); wait for it to "
                           "finish: one writer per run", path=run) from None
        yield


def _legacy_run(out: Path) -> bool:
    """A run folder of a hands-data that wrote no marker: a real folder with a valid run.json."""
    try:
        if not stat.S_ISDIR(os.lstat(out).st_mode) or read_marker(out) is not None:
            return False
        read_run_manifest(out)
    except (OSError, RunError):
        return False
    return True


def _check_place(out: Path, *, replace: bool, shash: str) -> None:
    """Refuse an ``out`` where a run may not be written (``hands_data.store.outputs``' rules), or that
    holds one already when ``replace`` (force or resume) was not asked for. ``RUN/fold-<i>`` of a
    run of folds is fold ``i``'s place, for the split whose ``split.json`` has the sha256 ``shash``
    (``hands_data.store.run_folder.check_fold_folder``)."""
    for parent in out.parents:  # below a file: say so, rather than that it cannot be examined
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise RunError(f"cannot be made or written ({parent} is a file, not a folder)", path=out)
            break
    if check_fold_folder(out, shash, replace=replace) is not None:
        return
    if not _legacy_run(out):
        check_output_folder(out, "run", force=replace)
        return
    here = container_of(out.parent)
    if here is not None:
        raise OutputPlaceError(f"{out}: is inside {here[1]} ({here[0]}); a reference-model run is written "
                               "outside datasets, splits and other outputs: choose another --out", path=out)
    if not replace:
        raise RunError("holds a run already; resume it or replace it", path=out, remedy="force")


def _check_existing(out: Path, split: Split, shash: str, config: ModelsConfig, seed: int,
                    tasks: Sequence[str], resume: bool, force: bool) -> RunManifest | None:
    """Refuse an existing run that cannot be continued as asked; returns its manifest when resuming."""
    if force or not (out / RUN_JSON).is_file():
        return None
    if not resume:
        raise RunError("holds a run already; resume it or replace it", path=out, remedy="force")
    m = read_run_manifest(out)
    if m.split.sha256 != shash:
        raise RunError(f"was trained on another split ({m.split.path}, split.json sha256 {m.split.sha256[:12]}, "
                       f"this one {shash[:12]}); resume needs the same split", path=out)
    if m.seed != seed:
        raise RunError(f"was trained with seed {shorten(m.seed)}, not {seed}; resume needs the same seed", path=out)
    cfg_file = out / CONFIG_JSON
    same = False
    if cfg_file.is_file():
        raw = read_bounded(cfg_file, max_bytes=MAX_CONFIG_BYTES,
                           fail=lambda p: RunError(f"{CONFIG_JSON}: {p}", path=out))
        same = raw.decode("utf-8", "replace").strip() == config_json(config)
    if not same:
        raise RunError("was trained with another configuration (config.json differs); resume needs the same one",
                       path=out)
    layout = split_layout(split)
    for t in TASKS:  # the tasks resumed, and the others whose logs the run keeps
        ck = out / CHECKPOINTS[t]
        if ck.exists():
            if t in tasks:
                check_resumable(ck, layout, kind=t, split_hash=shash, config=config, seed=seed)
            else:
                training_state(ck, read_checkpoint_meta(ck))
    return m


def _config_source(config: str | Path | ModelsConfig) -> tuple[ModelsConfig, ConfigSource, Path | None, str | None]:
    """The config ``--config`` names, where it came from, its file and its preset's name."""
    if isinstance(config, ModelsConfig):
        return config, ConfigSource(kind="python", name="python"), None, None
    if isinstance(config, str) and config in PRESETS:
        return resolve_config(config), ConfigSource(kind="preset", name=config), None, config
    return resolve_config(config), ConfigSource(kind="file", name=str(config)), Path(config), None


def check_run_inputs(task: str, split: str | Path | Split, config: str | Path | ModelsConfig, *,
                     device: str = "cpu", seed: int | None = None) -> RunInputs:
    """Every check of :func:`train_reference` that does not look at the run folder: the task,
    seed, device, split (its task windows and rows) and config (read, resolved for the split:
    :func:`~hands_data.models.data.config_for_split`, fitting it, each model in bounds)."""
    tasks = resolve_tasks(task)
    if seed is not None:
        seed = check_seed(seed)
    cfg, source, cfg_path, preset_name = _config_source(config)
    seed = cfg.common.seed if seed is None else seed
    device = check_device(device)
    sp = split if isinstance(split, Split) else open_split(split)
    layout = split_layout(sp)
    cfg = config_for_split(sp, cfg, config_path=cfg_path, preset=preset_name)
    for t in tasks:
        check_split_for(sp, t, cfg, side="train", config_path=cfg_path, preset=preset_name)
        check_model_size(t, layout, cfg, config_path=cfg_path)
    return RunInputs(tasks, sp, split_hash(sp), layout, cfg, source, seed, device)


def check_run_place(inputs: RunInputs, out: str | Path, *, resume: bool = False, force: bool = False) -> Path:
    """The checks of :func:`train_reference` on the run folder ``out``: where it is, and that a
    run there may be continued (``resume``) or replaced (``force``) as asked."""
    if resume and force:
        raise RunError("resume continues a run and force replaces it; ask for one of them")
    out = Path(out)
    _check_place(out, replace=force or resume, shash=inputs.split_hash)
    _check_existing(out, inputs.split, inputs.split_hash, inputs.config, inputs.seed, inputs.tasks, resume, force)
    return out


def run_checked(
    inputs: RunInputs, out: Path, *, resume: bool = False, force: bool = False,
    on_epoch: Callable[[str, EpochLog, int, int], None] | None = None,
    on_task: Callable[[str, int, int], None] | None = None,
) -> TrainedRun:
    """Train what :func:`check_run_inputs` and :func:`check_run_place` checked, under the run's lock."""
    i = inputs
    with run_lock(out, "train-reference"):
        result = _train_locked(i.tasks, i.split, i.split_hash, i.layout, i.config, i.seed, out, device=i.device,
                               resume=resume, force=force, on_epoch=on_epoch, on_task=on_task, source=i.source)
    result.config = i.source
    man = read_run_manifest(out)
    result.versus_paper = versus_paper(i.config, i.source, man.tasks, epochs_by_model(result.log))
    return result


def train_reference(
    task: str,
    split: str | Path | Split,
    config: str | Path | ModelsConfig,
    out: str | Path,
    *,
    device: str = "cpu",
    seed: int | None = None,
    resume: bool = False,
    force: bool = False,
    on_epoch: Callable[[str, EpochLog, int, int], None] | None = None,
    on_task: Callable[[str, int, int], None] | None = None,
) -> TrainedRun:
    """Train ``task`` (``trajectory``, ``rot``, ``timing`` or ``all``) on the training side of
    ``split`` with ``config`` (a preset name, a file or a ``ModelsConfig``) into ``out``.

    ``common.T`` and ``svae.l`` are the split's window and rollout unless the config sets them
    (``hands_data.models.config.SPLIT_KEYS``); ``config.json`` and the checkpoints hold the
    resolved values, and a resume compares resolved configs. ``seed`` defaults to
    ``common.seed``. ``on_task(task, done, total)`` is called when a task starts (epochs
    already done, e.g. after a resume) and ``on_epoch(task, record, done, total)`` after each
    epoch. Raises, before anything is written: ``SplitError`` (the split lacks a task's
    windows, or its rows leave its arrays), ``ModelConfigError`` (the config does not fit the
    split, naming the file or preset and the key or ``split`` flag that fixes it; unknown keys;
    a model over ``training.MAX_PARAMETERS``), ``CheckpointError`` / ``CheckpointLayoutError``
    (a checkpoint that is not one, or of another layout or split), ``OutputPlaceError``
    (``out`` is a link, inside a dataset, split or output, or a folder that is not a run),
    ``OutputExistsError`` / ``RunError`` (an existing run without ``resume`` or ``force``, a
    run of another split, config or seed, a seed outside ``0..MAX_SEED``, a missing device,
    another process writing the run). A split of folds is trained by
    ``hands_data.models.folds.train_folds``.
    """
    if resume and force:
        raise RunError("resume continues a run and force replaces it; ask for one of them")
    inputs = check_run_inputs(task, split, config, device=device, seed=seed)
    out = check_run_place(inputs, out, resume=resume, force=force)
    return run_checked(inputs, out, resume=resume, force=force, on_epoch=on_epoch, on_task=on_task)


def _train_locked(
    tasks: tuple[Task, ...], sp: Split, shash: str, layout: FeatureLayout, cfg: ModelsConfig, seed: int, out: Path, *,
    device: str, resume: bool, force: bool, on_epoch: Callable[[str, EpochLog, int, int], None] | None,
    on_task: Callable[[str, int, int], None] | None, source: ConfigSource | None = None,
) -> TrainedRun:
    previous = _check_existing(out, sp, shash, cfg, seed, tasks, resume, force)  # again: the folder is ours now
    try:
        if force:
            for name in _RUN_FILES:
                (out / name).unlink(missing_ok=True)
    except OSError as e:
        raise RunError(f"cannot be made or written ({e.strerror or e})", path=out) from None
    write_marker(out, "run", dataset=sp.dataset_path, manifest=sp.manifest.dataset.manifest_sha256)

    all_tasks = list(dict.fromkeys([*(previous.tasks if previous else []), *tasks]))
    manifest = RunManifest(
        tool_version=__version__, torch_version=torch.__version__, tasks=[t for t in TASKS if t in all_tasks],
        split=SplitRef(path=str(sp.path.resolve()), name=sp.manifest.name, sha256=shash,
                       test_participants=list(sp.manifest.test.participants),
                       dataset_manifest_sha256=sp.manifest.dataset.manifest_sha256),
        seed=seed, device=device, joints=list(layout.joint_names), T=layout.T, config_source=source,
        checkpoints={t: CHECKPOINTS[t] for t in TASKS if t in all_tasks},
    )
    atomic_write_text(out / CONFIG_JSON, config_json(cfg) + "\n")
    atomic_write_text(out / RUN_JSON, manifest.model_dump_json(indent=2) + "\n")

    # the log of every task of the run: restored from checkpoints, then extended epoch by epoch
    rows: dict[str, list[dict[str, Any]]] = {}
    resumed: dict[str, bool] = {}
    for t in TASKS:
        ck = out / CHECKPOINTS[t]
        if ck.exists() and (t not in tasks or resume):
            rows[t] = [{"task": t, **dataclasses.asdict(r)} for r in training_state(ck, read_checkpoint_meta(ck))[1]]
    apply_threads(cfg)

    def record(t: str) -> Callable[[EpochLog], None]:
        def cb(rec: EpochLog) -> None:
            rows.setdefault(t, []).append({"task": t, **dataclasses.asdict(rec)})
            write_log(out / LOG_CSV, [r for k in TASKS for r in rows.get(k, [])])
            if on_epoch is not None:
                on_epoch(t, rec, len(rows[t]), task_epochs(t, cfg))
        return cb

    for t in tasks:
        ck = out / CHECKPOINTS[t]
        resumed[t] = bool(resume and ck.exists())
        if not resumed[t]:
            rows.pop(t, None)
        spec = RunSpec(cfg, layout, seed=seed, split_hash=shash, checkpoint=ck, resume=resumed[t], force=force,
                       device=device, extra_tensors=_norm_tensors(sp, t))
        if on_task is not None:
            on_task(t, len(rows.get(t, [])), task_epochs(t, cfg))
        if t == "trajectory":
            svae, lc = build_trajectory(layout, cfg, seed)
            batches = DeviceTrajectorySource(sp, "train", device, steps=cfg.svae.l)  # built on the device
            train_trajectory(svae, lc, batches, spec, record(t))
        elif t == "rot":
            train_rot(build_rot(layout, cfg, seed), DeviceWindowSource(sp, "train", "rot", device), spec, record(t))
        else:
            train_timing(build_timing(layout, cfg, seed), DeviceWindowSource(sp, "train", "timing", device), spec,
                         record(t))
    log = [r for k in TASKS for r in rows.get(k, [])]
    if log:
        write_log(out / LOG_CSV, log)
    plotted = bool(log) and plot_losses(out / LOG_CSV, out / LOSS_PNG)
    return TrainedRun(out, tasks, log, resumed, plotted)

