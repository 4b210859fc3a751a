"""Names in an MCAP log: frames of reference on ``/tf`` and topics."""

from __future__ import annotations

__all__ = [
    "WORLD_FRAME",
    "Z_UP_FRAME",
    "TOPIC_TF",
    "TOPIC_HANDOVER",
    "TOPIC_ROT",
    "TOPIC_TRANSCRIPT",
    "TOPIC_AUDIO",
    "TOPIC_HAND_DISTANCE",
    "skeleton_topic",
    "hips_frame",
]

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


def skeleton_topic(actor: str) -> str:
    """Name of an actor's skeleton topic."""
    return f"/{actor}/skeleton"


def hips_frame(actor: str) -> str:
    """Name of an actor's hips frame on ``/tf``."""
    return f"{actor}/hips"
