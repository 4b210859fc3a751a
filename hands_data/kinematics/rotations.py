"""Rotation conversions, batched over any leading dimensions, float32 and float64.

Representations (see ``docs/conventions.md``):

* ``euler``: angles ``(..., 3)`` about the axes of ``order`` (e.g. ``"ZXY"``), in degrees unless
  ``degrees=False``. ``extrinsic`` has no default: intrinsic ``"ZXY"`` means
  ``R = Rz(a0) @ Rx(a1) @ Ry(a2)``, extrinsic ``"ZXY"`` means ``R = Ry(a2) @ Rx(a1) @ Rz(a0)``.
* ``rotmat``: ``(..., 3, 3)``, proper orthogonal, acting on column vectors.
* ``unitquat``: ``(..., 4)``, unit, **xyzw**.
* ``rot6d``: ``(..., 6)``, the first two **columns** of the rotation matrix
  ``(r00, r10, r20, r01, r11, r21)``, decoded with Gram-Schmidt.

Names say source and target: ``euler_to_rotmat``, ``rotmat_to_unitquat`` and so on.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "EULER_ORDERS",
    "axis_angle_rotmat",
    "euler_to_rotmat",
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
    "XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX",
    "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ",
)
_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _float(a: ArrayLike) -> NDArray[np.floating]:
    arr = np.asarray(a)
    if arr.dtype not in (np.float32, np.float64):
        arr = arr.astype(np.float64)
    return arr


def _check_order(order: str) -> str:
    up = order.upper()
    if up not in EULER_ORDERS:
        raise ValueError(f"Euler order must be one of {EULER_ORDERS}, got {order!r}")
    return up


def axis_angle_rotmat(axis: str, angle: ArrayLike) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` about a principal axis ``"X"|"Y"|"Z"`` by ``angle`` (radians)."""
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
    if degrees:
        a = np.deg2rad(a)
    m0 = axis_angle_rotmat(order[0], a[..., 0])
    m1 = axis_angle_rotmat(order[1], a[..., 1])
    m2 = axis_angle_rotmat(order[2], a[..., 2])
    if extrinsic:
        return m2 @ m1 @ m0
    return m0 @ m1 @ m2


def rotmat_to_euler(
    rotmat: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` to Euler angles ``(..., 3)`` about ``order``.

    Angles follow scipy's ranges (first and third in (-180, 180], the middle one in
    [-90, 90] for Tait-Bryan and [0, 180] for proper orders); at gimbal lock the third is 0.
    """
    order = _check_order(order)
    m = _float(rotmat)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat must have shape (..., 3, 3), got {m.shape}")
    lead = m.shape[:-2]
    flat = m.reshape(-1, 3, 3).astype(np.float64, copy=False)
    if flat.shape[0] == 0:
        return np.zeros((*lead, 3), dtype=m.dtype)
    seq = order if not extrinsic else order.lower()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock: scipy sets the third angle to 0
        e = Rotation.from_matrix(flat).as_euler(seq, degrees=degrees)
    return e.reshape(*lead, 3).astype(m.dtype, copy=False)


def unitquat_to_rotmat(quat: ArrayLike) -> NDArray[np.floating]:
    """Unit quaternions ``(..., 4)`` xyzw to rotation matrices ``(..., 3, 3)``.

    The input is normalised first, so a slightly non-unit quaternion still gives a rotation.
    """
    q = _float(quat)
    if q.shape[-1:] != (4,):
        raise ValueError(f"quaternions must have shape (..., 4), got {q.shape}")
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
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


def rotmat_to_unitquat(rotmat: ArrayLike) -> NDArray[np.floating]:
    """Rotation matrices ``(..., 3, 3)`` to unit quaternions ``(..., 4)`` xyzw with ``w >= 0``.

    Shepperd's method: the largest of the four squared components picks the stable branch.
    """
    m = _float(rotmat)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat must have shape (..., 3, 3), got {m.shape}")
    lead = m.shape[:-2]
    r = m.reshape(-1, 3, 3)
    n = r.shape[0]
    tr = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    diag = np.stack([r[:, 0, 0], r[:, 1, 1], r[:, 2, 2], tr], axis=-1)
    choice = np.argmax(diag, axis=-1)
    q = np.empty((n, 4), dtype=m.dtype)

    sel = choice == 3
    if np.any(sel):
        rr = r[sel]
        s = np.sqrt(np.maximum(tr[sel] + 1, 0)) * 2
        q[sel, 3] = s / 4
        q[sel, 0] = (rr[:, 2, 1] - rr[:, 1, 2]) / s
        q[sel, 1] = (rr[:, 0, 2] - rr[:, 2, 0]) / s
        q[sel, 2] = (rr[:, 1, 0] - rr[:, 0, 1]) / s
    for i in range(3):
        sel = choice == i
        if not np.any(sel):
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        rr = r[sel]
        s = np.sqrt(np.maximum(1 + rr[:, i, i] - rr[:, j, j] - rr[:, k, k], 0)) * 2
        q[sel, i] = s / 4
        q[sel, j] = (rr[:, j, i] + rr[:, i, j]) / s
        q[sel, k] = (rr[:, k, i] + rr[:, i, k]) / s
        q[sel, 3] = (rr[:, k, j] - rr[:, j, k]) / s
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q = unitquat_canonical(q)
    return q.reshape(*lead, 4)


def unitquat_canonical(quat: ArrayLike) -> NDArray[np.floating]:
    """Flip quaternions ``(..., 4)`` xyzw so that ``w >= 0`` (q and -q are the same rotation)."""
    q = _float(quat)
    return np.where(q[..., 3:4] < 0, -q, q)


def unitquat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.floating]:
    """Hamilton product ``a * b`` of quaternions ``(..., 4)`` xyzw (rotation ``a`` after ``b``)."""
    p, q = np.broadcast_arrays(_float(a), _float(b))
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

    ``b1 = a1/|a1|``; ``b2 = (a2 - (b1.a2) b1)/|...|``; ``b3 = b1 x b2``. Raises ``ValueError``
    when the two columns are (nearly) parallel or zero, where no rotation is defined.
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
    if np.any(n2 <= eps):
        raise ValueError("rot6d: the two columns are parallel")
    b2 = u2 / n2
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def euler_to_unitquat(
    angles: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Euler angles ``(..., 3)`` to unit quaternions ``(..., 4)`` xyzw (``w >= 0``)."""
    return rotmat_to_unitquat(euler_to_rotmat(angles, order, extrinsic=extrinsic, degrees=degrees))


def unitquat_to_euler(
    quat: ArrayLike, order: str, *, extrinsic: bool, degrees: bool = True
) -> NDArray[np.floating]:
    """Unit quaternions ``(..., 4)`` xyzw to Euler angles ``(..., 3)`` (ranges as ``rotmat_to_euler``)."""
    return rotmat_to_euler(unitquat_to_rotmat(quat), order, extrinsic=extrinsic, degrees=degrees)
