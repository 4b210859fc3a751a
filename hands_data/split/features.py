"""Per-frame features of a take and the canonical (heading) frame, in plain numpy.

* Human features ``(F, J, 9)``: per joint ``[position xyz, rot6d of the global orientation]``,
  world coordinates, metres; the 6D layout is ``cols01_colmajor``: the first two **columns**
  of the rotation matrix, column after column, ``(r00, r10, r20, r01, r11, r21)``, so
  ``h[f, j, 3:6] == R[:, 0]`` and ``h[f, j, 6:9] == R[:, 1]``.
* Robot features ``(F, 3)``: the end effector, the robot participant's ``RightHand``.
* Canonical frame ``(F, 4)`` float32 ``[o_x, o_y, o_z, yaw]`` per frame: the origin is the
  primary's ``Hips`` with the up (y) coordinate set to 0, ``yaw`` (radians) the heading of the
  pelvis forward axis (its local +Z, as the rest pose faces +Z) projected on the ground:
  ``atan2(f_x, f_z)``. A window is expressed in the frame of its last observed frame:
  ``p' = R_yaw^T (p - o)``, ``R' = R_yaw^T R`` (rotation columns turn like vectors).

The up axis is Y: converted datasets are Y up by convention (``docs/conventions.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hands_data.bounded import read_bounded
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import SplitError
from hands_data.kinematics import (
    rotmat_to_rot6d,
    topological_order,
    unitquat_multiply,
    unitquat_to_rotmat,
)

__all__ = [
    "ROT6D_LAYOUT",
    "HUMAN_FEATURES",
    "EE_JOINT",
    "PELVIS_JOINT",
    "PALM_JOINTS",
    "body_joints",
    "all_joints",
    "resolve_joints",
    "global_rotations",
    "canonical_frames",
    "to_canonical_points",
    "to_canonical_vectors",
    "to_world_points",
    "to_world_vectors",
    "canonicalize_human",
    "TakeFeatures",
    "take_features",
]

#: The 6D layout name recorded in split.json (the spec's name for the toolkit's "columns").
ROT6D_LAYOUT: Final = "cols01_colmajor"
#: Names of the 9 per-joint features, in storage order.
HUMAN_FEATURES = ("pos_x", "pos_y", "pos_z", "r00", "r10", "r20", "r01", "r11", "r21")
#: The robot participant's end effector (the hip-mounted arm's hand).
EE_JOINT = "RightHand"
#: Origin and heading of the canonical frame (the primary user's pelvis).
PELVIS_JOINT = "Hips"
#: palm(side) = midpoint of these two joints.
PALM_JOINTS = {"Left": ("LeftHand", "LeftHandMiddle1"), "Right": ("RightHand", "RightHandMiddle1")}

_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_MAX_JOINTS_FILE = 1 << 20


def body_joints() -> list[str]:
    """The default J = 29: the 27 body joints of Captury-69 and both ``Hand`` joints (no
    fingers), in the profile's storage order."""
    fingers = tuple(f"{s}Hand{f}" for s in ("Left", "Right") for f in _FINGERS)
    return [n for n in CAPTURY69.joint_names if not n.startswith(fingers)]


def all_joints() -> list[str]:
    """All 69 Captury-69 joints in storage order."""
    return list(CAPTURY69.joint_names)


def _read_joints_file(path: Path) -> list[str]:
    data = read_bounded(path, max_bytes=_MAX_JOINTS_FILE,
                        fail=lambda problem: SplitError(f"{problem}; expected a joints file (one name per line)",
                                                        path=path))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SplitError("not UTF-8 text; expected one joint name per line", path=path) from None
    known = set(CAPTURY69.joint_names)
    names: list[str] = []
    for i, raw in enumerate(text.splitlines(), start=1):
        name = raw.split("#", 1)[0].strip()
        if not name:
            continue
        if name not in known:
            raise SplitError(f"unknown joint {name!r}; expected a Captury-69 joint name such as Hips or RightHand",
                             path=path, line=i)
        if name in names:
            raise SplitError(f"joint {name!r} listed twice", path=path, line=i)
        names.append(name)
    if not names:
        raise SplitError("no joint names; expected one joint name per line", path=path)
    return names


def resolve_joints(spec: str | Path | Sequence[str]) -> tuple[str, list[str]]:
    """``(label, names)`` for ``"body"`` (29), ``"all"`` (69), a path to a text file with one
    joint name per line (``#`` comments), or a list of names. Raises ``SplitError`` naming the
    file and line of an unknown or repeated joint."""
    if isinstance(spec, str) and spec in ("body", "all"):
        return spec, body_joints() if spec == "body" else all_joints()
    if isinstance(spec, str | Path):
        p = Path(spec)
        return f"file:{p.name}", _read_joints_file(p)
    names = list(spec)
    known = set(CAPTURY69.joint_names)
    bad = [n for n in names if n not in known]
    if bad or not names or len(set(names)) != len(names):
        raise SplitError(f"joints must be distinct Captury-69 names; got unknown {bad} in {names[:6]}…")
    return "list", names


