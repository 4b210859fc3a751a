"""Matching audio clap triplets with motion clap triplets, and the clock fit.

The protocol: the primary claps three times at the start and three times at the end of every
take. :func:`~hands_data.sync.audio_claps.detect_audio_claps` finds the claps on the audio
clock, :func:`~hands_data.sync.motion_claps.detect_motion_claps` on the motion clock, and
:func:`synchronize` matches the triplets and fits

    ``audio_t = offset_s + (1 + drift) * motion_t``          (seconds, both clocks)

by least squares over the matched claps (a :class:`~hands_data.domain.clock.ClockMap`). The motion
clock is the master clock. ``docs/sync.md`` explains the method, the thresholds, the verdicts
and what the residuals mean.

The protocol puts the claps at the start and the end of the recording, so the audio needs to
be searched only there: :func:`clap_windows` chooses those spans (``clap_window_s``; ``None``
is the whole track), widened to wherever the motion's clap triplets say the audio claps can
be; ``synchronize(..., clap_windows_s=...)`` then only trusts audio triplets it could check.

A sync that cannot be trusted raises :class:`~hands_data.errors.SyncError` with the reason;
it never returns a wrong offset silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hands_data.domain.clock import ClockMap
from hands_data.domain.conventions import CLAP_WINDOW_S, NS_PER_S
from hands_data.domain.intervals import merge_spans
from hands_data.domain.records import SyncInfo
from hands_data.errors import SyncError

__all__ = [
    "Verdict",
    "SyncResult",
    "find_triplets",
    "clap_windows",
    "synchronize",
    "merge_clap_times",
    "GOOD_RESIDUAL_S",
    "FAIR_RESIDUAL_S",
    "DEFAULT_CLAP_WINDOW_S",
    "DEFAULT_MAX_OFFSET_S",
    "DEFAULT_GUIDED_TOLERANCE_S",
]

Verdict = Literal["good", "fair", "offset-only", "poor"]

#: Largest clap residual of a ``good`` sync: a quarter of a 25 Hz frame.
GOOD_RESIDUAL_S = 0.010
#: Largest clap residual of a ``fair`` sync: half a 25 Hz frame. Above it: ``poor``.
FAIR_RESIDUAL_S = 0.020
#: Audio searched for claps at each end of the track (s), see :func:`clap_windows`.
DEFAULT_CLAP_WINDOW_S = CLAP_WINDOW_S
#: Largest audio-motion clock offset (s) the clap windows allow for around motion triplets.
DEFAULT_MAX_OFFSET_S = 10.0
#: How far (s) each gap of a guided audio triplet may be from its motion triplet's gap.
DEFAULT_GUIDED_TOLERANCE_S = 0.03
# A candidate this near a clap is the same event.
_SAME_EVENT_S = 0.005
# More guided matches than this: the events are no claps (a track of clicks); not searched on.
_MAX_GUIDED_MATCHES = 1_000
# More triplet matches than this (a take is 2 x 2): the triplets are no protocol marks.
_MAX_MATCHES = 200


# ---------------------------------------------------------------------------------------------
# the result
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SyncResult:
    """How a take's audio clock maps onto its motion clock.

    ``audio_t = offset_s + (1 + drift) * motion_t``. ``drift`` is a ratio (``drift_ppm`` is
    ``drift * 1e6``); it is ``0.0`` for an ``offset-only`` sync. ``audio_claps_s`` and
    ``motion_claps_s`` are the matched claps ``(K,)`` (K = 6; 5 for a guided match that lost
    one clap; 3 for offset-only), in time order; ``residuals_s`` is ``(K,)`` observed minus fitted
    audio time of each matched clap.
    ``triplets_audio`` / ``triplets_motion`` are every triplet found, ``(T, 3)`` seconds.
    """

    offset_s: float
    drift: float
    audio_claps_s: NDArray[np.float64]
    motion_claps_s: NDArray[np.float64]
    residuals_s: NDArray[np.float64]
    verdict: Verdict
    notes: tuple[str, ...] = ()
    take: str | None = None
    triplets_audio: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    triplets_motion: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def drift_ppm(self) -> float:
        return self.drift * 1e6

    @property
    def has_drift(self) -> bool:
        """Whether the drift was measured (two triplets matched), not assumed zero."""
        return self.verdict != "offset-only"

    @property
    def n_claps(self) -> int:
        return int(self.audio_claps_s.shape[0])

    @property
    def max_residual_s(self) -> float:
        return float(np.max(np.abs(self.residuals_s))) if self.residuals_s.size else 0.0

    @property
    def rms_residual_s(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_s**2))) if self.residuals_s.size else 0.0

    @property
    def clock(self) -> ClockMap:
        """The audio <-> motion clock map this sync measured."""
        return ClockMap(self.offset_s, self.drift)

    def motion_to_audio(self, t_motion_s: ArrayLike) -> NDArray[np.float64]:
        """Motion-clock seconds -> audio-clock seconds (any shape)."""
        return self.clock.motion_to_audio(t_motion_s)

    def audio_to_motion(self, t_audio_s: ArrayLike) -> NDArray[np.float64]:
        """Audio-clock seconds -> motion-clock seconds (any shape)."""
        return self.clock.audio_to_motion(t_audio_s)

    def to_info(self) -> SyncInfo:
        """The record stored with the take (integer ns offset, ppm drift, ms residuals)."""
        return SyncInfo(
            offset_ns=round(self.offset_s * NS_PER_S),
            drift_ppm=self.drift_ppm if self.has_drift else None,
            residuals_ms=[float(r * 1e3) for r in self.residuals_s],
            max_residual_ms=self.max_residual_s * 1e3,
            n_claps=self.n_claps,
            verdict=self.verdict,
            notes=list(self.notes),
        )


# ---------------------------------------------------------------------------------------------
# triplets and matching
# ---------------------------------------------------------------------------------------------
def find_triplets(
    times_s: ArrayLike,
    *,
    spacing_s: tuple[float, float] = (0.25, 1.0),
    regularity: float = 0.4,
    isolation_s: float = 1.0,
) -> NDArray[np.intp]:
    """``(T, 3)`` indices (into the sorted ``times_s``) of the clap triplets, in time order.

    A triplet is three consecutive events whose two gaps lie in ``spacing_s`` and differ by at
    most ``regularity`` times the larger gap, with no other event within ``isolation_s``
    before the first or after the third (four regular claps are no triplet: which three
    would be meant is unknowable).
    """
    t = np.sort(np.asarray(times_s, dtype=np.float64).ravel())
    n = t.shape[0]
    if n < 3:
        return np.zeros((0, 3), dtype=np.intp)
    i = np.arange(n - 2)
    g1, g2 = t[i + 1] - t[i], t[i + 2] - t[i + 1]
    lo, hi = spacing_s
    ok = (g1 >= lo) & (g1 <= hi) & (g2 >= lo) & (g2 <= hi)
    ok &= np.abs(g1 - g2) <= regularity * np.maximum(g1, g2)
    before = np.concatenate([[np.inf], np.diff(t)])[i]  # gap to the event before the first
    after = np.concatenate([np.diff(t), [np.inf]])[i + 2]  # gap to the event after the third
    ok &= (before > isolation_s) & (after > isolation_s)
    idx = i[ok]
    return np.stack([idx, idx + 1, idx + 2], axis=1) if idx.size else np.zeros((0, 3), dtype=np.intp)


def _merge_windows(
    windows: Sequence[tuple[float, float]], duration_s: float
) -> list[tuple[float, float]]:
    """Windows clipped to ``[0, duration_s]``, sorted, overlapping ones merged, empty dropped."""
    return merge_spans((max(0.0, float(a)), min(duration_s, float(b))) for a, b in windows)


def clap_windows(
    audio_duration_s: float,
    motion_claps_s: ArrayLike | None = None,
    *,
    clap_window_s: float | None = DEFAULT_CLAP_WINDOW_S,
    max_offset_s: float = DEFAULT_MAX_OFFSET_S,
    max_drift_ppm: float = 1000.0,
    spacing_s: tuple[float, float] = (0.25, 1.0),
    regularity: float = 0.4,
    isolation_s: float = 1.0,
    margin_s: float = 0.5,
) -> tuple[tuple[float, float], ...]:
    """The spans of the audio track (``(start_s, end_s)``, audio clock, ascending, disjoint) to
    search for claps.

    The protocol puts the claps at the start and the end of the recording: the first and the
    last ``clap_window_s`` of the track. With ``motion_claps_s`` (``detect_motion_claps``), the
    windows also cover, around every clap triplet of the motion (:func:`find_triplets` with
    ``spacing_s``, ``regularity``, ``isolation_s``), every audio time its claps can have for an
    offset within ``±max_offset_s`` and a drift within ``±max_drift_ppm``, plus the
    ``isolation_s`` that :func:`synchronize` checks on each side and ``margin_s``: for such
    offsets, every audio triplet that can match a motion triplet is searched and checked, so
    the windows give the sync of the whole track. Windows that overlap are merged; when they
    cover the whole track (a track shorter than two windows) the result is
    ``((0, audio_duration_s),)``. ``clap_window_s=None`` is the whole track.
    """
    d = float(audio_duration_s)
    if not (np.isfinite(d) and d > 0):
        raise ValueError(f"audio_duration_s must be positive, got {audio_duration_s}")
    if clap_window_s is None:
        return ((0.0, d),)
    if not clap_window_s > 0:
        raise ValueError(f"clap_window_s must be positive or None, got {clap_window_s}")
    if not max_offset_s >= 0:
        raise ValueError(f"max_offset_s must be >= 0, got {max_offset_s}")
    wins = [(0.0, clap_window_s), (d - clap_window_s, d)]
    if motion_claps_s is not None:
        m = np.sort(np.asarray(motion_claps_s, dtype=np.float64).ravel())
        m = m[np.isfinite(m)]
        tri = find_triplets(m, spacing_s=spacing_s, regularity=regularity, isolation_s=isolation_s)
        drift = max_drift_ppm * 1e-6
        slack = max_offset_s + isolation_s + margin_s
        for i0, _, i2 in tri:  # motion times are >= 0
            lo, hi = m[i0], m[i2]
            wins.append((lo * (1 - drift) - slack, hi * (1 + drift) + slack))
    merged = _merge_windows(wins, d)
    return tuple(merged) if merged else ((0.0, d),)


def _fmt_windows(windows: Sequence[tuple[float, float]]) -> str:
    return " and ".join(f"{a:.1f}-{b:.1f} s" for a, b in windows) or "no part"


@dataclass(frozen=True)
class _Match:
    a: int  # audio triplet index
    m: int  # motion triplet index
    offset: float  # mean(audio - motion) of the triplet


def _fmt(ts: NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in ts) + "]"


def synchronize(
    audio_claps_s: ArrayLike,
    motion_claps_s: ArrayLike,
    *,
    take: str | None = None,
    spacing_s: tuple[float, float] = (0.25, 1.0),
    regularity: float = 0.4,
    isolation_s: float = 1.0,
    shape_tolerance_s: float = 0.06,
    max_drift_ppm: float = 1000.0,
    good_residual_s: float = GOOD_RESIDUAL_S,
    fair_residual_s: float = FAIR_RESIDUAL_S,
    clap_windows_s: Sequence[tuple[float, float]] | None = None,
    audio_duration_s: float | None = None,
    audio_candidates_s: ArrayLike | None = None,
    guided_tolerance_s: float = DEFAULT_GUIDED_TOLERANCE_S,
) -> SyncResult:
    """Match the clap triplets of both clocks and fit ``audio_t = offset + (1 + drift) * motion_t``.

    ``audio_claps_s``: clap onsets on the audio clock (``detect_audio_claps``);
    ``motion_claps_s``: clap times on the motion clock (``detect_motion_claps``); seconds, any
    order, extra events allowed. Triplets are found in each with :func:`find_triplets`
    (``spacing_s``, ``regularity``, ``isolation_s``). An audio and a motion triplet *match*
    when both gaps agree within ``shape_tolerance_s``. Two matches (start and end) are
    *consistent* when they keep the time order and their offsets differ by at most
    ``max_drift_ppm * span + 2 * shape_tolerance_s``.

    * Two consistent matches: least squares over the 6 claps; ``verdict`` is ``good`` when
      every residual is within ``good_residual_s``, ``fair`` within ``fair_residual_s``, else
      ``poor``. Of several consistent pairs of matches the widest is used; if another one
      gives a different offset the sync is ambiguous and raises.
    * Exactly one match (or only matches that agree on the offset): the offset of its 3 claps,
      drift 0, ``verdict`` ``offset-only`` with a note.
    * Otherwise (no triplet in one clock, no match, matches that disagree, a fitted drift over
      ``max_drift_ppm``) :class:`~hands_data.errors.SyncError` with the reason.

    ``clap_windows_s``: when the audio claps were searched only in some spans of the track
    (:func:`clap_windows`; audio seconds), those spans, and ``audio_duration_s`` the track's
    length (default: the end of the last span). An audio triplet is then used only when its
    claps and the ``isolation_s`` on each side of it lie within one span or reach the track's
    own start or end: a triplet at a span's inner edge could have a fourth clap just outside
    it. Every ``SyncError`` then names the spans. Spans that cover the whole track change
    nothing.

    ``audio_candidates_s``: weaker clap candidates (``detect_audio_claps`` with
    ``SENSITIVE_CLAP_PARAMS``: more of the claps, and more false ones), used only when the
    claps above give no sync with drift (``offset-only`` or a refusal). The *guided* match then
    looks, among the claps and candidates together, for three events with the gaps of a
    motion triplet (each within ``guided_tolerance_s``), with no isolation asked for: a false
    clap beside a triplet, or a clap only the candidates hold, no longer hides it. It is used
    only when it gives a start and an end match that are consistent as above (a single guided
    match is never used; failing two whole triplets, a whole one at one end and two events
    with one of the gaps of the other motion triplet, fitted on 5 claps), every consistent
    pairing agrees on the offset, and an ``offset-only`` result of the claps agrees with it;
    otherwise the result (or the refusal) of the claps stands. A guided result says so in
    its notes.
    """
    windows, dur = _searched_windows(clap_windows_s, audio_duration_s)
    if not guided_tolerance_s > 0:
        raise ValueError(f"guided_tolerance_s must be positive, got {guided_tolerance_s}")
    kw = {"take": take, "spacing_s": spacing_s, "regularity": regularity,
          "isolation_s": isolation_s, "max_drift_ppm": max_drift_ppm,
          "good_residual_s": good_residual_s, "fair_residual_s": fair_residual_s}
    try:
        return _sync_or_guided(audio_claps_s, motion_claps_s, audio_candidates_s,
                               shape_tolerance_s=shape_tolerance_s, windows=windows, duration_s=dur,
                               guided_tolerance_s=guided_tolerance_s, kw=kw)
    except SyncError as e:
        if windows is None:
            raise
        raise SyncError(
            take, f"{e.reason}; the audio was searched for claps only in {_fmt_windows(windows)} "
                  f"of its {dur:.1f} s (the clap windows; clap_window_s=None searches the whole "
                  f"track)", residual=e.residual) from None


def _searched_windows(
    clap_windows_s: Sequence[tuple[float, float]] | None, audio_duration_s: float | None,
) -> tuple[list[tuple[float, float]] | None, float]:
    """The spans of the track searched for claps, merged (``None``: the whole track), and the
    track's length (default: the end of the last span; 0.0 without spans)."""
    if clap_windows_s is None:
        return None, 0.0
    ws = [(float(a), float(b)) for a, b in clap_windows_s]
    dur = float(audio_duration_s) if audio_duration_s is not None else max(
        (b for _, b in ws), default=0.0)
    windows = _merge_windows(ws, dur)
    if len(windows) == 1 and windows[0][0] <= 0.0 and windows[0][1] >= dur:
        return None, dur  # the whole track
    return windows, dur


