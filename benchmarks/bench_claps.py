"""Benchmark: clap detection on real corpus claps in speech-like and white noise.

Two kinds of track, both built by the tests' own helpers:

* ``dense`` (default): the seeded 24 s stereo tracks of ``tests/test_audio.py``
  (``corpus_track``: the claps of ``../shared/corpus/audio`` 0.3-1.0 s apart, noise at a given
  SNR, as the tests define it). Per condition it prints the claps found within 5 ms, the false
  claps (detections more than 5 ms from every true onset) and the onset error range. Seeds are
  ``[9, k, snr]`` for k < 4 (the tracks of ``test_corpus_claps_in_loud_speech_characterised``)
  and ``[99, k, snr]`` for the rest, so the first four tracks of a row are the test's own.
* ``--protocol``: takes as the 3HANDS protocol records them (``tests/test_sync.py``
  ``real_take``: a clap triplet at the start and one at the end, speech-like noise all through,
  ``--seconds`` long, offset 0.5-1.4 s, drift within +-80 ppm, 3 ms motion jitter), run through
  what ``convert`` does: ``clap_windows`` -> ``detect_audio_claps(windows_s=...)`` ->
  ``synchronize``. Prints the claps found, the false claps in the windows and over the whole
  track (per hour of speech), the sync outcomes: good / fair / poor, offset-only, refused
  (``SyncError``) and wrong (offset more than 20 ms off; must be 0), and how many of the claps
  the syncs used are true claps (within 5 ms). Seeds ``[77, k, snr]``.

Both modes also run the search with its peer, the band powers of the previous release (the
same spectrum summed into bands by a 0/1 matrix product through BLAS), on the same tracks in
the same run: they print how many tracks give exactly the same claps (and, with
``--protocol``, the same clap candidates) and the time of the search with the peer over
today's (the minimum and the median over the tracks).

Usage::

    .venv/bin/python benchmarks/bench_claps.py [--tracks 20] [--snr 12 9 6] [--noise speech]
    .venv/bin/python benchmarks/bench_claps.py --protocol [--tracks 40] [--seconds 60]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scipy import fft as sp_fft  # noqa: E402
from scipy import signal  # noqa: E402

from hands_data.errors import SyncError  # noqa: E402
from hands_data.sync import (  # noqa: E402
    SENSITIVE_CLAP_PARAMS,
    audio_claps,  # noqa: E402
    clap_windows,
    detect_audio_claps,
    find_claps,
    synchronize,
)
from tests.test_audio import RATE, corpus_claps, corpus_track, match  # noqa: E402
from tests.test_sync import real_take  # noqa: E402

WRONG_S = 0.02


def _band_powers_blas(mono: np.ndarray, hop: int, edges: np.ndarray, block: int = 1024) -> np.ndarray:
    """The peer: the previous release's band powers (a 0/1 band matrix product through BLAS)."""
    n_fft = 2 * hop
    if mono.shape[0] < n_fft:
        mono = np.concatenate([mono, np.zeros(n_fft - mono.shape[0], dtype=np.float32)])
    frames = np.lib.stride_tricks.sliding_window_view(mono, n_fft)[::hop]
    window = signal.windows.hann(n_fft, sym=False).astype(np.float32)
    n_bands = edges.shape[0] - 1
    first, last = int(edges[0]), int(edges[-1])
    to_bands = np.zeros((2 * (last - first), n_bands), dtype=np.float32)
    for k in range(n_bands):
        to_bands[2 * (int(edges[k]) - first) : 2 * (int(edges[k + 1]) - first), k] = 1.0
    out = np.empty((frames.shape[0], n_bands), dtype=np.float32)
    for s in range(0, frames.shape[0], block):
        spec = sp_fft.rfft(frames[s : s + block] * window, axis=1)[:, first:last]
        pairs = spec.view(np.float32)
        np.matmul(pairs * pairs, to_bands, out=out[s : s + block])
    return out


@contextmanager
def peer() -> Iterator[None]:
    """Run the clap search with the peer's band powers."""
    ours = audio_claps._band_powers
    audio_claps._band_powers = _band_powers_blas
    try:
        yield
    finally:
        audio_claps._band_powers = ours


class Versus:
    """Today's search against the peer on each track: same results? how much faster?"""

    def __init__(self) -> None:
        self.same = self.tracks = 0
        self.ratios: list[float] = []
        self.ours_s = 0.0

    def run(self, fn: Callable[[], object]) -> object:
        t0 = time.process_time()
        got = fn()
        t_ours = time.process_time() - t0
        with peer():
            t0 = time.process_time()
            ref = fn()
            t_peer = time.process_time() - t0
        self.tracks += 1
        self.same += _equal(got, ref)
        self.ours_s += t_ours
        self.ratios.append(t_peer / max(t_ours, 1e-9))
        return got

    def line(self, what: str) -> str:
        return (f"  vs the peer: {self.same}/{self.tracks} tracks give the same {what}; CPU time "
                f"of the peer / today's: min {min(self.ratios):.2f}x, median "
                f"{statistics.median(self.ratios):.2f}x (today's {self.ours_s / self.tracks * 1e3:.0f} ms "
                f"per track)")


