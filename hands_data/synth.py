"""A deterministic generator of synthetic, Captury-like 3HANDS export folders.

The real 3HANDS files are not public; this module writes folders with the layout of
``docs/export-layout.md`` so that every reader, ``convert``, the sync and the analyses can be
tested, demonstrated and benchmarked. ``docs/synth.md`` says what is generated and how far it
is realistic.

* :func:`generate_session` writes a whole session (pairings x activities) to a folder.
* :func:`generate_take` makes one take in memory (motions, audio, holder, truth).
* :func:`generate_long_take` makes one long take (e.g. 300 s) for benchmarks.
* :func:`plan_take` makes only a take's timeline (cheap; for statistics of the timing).
* :func:`write_take` writes a take made by :func:`generate_take` into a folder.

Everything is seeded: the same arguments give byte-identical files, whatever the number of
worker processes. Lengths are metres, times seconds (integer nanoseconds for the frame
period); the motion clock is the master clock (frame ``f`` at ``f * frame_period_ns``); the
audio clock is ``audio_time = offset_s + (1 + drift_ppm * 1e-6) * motion_time``.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import importlib
import json
import os
import shutil
import wave
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal

from hands_data.conventions import CAPTURY_FRAME_PERIOD_NS, NS_PER_S
from hands_data.errors import ExportError, OutputExistsError
from hands_data.kinematics.fk import fk
from hands_data.kinematics.rotations import axis_angle_rotmat
from hands_data.motion import Motion
from hands_data.records import ACTIVITIES, Activity, SkeletonProfile, activity_by_id
from hands_data.skeleton_profile import CAPTURY69

__all__ = [
    "SYNTH_VERSION",
    "HANDOVER_DURATION_MEAN_S",
    "HANDOVER_DURATION_STD_S",
    "HANDOVER_DURATION_MIN_S",
    "ParticipantSpec",
    "SegmentTruth",
    "UtteranceTruth",
    "TakeTruth",
    "TakePlan",
    "PlannedHandover",
    "TakeResult",
    "TakeInfo",
    "SessionSummary",
    "draw_handover_durations",
    "participants_for",
    "plan_take",
    "generate_take",
    "generate_long_take",
    "write_take",
    "generate_session",
    "palm_positions",
]

#: Version of the generator; recorded in ``session.json`` and ``truth.json``. Bump it whenever
#: the same seed would give different files.
SYNTH_VERSION = "1.0.0"
GENERATOR_NAME = "hands-data synth"

#: Handover segment durations (robot hand starts moving .. back at rest), from the paper.
HANDOVER_DURATION_MEAN_S = 2.244
HANDOVER_DURATION_STD_S = 0.854
HANDOVER_DURATION_MIN_S = 0.8

Format = Literal["bvh", "fbx", "both"]
_FORMATS = ("bvh", "fbx", "both")
_ROLES = ("primary", "robot")

# body proportions ------------------------------------------------------------------------------
_PROFILE_HEIGHT_M = 1.75  # CAPTURY69's rest offsets are for a 1.75 m person
_HEIGHT_RANGE_M = (1.60, 1.90)

# claps -------------------------------------------------------------------------------------------
_CLAP_GAP_S = (0.4, 0.6)  # between successive claps of a triplet
_CLAP_OPEN_M = 0.22  # palm distance between claps
_CLAP_CLOSED_M = 0.03  # palm distance at a clap (two palm joint centres through the hands)

# motion range amplitudes (half the peak-to-peak extent of the main stroke), metres
_AMPLITUDE_M = {"small": 0.03, "medium": 0.10, "large": 0.25}
# per activity: main stroke axis, secondary axis (0.35 x amplitude) in the primary's body frame
# (x left, y up, z forward), stroke frequency in Hz
_STROKES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float], float]] = {
    "mount-mic": ((0, 1, 0), (1, 0, 0), 1.2),
    "sunscreen-face": ((1, 0, 0), (0, 1, 0), 1.5),
    "lotion-chest": ((1, 0, 0), (0, 1, 0), 0.9),
    "shampoo-hair": ((1, 0, 0), (0, 1, 0), 1.8),
    "wash-torso": ((0, 1, 0), (1, 0, 0), 0.6),
    "blow-dry-hair": ((0, 1, 0), (1, 0, 0), 0.5),
    "picture-low": ((0, 1, 0), (1, 0, 0), 0.6),
    "picture-high": ((0, 1, 0), (1, 0, 0), 0.6),
    "hammer-nail": ((0, 1, 0), (0, 0, 1), 2.0),
    "clean-window": ((1, 0, 0), (0, 1, 0), 0.8),
    "paint-wall-low": ((0, 1, 0), (1, 0, 0), 0.5),
    "paint-wall-high": ((0, 1, 0), (1, 0, 0), 0.5),
}
_DEFAULT_STROKE_HZ = {"small": 1.2, "medium": 0.9, "large": 0.5}

# what is said; syllable counts set the length of the sound
_PHRASES = {
    "ready": 2, "here you go": 3, "thank you": 2, "thanks": 1, "okay": 2, "got it": 2,
    "i'm done": 2, "can I have it back": 5, "here": 1, "done": 1, "let's start": 2,
}


# =================================================================================================
# public records
# =================================================================================================
@dataclass(frozen=True)
class ParticipantSpec:
    """One synthetic participant: body height and the scale applied to the profile's offsets."""

    participant_id: str
    height_m: float

    @property
    def scale(self) -> float:
        return self.height_m / _PROFILE_HEIGHT_M

    def to_dict(self) -> dict[str, object]:
        return {"participant_id": self.participant_id, "height_m": self.height_m, "scale": self.scale}


@dataclass(frozen=True)
class SegmentTruth:
    """One handover segment on the motion clock (frames and exact seconds).

    ``transfer_point_m``: world midpoint of the two palms at the transfer instant, metres.
    """

    segment: int
    kind: Literal["hand-over", "take-back"]
    repetition: int
    start_frame: int
    end_frame: int
    transfer_frame: int
    start_s: float
    end_s: float
    transfer_s: float
    transfer_point_m: tuple[float, float, float]

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def to_dict(self) -> dict[str, object]:
        return {
            "segment": self.segment, "kind": self.kind, "repetition": self.repetition,
            "start_frame": self.start_frame, "end_frame": self.end_frame,
            "transfer_frame": self.transfer_frame, "start_s": self.start_s, "end_s": self.end_s,
            "transfer_s": self.transfer_s, "transfer_point_m": list(self.transfer_point_m),
        }


@dataclass(frozen=True)
class UtteranceTruth:
    """One utterance: ``start_s``/``end_s`` on the AUDIO clock, as written to ``transcript.srt``
    (rounded to milliseconds); ``*_motion_s`` the same instants on the motion clock."""

    start_s: float
    end_s: float
    speaker: Literal["primary", "robot"]
    text: str
    start_motion_s: float
    end_motion_s: float

    def to_dict(self) -> dict[str, object]:
        return {
            "start_s": self.start_s, "end_s": self.end_s, "speaker": self.speaker,
            "text": self.text, "start_motion_s": self.start_motion_s,
            "end_motion_s": self.end_motion_s,
        }


