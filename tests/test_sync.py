"""Clap synchronisation: motion claps, triplet matching, the fit, the verdicts and the refusals.

Truth comes from ``hands_data.synth`` (``truth.json``: offset, drift, the 6 clap instants on
both clocks) and from tracks of real recorded claps (``../shared/corpus/audio``) whose onsets
are placed at known audio times.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from hands_data import synth
from hands_data.domain.records import SyncInfo
from hands_data.errors import HandsDataError, SyncError
from hands_data.io.audio import audio_info, read_audio, read_audio_windows
from hands_data.sync import (
    DEFAULT_CLAP_WINDOW_S,
    SyncResult,
    audio_to_motion_time,
    clap_minima,
    clap_windows,
    detect_audio_claps,
    detect_audio_claps_windows,
    detect_motion_claps,
    find_claps,
    find_triplets,
    merge_clap_times,
    motion_to_audio_time,
    palm_distance,
    synchronize,
)
from tests.test_audio import RATE, corpus_claps, place, speech_like

OFFSET_TOL_S = 0.005
DRIFT_TOL_PPM = 20.0


# ---------------------------------------------------------------------------------------------
# synthetic takes (truth.json)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def takes() -> list[synth.GeneratedTake]:
    return [synth.generate_take(act, seed=seed)
            for seed, act in enumerate(("mount-mic", "hammer-nail", "paint-wall-high", "neutral"))]


@pytest.mark.slow
def test_synthetic_takes_recover_offset_and_drift(takes: list[synth.GeneratedTake]) -> None:
    for r in takes:
        tr = r.truth
        audio = r.audio.astype(np.float32) / 32768.0
        a = detect_audio_claps(audio, tr.audio_rate)
        m = detect_motion_claps(r.motions["primary"])
        np.testing.assert_allclose(a, tr.claps_audio_s, atol=0.002)
        np.testing.assert_allclose(m, tr.claps_motion_s, atol=0.001)
        s = synchronize(a, m, take=tr.take_id)
        assert s.verdict == "good" and s.n_claps == 6 and s.has_drift, s.notes
        assert abs(s.offset_s - tr.offset_s) <= OFFSET_TOL_S
        assert abs(s.drift_ppm - tr.drift_ppm) <= DRIFT_TOL_PPM
        assert s.max_residual_s < 0.002
        info = s.to_info()
        assert isinstance(info, SyncInfo)
        assert abs(info.offset_ns - round(tr.offset_s * 1e9)) <= OFFSET_TOL_S * 1e9
        assert info.drift_ppm == pytest.approx(s.drift_ppm) and info.n_claps == 6
        assert len(info.residuals_ms) == 6 and info.verdict == "good"


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sync") / "session"
    synth.generate_session(out, pairings=1, activities=2, seed=5, workers=1, repetitions=2)
    return out


@pytest.mark.slow
def test_written_session_recovers_truth(session: Path) -> None:
    from hands_data.io.bvh import read_bvh
    folders = sorted(p.parent for p in session.rglob("truth.json"))
    assert len(folders) == 2
    for d in folders:
        truth = json.loads((d / "truth.json").read_text())
        primary = read_bvh(d / "primary.bvh")
        samples, rate = read_audio(d / "audio.wav")
        assert rate == truth["audio_rate"] and samples.shape == (truth["audio_samples"], 1)
        s = synchronize(detect_audio_claps(samples, rate), detect_motion_claps(primary),
                        take=truth["take_id"])
        assert s.verdict == "good"
        assert abs(s.offset_s - truth["offset_s"]) <= OFFSET_TOL_S
        assert abs(s.drift_ppm - truth["drift_ppm"]) <= DRIFT_TOL_PPM
        np.testing.assert_allclose(s.motion_claps_s, truth["claps_motion_s"], atol=0.002)


def test_palm_distance_closes_at_claps(takes: list[synth.GeneratedTake]) -> None:
    r = takes[0]
    d = palm_distance(r.motions["primary"])
    assert d.shape == (r.motions["primary"].n_frames,)
    frames = np.rint(np.array(r.truth.claps_motion_s) * 25).astype(int)
    assert np.all(d[frames] < 0.06)
    assert np.median(d) > 0.2


# ---------------------------------------------------------------------------------------------
# motion claps on our own curves
# ---------------------------------------------------------------------------------------------
def test_clap_minima_parabolic_subframe() -> None:
    period = 0.04
    t = np.arange(300) * period
    truth = np.array([1.013, 1.517, 2.031, 8.0, 8.49, 8.97])
    d = np.full_like(t, 0.3)
    for c in truth:  # parabolic dips: exact for the 3-point interpolation
        d = np.minimum(d, 0.03 + 4.0 * (t - c) ** 2)
    np.testing.assert_allclose(clap_minima(d, period), truth, atol=1e-9)


def test_clap_minima_thresholds_and_nan() -> None:
    period = 0.04
    t = np.arange(200) * period
    d = 0.3 - 0.25 * np.exp(-((t - 2.0) / 0.1) ** 2)  # a clap: 5 cm
    d = np.minimum(d, 0.3 - 0.1 * np.exp(-((t - 5.0) / 0.1) ** 2))  # hands near, not touching
    d[100:103] = np.nan  # tracking lost
    found = clap_minima(d, period)
    assert found.shape == (1,) and found[0] == pytest.approx(2.0, abs=0.002)
    assert clap_minima(d, period, max_distance_m=0.25).shape == (2,)
    assert clap_minima(np.zeros(2), period).size == 0
    with pytest.raises(ValueError):
        clap_minima(d, 0.0)


# ---------------------------------------------------------------------------------------------
# triplets and matching on clap times
# ---------------------------------------------------------------------------------------------
START = np.array([2.0, 2.47, 2.98])
END = np.array([50.0, 50.55, 51.03])


def _audio(motion: np.ndarray, offset: float, drift_ppm: float) -> np.ndarray:
    return offset + (1 + drift_ppm * 1e-6) * motion


def test_exact_fit() -> None:
    m = np.concatenate([START, END])
    s = synchronize(_audio(m, 1.234, 35.0), m, take="T")
    assert s.verdict == "good"
    assert s.offset_s == pytest.approx(1.234, abs=1e-9)
    assert s.drift_ppm == pytest.approx(35.0, abs=1e-6)
    np.testing.assert_allclose(s.residuals_s, 0.0, atol=1e-9)
    assert s.take == "T" and s.triplets_audio.shape == (2, 3)


def test_mapping_helpers_roundtrip() -> None:
    m = np.concatenate([START, END])
    s = synchronize(_audio(m, 0.8, -60.0), m)
    t = np.linspace(0, 60, 7)
    np.testing.assert_allclose(audio_to_motion_time(motion_to_audio_time(t, s), s), t, atol=1e-12)
    np.testing.assert_allclose(s.motion_to_audio(t), 0.8 + (1 - 60e-6) * t, atol=1e-9)
    info = s.to_info()
    np.testing.assert_allclose(audio_to_motion_time(s.motion_to_audio(t), info), t, atol=1e-8)
    np.testing.assert_allclose(motion_to_audio_time(t, (0.8, -60e-6)), s.motion_to_audio(t), atol=1e-9)


def test_extra_events_are_ignored() -> None:
    m = np.concatenate([START, [10.0, 20.0, 20.2, 33.3], END])  # hands near in the activity
    a = np.concatenate([_audio(np.concatenate([START, END]), 2.0, 20.0), [15.0, 40.0, 44.4]])
    s = synchronize(a, m)
    assert s.verdict == "good" and s.offset_s == pytest.approx(2.0, abs=1e-6)


def test_residual_verdicts() -> None:
    m = np.concatenate([START, END])
    a = _audio(m, 1.0, 0.0)
    for jitter, verdict in ((0.004, "good"), (0.014, "fair"), (0.03, "poor")):
        s = synchronize(a + jitter * np.array([1, 0, -1, -1, 0, 1]), m)
        assert s.verdict == verdict, (jitter, s.residuals_s)
    assert any("exceeds" in n for n in s.notes)


def test_one_triplet_gives_offset_only() -> None:
    m = np.concatenate([START, END])
    a = _audio(END, 1.5, 0.0)  # the audio started after the first claps
    s = synchronize(a, m, take="late-audio")
    assert s.verdict == "offset-only" and not s.has_drift and s.drift == 0.0
    assert s.offset_s == pytest.approx(1.5, abs=1e-9)
    assert any("offset only" in n for n in s.notes)
    info = s.to_info()
    assert info.drift_ppm is None and info.n_claps == 3 and info.verdict == "offset-only"


def test_one_triplet_that_fits_both_is_refused() -> None:
    m = np.concatenate([START, START + 40.0])  # both triplets have the same shape
    with pytest.raises(SyncError, match="ambiguous") as ei:
        synchronize(_audio(START + 40.0, 1.0, 0.0), m, take="P01-P02_x")
    assert ei.value.take == "P01-P02_x" and isinstance(ei.value, HandsDataError)


@pytest.mark.parametrize(
    ("audio", "motion", "message"),
    [
        (np.zeros(0), np.concatenate([START, END]), "no clap triplet in the audio"),
        (np.concatenate([START, END]), np.array([1.0, 2.0]), "no clap triplet in the motion"),
        # four regular claps: which three are meant is unknowable
        (np.concatenate([START, [3.5]]), START, "no clap triplet in the audio"),
        # out of pattern: 0.3 s then 0.9 s
        (np.array([2.0, 2.3, 3.2]), START, "no clap triplet in the audio"),
        # a clap missing at both ends
        (np.concatenate([START[:2], END[1:]]), np.concatenate([START, END]), "no clap triplet"),
        # the shapes differ by far more than the tolerance
        (np.array([2.0, 2.3, 2.6]), np.array([2.0, 2.9, 3.8]), "no audio triplet has the shape"),
    ],
)
def test_refusals(audio: np.ndarray, motion: np.ndarray, message: str) -> None:
    with pytest.raises(SyncError, match=message):
        synchronize(audio, motion, take="t")


def test_inconsistent_triplets_are_refused() -> None:
    m = np.concatenate([START, END])
    a = np.concatenate([START + 1.0, END + 1.5])  # 0.5 s apart: no clock drifts that much
    with pytest.raises(SyncError, match="ambiguous"):
        synchronize(a, m)


def test_never_a_wrong_offset_random_patterns() -> None:
    """Random takes with claps dropped, added or moved: a result is right, or it raises."""
    rng = np.random.default_rng(123)
    results = {"good": 0, "fair": 0, "poor": 0, "offset-only": 0, "error": 0}
    for _ in range(400):
        gaps = rng.uniform(0.3, 0.9, 4)
        s0 = rng.uniform(1, 3)
        e0 = s0 + rng.uniform(20, 300)
        m = np.array([s0, s0 + gaps[0], s0 + gaps[0] + gaps[1],
                      e0, e0 + gaps[2], e0 + gaps[2] + gaps[3]])
        offset, drift = rng.uniform(-2, 5), rng.uniform(-80, 80)
        a = _audio(m, offset, drift) + rng.normal(0, 0.001, 6)  # onset jitter
        m = m + rng.normal(0, 0.002, 6)  # capture jitter
        for _ in range(rng.integers(0, 3)):  # damage
            what = rng.integers(4)
            if what == 0 and a.size:
                a = np.delete(a, rng.integers(a.size))
            elif what == 1 and m.size:
                m = np.delete(m, rng.integers(m.size))
            elif what == 2:
                a = np.append(a, rng.uniform(0, a.max() if a.size else 10))
            else:
                m = np.append(m, rng.uniform(0, m.max() if m.size else 10))
        try:
            s = synchronize(a, m)
        except SyncError:
            results["error"] += 1
            continue
        results[s.verdict] += 1
        if s.has_drift:
            assert abs(s.offset_s - offset) <= OFFSET_TOL_S, (s, offset)
        else:  # right at the matched triplet; off by the unmeasured drift elsewhere
            at = float(s.motion_claps_s.mean())
            assert abs(s.offset_s - offset) <= OFFSET_TOL_S + abs(drift) * 1e-6 * at, (s, offset)
        if s.has_drift:
            assert abs(s.drift_ppm - drift) <= 1e6 * 0.02 / (e0 - s0) + 5
    assert results["good"] > 100 and results["error"] > 20 and results["offset-only"] > 5


# ---------------------------------------------------------------------------------------------
# the guided match (clap candidates)
# ---------------------------------------------------------------------------------------------
def test_guided_recovers_a_clap_only_the_candidates_hold() -> None:
    m = np.concatenate([START, END])
    a = _audio(m, 1.3, 40.0)
    claps = np.delete(a, 4)  # the end triplet lost a clap: offset only
    assert synchronize(claps, m).verdict == "offset-only"
    cands = np.array([0.4, a[4] + 0.002, 20.0, 33.3])  # the clap, a little off, and noise
    s = synchronize(claps, m, audio_candidates_s=cands)
    assert s.verdict == "good" and s.has_drift
    assert abs(s.offset_s - 1.3) < 1e-3 and abs(s.drift_ppm - 40.0) < 60.0
    assert "guided" in s.notes[0] and "1 of the 6 claps are candidates" in s.notes[0]
    np.testing.assert_allclose(s.audio_claps_s, np.sort(np.append(claps, a[4] + 0.002)))


def test_guided_sees_past_a_false_clap_beside_a_triplet() -> None:
    m = np.concatenate([START, END])
    a = _audio(m, 0.7, -30.0)
    claps = np.sort(np.append(a, a[2] + 0.6))  # a false clap 0.6 s after the start triplet
    assert synchronize(claps, m).verdict == "offset-only"  # its isolation is gone
    s = synchronize(claps, m, audio_candidates_s=np.zeros(0))
    assert s.verdict == "good" and abs(s.offset_s - 0.7) < 1e-6
    assert "0 of the 6 claps are candidates" in s.notes[0]


def test_guided_fits_five_claps_when_one_is_lost_everywhere() -> None:
    m = np.concatenate([START, END])
    a = _audio(m, 1.1, -25.0)
    lost = np.delete(a, 3)  # the first end clap: in neither list
    s = synchronize(lost[[0, 1, 3, 4]], m, audio_candidates_s=np.array([lost[2], 30.0]))
    assert s.verdict == "good" and s.n_claps == 5 and s.has_drift
    assert abs(s.offset_s - 1.1) < 1e-6 and abs(s.drift_ppm + 25.0) < 1e-3
    assert f"no audio clap for the motion clap at {END[0]:.3f} s" in s.notes[1]
    np.testing.assert_allclose(s.motion_claps_s, np.delete(m, 3))
    assert s.to_info().n_claps == 5


def test_guided_five_claps_never_shifted_by_a_gap() -> None:
    """Even gaps at the end: the two claps left also have the gap of the lost clap and the
    next one; only the pairing that agrees with the start triplet's offset is used."""
    m = np.array([2.0, 2.5, 3.0, 50.0, 50.5, 51.0])
    a = _audio(m, 0.8, 0.0)
    s = synchronize(a[[0, 1, 2]], m, audio_candidates_s=a[[4, 5]], isolation_s=0.4)
    assert s.n_claps == 5 and abs(s.offset_s - 0.8) < 1e-9 and abs(s.drift_ppm) < 1e-6
    assert "50.000 s" in s.notes[1]


