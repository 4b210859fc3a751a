"""Audio reading and clap-onset detection (the audio side of clap synchronisation).

``read_audio`` returns ``(samples, rate)``: ``(n, channels)`` floats in ``[-1, 1]`` and an
integer rate in Hz. WAV (PCM 8/16/24/32-bit, 32/64-bit float, any channel count and rate) is
read with ``scipy.io.wavfile``; other formats go through the optional ``soundfile`` package.

``detect_audio_claps`` finds hand-clap onsets (seconds from the first sample, float64). The
method and its thresholds are described in ``docs/sync.md``. In short: a mono mix; a short-time
spectrum (Hann, 5 ms frames, 2.5 ms hops) summed into log-spaced bands from 300 Hz up (below
lie rumble and the speech fundamental); an onset strength that is the *median over bands* of
each band's rise above its own recent past, never measured from below the band's median over
the track (a clap is broadband and rises within a millisecond; a syllable rises in the low
bands over tens of milliseconds, a fricative only in the high ones; gain cancels out); peak
picking with a minimum gap; level checks against the track's floor and the neighbouring
candidates; and a refinement of every onset to the first sample where the high-passed envelope
crosses a fraction of the clap's local peak.
"""

from __future__ import annotations

import os
import struct
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import signal
from scipy.io import wavfile

from hands_data.errors import AudioError, MissingSourceError

__all__ = [
    "WAV_SUFFIXES",
    "read_audio",
    "detect_audio_claps",
    "onset_strength",
    "mix_to_mono",
]

#: Suffixes read with scipy (anything else needs ``soundfile``).
WAV_SUFFIXES = (".wav", ".wave")

# A clap's energy peaks within a few ms of its onset: levels are taken over this window.
_PEAK_WINDOW_S = 0.01
# Largest rise one band contributes to the onset strength.
_RISE_CAP_DB = 40.0
# A clap's energy has decayed by this window after the onset; speech is still going.
_TAIL_WINDOW_S = (0.03, 0.1)
# The refinement high-passes from this long before its window, so the filter has settled.
_SETTLE_S = 0.02

# Largest accepted file: a 3HANDS take is minutes long; 4 GiB is WAV's own limit.
_MAX_BYTES = 4 << 30


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
def _to_float(data: NDArray, dtype: type[np.floating], path: Path) -> NDArray[np.floating]:
    """Integer PCM (left-justified by scipy) or float samples to floats in [-1, 1]."""
    kind = data.dtype.kind
    if kind == "f":
        return data.astype(dtype, copy=False)
    if kind == "u":  # 8-bit WAV is unsigned with a 128 bias
        bits = data.dtype.itemsize * 8
        mid = float(1 << (bits - 1))
        return ((data.astype(dtype) - dtype(mid)) / dtype(mid)).astype(dtype, copy=False)
    if kind == "i":  # 16/24/32-bit; scipy returns 24-bit as left-justified int32
        scale = float(1 << (data.dtype.itemsize * 8 - 1))
        return (data.astype(dtype) * dtype(1.0 / scale)).astype(dtype, copy=False)
    raise AudioError(f"{path}: unsupported sample type {data.dtype}", path=path)


