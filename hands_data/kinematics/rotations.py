"""Rotation conversions, batched over any leading dimensions, float32 and float64.

Representations (see ``docs/conventions.md``):

* ``euler``: angles ``(..., 3)`` about the axes of ``order`` (e.g. ``"ZXY"``), in degrees unless
  ``degrees=False``. ``extrinsic`` has no default: intrinsic ``"ZXY"`` means
  ``R = Rz(a0) @ Rx(a1) @ Ry(a2)``, extrinsic ``"ZXY"`` means ``R = Ry(a2) @ Rx(a1) @ Rz(a0)``.
  ``order`` is case-insensitive: only ``extrinsic`` says intrinsic or extrinsic (unlike scipy).
* ``rotmat``: ``(..., 3, 3)``, proper orthogonal, acting on column vectors.
* ``unitquat``: ``(..., 4)``, unit, **xyzw**.
* ``rot6d``: ``(..., 6)``, the first two **columns** of the rotation matrix
  ``(r00, r10, r20, r01, r11, r21)``, decoded with Gram-Schmidt.

Names say source and target: ``euler_to_rotmat``, ``rotmat_to_unitquat`` and so on.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "EULER_ORDERS",
    "axis_angle_rotmat",
    "euler_to_rotmat",
    "euler_channels_to_rotmat",
    "rotmat_to_euler",
    "rotmat_to_unitquat",
    "unitquat_to_rotmat",
    "rotmat_to_rot6d",
    "rot6d_to_rotmat",
    "euler_to_unitquat",
    "unitquat_to_euler",
    "unitquat_multiply",
    "unitquat_canonical",
]

#: The 12 axis orders: 6 Tait-Bryan and 6 proper Euler.
EULER_ORDERS = (
    "XYZ",
    "XZY",
    "YXZ",
    "YZX",
    "ZXY",
    "ZYX",
    "XYX",
    "XZX",
    "YXY",
    "YZY",
    "ZXZ",
    "ZYZ",
)
_AXIS = {"X": 0, "Y": 1, "Z": 2}
#: Rotations per block in the elementwise kernels: temporaries of a block stay in cache, where
#: whole-array temporaries of a (7500, 69) batch would each be fresh, page-faulted memory.
_BLOCK = 4096


def _float(a: ArrayLike) -> NDArray[np.floating]:
    arr = np.asarray(a)
    if arr.dtype not in (np.float32, np.float64):
        arr = arr.astype(np.float64)
    return arr


def _check_order(order: str) -> str:
    up = order.upper() if isinstance(order, str) else None
    if up not in EULER_ORDERS:
        raise ValueError(f"Euler order must be one of {EULER_ORDERS}, got {order!r}")
    return up


@overload
def axis_angle_rotmat(axis: str, angle: NDArray[np.float64] | float) -> NDArray[np.float64]: ...
@overload
def axis_angle_rotmat(axis: str, angle: ArrayLike) -> NDArray[np.floating]: ...
def axis_angle_rotmat(axis: str, angle: ArrayLike) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` about a principal axis ``"X"|"Y"|"Z"`` by ``angle`` (radians)."""
    if not isinstance(axis, str) or axis.upper() not in _AXIS:
        raise ValueError(f"axis must be one of 'X', 'Y', 'Z', got {axis!r}")
    a = _float(angle)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3), dtype=a.dtype)
    i = _AXIS[axis.upper()]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def _cos_sin_half_tan(a: NDArray[np.floating], scale: float) -> tuple[NDArray, NDArray]:
    """``cos`` and ``sin`` of ``a * 2 * scale`` from one ``tan``: numpy's float64 sin and cos are
    scalar loops, its tan is vectorised, and ``tan(x/2)`` gives both to a few ulp."""
    t = np.tan(a * a.dtype.type(scale))
    t2 = t * t
    inv = 1 / (1 + t2)
    return (1 - t2) * inv, 2 * t * inv


