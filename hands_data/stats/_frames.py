"""What every analysis shares: reading one actor's frames, roles, the primary's hip frame.

The **primary's hip frame** (``docs/stats.md``): origin at the primary's ``pelvis`` role point
(Captury-69: ``Hips``), Y up, turned about Y by the pelvis' heading (its forward axis, local
+Z, projected onto the floor). Coordinates in it are reported as ``front`` (along the heading),
``right`` (the primary's right, where the robot participant sits) and ``up``, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.domain.records import Actor, SkeletonProfile, TakeEntry
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import DatasetError, NoHandoversError
from hands_data.kinematics.rotations import unitquat_multiply
from hands_data.store.dataset import Dataset, frames_array

__all__ = [
    "HIP_AXES",
    "ActorFrames",
    "HipFrame",
    "actor_of_role",
    "handovers_table",
    "hip_frame",
    "read_actor",
    "role_indices",
    "take_entries",
    "to_hip",
]

#: Column names of hip-frame coordinates, in the order :func:`to_hip` returns them.
HIP_AXES = ("front", "right", "up")


@dataclass(frozen=True)
class ActorFrames:
    """One actor of one take, read from its frames file.

    ``positions`` ``(F, J, 3)`` float32 world metres; ``rotations`` ``(F, J, 4)`` float32 local
    unit quaternions xyzw; ``names`` and ``parents`` ``(J,)`` in storage order; ``source``
    says where they came from (for messages).
    """

    take_id: str
    actor: str
    role: str
    names: tuple[str, ...]
    parents: NDArray[np.intp]
    positions: NDArray[np.float32]
    rotations: NDArray[np.float32]
    frame_period_ns: int
    source: str

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def take_entries(ds: Dataset) -> dict[str, TakeEntry]:
    """The manifest's take records by take id, in manifest order."""
    return {e.take.take_id: e for e in ds.manifest.takes}


def read_actor(ds: Dataset, entry: TakeEntry, actor: Actor, *, rotations: bool = True) -> ActorFrames:
    """Read one actor's positions (and rotations) in one pass over its frames file.

    Raises ``DatasetError`` (naming the file) when the file is missing or damaged, when it
    holds another number of frames than the take, or when its joint count disagrees with the
    actor's skeleton. A take without frames gives ``(0, J, 3)`` and ``(0, J, 4)`` arrays.
    """
    take = entry.take.take_id
    where = f"{ds.root}: take {take}, actor {actor.name}"
    cols = ["positions", "rotations"] if rotations else ["positions"]
    table = ds.arrow_frames(take, actor.name, cols)
    fpath = ds.frames_file(take, actor.name)
    if table.num_rows != entry.take.n_frames:
        raise DatasetError(f"{fpath}: {table.num_rows} frames, but dataset.json gives take {take} "
                           f"{entry.take.n_frames}", path=fpath)
    skel = ds.skeleton(take, actor.name)
    names = tuple(skel.joint_names)
    # joints: the skeleton's (checked equal to the file's by check_dataset); F may be 0
    pos = frames_array(table, "positions", 3, path=fpath, joints=len(names))
    rot = (frames_array(table, "rotations", 4, path=fpath, joints=len(names)) if rotations
           else np.empty((pos.shape[0], 0, 4), np.float32))
    return ActorFrames(
        take_id=take, actor=actor.name, role=actor.role, names=names,
        parents=np.array([j.parent for j in skel.joints], dtype=np.intp),
        positions=pos, rotations=rot, frame_period_ns=entry.take.frame_period_ns,
        source=where,
    )


def actor_of_role(entry: TakeEntry, role: str) -> Actor | None:
    """The take's actor with ``role`` (``primary``/``robot``), or ``None``."""
    return next((a for a in entry.take.actors if a.role == role), None)


def handovers_table(ds: Dataset) -> pd.DataFrame:
    """``handovers.parquet``; raises ``NoHandoversError`` when the dataset has none."""
    ho = ds.handovers()
    if ho.empty:
        raise NoHandoversError(ds.root / "handovers.parquet", len(ds.take_ids))
    return ho


def role_indices(actor: ActorFrames, role: str, *,
                 profile: SkeletonProfile = CAPTURY69) -> NDArray[np.intp]:
    """Storage indices of the joints of a profile role (exact names); ``DatasetError`` naming
    the frames file when one is missing."""
    members = profile.roles[role]
    index = {n: i for i, n in enumerate(actor.names)}
    missing = [m for m in members if m not in index]
    if missing:
        raise DatasetError(
            f"{actor.source}: no joint {', '.join(missing)} (role {role} of the {profile.name} "
            f"profile); joints are {', '.join(actor.names[:6])}…")
    return np.array([index[m] for m in members], dtype=np.intp)


@dataclass(frozen=True)
class HipFrame:
    """The primary's hip frame per frame: ``origin`` ``(F, 3)`` world metres; ``cos``/``sin``
    ``(F,)`` of the heading (the rotation about Y taking world +Z to the primary's forward)."""

    origin: NDArray[np.float64]
    cos: NDArray[np.float64]
    sin: NDArray[np.float64]


def _world_quat(actor: ActorFrames, joint: int, frames: NDArray[np.intp] | slice) -> NDArray[np.float64]:
    """``(F, 4)`` world rotation of ``joint`` in the selected frames: the product of the local
    rotations from the root."""
    chain = []
    j = joint
    while j >= 0:
        chain.append(j)
        j = int(actor.parents[j])
    rot = actor.rotations[frames]
    q = rot[:, chain[-1]].astype(np.float64)
    for k in reversed(chain[:-1]):
        q = unitquat_multiply(q, rot[:, k].astype(np.float64))
    return q


def hip_frame(primary: ActorFrames, frames: NDArray[np.intp] | slice = slice(None), *,
              profile: SkeletonProfile = CAPTURY69) -> HipFrame:
    """The primary's hip frame in the selected frames (default all; see the module docstring).

    The heading comes from the pelvis' forward axis (local +Z); where it points within 12° of
    vertical, from its left axis (local +X) instead.
    """
    idx = role_indices(primary, "pelvis", profile=profile)
    origin = primary.positions[frames][:, idx].astype(np.float64).mean(axis=1)
    x, y, z, w = _world_quat(primary, int(idx[0]), frames).T
    fwd_x, fwd_z = 2 * (x * z + w * y), 1 - 2 * (x * x + y * y)        # R @ (0, 0, 1)
    left_x, left_z = 1 - 2 * (y * y + z * z), 2 * (x * z - w * y)      # R @ (1, 0, 0)
    steep = np.hypot(fwd_x, fwd_z) < 0.2
    yaw = np.where(steep, np.arctan2(-left_z, left_x), np.arctan2(fwd_x, fwd_z))
    return HipFrame(origin=origin, cos=np.cos(yaw), sin=np.sin(yaw))


def to_hip(points: NDArray[np.floating], hip: HipFrame) -> NDArray[np.float64]:
    """World points ``(F, 3)``, one per frame of ``hip``, to ``(F, 3)`` hip-frame
    ``(front, right, up)`` metres."""
    d = np.asarray(points, dtype=np.float64) - hip.origin
    c, s = hip.cos, hip.sin
    local_x = c * d[:, 0] - s * d[:, 2]   # the primary's left
    local_z = s * d[:, 0] + c * d[:, 2]   # the primary's front
    return np.stack([local_z, -local_x, d[:, 1]], axis=-1)
