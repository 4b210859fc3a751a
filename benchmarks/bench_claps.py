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

Usage::

    .venv/bin/python benchmarks/bench_claps.py [--tracks 20] [--snr 12 9 6] [--noise speech]
    .venv/bin/python benchmarks/bench_claps.py --protocol [--tracks 40] [--seconds 60]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hands_data.errors import SyncError  # noqa: E402
from hands_data.sync import SENSITIVE_CLAP_PARAMS, clap_windows, detect_audio_claps, synchronize  # noqa: E402  # noqa: E402
from tests.test_audio import RATE, corpus_claps, corpus_track, match  # noqa: E402
from tests.test_sync import real_take  # noqa: E402

WRONG_S = 0.02


def dense(args: argparse.Namespace) -> None:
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


def protocol(args: argparse.Namespace) -> None:
    d = float(args.seconds)
    for snr in args.snr:
        found_n = total = false_win = false_all = used_n = used_true = five = 0
        outcomes: Counter[str] = Counter()
        worst = 0.0
        for k in range(args.tracks):
            rng = np.random.default_rng([77, k, int(snr)])
            off, drift = rng.uniform(0.5, 1.4), rng.uniform(-80.0, 80.0)
            x, motion, truth = real_take(rng, offset=off, drift_ppm=drift, duration_s=d, snr_db=snr)
            windows = clap_windows(d, motion)
            claps = detect_audio_claps(x, RATE, windows_s=windows)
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
