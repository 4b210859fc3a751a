"""``write_take_mcap``: one `TakeData` as a Foxglove-ready MCAP file.

The input is checked first, then the per-frame topics (`topics`) and the events (`events`)
are written in log-time order into one chunked, compressed file with a summary, statistics
and message indexes, followed by the attachments and the ``take`` and ``skeleton/<actor>``
metadata records.
"""

from __future__ import annotations

import heapq
import io
import json
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from operator import itemgetter
from pathlib import Path
from typing import Literal

import numpy as np
from mcap.exceptions import UnsupportedCompressionError
from mcap.writer import CompressionType, IndexType, Writer
from numpy.typing import NDArray

from hands_data._version import __version__
from hands_data.atomic import atomic_path
from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.records import activity_by_id
from hands_data.domain.skeleton_profile import hand_joints
from hands_data.domain.takedata import TakeData
from hands_data.errors import ExportError, OutputExistsError
from hands_data.export.mcap.events import (
    AUDIO_BLOCK_S,
    Event,
    audio_channel,
    rot_events,
    transcript_events,
)
from hands_data.export.mcap.names import (
    TOPIC_AUDIO,
    TOPIC_HAND_DISTANCE,
    TOPIC_HANDOVER,
    TOPIC_ROT,
    TOPIC_TF,
    TOPIC_TRANSCRIPT,
    WORLD_FRAME,
    Z_UP_FRAME,
    hips_frame,
    skeleton_topic,
)
from hands_data.export.mcap.schemas import channel_schemas
from hands_data.export.mcap.templates import STYLES
from hands_data.export.mcap.topics import (
    FrameTopic,
    distance_frame_topic,
    handover_states,
    skeleton_frame_topic,
    tf_frame_topic,
)

__all__ = [
    "Compression",
    "DEFAULT_CHUNK_SIZE",
    "McapSummary",
    "compression_type",
    "write_take_mcap",
]

#: Uncompressed bytes per chunk (measured in ``benchmarks/bench_mcap.py``, see docs/mcap.md).
DEFAULT_CHUNK_SIZE = 1 << 20

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
Compression = Literal["zstd", "lz4", "none"]

# Frames per block of the main loop: bounds the memory of the per-frame value tables.
_BLOCK_FRAMES = 1024

_MEDIA_TYPES = {
    ".csv": "text/csv", ".eaf": "application/xml", ".srt": "application/x-subrip",
    ".vtt": "text/vtt", ".json": "application/json", ".txt": "text/plain",
}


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


def compression_type(name: str) -> CompressionType:
    """The MCAP chunk compression called ``name`` (``zstd``, ``lz4``, ``none``).

    Raises ``ValueError`` for another name and ``ExportError`` when its codec is not
    installed (checked before anything is written).
    """
    try:
        comp = _COMPRESSION[name]
    except KeyError:
        raise ValueError(f"compression must be one of {', '.join(_COMPRESSION)}, got {name!r}") from None
    try:  # fail before anything is written when the codec is not installed
        Writer(io.BytesIO(), compression=comp)  # checks the codec; writes nothing until start()
    except UnsupportedCompressionError as e:
        raise ExportError(f"compression {name}: codec not installed ({e})") from None
    return comp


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
    comp = compression_type(compression)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path}: exists; replacing it was not asked for", path=path, remedy="force")
    _check(data)
    schemas = channel_schemas()
    t_ns = data.t_ns()
    s = _streams(data, t_ns, audio, audio_block_s)
    counts = {t: 0 for t, _ in s.topics}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(
            fh, chunk_size=chunk_size, compression=comp, index_types=IndexType.ALL,
            use_statistics=True, use_summary_offsets=True, enable_crcs=True, enable_data_crcs=True,
        )
        writer.start(profile="", library=f"hands-data {__version__}")
        schema_ids: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, schema in s.topics:
            if schema not in schema_ids:
                schema_ids[schema] = writer.register_schema(schema, "jsonschema", schemas[schema])
            channels[topic] = writer.register_channel(
                topic, "json", schema_ids[schema], metadata=_channel_metadata(topic, data, s.distance_desc)
            )
        counts.update(_write_messages(writer, channels, s, data.take.n_frames, t_ns))
        for name, blob in (attachments or {}).items():
            media = _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")
            writer.add_attachment(create_time=0, log_time=0, name=name, media_type=media, data=blob)
        writer.add_metadata("take", _take_metadata(data, s.audio_desc, s.distance_desc, s.clamped, notes, counts))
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
        path=path, take_id=data.take.take_id, size_bytes=path.stat().st_size, message_counts=counts,
        start_ns=0, end_ns=int(t_ns[-1]), audio=s.audio_desc,
        elapsed_s=time.perf_counter() - t_start,
    )


@dataclass(frozen=True)
class _Streams:
    """What a take's MCAP file holds: the per-frame topics, the ``/handover`` templates (or
    ``None``), the other events merged in log-time order, every ``(topic, schema)`` in
    channel order, and what the distance and audio channels hold and the utterances clamped."""

    frame_topics: list[FrameTopic]
    states: list[str] | None
    events: Iterator[Event]
    topics: list[tuple[str, str]]
    distance_desc: str
    audio_desc: str
    clamped: int


def _streams(data: TakeData, t_ns: NDArray[np.int64], audio: bool, audio_block_s: float) -> _Streams:
    """The topics and events of a take's MCAP file (the events are made as they are read)."""
    frame_topics = [
        skeleton_frame_topic(a, STYLES[i % len(STYLES)], t_ns) for i, a in enumerate(data.actors)
    ]
    frame_topics.append(tf_frame_topic(data, t_ns))
    distance, distance_desc = distance_frame_topic(data, t_ns)
    if distance is not None:
        frame_topics.append(distance)
    states = handover_states(data)

    rot = rot_events(data)
    transcript, clamped = transcript_events(data)
    audio_gen, audio_desc = audio_channel(data, audio, audio_block_s)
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
    return _Streams(frame_topics, states, events, topics, distance_desc, audio_desc, clamped)


def _write_messages(writer: Writer, channels: dict[str, int], s: _Streams, n: int,
                    t_ns: NDArray[np.int64]) -> dict[str, int]:
    """Write every message in log-time order (the events before the frame messages of the
    same time), frame by frame in blocks of ``_BLOCK_FRAMES``; the messages per topic."""
    seq = dict.fromkeys(channels, 0)
    frame_topics, states, events = s.frame_topics, s.states, s.events

    def emit(t: int, topic: str, payload: bytes) -> None:
        writer.add_message(channels[topic], t, payload, t, seq[topic])
        seq[topic] += 1

    pending = next(events, None)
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
    return seq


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