def _fill_tait_bryan(out: NDArray, c: Sequence[Any] | NDArray, s: Sequence[Any] | NDArray, x: int, y: int,
                     z: int) -> None:
    # R = Rx(a0) Ry(a1) Rz(a2) written out, with (x, y, z) the axes of the order. ``out`` is
    # (3, 3, n); ``c``, ``s`` the cosines and sines of the three angles, each (n,) or a number.
    # Products go straight into ``out`` (``-(c1 s2)`` is ``(-c1) s2`` to the bit).
    c0, c1, c2 = c[0], c[1], c[2]
    s0, s1, s2 = s[0], s[1], s[2]
    s0s1, c0s1 = s0 * s1, c0 * s1
    np.multiply(c1, c2, out=out[x, x])
    np.negative(np.multiply(c1, s2, out=out[x, y]), out=out[x, y])
    out[x, z] = s1
    np.add(np.multiply(s0s1, c2, out=out[y, x]), c0 * s2, out=out[y, x])
    np.subtract(np.multiply(c0, c2, out=out[y, y]), s0s1 * s2, out=out[y, y])
    np.negative(np.multiply(s0, c1, out=out[y, z]), out=out[y, z])
    np.subtract(np.multiply(s0, s2, out=out[z, x]), c0s1 * c2, out=out[z, x])
    np.add(np.multiply(c0s1, s2, out=out[z, y]), s0 * c2, out=out[z, y])
    np.multiply(c0, c1, out=out[z, z])


def _fill_proper(out: NDArray, c: Sequence[Any] | NDArray, s: Sequence[Any] | NDArray, x: int, y: int,
                 z: int) -> None:
    # R = Rx(a0) Ry(a1) Rx(a2) written out, with (x, y, x) the axes of the order, z the third.
    c0, c1, c2 = c[0], c[1], c[2]
    s0, s1, s2 = s[0], s[1], s[2]
    s0c1, c0c1 = s0 * c1, c0 * c1
    out[x, x] = c1
    np.multiply(s1, s2, out=out[x, y])
    np.multiply(s1, c2, out=out[x, z])
    np.multiply(s0, s1, out=out[y, x])
    np.subtract(np.multiply(c0, c2, out=out[y, y]), s0c1 * s2, out=out[y, y])
    np.subtract(np.negative(np.multiply(c0, s2, out=out[y, z]), out=out[y, z]), s0c1 * c2, out=out[y, z])
    np.negative(np.multiply(c0, s1, out=out[z, x]), out=out[z, x])
    np.add(np.multiply(s0, c2, out=out[z, y]), c0c1 * s2, out=out[z, y])
    np.subtract(np.multiply(c0c1, c2, out=out[z, z]), s0 * s2, out=out[z, z])


def _euler_plan(order: str, extrinsic: bool) -> tuple[str, bool, tuple[int, int, int], float]:
    """``(intrinsic order, reversed, (i, j, k), sign)``: extrinsic (a0, a1, a2) about "ijk" is
    intrinsic (a2, a1, a0) about "kji"; ``sign`` is -1 for an odd permutation of the axes."""
    seq = order[::-1] if extrinsic else order
    i, j = _AXIS[seq[0]], _AXIS[seq[1]]
    # Relabelling the axes (i, j, k) -> (x, y, z) is a reflection for an odd permutation, and a
    # reflection turns every rotation angle round: the XYZ (XYX) formula with negated angles.
    sign = -1.0 if (j - i) % 3 == 2 else 1.0
    return seq, extrinsic, (i, j, 3 - i - j), sign


