"""Clap synchronisation of a take's audio with its motion.

``audio_claps`` finds clap onsets in the audio, ``motion_claps`` in one actor's palm distance,
``matching`` pairs their triplets and fits the clock map (:class:`~hands_data.domain.clock.ClockMap`).
``docs/sync.md`` explains the method, the thresholds and the verdicts.
"""

from hands_data.domain.clock import audio_to_motion_time, motion_to_audio_time
from hands_data.sync.audio_claps import (
    SENSITIVE_CLAP_PARAMS,
    ClapParams,
    ClapsAndCandidates,
    detect_audio_claps,
    detect_audio_claps_windows,
    find_claps,
    onset_strength,
)
from hands_data.sync.matching import (
    DEFAULT_CLAP_WINDOW_S,
    DEFAULT_GUIDED_TOLERANCE_S,
    DEFAULT_MAX_OFFSET_S,
    FAIR_RESIDUAL_S,
    GOOD_RESIDUAL_S,
    SyncResult,
    Verdict,
    clap_windows,
    find_triplets,
    merge_clap_times,
    synchronize,
)
from hands_data.sync.motion_claps import clap_minima, detect_motion_claps, palm_distance

__all__ = [
    "SENSITIVE_CLAP_PARAMS",
    "ClapParams",
    "ClapsAndCandidates",
    "detect_audio_claps",
    "detect_audio_claps_windows",
    "find_claps",
    "onset_strength",
    "DEFAULT_CLAP_WINDOW_S",
    "DEFAULT_GUIDED_TOLERANCE_S",
    "DEFAULT_MAX_OFFSET_S",
    "FAIR_RESIDUAL_S",
    "GOOD_RESIDUAL_S",
    "SyncResult",
    "Verdict",
    "clap_windows",
    "find_triplets",
    "merge_clap_times",
    "synchronize",
    "clap_minima",
    "detect_motion_claps",
    "palm_distance",
    "audio_to_motion_time",
    "motion_to_audio_time",
]
