"""Z-score statistics of canonicalised windows, computed without materialising the windows.

Every frame of a window is expressed in the window's own frame (``R_yaw^T (p - o)``), so the
same world frame enters many windows with different transforms. Materialising 180k windows of
50 frames x 261 features to average them would cost 9 GB; instead, per take:

* the world vectors (positions; both rotation columns) are centred on the take's mean and
  their prefix sums of ``d``, ``d_x^2, d_y^2, d_z^2, d_x d_z`` give every window's mean and
  horizontal covariance in O(1);
* a rotation about the up axis turns a window's mean like a vector and its covariance as
  ``R^T C R``, and a translation moves only the mean, so each window's canonical mean and sum
  of squared deviations (M2) follow exactly;
* windows and takes are pooled with Chan's parallel update (no large-number cancellation).

The result equals the statistics of the materialised canonical windows (tested against a
plain per-window computation). Variances are population variances (``ddof = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Moments", "WindowMoments", "window_moments", "sample_moments"]


@dataclass
class Moments:
    """Running count, mean and sum of squared deviations of ``shape``-shaped samples."""

    shape: tuple[int, ...]
    count: int = 0
    mean: NDArray[np.float64] = field(init=False)
    m2: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        self.mean = np.zeros(self.shape)
        self.m2 = np.zeros(self.shape)

    def add(self, count: int, mean: NDArray[np.float64], m2: NDArray[np.float64]) -> None:
        """Pool another group (Chan et al.'s parallel update)."""
        if count == 0:
            return
        n = self.count + count
        delta = mean - self.mean
        self.mean = self.mean + delta * (count / n)
        self.m2 = self.m2 + m2 + delta**2 * (self.count * count / n)
        self.count = n

    def std(self, floor: float) -> NDArray[np.float64]:
        """Population std; entries below ``floor`` (near-constant features) become 1."""
        if self.count == 0:
            return np.ones(self.shape)
        s = np.sqrt(np.maximum(self.m2 / self.count, 0.0))
        return np.where(s < floor, 1.0, s)


class WindowMoments:
    """Prefix sums of one take's world vectors, queried for the moments of any windows.

    ``vectors`` ``(F, K, 3)`` world vectors per frame; ``is_point`` ``(K,)`` True where a
    vector is a point (translated by the origin) rather than a direction (a rotation column).
    """

    def __init__(self, vectors: ArrayLike, is_point: ArrayLike) -> None:
        v = np.asarray(vectors, dtype=np.float64)
        self.is_point = np.asarray(is_point, dtype=bool)
        self.k = v.shape[1]
        self.m = v.mean(axis=0) if len(v) else np.zeros((self.k, 3))
        d = (v - self.m).transpose(0, 2, 1)  # (F, 3, K): each component contiguous over K
        # one prefix-sum table: d_x, d_y, d_z, d_x^2, d_y^2, d_z^2, d_x d_z
        sums = np.empty((len(v) + 1, 7, self.k))
        sums[0] = 0
        body = sums[1:]
        body[:, :3] = d
        np.square(d, out=body[:, 3:6])
        np.multiply(d[:, 0], d[:, 2], out=body[:, 6])
        np.cumsum(body, axis=0, out=body)
        self.sums = sums

    def __call__(self, a: ArrayLike, b: ArrayLike, origin: ArrayLike, yaw: ArrayLike,
                 ) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
        """``(count, mean (K, 3), m2 (K, 3))`` pooled over every frame of every window: window
        ``w`` covers frames ``[a[w], b[w])`` in the frame ``origin[w]`` ``(3,)`` (up coordinate 0),
        ``yaw[w]``, i.e. the samples ``R_yaw^T (v - o)`` (points) or ``R_yaw^T v``."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        if len(a) == 0:
            return 0, np.zeros((self.k, 3)), np.zeros((self.k, 3))
        n = (b - a).astype(np.float64)[:, None]  # (W, 1)
        s = self.sums[b] - self.sums[a]  # (W, 7, K)
        sx, sy, sz = s[:, 0], s[:, 1], s[:, 2]
        # window covariances about the window means
        cxx = s[:, 3] - sx * sx / n
        cyy = s[:, 4] - sy * sy / n
        czz = s[:, 5] - sz * sz / n
        cxz = s[:, 6] - sx * sz / n
        # window means in the world, relative to the window's origin (points only)
        o = np.asarray(origin, dtype=np.float64)
        pt = self.is_point[None, :]
        ux = sx / n + self.m[:, 0] - o[:, :1] * pt
        uy = sy / n + self.m[:, 1]
        uz = sz / n + self.m[:, 2] - o[:, 2:3] * pt
        yaw = np.asarray(yaw, dtype=np.float64)
        c = np.cos(yaw)[:, None]
        sn = np.sin(yaw)[:, None]
        means = (c * ux - sn * uz, uy, sn * ux + c * uz)
        c2, s2, cs = c * c, sn * sn, 2 * c * sn
        m2s = (c2 * cxx - cs * cxz + s2 * czz, cyy, s2 * cxx + cs * cxz + c2 * czz)  # R^T C R
        w = n[:, 0]
        total = float(w.sum())
        mean = np.empty((self.k, 3))
        m2 = np.empty((self.k, 3))
        for i in range(3):
            mean[:, i] = w @ means[i] / total
            dev = means[i] - mean[:, i]
            m2[:, i] = m2s[i].sum(axis=0) + w @ (dev * dev)
        return int(total), mean, m2


def window_moments(
    vectors: ArrayLike, is_point: ArrayLike, a: ArrayLike, b: ArrayLike,
    origin: ArrayLike, yaw: ArrayLike,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """``(count, mean (K, 3), m2 (K, 3))`` of canonicalised frames over windows of one take
    (see :class:`WindowMoments`)."""
    return WindowMoments(vectors, is_point)(a, b, origin, yaw)


def sample_moments(x: ArrayLike) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """``(count, mean, m2)`` of samples ``(N, ...)`` (two passes, float64)."""
    a = np.asarray(x, dtype=np.float64)
    if len(a) == 0:
        return 0, np.zeros(a.shape[1:]), np.zeros(a.shape[1:])
    mean = a.mean(axis=0)
    return len(a), mean, ((a - mean) ** 2).sum(axis=0)