def euler_to_rotmat(
    angles: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Euler angles ``(..., 3)`` to rotation matrices ``(..., 3, 3)``.

    ``angles[..., k]`` is the angle about ``order[k]``. Keeps float32/float64.
    """
    order = _check_order(order)
    a = _float(angles)
    if a.shape[-1:] != (3,):
        raise ValueError(f"angles must have shape (..., 3), got {a.shape}")
    seq, rev, (i, j, k), sign = _euler_plan(order, extrinsic)
    if rev:
        a = a[..., ::-1]
    half = sign * (np.pi / 360 if degrees else 0.5)
    fill = _fill_proper if seq[2] == seq[0] else _fill_tait_bryan
    flat = a.reshape(-1, 3)
    out = np.empty((flat.shape[0], 3, 3), dtype=a.dtype)
    for b in range(0, flat.shape[0], _BLOCK):
        c, s = _cos_sin_half_tan(flat[b : b + _BLOCK], half)
        fill(out[b : b + _BLOCK].transpose(1, 2, 0), c.T, s.T, i, j, k)
    return out.reshape(*a.shape[:-1], 3, 3)


def euler_channels_to_rotmat(
    angles: Sequence[NDArray[np.floating] | float], order: str, out: NDArray[np.floating], *,
    extrinsic: bool, degrees: bool = True,
) -> NDArray[np.floating]:
    """Euler angles given as three channels to component-major rotation matrices.

    ``angles[k]``: the angle about ``order[k]`` on every frame, an ``(F,)`` array or one number
    for all frames (a channel that never changes, or none: ``0.0``); ``out``: ``(3, 3, F)``,
    written (``out[r, c]`` is entry ``(r, c)`` over the frames) and returned. The sine and
    cosine of each channel are computed once: for an array channel over its frames, for a
    number once. The values are :func:`euler_to_rotmat`'s (the same operations, in the same
    order).
    """
    order = _check_order(order)
    if len(angles) != 3:
        raise ValueError(f"angles must be three channels, got {len(angles)}")
    seq, rev, (i, j, k), sign = _euler_plan(order, extrinsic)
    chans = list(angles)[::-1] if rev else list(angles)
    half = sign * (np.pi / 360 if degrees else 0.5)
    dtype = out.dtype.type
    cs: list = [None, None, None]
    sn: list = [None, None, None]
    consts = [m for m, ch in enumerate(chans) if np.ndim(ch) == 0]
    if consts:  # one tan for the channels that are one number, each an exact float
        c, s = _cos_sin_half_tan(np.array([chans[m] for m in consts], dtype=dtype), half)
        for n, m in enumerate(consts):
            cs[m], sn[m] = dtype(c[n]), dtype(s[n])
    for m, ch in enumerate(chans):
        if cs[m] is None:
            cs[m], sn[m] = _cos_sin_half_tan(np.asarray(ch, dtype=dtype), half)
    fill = _fill_proper if seq[2] == seq[0] else _fill_tait_bryan
    fill(out, cs, sn, i, j, k)
    return out


def _rotmat_to_euler_block(
    r: NDArray,
    out: NDArray,
    idx: tuple[int, int, int],
    sigma: float,
    proper: bool,
    zero_first: bool,
    lock_tol: float,
) -> None:
    # Relabel the axes (i, j, k) -> (x, y, z) by a proper rotation (k -> sigma z), so that the
    # order reads XYZ (third angle times sigma) or XYX (angles unchanged).
    sg = (1.0, 1.0, sigma)

    def e(a: int, b: int) -> NDArray:
        v = r[:, idx[a], idx[b]]
        return v if sg[a] * sg[b] > 0 else -v

    m00, m01, m02 = e(0, 0), e(0, 1), e(0, 2)
    m10, m11, m12 = e(1, 0), e(1, 1), e(1, 2)
    m20, m21, m22 = e(2, 0), e(2, 1), e(2, 2)
    if proper:  # Rx(a0) Ry(a1) Rx(a2)
        n = np.hypot(m01, m02)
        a1 = np.arctan2(n, m00)
        cn, sn = -m20, m10
    else:  # Rx(a0) Ry(a1) Rz(a2)
        n = np.hypot(m00, m01)
        a1 = np.arctan2(m02, n)
        cn, sn = m22, -m12
    lock = n <= lock_tol
    a0 = np.arctan2(sn, cn)
    h = np.hypot(sn, cn)
    h[h == 0] = 1
    c0, s0 = cn / h, sn / h
    if np.any(lock):  # one angle is free: scipy's choice, the last angle of the order is 0
        if zero_first:
            a0[lock], c0[lock], s0[lock] = 0.0, 1.0, 0.0
        else:
            a0[lock] = np.arctan2(m21[lock], m11[lock])
            c0[lock], s0[lock] = np.cos(a0[lock]), np.sin(a0[lock])
    # The third angle from row 1 of Rx(a0)^T R, which holds it alone: whatever rounding a0 has,
    # the three angles rebuild R to rounding, also a hair from gimbal lock.
    y1 = c0 * m11 + s0 * m21
    if proper:
        a2 = np.arctan2(-(c0 * m12 + s0 * m22), y1)
    else:
        a2 = np.arctan2(c0 * m10 + s0 * m20, y1)
        if sigma < 0:
            a2 = -a2
            a2[a2 == -np.pi] = np.pi
    if not zero_first:
        a2[lock] = 0.0
    out[:, 0], out[:, 1], out[:, 2] = a0, a1, a2
    out += 0.0  # -0.0 -> 0.0


def rotmat_to_euler(
    rotmat: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` to Euler angles ``(..., 3)`` about ``order``.

    Angles follow scipy's ranges (first and third in (-180, 180], the middle one in
    [-90, 90] for Tait-Bryan and [0, 180] for proper orders); at gimbal lock the third is 0.
    The angles rebuild the matrix to rounding, also near gimbal lock. Computed in float64,
    returned in the input's dtype.
    """
    order = _check_order(order)
    m = _float(rotmat)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat must have shape (..., 3, 3), got {m.shape}")
    flat = m.reshape(-1, 3, 3)
    # Extrinsic (a0, a1, a2) about "ijk" is intrinsic (a2, a1, a0) about "kji".
    seq = order[::-1] if extrinsic else order
    i, j = _AXIS[seq[0]], _AXIS[seq[1]]
    sigma = -1.0 if (j - i) % 3 == 2 else 1.0
    lock_tol = 8 * float(np.finfo(m.dtype).eps)
    out = np.empty((flat.shape[0], 3), dtype=np.float64)
    for b in range(0, flat.shape[0], _BLOCK):
        _rotmat_to_euler_block(
            flat[b : b + _BLOCK].astype(np.float64, copy=False),
            out[b : b + _BLOCK],
            (i, j, 3 - i - j),
            sigma,
            seq[0] == seq[2],
            extrinsic,
            lock_tol,
        )
    if extrinsic:
        out = out[:, ::-1]
    if degrees:
        out = np.rad2deg(out)
    return out.reshape(*m.shape[:-2], 3).astype(m.dtype, copy=False)


