"""Audio files: the reader (WAV with scipy, other formats with the optional ``soundfile``).

``read_audio`` returns ``(samples, rate)``: ``(n, channels)`` floats in ``[-1, 1]`` and an
integer rate in Hz. WAV (PCM 8/16/24/32-bit, 32/64-bit float, any channel count and rate) is
read with ``scipy.io.wavfile``; other formats go through the optional ``soundfile`` package.
``read_audio_windows`` reads only some spans of a file (memory-mapped WAV: only those spans
are converted to floats), ``audio_info`` only the header. The clap detector that analyses
what these return is :mod:`hands_data.sync.audio_claps`. ``write_wav`` writes 16-bit PCM WAV
(atomically), which ``read_audio`` reads back.
"""

from __future__ import annotations

import os
import struct
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.io import wavfile

from hands_data.atomic import atomic_path
from hands_data.domain.intervals import merge_spans
from hands_data.errors import AudioError, MissingSourceError

__all__ = [
    "WAV_SUFFIXES",
    "read_audio",
    "AudioInfo",
    "audio_info",
    "AudioWindows",
    "read_audio_windows",
    "sample_spans",
    "mix_to_mono",
    "check_finite_samples",
    "write_wav",
]

#: Suffixes read with scipy (anything else needs ``soundfile``).
WAV_SUFFIXES = (".wav", ".wave")

# Largest accepted file: a 3HANDS take is minutes long; 4 GiB is WAV's own limit.
_MAX_BYTES = 4 << 30


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
def _to_float(data: NDArray, dtype: type[np.floating], path: Path) -> NDArray[np.floating]:
    """Integer PCM (left-justified by scipy) or float samples to floats in [-1, 1]."""
    kind = data.dtype.kind
    if kind == "f":
        with np.errstate(over="ignore"):  # float64 beyond float32: inf, which the caller names
            return data.astype(dtype, copy=False)
    if kind == "u":  # 8-bit WAV is unsigned with a 128 bias
        bits = data.dtype.itemsize * 8
        mid = float(1 << (bits - 1))
        return ((data.astype(dtype) - dtype(mid)) / dtype(mid)).astype(dtype, copy=False)
    if kind == "i":  # 16/24/32-bit; scipy returns 24-bit as left-justified int32
        scale = float(1 << (data.dtype.itemsize * 8 - 1))
        return (data.astype(dtype) * dtype(1.0 / scale)).astype(dtype, copy=False)
    raise AudioError(f"{path}: unsupported sample type {data.dtype}", path=path)


def _check_file(p: Path) -> None:
    if not p.is_file():
        raise MissingSourceError(f"{p}: no such audio file", path=p)
    size = p.stat().st_size
    if size == 0:
        raise AudioError(f"{p}: empty file (0 bytes)", path=p)
    if size > _MAX_BYTES:
        raise AudioError(f"{p}: larger than {_MAX_BYTES} bytes", path=p)


def _read_wav(p: Path, *, mmap: bool = False) -> tuple[int, NDArray]:
    """``(rate, data)`` as scipy gives them (integer or float, ``(n,)`` or ``(n, channels)``).

    With ``mmap`` the samples are a copy-on-write memory map of the file (nothing is read until
    used); formats scipy cannot map (24-bit) and files it refuses to map (a data chunk longer
    than the file) are read in full instead, so errors are those of a full read.
    """
    _check_wav_chunks(p)
    try:
        with warnings.catch_warnings():
            # unknown chunks (LIST, bext, ...) are skipped; not worth a warning per take
            warnings.simplefilter("ignore", wavfile.WavFileWarning)
            if mmap:
                try:
                    return wavfile.read(p, mmap=True)
                except (ValueError, OSError):  # cannot be mapped: read it (and fail like that)
                    pass
            return wavfile.read(p)
    # scipy's reader lets a zero channel count or block size, or a chunk it never reached,
    # surface as ZeroDivisionError / UnboundLocalError
    except (ValueError, EOFError, struct.error, OSError, TypeError, ZeroDivisionError,
            UnboundLocalError, OverflowError) as e:
        raise AudioError(f"{p}: not a readable WAV file ({type(e).__name__}: {e})", path=p) from None


# A streamed WAV may leave its data chunk's size at one of these (unknown length: to the end).
_UNKNOWN_SIZES = (0, 0xFFFFFFFF)


