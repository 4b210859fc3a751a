"""Benchmark: clap detection rates on real corpus claps in speech-like and white noise.

Builds the seeded 24 s stereo tracks of ``tests/test_audio.py`` (``corpus_track``: the claps of
``../shared/corpus/audio`` 0.3-1.0 s apart, noise at a given SNR, as the tests define it) and
runs ``detect_audio_claps`` on each. Per condition it prints the claps found within 5 ms, the
false claps (detections more than 5 ms from every true onset), and the onset error range. Usage::

    .venv/bin/python benchmarks/bench_claps.py [--tracks 20] [--snr 12 9 6] [--noise speech]

Seeds are ``[9, k, snr]`` for k < 4 (the tracks of ``test_corpus_claps_in_loud_speech_characterised``) and
``[99, k, snr]`` for the rest, so the first four tracks of a row are the test's own.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hands_data.io.audio import detect_audio_claps  # noqa: E402
from tests.test_audio import RATE, corpus_claps, corpus_track, match  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", type=int, default=20)
    ap.add_argument("--snr", type=float, nargs="+", default=[12.0, 9.0, 6.0])
    ap.add_argument("--noise", choices=["speech", "white"], default="speech")
    args = ap.parse_args()
    names = [c[0] for c in corpus_claps()]
    for snr in args.snr:
        found_n = total = false_n = 0
        errs: list[float] = []
        t_det = 0.0
        for k in range(args.tracks):
            rng = np.random.default_rng([9, k, int(snr)] if k < 4 else [99, k - 4, int(snr)])
            x, truth = corpus_track(rng, snr_db=snr, noise=args.noise)
            t0 = time.perf_counter()
            found = detect_audio_claps(x, RATE)
            t_det += time.perf_counter() - t0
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
    print(f"({len(names)} corpus claps: {', '.join(names)})")


if __name__ == "__main__":
    main()
