"""A participant's skeleton (the profile scaled to their height), forward kinematics of it,
the ``Motion`` made from it, and the palm points of a ``Motion``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.motion import Motion
from hands_data.domain.records import SkeletonProfile
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.kinematics.fk import fk

__all__ = ["ScaledSkeleton", "scaled_skeleton", "palm_positions", "fk_frames", "make_motion"]


@dataclass(frozen=True)
class ScaledSkeleton:
    """A profile's joints with their rest offsets scaled to a participant (metres)."""

    profile: SkeletonProfile
    names: tuple[str, ...]
    parents: NDArray[np.intp]
    offsets: NDArray[np.float64]  # scaled
    scale: float
    index: dict[str, int]

    def i(self, name: str) -> int:
        """The index of joint ``name``."""
        return self.index[name]

    def palm_local(self, side: str) -> NDArray[np.float64]:
        """The palm role point in the ``{side}Hand`` joint's frame (mean of the role joints)."""
        hand = self.i(f"{side}Hand")
        pts = []
        for name in self.profile.roles[f"{side.lower()}_palm"]:
            j = self.i(name)
            p = np.zeros(3)
            while j != hand:
                p = p + self.offsets[j]  # role joints hang off the hand with rest rotations
                j = int(self.parents[j])
            pts.append(p)
        return np.mean(pts, axis=0)


def scaled_skeleton(scale: float, profile: SkeletonProfile = CAPTURY69) -> ScaledSkeleton:
    """``profile`` with its rest offsets times ``scale``."""
    names = tuple(profile.joint_names)
    return ScaledSkeleton(
        profile=profile, names=names,
        parents=np.asarray(profile.parent_indices(), dtype=np.intp),
        offsets=np.array([j.rest_offset for j in profile.joints], dtype=np.float64) * scale,
        scale=scale, index={n: k for k, n in enumerate(names)},
    )


def palm_positions(motion: Motion, side: Literal["left", "right"],
                   profile: SkeletonProfile = CAPTURY69) -> NDArray[np.float64]:
    """``(F, 3)`` world palm points of ``motion`` (mean of the profile's ``{side}_palm`` joints)."""
    idx = [motion.joint_index(n) for n in profile.roles[f"{side}_palm"]]
    return motion.world_positions()[:, idx].mean(axis=1)


def fk_frames(skel: ScaledSkeleton, rot: NDArray[np.float64], root_pos: NDArray[np.float64]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World ``(rotations (F, J, 3, 3), positions (F, J, 3))`` of local rotations ``rot``
    ``(F, J, 3, 3)`` with the root at ``root_pos`` ``(F, 3)``."""
    trans = np.broadcast_to(skel.offsets, (rot.shape[0], len(skel.names), 3)).copy()
    trans[:, 0] = root_pos
    return fk(skel.parents, rot, trans)


def make_motion(skel: ScaledSkeleton, rot: NDArray[np.float64], root_pos: NDArray[np.float64],
                period_ns: int, actor: str) -> Motion:
    """The ``Motion`` (metres) of local rotations ``rot`` and root positions ``root_pos``."""
    trans = np.broadcast_to(skel.offsets, (rot.shape[0], len(skel.names), 3)).copy()
    trans[:, 0] = root_pos
    return Motion(
        joint_names=skel.names, parents=skel.parents.copy(), offsets=skel.offsets.copy(),
        local_rotations=rot, local_translations=trans, frame_period_ns=period_ns, actor=actor,
        source_unit="m",
    )
