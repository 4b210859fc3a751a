"""Batch sources over a split (``hands-data split``): the protocols of ``sources`` served from
``open_split(...)``'s per-frame arrays (memory maps when materialised) through ``Split.batch``.

Nothing copies the whole set: a batch reads its windows' rows and canonicalises them when it
is asked for (``docs/split.md``, "The batch function").

- ``SplitTrajectorySource``: the SVAE's training rollouts over a side's trajectory windows
  (start ``t0 = t_o + 1`` of each window; step ``k`` is ``Split.batch(..., rollout=k)``, in the
  canonical frame of ``t0 + k - 1``); a robot history given in world metres is put into that
  frame and z-scored with ``trajectory.robot``; ``to_world`` maps a z-scored canonical
  prediction back with the same frame.
- ``SplitEventSource``: the same protocol for evaluation rollouts from arbitrary start rows
  (the per-event protocol: ``t0 = t_on``); built with ``Split.batch_at``; future windows that
  would run past the take's end repeat its last frame (only the posterior latent reads them).
- ``SplitWindowSource``: ROT (``target = [z-scored p, q]``) and timing windows.

``split_layout``, ``split_hash``, ``config_for_split`` (the config with the split's window and
rollout where it leaves them to the split) and ``check_split_for`` tie a split to a run
configuration and refuse a split or config that cannot train a task, before any training
starts: that includes
the takes its windows and events lie in (``check_split_spans``; ``open_split`` checks that
their rows lie in the arrays), so a split whose files were changed is a ``SplitError`` naming
the file, never an ``IndexError`` halfway through.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import Tensor

from hands_data.atomic import sha256_file
from hands_data.domain.conventions import Task  # re-exported
from hands_data.errors import ModelConfigError, SplitError
from hands_data.models.config import ModelsConfig, set_split_keys, with_split_keys
from hands_data.models.layout import FeatureLayout
from hands_data.models.sources import Batch
from hands_data.split import Split
from hands_data.split.features import canonicalize_human, to_canonical_points, to_world_points
from hands_data.store.layout import SPLIT_ARRAYS_DIR, SPLIT_JSON, events_file, task_array_file

__all__ = [
    "SplitEventSource",
    "SplitTrajectorySource",
    "SplitWindowSource",
    "Task",
    "check_split_for",
    "check_split_spans",
    "config_for_split",
    "split_hash",
    "split_layout",
]

Side = Literal["train", "test"]


def split_layout(split: Split) -> FeatureLayout:
    """The feature layout of a split's windows: its joints (feature order) and ``T``."""
    o = split.manifest.options
    return FeatureLayout(tuple(o.joints), o.window)


def split_hash(split: Split) -> str:
    """sha256 of the split's ``split.json`` (which lists every other file's sha256)."""
    return sha256_file(split.path / SPLIT_JSON)


_JOINT_SETS = {"body29": "body", "all": "all"}


class _Source:
    """Where a config came from, for the messages that say how to make it fit a split: a file
    (its keys are fixed there), a preset (fixed by a file that starts from it) or a Python
    object (fixed by the caller). ``where`` is the path an error names: the file, else the split."""

    def __init__(self, split: Split, config_path: str | Path | None, preset: str | None) -> None:
        self.path = Path(config_path) if config_path is not None else None
        self.preset = preset if self.path is None else None
        self.where: Path = self.path if self.path is not None else split.path
        self.who = f"the {self.preset} preset (--config {self.preset})" if self.preset is not None else "the config"

    def fix(self, key: str, value: object) -> str:
        """How to give ``key`` the ``value`` that fits: in the file, or a file over the preset."""
        if self.path is not None:
            return f"set {key}: {value} in {self.path}"
        if self.preset is not None:
            return f"pass --config a file with `preset: {self.preset}` and `{key}: {value}`"
        return f"give the config {key} = {value}"


def config_for_split(split: Split, config: ModelsConfig, *, config_path: str | Path | None = None,
                     preset: str | None = None) -> ModelsConfig:
    """``config`` as a run on ``split`` uses it: ``common.T`` the split's window and ``svae.l``
    its rollout where the config does not set them (``hands_data.models.config.SPLIT_KEYS``).

    Raises ``ModelConfigError`` when the config sets ``common.T`` to another window than the
    split's (``svae.l`` above the split's rollout is refused by :func:`check_split_for`, for
    the trajectory task only). ``config_path`` (the file) or ``preset`` (its name) says where
    the config came from: the message names that file, or the preset and ``--config``, and the
    key or ``hands-data split`` flag that fixes it."""
    o = split.manifest.options
    src = _Source(split, config_path, preset)
    given = set_split_keys(config)
    T = given.get("common.T")
    if T is not None and T != o.window:
        raise ModelConfigError(src.where, "common.T", (
            f"{src.who} sets T = {T}, but the windows of the split {split.path} are T = {o.window}; "
            f"{src.fix('common.T', o.window)} (or leave common.T out: T then comes from the split), "
            f"or make the split with --window {T}"))
    try:
        return with_split_keys(config, window=o.window, rollout=o.rollout)
    except ModelConfigError as e:  # a window or rollout no model takes (T = 1)
        raise ModelConfigError(split.path, e.key, f"the split's value does not fit the models: {e.problem}; make "
                                                  "the split with --window 2 or more") from None