def test_guided_needs_a_start_and_an_end() -> None:
    m = np.concatenate([START, END])
    a = _audio(m, 0.7, 0.0)
    claps = a[:3]
    s = synchronize(claps, m, audio_candidates_s=np.array([a[3], 44.0]))  # one end clap only
    assert s.verdict == "offset-only" and not any("guided" in n for n in s.notes)
    with pytest.raises(SyncError, match="nor do the audio's clap candidates"):
        synchronize(a[:2], m, audio_candidates_s=np.array([a[3], a[4]]))


def test_guided_refuses_four_regular_claps() -> None:
    """Among the candidates a fourth clap with the same gap before each triplet: which three
    are meant is unknowable, so the guided match refuses (as the claps alone would)."""
    g = 0.5
    m = np.array([2.0, 2.5, 3.0, 50.0, 50.5, 51.0])
    a = _audio(m, 1.0, 0.0)
    claps = a[[1, 2, 4, 5]]  # the first clap of each triplet only among the candidates
    cands = np.array([a[0] - g, a[0], a[3] - g, a[3]])
    with pytest.raises(SyncError, match="ambiguous: guided"):
        synchronize(claps, m, audio_candidates_s=cands)
    with pytest.raises(SyncError, match="no clap triplet in the audio"):
        synchronize(np.sort(np.concatenate([claps, cands])), m)
    s = synchronize(claps, m, audio_candidates_s=cands[[1, 3]])  # without the fourth claps
    assert s.verdict == "good" and abs(s.offset_s - 1.0) < 1e-9


