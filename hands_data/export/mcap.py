"""Foxglove-ready MCAP logs of one take: skeletons, transforms, handovers, transcript, audio.

``write_take_mcap(data, path)`` writes one take as an MCAP file (JSON messages, the official
Foxglove JSON Schemas registered as ``jsonschema``), chunked and zstd-compressed, with a
summary, statistics and message indexes so that a viewer seeks instantly. ``docs/mcap.md``
lists the topics, their schemas and timestamps, and how audio is aligned.

Every log time is the motion clock in integer nanoseconds: frame ``f`` is at
``f * frame_period_ns``, the first frame at 0. The world is right-handed, Y up, metres (as
every hands-data output); ``/tf`` adds a ``z_up`` parent frame so that Foxglove, which
assumes Z up, shows the people standing.

``load_take(dataset, take_id)`` rebuilds the `TakeData` of a converted take (plus its
source annotation files and audio, where the sources are still readable), and
``export_dataset_mcap`` writes ``OUT/mcap/<take_id>.mcap`` for the takes of a dataset.
"""

from __future__ import annotations

import base64
import heapq
import importlib.resources
import json
import logging
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from pathlib import Path
from typing import Any, Literal

import numpy as np
from mcap.exceptions import UnsupportedCompressionError
from mcap.writer import CompressionType, IndexType, Writer
from numpy.typing import NDArray

from hands_data._version import __version__
from hands_data.atomic import atomic_path
from hands_data.conventions import NS_PER_S
from hands_data.dataset import Dataset, frames_array, open_dataset
from hands_data.errors import DatasetError, ExportError, HandsDataError, OutputExistsError
from hands_data.io.audio import read_audio
from hands_data.kinematics.rotations import unitquat_multiply
from hands_data.layout import mcap_path
from hands_data.records import Skeleton, SyncInfo, TakeEntry, activity_by_id
from hands_data.skeleton_profile import CAPTURY69, hand_joints
from hands_data.takedata import ActorFrames, TakeData

__all__ = [
    "McapSummary",
    "McapExportReport",
    "TakeExport",
    "write_take_mcap",
    "load_take",
    "export_dataset_mcap",
    "mcap_path",
    "own_schema_files",
    "foxglove_schema",
    "skeleton_topic",
    "hips_frame",
    "hand_joints",
    "hips_world_rotations",
    "WORLD_FRAME",
    "Z_UP_FRAME",
    "TOPIC_TF",
    "TOPIC_HANDOVER",
    "TOPIC_ROT",
    "TOPIC_TRANSCRIPT",
    "TOPIC_AUDIO",
    "TOPIC_HAND_DISTANCE",
    "FOXGLOVE_SCHEMA_DIR",
    "HANDOVER_STATE_SCHEMA",
    "HAND_DISTANCE_SCHEMA",
    "DEFAULT_CHUNK_SIZE",
    "AUDIO_BLOCK_S",
]

log = logging.getLogger(__name__)

#: Path template of a take's MCAP file inside a converted dataset.
#: Frame of reference of every position (the dataset's world: Y up, metres).
WORLD_FRAME = "world"
#: Parent of ``world`` on ``/tf``, rotated +90 degrees about X so that world +Y is its +Z.
Z_UP_FRAME = "z_up"

TOPIC_TF = "/tf"
TOPIC_HANDOVER = "/handover"
TOPIC_ROT = "/handover/rot"
TOPIC_TRANSCRIPT = "/transcript"
TOPIC_AUDIO = "/audio"
TOPIC_HAND_DISTANCE = "/hands/distance"

#: Uncompressed bytes per chunk (measured in ``benchmarks/bench_mcap.py``, see docs/mcap.md).
DEFAULT_CHUNK_SIZE = 1 << 20
#: Length of one ``/audio`` block in seconds.
AUDIO_BLOCK_S = 0.1

#: The project's copies of the official Foxglove JSON Schemas (see its README.md).
#: ``schemas/`` is installed as the ``hands_data.schemas`` package data, so wheels carry them.
FOXGLOVE_SCHEMA_DIR = importlib.resources.files("hands_data.schemas") / "foxglove"
_FOXGLOVE_TYPES = ("foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.Log", "foxglove.RawAudio")

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
Compression = Literal["zstd", "lz4", "none"]

# Frames per block of the main loop: bounds the memory of the per-frame value tables.
_BLOCK_FRAMES = 1024

# --- our own schemas ------------------------------------------------------------------------
_TIME_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
    "required": ["sec", "nsec"],
    "description": "Motion-clock time of the frame (frame * frame_period_ns)",
}