def _sync_or_guided(
    audio_claps_s: ArrayLike, motion_claps_s: ArrayLike, audio_candidates_s: ArrayLike | None, *,
    shape_tolerance_s: float, windows: list[tuple[float, float]] | None, duration_s: float,
    guided_tolerance_s: float, kw: dict,
) -> SyncResult:
    """The claps' own sync; the guided match where that has no drift and candidates are given
    (see :func:`synchronize`)."""
    result: SyncResult | None = None
    try:
        result = _synchronize(audio_claps_s, motion_claps_s, shape_tolerance_s=shape_tolerance_s,
                              windows=windows, duration_s=duration_s, **kw)
    except SyncError as e:
        if audio_candidates_s is None:
            raise
        refusal = e
    else:
        if result.verdict != "offset-only" or audio_candidates_s is None:
            return result
    guided = _guided(audio_claps_s, audio_candidates_s, motion_claps_s,
                     tolerance_s=guided_tolerance_s, **kw)
    if guided is None:
        if result is not None:
            return result
        raise SyncError(kw["take"], f"{refusal.reason}; nor do the audio's clap candidates, "
                                    f"matched to the motion triplets' gaps", residual=refusal.residual)
    if result is not None:  # the claps' one triplet must lie on the guided line
        at = float(np.mean(result.motion_claps_s))
        expected = guided.offset_s + guided.drift * at
        if abs(expected - result.offset_s) > 2 * guided_tolerance_s:
            raise SyncError(kw["take"], f"ambiguous: the claps' one triplet gives offset "
                                        f"{result.offset_s:.3f} s, the guided match of the clap "
                                        f"candidates {expected:.3f} s there")
    return guided