def global_rotations(local_quat: ArrayLike, parents: ArrayLike, joints: ArrayLike) -> NDArray[np.float64]:
    """Global orientations ``(F, len(joints), 3, 3)`` float64 of the ``joints`` (indices),
    composed from the local unit quaternions ``(F, J, 4)`` xyzw along ``parents`` ``(J,)``:
    ``q_w[j] = q_w[parent] * q_l[j]`` (Hamilton product, so ``R_w[j] = R_w[parent] @ R_l[j]``).

    Only the joints and their ancestors are composed, one joint at a time over all frames.
    Raises ``SkeletonError`` for a cyclic or out-of-range parent.
    """
    p = np.asarray(parents, dtype=np.intp)
    want = np.asarray(joints, dtype=np.intp)
    order = topological_order(p)
    need = np.zeros(len(p), dtype=bool)
    for j in want.tolist():
        while j >= 0 and not need[j]:
            need[j] = True
            j = int(p[j])
    q = np.asarray(local_quat)
    world: dict[int, NDArray[np.float64]] = {}
    for j in order.tolist():
        if not need[j]:
            continue
        local = q[:, j].astype(np.float64)
        world[j] = local if p[j] < 0 else unitquat_multiply(world[int(p[j])], local)
    # float64 in, float64 out: astype only narrows the declared dtype (no copy)
    return unitquat_to_rotmat(np.stack([world[int(j)] for j in want], axis=1)).astype(np.float64, copy=False)


def canonical_frames(hips_position: ArrayLike, hips_rotation: ArrayLike) -> NDArray[np.float32]:
    """``(F, 4)`` float32 ``[o_x, 0, o_z, yaw]`` from the pelvis world position ``(F, 3)`` and
    world rotation ``(F, 3, 3)``: origin on the ground plane, yaw = ``atan2(f_x, f_z)`` of
    the pelvis forward axis ``f = R[:, :, 2]``."""
    x = np.asarray(hips_position, dtype=np.float64)
    r = np.asarray(hips_rotation, dtype=np.float64)
    out = np.empty((x.shape[0], 4), dtype=np.float64)
    out[:, 0] = x[:, 0]
    out[:, 1] = 0.0
    out[:, 2] = x[:, 2]
    out[:, 3] = np.arctan2(r[:, 0, 2], r[:, 2, 2])
    return out.astype(np.float32)


