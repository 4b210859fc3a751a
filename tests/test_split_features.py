"""The feature builder on its own: 6D layout, global orientations, the canonical frame's
invariance to a take's placement, and the window statistics without materialising windows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hands_data import synth
from hands_data.errors import SplitError
from hands_data.kinematics import (
    euler_to_rotmat,
    fk_naive,
    rotmat_to_rot6d,
    rotmat_to_unitquat,
    unitquat_multiply,
)
from hands_data.kinematics.rotations import axis_angle_rotmat
from hands_data.split import (
    body_joints,
    canonicalize_human,
    global_rotations,
    resolve_joints,
    take_features,
    to_canonical_points,
    to_world_points,
)
from hands_data.split.norm import Moments, window_moments
from hands_data.split.windows import take_events, take_windows, window_labels


@pytest.fixture(scope="module")
def take() -> synth.TakeResult:
    return synth.generate_take("hammer-nail", seed=3, audio=False, repetitions=2,
                               activity_duration_s=(1.0, 1.5), pause_s=(0.2, 0.4))


def _arrays(take: synth.TakeResult) -> dict:
    p, r = take.motions["primary"], take.motions["robot"]
    return {
        "primary_positions": p.world_positions().astype(np.float32),
        "primary_rotations": rotmat_to_unitquat(p.local_rotations).astype(np.float32),
        "primary_joints": list(p.joint_names), "primary_parents": p.parents,
        "robot_positions": r.world_positions().astype(np.float32), "robot_joints": list(r.joint_names),
    }


def _handovers(take: synth.TakeResult) -> pd.DataFrame:
    return pd.DataFrame([{
        "handover_id": f"h{s.segment}", "kind": s.kind, "start_frame": s.start_frame,
        "end_frame": s.end_frame, "transfer_frame": s.transfer_frame, "transfer_source": "annotated",
    } for s in take.truth.segments])


def test_rot6d_layout_is_the_first_two_columns() -> None:
    rng = np.random.default_rng(0)
    r = euler_to_rotmat(rng.uniform(-180, 180, (50, 3)), "ZXY", extrinsic=False)
    six = rotmat_to_rot6d(r)
    for k in range(50):
        assert np.array_equal(six[k, :3], r[k][:, 0])  # rot6d(R)[:3] == R[:, 0]
        assert np.array_equal(six[k, 3:], r[k][:, 1])


def test_body_joints_are_29_without_fingers() -> None:
    names = body_joints()
    assert len(names) == 29 and len(resolve_joints("all")[1]) == 69
    assert {"LeftHand", "RightHand", "Hips", "HeadEE", "LeftHandEE", "RightFootEE"} <= set(names)
    assert not [n for n in names if "Index" in n or "Thumb" in n or "Middle" in n]


def test_features_hold_world_positions_and_global_rotation_columns(take) -> None:
    a = _arrays(take)
    names = body_joints()
    f = take_features(**a, joints=names)
    p = take.motions["primary"]
    w_rot, w_pos = fk_naive(p.parents, p.local_rotations[:20], p.local_translations[:20])
    idx = [list(p.joint_names).index(n) for n in names]
    np.testing.assert_allclose(f.human[:20, :, :3], w_pos[:, idx], atol=1e-5)
    np.testing.assert_allclose(f.human[:20, :, 3:6], w_rot[:, idx][..., :, 0], atol=1e-6)  # column 0
    np.testing.assert_allclose(f.human[:20, :, 6:9], w_rot[:, idx][..., :, 1], atol=1e-6)  # column 1
    g = global_rotations(a["primary_rotations"][:20], p.parents, idx)
    np.testing.assert_allclose(g, w_rot[:, idx], atol=1e-6)
    rh = list(take.motions["robot"].joint_names).index("RightHand")
    np.testing.assert_array_equal(f.ee, a["robot_positions"][:, rh])
    hips = w_rot[:, 0]
    np.testing.assert_allclose(f.canon[:20, 3], np.arctan2(hips[:, 0, 2], hips[:, 2, 2]), atol=1e-6)
    assert np.all(f.canon[:, 1] == 0)


def _moved(a: dict, yaw: float, shift: tuple[float, float, float]) -> dict:
    """The same take rotated by ``yaw`` about the up axis and moved by ``shift``."""
    r = axis_angle_rotmat("Y", np.float64(yaw))
    q = rotmat_to_unitquat(r)
    b = dict(a)
    for k in ("primary_positions", "robot_positions"):
        b[k] = (a[k].astype(np.float64) @ r.T + shift).astype(np.float32)
    rot = a["primary_rotations"].astype(np.float64).copy()
    roots = np.flatnonzero(np.asarray(a["primary_parents"]) < 0)
    rot[:, roots] = unitquat_multiply(q, rot[:, roots])  # a root's local rotation is its world one
    b["primary_rotations"] = rot.astype(np.float32)
    return b


@pytest.mark.parametrize(("yaw", "x", "z"), [
    (0.7, 0.0, 0.0), (-3.1, 2.5, -1.0), (np.pi, -3.0, 3.0), (1.9, 0.4, 12.0), (-0.01, -7.5, 0.2),
])
def test_canonical_features_ignore_where_the_take_is(take, yaw, x, z) -> None:
    a = _arrays(take)
    names = body_joints()
    b = _moved(a, yaw, (x, 0.0, z))
    fa, fb = take_features(**a, joints=names), take_features(**b, joints=names)
    ea = take_events(take.take_id, len(fa.ee), _handovers(take), fa)
    eb = take_events(take.take_id, len(fb.ee), _handovers(take), fb)
    win = take_windows(len(fa.ee), ea, ["trajectory", "rot", "timing"], window=25, stride=7, rollout=10)
    t_o = win.frame[win.flags["trajectory"]]
    span = t_o[:, None] + np.arange(-24, 26)[None, :]
    wins = [canonicalize_human(f.human[span], f.canon[t_o, None, :3], f.canon[t_o, None, 3]) for f in (fa, fb)]
    ees = [to_canonical_points(f.ee[span], f.canon[t_o, None, :3], f.canon[t_o, None, 3]) for f in (fa, fb)]
    np.testing.assert_allclose(wins[0], wins[1], atol=2e-5)
    np.testing.assert_allclose(ees[0], ees[1], atol=2e-5)
    assert np.abs(fb.human - fa.human).max() > 0.1  # the take really moved
    la, lb = window_labels(win.frame, fa, ea), window_labels(win.frame, fb, eb)
    assert np.isfinite(la["rot_p"]).any()
    for k in ("next_ee", "rot_p", "rot_q"):
        np.testing.assert_allclose(la[k], lb[k], atol=2e-5)
    for k in ("state", "timing_label", "event"):
        np.testing.assert_array_equal(la[k], lb[k])
    np.testing.assert_array_equal(ea.t_tr, eb.t_tr)
    dyaw = np.angle(np.exp(1j * (fb.canon[:, 3].astype(np.float64) - fa.canon[:, 3] - yaw)))
    assert np.abs(dyaw).max() < 1e-5


def test_a_vertical_move_is_kept(take) -> None:
    """The origin sits on the ground plane: heights above the floor stay in the features."""
    a = _arrays(take)
    fa = take_features(**a, joints=["Hips"])
    fb = take_features(**_moved(a, 0.0, (0.0, 0.25, 0.0)), joints=["Hips"])
    ca = canonicalize_human(fa.human, fa.canon[:, :3], fa.canon[:, 3])
    cb = canonicalize_human(fb.human, fb.canon[:, :3], fb.canon[:, 3])
    np.testing.assert_allclose(cb[:, 0, 1] - ca[:, 0, 1], 0.25, atol=1e-5)
    np.testing.assert_allclose(cb[:, 0, 0], 0, atol=1e-6)  # the pelvis at its own frame's origin


def test_canonical_round_trip() -> None:
    rng = np.random.default_rng(1)
    p = rng.normal(size=(7, 5, 3))
    o = rng.normal(size=(7, 1, 3)) * [1, 0, 1]
    yaw = rng.uniform(-4, 4, size=(7, 1))
    np.testing.assert_allclose(to_world_points(to_canonical_points(p, o, yaw), o, yaw), p, atol=1e-12)
    fwd = np.stack([np.sin(yaw[:, 0]), np.zeros(7), np.cos(yaw[:, 0])], axis=-1)
    np.testing.assert_allclose(to_canonical_points(fwd + o[:, 0], o[:, 0], yaw[:, 0]), [[0, 0, 1]] * 7, atol=1e-12)


def test_actors_of_different_lengths_are_refused(take) -> None:
    a = _arrays(take)
    a["robot_positions"] = a["robot_positions"][:-1]
    with pytest.raises(SplitError, match="the actors have .* frames; a window would mix frames of different times"):
        take_features(**a, joints=["Hips"])


def test_missing_palm_joint_is_named(take) -> None:
    a = _arrays(take)
    a["robot_joints"] = [n.replace("RightHandMiddle1", "RightHandMid1") for n in a["robot_joints"]]
    with pytest.raises(SplitError, match=r"robot participant's skeleton lacks the joints \['RightHandMiddle1'\]"):
        take_features(**a, joints=["Hips"])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 40), st.integers(1, 12))
def test_window_moments_equal_the_materialised_windows(seed, n_windows, k) -> None:
    rng = np.random.default_rng(seed)
    f = 120
    v = rng.normal(size=(f, k, 3)) * rng.uniform(1e-3, 2, size=(1, k, 3)) + rng.normal(size=(1, k, 3)) * 3
    pts = rng.random(k) < 0.5
    a = rng.integers(0, f - 1, size=n_windows)
    b = np.minimum(a + rng.integers(1, 60, size=n_windows), f)
    o = rng.normal(size=(n_windows, 3)) * [1, 0, 1]
    yaw = rng.uniform(-np.pi, np.pi, n_windows)
    n, mean, m2 = window_moments(v, pts, a, b, o, yaw)
    x = np.concatenate([to_canonical_points(v[a[w]:b[w]], np.where(pts[:, None], o[w], 0), yaw[w])
                        for w in range(n_windows)])
    assert n == len(x)
    np.testing.assert_allclose(mean, x.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(m2 / n, x.var(axis=0), rtol=1e-7, atol=1e-12)
    # pooling two halves (Chan) equals pooling everything
    acc = Moments((k, 3))
    h = n_windows // 2
    acc.add(*window_moments(v, pts, a[:h], b[:h], o[:h], yaw[:h]))
    acc.add(*window_moments(v, pts, a[h:], b[h:], o[h:], yaw[h:]))
    np.testing.assert_allclose(acc.mean, x.mean(axis=0), atol=1e-9)
    # compared as variances: a std of ~0 is the square root of a rounding error (a 1e-15
    # variance gives a 3e-8 std), which is what the 1e-5 std floor is for
    np.testing.assert_allclose(acc.std(0.0) ** 2, x.var(axis=0), rtol=1e-6, atol=1e-12)


def test_a_constant_feature_keeps_a_unit_std() -> None:
    v = np.tile(np.array([[[0.3, 1.7, -0.2]]]), (50, 1, 1))
    acc = Moments((1, 3))
    acc.add(*window_moments(v, [False], [0, 10], [20, 50], np.zeros((2, 3)), [0.0, 0.0]))
    assert np.all(acc.m2 < 1e-25)
    np.testing.assert_array_equal(acc.std(1e-5), 1.0)
