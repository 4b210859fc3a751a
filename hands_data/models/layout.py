"""The feature layout the models are built for, and the packing of frames into flat vectors.

Per frame, the human part is joint-major ``(J, 9)``: ``[pos(3), rot6d(6)]`` per joint, flat
index ``9*j + c``; the robot (end-effector) part is its position ``(3,)``. A full SVAE frame is
``[h_t (9J), r_t (3)]`` (``D_f = 9J + 3``), and windows are flattened frame-major.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

__all__ = ["FeatureLayout", "HUMAN_CHANNELS", "ROBOT_CHANNELS", "flat_window", "pack_frames"]

HUMAN_CHANNELS = 9  # pos (3) + rot6d (6) per joint
ROBOT_CHANNELS = 3  # end-effector position


@dataclass(frozen=True)
class FeatureLayout:
    """Joints (in feature order) and the window length ``T`` (frames) the models see."""

    joint_names: tuple[str, ...]
    T: int

    def __post_init__(self) -> None:
        if not self.joint_names:
            raise ValueError("a feature layout needs at least one joint")
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError("joint names in a feature layout must be unique")
        if self.T < 2:
            raise ValueError(f"window length T must be at least 2, got {self.T}")

    @property
    def J(self) -> int:
        return len(self.joint_names)

    @property
    def D_h(self) -> int:
        """Human features per frame (``9 J``)."""
        return HUMAN_CHANNELS * self.J

    @property
    def D_f(self) -> int:
        """SVAE features per frame (``9 J + 3``)."""
        return self.D_h + ROBOT_CHANNELS

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description, stored in checkpoints."""
        return {"joint_names": list(self.joint_names), "J": self.J, "D_h": self.D_h, "T": self.T}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FeatureLayout:
        return cls(tuple(str(n) for n in data["joint_names"]), int(data["T"]))

    def differences(self, stored: dict[str, Any]) -> list[str]:
        """What differs between this layout and a stored ``to_dict()`` (empty when equal)."""
        mine = self.to_dict()
        out = []
        for key in ("J", "D_h", "T"):
            if stored.get(key) != mine[key]:
                out.append(f"{key} {stored.get(key)!r} in the checkpoint, {mine[key]!r} here")
        if stored.get("joint_names") != mine["joint_names"] and stored.get("J") == mine["J"]:
            theirs = stored.get("joint_names") or []
            diff = [f"{i}: {a!r} != {b!r}" for i, (a, b) in enumerate(zip(theirs, mine["joint_names"], strict=False))
                    if a != b]
            out.append("joint names differ (" + ", ".join(diff[:3]) + (", ..." if len(diff) > 3 else "") + ")")
        return out


def pack_frames(human: Tensor, robot: Tensor) -> Tensor:
    """Frames ``(B, T, D_f)`` from human ``(B, T, J, 9)`` and robot ``(B, T, 3)`` features."""
    if human.shape[-1] != HUMAN_CHANNELS or robot.shape[-1] != ROBOT_CHANNELS:
        raise ValueError(f"expected human (..., J, 9) and robot (..., 3), got {tuple(human.shape)} and "
                         f"{tuple(robot.shape)}")
    return torch.cat([human.flatten(-2), robot], dim=-1)


def flat_window(human: Tensor, robot: Tensor | None = None) -> Tensor:
    """A window flattened frame-major: ``(B, T*D_f)``, or ``(B, T*D_h)`` without robot."""
    frames = human.flatten(-2) if robot is None else pack_frames(human, robot)
    return frames.flatten(-2)