def _equal(a: object, b: object) -> bool:
    if isinstance(a, tuple):
        return all(_equal(x, y) for x, y in zip(a, b, strict=True))  # type: ignore[arg-type]
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


def dense(args: argparse.Namespace) -> None:
    for snr in args.snr:
        found_n = total = false_n = 0
        errs: list[float] = []
        t_det = 0.0
        vs = Versus()
        for k in range(args.tracks):
            rng = np.random.default_rng([9, k, int(snr)] if k < 4 else [99, k - 4, int(snr)])
            x, truth = corpus_track(rng, snr_db=snr, noise=args.noise)
            t0 = time.perf_counter()
            found = detect_audio_claps(x, RATE)
            t_det += time.perf_counter() - t0
            vs.run(lambda x=x: detect_audio_claps(x, RATE))
            err, extra = match(found, truth, 0.005)
            ok = np.abs(err) <= 0.005
            found_n += int(ok.sum())
            total += truth.size
            false_n += len(extra)
            errs += list(err[ok])
        lo, hi = (min(errs) * 1e3, max(errs) * 1e3) if errs else (np.nan, np.nan)
        print(f"{args.noise} {snr:4.0f} dB: found {found_n}/{total} = {found_n / total:.2%} "
              f"within 5 ms, {false_n} false, error {lo:+.1f}..{hi:+.1f} ms, "
              f"detection {t_det / args.tracks * 1e3:.0f} ms per 24 s track")
        print(vs.line("claps"))


def protocol(args: argparse.Namespace) -> None:
    d = float(args.seconds)
    for snr in args.snr:
        found_n = total = false_win = false_all = used_n = used_true = five = 0
        outcomes: Counter[str] = Counter()
        worst = 0.0
        vs = Versus()
        for k in range(args.tracks):
            rng = np.random.default_rng([77, k, int(snr)])
            off, drift = rng.uniform(0.5, 1.4), rng.uniform(-80.0, 80.0)
            x, motion, truth = real_take(rng, offset=off, drift_ppm=drift, duration_s=d, snr_db=snr)
            windows = clap_windows(d, motion)
            claps = detect_audio_claps(x, RATE, windows_s=windows)
            # what convert runs: claps and candidates in the clap windows, in one analysis
            vs.run(lambda x=x, w=windows: tuple(find_claps((x, RATE), windows_s=w)))
            err, extra = match(claps, truth, 0.005)
            found_n += int((np.abs(err) <= 0.005).sum())
            total += truth.size
            false_win += len(extra)
            false_all += len(match(detect_audio_claps(x, RATE), truth, 0.005)[1])
            cands = (detect_audio_claps(x, RATE, windows_s=windows, params=SENSITIVE_CLAP_PARAMS)
                     if args.guided else None)
            try:
                s = synchronize(claps, motion, take=f"t{k}", clap_windows_s=windows,
                                audio_duration_s=d, audio_candidates_s=cands)
            except SyncError:
                outcomes["refused"] += 1
                continue
            used_n += s.n_claps
            used_true += int((np.abs(match(truth, s.audio_claps_s, 0.005)[0]) <= 0.005).sum())
            five += s.n_claps == 5
            e = abs(s.offset_s - off)
            if e > WRONG_S:
                outcomes["WRONG"] += 1
            else:
                worst = max(worst, e)
                outcomes[s.verdict] += 1
        hours = args.tracks * d / 3600
        shown = ", ".join(f"{outcomes[key]} {key}" for key in
                          ("good", "fair", "poor", "offset-only", "refused", "WRONG"))
        print(f"speech {snr:4.0f} dB, {args.tracks} takes of {d:.0f} s: claps {found_n}/{total} "
              f"= {found_n / total:.1%} within 5 ms, {false_win} false in the clap windows, "
              f"{false_all} over whole tracks ({false_all / hours:.1f} per hour); sync: {shown}; "
              f"worst offset error of a sync {worst * 1e3:.1f} ms; the syncs used {used_n} claps, "
              f"{used_true} of them within 5 ms of a true clap ({five} syncs on 5 claps)")
        print(vs.line("claps and clap candidates"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, default=None, help="tracks per SNR (20; 40 with --protocol)")
    ap.add_argument("--snr", type=float, nargs="+", default=[12.0, 9.0, 6.0])
    ap.add_argument("--noise", choices=["speech", "white", "pink", "brown"], default="speech")
    ap.add_argument("--protocol", action="store_true", help="protocol takes, through the sync")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of a protocol take")
    ap.add_argument("--no-guided", dest="guided", action="store_false",
                    help="protocol takes: sync without the clap candidates (no guided match)")
    args = ap.parse_args()
    if args.protocol:
        if args.noise != "speech":
            ap.error("--protocol takes have speech-like noise")
        args.tracks = args.tracks or 40
        protocol(args)
    else:
        args.tracks = args.tracks or 20
        dense(args)
    names = [c[0] for c in corpus_claps()]
    print(f"({len(names)} corpus claps: {', '.join(names)})")


if __name__ == "__main__":
    main()
