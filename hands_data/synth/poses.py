"""Joint-level pieces of a posture: gaze (neck and head), finger curl, standing and seated
legs, and a smooth random signal for sway. Rotations are written into ``(F, J, 3, 3)``
arrays in place; every one is a product of the joint's free axes."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hands_data.synth.maths import rot_deg
from hands_data.synth.skeleton import ScaledSkeleton

__all__ = ["slow_noise", "yaw_pitch_deg", "set_look", "set_fingers", "standing_legs", "seated_legs"]


_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_SPLAY_DEG = {"Thumb": 0.0, "Index": 4.0, "Middle": 0.0, "Ring": -3.0, "Pinky": -6.0}


def slow_noise(rng: np.random.Generator, t: NDArray[np.float64], amp: float,
               freqs: tuple[float, float] = (0.05, 0.3), n: int = 3) -> NDArray[np.float64]:
    """A smooth random signal (sum of ``n`` sinusoids of random frequency and phase), peak <= amp."""
    f = rng.uniform(*freqs, size=n)
    ph = rng.uniform(0, 2 * np.pi, size=n)
    a = rng.uniform(0.5, 1.0, size=n)
    a = a / a.sum() * amp
    return np.sin(2 * np.pi * f[None] * t[:, None] + ph[None]) @ a


def yaw_pitch_deg(d: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Yaw about +Y (towards +X) and the X rotation that pitches +Z towards ``d`` (``(..., 3)``)."""
    yaw = np.degrees(np.arctan2(d[..., 0], d[..., 2]))
    pitch = -np.degrees(np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2])))
    return yaw, pitch


def set_look(rot: NDArray[np.float64], skel: ScaledSkeleton, yaw: NDArray[np.float64],
             pitch: NDArray[np.float64]) -> None:
    """Share a gaze rotation between Neck (40 %) and Head (60 %), within their limits."""
    for name, share, ylim, xlim in (("Neck", 0.4, 50.0, 40.0), ("Head", 0.6, 60.0, 40.0)):
        y = np.clip(share * yaw, -ylim * 0.9, ylim * 0.9)
        x = np.clip(share * pitch, -xlim * 0.9, xlim * 0.9)
        rot[:, skel.i(name)] = rot_deg("X", x) @ rot_deg("Y", y)


def set_fingers(rot: NDArray[np.float64], skel: ScaledSkeleton, side: str,
                curl: NDArray[np.float64]) -> None:
    """Finger rotations from a curl fraction ``(F,)`` (0 open .. 1 fist), every joint a product
    of its free axes. Flexion is about Z: +Z for the right hand, -Z for the left (mirror)."""
    m = -1.0 if side == "Left" else 1.0  # flexion sign
    for finger in _FINGERS:
        n = f"{side}Hand{finger}"
        if finger == "Thumb":
            a1, a2, a3 = 20.0 * curl, 15.0 * curl, 30.0 * curl
        else:
            a1, a2, a3 = 55.0 * curl, 75.0 * curl, 50.0 * curl
        splay = m * _SPLAY_DEG[finger] * (1.0 - curl)
        rot[:, skel.i(f"{n}1")] = rot_deg("Z", m * a1) @ rot_deg("Y", splay)
        rot[:, skel.i(f"{n}2")] = rot_deg("Z", m * a2)
        rot[:, skel.i(f"{n}3")] = rot_deg("Z", m * a3)


def standing_legs(rot: NDArray[np.float64], skel: ScaledSkeleton) -> None:
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        rot[:, skel.i(f"{side}UpLeg")] = rot_deg("X", -3.0) @ rot_deg("Z", s * 2.0)
        rot[:, skel.i(f"{side}Leg")] = rot_deg("X", 6.0)
        rot[:, skel.i(f"{side}Foot")] = rot_deg("X", -3.0) @ rot_deg("Z", -s * 2.0)


def seated_legs(rot: NDArray[np.float64], skel: ScaledSkeleton, hip_joint_y: float) -> None:
    """Thighs near horizontal, shins vertical, feet flat on the floor (y = 0) where the seat
    height allows; the thigh pitch absorbs the difference (-35..+30 degrees)."""
    l_thigh = float(np.linalg.norm(skel.offsets[skel.i("LeftLeg")]))
    l_shin = float(np.linalg.norm(skel.offsets[skel.i("LeftFoot")]))
    ankle_h = -float(skel.offsets[skel.i("LeftToeBase")][1])
    knee_y = ankle_h + l_shin
    g = np.degrees(np.arcsin(np.clip((knee_y - hip_joint_y) / l_thigh,
                                     np.sin(np.radians(-35.0)), np.sin(np.radians(30.0)))))
    knee_actual = hip_joint_y + l_thigh * np.sin(np.radians(g))
    beta = 0.0
    if knee_actual - ankle_h < l_shin:  # seat too low even with the knees up: feet forward
        beta = float(np.degrees(np.arccos(np.clip((knee_actual - ankle_h) / l_shin, 0.0, 1.0))))
        beta = min(beta, 29.0)
    for side in ("Left", "Right"):
        rot[:, skel.i(f"{side}UpLeg")] = rot_deg("X", -(90.0 + g))
        rot[:, skel.i(f"{side}Leg")] = rot_deg("X", 90.0 + g - beta)
        rot[:, skel.i(f"{side}Foot")] = rot_deg("X", beta)