def _synchronize(
    audio_claps_s: ArrayLike,
    motion_claps_s: ArrayLike,
    *,
    take: str | None,
    spacing_s: tuple[float, float],
    regularity: float,
    isolation_s: float,
    shape_tolerance_s: float,
    max_drift_ppm: float,
    good_residual_s: float,
    fair_residual_s: float,
    windows: list[tuple[float, float]] | None,
    duration_s: float,
) -> SyncResult:
    a_t = np.sort(np.asarray(audio_claps_s, dtype=np.float64).ravel())
    m_t = np.sort(np.asarray(motion_claps_s, dtype=np.float64).ravel())
    for name, arr in (("audio", a_t), ("motion", m_t)):
        if not np.all(np.isfinite(arr)):
            raise SyncError(take, f"{name} clap times hold NaN or infinity")
    a_tri = find_triplets(a_t, spacing_s=spacing_s, regularity=regularity, isolation_s=isolation_s)
    m_tri = find_triplets(m_t, spacing_s=spacing_s, regularity=regularity, isolation_s=isolation_s)
    a_trip, m_trip = a_t[a_tri], m_t[m_tri]
    a_trip, unchecked = _checkable_triplets(a_trip, windows, isolation_s, duration_s)
    found = _Found(take, a_trip, m_trip,
                   f"audio claps {_fmt(a_t)} ({len(a_trip)} triplets{unchecked}), "
                   f"motion claps {_fmt(m_t)} ({len(m_trip)} triplets)")
    if len(a_trip) == 0 or len(m_trip) == 0:
        which = "audio" if len(a_trip) == 0 else "motion"
        raise SyncError(take, f"no clap triplet in the {which} ({found.text})")

    matches = [
        _Match(i, j, float(np.mean(a_trip[i] - m_trip[j])))
        for i in range(len(a_trip)) for j in range(len(m_trip))
        if np.max(np.abs(np.diff(a_trip[i]) - np.diff(m_trip[j]))) <= shape_tolerance_s
    ]
    if not matches:
        raise SyncError(take, f"no audio triplet has the shape of a motion triplet ({found.text})")
    if len(matches) > _MAX_MATCHES:  # the pairing below is quadratic in them
        raise SyncError(take, f"{len(matches)} audio triplets have the shape of a motion "
                              f"triplet (more than {_MAX_MATCHES}): clap triplets are no protocol "
                              f"marks in this take ({len(a_trip)} in the audio, {len(m_trip)} in "
                              f"the motion)")

    max_drift = max_drift_ppm * 1e-6
    pairs = []
    for p in matches:
        for q in matches:
            if p.a < q.a and p.m < q.m:
                span = float(m_trip[q.m][0] - m_trip[p.m][0])
                if abs(q.offset - p.offset) <= max_drift * span + 2 * shape_tolerance_s:
                    pairs.append((span, p, q))
    if pairs:
        return _two_triplet_sync(found, pairs, tol=2 * shape_tolerance_s, max_drift_ppm=max_drift_ppm,
                                 good_residual_s=good_residual_s, fair_residual_s=fair_residual_s)
    return _one_triplet_sync(found, matches, tol=2 * shape_tolerance_s, fair_residual_s=fair_residual_s)


