"""What a BVH file leaves unsaid: its length unit, its up axis and its actor's name prefix.

BVH records none of them. The unit is detected from the size of the rest pose
(``UNIT_THRESHOLDS``); the up axis from the posed body (the mean directions of the pelvis'
subtrees, Y when that is not clear), checked against the spine over the legs and against the
rest pose's root-to-pelvis offset (iClone's Z-up rest pose); a namespace prefix common to every
joint (``Dan:Hips``) is split off as the actor. An unsure answer leaves a line in the motion's
notes. ``docs/bvh.md`` describes the heuristics.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import UNIT_TO_METRES, LengthUnit, SourceUnit
from hands_data.errors import UnitError
from hands_data.io.bvh.parser import _ChannelLayout, _Hierarchy, _site_arrays
from hands_data.kinematics.fk import fk

__all__ = ["UNIT_THRESHOLDS", "detect_unit", "detect_up_axis"]

#: Unit detection from the largest extent ``E`` of the rest pose (joints and End Sites, in file
#: units): ``E < 5`` is metres, ``5 <= E < 500`` centimetres, ``E >= 500`` millimetres. A human
#: is 1-2.5 m tall or wide, so the three ranges do not overlap for a whole body; a hand alone
#: (~0.2 m) is ambiguous (200 mm reads as centimetres), see ``docs/bvh.md``.
UNIT_THRESHOLDS: tuple[tuple[float, LengthUnit], ...] = ((5.0, "m"), (500.0, "cm"), (math.inf, "mm"))
#: Rest-pose sizes (metres) a whole human body has; outside it the detection is noted as unsure.
_HUMAN_EXTENT_M = (0.8, 3.0)


# ---------------------------------------------------------------------------------------------
# units
# ---------------------------------------------------------------------------------------------
def _rest_points(parents: NDArray[np.intp], offsets: NDArray[np.float64],
                 site_parents: NDArray[np.intp], site_offsets: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(J + S, 3)`` rest-pose positions (identity rotations) of joints then End Sites."""
    pos = np.zeros_like(offsets)
    for j in range(parents.shape[0]):  # file order: parents come first
        p = parents[j]
        pos[j] = offsets[j] + (pos[p] if p >= 0 else 0.0)
    sites = pos[site_parents] + site_offsets if site_parents.size else np.zeros((0, 3))
    return np.concatenate([pos, sites], axis=0)


def detect_unit(extent: float) -> LengthUnit:
    """The length unit of a skeleton whose rest pose spans ``extent`` file units (see ``UNIT_THRESHOLDS``).

    Raises ``UnitError`` for a zero or non-finite extent.
    """
    if not math.isfinite(extent) or extent <= 0:
        raise UnitError(f"cannot detect the unit of a skeleton of extent {extent!r}: pass unit=")
    for limit, unit in UNIT_THRESHOLDS:
        if extent < limit:
            return unit
    return "mm"


def _source_unit(
    unit: SourceUnit, p: Path, extent: float, parents: NDArray[np.intp], offsets: NDArray[np.float64],
    h: _Hierarchy, layout: _ChannelLayout, vals: NDArray[np.float64], notes: list[str],
) -> LengthUnit:
    """The file's length unit: ``unit``, or detected from the rest pose's size."""
    if unit != "auto":
        return unit
    pos_cols = layout.pos_cols
    if extent == 0.0 and vals.shape[0] and np.any(pos_cols[1:] >= 0):
        # zero offsets with the translations in the channels: size the first frame instead
        first = offsets.copy()
        for j in range(1, offsets.shape[0]):
            for a in range(3):
                if pos_cols[j, a] >= 0:
                    first[j, a] = vals[0, pos_cols[j, a]]
        site_par, site_off = _site_arrays(h)
        extent = float(np.max(np.ptp(_rest_points(parents, first, site_par, site_off), axis=0)))
    try:
        src_unit = detect_unit(extent)
    except UnitError as e:
        raise UnitError(f"{p}: {e}", path=p) from None
    size_m = extent * UNIT_TO_METRES[src_unit]
    if not _HUMAN_EXTENT_M[0] <= size_m <= _HUMAN_EXTENT_M[1]:
        notes.append(
            f"unit detected as {src_unit!r} from a rest pose {extent:g} {src_unit} across "
            f"({size_m:.3g} m, not a whole human body): ambiguous, pass unit= to be sure"
        )
    return src_unit