@dataclass(frozen=True)
class TakeTruth:
    """Ground truth of one take, as written to ``truth.json`` (see ``docs/synth.md``)."""

    take_id: str
    pair: str
    activity_id: str
    primary_participant: str
    robot_participant: str
    frame_period_ns: int
    n_frames: int
    audio_rate: int
    audio_samples: int
    offset_s: float
    drift_ppm: float
    claps_motion_s: tuple[float, ...]
    claps_audio_s: tuple[float, ...]
    clap_rise_s: float
    segments: tuple[SegmentTruth, ...]
    utterances: tuple[UtteranceTruth, ...]
    seed: list[int]

    def motion_to_audio(self, t_motion: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Map motion-clock seconds to audio-clock seconds."""
        return self.offset_s + (1.0 + self.drift_ppm * 1e-6) * t_motion

    def to_dict(self) -> dict[str, object]:
        return {
            "take_id": self.take_id,
            "pair": self.pair,
            "activity_id": self.activity_id,
            "primary_participant": self.primary_participant,
            "robot_participant": self.robot_participant,
            "frame_period_ns": self.frame_period_ns,
            "n_frames": self.n_frames,
            "audio_rate": self.audio_rate,
            "audio_samples": self.audio_samples,
            "offset_s": self.offset_s,
            "drift_ppm": self.drift_ppm,
            "claps_motion_s": list(self.claps_motion_s),
            "claps_audio_s": list(self.claps_audio_s),
            "clap_rise_s": self.clap_rise_s,
            "segments": [s.to_dict() for s in self.segments],
            "utterances": [u.to_dict() for u in self.utterances],
            "generator": GENERATOR_NAME,
            "generator_version": SYNTH_VERSION,
            "seed": list(self.seed),
        }


@dataclass(frozen=True)
class PlannedHandover:
    kind: Literal["hand-over", "take-back"]
    repetition: int
    start: float
    transfer: float
    end: float
    dwell: float  # both hands still at the meeting point for [transfer - dwell/2, transfer + dwell/2]
    meet_jitter: tuple[float, float, float]  # body frame, metres


@dataclass(frozen=True)
class TakePlan:
    """The timeline of one take, on the motion clock (seconds); no motion or audio yet.

    ``right_keys``/``left_keys``: the primary's palm keyframes ``(time, place)`` with place one
    of ``side``, ``preclap``, ``act``, ``meet:<i>`` (``i`` indexes ``handovers``), joined by
    minimum-jerk moves; ``activity``: intervals in which the activity's oscillation is added.
    """

    activity_id: str
    t_end: float
    n_frames: int
    frame_period_ns: int
    claps: tuple[float, ...]
    clap_half_widths: tuple[float, ...]
    handovers: tuple[PlannedHandover, ...]
    activity: tuple[tuple[float, float], ...]
    right_keys: tuple[tuple[float, str], ...]
    left_keys: tuple[tuple[float, str], ...]
    primary_curl_keys: tuple[tuple[float, float], ...]
    robot_curl_keys: tuple[tuple[float, float], ...]
    utterances: tuple[tuple[float, float, str, str], ...]  # motion clock
    offset_s: float
    drift_ppm: float
    audio_tail_s: float

    def handover_durations(self) -> NDArray[np.float64]:
        return np.array([h.end - h.start for h in self.handovers])


@dataclass(eq=False)
class TakeResult:
    """One generated take in memory.

    ``motions``: ``{"primary": Motion, "robot": Motion}`` (metres, Captury-69, 25 Hz);
    ``audio``: ``(N,)`` int16 mono samples at ``truth.audio_rate``; ``holder``: ``(F,)`` str per
    frame (``"primary"``/``"robot"``); ``truth``: everything true about the take.
    """

    take_id: str
    pair: str
    activity_id: str
    motions: dict[str, Motion]
    audio: NDArray[np.int16] | None
    holder: NDArray[np.str_]
    truth: TakeTruth
    plan: TakePlan


@dataclass(frozen=True)
class TakeInfo:
    """One written take: ids, its folder and the files in it (paths under the session root)."""

    take_id: str
    pair: str
    activity_id: str
    folder: Path
    files: tuple[Path, ...]
    n_frames: int
    duration_s: float


@dataclass(frozen=True)
class SessionSummary:
    """What :func:`generate_session` wrote."""

    root: Path
    seed: int
    format: str
    participants: tuple[ParticipantSpec, ...]
    pairings: tuple[str, ...]
    takes: tuple[TakeInfo, ...]
    session_json: Path

    @property
    def take_ids(self) -> list[str]:
        return [t.take_id for t in self.takes]


# =================================================================================================
# small maths
# =================================================================================================
def _rot(axis: str, deg: NDArray[np.float64] | float) -> NDArray[np.float64]:
    return axis_angle_rotmat(axis, np.deg2rad(np.asarray(deg, dtype=np.float64)))


def _unit(v: NDArray[np.float64], eps: float = 1e-12) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, eps)


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.einsum("...i,...i->...", a, b)


def _minjerk(tau: NDArray[np.float64]) -> NDArray[np.float64]:
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def _keyed(t: NDArray[np.float64], key_t: Sequence[float], key_v: ArrayLike) -> NDArray[np.float64]:
    """Values at times ``t`` (F,) from keys ``(K,)`` / ``(K, D)``: minimum-jerk between
    consecutive keys (zero velocity at every key), held before the first and after the last."""
    kt = np.asarray(key_t, dtype=np.float64)
    kv = np.asarray(key_v, dtype=np.float64)
    scalar = kv.ndim == 1
    if scalar:
        kv = kv[:, None]
    if np.any(np.diff(kt) < 0):
        raise ValueError("keys must be in time order")
    if kt.shape[0] == 1:
        out = np.broadcast_to(kv[0], (t.shape[0], kv.shape[1])).copy()
    else:
        i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, kt.shape[0] - 2)
        t0, t1 = kt[i], kt[i + 1]
        span = t1 - t0
        tau = np.where(span > 0, (t - t0) / np.where(span > 0, span, 1.0), 1.0)
        s = _minjerk(np.clip(tau, 0.0, 1.0))[:, None]
        out = kv[i] + (kv[i + 1] - kv[i]) * s
    return out[:, 0] if scalar else out



def _window(t: NDArray[np.float64], t0: float, t1: float, ramp: float) -> NDArray[np.float64]:
    """0 outside [t0, t1], 1 inside, with minimum-jerk ramps of ``ramp`` seconds inside the edges."""
    r = max(min(ramp, 0.5 * (t1 - t0)), 1e-6)
    up = _minjerk(np.clip((t - t0) / r, 0.0, 1.0))
    down = _minjerk(np.clip((t1 - t) / r, 0.0, 1.0))
    return up * down


def _entropy_list(seed: int | Sequence[int]) -> list[int]:
    return [int(seed)] if isinstance(seed, int | np.integer) else [int(s) for s in seed]


def _streams(seed: int | Sequence[int]) -> list[np.random.SeedSequence]:
    """Independent streams of one take: timeline, placement and motion, audio."""
    return np.random.SeedSequence(_entropy_list(seed)).spawn(3)


# =================================================================================================
# skeleton
# =================================================================================================
@dataclass(frozen=True)
class _Skeleton:
    profile: SkeletonProfile
    names: tuple[str, ...]
    parents: NDArray[np.intp]
    offsets: NDArray[np.float64]  # scaled
    scale: float
    index: dict[str, int]

    def i(self, name: str) -> int:
        return self.index[name]

    def palm_local(self, side: str) -> NDArray[np.float64]:
        """The palm role point in the ``{side}Hand`` joint's frame (mean of the role joints)."""
        hand = self.i(f"{side}Hand")
        pts = []
        for name in self.profile.roles[f"{side.lower()}_palm"]:
            j = self.i(name)
            p = np.zeros(3)
            while j != hand:
                p = p + self.offsets[j]  # role joints hang off the hand with rest rotations
                j = int(self.parents[j])
            pts.append(p)
        return np.mean(pts, axis=0)


def _skeleton(scale: float, profile: SkeletonProfile = CAPTURY69) -> _Skeleton:
    names = tuple(profile.joint_names)
    return _Skeleton(
        profile=profile, names=names,
        parents=np.asarray(profile.parent_indices(), dtype=np.intp),
        offsets=np.array([j.rest_offset for j in profile.joints], dtype=np.float64) * scale,
        scale=scale, index={n: k for k, n in enumerate(names)},
    )


def palm_positions(motion: Motion, side: Literal["left", "right"],
                   profile: SkeletonProfile = CAPTURY69) -> NDArray[np.float64]:
    """``(F, 3)`` world palm points of ``motion`` (mean of the profile's ``{side}_palm`` joints)."""
    idx = [motion.joint_index(n) for n in profile.roles[f"{side}_palm"]]
    return motion.world_positions()[:, idx].mean(axis=1)


# =================================================================================================
# inverse kinematics
# =================================================================================================
def _arm_ik(
    skel: _Skeleton,
    side: str,
    shoulder: NDArray[np.float64],
    parent_rot: NDArray[np.float64],
    palm: NDArray[np.float64],
    palm_normal: NDArray[np.float64],
    elbow_hint: NDArray[np.float64],
    *,
    iterations: int = 6,
    max_twist_deg: float = 85.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Analytic two-bone IK (shoulder-elbow-wrist) that puts the palm point at ``palm``.

    All arrays ``(F, 3)`` / ``(F, 3, 3)``, world frame: ``shoulder`` the ``{side}Arm`` joint,
    ``parent_rot`` the world rotation of ``{side}Shoulder``, ``palm`` the palm target,
    ``palm_normal`` the desired palm normal (reached by forearm twist, clipped to
    ``max_twist_deg``), ``elbow_hint`` the direction the elbow should swing towards (the swivel
    plane is the one containing the shoulder-wrist axis and this hint).

    The upper arm's frame follows the arm plane (bone axis, flexion axis normal to the plane),
    the elbow is ``ForeArm = Ry(flexion) @ Rx(twist)`` and the wrist is straight, so every
    rotation is a product of the joint's free axes. The wrist target depends on the hand's
    orientation (the palm point sits off the wrist), hence a few fixed-point iterations, which
    converge geometrically (ratio ~ palm offset / forearm length). Targets out of reach are
    pulled onto the reachable sphere. Returns local rotations ``(Arm, ForeArm, Hand)``.
    """
    s_bone = 1.0 if side == "Left" else -1.0
    l1 = float(np.linalg.norm(skel.offsets[skel.i(f"{side}ForeArm")]))
    l2 = float(np.linalg.norm(skel.offsets[skel.i(f"{side}Hand")]))
    palm_local = skel.palm_local(side)
    n_local = np.array([0.0, -1.0, 0.0])  # palm faces -Y in the rest pose (T-pose, palms down)
    f = shoulder.shape[0]
    eye = np.broadcast_to(np.eye(3), (f, 3, 3))

    wrist = palm - _unit(palm - shoulder) * np.linalg.norm(palm_local)
    u_frame = eye
    flex = np.zeros(f)
    twist = np.zeros(f)
    for _ in range(iterations + 1):
        d = wrist - shoulder
        dist = np.linalg.norm(d, axis=-1)
        axis = d / np.maximum(dist, 1e-9)[:, None]
        dist_c = np.clip(dist, abs(l1 - l2) * 1.001 + 1e-6, (l1 + l2) * 0.9995)
        w_eff = shoulder + axis * dist_c[:, None]
        cos_a = np.clip((l1 * l1 + dist_c * dist_c - l2 * l2) / (2 * l1 * dist_c), -1.0, 1.0)
        sin_a = np.sqrt(1.0 - cos_a * cos_a)
        e1 = elbow_hint - _dot(elbow_hint, axis)[:, None] * axis
        bad = np.linalg.norm(e1, axis=-1) < 1e-6
        if np.any(bad):
            alt = np.cross(axis[bad], np.array([0.0, 0.0, 1.0]))
            e1[bad] = alt
        e1 = _unit(e1)
        elbow = shoulder + l1 * (cos_a[:, None] * axis + sin_a[:, None] * e1)
        u = (elbow - shoulder) / l1
        d_f = _unit(w_eff - elbow)
        perp = d_f - _dot(d_f, u)[:, None] * u
        straight = np.linalg.norm(perp, axis=-1) < 1e-9
        perp[straight] = -e1[straight]
        perp = _unit(perp)
        x_l = s_bone * u
        z_l = perp
        y_l = np.cross(z_l, x_l)
        u_frame = np.stack([x_l, y_l, z_l], axis=-1)  # columns
        flex = np.degrees(np.arctan2(_dot(d_f, perp), _dot(d_f, u)))
        fore0 = u_frame @ _rot("Y", -s_bone * flex)
        # forearm twist about its own axis to turn the palm towards the desired normal
        ax = fore0[:, :, 0]
        n0 = np.einsum("fab,b->fa", fore0, n_local)
        nd = palm_normal - _dot(palm_normal, ax)[:, None] * ax
        weight = np.clip(np.linalg.norm(nd, axis=-1) / 0.3, 0.0, 1.0)
        ang = np.arctan2(_dot(np.cross(n0, nd), ax), _dot(n0, nd))
        twist = np.clip(np.degrees(np.unwrap(ang)) * weight, -max_twist_deg, max_twist_deg)
        hand_w = fore0 @ _rot("X", twist)
        wrist = palm - np.einsum("fab,b->fa", hand_w, palm_local)
    arm_local = np.swapaxes(parent_rot, -1, -2) @ u_frame
    fore_local = _rot("Y", -s_bone * flex) @ _rot("X", twist)
    hand_local = eye.copy()
    return arm_local, fore_local, hand_local


# =================================================================================================
# timeline
# =================================================================================================
def draw_handover_durations(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """``n`` segment durations (s): a shifted gamma with the paper's mean and standard deviation
    (2.244 +- 0.854 s) and a hard minimum of 0.8 s (right-skewed, like human timing)."""
    mean_excess = HANDOVER_DURATION_MEAN_S - HANDOVER_DURATION_MIN_S
    k = mean_excess**2 / HANDOVER_DURATION_STD_S**2
    theta = HANDOVER_DURATION_STD_S**2 / mean_excess
    return HANDOVER_DURATION_MIN_S + rng.gamma(k, theta, size=n)


def _activity(activity: str | Activity) -> Activity:
    return activity if isinstance(activity, Activity) else activity_by_id(activity)


def plan_take(
    activity: str | Activity = "mount-mic",
    *,
    seed: int | Sequence[int] = 0,
    repetitions: int | None = 3,
    duration_s: float | None = None,
    activity_duration_s: tuple[float, float] = (4.0, 8.0),
    pause_s: tuple[float, float] = (1.0, 2.0),
    frame_period_ns: int = CAPTURY_FRAME_PERIOD_NS,
) -> TakePlan:
    """The seeded timeline of one take (see :class:`TakePlan`); cheap, no motion or audio.

    With ``duration_s`` the take lasts exactly that long and holds as many hand-over/take-back
    cycles as fit (``repetitions`` is then a maximum, ``None`` for no maximum).
    ``activity_duration_s``: range of the time the primary does the activity in each cycle;
    ``pause_s``: range of the still times before the claps, between cycles and at the end.
    """
    act = _activity(activity)
    if repetitions is not None and repetitions < 0:
        raise ValueError(f"repetitions must be >= 0, got {repetitions}")
    if activity_duration_s[0] <= 0 or activity_duration_s[1] < activity_duration_s[0]:
        raise ValueError(f"activity_duration_s must be 0 < lo <= hi, got {activity_duration_s}")
    if pause_s[0] < 0.2 or pause_s[1] < pause_s[0]:
        raise ValueError(f"pause_s must be 0.2 <= lo <= hi, got {pause_s}")
    rng = np.random.default_rng(_streams(seed)[0])

    right: list[tuple[float, str]] = [(0.0, "side")]
    left: list[tuple[float, str]] = [(0.0, "side")]
    # curl: fraction of a full fist; primary's right hand and robot's right hand
    p_curl: list[tuple[float, float]] = [(0.0, 0.2)]
    r_curl: list[tuple[float, float]] = [(0.0, 0.6)]  # the robot holds the object at the start
    utter: list[tuple[float, str, str]] = []  # (start, speaker, text); ends drawn below
    claps: list[float] = []
    halves: list[float] = []

    def clap_block(t: float) -> float:
        rise = rng.uniform(0.7, 1.0)
        gaps = rng.uniform(*_CLAP_GAP_S, size=2)
        lower = rng.uniform(0.7, 1.0)
        h = [gaps[0] / 2, min(gaps) / 2, gaps[1] / 2]
        c1 = t + rise + h[0]
        cs = [c1, c1 + gaps[0], c1 + gaps[0] + gaps[1]]
        pre_start, pre_end = cs[0] - h[0], cs[2] + h[2]
        for keys in (right, left):
            keys += [(t, "side"), (pre_start, "preclap"), (pre_end, "preclap"),
                     (pre_end + lower, "side")]
        p_curl.extend([(t, 0.2), (pre_start, 0.05), (pre_end, 0.05), (pre_end + lower, 0.2)])
        claps.extend(cs)
        halves.extend(h)
        return pre_end + lower

    t = rng.uniform(*pause_s)
    if rng.random() < 0.7:
        utter.append((max(0.2, t - 0.9), "primary", "ready" if rng.random() < 0.6 else "let's start"))
    t = clap_block(t)
    claps_len = 2 * 1.0 + 3 * _CLAP_GAP_S[1]  # rise + claps + lower, at most
    end_block_len = pause_s[1] + claps_len + pause_s[1]  # pause + claps + tail, at most

    handovers: list[PlannedHandover] = []
    activity_iv: list[tuple[float, float]] = []
    rep = 0
    while True:
        if repetitions is not None and rep >= repetitions:
            break
        if duration_s is not None and (t + pause_s[1] + 2 * 5.5 + 2.5 + activity_duration_s[1]
                                       + end_block_len > duration_s):
            break
        rep += 1
        t += rng.uniform(*pause_s)  # pause before the robot starts moving
        d1, d2 = draw_handover_durations(rng, 2)
        rho1, rho2 = rng.uniform(0.45, 0.55, size=2)
        dw1, dw2 = min(0.3, 0.25 * d1), min(0.3, 0.25 * d2)
        m = rng.uniform(0.7, 1.1, size=4)  # primary's move times
        jit = rng.uniform(-0.03, 0.03, size=(2, 3))

        # hand-over: robot brings the object to the primary's right hand
        ho_start = t
        ho_tr = ho_start + rho1 * d1
        ho_end = ho_start + d1
        arrive = ho_tr - dw1 / 2
        depart = max(right[-1][0], arrive - m[0])
        k_ho = len(handovers)
        handovers.append(PlannedHandover("hand-over", rep, ho_start, ho_tr, ho_end, dw1, tuple(jit[0])))
        right += [(depart, "side"), (arrive, f"meet:{k_ho}"), (ho_tr + dw1 / 2, f"meet:{k_ho}")]
        act_start = ho_tr + dw1 / 2 + m[1]
        right.append((act_start, "act"))
        p_curl += [(arrive - 0.35, 0.2), (ho_tr - 0.1, 0.05), (ho_tr + 0.2, 0.6)]
        r_curl += [(ho_tr, 0.6), (ho_tr + 0.3, 0.15)]
        if rng.random() < 0.8:
            utter.append((ho_tr - rng.uniform(0.6, 1.0), "robot",
                          "here you go" if rng.random() < 0.7 else "here"))
        if rng.random() < 0.7:
            utter.append((ho_tr + rng.uniform(0.2, 0.5), "primary",
                          "thank you" if rng.random() < 0.6 else "thanks"))

        # the activity, then take-back: the robot takes the object back
        act_end = act_start + rng.uniform(*activity_duration_s)
        tb_tr = act_end + m[2] + dw2 / 2
        tb_start = tb_tr - rho2 * d2
        if tb_start < ho_end + 0.3:  # never overlap two segments
            shift = ho_end + 0.3 - tb_start
            act_end, tb_tr, tb_start = act_end + shift, tb_tr + shift, tb_start + shift
        tb_end = tb_start + d2
        activity_iv.append((act_start, act_end))
        k_tb = len(handovers)
        handovers.append(PlannedHandover("take-back", rep, tb_start, tb_tr, tb_end, dw2, tuple(jit[1])))
        right += [(act_end, "act"), (tb_tr - dw2 / 2, f"meet:{k_tb}"),
                  (tb_tr + dw2 / 2, f"meet:{k_tb}")]
        back = tb_tr + dw2 / 2 + m[3]
        right.append((back, "side"))
        p_curl += [(tb_tr - 0.05, 0.6), (tb_tr + 0.3, 0.2)]
        r_curl += [(tb_tr - 0.35, 0.15), (tb_tr - 0.1, 0.05), (tb_tr + 0.2, 0.6)]
        if rng.random() < 0.6:
            utter.append((act_end - 0.3, "primary", ("i'm done", "okay", "done")[rng.integers(3)]))
        elif rng.random() < 0.5:
            utter.append((tb_start - 0.2, "robot", "can I have it back"))
        if rng.random() < 0.6:
            utter.append((tb_tr + rng.uniform(0.3, 0.6), "robot",
                          "got it" if rng.random() < 0.5 else "thank you"))
        t = max(tb_end, back)

    t += rng.uniform(*pause_s)
    if duration_s is not None:
        t = max(t, duration_s - (claps_len + pause_s[1]))  # end claps land near the end
    t = clap_block(t)
    if rng.random() < 0.5:
        utter.append((t + 0.2, "primary", "done"))
    t_end = t + rng.uniform(*pause_s)
    period = frame_period_ns / NS_PER_S
    n_frames = int(np.floor(t_end / period + 1e-9)) + 1
    if duration_s is not None and n_frames <= round(duration_s / period):
        n_frames = int(round(duration_s / period))  # exactly as long as asked
        t_end = (n_frames - 1) * period
    right.append((t_end, "side"))
    left.append((t_end, "side"))
    p_curl.append((t_end, p_curl[-1][1]))
    r_curl.append((t_end, r_curl[-1][1]))

    # utterances: lengths from syllables; drop any that would overlap the one before
    cues: list[tuple[float, float, str, str]] = []
    for start, speaker, text in sorted(utter, key=lambda x: x[0]):
        dur = _PHRASES[text] * rng.uniform(0.17, 0.24) + 0.1
        if cues and start < cues[-1][1] + 0.1:
            continue
        if start + dur > t_end:
            continue
        cues.append((start, start + dur, speaker, text))

    offset_s = rng.uniform(0.5, 3.0)
    drift = rng.uniform(10.0, 80.0) * (1 if rng.random() < 0.5 else -1)
    return TakePlan(
        activity_id=act.activity_id, t_end=t_end, n_frames=n_frames,
        frame_period_ns=frame_period_ns, claps=tuple(claps), clap_half_widths=tuple(halves),
        handovers=tuple(handovers), activity=tuple(activity_iv),
        right_keys=tuple(_monotone(right)), left_keys=tuple(_monotone(left)),
        primary_curl_keys=tuple(_monotone(p_curl)), robot_curl_keys=tuple(_monotone(r_curl)),
        utterances=tuple(cues), offset_s=float(offset_s), drift_ppm=float(drift),
        audio_tail_s=float(rng.uniform(0.5, 2.0)),
    )


def _monotone(keys: list[tuple[float, object]]) -> list[tuple[float, object]]:
    """Keys sorted by time, stable (a key at the same time as the one before stays after it)."""
    return sorted(keys, key=lambda k: k[0])


# =================================================================================================
# motion
# =================================================================================================
_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_SPLAY_DEG = {"Thumb": 0.0, "Index": 4.0, "Middle": 0.0, "Ring": -3.0, "Pinky": -6.0}


def _slow_noise(rng: np.random.Generator, t: NDArray[np.float64], amp: float,
                freqs: tuple[float, float] = (0.05, 0.3), n: int = 3) -> NDArray[np.float64]:
    """A smooth random signal (sum of ``n`` sinusoids of random frequency and phase), peak <= amp."""
    f = rng.uniform(*freqs, size=n)
    ph = rng.uniform(0, 2 * np.pi, size=n)
    a = rng.uniform(0.5, 1.0, size=n)
    a = a / a.sum() * amp
    return np.sin(2 * np.pi * f[None] * t[:, None] + ph[None]) @ a


def _yaw_pitch_deg(d: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Yaw about +Y (towards +X) and the X rotation that pitches +Z towards ``d`` (``(..., 3)``)."""
    yaw = np.degrees(np.arctan2(d[..., 0], d[..., 2]))
    pitch = -np.degrees(np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2])))
    return yaw, pitch


