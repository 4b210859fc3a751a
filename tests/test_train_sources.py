"""The torch batch sources over a split: the spec's shapes, the same values as ``Split.batch``,
memory maps (no copy of the whole set), the map back to the world, and refusals of splits and
configs that cannot train a task."""

from __future__ import annotations

import json

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")

import numpy as np  # noqa: E402

from hands_data.errors import ModelConfigError, SplitError  # noqa: E402
from hands_data.models.config import load_config, preset  # noqa: E402
from hands_data.models.data import (  # noqa: E402
    SplitEventSource,
    SplitTrajectorySource,
    SplitWindowSource,
    check_split_for,
    split_layout,
)
from hands_data.models.sources import TrajectorySource, WindowSource  # noqa: E402
from hands_data.models.training import rollout_train  # noqa: E402
from hands_data.split import canonicalize_human, make_split, open_split  # noqa: E402

from .conftest import SMALL_SESSION  # noqa: E402
from .train_data import ROLLOUT, WINDOW  # noqa: E402

torch.set_num_threads(1)
T = WINDOW


@pytest.fixture(scope="module")
def ds(synthetic, tmp_path_factory):
    """A copy of ``SMALL_SESSION`` converted: the split is made inside it."""
    return synthetic.dataset_copy(tmp_path_factory.mktemp("train-src") / "ds", SMALL_SESSION)


@pytest.fixture(scope="module")
def sp(ds):
    made = make_split(ds, "src", window=T, rollout=ROLLOUT, test_couples=1, materialize=True, seed=2)
    return open_split(made.path)


def _idx(n: int, k: int = 12) -> torch.Tensor:
    return torch.from_numpy(np.linspace(0, n - 1, k).round().astype(np.int64))


def test_split_arrays_are_memory_maps(sp) -> None:
    src = SplitTrajectorySource(sp, "train")
    assert isinstance(src._arr.human, np.memmap) and isinstance(src._arr.robot, np.memmap)
    assert isinstance(sp.task_rows("trajectory", "train"), np.memmap)


def test_trajectory_source_shapes_and_values_equal_split_batch(sp) -> None:
    src = SplitTrajectorySource(sp, "train")
    assert isinstance(src, TrajectorySource)
    lay = split_layout(sp)
    J = lay.J
    assert len(src) == sp.manifest.train.windows["trajectory"] and J == 29 and lay.T == T
    idx = _idx(len(src))
    B = len(idx)
    for k in range(ROLLOUT):
        b = src.batch(idx, k, None)
        want = sp.batch("trajectory", "train", idx.numpy(), rollout=k)
        shapes = {"past_human": (B, T, J, 9), "past_robot": (B, T, 3), "future_human": (B, T, J, 9),
                  "future_robot": (B, T, 3), "target": (B, 3), "state": (B,)}
        assert {key: tuple(v.shape) for key, v in b.items()} == shapes
        assert b["state"].dtype == torch.int64 and b["past_human"].dtype == torch.float32
        for key in shapes:
            np.testing.assert_array_equal(b[key].numpy(), want[key])


def test_robot_history_and_map_back_to_world(sp) -> None:
    """The world history of step k, put through the source, is the ground-truth past robot; a
    z-scored canonical target maps back to the world EE position."""
    src = SplitTrajectorySource(sp, "train")
    idx = _idx(len(src))
    world0 = sp.batch("trajectory", "train", idx.numpy(), canonical=False, normalize=False)
    np.testing.assert_array_equal(src.seed_history(idx).numpy(), world0["past_robot"])
    rows = np.asarray(sp.task_rows("trajectory", "train"))[idx.numpy()]
    robot = np.asarray(sp.arrays("train").robot, dtype=np.float64)
    for k in range(ROLLOUT):
        hist = torch.from_numpy(robot[(rows + k)[:, None] + np.arange(1 - T, 1)].astype(np.float32))
        b = src.batch(idx, k, hist)
        np.testing.assert_allclose(b["past_robot"].numpy(), src.batch(idx, k, None)["past_robot"].numpy(), atol=2e-5)
        np.testing.assert_allclose(src.to_world(idx, k, b["target"]).numpy(), robot[rows + k + 1], atol=1e-5)


def test_rollout_feeds_back_predictions_in_the_world(sp) -> None:
    """With p = 1 the history after l steps is the steps' predictions mapped to the world."""
    src = SplitTrajectorySource(sp, "train")
    idx = _idx(len(src), 8)
    outs = []

    def step(b):
        out = b["target"] + 0.5  # a fixed, known "prediction"
        outs.append(out)
        from hands_data.models.training import StepLosses

        return out, StepLosses(0.0)

    _, hist = rollout_train(src, idx, ROLLOUT, 1.0, torch.Generator().manual_seed(0), step)
    want = torch.stack([src.to_world(idx, k, outs[k]) for k in range(ROLLOUT)], dim=1)
    torch.testing.assert_close(hist[:, -ROLLOUT:], want)


