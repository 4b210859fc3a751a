"""Audio reading and clap detection.

Reading: every WAV sample format scipy writes (and 24-bit, written by hand), channel counts and
rates, and each kind of bad file. Detection: our own noise-burst claps at known times, then the
real recorded claps of ``../shared/corpus/audio`` placed at known times in 24 s tracks with
white, room (pink and brown) and speech-like noise, gain changes, 16-bit quantisation and
clipping.

SNR, as used here: the mean power of each clap over the 20 ms after its onset (a hand clap's
direct sound) over the mean power of the noise track. Every real clap is scaled to the same
20 ms power first, so the SNR holds for each clap. The speech-like noise is ICRA-style:
speech-shaped Gaussian noise (flat to 700 Hz, -6 dB/octave above, nothing below 100 Hz) gated
by syllables (120-300 ms, 15-40 ms attacks) grouped into words with pauses, with plosive
bursts (-15 dB, 1 ms attack) and sibilants (-10 dB, above 2.5 kHz) and a room floor at -45 dB.
"""

from __future__ import annotations

import struct
import warnings
from functools import lru_cache
from math import gcd
from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from scipy.io import wavfile

from hands_data.errors import AudioError, HandsDataError, MissingSourceError
from hands_data.io.audio import (
    AudioWindows,
    audio_info,
    mix_to_mono,
    read_audio,
    read_audio_windows,
    sample_spans,
)
from hands_data.sync import (
    SENSITIVE_CLAP_PARAMS,
    ClapParams,
    detect_audio_claps,
    detect_audio_claps_windows,
    find_claps,
    onset_strength,
)
from tests.conftest import require_corpus

RATE = 48000

# the corpus clips and the onsets PROVENANCE.md gives for them (seconds, ~5 ms resolution)
CORPUS_ONSETS = {
    "bertvanlange_clap.wav": [0.55],
    "enesozi_clap.wav": [0.685],
    "dnoja_clap.wav": [2.515],
    "fftrs_clapping.wav": [0.17, 0.435, 0.70, 0.96, 1.22],
}


# ---------------------------------------------------------------------------------------------
# signal helpers (also used by tests/test_sync.py)
# ---------------------------------------------------------------------------------------------
def noise_clap(rng: np.random.Generator, rate: int, *, rise_s: float = 0.001,
               tau_s: float = 0.012, length_s: float = 0.15) -> tuple[np.ndarray, float]:
    """A clap-like burst: band-passed noise, silent, a linear rise, an exponential tail.
    Returns (samples, onset within them in seconds)."""
    n = int(length_s * rate)
    pre = int(0.01 * rate)
    t = (np.arange(n) - pre) / rate
    sos = signal.butter(2, [400, min(8000, 0.45 * rate)], btype="band", fs=rate, output="sos")
    carrier = signal.sosfilt(sos, rng.standard_normal(n))
    carrier /= np.abs(carrier).max()
    env = np.where(t < 0, 0.0, np.where(t < rise_s, t / rise_s, np.exp(-(t - rise_s) / tau_s)))
    return env * carrier, pre / rate


def place(track: np.ndarray, seg: np.ndarray, onset_in_seg: float, onset: float, rate: int) -> float:
    """Add ``seg`` so that its onset lands at ``onset`` (rounded to a sample); the true onset."""
    i = int(round((onset - onset_in_seg) * rate))
    m = min(seg.shape[0], track.shape[0] - i)
    track[i : i + m] += seg[:m]
    return i / rate + onset_in_seg


def _rc(n: int) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, max(n, 1)))


