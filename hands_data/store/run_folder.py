"""The run folder of ``hands-data train-reference`` / ``evaluate``, without torch.

File names, the ``run.json`` manifest, the ``metrics.json`` model (its JSON Schema is generated
into ``schemas/`` by ``hands-data schemas``, with no torch installed), the training log
(``log.csv``), the loss curves (``loss.png``, with matplotlib: the ``plots`` extra) and the
``report.md`` rendered from the metrics. ``docs/models.md`` describes the layout:

```
RUN/
  run.json                 RunManifest: split (path, sha256), seed, tasks, joints, T, device, config source
  config.json              the resolved configuration (canonical JSON; T and l the split's unless set)
  trajectory.safetensors   SVAE + latent controller (weights, optimiser, RNG, log)
  rot.safetensors          ROT CVAE
  timing.safetensors       timing classifier
  log.csv                  one row per epoch of every model
  loss.png                 loss curves (matplotlib)
  metrics.json             Metrics (evaluate)
  report.md                the paper's tables, ours beside the paper's numbers (evaluate)
```

A run of a split made with folds (``hands-data split --folds K``) is a folder of runs, one per
fold, each an ordinary run folder written by its own ``train-reference`` (``--fold i``: one
job per fold, which writes nothing outside its fold's folder but the two files of the root,
the same bytes from every job, written when missing):

```
RUN/
  .hands-data-output.json  the output marker (kind run), as every run's
  folds.json               FoldsManifest: the split of folds (path, name, K), each fold's split.json sha256
  fold-<i>/                fold i's run folder (the layout above), from train-reference --fold i
  metrics.json             FoldsMetrics (evaluate RUN): each fold's headline metrics, mean and sd over folds
  report.md                mean +- sd beside the paper's numbers, then one row per fold (evaluate RUN)
```
"""

from __future__ import annotations

import json
import math
import os
import stat
import statistics
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from hands_data.atomic import atomic_path, atomic_write_text
from hands_data.domain.conventions import TASKS, Task  # re-exported: a run's tasks
from hands_data.domain.records import validate_versioned
from hands_data.errors import OutputExistsError, OutputPlaceError, RunError, printable
from hands_data.io.jsonfile import read_json_object
from hands_data.store.layout import STATE_DIR, split_fold_dir, split_fold_index
from hands_data.store.outputs import MARKER_NAME, check_output_folder, container_of, place_stat, read_marker

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = [
    "CHECKPOINTS",
    "CONFIG_JSON",
    "FOLDS_JSON",
    "HEADLINES",
    "MODELS",
    "ConfigSource",
    "EpochsRun",
    "FoldsManifest",
    "FoldsMetrics",
    "VersusPaper",
    "check_fold_folder",
    "check_folds_folder",
    "fold_dir",
    "fold_stats",
    "headline_metrics",
    "is_folds_run",
    "loss_figure",
    "read_folds_manifest",
    "render_folds_report",
    "versus_paper_lines",
    "LOG_CSV",
    "LOSS_PNG",
    "METRICS_JSON",
    "REPORT_MD",
    "RUN_JSON",
    "RUN_SCHEMA_VERSION",
    "SCHEMA_MODELS",
    "TASKS",
    "JointImportance",
    "Metrics",
    "RunManifest",
    "json_schemas",
    "plot_losses",
    "read_metrics",
    "read_run_manifest",
    "render_report",
    "write_log",
]

#: 1.1: ``split.dataset_manifest_sha256`` (run.json) and ``run.dataset_manifest_sha256`` (metrics.json).
#: 1.2: ``config_source`` (run.json); ``run.fold`` and ``versus_paper`` (metrics.json); ``folds.json``
#: and the ``metrics.json`` of a run of folds (``FoldsManifest``, ``FoldsMetrics``).
RUN_SCHEMA_VERSION = "1.2"

RUN_JSON = "run.json"
CONFIG_JSON = "config.json"
LOG_CSV = "log.csv"
LOSS_PNG = "loss.png"
METRICS_JSON = "metrics.json"
REPORT_MD = "report.md"
CHECKPOINTS: dict[str, str] = {t: f"{t}.safetensors" for t in TASKS}
#: The manifest of a run of folds (``RUN/folds.json``); each fold's run is in :func:`fold_dir`.
FOLDS_JSON = "folds.json"
#: The models of each task, in log order: the epochs the report counts against the paper's.
MODELS: dict[str, tuple[str, ...]] = {"trajectory": ("svae", "lc"), "rot": ("rot",), "timing": ("timing",)}


def fold_dir(fold: int) -> str:
    """The folder of fold ``fold``'s run inside a run of folds: ``fold-<i>``, named as the
    split's fold folders are (``hands_data.store.layout.split_fold_dir``)."""
    return split_fold_dir(fold)

#: Columns of ``log.csv`` (one row per epoch; ``model`` is svae, lc, rot or timing).
LOG_COLUMNS = ("task", "model", "stage", "epoch", "lr", "beta", "p", "loss", "rec", "kl", "steps", "seconds")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