#: JSON Schema of ``/handover`` messages (``schemas/mcap/handover-state.schema.json``).
HANDOVER_STATE_SCHEMA: dict[str, Any] = {
    "title": "hands_data.HandoverState",
    "description": "Handover annotation state of one motion frame of a 3HANDS take",
    "$comment": "hands-data; written from hands_data.export.mcap.HANDOVER_STATE_SCHEMA",
    "type": "object",
    "properties": {
        "timestamp": _TIME_SCHEMA,
        "frame": {"type": "integer", "minimum": 0, "description": "Frame index in the take"},
        "active": {"type": "boolean", "description": "The frame lies inside an annotated handover"},
        "phase": {"type": "string", "description": "Phase label of the frame; empty when unannotated"},
        "handover_id": {"type": "string", "description": "Handover the frame belongs to; empty outside one"},
        "holder": {
            "type": "string",
            "description": "Who holds the object: primary, robot or none; empty when unannotated",
        },
        "kind": {
            "type": "string",
            "description": "Kind of the current handover: hand-over or take-back; empty outside one",
        },
    },
    "required": ["timestamp", "frame", "active", "phase", "handover_id", "holder", "kind"],
    "additionalProperties": False,
}

#: JSON Schema of ``/hands/distance`` messages (``schemas/mcap/hand-distance.schema.json``).
HAND_DISTANCE_SCHEMA: dict[str, Any] = {
    "title": "hands_data.HandDistance",
    "description": "Distance between the primary's and the robot participant's right palms",
    "$comment": "hands-data; written from hands_data.export.mcap.HAND_DISTANCE_SCHEMA",
    "type": "object",
    "properties": {
        "timestamp": _TIME_SCHEMA,
        "frame": {"type": "integer", "minimum": 0, "description": "Frame index in the take"},
        "distance_m": {
            "type": "number",
            "minimum": 0,
            "description": "Euclidean distance of the two right-palm points (mean of the "
            "right_palm role's joints), metres",
        },
    },
    "required": ["timestamp", "frame", "distance_m"],
    "additionalProperties": False,
}

_OWN_SCHEMAS = {
    "handover-state.schema.json": HANDOVER_STATE_SCHEMA,
    "hand-distance.schema.json": HAND_DISTANCE_SCHEMA,
}


def own_schema_files() -> dict[str, str]:
    """File name -> JSON text of the schemas hands-data defines for its own MCAP topics."""
    return {name: json.dumps(s, indent=2) + "\n" for name, s in _OWN_SCHEMAS.items()}


def foxglove_schema(name: str) -> bytes:
    """The official JSON Schema of a Foxglove type (e.g. ``foxglove.SceneUpdate``), as stored.

    Raises ``ExportError`` when the project's copy is missing.
    """
    p = FOXGLOVE_SCHEMA_DIR / f"{name}.json"
    try:
        return p.read_bytes()
    except OSError:
        raise ExportError(
            f"{p}: Foxglove schema {name} not found; the exporter needs the copies in "
            f"{FOXGLOVE_SCHEMA_DIR}", path=str(p),
        ) from None


# --- names ----------------------------------------------------------------------------------
def skeleton_topic(actor: str) -> str:
    return f"/{actor}/skeleton"


def hips_frame(actor: str) -> str:
    """Name of an actor's hips frame on ``/tf``."""
    return f"{actor}/hips"


# --- results --------------------------------------------------------------------------------
@dataclass(frozen=True)
class McapSummary:
    """What ``write_take_mcap`` wrote."""

    path: Path
    take_id: str
    size_bytes: int
    message_counts: dict[str, int]  # topic -> messages
    start_ns: int
    end_ns: int
    audio: str  # what the /audio channel holds, or why there is none
    elapsed_s: float

    @property
    def n_messages(self) -> int:
        return sum(self.message_counts.values())


# --- skeleton maths -------------------------------------------------------------------------
def _hips_index(skeleton: Skeleton) -> int:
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
    j = _hips_index(skeleton)
    while j >= 0:
        chain.append(j)
        j = skeleton.joints[j].parent
    rot = np.asarray(rotations, dtype=np.float64)
    q = rot[:, chain[-1]]
    for k in reversed(chain[:-1]):
        q = unitquat_multiply(q, rot[:, k])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _role_point(skeleton: Skeleton, positions: NDArray[np.floating], role: str) -> NDArray[np.float64] | None:
    names = skeleton.joint_names
    members = [names.index(n) for n in CAPTURY69.roles[role] if n in names]
    if len(members) != len(CAPTURY69.roles[role]):
        return None
    return np.asarray(positions[:, members], dtype=np.float64).mean(axis=1)


def _arrow_orientation(direction: Sequence[float]) -> tuple[float, float, float, float]:
    """Unit quaternion xyzw turning +X (a Foxglove arrow's axis) onto ``direction``."""
    d = np.asarray(direction, dtype=np.float64)
    n = float(np.linalg.norm(d))
    if not n > 0:
        return (0.0, 0.0, 0.0, 1.0)
    d = d / n
    if d[0] < -1.0 + 1e-9:  # opposite to +X: any half turn about an axis orthogonal to X
        return (0.0, 0.0, 1.0, 0.0)
    q = np.array([0.0, -d[2], d[1], 1.0 + d[0]])
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