def speech_like(n: int, rng: np.random.Generator, rate: int = RATE) -> np.ndarray:
    """ICRA-style speech-like noise of unit mean power (see the module docstring)."""
    w = rng.standard_normal(n)
    w = signal.sosfilt(signal.butter(2, 100, "highpass", fs=rate, output="sos"), w)
    w = signal.sosfilt(signal.butter(1, 700, "lowpass", fs=rate, output="sos"), w)
    hf = signal.sosfilt(signal.butter(2, 2500, "highpass", fs=rate, output="sos"), rng.standard_normal(n))
    hf *= np.sqrt(np.mean(w**2) / np.mean(hf**2))
    env = np.zeros(n)
    benv = np.zeros(n)
    t = int(rng.uniform(0, 0.3) * rate)
    while t < n:
        for _ in range(rng.integers(1, 5)):
            length = int(rng.uniform(0.12, 0.3) * rate)
            att, rel = int(rng.uniform(0.015, 0.04) * rate), int(rng.uniform(0.03, 0.06) * rate)
            e = np.ones(length)
            e[:att] = _rc(att)
            e[length - rel :] = _rc(rel)[::-1]
            g = 10 ** (rng.uniform(-6, 0) / 20)
            e *= g
            s = slice(min(t, n), min(n, t + length))
            env[s] = np.maximum(env[s], e[: s.stop - s.start])
            u = rng.random()
            if u < 0.3:  # plosive burst just before the syllable
                bl = int(rng.uniform(0.005, 0.015) * rate)
                b0 = max(0, t - bl)
                k = np.arange(bl)
                be = np.minimum(k / (0.001 * rate), 1) * np.exp(-k / (0.003 * rate)) * g * 10 ** (-15 / 20)
                m = benv[b0 : b0 + bl].shape[0]
                benv[b0 : b0 + m] = np.maximum(benv[b0 : b0 + m], be[:m])
            elif u < 0.5:  # sibilant across the syllable's end
                sl, sa = int(rng.uniform(0.08, 0.15) * rate), int(0.015 * rate)
                se = np.ones(sl) * g * 10 ** (-10 / 20)
                se[:sa] *= _rc(sa)
                se[-sa:] *= _rc(sa)[::-1]
                s0 = min(n, t + length - sl // 2)
                m = benv[s0 : s0 + sl].shape[0]
                benv[s0 : s0 + m] = np.maximum(benv[s0 : s0 + m], se[:m])
            t += length + int(rng.uniform(0.0, 0.05) * rate)
        t += int((rng.uniform(0.5, 1.5) if rng.random() < 0.15 else rng.uniform(0.1, 0.4)) * rate)
    x = w * env + hf * benv
    x = x + 10 ** (-45 / 20) * np.sqrt(np.mean(x**2)) * rng.standard_normal(n)
    return x / np.sqrt(np.mean(x**2))


def room_noise(n: int, rng: np.random.Generator, beta: float, rate: int = RATE) -> np.ndarray:
    """Stationary room noise of unit mean power with a 1/f**beta power spectrum (pink: 1,
    brown: 2, as ventilation and traffic rumble), flat below 20 Hz."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.maximum(np.fft.rfftfreq(n, 1.0 / rate), 20.0)
    x = np.fft.irfft(spec / f ** (beta / 2), n)
    return x / np.sqrt(np.mean(x**2))


def _oracle_onset(mono: np.ndarray, rate: int, t: float) -> float:
    """Independent reference onset: the first sample within +-30 ms of ``t`` whose magnitude
    reaches 20 % of the largest magnitude there."""
    lo, hi = int((t - 0.03) * rate), int((t + 0.03) * rate)
    a = np.abs(mono[lo:hi])
    return (lo + int(np.flatnonzero(a >= 0.2 * a.max())[0])) / rate


@lru_cache(maxsize=1)
def corpus_claps() -> tuple[tuple[str, np.ndarray, float], ...]:
    """Every real clap as (name, segment at 48 kHz scaled to unit 20 ms power, onset in it).

    A segment runs from 0.1 s before the clap (0.3 s for the single-clap files, which keeps
    dnoja's click 0.21 s before its clap) to 0.5 s after it, or to 0.1 s before the next clap;
    5 ms fades; files are resampled with ``resample_poly``.
    """
    folder = require_corpus("audio")
    out = []
    for name, approx in CORPUS_ONSETS.items():
        x, r = read_audio(folder / name, dtype=np.float64)
        m = mix_to_mono(x).astype(np.float64)
        if r != RATE:
            g = gcd(RATE, r)
            m = signal.resample_poly(m, RATE // g, r // g)
        onsets = [_oracle_onset(m, RATE, t) for t in approx]
        for k, o in enumerate(onsets):
            pre = 0.3 if len(onsets) == 1 else 0.1
            post = 0.5 if k == len(onsets) - 1 else onsets[k + 1] - o - 0.1
            lo, hi = max(0, int((o - pre) * RATE)), min(m.shape[0], int((o + post) * RATE))
            seg = m[lo:hi].copy()
            fade = int(0.005 * RATE)
            seg[:fade] *= _rc(fade)
            seg[-fade:] *= _rc(fade)[::-1]
            oo = o - lo / RATE
            p20 = np.mean(seg[int(oo * RATE) : int((oo + 0.02) * RATE)] ** 2)
            out.append((f"{name}#{k}", seg / np.sqrt(p20), oo))
    return tuple(out)


def corpus_track(
    rng: np.random.Generator, *, snr_db: float | None, noise: str = "white", gain_db: float = 0.0,
    clip: bool = False, quantize: bool = False, duration_s: float = 24.0,
    onsets: list[float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A 48 kHz stereo float32 track of real claps at known onsets, plus noise at ``snr_db``
    (``noise``: "white", "pink", "brown" (``room_noise``) or "speech" (``speech_like``)).

    Without ``onsets``, claps drawn from the corpus follow each other 0.3-1.0 s apart from 1 s
    on. The mix is scaled to peak at 0.5 full scale, then by ``gain_db``; ``clip`` clips at
    full scale, ``quantize`` rounds to 16-bit steps. Returns (samples (n, 2), onsets (s)).
    """
    clips = corpus_claps()
    n = int(duration_s * RATE)
    x = np.zeros(n)
    truth = []
    if onsets is None:
        onsets, t = [], 1.0
        while t < duration_s - 1.0:
            onsets.append(t)
            t += rng.uniform(0.3, 1.0)
    for t in onsets:
        _, seg, on = clips[rng.integers(len(clips))]
        truth.append(place(x, seg, on, t, RATE))
    if snr_db is not None:
        if noise == "white":
            nz = rng.standard_normal(n)
        elif noise in ("pink", "brown"):
            nz = room_noise(n, rng, 1.0 if noise == "pink" else 2.0)
        else:
            nz = speech_like(n, rng)
        x = x + nz * 10 ** (-snr_db / 20)
    x *= 0.5 / np.abs(x).max() * 10 ** (gain_db / 20)
    if clip:
        x = np.clip(x, -1.0, 1.0)
    st = np.stack([x, 0.8 * x], axis=1)
    if quantize:
        st = np.round(st * 32767) / 32767
    return st.astype(np.float32), np.asarray(truth)


def match(found: np.ndarray, truth: np.ndarray, tol: float) -> tuple[np.ndarray, list[float]]:
    """Per true onset the signed error of the nearest detection; detections matching none."""
    err = np.array([found[np.argmin(np.abs(found - t))] - t if found.size else np.inf for t in truth])
    extra = [float(f) for f in found if np.min(np.abs(truth - f)) > tol]
    return err, extra


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
def _write_pcm24(path: Path, ints: np.ndarray, rate: int) -> None:
    """A 24-bit PCM WAV (scipy cannot write one): ``ints`` (n, ch) in [-2**23, 2**23)."""
    n, ch = ints.shape
    data = b"".join(int(v).to_bytes(3, "little", signed=True) for v in ints.ravel())
    fmt = struct.pack("<HHIIHH", 1, ch, rate, rate * ch * 3, ch * 3, 24)
    path.write_bytes(b"RIFF" + struct.pack("<I", 36 + len(data)) + b"WAVE"
                     + b"fmt " + struct.pack("<I", 16) + fmt
                     + b"data" + struct.pack("<I", len(data)) + data)


@pytest.mark.parametrize(
    ("dtype", "scale"),
    [("int16", 32768.0), ("int32", 2.0**31), ("float32", 1.0), ("float64", 1.0), ("uint8", None)],
)
@pytest.mark.parametrize(("rate", "channels"), [(8000, 1), (44100, 2), (96000, 3)])
def test_read_wav_sample_formats(tmp_path: Path, dtype: str, scale: float | None, rate: int,
                                 channels: int) -> None:
    rng = np.random.default_rng(1)
    ref = rng.uniform(-0.9, 0.9, (257, channels))
    if dtype == "uint8":
        data = np.round(ref * 127 + 128).astype(np.uint8)
        expect = (data.astype(np.float64) - 128) / 128
    elif scale == 1.0:
        data = ref.astype(dtype)
        expect = data.astype(np.float64)
    else:
        data = np.round(ref * (scale - 1)).astype(dtype)
        expect = data / scale
    p = tmp_path / "a.wav"
    wavfile.write(p, rate, data if channels > 1 else data[:, 0])
    samples, r = read_audio(p, dtype=np.float64)
    assert r == rate
    assert samples.shape == (257, channels)
    np.testing.assert_allclose(samples, expect, atol=1e-7)
    s32, _ = read_audio(p)
    assert s32.dtype == np.float32


def test_read_wav_24bit(tmp_path: Path) -> None:
    ints = np.array([[0, 1], [2**23 - 1, -(2**23)], [1000, -1000]])
    p = tmp_path / "a24.wav"
    _write_pcm24(p, ints, 22050)
    samples, rate = read_audio(p, dtype=np.float64)
    assert rate == 22050 and samples.shape == (3, 2)
    np.testing.assert_allclose(samples, ints / 2.0**23, atol=1e-9)


def test_read_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MissingSourceError, match="no such audio file"):
        read_audio(tmp_path / "nope.wav")


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"this is not audio at all", "not a readable WAV"),
        (b"RIFF\x24\x00\x00\x00WAVEfmt \x10\x00\x00", "not a readable WAV"),  # truncated header
        (b"RIFF\x00\x00\x00\x00WAVE", "not a readable WAV"),  # no chunk at all
        # 0 channels and 0 block size (scipy divides by them)
        (b"RIFF" + struct.pack("<I", 38) + b"WAVEfmt " + struct.pack("<IHHIIHH", 16, 1, 0, 48000, 0, 0, 16)
         + b"data" + struct.pack("<I", 2) + b"\0\0", "not a readable WAV"),
        # a fmt chunk that claims 4 GB
        (b"RIFF" + struct.pack("<I", 38) + b"WAVEfmt " + struct.pack("<IHHIIHH", 0xFFFFFFF0, 1, 1, 8000, 16000, 2, 16)
         + b"data" + struct.pack("<I", 2) + b"\0\0", "not a readable WAV"),
    ],
)
def test_read_unreadable_wav(tmp_path: Path, content: bytes, message: str) -> None:
    p = tmp_path / "bad.wav"
    p.write_bytes(content)
    with pytest.raises(AudioError, match=message) as ei:
        read_audio(p)
    assert str(p) in str(ei.value) and ei.value.path == p
    assert isinstance(ei.value, HandsDataError)