@dataclass(frozen=True)
class _Found:
    """The triplets of a sync (audio, motion: ``(T, 3)`` seconds), and what its errors say
    was found."""

    take: str | None
    a_trip: NDArray[np.float64]
    m_trip: NDArray[np.float64]
    text: str


def _checkable_triplets(
    a_trip: NDArray[np.float64], windows: list[tuple[float, float]] | None, isolation_s: float,
    duration_s: float,
) -> tuple[NDArray[np.float64], str]:
    """The audio triplets whose claps and the ``isolation_s`` on each side lie within one
    searched span (or reach the track's start or end), and a note on those left out."""
    if windows is None or not len(a_trip):
        return a_trip, ""
    lo = np.maximum(a_trip[:, 0] - isolation_s, 0.0)
    hi = np.minimum(a_trip[:, 2] + isolation_s, duration_s)
    inside = np.zeros(len(a_trip), dtype=bool)
    for w0, w1 in windows:
        inside |= (lo >= w0) & (hi <= w1)
    if inside.all():
        return a_trip, ""
    return a_trip[inside], (f", {int((~inside).sum())} audio triplets too near a window's inner "
                            f"edge to check their isolation not used")


def _verdict(worst: float, good_residual_s: float, fair_residual_s: float) -> Verdict:
    return "good" if worst <= good_residual_s else "fair" if worst <= fair_residual_s else "poor"


