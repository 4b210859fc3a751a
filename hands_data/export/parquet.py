"""Parquet tables of a converted dataset: frames shards and the per-dataset tables.

The layouts (paths, metadata keys, Arrow schemas) are :mod:`hands_data.store.layout`'s; this module
builds the tables and writes them. Joint names live in each frames file's schema metadata.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from hands_data.atomic import atomic_path
from hands_data.domain.conventions import QUATERNION_LAYOUT, SCHEMA_VERSION
from hands_data.domain.records import Handover, Take, Utterance
from hands_data.domain.takedata import ActorFrames, TakeData
from hands_data.store.layout import (
    HANDOVERS_SCHEMA,
    META_JOINTS,
    META_SKELETON,
    META_VERSION,
    TAKES_SCHEMA,
    UTTERANCES_SCHEMA,
    frames_schema,
)

__all__ = [
    "frames_table",
    "write_frames",
    "takes_table",
    "handovers_table",
    "utterances_table",
    "write_table",
]

#: Rows per row group: ~1 minute of one actor at 25 Hz, so a reader can seek by frame range.
ROW_GROUP_ROWS = 1500
_WRITE_OPTS = dict(compression="zstd", compression_level=3,
                   use_dictionary=["pair", "take_id", "actor", "phase", "holder", "handover_id"], write_statistics=True)

def _fixed_list(values: np.ndarray, width: int) -> pa.FixedSizeListArray:
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).reshape(-1), type=pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, width)


def _str_col(values: np.ndarray | None, n: int, default: str | None) -> pa.Array:
    if values is None:
        return pa.array([default] * n, type=pa.string())
    return pa.array(list(values), type=pa.string())


def frames_table(data: TakeData, actor: ActorFrames) -> pa.Table:
    """The frames rows of one actor of a take, in frame order."""
    n, j = actor.positions.shape[:2]
    meta = {
        META_JOINTS: json.dumps(actor.skeleton.joint_names).encode(),
        META_SKELETON: actor.skeleton.skeleton_id.encode(),
        META_VERSION: SCHEMA_VERSION.encode(),
        b"hands_data.positions": b"(J*3) float32 world metres, joint-major x,y,z",
        b"hands_data.rotations": f"(J*4) float32 local unit quaternions {QUATERNION_LAYOUT}".encode(),
    }
    cols = [
        pa.array([data.take.pair] * n, type=pa.string()),
        pa.array([data.take.take_id] * n, type=pa.string()),
        pa.array([actor.actor] * n, type=pa.string()),
        pa.array(np.arange(n, dtype=np.int32)),
        pa.array(data.t_ns()),
        _str_col(data.phase, n, None),
        _str_col(data.handover_id, n, None),
        _str_col(data.holder, n, None),
        _fixed_list(actor.positions, j * 3),
        _fixed_list(actor.rotations, j * 4),
    ]
    return pa.Table.from_arrays(cols, schema=frames_schema(j, meta))


def write_table(table: pa.Table, path: str, *, row_group_size: int | None = None) -> None:
    """Write a table atomically (temporary name + rename), zstd, with statistics."""
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, row_group_size=row_group_size or ROW_GROUP_ROWS, **_WRITE_OPTS)


def write_frames(data: TakeData, actor: ActorFrames, path: str) -> None:
    write_table(frames_table(data, actor), path, row_group_size=ROW_GROUP_ROWS)


def takes_table(takes: Sequence[Take]) -> pa.Table:
    from hands_data.domain.records import activity_by_id

    rows = []
    for t in takes:
        act = activity_by_id(t.activity_id) if t.activity_id else None
        s = t.sync
        rows.append({
            "take_id": t.take_id, "pair": t.pair,
            "primary_participant": t.primary_participant, "robot_participant": t.robot_participant,
            "activity_id": t.activity_id, "activity": act.name if act else None,
            "height": act.height.value if act and act.height else None,
            "distance": act.distance.value if act and act.distance else None,
            "motion_range": act.motion_range.value if act and act.motion_range else None,
            "object_diameter_m": act.object_diameter_m if act else None,
            "repetition": t.repetition, "frame_period_ns": t.frame_period_ns,
            "n_frames": t.n_frames, "duration_s": t.n_frames * t.frame_period_ns / 1e9,
            "actors": [a.name for a in t.actors], "skeleton_ids": [a.skeleton_id for a in t.actors],
            "source_formats": [a.source_format for a in t.actors],
            "has_audio": t.audio is not None, "has_annotations": t.annotations is not None,
            "has_transcript": t.transcript is not None,
            "sync_offset_ns": s.offset_ns if s else None, "sync_drift_ppm": s.drift_ppm if s else None,
            "sync_max_residual_ms": s.max_residual_ms if s else None,
            "sync_residuals_ms": s.residuals_ms if s else None, "sync_verdict": s.verdict if s else None,
            "sync_n_claps": s.n_claps if s else None, "sync_notes": s.notes if s else None,
            "sync_status": t.sync_status, "sync_error": t.sync_error,
            "n_handovers": t.n_handovers, "notes": t.notes,
        })
    return pa.Table.from_pylist(rows, schema=TAKES_SCHEMA)


def handovers_table(handovers: Sequence[Handover], takes: Sequence[Take]) -> pa.Table:
    by_id = {t.take_id: t for t in takes}
    rows = []
    for h in handovers:
        t = by_id[h.take_id]
        rows.append({
            "handover_id": h.handover_id, "take_id": h.take_id, "pair": t.pair,
            "activity_id": t.activity_id, "kind": h.kind.value, "repetition": h.repetition,
            "start_frame": h.start_frame, "end_frame": h.end_frame,
            "transfer_frame": h.transfer_frame, "transfer_source": h.transfer_source,
            "duration_s": h.duration_ns / 1e9, "duration_ns": h.duration_ns,
            "giver": h.giver, "receiver": h.receiver,
            "rot_world": h.rot_world, "rot_direction_world": h.rot_direction_world,
            "rot_hip": h.rot_hip, "rot_direction_hip": h.rot_direction_hip,
        })
    return pa.Table.from_pylist(rows, schema=HANDOVERS_SCHEMA)


def utterances_table(utterances: Sequence[Utterance]) -> pa.Table:
    return pa.Table.from_pylist([u.model_dump() for u in utterances], schema=UTTERANCES_SCHEMA)


