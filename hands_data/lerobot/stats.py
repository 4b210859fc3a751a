"""Per-feature statistics in LeRobot's ``stats.json`` form, computed exactly.

For a feature of shape ``(D,)`` over ``N`` frames: ``min``, ``max``, ``mean``, ``std``
(population, ``ddof = 0``), each ``(D,)``; ``count`` ``[N]``; ``q01 … q99`` ``(D,)``, the exact
quantiles (numpy's linear interpolation) of the pooled frames. All in float64.

LeRobot itself estimates quantiles from per-episode histograms and pools episodes by the
count-weighted mean of their quantiles; the pooled quantiles here are the quantiles of the
pooled frames (``docs/lerobot.md``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from hands_data.lerobot.format import QUANTILE_KEYS, QUANTILES

__all__ = ["feature_stats"]

#: Columns per quantile pass: bounds the float64 copy to block * N * 8 bytes.
_BLOCK = 32


def feature_stats(values: ArrayLike | Sequence[ArrayLike]) -> dict[str, list[float] | list[int]]:
    """Statistics of one feature: ``values`` ``(N,)`` or ``(N, D)`` (or a list of such arrays,
    pooled along the first axis). ``N >= 1``; raises ``ValueError`` for no frames."""
    parts = [np.asarray(v) for v in values] if isinstance(values, list | tuple) else [np.asarray(values)]
    parts = [p.reshape(p.shape[0], int(np.prod(p.shape[1:]))) for p in parts]
    n = sum(len(p) for p in parts)
    if n == 0:
        raise ValueError("statistics need at least one frame")
    parts = [p for p in parts if len(p)]
    d = parts[0].shape[1]
    mean = np.zeros(d)
    for p in parts:
        mean += p.sum(axis=0, dtype=np.float64)
    mean /= n
    m2 = np.zeros(d)
    lo = np.full(d, np.inf)
    hi = np.full(d, -np.inf)
    for p in parts:
        x = p.astype(np.float64) - mean
        m2 += np.einsum("ij,ij->j", x, x)
        lo = np.minimum(lo, p.min(axis=0))
        hi = np.maximum(hi, p.max(axis=0))
    q = np.empty((len(QUANTILES), d))
    for c in range(0, d, _BLOCK):
        q[:, c:c + _BLOCK] = _quantiles(np.concatenate([p[:, c:c + _BLOCK] for p in parts], axis=0))
    out: dict[str, list[float] | list[int]] = {
        "min": lo.tolist(), "max": hi.tolist(), "mean": mean.tolist(),
        "std": np.sqrt(m2 / n).tolist(), "count": [int(n)],
    }
    for k, key in enumerate(QUANTILE_KEYS):
        out[key] = q[k].tolist()
    return out


def _quantiles(x: np.ndarray) -> np.ndarray:
    """``(len(QUANTILES), D)`` float64: numpy's ``linear`` quantiles of ``x`` ``(N, D)`` along the
    first axis. Exact: the order statistics are read from a sort in ``x``'s own dtype and
    interpolated in float64 (on these columns a sort is faster than numpy's multi-point
    partition, and a float32 sort than a float64 one)."""
    n = len(x)
    h = (n - 1) * np.asarray(QUANTILES)
    lo = np.floor(h).astype(np.intp)
    hi = np.minimum(lo + 1, n - 1)
    s = np.sort(x, axis=0)
    a = s[lo].astype(np.float64)
    b = s[hi].astype(np.float64)
    return a + (b - a) * (h - lo)[:, None]
