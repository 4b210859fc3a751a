"""`TakeData`: one assembled take, the only thing exporters read.

It pairs the typed record (`records.Take`, skeletons, handovers, utterances) with the bulk
arrays (numpy) that the records describe.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.motion import Motion
from hands_data.domain.records import EndSiteRecord, Handover, Joint, Skeleton, Take, Utterance
from hands_data.domain.skeleton_profile import CAPTURY69, match_profile

__all__ = ["ActorFrames", "TakeData", "skeleton_from_motion", "skeleton_id"]


def skeleton_id(motion: Motion) -> str:
    """The id of a motion's skeleton: the content hash of its whole record
    (:meth:`Skeleton.content_id`), unit and up axis included."""
    return skeleton_from_motion(motion).skeleton_id


def _vec3(v: Iterable[float]) -> tuple[float, float, float]:
    x, y, z = v  # offsets are (3,): Motion checks its arrays, EndSite says so
    return float(x), float(y), float(z)


def skeleton_from_motion(motion: Motion) -> Skeleton:
    """The typed `Skeleton` of a motion, matched against the Captury-69 profile; its id is the
    hash of everything else in it (:meth:`Skeleton.content_id`)."""
    match = match_profile(motion.joint_names)
    dof = {j.name: j.dof for j in CAPTURY69.joints}
    joints = [
        Joint(
            name=name,
            parent=int(motion.parents[i]),
            offset=_vec3(motion.offsets[i]),
            channels=list(motion.channels[i]) if motion.channels else [],
            dof=dof.get(name),
        )
        for i, name in enumerate(motion.joint_names)
    ]
    skeleton = Skeleton(
        skeleton_id="0" * 16,  # replaced by the hash of the rest below
        joints=joints,
        end_sites=[
            EndSiteRecord(parent=e.parent, offset=_vec3(e.offset), name=e.name)
            for e in motion.end_sites
        ],
        source_unit=motion.source_unit,  # type: ignore[arg-type]  # a str; the record refuses other than m, cm, mm
        unit_detected=motion.unit_detected,
        root_convention=motion.root_convention,
        up_axis=motion.up_axis,
        profile=CAPTURY69.name if match.matches else None,
        profile_match=match.summary(),
        missing_joints=match.missing,
        extra_joints=match.extra,
    )
    return skeleton.model_copy(update={"skeleton_id": skeleton.content_id()})


@dataclass(eq=False)
class ActorFrames:
    """Per-frame arrays of one actor: what the frames table stores."""

    actor: str
    skeleton: Skeleton
    positions: NDArray[np.float32]  # (F, J, 3) world, metres
    rotations: NDArray[np.float32]  # (F, J, 4) local unit quaternions, xyzw


@dataclass(eq=False)
class TakeData:
    """One assembled take: typed records plus the arrays they describe."""

    take: Take
    actors: list[ActorFrames]
    phase: NDArray[np.object_] | None = None  # (F,) str per frame, or None without annotations
    handover_id: NDArray[np.object_] | None = None  # (F,) str or None per frame
    holder: NDArray[np.object_] | None = None  # (F,) str per frame
    handovers: list[Handover] = field(default_factory=list)
    utterances: list[Utterance] = field(default_factory=list)
    audio: tuple[NDArray[np.floating], int] | None = None  # (samples (n, c), rate), audio clock
    motions: dict[str, Motion] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.take.n_frames

    def t_ns(self) -> NDArray[np.int64]:
        return np.arange(self.take.n_frames, dtype=np.int64) * np.int64(self.take.frame_period_ns)