def _set_look(rot: NDArray[np.float64], skel: _Skeleton, yaw: NDArray[np.float64],
              pitch: NDArray[np.float64]) -> None:
    """Share a gaze rotation between Neck (40 %) and Head (60 %), within their limits."""
    for name, share, ylim, xlim in (("Neck", 0.4, 50.0, 40.0), ("Head", 0.6, 60.0, 40.0)):
        y = np.clip(share * yaw, -ylim * 0.9, ylim * 0.9)
        x = np.clip(share * pitch, -xlim * 0.9, xlim * 0.9)
        rot[:, skel.i(name)] = _rot("X", x) @ _rot("Y", y)


def _set_fingers(rot: NDArray[np.float64], skel: _Skeleton, side: str,
                 curl: NDArray[np.float64]) -> None:
    """Finger rotations from a curl fraction ``(F,)`` (0 open .. 1 fist), every joint a product
    of its free axes. Flexion is about Z: +Z for the right hand, -Z for the left (mirror)."""
    m = -1.0 if side == "Left" else 1.0  # flexion sign
    for finger in _FINGERS:
        n = f"{side}Hand{finger}"
        if finger == "Thumb":
            a1, a2, a3 = 20.0 * curl, 15.0 * curl, 30.0 * curl
        else:
            a1, a2, a3 = 55.0 * curl, 75.0 * curl, 50.0 * curl
        splay = m * _SPLAY_DEG[finger] * (1.0 - curl)
        rot[:, skel.i(f"{n}1")] = _rot("Z", m * a1) @ _rot("Y", splay)
        rot[:, skel.i(f"{n}2")] = _rot("Z", m * a2)
        rot[:, skel.i(f"{n}3")] = _rot("Z", m * a3)