def test_read_wav_without_samples(tmp_path: Path) -> None:
    p = tmp_path / "none.wav"
    wavfile.write(p, 48000, np.zeros((0, 2), dtype=np.int16))
    with pytest.raises(AudioError, match=r"no audio samples"):
        read_audio(p)


def test_read_wav_rate_zero(tmp_path: Path) -> None:
    p = tmp_path / "zero.wav"
    wavfile.write(p, 48000, np.zeros(100, dtype=np.int16))
    raw = bytearray(p.read_bytes())
    raw[24:32] = struct.pack("<II", 0, 0)  # fmt chunk: sample rate and byte rate
    p.write_bytes(bytes(raw))
    with pytest.raises(AudioError, match=r"sample rate must be positive, header says 0 Hz") as ei:
        read_audio(p)
    assert str(p) in str(ei.value)


def test_read_wav_nan_samples(tmp_path: Path) -> None:
    x = np.zeros((50, 2), dtype=np.float32)
    x[17, 1] = np.nan
    x[30, 0] = np.inf
    p = tmp_path / "nan.wav"
    wavfile.write(p, 1000, x)
    with pytest.raises(AudioError, match=r"non-finite sample \(nan\) at sample 17 \(0\.017000 s\), channel 1; 2 bad"):
        read_audio(p)


