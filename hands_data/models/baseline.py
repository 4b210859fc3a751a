"""The non-learned baseline (spec §7) and the trivial predictors reported beside every model.

Baseline, after the 3HANDS paper's description of Ajoudani et al.: an activation region (a
sphere in the pelvis frame) triggers the handover; a constant-velocity Kalman filter on the
user's palm predicts where the hand will be ``k_pred`` frames ahead; the end effector moves
towards that point at most ``v_max`` and stops ``stop_distance`` short of it; after the
transfer it returns to rest at the same speed limit. Units: metres, seconds, frames.

numpy only; no torch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "KalmanMatrices",
    "activation_triggers",
    "baseline_event_path",
    "const_velocity",
    "copy_last",
    "cv_kalman_matrices",
    "ee_step",
    "hold",
    "kalman_cv_filter",
    "kf_predict",
    "majority_class",
    "train_mean_rot",
]

QModel = Literal["discrete_white_noise", "continuous_white_noise"]


class KalmanMatrices:
    """``F, H, Q, R, P0`` of the 3-D constant-velocity model, state ``[p (3), v (3)]``."""

    def __init__(self, F: NDArray, H: NDArray, Q: NDArray, R: NDArray, P0: NDArray) -> None:
        self.F, self.H, self.Q, self.R, self.P0 = F, H, Q, R, P0


def cv_kalman_matrices(
    dt: float, sigma_a: float, sigma_m: float, q_model: QModel = "discrete_white_noise"
) -> KalmanMatrices:
    """The constant-velocity model at time step ``dt`` (s).

    ``discrete_white_noise`` (filterpy's ``Q_discrete_white_noise``): ``Q = sigma_a^2
    [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]`` per axis; ``continuous_white_noise``: ``Q = sigma_a^2
    [[dt^3/3, dt^2/2], [dt^2/2, dt]]``. ``R = sigma_m^2 I``, ``P0 = diag(sigma_m^2 I, 1.0 I)``.
    """
    eye = np.eye(3)
    F = np.block([[eye, dt * eye], [np.zeros((3, 3)), eye]])
    H = np.hstack([eye, np.zeros((3, 3))])
    if q_model == "discrete_white_noise":
        q = np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    elif q_model == "continuous_white_noise":
        q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    else:
        raise ValueError(f"unknown q_model {q_model!r}")
    Q = sigma_a**2 * np.kron(q, eye)
    R = sigma_m**2 * eye
    P0 = np.diag(np.r_[np.full(3, sigma_m**2), np.ones(3)])
    return KalmanMatrices(F, H, Q, R, P0)


def kalman_cv_filter(z: ArrayLike, m: KalmanMatrices) -> NDArray[np.float64]:
    """Filtered states ``(N, 6)`` (position, velocity) for measurements ``z (N, 3)``.

    Starts at ``x0 = [z0, 0]`` with covariance ``P0``; each later frame is a predict + update.
    """
    z = np.asarray(z, dtype=np.float64)
    if z.ndim != 2 or z.shape[1] != 3:
        raise ValueError(f"measurements must have shape (N, 3), got {z.shape}")
    out = np.empty((len(z), 6))
    if not len(z):
        return out
    x = np.r_[z[0], np.zeros(3)]
    P = m.P0.copy()
    out[0] = x
    eye6 = np.eye(6)
    for i in range(1, len(z)):
        x = m.F @ x
        P = m.F @ P @ m.F.T + m.Q
        S = m.H @ P @ m.H.T + m.R
        K = np.linalg.solve(S, m.H @ P).T  # P H^T S^-1 (S, P symmetric)
        x = x + K @ (z[i] - m.H @ x)
        P = (eye6 - K @ m.H) @ P
        out[i] = x
    return out


def kf_predict(states: ArrayLike, k: int, dt: float) -> NDArray[np.float64]:
    """Positions ``k`` frames ahead, ``p + k dt v``, for states ``(..., 6)``."""
    s = np.asarray(states, dtype=np.float64)
    return s[..., :3] + k * dt * s[..., 3:6]


def activation_triggers(
    palm: ArrayLike, centre: ArrayLike, radius: float, k_enter: int,
    event_ends: Sequence[tuple[int, int]] = (),
) -> list[int]:
    """Frames at which the activation region fires.

    ``palm (N, 3)`` in the pelvis frame; it fires at the ``k_enter``-th consecutive frame inside
    the sphere ``(centre, radius)``. Then it is refractory: until the palm has left the sphere
    and, when the firing frame lies inside an event ``(t_on, t_end)`` of ``event_ends``, until
    that event has ended.

    ``evaluate`` does not use it yet (it triggers the baseline at the ground-truth onset, spec
    §7 (a)), so the sphere is given here and has no config keys.
    """
    p = np.asarray(palm, dtype=np.float64)
    inside = np.linalg.norm(p - np.asarray(centre, dtype=np.float64), axis=-1) <= radius
    fires: list[int] = []
    run = 0
    blocked_until = -1
    need_exit = False
    for t, ins in enumerate(inside):
        if need_exit:
            if ins:
                continue
            need_exit = False
        if t < blocked_until:
            run = 0
            continue
        run = run + 1 if ins else 0
        if run == k_enter:
            fires.append(t)
            run = 0
            need_exit = True
            blocked_until = next((end for on, end in event_ends if on <= t < end), -1)
    return fires


def ee_step(r: ArrayLike, goal: ArrayLike, stop: float, v_max: float, dt: float) -> NDArray[np.float64]:
    """One frame of approach: move towards ``goal`` by at most ``v_max dt``, never closer than
    ``stop``; a goal already within ``stop`` leaves ``r`` where it is."""
    r = np.asarray(r, dtype=np.float64)
    d_vec = np.asarray(goal, dtype=np.float64) - r
    d = float(np.linalg.norm(d_vec))
    if d <= stop:
        return r.copy()
    return r + d_vec / d * min(v_max * dt, d - stop)


def baseline_event_path(
    r_seed: ArrayLike, palm: ArrayLike, t_on: int, t_tr: int, t_end: int, r_rest: ArrayLike, *,
    dt: float, k_pred: int, stop: float, v_max: float, kalman: KalmanMatrices, history: int,
) -> NDArray[np.float64]:
    """The baseline's end-effector path ``(t_end - t_on, 3)`` for one event triggered at ``t_on``.

    ``palm (N, 3)``: the user's active palm over the take; ``r_seed``: the end effector at
    ``t_on - 1``. The filter runs over the palm from ``max(0, t_on - history)``; the goal for
    frame ``t`` is the filter's state at ``t - 1`` predicted ``k_pred`` frames ahead (causal).
    Frames ``t_on .. t_tr - 1`` approach (stopping ``stop`` short), later frames return to
    ``r_rest``.
    """
    palm = np.asarray(palm, dtype=np.float64)
    if not (1 <= t_on <= t_tr <= t_end <= len(palm)):
        raise ValueError(f"need 1 <= t_on <= t_tr <= t_end <= {len(palm)}, got {t_on}, {t_tr}, {t_end}")
    start = max(0, t_on - history)
    states = kalman_cv_filter(palm[start:t_end], kalman)
    r = np.asarray(r_seed, dtype=np.float64)
    rest = np.asarray(r_rest, dtype=np.float64)
    path = np.empty((t_end - t_on, 3))
    for i, t in enumerate(range(t_on, t_end)):
        if t < t_tr:
            goal = kf_predict(states[t - 1 - start], k_pred, dt)
            r = ee_step(r, goal, stop, v_max, dt)
        else:
            r = ee_step(r, rest, 0.0, v_max, dt)
        path[i] = r
    return path


def copy_last(robot: ArrayLike, frames: ArrayLike) -> NDArray[np.float64]:
    """``r_hat_t = r_{t-1}`` for ``frames (M,)`` of a robot track ``(N, 3)``."""
    r = np.asarray(robot, dtype=np.float64)
    return r[np.asarray(frames) - 1]


def const_velocity(robot: ArrayLike, frames: ArrayLike) -> NDArray[np.float64]:
    """``r_hat_t = 2 r_{t-1} - r_{t-2}`` for ``frames (M,)`` (each at least 2)."""
    r = np.asarray(robot, dtype=np.float64)
    f = np.asarray(frames)
    return 2 * r[f - 1] - r[f - 2]


def hold(robot: ArrayLike, t_on: int, steps: int) -> NDArray[np.float64]:
    """The end effector frozen at ``r_{t_on - 1}`` for ``steps`` frames: ``(steps, 3)``."""
    r = np.asarray(robot, dtype=np.float64)
    return np.repeat(r[t_on - 1][None], steps, axis=0)


def majority_class(train_labels: ArrayLike) -> int:
    """The more frequent training label (0 on a tie): a constant timing prediction."""
    y = np.asarray(train_labels)
    return int(np.count_nonzero(y == 1) > np.count_nonzero(y == 0))


def train_mean_rot(train_targets: ArrayLike) -> NDArray[np.float64]:
    """Constant ROT prediction ``(6,)``: mean position and the normalised mean direction."""
    y = np.asarray(train_targets, dtype=np.float64)
    p = y[:, :3].mean(axis=0)
    q = y[:, 3:6].mean(axis=0)
    n = np.linalg.norm(q)
    return np.r_[p, q / n if n > 0 else q]