def test_guided_disagreeing_with_the_claps_refuses() -> None:
    m = np.concatenate([START, END])
    claps = _audio(m[:3], 1.0, 0.0)  # one isolated triplet: offset 1.0
    cands = _audio(m, 1.2, 0.0)  # candidates that say 1.2 at both ends
    with pytest.raises(SyncError, match="ambiguous: the claps' one triplet"):
        synchronize(claps, m, audio_candidates_s=cands)


def test_guided_gives_up_on_a_click_track() -> None:
    """Candidates every 20 ms (a click track, a rattle): thousands of guided matches; the
    search stops and the claps' own refusal stands (quickly, not after a quadratic search)."""
    m = np.concatenate([START, END])
    a = _audio(m, 1.0, 0.0)
    clicks = np.arange(0.0, 60.0, 0.02)
    with pytest.raises(SyncError, match="nor do the audio's clap candidates"):
        synchronize(a[:2], m, audio_candidates_s=clicks)


def test_guided_tolerance_must_be_positive() -> None:
    m = np.concatenate([START, END])
    with pytest.raises(ValueError, match="guided_tolerance_s"):
        synchronize(_audio(m, 1.0, 0.0), m, guided_tolerance_s=0.0)


def test_guided_never_a_wrong_offset_random_patterns() -> None:
    """Claps dropped, added or moved, and candidates holding some of the lost claps among
    random false ones: a result is right, or it raises."""
    rng = np.random.default_rng(321)
    results = {"good": 0, "fair": 0, "poor": 0, "offset-only": 0, "error": 0, "guided": 0,
               "5 claps": 0}
    for _ in range(400):
        gaps = rng.uniform(0.3, 0.9, 2)
        gaps = np.concatenate([gaps, gaps * rng.uniform(0.8, 1.25, 2)])[[0, 2, 1, 3]]
        s0 = rng.uniform(1, 3)
        e0 = s0 + rng.uniform(20, 300)
        m = np.array([s0, s0 + gaps[0], s0 + gaps[0] + gaps[1],
                      e0, e0 + gaps[2], e0 + gaps[2] + gaps[3]])
        offset, drift = rng.uniform(-2, 5), rng.uniform(-80, 80)
        a = _audio(m, offset, drift) + rng.normal(0, 0.001, 6)
        m = m + rng.normal(0, 0.002, 6)
        lost = rng.random(6) < 0.25
        claps = a[~lost]
        kept = lost & (rng.random(6) < 0.7)  # the candidates hold most of the lost claps
        cands = [a[kept] + rng.normal(0, 0.002, int(kept.sum()))]
        span = float(a.max()) + 2
        cands.append(rng.uniform(0, span, rng.integers(0, 30)))  # false candidates
        if rng.random() < 0.3:  # a false clap among the claps, near a triplet
            claps = np.append(claps, a[rng.integers(6)] + rng.choice([-1, 1]) * rng.uniform(0.2, 0.9))
        try:
            s = synchronize(claps, m, audio_candidates_s=np.concatenate(cands))
        except SyncError:
            results["error"] += 1
            continue
        results[s.verdict] += 1
        results["guided"] += any("guided" in n for n in s.notes)
        results["5 claps"] += s.n_claps == 5
        if s.has_drift:  # 5 claps (jitter 2 ms on each) fix the offset less well than 6
            assert abs(s.offset_s - offset) <= (OFFSET_TOL_S if s.n_claps == 6 else 0.008), s
            assert abs(s.drift_ppm - drift) <= 1e6 * 0.02 / (e0 - s0) + 5
        else:
            at = float(s.motion_claps_s.mean())
            assert abs(s.offset_s - offset) <= OFFSET_TOL_S + abs(drift) * 1e-6 * at, (s, offset)
    assert results["guided"] > 200 and results["good"] > 300 and results["5 claps"] > 50, results
    assert results["error"] > 5, results