# ---------------------------------------------------------------------------------------------
# up axis
# ---------------------------------------------------------------------------------------------
def _up_scores(points: NDArray[np.float64], parents: NDArray[np.intp]) -> NDArray[np.float64]:
    """``(3,)`` per-axis score of being "up" for posed joint positions ``(..., J, 3)``."""
    n = parents.shape[0]
    pts = points.reshape(-1, n, 3)
    kids: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(j)
    hub = next((j for j in range(n) if len(kids[j]) >= 2), None)
    if hub is None:  # a single chain: its mean direction
        return np.abs((pts - pts[:, :1]).mean(axis=1)).sum(axis=0)
    owner = np.full(n, -1, dtype=np.intp)
    for k, c in enumerate(kids[hub]):
        owner[c] = k
    for j in range(n):  # parents precede children in file order
        if owner[j] < 0 and parents[j] >= 0 and owner[parents[j]] >= 0:
            owner[j] = owner[parents[j]]
    score = np.zeros(3)
    for k in range(len(kids[hub])):
        members = np.flatnonzero(owner == k)
        score += np.abs((pts[:, members] - pts[:, hub : hub + 1]).mean(axis=1)).sum(axis=0)
    return score


def detect_up_axis(points: NDArray[np.float64], parents: NDArray[np.intp]) -> str | None:
    """The up axis (``"X"|"Y"|"Z"``) of a posed body, or ``None`` when it is not clear.

    ``points``: ``(J, 3)`` or ``(K, J, 3)`` joint positions (K poses), joints in an order where
    parents come first. The body branches at its first joint with several children (the
    pelvis): legs point down, the spine up, and the arms, on both sides, cancel sideways; so
    the axis along which the mean directions of that joint's subtrees are longest is up. It
    is "clear" when that axis scores at least ``1.5`` times the next one.
    """
    score = _up_scores(np.asarray(points, dtype=np.float64), np.asarray(parents, dtype=np.intp))
    second, best = np.sort(score)[-2:]
    if not best > 0 or best < 1.5 * second:
        return None
    return "XYZ"[int(np.argmax(score))]


def _spine_over_legs_up(points: NDArray[np.float64], parents: NDArray[np.intp]) -> str | None:
    """The up axis from the spine against the legs, or ``None`` when that is not clear.

    ``points``: ``(K, J, 3)`` poses. At the first joint with several children (the pelvis) the
    subtree of most joints is the spine (with the arms), the others are the legs; the signed
    mean direction of the spine minus that of the legs points up whether the body stands or
    sits (a seated body's thighs point forward as much as its shins point down, which leaves
    :func:`detect_up_axis`, scoring every subtree by its length, undecided). "Clear": the axis
    scores at least ``1.5`` times the next one.
    """
    n = parents.shape[0]
    pts = points.reshape(-1, n, 3)
    n_kids = np.bincount(parents[parents >= 0], minlength=n)
    hubs = np.flatnonzero(n_kids >= 2)
    if hubs.size == 0:
        return None
    hub = int(hubs[0])
    owner = np.full(n, -1, dtype=np.intp)
    for k, c in enumerate(np.flatnonzero(parents == hub)):
        owner[c] = k
    for j in range(n):  # parents precede children in file order
        if owner[j] < 0 and parents[j] >= 0 and owner[parents[j]] >= 0:
            owner[j] = owner[parents[j]]
    groups = [np.flatnonzero(owner == k) for k in range(int(n_kids[hub]))]
    dirs = np.array([(pts[:, g] - pts[:, hub : hub + 1]).mean(axis=(0, 1)) for g in groups])
    spine = int(np.argmax([len(g) for g in groups]))
    score = np.abs(dirs[spine] - np.delete(dirs, spine, axis=0).mean(axis=0))
    second, best = np.sort(score)[-2:]
    if not best > 0 or best < 1.5 * second:
        return None
    return "XYZ"[int(np.argmax(score))]


