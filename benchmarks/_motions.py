"""Random Captury-69 motions shared by the benchmarks (smooth sines within +-25 degrees)."""

from __future__ import annotations

import numpy as np

from hands_data.domain.motion import Motion
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.kinematics.rotations import euler_to_rotmat

PERIOD_NS = 40_000_000


def long_motion(n_frames: int, seed: int, x: float) -> Motion:
    """``n_frames`` of one actor at 25 Hz, its root moved ``x`` metres along X."""
    rng = np.random.default_rng(seed)
    j = len(CAPTURY69.joints)
    offsets = np.array([jp.rest_offset for jp in CAPTURY69.joints])
    t = np.arange(n_frames)[:, None, None] / 25.0
    angles = 25.0 * np.sin(2 * np.pi * rng.uniform(0.1, 1.5, (1, j, 3)) * t + rng.uniform(0, 6.3, (1, j, 3)))
    trans = np.broadcast_to(offsets, (n_frames, j, 3)).copy()
    trans[:, 0, 0] += x
    return Motion(
        joint_names=tuple(CAPTURY69.joint_names), parents=np.array(CAPTURY69.parent_indices()),
        offsets=offsets, local_rotations=euler_to_rotmat(angles, "ZXY", extrinsic=False),
        local_translations=trans, frame_period_ns=PERIOD_NS,
    )