def unitquat_to_rotmat(quat: ArrayLike) -> NDArray[np.floating]:
    """Unit quaternions ``(..., 4)`` xyzw to rotation matrices ``(..., 3, 3)``.

    The input is normalised first, so a slightly non-unit quaternion still gives a rotation;
    raises ``ValueError`` for a zero quaternion, which is no rotation.
    """
    q = _float(quat)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions must have shape (..., 4), got {q.shape}")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("quaternions must be non-zero to be normalised")
    q = q / n
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3), dtype=q.dtype)
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def _rotmat_to_unitquat_block(m: NDArray, q: NDArray) -> None:
    # m: (3, 3, n) entries over a block of rotations; q: (4, n), written.
    r00, r01, r02 = m[0, 0], m[0, 1], m[0, 2]
    r10, r11, r12 = m[1, 0], m[1, 1], m[1, 2]
    r20, r21, r22 = m[2, 0], m[2, 1], m[2, 2]
    # 4 q q^T: diagonal 4x^2, 4y^2, 4z^2, 4w^2; off-diagonal sums and differences of r.
    d = r00 - r11
    tx = 1 + d - r22
    ty = 1 - d - r22
    d = r00 + r11
    tz = 1 - d + r22
    tw = 1 + d + r22
    xy, xz, yz = r10 + r01, r02 + r20, r21 + r12
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    # The row of 4 q q^T with the largest diagonal is q scaled by 4 q_k, |q_k| >= 1/2.
    big = np.maximum(np.maximum(tx, ty), np.maximum(tz, tw))
    cw, cx, cy = tw >= big, tx >= big, ty >= big
    qx = np.where(cw, wx, np.where(cx, tx, np.where(cy, xy, xz)))
    qy = np.where(cw, wy, np.where(cx, xy, np.where(cy, ty, yz)))
    qz = np.where(cw, wz, np.where(cx, xz, np.where(cy, yz, tz)))
    qw = np.where(cw, tw, np.where(cx, wx, np.where(cy, wy, wz)))
    inv = 1 / np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    np.negative(inv, out=inv, where=qw < 0)
    np.multiply(qx, inv, out=q[0])
    np.multiply(qy, inv, out=q[1])
    np.multiply(qz, inv, out=q[2])
    np.multiply(qw, inv, out=q[3])


