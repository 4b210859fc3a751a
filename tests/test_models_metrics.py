"""Metrics on hand-made inputs with known answers (spec §2.8, §3.5, §4.3, §8.3 test 8)."""

from __future__ import annotations

import math

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.models.metrics import (  # noqa: E402
    Event,
    TimingTrace,
    angle_error,
    event_outcomes,
    false_alarms,
    frame_counts,
    kn,
    meae,
    pool,
    rot_metrics,
    timing_metrics,
    trajectory_metrics,
    yaw_pitch,
)
from hands_data.models.paper import PAPER, paper_column  # noqa: E402

T, TOL, THR = 5, 3, 0.6


def _trace(n: int, highs: list[tuple[int, int]]) -> np.ndarray:
    p = np.full(n, 0.1)
    for a, b in highs:
        p[a:b] = 0.9
    return p


# take A: E1 hit on time (f=21), E2 early (f=42), E3 late (f=80); a spike at 5 lies before E1's window
EVENTS_A = (Event(20, 28, 35), Event(50, 58, 65), Event(75, 83, 90))
PROB_A = _trace(100, [(5, 6), (21, 30), (42, 60), (80, 85)])
# take B: E4 missed
EVENTS_B = (Event(20, 28, 35),)
PROB_B = _trace(50, [])


def test_event_outcomes_hit_early_late_miss() -> None:
    a = event_outcomes(PROB_A, EVENTS_A, threshold=THR, tol=TOL, T=T)
    assert [(o.detection, o.correct, o.hit) for o in a] == [(21, True, True), (42, False, True), (80, False, True)]
    assert [o.onset_error for o in a] == [1, 8, 5]
    (b,) = event_outcomes(PROB_B, EVENTS_B, threshold=THR, tol=TOL, T=T)
    assert (b.detection, b.correct, b.hit, b.onset_error) == (None, False, False, None)
    # the search window starts at the previous event's end: E2's window is [max(35, 40), 58]
    p = PROB_A.copy()
    p[38] = 0.9
    assert event_outcomes(p, EVENTS_A, threshold=THR, tol=TOL, T=T)[1].detection == 42
    p[40] = 0.9
    assert event_outcomes(p, EVENTS_A, threshold=THR, tol=TOL, T=T)[1].detection == 40
    # debounce: a one-frame spike at 40 no longer counts
    assert event_outcomes(p, EVENTS_A, threshold=THR, tol=TOL, T=T, debounce=2)[1].detection == 42


def test_timing_metrics_per_activity_with_kn() -> None:
    labels_a = np.zeros(100, dtype=np.int64)
    for ev in EVENTS_A:
        labels_a[ev.t_on : ev.t_tr + 1] = 1
    labels_b = np.zeros(50, dtype=np.int64)
    labels_b[20:29] = 1
    traces = [TimingTrace("paint", PROB_A, labels_a, EVENTS_A), TimingTrace("hammer", PROB_B, labels_b, EVENTS_B)]
    m = timing_metrics(traces, threshold=THR, tol=TOL, T=T, fps=25)
    paint, hammer = m["per_activity"]["paint"], m["per_activity"]["hammer"]
    assert paint["n_events"] == 3 and paint["event_acc"] == pytest.approx(1 / 3)
    assert paint["event_acc_kn"] == "1/3 (33.3 %)" and paint["event_hit_acc_kn"] == "3/3 (100.0 %)"
    assert hammer["event_acc_kn"] == "0/1 (0.0 %)" and hammer["event_hit_acc"] == 0.0
    assert m["overall_micro"]["event_acc_kn"] == "1/4 (25.0 %)"
    assert m["overall_micro"]["event_hit_acc_kn"] == "3/4 (75.0 %)"
    assert m["overall_macro"]["event_acc"] == pytest.approx(1 / 6)
    assert paint["onset_error_ms_mean"] == pytest.approx((1 + 8 + 5) * 40 / 3)
    assert paint["onset_error_ms_median"] == pytest.approx(200.0)
    assert hammer["onset_error_ms_mean"] is None
    # hammer: all-low predictions: tn = 41, fn = 9, no positive predictions
    assert hammer["frame_acc"] == pytest.approx(41 / 50) and hammer["f1"] == 0.0
    assert hammer["balanced_acc"] == pytest.approx(0.5)


