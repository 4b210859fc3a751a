"""The JSON Schemas of the MCAP channels: our own two, and the official Foxglove ones."""

from __future__ import annotations

import importlib.resources
import json
from typing import Any

from hands_data.errors import ExportError

__all__ = [
    "FOXGLOVE_SCHEMA_DIR",
    "FOXGLOVE_TYPES",
    "HANDOVER_STATE_SCHEMA",
    "HAND_DISTANCE_SCHEMA",
    "own_schema_files",
    "foxglove_schema",
    "channel_schemas",
]

#: The project's copies of the official Foxglove JSON Schemas (see its README.md).
#: ``schemas/`` is installed as the ``hands_data.schemas`` package data, so wheels carry them.
FOXGLOVE_SCHEMA_DIR = importlib.resources.files("hands_data.schemas") / "foxglove"
#: The Foxglove types the writer registers.
FOXGLOVE_TYPES = ("foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.Log", "foxglove.RawAudio")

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


def channel_schemas() -> dict[str, bytes]:
    """Schema name -> the schema text the writer registers (``jsonschema`` encoding), for
    every schema a channel may use. Raises ``ExportError`` when a Foxglove copy is missing."""
    schemas = {name: foxglove_schema(name) for name in FOXGLOVE_TYPES}
    schemas["hands_data.HandoverState"] = json.dumps(HANDOVER_STATE_SCHEMA).encode()
    schemas["hands_data.HandDistance"] = json.dumps(HAND_DISTANCE_SCHEMA).encode()
    return schemas
