"""Batch sources: the reference trajectory source (canonical frame, z-score, feed-back mapping)
and the array window source."""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.kinematics.rotations import axis_angle_rotmat  # noqa: E402
from hands_data.models.config import preset  # noqa: E402
from hands_data.models.inference import predict_trajectory  # noqa: E402
from hands_data.models.sources import (  # noqa: E402
    ArrayWindowSource,
    NormStats,
    TakeTrajectorySource,
    TrajectorySource,
    WindowSource,
)
from hands_data.models.training import build_trajectory  # noqa: E402

from .models_toy import fitted_stats, layout, toy_take, unit_stats  # noqa: E402

torch.set_num_threads(1)


def test_batch_matches_a_naive_per_sample_construction() -> None:
    lay = layout(5)
    takes = [toy_take(0), toy_take(1)]
    stats = fitted_stats(takes, lay)
    src = TakeTrajectorySource(lay, takes, stats, rollout=3)
    assert isinstance(src, TrajectorySource)
    i = 70  # some start in the second take
    take_i, t0 = src.starts[i]
    tk = takes[take_i]
    k = 2
    t = t0 + k
    b = src.batch(torch.tensor([i]), k, None)
    o, yaw = tk.origin[t - 1], tk.yaw[t - 1]
    R = axis_angle_rotmat("Y", yaw)
    for tau in range(5):
        for j in range(lay.J):
            h = tk.human[t - 5 + tau, j]
            local = np.r_[R.T @ (h[:3] - o), R.T @ h[3:6], R.T @ h[6:9]]
            want = (local - stats.human_mean[j]) / stats.human_std[j]
            np.testing.assert_allclose(b["past_human"][0, tau, j].numpy(), want, atol=1e-5)
            hf = tk.human[t + tau, j]
            local_f = np.r_[R.T @ (hf[:3] - o), R.T @ hf[3:6], R.T @ hf[6:9]]
            np.testing.assert_allclose(b["future_human"][0, tau, j].numpy(),
                                       (local_f - stats.human_mean[j]) / stats.human_std[j], atol=1e-5)
        r = (R.T @ (tk.robot[t - 5 + tau] - o) - stats.robot_mean) / stats.robot_std
        np.testing.assert_allclose(b["past_robot"][0, tau].numpy(), r, atol=1e-5)
    target = (R.T @ (tk.robot[t] - o) - stats.robot_mean) / stats.robot_std
    np.testing.assert_allclose(b["target"][0].numpy(), target, atol=1e-5)
    assert torch.equal(b["target"], b["future_robot"][:, 0])
    assert b["state"].dtype == torch.int64 and b["state"][0] == tk.state[t]
    # to_world inverts the canonical z-scored target
    np.testing.assert_allclose(src.to_world(torch.tensor([i]), k, b["target"])[0].numpy(), tk.robot[t], atol=1e-5)


def test_canonical_frame_removes_global_yaw_and_offset() -> None:
    """Spec §8.3 test 6 for the model side: a take rotated about the up axis and moved on the
    ground gives the same batches, and predictions map back into its own world frame."""
    lay = layout(5)
    a = toy_take(3, yaw=0.3, offset=np.array([1.0, 0.0, -0.5]))
    b = toy_take(3, yaw=-2.1, offset=np.array([-1.7, 0.0, 1.2]))
    stats = fitted_stats([a], lay)
    sa = TakeTrajectorySource(lay, [a], stats, rollout=3)
    sb = TakeTrajectorySource(lay, [b], stats, rollout=3)
    idx = torch.arange(len(sa))
    for k in range(3):
        ba, bb = sa.batch(idx, k, None), sb.batch(idx, k, None)
        for key in ba:
            torch.testing.assert_close(ba[key], bb[key], atol=1e-5, rtol=0)
    pred = torch.randn(len(idx), 3)
    wa, wb = sa.to_world(idx, 1, pred).double().numpy(), sb.to_world(idx, 1, pred).double().numpy()
    ga, gb = axis_angle_rotmat("Y", 0.3), axis_angle_rotmat("Y", -2.1)
    np.testing.assert_allclose((wa - [1.0, 0, -0.5]) @ ga, (wb - [-1.7, 0, 1.2]) @ gb, atol=1e-5)
    # and so are a model's autoregressive errors against each take's own ground truth
    svae, lc = build_trajectory(lay, preset("smoke"), 0)
    starts = torch.tensor([0, 7, 20])
    errs = []
    for src, tk in ((sa, a), (sb, b)):
        pred = predict_trajectory(svae, lc, src, starts, 3, autoregressive=True).double().numpy()
        t = src.starts[starts.numpy(), 1][:, None] + np.arange(3)
        errs.append(np.linalg.norm(pred - tk.robot[t], axis=-1))
    np.testing.assert_allclose(errs[0], errs[1], atol=1e-5)