# --- run.json --------------------------------------------------------------------------------
class SplitRef(_Model):
    """The split a run trains on."""

    path: str = Field(description="absolute path of the split folder when the run was made")
    name: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="sha256 of its split.json")
    test_participants: list[str]
    dataset_manifest_sha256: str | None = Field(
        None, pattern=r"^[0-9a-f]{64}$",
        description="sha256 of the dataset.json the split was made from (1.1; absent in runs of 1.0)")


class ConfigSource(_Model):
    """The ``--config`` a run was trained with."""

    kind: Literal["preset", "file", "python"] = Field(
        description="a preset (smoke, paper), a config file, or a ModelsConfig given in Python")
    name: str = Field(description="the preset's name or the file's path as given; 'python' for a ModelsConfig")

    def label(self) -> str:
        """``smoke (preset)``, ``cfg.yaml (config file)``, ``a ModelsConfig given in Python``."""
        if self.kind == "python":
            return "a ModelsConfig given in Python"
        return f"{self.name} ({'preset' if self.kind == 'preset' else 'config file'})"


class RunManifest(_Model):
    """``run.json``: what a run was trained on and with."""

    schema_version: str = RUN_SCHEMA_VERSION
    tool: str = "hands-data"
    tool_version: str
    torch_version: str
    tasks: list[Task]
    split: SplitRef
    seed: int
    device: str
    joints: list[str]
    T: int = Field(ge=2)
    config: str = CONFIG_JSON
    config_source: ConfigSource | None = Field(
        default=None, description="the --config it was trained with (1.2; absent in runs of 1.0 and 1.1)")
    checkpoints: dict[str, str]


def _read_model(path: Path, model: type[BaseModel]) -> Any:
    if not path.is_file():
        raise RunError(f"no {path.name}; not a run folder of train-reference (or an incomplete one)",
                       path=path.parent)
    raw = read_json_object(path, RunError, max_bytes=64 << 20)
    return validate_versioned(raw, model, path, reads=RUN_SCHEMA_VERSION, what=path.name, error=RunError)


def read_run_manifest(run: str | Path) -> RunManifest:
    """``RUN/run.json``; ``RunError`` when it is missing or invalid."""
    return _read_model(Path(run) / RUN_JSON, RunManifest)


# --- metrics.json ----------------------------------------------------------------------------
class Pooled(_Model):
    """A per-sample value pooled per activity; ``n`` samples per activity."""

    per_activity: dict[str, float]
    n: dict[str, int]
    overall_micro: float | None = Field(description="all samples pooled")
    overall_macro: float | None = Field(description="mean of the per-activity values")
    event_mean: dict[str, float] | None = Field(default=None, description="mean of per-event means, per activity")


class TrajectoryBlock(_Model):
    """End-effector errors (cm) of one predictor: Euclidean (primary) and mean per axis."""

    mae_cm: Pooled
    mae_axis_cm: Pooled


class KalmanInfo(_Model):
    """Settings of the activation-region + Kalman baseline as evaluated."""

    palm_source: str = Field(description="where the user's palm track came from")
    k_pred: int
    stop_distance: float
    v_max: float
    sigma_a: float
    sigma_m: float
    q_model: str


class TrajectoryMetrics(_Model):
    """SVAE (spec §2.8): event frames ``[t_on, t_end)`` of the test events; non-AR with the
    ground-truth history, AR one rollout per event from ``t_on``."""

    frames: Literal["events"] = "events"
    n_events: int
    n_events_skipped: int = Field(description="events without T frames of history before t_on")
    n_frames: int
    ar_horizon: int | None
    non_ar: dict[str, TrajectoryBlock] = Field(
        description="lc_mean (deployable, paper-comparable), posterior_mean (sees the future), zero (those of "
                    "svae.eval.latent), copy_last, const_vel")
    ar: dict[str, TrajectoryBlock] = Field(
        description="lc_mean, posterior_mean, zero (those of svae.eval.latent), hold, kalman")
    all_frames_non_ar: dict[str, TrajectoryBlock] | None = Field(
        default=None, description="every test trajectory window (svae.eval.frames = all)")
    kalman: KalmanInfo


class RotBlock(_Model):
    """ROT errors: palm-midpoint position (cm), direction angle and mean Euler-angle error (rad)."""

    mae_cm: Pooled
    angle_rad: Pooled
    meae_rad: Pooled


class RotMetrics(_Model):
    """ROT CVAE (spec §3.5) on the test rot windows (approach frames), and at the onset only."""

    n_windows: int
    n_onset_windows: int
    test_z: str
    model: RotBlock
    train_mean: RotBlock
    at_onset: dict[str, RotBlock] = Field(description="model, train_mean: windows ending at t_on")


class TimingBlock(_Model):
    """Timing metrics of one activity (or overall): per event (primary) and per frame."""

    n_events: int
    event_acc: float | None
    event_acc_kn: str
    event_hit_acc: float | None
    event_hit_acc_kn: str
    frame_acc: float | None
    balanced_acc: float | None
    f1: float | None
    false_alarm_rate: float | None
    false_alarm_kn: str
    onset_error_ms_mean: float | None
    onset_error_ms_median: float | None