def test_find_triplets_and_merge() -> None:
    t = np.array([1.0, 1.5, 2.0, 10.0, 20.0, 20.4, 20.8, 21.2])
    np.testing.assert_array_equal(find_triplets(t), [[0, 1, 2]])
    np.testing.assert_array_equal(find_triplets(t, isolation_s=0.3), [[0, 1, 2], [4, 5, 6], [5, 6, 7]])
    merged = merge_clap_times([1.0, 2.0], [1.02, 3.0])
    np.testing.assert_allclose(merged, [1.01, 2.0, 3.0])


def test_sync_result_rejects_nan() -> None:
    with pytest.raises(SyncError, match="NaN"):
        synchronize(np.array([1.0, np.nan]), START)


# ---------------------------------------------------------------------------------------------
# real claps
# ---------------------------------------------------------------------------------------------
class RealTake(NamedTuple):
    """A take's audio track of real claps and the clap times that belong to it."""

    samples: np.ndarray  # (n,) float32 at RATE, peak 0.5
    motion_claps_s: np.ndarray  # (6,) motion clock, with 3 ms capture jitter
    audio_claps_s: np.ndarray  # the onsets placed in the audio (audio clock), true to a sample


def real_take(rng: np.random.Generator, *, offset: float, drift_ppm: float, duration_s: float,
              snr_db: float, drop: int | None = None, extra: float | None = None) -> RealTake:
    """Real claps (start and end triplets, 0.35-0.65 s apart, the second gap 0.8-1.25 x the first) in speech-like noise
    at ``snr_db`` (as ``tests/test_audio.py`` defines it) over a track of ``duration_s``; clap
    ``drop`` left out, one ``extra`` clap that long after the last."""
    clips = corpus_claps()
    gaps = rng.uniform(0.35, 0.65, 4)
    gaps[1::2] = gaps[::2] * rng.uniform(0.8, 1.25, 2)  # a person claps evenly, give or take
    m = np.array([1.5, 1.5 + gaps[0], 1.5 + gaps[0] + gaps[1]])
    e0 = duration_s - offset - 3.0
    m = np.concatenate([m, [e0, e0 + gaps[2], e0 + gaps[2] + gaps[3]]])
    a_true = _audio(m, offset, drift_ppm)
    if extra is not None:  # one more clap, after the last one (audio seconds)
        a_true = np.append(a_true, a_true[-1] + extra)
    x = np.zeros(int(duration_s * RATE))
    placed = []
    for k, t in enumerate(a_true):
        if k == drop:
            continue
        _, seg, on = clips[rng.integers(len(clips))]
        placed.append(place(x, seg, on, t, RATE))
    x += 10 ** (-snr_db / 20) * speech_like(x.shape[0], rng)
    return RealTake((0.5 * x / np.abs(x).max()).astype(np.float32), m + rng.normal(0, 0.003, 6),
                    np.asarray(placed))


