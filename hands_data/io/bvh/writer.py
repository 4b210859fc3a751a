"""BVH writer: a :class:`~hands_data.domain.motion.Motion` to a BVH file (``write_bvh``)."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hands_data.atomic import atomic_write_text
from hands_data.domain.conventions import NS_PER_S, UNIT_TO_METRES, LengthUnit
from hands_data.domain.motion import Motion
from hands_data.errors import SkeletonError
from hands_data.io.bvh.parser import _POSITION_CHANNELS, BVH_EULER_ORDERS
from hands_data.kinematics.rotations import rotmat_to_euler

__all__ = ["write_bvh"]


def _children_lists(parents: NDArray[np.intp]) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(parents.shape[0])]
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(j)
    return kids


def _preorder(root: int, kids: list[list[int]]) -> list[int]:
    out: list[int] = []
    stack = [root]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(kids[j]))
    return out


def _fmt_vec(v: NDArray[np.float64], precision: int) -> str:
    return " ".join(f"{x:.{precision}f}" for x in v.tolist())


def write_bvh(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    unit: LengthUnit = "mm",
    euler_order: str = "ZXY",
    precision: int = 6,
) -> None:
    """Write ``motion`` as a BVH file, atomically (temporary file + ``os.replace``).

    The root gets 6 channels (``Xposition Yposition Zposition`` + rotations in ``euler_order``),
    its position channels being ``local_translations[:, root]`` (so that reading the file with
    the default ``root_convention="channels"`` gives the motion back). Other joints get 3
    rotation channels, or 6 when their per-frame translations differ from their offset by more
    than the printed precision. Lengths are converted from metres to ``unit``
    (``"m"|"cm"|"mm"``); angles are intrinsic Euler degrees printed with ``precision``
    decimals (``euler_order``: one of ``BVH_EULER_ORDERS``). Joints are written depth-first
    (children in index order); ``motion.actor``, when set, is written as an ``actor:`` name
    prefix. End Sites come from ``motion.end_sites``; a leaf joint without one gets an
    ``End Site`` with a zero offset.

    Raises ``SkeletonError`` when the motion has no root or more than one (BVH holds one
    skeleton) and ``ValueError`` for an unknown unit or Euler order.
    """
    if unit not in UNIT_TO_METRES:
        raise ValueError(f"unit must be one of {sorted(UNIT_TO_METRES)}, got {unit!r}")
    order = euler_order.upper()
    if order not in BVH_EULER_ORDERS:
        raise ValueError(
            f"euler_order must be one of {BVH_EULER_ORDERS} (a BVH joint lists each rotation "
            f"channel once), got {euler_order!r}"
        )
    if precision < 0 or precision > 17:
        raise ValueError(f"precision must be in 0..17, got {precision}")
    scale = 1.0 / UNIT_TO_METRES[unit]
    parents = np.asarray(motion.parents, dtype=np.intp)
    roots = np.flatnonzero(parents < 0)
    if roots.shape[0] != 1:
        raise SkeletonError(
            f"{motion.source}: a BVH file holds one root joint, the motion has {roots.shape[0]} "
            f"({', '.join(motion.joint_names[int(r)] for r in roots[:5])})"
        )
    root = int(roots[0])
    kids = _children_lists(parents)
    file_order = _preorder(root, kids)
    if len(file_order) != motion.n_joints:  # unreachable joints mean a cycle
        raise SkeletonError(f"{motion.source}: joints not reachable from the root {motion.joint_names[root]!r}")

    n_frames = motion.n_frames
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    trans = np.asarray(motion.local_translations, dtype=np.float64)
    # a joint is written with position channels when its translation moves by more than the
    # last printed digit (in metres), otherwise its OFFSET alone reproduces it
    tol = 0.5 * 10.0 ** (-precision) / scale
    if n_frames:
        moving = np.max(np.abs(trans - offsets[None]), axis=(0, 2)) > tol
    else:
        moving = np.zeros(motion.n_joints, dtype=bool)
    moving[root] = True

    sites_of: dict[int, list[tuple[float, float, float]]] = {}
    for site in motion.end_sites:
        x, y, z = site.offset
        sites_of.setdefault(int(site.parent), []).append((x, y, z))
    prefix = f"{motion.actor}:" if motion.actor else ""
    rot_channels = " ".join(f"{axis}rotation" for axis in order)

    lines: list[str] = ["HIERARCHY"]
    _emit_hierarchy(lines, root, kids, motion, prefix, offsets, scale, precision, moving,
                    sites_of, rot_channels)
    lines.append("MOTION")
    lines.append(f"Frames: {n_frames}")
    lines.append(f"Frame Time: {motion.frame_period_ns / NS_PER_S:.10g}")

    # MOTION block: one (F, C) array, formatted by numpy
    cols: list[NDArray[np.floating]] = []
    if n_frames:
        idx = np.asarray(file_order, dtype=np.intp)
        euler = rotmat_to_euler(
            np.asarray(motion.local_rotations, dtype=np.float64)[:, idx], order, extrinsic=False
        )  # (F, J, 3) degrees
        euler[np.abs(euler) < 0.5 * 10.0 ** (-precision)] = 0.0  # no "-0.000000"
        pos = trans[:, idx] * scale
        for k, j in enumerate(file_order):
            if moving[j]:
                cols.append(pos[:, k])
            cols.append(euler[:, k])
        data = np.concatenate(cols, axis=1)
    else:
        data = np.zeros((0, 0))

    buf = io.StringIO()
    buf.write("\n".join(lines))
    buf.write("\n")
    if n_frames:
        np.savetxt(buf, data, fmt=f"%.{precision}f", delimiter=" ", newline="\n")
    atomic_write_text(Path(path), buf.getvalue(), fsync=True)


def _emit_hierarchy(
    lines: list[str],
    root: int,
    kids: list[list[int]],
    motion: Motion,
    prefix: str,
    offsets: NDArray[np.float64],
    scale: float,
    precision: int,
    moving: NDArray[np.bool_],
    sites_of: dict[int, list[tuple[float, float, float]]],
    rot_channels: str,
) -> None:
    """Append the ROOT..} lines, depth first, without recursion (depth is unbounded)."""
    stack: list[tuple[int, int, bool]] = [(root, 0, False)]
    while stack:
        j, depth, closing = stack.pop()
        ind = "\t" * depth
        if closing:
            sites = sites_of.get(j, [])
            if not kids[j] and not sites:
                sites = [(0.0, 0.0, 0.0)]
            for off in sites:
                vec = np.asarray(off, dtype=np.float64) * scale
                lines += [f"{ind}\tEnd Site", f"{ind}\t{{",
                          f"{ind}\t\tOFFSET {_fmt_vec(vec, precision)}", f"{ind}\t}}"]
            lines.append(f"{ind}}}")
            continue
        kw = "ROOT" if j == root else "JOINT"
        lines += [f"{ind}{kw} {prefix}{motion.joint_names[j]}", f"{ind}{{",
                  f"{ind}\tOFFSET {_fmt_vec(offsets[j] * scale, precision)}"]
        if moving[j]:
            lines.append(f"{ind}\tCHANNELS 6 {' '.join(_POSITION_CHANNELS)} {rot_channels}")
        else:
            lines.append(f"{ind}\tCHANNELS 3 {rot_channels}")
        stack.append((j, depth, True))
        for c in reversed(kids[j]):
            stack.append((c, depth + 1, False))
