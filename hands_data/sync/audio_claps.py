"""Clap-onset detection in audio (the audio side of clap synchronisation).

``detect_audio_claps`` finds hand-clap onsets (seconds from the first sample, float64).
``docs/sync.md`` describes the method and every threshold; in short:

1. mono mix; short-time spectrum (Hann, 5 ms frames, 2.5 ms hops) summed into 12 log-spaced
   bands from 300 Hz up (below lie rumble and the speech fundamental);
2. onset strength: the mean over bands of each band's rise (dB, half-wave rectified, capped)
   above its own past 30 ms, never measured from below the band's median over the track, so
   gain and the colour of the noise cancel out (claps are broadband and rise within a
   millisecond);
3. clap tests on every strength peak: a *bump* (the level stands above both the 60 ms before
   and the 30-100 ms after it: speech goes on after a syllable onset, a clap does not) and a
   *prominence* above the loud part of the surrounding seconds;
4. each survivor's onset is refined on the high-passed waveform to the crossing of a fraction
   of the clap's peak envelope; a quieter neighbour (a click, a plosive) and the clap's own
   echoes and flams are dropped.

``windows_s=`` (and ``detect_audio_claps_windows`` on what ``read_audio_windows`` read) limits
the search to spans of the track: the protocol puts the claps at its start and end
(``hands_data.sync.clap_windows`` chooses the spans).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import signal

from hands_data.errors import AudioError
from hands_data.io.audio import AudioWindows, check_finite_samples, mix_to_mono, sample_spans

__all__ = [
    "detect_audio_claps",
    "detect_audio_claps_windows",
    "find_claps",
    "ClapsAndCandidates",
    "ClapParams",
    "SENSITIVE_CLAP_PARAMS",
    "onset_strength",
]


# A clap's energy peaks within a few ms of its onset: levels are taken over this window.
_PEAK_WINDOW_S = 0.01
# Largest rise one band contributes to the onset strength.
_RISE_CAP_DB = 40.0
# A clap is compared with the 75th percentile of the level in these windows (seconds from
# its frame) before and after it: its own echoes and ringing lie between them.
_BEFORE_WINDOW_S = (-0.065, -0.005)
_AFTER_WINDOW_S = (0.03, 0.1)
_SIDE_PERCENTILE = 75.0
# ... and with this percentile of the level over +-prominence_s around it.
_PROMINENCE_PERCENTILE = 90.0
# The excess power of a candidate (for the neighbour test) is taken over this window,
_EVENT_S = 0.02
# ... on the waveform high-passed here (4th order): rumble (ventilation, traffic, a mic
# handled) has most of its power below it and would swamp the measure; claps have almost none.
_EVENT_HIGHPASS_HZ = 100.0
# The onset threshold is at least this many times the median envelope before the candidate.
_NOISE_FACTOR = 2.0
# Within a burst of onsets, the earliest one at most this much quieter than the loudest wins.
_BURST_DB = 6.0
# ... and at most this long before the loudest.
_FLAM_S = 0.08
# The envelope must stay below the onset threshold this long before the onset (shorter dips
# belong to the clap itself).
_QUIET_RUN_S = 0.0005
# The refinement smooths the envelope's power over this (centred) window.
_SMOOTH_S = 0.001
# The refinement high-passes from this long before its window, so the filter has settled.
_SETTLE_S = 0.02
# a track whose peak is outside [2**-60, 2**20] (float files may hold any value) is scaled by a
# power of two, exactly, to a peak in [0.5, 1): beyond these the float32 band powers overflow
# or underflow; inside them nothing is scaled, so that ordinary tracks give the same bits
_PEAK_LIMITS = (2.0**-60, 2.0**20)

def _check_array(samples: ArrayLike, rate: float) -> NDArray:
    if not (np.isfinite(rate) and rate > 0):
        raise AudioError(f"sample rate must be positive, got {rate!r}")
    x = np.asarray(samples)
    if x.ndim not in (1, 2) or x.shape[0] == 0 or (x.ndim == 2 and x.shape[1] == 0):
        raise AudioError(f"samples must be a non-empty (n,) or (n, channels) array, got shape {x.shape}")
    if x.dtype.kind not in "fiu":
        raise AudioError(f"samples must be numeric, got {x.dtype}")
    return x


def _validate(samples: ArrayLike, rate: float) -> tuple[NDArray[np.float32], float]:
    x = _check_array(samples, rate)
    if x.dtype.kind == "f":  # the first non-finite sample named; then into float32's range
        check_finite_samples(x if x.ndim == 2 else x[:, None], max(1, int(rate)), None)
        x = _in_range(x)
    return _in_range(mix_to_mono(x)), float(rate)


def _in_range(x: NDArray) -> NDArray:
    """``x`` scaled by a power of two to a peak in [0.5, 1) when its peak is outside
    ``_PEAK_LIMITS`` (the detector's tests are relative: only the float range changes; a
    float64 track beyond float32's range is brought into it before the mono mix)."""
    peak = max(float(x.max()), -float(x.min()))  # no |x| temporary
    if peak == 0.0 or _PEAK_LIMITS[0] <= peak <= _PEAK_LIMITS[1]:
        return x
    scaled = np.ldexp(x, -np.frexp(peak)[1])
    return scaled.astype(x.dtype, copy=False) if x.dtype.kind == "f" else scaled.astype(np.float32)


def _band_edges(rate: float, n_fft: int, low_hz: float, high_hz: float, n_bands: int) -> NDArray[np.intp]:
    """FFT-bin boundaries ``(B + 1,)`` of log-spaced bands; band ``b`` is ``edges[b]:edges[b+1]``.

    Bands are contiguous bin ranges from ``low_hz`` to ``min(high_hz, 0.45 * rate)``; bands
    that would hold no bin are merged into the next one.
    """
    top = min(high_hz, 0.9 * 0.5 * rate)
    if not top > 2.0 * low_hz:
        raise AudioError(
            f"a {rate:g} Hz track has no band from {low_hz:g} Hz to {top:g} Hz to detect claps in; "
            f"lower low_hz"
        )
    hz_per_bin = rate / n_fft
    edges = np.ceil(np.geomspace(low_hz, top, n_bands + 1) / hz_per_bin).astype(np.intp)
    edges = np.clip(edges, 1, n_fft // 2 + 1)
    return np.unique(edges)


def _band_powers(
    mono: NDArray[np.float32], hop: int, edges: NDArray[np.intp], block: int = 1024
) -> NDArray[np.float32]:
    """``(F, B)`` Hann-windowed short-time power per band; frame ``k`` starts at ``k * hop``.

    One real FFT per frame; each band's power is the sum of ``re^2 + im^2`` over its bins
    (``np.add.reduceat``: no BLAS call, whose worker threads cost more than the sums on a
    busy machine).
    """
    n_fft = 2 * hop
    if mono.shape[0] < n_fft:
        mono = np.concatenate([mono, np.zeros(n_fft - mono.shape[0], dtype=np.float32)])
    frames = np.lib.stride_tricks.sliding_window_view(mono, n_fft)[::hop]
    window = _hann(n_fft)
    n_bands = edges.shape[0] - 1
    first, last = int(edges[0]), int(edges[-1])
    starts = (edges[:-1] - first).astype(np.intp)
    out = np.empty((frames.shape[0], n_bands), dtype=np.float32)
    for s in range(0, frames.shape[0], block):  # blocks keep the temporaries in cache
        spec = sp_fft.rfft(frames[s : s + block] * window, axis=1)[:, first:last]
        pairs = spec.view(np.float32)  # (re, im) float pairs
        sq = pairs * pairs
        np.add.reduceat(sq[:, 0::2] + sq[:, 1::2], starts, axis=1, out=out[s : s + block])
    return out


@functools.lru_cache(maxsize=16)
def _hann(n: int) -> NDArray[np.float32]:
    w = signal.windows.hann(n, sym=False).astype(np.float32)
    w.setflags(write=False)
    return w


def _highpass(hz: float, rate: float) -> NDArray[np.float64]:
    """4th-order Butterworth high-pass as second-order sections (designed once per rate; a
    copy, as ``sosfilt`` wants a writable array)."""
    return _highpass_design(hz, rate).copy()


@functools.lru_cache(maxsize=64)
def _highpass_design(hz: float, rate: float) -> NDArray[np.float64]:
    sos = signal.butter(4, hz, btype="highpass", fs=rate, output="sos")
    sos.setflags(write=False)
    return sos


def _band_rises(powers: NDArray[np.float32], width: int, gap: int) -> NDArray[np.float32]:
    """``(F, B)`` dB rise of each band over the mean of its ``width`` frames ending ``gap`` before.

    The reference never drops below the band's median over the whole track, so a rise out of
    digital silence is a rise over the track's typical level, not over zero.
    """
    n = powers.shape[0]
    # the median along contiguous rows is faster than along the (F, B) array's columns
    floor = np.median(np.ascontiguousarray(powers.T), axis=1).astype(np.float64)
    tiny = max(float(powers.max()), 1e-30) * 1e-15
    floor = np.maximum(floor, tiny)
    cs = np.empty((n + 1, powers.shape[1]))
    cs[0] = 0.0
    np.cumsum(powers, axis=0, dtype=np.float64, out=cs[1:])
    k = np.arange(n)
    hi = np.clip(k - gap + 1, 0, n)  # exclusive end of the reference window
    lo = np.clip(hi - width, 0, n)
    count = np.maximum(hi - lo, 1)[:, None]
    ref = (cs[hi] - cs[lo]) / count
    ref = np.where((hi > lo)[:, None], ref, floor)
    ref = np.maximum(ref, floor).astype(np.float32)
    # float32 is plenty for dB (1e-6 dB steps)
    return 10.0 * np.log10(np.maximum(powers, np.float32(tiny)) / ref)


def _analyse(
    mono: NDArray[np.float32], rate: float, hop_s: float, background_s: float,
    low_hz: float, high_hz: float, n_bands: int,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    hop = max(2, round(hop_s * rate))
    powers = _band_powers(mono, hop, _band_edges(rate, 2 * hop, low_hz, high_hz, n_bands))
    rises = _band_rises(powers, max(1, round(background_s * rate / hop)), 2)
    # spectral flux on whitened bands: the mean of the half-wave-rectified rises, each capped
    # so that one band alone cannot make a strong onset
    strength = np.clip(rises, 0.0, _RISE_CAP_DB).mean(axis=1, dtype=np.float64)
    total = powers.sum(axis=1, dtype=np.float64)
    floor = max(float(np.median(total)), max(float(total.max()), 1e-30) * 1e-15)
    level = 10.0 * np.log10(np.maximum(total, floor * 1e-15) / floor)
    return hop, level, strength


def onset_strength(
    samples: ArrayLike,
    rate: float,
    *,
    hop_s: float = 0.0025,
    background_s: float = 0.03,
    low_hz: float = 300.0,
    high_hz: float = 16000.0,
    n_bands: int = 12,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The detector's frame signals, for inspection and plots (see ``detect_audio_claps``).

    Returns ``(t_s, level_db, strength_db)``, each ``(F,)`` float64 for frames ``hop_s`` apart:
    frame start times (s), the frame's level (dB over the track's median frame) and its onset
    strength (dB).
    """
    mono, rate = _validate(samples, rate)
    hop, level, strength = _analyse(mono, rate, hop_s, background_s, low_hz, high_hz, n_bands)
    return np.arange(level.shape[0], dtype=np.float64) * (hop / rate), level, strength


@dataclass(frozen=True)
class ClapParams:
    """Thresholds of :func:`detect_audio_claps` (documented there), with their defaults."""

    hop_s: float = 0.0025
    background_s: float = 0.03
    low_hz: float = 300.0
    high_hz: float = 16000.0
    n_bands: int = 12
    rise_db: float = 3.0
    bump_db: float = 6.5
    prominence_db: float = 3.0
    prominence_s: float = 1.0
    relative_db: float = 20.0
    neighbour_db: float = 12.0
    neighbour_s: float = 1.0
    min_gap_s: float = 0.15
    refine_highpass_hz: float = 300.0
    refine_fraction: float = 0.3
    refine_window_s: float = 0.01

    def __post_init__(self) -> None:
        if not 0.0 < self.refine_fraction < 1.0:
            raise ValueError(f"refine_fraction must be in (0, 1), got {self.refine_fraction}")


#: Thresholds for clap *candidates* (``synchronize(audio_candidates_s=...)``): a weaker bump
#: and prominence find more of the claps in loud noise (at 6 dB of speech-like noise 98.6 %
#: against 92.4 %) and many more false ones, so they are only trusted where they have the gaps
#: of the motion's clap triplets.
SENSITIVE_CLAP_PARAMS = ClapParams(bump_db=4.0, prominence_db=1.0)


def detect_audio_claps(
    samples: ArrayLike,
    rate: float,
    *,
    windows_s: Sequence[tuple[float, float]] | None = None,
    params: ClapParams | None = None,
) -> NDArray[np.float64]:
    """Onset times (seconds from the first sample, float64, ascending) of hand claps.

    ``samples``: ``(n,)`` or ``(n, channels)`` (channels are averaged), any numeric dtype, any
    scale (the tests are relative, a quiet track works as a loud one); ``rate`` in Hz.

    ``params``: the thresholds below (:class:`ClapParams`; its defaults when ``None``).

    ``windows_s``: ``(start_s, end_s)`` spans of the track to search (clipped, merged where
    they overlap; see :func:`sample_spans`); ``None`` searches the whole track. Each span is
    analysed on its own, as if it were a track (its start moved to the next frame of the
    whole track's grid, at most ``hop_s`` later, so that the frames are those of the whole
    track): a clap found in a span is found at the same time as in the whole track, as long
    as the span holds the second or so of sound around it.

    Analysis: frames of ``2 * hop_s`` (Hann) every ``hop_s``, summed into ``n_bands``
    log-spaced bands from ``low_hz`` to ``min(high_hz, 0.45 * rate)``. A frame's *level* is
    its power in the bands in dB over the track's median frame; its *onset strength* is the
    mean over bands of the band's rise (dB, clipped to 0..40) above the mean of the
    ``background_s`` ending where the frame starts (never below the band's median).

    A peak of the onset strength is a clap candidate when

    * the strength is at least ``rise_db``;
    * its *bump*, the level (max over the 10 ms from the frame) minus the larger of the 75th
      percentiles of the level 5-65 ms before and 30-100 ms after it, is at least ``bump_db``;
    * its *prominence*, the level minus the 90th percentile of the level within
      ``prominence_s`` either side, is at least ``prominence_db``;
    * its level is within ``relative_db`` of the loudest candidate of the track.

    Each candidate's onset is refined on the waveform high-passed at ``refine_highpass_hz``
    (4th-order Butterworth, only around the candidate): in the envelope (magnitude of the
    analytic signal, its power smoothed over a centred 1 ms), from ``refine_window_s`` before
    the frame to ``refine_window_s`` after its end, the threshold is
    ``max(refine_fraction * peak, 2 * median envelope before the frame)``; the onset is the
    end of the last 0.5 ms run below it before the clap's first strong rise (the first sample
    at half the peak), interpolated linearly.

    Then an onset is dropped when its excess power (the power of the 20 ms from it minus that
    of the 60 ms before it, on the waveform high-passed at 100 Hz) is more than
    ``neighbour_db`` below that of an onset
    less than ``neighbour_s`` away, and onsets closer than
    ``min_gap_s`` are one clap: the earliest onset at most 80 ms before the loudest of them and
    within 6 dB of it (echoes and flams follow a clap and may be as loud).

    Raises ``AudioError`` for an empty array, a non-positive rate, non-finite samples (in the
    spans searched), or a rate too low for the bands; ``ValueError`` for a ``refine_fraction``
    outside (0, 1).
    """
    kw = params or ClapParams()
    if windows_s is None:
        return _clap_onsets(samples, rate, (kw,))[0] / float(rate)
    x = _check_array(samples, rate)
    spans = sample_spans(windows_s, rate, x.shape[0])
    return _claps_in_spans([(a, x[a:b]) for a, b in spans], rate, (kw,))[0]


def detect_audio_claps_windows(
    audio: AudioWindows, params: ClapParams | None = None
) -> NDArray[np.float64]:
    """:func:`detect_audio_claps` on the spans :func:`read_audio_windows` read: onset times in
    seconds from the track's first sample. ``params``: the detector's thresholds."""
    return _claps_in_spans(list(zip(audio.starts, audio.segments, strict=True)), audio.rate,
                           (params or ClapParams(),))[0]


class ClapsAndCandidates(NamedTuple):
    """Clap onsets and weaker clap candidates (seconds, float64, ascending), see
    :func:`find_claps`."""

    claps: NDArray[np.float64]
    candidates: NDArray[np.float64]


def find_claps(
    audio: AudioWindows | tuple[ArrayLike, float],
    *,
    windows_s: Sequence[tuple[float, float]] | None = None,
    params: ClapParams | None = None,
    candidate_params: ClapParams = SENSITIVE_CLAP_PARAMS,
) -> ClapsAndCandidates:
    """Claps (:func:`detect_audio_claps` with ``params``) and clap candidates (the same with
    ``candidate_params``, :data:`SENSITIVE_CLAP_PARAMS` by default) in one analysis: what
    ``synchronize(audio_claps_s=..., audio_candidates_s=...)`` takes.

    ``audio``: what :func:`read_audio_windows` read, or ``(samples, rate)`` searched in
    ``windows_s`` (``None``: the whole track). Both threshold sets must share the analysis
    fields (``hop_s``, ``background_s``, ``low_hz``, ``high_hz``, ``n_bands``); ``ValueError``
    otherwise.
    """
    kw = params or ClapParams()
    shared = ("hop_s", "background_s", "low_hz", "high_hz", "n_bands")
    if any(getattr(kw, f) != getattr(candidate_params, f) for f in shared):
        raise ValueError(f"params and candidate_params must share {', '.join(shared)}")
    if isinstance(audio, AudioWindows):
        if windows_s is not None:
            raise ValueError("windows_s is for (samples, rate); AudioWindows holds its spans")
        spans = list(zip(audio.starts, audio.segments, strict=True))
        rate: float = audio.rate
    else:
        samples, rate = audio
        x = _check_array(samples, rate)
        spans = [(a, x[a:b]) for a, b in sample_spans(windows_s, rate, x.shape[0])]
    claps, cands = _claps_in_spans(spans, rate, (kw, candidate_params))
    return ClapsAndCandidates(claps, cands)


def _claps_in_spans(
    spans: Sequence[tuple[int, NDArray]], rate: float, kws: Sequence[ClapParams]
) -> list[NDArray[np.float64]]:
    """Claps of each ``(first sample, samples)`` span, in seconds of the track, ascending, for
    each threshold set of ``kws`` (which share the analysis).

    A span's analysis starts at the next multiple of the hop, so its frames are the whole
    track's frames and a clap is refined from the same frame as in the whole track."""
    if not (np.isfinite(rate) and rate > 0):
        raise AudioError(f"sample rate must be positive, got {rate!r}")
    hop = max(2, round(kws[0].hop_s * rate))
    found: list[list[NDArray[np.float64]]] = [[] for _ in kws]
    for start, seg in spans:
        skip = (-int(start)) % hop
        if seg.shape[0] <= skip:
            continue
        for acc, onsets in zip(found, _clap_onsets(seg[skip:], rate, kws), strict=True):
            acc.append(onsets + float(start + skip))
    return [np.sort(np.concatenate(f)) / float(rate) if f else np.zeros(0) for f in found]


def _clap_onsets(
    samples: ArrayLike, rate: float, kws: Sequence[ClapParams]
) -> list[NDArray[np.float64]]:
    """The detector on one track, once per threshold set (one analysis for all; they share
    its fields): onsets as sample indices (float64, ascending)."""
    mono, rate = _validate(samples, rate)
    p0 = kws[0]
    hop, level, strength = _analyse(mono, rate, p0.hop_s, p0.background_s, p0.low_hz, p0.high_hz,
                                    p0.n_bands)
    out = []
    refined: dict[tuple, float] = {}  # (refinement, frame) -> onset, shared by the sets
    features: dict[tuple[float, float], dict[str, NDArray]] = {}  # shared by the sets too
    ev_sos = _highpass(_EVENT_HIGHPASS_HZ, rate)
    for p in kws:
        fk = (p.rise_db, p.prominence_s)
        if fk not in features:
            features[fk] = _peak_features(level, strength, hop / rate, rise_db=p.rise_db,
                                          prominence_s=p.prominence_s)
        peaks = _candidates(features[fk], bump_db=p.bump_db, prominence_db=p.prominence_db,
                            relative_db=p.relative_db)
        if peaks.size == 0:
            out.append(np.zeros(0))
            continue
        win = max(8, round(p.refine_window_s * rate))
        settle = max(16, round(_SETTLE_S * rate))
        quiet = max(1, round(_QUIET_RUN_S * rate))
        smooth = max(1, round(_SMOOTH_S * rate))
        sos = None
        if p.refine_highpass_hz > 0:
            if p.refine_highpass_hz >= 0.45 * rate:
                raise AudioError(
                    f"refine_highpass_hz {p.refine_highpass_hz} Hz is above 0.45 x the rate {rate:g} Hz"
                )
            sos = _highpass(p.refine_highpass_hz, rate)
        key = (p.refine_highpass_hz, p.refine_fraction, p.refine_window_s)
        onsets = []
        for k in peaks:
            ck = (key, int(k))
            if ck not in refined:
                refined[ck] = _refine(mono, int(k) * hop, 2 * hop, win, settle, sos,
                                      p.refine_fraction, quiet, smooth)
            onsets.append(refined[ck])
        onsets_a = np.array(onsets)
        power = np.array([_event_power_db(mono, o, rate, ev_sos, settle) for o in onsets_a])
        chosen = _select(onsets_a, power, rate, neighbour_db=p.neighbour_db,
                         neighbour_s=p.neighbour_s, min_gap_s=p.min_gap_s, burst_db=_BURST_DB)
        out.append(np.sort(np.asarray(chosen, dtype=np.float64)))
    return out


def _peak_features(
    level: NDArray[np.float64], strength: NDArray[np.float64], frame_s: float, *,
    rise_db: float, prominence_s: float,
) -> dict[str, NDArray]:
    """Every onset-strength peak above ``rise_db`` and the quantities the clap tests use."""
    n = level.shape[0]
    peaks, _ = signal.find_peaks(strength, height=rise_db)
    if peaks.size == 0:
        z = np.zeros(0)
        return {"frame": peaks, "strength": z, "level": z, "bump": z, "prominence": z}
    n_ahead = max(1, round(_PEAK_WINDOW_S / frame_s))
    peak_level = level[np.minimum(peaks[:, None] + np.arange(n_ahead), n - 1)].max(axis=1)

    def side(t0: float, t1: float) -> NDArray[np.float64]:
        lo, hi = round(t0 / frame_s), max(round(t1 / frame_s), round(t0 / frame_s) + 1)
        idx = np.clip(peaks[:, None] + np.arange(lo, hi), 0, n - 1)
        return np.percentile(level[idx], _SIDE_PERCENTILE, axis=1)

    # a clap stands above what comes before it *and* what follows it (speech goes on)
    bump = peak_level - np.maximum(side(*_BEFORE_WINDOW_S), side(*_AFTER_WINDOW_S))
    half = max(1, round(prominence_s / frame_s))
    padded = np.pad(level, half, mode="edge")
    # every other frame is plenty for a percentile over a second or two
    windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)[peaks, ::2]
    local = np.percentile(windows, _PROMINENCE_PERCENTILE, axis=1)
    return {"frame": peaks, "strength": strength[peaks], "level": peak_level,
            "bump": bump, "prominence": peak_level - local}


def _candidates(
    f: dict[str, NDArray], *, bump_db: float, prominence_db: float, relative_db: float,
) -> NDArray[np.intp]:
    """Frames that pass the spectral clap tests, ascending (see ``detect_audio_claps``), from
    the peaks' features (:func:`_peak_features`)."""
    keep = (f["bump"] >= bump_db) & (f["prominence"] >= prominence_db)
    peaks, peak_level = f["frame"][keep], f["level"][keep]
    if peaks.size == 0:
        return peaks
    return peaks[peak_level >= peak_level.max() - relative_db]


def _event_power_db(mono: NDArray[np.float32], onset: float, rate: float,
                    sos: NDArray[np.float64] | None = None, settle: int = 0) -> float:
    """Power (dB) a sound adds to its background: the mean power of the ``_EVENT_S`` from
    ``onset`` (sample index) minus the median power of 2.5 ms blocks in the 60 ms before it,
    on the waveform high-passed by ``sos`` (filtered from ``settle`` samples earlier; rumble
    would otherwise swamp both)."""
    if sos is None:
        return _excess_power_db(mono, onset, rate)
    a = max(0, int(onset) - round(0.06 * rate) - settle)
    b = min(mono.shape[0], int(onset) + round(_EVENT_S * rate) + 1)
    return _excess_power_db(signal.sosfilt(sos, mono[a:b].astype(np.float64)), onset - a, rate)


def _excess_power_db(mono: NDArray[np.floating], onset: float, rate: float) -> float:
    """:func:`_event_power_db` on samples as they are."""
    o = int(onset)
    n_ev, n_bg, blk = round(_EVENT_S * rate), round(0.06 * rate), max(1, round(0.0025 * rate))
    i = max(0, o - round(0.002 * rate))
    ev = mono[i : i + n_ev].astype(np.float64)
    bg = mono[max(0, o - n_bg) : max(0, o - round(0.005 * rate))].astype(np.float64)
    mean = float(ev.mean()) if ev.size else 0.0
    p_ev = float(np.mean((ev - mean) ** 2)) if ev.size else 0.0
    p_bg = 0.0
    if bg.size >= blk:
        blocks = (bg[: bg.size // blk * blk] - mean).reshape(-1, blk)
        p_bg = float(np.median(np.mean(blocks * blocks, axis=1)))
    return 10.0 * np.log10(max(p_ev - p_bg, p_ev * 1e-6, 1e-30))


def _select(
    onsets: NDArray[np.float64], power_db: NDArray[np.float64], rate: float, *,
    neighbour_db: float, neighbour_s: float, min_gap_s: float, burst_db: float,
) -> NDArray[np.float64]:
    """Neighbour test, then one clap per burst of onsets closer than ``min_gap_s``; sorted.

    The loudest unclaimed onset defines a burst (everything within ``min_gap_s`` of it); its
    clap is the earliest onset at most ``_FLAM_S`` before the loudest and within ``burst_db``
    of it (a clap's own echoes and flams follow it closely and can be as loud; a quieter sound
    further before it is not the clap).
    """
    near = np.abs(onsets[:, None] - onsets[None, :]) < neighbour_s * rate
    local_max = np.where(near, power_db[None, :], -np.inf).max(axis=1)
    keep = power_db >= local_max - neighbour_db
    onsets, power_db = onsets[keep], power_db[keep]
    free = np.ones(onsets.shape[0], dtype=bool)
    chosen: list[float] = []
    for i in np.argsort(-power_db, kind="stable"):
        if not free[i]:
            continue
        burst = free & (np.abs(onsets - onsets[i]) < min_gap_s * rate)
        lead = (onsets <= onsets[i]) & (onsets >= onsets[i] - _FLAM_S * rate)
        loud = burst & lead & (power_db >= power_db[i] - burst_db)
        chosen.append(float(onsets[loud].min()))
        free &= ~burst
    return np.sort(np.asarray(chosen, dtype=np.float64))


def _refine(
    mono: NDArray[np.float32], start: int, length: int, win: int, settle: int,
    sos: NDArray[np.float64] | None, fraction: float, quiet_run: int, smooth: int,
) -> float:
    """Sub-sample onset index for the candidate frame ``[start, start + length)``."""
    lo = max(0, start - win)
    hi = min(mono.shape[0], start + length + win)
    pre = max(0, lo - settle)  # filter from a little earlier so the filter has settled
    seg = mono[pre:hi].astype(np.float64)
    if sos is not None:
        seg = signal.sosfilt(sos, seg)
    env2 = np.abs(signal.hilbert(seg)) ** 2
    if smooth > 1:  # centred moving power: the noisy carrier of a clap has sub-ms dips
        env2 = np.convolve(env2, np.full(smooth, 1.0 / smooth), mode="same")
    env = np.sqrt(env2)[lo - pre :]
    c = start - lo
    # the clap's peak: from the frame to the end of the window, so that the candidate frames
    # of one clap (and a faint sound just before it) all find the same peak
    top = c + int(np.argmax(env[c:])) if env.shape[0] > c else int(np.argmax(env))
    before = env[: max(1, c - length // 2)]
    thr = max(fraction * env[top], _NOISE_FACTOR * float(np.median(before)))
    # search back from the clap's first strong rise, not from a later, louder ringing
    strong = np.flatnonzero(env[c : top + 1] >= max(0.5 * env[top], thr))
    pk = c + int(strong[0]) if strong.size else top
    # the last run of at least ``run`` samples below the threshold before the peak ends just
    # before the onset
    below = (env[: pk + 1] < thr).astype(np.int32)
    run = max(1, min(quiet_run, pk))
    csum = np.concatenate([[0], np.cumsum(below)])
    full = np.flatnonzero(csum[run:] - csum[:-run] == run)  # windows [j, j + run) all below
    if full.size:
        i = int(full[-1]) + run - 1
    else:  # noisy: no quiet run at all, take the last sample below
        single = np.flatnonzero(below)
        if single.size == 0:
            return float(lo)
        i = int(single[-1])
    if i >= pk:
        return float(lo + pk)
    a, b = env[i], env[i + 1]
    frac = (thr - a) / (b - a) if b > a else 0.0
    return float(lo + i + frac)
