"""Per-handover quantities and per-frame labels, derived from the annotations and the motion.

* :func:`derive_handovers`: for each annotated segment its transfer frame (annotated, else
  where the holder changes), giver and receiver, and the *region of transfer*: the midpoint of
  the giver's and the receiver's right palms at the transfer frame and the unit
  giver -> receiver direction, in world coordinates and in the primary's hip frame.
* :func:`annotate_frames`: the ``phase``, ``handover_id`` and ``holder`` columns of the frames
  table.

``docs/annotations.md`` defines every quantity.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import Side
from hands_data.domain.motion import Motion
from hands_data.domain.records import GIVER_RECEIVER, Handover, SkeletonProfile
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import SkeletonError
from hands_data.io.annotations import holder_transfer_frame

__all__ = [
    "PHASES",
    "TransferRegion",
    "palm_point",
    "transfer_region",
    "derive_handovers",
    "annotate_frames",
]

#: Per-frame phases: outside every segment; from the segment start to the frame before the
#: transfer; from the transfer frame to the segment end; a segment without a transfer frame.
PHASES = ("none", "approach", "return", "segment")


@dataclass(frozen=True)
class TransferRegion:
    """Where an object changed hands, at the transfer frame (metres; directions unit).

    ``point_world`` ``(3,)``: midpoint of the giver's and receiver's right palms, world.
    ``direction_world`` ``(3,)``: unit vector from the giver's palm to the receiver's, world.
    ``point_hip`` / ``direction_hip``: the same in the primary's hip frame,
    ``R_hip^T (p - x_hip)`` and ``R_hip^T d``. ``distance_m``: distance between the palms.
    """

    point_world: NDArray[np.float64]
    direction_world: NDArray[np.float64]
    point_hip: NDArray[np.float64]
    direction_hip: NDArray[np.float64]
    distance_m: float


def palm_point(motion: Motion, frame: int, side: Side = "right", *,
               profile: SkeletonProfile = CAPTURY69) -> NDArray[np.float64]:
    """``(3,)`` world palm point of ``motion`` at ``frame``: mean of the ``{side}_palm`` joints."""
    idx = [motion.joint_index(n) for n in profile.roles[f"{side}_palm"]]
    return motion.world_positions()[frame, idx].mean(axis=0)


def transfer_region(
    giver: Motion, receiver: Motion, primary: Motion, frame: int, *,
    profile: SkeletonProfile = CAPTURY69,
) -> TransferRegion:
    """The region of transfer at ``frame`` (see :class:`TransferRegion`).

    ``primary`` gives the hip frame: the world rotation ``R_hip`` and position ``x_hip`` of its
    ``pelvis`` role joint (Captury-69: ``Hips``). Raises ``SkeletonError`` when a motion lacks
    a needed joint or the frame is outside a motion.
    """
    for m in (giver, receiver, primary):
        if not 0 <= frame < m.n_frames:
            raise SkeletonError(f"{m.source}: frame {frame} outside the motion's {m.n_frames} frames")
    pg = palm_point(giver, frame, profile=profile)
    pr = palm_point(receiver, frame, profile=profile)
    mid = 0.5 * (pg + pr)
    d = pr - pg
    dist = float(np.linalg.norm(d))
    direction = d / dist if dist > 0 else np.zeros(3)
    hip = primary.joint_index(profile.roles["pelvis"][0])
    r_hip = primary.world_rotations()[frame, hip]
    x_hip = primary.world_positions()[frame, hip]
    return TransferRegion(
        point_world=mid, direction_world=direction,
        point_hip=r_hip.T @ (mid - x_hip), direction_hip=r_hip.T @ direction, distance_m=dist,
    )


def _vec(v: NDArray[np.float64]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def derive_handovers(
    handovers: Sequence[Handover], motions: Mapping[str, Motion] | None = None,
    holder: NDArray[np.str_] | None = None, *, profile: SkeletonProfile = CAPTURY69,
) -> list[Handover]:
    """Fill in each handover's derived fields; returns new records (the inputs are unchanged).

    * ``transfer_frame``: kept when annotated; else the first frame of the segment where
      ``holder`` becomes the receiver (``transfer_source = "holder-change"``); else ``None``.
    * ``giver``/``receiver``: hand-over: the robot participant gives to the primary; take-back:
      the primary gives to the robot participant.
    * ``duration_ns``: ``(end_frame - start_frame) * frame_period`` (as read).
    * ``rot_world``, ``rot_direction_world``, ``rot_hip``, ``rot_direction_hip``: the region of
      transfer (:func:`transfer_region`) when ``motions`` (``{"primary": ..., "robot": ...}``)
      are given and the transfer frame is known. They stay ``None`` (the timing is kept) when
      ``motions`` lacks the primary or the robot participant, as a take assembled leniently
      without one of its motion files does: no palms, no region of transfer.
    """
    out = []
    h_arr = np.asarray(holder) if holder is not None else None
    roles = motions if motions is not None and {"primary", "robot"} <= motions.keys() else None
    for h in handovers:
        giver, receiver = GIVER_RECEIVER[h.kind]
        upd: dict[str, object] = {"giver": giver, "receiver": receiver}
        tf = h.transfer_frame
        if tf is None and h_arr is not None:
            # the same rule as the readers' validate (records may come without it)
            tf = holder_transfer_frame(h_arr, h)
            if tf is not None:
                upd.update(transfer_frame=tf, transfer_source="holder-change")
        if tf is not None and roles is not None:
            reg = transfer_region(roles[giver], roles[receiver], roles["primary"], tf,
                                  profile=profile)
            upd.update(rot_world=_vec(reg.point_world), rot_direction_world=_vec(reg.direction_world),
                       rot_hip=_vec(reg.point_hip), rot_direction_hip=_vec(reg.direction_hip))
        out.append(Handover(**{**h.model_dump(), **upd}))  # validated, unlike model_copy
    return out


def annotate_frames(
    n_frames: int, handovers: Sequence[Handover], holder: NDArray[np.str_] | None = None,
) -> dict[str, NDArray]:
    """Per-frame columns for the frames table, each ``(n_frames,)``.

    * ``phase``: str, one of :data:`PHASES`: ``none`` outside segments, ``approach`` from the
      segment's start frame to the frame before its transfer, ``return`` from the transfer
      frame to the end frame (inclusive), ``segment`` throughout a segment without transfer.
    * ``handover_index``: int32 index into ``handovers``, -1 outside segments.
    * ``handover_id``: object, the segment's ``handover_id``, ``None`` outside segments.
    * ``holder``: object, the annotated holder (``primary``/``robot``/``none``), ``None``
      where there is no holder annotation.
    """
    phase = np.full(n_frames, "none", dtype="<U8")
    index = np.full(n_frames, -1, dtype=np.int32)
    ids = np.full(n_frames, None, dtype=object)
    for k, h in enumerate(handovers):
        a, b = max(h.start_frame, 0), min(h.end_frame, n_frames - 1)
        if a > b:
            continue
        index[a : b + 1] = k
        ids[a : b + 1] = h.handover_id
        if h.transfer_frame is None:
            phase[a : b + 1] = "segment"
        else:
            t = min(max(h.transfer_frame, a), b + 1)
            phase[a:t] = "approach"
            phase[t : b + 1] = "return"
    if holder is None:
        hold = np.full(n_frames, None, dtype=object)
    else:
        h_arr = np.asarray(holder)
        if h_arr.shape != (n_frames,):
            raise ValueError(f"holder has shape {h_arr.shape}, expected ({n_frames},)")
        hold = h_arr.astype(object)
    return {"phase": phase, "handover_index": index, "handover_id": ids, "holder": hold}
