"""Kalman filter + activation region baseline and trivial predictors (spec §7, §8.3 test 11)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.models.baseline import (  # noqa: E402
    activation_triggers,
    baseline_event_path,
    const_velocity,
    copy_last,
    cv_kalman_matrices,
    ee_step,
    hold,
    kalman_cv_filter,
    kf_predict,
    majority_class,
    train_mean_rot,
)

DT = 0.04


def test_process_noise_at_25_hz() -> None:
    m = cv_kalman_matrices(DT, 1.0, 0.005)
    assert (m.Q[0, 0] == pytest.approx(6.4e-7) and m.Q[0, 3] == pytest.approx(3.2e-5)
            and m.Q[3, 3] == pytest.approx(1.6e-3))
    assert m.Q[0, 1] == 0 and m.Q[0, 4] == 0  # axes independent
    c = cv_kalman_matrices(DT, 1.0, 0.005, "continuous_white_noise")
    assert (c.Q[0, 0] == pytest.approx(DT**3 / 3) and c.Q[0, 3] == pytest.approx(DT**2 / 2)
            and c.Q[3, 3] == pytest.approx(DT))
    np.testing.assert_array_equal(m.F[:3, 3:], DT * np.eye(3))
    np.testing.assert_allclose(np.diag(m.P0), [0.005**2] * 3 + [1.0] * 3)
    np.testing.assert_allclose(m.R, 0.005**2 * np.eye(3))


def test_kf_prediction_error_vanishes_on_a_constant_velocity_line() -> None:
    v = np.array([0.8, -0.3, 0.5])  # m/s
    t = np.arange(40)
    z = np.array([0.2, 1.0, -0.4]) + t[:, None] * DT * v
    m = cv_kalman_matrices(DT, 2.0, 0.005)
    states = kalman_cv_filter(z, m)
    k = 5
    err = np.linalg.norm(kf_predict(states[:-k], k, DT) - z[k:], axis=1)
    assert err[0] > 0.1  # starts with zero velocity: off by |v| k dt
    assert err[10] < 1e-3 and err[-1] < 1e-6
    np.testing.assert_allclose(states[-1, 3:], v, atol=1e-6)


def test_ee_stops_exactly_at_the_stop_distance_from_a_static_hand() -> None:
    hand = np.array([0.3, 1.2, 0.5])
    r = np.array([1.0, 0.6, -0.2])
    steps = []
    for _ in range(200):
        new = ee_step(r, hand, 0.12, 0.6, DT)
        steps.append(np.linalg.norm(new - r))
        r = new
    assert np.linalg.norm(r - hand) == pytest.approx(0.12, abs=1e-12)
    assert max(steps) <= 0.6 * DT + 1e-15  # speed limit
    # within the stop distance it does not move
    close = hand + np.array([0.05, 0, 0])
    np.testing.assert_array_equal(ee_step(close, hand, 0.12, 0.6, DT), close)


def test_baseline_event_path_approaches_then_returns_to_rest() -> None:
    palm = np.tile([0.3, 1.2, 0.5], (70, 1))
    rest = np.array([0.6, 0.9, 0.0])
    m = cv_kalman_matrices(DT, 2.0, 0.005)
    path = baseline_event_path(rest, palm, 10, 40, 70, rest, dt=DT, k_pred=5, stop=0.12, v_max=0.6, kalman=m,
                               history=25)
    assert path.shape == (60, 3)  # 0.54 m back at 0.024 m per frame needs 23 of the 30 frames
    np.testing.assert_allclose(np.linalg.norm(path[29] - palm[0]), 0.12, atol=1e-9)  # stopped before t_tr
    np.testing.assert_allclose(path[-1], rest, atol=1e-9)  # back at rest by t_end
    with pytest.raises(ValueError, match="need 1 <= t_on <= t_tr <= t_end <= 70"):
        baseline_event_path(rest, palm, 10, 5, 60, rest, dt=DT, k_pred=5, stop=0.12, v_max=0.6, kalman=m, history=25)


def test_activation_region_fires_after_k_frames_with_refractory() -> None:
    centre = np.zeros(3)
    inside, outside = [0.05, 0, 0], [0.5, 0, 0]
    # frames: 0-1 in (too short), 2 out, 3-7 in (fires at 5), 8 out, 9-11 in (fires at 11)
    pattern = [1, 1, 0, 1, 1, 1, 1, 1, 0, 1, 1, 1, 0, 0]
    palm = np.array([inside if p else outside for p in pattern])
    assert activation_triggers(palm, centre, 0.2, 3) == [5, 11]
    # an event (3, 13) keeps it refractory until frame 13
    assert activation_triggers(palm, centre, 0.2, 3, event_ends=[(3, 13)]) == [5]
    assert activation_triggers(palm, centre, 0.2, 1) == [0, 3, 9]


def test_trivial_predictors() -> None:
    r = np.array([[0.0, 0, 0], [1, 0, 0], [3, 0, 0], [6, 0, 0]])
    np.testing.assert_array_equal(copy_last(r, [2, 3]), [[1, 0, 0], [3, 0, 0]])
    np.testing.assert_array_equal(const_velocity(r, [2, 3]), [[2, 0, 0], [5, 0, 0]])
    np.testing.assert_array_equal(hold(r, 2, 3), [[1, 0, 0]] * 3)
    assert majority_class([0, 0, 1]) == 0 and majority_class([1, 1, 0]) == 1 and majority_class([0, 1]) == 0
    y = np.array([[0, 0, 0, 1, 0, 0], [2, 2, 2, 0, 1, 0]], dtype=float)
    np.testing.assert_allclose(train_mean_rot(y), [1, 1, 1, np.sqrt(0.5), np.sqrt(0.5), 0])