class TimingResult(_Model):
    per_activity: dict[str, TimingBlock]
    overall_micro: TimingBlock
    overall_macro: dict[str, float | None]


class TimingMetrics(_Model):
    """Timing classifier (spec §4.3) on every frame of the test takes, and the majority class."""

    threshold: float
    tol_frames: int
    debounce: int
    n_frames: int = Field(description="frames with a window (frames before T - 1 have probability 0)")
    majority_class: int
    model: TimingResult
    majority: TimingResult


class ImportanceScores(_Model):
    score: list[float] = Field(description="per joint, in the order of joints")
    rank: list[str] = Field(description="joint names, most important first")


class JointImportance(_Model):
    """Gradient sensitivity per joint (spec §6) on z-scored test inputs."""

    output: str
    n_windows: int
    joints: list[str]
    position: ImportanceScores
    rotation: ImportanceScores


class ModelProgress(_Model):
    stage: int
    epoch: int
    epochs: int = Field(description="epochs of the whole schedule (both stages for the SVAE)")
    done: int = Field(description="epochs trained")
    complete: bool


class EpochsRun(_Model):
    """One model's epochs: trained, in the config's schedule, in the paper's."""

    run: int = Field(description="epochs trained")
    config: int = Field(description="epochs of the config's schedule")
    paper: int = Field(description="epochs of the paper's schedule")


class VersusPaper(_Model):
    """What a run is beside the paper's: its config, its epochs against the paper's schedule,
    and whether its numbers can be read as a reproduction of the paper's."""

    config: ConfigSource | None = Field(description="the --config of the run (None: a run of hands-data < 1.2)")
    epochs: dict[str, EpochsRun] = Field(description="svae, lc, rot, timing: the models of the run's tasks")
    below_schedule: list[str] = Field(description="models trained for fewer epochs than the paper's schedule")
    config_differs: list[str] = Field(
        description="dotted keys whose value differs from the paper's configuration (common.threads and "
                    "common.seed aside)")
    reproduction: bool = Field(description="the paper's configuration, trained for the paper's whole schedule")


#: The names of the models in the report's words.
_MODEL_NAMES = {"svae": "SVAE", "lc": "LC", "rot": "ROT", "timing": "timing"}


def versus_paper_lines(v: VersusPaper | None) -> list[str]:
    """Two sentences (plain text, backquotes aside) that say what a run is: the config and the
    epochs against the paper's schedule, then whether its numbers are a reproduction of the
    paper's (the first lines of ``report.md`` and of the CLI's summaries)."""
    if v is None:
        return ["Config and schedule not recorded (a run of hands-data before 1.2): compare its numbers with the "
                "paper's only knowing how it was trained."]
    config = v.config.label() if v.config is not None else "not recorded"
    epochs = ", ".join(f"{_MODEL_NAMES.get(m, m)} {e.run}/{e.paper}" for m, e in v.epochs.items())
    first = f"Config: {config}. Epochs trained against the paper's schedule: {epochs}."
    if v.reproduction:
        return [first, "The paper's configuration and its whole schedule: these numbers are comparable with the "
                       "paper's."]
    why = []
    if v.below_schedule:
        why.append(f"below the paper's schedule ({', '.join(_MODEL_NAMES.get(m, m) for m in v.below_schedule)})")
    if v.config_differs:
        keys = ", ".join(v.config_differs[:8]) + (", ..." if len(v.config_differs) > 8 else "")
        why.append(f"the config differs from the paper's in {len(v.config_differs)} "
                   f"key{'s' if len(v.config_differs) > 1 else ''} ({keys})")
    if not why:  # a model without its schedule, say
        why.append("not the paper's setup")
    text = " and ".join(why)
    return [first, f"{text[0].upper()}{text[1:]}: these numbers are not a reproduction of the paper's."]


class FoldRef(_Model):
    index: int = Field(ge=0)
    count: int = Field(ge=2)


class MetricsRun(_Model):
    seed: int
    split_name: str
    split_sha256: str
    dataset_manifest_sha256: str | None = Field(
        None, pattern=r"^[0-9a-f]{64}$",
        description="sha256 of the dataset.json the split was made from (1.1; absent in metrics of 1.0)")
    test_participants: list[str]
    tasks: list[Task]
    device: str
    fold: FoldRef | None = Field(default=None, description="the fold of the split, for a split made with folds (1.2)")


class Metrics(_Model):
    """``metrics.json``: the evaluation of a run in the paper's layout (cm, rad, fractions)."""

    schema_version: str = RUN_SCHEMA_VERSION
    tool_version: str
    run: MetricsRun
    progress: dict[str, ModelProgress]
    trajectory: TrajectoryMetrics | None = None
    rot: RotMetrics | None = None
    timing: TimingMetrics | None = None
    importance: dict[str, JointImportance] = Field(default_factory=dict)
    paper: dict[str, str] = Field(description="the paper's published numbers, labelled as the paper's")
    versus_paper: VersusPaper | None = Field(
        default=None, description="config, epochs against the paper's schedule, reproduction or not (1.2)")
    notes: list[str] = Field(default_factory=list)


