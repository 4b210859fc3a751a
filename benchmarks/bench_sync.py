"""Benchmark: what clap sync adds to the conversion of a 5-minute take, and its parts.

Makes one synthetic take with ``hands_data.synth.generate_long_take`` (both actors,
Captury-69 at 25 Hz, 48 kHz audio with its 6 claps and speech) and writes it in the documented
layout (``<pair>/<activity>/``: ``primary.bvh``, ``robot.bvh`` in millimetres, ``audio.wav``,
annotations, holder, transcript) three times:

* ``stereo/``: ``audio.wav`` rewritten as 48 kHz 16-bit **stereo** (the synth writes mono; the
  second channel is the first at 0.9 x gain), the neckband's format;
* ``mono/``: the synth's mono 16-bit ``audio.wav``;
* ``none/``: the same folder without ``audio.wav`` (no sync; the transcript is then not placed).

It then times, best of ``--repeat`` (default 5), each in the same run:

* **convert**: ``hands_data.conversion.convert(src, out, workers=1)`` into a fresh ``out`` for
  each of the three folders, and the overhead ``(with - without) / without``;
* **detection**: ``detect_audio_claps`` on the whole track as 48 kHz stereo float32
  (5 minutes = 14.4 M samples per channel), and on its clap windows;
* **sync step** as ``assemble_take`` runs it: read the WAV (whole track, or only the clap
  windows) + ``detect_audio_claps`` + ``detect_motion_claps`` + ``synchronize``;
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

    from hands_data import synth
    from hands_data.conversion import convert
    from hands_data.io import audio as audio_mod
    from hands_data.io.audio import detect_audio_claps, read_audio
    from hands_data.io.bvh import read_bvh
    from hands_data.sync import detect_motion_claps, synchronize

    windowed = hasattr(audio_mod, "read_audio_windows")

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
        sizes = {k: (f / "audio.wav").stat().st_size / 1e6 for k, f in folders.items()
                 if (f / "audio.wav").exists()}
        print(f"audio.wav: stereo {sizes['stereo']:.1f} MB, mono {sizes['mono']:.1f} MB")

        # --- conversion, with and without the audio, interleaved so drift hits all alike ---
        best = {k: float("inf") for k in folders}
        statuses = {}
        for i in range(args.repeat):
            for name in folders:
                out = root / f"out-{name}-{i}"
                t0 = time.perf_counter()
                rep = convert(root / name, out, workers=1)
                best[name] = min(best[name], time.perf_counter() - t0)
                statuses[name] = rep.manifest.takes[0].take.sync_status if rep.manifest.takes else "failed"
                shutil.rmtree(out)
        base = best["none"]
        print(f"convert(workers=1), best of {args.repeat}:")
        print(f"  without audio.wav        {base * 1e3:6.0f} ms  (sync_status {statuses['none']})")
        for name in ("stereo", "mono"):
            print(f"  with {name:6s} audio.wav  {best[name] * 1e3:6.0f} ms  "
                  f"(sync_status {statuses[name]}); overhead (with - without) / without = "
                  f"{(best[name] - base) / base:+.1%}")

        # --- detection only ---
        stereo = stereo16.astype(np.float32) / 32768.0
        t_det, claps = _best(lambda: detect_audio_claps(stereo, rate), args.repeat)
        print(f"detect_audio_claps, whole {stereo.shape[0] / rate:.0f} s {rate} Hz stereo "
              f"float32: {t_det * 1e3:.0f} ms; {len(claps)} claps")

        ms = {r: read_bvh(folders["stereo"] / f"{r}.bvh") for r in ("primary", "robot")}
        m_claps = detect_motion_claps(ms["primary"])
        wav = folders["stereo"] / "audio.wav"

        def sync_full():
            x, r = read_audio(wav)
            return synchronize(detect_audio_claps(x, r), detect_motion_claps(ms["primary"]),
                               take=take.take_id)

        t_full, res_full = _best(sync_full, args.repeat)
        print(f"sync step, whole track (read_audio + detect + motion claps + synchronize): "
              f"{t_full * 1e3:.0f} ms")
        result = res_full
        if windowed:
            from hands_data.io.audio import clap_windows, detect_audio_claps_windows, read_audio_windows
            from hands_data.sync import DEFAULT_CLAP_WINDOW_S

            win = clap_windows(audio_mod.audio_duration_s(wav), DEFAULT_CLAP_WINDOW_S, m_claps)
            segs = read_audio_windows(wav, win)
            t_dw, _ = _best(lambda: detect_audio_claps_windows(segs), args.repeat)
            print(f"detect_audio_claps_windows on the windows {[(round(a, 1), round(b, 1)) for a, b in win]} s "
                  f"(stereo): {t_dw * 1e3:.0f} ms")

            def sync_win():
                mc = detect_motion_claps(ms["primary"])
                w = clap_windows(audio_mod.audio_duration_s(wav), DEFAULT_CLAP_WINDOW_S, mc)
                return synchronize(detect_audio_claps_windows(read_audio_windows(wav, w)), mc,
                                   take=take.take_id, clap_windows_s=w)

            t_win, result = _best(sync_win, args.repeat)
            print(f"sync step, clap windows (read_audio_windows + detect + motion claps + "
                  f"synchronize): {t_win * 1e3:.0f} ms")

        def read_fk():
            out = {r: read_bvh(folders["stereo"] / f"{r}.bvh") for r in ("primary", "robot")}
            for m in out.values():
                m.world_positions()
            return out

        t_fk, _ = _best(read_fk, args.repeat)
        print(f"read_bvh + FK, both actors: {t_fk * 1e3:.0f} ms")
        print(f"sync result: {result.verdict}, offset error "
              f"{(result.offset_s - take.truth.offset_s) * 1e3:+.2f} ms, drift error "
              f"{result.drift_ppm - take.truth.drift_ppm:+.2f} ppm, max residual "
              f"{result.max_residual_s * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
