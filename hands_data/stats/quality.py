"""Mocap quality: takes without frames, non-finite values, which degrees of freedom move, bone-length constancy,
joint-speed jumps, interpenetrating actors, and the takes' sync; each take gets a short list of
findings.

Every check reads the converted frames (world positions, local rotations) and compares with
:class:`QualityThresholds`; ``docs/stats.md`` gives the reasons for each default.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.domain.records import SkeletonProfile
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import DatasetError
from hands_data.kinematics.rotations import rotmat_to_euler, unitquat_to_rotmat
from hands_data.store.dataset import Dataset

from ._frames import ActorFrames, read_actor, role_indices, take_entries
from .sync import sync_quality

__all__ = [
    "CHECKS",
    "ActorScan",
    "QualityScan",
    "QualityThresholds",
    "TakeScan",
    "bone_lengths",
    "build_quality",
    "core_distance",
    "dof_motion",
    "findings_by_take",
    "quality_findings",
    "quality_scan",
    "scan_actor",
    "scan_take",
    "take_quality",
]

#: The checks a finding can come from.
CHECKS = ("sync", "no-frames", "non-finite", "frozen-joint", "bone-length", "jump", "interpenetration")
#: A joint whose local rotation changes by less than this (every quaternion component, over the
#: whole take) holds one value: a tracked joint's jitter changes it by far more, float32
#: rounding of a held value by far less.
_CONSTANT_QUAT = 1e-6
#: Frames per block where a check builds per-frame pair tables.
_BLOCK = 4096


@dataclass(frozen=True)
class QualityThresholds:
    """When a quality check reports a finding (defaults and their reasons: ``docs/stats.md``).

    ``moving_deg`` / ``moving_m``: a rotation / translation DoF *moves* in a take when its
    range over the take exceeds this (degrees / metres).
    ``frozen_share``, ``frozen_min_takes``: a joint whose rotation holds one value for a whole
    take is *frozen* when it varies in at least ``frozen_share`` of at least
    ``frozen_min_takes`` other takes of the same role.
    ``bone_abs_m``, ``bone_rel``: a bone's length may range over the take by
    ``max(bone_abs_m, bone_rel * mean length)``.
    ``max_speed_m_s``: a joint faster than this between two frames has *jumped*.
    ``min_core_distance_m``: the centre lines of two actors' trunks and heads (pelvis to
    head, through the spine) closer than this interpenetrate.
    ``max_drift_ppm``: an audio clock drift beyond this is implausible for a recorder.
    """

    moving_deg: float = 1.0
    moving_m: float = 0.01
    frozen_share: float = 0.8
    frozen_min_takes: int = 3
    bone_abs_m: float = 0.005
    bone_rel: float = 0.02
    max_speed_m_s: float = 10.0
    min_core_distance_m: float = 0.15
    max_drift_ppm: float = 200.0


@dataclass
class ActorScan:
    """The quality measurements of one actor of one take (see :func:`scan_actor`).

    ``constant`` ``(J,)``: the joint's local rotation holds one value for the whole take.
    ``dof_range``: range over the take of each profile DoF present (deg or m).
    ``bone_*`` ``(B,)``: per bone (a joint with a parent, named after the joint): its parent,
    mean length, sd, range (m) and whether it changes length beyond the threshold;
    ``bone_bad_frames``: frames where a stretched bone is off its median length by more than
    half its allowed range. ``jump_frames``: frames some joint reached faster than the speed
    limit; ``jump_joints``: how many joints did so in some frame. ``nonfinite``: per quantity
    (``positions``, ``rotations``) holding a NaN or an infinity, the joints that do and the
    frames where one does; the other measurements skip the frames with any non-finite value.
    Without a frame left (a take without frames, or none finite) nothing is measured:
    ``dof_range`` is empty, the bone values NaN, no joint constant; ``max_speed`` is NaN
    without two neighbouring finite frames.
    """

    take_id: str
    actor: str
    role: str
    frames: int
    names: tuple[str, ...]
    constant: NDArray[np.bool_]
    dof_range: dict[tuple[str, str], float]
    bone: list[str]
    bone_parent: list[str]
    bone_mean: NDArray[np.float64]
    bone_sd: NDArray[np.float64]
    bone_range: NDArray[np.float64]
    bone_stretched: NDArray[np.bool_]
    bone_bad_frames: NDArray[np.int64]
    max_speed: float
    max_speed_joint: str
    jump_frames: NDArray[np.int64]
    jump_joints: int = 0
    nonfinite: dict[str, tuple[tuple[str, ...], NDArray[np.int64]]] = field(default_factory=dict)


@dataclass
class TakeScan:
    """The quality measurements of one take: its actors and how close their trunks come."""

    take_id: str
    actors: list[ActorScan]
    min_core_distance: float | None = None
    close_frames: NDArray[np.int64] = field(default_factory=lambda: np.empty(0, np.int64))


def _euler_order(axes: Sequence[str]) -> str:
    """The intrinsic Euler order whose leading angles are a joint's free axes (in order)."""
    return "".join(axes) + "".join(a for a in "XYZ" if a not in axes)


