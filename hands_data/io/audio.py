"""Audio reading and clap-onset detection (the audio side of clap synchronisation).

``read_audio`` returns ``(samples, rate)``: ``(n, channels)`` floats in ``[-1, 1]`` and an
integer rate in Hz. WAV (PCM 8/16/24/32-bit, 32/64-bit float, any channel count and rate) is
read with ``scipy.io.wavfile``; other formats go through the optional ``soundfile`` package.

``detect_audio_claps`` finds hand-clap onsets (seconds from the first sample, float64). The
method and its thresholds are described in ``docs/sync.md``; in short: mono mix, Butterworth
high-pass (claps are broadband, speech energy is mostly below 1 kHz), log energy in 1 ms hops,
an onset strength that compares each hop with the *maximum* of the hops just before it (claps
rise within a millisecond, syllables over tens of milliseconds), adaptive level thresholds from
a robust noise floor (median / MAD of the log energy, so the result does not depend on gain),
peak picking with a minimum gap, and a per-clap refinement to the first sample where the
high-passed envelope crosses a fraction of the clap's local peak.
"""

from __future__ import annotations

import os
import struct
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal
from scipy.io import wavfile
from scipy.ndimage import maximum_filter1d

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


@@VALIDATE@@
def detect_audio_claps(
    samples: ArrayLike,
    rate: float,
    *,
    highpass_hz: float = 2000.0,
    highpass_order: int = 4,
    hop_s: float = 0.001,
    background_s: float = 0.03,
    rise_db: float = 15.0,
    min_level_db: float = 20.0,
    relative_db: float = 30.0,
    neighbour_db: float = 12.0,
    neighbour_s: float = 1.0,
    min_gap_s: float = 0.1,
    refine_fraction: float = 0.2,
    refine_window_s: float = 0.01,
) -> NDArray[np.float64]:
    """Onset times (seconds from the first sample, float64, ascending) of hand claps.

    ``samples`` is ``(n,)`` or ``(n, channels)`` (channels are averaged), any numeric dtype,
    ``rate`` in Hz. A hop ``k`` (``hop_s`` long) is a clap candidate when, all in dB of the
    high-passed (``highpass_hz``, Butterworth of ``highpass_order``) energy:

    * its onset strength (level minus the maximum over the ``background_s`` before it) is at
      least ``rise_db`` and a local maximum (``find_peaks`` with ``min_gap_s`` between peaks:
      within a gap only the strongest onset is kept);
    * its level (max over the 10 ms from the hop on) is at least ``min_level_db`` above the
      noise floor, the median hop level of the whole track (claps fill a tiny fraction of it);
    * its level is within ``relative_db`` of the loudest candidate of the track;
    * its full-band loudness (unfiltered energy, max over the same hops) is within
      ``neighbour_db`` of the loudest candidate less than ``neighbour_s`` away: a click or a
      plosive next to a real clap is much quieter than the clap.

    Each candidate is then refined on the high-passed signal: the envelope (magnitude of the
    analytic signal) is searched backwards from its local peak for the first sample below
    ``max(refine_fraction * peak, 3 * pre-onset median)``; the onset is the sample after it
    (linearly interpolated). The refinement looks at most ``refine_window_s`` before and after.

    Raises ``AudioError`` for an empty array, a non-positive rate or non-finite samples.
    """
    mono, rate = _validate(samples, rate)
    if not 0.0 < refine_fraction < 1.0:
        raise ValueError(f"refine_fraction must be in (0, 1), got {refine_fraction}")
    hp = _highpass(mono, rate, highpass_hz, highpass_order)
    hop = max(1, round(hop_s * rate))
    level = _hop_log_energy(hp, hop)
    strength = _strength(level, max(1, round(background_s * rate / hop)), 2)

    floor = float(np.median(level))
    distance = max(1, round(min_gap_s * rate / hop))
    peaks, _ = signal.find_peaks(strength, height=rise_db, distance=distance)
    if peaks.size == 0:
        return np.zeros(0)
    n_ahead = max(1, round(_PEAK_WINDOW_S * rate / hop))
    ahead = np.minimum(peaks[:, None] + np.arange(n_ahead)[None, :], level.shape[0] - 1)
    peak_level = level[ahead].max(axis=1)
    keep = peak_level >= floor + min_level_db
    peaks, ahead, peak_level = peaks[keep], ahead[keep], peak_level[keep]
    if peaks.size == 0:
        return np.zeros(0)
    keep = peak_level >= peak_level.max() - relative_db
    peaks, ahead = peaks[keep], ahead[keep]
    loud = _hop_log_energy(mono - np.float32(mono.mean()), hop)[ahead].max(axis=1)
    near = np.abs(peaks[:, None] - peaks[None, :]) * (hop / rate) < neighbour_s
    local_max = np.where(near, loud[None, :], -np.inf).max(axis=1)
    peaks = peaks[loud >= local_max - neighbour_db]

    win = max(4, round(refine_window_s * rate))
    onsets = np.array([_refine(hp, int(k) * hop, hop, win, refine_fraction) for k in peaks])
    return np.sort(onsets / rate)


def _refine(hp: NDArray[np.float32], start: int, hop: int, win: int, fraction: float) -> float:
    """Sub-sample onset index near ``start`` (first sample of the candidate hop)."""
    lo = max(0, start - win)
    hi = min(hp.shape[0], start + hop + win)
    seg = hp[lo:hi].astype(np.float64)
    env = np.abs(signal.hilbert(seg))
    c = start - lo  # candidate hop start inside the segment
    # the clap's first peak: within the candidate hop and the few milliseconds after it
    pk_hi = min(env.shape[0], c + hop + max(hop, win // 2))
    pk = c + int(np.argmax(env[c:pk_hi])) if pk_hi > c else int(np.argmax(env))
    pre = env[: max(1, c - hop)]
    thr = max(fraction * env[pk], 3.0 * float(np.median(pre)))
    below = np.flatnonzero(env[: pk + 1] < thr)
    if below.size == 0:
        return float(lo)
    i = int(below[-1])
    if i >= pk:
        return float(lo + pk)
    # linear interpolation of the crossing between samples i and i + 1
    a, b = env[i], env[i + 1]
    frac = (thr - a) / (b - a) if b > a else 0.0
    return float(lo + i + frac)
