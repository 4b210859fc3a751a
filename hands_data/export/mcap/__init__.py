"""Foxglove-ready MCAP logs of one take: skeletons, transforms, handovers, transcript, audio.

``write_take_mcap(data, path)`` writes one `TakeData` as an MCAP file (JSON messages, the
official Foxglove JSON Schemas registered as ``jsonschema``), chunked and zstd-compressed,
with a summary, statistics and message indexes so that a viewer seeks instantly.
``docs/mcap.md`` lists the topics, their schemas and timestamps, and how audio is aligned.

Every log time is the motion clock in integer nanoseconds: frame ``f`` is at
``f * frame_period_ns``, the first frame at 0. The world is right-handed, Y up, metres (as
every hands-data output); ``/tf`` adds a ``z_up`` parent frame so that Foxglove, which
assumes Z up, shows the people standing.

Modules, bottom to top: `names` (frames of reference, topics), `schemas` (our JSON Schemas,
the Foxglove copies), `templates` (JSON message templates, scene pieces and colours),
`topics` (the per-frame topics), `events` (regions of transfer, transcript, audio),
`writer` (checks, compression, metadata, ``write_take_mcap``). The exporter reads only the
typed model; ``hands_data.export.from_dataset.export_dataset_mcap`` writes the MCAP files of a
converted dataset.
"""

from __future__ import annotations

from hands_data.domain.skeleton_profile import hand_joints
from hands_data.export.mcap.events import AUDIO_BLOCK_S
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
from hands_data.export.mcap.schemas import (
    FOXGLOVE_SCHEMA_DIR,
    HAND_DISTANCE_SCHEMA,
    HANDOVER_STATE_SCHEMA,
    foxglove_schema,
    own_schema_files,
)
from hands_data.export.mcap.topics import hips_world_rotations
from hands_data.export.mcap.writer import (
    DEFAULT_CHUNK_SIZE,
    Compression,
    McapSummary,
    compression_type,
    write_take_mcap,
)

__all__ = [
    "McapSummary",
    "Compression",
    "write_take_mcap",
    "compression_type",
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
