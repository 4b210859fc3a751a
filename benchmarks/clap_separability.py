"""Analysis: how far can *any* rule on local energy features tell claps from speech-like noise?

Not a benchmark of the detector: an estimate of the ceiling for the per-clap requirement at
6 dB. Tracks as ``tests/test_audio.py`` builds them (``corpus_track``: real corpus claps
0.3-1.0 s apart in its speech-like noise), but with the claps and the noise kept apart, so
every onset-strength peak can be labelled: a clap (within 2.5 frames of a true onset) or
noise (where the claps' own sound is 10 dB below the noise; peaks in the claps' own tails,
echoes and clicks are left out: the detector's neighbour stage handles those). Each peak gets
87 features: per band (11 bands, the total, above 2.2 kHz, 1-2.2 kHz) the level of its first
10 ms over the median of 5-65 ms before, 2.5-15 ms before, 20-80 ms after, 80-150 ms after,
7.5-20 ms after and the whole track, plus the prominence over +-1 s and two onset strengths.
Two classifiers are trained on held-out seeds ``[123, k, snr]`` (12 tracks at each of 12, 9,
6 dB) and tested on the benchmark's 6 dB tracks ``[99, k, 6]`` (20 tracks): a logistic
regression and gradient-boosted trees. It prints, for the test tracks, the claps found with
the threshold that leaves no false peak on the training tracks, and with the test's own best
threshold (no false peak on the test tracks: an optimistic bound).

Needs scikit-learn, which is not a dependency of hands-data (``pip install scikit-learn``)::

    .venv/bin/python benchmarks/clap_separability.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy import ndimage

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hands_data.sync.audio_claps import _band_edges, _band_powers  # noqa: E402
from tests.test_audio import RATE, corpus_claps, place, speech_like  # noqa: E402

HOP = round(0.0025 * RATE)
EDGES = _band_edges(RATE, 2 * HOP, 300.0, 16000.0, 12)


def parts(rng: np.random.Generator, snr_db: float, duration_s: float = 24.0):
    """``corpus_track``'s claps and noise, apart: (claps, noise, onsets)."""
    clips = corpus_claps()
    n = int(duration_s * RATE)
    x = np.zeros(n)
    onsets, t = [], 1.0
    while t < duration_s - 1.0:
        onsets.append(t)
        t += rng.uniform(0.3, 1.0)
    truth = []
    for t in onsets:
        _, seg, on = clips[rng.integers(len(clips))]
        truth.append(place(x, seg, on, t, RATE))
    return x, speech_like(n, rng) * 10 ** (-snr_db / 20), np.asarray(truth)


def powers(x: np.ndarray) -> np.ndarray:
    return _band_powers(np.asarray(x, np.float32), HOP, EDGES).astype(np.float64)


def _median(p: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """Per column, the median of rows ``t + lo .. t + hi - 1`` for every row ``t``."""
    w = hi - lo
    med = ndimage.median_filter(p, size=(w, 1), mode="nearest")
    return med[np.clip(np.arange(p.shape[0]) + lo + w // 2, 0, p.shape[0] - 1)]


def features(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    db = lambda v: 10 * np.log10(np.maximum(v, 1e-20))  # noqa: E731
    total = p.sum(1)
    cols = np.concatenate([p, total[:, None], p[:, 6:].sum(1, keepdims=True),
                           p[:, 3:6].sum(1, keepdims=True)], 1)
    ev = ndimage.maximum_filter1d(cols, 4, axis=0, origin=-2)
    refs = [_median(cols, -26, -2), _median(cols, -6, -1), _median(cols, 8, 32),
            _median(cols, 32, 60), _median(cols, 3, 8), np.median(cols, 0)[None, :]]
    lev = db(total)
    prom = lev - ndimage.percentile_filter(lev, 90, size=801, mode="nearest")
    cs = np.cumsum(np.vstack([np.zeros((1, p.shape[1])), p]), 0)
    k = np.arange(p.shape[0])
    hi = np.clip(k - 1, 0, p.shape[0])
    lo = np.clip(hi - 12, 0, p.shape[0])
    ref = np.maximum((cs[hi] - cs[lo]) / np.maximum(hi - lo, 1)[:, None], np.median(p, 0))
    rise = np.clip(db(p / ref), 0, 40)
    top4 = np.sort(rise, 1)[:, -4:].mean(1)
    x = np.concatenate([db(ev / r) for r in refs] + [prom[:, None], top4[:, None],
                                                    rise.mean(1)[:, None]], 1)
    return x, top4


def dataset(seeds: list[list[int]]) -> tuple[np.ndarray, np.ndarray, int, int]:
    xs, ys, missing, total = [], [], 0, 0
    for seed in seeds:
        claps, noise, truth = parts(np.random.default_rng(seed), seed[2])
        x, top4 = features(powers(claps + noise))
        cand = np.flatnonzero((top4 == ndimage.maximum_filter1d(top4, 13)) & (top4 >= 2.0))
        fr = truth * RATE / HOP
        dist = np.abs(cand[:, None] - fr[None, :])
        pc, pn = powers(claps).sum(1), powers(noise).sum(1)
        quiet = ndimage.maximum_filter1d(pc, 9) < 0.1 * ndimage.minimum_filter1d(pn, 9)
        label = np.where(dist.min(1) <= 2.5, 1, np.where(quiet[cand], 0, -1))
        missing += int((dist.min(0) > 2.5).sum())
        total += truth.size
        xs.append(x[cand[label >= 0]])
        ys.append(label[label >= 0])
    return np.concatenate(xs), np.concatenate(ys), missing, total


def main() -> None:
    try:
        from sklearn.ensemble import HistGradientBoostingClassifier
        from sklearn.linear_model import LogisticRegression
        from sklearn.preprocessing import StandardScaler
    except ImportError:
        sys.exit("needs scikit-learn (pip install scikit-learn); not a hands-data dependency")
    xtr, ytr, _, _ = dataset([[123, k, s] for s in (12, 9, 6) for k in range(12)])
    xte, yte, missing, total = dataset([[99, k, 6] for k in range(20)])
    print(f"training: {int(ytr.sum())} clap peaks, {int((ytr == 0).sum())} noise peaks; "
          f"test (6 dB): {int(yte.sum())} clap peaks, {int((yte == 0).sum())} noise peaks; "
          f"{missing} of {total} test claps make no peak at all")
    sc = StandardScaler().fit(xtr)
    for name, clf in (("logistic regression", LogisticRegression(C=1.0, max_iter=5000)),
                      ("gradient-boosted trees", HistGradientBoostingClassifier(
                          max_iter=300, learning_rate=0.05, random_state=0))):
        clf.fit(sc.transform(xtr), ytr)
        ptr = clf.predict_proba(sc.transform(xtr))[:, 1]
        pte = clf.predict_proba(sc.transform(xte))[:, 1]
        pos, neg = pte[yte == 1], pte[yte == 0]
        thr = ptr[ytr == 0].max()
        print(f"{name}: threshold from training (no false peak there): "
              f"{int((pos > thr).sum())}/{total} claps, {int((neg > thr).sum())} false; "
              f"the test's own best threshold: {int((pos > neg.max()).sum())}/{total}, 0 false")


if __name__ == "__main__":
    main()
