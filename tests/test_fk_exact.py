"""``fk``'s shortcuts give the general products' results to the bit.

``fk`` composes each joint from elementwise products summed as ``(a0 b0 + a1 b1) + a2 b2``;
where a joint's local rotation is the identity on every frame it copies its parent's, and
where its translation is the same on every frame it multiplies by three numbers. The oracle
here is that sum written out per entry in the test, over every frame with no shortcut: the
two must agree exactly (the outputs do not depend on which joints happen to be still), and
both agree with ``fk_naive`` to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

from hands_data.kinematics.fk import fk, fk_naive
from hands_data.kinematics.rotations import euler_to_rotmat


def _per_frame_fk(parents: np.ndarray, rot: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joints in index order (parents first), every entry the sum of three products over all
    frames, in the order ``fk`` documents."""
    n_frames, n_joints = rot.shape[:2]
    w_rot = np.empty_like(rot)
    w_pos = np.empty_like(trans)
    for j in range(n_joints):
        p = parents[j]
        if p < 0:
            w_rot[:, j] = rot[:, j]
            w_pos[:, j] = trans[:, j]
            continue
        a, b, t = w_rot[:, p], rot[:, j], trans[:, j]
        for r in range(3):
            for c in range(3):
                w_rot[:, j, r, c] = (a[:, r, 0] * b[:, 0, c] + a[:, r, 1] * b[:, 1, c]) + a[:, r, 2] * b[:, 2, c]
            w_pos[:, j, r] = ((a[:, r, 0] * t[:, 0] + a[:, r, 1] * t[:, 1]) + a[:, r, 2] * t[:, 2]) + w_pos[:, p, r]
    return w_rot, w_pos


def _motion(n_frames: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 12-joint tree: some joints rotate, some keep one rotation (two the identity), the root
    and one joint move."""
    rng = np.random.default_rng(seed)
    parents = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 0, 8, 9, 10])
    angles = rng.uniform(-170, 170, (n_frames, 12, 3))
    still = [2, 6, 7, 11]
    angles[:, still] = angles[:1, still]  # the same rotation on every frame
    angles[:, [3, 10]] = 0.0  # the identity on every frame
    rot = euler_to_rotmat(angles, "ZXY", extrinsic=False)
    trans = np.broadcast_to(rng.normal(0, 0.2, (12, 3)), (n_frames, 12, 3)).copy()
    trans[:, 0] += rng.normal(0, 1.0, (n_frames, 3))  # a moving root
    trans[:, 9] += rng.normal(0, 0.01, (n_frames, 3))  # and a joint with position channels
    return parents, rot, trans


@pytest.mark.parametrize("n_frames", [1, 2, 7, 1000])
def test_fk_equals_per_frame_products_bit_for_bit(n_frames: int) -> None:
    parents, rot, trans = _motion(n_frames, seed=n_frames)
    got_rot, got_pos = fk(parents, rot, trans)
    want_rot, want_pos = _per_frame_fk(parents, rot, trans)
    assert np.array_equal(got_rot, want_rot)
    assert np.array_equal(got_pos, want_pos)
    naive_rot, naive_pos = fk_naive(parents, rot, trans)
    assert np.abs(got_rot - naive_rot).max() < 1e-12
    assert np.abs(got_pos - naive_pos).max() < 1e-12


def test_fk_joint_major_views_and_constant_offsets() -> None:
    """The readers' layout (views of joint-major buffers) and ``(J, 3)`` translations."""
    parents, rot, trans = _motion(300, seed=3)
    rot_jm = np.ascontiguousarray(rot.transpose(1, 0, 2, 3))
    offsets = trans[0].copy()
    got = fk(parents, rot_jm.transpose(1, 0, 2, 3), offsets)
    want = _per_frame_fk(parents, rot, np.broadcast_to(offsets, trans.shape).copy())
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_fk_nan_translation_is_not_taken_for_constant() -> None:
    """A NaN never equals itself: such a joint is composed frame by frame, and stays NaN."""
    parents, rot, trans = _motion(5, seed=4)
    trans[:, 4] = np.nan
    pos = fk(parents, rot, trans)[1]
    assert np.isnan(pos[:, 4]).all() and np.isfinite(pos[:, [0, 1, 2, 3, 5]]).all()
