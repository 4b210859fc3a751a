"""The per-frame topics of an MCAP log: a message template and its numbers for every frame.

``/<actor>/skeleton``, ``/tf`` and ``/hands/distance`` are `FrameTopic`s (one template, a
table of numbers per block of frames); ``/handover`` is one template per frame
(`handover_states`), since its strings change along the take.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.records import Skeleton
from hands_data.domain.skeleton_profile import CAPTURY69, hand_joints
from hands_data.domain.takedata import ActorFrames, TakeData
from hands_data.export.mcap.names import (
    TOPIC_HAND_DISTANCE,
    TOPIC_TF,
    WORLD_FRAME,
    Z_UP_FRAME,
    hips_frame,
    skeleton_topic,
)
from hands_data.export.mcap.templates import (
    IDENTITY,
    INT,
    NUM,
    TIME,
    Style,
    entity,
    rgba,
    sphere,
    template,
    vec,
)
from hands_data.kinematics.rotations import unitquat_multiply

__all__ = [
    "FrameTopic",
    "skeleton_frame_topic",
    "tf_frame_topic",
    "distance_frame_topic",
    "handover_states",
    "hips_index",
    "hips_world_rotations",
]


@dataclass
class FrameTopic:
    """A topic with one message per frame: a template and its per-frame numbers."""

    topic: str
    schema: str
    template: str
    values: Callable[[int, int], NDArray[np.float64]]  # (start, stop) -> (n, K), times included


# --- skeleton maths -------------------------------------------------------------------------
def hips_index(skeleton: Skeleton) -> int:
    """Index of the joint named ``Hips``, else of the first root."""
    names = skeleton.joint_names
    if "Hips" in names:
        return names.index("Hips")
    return next(i for i, j in enumerate(skeleton.joints) if j.parent < 0)


def hips_world_rotations(skeleton: Skeleton, rotations: NDArray[np.floating]) -> NDArray[np.float64]:
    """World rotation of the hips joint, ``(F, 4)`` unit quaternions xyzw.

    ``rotations`` is ``(F, J, 4)`` local unit quaternions xyzw. The hips joint is the one named
    ``Hips`` (else the first root); its world rotation is the product of the local rotations
    from the root down to it (for a root, its local rotation).
    """
    chain = []
    j = hips_index(skeleton)
    while j >= 0:
        chain.append(j)
        j = skeleton.joints[j].parent
    rot = np.asarray(rotations, dtype=np.float64)
    q = rot[:, chain[-1]]
    for k in reversed(chain[:-1]):
        q = unitquat_multiply(q, rot[:, k])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _role_point(skeleton: Skeleton, positions: NDArray[np.floating], role: str) -> NDArray[np.float64] | None:
    """``(F, 3)`` mean position of a profile role's joints, or None when one is missing."""
    names = skeleton.joint_names
    members = [names.index(n) for n in CAPTURY69.roles[role] if n in names]
    if len(members) != len(CAPTURY69.roles[role]):
        return None
    return np.asarray(positions[:, members], dtype=np.float64).mean(axis=1)


# --- topics ---------------------------------------------------------------------------------
def skeleton_frame_topic(
    actor: ActorFrames, style: Style, t_ns: NDArray[np.int64], *, joints: bool = True
) -> FrameTopic:
    """``/<actor>/skeleton``: one SceneEntity per frame, joints as spheres, bones as line lists.

    ``t_ns``: ``(F,)`` log times. ``joints=False`` leaves the spheres out (a variant measured
    in benchmarks/bench_mcap.py).
    """
    skel = actor.skeleton
    parents = [j.parent for j in skel.joints]
    hands = hand_joints(skel)
    spheres = [
        sphere(vec(NUM, NUM, NUM), style.hand_joint_diameter if j in hands else style.joint_diameter,
               style.hand if j in hands else style.body)
        for j in range(len(parents))
    ] if joints else []
    gather = list(range(len(parents))) if joints else []
    lines = []
    for is_hand in (False, True):
        bones = [(p, j) for j, p in enumerate(parents) if p >= 0 and (p in hands) == is_hand]
        if not bones:
            continue
        pts = sorted({k for b in bones for k in b})
        local = {k: i for i, k in enumerate(pts)}
        lines.append({
            "type": 2,  # LINE_LIST
            "pose": {"position": vec(0, 0, 0), "orientation": IDENTITY},
            "thickness": style.hand_thickness if is_hand else style.body_thickness,
            "scale_invariant": False,
            "points": [vec(NUM, NUM, NUM) for _ in pts],
            "color": rgba(style.hand if is_hand else style.body),
            "colors": [],
            "indices": [local[k] for b in bones for k in b],
        })
        gather += pts
    ent = entity(
        f"{actor.actor}/skeleton", TIME, spheres=spheres, lines=lines,
        metadata={"actor": actor.actor, "skeleton_id": skel.skeleton_id},
    )
    tmpl = template({"deletions": [], "entities": [ent]})
    idx = np.asarray(gather, dtype=np.intp)
    sec, nsec = np.divmod(t_ns, NS_PER_S)

    def values(a: int, b: int) -> NDArray[np.float64]:
        pos = actor.positions[a:b, idx].reshape(b - a, -1)
        return np.concatenate([sec[a:b, None], nsec[a:b, None], pos], axis=1, dtype=np.float64)

    return FrameTopic(skeleton_topic(actor.actor), "foxglove.SceneUpdate", tmpl, values)