# --- JSON templates -------------------------------------------------------------------------
# Per-frame messages are rendered from a template: the message is built once as a dict with
# placeholder strings, dumped with json, and the placeholders become %-conversions. Numbers
# are written with %.9g, which round-trips float32 exactly; times with %d.
_F = "\x00f\x00"
_D = "\x00d\x00"
_F_JSON = json.dumps(_F)
_D_JSON = json.dumps(_D)


_NUMBER = "%.9g"  # 9 significant digits: float32 round-trips exactly


def _template(obj: object) -> str:
    text = json.dumps(obj, separators=(",", ":"), ensure_ascii=False).replace("%", "%%")
    return text.replace(_F_JSON, _NUMBER).replace(_D_JSON, "%d")


def _time_json(ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(ns), NS_PER_S)
    return {"sec": sec, "nsec": nsec}


_TIME_PH = {"sec": _D, "nsec": _D}
_ZERO = {"sec": 0, "nsec": 0}
_IDENTITY = {"x": 0, "y": 0, "z": 0, "w": 1}


def _vec(x: object, y: object, z: object) -> dict[str, object]:
    return {"x": x, "y": y, "z": z}


def _rgba(c: Sequence[float]) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _entity(eid: str, ts: object, *, metadata: Mapping[str, str] = {}, **prims: list) -> dict[str, object]:
    """A ``foxglove.SceneEntity`` in the world frame, with every required field present."""
    ent: dict[str, object] = {
        "timestamp": ts, "frame_id": WORLD_FRAME, "id": eid, "lifetime": _ZERO,
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in metadata.items()],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        ent[kind] = prims.get(kind, [])
    return ent


def _sphere(position: dict[str, object], diameter: float, color: Sequence[float]) -> dict[str, object]:
    return {
        "pose": {"position": position, "orientation": _IDENTITY},
        "size": _vec(diameter, diameter, diameter), "color": _rgba(color),
    }


@dataclass(frozen=True)
class _Style:
    """Colours (RGBA, 0..1) and sizes (metres) of one actor's skeleton."""

    body: tuple[float, float, float, float]
    hand: tuple[float, float, float, float]
    joint_diameter: float = 0.035
    hand_joint_diameter: float = 0.012
    body_thickness: float = 0.012
    hand_thickness: float = 0.005


_STYLES = (
    _Style(body=(0.20, 0.45, 0.90, 1.0), hand=(0.10, 0.85, 0.80, 1.0)),  # primary: blue, teal hands
    _Style(body=(0.95, 0.50, 0.15, 1.0), hand=(0.90, 0.15, 0.35, 1.0)),  # robot: orange, red hands
)
_KIND_COLOR = {"hand-over": (0.15, 0.75, 0.25, 1.0), "take-back": (0.80, 0.20, 0.80, 1.0)}


@dataclass
class _FrameTopic:
    """A topic with one message per frame: a template and its per-frame numbers."""

    topic: str
    schema: str
    template: str
    values: Callable[[int, int], NDArray[np.float64]]  # (start, stop) -> (n, K), times included


def _skeleton_topic(
    actor: ActorFrames, style: _Style, t_ns: NDArray[np.int64], *, joints: bool = True
) -> _FrameTopic:
    """``/<actor>/skeleton``: one SceneEntity per frame, joints as spheres, bones as line lists.

    ``joints=False`` leaves the spheres out (a variant measured in benchmarks/bench_mcap.py).
    """
    skel = actor.skeleton
    parents = [j.parent for j in skel.joints]
    hands = hand_joints(skel)
    spheres = [
        _sphere(_vec(_F, _F, _F), style.hand_joint_diameter if j in hands else style.joint_diameter,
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
            "pose": {"position": _vec(0, 0, 0), "orientation": _IDENTITY},
            "thickness": style.hand_thickness if is_hand else style.body_thickness,
            "scale_invariant": False,
            "points": [_vec(_F, _F, _F) for _ in pts],
            "color": _rgba(style.hand if is_hand else style.body),
            "colors": [],
            "indices": [local[k] for b in bones for k in b],
        })
        gather += pts
    ent = _entity(
        f"{actor.actor}/skeleton", _TIME_PH, spheres=spheres, lines=lines,
        metadata={"actor": actor.actor, "skeleton_id": skel.skeleton_id},
    )
    template = _template({"deletions": [], "entities": [ent]})
    idx = np.asarray(gather, dtype=np.intp)
    sec, nsec = np.divmod(t_ns, NS_PER_S)

    def values(a: int, b: int) -> NDArray[np.float64]:
        pos = actor.positions[a:b, idx].reshape(b - a, -1)
        return np.concatenate([sec[a:b, None], nsec[a:b, None], pos], axis=1, dtype=np.float64)

    return _FrameTopic(skeleton_topic(actor.actor), "foxglove.SceneUpdate", template, values)