def read_metrics(run: str | Path) -> Metrics:
    """``RUN/metrics.json``; ``RunError`` when it is missing or invalid."""
    return _read_model(Path(run) / METRICS_JSON, Metrics)


#: The headline metrics: name (a field of ``hands_data.models.paper.PaperNumbers``, so the
#: paper's column is ``Metrics.paper[name]``) -> (label, unit).
HEADLINES: dict[str, tuple[str, str]] = {
    "trajectory_mae_non_ar_cm": ("trajectory MAE, non-AR (LC mean)", "cm"),
    "trajectory_mae_ar_cm": ("trajectory MAE, AR (LC mean)", "cm"),
    "rot_mae_cm": ("ROT MAE", "cm"),
    "rot_meae_rad": ("ROT MEAE", "rad"),
    "timing_accuracy_overall_pct": ("timing event accuracy", "%"),
}


def headline_metrics(m: Metrics) -> dict[str, float | None]:
    """The :data:`HEADLINES` of one evaluation (overall, micro: every sample pooled), ``None``
    where the run has not that task (or, for the trajectory, was not evaluated with the LC mean)."""
    out: dict[str, float | None] = dict.fromkeys(HEADLINES)
    t = m.trajectory
    if t is not None and "lc_mean" in t.non_ar:
        out["trajectory_mae_non_ar_cm"] = t.non_ar["lc_mean"].mae_cm.overall_micro
        out["trajectory_mae_ar_cm"] = t.ar["lc_mean"].mae_cm.overall_micro
    if m.rot is not None:
        out["rot_mae_cm"] = m.rot.model.mae_cm.overall_micro
        out["rot_meae_rad"] = m.rot.model.meae_rad.overall_micro
    if m.timing is not None:
        acc = m.timing.model.overall_micro.event_acc
        out["timing_accuracy_overall_pct"] = None if acc is None else 100 * acc
    return out


# --- a run of folds: folds.json and its metrics.json -------------------------------------------
class FoldsSplitRef(_Model):
    """The split of folds a run of folds trains on."""

    path: str = Field(description="absolute path of the split's folder (the one holding fold-<i>/)")
    name: str
    folds: int = Field(ge=2, description="K: the folds of the split")


class FoldEntry(_Model):
    index: int = Field(ge=0)
    dir: str = Field(description="the fold's run folder, relative to RUN (fold-<i>)")
    split_sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="sha256 of the fold's split.json")


class FoldsManifest(_Model):
    """``folds.json``: a run of folds; the same bytes from every fold's job (no time, no tasks)."""

    schema_version: str = RUN_SCHEMA_VERSION
    tool: str = "hands-data"
    kind: Literal["folds"] = "folds"
    split: FoldsSplitRef
    folds: list[FoldEntry]


class FoldResult(_Model):
    """One fold of a run of folds, as ``evaluate RUN`` found it."""

    index: int
    dir: str
    status: Literal["evaluated", "missing"]
    problem: str | None = Field(default=None, description="why a missing fold was not evaluated")
    test_participants: list[str] = Field(default_factory=list)
    headline: dict[str, float | None] = Field(default_factory=dict, description="HEADLINES of its metrics.json")


class FoldStat(_Model):
    """One headline metric over the evaluated folds."""

    label: str
    unit: str
    values: list[float] = Field(description="per evaluated fold with the metric, in fold order")
    n: int
    mean: float | None
    sd: float | None = Field(description="sample standard deviation (n - 1); None below 2 folds")
    paper: str | None = Field(description="the paper's published number, labelled as the paper's")


class FoldsMetrics(_Model):
    """``metrics.json`` of a run of folds: the headline metrics per fold and over folds."""

    schema_version: str = RUN_SCHEMA_VERSION
    tool_version: str
    kind: Literal["folds"] = "folds"
    split: FoldsSplitRef
    folds: list[FoldResult]
    missing: list[int] = Field(description="folds not evaluated (not trained, interrupted, being written)")
    summary: dict[str, FoldStat] = Field(description="HEADLINES over the evaluated folds")
    versus_paper: VersusPaper | None = Field(description="the folds' config and their fewest epochs per model")
    paper: dict[str, str]
    notes: list[str] = Field(default_factory=list)


def fold_stats(values: Sequence[float | None]) -> tuple[list[float], float | None, float | None]:
    """``(values present, mean, sample sd)``; the sd needs two values, the mean one."""
    xs = [float(v) for v in values if v is not None and math.isfinite(v)]
    mean = statistics.fmean(xs) if xs else None
    sd = statistics.stdev(xs) if len(xs) >= 2 else None
    return xs, mean, sd


def read_folds_manifest(run: str | Path) -> FoldsManifest:
    """``RUN/folds.json``; ``RunError`` when it is missing or invalid."""
    return _read_model(Path(run) / FOLDS_JSON, FoldsManifest)