def _two_triplet_sync(
    found: _Found, pairs: list[tuple[float, _Match, _Match]], *, tol: float, max_drift_ppm: float,
    good_residual_s: float, fair_residual_s: float,
) -> SyncResult:
    """The least-squares fit over the 6 claps of the widest consistent pair of matches;
    raises when another pair gives a different offset or the drift is too large."""
    take, a_trip, m_trip = found.take, found.a_trip, found.m_trip
    max_drift = max_drift_ppm * 1e-6
    notes: list[str] = []
    pairs.sort(key=lambda x: -x[0])
    span, p, q = pairs[0]
    for _, p2, _q2 in pairs[1:]:
        if abs(p2.offset - p.offset) > tol + max_drift * span:
            raise SyncError(
                take, f"ambiguous: two triplet pairings give offsets {p.offset:.3f} s and "
                      f"{p2.offset:.3f} s ({found.text})")
    a_use = np.concatenate([a_trip[p.a], a_trip[q.a]])
    m_use = np.concatenate([m_trip[p.m], m_trip[q.m]])
    slope, intercept = _fit_line(m_use, a_use)
    drift = slope - 1.0
    if abs(drift) > max_drift:
        raise SyncError(take, f"fitted drift {drift * 1e6:.0f} ppm exceeds {max_drift_ppm:.0f} ppm ({found.text})")
    residuals = a_use - (intercept + slope * m_use)
    worst = float(np.max(np.abs(residuals)))
    verdict = _verdict(worst, good_residual_s, fair_residual_s)
    if verdict == "poor":
        notes.append(f"largest clap residual {worst * 1e3:.1f} ms exceeds {fair_residual_s * 1e3:.0f} ms")
    extra_a = len(a_trip) - 2
    extra_m = len(m_trip) - 2
    if extra_a > 0 or extra_m > 0:
        notes.append(f"unmatched triplets: {extra_a} in the audio, {extra_m} in the motion")
    return SyncResult(offset_s=float(intercept), drift=float(drift), audio_claps_s=a_use,
                      motion_claps_s=m_use, residuals_s=residuals, verdict=verdict,
                      notes=tuple(notes), take=take, triplets_audio=a_trip, triplets_motion=m_trip)