def test_read_other_format_needs_soundfile(tmp_path: Path) -> None:
    try:
        import soundfile  # noqa: F401
    except ImportError:
        p = tmp_path / "a.flac"
        p.write_bytes(b"fLaC\x00\x00\x00\x22")
        with pytest.raises(AudioError, match="soundfile"):
            read_audio(p)
    else:
        pytest.skip("soundfile is installed; the missing-package message cannot be shown")


# ---------------------------------------------------------------------------------------------
# detection on our own signals
# ---------------------------------------------------------------------------------------------
def test_detect_rejects_bad_arrays() -> None:
    with pytest.raises(AudioError, match="non-empty"):
        detect_audio_claps(np.zeros((0, 2)), 48000)
    with pytest.raises(AudioError, match="sample rate must be positive"):
        detect_audio_claps(np.zeros(1000), 0)
    x = np.zeros(1000)
    x[10] = np.nan
    with pytest.raises(AudioError, match="non-finite sample"):
        detect_audio_claps(x, 48000)
    with pytest.raises(ValueError, match="refine_fraction"):
        detect_audio_claps(np.zeros(1000), 48000, params=ClapParams(refine_fraction=1.5))


@pytest.mark.parametrize("rate", [16000, 22050, 44100, 48000, 96000])
def test_detect_noise_bursts_any_rate(rate: int) -> None:
    rng = np.random.default_rng(rate)
    x = 1e-3 * rng.standard_normal(int(8 * rate))
    truth = [place(x, *noise_clap(rng, rate), t, rate) for t in (1.0, 1.5, 2.05, 5.0, 5.43, 5.9)]
    found = detect_audio_claps(x, rate)
    assert found.dtype == np.float64 and found.shape == (6,)
    np.testing.assert_allclose(found, truth, atol=1e-3)


def test_detect_is_gain_invariant_and_mono_equivalent() -> None:
    rng = np.random.default_rng(3)
    x = 3e-3 * rng.standard_normal(5 * RATE)
    for t in (1.0, 1.6, 3.3):
        place(x, *noise_clap(rng, RATE), t, RATE)
    ref = detect_audio_claps(x, RATE)
    for gain_db in (-60.0, -30.0, 20.0):
        np.testing.assert_allclose(detect_audio_claps(x * 10 ** (gain_db / 20), RATE), ref, atol=1e-9)
    stereo = np.stack([x, x], axis=1).astype(np.float32)
    np.testing.assert_allclose(detect_audio_claps(stereo, RATE), ref, atol=2e-5)
    pcm = np.round(stereo * 2000).astype(np.int16)  # integer samples work as they are
    np.testing.assert_allclose(detect_audio_claps(pcm, RATE), ref, atol=1e-4)