def check_split_for(split: Split, task: Task, config: ModelsConfig, *, side: Side = "train",
                    config_path: str | Path | None = None, preset: str | None = None) -> None:
    """Refuse, before training or evaluating ``task``, a split without its windows or a config
    that does not fit the split (window ``T``, rollout ``l``, joint set, up axis, batch); a
    config that leaves ``T`` and ``l`` to the split fits any (:func:`config_for_split`).

    Raises ``SplitError`` (the split lacks the task or its windows, a window or event is not
    inside one take: :func:`check_split_spans`) or ``ModelConfigError``
    (the config asks for something the split was not made with; ``config_path`` names the
    file, ``preset`` the preset, and the message the key or split flag that fixes it).
    """
    o = split.manifest.options
    src = _Source(split, config_path, preset)
    if task not in o.tasks:
        raise SplitError(f"has no {task} windows (its tasks: {', '.join(o.tasks)}); make a split with "
                         f"the {task} task", path=split.path)
    config = config_for_split(split, config, config_path=config_path, preset=preset)
    s = split.manifest.side(side)
    n = s.windows.get(task, 0)
    if side == "train" and n < config.common.batch:
        raise SplitError(f"has {n} {task} training windows, fewer than one batch of {config.common.batch} "
                         f"({src.who}); {src.fix('common.batch', n)} or less", path=split.path)
    if side == "test" and (n == 0 or s.events == 0):
        raise SplitError(f"has no {task} test windows or events to evaluate on", path=split.path)
    c = config.common
    if task == "trajectory" and config.svae.l > o.rollout:
        raise ModelConfigError(src.where, "svae.l", (
            f"{src.who} sets the rollout l = {config.svae.l}, but the trajectory windows of the split {split.path} "
            f"support {o.rollout} steps; {src.fix('svae.l', o.rollout)} or less (or leave svae.l out: l then "
            f"comes from the split), or make the split with --rollout {config.svae.l}"))
    if c.up_axis.upper() != o.up_axis:
        raise ModelConfigError(src.where, "common.up_axis", (
            f"{src.who} has {c.up_axis!r}, but the split {split.path} is {o.up_axis} up; "
            f"{src.fix('common.up_axis', o.up_axis.lower())}"))
    joints = c.joints
    if isinstance(joints, str):
        if _JOINT_SETS[joints] != o.joint_set:
            fits = next((k for k, v in _JOINT_SETS.items() if v == o.joint_set), None)
            fix = (f"{src.fix('common.joints', fits)}, or " if fits is not None else "list the split's joints in "
                   "common.joints, or ")
            raise ModelConfigError(src.where, "common.joints", (
                f"{src.who} has {joints!r}, but the split {split.path} was made with the joint set "
                f"{o.joint_set!r} ({len(o.joints)} joints); {fix}make the split with --joints {_JOINT_SETS[joints]}"))
    elif list(joints) != list(o.joints):
        raise ModelConfigError(src.where, "common.joints", (
            f"{src.who} lists {len(joints)} joints, the split {split.path} {len(o.joints)} (or another order); "
            "list the split's joints (split.json options.joints) in common.joints, or make the split with "
            "--joints FILE of the config's"))
    check_split_spans(split, task, side)