def test_event_source_equals_batch_at_and_pads_past_the_take(sp) -> None:
    ev = sp.events("test")
    rows = ev["row_on"].to_numpy() - 1
    src = SplitEventSource(sp, "test", rows)
    assert isinstance(src, TrajectorySource) and len(src) == len(ev)
    idx = torch.arange(len(src))
    b = src.batch(idx, 2, None)
    want = sp.batch_at("trajectory", "test", rows + 2)
    for key in ("past_human", "past_robot", "future_human", "future_robot", "target", "state"):
        np.testing.assert_array_equal(b[key].numpy(), want[key])
    # a start whose future runs past its take's end: the last frame repeats, the past is exact
    take = sp.manifest.test.takes[0]
    last = take.row_start + take.n_frames - 1
    r = np.array([last - 3])  # t = last - 2: future frames last-2 .. last+T-3
    pad = SplitEventSource(sp, "test", r).batch(torch.tensor([0]), 0, None)
    arr = sp.arrays("test")
    c = np.asarray(arr.canon[r[0]], dtype=np.float64)
    past = canonicalize_human(np.asarray(arr.human[r[0] - T + 1 : r[0] + 1]), c[:3], c[3])
    np.testing.assert_allclose(pad["past_human"].numpy()[0], sp.normalize("trajectory.human", past), atol=1e-6)
    fut = pad["future_human"].numpy()[0]
    for tau in range(3, T):
        np.testing.assert_array_equal(fut[tau], fut[2])  # frame `last`, repeated
    assert not np.allclose(fut[1], fut[2])
    with pytest.raises(SplitError, match="history"):
        SplitEventSource(sp, "test", [take.row_start + 1])
    with pytest.raises(ValueError, match="past the end"):
        pad = SplitEventSource(sp, "test", r)
        pad.batch(torch.tensor([0]), 3, None)


@pytest.mark.parametrize("task", ["rot", "timing"])
def test_window_sources_equal_split_batch(sp, task) -> None:
    src = SplitWindowSource(sp, "train", task)
    assert isinstance(src, WindowSource) and len(src) == sp.manifest.train.windows[task]
    idx = _idx(len(src))
    b = src.batch(idx)
    want = sp.batch(task, "train", idx.numpy())
    np.testing.assert_array_equal(b["human"].numpy(), want["human"])
    assert tuple(b["human"].shape) == (len(idx), T, 29, 9)
    if task == "rot":
        np.testing.assert_array_equal(b["robot"].numpy(), want["robot"])
        np.testing.assert_array_equal(b["target"].numpy(), np.concatenate([want["p"], want["q"]], axis=1))
        assert tuple(b["target"].shape) == (len(idx), 6)
        np.testing.assert_allclose(np.linalg.norm(b["target"][:, 3:].numpy(), axis=1), 1.0, atol=1e-5)
    else:
        np.testing.assert_array_equal(b["label"].numpy(), want["label"])
        assert set(np.unique(b["label"].numpy())) <= {0.0, 1.0}


def test_split_and_config_that_cannot_train_are_refused(ds, sp, tmp_path) -> None:
    smoke = preset("smoke")
    for task in ("trajectory", "rot", "timing"):
        check_split_for(sp, task, smoke)
        check_split_for(sp, task, smoke, side="test")
    only = open_split(make_split(ds, "timing-only", root=tmp_path, window=T, rollout=ROLLOUT, test_couples=1,
                                 tasks="timing").path)
    with pytest.raises(SplitError, match="no trajectory windows") as e:
        check_split_for(only, "trajectory", smoke)
    assert e.value.path == only.path
    check_split_for(sp, "timing", preset("paper"))  # T and l follow the split: the paper preset sets neither
    set_t = tmp_path / "t25.json"
    set_t.write_text(json.dumps({"preset": "paper", "common": {"T": 25}}))
    with pytest.raises(ModelConfigError, match="T = 25") as e2:
        check_split_for(sp, "timing", load_config(set_t), config_path=set_t)
    assert e2.value.key == "common.T" and e2.value.path == set_t

    def cfg(over: dict):
        p = tmp_path / "c.json"
        p.write_text(json.dumps({"preset": "smoke", **over}))
        return load_config(p)

    with pytest.raises(ModelConfigError) as e3:
        check_split_for(sp, "trajectory", cfg({"svae": {"l": ROLLOUT + 1}}))
    assert e3.value.key == "svae.l"
    with pytest.raises(ModelConfigError) as e4:
        check_split_for(sp, "timing", cfg({"common": {"joints": "all"}}))
    assert e4.value.key == "common.joints"
    with pytest.raises(SplitError, match="fewer than one batch"):
        check_split_for(sp, "rot", cfg({"common": {"batch": 100_000}}))