@pytest.mark.parametrize("kind", ["silence", "white", "speech"])
def test_detect_no_claps_in_noise(kind: str) -> None:
    rng = np.random.default_rng(11)
    n = 30 * RATE
    x = {"silence": np.zeros(n), "white": rng.standard_normal(n), "speech": speech_like(n, rng)}[kind]
    assert detect_audio_claps(x, RATE).size == 0


def test_onset_strength_shapes() -> None:
    x = np.zeros(RATE)
    x[RATE // 2 :] = 0.1
    t, level, strength = onset_strength(x, RATE)
    assert t.shape == level.shape == strength.shape
    assert np.all(np.diff(t) > 0)
    assert t[int(np.argmax(strength))] == pytest.approx(0.5, abs=0.006)


# ---------------------------------------------------------------------------------------------
# real claps
# ---------------------------------------------------------------------------------------------
def test_corpus_clips_detected_where_documented() -> None:
    folder = require_corpus("audio")
    for name, documented in CORPUS_ONSETS.items():
        x, rate = read_audio(folder / name)
        found = detect_audio_claps(x, rate)
        mono = mix_to_mono(x).astype(np.float64)
        oracle = [_oracle_onset(mono, rate, t) for t in documented]
        assert found.shape == (len(documented),), (name, found)
        # PROVENANCE.md gives the onsets to ~5 ms; the oracle is independent of the detector
        np.testing.assert_allclose(found, documented, atol=0.006, err_msg=name)
        np.testing.assert_allclose(found, oracle, atol=0.002, err_msg=name)


CONDITIONS = [
    # (noise, snr_db, gain_db, clip, quantize)
    ("white", 30, 0, False, False),
    ("white", 12, 0, False, False),
    ("white", 6, 0, False, False),
    ("white", 6, -30, False, True),   # quiet: peaks at -36 dBFS, 16-bit steps
    ("white", 12, 14, True, False),   # every clap clipped by 6-8 dB
    ("pink", 6, 0, False, False),     # room noise
    ("brown", 6, 0, False, False),
    ("speech", 30, 0, False, False),
    ("speech", 20, 0, False, False),
    ("speech", 12, 0, False, False),
    ("speech", 12, -30, False, True),
    ("speech", 20, 14, True, False),
]


@pytest.mark.slow
@pytest.mark.parametrize(("noise", "snr_db", "gain_db", "clip", "quantize"), CONDITIONS)
def test_corpus_claps_in_noise(noise: str, snr_db: float, gain_db: float, clip: bool,
                               quantize: bool) -> None:
    for seed in (0, 1):
        rng = np.random.default_rng([7, seed, int(snr_db), len(noise)])
        x, truth = corpus_track(rng, snr_db=snr_db, noise=noise, gain_db=gain_db, clip=clip,
                                quantize=quantize)
        found = detect_audio_claps(x, RATE)
        err, extra = match(found, truth, 0.005)
        assert np.all(np.abs(err) <= 0.005), (seed, truth[np.abs(err) > 0.005], err[np.abs(err) > 0.005])
        assert not extra, (seed, extra)
        assert found.size == truth.size


# measured on these 4 tracks: 9 dB 129/131 found (98.5 %), 0 false; 6 dB 127/143 (88.8 %), 0
# false (20 tracks, benchmarks/bench_claps.py: 99.3 % / 0 and 92.4 % / 1)
@pytest.mark.slow
@pytest.mark.parametrize(("snr_db", "min_found", "max_false"), [(9, 0.98, 0), (6, 0.88, 1)])
def test_corpus_claps_in_loud_speech_characterised(snr_db: float, min_found: float,
                                                   max_false: int) -> None:
    """Speech-like noise at 9 and 6 dB is past the detector's design point (docs/sync.md):
    most claps are still found on time and false claps stay rare. Pins the measured rates
    (with a small margin) against regressions; not yet the exact assertion of the others."""
    found_n = total = false_n = 0
    for seed in range(4):
        rng = np.random.default_rng([9, seed, int(snr_db)])
        x, truth = corpus_track(rng, snr_db=snr_db, noise="speech")
        found = detect_audio_claps(x, RATE)
        err, extra = match(found, truth, 0.005)
        found_n += int(np.sum(np.abs(err) <= 0.005))
        total += truth.size
        false_n += len(extra)
    assert found_n >= min_found * total, (found_n, total)
    assert false_n <= max_false


# ---------------------------------------------------------------------------------------------
# reading and searching spans of a track (the clap windows)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", ["int16", "int32", "float32", "float64", "uint8"])
@pytest.mark.parametrize("channels", [1, 2, 3])
def test_read_windows_equal_slices_of_the_full_read(tmp_path: Path, dtype: str,
                                                    channels: int) -> None:
    rng = np.random.default_rng(5)
    rate = 1000
    ref = rng.uniform(-0.9, 0.9, (2500, channels))
    if dtype == "uint8":
        data = np.round(ref * 127 + 128).astype(np.uint8)
    elif dtype.startswith("float"):
        data = ref.astype(dtype)
    else:
        data = np.round(ref * (np.iinfo(dtype).max - 1)).astype(dtype)
    p = tmp_path / "a.wav"
    wavfile.write(p, rate, data if channels > 1 else data[:, 0])
    full, _ = read_audio(p)
    # clipped, merged where they overlap, in any order; whole samples outward
    windows = [(2.0, 9.0), (-1.0, 0.3), (0.2, 0.5), (1.2345, 1.5)]
    aw = read_audio_windows(p, windows)
    assert isinstance(aw, AudioWindows) and aw.rate == rate
    assert (aw.n_samples, aw.n_channels) == (2500, channels)
    assert aw.starts == (0, 1234, 2000)
    assert aw.windows_s == ((0.0, 0.5), (1.234, 1.5), (2.0, 2.5))
    assert not aw.covers_track and aw.duration_s == 2.5
    for a, seg in zip(aw.starts, aw.segments, strict=True):
        assert seg.dtype == np.float32 and seg.ndim == 2
        assert type(seg) is np.ndarray and seg.flags.owndata  # no memory map of the file left
        np.testing.assert_array_equal(seg, full[a : a + seg.shape[0]])
    mono = read_audio_windows(p, windows, mono=True)
    for a, seg in zip(mono.starts, mono.segments, strict=True):
        assert seg.shape == (seg.shape[0],) and seg.dtype == np.float32
        np.testing.assert_array_equal(seg, mix_to_mono(full[a : a + seg.shape[0]]))
    f64 = read_audio_windows(p, [(0.1, 0.2)], dtype=np.float64)
    np.testing.assert_allclose(f64.segments[0], read_audio(p, dtype=np.float64)[0][100:200])
    assert audio_info(p) == (rate, 2500, channels) and audio_info(p).duration_s == 2.5


def test_read_windows_whole_track_and_outside(tmp_path: Path) -> None:
    p = tmp_path / "a.wav"
    x = (np.arange(4000) % 200 - 100).astype(np.int16)
    wavfile.write(p, 2000, x)
    for windows in (None, [(0.0, 2.0)], [(-5.0, 50.0)], [(0.0, 1.2), (1.0, 3.0)]):
        aw = read_audio_windows(p, windows)
        assert aw.covers_track and aw.starts == (0,)
        np.testing.assert_array_equal(aw.segments[0], read_audio(p)[0])
    none = read_audio_windows(p, [(5.0, 9.0), (1.0, 1.0)])  # past the end; empty
    assert none.starts == () and none.segments == () and none.windows_s == ()
    assert detect_audio_claps_windows(none).shape == (0,)
    assert sample_spans([(0.5, 0.75)], 2000, 4000) == [(1000, 1500)]
    with pytest.raises(ValueError, match="NaN"):
        sample_spans([(np.nan, 1.0)], 2000, 4000)


def test_read_windows_24bit_falls_back_to_a_full_read(tmp_path: Path) -> None:
    ints = np.arange(-600, 600).reshape(-1, 2) * 1000
    p = tmp_path / "a24.wav"
    _write_pcm24(p, ints, 1000)
    aw = read_audio_windows(p, [(0.1, 0.2)], dtype=np.float64)
    np.testing.assert_allclose(aw.segments[0], ints[100:200] / 2.0**23, atol=1e-9)
    assert audio_info(p) == (1000, 600, 2)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"this is not audio at all", "not a readable WAV"),
        (b"RIFF\x24\x00\x00\x00WAVEfmt \x10\x00\x00", "not a readable WAV"),
    ],
)
def test_read_windows_errors_are_read_audio_errors(tmp_path: Path, content: bytes,
                                                   message: str) -> None:
    p = tmp_path / "bad.wav"
    p.write_bytes(content)
    for reader in (lambda q: read_audio_windows(q, [(0.0, 1.0)]), audio_info):
        with pytest.raises(AudioError, match=message) as ei:
            reader(p)
        assert str(p) in str(ei.value) and ei.value.path == p
    with pytest.raises(MissingSourceError):
        read_audio_windows(tmp_path / "nope.wav", None)
    empty = tmp_path / "none.wav"
    wavfile.write(empty, 48000, np.zeros((0, 2), dtype=np.int16))
    with pytest.raises(AudioError, match="no audio samples"):
        read_audio_windows(empty, None)


