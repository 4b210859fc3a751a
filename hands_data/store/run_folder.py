"""The run folder of ``hands-data train-reference`` / ``evaluate``, without torch.

File names, the ``run.json`` manifest, the ``metrics.json`` model (its JSON Schema is generated
into ``schemas/`` by ``hands-data schemas``, with no torch installed), the training log
(``log.csv``), the loss curves (``loss.png``, with matplotlib: the ``plots`` extra) and the
``report.md`` rendered from the metrics. ``docs/models.md`` describes the layout:

```
RUN/
  run.json                 RunManifest: split (path, sha256), seed, tasks, joints, T, device
  config.json              the resolved configuration (canonical JSON)
  trajectory.safetensors   SVAE + latent controller (weights, optimiser, RNG, log)
  rot.safetensors          ROT CVAE
  timing.safetensors       timing classifier
  log.csv                  one row per epoch of every model
  loss.png                 loss curves (matplotlib)
  metrics.json             Metrics (evaluate)
  report.md                the paper's tables, ours beside the paper's numbers (evaluate)
```
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from hands_data.atomic import atomic_path, atomic_write_text
from hands_data.domain.conventions import TASKS, Task  # re-exported: a run's tasks
from hands_data.domain.records import validate_versioned
from hands_data.errors import RunError
from hands_data.io.jsonfile import read_json_object

__all__ = [
    "CHECKPOINTS",
    "CONFIG_JSON",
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
RUN_SCHEMA_VERSION = "1.1"

RUN_JSON = "run.json"
CONFIG_JSON = "config.json"
LOG_CSV = "log.csv"
LOSS_PNG = "loss.png"
METRICS_JSON = "metrics.json"
REPORT_MD = "report.md"
CHECKPOINTS: dict[str, str] = {t: f"{t}.safetensors" for t in TASKS}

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
    notes: list[str] = Field(default_factory=list)


def read_metrics(run: str | Path) -> Metrics:
    """``RUN/metrics.json``; ``RunError`` when it is missing or invalid."""
    return _read_model(Path(run) / METRICS_JSON, Metrics)


#: (file stem, model) of the run folder's JSON files, for the schema writer.
SCHEMA_MODELS: tuple[tuple[str, type[BaseModel]], ...] = (("run_manifest", RunManifest), ("run_metrics", Metrics))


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


def plot_losses(log_csv: str | Path, png: str | Path) -> bool:
    """Loss curves of every model in ``log_csv`` into ``png``; ``False`` (nothing written)
    when matplotlib (the ``plots`` extra) is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import MaxNLocator
    except ImportError:
        return False
    import pandas as pd

    df = pd.read_csv(log_csv)
    models = [m for m in ("svae", "lc", "rot", "timing") if (df["model"] == m).any()]
    if not models:
        return False
    titles = {"svae": "SVAE (stage 1)", "lc": "latent controller (stage 2)", "rot": "ROT CVAE",
              "timing": "timing classifier"}
    fig, axes = plt.subplots(1, len(models), figsize=(4.2 * len(models), 3.4), squeeze=False)
    for ax, m in zip(axes[0], models, strict=True):
        d = df[df["model"] == m]
        for col, style in (("loss", "-"), ("rec", "--"), ("kl", ":")):  # kl: KL(q || p_LC) for the LC
            if d[col].notna().any() and not (col == "rec" and m == "timing"):
                ax.plot(d["epoch"], d[col], style, marker="o", markersize=3, label=col)
        ax.set_title(titles[m])
        ax.set_xlabel("epoch")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_yscale("log" if (d["loss"] > 0).all() else "linear")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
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
    L = [
        "# Reference models: evaluation",
        "",
        f"Split `{m.run.split_name}` (sha256 `{m.run.split_sha256[:12]}`), test participants "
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