def _rest_frame_up(parents: NDArray[np.intp], offsets: NDArray[np.float64],
                   pos_cols: NDArray[np.intp], extent: float) -> str | None:
    """The axis of the root-to-pelvis rest offset when it alone lifts the body (iClone's Z)."""
    n = parents.shape[0]
    n_kids = np.bincount(parents[parents >= 0], minlength=n)
    hubs = np.flatnonzero(n_kids >= 2)
    if hubs.size == 0 or parents[hubs[0]] < 0 or np.any(offsets[0] != 0):
        return None
    lift = np.zeros(3)
    j = int(hubs[0])
    while parents[j] >= 0:
        if np.any(pos_cols[j] >= 0):  # channels replace this offset: it says nothing
            return None
        lift += offsets[j]
        j = int(parents[j])
    norm = float(np.linalg.norm(lift))
    a = int(np.argmax(np.abs(lift)))
    if norm > 0.25 * extent and abs(lift[a]) > 0.9 * norm:
        return "XYZ"[a]
    return None


def _up_axis(
    parents: NDArray[np.intp], rot_jm: NDArray[np.float64], trans_jm: NDArray[np.float64],
    rest: NDArray[np.float64], offsets: NDArray[np.float64], layout: _ChannelLayout,
    extent: float, scale: float, notes: list[str],
) -> str:
    """The up axis of the posed body (the world the motion lives in), else of the rest pose."""
    n_joints, n_frames = rot_jm.shape[0], rot_jm.shape[1]
    n_kids = np.bincount(parents[parents >= 0], minlength=n_joints)
    hub_kids = next((int(k) for k in n_kids if k >= 2), 0)
    if not 2 <= hub_kids <= 4:
        notes.append(
            f"the skeleton's first branching joint has {hub_kids} children, not a pelvis' 2-4 "
            "(legs and spine; a hand-only skeleton?): up axis not detected, Y assumed"
        )
        return "Y"
    if n_frames:
        sample = np.unique(np.array([0, n_frames // 2, n_frames - 1]))
        posed = fk(parents, rot_jm[:, sample].transpose(1, 0, 2, 3),
                   trans_jm[:, sample].transpose(1, 0, 2))[1]
    else:
        posed = rest[None, :n_joints] * scale
    found = detect_up_axis(posed, parents)
    up = found or "Y"
    # a seated body leaves the first check undecided; the spine against the legs may confirm Y
    if found is None and _spine_over_legs_up(posed, parents) != "Y":
        notes.append("up axis not clear from the pose, Y assumed")
    rest_up = _rest_frame_up(parents, offsets, layout.pos_cols, extent)
    if rest_up is not None and rest_up != up and n_frames:
        notes.append(
            f"the rest pose is {rest_up}-up (root-to-pelvis offset along {rest_up}) but the "
            f"root's rotation channels pose the body {up}-up: up_axis records {up!r}"
        )
    return up


# ---------------------------------------------------------------------------------------------
# names
# ---------------------------------------------------------------------------------------------
def _split_actor(names: list[str]) -> tuple[str | None, list[str]]:
    """Split a namespace prefix common to every joint (``Dan:Hips`` -> ``Dan``, ``Hips``)."""
    if not names or any(":" not in n for n in names):
        return None, names
    prefixes = {n.rpartition(":")[0] for n in names}
    if len(prefixes) != 1:
        return None, names
    actor = prefixes.pop()
    if not actor:
        return None, names
    return actor, [n[len(actor) + 1:] for n in names]
