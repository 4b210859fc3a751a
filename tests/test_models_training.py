"""Training: scheduled sampling, autoregressive rollouts, overfitting, stage-2 freezing,
determinism and resume (spec §2.6, §8.3 tests 5, 9, 10)."""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.errors import CheckpointError, ModelConfigError, OutputExistsError  # noqa: E402
from hands_data.models.inference import predict_rot, predict_timing, predict_trajectory  # noqa: E402
from hands_data.models.layout import FeatureLayout  # noqa: E402
from hands_data.models.sources import ArrayWindowSource, TakeTrajectorySource  # noqa: E402
from hands_data.models.training import (  # noqa: E402
    EpochLog,
    RunSpec,
    build_rot,
    build_timing,
    build_trajectory,
    epoch_batches,
    rollout_train,
    svae_step,
    timing_step,
    train_rot,
    train_timing,
    train_trajectory,
)

from .models_toy import layout, toy_config, toy_source  # noqa: E402

torch.set_num_threads(1)

SMOKE = toy_config()  # the old smoke sizes: a few epochs of every phase on toy takes


def _small_source() -> TakeTrajectorySource:
    return toy_source(2, n=40, rollout=SMOKE.svae.l)


def _ground_truth_robot(src: TakeTrajectorySource, idx: torch.Tensor, t_from: int, t_to: int) -> torch.Tensor:
    rows = src.starts[idx.numpy()]
    g = src._offset[rows[:, 0]] + rows[:, 1]
    return torch.from_numpy(src._r[g[:, None] + np.arange(t_from, t_to)].astype(np.float32))


@pytest.mark.parametrize("p", [0.0, 1.0])
def test_scheduled_sampling_history(p: float) -> None:
    src = _small_source()
    svae, _ = build_trajectory(src.layout, SMOKE, 0)
    opt = torch.optim.Adam(svae.parameters(), lr=1e-4)
    gen = torch.Generator().manual_seed(0)
    idx = torch.tensor([0, 3, 31, 40])
    outs: list[torch.Tensor] = []
    seen: list[tuple[int, torch.Tensor]] = []

    def step(b):
        out, losses = svae_step(svae, opt, b, 0.1, gen)
        outs.append(out)
        return out, losses

    l = 4  # noqa: E741
    orig_batch = src.batch

    def recording_batch(i, k, hist):
        seen.append((k, hist.clone()))
        return orig_batch(i, k, hist)

    src.batch = recording_batch  # type: ignore[method-assign]
    _, hist = rollout_train(src, idx, l, p, gen, step)
    T = src.layout.T
    if p == 0.0:
        torch.testing.assert_close(hist, _ground_truth_robot(src, idx, l - T, l), atol=1e-5, rtol=0)
    else:
        preds = torch.stack([src.to_world(idx, k, outs[k]) for k in range(l)], dim=1)
        torch.testing.assert_close(hist[:, T - l :], preds)
        torch.testing.assert_close(hist[:, : T - l], _ground_truth_robot(src, idx, l - T, 0))
        # the history the step k saw holds the k earlier predictions, detached
        k, h = seen[3]
        torch.testing.assert_close(h[:, T - 3 :], preds[:, :3])
        assert not h.requires_grad


def test_one_bernoulli_per_step_per_batch_unless_per_sample() -> None:
    src = _small_source()
    svae, _ = build_trajectory(src.layout, SMOKE, 0)
    idx = torch.arange(16)

    def appended_kinds(per_sample: bool) -> list[set[bool]]:
        gen = torch.Generator().manual_seed(5)
        outs = []

        def step(b):
            out = svae_step(svae, None, b, 0.1, gen)[0] + 0.5  # far from the truth
            outs.append(out)
            return out, None

        _, hist = rollout_train(src, idx, 5, 0.5, gen, step, per_sample=per_sample)
        kinds = []
        for k in range(5):
            pred = src.to_world(idx, k, outs[k])
            col = hist[:, src.layout.T - 5 + k]
            kinds.append({bool(torch.allclose(col[i], pred[i])) for i in range(16)})
        return kinds

    assert all(len(s) == 1 for s in appended_kinds(False))  # whole batch one way
    assert any(len(s) == 2 for s in appended_kinds(True))


