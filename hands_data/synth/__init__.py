"""A deterministic generator of synthetic, Captury-like 3HANDS export folders.

The real 3HANDS files are not public; this package writes folders with the layout of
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

The modules, bottom to top: ``records`` (the public dataclasses), ``seeds``, ``maths``,
``timeline`` (:func:`plan_take`), ``skeleton``, ``ik``, ``poses``, ``body`` (the motion),
``audio``, ``take`` (one take in memory), ``files`` (:func:`write_take`, through the writers
of :mod:`hands_data.io`) and ``session`` (:func:`generate_session`).
"""

from __future__ import annotations

import warnings

from hands_data.synth.files import write_take
from hands_data.synth.records import (
    GENERATOR_NAME,
    SYNTH_VERSION,
    Format,
    GeneratedTake,
    ParticipantSpec,
    PlannedHandover,
    SegmentTruth,
    SessionSummary,
    SessionTake,
    TakeTruth,
    Timeline,
    UtteranceTruth,
)
from hands_data.synth.session import generate_session, participants_for
from hands_data.synth.skeleton import palm_positions
from hands_data.synth.take import generate_long_take, generate_take
from hands_data.synth.timeline import (
    HANDOVER_DURATION_MEAN_S,
    HANDOVER_DURATION_MIN_S,
    HANDOVER_DURATION_STD_S,
    draw_handover_durations,
    plan_take,
)

__all__ = [
    "SYNTH_VERSION",
    "GENERATOR_NAME",
    "HANDOVER_DURATION_MEAN_S",
    "HANDOVER_DURATION_STD_S",
    "HANDOVER_DURATION_MIN_S",
    "Format",
    "ParticipantSpec",
    "SegmentTruth",
    "UtteranceTruth",
    "TakeTruth",
    "Timeline",
    "PlannedHandover",
    "GeneratedTake",
    "SessionTake",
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

#: Old names kept for one release: old -> new.
_DEPRECATED = {"TakePlan": "Timeline", "TakeResult": "GeneratedTake", "TakeInfo": "SessionTake"}


def __getattr__(name: str) -> object:
    """The deprecated names of :data:`_DEPRECATED`, with a ``DeprecationWarning``."""
    new = _DEPRECATED.get(name)
    if new is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"hands_data.synth.{name} is deprecated and will be removed in the next "
                  f"release; use hands_data.synth.{new}", DeprecationWarning, stacklevel=2)
    return globals()[new]