@pytest.mark.slow
@pytest.mark.parametrize("snr_db", [20, 12])
def test_real_claps_sync(snr_db: float) -> None:
    rng = np.random.default_rng([21, int(snr_db)])
    x, m, _ = real_take(rng, offset=1.7, drift_ppm=-45.0, duration_s=90.0, snr_db=snr_db)
    s = synchronize(detect_audio_claps(x, RATE), m, take="real")
    assert s.verdict in ("good", "fair")
    assert abs(s.offset_s - 1.7) <= OFFSET_TOL_S
    assert abs(s.drift_ppm + 45.0) <= 60.0  # 3 ms capture jitter over 85 s


def test_real_claps_missing_clap_never_wrong() -> None:
    rng = np.random.default_rng(22)
    x, m, _ = real_take(rng, offset=2.2, drift_ppm=30.0, duration_s=60.0, snr_db=20, drop=4)
    try:
        s = synchronize(detect_audio_claps(x, RATE), m, take="real-missing")
    except SyncError as e:
        assert "triplet" in e.reason or "ambiguous" in e.reason
    else:
        assert s.verdict == "offset-only"
        assert abs(s.offset_s - 2.2) <= OFFSET_TOL_S


@pytest.mark.slow
def test_real_claps_in_loud_speech_guided_sync() -> None:
    """Protocol takes in speech-like noise at 6 dB, synchronised as ``convert`` does (clap
    windows, claps and candidates): every result is right or refused and uses true claps only,
    and the guided match gives more syncs with drift than the claps alone (seeded; see
    ``benchmarks/bench_claps.py --protocol`` for 40 takes per SNR)."""
    plain = {"good": 0, "offset-only": 0, "refused": 0}
    guided = dict(plain)
    for k in range(8):
        rng = np.random.default_rng([31, k])
        off, drift = rng.uniform(0.5, 1.4), rng.uniform(-80.0, 80.0)
        x, m, truth = real_take(rng, offset=off, drift_ppm=drift, duration_s=40.0, snr_db=6.0)
        windows = clap_windows(40.0, m)
        found = find_claps((x, RATE), windows_s=windows)
        np.testing.assert_array_equal(found.claps, detect_audio_claps(x, RATE, windows_s=windows))
        for tally, cands in ((plain, None), (guided, found.candidates)):
            try:
                s = synchronize(found.claps, m, clap_windows_s=windows, audio_duration_s=40.0,
                                audio_candidates_s=cands)
            except SyncError:
                tally["refused"] += 1
                continue
            assert s.verdict in ("good", "offset-only")
            tally[s.verdict] += 1
            assert abs(s.offset_s - off) <= 0.01  # 3 ms motion jitter on each clap
            # every clap a sync uses is a true one
            assert np.abs(s.audio_claps_s[:, None] - truth[None, :]).min(axis=1).max() <= 0.005
    assert guided["good"] >= 7 and guided["good"] > plain["good"], (plain, guided)