def _standing_legs(rot: NDArray[np.float64], skel: _Skeleton) -> None:
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        rot[:, skel.i(f"{side}UpLeg")] = _rot("X", -3.0) @ _rot("Z", s * 2.0)
        rot[:, skel.i(f"{side}Leg")] = _rot("X", 6.0)
        rot[:, skel.i(f"{side}Foot")] = _rot("X", -3.0) @ _rot("Z", -s * 2.0)


def _seated_legs(rot: NDArray[np.float64], skel: _Skeleton, hip_joint_y: float) -> None:
    """Thighs near horizontal, shins vertical, feet flat on the floor (y = 0) where the seat
    height allows; the thigh pitch absorbs the difference (-35..+30 degrees)."""
    l_thigh = float(np.linalg.norm(skel.offsets[skel.i("LeftLeg")]))
    l_shin = float(np.linalg.norm(skel.offsets[skel.i("LeftFoot")]))
    ankle_h = -float(skel.offsets[skel.i("LeftToeBase")][1])
    knee_y = ankle_h + l_shin
    g = np.degrees(np.arcsin(np.clip((knee_y - hip_joint_y) / l_thigh,
                                     np.sin(np.radians(-35.0)), np.sin(np.radians(30.0)))))
    knee_actual = hip_joint_y + l_thigh * np.sin(np.radians(g))
    beta = 0.0
    if knee_actual - ankle_h < l_shin:  # seat too low even with the knees up: feet forward
        beta = float(np.degrees(np.arccos(np.clip((knee_actual - ankle_h) / l_shin, 0.0, 1.0))))
        beta = min(beta, 29.0)
    for side in ("Left", "Right"):
        rot[:, skel.i(f"{side}UpLeg")] = _rot("X", -(90.0 + g))
        rot[:, skel.i(f"{side}Leg")] = _rot("X", 90.0 + g - beta)
        rot[:, skel.i(f"{side}Foot")] = _rot("X", beta)


def _identity(n_frames: int, n_joints: int) -> NDArray[np.float64]:
    return np.broadcast_to(np.eye(3), (n_frames, n_joints, 3, 3)).copy()