def test_truncated_data_chunk_is_refused(tmp_path: Path) -> None:
    """A data chunk that claims more bytes than the file has: every reader refuses it, naming
    the chunk (scipy alone would return the samples that are there, without a word)."""
    p = tmp_path / "cut.wav"
    wavfile.write(p, 1000, np.arange(1000, dtype=np.int16))
    p.write_bytes(p.read_bytes()[:-500])
    for read in (read_audio, audio_info, lambda q: read_audio_windows(q, None)):
        with pytest.raises(AudioError, match=r"cut.wav: truncated: its data chunk \(at byte 36\) "
                                             r"declares 2000 bytes, the file holds 1500"):
            read(p)


def test_streamed_wav_with_unknown_data_size_reads_to_the_end(tmp_path: Path) -> None:
    p = tmp_path / "stream.wav"
    wavfile.write(p, 1000, np.arange(1000, dtype=np.int16))
    b = bytearray(p.read_bytes())
    b[40:44] = struct.pack("<I", 0xFFFFFFFF)  # the size a recorder writes before it knows it
    p.write_bytes(bytes(b))
    try:
        x, _ = read_audio(p)
    except AudioError as e:  # scipy may refuse the size itself; then it says so, cleanly
        assert "not a readable WAV" in str(e)
    else:
        assert x.shape[0] >= 1000


