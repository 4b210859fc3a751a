"""JSON message templates and the pieces of Foxglove scene messages, with their look.

Per-frame messages are rendered from a template: the message is built once as a dict with
placeholder strings (``NUM`` for a number, ``INT`` for an integer, ``TIME`` for a
``{sec, nsec}`` time), dumped with json, and the placeholders become %-conversions. Numbers
are written with ``NUMBER_FORMAT`` (``%.9g``, which round-trips float32 exactly); integers
with ``%d``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from hands_data.domain.conventions import NS_PER_S
from hands_data.export.mcap.names import WORLD_FRAME

__all__ = [
    "NUM",
    "INT",
    "NUMBER_FORMAT",
    "TIME",
    "ZERO_TIME",
    "IDENTITY",
    "template",
    "time_json",
    "vec",
    "rgba",
    "entity",
    "sphere",
    "Style",
    "STYLES",
    "KIND_COLOR",
]

#: Placeholder of a number (rendered with ``NUMBER_FORMAT``).
NUM = "\x00f\x00"
#: Placeholder of an integer (rendered with ``%d``).
INT = "\x00d\x00"
_NUM_JSON = json.dumps(NUM)
_INT_JSON = json.dumps(INT)

#: 9 significant digits: float32 round-trips exactly.
NUMBER_FORMAT = "%.9g"

#: A ``{sec, nsec}`` time of two integer placeholders.
TIME = {"sec": INT, "nsec": INT}
ZERO_TIME = {"sec": 0, "nsec": 0}
IDENTITY = {"x": 0, "y": 0, "z": 0, "w": 1}


def template(obj: object) -> str:
    """The %-template of a message holding placeholders (compact JSON, ``%`` escaped)."""
    text = json.dumps(obj, separators=(",", ":"), ensure_ascii=False).replace("%", "%%")
    return text.replace(_NUM_JSON, NUMBER_FORMAT).replace(_INT_JSON, "%d")


def time_json(ns: int) -> dict[str, int]:
    """A ``{sec, nsec}`` time of ``ns`` nanoseconds."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def vec(x: object, y: object, z: object) -> dict[str, object]:
    return {"x": x, "y": y, "z": z}


def rgba(c: Sequence[float]) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def entity(eid: str, ts: object, *, metadata: Mapping[str, str] = {}, **prims: list) -> dict[str, object]:
    """A ``foxglove.SceneEntity`` in the world frame, with every required field present."""
    ent: dict[str, object] = {
        "timestamp": ts, "frame_id": WORLD_FRAME, "id": eid, "lifetime": ZERO_TIME,
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in metadata.items()],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        ent[kind] = prims.get(kind, [])
    return ent


def sphere(position: dict[str, object], diameter: float, color: Sequence[float]) -> dict[str, object]:
    """A ``foxglove.SpherePrimitive`` of ``diameter`` metres, RGBA ``color`` (0..1)."""
    return {
        "pose": {"position": position, "orientation": IDENTITY},
        "size": vec(diameter, diameter, diameter), "color": rgba(color),
    }


@dataclass(frozen=True)
class Style:
    """Colours (RGBA, 0..1) and sizes (metres) of one actor's skeleton."""

    body: tuple[float, float, float, float]
    hand: tuple[float, float, float, float]
    joint_diameter: float = 0.035
    hand_joint_diameter: float = 0.012
    body_thickness: float = 0.012
    hand_thickness: float = 0.005


#: Styles of the actors in take order; actors beyond two reuse them.
STYLES = (
    Style(body=(0.20, 0.45, 0.90, 1.0), hand=(0.10, 0.85, 0.80, 1.0)),  # primary: blue, teal hands
    Style(body=(0.95, 0.50, 0.15, 1.0), hand=(0.90, 0.15, 0.35, 1.0)),  # robot: orange, red hands
)
#: RGBA (0..1) of a region of transfer by handover kind.
KIND_COLOR = {"hand-over": (0.15, 0.75, 0.25, 1.0), "take-back": (0.80, 0.20, 0.80, 1.0)}