def read_audio(
    path: str | os.PathLike[str], *, dtype: type[np.floating] = np.float32
) -> tuple[NDArray[np.floating], int]:
    """Read an audio file into ``(samples, rate)``.

    ``samples`` is ``(n, channels)`` of ``dtype`` (float32 or float64), full scale ``[-1, 1]``
    (integer PCM is divided by ``2**(bits-1)``; float files are kept as stored); ``rate`` is
    the sample rate in Hz (int). WAV is read with ``scipy.io.wavfile``; other suffixes need the
    optional ``soundfile`` package.

    Raises ``MissingSourceError`` for a missing file and ``AudioError`` (naming the file) for an
    unreadable or truncated file, an unknown format without ``soundfile``, a sample rate that
    is not positive, no samples, or non-finite samples (the first bad one is named).
    """
    p = Path(path)
    if np.dtype(dtype).kind != "f":
        raise ValueError(f"dtype must be a float type, got {dtype!r}")
    if not p.is_file():
        raise MissingSourceError(f"{p}: no such audio file", path=p)
    size = p.stat().st_size
    if size == 0:
        raise AudioError(f"{p}: empty file (0 bytes)", path=p)
    if size > _MAX_BYTES:
        raise AudioError(f"{p}: larger than {_MAX_BYTES} bytes", path=p)
    if p.suffix.lower() in WAV_SUFFIXES:
        try:
            with warnings.catch_warnings():
                # unknown chunks (LIST, bext, ...) are skipped; not worth a warning per take
                warnings.simplefilter("ignore", wavfile.WavFileWarning)
                rate, data = wavfile.read(p)
        except (ValueError, EOFError, struct.error, OSError, TypeError) as e:
            raise AudioError(f"{p}: not a readable WAV file ({e})", path=p) from None
        samples = _to_float(np.asarray(data), dtype, p)
    else:
        rate, samples = _read_soundfile(p, dtype)
    if samples.ndim == 1:
        samples = samples[:, None]
    rate = int(rate)
    if rate <= 0:
        raise AudioError(f"{p}: sample rate must be positive, header says {rate} Hz", path=p)
    if samples.shape[0] == 0 or samples.shape[1] == 0:
        raise AudioError(f"{p}: no audio samples (shape {samples.shape})", path=p)
    _check_finite(samples, rate, p)
    return samples, rate


def _read_soundfile(p: Path, dtype: type[np.floating]) -> tuple[int, NDArray[np.floating]]:
    try:
        import soundfile  # type: ignore[import-not-found]
    except ImportError:
        raise AudioError(
            f"{p}: {p.suffix or 'this'} audio needs the optional 'soundfile' package "
            f"(pip install soundfile); WAV files are read without it",
            path=p,
        ) from None
    try:
        data, rate = soundfile.read(p, dtype=np.dtype(dtype).name, always_2d=True)
    except Exception as e:  # libsndfile raises its own error types (RuntimeError subclasses)
        raise AudioError(f"{p}: not a readable audio file ({e})", path=p) from None
    return int(rate), np.asarray(data, dtype=dtype)


def _check_finite(samples: NDArray[np.floating], rate: int, path: Path | None) -> None:
    bad = ~np.isfinite(samples)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        where = f"{path}: " if path is not None else ""
        raise AudioError(
            f"{where}non-finite sample ({samples[i, c]}) at sample {i} "
            f"({i / rate:.6f} s), channel {c}; {int(bad.sum())} bad samples in all",
            path=path,
        )


# ---------------------------------------------------------------------------------------------
# clap detection
# ---------------------------------------------------------------------------------------------
def mix_to_mono(samples: ArrayLike) -> NDArray[np.float32]:
    """``(n,)`` or ``(n, channels)`` -> ``(n,)`` float32 mean of the channels."""
    x = np.asarray(samples)
    if x.ndim == 1:
        return x.astype(np.float32, copy=False)
    if x.ndim != 2:
        raise AudioError(f"samples must be (n,) or (n, channels), got shape {x.shape}")
    # a per-column sum is several times faster than x.mean(axis=1) on (n, 2) arrays
    out = x[:, 0].astype(np.float32)
    for c in range(1, x.shape[1]):
        out += x[:, c]
    if x.shape[1] > 1:
        out *= np.float32(1.0 / x.shape[1])
    return out


def _validate(samples: ArrayLike, rate: float) -> tuple[NDArray[np.float32], float]:
    if not (np.isfinite(rate) and rate > 0):
        raise AudioError(f"sample rate must be positive, got {rate!r}")
    x = np.asarray(samples)
    if x.ndim not in (1, 2) or x.shape[0] == 0 or (x.ndim == 2 and x.shape[1] == 0):
        raise AudioError(f"samples must be a non-empty (n,) or (n, channels) array, got shape {x.shape}")
    if x.dtype.kind not in "fiu":
        raise AudioError(f"samples must be numeric, got {x.dtype}")
    if x.dtype.kind == "f":
        _check_finite(x if x.ndim == 2 else x[:, None], max(1, int(rate)), None)
    return mix_to_mono(x), float(rate)


