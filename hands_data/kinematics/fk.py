"""Forward kinematics: local joint transforms to world positions and rotations.

A joint's world transform is its parent's world transform composed with its local one:
``R_w[j] = R_w[p] @ R_l[j]`` and ``x_w[j] = R_w[p] @ t_l[j] + x_w[p]`` (column vectors).
Roots (parent ``-1``) take their local transform as the world one.
"""

from __future__ import annotations

from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hands_data.errors import SkeletonError

__all__ = ["fk", "fk_naive", "topological_order"]


def topological_order(parents: ArrayLike) -> NDArray[np.intp]:
    """Joint indices ordered so that every parent comes before its children.

    ``parents``: ``(J,)`` ints, ``-1`` for roots. Raises ``SkeletonError`` on a cycle or an
    out-of-range parent.
    """
    p = np.asarray(parents, dtype=np.intp)
    n = p.shape[0]
    if np.any((p < -1) | (p >= n)):
        bad = int(np.flatnonzero((p < -1) | (p >= n))[0])
        raise SkeletonError(f"joint {bad}: parent index {int(p[bad])} out of range 0..{n - 1}")
    if np.all(p < np.arange(n)):
        return np.arange(n, dtype=np.intp)
    depth = np.full(n, -1, dtype=np.intp)
    for j in range(n):
        chain = []
        k = j
        while k != -1 and depth[k] < 0:
            chain.append(k)
            if len(chain) > n:
                raise SkeletonError(f"joint {j}: cyclic parent chain")
            k = int(p[k])
        d = depth[k] if k != -1 else -1
        for c in reversed(chain):
            d += 1
            depth[c] = d
    return np.argsort(depth, kind="stable").astype(np.intp)


@overload
def fk(
    parents: ArrayLike, local_rotations: NDArray[np.float64], local_translations: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
@overload
def fk(
    parents: ArrayLike, local_rotations: ArrayLike, local_translations: ArrayLike,
) -> tuple[NDArray[np.floating], NDArray[np.floating]]: ...
def fk(
    parents: ArrayLike,
    local_rotations: ArrayLike,
    local_translations: ArrayLike,
) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
    """Vectorised forward kinematics over frames.

    ``parents``: ``(J,)``; ``local_rotations``: ``(F, J, 3, 3)`` rotation matrices;
    ``local_translations``: ``(F, J, 3)`` or ``(J, 3)`` (the same for every frame), in the
    parent's frame. Returns ``(world_rotations (F, J, 3, 3), world_positions (F, J, 3))``.

    One pass over joints in topological order, each step batched over all frames. The work
    is done joint-major (each joint's frames contiguous, so every step streams through
    memory); inputs that are already views of joint-major buffers (as ``read_bvh`` returns)
    are used without a copy, and the results are ``(F, J, ...)`` views of joint-major
    buffers (``np.ascontiguousarray`` gives frame-major memory where that matters).

    Each 3x3 product is numpy's ``matmul`` (BLAS, fused multiply-adds). Where a joint's local
    rotation or translation is the same on every frame (a translation without position
    channels, a joint that does not move), its products for all frames are one BLAS call on
    the ``(3F, 3)`` stack of the parent's rotations: the same sums, bit for bit, in far fewer
    calls. A component-major formulation (each matrix entry a vector over frames, a depth
    level at a time) measured 1.6x faster than per-frame products, but its sums round
    differently in the last bit, which changes the bytes of converted datasets
    (``docs/bvh.md``, "Speed"), so it is not used.
    """
    rot = np.asarray(local_rotations)
    dtype = np.result_type(rot.dtype, np.float32)
    rot = rot.astype(dtype, copy=False)
    if rot.ndim != 4 or rot.shape[-2:] != (3, 3):
        raise ValueError(f"local_rotations must be (F, J, 3, 3), got {rot.shape}")
    n_frames, n_joints = rot.shape[:2]
    trans = np.asarray(local_translations).astype(dtype, copy=False)
    constant = trans.shape == (n_joints, 3)
    if not constant and trans.shape != (n_frames, n_joints, 3):
        raise ValueError(f"local_translations must be (F, J, 3) or (J, 3), got {trans.shape}")
    p = np.asarray(parents, dtype=np.intp)
    if p.shape != (n_joints,):
        raise ValueError(f"parents must be ({n_joints},), got {p.shape}")
    order = topological_order(p)
    rot_jm = np.ascontiguousarray(rot.transpose(1, 0, 2, 3))  # no copy when already joint-major
    trans_jm = trans if constant else np.ascontiguousarray(trans.transpose(1, 0, 2))
    w_rot = np.empty((n_joints, n_frames, 3, 3), dtype=dtype)
    w_pos = np.empty((n_joints, n_frames, 3), dtype=dtype)
    for j in order.tolist():
        pj = int(p[j])
        if pj < 0:
            w_rot[j] = rot_jm[j]
            w_pos[j] = trans_jm[j]
            continue
        pr = w_rot[pj]
        r_j = rot_jm[j]
        if n_frames > 1 and _same_every_frame(r_j):
            # one (3F, 3) @ (3, 3) product instead of F small ones: the same sums, in the same
            # order, to the bit (K = 3 either way), at a fraction of the calls
            np.matmul(pr.reshape(-1, 3), r_j[0], out=w_rot[j].reshape(-1, 3))
        else:
            np.matmul(pr, r_j, out=w_rot[j])
        t_j = trans_jm[j]
        if constant or (n_frames > 1 and _same_every_frame(t_j)):
            # likewise one (3F, 3) @ (3,) product for a translation that does not move
            np.matmul(pr.reshape(-1, 3), t_j if constant else t_j[0], out=w_pos[j].reshape(-1))
        else:
            np.matmul(pr, t_j[:, :, None], out=w_pos[j][:, :, None])
        w_pos[j] += w_pos[pj]
    return w_rot.transpose(1, 0, 2, 3), w_pos.transpose(1, 0, 2)


def _same_every_frame(a: NDArray[np.floating]) -> bool:
    """Whether every frame of ``a`` ``(F, ...)`` equals the first, exactly (NaN never does)."""
    return bool((a == a[:1]).all())


def fk_naive(
    parents: ArrayLike,
    local_rotations: ArrayLike,
    local_translations: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-frame, per-joint forward kinematics in plain Python: the oracle for :func:`fk`.

    Same arguments and results as :func:`fk`; always float64; parents need not precede children.
    """
    rot = np.asarray(local_rotations, dtype=np.float64)
    n_frames, n_joints = rot.shape[:2]
    trans = np.asarray(local_translations, dtype=np.float64)
    if trans.ndim == 2:
        trans = np.broadcast_to(trans, (n_frames, n_joints, 3))
    parents = [int(x) for x in np.asarray(parents)]
    w_rot = np.zeros((n_frames, n_joints, 3, 3))
    w_pos = np.zeros((n_frames, n_joints, 3))
    for f in range(n_frames):
        done: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def world(j: int, f: int = f, done: dict = done) -> tuple[np.ndarray, np.ndarray]:
            if j in done:
                return done[j]
            if parents[j] < 0:
                res = (rot[f, j], trans[f, j])
            else:
                pr, pp = world(parents[j])
                res = (pr @ rot[f, j], pr @ trans[f, j] + pp)
            done[j] = res
            return res

        for j in range(n_joints):
            w_rot[f, j], w_pos[f, j] = world(j)
    return w_rot, w_pos
