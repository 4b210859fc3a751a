"""The public records of the generator: participants, the truth of a take (``truth.json``),
a take's timeline, a generated take in memory, and what a written session holds.

Lengths are metres, times seconds on the motion clock unless a name says otherwise
(``UtteranceTruth.start_s`` is on the audio clock, as ``transcript.srt`` writes it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.motion import Motion

__all__ = [
    "SYNTH_VERSION",
    "GENERATOR_NAME",
    "Format",
    "Speaker",
    "PROFILE_HEIGHT_M",
    "CLAP_RISE_S",
    "ParticipantSpec",
    "SegmentTruth",
    "UtteranceTruth",
    "TakeTruth",
    "PlannedHandover",
    "Timeline",
    "GeneratedTake",
    "SessionTake",
    "SessionSummary",
]

#: Version of the generator; recorded in ``session.json`` and ``truth.json``. Bump it whenever
#: the same seed would give different files.
SYNTH_VERSION = "1.1.0"
GENERATOR_NAME = "hands-data synth"

#: What :func:`~hands_data.synth.write_take` writes for the motion: BVH, FBX or both.
Format = Literal["bvh", "fbx", "both"]
#: Who says an utterance.
Speaker = Literal["primary", "robot"]

#: CAPTURY69's rest offsets are for a person of this height (m); a participant's skeleton is
#: scaled by ``height_m / PROFILE_HEIGHT_M``.
PROFILE_HEIGHT_M = 1.75

#: Rise time of a clap transient in the audio (s), recorded as ``clap_rise_s``.
CLAP_RISE_S = 0.002


@dataclass(frozen=True)
class ParticipantSpec:
    """One synthetic participant: body height and the scale applied to the profile's offsets."""

    participant_id: str
    height_m: float

    @property
    def scale(self) -> float:
        return self.height_m / PROFILE_HEIGHT_M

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
    speaker: Speaker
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
    """One planned segment of a :class:`Timeline`: motion-clock seconds of its start, transfer
    and end, the dwell at the meeting point and the meeting point's jitter."""

    kind: Literal["hand-over", "take-back"]
    repetition: int
    start: float
    transfer: float
    end: float
    dwell: float  # both hands still at the meeting point for [transfer - dwell/2, transfer + dwell/2]
    meet_jitter: tuple[float, float, float]  # body frame, metres


@dataclass(frozen=True)
class Timeline:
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
    utterances: tuple[tuple[float, float, Speaker, str], ...]  # motion clock
    offset_s: float
    drift_ppm: float
    audio_tail_s: float

    def handover_durations(self) -> NDArray[np.float64]:
        """``(H,)`` segment durations (s), end minus start."""
        return np.array([h.end - h.start for h in self.handovers])


@dataclass(eq=False)
class GeneratedTake:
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
    plan: Timeline


@dataclass(frozen=True)
class SessionTake:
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
    takes: tuple[SessionTake, ...]
    session_json: Path

    @property
    def take_ids(self) -> list[str]:
        return [t.take_id for t in self.takes]