def _check_wav_chunks(p: Path) -> None:
    """Refuse a WAV whose ``data`` chunk declares more bytes than the file holds (a truncated
    file, which scipy reads short without a word). Walks the RIFF chunk headers only, at most
    one per 8 bytes of the file; anything else malformed is left to scipy's reader."""
    size = p.stat().st_size
    try:
        with open(p, "rb") as f:
            head = f.read(12)
            if len(head) < 12 or head[:4] != b"RIFF" or head[8:12] != b"WAVE":
                return
            pos = 12
            while pos + 8 <= size:
                f.seek(pos)
                cid, n = struct.unpack("<4sI", f.read(8))
                if cid == b"data":
                    held = size - pos - 8
                    if n not in _UNKNOWN_SIZES and n > held:
                        raise AudioError(
                            f"{p}: truncated: its data chunk (at byte {pos}) declares {n} bytes, "
                            f"the file holds {held} after it", path=p)
                    return
                pos += 8 + n + (n & 1)  # chunks are padded to an even size
    except OSError as e:
        raise AudioError(f"{p}: cannot be read ({e.strerror or e})", path=p) from None


def _check_shape(p: Path, rate: int, n: int, channels: int) -> None:
    if rate <= 0:
        raise AudioError(f"{p}: sample rate must be positive, header says {rate} Hz", path=p)
    if n == 0 or channels == 0:
        raise AudioError(f"{p}: no audio samples (shape {(n, channels)})", path=p)


def read_audio(
    path: str | os.PathLike[str], *, dtype: type[np.floating] = np.float32
) -> tuple[NDArray[np.floating], int]:
    """Read an audio file into ``(samples, rate)``.

    ``samples`` is ``(n, channels)`` of ``dtype`` (float32 or float64), full scale ``[-1, 1]``
    (integer PCM is divided by ``2**(bits-1)``; float files are kept as stored); ``rate`` is
    the sample rate in Hz (int). WAV is read with ``scipy.io.wavfile``; other suffixes need the
    optional ``soundfile`` package. The whole file is read; :func:`read_audio_windows` reads
    spans of it.

    Raises ``MissingSourceError`` for a missing file and ``AudioError`` (naming the file) for an
    unreadable or truncated file, an unknown format without ``soundfile``, a sample rate that
    is not positive, no samples, or non-finite samples (the first bad one is named).
    """
    p = Path(path)
    if np.dtype(dtype).kind != "f":
        raise ValueError(f"dtype must be a float type, got {dtype!r}")
    _check_file(p)
    if p.suffix.lower() in WAV_SUFFIXES:
        rate, data = _read_wav(p)
        samples = _to_float(np.asarray(data), dtype, p)
    else:
        rate, samples = _read_soundfile(p, dtype)
    if samples.ndim == 1:
        samples = samples[:, None]
    rate = int(rate)
    _check_shape(p, rate, samples.shape[0], samples.shape[1])
    check_finite_samples(samples, rate, p)
    return samples, rate


class AudioInfo(NamedTuple):
    """What an audio file's header says: rate (Hz), samples per channel, channels."""

    rate: int
    n_samples: int
    n_channels: int

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.rate


def audio_info(path: str | os.PathLike[str]) -> AudioInfo:
    """Rate, length and channel count of an audio file, without reading its samples (a WAV is
    memory-mapped; 24-bit WAV is read). Raises like :func:`read_audio`, except that samples
    are not checked for NaN or infinity."""
    p = Path(path)
    _check_file(p)
    if p.suffix.lower() in WAV_SUFFIXES:
        rate, data = _read_wav(p, mmap=True)
        n, ch = data.shape[0], (data.shape[1] if data.ndim == 2 else 1)
        del data  # closes the memory map
    else:
        with _open_soundfile(p) as f:
            rate, n, ch = f.samplerate, f.frames, f.channels
    info = AudioInfo(int(rate), int(n), int(ch))
    _check_shape(p, info.rate, info.n_samples, info.n_channels)
    return info


@dataclass(frozen=True)
class AudioWindows:
    """Spans of an audio track, as :func:`read_audio_windows` reads them.

    ``segments[k]`` holds the samples ``starts[k] : starts[k] + len(segments[k])`` of the
    track: ``(n_k, channels)`` floats in [-1, 1], or ``(n_k,)`` float32 channel means when
    read with ``mono=True``. Spans are ascending and do not overlap. ``n_samples`` and
    ``n_channels`` describe the whole track.
    """

    rate: int
    n_samples: int
    n_channels: int
    starts: tuple[int, ...]
    segments: tuple[NDArray[np.floating], ...]

    @property
    def duration_s(self) -> float:
        """Length of the whole track (s)."""
        return self.n_samples / self.rate

    @property
    def windows_s(self) -> tuple[tuple[float, float], ...]:
        """``(start_s, end_s)`` of each span, seconds from the track's first sample."""
        return tuple((a / self.rate, (a + s.shape[0]) / self.rate)
                     for a, s in zip(self.starts, self.segments, strict=True))

    @property
    def covers_track(self) -> bool:
        """Whether the spans are the whole track."""
        return (len(self.starts) == 1 and self.starts[0] == 0
                and self.segments[0].shape[0] == self.n_samples)