def _tf_topic(data: TakeData, t_ns: NDArray[np.int64]) -> _FrameTopic:
    """``/tf``: z_up -> world, and world -> <actor>/hips for every actor, every frame."""
    s = math.sqrt(0.5)
    transforms: list[dict[str, object]] = [{
        "timestamp": _TIME_PH, "parent_frame_id": Z_UP_FRAME, "child_frame_id": WORLD_FRAME,
        "translation": _vec(0, 0, 0), "rotation": {"x": s, "y": 0, "z": 0, "w": s},
    }]
    per_actor = []
    for a in data.actors:
        transforms.append({
            "timestamp": _TIME_PH, "parent_frame_id": WORLD_FRAME,
            "child_frame_id": hips_frame(a.actor), "translation": _vec(_F, _F, _F),
            "rotation": {"x": _F, "y": _F, "z": _F, "w": _F},
        })
        per_actor.append((a, _hips_index(a.skeleton)))
    template = _template({"transforms": transforms})
    sec, nsec = np.divmod(t_ns, NS_PER_S)

    def values(a: int, b: int) -> NDArray[np.float64]:
        cols = [sec[a:b, None], nsec[a:b, None]]
        for actor, hips in per_actor:
            q = hips_world_rotations(actor.skeleton, actor.rotations[a:b])
            cols += [sec[a:b, None], nsec[a:b, None], actor.positions[a:b, hips], q]
        return np.concatenate(cols, axis=1, dtype=np.float64)

    return _FrameTopic(TOPIC_TF, "foxglove.FrameTransforms", template, values)


def _distance_topic(data: TakeData, t_ns: NDArray[np.int64]) -> tuple[_FrameTopic | None, str]:
    """``/hands/distance``: primary's to robot participant's right palm, every frame."""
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
    template = _template({"timestamp": _TIME_PH, "frame": _D, "distance_m": _F})
    sec, nsec = np.divmod(t_ns, NS_PER_S)
    frame = np.arange(len(t_ns), dtype=np.float64)

    def values(a: int, b: int) -> NDArray[np.float64]:
        return np.stack([sec[a:b], nsec[a:b], frame[a:b], dist[a:b]], axis=1).astype(np.float64)

    return (
        _FrameTopic(TOPIC_HAND_DISTANCE, "hands_data.HandDistance", template, values),
        f"right_palm of {by_role['primary']} to right_palm of {by_role['robot']}",
    )


def _handover_states(data: TakeData) -> list[str] | None:
    """Per frame, the ``/handover`` template (with %d for sec, nsec and frame), or None."""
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
            tmpl = cache[key] = _template({
                "timestamp": _TIME_PH, "frame": _D, "active": bool(hid[f]), "phase": key[0],
                "handover_id": key[1], "holder": key[2], "kind": kinds.get(key[1], ""),
            })
        out.append(tmpl)
    return out


# --- events (messages not tied to frames) ---------------------------------------------------
Event = tuple[int, str, bytes]  # (log time ns, topic, message)


def _rot_events(data: TakeData) -> list[Event]:
    """``/handover/rot``: an arrow at the region of transfer from start to end of a handover."""
    period = data.take.frame_period_ns
    diameter = activity_by_id(data.take.activity_id).object_diameter_m if data.take.activity_id else 0.04
    adds: dict[int, list[dict[str, object]]] = {}
    dels: dict[int, list[dict[str, object]]] = {}
    for h in data.handovers:
        if h.rot_world is None:
            continue
        t0 = int(h.start_frame) * period
        t1 = (int(h.end_frame) + 1) * period  # visible through the end frame
        color = _KIND_COLOR.get(h.kind.value, (1.0, 1.0, 1.0, 1.0))
        rot = np.asarray(h.rot_world, dtype=np.float64)
        arrows = []
        if h.rot_direction_world is not None:
            d = np.asarray(h.rot_direction_world, dtype=np.float64)
            d = d / (np.linalg.norm(d) or 1.0)
            shaft, head = 0.15, 0.05
            tail = rot - d * (shaft + head) / 2  # centred on the region of transfer
            q = _arrow_orientation(d)
            arrows.append({
                "pose": {"position": _vec(*tail.tolist()), "orientation": dict(zip("xyzw", q, strict=True))},
                "shaft_length": shaft, "shaft_diameter": 0.012, "head_length": head,
                "head_diameter": 0.035, "color": _rgba(color),
            })
        ent = _entity(
            f"rot/{h.handover_id}", _time_json(t0), arrows=arrows,
            spheres=[_sphere(_vec(*rot.tolist()), diameter, (color[0], color[1], color[2], 0.5))],
            metadata={
                "handover_id": h.handover_id, "kind": h.kind.value,
                "giver": h.giver or "", "receiver": h.receiver or "",
                "transfer_frame": "" if h.transfer_frame is None else str(h.transfer_frame),
            },
        )
        adds.setdefault(t0, []).append(ent)
        dels.setdefault(t1, []).append({"timestamp": _time_json(t1), "type": 0, "id": f"rot/{h.handover_id}"})
    out = []
    for t in sorted(set(adds) | set(dels)):
        msg = {"deletions": dels.get(t, []), "entities": adds.get(t, [])}
        out.append((t, TOPIC_ROT, json.dumps(msg, separators=(",", ":")).encode()))
    return out