def _component_major(m: NDArray, k: int) -> tuple[NDArray, list[int], list[int]] | None:
    """``m`` ``(..., *comp)`` (``k`` component axes, e.g. ``3, 3``) as an ``(A, *comp, B)`` view
    when its memory holds each component as runs over ``B`` items (the readers' ``(J, 3, 3,
    F)`` buffers behind ``(F, J, 3, 3)`` arrays), with the item axes before and after the
    components in memory; ``None`` for any other layout."""
    nd = m.ndim
    if nd <= k or m.flags.c_contiguous or m.size == 0:
        return None
    perm = sorted(range(nd), key=lambda ax: -m.strides[ax])
    v = m.transpose(perm)
    at = perm.index(nd - k)
    if perm[at : at + k] != list(range(nd - k, nd)) or at + k == nd:
        return None
    lead, tail = perm[:at], perm[at + k :]
    if len(lead) <= 1 and len(tail) == 1 and m.strides[tail[0]] == m.itemsize:
        return (v if lead else v[None]), lead, tail  # runs over the items, rows maybe padded
    if not v.flags.c_contiguous:
        return None
    n_a = int(np.prod([m.shape[ax] for ax in lead], dtype=np.int64))
    n_b = int(np.prod([m.shape[ax] for ax in tail], dtype=np.int64))
    return v.reshape(n_a, *m.shape[nd - k :], n_b), lead, tail


def _from_component_major(qc: NDArray, shape: tuple[int, ...], lead: list[int], tail: list[int]) -> NDArray:
    """``qc`` ``(A, c, B)`` as a ``(*shape, c)`` view: the inverse of :func:`_component_major`'s
    arrangement of the item axes ``lead`` and ``tail``."""
    v = qc.reshape([shape[ax] for ax in lead] + [qc.shape[1]] + [shape[ax] for ax in tail])
    pos = {ax: i for i, ax in enumerate(lead)} | {ax: len(lead) + 1 + i for i, ax in enumerate(tail)}
    return v.transpose([pos[ax] for ax in range(len(shape))] + [len(lead)])


