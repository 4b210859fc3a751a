"""Claps in the motion: minima of the distance between one actor's two palms."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.motion import Motion
from hands_data.domain.records import SkeletonProfile
from hands_data.domain.skeleton_profile import CAPTURY69

__all__ = ["palm_distance", "clap_minima", "detect_motion_claps"]


def palm_distance(motion: Motion, *, profile: SkeletonProfile = CAPTURY69) -> NDArray[np.float64]:
    """``(F,)`` distance in metres between the actor's left and right palm points.

    A palm point is the mean of the profile's ``left_palm`` / ``right_palm`` role joints (for
    Captury-69: ``Hand``, ``HandIndex1``, ``HandPinky1``). Raises ``SkeletonError`` when the
    motion lacks one of those joints.
    """
    pos = motion.world_positions()
    left = [motion.joint_index(n) for n in profile.roles["left_palm"]]
    right = [motion.joint_index(n) for n in profile.roles["right_palm"]]
    return np.linalg.norm(pos[:, left].mean(axis=1) - pos[:, right].mean(axis=1), axis=-1)


def clap_minima(
    distance_m: ArrayLike,
    frame_period_s: float,
    *,
    max_distance_m: float = 0.10,
    min_opening_m: float = 0.05,
    min_gap_s: float = 0.15,
) -> NDArray[np.float64]:
    """Sub-frame times (seconds from frame 0, ascending) of the palm-distance minima that are
    claps.

    ``distance_m``: ``(F,)`` palm distance in metres (NaN where the capture lost a hand; such
    frames are never a clap). A frame is a clap when its distance is a local minimum below
    ``max_distance_m``, with a prominence (how far the palms open on both sides before closing
    further) of at least ``min_opening_m``; of minima closer than ``min_gap_s`` only the
    deepest is kept. Its time is refined by a parabola through the minimum and its two
    neighbours (``t = (f + delta) * frame_period_s`` with ``|delta| <= 0.5``).
    """
    d = np.asarray(distance_m, dtype=np.float64)
    if d.ndim != 1:
        raise ValueError(f"distance_m must be (F,), got shape {d.shape}")
    if not frame_period_s > 0:
        raise ValueError(f"frame_period_s must be positive, got {frame_period_s}")
    if d.shape[0] < 3:
        return np.zeros(0)
    neg = np.where(np.isfinite(d), -d, -np.inf)
    peaks, _ = signal.find_peaks(
        neg, height=-max_distance_m, prominence=min_opening_m,
        distance=max(1, int(round(min_gap_s / frame_period_s))),
    )
    peaks = peaks[(peaks > 0) & (peaks < d.shape[0] - 1)]
    if peaks.size == 0:
        return np.zeros(0)
    a, b, c = d[peaks - 1], d[peaks], d[peaks + 1]
    curv = a - 2.0 * b + c
    ok = np.isfinite(a) & np.isfinite(c) & (curv > 0)
    delta = np.where(ok, 0.5 * (a - c) / np.where(ok, curv, 1.0), 0.0)
    return (peaks + np.clip(delta, -0.5, 0.5)) * frame_period_s


def detect_motion_claps(
    motion: Motion,
    *,
    profile: SkeletonProfile = CAPTURY69,
    max_distance_m: float = 0.10,
    min_opening_m: float = 0.05,
    min_gap_s: float = 0.15,
) -> NDArray[np.float64]:
    """Clap times of one actor on the motion clock (seconds from frame 0, float64, sub-frame).

    A clap is a minimum of the distance between the actor's two palm points (see
    :func:`palm_distance` and :func:`clap_minima` for the thresholds). In 3HANDS the primary
    claps; pass ``motions["primary"]``.
    """
    return clap_minima(
        palm_distance(motion, profile=profile), motion.frame_period_ns / NS_PER_S,
        max_distance_m=max_distance_m, min_opening_m=min_opening_m, min_gap_s=min_gap_s,
    )