def sample_spans(
    windows_s: Iterable[tuple[float, float]] | None, rate: float, n_samples: int
) -> list[tuple[int, int]]:
    """Sample ranges ``[a, b)`` of the windows ``(start_s, end_s)`` (seconds of the track):
    widened to whole samples, clipped to the track, sorted, overlapping or touching ones
    merged, empty ones dropped. ``None`` is the whole track."""
    if windows_s is None:
        return [(0, n_samples)] if n_samples > 0 else []
    spans = []
    for w in windows_s:
        t0, t1 = (float(v) for v in w)
        if np.isnan(t0) or np.isnan(t1):
            raise ValueError(f"window {tuple(w)!r}: NaN in a window")
        a = 0 if t0 <= 0 else min(n_samples, int(np.floor(t0 * rate)))
        b = n_samples if t1 >= n_samples / rate else max(0, int(np.ceil(t1 * rate)))
        if b > a:
            spans.append((a, b))
    return merge_spans(spans)


def read_audio_windows(
    path: str | os.PathLike[str],
    windows_s: Sequence[tuple[float, float]] | None,
    *,
    dtype: type[np.floating] = np.float32,
    mono: bool = False,
) -> AudioWindows:
    """Read only the spans ``windows_s`` (``(start_s, end_s)`` pairs, seconds from the first
    sample; ``None`` = the whole track) of an audio file.

    A WAV is memory-mapped (``scipy.io.wavfile.read(mmap=True)``) and only the spans are
    converted to floats, as :func:`read_audio` converts them; with ``mono=True`` each span is
    mixed to the ``(n,)`` float32 mean of its channels (what the clap detector analyses). Other
    formats are read span by span with ``soundfile``. Windows are clipped to the track and
    merged where they overlap (:func:`sample_spans`); windows wholly outside it give no span.

    Raises like :func:`read_audio`; NaN or infinity is looked for only in the spans read.
    """
    p = Path(path)
    if np.dtype(dtype).kind != "f":
        raise ValueError(f"dtype must be a float type, got {dtype!r}")
    _check_file(p)
    segments: list[NDArray[np.floating]] = []
    if p.suffix.lower() in WAV_SUFFIXES:
        rate, data = _read_wav(p, mmap=True)
        rate = int(rate)
        if data.ndim == 1:
            data = data[:, None]
        _check_shape(p, rate, data.shape[0], data.shape[1])
        n, ch = data.shape
        spans = sample_spans(windows_s, rate, n)
        for a, b in spans:
            seg = _to_float(np.asarray(data[a:b]), dtype, p)
            if np.may_share_memory(seg, data):  # float samples kept as stored: own them, so
                seg = seg.copy()                # nothing refers to the file once we return
            check_finite_samples(seg, rate, p, offset=a)
            segments.append(mix_to_mono(seg) if mono else seg)
        del data  # closes the memory map
    else:
        with _open_soundfile(p) as f:
            rate, n, ch = int(f.samplerate), int(f.frames), int(f.channels)
            _check_shape(p, rate, n, ch)
            spans = sample_spans(windows_s, rate, n)
            for a, b in spans:
                try:
                    f.seek(a)
                    seg = np.asarray(f.read(b - a, dtype=np.dtype(dtype).name, always_2d=True),
                                     dtype=dtype)
                except Exception as e:  # libsndfile raises its own error types
                    raise AudioError(f"{p}: not a readable audio file ({e})", path=p) from None
                check_finite_samples(seg, rate, p, offset=a)
                segments.append(mix_to_mono(seg) if mono else seg)
    return AudioWindows(rate=rate, n_samples=n, n_channels=ch,
                        starts=tuple(a for a, _ in spans), segments=tuple(segments))


def _soundfile_module(p: Path):  # returns the optional module
    try:
        import soundfile
    except ImportError:
        raise AudioError(
            f"{p}: {p.suffix or 'this'} audio needs the optional 'soundfile' package "
            f"(pip install soundfile); WAV files are read without it",
            path=p,
        ) from None
    return soundfile