def is_folds_run(run: str | Path) -> bool:
    """Whether ``run`` is a run of folds: a real folder with a run marker and a ``folds.json``."""
    p = Path(run)
    try:
        if not stat.S_ISDIR(os.lstat(p).st_mode) or not stat.S_ISREG(os.lstat(p / FOLDS_JSON).st_mode):
            return False
    except OSError:
        return False
    marker = read_marker(p)
    return marker is not None and marker.kind == "run"


#: The names a run of folds holds at its root (and their atomic temporaries, ``.<name>.*.tmp``).
_FOLDS_ROOT_NAMES = (MARKER_NAME, FOLDS_JSON, METRICS_JSON, REPORT_MD, STATE_DIR)


def _folds_root_only(out: Path) -> bool:
    """Whether ``out`` (a folder) holds only what a run of folds does, so that another fold's
    job may be making it now: the root files, their temporaries and ``fold-<i>/`` folders."""
    with os.scandir(out) as it:
        for e in it:
            if e.name in _FOLDS_ROOT_NAMES:
                continue
            if split_fold_index(e.name) is not None and e.is_dir(follow_symlinks=False):
                continue
            if e.name.endswith(".tmp") and any(e.name.startswith(f".{n}.") for n in _FOLDS_ROOT_NAMES):
                continue
            return False
    return True


def check_folds_folder(out: str | Path, *, force: bool) -> None:
    """Refuse a ``RUN`` that may not hold the runs of folds (``OutputPlaceError``): a link, a
    file, a place inside a dataset, split or other output, a folder of the user's or of another
    output. An empty or missing folder is fine, and so is a run of folds or one that another
    fold's job is making (only the files of a run of folds); an ordinary run is refused
    (``OutputExistsError``) unless ``force``, which replaces it."""
    out = Path(out)
    st = place_stat(out)
    if st is not None and stat.S_ISDIR(st.st_mode) and _folds_root_only(out):
        here = container_of(out.parent)
        if here is not None:
            raise OutputPlaceError(f"{out}: is inside {here[1]} ({here[0]}); a reference-model run is written "
                                   "outside datasets, splits and other outputs: choose another --out", path=out)
        marker = read_marker(out)
        if marker is not None and marker.kind != "run":
            check_output_folder(out, "run", force=True)  # names the other kind
        return
    check_output_folder(out, "run", force=True)  # a link, a file, inside a container, the user's, another kind
    if st is not None and not force:
        raise OutputExistsError(f"{out}: holds a run of an ordinary split, not of folds", path=out, remedy="force")


def check_fold_folder(out: str | Path, split_sha256: str, *, replace: bool,
                      manifest: FoldsManifest | None = None) -> int | None:
    """For ``out`` = ``RUN/fold-<i>`` inside a run of folds (:func:`is_folds_run`, or the one
    ``manifest`` will make): the fold ``i``, after refusing a link, a file, a folder that is not
    a run (``OutputPlaceError``), a split that is not fold ``i`` of ``RUN/folds.json``
    (``RunError``) and, unless ``replace``, a run there already (``OutputExistsError``).
    ``None`` when ``out`` is not such a fold folder (the ordinary rules apply)."""
    out = Path(out)
    index = split_fold_index(out.name)
    if index is None or (manifest is None and not is_folds_run(out.parent)):
        return None
    man = manifest if manifest is not None else read_folds_manifest(out.parent)
    entry = next((f for f in man.folds if f.index == index), None)
    if entry is None:
        raise RunError(f"{out.parent} holds the {man.split.folds} folds of {man.split.path}; there is no fold "
                       f"{index}", path=out)
    if entry.split_sha256 != split_sha256:
        raise RunError(f"{out.parent} holds the folds of {man.split.path}; fold {index} is its "
                       f"{split_fold_dir(index)}/split.json (sha256 {entry.split_sha256[:12]}), not this split "
                       f"(sha256 {split_sha256[:12]}): train it with --split {man.split.path} --fold {index}", path=out)
    st = place_stat(out)
    if st is None:
        return index
    if stat.S_ISLNK(st.st_mode):
        raise OutputPlaceError(f"{out}: is a symbolic link; an output is written only to a real folder", path=out)
    if not stat.S_ISDIR(st.st_mode):
        raise OutputPlaceError(f"{out}: is a file, not a folder", path=out)
    names = sorted(os.listdir(out))
    if not names:
        return index
    marker = read_marker(out)
    if marker is None or marker.kind != "run":
        shown = ", ".join(printable(n, 80) for n in names[:6]) + (", …" if len(names) > 6 else "")
        raise OutputPlaceError(f"{out}: is a folder that hands-data did not make as a run (it holds {shown}); "
                               "empty it, or remove it", path=out)
    if not replace:
        raise OutputExistsError(f"{out}: holds fold {index}'s run already", path=out, remedy="force")
    return index


#: (file stem, model) of the run folder's JSON files, for the schema writer.
SCHEMA_MODELS: tuple[tuple[str, type[BaseModel]], ...] = (
    ("run_manifest", RunManifest), ("run_metrics", Metrics), ("run_folds", FoldsManifest),
    ("run_folds_metrics", FoldsMetrics),
)