def _ranges(values: NDArray[np.floating], period: float | None) -> NDArray[np.float64]:
    """Range over frames (axis 0) of each column; angles (``period``) are unwrapped first
    where their plain range exceeds half a period (only there can a wrap hide in it)."""
    v = np.asarray(values)
    if not v.shape[0]:
        return np.zeros(v.shape[1:])
    r = np.ptp(v, axis=0).astype(np.float64)
    if period is not None:
        wide = r > period / 2
        if wide.any():
            r[wide] = np.ptp(np.unwrap(v[:, wide].astype(np.float64), period=period, axis=0), axis=0)
    return r


def _norm(v: NDArray[np.floating]) -> NDArray[np.floating]:
    """Euclidean norm over the last axis (float32 stays float32)."""
    return np.sqrt(np.einsum("...k,...k->...", v, v))


@dataclass(frozen=True)
class _DofPlan:
    """Where a skeleton's profile DoF are: translation joints, rotation joints by Euler order."""

    translation: list[tuple[int, str]]
    rotation: list[tuple[int, str, tuple[str, ...]]]
    by_order: dict[str, list[tuple[int, str, tuple[str, ...]]]]


_PLANS: dict[tuple[str, tuple[str, ...]], _DofPlan] = {}


def _dof_plan(names: tuple[str, ...], profile: SkeletonProfile) -> _DofPlan:
    key = (profile.name, names)
    plan = _PLANS.get(key)
    if plan is None:
        index = {n: i for i, n in enumerate(names)}
        tr: list[tuple[int, str]] = []
        rot: list[tuple[int, str, tuple[str, ...]]] = []
        for jp in profile.joints:
            i = index.get(jp.name)
            if i is None:
                continue
            if jp.translation_dof:
                tr.append((i, jp.name))
            if jp.rotation_axes:
                rot.append((i, jp.name, tuple(jp.rotation_axes)))
        by_order: dict[str, list[tuple[int, str, tuple[str, ...]]]] = {}
        for m in rot:
            by_order.setdefault(_euler_order(m[2]), []).append(m)
        plan = _PLANS.setdefault(key, _DofPlan(tr, rot, by_order))
    return plan


def _nonfinite(values: NDArray[np.floating], names: Sequence[str]
               ) -> tuple[NDArray[np.bool_], tuple[tuple[str, ...], NDArray[np.int64]] | None]:
    """``(F,)`` frames whose values ``(F, J, k)`` are all finite, and (when some are not) the
    joints and frames with a non-finite value."""
    bad = ~np.isfinite(values).all(axis=-1)  # (F, J)
    frames = bad.any(axis=1)
    if not frames.any():
        return ~frames, None
    joints = tuple(n for n, b in zip(names, bad.any(axis=0).tolist(), strict=True) if b)
    return ~frames, (joints, np.flatnonzero(frames).astype(np.int64))