def tf_frame_topic(data: TakeData, t_ns: NDArray[np.int64]) -> FrameTopic:
    """``/tf``: z_up -> world, and world -> <actor>/hips for every actor, every frame."""
    s = math.sqrt(0.5)
    transforms: list[dict[str, object]] = [{
        "timestamp": TIME, "parent_frame_id": Z_UP_FRAME, "child_frame_id": WORLD_FRAME,
        "translation": vec(0, 0, 0), "rotation": {"x": s, "y": 0, "z": 0, "w": s},
    }]
    per_actor = []
    for a in data.actors:
        transforms.append({
            "timestamp": TIME, "parent_frame_id": WORLD_FRAME,
            "child_frame_id": hips_frame(a.actor), "translation": vec(NUM, NUM, NUM),
            "rotation": {"x": NUM, "y": NUM, "z": NUM, "w": NUM},
        })
        per_actor.append((a, hips_index(a.skeleton)))
    tmpl = template({"transforms": transforms})
    sec, nsec = np.divmod(t_ns, NS_PER_S)

    def values(a: int, b: int) -> NDArray[np.float64]:
        cols = [sec[a:b, None], nsec[a:b, None]]
        for actor, hips in per_actor:
            q = hips_world_rotations(actor.skeleton, actor.rotations[a:b])
            cols += [sec[a:b, None], nsec[a:b, None], actor.positions[a:b, hips], q]
        return np.concatenate(cols, axis=1, dtype=np.float64)

    return FrameTopic(TOPIC_TF, "foxglove.FrameTransforms", tmpl, values)


def distance_frame_topic(data: TakeData, t_ns: NDArray[np.int64]) -> tuple[FrameTopic | None, str]:
    """``/hands/distance``: primary's to robot participant's right palm, every frame; and what
    it measures, or ``None`` and why there is none."""
    by_role = {a.role: a.name for a in data.take.actors}
    frames = {a.actor: a for a in data.actors}
    if "primary" not in by_role or "robot" not in by_role:
        return None, "none: the take has no actors with roles primary and robot"
    points = []
    for role in ("primary", "robot"):
        a = frames.get(by_role[role])
        p = _role_point(a.skeleton, a.positions, "right_palm") if a is not None else None
        if p is None:
            return None, f"none: actor {by_role[role]} has no joints {CAPTURY69.roles['right_palm']}"
        points.append(p)
    dist = np.linalg.norm(points[0] - points[1], axis=1)
    tmpl = template({"timestamp": TIME, "frame": INT, "distance_m": NUM})
    sec, nsec = np.divmod(t_ns, NS_PER_S)
    frame = np.arange(len(t_ns), dtype=np.float64)

    def values(a: int, b: int) -> NDArray[np.float64]:
        return np.stack([sec[a:b], nsec[a:b], frame[a:b], dist[a:b]], axis=1).astype(np.float64)

    return (
        FrameTopic(TOPIC_HAND_DISTANCE, "hands_data.HandDistance", tmpl, values),
        f"right_palm of {by_role['primary']} to right_palm of {by_role['robot']}",
    )


def handover_states(data: TakeData) -> list[str] | None:
    """Per frame, the ``/handover`` template (with %d for sec, nsec and frame), or None when
    the take has no annotations."""
    n = data.n_frames
    if data.phase is None and data.holder is None and data.handover_id is None and not data.handovers:
        return None
    kinds = {h.handover_id: h.kind.value for h in data.handovers}
    if data.handover_id is not None:
        hid = ["" if v is None else str(v) for v in data.handover_id]
    else:
        hid = [""] * n
        for h in data.handovers:
            for f in range(h.start_frame, min(h.end_frame + 1, n)):
                hid[f] = h.handover_id
    phase = [""] * n if data.phase is None else ["" if v is None else str(v) for v in data.phase]
    holder = [""] * n if data.holder is None else ["" if v is None else str(v) for v in data.holder]
    cache: dict[tuple[str, str, str], str] = {}
    out = []
    for f in range(n):
        key = (phase[f], hid[f], holder[f])
        tmpl = cache.get(key)
        if tmpl is None:
            tmpl = cache[key] = template({
                "timestamp": TIME, "frame": INT, "active": bool(hid[f]), "phase": key[0],
                "handover_id": key[1], "holder": key[2], "kind": kinds.get(key[1], ""),
            })
        out.append(tmpl)
    return out

