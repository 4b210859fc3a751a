"""The frames of one episode (one take): state, handover state, action and task, in numpy.

For a take of ``F`` frames the episode has ``F - 1`` frames, ``t = 0 … F-2``: the action of
frame ``t`` is the robot participant's ``RightHand`` (the third arm's end effector) at
``t + 1``, and the take's last frame has no next frame. Everything is in the dataset's world
frame (metres, Y up).

* ``observation.state`` ``(F-1, D)`` float32: the primary's joints, joint after joint
  (``[position xyz]`` and/or ``[rot6d r00 r10 r20 r01 r11 r21]`` of the joint's global
  orientation, ``cols01_colmajor``), then the robot participant's right arm (``RightShoulder``,
  ``RightArm``, ``RightForeArm``, ``RightHand`` positions), as the parts ask.
* ``observation.handover_state`` ``(F-1, 3)`` float32: one-hot of the annotated handover state
  at ``t`` (idle, handing in, taking away).
* ``action`` ``(F-1, 3)`` float32: the end effector's position at ``t + 1`` (``position``) or its
  displacement from ``t`` to ``t + 1`` (``delta``).
* task per frame: the activity in words and the kind of the handover the frame belongs to, or
  of the next one (idle frames before it), or of the last one (after it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, TypeGuard

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.kinematics import rotmat_to_rot6d
from hands_data.split.features import EE_JOINT, HUMAN_FEATURES, global_rotations
from hands_data.split.windows import KIND_STATE, STATES, checked_handovers

__all__ = [
    "STATE_PARTS", "DEFAULT_STATE", "ACTION_KINDS", "ROBOT_ARM_JOINTS", "ROT6D_AXES",
    "state_names", "action_names", "handover_names", "frame_state", "frame_tasks", "task_text",
    "EpisodeFrames", "episode_frames", "parse_state", "StatePart", "ActionKind", "is_action_kind",
]

StatePart = Literal["positions", "rot6d", "robot-arm"]
ActionKind = Literal["position", "delta"]
#: The parts ``observation.state`` can hold.
STATE_PARTS: tuple[StatePart, ...] = ("positions", "rot6d", "robot-arm")
DEFAULT_STATE: tuple[StatePart, ...] = ("positions", "robot-arm")
ACTION_KINDS: tuple[ActionKind, ...] = ("position", "delta")
#: The robot participant's right arm, shoulder to hand: the enacted third arm.
ROBOT_ARM_JOINTS = ("RightShoulder", "RightArm", "RightForeArm", EE_JOINT)
ROT6D_AXES = HUMAN_FEATURES[3:]
_XYZ = ("x", "y", "z")


def parse_state(parts: str | Sequence[str]) -> tuple[StatePart, ...]:
    """The state parts in canonical order from ``"positions,rot6d"`` or a list; ``ValueError``
    for an unknown or empty selection."""
    items = [p.strip() for p in parts.split(",")] if isinstance(parts, str) else [str(p) for p in parts]
    items = [p for p in items if p]
    bad = [p for p in items if p not in STATE_PARTS]
    if bad or not items:
        raise ValueError(f"state parts must be a non-empty selection of {', '.join(STATE_PARTS)}; got {items}")
    return tuple(p for p in STATE_PARTS if p in items)


def state_names(parts: Sequence[str], joints: Sequence[str]) -> list[str]:
    """One name per element of ``observation.state``: ``<actor>.<joint>.<quantity>.<axis>``."""
    names = []
    for j in joints:
        if "positions" in parts:
            names += [f"primary.{j}.position.{a}" for a in _XYZ]
        if "rot6d" in parts:
            names += [f"primary.{j}.rot6d.{a}" for a in ROT6D_AXES]
    if "robot-arm" in parts:
        names += [f"robot.{j}.position.{a}" for j in ROBOT_ARM_JOINTS for a in _XYZ]
    return names


def is_action_kind(kind: str) -> TypeGuard[ActionKind]:
    """Whether ``kind`` is one of :data:`ACTION_KINDS`."""
    return kind in ACTION_KINDS


def action_names(kind: str) -> list[str]:
    """One name per element of ``action``."""
    quantity = "next_position" if kind == "position" else "next_displacement"
    return [f"robot.{EE_JOINT}.{quantity}.{a}" for a in _XYZ]


def handover_names() -> list[str]:
    """The one-hot elements of ``observation.handover_state``: idle, handing_in, taking_away."""
    return list(STATES)


def frame_state(take_id: str, n_frames: int, handovers: pd.DataFrame) -> tuple[NDArray[np.int8], list[str],
                                                                                NDArray[np.int64]]:
    """``(state, kinds, ends)``: the handover state of every frame ``(F,)`` int8 (0 idle,
    1 handing in during a hand-over, 2 taking away during a take-back, on each segment's
    ``start_frame … end_frame``, inclusive), and the segments' kinds and end frames in order.
    ``handovers``: the take's rows of ``handovers.parquet``. Raises ``DatasetError`` for rows
    that :func:`hands_data.split.windows.checked_handovers` refuses."""
    h = checked_handovers(take_id, n_frames, handovers)
    kinds = [str(k) for k in h["kind"]]
    start = h["start_frame"].to_numpy(dtype=np.int64)
    end = h["end_frame"].to_numpy(dtype=np.int64)
    state = np.zeros(n_frames, dtype=np.int8)
    for k, kind in enumerate(kinds):
        state[start[k]:end[k] + 1] = KIND_STATE[kind]
    return state, kinds, end


def task_text(activity: str, kind: str | None) -> str:
    """The task of a frame: ``"<activity>: <kind>"`` (``"Mount a mic: hand-over"``), or the
    activity alone in a take without handovers."""
    return activity if kind is None else f"{activity}: {kind}"


def frame_tasks(n_frames: int, kinds: Sequence[str], ends: NDArray[np.int64], activity: str) -> tuple[
        list[str], NDArray[np.int64]]:
    """``(tasks, per_frame)``: the take's task texts (in order of first appearance) and the
    index into them of each of the ``n_frames`` frames. ``kinds`` and ``ends`` (last frame,
    inclusive) of the take's handovers in order (as :func:`frame_state` gives them). A frame
    takes the kind of the first handover that has not ended before it (the one it is in, or
    the next one); frames after the last handover take the last one's kind."""
    if not len(kinds):
        return [task_text(activity, None)], np.zeros(n_frames, dtype=np.int64)
    seg = np.minimum(np.searchsorted(ends, np.arange(n_frames), side="left"), len(kinds) - 1)
    texts: list[str] = []
    index: dict[str, int] = {}
    per_kind = np.empty(len(kinds), dtype=np.int64)
    for k, kind in enumerate(kinds):
        t = task_text(activity, kind)
        if t not in index:
            index[t] = len(texts)
            texts.append(t)
        per_kind[k] = index[t]
    first = np.unique(per_kind[seg], return_index=True)[1]
    order = per_kind[seg][np.sort(first)]  # task indices in order of first appearance per frame
    remap = np.empty(len(texts), dtype=np.int64)
    remap[order] = np.arange(len(order))
    return [texts[i] for i in order], remap[per_kind[seg]]