def json_schemas() -> dict[str, str]:
    """File name -> JSON text of ``run.json``'s and ``metrics.json``'s JSON Schemas."""
    out = {}
    for stem, model in SCHEMA_MODELS:
        schema = model.model_json_schema()
        schema["$id"] = f"https://hands-data.invalid/schemas/{stem}.schema.json"
        out[f"{stem}.schema.json"] = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    return out


# --- log and loss curves ---------------------------------------------------------------------
def write_log(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """``log.csv`` (atomically): one row per epoch, columns :data:`LOG_COLUMNS`."""
    import pandas as pd

    df = pd.DataFrame([{c: r.get(c) for c in LOG_COLUMNS} for r in rows], columns=list(LOG_COLUMNS))
    atomic_write_text(path, df.to_csv(index=False))


#: Each panel of ``loss.png``: its title and the y axis's label (which loss ``loss`` is).
LOSS_PANELS: dict[str, tuple[str, str]] = {
    "svae": ("SVAE (stage 1)", "loss = rec + β·KL (rec: z-scored MSE of the next EE)"),
    "lc": ("latent controller (stage 2)", "loss = KL(q ‖ p_LC) (+ rec after the KL-only epochs)"),
    "rot": ("ROT CVAE", "loss = rec + β·KL (rec: ½ |[p, q] error|²)"),
    "timing": ("timing classifier", "loss = binary cross-entropy"),
}


def loss_figure(log: pd.DataFrame) -> Figure | None:
    """The loss curves of every model in ``log`` (``log.csv``'s columns): one panel per model,
    x "epoch", y the model's loss (:data:`LOSS_PANELS`), with ``rec`` and ``kl`` where logged;
    ``None`` when the log has no model. Needs matplotlib; the caller closes the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    models = [m for m in LOSS_PANELS if (log["model"] == m).any()]
    if not models:
        return None
    fig, axes = plt.subplots(1, len(models), figsize=(4.6 * len(models), 3.6), squeeze=False)
    for ax, m in zip(axes[0], models, strict=True):
        d = log[log["model"] == m]
        for col, style in (("loss", "-"), ("rec", "--"), ("kl", ":")):  # kl: KL(q || p_LC) for the LC
            if d[col].notna().any() and not (col == "rec" and m == "timing"):
                ax.plot(d["epoch"], d[col], style, marker="o", markersize=3, label=col)
        title, ylabel = LOSS_PANELS[m]
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.set_ylabel(ylabel, fontsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        if d["epoch"].nunique() == 1:  # one epoch: one tick, not a float axis around it
            e = int(d["epoch"].iloc[0])
            ax.set_xticks([e])
            ax.set_xlim(e - 0.5, e + 0.5)
        ax.set_yscale("log" if (d["loss"] > 0).all() else "linear")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    return fig


def plot_losses(log_csv: str | Path, png: str | Path) -> bool:
    """Loss curves of every model in ``log_csv`` into ``png`` (:func:`loss_figure`); ``False``
    (nothing written) when matplotlib (the ``plots`` extra) is not installed or the log is empty."""
    try:
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    import pandas as pd

    fig = loss_figure(pd.read_csv(log_csv))
    if fig is None:
        return False
    try:
        with atomic_path(png) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
    finally:
        plt.close(fig)
    return True


# --- report.md -------------------------------------------------------------------------------
def _num(v: float | None, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out


def _pooled_rows(
    blocks: Mapping[str, Pooled | None], order: Sequence[str], paper: str, digits: int = 2
) -> list[list[str]]:
    """Rows per activity, then overall micro and macro; a missing predictor reads ``n/a``."""
    first = next(b for b in (blocks.get(k) for k in order) if b is not None)  # a baseline at least
    rows = []

    def cell(k: str, get: Callable[[Pooled], float | None]) -> str:
        b = blocks.get(k)
        return "n/a" if b is None else _num(get(b), digits)

    def of_activity(act: str) -> Callable[[Pooled], float | None]:
        return lambda b: b.per_activity.get(act)

    for act in first.per_activity:
        rows.append([act, str(first.n[act])] + [cell(k, of_activity(act)) for k in order] + [paper])
    n = str(sum(first.n.values()))
    rows.append(["**overall (micro)**", n] + [cell(k, lambda b: b.overall_micro) for k in order] + [paper])
    rows.append(["overall (macro)", n] + [cell(k, lambda b: b.overall_macro) for k in order] + [paper])
    return rows


def _short(label: str) -> str:
    """``"2.1-2.71 cm (paper, range over activities)"`` -> ``"2.1-2.71 cm"``."""
    return label.split(" (", 1)[0]


def render_report(m: Metrics) -> str:
    """``report.md``: the paper's tables with our numbers and, in a column of its own, the
    paper's published ones (labelled as the paper's)."""
    paper = {k: _short(v) for k, v in m.paper.items()}
    fold = f", fold {m.run.fold.index} of {m.run.fold.count}" if m.run.fold is not None else ""
    L = [
        "# Reference models: evaluation",
        "",
        *[f"**{line}**" for line in versus_paper_lines(m.versus_paper)],
        "",
        f"Split `{m.run.split_name}`{fold} (sha256 `{m.run.split_sha256[:12]}`), test participants "
        f"{', '.join(m.run.test_participants)}; seed {m.run.seed}; device {m.run.device}; hands-data {m.tool_version}.",
        "Columns marked *paper* are the 3HANDS paper's published numbers (ranges over activities where "
        "the paper gives ranges); every other column is this run.",
        "",
    ]
    for task, p in m.progress.items():
        if not p.complete:
            L.append(f"**{task}: training incomplete** ({p.done} of {p.epochs} epochs).")
    if any(not p.complete for p in m.progress.values()):
        L.append("")
    t = m.trajectory
    if t is not None:
        L += [
            "## Trajectory (SVAE + latent controller)",
            "",
            f"Euclidean MAE in cm over the frames of {t.n_events} test handover events "
            f"({t.n_frames} frames; {t.n_events_skipped} events skipped: fewer than T frames before "
            "the onset). SVAE columns: latent = LC mean (deployable, the paper's setting), posterior "
            "mean (sees the future: an upper bound), z = 0.",
            "",
            "### Non-autoregressive (ground-truth robot history)",
            "",
        ]
        order = ["lc_mean", "posterior_mean", "zero", "copy_last", "const_vel"]
        L += _table(["activity", "frames", "SVAE (LC mean)", "SVAE (posterior)", "SVAE (z = 0)", "copy-last",
                     "const-vel", "*paper* (range over activities)"],
                    _pooled_rows({k: t.non_ar[k].mae_cm if k in t.non_ar else None for k in order}, order,
                                 paper.get("trajectory_mae_non_ar_cm", "n/a")))
        L += ["", "### Autoregressive (one rollout per event from its onset)", ""]
        order = ["lc_mean", "posterior_mean", "zero", "hold", "kalman"]
        L += _table(["activity", "frames", "SVAE (LC mean)", "SVAE (posterior)", "SVAE (z = 0)", "hold",
                     "Kalman baseline", "*paper* (range over activities)"],
                    _pooled_rows({k: t.ar[k].mae_cm if k in t.ar else None for k in order}, order,
                                 paper.get("trajectory_mae_ar_cm", "n/a")))
        k = t.kalman
        L += ["", f"Kalman baseline: palm from {k.palm_source}; k_pred {k.k_pred} frames, stop "
                  f"{k.stop_distance} m, v_max {k.v_max} m/s, sigma_a {k.sigma_a}, sigma_m {k.sigma_m} "
                  f"({k.q_model}).", ""]
    r = m.rot
    if r is not None:
        pm, pe = paper.get("rot_mae_cm", "n/a"), paper.get("rot_meae_rad", "n/a")
        L += ["## Region of transfer (ROT CVAE)", "",
              f"{r.n_windows} test windows ending in the approach `[t_on, t_tr)` of each event; test-time "
              f"z = {r.test_z}. Position: Euclidean MAE (cm) of the palm midpoint at transfer; angle: geodesic "
              "angle of the giver->receiver direction (rad); MEAE: mean of the yaw and pitch errors (rad).", ""]
        rows = []
        for act in r.model.mae_cm.per_activity:
            rows.append([act, str(r.model.mae_cm.n[act])]
                        + [_num(b.per_activity.get(act), d) for b, d in (
                            (r.model.mae_cm, 2), (r.train_mean.mae_cm, 2), (r.model.angle_rad, 3),
                            (r.train_mean.angle_rad, 3), (r.model.meae_rad, 3), (r.train_mean.meae_rad, 3))]
                        + [pm, pe])
        for label, attr in (("**overall (micro)**", "overall_micro"), ("overall (macro)", "overall_macro")):
            rows.append([label, str(r.n_windows)] + [_num(getattr(b, attr), d) for b, d in (
                (r.model.mae_cm, 2), (r.train_mean.mae_cm, 2), (r.model.angle_rad, 3), (r.train_mean.angle_rad, 3),
                (r.model.meae_rad, 3), (r.train_mean.meae_rad, 3))] + [pm, pe])
        L += _table(["activity", "windows", "MAE cm", "MAE cm, train mean", "angle rad", "angle, train mean",
                     "MEAE rad", "MEAE, train mean", "*paper*: MAE (range)", "*paper*: MEAE (range)"], rows)
        on = r.at_onset
        if on:
            L += ["", f"At the onset only ({r.n_onset_windows} windows): MAE "
                      f"{_num(on['model'].mae_cm.overall_micro)} cm "
                      f"(train mean {_num(on['train_mean'].mae_cm.overall_micro)} cm), angle "
                      f"{_num(on['model'].angle_rad.overall_micro, 3)} rad (train mean "
                      f"{_num(on['train_mean'].angle_rad.overall_micro, 3)} rad)."]
        L.append("")
    tm = m.timing
    if tm is not None:
        pt = paper.get("timing_accuracy_overall_pct", "n/a")
        L += ["## Handover timing (classifier)", "",
              f"Per event: the first frame with p >= {tm.threshold} in `[max(previous end, t_on - 2T), t_tr]` is "
              f"correct when within {tm.tol_frames} frames of the onset (k/n beside each accuracy). Per frame: "
              f"p >= {tm.threshold} against the approach label over {tm.n_frames} frames. Majority class: "
              f"{tm.majority_class} (a constant prediction).", ""]
        rows = []
        acts = list(tm.model.per_activity)
        for act in acts:
            a, b = tm.model.per_activity[act], tm.majority.per_activity[act]
            rows.append([act, str(a.n_events), a.event_acc_kn, b.event_acc_kn, a.event_hit_acc_kn, _pct(a.frame_acc),
                         _pct(b.frame_acc), _pct(a.balanced_acc), _num(a.f1), a.false_alarm_kn, ""])
        a, b = tm.model.overall_micro, tm.majority.overall_micro
        rows.append(["**overall (micro)**", str(a.n_events), a.event_acc_kn, b.event_acc_kn, a.event_hit_acc_kn,
                     _pct(a.frame_acc), _pct(b.frame_acc), _pct(a.balanced_acc), _num(a.f1), a.false_alarm_kn, pt])
        mm, mb = tm.model.overall_macro, tm.majority.overall_macro
        rows.append(["overall (macro)", "", _pct(mm.get("event_acc")), _pct(mb.get("event_acc")),
                     _pct(mm.get("event_hit_acc")), _pct(mm.get("frame_acc")), _pct(mb.get("frame_acc")),
                     _pct(mm.get("balanced_acc")), _num(mm.get("f1")), "", ""])
        L += _table(["activity", "events", "event acc", "event acc, majority", "hit acc", "frame acc",
                     "frame acc, majority", "balanced acc", "F1", "false alarms", "*paper*: accuracy (overall)"], rows)
        a = tm.model.overall_micro
        L += ["", f"Onset error of the detected events: mean {_num(a.onset_error_ms_mean, 0)} ms, median "
                  f"{_num(a.onset_error_ms_median, 0)} ms.", ""]
    if m.importance:
        L += ["## Joint importance (gradient sensitivity)", "",
              "Mean |d output / d input| per joint over z-scored test inputs, position and rotation channels "
              "separately; the ten most important joints. *paper*: the paper shows joint importance as a "
              "figure; its values are not transcribed here.", ""]
        rows = []
        for task, ji in m.importance.items():
            rows.append([task, "position", str(ji.n_windows), ", ".join(ji.position.rank[:10]), "not transcribed"])
            rows.append([task, "rotation", str(ji.n_windows), ", ".join(ji.rotation.rank[:10]), "not transcribed"])
        L += _table(["model", "channels", "windows", "top joints", "*paper*"], rows)
        L.append("")
    if m.notes:
        L += ["## Notes", ""] + [f"- {n}" for n in m.notes] + [""]
    return "\n".join(L)


def _stat(v: float | None, unit: str) -> str:
    digits = 3 if unit == "rad" else (1 if unit == "%" else 2)
    return "n/a" if v is None else f"{v:.{digits}f}"


def render_folds_report(m: FoldsMetrics) -> str:
    """``report.md`` of a run of folds: what it is, the headline metrics as mean ± sd over the
    evaluated folds beside the paper's numbers, then each fold's (its own tables are in
    ``fold-<i>/report.md``)."""
    done = [f for f in m.folds if f.status == "evaluated"]
    L = [
        f"# Reference models: evaluation over {m.split.folds} folds",
        "",
        *[f"**{line}**" for line in versus_paper_lines(m.versus_paper)],
        "",
        f"Split `{m.split.name}` ({m.split.folds} folds, {m.split.path}); folds evaluated: "
        f"{', '.join(str(f.index) for f in done) or 'none'}; missing: "
        f"{', '.join(str(i) for i in m.missing) or 'none'}.",
        "Mean ± sd over the evaluated folds (sd: the sample standard deviation, n - 1); every value is the "
        "fold's overall (micro) value; columns marked *paper* are the 3HANDS paper's published numbers.",
        "",
    ]
    header = ["metric", "mean ± sd (folds)", *[f"fold {f.index}" for f in done], "*paper*"]
    rows = []
    for name, st in m.summary.items():
        mean = _stat(st.mean, st.unit)
        cell = mean if st.sd is None else f"{mean} ± {_stat(st.sd, st.unit)}"
        rows.append([f"{st.label} ({st.unit})", f"{cell} ({st.n})",
                     *[_stat(f.headline.get(name), st.unit) for f in done], _short(st.paper or "n/a")])
    L += _table(header, rows)
    L += ["", "## Folds", ""]
    L += _table(["fold", "status", "test participants", "tables"],
                [[str(f.index), f.status if f.problem is None else f"{f.status}: {f.problem}",
                  ", ".join(f.test_participants) or "-", f"`{f.dir}/report.md`" if f.status == "evaluated" else "-"]
                 for f in m.folds])
    L.append("")
    if m.notes:
        L += ["## Notes", ""] + [f"- {n}" for n in m.notes] + [""]
    return "\n".join(L)