def scan_actor(a: ActorFrames, th: QualityThresholds, *,
               profile: SkeletonProfile = CAPTURY69) -> ActorScan:
    """Measure one actor: non-finite values, constant joints, the range of each profile DoF,
    bone lengths and joint speeds (see :class:`ActorScan`)."""
    f, j = a.positions.shape[:2]
    ok_pos, bad_pos = _nonfinite(a.positions, a.names)
    ok_rot, bad_rot = _nonfinite(a.rotations, a.names)
    nonfinite = {q: v for q, v in (("positions", bad_pos), ("rotations", bad_rot)) if v is not None}
    keep = ok_pos & ok_rot  # the frames every other check measures
    if keep.all():
        pos, rot = a.positions, a.rotations
    else:
        pos, rot = a.positions[keep], a.rotations[keep]
    fk = pos.shape[0]
    # without a (finite) frame nothing is measured: no joint is known to hold still or to move
    constant = np.ptp(rot, axis=0).max(axis=-1) <= _CONSTANT_QUAT if fk else np.zeros(j, bool)

    plan = _dof_plan(a.names, profile)
    dof_range: dict[tuple[str, str], float] = {}
    if fk:
        for i, name in plan.translation:
            r = _ranges(pos[:, i], None)
            for k, ax in enumerate("XYZ"):
                dof_range[(name, f"{ax}position")] = float(r[k])
        for i, name, axes in plan.rotation:
            if constant[i]:
                for ax in axes:
                    dof_range[(name, f"{ax}rotation")] = 0.0
        for order, members in plan.by_order.items():
            moving = [m for m in members if not constant[m[0]]]
            if not moving:
                continue
            ang = rotmat_to_euler(unitquat_to_rotmat(rot[:, [m[0] for m in moving]]), order, extrinsic=False)
            r = _ranges(ang, 360.0)
            for k, (_, name, axes) in enumerate(moving):
                for m, ax in enumerate(axes):
                    dof_range[(name, f"{ax}rotation")] = float(r[k, m])

    child = np.flatnonzero(a.parents >= 0)
    par = a.parents[child]
    # float32: its rounding (~0.1 um at 1 m) is far below every threshold
    length = _norm(pos[:, child] - pos[:, par])  # (F kept, bones)
    if fk:
        mean = length.mean(0, dtype=np.float64)
        sd = length.std(0, dtype=np.float64)
        rng = np.ptp(length, 0).astype(np.float64)
    else:
        mean = sd = rng = np.full(child.size, np.nan)
    allowed = np.maximum(th.bone_abs_m, th.bone_rel * mean)
    stretched = rng > allowed
    bad = np.empty(0, np.int64)
    if stretched.any():
        med = np.median(length[:, stretched], axis=0)
        bad = np.flatnonzero((np.abs(length[:, stretched] - med) > allowed[stretched] / 2).any(axis=1))
        if fk < f:
            bad = np.flatnonzero(keep)[bad]  # back to the take's frame numbers

    dt = np.float32(a.frame_period_ns / 1e9)
    max_speed, max_joint, jumps, jump_joints = float("nan"), "", np.empty(0, np.int64), 0
    if f > 1:
        with np.errstate(invalid="ignore", over="ignore"):  # inf - inf: NaN, skipped below
            speed = _norm(np.diff(a.positions, axis=0)) / dt  # (F-1, J); NaN next to a non-finite frame
        if nonfinite:
            speed = np.where(np.isfinite(speed), speed, -np.inf)
        k = int(np.argmax(speed))
        max_speed, max_joint = float(speed.flat[k]), a.names[k % j]
        if max_speed == -np.inf:  # no two neighbouring frames are finite
            max_speed, max_joint = float("nan"), ""
        fast = speed > th.max_speed_m_s
        jumps = np.flatnonzero(fast.any(axis=1)) + 1
        jump_joints = int(fast.any(axis=0).sum())
    return ActorScan(
        a.take_id, a.actor, a.role, f, a.names, constant, dof_range,
        [a.names[c] for c in child], [a.names[p] for p in par], mean, sd, rng, stretched,
        bad.astype(np.int64), max_speed, max_joint, jumps.astype(np.int64), jump_joints, nonfinite)


