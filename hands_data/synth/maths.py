"""Small numeric helpers of the motion generator: rotations in degrees, unit vectors, and
minimum-jerk keyframe curves and windows (all vectorised over frames)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hands_data.kinematics.rotations import axis_angle_rotmat

__all__ = ["rot_deg", "unit", "dot", "minjerk", "keyed", "window"]


def rot_deg(axis: str, deg: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """``(..., 3, 3)`` rotation matrices about ``axis`` (``"X"``, ``"Y"``, ``"Z"``) by ``deg`` degrees."""
    return axis_angle_rotmat(axis, np.deg2rad(np.asarray(deg, dtype=np.float64)))


def unit(v: NDArray[np.float64], eps: float = 1e-12) -> NDArray[np.float64]:
    """``v`` (``(..., 3)``) divided by its norm (at least ``eps``)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, eps)


def dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Dot products over the last axis."""
    return np.einsum("...i,...i->...", a, b)


def minjerk(tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """The minimum-jerk profile ``0 -> 1`` for ``tau`` in ``[0, 1]`` (zero velocity and
    acceleration at both ends)."""
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def keyed(t: NDArray[np.float64], key_t: Sequence[float], key_v: ArrayLike) -> NDArray[np.float64]:
    """Values at times ``t`` (F,) from keys ``(K,)`` / ``(K, D)``: minimum-jerk between
    consecutive keys (zero velocity at every key), held before the first and after the last."""
    kt = np.asarray(key_t, dtype=np.float64)
    kv = np.asarray(key_v, dtype=np.float64)
    scalar = kv.ndim == 1
    if scalar:
        kv = kv[:, None]
    if np.any(np.diff(kt) < 0):
        raise ValueError("keys must be in time order")
    if kt.shape[0] == 1:
        out = np.broadcast_to(kv[0], (t.shape[0], kv.shape[1])).copy()
    else:
        i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, kt.shape[0] - 2)
        t0, t1 = kt[i], kt[i + 1]
        span = t1 - t0
        tau = np.where(span > 0, (t - t0) / np.where(span > 0, span, 1.0), 1.0)
        s = minjerk(np.clip(tau, 0.0, 1.0))[:, None]
        out = kv[i] + (kv[i + 1] - kv[i]) * s
    return out[:, 0] if scalar else out


def window(t: NDArray[np.float64], t0: float, t1: float, ramp: float) -> NDArray[np.float64]:
    """0 outside [t0, t1], 1 inside, with minimum-jerk ramps of ``ramp`` seconds inside the edges."""
    r = max(min(ramp, 0.5 * (t1 - t0)), 1e-6)
    up = minjerk(np.clip((t - t0) / r, 0.0, 1.0))
    down = minjerk(np.clip((t1 - t) / r, 0.0, 1.0))
    return up * down
