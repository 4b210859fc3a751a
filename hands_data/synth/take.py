"""One take in memory: the timeline, both motions, the audio, the per-frame holder and the
truth; and one long take for benchmarks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.records import Activity
from hands_data.synth.body import make_motions
from hands_data.synth.records import (
    CLAP_RISE_S,
    GeneratedTake,
    ParticipantSpec,
    SegmentTruth,
    TakeTruth,
    UtteranceTruth,
)
from hands_data.synth.seeds import entropy_list, streams
from hands_data.synth.timeline import as_activity, plan_take

__all__ = ["generate_take", "generate_long_take"]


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
) -> GeneratedTake:
    """One take in memory: both motions, the audio, the per-frame holder and the truth.

    ``seed`` (an int or a sequence of ints, a ``numpy`` seed-sequence entropy) fixes
    everything; ``primary``/``robot`` default to P01 (1.75 m) and P02 (1.70 m); see
    :func:`plan_take` for ``repetitions``, ``duration_s``, ``activity_duration_s`` and
    ``pause_s``. With
    ``audio=False`` no samples are made (``audio`` is ``None``; the truth still holds the sync).
    """
    if audio_rate < 8000:
        raise ValueError(f"audio_rate must be >= 8000 Hz, got {audio_rate}")
    act = as_activity(activity)
    primary = primary or ParticipantSpec("P01", 1.75)
    robot = robot or ParticipantSpec("P02", 1.70)
    pair = f"{primary.participant_id}-{robot.participant_id}"
    take_id = f"{pair}_{act.activity_id}"
    plan = plan_take(act, seed=seed, repetitions=repetitions, duration_s=duration_s,
                     activity_duration_s=activity_duration_s, pause_s=pause_s)
    take_streams = streams(seed)
    mo = make_motions(plan, act, primary, robot, np.random.default_rng(take_streams[1]))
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
        cues.append(UtteranceTruth(sa, sb, speaker, text,
                                   (sa - plan.offset_s) / scale, (sb - plan.offset_s) / scale))
    n_samples = int(np.ceil((plan.offset_s + scale * plan.t_end + plan.audio_tail_s) * audio_rate))
    samples = None
    if audio:
        from hands_data.synth.audio import synth_audio  # scipy.signal: only when audio is made

        samples = synth_audio(np.random.default_rng(take_streams[2]), audio_rate, n_samples,
                              claps_audio, cues)
    truth = TakeTruth(
        take_id=take_id, pair=pair, activity_id=act.activity_id,
        primary_participant=primary.participant_id, robot_participant=robot.participant_id,
        frame_period_ns=plan.frame_period_ns, n_frames=f, audio_rate=audio_rate,
        audio_samples=n_samples, offset_s=plan.offset_s, drift_ppm=plan.drift_ppm,
        claps_motion_s=plan.claps, claps_audio_s=claps_audio, clap_rise_s=CLAP_RISE_S,
        segments=tuple(segments), utterances=tuple(cues), seed=entropy_list(seed),
    )
    return GeneratedTake(take_id=take_id, pair=pair, activity_id=act.activity_id,
                         motions={"primary": mo.primary, "robot": mo.robot}, audio=samples,
                         holder=holder, truth=truth, plan=plan)


def generate_long_take(
    duration_s: float = 300.0,
    *,
    activity: str | Activity = "paint-wall-low",
    seed: int | Sequence[int] = 0,
    audio_rate: int = 48000,
    audio: bool = True,
) -> GeneratedTake:
    """One take of ``duration_s`` seconds (as many hand-over/take-back cycles as fit), for
    benchmarks of readers, FK, sync and export on long recordings."""
    if duration_s < 45.0:
        raise ValueError(f"duration_s must be >= 45 s (claps and at least one cycle), got {duration_s}")
    return generate_take(activity, seed=seed, repetitions=None, duration_s=duration_s,
                         audio_rate=audio_rate, audio=audio)
