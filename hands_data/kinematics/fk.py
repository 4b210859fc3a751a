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

    Component-major: each matrix entry and each coordinate of a joint is one vector over the
    frames, and a joint (joints in depth order, parents first) is composed by a few
    elementwise products and sums over those vectors. Every entry is the plain sum
    ``(a0 b0 + a1 b1) + a2 b2`` of correctly rounded products, no fused multiply-adds, so the
    results are the same on every machine; they agree with a float64 reference to rounding
    (``tests/test_fk_tolerance.py``), but not to the bit with the BLAS ``matmul`` products of
    hands-data before 0.2.0 (``CHANGELOG.md``).

    Inputs that are views of component-major buffers (``(J, 3, 3, F)`` and ``(J, 3, F)`` in
    memory, as ``read_bvh`` and ``read_fbx`` return them) are used without a copy; others
    are copied into that layout once. The results are ``(F, J, ...)`` views of
    component-major buffers (``np.ascontiguousarray`` gives frame-major memory where that
    matters). A joint whose local rotation is the identity on every frame takes its parent's
    world rotation (a copy); a translation that is the same on every frame is multiplied as
    three numbers.
    """
    rot = np.asarray(local_rotations)
    dtype = np.result_type(rot.dtype, np.float32)
    if rot.ndim != 4 or rot.shape[-2:] != (3, 3):
        raise ValueError(f"local_rotations must be (F, J, 3, 3), got {rot.shape}")
    n_frames, n_joints = rot.shape[:2]
    trans = np.asarray(local_translations)
    constant = trans.shape == (n_joints, 3)
    if not constant and trans.shape != (n_frames, n_joints, 3):
        raise ValueError(f"local_translations must be (F, J, 3) or (J, 3), got {trans.shape}")
    p = np.asarray(parents, dtype=np.intp)
    if p.shape != (n_joints,):
        raise ValueError(f"parents must be ({n_joints},), got {p.shape}")
    order = topological_order(p)
    # (J, 3, 3, F) and (J, 3, F): no copy when the frames already run contiguously
    rot_cm = _frames_last(rot.transpose(1, 2, 3, 0), dtype)
    trans_cm = np.ascontiguousarray(trans, dtype=dtype) if constant else _frames_last(trans.transpose(1, 2, 0), dtype)
    w_rot = np.empty((n_joints, 3, 3, n_frames), dtype=dtype)
    w_pos = np.empty((n_joints, 3, n_frames), dtype=dtype)
    tmp = np.empty((3, 3, n_frames), dtype=dtype)
    tp = tmp[0]
    for j in order.tolist():
        pj = int(p[j])
        out_r, out_p = w_rot[j], w_pos[j]
        # (3,) for a translation that is the same on every frame, else (3, F)
        t_j = trans_cm[j] if constant else _constant_or_frames(trans_cm[j])
        if pj < 0:
            out_r[...] = rot_cm[j]
            out_p[...] = t_j[:, None] if t_j.ndim == 1 else t_j
            continue
        pr = w_rot[pj]
        r_j = rot_cm[j]
        if _is_identity(r_j):
            out_r[...] = pr
        else:  # out[a, c] = (pr[a, 0] r[0, c] + pr[a, 1] r[1, c]) + pr[a, 2] r[2, c]
            np.multiply(pr[:, 0:1], r_j[0], out=out_r)
            np.multiply(pr[:, 1:2], r_j[1], out=tmp)
            out_r += tmp
            np.multiply(pr[:, 2:3], r_j[2], out=tmp)
            out_r += tmp
        # out_p[a] = ((pr[a, 0] t[0] + pr[a, 1] t[1]) + pr[a, 2] t[2]) + parent's position[a]
        np.multiply(pr[:, 0], t_j[0], out=out_p)
        np.multiply(pr[:, 1], t_j[1], out=tp)
        out_p += tp
        np.multiply(pr[:, 2], t_j[2], out=tp)
        out_p += tp
        out_p += w_pos[pj]
    return w_rot.transpose(3, 0, 1, 2), w_pos.transpose(2, 0, 1)


def _frames_last(a: NDArray, dtype: np.dtype) -> NDArray[np.floating]:
    """``a`` (frames on the last axis) as is when it has ``dtype`` and its frames run
    contiguously (each matrix entry a run over the frames), else a C-contiguous copy."""
    if a.dtype == dtype and (a.shape[-1] <= 1 or a.strides[-1] == a.itemsize):
        return a
    return np.ascontiguousarray(a, dtype=dtype)


def _is_identity(r: NDArray[np.floating]) -> bool:
    """Whether ``r`` ``(3, 3, F)`` is the identity on every frame (first, then all frames)."""
    if r.shape[-1] == 0:
        return False
    eye = np.eye(3, dtype=r.dtype)
    if not np.array_equal(r[:, :, 0], eye):
        return False
    return bool((r == eye[:, :, None]).all())


def _constant_or_frames(t: NDArray[np.floating]) -> NDArray[np.floating]:
    """``t`` ``(3, F)``: its first frame ``(3,)`` when every frame equals it exactly (NaN never
    does), else ``t``. The products are the same either way, to the bit."""
    n = t.shape[-1]
    if n < 2 or not np.array_equal(t[:, 0], t[:, n - 1]) or not np.array_equal(t[:, 0], t[:, n // 2]):
        return t
    return t[:, 0] if bool((t == t[:, :1]).all()) else t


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