def _one_triplet_sync(found: _Found, matches: list[_Match], *, tol: float,
                      fair_residual_s: float) -> SyncResult:
    """One triplet only: the offset is measurable, the drift is not (``offset-only``); raises
    when single matches disagree on the offset."""
    a_trip, m_trip = found.a_trip, found.m_trip
    offsets = np.array([x.offset for x in matches])
    if np.ptp(offsets) > tol:
        raise SyncError(
            found.take, "ambiguous: single triplets match with different offsets "
                        f"{', '.join(f'{o:.3f}' for o in sorted(offsets))} s ({found.text})")
    best = min(matches, key=lambda x: float(np.max(np.abs(
        np.diff(a_trip[x.a]) - np.diff(m_trip[x.m])))))
    a_use, m_use = a_trip[best.a], m_trip[best.m]
    offset = float(np.mean(a_use - m_use))
    residuals = a_use - (offset + m_use)
    notes = [
        "offset only: one clap triplet matched (audio "
        f"{_fmt(a_use)}, motion {_fmt(m_use)}); drift not measured, assumed 0 ppm"]
    worst = float(np.max(np.abs(residuals)))
    if worst > fair_residual_s:
        notes.append(f"largest clap residual {worst * 1e3:.1f} ms exceeds {fair_residual_s * 1e3:.0f} ms")
    return SyncResult(offset_s=offset, drift=0.0, audio_claps_s=a_use, motion_claps_s=m_use,
                      residuals_s=residuals, verdict="offset-only", notes=tuple(notes),
                      take=found.take, triplets_audio=a_trip, triplets_motion=m_trip)


class _GMatch(NamedTuple):
    """A guided match: audio events ``idx`` (into the events) for the claps ``which`` (0-2)
    of motion triplet ``m``; ``offset`` is their mean audio - motion time."""

    m: int
    which: tuple[int, ...]
    idx: tuple[int, ...]
    offset: float