def _outside(ranges: NDArray[np.int64], first: NDArray[np.int64], last: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Which spans ``[first, last]`` of rows do not lie inside one take's ``[start, stop)``."""
    k = np.searchsorted(ranges[:, 0], first, side="right") - 1
    kk = np.maximum(k, 0)
    return (k < 0) | (first < ranges[kk, 0]) | (last >= ranges[kk, 1])


def check_split_spans(split: Split, task: Task, side: Side) -> None:
    """Refuse (``SplitError`` naming the file) a side whose ``task`` windows or whose events do
    not each lie inside one take: ``open_split`` checks that every window row lies inside the
    side's arrays, this that a window does not reach into the next take and that an event's
    frames ``[t_on, t_end)`` (the rows an evaluation indexes directly) are its take's."""
    ranges = np.asarray(split.arrays(side).ranges, dtype=np.int64).reshape(-1, 2)
    T = split.manifest.options.window
    rows = np.asarray(split.task_rows(task, side), dtype=np.int64).reshape(-1)
    ahead = split.manifest.options.rollout - 1 + T if task == "trajectory" else 0  # the last step's future
    bad = _outside(ranges, rows - T + 1, rows + ahead)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SplitError(f"{task} {side} window {i} (row {int(rows[i])}) does not lie in one take; make the "
                         "split again with --force",
                         path=split.path / SPLIT_ARRAYS_DIR / task_array_file(task, side, "index"))
    ev = split.events(side)
    on = ev["row_on"].to_numpy(dtype=np.int64)
    end = on + (ev["t_end"] - ev["t_on"]).to_numpy(dtype=np.int64)
    bad = _outside(ranges, on, end - 1) | (end <= on)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SplitError(f"event {i} spans rows {int(on[i])}..{int(end[i]) - 1}, not inside one take; make the "
                         "split again with --force", path=split.path / events_file(side))


def _f32(a: ArrayLike) -> Tensor:
    return torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))


def _indices(idx: Tensor) -> NDArray[np.int64]:
    return idx.detach().cpu().numpy().astype(np.int64).reshape(-1)