def _core_points(a: ActorFrames, profile: SkeletonProfile) -> NDArray[np.float32]:
    """``(F, P, 3)``: the joints from the pelvis up the spine to the head, and the midpoints
    between neighbours (a centre line sampled every few centimetres)."""
    pelvis = int(role_indices(a, "pelvis", profile=profile)[0])
    chain = [int(role_indices(a, "head", profile=profile)[0])]
    while chain[-1] != pelvis:
        parent = int(a.parents[chain[-1]])
        if parent < 0:
            raise DatasetError(f"{a.source}: the head role joint is not below the pelvis role joint")
        chain.append(parent)
    p = a.positions[:, chain]
    mids = 0.5 * (p[:, 1:] + p[:, :-1])
    return np.concatenate([p, mids], axis=1)


def core_distance(a: ActorFrames, b: ActorFrames, *,
                  profile: SkeletonProfile = CAPTURY69) -> NDArray[np.float64]:
    """``(F,)`` smallest distance per frame between two actors' trunk-and-head centre lines (m)."""
    pa, pb = _core_points(a, profile), _core_points(b, profile)
    n = min(pa.shape[0], pb.shape[0])
    out = np.empty(n)
    for s in range(0, n, _BLOCK):  # (block, P, P, 3) at a time: long takes stay small
        d = _norm(pa[s : s + _BLOCK, :, None] - pb[s : s + _BLOCK, None, :])
        out[s : s + _BLOCK] = d.reshape(d.shape[0], -1).min(axis=1)
    return out


def scan_take(actors: Sequence[ActorFrames], th: QualityThresholds, *,
              profile: SkeletonProfile = CAPTURY69) -> TakeScan:
    """Measure every actor of a take (:func:`scan_actor`) and, with two actors, how close
    their trunks come (:func:`core_distance`)."""
    scan = TakeScan(actors[0].take_id if actors else "", [scan_actor(a, th, profile=profile) for a in actors])
    if len(actors) == 2:
        with np.errstate(invalid="ignore", over="ignore"):  # non-finite frames give NaN, skipped
            d = core_distance(actors[0], actors[1], profile=profile)
        finite = d[np.isfinite(d)]
        if finite.size:
            scan.min_core_distance = float(finite.min())
            scan.close_frames = np.flatnonzero(d < th.min_core_distance_m).astype(np.int64)
    return scan


@dataclass
class QualityScan:
    """Every quality table of a dataset (each a pandas DataFrame; see the functions of the
    same names): ``dof_motion``, ``bone_lengths``, ``take_quality``, ``findings``."""

    dof_motion: pd.DataFrame
    bone_lengths: pd.DataFrame
    take_quality: pd.DataFrame
    findings: pd.DataFrame
    thresholds: QualityThresholds


def _frames_text(frames: NDArray[np.int64]) -> str:
    if frames.size == 0:
        return ""
    runs = np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1)
    parts = [f"{r[0]}" if r.size == 1 else f"{r[0]}-{r[-1]}" for r in runs[:3]]
    return ", ".join(parts) + (f" and {len(runs) - 3} more runs" if len(runs) > 3 else "")


def _joints_text(joints: Sequence[str], of: int) -> str:
    """``joints`` in a few words: every one of them, or the first few and how many more."""
    if len(joints) == of and of > 1:
        return f"all {of} joints"
    if len(joints) <= 6:
        return ", ".join(joints)
    return f"{', '.join(joints[:5])} and {len(joints) - 5} more joints"


def _finding(take: str, check: str, actor: str, subject: str, value: float | None, unit: str,
             threshold: float | None, frames: NDArray[np.int64] | None, message: str) -> dict[str, object]:
    fr = frames if frames is not None else np.empty(0, np.int64)
    return {"take_id": take, "check": check, "actor": actor, "subject": subject, "value": value,
            "unit": unit, "threshold": threshold, "frames": int(fr.size),
            "first_frame": int(fr[0]) if fr.size else None, "message": message}


_FINDING_COLS = ("take_id", "check", "actor", "subject", "value", "unit", "threshold", "frames",
                 "first_frame", "message")