def test_read_windows_non_finite_only_in_the_spans_read(tmp_path: Path) -> None:
    x = np.zeros((3000, 2), dtype=np.float32)
    x[2500, 1] = np.nan
    p = tmp_path / "nan.wav"
    wavfile.write(p, 1000, x)
    assert read_audio_windows(p, [(0.0, 2.0)]).segments[0].shape == (2000, 2)  # not read
    with pytest.raises(AudioError, match=r"non-finite sample \(nan\) at sample 2500 \(2\.500000 s\), channel 1"):
        read_audio_windows(p, [(2.2, 2.8)])


class _FakeSoundFile:
    """Enough of ``soundfile.SoundFile`` to read spans of an in-memory track."""

    data = np.zeros((0, 1))

    def __init__(self, path: Path) -> None:
        self.samplerate, self.frames, self.channels = 1000, *self.data.shape
        self._pos = 0

    def __enter__(self) -> _FakeSoundFile:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def seek(self, frame: int) -> None:
        self._pos = frame

    def read(self, frames: int, dtype: str, always_2d: bool) -> np.ndarray:
        out = self.data[self._pos : self._pos + frames].astype(dtype)
        self._pos += out.shape[0]
        return out


def test_read_windows_through_soundfile(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    rng = np.random.default_rng(2)
    _FakeSoundFile.data = rng.uniform(-1, 1, (5000, 2))
    fake = types.ModuleType("soundfile")
    fake.SoundFile = _FakeSoundFile  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "soundfile", fake)
    p = tmp_path / "a.flac"
    p.write_bytes(b"fLaC not really")
    assert audio_info(p) == (1000, 5000, 2)
    aw = read_audio_windows(p, [(4.0, 9.0), (0.0, 1.0)], mono=True)
    assert aw.starts == (0, 4000)
    np.testing.assert_allclose(aw.segments[1], _FakeSoundFile.data[4000:].mean(axis=1), atol=1e-6)


@pytest.mark.parametrize("scale", [1e19, 1e30, 3e37, 1e-30, 1e-40])
def test_detect_at_the_ends_of_the_float_range(scale: float) -> None:
    """A float track may hold any finite values: scaled by 1e19 (its band powers beyond
    float32) or by 1e-30 (below float32's smallest normal), the claps are those of the
    unscaled track, with no NumPy warning."""
    rng = np.random.default_rng(5)
    x = 3e-3 * rng.standard_normal(5 * RATE)
    for t in (1.0, 1.6, 3.3):
        place(x, *noise_clap(rng, RATE), t, RATE)
    ref = detect_audio_claps(x.astype(np.float32), RATE)
    assert ref.size == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        found = detect_audio_claps((x * scale).astype(np.float32), RATE)
    np.testing.assert_allclose(found, ref, atol=2e-5)