def test_autoregressive_rollout_uses_predictions_only_after_the_seed() -> None:
    src = toy_source(2, n=40, rollout=7)
    svae, lc = build_trajectory(src.layout, SMOKE, 0)
    seen: list[torch.Tensor | None] = []
    orig = src.batch

    def hook(i, k, hist):
        seen.append(None if hist is None else hist.clone())
        return orig(i, k, hist)

    src.batch = hook  # type: ignore[method-assign]
    idx = torch.tensor([2, 30])
    steps = 7
    preds = predict_trajectory(svae, lc, src, idx, steps, autoregressive=True)
    assert preds.shape == (2, steps, 3)
    T = src.layout.T
    seed = _ground_truth_robot(src, idx, -T, 0)
    for k, h in enumerate(seen):
        assert h is not None
        n_pred = min(k, T)
        torch.testing.assert_close(h[:, : T - n_pred], seed[:, n_pred:])  # ground truth seed frames
        torch.testing.assert_close(h[:, T - n_pred :], preds[:, k - n_pred : k])  # then own predictions
    seen.clear()
    non_ar = predict_trajectory(svae, lc, src, idx, 3, autoregressive=False)
    assert seen == [None, None, None] and non_ar.shape == (2, 3, 3)


def test_svae_overfits_one_batch() -> None:
    """Spec §8.3 test 10: recon loss cut by more than half in 50 steps on one batch (lr 1e-3)."""
    src = toy_source(2, n=40, rollout=1)
    svae, _ = build_trajectory(src.layout, SMOKE, 0)
    opt = torch.optim.Adam(svae.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    b = src.batch(torch.arange(16), 0, None)
    recs = [svae_step(svae, opt, b, 0.1, gen)[1].rec for _ in range(50)]
    assert recs[-1] < 0.5 * recs[0], recs[::10]


def test_timing_classifier_reaches_full_train_accuracy_on_separable_data() -> None:
    lay = layout(5)
    rng = np.random.default_rng(0)
    human = rng.normal(size=(128, 5, 4, 9)).astype(np.float32)
    label = (human[:, -1, 3, 0] > 0).astype(np.float32)  # the hand's last x decides
    human[:, -1, 3, 0] += np.where(label > 0, 1.0, -1.0)  # margin
    src = ArrayWindowSource(lay, {"human": human, "label": label})
    model = build_timing(lay, SMOKE, 0)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    for _ in range(20):
        for idx in epoch_batches(len(src), 16, gen):
            timing_step(model, opt, src.batch(idx))
    prob = predict_timing(model, src).numpy()
    assert ((prob >= 0.6) == (label > 0)).all()


def _state(m: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in m.state_dict().items()}


def test_stage_two_trains_the_lc_only() -> None:
    src = _small_source()
    svae, lc = build_trajectory(src.layout, SMOKE, 0)
    snap: dict[str, dict[str, torch.Tensor]] = {}

    def on_epoch(rec: EpochLog) -> None:
        if rec.stage == 1 and rec.epoch == SMOKE.svae.stage1.epochs:
            snap["svae"], snap["lc"] = _state(svae), _state(lc)

    log = train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout), on_epoch)
    assert [(r.stage, r.epoch) for r in log] == [(1, e) for e in range(1, 7)] + [(2, e) for e in range(1, 5)]
    after = _state(svae)
    assert all(torch.equal(after[k], snap["svae"][k]) for k in after)
    assert all(p.grad is None and not p.requires_grad for p in svae.parameters())
    assert any(not torch.equal(v, snap["lc"][k]) for k, v in _state(lc).items())
    # the KL-only phase has no reconstruction, the later phase has
    assert log[6].rec is None and log[7].rec is None and log[8].rec is not None
    assert [r.beta for r in log[:6]] == [0.0] + [0.1] * 5
    assert [r.p for r in log[:4]] == [0.0, 0.5, 1.0, 1.0]


def _final(seed: int, tmp: Path | None = None, **kw) -> tuple[dict, dict, list[EpochLog]]:
    src = _small_source()
    svae, lc = build_trajectory(src.layout, SMOKE, seed)
    ck = None if tmp is None else tmp / "traj.safetensors"
    log = train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, seed=seed, checkpoint=ck, **kw))
    return _state(svae), _state(lc), log


def test_training_is_deterministic_for_a_seed() -> None:
    a, b = _final(3), _final(3)
    assert all(torch.equal(a[0][k], b[0][k]) for k in a[0]) and all(torch.equal(a[1][k], b[1][k]) for k in a[1])
    c = _final(4)
    assert not all(torch.equal(a[1][k], c[1][k]) for k in a[1])


class Kill(Exception):
    pass


def _killer(at: tuple[int, int]):
    def on_epoch(rec: EpochLog) -> None:
        if (rec.stage, rec.epoch) == at:
            raise Kill

    return on_epoch


def _strip(log: list[EpochLog]) -> list[tuple]:
    return [(r.model, r.stage, r.epoch, r.lr, r.loss, r.rec, r.kl, r.steps) for r in log]