def _band_matrix(
    rate: float, n_fft: int, low_hz: float, high_hz: float, n_bands: int
) -> NDArray[np.float32]:
    """``(n_fft//2 + 1, B)`` 0/1 matrix summing FFT bins into log-spaced bands (none empty)."""
    top = min(high_hz, 0.9 * 0.5 * rate)
    if not top > 2.0 * low_hz:
        raise AudioError(
            f"a {rate:g} Hz track has no band from {low_hz:g} Hz to {top:g} Hz to detect claps in; "
            f"lower low_hz"
        )
    freqs = np.arange(n_fft // 2 + 1) * (rate / n_fft)
    edges = np.geomspace(low_hz, top, n_bands + 1)
    band = np.searchsorted(edges, freqs, side="right") - 1
    inside = (band >= 0) & (band < n_bands)
    m = np.zeros((freqs.shape[0], n_bands), dtype=np.float32)
    m[np.flatnonzero(inside), band[inside]] = 1.0
    return m[:, m.sum(axis=0) > 0]


def _band_powers(
    mono: NDArray[np.float32], hop: int, bands: NDArray[np.float32], block: int = 8192
) -> NDArray[np.float32]:
    """``(F, B)`` Hann-windowed short-time power per band; frame ``k`` starts at ``k * hop``."""
    n_fft = 2 * hop
    if mono.shape[0] < n_fft:
        mono = np.concatenate([mono, np.zeros(n_fft - mono.shape[0], dtype=np.float32)])
    frames = np.lib.stride_tricks.sliding_window_view(mono, n_fft)[::hop]
    window = signal.windows.hann(n_fft, sym=False).astype(np.float32)
    out = np.empty((frames.shape[0], bands.shape[1]), dtype=np.float32)
    for s in range(0, frames.shape[0], block):  # blocks keep the temporaries in cache
        spec = sp_fft.rfft(frames[s : s + block] * window, axis=1)
        power = spec.real * spec.real + spec.imag * spec.imag
        out[s : s + block] = power @ bands
    return out


def _band_rises(powers: NDArray[np.float32], width: int, gap: int) -> NDArray[np.float64]:
    """``(F, B)`` dB rise of each band over the mean of its ``width`` frames ending ``gap`` before.

    The reference never drops below the band's median over the whole track, so a rise out of
    digital silence is a rise over the track's typical level, not over zero.
    """
    n = powers.shape[0]
    floor = np.median(powers, axis=0).astype(np.float64)
    tiny = max(float(powers.max()), 1e-30) * 1e-15
    floor = np.maximum(floor, tiny)
    cs = np.concatenate([np.zeros((1, powers.shape[1])), np.cumsum(powers, axis=0, dtype=np.float64)])
    k = np.arange(n)
    hi = np.clip(k - gap + 1, 0, n)  # exclusive end of the reference window
    lo = np.clip(hi - width, 0, n)
    count = np.maximum(hi - lo, 1)[:, None]
    ref = (cs[hi] - cs[lo]) / count
    ref = np.where((hi > lo)[:, None], ref, floor)
    ref = np.maximum(ref, floor)
    return 10.0 * np.log10(np.maximum(powers, tiny) / ref)


def _analyse(
    mono: NDArray[np.float32], rate: float, hop_s: float, background_s: float,
    low_hz: float, high_hz: float, n_bands: int,
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    hop = max(2, round(hop_s * rate))
    bands = _band_matrix(rate, 2 * hop, low_hz, high_hz, n_bands)
    powers = _band_powers(mono, hop, bands)
    rises = _band_rises(powers, max(1, round(background_s * rate / hop)), 2)
    # spectral flux on whitened bands: the mean of the half-wave-rectified rises, each capped
    # so that one band alone cannot make an onset
    strength = np.clip(rises, 0.0, _RISE_CAP_DB).mean(axis=1)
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
    """The detector's intermediate signals, for inspection and plots.

    Returns ``(t_s, level_db, strength_db)``, each ``(F,)`` for frames ``hop_s`` apart: frame
    start times; the frame's power in the analysed bands relative to the track's median frame
    (dB); and the onset strength, the median over bands of each band's rise (dB) above the mean
    of the ``background_s`` that end where the frame starts.
    """
    mono, rate = _validate(samples, rate)
    hop, level, strength = _analyse(mono, rate, hop_s, background_s, low_hz, high_hz, n_bands)
    return np.arange(level.shape[0]) * (hop / rate), level, strength


def detect_audio_claps(
    samples: ArrayLike,
    rate: float,
    *,
    hop_s: float = 0.0025,
    background_s: float = 0.03,
    low_hz: float = 300.0,
    high_hz: float = 16000.0,
    n_bands: int = 12,
    rise_db: float = 6.0,
    prominence_db: float = 10.0,
    prominence_s: float = 1.0,
    decay_db: float = 6.0,
    relative_db: float = 30.0,
    neighbour_db: float = 12.0,
    neighbour_s: float = 1.0,
    min_gap_s: float = 0.1,
    refine_highpass_hz: float = 1000.0,
    refine_fraction: float = 0.2,
    refine_window_s: float = 0.01,
) -> NDArray[np.float64]:
    """Onset times (seconds from the first sample, float64, ascending) of hand claps.

    ``samples`` is ``(n,)`` or ``(n, channels)`` (channels are averaged), any numeric dtype,
    ``rate`` in Hz. Frames are ``2 * hop_s`` long (Hann), ``hop_s`` apart; their spectrum is
    summed into ``n_bands`` log-spaced bands from ``low_hz`` to ``min(high_hz, 0.45 * rate)``.
    A frame is a clap candidate when:

    * its onset strength, the median over bands of the band's rise above the mean of the
      ``background_s`` before the frame (never below the band's median over the track), is at
      least ``rise_db`` and a peak (``find_peaks``; of peaks closer than ``min_gap_s`` only the
      strongest is kept);
    * its level (power in the bands, max over the 10 ms from the frame on) is at least
      ``min_level_db`` above the median frame of the track (claps fill a tiny part of a take);
    * that level is within ``relative_db`` of the loudest candidate of the track, and within
      ``neighbour_db`` of the loudest candidate less than ``neighbour_s`` away (a click or a
      plosive next to a clap is much quieter than the clap).

    Each candidate is refined on the signal high-passed at ``refine_highpass_hz`` (4th-order
    Butterworth, around the candidate only): its envelope (magnitude of the analytic signal) is
    searched backwards from its local peak for the last sample below
    ``max(refine_fraction * peak, 3 * median envelope before the candidate)``; the onset is the
    linearly interpolated crossing. The refinement looks ``refine_window_s`` around the frame.

    Raises ``AudioError`` for an empty array, a non-positive rate, non-finite samples or a
    rate too low for the bands.
    """
    mono, rate = _validate(samples, rate)
    if not 0.0 < refine_fraction < 1.0:
        raise ValueError(f"refine_fraction must be in (0, 1), got {refine_fraction}")
    hop, level, strength = _analyse(mono, rate, hop_s, background_s, low_hz, high_hz, n_bands)
    peaks = _candidates(
        level, strength, hop / rate, rise_db=rise_db, min_gap_s=min_gap_s,
        prominence_db=prominence_db, prominence_s=prominence_s, decay_db=decay_db,
        relative_db=relative_db, neighbour_db=neighbour_db, neighbour_s=neighbour_s,
    )
    if peaks.size == 0:
        return np.zeros(0)

    win = max(8, round(refine_window_s * rate))
    settle = max(16, round(_SETTLE_S * rate))
    sos = None
    if refine_highpass_hz > 0:
        if refine_highpass_hz >= 0.45 * rate:
            raise AudioError(f"refine_highpass_hz {refine_highpass_hz} Hz is above 0.45 x the rate {rate:g} Hz")
        sos = signal.butter(4, refine_highpass_hz, btype="highpass", fs=rate, output="sos")
    onsets = [
        _refine(mono, int(k) * hop, 2 * hop, win, settle, sos, refine_fraction) for k in peaks
    ]
    return np.sort(np.asarray(onsets, dtype=np.float64) / rate)


def _peak_features(
    level: NDArray[np.float64], strength: NDArray[np.float64], frame_s: float, *,
    rise_db: float, prominence_s: float,
) -> dict[str, NDArray]:
    """Every onset-strength peak above ``rise_db`` and the quantities the clap tests use."""
    n = level.shape[0]
    peaks, _ = signal.find_peaks(strength, height=rise_db)
    n_ahead = max(1, round(_PEAK_WINDOW_S / frame_s))
    peak_level = level[np.minimum(peaks[:, None] + np.arange(n_ahead), n - 1)].max(axis=1)
    # the median, not the mean: a clap's own echoes and flams are short, speech goes on
    t0, t1 = (max(1, round(t / frame_s)) for t in _TAIL_WINDOW_S)
    tail_idx = np.minimum(peaks[:, None] + np.arange(t0, max(t1, t0 + 1)), n - 1)
    tail = np.median(level[tail_idx], axis=1) if peaks.size else np.zeros(0)
    half = max(1, round(prominence_s / frame_s))
    if peaks.size:
        padded = np.pad(level, half, mode="edge")
        # every other frame is plenty for the median of a second or two
        windows = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)[peaks, ::2]
        local = np.median(windows, axis=1)
    else:
        local = np.zeros(0)
    return {"frame": peaks, "strength": strength[peaks], "level": peak_level,
            "decay": peak_level - tail, "prominence": peak_level - local}


def _candidates(
    level: NDArray[np.float64], strength: NDArray[np.float64], frame_s: float, *,
    rise_db: float, min_gap_s: float, prominence_db: float, prominence_s: float,
    decay_db: float, relative_db: float, neighbour_db: float, neighbour_s: float,
) -> NDArray[np.intp]:
    """Frames that pass every clap test, ascending (see ``detect_audio_claps``)."""
    f = _peak_features(level, strength, frame_s, rise_db=rise_db, prominence_s=prominence_s)
    keep = (f["decay"] >= decay_db) & (f["prominence"] >= prominence_db)
    peaks, peak_level = f["frame"][keep], f["level"][keep]
    if peaks.size == 0:
        return peaks
    keep = peak_level >= peak_level.max() - relative_db
    peaks, peak_level = peaks[keep], peak_level[keep]
    near = np.abs(peaks[:, None] - peaks[None, :]) * frame_s < neighbour_s
    local_max = np.where(near, peak_level[None, :], -np.inf).max(axis=1)
    keep = peak_level >= local_max - neighbour_db
    peaks, peak_level = peaks[keep], peak_level[keep]
    # one clap per min_gap_s: the loudest wins (a clap's own later frames, flams, echoes)
    gap = max(1, round(min_gap_s / frame_s))
    chosen: list[int] = []
    for i in np.argsort(-peak_level, kind="stable"):
        if all(abs(int(peaks[i]) - int(peaks[j])) >= gap for j in chosen):
            chosen.append(int(i))
    return np.sort(peaks[chosen])


def _refine(
    mono: NDArray[np.float32], start: int, length: int, win: int, settle: int,
    sos: NDArray[np.float64] | None, fraction: float,
) -> float:
    """Sub-sample onset index for the candidate frame ``[start, start + length)``."""
    lo = max(0, start - win)
    hi = min(mono.shape[0], start + length + win)
    pre = max(0, lo - settle)  # filter from a little earlier so the filter has settled
    seg = mono[pre:hi].astype(np.float64)
    if sos is not None:
        seg = signal.sosfilt(sos, seg)
    env = np.abs(signal.hilbert(seg))[lo - pre :]
    c = start - lo
    pk_hi = min(env.shape[0], c + length + win // 2)
    pk = c + int(np.argmax(env[c:pk_hi])) if pk_hi > c else int(np.argmax(env))
    before = env[: max(1, c - length // 2)]
    thr = max(fraction * env[pk], 3.0 * float(np.median(before)))
    below = np.flatnonzero(env[: pk + 1] < thr)
    if below.size == 0:
        return float(lo)
    i = int(below[-1])
    if i >= pk:
        return float(lo + pk)
    a, b = env[i], env[i + 1]
    frac = (thr - a) / (b - a) if b > a else 0.0
    return float(lo + i + frac)