def test_detect_beyond_float32_and_at_its_limit_without_warnings() -> None:
    """A float64 track beyond float32's range is scaled before the mono mix (it became inf),
    and float32 samples whose sum overflows are checked without NumPy's overflow warning."""
    rng = np.random.default_rng(5)
    x = 3e-3 * rng.standard_normal(5 * RATE)
    for t in (1.0, 1.6, 3.3):
        place(x, *noise_clap(rng, RATE), t, RATE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(detect_audio_claps(x * 1e300, RATE), detect_audio_claps(x, RATE), atol=2e-5)
        assert detect_audio_claps(np.full(RATE, 3e38, np.float32), RATE).size == 0


def _clap_track(rng: np.random.Generator, onsets: list[float], duration_s: float,
                rate: int = RATE) -> tuple[np.ndarray, list[float]]:
    x = 2e-3 * rng.standard_normal(int(duration_s * rate))
    truth = [place(x, *noise_clap(rng, rate), t, rate) for t in onsets]
    return np.stack([x, 0.7 * x], axis=1).astype(np.float32), truth


def test_detect_in_windows_equals_the_whole_track() -> None:
    rng = np.random.default_rng(31)
    onsets = [1.0, 1.45, 2.0, 10.3, 10.8, 20.0, 27.2, 27.7, 28.1]
    x, truth = _clap_track(rng, onsets, 30.0)
    whole = detect_audio_claps(x, RATE)
    np.testing.assert_allclose(whole, truth, atol=1e-3)
    # windows at frame-grid and off-grid starts, the last to the end of the track
    for windows in ([(0.0, 4.0), (25.0, 30.0)], [(0.00123, 3.5), (24.987, 99.0)],
                    [(9.3337, 12.0), (19.001, 21.0)]):
        found = detect_audio_claps(x, RATE, windows_s=windows)
        inside = whole[[any(a + 0.01 <= t <= b for a, b in windows) for t in whole]]
        # the same claps at the same times (to float rounding)
        np.testing.assert_allclose(found, inside, rtol=0, atol=1e-9)
    # windows that cover the track, or more: the whole track
    for windows in ([(0.0, 30.0)], [(-10.0, 50.0)], [(0.0, 16.0), (14.0, 31.0)]):
        np.testing.assert_array_equal(detect_audio_claps(x, RATE, windows_s=windows), whole)
    assert found.size == 3 and whole.size == 9
    assert detect_audio_claps(x, RATE, windows_s=[]).shape == (0,)
    with pytest.raises(AudioError, match="non-empty"):
        detect_audio_claps(np.zeros((0, 2)), RATE, windows_s=[(0.0, 1.0)])


def test_detect_windows_read_from_a_file_equals_the_whole_track(tmp_path: Path) -> None:
    rng = np.random.default_rng(32)
    x, truth = _clap_track(rng, [0.8, 1.3, 1.9, 36.0, 36.5, 37.1], 40.0)
    p = tmp_path / "claps.wav"
    wavfile.write(p, RATE, np.round(x * 32767).astype(np.int16))
    full, rate = read_audio(p)
    whole = detect_audio_claps(full, rate)
    assert whole.shape == (6,)
    windows = [(0.0, 15.0), (25.0, 40.0)]
    for mono in (False, True):
        aw = read_audio_windows(p, windows, mono=mono)
        np.testing.assert_allclose(detect_audio_claps_windows(aw), whole, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(
        detect_audio_claps_windows(read_audio_windows(p, None), ClapParams(rise_db=3.0)), whole)


def test_find_claps_is_the_detector_twice_in_one_analysis() -> None:
    rng = np.random.default_rng(41)
    x = 0.002 * rng.standard_normal(3 * RATE)
    truth = [place(x, *noise_clap(rng, RATE), t, RATE) for t in (0.6, 1.3, 2.1)]
    found = find_claps((x, RATE))
    np.testing.assert_array_equal(found.claps, detect_audio_claps(x, RATE))
    np.testing.assert_array_equal(found.candidates,
                                  detect_audio_claps(x, RATE, params=SENSITIVE_CLAP_PARAMS))
    assert np.all(np.abs(found.claps - np.asarray(truth)) < 0.003)
    windows = [(0.0, 1.0), (1.8, 3.0)]
    in_windows = find_claps((x, RATE), windows_s=windows)
    np.testing.assert_array_equal(in_windows.claps, detect_audio_claps(x, RATE, windows_s=windows))
    aw = AudioWindows(rate=RATE, n_samples=x.shape[0], n_channels=1, starts=(0, int(1.8 * RATE)),
                      segments=(x[:RATE].astype(np.float32), x[int(1.8 * RATE):].astype(np.float32)))
    np.testing.assert_array_equal(find_claps(aw).claps, detect_audio_claps_windows(aw))


def test_find_claps_refuses_mismatched_arguments() -> None:
    x = np.zeros(RATE)
    with pytest.raises(ValueError, match="share hop_s"):
        find_claps((x, RATE), candidate_params=ClapParams(hop_s=0.005))
    aw = AudioWindows(rate=RATE, n_samples=RATE, n_channels=1, starts=(0,),
                      segments=(x.astype(np.float32),))
    with pytest.raises(ValueError, match="AudioWindows holds its spans"):
        find_claps(aw, windows_s=[(0.0, 0.5)])