def _open_soundfile(p: Path):  # returns a soundfile.SoundFile
    soundfile = _soundfile_module(p)
    try:
        return soundfile.SoundFile(p)
    except Exception as e:  # libsndfile raises its own error types (RuntimeError subclasses)
        raise AudioError(f"{p}: not a readable audio file ({e})", path=p) from None


def _read_soundfile(p: Path, dtype: type[np.floating]) -> tuple[int, NDArray[np.floating]]:
    soundfile = _soundfile_module(p)
    try:
        data, rate = soundfile.read(p, dtype=np.dtype(dtype).name, always_2d=True)
    except Exception as e:  # libsndfile raises its own error types (RuntimeError subclasses)
        raise AudioError(f"{p}: not a readable audio file ({e})", path=p) from None
    return int(rate), np.asarray(data, dtype=dtype)


def check_finite_samples(
    samples: NDArray[np.floating], rate: int, path: Path | None, *, offset: int = 0
) -> None:
    """Raise naming the first non-finite sample (index ``offset`` + its row)."""
    if samples.dtype.kind != "f":
        return
    # one float32 sum finds any NaN or infinity cheaply (a sum that overflows is looked at too,
    # so the overflow is expected here and no warning of the caller's)
    with np.errstate(over="ignore", invalid="ignore"):
        total = np.add.reduce(samples.ravel(), dtype=np.float32)
    if np.isfinite(total):
        return
    bad = ~np.isfinite(samples)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        where = f"{path}: " if path is not None else ""
        k = int(i) + offset
        raise AudioError(
            f"{where}non-finite sample ({samples[i, c]}) at sample {k} "
            f"({k / rate:.6f} s), channel {c}; {int(bad.sum())} bad samples in all",
            path=path,
        )


def mix_to_mono(samples: ArrayLike) -> NDArray[np.float32]:
    """``(n,)`` or ``(n, channels)`` -> ``(n,)`` float32 mean of the channels."""
    x = np.asarray(samples)
    if x.ndim == 1:
        return x.astype(np.float32, copy=False)
    if x.ndim != 2:
        raise AudioError(f"samples must be (n,) or (n, channels), got shape {x.shape}")
    try:
        with np.errstate(over="raise"):  # costs nothing unless a sum overflows
            return _mix(x)
    except FloatingPointError:  # float samples near float32's limit: add them in float64
        return x.astype(np.float64).mean(axis=1).astype(np.float32)


def _mix(x: NDArray) -> NDArray[np.float32]:
    # a per-column sum is several times faster than x.mean(axis=1) on (n, 2) arrays
    if x.shape[1] > 1 and x.dtype == np.float32:
        out = np.add(x[:, 0], x[:, 1])  # saves the copy of the first column
        first = 2
    else:
        out = x[:, 0].astype(np.float32)
        first = 1
    for c in range(first, x.shape[1]):
        out += x[:, c]
    if x.shape[1] > 1:
        out *= np.float32(1.0 / x.shape[1])
    return out


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------
def write_wav(path: str | os.PathLike[str], samples: ArrayLike, rate: int) -> None:
    """Write 16-bit PCM samples to ``path`` as a WAV file (``scipy.io.wavfile``), atomically;
    an existing file is replaced.

    ``samples``: ``(n,)`` (mono) or ``(n, channels)`` int16; ``rate``: Hz. The file is the
    canonical 44-byte-header PCM WAV (``fmt`` and ``data`` chunks only). Raises ``ValueError``
    for samples that are not int16, of another shape or empty, or a rate that is not a positive
    integer below 2**32 (nothing is written); ``ExportError`` when the file cannot be written.
    """
    x = np.asarray(samples)
    if x.dtype.kind != "i" or x.dtype.itemsize != 2:
        raise ValueError(f"samples must be int16 PCM, got {x.dtype}")
    if x.ndim not in (1, 2) or x.shape[0] == 0 or (x.ndim == 2 and x.shape[1] == 0):
        raise ValueError(f"samples must be (n,) or (n, channels) with n, channels > 0, got shape {x.shape}")
    if isinstance(rate, bool) or not isinstance(rate, int | np.integer) or not 0 < int(rate) < 1 << 32:
        raise ValueError(f"rate must be a positive whole number of Hz below 2**32, got {rate!r}")
    with atomic_path(path) as tmp:
        wavfile.write(tmp, int(rate), x)
