"""The audio track of a take: noise floor, hum, speech-like utterances and clap transients,
mono int16, vectorised (no per-sample loops). Imports ``scipy.signal``, so the take imports
this module only when it makes audio."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from hands_data.synth.records import CLAP_RISE_S, UtteranceTruth
from hands_data.synth.timeline import PHRASES

__all__ = ["synth_audio"]


def _band(lo: float, hi: float, rate: int, order: int = 2) -> NDArray[np.float64]:
    nyq = 0.5 * rate
    return signal.butter(order, [lo / nyq, min(hi, 0.45 * rate) / nyq], btype="band", output="sos")


def _speech(rng: np.random.Generator, n: int, rate: int, n_syl: int, f0: float) -> NDArray[np.float64]:
    """``n`` samples of speech-like sound: a buzz at ``f0`` plus breath noise, shaped per
    syllable by three formant band-passes and a syllable-rate envelope; peak ~1."""
    tt = np.arange(n) / rate
    f0_t = f0 * (1.0 + 0.08 * np.sin(2 * np.pi * rng.uniform(0.5, 1.5) * tt + rng.uniform(0, 6.3)))
    phase = np.cumsum(f0_t) / rate
    buzz = 2.0 * (phase % 1.0) - 1.0
    src = buzz + 0.4 * rng.standard_normal(n)
    out = np.zeros(n)
    edges = np.linspace(0, n, n_syl + 1).astype(int)
    for k in range(n_syl):  # per syllable (a handful per utterance), not per sample
        a, b = edges[k], edges[k + 1]
        if b - a < 8:
            continue
        f1, f2, f3 = rng.uniform(300, 800), rng.uniform(900, 2300), rng.uniform(2400, 3200)
        seg = np.zeros(b - a)
        for fc, g in ((f1, 1.0), (f2, 0.6), (f3, 0.3)):
            seg += g * signal.sosfilt(_band(fc * 0.8, fc * 1.2, rate), src[a:b])
        env = np.sin(np.pi * np.linspace(0.0, 1.0, b - a)) ** 0.7 * rng.uniform(0.6, 1.0)
        out[a:b] = seg * env
    peak = np.max(np.abs(out)) if n else 0.0
    return out / peak if peak > 0 else out


def _clap(rng: np.random.Generator, t_rel: NDArray[np.float64], rate: int, rise: float,
          tau: float) -> NDArray[np.float64]:
    """A clap transient at sample times ``t_rel`` (seconds from the onset): silent before the
    onset, a linear rise over ``rise``, then an exponential tail of time constant ``tau``."""
    noise = signal.sosfilt(_band(300.0, 9000.0, rate), rng.standard_normal(t_rel.shape[0]))
    noise /= max(np.max(np.abs(noise)), 1e-12)
    env = np.where(t_rel < 0, 0.0, np.where(t_rel < rise, t_rel / rise, np.exp(-(t_rel - rise) / tau)))
    return env * noise


def synth_audio(rng: np.random.Generator, rate: int, n: int, claps_audio: Sequence[float],
                cues: Sequence[UtteranceTruth]) -> NDArray[np.int16]:
    """Mono int16 audio: noise floor + speech-like utterances + clap transients (vectorised)."""
    x = signal.lfilter([0.25], [1.0, -0.75], rng.standard_normal(n)) * 0.004
    hum_f = rng.uniform(49.5, 50.5)
    x += 0.0008 * np.sin(2 * np.pi * hum_f * np.arange(n) / rate)
    f0 = {"primary": rng.uniform(110, 230), "robot": rng.uniform(100, 220)}
    level = {"primary": 0.30, "robot": 0.10}  # the neckband mic is the primary's
    for cue in cues:
        a, b = int(round(cue.start_s * rate)), min(int(round(cue.end_s * rate)), n)
        if b - a < 16:
            continue
        x[a:b] += level[cue.speaker] * rng.uniform(0.7, 1.0) * _speech(
            rng, b - a, rate, PHRASES[cue.text], f0[cue.speaker])
    for c in claps_audio:
        a = max(int(np.floor(c * rate)) - 8, 0)
        b = min(a + int(0.25 * rate), n)
        t_rel = np.arange(a, b) / rate - c
        x[a:b] += rng.uniform(0.55, 0.85) * _clap(rng, t_rel, rate, CLAP_RISE_S, rng.uniform(0.008, 0.02))
    return np.round(np.clip(x, -1.0, 1.0) * 32767.0).astype("<i2")
