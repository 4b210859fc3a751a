"""BVH reader: a file to a :class:`~hands_data.domain.motion.Motion` in metres.

:mod:`~hands_data.io.bvh.parser` reads the file, :mod:`~hands_data.io.bvh.formats` settles
its unit, up axis and actor; here the channel values become local rotations and translations
(with the root convention). ``docs/bvh.md`` describes the accepted grammar, unit and up-axis
detection, the root convention, lenient mode and errors.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import (
    UNIT_TO_METRES,
    RootConvention,
    SourceUnit,
    frame_period_ns_from_seconds,
)
from hands_data.domain.motion import EndSite, Motion
from hands_data.errors import HandsDataWarning
from hands_data.io.bvh.formats import _rest_points, _source_unit, _split_actor, _up_axis
from hands_data.io.bvh.parser import (
    _channel_layout,
    _ChannelLayout,
    _check_allocation,
    _read_bytes,
    _read_frames,
    _read_hierarchy,
    _read_motion_header,
    _site_arrays,
)
from hands_data.kinematics.rotations import euler_channels_to_rotmat

__all__ = ["read_bvh"]


def _still_channels(vt: NDArray[np.float64]) -> NDArray[np.bool_]:
    """``(C,)``: whether each channel ``vt`` ``(C, F)`` holds one value on every frame (the
    first, middle and last frames are compared first, so a moving channel costs nothing); none
    without frames."""
    n = vt.shape[1]
    if n == 0:
        return np.zeros(vt.shape[0], dtype=bool)
    first = vt[:, 0]
    cand = np.flatnonzero((first == vt[:, n - 1]) & (first == vt[:, n // 2]))
    still = np.zeros(vt.shape[0], dtype=bool)
    if cand.size:
        still[cand] = (vt[cand] == vt[cand, :1]).all(axis=1)
    return still


def _local_transforms(
    vals: NDArray[np.float64], layout: _ChannelLayout, offsets: NDArray[np.float64],
    parents: NDArray[np.intp], scale: float, root_convention: RootConvention,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Component-major local rotations ``(J, 3, 3, F)`` and translations ``(J, 3, F)`` (metres).

    Each joint's rotation comes from its three angle channels (intrinsic, as BVH lists them),
    whose sines and cosines are computed once per channel: over the frames, or once for a
    channel that holds one value throughout (an end effector, an axis that does not move).
    """
    n_joints, n_frames = offsets.shape[0], vals.shape[0]
    rot_cols, pos_cols = layout.rot_cols, layout.pos_cols
    vt = np.ascontiguousarray(vals.T)  # (C, F): no copy for the parser's channel-major values
    still = _still_channels(vt)
    rot = np.empty((n_joints, 3, 3, n_frames))
    for j in range(n_joints):
        if rot_cols[j, 0] < 0:
            rot[j] = np.eye(3)[:, :, None]
            continue
        angles = [0.0 if c < 0 else float(vt[c, 0]) if still[c] else vt[c] for c in rot_cols[j].tolist()]
        euler_channels_to_rotmat(angles, layout.orders[j], rot[j], extrinsic=False)

    trans = np.empty((n_joints, 3, n_frames))
    trans[:] = (offsets * scale)[:, :, None]
    root_add = root_convention == "channels+offset"
    for a in range(3):
        js = np.flatnonzero(pos_cols[:, a] >= 0)
        if js.size == 0:
            continue
        trans[js, a] = vt[pos_cols[js, a]] * scale
        if root_add:
            roots = js[parents[js] < 0]
            trans[roots, a] += offsets[roots, a][:, None] * scale
    return rot, trans