def _guided_matches(events: NDArray[np.float64], m_trip: NDArray[np.float64],
                    which: tuple[int, ...], tolerance_s: float) -> list[_GMatch] | None:
    """Every run of audio events (any events between them) whose gaps are those of the claps
    ``which`` of a motion triplet, each within ``tolerance_s``; ``None`` past the limit."""
    out: list[_GMatch] = []
    for mi, tri in enumerate(m_trip):
        gaps = np.diff(tri[list(which)])
        chains: list[tuple[int, ...]] = [(i,) for i in range(events.size)]
        for g in gaps:
            nxt: list[tuple[int, ...]] = []
            for c in chains:
                lo, hi = np.searchsorted(events, [events[c[-1]] + g - tolerance_s,
                                                  events[c[-1]] + g + tolerance_s])
                nxt.extend(c + (k,) for k in range(max(int(lo), c[-1] + 1), int(hi)))
            chains = nxt
            if len(chains) + len(out) > _MAX_GUIDED_MATCHES:  # a click track, not claps
                return None
        out.extend(_GMatch(mi, which, c, float(np.mean(events[list(c)] - tri[list(which)])))
                   for c in chains)
    return out


def _guided(
    audio_claps_s: ArrayLike,
    audio_candidates_s: ArrayLike,
    motion_claps_s: ArrayLike,
    *,
    take: str | None,
    tolerance_s: float,
    spacing_s: tuple[float, float],
    regularity: float,
    isolation_s: float,
    max_drift_ppm: float,
    good_residual_s: float,
    fair_residual_s: float,
) -> SyncResult | None:
    """The guided match (see :func:`synchronize`): a start and an end audio triplet with the
    gaps of two motion triplets, taken from the claps and the candidates, or failing that a
    whole triplet at one end and two of the three claps at the other; ``None`` when there is
    no consistent pair. Raises ``SyncError`` when consistent pairs disagree on the offset."""
    claps = np.sort(np.asarray(audio_claps_s, dtype=np.float64).ravel())
    cands = np.sort(np.asarray(audio_candidates_s, dtype=np.float64).ravel())
    m_t = np.sort(np.asarray(motion_claps_s, dtype=np.float64).ravel())
    if not (np.all(np.isfinite(cands)) and np.all(np.isfinite(claps)) and np.all(np.isfinite(m_t))):
        raise SyncError(take, "clap times hold NaN or infinity")
    events, from_cands = _guided_events(claps, cands)
    m_trip = m_t[find_triplets(m_t, spacing_s=spacing_s, regularity=regularity,
                               isolation_s=isolation_s)]
    if len(m_trip) < 2 or events.size < 5:
        return None
    full = _guided_matches(events, m_trip, (0, 1, 2), tolerance_s)
    if full is None:
        return None
    max_drift = max_drift_ppm * 1e-6
    pairs = _consistent(full, full, events, m_trip, max_drift, tolerance_s)
    partial = False
    if not pairs:  # a whole triplet at one end, two of the three claps at the other
        part: list[_GMatch] = []
        for which in ((0, 1), (1, 2), (0, 2)):
            got = _guided_matches(events, m_trip, which, tolerance_s)
            if got is None:
                return None
            part.extend(got)
        pairs = _consistent(full, part, events, m_trip, max_drift, tolerance_s)
        partial = True
    if not pairs:
        return None
    a, b, slope, intercept, idx, m_use = _best_pairing(pairs, events, m_trip)
    # every consistent pairing must lie on the chosen line (its matches' mean audio - motion
    # at their motion time), or which one is meant is unknowable
    for span, a2, b2 in pairs:
        for g in (a2, b2):
            expected = intercept + (slope - 1.0) * float(np.mean(m_trip[g.m][list(g.which)]))
            if abs(g.offset - expected) > 2 * tolerance_s + max_drift * span:
                raise SyncError(
                    take, f"ambiguous: guided matches of the clap candidates to the motion "
                          f"triplets give offsets {expected:.3f} s and {g.offset:.3f} s")
    drift = slope - 1.0
    if abs(drift) > max_drift:
        return None
    a_use = events[idx]
    residuals = a_use - (intercept + slope * m_use)
    worst = float(np.max(np.abs(residuals)))
    verdict = _verdict(worst, good_residual_s, fair_residual_s)
    used = from_cands[idx]
    notes = [f"guided: the audio triplets were matched to the motion triplets' gaps among the "
             f"claps and the clap candidates ({int(used.sum())} of the {idx.size} claps are "
             f"candidates; audio {_fmt(a_use)})"]
    if partial:
        short = b if len(b.idx) == 2 else a
        lost = [k for k in range(3) if k not in short.which][0]
        notes.append(f"5 claps: no audio clap for the motion clap at "
                     f"{m_trip[short.m][lost]:.3f} s")
    if verdict == "poor":
        notes.append(f"largest clap residual {worst * 1e3:.1f} ms exceeds {fair_residual_s * 1e3:.0f} ms")
    return SyncResult(offset_s=float(intercept), drift=float(drift), audio_claps_s=a_use,
                      motion_claps_s=m_use, residuals_s=residuals, verdict=verdict,
                      notes=tuple(notes), take=take,
                      triplets_audio=np.stack([events[list(g.idx)] for g in (a, b) if len(g.idx) == 3]),
                      triplets_motion=m_trip)