@dataclass(frozen=True)
class EpisodeFrames:
    """The frames of one episode (``n`` = the take's frames - 1): ``state`` ``(n, D)``,
    ``handover`` ``(n, 3)`` and ``action`` ``(n, 3)`` float32; ``frame_index`` ``(n,)`` int64;
    ``tasks`` the episode's task texts and ``task`` ``(n,)`` int64 into them."""

    state: NDArray[np.float32]
    handover: NDArray[np.float32]
    action: NDArray[np.float32]
    frame_index: NDArray[np.int64]
    tasks: list[str]
    task: NDArray[np.int64]


def _indices(names: Sequence[str], wanted: Sequence[str]) -> NDArray[np.intp]:
    pos = {n: i for i, n in enumerate(names)}
    return np.array([pos[n] for n in wanted], dtype=np.intp)


def episode_frames(
    *,
    primary_positions: NDArray[np.float32],
    primary_rotations: NDArray[np.float32] | None,
    primary_joints: Sequence[str],
    primary_parents: Sequence[int],
    robot_positions: NDArray[np.float32],
    robot_joints: Sequence[str],
    joints: Sequence[str],
    parts: Sequence[str],
    action: str,
    state: NDArray[np.int8],
    tasks: list[str],
    task: NDArray[np.int64],
) -> EpisodeFrames:
    """The episode of one take from its stored arrays.

    ``primary_positions`` ``(F, Jp, 3)`` world metres and ``primary_rotations`` ``(F, Jp, 4)``
    local unit quaternions xyzw (needed for ``rot6d``) in the primary's storage order
    (``primary_joints``, ``primary_parents``); ``robot_positions`` ``(F, Jr, 3)``; ``joints``: the
    selected primary joints (all present: the caller checks); ``state`` ``(F,)`` handover
    states; ``task`` ``(F,)`` indices into ``tasks``. Frames ``0 … F-2`` are returned.
    """
    pp = np.asarray(primary_positions)
    rp = np.asarray(robot_positions)
    n = pp.shape[0] - 1
    sel = _indices(primary_joints, joints)
    blocks: list[NDArray] = []
    if "positions" in parts or "rot6d" in parts:
        per_joint = []
        if "positions" in parts:
            per_joint.append(pp[:n, sel].astype(np.float32))
        if "rot6d" in parts:
            if primary_rotations is None:
                raise ValueError("rot6d needs the primary's rotations")
            rot = global_rotations(np.asarray(primary_rotations)[:n], primary_parents, sel)
            per_joint.append(rotmat_to_rot6d(rot).astype(np.float32))
        blocks.append(np.concatenate(per_joint, axis=-1).reshape(n, -1))
    if "robot-arm" in parts:
        arm = _indices(robot_joints, ROBOT_ARM_JOINTS)
        blocks.append(rp[:n, arm].reshape(n, -1).astype(np.float32))
    ee = rp[:, _indices(robot_joints, [EE_JOINT])[0]].astype(np.float64)
    act = ee[1:] if action == "position" else ee[1:] - ee[:-1]
    onehot = np.eye(len(STATES), dtype=np.float32)[state[:n]]
    return EpisodeFrames(
        state=np.ascontiguousarray(np.concatenate(blocks, axis=1), dtype=np.float32),
        handover=onehot, action=act.astype(np.float32), frame_index=np.arange(n, dtype=np.int64),
        tasks=tasks, task=np.asarray(task[:n], dtype=np.int64),
    )
