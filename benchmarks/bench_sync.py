"""Benchmark: what clap sync adds to the conversion of a 5-minute take, and its parts.

Makes one synthetic take with ``hands_data.synth.generate_long_take`` (both actors,
Captury-69 at 25 Hz, 48 kHz audio with its 6 claps and speech) and writes it in the documented
layout (``<pair>/<activity>/``: ``primary.bvh``, ``robot.bvh`` in millimetres, ``audio.wav``,
annotations, holder, transcript) three times:

* ``stereo/``: ``audio.wav`` rewritten as 48 kHz 16-bit **stereo** (the synth writes mono; the
  second channel is the first at 0.9 x gain), the neckband's format;
* ``mono/``: the synth's mono 16-bit ``audio.wav``;
* ``none/``: the same folder without ``audio.wav`` (no sync; the transcript is then not placed).

It then times, best of ``--repeat`` (default 5), all in the same run:

* **convert**: ``hands_data.pipeline.conversion.convert(src, out, workers=1)`` into a fresh ``out``,
  for each folder (interleaved), and for ``stereo/`` once more with
  ``hands_data.sync.DEFAULT_CLAP_WINDOW_S = None`` (the whole track searched); the overhead
  ``(with - without) / without``, and the part of it that is convert's sha256 of the audio
  file (every source file is hashed for incremental runs; not part of the sync);
* **detection**: ``detect_audio_claps`` on the whole track as 48 kHz stereo float32
  (5 minutes = 14.4 M samples per channel), and on its clap windows; ``find_claps`` (claps
  and candidates) on the clap windows;
* **sync step** as ``assemble_take`` runs it (motion claps, windows, read the windows of the
  WAV, ``find_claps``, ``synchronize``) and as it ran before (``read_audio`` of the whole WAV + detect
  on the whole track + ``synchronize``);
* **read + FK**: ``read_bvh`` of both actors + ``world_positions()``, for scale.

and prints the sync's error against the take's truth. Usage:
``.venv/bin/python benchmarks/bench_sync.py [--seconds 300] [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=300.0)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    from scipy.io import wavfile

    from hands_data import sync as sync_mod
    from hands_data import synth
    from hands_data.atomic import sha256_file
    from hands_data.io.audio import audio_info, read_audio, read_audio_windows
    from hands_data.io.bvh import read_bvh
    from hands_data.pipeline.conversion import convert
    from hands_data.sync import (
        clap_windows,
        detect_audio_claps,
        detect_motion_claps,
        find_claps,
        synchronize,
    )

    t0 = time.perf_counter()
    take = synth.generate_long_take(args.seconds, seed=1)
    print(f"generated a {args.seconds:.0f} s take ({take.truth.n_frames} frames, "
          f"{take.truth.audio_samples} audio samples) in {time.perf_counter() - t0:.1f} s")
    rate = take.truth.audio_rate
    mono16 = np.asarray(take.audio, dtype="<i2")
    stereo16 = np.stack([mono16, np.round(0.9 * mono16).astype("<i2")], axis=1)

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        folders = {}
        for name in ("stereo", "mono", "none"):
            folder = root / name / take.pair / take.activity_id
            synth.write_take(take, folder)
            folders[name] = folder
        wavfile.write(folders["stereo"] / "audio.wav", rate, stereo16)
        (folders["none"] / "audio.wav").unlink()
        wav = folders["stereo"] / "audio.wav"

        # --- conversion, with and without the audio, interleaved so drift hits all alike ---
        runs = {"none": ("none", 0), "stereo": ("stereo", 0), "mono": ("mono", 0),
                "stereo, whole track": ("stereo", 1)}
        best = dict.fromkeys(runs, float("inf"))
        status = {}
        default = sync_mod.DEFAULT_CLAP_WINDOW_S
        for i in range(args.repeat):
            for label, (name, whole) in runs.items():
                out = root / f"out-{i}"
                sync_mod.DEFAULT_CLAP_WINDOW_S = None if whole else default
                try:
                    t0 = time.perf_counter()
                    rep = convert(root / name, out, workers=1)
                    best[label] = min(best[label], time.perf_counter() - t0)
                finally:
                    sync_mod.DEFAULT_CLAP_WINDOW_S = default
                status[label] = rep.manifest.takes[0].take.sync_status
                shutil.rmtree(out)
        t_hash = {k: _best(lambda k=k: sha256_file(folders[k] / "audio.wav"), args.repeat)[0]
                  for k in ("stereo", "mono")}
        base = best["none"]
        print(f"convert(workers=1) of the {args.seconds:.0f} s take, best of {args.repeat} "
              f"(clap_window_s = {default}):")
        print(f"  without audio.wav                  {base * 1e3:6.0f} ms  ({status['none']})")
        for label, (name, _) in runs.items():
            if name == "none":
                continue
            over = best[label] - base
            print(f"  with {label:20s} audio.wav {best[label] * 1e3:6.0f} ms  ({status[label]}): "
                  f"(with - without) / without = {over / base:+.1%}, of which sha256 of "
                  f"audio.wav {t_hash[name] * 1e3:.0f} ms = {t_hash[name] / base:.1%}, "
                  f"the rest {(over - t_hash[name]) / base:+.1%}")

        # --- detection only ---
        stereo = stereo16.astype(np.float32) / 32768.0
        t_det, claps = _best(lambda: detect_audio_claps(stereo, rate), args.repeat)
        print(f"detect_audio_claps, whole {stereo.shape[0] / rate:.0f} s {rate} Hz stereo "
              f"float32: {t_det * 1e3:.0f} ms; {len(claps)} claps")
        ms = {r: read_bvh(folders["stereo"] / f"{r}.bvh") for r in ("primary", "robot")}
        primary = ms["primary"]
        primary.world_positions()  # convert has done FK before the sync step
        m_claps = detect_motion_claps(primary)
        win = clap_windows(stereo.shape[0] / rate, m_claps, clap_window_s=default)
        t_dw, claps_w = _best(lambda: detect_audio_claps(stereo, rate, windows_s=win),
                              args.repeat)
        span = sum(b - a for a, b in win)
        print(f"detect_audio_claps, clap windows {', '.join(f'{a:.1f}-{b:.1f}' for a, b in win)} s "
              f"({span:.1f} s) of the same array: {t_dw * 1e3:.0f} ms; {len(claps_w)} claps, "
              f"equal to the whole track's: {np.array_equal(claps, claps_w)}")
        t_fc, _ = _best(lambda: find_claps((stereo, rate), windows_s=win), args.repeat)
        print(f"find_claps (claps and candidates), the same clap windows: {t_fc * 1e3:.0f} ms")

        # --- the sync step, now and as it was ---
        def sync_windows():
            mc = detect_motion_claps(primary)
            w = clap_windows(audio_info(wav).duration_s, mc, clap_window_s=default)
            aw = read_audio_windows(wav, w, mono=True)
            found = find_claps(aw)
            return synchronize(found.claps, mc, take=take.take_id, clap_windows_s=w,
                               audio_duration_s=aw.duration_s, audio_candidates_s=found.candidates)

        def sync_whole():
            x, r = read_audio(wav)
            return synchronize(detect_audio_claps(x, r), detect_motion_claps(primary),
                               take=take.take_id)

        t_win, result = _best(sync_windows, args.repeat)
        t_whole, result_whole = _best(sync_whole, args.repeat)
        print(f"sync step, stereo WAV: clap windows (motion claps + clap_windows + "
              f"read_audio_windows + detect + synchronize) {t_win * 1e3:.0f} ms; whole track "
              f"(read_audio + detect + synchronize) {t_whole * 1e3:.0f} ms")

        def read_fk():
            out = {r: read_bvh(folders["stereo"] / f"{r}.bvh") for r in ("primary", "robot")}
            for m in out.values():
                m.world_positions()
            return out

        t_fk, _ = _best(read_fk, args.repeat)
        print(f"read_bvh + FK, both actors: {t_fk * 1e3:.0f} ms")
        for label, r in (("clap windows", result), ("whole track", result_whole)):
            print(f"sync result ({label}): {r.verdict}, offset error "
                  f"{(r.offset_s - take.truth.offset_s) * 1e3:+.3f} ms, drift error "
                  f"{r.drift_ppm - take.truth.drift_ppm:+.3f} ppm, max residual "
                  f"{r.max_residual_s * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