def _sync_findings(sync: pd.DataFrame, th: QualityThresholds) -> list[dict[str, object]]:
    out = []
    for r in sync.itertuples(index=False):
        if r.status == "failed":
            out.append(_finding(r.take_id, "sync", "", "failed", None, "", None, None,
                                f"audio-motion sync failed: {r.reason}"))
        elif r.status == "no-audio":
            out.append(_finding(r.take_id, "sync", "", "no-audio", None, "", None, None,
                                "no audio: speech and audio are not on the motion clock"))
        else:
            if r.verdict in ("poor", "offset-only"):
                res = r.max_residual_ms
                out.append(_finding(r.take_id, "sync", "", r.verdict,
                                    None if res is None or res != res else float(res), "ms", None, None,
                                    f"sync verdict {r.verdict}: {r.reason}"))
            drift = r.drift_ppm
            if drift is not None and drift == drift and abs(drift) > th.max_drift_ppm:
                out.append(_finding(r.take_id, "sync", "", "drift", float(drift), "ppm", th.max_drift_ppm, None,
                                    f"clock drift {drift:.0f} ppm beyond ±{th.max_drift_ppm:.0f} ppm: "
                                    "audio samples lost or added, or a wrong sample rate"))
    return out


def _bone_table(actors: Sequence[ActorScan]) -> pd.DataFrame:
    """Every actor's bones in one frame (``take_id, actor, bone, parent, mean_m, sd_m,
    range_m, rel_range, stretched``), built column-wise (tens of thousands of rows)."""
    n = [len(a.bone) for a in actors]
    cat = lambda xs: np.concatenate(xs) if xs else np.empty(0)  # noqa: E731
    mean, rng = cat([a.bone_mean for a in actors]), cat([a.bone_range for a in actors])
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(mean > 0, rng / np.where(mean > 0, mean, 1.0), np.nan)
    return pd.DataFrame({
        "take_id": pd.Categorical(np.repeat(np.array([a.take_id for a in actors], dtype=object), n)),
        "actor": pd.Categorical(np.repeat(np.array([a.actor for a in actors], dtype=object), n)),
        "bone": pd.Categorical([b for a in actors for b in a.bone]),
        "parent": pd.Categorical([b for a in actors for b in a.bone_parent]),
        "mean_m": mean, "sd_m": cat([a.bone_sd for a in actors]), "range_m": rng, "rel_range": rel,
        "stretched": cat([a.bone_stretched for a in actors]).astype(bool),
    })


