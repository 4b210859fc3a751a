"""Small generated motions and export folders for tests (no real files committed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hands_data.domain.conventions import CAPTURY_FRAME_PERIOD_NS
from hands_data.domain.motion import Motion
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.kinematics.rotations import euler_to_rotmat


def captury_motion(n_frames: int = 50, *, seed: int = 0, scale: float = 1.0, x: float = 0.0) -> Motion:
    """A Captury-69 motion with smooth random rotations within +-20 degrees."""
    rng = np.random.default_rng(seed)
    names = CAPTURY69.joint_names
    parents = np.array(CAPTURY69.parent_indices())
    offsets = np.array([j.rest_offset for j in CAPTURY69.joints]) * scale
    t = np.arange(n_frames)[:, None, None] / 25.0
    freq = rng.uniform(0.2, 1.0, (1, len(names), 3))
    phase = rng.uniform(0, 2 * np.pi, (1, len(names), 3))
    angles = 20.0 * np.sin(2 * np.pi * freq * t + phase)
    rot = euler_to_rotmat(angles, "ZXY", extrinsic=False)
    trans = np.broadcast_to(offsets, (n_frames, len(names), 3)).copy()
    trans[:, 0] = offsets[0] + np.stack(
        [x + 0.1 * np.sin(t[:, 0, 0]), np.zeros(n_frames), 0.05 * t[:, 0, 0]], axis=-1
    )
    return Motion(
        joint_names=tuple(names), parents=parents, offsets=offsets,
        local_rotations=rot, local_translations=trans, frame_period_ns=CAPTURY_FRAME_PERIOD_NS,
    )


def write_export(root: Path, takes: dict[str, list[str]], *, n_frames: int = 40) -> dict[str, dict[str, Motion]]:
    """Write ``{pair: [activity, ...]}`` in the documented layout; return the motions written."""
    from hands_data.io.bvh import write_bvh

    written: dict[str, dict[str, Motion]] = {}
    seed = 0
    for pair, acts in takes.items():
        for act in acts:
            d = root / pair / act
            d.mkdir(parents=True)
            seed += 1
            prim = captury_motion(n_frames, seed=seed)
            rob = captury_motion(n_frames, seed=seed + 1000, scale=0.9, x=0.3)
            write_bvh(prim, d / "primary.bvh", unit="mm")
            write_bvh(rob, d / "robot.bvh", unit="mm")
            written[f"{pair}_{act}"] = {"primary": prim, "robot": rob}
    return written