def _transcript_events(data: TakeData) -> tuple[list[Event], int]:
    """``/transcript``: one ``foxglove.Log`` per utterance at its start (clamped to >= 0)."""
    out = []
    clamped = 0
    for u in sorted(data.utterances, key=lambda u: (u.start_ns, u.index)):
        t = int(u.start_ns)
        if t < 0:
            clamped += 1
            t = 0
        msg = {
            "timestamp": _time_json(t), "level": 2, "message": u.text, "name": u.speaker or "unknown",
            "file": data.take.transcript or "", "line": u.index,
        }
        out.append((t, TOPIC_TRANSCRIPT, json.dumps(msg, separators=(",", ":"), ensure_ascii=False).encode()))
    return out, clamped


def _audio_channel(data: TakeData, wanted: bool, block_s: float) -> tuple[Iterator[Event] | None, str]:
    """The ``/audio`` messages and what they hold, or ``None`` and why there are none."""
    if not wanted:
        return None, "none: audio export switched off"
    if data.take.sync is None:
        return None, "none: the take has no sync result"
    if data.audio is None:
        return None, "none: no audio samples"
    samples, rate = data.audio
    take = data.take
    return _audio_events(samples, int(rate), take.sync, take.n_frames, take.frame_period_ns, block_s)


def _audio_events(
    samples: NDArray[np.floating], rate: int, sync: SyncInfo, n_frames: int, period_ns: int, block_s: float
) -> tuple[Iterator[Event] | None, str]:
    """``/audio``: pcm-s16 blocks of the audio inside the take, stamped on the motion clock."""
    x = np.asarray(samples)
    if x.ndim == 1:
        x = x[:, None]
    n, channels = x.shape
    drift = (sync.drift_ppm or 0.0) * 1e-6
    offset_s = sync.offset_ns / NS_PER_S
    end_s = n_frames * period_ns / NS_PER_S  # the take covers [0, n_frames * period)
    i0 = max(0, math.ceil(offset_s * rate - 1e-9))
    i1 = min(n, math.ceil((offset_s + (1.0 + drift) * end_s) * rate - 1e-9))
    if i1 <= i0:
        return None, "none: the audio does not overlap the take"
    block = max(1, round(block_s * rate))
    starts = range(i0, i1, block)

    def gen() -> Iterator[Event]:
        head = (
            '{"timestamp":{"sec":%d,"nsec":%d},"data":"%s","format":"pcm-s16",'
            f'"sample_rate":{int(rate)},"number_of_channels":{int(channels)}}}'
        )
        for k in starts:
            t = max(0, round((k / rate - offset_s) / (1.0 + drift) * NS_PER_S))
            chunk = x[k:min(k + block, i1)]
            pcm = np.clip(np.rint(chunk * 32767.0), -32768, 32767).astype("<i2")
            b64 = base64.b64encode(pcm.tobytes()).decode("ascii")
            yield t, TOPIC_AUDIO, (head % (t // NS_PER_S, t % NS_PER_S, b64)).encode()

    desc = (
        f"pcm-s16, {int(rate)} Hz, {channels} ch, {len(starts)} blocks of {block} samples; samples "
        f"{i0}..{i1} of {n} (audio clock {i0 / rate:.3f}..{i1 / rate:.3f} s) = the take's motion "
        f"time; block times motion_t = (audio_t - offset)/(1 + drift), offset {sync.offset_ns} ns, "
        f"drift {sync.drift_ppm if sync.drift_ppm is not None else 0} ppm"
    )
    return gen(), desc


# --- checks ---------------------------------------------------------------------------------
def _check(data: TakeData) -> None:
    """Raise ``ExportError`` naming the take, actor, frame and joint of unusable input."""
    take = data.take.take_id
    n = data.n_frames
    if n <= 0:
        raise ExportError(f"take {take}: no frames to export")
    if not data.actors:
        raise ExportError(f"take {take}: no actors to export")
    for a in data.actors:
        skel = a.skeleton
        if skel is None or not skel.joints:
            raise ExportError(f"take {take}, actor {a.actor}: missing skeleton")
        j = len(skel.joints)
        for name, arr, width in (("positions", a.positions, 3), ("rotations", a.rotations, 4)):
            if arr is None or np.shape(arr) != (n, j, width):
                raise ExportError(
                    f"take {take}, actor {a.actor}: {name} have shape {np.shape(arr)}, expected "
                    f"({n}, {j}, {width}) for {n} frames of a {j}-joint skeleton"
                )
            bad = ~np.isfinite(arr).all(axis=2)
            if bad.any():
                f, k = (int(v) for v in np.argwhere(bad)[0])
                raise ExportError(
                    f"take {take}, actor {a.actor}, frame {f}, joint {skel.joints[k].name}: "
                    f"non-finite {name}"
                )
    for name in ("phase", "handover_id", "holder"):
        arr = getattr(data, name)
        if arr is not None and len(arr) != n:
            raise ExportError(f"take {take}: {name} has {len(arr)} values for {n} frames")
    if data.audio is not None:
        samples, rate = data.audio
        if not rate > 0:
            raise ExportError(f"take {take}: audio sample rate {rate} is not positive")
        finite = np.isfinite(samples)
        if not finite.all():
            raise ExportError(f"take {take}: non-finite audio sample {int(np.argwhere(~finite)[0][0])}")
    for h in data.handovers:
        for name in ("rot_world", "rot_direction_world"):
            v = getattr(h, name)
            if v is not None and not np.isfinite(v).all():
                raise ExportError(f"take {take}, handover {h.handover_id}: non-finite {name} {v}")


def _compression(name: str) -> CompressionType:
    try:
        comp = _COMPRESSION[name]
    except KeyError:
        raise ValueError(f"compression must be one of {', '.join(_COMPRESSION)}, got {name!r}") from None
    try:  # fail before anything is written when the codec is not installed
        Writer(_NullStream(), compression=comp)
    except UnsupportedCompressionError as e:
        raise ExportError(f"compression {name}: codec not installed ({e})") from None
    return comp


class _NullStream:
    def write(self, data: bytes) -> int:
        return len(data)

    def tell(self) -> int:
        return 0


_MEDIA_TYPES = {
    ".csv": "text/csv", ".eaf": "application/xml", ".srt": "application/x-subrip",
    ".vtt": "text/vtt", ".json": "application/json", ".txt": "text/plain",
}


# --- the writer -----------------------------------------------------------------------------
def write_take_mcap(
    data: TakeData,
    path: str | Path,
    *,
    overwrite: bool = False,
    audio: bool = True,
    compression: Compression = "zstd",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    attachments: Mapping[str, bytes] | None = None,
    notes: Sequence[str] = (),
    audio_block_s: float = AUDIO_BLOCK_S,
) -> McapSummary:
    """Write one take as a Foxglove-ready MCAP file; return what was written.

    Topics: ``/<actor>/skeleton`` (``foxglove.SceneUpdate``), ``/tf``
    (``foxglove.FrameTransforms``), ``/handover`` (``hands_data.HandoverState``),
    ``/handover/rot`` (``foxglove.SceneUpdate``), ``/hands/distance``
    (``hands_data.HandDistance``), ``/transcript`` (``foxglove.Log``) and ``/audio``
    (``foxglove.RawAudio``, only with ``audio=True``, ``data.audio`` and ``take.sync``); see
    docs/mcap.md. ``attachments`` (name -> bytes, e.g. the annotation source file) are stored
    as MCAP attachments; ``notes`` go into the ``take`` metadata record.

    ``compression``: ``"zstd"``, ``"lz4"`` or ``"none"``; ``chunk_size``: uncompressed bytes
    per chunk. The file is written under a temporary name and renamed, so a failure never
    leaves a partial file at ``path``.

    Raises ``OutputExistsError`` when ``path`` exists and ``overwrite`` is false, and
    ``ExportError`` (naming take, actor, frame and joint) for a take without frames or
    actors, a missing skeleton, arrays of the wrong shape or non-finite values.
    """
    t_start = time.perf_counter()
    path = Path(path)
    comp = _compression(compression)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path}: exists; pass overwrite=True (--force) to replace it", path=path)
    _check(data)
    schemas = {name: foxglove_schema(name) for name in _FOXGLOVE_TYPES}
    schemas["hands_data.HandoverState"] = json.dumps(HANDOVER_STATE_SCHEMA).encode()
    schemas["hands_data.HandDistance"] = json.dumps(HAND_DISTANCE_SCHEMA).encode()

    take = data.take
    t_ns = data.t_ns()
    frame_topics = [
        _skeleton_topic(a, _STYLES[i % len(_STYLES)], t_ns) for i, a in enumerate(data.actors)
    ]
    frame_topics.append(_tf_topic(data, t_ns))
    distance, distance_desc = _distance_topic(data, t_ns)
    if distance is not None:
        frame_topics.append(distance)
    states = _handover_states(data)

    rot = _rot_events(data)
    transcript, clamped = _transcript_events(data)
    audio_gen, audio_desc = _audio_channel(data, audio, audio_block_s)
    events = heapq.merge(rot, transcript, audio_gen or (), key=itemgetter(0))

    topics: list[tuple[str, str]] = [(ft.topic, ft.schema) for ft in frame_topics]
    if states is not None:
        topics.append((TOPIC_HANDOVER, "hands_data.HandoverState"))
    if rot:
        topics.append((TOPIC_ROT, "foxglove.SceneUpdate"))
    if transcript:
        topics.append((TOPIC_TRANSCRIPT, "foxglove.Log"))
    if audio_gen is not None:
        topics.append((TOPIC_AUDIO, "foxglove.RawAudio"))

    counts = {t: 0 for t, _ in topics}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(
            fh, chunk_size=chunk_size, compression=comp, index_types=IndexType.ALL,
            use_statistics=True, use_summary_offsets=True, enable_crcs=True, enable_data_crcs=True,
        )
        writer.start(profile="", library=f"hands-data {__version__}")
        schema_ids: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, schema in topics:
            if schema not in schema_ids:
                schema_ids[schema] = writer.register_schema(schema, "jsonschema", schemas[schema])
            channels[topic] = writer.register_channel(
                topic, "json", schema_ids[schema], metadata=_channel_metadata(topic, data, distance_desc)
            )
        seq = dict.fromkeys(channels, 0)

        def emit(t: int, topic: str, payload: bytes) -> None:
            writer.add_message(channels[topic], t, payload, t, seq[topic])
            seq[topic] += 1

        pending = next(events, None)
        n = take.n_frames
        for a in range(0, n, _BLOCK_FRAMES):
            b = min(n, a + _BLOCK_FRAMES)
            rows = [(ft.topic, ft.template, ft.values(a, b).tolist()) for ft in frame_topics]
            for i in range(b - a):
                f = a + i
                t = int(t_ns[f])
                while pending is not None and pending[0] <= t:
                    emit(*pending)
                    pending = next(events, None)
                for topic, template, values in rows:
                    emit(t, topic, (template % tuple(values[i])).encode())
                if states is not None:
                    emit(t, TOPIC_HANDOVER, (states[f] % (t // NS_PER_S, t % NS_PER_S, f)).encode())
        while pending is not None:
            emit(*pending)
            pending = next(events, None)
        counts.update(seq)

        for name, blob in (attachments or {}).items():
            media = _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")
            writer.add_attachment(create_time=0, log_time=0, name=name, media_type=media, data=blob)
        writer.add_metadata("take", _take_metadata(data, audio_desc, distance_desc, clamped, notes, counts))
        for a in data.actors:
            writer.add_metadata(f"skeleton/{a.actor}", {
                "skeleton_id": a.skeleton.skeleton_id,
                "joints": json.dumps(a.skeleton.joint_names),
                "parents": json.dumps([j.parent for j in a.skeleton.joints]),
                "hand_joints": json.dumps(sorted(hand_joints(a.skeleton))),
                "hips_frame": hips_frame(a.actor),
            })
        writer.finish()
    return McapSummary(
        path=path, take_id=take.take_id, size_bytes=path.stat().st_size, message_counts=counts,
        start_ns=0, end_ns=int(t_ns[-1]), audio=audio_desc,
        elapsed_s=time.perf_counter() - t_start,
    )


def _channel_metadata(topic: str, data: TakeData, distance_desc: str) -> dict[str, str]:
    if topic == TOPIC_HAND_DISTANCE:
        return {"measure": distance_desc, "unit": "m"}
    if topic == TOPIC_TF:
        return {"z_up": f"{Z_UP_FRAME} -> {WORLD_FRAME} turns world +Y (up) to +Z for display"}
    if topic == TOPIC_AUDIO:
        return {"clock": "motion (block start times mapped from the audio clock by the sync result)"}
    for a in data.actors:
        if topic == skeleton_topic(a.actor):
            return {"actor": a.actor, "skeleton_id": a.skeleton.skeleton_id, "frame_id": WORLD_FRAME}
    return {}


def _take_metadata(
    data: TakeData, audio_desc: str, distance_desc: str, clamped: int, notes: Sequence[str],
    counts: Mapping[str, int],
) -> dict[str, str]:
    take = data.take
    activity = activity_by_id(take.activity_id).name if take.activity_id else ""
    s = take.sync
    md = {
        "take_id": take.take_id, "pair": take.pair,
        "primary_participant": take.primary_participant or "",
        "robot_participant": take.robot_participant or "",
        "activity_id": take.activity_id or "", "activity": activity,
        "repetition": "" if take.repetition is None else str(take.repetition),
        "n_frames": str(take.n_frames), "frame_period_ns": str(take.frame_period_ns),
        "actors": json.dumps({a.name: a.role for a in take.actors}),
        "n_handovers": str(len(data.handovers)), "n_utterances": str(len(data.utterances)),
        "sync": s.model_dump_json() if s is not None else "none",
        "sync_offset_ns": str(s.offset_ns) if s is not None else "",
        "sync_drift_ppm": "" if s is None or s.drift_ppm is None else repr(s.drift_ppm),
        "sync_verdict": s.verdict if s is not None else "",
        "audio": audio_desc, "hands_distance": distance_desc,
        "clock": "motion clock: log time = frame * frame_period_ns, frame 0 at 0",
        "world": f"frame {WORLD_FRAME}: right-handed, Y up, metres; {Z_UP_FRAME} is its Z-up parent",
        "topics": json.dumps(dict(counts)),
        "tool": f"hands-data {__version__}",
    }
    if clamped:
        md["transcript_clamped"] = f"{clamped} utterances start before frame 0; logged at 0"
    if notes:
        md["notes"] = json.dumps(list(notes))
    return md


# --- from a converted dataset ---------------------------------------------------------------
@dataclass
class TakeExport:
    """A take rebuilt from a converted dataset, with what the MCAP file attaches."""

    data: TakeData
    attachments: dict[str, bytes] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _object_column(values: list[object]) -> NDArray[np.object_] | None:
    if all(v is None for v in values):
        return None
    return np.array(values, dtype=object)


def load_take(dataset: Dataset | str | Path, take_id: str, *, audio: bool = True) -> TakeExport:
    """Rebuild the `TakeData` of one take of a converted dataset (``open_dataset(OUT)``).

    Positions, rotations and the per-frame phase / handover id / holder come from the frames
    files, the take, handovers and utterances from the manifest, skeletons from their JSON.
    With ``audio`` and a sync result, the samples are read from ``source_root`` + ``take.audio``
    when that file is still there; the annotation and transcript sources are attached the same
    way. What could not be read is said in ``notes``, never an error.
    Raises ``DatasetError`` for an unknown take or frames that disagree with the manifest.
    """
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    entry: TakeEntry | None = next((e for e in ds.manifest.takes if e.take.take_id == take_id), None)
    if entry is None:
        raise DatasetError(f"{ds.root}: no take {take_id!r}", path=ds.root)
    take = entry.take
    actors = []
    per_frame: dict[str, NDArray[np.object_] | None] = dict.fromkeys(("phase", "handover_id", "holder"))
    for i, a in enumerate(take.actors):  # one read of each frames file
        table = ds.arrow_frames(take_id, a.name,
                                ["positions", "rotations", *(per_frame if i == 0 else ())])
        pos = frames_array(table, "positions", 3)
        if pos.shape[0] != take.n_frames:
            raise DatasetError(
                f"{ds.root}: take {take_id}, actor {a.name}: {pos.shape[0]} frames stored, "
                f"manifest says {take.n_frames}", path=ds.root,
            )
        actors.append(ActorFrames(
            actor=a.name, skeleton=ds.skeleton(take_id, a.name), positions=pos,
            rotations=frames_array(table, "rotations", 4),
        ))
        if i == 0:  # the per-frame labels are the same in every actor's file
            for name in per_frame:
                per_frame[name] = _object_column(table.column(name).to_pylist())
    out = TakeExport(TakeData(
        take=take, actors=actors, handovers=list(entry.handovers),
        utterances=list(entry.utterances), **per_frame,
    ))
    root = Path(ds.manifest.source_root)
    if audio and take.sync is not None and take.audio:
        p = root / take.audio
        try:
            out.data.audio = read_audio(p)
        except (HandsDataError, OSError) as e:
            out.notes.append(f"audio {take.audio} not read: {e}")
            log.warning("take %s: audio %s not read: %s", take_id, p, e)
    for rel in (take.annotations, take.transcript):
        if not rel:
            continue
        try:
            out.attachments[rel] = (root / rel).read_bytes()
        except OSError as e:
            out.notes.append(f"source {rel} not attached: {e.strerror or e}")
    return out


@dataclass
class McapExportReport:
    """What ``export_dataset_mcap`` did. ``ok`` is False when any take failed."""

    written: list[McapSummary] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (take_id, error)

    @property
    def ok(self) -> bool:
        return not self.failed


def export_dataset_mcap(
    dataset: Dataset | str | Path,
    takes: Sequence[str] | None = None,
    *,
    overwrite: bool = False,
    audio: bool = True,
    compression: Compression = "zstd",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    on_start: Callable[[int], None] | None = None,
    on_take: Callable[[str, McapSummary | None], None] | None = None,
) -> McapExportReport:
    """Write ``OUT/mcap/<take_id>.mcap`` for the given takes (default: all) of a dataset.

    Checks every take id and every output before writing anything: an unknown take raises
    ``DatasetError``, existing outputs without ``overwrite`` raise ``OutputExistsError``
    (listing them). A take that cannot be exported (``HandsDataError``) is reported in
    ``failed`` and the others are still written.
    """
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    ids = list(dict.fromkeys(takes)) if takes else ds.take_ids  # a take named twice: once
    unknown = [t for t in ids if t not in ds.take_ids]
    if unknown:
        raise DatasetError(f"{ds.root}: no takes {unknown}; takes are {ds.take_ids[:8]}…", path=ds.root)
    paths = {t: ds.root / mcap_path(t) for t in ids}
    existing = [str(p) for p in paths.values() if p.exists()]
    if existing and not overwrite:
        raise OutputExistsError(
            f"{len(existing)} MCAP files exist ({', '.join(existing[:3])}{'…' if len(existing) > 3 else ''}); "
            f"pass --force to replace them", path=existing[0],
        )
    _compression(compression)
    if on_start:
        on_start(len(ids))
    report = McapExportReport()
    for t in ids:
        try:
            inp = load_take(ds, t, audio=audio)
            summary = write_take_mcap(
                inp.data, paths[t], overwrite=overwrite, audio=audio, compression=compression,
                chunk_size=chunk_size, attachments=inp.attachments, notes=inp.notes,
            )
        except HandsDataError as e:
            report.failed.append((t, str(e)))
            log.warning("take %s: MCAP not written: %s", t, e)
            if on_take:
                on_take(t, None)
            continue
        report.written.append(summary)
        if on_take:
            on_take(t, summary)
    return report