def _build(scans: Sequence[TakeScan], sync: pd.DataFrame, th: QualityThresholds,
           profile: SkeletonProfile) -> QualityScan:
    actors = [a for s in scans for a in s.actors]
    # --- DoF motion per role
    dof_rows = []
    for role in sorted({a.role for a in actors}):
        mine = [a for a in actors if a.role == role]
        for jp in profile.joints:
            dofs = ([f"{ax}position" for ax in "XYZ"][: jp.translation_dof]
                    + [f"{ax}rotation" for ax in jp.rotation_axes])
            for dof in dofs:
                vals = np.array([a.dof_range[(jp.name, dof)] for a in mine if (jp.name, dof) in a.dof_range])
                limit = th.moving_m if dof.endswith("position") else th.moving_deg
                dof_rows.append({
                    "role": role, "joint": jp.name, "dof": dof, "unit": "m" if dof.endswith("position") else "deg",
                    "takes": int(vals.size), "moving_takes": int((vals > limit).sum()),
                    "moving_share": float((vals > limit).mean()) if vals.size else np.nan,
                    "median_range": float(np.median(vals)) if vals.size else np.nan,
                    "max_range": float(vals.max()) if vals.size else np.nan,
                })
    dof_motion = pd.DataFrame(dof_rows)

    # --- frozen joints: constant here, varying in most other takes of the role
    varying: dict[tuple[str, str], list[bool]] = {}
    for a in actors:
        for n, c in zip(a.names, a.constant.tolist(), strict=True):
            varying.setdefault((a.role, n), []).append(not c)
    rotating = {jp.name for jp in profile.joints if jp.rotation_axes}

    findings = _sync_findings(sync, th)
    tq_rows = []
    for s in scans:
        if s.actors and not any(a.frames for a in s.actors):
            findings.append(_finding(s.take_id, "no-frames", "", "", None, "frames", None, None,
                                     "the take has no frames: none of its motion can be measured"))
        for a in s.actors:
            frozen = []
            for n, c in zip(a.names, a.constant.tolist(), strict=True):
                if not c or n not in rotating:
                    continue
                others = varying[(a.role, n)]
                n_other = len(others) - 1
                n_vary = sum(others)  # this take is constant, so it adds nothing here
                if n_other >= th.frozen_min_takes and n_vary >= th.frozen_share * n_other:
                    frozen.append((n, n_vary, n_other))
            if frozen:
                names = ", ".join(n for n, _, _ in frozen)
                n0, v0, o0 = frozen[0]
                findings.append(_finding(
                    s.take_id, "frozen-joint", a.actor, names, float(len(frozen)), "joints", None, None,
                    f"{a.actor}: {names} hold{'s' if len(frozen) == 1 else ''} one rotation for the whole take "
                    f"({n0} varies in {v0} of {o0} other {a.role} takes)"))
            for quantity, (joints, frames) in a.nonfinite.items():
                shown = _joints_text(joints, len(a.names))
                findings.append(_finding(
                    s.take_id, "non-finite", a.actor, shown, float(len(joints)), "joints", None, frames,
                    f"{a.actor}: {quantity} of {shown} not finite (NaN or infinite) in {frames.size} of "
                    f"{a.frames} frames ({_frames_text(frames)}); the other checks skip those frames"))
            bad = np.flatnonzero(a.bone_stretched)
            measured = np.isfinite(a.bone_range)
            worst = int(np.argmax(np.where(measured, a.bone_range, -np.inf))) if measured.any() else None
            if bad.size:
                w = int(bad[np.argmax(a.bone_range[bad])])
                mean, rng = float(a.bone_mean[w]), float(a.bone_range[w])
                findings.append(_finding(
                    s.take_id, "bone-length", a.actor, a.bone[w], rng, "m",
                    float(max(th.bone_abs_m, th.bone_rel * mean)), a.bone_bad_frames,
                    f"{a.actor}: bone {a.bone_parent[w]}->{a.bone[w]} ranges {rng * 100:.1f} cm "
                    + (f"({rng / mean:.0%} of {mean * 100:.1f} cm)" if mean > 0 else "")
                    + (f" and {bad.size - 1} more bones" if bad.size > 1 else "")
                    + f", frames {_frames_text(a.bone_bad_frames)}"))
            if a.jump_frames.size:
                findings.append(_finding(
                    s.take_id, "jump", a.actor, a.max_speed_joint, a.max_speed, "m/s", th.max_speed_m_s,
                    a.jump_frames,
                    f"{a.actor}: {a.max_speed_joint} moves {a.max_speed:.1f} m/s (above "
                    f"{th.max_speed_m_s:g} m/s"
                    + (f"; {a.jump_joints} joints do" if a.jump_joints > 1 else "")
                    + f") at frames {_frames_text(a.jump_frames)}"))
            moving = sum(1 for (jn, dof), r in a.dof_range.items()
                         if r > (th.moving_m if dof.endswith("position") else th.moving_deg))
            tq_rows.append({
                "take_id": s.take_id, "actor": a.actor, "role": a.role, "frames": a.frames,
                "dof": len(a.dof_range), "moving_dof": moving,
                "constant_joints": int(sum(c for n, c in zip(a.names, a.constant.tolist(), strict=True)
                                           if n in rotating)),
                "frozen_joints": len(frozen),
                "worst_bone": a.bone[worst] if worst is not None else "",
                "bone_range_m": float(a.bone_range[worst]) if worst is not None else np.nan,
                "stretched_bones": int(bad.size),
                "max_speed_m_s": a.max_speed, "max_speed_joint": a.max_speed_joint,
                "jump_frames": int(a.jump_frames.size),
                "min_core_distance_m": s.min_core_distance if s.min_core_distance is not None else np.nan,
                "close_frames": int(s.close_frames.size),
            })
        if s.close_frames.size and s.min_core_distance is not None:  # set together
            findings.append(_finding(
                s.take_id, "interpenetration", "+".join(a.actor for a in s.actors), "trunks",
                s.min_core_distance, "m", th.min_core_distance_m, s.close_frames,
                f"trunks {s.min_core_distance * 100:.0f} cm apart (under "
                f"{th.min_core_distance_m * 100:.0f} cm) at frames {_frames_text(s.close_frames)}"))
    bone_df = _bone_table(actors)
    order = {c: k for k, c in enumerate(CHECKS)}
    fdf = pd.DataFrame(findings, columns=list(_FINDING_COLS))
    if len(fdf):
        fdf = (fdf.assign(_o=fdf["check"].map(order)).sort_values(["take_id", "_o", "actor"], kind="stable")
               .drop(columns="_o").reset_index(drop=True))
    fdf = fdf.astype({"value": "float64", "threshold": "float64", "first_frame": "Int64"})
    return QualityScan(dof_motion=dof_motion, bone_lengths=bone_df, take_quality=pd.DataFrame(tq_rows),
                       findings=fdf, thresholds=th)