def _cs(yaw: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    y = np.asarray(yaw, dtype=np.float64)
    return np.cos(y), np.sin(y)


def to_canonical_vectors(v: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``R_yaw^T v`` for directions ``(..., 3)``; ``yaw`` ``(...)`` broadcasts against ``v[..., 0]``."""
    a = np.asarray(v, dtype=np.float64)
    c, s = _cs(yaw)
    out = np.empty(np.broadcast_shapes(a.shape, np.shape(c) + (3,)), dtype=np.float64)
    out[..., 0] = c * a[..., 0] - s * a[..., 2]
    out[..., 1] = a[..., 1]
    out[..., 2] = s * a[..., 0] + c * a[..., 2]
    return out


def to_canonical_points(p: ArrayLike, origin: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``R_yaw^T (p - o)`` for points ``(..., 3)``; ``origin`` ``(..., 3)`` and ``yaw`` ``(...)``
    broadcast against ``p``."""
    return to_canonical_vectors(np.asarray(p, dtype=np.float64) - np.asarray(origin, dtype=np.float64), yaw)


def to_world_vectors(v: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``R_yaw v``: the inverse of :func:`to_canonical_vectors`."""
    a = np.asarray(v, dtype=np.float64)
    c, s = _cs(yaw)
    out = np.empty(np.broadcast_shapes(a.shape, np.shape(c) + (3,)), dtype=np.float64)
    out[..., 0] = c * a[..., 0] + s * a[..., 2]
    out[..., 1] = a[..., 1]
    out[..., 2] = -s * a[..., 0] + c * a[..., 2]
    return out


def to_world_points(p: ArrayLike, origin: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """``R_yaw p + o``: canonical points back to the world (e.g. a prediction, before the next
    autoregressive step)."""
    return to_world_vectors(p, yaw) + np.asarray(origin, dtype=np.float64)


def canonicalize_human(h: ArrayLike, origin: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    """Human features ``(..., J, 9)`` (world) in a canonical frame: positions as points,
    both rotation columns as vectors. ``origin`` ``(..., 3)`` and ``yaw`` ``(...)`` broadcast
    against ``h[..., 0, 0]`` (e.g. windows ``(B, T, J, 9)`` with ``origin[:, None]``,
    ``yaw[:, None]``). Returns float64."""
    a = np.asarray(h)
    if a.shape[-1] != 9:
        raise ValueError(f"human features must be (..., J, 9), got {a.shape}")
    v = a.reshape(*a.shape[:-1], 3, 3).astype(np.float64)  # (..., J, [pos, col0, col1], xyz)
    o = np.asarray(origin, dtype=np.float64)
    v[..., 0, :] -= o[..., None, :]
    c, s = _cs(yaw)
    c = c[..., None, None]
    s = s[..., None, None]
    x = v[..., 0].copy()
    v[..., 0] = c * x - s * v[..., 2]
    v[..., 2] = s * x + c * v[..., 2]
    return v.reshape(a.shape)


@dataclass(frozen=True)
class TakeFeatures:
    """Per-frame features of one take (F frames), world coordinates, metres.

    ``human`` ``(F, J, 9)`` float32; ``ee`` ``(F, 3)`` float32 robot ``RightHand``;
    ``canon`` ``(F, 4)`` float32 ``[o_x, 0, o_z, yaw]``; ``user_palms`` ``(F, 2, 3)`` float32
    (left, right) and ``robot_palm`` ``(F, 3)`` float32 (the robot participant's right palm),
    palm = midpoint of ``Hand`` and ``Middle1``.
    """

    human: NDArray[np.float32]
    ee: NDArray[np.float32]
    canon: NDArray[np.float32]
    user_palms: NDArray[np.float32]
    robot_palm: NDArray[np.float32]


def _index(names: Sequence[str], wanted: Sequence[str], what: str) -> NDArray[np.intp]:
    pos = {n: i for i, n in enumerate(names)}
    missing = [n for n in wanted if n not in pos]
    if missing:
        raise SplitError(f"{what} lacks the joints {missing}")
    return np.array([pos[n] for n in wanted], dtype=np.intp)


def _palm(positions: NDArray[np.float32], names: Sequence[str], side: str, what: str) -> NDArray[np.float32]:
    i = _index(names, PALM_JOINTS[side], what)
    return (0.5 * (positions[:, i[0]].astype(np.float64) + positions[:, i[1]])).astype(np.float32)


def take_features(
    primary_positions: ArrayLike,
    primary_rotations: ArrayLike,
    primary_joints: Sequence[str],
    primary_parents: ArrayLike,
    robot_positions: ArrayLike,
    robot_joints: Sequence[str],
    joints: Sequence[str],
    *,
    what: str = "take",
) -> TakeFeatures:
    """The per-frame features of one take from its stored arrays.

    ``primary_positions`` ``(F, Jp, 3)`` world metres and ``primary_rotations`` ``(F, Jp, 4)``
    local xyzw quaternions in the primary's storage order (``primary_joints``,
    ``primary_parents``); ``robot_positions`` ``(F, Jr, 3)``; ``joints``: the selected names.
    ``what`` names the take in errors. Raises ``SplitError`` when a needed joint is missing or
    the actors' frame counts differ.
    """
    pp = np.asarray(primary_positions, dtype=np.float32)
    pr = np.asarray(primary_rotations, dtype=np.float32)
    rp = np.asarray(robot_positions, dtype=np.float32)
    if pp.shape[0] != rp.shape[0] or pr.shape[0] != pp.shape[0]:
        raise SplitError(f"{what}: the actors have {pp.shape[0]} and {rp.shape[0]} frames; a window "
                         "would mix frames of different times")
    sel = _index(primary_joints, joints, f"{what}: the primary's skeleton")
    hips = int(_index(primary_joints, [PELVIS_JOINT], f"{what}: the primary's skeleton")[0])
    ee = int(_index(robot_joints, [EE_JOINT], f"{what}: the robot participant's skeleton")[0])
    want = np.concatenate([sel, [hips]])
    w_rot = global_rotations(pr, primary_parents, want)
    n = pp.shape[0]
    human = np.empty((n, len(sel), 9), dtype=np.float32)
    human[..., :3] = pp[:, sel]
    human[..., 3:] = rotmat_to_rot6d(w_rot[:, :-1])
    canon = canonical_frames(pp[:, hips], w_rot[:, -1])
    palms = np.stack([_palm(pp, primary_joints, s, f"{what}: the primary's skeleton") for s in ("Left", "Right")],
                     axis=1)
    return TakeFeatures(
        human=human, ee=np.ascontiguousarray(rp[:, ee]), canon=canon, user_palms=palms,
        robot_palm=_palm(rp, robot_joints, "Right", f"{what}: the robot participant's skeleton"),
    )