def test_real_claps_damaged_track_refused() -> None:
    """A clap missing at the start and a fourth clap at the end: no triplet is left."""
    rng = np.random.default_rng(23)
    x, m, _ = real_take(rng, offset=0.9, drift_ppm=-20.0, duration_s=40.0, snr_db=30, drop=1,
                      extra=0.5)
    a = detect_audio_claps(x, RATE)
    assert a.size == 6  # 2 + 4 claps found, none invented
    with pytest.raises(SyncError, match="no clap triplet in the audio"):
        synchronize(a, m, take="damaged")


def test_sync_result_is_a_dataclass() -> None:
    m = np.concatenate([START, END])
    s = synchronize(_audio(m, 1.0, 0.0), m)
    assert isinstance(s, SyncResult) and s.rms_residual_s == pytest.approx(0.0, abs=1e-9)


# ---------------------------------------------------------------------------------------------
# clap windows: the audio is searched only at the start and the end
# ---------------------------------------------------------------------------------------------
def test_clap_windows_layout() -> None:
    assert clap_windows(300.0) == ((0.0, 15.0), (285.0, 300.0))
    assert DEFAULT_CLAP_WINDOW_S == 15.0
    assert clap_windows(300.0, clap_window_s=45.0) == ((0.0, 45.0), (255.0, 300.0))
    assert clap_windows(300.0, clap_window_s=None) == ((0.0, 300.0),)
    assert clap_windows(25.0) == ((0.0, 25.0),)  # both windows together cover a short track
    assert clap_windows(30.0) == ((0.0, 30.0),)
    # motion triplets widen the windows to every audio time their claps can have
    m = np.concatenate([START + 10.0, [100.0], 150.0 + START, END + 200.0])
    w = clap_windows(300.0, m, max_offset_s=4.0, max_drift_ppm=0.0, isolation_s=1.0,
                     margin_s=0.5)
    np.testing.assert_allclose(w, [(0.0, 18.48), (146.5, 158.48), (244.5, 256.53), (285.0, 300.0)])
    # ... by the drift too, and the single clap at 100 s makes no window
    w = clap_windows(300.0, m, max_offset_s=4.0, max_drift_ppm=1000.0)
    assert w[2][0] == pytest.approx(250.0 * 0.999 - 5.5) and w[2][1] == pytest.approx(251.03 * 1.001 + 5.5)
    # default: +-10 s of offset; a triplet near an end merges into that end's window
    w = clap_windows(60.0, np.concatenate([START, END]))
    assert w[0] == (0.0, 15.0)  # the start triplet's window lies within the first 15 s
    assert clap_windows(60.0, START + 5.0)[0] == (0.0, pytest.approx(7.98 * 1.001 + 11.5))
    assert w[1] == (pytest.approx(50.0 * 0.999 - 11.5), 60.0)
    for bad in ({"clap_window_s": 0.0}, {"max_offset_s": -1.0}):
        with pytest.raises(ValueError):
            clap_windows(60.0, **bad)
    with pytest.raises(ValueError):
        clap_windows(0.0)