def quality_scan(ds: Dataset, thresholds: QualityThresholds | None = None, *,
                 progress: Callable[[int, int], None] | None = None,
                 profile: SkeletonProfile = CAPTURY69) -> QualityScan:
    """Read every take's frames once and run every quality check (see :class:`QualityScan`).

    ``progress(done, total)`` is called after each take.
    """
    th = thresholds or QualityThresholds()
    entries = take_entries(ds)
    scans = []
    for k, e in enumerate(entries.values()):
        actors = [read_actor(ds, e, a) for a in e.take.actors]
        scans.append(scan_take(actors, th, profile=profile))
        if progress is not None:
            progress(k + 1, len(entries))
    return build_quality(scans, sync_quality(ds), th, profile=profile)


def build_quality(scans: Sequence[TakeScan], sync: pd.DataFrame, thresholds: QualityThresholds, *,
                  profile: SkeletonProfile = CAPTURY69) -> QualityScan:
    """The quality tables from per-take scans (:func:`scan_take`) and the sync table."""
    return _build(scans, sync, thresholds, profile)


def dof_motion(ds: Dataset, thresholds: QualityThresholds | None = None) -> pd.DataFrame:
    """Which of the profile's DoF move: one row per (``role``, ``joint``, ``dof``) with
    ``unit`` (deg, m), ``takes``, ``moving_takes`` (range above the threshold),
    ``moving_share``, ``median_range`` and ``max_range`` over the role's takes."""
    return quality_scan(ds, thresholds).dof_motion


def bone_lengths(ds: Dataset, thresholds: QualityThresholds | None = None) -> pd.DataFrame:
    """Bone-length constancy: one row per (``take_id``, ``actor``, ``bone``) with ``parent``,
    ``mean_m``, ``sd_m``, ``range_m``, ``rel_range`` and ``stretched``."""
    return quality_scan(ds, thresholds).bone_lengths


def take_quality(ds: Dataset, thresholds: QualityThresholds | None = None) -> pd.DataFrame:
    """One row per (take, actor): moving DoF, constant and frozen joints, the worst bone,
    the largest joint speed and the jump frames, and how close the two actors' trunks come."""
    return quality_scan(ds, thresholds).take_quality


def quality_findings(ds: Dataset, thresholds: QualityThresholds | None = None) -> pd.DataFrame:
    """Every finding, one row each: ``take_id``, ``check`` (one of :data:`CHECKS`), ``actor``,
    ``subject`` (joint, bone, verdict), ``value``, ``unit``, ``threshold``, ``frames`` (how
    many), ``first_frame`` and a one-line ``message``; sorted by take and check."""
    return quality_scan(ds, thresholds).findings


def findings_by_take(findings: pd.DataFrame) -> dict[str, list[str]]:
    """Each take's findings as short lines (``check: message``), takes in table order."""
    out: dict[str, list[str]] = {}
    for r in findings.itertuples(index=False):
        out.setdefault(r.take_id, []).append(f"{r.check}: {r.message}")
    return out
