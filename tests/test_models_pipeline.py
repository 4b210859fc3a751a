"""The smoke pipeline on toy takes: train, evaluate per activity (non-AR, AR per event, trivial
and Kalman baselines), timing events, joint importance; every piece fits the next."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.models import baseline  # noqa: E402
from hands_data.models.config import preset, with_split_keys  # noqa: E402
from hands_data.models.importance import joint_importance, svae_output, timing_output  # noqa: E402
from hands_data.models.inference import predict_events, predict_timing  # noqa: E402
from hands_data.models.metrics import Event, TimingTrace, timing_metrics, trajectory_metrics  # noqa: E402
from hands_data.models.sources import ArrayWindowSource, TakeTrajectorySource  # noqa: E402
from hands_data.models.training import (  # noqa: E402
    RunSpec,
    build_timing,
    build_trajectory,
    train_timing,
    train_trajectory,
)

from .models_toy import JOINTS, fitted_stats, layout, toy_take  # noqa: E402

torch.set_num_threads(1)
#: The smoke preset at the toy takes' window and rollout, as a split of them would resolve it.
SMOKE = with_split_keys(preset("smoke"), window=5, rollout=3)
N = 60
EVENTS = [Event(10, 18, 25), Event(36, 44, 51)]  # toy_take's two events at n = 60


def test_smoke_pipeline_end_to_end() -> None:
    lay = layout(SMOKE.common.T)
    T = lay.T
    train = [toy_take(i, N) for i in range(3)]
    test = [toy_take(10 + i, N) for i in range(2)]
    activity = ["paint", "hammer"]
    stats = fitted_stats(train, lay)

    svae, lc = build_trajectory(lay, SMOKE, 0)
    log = train_trajectory(svae, lc, TakeTrajectorySource(lay, train, stats, rollout=SMOKE.svae.l), RunSpec(SMOKE, lay))
    assert len(log) == SMOKE.svae.stage1.epochs + SMOKE.svae.stage2.epochs

    starts = [(k, ev.t_on) for k in range(2) for ev in EVENTS]
    lengths = [ev.t_end - ev.t_on for _ in range(2) for ev in EVENTS]
    ev_src = TakeTrajectorySource(lay, test, stats, starts=starts, pad_future=True)
    ar = predict_events(svae, lc, ev_src, lengths, autoregressive=True)
    non_ar = predict_events(svae, lc, ev_src, lengths, autoregressive=False)
    truth = [test[k].robot[s : s + n] for (k, s), n in zip(starts, lengths, strict=True)]
    acts = np.concatenate([[activity[k]] * n for (k, _), n in zip(starts, lengths, strict=True)])
    events = np.concatenate([[i] * n for i, n in enumerate(lengths)])
    flat = lambda xs: np.concatenate([np.asarray(x, dtype=np.float64) for x in xs])  # noqa: E731
    m_ar = trajectory_metrics(flat(ar), flat(truth), acts, events)
    m_non = trajectory_metrics(flat(non_ar), flat(truth), acts, events)
    copy = [baseline.copy_last(test[k].robot, np.arange(s, s + n)) for (k, s), n in zip(starts, lengths, strict=True)]
    held = [baseline.hold(test[k].robot, s, n) for (k, s), n in zip(starts, lengths, strict=True)]
    m_copy = trajectory_metrics(flat(copy), flat(truth), acts, events)
    m_hold = trajectory_metrics(flat(held), flat(truth), acts, events)
    for m in (m_ar, m_non, m_copy, m_hold):
        assert set(m["mae_cm"].per_activity) == {"paint", "hammer"}
        assert np.isfinite(m["mae_cm"].overall_micro) and m["mae_cm"].overall_micro >= 0
    assert m_copy["mae_cm"].overall_micro < m_hold["mae_cm"].overall_micro  # hold drifts, copy-last does not

    kf = baseline.cv_kalman_matrices(1 / SMOKE.common.fps, 2.0, 0.005)
    paths = [
        baseline.baseline_event_path(
            test[k].robot[s - 1], test[k].human[:, 3, :3], ev.t_on, ev.t_tr, ev.t_end, test[k].robot[0],
            dt=1 / SMOKE.common.fps, k_pred=5, stop=0.12, v_max=0.6, kalman=kf, history=T,
        )
        for (k, s), ev in zip(starts, EVENTS * 2, strict=True)
    ]
    assert np.isfinite(trajectory_metrics(flat(paths), flat(truth), acts)["mae_cm"].overall_micro)

    # timing: one window per frame tau >= T - 1 (the window ending at tau is the past of tau + 1)
    def windows(takes: list) -> tuple[np.ndarray, np.ndarray, TakeTrajectorySource]:
        src = TakeTrajectorySource(lay, takes, stats, starts=[(k, t) for k in range(len(takes)) for t in range(T, N)],
                                   pad_future=True)
        b = src.batch(torch.arange(len(src)), 0, None)
        tau = src.starts[:, 1] - 1
        label = np.zeros(len(tau), dtype=np.float32)
        for ev in EVENTS:
            label[(tau >= ev.t_on) & (tau <= ev.t_tr)] = 1
        return b["past_human"].numpy(), label, src

    h_train, y_train, _ = windows(train)
    timing = build_timing(lay, SMOKE, 0)
    train_timing(timing, ArrayWindowSource(lay, {"human": h_train, "label": y_train}), RunSpec(SMOKE, lay))
    h_test, y_test, _ = windows(test)
    prob = predict_timing(timing, ArrayWindowSource(lay, {"human": h_test, "label": y_test})).numpy().reshape(2, -1)
    traces = [
        TimingTrace(activity[k], np.r_[np.zeros(T - 1), prob[k]],
                    np.r_[np.zeros(T - 1), y_test.reshape(2, -1)[k]].astype(np.int64), tuple(EVENTS))
        for k in range(2)
    ]
    tm = timing_metrics(traces, threshold=0.6, tol=SMOKE.timing.tol_frames, T=T, fps=25)
    assert tm["overall_micro"]["n_events"] == 4 and tm["overall_micro"]["event_acc_kn"].endswith("%)")

    imp = joint_importance(
        svae_output(svae, lc), torch.from_numpy(h_test[:16]),
        JOINTS, {"robot": torch.zeros(16, T, 3), "state": torch.zeros(16, dtype=torch.int64)},
    )
    assert sorted(imp["position"]["rank"]) == sorted(JOINTS)
    assert all(s > 0 for s in imp["position"]["score"])
    imp_t = joint_importance(timing_output(timing), torch.from_numpy(h_test[:16]), JOINTS)
    assert len(imp_t["rotation"]["score"]) == len(JOINTS)
