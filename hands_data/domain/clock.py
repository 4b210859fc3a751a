"""Clock maps between a take's audio clock and its motion clock (the master clock).

``audio_t = offset_s + (1 + drift) * motion_t`` (seconds, both clocks; ``drift`` a ratio, not
ppm). The sync (:mod:`hands_data.sync`) measures the map; the transcript reader and the MCAP
writer apply it. Anything with a ``clock`` attribute (a ``SyncResult``, a stored ``SyncInfo``)
or a tuple ``(offset_s, drift)`` is accepted where a map is asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ClockMap", "HasClock", "clock_map", "motion_to_audio_time", "audio_to_motion_time"]


@dataclass(frozen=True)
class ClockMap:
    """``audio_t = offset_s + (1 + drift) * motion_t``; ``drift`` is a ratio (1e-6 = 1 ppm)."""

    offset_s: float
    drift: float = 0.0

    def motion_to_audio(self, t_motion_s: ArrayLike) -> NDArray[np.float64]:
        """Motion-clock seconds -> audio-clock seconds (any shape, float64)."""
        return self.offset_s + (1.0 + self.drift) * np.asarray(t_motion_s, dtype=np.float64)

    def audio_to_motion(self, t_audio_s: ArrayLike) -> NDArray[np.float64]:
        """Audio-clock seconds -> motion-clock seconds (any shape, float64)."""
        return (np.asarray(t_audio_s, dtype=np.float64) - self.offset_s) / (1.0 + self.drift)


@runtime_checkable
class HasClock(Protocol):
    """A sync description that knows its clock map (``SyncResult``, ``SyncInfo``)."""

    @property
    def clock(self) -> ClockMap: ...


def clock_map(sync: ClockMap | HasClock | tuple[float, float]) -> ClockMap:
    """The :class:`ClockMap` of a map, of anything with a ``clock``, or of ``(offset_s, drift)``."""
    if isinstance(sync, ClockMap):
        return sync
    if isinstance(sync, HasClock):
        return sync.clock
    offset_s, drift = sync
    return ClockMap(float(offset_s), float(drift))


def motion_to_audio_time(
    t_motion_s: ArrayLike, sync: ClockMap | HasClock | tuple[float, float]
) -> NDArray[np.float64]:
    """``offset + (1 + drift) * t``: motion-clock seconds to audio-clock seconds."""
    return clock_map(sync).motion_to_audio(t_motion_s)


def audio_to_motion_time(
    t_audio_s: ArrayLike, sync: ClockMap | HasClock | tuple[float, float]
) -> NDArray[np.float64]:
    """``(t - offset) / (1 + drift)``: audio-clock seconds to motion-clock seconds."""
    return clock_map(sync).audio_to_motion(t_audio_s)