def _guided_events(claps: NDArray[np.float64], cands: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The claps and the candidates as one sorted list of events, one per clap (a candidate
    within 5 ms of a clap is that clap), and which events are candidates."""
    if claps.size and cands.size:
        near = np.abs(cands[:, None] - claps[None, :]).min(axis=1) <= _SAME_EVENT_S
        cands = cands[~near]
    events = np.concatenate([claps, cands])
    from_cands = np.concatenate([np.zeros(claps.size, bool), np.ones(cands.size, bool)])
    order = np.argsort(events, kind="stable")
    return events[order], from_cands[order]


def _consistent(ps: list[_GMatch], qs: list[_GMatch], events: NDArray[np.float64],
                m_trip: NDArray[np.float64], max_drift: float, tolerance_s: float,
                ) -> list[tuple[float, _GMatch, _GMatch]]:
    """The pairs of guided matches (one of ``ps``, one of ``qs``; earlier motion triplet
    first) of two motion triplets that keep the time order and whose offsets agree within
    the drift over their span; with the span."""
    out = []
    for a in ps:
        for b in qs:
            first, second = (a, b) if a.m < b.m else (b, a)
            if first.m == second.m or events[first.idx[-1]] >= events[second.idx[0]]:
                continue
            span = float(m_trip[second.m][0] - m_trip[first.m][0])
            if abs(second.offset - first.offset) <= max_drift * span + 2 * tolerance_s:
                out.append((span, first, second))
    return out


def _best_pairing(
    pairs: list[tuple[float, _GMatch, _GMatch]], events: NDArray[np.float64], m_trip: NDArray[np.float64],
) -> tuple[_GMatch, _GMatch, float, float, NDArray[np.intp], NDArray[np.float64]]:
    """Of the widest consistent pairs, the one whose line fits its claps best: its matches,
    ``slope``, ``intercept``, the audio events it uses and their motion claps."""
    widest = max(x[0] for x in pairs)
    best = None
    for span, a, b in pairs:
        if span < widest:
            continue
        idx = np.array(a.idx + b.idx)
        m_use = np.concatenate([m_trip[a.m][list(a.which)], m_trip[b.m][list(b.which)]])
        slope, intercept = _fit_line(m_use, events[idx])
        rms = float(np.sqrt(np.mean((events[idx] - (intercept + slope * m_use)) ** 2)))
        if best is None or rms < best[0]:
            best = (rms, a, b, slope, intercept, idx, m_use)
    assert best is not None
    return best[1:]


def _fit_line(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float]:
    """Least-squares ``y = intercept + slope * x``, centred for accuracy: ``(slope, intercept)``."""
    xm, ym = float(x.mean()), float(y.mean())
    dx = x - xm
    slope = float(np.dot(dx, y - ym) / np.dot(dx, dx))
    return slope, ym - slope * xm


def merge_clap_times(*times_s: Sequence[float] | NDArray[np.float64], tolerance_s: float = 0.06) -> NDArray[np.float64]:
    """Union of clap times from several sources (e.g. both actors), merging events closer than
    ``tolerance_s`` into their mean; ascending."""
    allt = np.sort(np.concatenate([np.asarray(t, dtype=np.float64).ravel() for t in times_s]))
    if allt.size == 0:
        return allt
    groups = np.concatenate([[0], np.cumsum(np.diff(allt) > tolerance_s)])
    return np.array([allt[groups == g].mean() for g in range(int(groups[-1]) + 1)])