@overload
def rotmat_to_unitquat(rotmat: NDArray[np.float64]) -> NDArray[np.float64]: ...
@overload
def rotmat_to_unitquat(rotmat: ArrayLike) -> NDArray[np.floating]: ...
def rotmat_to_unitquat(rotmat: ArrayLike) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` to unit quaternions ``(..., 4)`` xyzw with ``w >= 0``.

    Shepperd's method: the largest of the four squared components picks the stable branch.
    A view of a component-major buffer (each entry a run over the rotations, as the readers'
    ``(F, J, 3, 3)`` arrays are) is read in place, and the result is then a view of a buffer
    laid out alike (each component a run): the same values, without a transposing copy.
    """
    m = _float(rotmat)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat must have shape (..., 3, 3), got {m.shape}")
    cm = _component_major(m, 2)
    if cm is not None:
        v, lead, tail = cm
        n_a, n_b = v.shape[0], v.shape[-1]
        qc = np.empty((n_a, 4, n_b), dtype=m.dtype)
        for a in range(n_a):
            for b in range(0, n_b, _BLOCK):
                _rotmat_to_unitquat_block(v[a, :, :, b : b + _BLOCK], qc[a, :, b : b + _BLOCK])
        return _from_component_major(qc, m.shape[:-2], lead, tail)
    flat = m.reshape(-1, 3, 3)
    q = np.empty((flat.shape[0], 4), dtype=m.dtype)
    for b in range(0, flat.shape[0], _BLOCK):
        _rotmat_to_unitquat_block(flat[b : b + _BLOCK].transpose(1, 2, 0), q[b : b + _BLOCK].T)
    return q.reshape(*m.shape[:-2], 4)


def unitquat_canonical(quat: ArrayLike) -> NDArray[np.floating]:
    """Flip quaternions ``(..., 4)`` xyzw so that ``w >= 0`` (q and -q are the same rotation)."""
    q = _float(quat)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions must have shape (..., 4), got {q.shape}")
    return np.where(q[..., 3:4] < 0, -q, q)


@overload
def unitquat_multiply(a: NDArray[np.float64], b: ArrayLike) -> NDArray[np.float64]: ...
@overload
def unitquat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.floating]: ...
def unitquat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.floating]:
    """Hamilton product ``a * b`` of quaternions ``(..., 4)`` xyzw (rotation ``a`` after ``b``).

    Leading dimensions broadcast; the product of unit quaternions is unit (not re-canonicalised).
    """
    fa, fb = _float(a), _float(b)
    if fa.shape[-1:] != (4,) or fb.shape[-1:] != (4,):
        raise ValueError(f"quaternions must have shape (..., 4), got {fa.shape} and {fb.shape}")
    p, q = np.broadcast_arrays(fa, fb)
    ax, ay, az, aw = (p[..., i] for i in range(4))
    bx, by, bz, bw = (q[..., i] for i in range(4))
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def rotmat_to_rot6d(rotmat: ArrayLike) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` to 6D ``(..., 6)``: first column then second column."""
    m = _float(rotmat)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat must have shape (..., 3, 3), got {m.shape}")
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def rot6d_to_rotmat(rot6d: ArrayLike, *, eps: float = 1e-12) -> NDArray[np.floating]:
    """6D ``(..., 6)`` (two columns) to rotation matrices ``(..., 3, 3)`` by Gram-Schmidt.

    ``b1 = a1/|a1|``; ``b2 = (a2 - (b1.a2) b1)/|...|``; ``b3 = b1 x b2`` (the projection is
    applied twice, so ``b2`` is orthogonal to ``b1`` to rounding even for nearly parallel
    columns). Raises ``ValueError`` where no rotation is defined: ``|a1| <= eps``, or the part
    of ``a2`` orthogonal to ``a1`` is at most ``max(eps, 64 ulp) * |a2|`` (parallel or zero).
    """
    d = _float(rot6d)
    if d.shape[-1:] != (6,):
        raise ValueError(f"rot6d must have shape (..., 6), got {d.shape}")
    a1, a2 = d[..., 0:3], d[..., 3:6]
    n1 = np.linalg.norm(a1, axis=-1, keepdims=True)
    if np.any(n1 <= eps):
        raise ValueError("rot6d: first column has zero length")
    b1 = a1 / n1
    u2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    n2 = np.linalg.norm(u2, axis=-1, keepdims=True)
    tol = max(eps, 64 * float(np.finfo(d.dtype).eps))
    if np.any(n2 <= tol * np.linalg.norm(a2, axis=-1, keepdims=True)):
        raise ValueError("rot6d: the two columns are parallel (or the second is zero)")
    u2 = u2 - np.sum(b1 * u2, axis=-1, keepdims=True) * b1
    b2 = u2 / np.linalg.norm(u2, axis=-1, keepdims=True)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def _euler_unitquat_block(c: NDArray, s: NDArray, q: NDArray, ijk: tuple[int, int, int], e: float,
                          proper: bool) -> None:
    """The product ``q_i(a0) q_j(a1) q_k(a2)`` of the three axis quaternions written out, from
    the half-angle cosines and sines ``c``, ``s`` ``(3, n)``; ``q`` ``(4, n)`` xyzw, written with
    ``w >= 0``. ``e``: ``e_i e_j = e * e_k`` (+1 for an even order, -1 for an odd one)."""
    i, j, k = ijk
    c0, c1, c2 = c[0], c[1], c[2]
    s0, s1, s2 = s[0], s[1], s[2]
    c0c1, s0c1, c0s1, s0s1 = c0 * c1, s0 * c1, c0 * s1, s0 * s1
    if proper:  # (c0c1 + s0c1 e_i + c0s1 e_j + s0s1 e_i e_j)(c2 + s2 e_i)
        w = c0c1 * c2 - s0c1 * s2
        vi = c0c1 * s2 + s0c1 * c2
        vj = c0s1 * c2 + s0s1 * s2
        vk = s0s1 * c2 - c0s1 * s2
        if e < 0:
            np.negative(vk, out=vk)
    else:  # (c0c1 + s0c1 e_i + c0s1 e_j + s0s1 e_i e_j)(c2 + s2 e_k)
        if e < 0:
            w = c0c1 * c2 + s0s1 * s2
            vi = s0c1 * c2 - c0s1 * s2
            vj = c0s1 * c2 + s0c1 * s2
            vk = c0c1 * s2 - s0s1 * c2
        else:
            w = c0c1 * c2 - s0s1 * s2
            vi = s0c1 * c2 + c0s1 * s2
            vj = c0s1 * c2 - s0c1 * s2
            vk = c0c1 * s2 + s0s1 * c2
    flip = w < 0
    for n, v in ((i, vi), (j, vj), (k, vk), (3, w)):
        np.negative(v, out=q[n], where=flip)
        np.copyto(q[n], v, where=~flip)


def euler_to_unitquat(
    angles: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Euler angles ``(..., 3)`` to unit quaternions ``(..., 4)`` xyzw (``w >= 0``).

    The product of the three axis quaternions, written out from the half-angle sines and
    cosines (computed once per angle, from one ``tan`` of the quarter angle); no matrix.
    Keeps float32/float64.
    """
    order = _check_order(order)
    a = _float(angles)
    if a.shape[-1:] != (3,):
        raise ValueError(f"angles must have shape (..., 3), got {a.shape}")
    seq, rev, ijk, sign = _euler_plan(order, extrinsic)
    if rev:
        a = a[..., ::-1]
    quarter = np.pi / 720 if degrees else 0.25
    flat = a.reshape(-1, 3)
    q = np.empty((flat.shape[0], 4), dtype=a.dtype)
    for b in range(0, flat.shape[0], _BLOCK):
        c, s = _cos_sin_half_tan(flat[b : b + _BLOCK], quarter)
        _euler_unitquat_block(c.T, s.T, q[b : b + _BLOCK].T, ijk, sign, seq[2] == seq[0])
    return q.reshape(*a.shape[:-1], 4)


def unitquat_to_euler(
    quat: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Unit quaternions ``(..., 4)`` xyzw to Euler angles ``(..., 3)`` (ranges as ``rotmat_to_euler``)."""
    return rotmat_to_euler(unitquat_to_rotmat(quat), order, extrinsic=extrinsic, degrees=degrees)