def test_robot_history_is_the_one_given() -> None:
    src = TakeTrajectorySource(layout(5), [toy_take(0)], unit_stats(), rollout=3)
    idx = torch.tensor([0, 5, 9])
    seed = src.seed_history(idx)
    assert seed.shape == (3, 5, 3)
    torch.testing.assert_close(src.batch(idx, 0, seed), src.batch(idx, 0, None))
    moved = seed + 1.0
    got = src.batch(idx, 0, moved)["past_robot"]
    assert not torch.allclose(got, src.batch(idx, 0, None)["past_robot"])
    # the source maps the given world history into the same canonical frame
    torch.testing.assert_close(src.to_world(idx, 0, got[:, -1]), moved[:, -1], atol=1e-5, rtol=0)


def test_starts_and_their_limits() -> None:
    lay = layout(5)
    tk = toy_take(0, n=30)
    src = TakeTrajectorySource(lay, [tk], unit_stats(), rollout=3)
    t0 = src.starts[:, 1]
    assert t0.min() == 5 and t0.max() == 30 - 2 - 5  # T <= t0 and t0 + (l-1) + T <= N
    assert len(src) == 30 - 2 - 5 - 5 + 1
    with pytest.raises(ValueError, match=r"start \(take 0, frame 4\) outside 5..23"):
        TakeTrajectorySource(lay, [tk], unit_stats(), rollout=3, starts=[(0, 4)])
    ev = TakeTrajectorySource(lay, [tk], unit_stats(), starts=[(0, 29)], pad_future=True)
    b = ev.batch(torch.tensor([0]), 0, None)
    torch.testing.assert_close(b["future_robot"][0, 1:], b["future_robot"][0, :1].expand(4, 3))  # last frame repeated
    with pytest.raises(ValueError, match="runs past the end of a take"):
        ev.batch(torch.tensor([0]), 1, None)
    with pytest.raises(ValueError, match=r"take 0: human has shape \(30, 4, 9\), expected \(30, 3, 9\)"):
        TakeTrajectorySource(type(lay)(("a", "b", "c"), 5), [tk], unit_stats(3))


def test_norm_stats_guard_constant_features() -> None:
    s = NormStats(np.zeros((2, 9)), np.r_[np.zeros(9), np.full(9, 2.0)].reshape(2, 9),
                  np.zeros(3), np.array([0.0, 1e-9, 3.0]))
    assert (s.human_std[0] == 1).all() and (s.human_std[1] == 2).all()
    np.testing.assert_array_equal(s.robot_std, [1.0, 1.0, 3.0])


def test_array_window_source_reads_rows_of_memory_maps(tmp_path: Path) -> None:
    lay = layout(5)
    rng = np.random.default_rng(0)
    human = np.lib.format.open_memmap(tmp_path / "h.npy", mode="w+", dtype=np.float32, shape=(40, 5, 4, 9))
    human[:] = rng.normal(size=human.shape)
    human.flush()
    mm = np.load(tmp_path / "h.npy", mmap_mode="r")
    labels = (np.arange(40) % 3 == 0).astype(np.float32)
    src = ArrayWindowSource(lay, {"human": mm, "label": labels})
    assert isinstance(src, WindowSource) and len(src) == 40
    b = src.batch(torch.tensor([7, 2, 39]))
    np.testing.assert_array_equal(b["human"].numpy(), np.asarray(mm)[[7, 2, 39]])
    np.testing.assert_array_equal(b["label"].numpy(), labels[[7, 2, 39]])
    assert b["human"].dtype == torch.float32
    with pytest.raises(ValueError, match=r"array 'robot' has rows of shape \(5, 4\), expected \(5, 3\)"):
        ArrayWindowSource(lay, {"human": mm, "robot": np.zeros((40, 5, 4))})
    with pytest.raises(ValueError, match="array 'label' has 39 rows, the others 40"):
        ArrayWindowSource(lay, {"human": mm, "label": labels[:39]})