def test_synchronize_in_windows_like_the_whole_track() -> None:
    m = np.concatenate([START, END])
    a = _audio(m, 1.5, 40.0)
    ref = synchronize(a, m)
    for windows in ([(0.0, 60.0)], [(-1.0, 100.0)], [(0.0, 30.0), (20.0, 60.0)]):
        s = synchronize(a, m, clap_windows_s=windows, audio_duration_s=60.0)
        assert s.offset_s == ref.offset_s and s.drift == ref.drift and s.notes == ref.notes
    s = synchronize(a, m, clap_windows_s=[(0.0, 10.0), (45.0, 60.0)], audio_duration_s=60.0)
    assert s.offset_s == pytest.approx(ref.offset_s, abs=1e-12) and s.verdict == "good"


def test_synchronize_drops_triplets_at_an_inner_window_edge() -> None:
    """A triplet within isolation_s of a window's inner edge may have a fourth clap outside
    the window: it is not used (here the end triplet is 0.5 s after the window's start)."""
    m = np.concatenate([START, END])
    a = _audio(m, 1.0, 0.0)  # end claps at 51.0, 51.55, 52.03
    s = synchronize(a, m, clap_windows_s=[(0.0, 10.0), (50.5, 60.0)], audio_duration_s=60.0)
    assert s.verdict == "offset-only" and s.offset_s == pytest.approx(1.0)
    # the start of the track and its end are no inner edges (without audio_duration_s the
    # track ends where the last window does)
    early = _audio(m, -1.5, 0.0)  # claps at 0.5 ... 1.48 s and 48.5 ... 49.53 s
    s = synchronize(early, m, clap_windows_s=[(0.0, 3.0), (45.0, 50.0)])
    assert s.verdict == "good"
    s = synchronize(early, m, clap_windows_s=[(0.0, 3.0), (45.0, 50.0)], audio_duration_s=60.0)
    assert s.verdict == "offset-only"  # 50 s is an inner edge of a 60 s track
    with pytest.raises(SyncError, match=r"no clap triplet in the audio.*1 audio triplets too "
                                        r"near.*searched for claps only in 2\.5-20\.0 s"):
        synchronize(a[:3], START, clap_windows_s=[(2.5, 20.0)], audio_duration_s=60.0)


@pytest.fixture(scope="module")
def session_takes(session: Path) -> list:
    from hands_data.pipeline.discovery import discover

    return discover(session)


@pytest.mark.slow
def test_windows_find_the_whole_tracks_claps_on_a_session(session: Path) -> None:
    """On the written synthetic takes (40-55 s) the default windows are a start and an end
    window; they give exactly the whole track's claps and sync."""
    from hands_data.io.bvh import read_bvh
    for d in sorted(p.parent for p in session.rglob("truth.json")):
        wav = d / "audio.wav"
        samples, rate = read_audio(wav)
        motion = detect_motion_claps(read_bvh(d / "primary.bvh"))
        whole = detect_audio_claps(samples, rate)
        info = audio_info(wav)
        w = clap_windows(info.duration_s, motion)
        assert len(w) == 2 and w[0][1] < w[1][0], w  # two windows, audio between them unread
        aw = read_audio_windows(wav, w, mono=True)
        found = detect_audio_claps_windows(aw)
        # the same claps, at the same times (to float rounding: 1e-14 s)
        np.testing.assert_allclose(found, whole, rtol=0, atol=1e-9)
        np.testing.assert_allclose(detect_audio_claps(samples, rate, windows_s=w), whole,
                                   rtol=0, atol=1e-9)
        s = synchronize(found, motion, clap_windows_s=w, audio_duration_s=info.duration_s)
        ref = synchronize(whole, motion)
        assert s.verdict == ref.verdict == "good"
        assert s.offset_s == pytest.approx(ref.offset_s, abs=1e-9)
        assert s.drift == pytest.approx(ref.drift, abs=1e-9)