def test_frame_counts_and_false_alarms() -> None:
    assert frame_counts([0.7, 0.2, 0.9, 0.4], [1, 0, 0, 1], THR) == (1, 1, 1, 1)
    events = (Event(20, 28, 30), Event(45, 50, 55))
    # gaps [0, 20) and [30, 45) are long enough (>= 2T), [55, 60) is not
    p = _trace(60, [(5, 7), (43, 44), (57, 58)])
    assert false_alarms(p, events, threshold=THR, tol=TOL, T=T) == (1, 2)  # 43 is within tol of onset 45
    p2 = _trace(60, [(33, 36)])
    assert false_alarms(p2, events, threshold=THR, tol=TOL, T=T) == (1, 2)
    # a probability still high from the event is not a new crossing
    p3 = _trace(60, [(25, 33)])
    assert false_alarms(p3, events, threshold=THR, tol=TOL, T=T) == (0, 2)


def test_kn_strings() -> None:
    assert kn(11, 12) == "11/12 (91.7 %)" and kn(12, 13) == "12/13 (92.3 %)" and kn(134, 159) == "134/159 (84.3 %)"
    assert kn(0, 0) == "0/0 (n/a)"


def test_pooling_micro_macro_and_event_mean() -> None:
    p = pool([1.0, 2.0, 3.0, 10.0], ["a", "a", "a", "b"], event=[1, 1, 2, 3])
    assert p.per_activity == {"a": 2.0, "b": 10.0} and p.n == {"a": 3, "b": 1}
    assert p.overall_micro == 4.0 and p.overall_macro == 6.0
    assert p.event_mean == {"a": 2.25, "b": 10.0}


def test_trajectory_errors_in_cm() -> None:
    pred = np.array([[0.03, 0.04, 0.0], [1.0, 1.0, 1.0]])
    true = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    m = trajectory_metrics(pred, true, ["x", "x"])
    assert m["mae_cm"].per_activity["x"] == pytest.approx(2.5)  # (5 + 0) / 2
    assert m["mae_axis_cm"].per_activity["x"] == pytest.approx((7 / 3) / 2)


def test_rot_angles() -> None:
    x, y, z = np.eye(3)
    assert angle_error([x], [z])[0] == pytest.approx(math.pi / 2)
    assert angle_error([2 * z], [z])[0] == pytest.approx(0.0, abs=1e-7)  # q_hat normalised first
    yaw, pitch = yaw_pitch(np.array([x, z, y * 2]))
    np.testing.assert_allclose(yaw, [math.pi / 2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(pitch, [0, 0, math.pi / 2], atol=1e-12)
    assert meae([x], [z])[0] == pytest.approx(math.pi / 4)
    assert meae([y], [z])[0] == pytest.approx(math.pi / 4)
    a, b = math.radians(179), math.radians(-179)
    assert meae([[math.sin(a), 0, math.cos(a)]],
                [[math.sin(b), 0, math.cos(b)]])[0] == pytest.approx(math.radians(2) / 2)
    pred = np.array([[0.03, 0.04, 0.0, *x]])
    true = np.array([[0.0, 0.0, 0.0, *z]])
    m = rot_metrics(pred, true, ["a"])
    assert m["mae_cm"].per_activity["a"] == pytest.approx(5.0)
    assert m["angle_rad"].per_activity["a"] == pytest.approx(math.pi / 2)


def test_paper_numbers_are_the_published_ones() -> None:
    assert (PAPER.trajectory_mae_non_ar_cm.low, PAPER.trajectory_mae_non_ar_cm.high) == (2.10, 2.71)
    assert (PAPER.trajectory_mae_ar_cm.low, PAPER.trajectory_mae_ar_cm.high) == (10.42, 23.85)
    assert (PAPER.rot_mae_cm.low, PAPER.rot_mae_cm.high) == (4.02, 8.04)
    assert (PAPER.rot_meae_rad.low, PAPER.rot_meae_rad.high) == (0.0002, 0.004)
    assert PAPER.timing_accuracy_overall_pct.value == 84.4
    assert PAPER.per_activity == {}
    assert paper_column("rot_mae_cm") == "4.02-8.04 cm (paper, range over activities)"
    with pytest.raises(KeyError):
        paper_column("per_activity")