def _fk_frames(skel: _Skeleton, rot: NDArray[np.float64], root_pos: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    trans = np.broadcast_to(skel.offsets, (rot.shape[0], len(skel.names), 3)).copy()
    trans[:, 0] = root_pos
    return fk(skel.parents, rot, trans)


@dataclass
class _Motions:
    primary: Motion
    robot: Motion
    transfer_points: list[tuple[float, float, float]]


def _make_motion(skel: _Skeleton, rot: NDArray[np.float64], root_pos: NDArray[np.float64],
                 period_ns: int, actor: str) -> Motion:
    trans = np.broadcast_to(skel.offsets, (rot.shape[0], len(skel.names), 3)).copy()
    trans[:, 0] = root_pos
    return Motion(
        joint_names=skel.names, parents=skel.parents.copy(), offsets=skel.offsets.copy(),
        local_rotations=rot, local_translations=trans, frame_period_ns=period_ns, actor=actor,
        source_unit="m",
    )


def _motions(plan: TakePlan, act: Activity, primary: ParticipantSpec, robot: ParticipantSpec,
             rng: np.random.Generator) -> _Motions:
    """Both actors' motions for a timeline; everything is built in the primary's body frame
    (x left, y up, z forward, floor at y = 0) and placed in the world at the end."""
    period = plan.frame_period_ns / NS_PER_S
    f = plan.n_frames
    t = np.arange(f) * period
    sp, sr = _skeleton(primary.scale), _skeleton(robot.scale)
    jp, jr = len(sp.names), len(sr.names)
    up = np.array([0.0, 1.0, 0.0])
    ex = np.array([1.0, 0.0, 0.0])

    # ---- placement in the world (applied to both roots at the end)
    yaw0 = rng.uniform(-5.0, 5.0)
    place_rot = _rot("Y", yaw0)
    place_pos = np.array([rng.uniform(-0.05, 0.05), 0.0, rng.uniform(-0.05, 0.05)])

    # ---- primary: standing, breathing, swaying (spine), feet on the floor
    rp = _identity(f, jp)
    _standing_legs(rp, sp)
    sway_x = _slow_noise(rng, t, 1.2, (0.08, 0.25))
    sway_z = _slow_noise(rng, t, 0.8, (0.08, 0.25))
    breath = 0.5 * np.sin(2 * np.pi * rng.uniform(0.2, 0.3) * t + rng.uniform(0, 2 * np.pi))
    for k, name in enumerate(("Spine", "Spine1", "Spine2", "Spine3", "Spine4")):
        bx = sway_x / 5 + (breath if 1 <= k <= 3 else 0.0)
        rp[:, sp.i(name)] = _rot("X", bx) @ _rot("Z", sway_z / 5)
    feet = _fk_frames(sp, rp[:1], np.zeros((1, 3)))[1][0]
    root_y = -0.5 * (feet[sp.i("LeftToeBase"), 1] + feet[sp.i("RightToeBase"), 1])
    p_root = np.broadcast_to(np.array([0.0, root_y, 0.0]), (f, 3)).copy()
    rest_p = _fk_frames(sp, rp[:1], p_root[:1])[1][0]  # places are taken from the frame-0 pose

    # ---- primary's places (body frame)
    sc = primary.scale
    sh_r, sh_l = rest_p[sp.i("RightArm")], rest_p[sp.i("LeftArm")]
    side_r = sh_r + np.array([-0.035, -0.555, 0.05]) * sc
    side_l = sh_l + np.array([0.035, -0.555, 0.05]) * sc
    chest = rest_p[sp.i("Spine3")]
    head = rest_p[sp.i("Head")]
    clap_c = chest + np.array([0.0, -0.02, 0.30]) * sc
    half_open = _CLAP_OPEN_M * sc / 2
    if act.height is None:
        act_c, act_n = side_r, ex
    else:
        base = chest if act.height.value == "torso" else head + np.array([0.0, 0.03, 0.0]) * sc
        if act.distance is not None and act.distance.value == "on-body":
            surface = 0.11 if act.height.value == "torso" else 0.10
            act_c = np.array([-0.05 * sc, base[1], base[2] + (surface + rng.uniform(0.05, 0.10)) * sc])
            act_n = np.array([0.0, 0.0, -1.0])
        else:
            lift = -0.08 * sc if act.height.value == "head" else 0.0  # top of a large stroke ~ head top
            act_c = np.array([-0.15 * sc, base[1] + lift, rng.uniform(0.36, 0.46) * sc])
            act_n = np.array([0.0, 0.0, 1.0])
    hip_r = rest_p[sp.i("RightUpLeg")]
    hip_c = rest_p[sp.i("Hips")]

    # ---- robot: seated behind-right; its right shoulder at the primary's hip height, ~20 cm to
    # the right of the primary's right hip joint, pelvis turned out, chest turned back forward
    sc_r = robot.scale
    yaw_pelvis = rng.uniform(-61.0, -49.0)
    yaw_chest = rng.uniform(4.0, 16.0)
    lean = rng.uniform(2.0, 6.0)
    shoulder_target = np.array([
        hip_r[0] - 0.20 - rng.uniform(-0.02, 0.02),
        hip_c[1] + rng.uniform(-0.015, 0.015),
        hip_c[2] - 0.23 + rng.uniform(-0.02, 0.02),
    ])
    rr = _identity(f, jr)
    rr[:, 0] = _rot("Y", yaw_pelvis)
    twist = (yaw_chest - yaw_pelvis) / 5
    r_breath = 0.5 * np.sin(2 * np.pi * rng.uniform(0.2, 0.3) * t + rng.uniform(0, 2 * np.pi))
    r_sway = _slow_noise(rng, t, 1.0, (0.05, 0.2))
    # lean in a little while reaching
    reach_w = np.zeros(f)
    for h in plan.handovers:
        reach_w = np.maximum(reach_w, _window(t, h.start, h.end, 0.5 * (h.end - h.start)))
    for k, name in enumerate(("Spine", "Spine1", "Spine2", "Spine3", "Spine4")):
        bx = (lean if k < 2 else 0.0) + (r_breath if 1 <= k <= 3 else 0.0) + 1.5 * reach_w + r_sway / 5
        rr[:, sr.i(name)] = _rot("X", bx) @ _rot("Y", np.full(f, twist))
    base_r = _fk_frames(sr, rr[:1], np.zeros((1, 3)))[1][0]
    r_root0 = shoulder_target - base_r[sr.i("RightArm")]
    hip_joint_y = r_root0[1] + (rr[0, 0] @ sr.offsets[sr.i("RightUpLeg")])[1]
    _seated_legs(rr, sr, hip_joint_y)
    r_root = np.broadcast_to(r_root0, (f, 3)).copy()
    rest_r = _fk_frames(sr, rr[:1], r_root[:1])[1][0]
    chest_rot_r = _rot("Y", yaw_chest)
    r_left = chest_rot_r @ ex
    r_rest_palm = {}
    for side, along in (("Left", 0.35), ("Right", 0.6)):
        # right hand on the right thigh; left hand on the left thigh near the hip (the pelvis is
        # turned away from the chest, so further forward would cross the body)
        hj, kn = rest_r[sr.i(f"{side}UpLeg")], rest_r[sr.i(f"{side}Leg")]
        r_rest_palm[side] = hj + along * (kn - hj) + up * 0.085 * sc_r
    inward_r = r_left  # for the robot's right hand, inward is the robot's left
    n_rest_r = _unit(-up + 0.4 * inward_r)
    n_meet_r = _unit(up + 0.4 * inward_r)

    # ---- meeting points (body frame), kept within both people's reach
    reach_p = (np.linalg.norm(sp.offsets[sp.i("RightForeArm")]) + np.linalg.norm(sp.offsets[sp.i("RightHand")])
               + np.linalg.norm(sp.palm_local("Right")))
    reach_r = (np.linalg.norm(sr.offsets[sr.i("RightForeArm")]) + np.linalg.norm(sr.offsets[sr.i("RightHand")])
               + np.linalg.norm(sr.palm_local("Right")))
    r_sh = rest_r[sr.i("RightArm")]
    off = act.object_diameter_m / 2 + 0.01
    meets_p, meets_r, transfer_points = [], [], []
    head_level = act.height is not None and act.height.value == "head"
    mid_air = act.distance is not None and act.distance.value == "mid-air"
    for h in plan.handovers:
        m = hip_r + np.array([-0.12 * sc, (0.10 + (0.08 if head_level else 0.0)) * sc,
                              (0.24 + (0.04 if mid_air else 0.0)) * sc]) + np.array(h.meet_jitter)
        for _ in range(3):
            d = (m - off * up) - r_sh
            if np.linalg.norm(d) > 0.86 * reach_r:
                m = m - _unit(d) * (np.linalg.norm(d) - 0.86 * reach_r)
            d = (m + off * up) - sh_r
            if np.linalg.norm(d) > 0.9 * reach_p:
                m = m - _unit(d) * (np.linalg.norm(d) - 0.9 * reach_p)
        meets_p.append(m + off * up)
        meets_r.append(m - off * up)
        transfer_points.append(tuple(float(x) for x in place_rot @ m + place_pos))

    # ---- primary palm targets
    def place(name: str, right: bool) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if name == "side":
            return (side_r, ex) if right else (side_l, -ex)
        if name == "preclap":
            return (clap_c - half_open * ex, ex) if right else (clap_c + half_open * ex, -ex)
        if name == "act":
            return act_c, act_n
        k = int(name.split(":")[1])
        return meets_p[k], -up

    def keyed_places(keys: Sequence[tuple[float, str]], right: bool
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        kt = [k[0] for k in keys]
        pv = [place(k[1], right) for k in keys]
        pos = _keyed(t, kt, np.array([p for p, _ in pv]))
        nrm = _unit(_keyed(t, kt, np.array([n for _, n in pv])))
        return pos, nrm

    pr_pos, pr_n = keyed_places(plan.right_keys, True)
    pl_pos, pl_n = keyed_places(plan.left_keys, False)
    # the activity itself: an oscillation about the activity centre
    rng_act = _AMPLITUDE_M[act.motion_range.value] if act.motion_range is not None else 0.0
    main, second, hz = _STROKES.get(
        act.activity_id,
        ((0, 1, 0), (1, 0, 0), _DEFAULT_STROKE_HZ.get(act.motion_range.value if act.motion_range else "small", 1.0)))
    for a0, a1 in plan.activity:
        w = _window(t, a0, a1, 0.5)
        ph = rng.uniform(0, 2 * np.pi, size=2)
        hz_k = hz * rng.uniform(0.85, 1.15)
        osc = (np.sin(2 * np.pi * hz_k * (t - a0) + ph[0])[:, None] * np.array(main, float)
               + 0.35 * np.sin(2 * np.pi * 0.5 * hz_k * (t - a0) + ph[1])[:, None] * np.array(second, float))
        pr_pos = pr_pos + (rng_act * w)[:, None] * osc
    # claps: the palms close along the body's x axis to _CLAP_CLOSED_M at each clap instant,
    # symmetric about it (cos^2 bump), so that the minimum of the palm distance is exact
    close = np.zeros(f)
    for c, hw in zip(plan.claps, plan.clap_half_widths, strict=True):
        u = np.clip((t - c) / hw, -1.0, 1.0)
        close += np.cos(0.5 * np.pi * u) ** 2
    delta = (_CLAP_OPEN_M - _CLAP_CLOSED_M) * sc / 2 * close
    pr_pos = pr_pos + delta[:, None] * ex
    pl_pos = pl_pos - delta[:, None] * ex
    wobble = np.stack([_slow_noise(rng, t, 0.004, (0.1, 0.4)) for _ in range(3)], axis=-1)
    pr_pos, pl_pos = pr_pos + wobble, pl_pos + wobble

    # ---- primary IK
    w_rot, w_pos = _fk_frames(sp, rp, p_root)
    for side, pos, nrm, s in (("Right", pr_pos, pr_n, -1.0), ("Left", pl_pos, pl_n, 1.0)):
        # elbow down and out; further out for hands above the shoulder (less humeral rotation)
        high = np.clip((pos[:, 1] - w_pos[:, sp.i(f"{side}Arm"), 1]) / (0.25 * sc) + 0.3, 0.0, 1.0)
        hint = _unit(np.array([s, -0.8, -0.3])[None] + high[:, None] * np.array([0.0, 0.6, 0.1])[None])
        a, fa, hd = _arm_ik(sp, side, w_pos[:, sp.i(f"{side}Arm")], w_rot[:, sp.i(f"{side}Shoulder")],
                            pos, nrm, hint)
        rp[:, sp.i(f"{side}Arm")], rp[:, sp.i(f"{side}ForeArm")], rp[:, sp.i(f"{side}Hand")] = a, fa, hd
    # gaze: ahead, towards the meeting point around each transfer, at the hand in mid-air work
    gaze_w = np.zeros(f)
    for h in plan.handovers:
        gaze_w = np.maximum(gaze_w, 0.8 * _window(t, h.transfer - 1.0, h.transfer + 0.5, 0.4))
    if mid_air:
        for a0, a1 in plan.activity:
            gaze_w = np.maximum(gaze_w, 0.7 * _window(t, a0, a1, 0.5))
    ahead = head + np.array([0.0, -0.1, 2.0])
    target = ahead[None] + gaze_w[:, None] * (pr_pos - ahead[None])
    yaw, pitch = _yaw_pitch_deg(target - head[None])
    _set_look(rp, sp, yaw + _slow_noise(rng, t, 4.0), pitch + _slow_noise(rng, t, 3.0))
    p_curl = _keyed(t, [k[0] for k in plan.primary_curl_keys], [k[1] for k in plan.primary_curl_keys])
    l_curl = _keyed(t, [k[0] for k in plan.left_keys],
                    [0.05 if k[1] == "preclap" else 0.2 for k in plan.left_keys])
    _set_fingers(rp, sp, "Right", p_curl)
    _set_fingers(rp, sp, "Left", l_curl)

    # ---- robot palm targets and IK
    rk_t: list[float] = [0.0]
    rk_p: list[NDArray[np.float64]] = [r_rest_palm["Right"]]
    rk_n: list[NDArray[np.float64]] = [n_rest_r]
    for k, h in enumerate(plan.handovers):
        rk_t += [h.start, h.transfer - h.dwell / 2, h.transfer + h.dwell / 2, h.end]
        rk_p += [r_rest_palm["Right"], meets_r[k], meets_r[k], r_rest_palm["Right"]]
        rk_n += [n_rest_r, n_meet_r, n_meet_r, n_rest_r]
    rk_t.append(plan.t_end)
    rk_p.append(r_rest_palm["Right"])
    rk_n.append(n_rest_r)
    rr_pos = _keyed(t, rk_t, np.array(rk_p))
    rr_n = _unit(_keyed(t, rk_t, np.array(rk_n)))
    rl_pos = np.broadcast_to(r_rest_palm["Left"], (f, 3)) + np.stack(
        [_slow_noise(rng, t, 0.003, (0.1, 0.3)) for _ in range(3)], axis=-1)
    rl_n = np.broadcast_to(_unit(-up - 0.4 * r_left), (f, 3))
    w_rot_r, w_pos_r = _fk_frames(sr, rr, r_root)
    for side, pos, nrm, hint in (("Right", rr_pos, rr_n, np.array([-0.6, -1.0, -0.3])),
                                 ("Left", rl_pos, rl_n, np.array([0.6, -1.0, -0.3]))):
        hint_w = chest_rot_r @ _unit(hint)
        a, fa, hd = _arm_ik(sr, side, w_pos_r[:, sr.i(f"{side}Arm")], w_rot_r[:, sr.i(f"{side}Shoulder")],
                            pos, nrm, np.broadcast_to(hint_w, (f, 3)))
        rr[:, sr.i(f"{side}Arm")], rr[:, sr.i(f"{side}ForeArm")], rr[:, sr.i(f"{side}Hand")] = a, fa, hd
    # the robot participant watches the primary's working hand
    head_r = rest_r[sr.i("Head")]
    look = np.einsum("ab,fb->fa", chest_rot_r.T, pr_pos - head_r[None])
    yaw_r, pitch_r = _yaw_pitch_deg(look)
    _set_look(rr, sr, yaw_r + _slow_noise(rng, t, 3.0), pitch_r + _slow_noise(rng, t, 2.0))
    r_curl = _keyed(t, [k[0] for k in plan.robot_curl_keys], [k[1] for k in plan.robot_curl_keys])
    _set_fingers(rr, sr, "Right", r_curl)
    _set_fingers(rr, sr, "Left", np.full(f, 0.25))

    # ---- into the world
    rp[:, 0] = place_rot @ rp[:, 0]
    rr[:, 0] = place_rot @ rr[:, 0]
    p_root = p_root @ place_rot.T + place_pos
    r_root = r_root @ place_rot.T + place_pos
    return _Motions(
        primary=_make_motion(sp, rp, p_root, plan.frame_period_ns, "primary"),
        robot=_make_motion(sr, rr, r_root, plan.frame_period_ns, "robot"),
        transfer_points=transfer_points,
    )


# =================================================================================================
# audio
# =================================================================================================
_CLAP_RISE_S = 0.002


def _band(lo: float, hi: float, rate: int, order: int = 2) -> NDArray[np.float64]:
    nyq = 0.5 * rate
    return signal.butter(order, [lo / nyq, min(hi, 0.45 * rate) / nyq], btype="band", output="sos")


def _speech(rng: np.random.Generator, n: int, rate: int, n_syl: int, f0: float) -> NDArray[np.float64]:
    """``n`` samples of speech-like sound: a buzz at ``f0`` plus breath noise, shaped per
    syllable by three formant band-passes and a syllable-rate envelope; peak ~1."""
    tt = np.arange(n) / rate
    f0_t = f0 * (1.0 + 0.08 * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * tt + rng.uniform(0, 6.3)))
    phase = np.cumsum(f0_t) / rate
    buzz = 2.0 * (phase % 1.0) - 1.0
    src = buzz + 0.4 * rng.standard_normal(n)
    out = np.zeros(n)
    edges = np.linspace(0, n, n_syl + 1).astype(int)
    for k in range(n_syl):  # per syllable (a handful per utterance), not per sample
        a, b = edges[k], edges[k + 1]
        if b - a < 8:
            continue
        f1, f2, f3 = rng.uniform(300, 800), rng.uniform(900, 2300), rng.uniform(2400, 3200)
        seg = np.zeros(b - a)
        for fc, g in ((f1, 1.0), (f2, 0.6), (f3, 0.3)):
            seg += g * signal.sosfilt(_band(fc * 0.8, fc * 1.2, rate), src[a:b])
        env = np.sin(np.pi * np.linspace(0.0, 1.0, b - a)) ** 0.7 * rng.uniform(0.6, 1.0)
        out[a:b] = seg * env
    peak = np.max(np.abs(out)) if n else 0.0
    return out / peak if peak > 0 else out


def _clap(rng: np.random.Generator, t_rel: NDArray[np.float64], rate: int, rise: float,
          tau: float) -> NDArray[np.float64]:
    """A clap transient at sample times ``t_rel`` (seconds from the onset): silent before the
    onset, a linear rise over ``rise``, then an exponential tail of time constant ``tau``."""
    noise = signal.sosfilt(_band(300.0, 9000.0, rate), rng.standard_normal(t_rel.shape[0]))
    noise /= max(np.max(np.abs(noise)), 1e-12)
    env = np.where(t_rel < 0, 0.0, np.where(t_rel < rise, t_rel / rise, np.exp(-(t_rel - rise) / tau)))
    return env * noise


def _synth_audio(rng: np.random.Generator, rate: int, n: int, claps_audio: Sequence[float],
                 cues: Sequence[UtteranceTruth]) -> NDArray[np.int16]:
    """Mono int16 audio: noise floor + speech-like utterances + clap transients (vectorised)."""
    x = signal.lfilter([0.25], [1.0, -0.75], rng.standard_normal(n)) * 0.004
    hum_f = rng.uniform(49.5, 50.5)
    x += 0.0008 * np.sin(2 * np.pi * hum_f * np.arange(n) / rate)
    f0 = {"primary": rng.uniform(110, 230), "robot": rng.uniform(100, 220)}
    level = {"primary": 0.30, "robot": 0.10}  # the neckband mic is the primary's
    for cue in cues:
        a, b = int(round(cue.start_s * rate)), min(int(round(cue.end_s * rate)), n)
        if b - a < 16:
            continue
        x[a:b] += level[cue.speaker] * rng.uniform(0.7, 1.0) * _speech(
            rng, b - a, rate, _PHRASES[cue.text], f0[cue.speaker])
    for c in claps_audio:
        a = max(int(np.floor(c * rate)) - 8, 0)
        b = min(a + int(0.25 * rate), n)
        t_rel = np.arange(a, b) / rate - c
        x[a:b] += rng.uniform(0.55, 0.85) * _clap(rng, t_rel, rate, _CLAP_RISE_S, rng.uniform(0.008, 0.02))
    return np.round(np.clip(x, -1.0, 1.0) * 32767.0).astype("<i2")


# =================================================================================================
# one take
# =================================================================================================
def participants_for(pairings: int, seed: int) -> tuple[ParticipantSpec, ...]:
    """The participants of ``pairings`` pairings (couples P01/P02, P03/P04 ...), seeded heights."""
    n = 2 * ((pairings + 1) // 2)
    out = []
    for i in range(n):
        h = np.random.default_rng(np.random.SeedSequence([int(seed), 1, i])).uniform(*_HEIGHT_RANGE_M)
        out.append(ParticipantSpec(f"P{i + 1:02d}", round(float(h), 4)))
    return tuple(out)


def _pair_members(index: int) -> tuple[int, int]:
    couple, order = divmod(index, 2)
    a, b = 2 * couple, 2 * couple + 1
    return (a, b) if order == 0 else (b, a)


def _frame_of(t_s: float, period_s: float) -> int:
    return int(np.floor(t_s / period_s + 0.5))


def generate_take(
    activity: str | Activity = "mount-mic",
    *,
    seed: int | Sequence[int] = 0,
    primary: ParticipantSpec | None = None,
    robot: ParticipantSpec | None = None,
    repetitions: int | None = 3,
    duration_s: float | None = None,
    activity_duration_s: tuple[float, float] = (4.0, 8.0),
    pause_s: tuple[float, float] = (1.0, 2.0),
    audio_rate: int = 48000,
    audio: bool = True,
) -> TakeResult:
    """One take in memory: both motions, the audio, the per-frame holder and the truth.

    ``seed`` (an int or a sequence of ints, a ``numpy`` seed-sequence entropy) fixes
    everything; ``primary``/``robot`` default to P01 (1.75 m) and P02 (1.70 m); see
    :func:`plan_take` for ``repetitions``, ``duration_s``, ``activity_duration_s`` and
    ``pause_s``. With
    ``audio=False`` no samples are made (``audio`` is ``None``; the truth still holds the sync).
    """
    if audio_rate < 8000:
        raise ValueError(f"audio_rate must be >= 8000 Hz, got {audio_rate}")
    act = _activity(activity)
    primary = primary or ParticipantSpec("P01", 1.75)
    robot = robot or ParticipantSpec("P02", 1.70)
    pair = f"{primary.participant_id}-{robot.participant_id}"
    take_id = f"{pair}_{act.activity_id}"
    plan = plan_take(act, seed=seed, repetitions=repetitions, duration_s=duration_s,
                     activity_duration_s=activity_duration_s, pause_s=pause_s)
    streams = _streams(seed)
    mo = _motions(plan, act, primary, robot, np.random.default_rng(streams[1]))
    period = plan.frame_period_ns / NS_PER_S
    f = plan.n_frames

    segments = []
    holder = np.full(f, "robot", dtype="<U7")
    for k, h in enumerate(plan.handovers):
        tf = _frame_of(h.transfer, period)
        segments.append(SegmentTruth(
            segment=k + 1, kind=h.kind, repetition=h.repetition,
            start_frame=_frame_of(h.start, period), end_frame=_frame_of(h.end, period),
            transfer_frame=tf, start_s=h.start, end_s=h.end, transfer_s=h.transfer,
            transfer_point_m=mo.transfer_points[k],
        ))
        holder[tf:] = "primary" if h.kind == "hand-over" else "robot"

    scale = 1.0 + plan.drift_ppm * 1e-6
    claps_audio = tuple(plan.offset_s + scale * c for c in plan.claps)
    cues = []
    for a, b, speaker, text in plan.utterances:
        sa = round(plan.offset_s + scale * a, 3)
        sb = round(plan.offset_s + scale * b, 3)
        cues.append(UtteranceTruth(sa, sb, speaker, text,  # type: ignore[arg-type]
                                   (sa - plan.offset_s) / scale, (sb - plan.offset_s) / scale))
    n_samples = int(np.ceil((plan.offset_s + scale * plan.t_end + plan.audio_tail_s) * audio_rate))
    samples = None
    if audio:
        samples = _synth_audio(np.random.default_rng(streams[2]), audio_rate, n_samples,
                               claps_audio, cues)
    truth = TakeTruth(
        take_id=take_id, pair=pair, activity_id=act.activity_id,
        primary_participant=primary.participant_id, robot_participant=robot.participant_id,
        frame_period_ns=plan.frame_period_ns, n_frames=f, audio_rate=audio_rate,
        audio_samples=n_samples, offset_s=plan.offset_s, drift_ppm=plan.drift_ppm,
        claps_motion_s=plan.claps, claps_audio_s=claps_audio, clap_rise_s=_CLAP_RISE_S,
        segments=tuple(segments), utterances=tuple(cues), seed=_entropy_list(seed),
    )
    return TakeResult(take_id=take_id, pair=pair, activity_id=act.activity_id,
                      motions={"primary": mo.primary, "robot": mo.robot}, audio=samples,
                      holder=holder, truth=truth, plan=plan)


def generate_long_take(
    duration_s: float = 300.0,
    *,
    activity: str | Activity = "paint-wall-low",
    seed: int | Sequence[int] = 0,
    audio_rate: int = 48000,
    audio: bool = True,
) -> TakeResult:
    """One take of ``duration_s`` seconds (as many hand-over/take-back cycles as fit), for
    benchmarks of readers, FK, sync and export on long recordings."""
    if duration_s < 45.0:
        raise ValueError(f"duration_s must be >= 45 s (claps and at least one cycle), got {duration_s}")
    return generate_take(activity, seed=seed, repetitions=None, duration_s=duration_s,
                         audio_rate=audio_rate, audio=audio)


# =================================================================================================
# files
# =================================================================================================
def _fbx_writer() -> Callable[[Mapping[str, Motion], Path], object]:
    """``hands_data.io.fbx.write_fbx``, or an ``ExportError`` that says it is missing."""
    try:
        mod = importlib.import_module("hands_data.io.fbx")
        return mod.write_fbx
    except (ImportError, AttributeError) as exc:
        raise ExportError(
            f"format 'fbx'/'both' needs hands_data.io.fbx.write_fbx, which is not available "
            f"({type(exc).__name__}: {exc}); use format='bvh'"
        ) from exc


def _check_format(fmt: str) -> None:
    if fmt not in _FORMATS:
        raise ValueError(f"format must be one of {_FORMATS}, got {fmt!r}")
    if fmt in ("fbx", "both"):
        _fbx_writer()


def _write_text(path: Path, text: str) -> None:
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(text)


def _srt_time(s: float) -> str:
    ms = int(round(s * 1000))
    h, rem = divmod(ms, 3_600_000)
    m, rem = divmod(rem, 60_000)
    sec, ms = divmod(rem, 1000)
    return f"{h:02d}:{m:02d}:{sec:02d},{ms:03d}"


def _srt(cues: Sequence[UtteranceTruth]) -> str:
    blocks = [f"{k}\n{_srt_time(c.start_s)} --> {_srt_time(c.end_s)}\n{c.speaker}: {c.text}\n"
              for k, c in enumerate(cues, start=1)]
    return "\n".join(blocks)


def _annotations_csv(segments: Sequence[SegmentTruth]) -> str:
    rows = ["segment,kind,repetition,start_frame,end_frame,transfer_frame"]
    rows += [f"{s.segment},{s.kind},{s.repetition},{s.start_frame},{s.end_frame},{s.transfer_frame}"
             for s in segments]
    return "\n".join(rows) + "\n"


def _holder_csv(holder: NDArray[np.str_]) -> str:
    return "frame,holder\n" + "".join(f"{i},{h}\n" for i, h in enumerate(holder.tolist()))


def _write_wav(path: Path, samples: NDArray[np.int16], rate: int) -> None:
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(np.asarray(samples, dtype="<i2").tobytes())


def write_take(result: TakeResult, folder: str | os.PathLike[str], *, format: Format = "bvh",
               bvh_precision: int = 6) -> list[Path]:
    """Write one take's files into ``folder`` (created) as ``docs/export-layout.md`` names them:
    ``primary.bvh``/``robot.bvh`` (millimetres, like Captury) and/or ``take.fbx`` (both actors,
    namespaces ``primary``/``robot``), ``audio.wav``, ``annotations.csv``, ``holder.csv``,
    ``transcript.srt``, ``truth.json``. Returns the written paths."""
    from hands_data.io.bvh import write_bvh

    _check_format(format)
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if format in ("bvh", "both"):
        for role in _ROLES:
            p = d / f"{role}.bvh"
            write_bvh(dataclasses.replace(result.motions[role], actor=None), p, unit="mm",
                      precision=bvh_precision)
            written.append(p)
    if format in ("fbx", "both"):
        p = d / "take.fbx"
        _fbx_writer()({role: result.motions[role] for role in _ROLES}, p)
        written.append(p)
    if result.audio is not None:
        p = d / "audio.wav"
        _write_wav(p, result.audio, result.truth.audio_rate)
        written.append(p)
    for name, text in (
        ("annotations.csv", _annotations_csv(result.truth.segments)),
        ("holder.csv", _holder_csv(result.holder)),
        ("transcript.srt", _srt(result.truth.utterances)),
        ("truth.json", json.dumps(result.truth.to_dict(), indent=2) + "\n"),
    ):
        p = d / name
        _write_text(p, text)
        written.append(p)
    return written


# =================================================================================================
# a session
# =================================================================================================
@dataclass(frozen=True)
class _TakeJob:
    root: Path
    pair_index: int
    activity_index: int
    seed: int
    primary: ParticipantSpec
    robot: ParticipantSpec
    repetitions: int
    activity_duration_s: tuple[float, float]
    pause_s: tuple[float, float]
    audio_rate: int
    format: str
    bvh_precision: int


def _run_job(job: _TakeJob) -> TakeInfo:
    act = ACTIVITIES[job.activity_index]
    res = generate_take(
        act, seed=[job.seed, 2, job.pair_index, job.activity_index], primary=job.primary,
        robot=job.robot, repetitions=job.repetitions,
        activity_duration_s=job.activity_duration_s, pause_s=job.pause_s,
        audio_rate=job.audio_rate,
    )
    rel = Path(res.pair) / act.activity_id
    files = write_take(res, job.root / rel, format=job.format,  # type: ignore[arg-type]
                       bvh_precision=job.bvh_precision)
    return TakeInfo(take_id=res.take_id, pair=res.pair, activity_id=act.activity_id,
                    folder=job.root / rel, files=tuple(files), n_frames=res.truth.n_frames,
                    duration_s=(res.truth.n_frames - 1) * res.truth.frame_period_ns / NS_PER_S)


def _prepare_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a folder", path=out)
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise OutputExistsError(
                f"{out}: folder is not empty; pass overwrite=True to write into it", path=out)
        # remove what an earlier synthetic session wrote (and only that), so no stale take stays
        old = out / "session.json"
        if old.is_file():
            try:
                listed = json.loads(old.read_text(encoding="utf-8")).get("takes", [])
            except (ValueError, AttributeError):
                listed = []
            for entry in listed:
                rel = Path(str(entry.get("path", ""))) if isinstance(entry, dict) else None
                if rel is None or rel.is_absolute() or ".." in rel.parts or not rel.parts:
                    continue
                target = out / rel
                if target.is_dir():
                    shutil.rmtree(target)
                    parent = target.parent
                    if parent != out and parent.is_dir() and not any(parent.iterdir()):
                        parent.rmdir()
    out.mkdir(parents=True, exist_ok=True)


def generate_session(
    out: str | os.PathLike[str],
    *,
    pairings: int = 12,
    activities: int = 13,
    seed: int = 0,
    format: Format = "bvh",
    audio_rate: int = 48000,
    repetitions: int = 3,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
    activity_duration_s: tuple[float, float] = (4.0, 8.0),
    pause_s: tuple[float, float] = (1.0, 2.0),
    bvh_precision: int = 6,
) -> SessionSummary:
    """Write a synthetic session (``pairings`` x ``activities`` takes) into the folder ``out``.

    Pairings are couples in both role orders (P01-P02, P02-P01, P03-P04 ...); ``activities``
    takes the first K of the catalogue (12 activities + neutral). Each participant has a seeded
    height (1.60-1.90 m) used in all their takes. ``format``: ``"bvh"`` (``primary.bvh``,
    ``robot.bvh``), ``"fbx"`` (``take.fbx``) or ``"both"``; FBX needs
    ``hands_data.io.fbx.write_fbx`` and raises ``ExportError`` before anything is written when it
    is missing. ``progress(done, total)`` is called after every take; ``workers`` processes
    (default: the CPU count, 1 = in this process) generate the takes. The result does not depend
    on ``workers``. Raises ``OutputExistsError`` when ``out`` is not empty and not ``overwrite``
    (with ``overwrite``, the takes a previous ``session.json`` there lists are removed first).
    """
    if not 1 <= pairings <= 98:
        raise ValueError(f"pairings must be in 1..98, got {pairings}")
    if not 1 <= activities <= len(ACTIVITIES):
        raise ValueError(f"activities must be in 1..{len(ACTIVITIES)}, got {activities}")
    if repetitions < 1:
        raise ValueError(f"repetitions must be >= 1, got {repetitions}")
    if audio_rate < 8000:
        raise ValueError(f"audio_rate must be >= 8000 Hz, got {audio_rate}")
    _check_format(format)
    root = Path(out)
    _prepare_out(root, overwrite)

    people = participants_for(pairings, seed)
    pair_ids = []
    jobs = []
    for p in range(pairings):
        a, b = _pair_members(p)
        pair_ids.append(f"{people[a].participant_id}-{people[b].participant_id}")
        for k in range(activities):
            jobs.append(_TakeJob(root, p, k, int(seed), people[a], people[b], repetitions,
                                 tuple(activity_duration_s), tuple(pause_s), audio_rate, format,
                                 bvh_precision))
    total = len(jobs)
    n_workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
    n_workers = min(n_workers, total)
    infos: dict[tuple[int, int], TakeInfo] = {}
    if n_workers <= 1:
        for j in jobs:
            infos[(j.pair_index, j.activity_index)] = _run_job(j)
            if progress:
                progress(len(infos), total)
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=n_workers) as pool:
            futs = {pool.submit(_run_job, j): (j.pair_index, j.activity_index) for j in jobs}
            for fut in concurrent.futures.as_completed(futs):
                infos[futs[fut]] = fut.result()
                if progress:
                    progress(len(infos), total)
    takes = tuple(infos[(j.pair_index, j.activity_index)] for j in jobs)

    from hands_data._version import __version__

    session = {
        "generator": GENERATOR_NAME,
        "generator_version": SYNTH_VERSION,
        "hands_data_version": __version__,
        "synthetic": True,
        "seed": int(seed),
        "parameters": {
            "pairings": pairings, "activities": activities, "format": format,
            "audio_rate": audio_rate, "repetitions": repetitions,
            "activity_duration_s": list(activity_duration_s), "pause_s": list(pause_s),
            "bvh_unit": "mm",
            "bvh_precision": bvh_precision, "frame_period_ns": CAPTURY_FRAME_PERIOD_NS,
        },
        "participants": [p.to_dict() for p in people],
        "pairings": [{"pair": pid, "primary": pid.split("-")[0], "robot": pid.split("-")[1]}
                     for pid in pair_ids],
        "activities": [ACTIVITIES[k].activity_id for k in range(activities)],
        "takes": [{"take_id": ti.take_id, "path": f"{ti.pair}/{ti.activity_id}",
                   "n_frames": ti.n_frames} for ti in takes],
        "notes": "Synthetic session made by hands_data.synth; ground truth in each take's truth.json.",
    }
    sj = root / "session.json"
    _write_text(sj, json.dumps(session, indent=2) + "\n")
    return SessionSummary(root=root, seed=int(seed), format=format,
                          participants=people,
                          pairings=tuple(pair_ids), takes=takes, session_json=sj)