@pytest.mark.slow
def test_assemble_take_syncs_the_same_with_and_without_the_whole_audio(session_takes) -> None:
    from hands_data.pipeline.assembly import assemble_take

    for source in session_takes:
        windowed = assemble_take(source)
        full = assemble_take(source, keep_audio=True)
        assert windowed.take.sync_status == full.take.sync_status == "synced"
        assert windowed.take.sync == full.take.sync
        assert windowed.audio is None and full.audio is not None


def _padded(r: synth.GeneratedTake, before_s: float, after_s: float, seed: int) -> np.ndarray:
    """The take's audio (float32) with quiet noise added before and after it: the audio clock
    offset grows by ``before_s``."""
    rng = np.random.default_rng(seed)
    rate = r.truth.audio_rate
    x = r.audio.astype(np.float32) / 32768.0
    pad = [(0.002 * rng.standard_normal(int(t * rate))).astype(np.float32)
           for t in (before_s, after_s)]
    return np.concatenate([pad[0], x, pad[1]])


def _windowed_sync(x: np.ndarray, rate: int, motion: np.ndarray, take: str) -> SyncResult:
    w = clap_windows(x.shape[0] / rate, motion)
    return synchronize(detect_audio_claps(x, rate, windows_s=w), motion, take=take,
                       clap_windows_s=w, audio_duration_s=x.shape[0] / rate)


def test_claps_outside_the_windows_are_refused_naming_them(takes: list[synth.GeneratedTake]) -> None:
    r = takes[0]
    rate = r.truth.audio_rate
    x = _padded(r, 60.0, 60.0, seed=1)  # offset ~61 s; 60 s of noise after the end claps
    motion = detect_motion_claps(r.motions["primary"])
    with pytest.raises(SyncError, match=r"no clap triplet in the audio.*searched for claps only "
                                        r"in 0\.0-\d+\.\d s and \d+\.\d-\d+\.\d s and "
                                        r"\d+\.\d-\d+\.\d s of its \d+\.\d s.*clap_window_s=None"):
        _windowed_sync(x, rate, motion, r.take_id)
    # the whole track still finds them
    s = synchronize(detect_audio_claps(x, rate), motion)
    assert s.verdict == "good" and abs(s.offset_s - (r.truth.offset_s + 60.0)) <= OFFSET_TOL_S


def test_windowed_sync_is_right_or_refuses(takes: list[synth.GeneratedTake]) -> None:
    """Audio started up to 40 s before the motion: within the windows' +-10 s of offset the
    sync is the whole track's; beyond, it is right (offset-only on the end claps) or raises."""
    outcomes = []
    for k, before in enumerate((0.0, 4.0, 7.0, 12.0, 25.0, 40.0)):
        r = takes[k % len(takes)]
        rate = r.truth.audio_rate
        x = _padded(r, before, 0.0, seed=k)
        motion = detect_motion_claps(r.motions["primary"])
        truth = r.truth.offset_s + before
        try:
            s = _windowed_sync(x, rate, motion, r.take_id)
        except SyncError as e:
            assert before + r.truth.offset_s > 10.0, e
            assert "searched for claps only in" in e.reason
            outcomes.append("refused")
            continue
        if before + r.truth.offset_s <= 10.0:
            assert s.verdict == "good"
        at = float(s.motion_claps_s.mean())
        assert abs(s.offset_s - truth) <= OFFSET_TOL_S + 80e-6 * at, (before, s)
        outcomes.append(s.verdict)
    assert outcomes[:3] == ["good"] * 3, outcomes


def test_a_take_full_of_triplets_is_refused_quickly() -> None:
    """Regular triplets every 3.5 s on both clocks (a rhythm, not the protocol): the number of
    matches is bounded before the quadratic pairing (400 s took 20 s and more)."""
    base = np.arange(0.0, 400.0, 3.5)
    m = np.sort(np.concatenate([base, base + 0.5, base + 1.0]))
    with pytest.raises(SyncError, match=r"audio triplets have the shape of a motion triplet \(more than 200\)"):
        synchronize(m + 2.0, m)