class _RobotFrames:
    """Robot history in and predictions out of a window's canonical frame (shared code)."""

    split: Split
    side: Side
    layout: FeatureLayout

    def _setup(self) -> None:
        self._arr = self.split.arrays(self.side)
        self._rmean, self._rstd = self.split.stats("trajectory.robot")

    def _canon(self, rows: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        c = np.asarray(self._arr.canon[rows], dtype=np.float64)
        return c[:, :3], c[:, 3]

    def _history(self, rows_o: NDArray[np.int64]) -> Tensor:
        """World robot ``r[t_o-T+1 : t_o+1]`` ``(B, T, 3)``."""
        frames = rows_o[:, None] + np.arange(1 - self.layout.T, 1)
        return _f32(self._arr.robot[frames])

    def _robot_in(self, hist: Tensor, rows_o: NDArray[np.int64]) -> NDArray[np.float64]:
        h = hist.detach().cpu().numpy().astype(np.float64)
        if h.shape != (len(rows_o), self.layout.T, 3):
            raise ValueError(f"robot_history has shape {h.shape}, expected {(len(rows_o), self.layout.T, 3)}")
        o, yaw = self._canon(rows_o)
        return (to_canonical_points(h, o[:, None], yaw[:, None]) - self._rmean) / self._rstd

    def _world(self, robot: Tensor, rows_o: NDArray[np.int64]) -> Tensor:
        o, yaw = self._canon(rows_o)
        p = robot.detach().cpu().numpy().astype(np.float64) * self._rstd + self._rmean
        return _f32(to_world_points(p, o, yaw))


def _torch_trajectory(b: dict[str, NDArray], robot: NDArray | None) -> Batch:
    return {
        "past_human": _f32(b["past_human"]),
        "past_robot": _f32(b["past_robot"] if robot is None else robot),
        "future_human": _f32(b["future_human"]),
        "future_robot": _f32(b["future_robot"]),
        "state": torch.from_numpy(np.asarray(b["state"], dtype=np.int64)),
        "target": _f32(b["target"]),
    }


class SplitTrajectorySource(_RobotFrames):
    """``TrajectorySource`` over the trajectory windows of one side of a split.

    Start index ``i`` is trajectory window ``i`` (``Split.windows(side, "trajectory")`` row
    ``i``): ``t0 = t_o + 1``; every window supports the split's rollout ``l``.
    """

    def __init__(self, split: Split, side: Side = "train") -> None:
        self.split, self.side = split, side
        self.layout = split_layout(split)
        self._rows0 = split.task_rows("trajectory", side)
        self._setup()

    def __len__(self) -> int:
        return len(self._rows0)

    def _rows(self, idx: Tensor, step_k: int) -> NDArray[np.int64]:
        """Last observed row ``t0 + k - 1`` of each start."""
        return np.asarray(self._rows0[_indices(idx)], dtype=np.int64) + step_k

    def seed_history(self, idx: Tensor) -> Tensor:
        return self._history(self._rows(idx, 0))

    def batch(self, idx: Tensor, step_k: int, robot_history: Tensor | None) -> Batch:
        b = self.split.batch("trajectory", self.side, _indices(idx), rollout=step_k)
        robot = None if robot_history is None else self._robot_in(robot_history, self._rows(idx, step_k))
        return _torch_trajectory(b, robot)

    def to_world(self, idx: Tensor, step_k: int, robot: Tensor) -> Tensor:
        return self._world(robot, self._rows(idx, step_k))


class SplitEventSource(_RobotFrames):
    """``TrajectorySource`` for evaluation rollouts: start ``i`` predicts frames
    ``t0_i, t0_i + 1, ...`` of its take, where ``rows[i]`` is the row of ``t0_i - 1`` (for the
    per-event protocol, ``row_on - 1``: the rollout starts at ``t_on``).

    The past window ``[t - T, t)`` must lie in the take (``SplitError`` otherwise); future
    windows past the take's end repeat its last frame.
    """

    def __init__(self, split: Split, side: Side, rows: ArrayLike) -> None:
        self.split, self.side = split, side
        self.layout = split_layout(split)
        self._setup()
        self._rows0 = np.asarray(rows, dtype=np.int64).reshape(-1)
        ranges = np.asarray(self._arr.ranges)
        k = np.searchsorted(ranges[:, 0], self._rows0, side="right") - 1
        if len(self._rows0) and ((k < 0).any()
                                 or (self._rows0 - self.layout.T + 1 < ranges[np.maximum(k, 0), 0]).any()):
            bad = self._rows0[(k < 0) | (self._rows0 - self.layout.T + 1 < ranges[np.maximum(k, 0), 0])][0]
            raise SplitError(f"a rollout from row {int(bad) + 1} has no full history of {self.layout.T} frames "
                             "in its take",
                             path=split.path)
        self._stop = ranges[k, 1]  # one past each start's take

    def __len__(self) -> int:
        return len(self._rows0)

    def _rows(self, idx: Tensor, step_k: int) -> NDArray[np.int64]:
        i = _indices(idx)
        rows = self._rows0[i] + step_k
        if (rows + 1 >= self._stop[i]).any():
            raise ValueError(f"rollout step {step_k} runs past the end of a take")
        return rows

    def seed_history(self, idx: Tensor) -> Tensor:
        return self._history(self._rows(idx, 0))

    def batch(self, idx: Tensor, step_k: int, robot_history: Tensor | None) -> Batch:
        i = _indices(idx)
        rows = self._rows(idx, step_k)
        T = self.layout.T
        if (rows + T < self._stop[i]).all():
            b = self.split.batch_at("trajectory", self.side, rows)
        else:
            b = self._padded(rows, self._stop[i])
        robot = None if robot_history is None else self._robot_in(robot_history, rows)
        return _torch_trajectory(b, robot)

    def _padded(self, rows: NDArray[np.int64], stop: NDArray[np.int64]) -> dict[str, NDArray]:
        """``Split.batch_at``'s trajectory keys, future frames clamped to the take's last frame."""
        T = self.layout.T
        frames = np.minimum(rows[:, None] + np.arange(1 - T, T + 1), stop[:, None] - 1)
        o, yaw = self._canon(rows)
        human_c = canonicalize_human(np.asarray(self._arr.human[frames]), o[:, None], yaw[:, None])
        human = self.split.normalize("trajectory.human", human_c)
        robot_c = to_canonical_points(np.asarray(self._arr.robot[frames], dtype=np.float64), o[:, None], yaw[:, None])
        robot = self.split.normalize("trajectory.robot", robot_c)
        return {
            "past_human": human[:, :T], "past_robot": robot[:, :T], "future_human": human[:, T:],
            "future_robot": robot[:, T:], "target": robot[:, T],
            "state": np.asarray(self._arr.state[rows + 1], dtype=np.int64),
        }

    def to_world(self, idx: Tensor, step_k: int, robot: Tensor) -> Tensor:
        return self._world(robot, self._rows(idx, step_k))


class SplitWindowSource:
    """``WindowSource`` over the ROT or timing windows of one side of a split.

    ROT: ``human``, ``robot`` ``(B, T, ·)`` and ``target (B, 6)`` = ``[z-scored p (rot.p),
    unit q]``; timing: ``human`` and ``label (B,)``.
    """

    def __init__(self, split: Split, side: Side, task: Literal["rot", "timing"]) -> None:
        if task not in ("rot", "timing"):
            raise ValueError(f"a window source serves rot or timing, not {task!r}")
        self.split, self.side, self.task = split, side, task
        self.layout = split_layout(split)
        self._n = len(split.task_rows(task, side))

    def __len__(self) -> int:
        return self._n

    def batch(self, idx: Tensor) -> Batch:
        b = self.split.batch(self.task, self.side, _indices(idx))
        if self.task == "rot":
            return {"human": _f32(b["human"]), "robot": _f32(b["robot"]),
                    "target": _f32(np.concatenate([b["p"], b["q"]], axis=-1))}
        return {"human": _f32(b["human"]), "label": _f32(b["label"])}