def read_bvh(
    path: str | os.PathLike[str],
    *,
    unit: SourceUnit = "auto",
    lenient: bool = False,
    root_convention: RootConvention = "channels",
    threads: int | None = None,
) -> Motion:
    """Read a BVH file into a :class:`Motion` (metres, local rotation matrices).

    ``unit``: ``"auto"`` detects m/cm/mm from the rest pose's size (``UNIT_THRESHOLDS``), or
    ``"m"|"cm"|"mm"``. ``root_convention``: ``"channels"`` (the root's position channels are
    its position, its OFFSET is ignored) or ``"channels+offset"`` (they are added).
    ``lenient``: accept a first joint written as ``JOINT``, a ``Frames:`` count that disagrees
    with the data, a truncated last frame line and non-UTF-8 (latin-1) names, each with a
    warning and a line in ``motion.notes``. ``threads``: parser threads for large files
    (default: the CPUs available that the load average leaves idle, 1 to 8).

    The result's ``local_rotations`` ``(F, J, 3, 3)`` and ``local_translations`` ``(F, J, 3)``
    are views of component-major buffers (``(J, 3, 3, F)`` and ``(J, 3, F)`` in memory: what
    ``fk`` and ``rotmat_to_unitquat`` read in place).

    Raises ``MissingSourceError`` when the file does not exist, ``BvhParseError`` naming the
    line (or frame) and what was expected for every malformed input, and ``UnitError`` when
    ``unit="auto"`` meets a skeleton of zero size.
    """
    p = Path(path)
    if unit != "auto" and unit not in UNIT_TO_METRES:
        raise ValueError(f"unit must be 'auto' or one of {sorted(UNIT_TO_METRES)}, got {unit!r}")
    if root_convention not in ("channels", "channels+offset"):
        raise ValueError(f"root_convention must be 'channels' or 'channels+offset', got {root_convention!r}")
    raw = _read_bytes(p)
    notes: list[str] = []

    def note(msg: str) -> None:  # what a lenient read accepted
        notes.append(msg)
        warnings.warn(f"{p}: {msg}", HandsDataWarning, stacklevel=3)

    h, m, motion_line = _read_hierarchy(raw, p, lenient, note, notes)
    hd = _read_motion_header(raw, m, motion_line, p)
    joints = h.joints
    layout = _channel_layout(joints)
    vals = _read_frames(hd, layout.n_cols, p, lenient, note, threads)
    _check_allocation(p, hd, vals.shape[0], len(joints), len(raw))
    actor, names = _split_actor([jt.name for jt in joints])  # unique: checked while parsing

    parents = np.array([jt.parent for jt in joints], dtype=np.intp)
    offsets = np.array([jt.offset for jt in joints], dtype=np.float64).reshape(len(joints), 3)
    rest = _rest_points(parents, offsets, *_site_arrays(h))
    extent = float(np.max(np.ptp(rest, axis=0))) if rest.size else 0.0
    src_unit = _source_unit(unit, p, extent, parents, offsets, h, layout, vals, notes)
    scale = UNIT_TO_METRES[src_unit]
    rot_cm, trans_cm = _local_transforms(vals, layout, offsets, parents, scale, root_convention)
    rot_jm, trans_jm = rot_cm.transpose(0, 3, 1, 2), trans_cm.transpose(0, 2, 1)  # (J, F, ...) views
    up = _up_axis(parents, rot_jm, trans_jm, rest, offsets, layout, extent, scale, notes)
    end_sites = tuple(
        EndSite(parent=s.parent, offset=(s.offset[0] * scale, s.offset[1] * scale, s.offset[2] * scale), name=s.name)
        for s in h.sites
    )
    return Motion(
        joint_names=tuple(names),
        parents=parents,
        offsets=offsets * scale,
        local_rotations=rot_jm.transpose(1, 0, 2, 3),
        local_translations=trans_jm.transpose(1, 0, 2),
        frame_period_ns=frame_period_ns_from_seconds(hd.frame_time_s),
        channels=tuple(jt.channels for jt in joints),
        end_sites=end_sites,
        actor=actor,
        source=p,
        source_unit=src_unit,
        unit_detected=unit == "auto",
        root_convention=root_convention,
        up_axis=up,
        notes=notes,
    )