def test_resume_gives_the_same_weights_as_an_uninterrupted_run(tmp_path: Path) -> None:
    want_svae, want_lc, want_log = _final(7)
    src = _small_source()
    ck = tmp_path / "traj.safetensors"
    for kill_at in [(1, 3), (2, 3)]:
        svae, lc = build_trajectory(src.layout, SMOKE, 7)
        resume = ck.exists()
        with pytest.raises(Kill):
            train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, seed=7, checkpoint=ck, resume=resume),
                             _killer(kill_at))
    svae, lc = build_trajectory(src.layout, SMOKE, 99)  # fresh weights: all state comes from the file
    log = train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, seed=7, checkpoint=ck, resume=True))
    got_svae, got_lc = _state(svae), _state(lc)
    assert all(torch.equal(got_svae[k], want_svae[k]) for k in want_svae)
    assert all(torch.equal(got_lc[k], want_lc[k]) for k in want_lc)
    assert _strip(log) == _strip(want_log)
    # resuming a finished run trains nothing more
    again = train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, seed=7, checkpoint=ck, resume=True))
    assert _strip(again) == _strip(want_log)
    assert all(torch.equal(_state(lc)[k], want_lc[k]) for k in want_lc)


def _rot_source(lay: FeatureLayout) -> ArrayWindowSource:
    rng = np.random.default_rng(1)
    human = rng.normal(size=(48, lay.T, lay.J, 9)).astype(np.float32)
    robot = rng.normal(size=(48, lay.T, 3)).astype(np.float32)
    q = rng.normal(size=(48, 3))
    target = np.c_[human[:, -1, 3, :3], q / np.linalg.norm(q, axis=1, keepdims=True)].astype(np.float32)
    return ArrayWindowSource(lay, {"human": human, "robot": robot, "target": target})


@pytest.mark.parametrize("kind", ["rot", "timing"])
def test_window_models_resume_and_learn(tmp_path: Path, kind: str) -> None:
    lay = layout(5)
    cfg = SMOKE.model_copy(update={kind: getattr(SMOKE, kind).model_copy(update={"epochs": 6})})
    if kind == "rot":
        src, build, train = _rot_source(lay), build_rot, train_rot
    else:
        rng = np.random.default_rng(2)
        human = rng.normal(size=(48, 5, 4, 9)).astype(np.float32)
        src = ArrayWindowSource(lay, {"human": human, "label": (human[:, -1, 0, 0] > 0).astype(np.float32)})
        build, train = build_timing, train_timing
    m1 = build(lay, cfg, 1)
    log1 = train(m1, src, RunSpec(cfg, lay, seed=1))
    assert log1[-1].loss < log1[0].loss
    ck = tmp_path / f"{kind}.safetensors"
    m2 = build(lay, cfg, 1)
    with pytest.raises(Kill):
        train(m2, src, RunSpec(cfg, lay, seed=1, checkpoint=ck), _killer((1, 4)))
    m3 = build(lay, cfg, 5)
    log3 = train(m3, src, RunSpec(cfg, lay, seed=1, checkpoint=ck, resume=True))
    assert all(torch.equal(v, m1.state_dict()[k]) for k, v in m3.state_dict().items())
    assert _strip(log3) == _strip(log1)
    if kind == "rot":
        assert predict_rot(m3, src).shape == (48, 6)


def test_refusals_before_training(tmp_path: Path) -> None:
    src = _small_source()
    svae, lc = build_trajectory(src.layout, SMOKE, 0)
    big = SMOKE.model_copy(update={"common": SMOKE.common.model_copy(update={"batch": 1000})})
    with pytest.raises(ModelConfigError, match=r"key common\.batch: batch 1000 is larger than the "
                                               r"\d+ training samples"):
        train_trajectory(svae, lc, src, RunSpec(big, src.layout))
    ck = tmp_path / "x.safetensors"
    with pytest.raises(CheckpointError, match="no checkpoint to resume from"):
        train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, checkpoint=ck, resume=True))
    ck.write_bytes(b"user data")
    with pytest.raises(OutputExistsError, match="a checkpoint exists"):
        train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, checkpoint=ck))
    assert ck.read_bytes() == b"user data"


def test_one_task_list_everywhere() -> None:
    """The tasks are spelled once (``hands_data.domain.conventions``); every table keyed by
    task covers exactly them, in that order."""
    from typing import get_args

    from hands_data.cli.train_cmd import _TASKS
    from hands_data.domain import conventions
    from hands_data.models import data, training
    from hands_data.split import manifest
    from hands_data.store import run_folder

    assert conventions.TASKS == ("trajectory", "rot", "timing") == get_args(conventions.Task)
    assert manifest.TASKS is run_folder.TASKS is conventions.TASKS
    assert manifest.Task is run_folder.Task is data.Task is conventions.Task
    for table in (training.MODULES, training._SECTIONS, run_folder.CHECKPOINTS):
        assert tuple(table) == conventions.TASKS
    assert _TASKS == (*conventions.TASKS, "all")
