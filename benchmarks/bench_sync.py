"""Benchmark: audio clap detection and the whole clap sync, against reading + FK of a take.

Makes one synthetic 5-minute take with ``hands_data.synth.generate_long_take`` (both actors,
Captury-69 at 25 Hz, 48 kHz audio with its 6 claps and speech), writes it to a temporary folder
(``primary.bvh``, ``robot.bvh`` in millimetres, ``audio.wav``) and times, best of ``--repeat``:

* **detection**: ``detect_audio_claps`` on the track as 48 kHz *stereo* float32 (the mono
  file duplicated into two channels), 5 minutes = 14.4 M samples per channel;
* **sync**: ``read_audio`` + ``detect_audio_claps`` + ``detect_motion_claps`` (palm distance
  of the already-read primary) + ``synchronize``;
* **read + FK**: ``read_bvh`` of both actors + ``world_positions()``.

Prints the times, the sync as a fraction of read + FK, and the sync's error against the
take's truth. Usage: ``.venv/bin/python benchmarks/bench_sync.py [--seconds 300] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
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
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from hands_data import synth
    from hands_data.io.audio import detect_audio_claps, read_audio
    from hands_data.sync import detect_motion_claps, synchronize

    try:
        from hands_data.io.bvh import read_bvh
    except ImportError:  # pragma: no cover - the BVH reader is another module
        read_bvh = None

    t0 = time.perf_counter()
    take = synth.generate_long_take(args.seconds, seed=1)
    print(f"generated a {args.seconds:.0f} s take ({take.truth.n_frames} frames, "
          f"{take.truth.audio_samples} audio samples) in {time.perf_counter() - t0:.1f} s")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "take"
        synth.write_take(take, folder)
        mono = take.audio.astype(np.float32) / 32768.0
        stereo = np.stack([mono, 0.9 * mono], axis=1)
        rate = take.truth.audio_rate

        t_det, claps = _best(lambda: detect_audio_claps(stereo, rate), args.repeat)
        print(f"detect_audio_claps, {stereo.shape[0] / rate:.0f} s {rate} Hz stereo float32: "
              f"{t_det * 1e3:.0f} ms (best of {args.repeat}); {len(claps)} claps")

        if read_bvh is None:
            print("hands_data.io.bvh.read_bvh is not available: no read + FK comparison")
            return

        def read_fk():
            ms = {r: read_bvh(folder / f"{r}.bvh") for r in ("primary", "robot")}
            for m in ms.values():
                m.world_positions()
            return ms

        t_fk, motions = _best(read_fk, args.repeat)

        def sync():
            x, r = read_audio(folder / "audio.wav")
            return synchronize(detect_audio_claps(x, r), detect_motion_claps(motions["primary"]),
                               take=take.take_id)

        t_sync, result = _best(sync, args.repeat)
        print(f"read_bvh + FK, both actors: {t_fk * 1e3:.0f} ms")
        print(f"sync (read_audio + detect + motion claps + synchronize): {t_sync * 1e3:.0f} ms "
              f"= {t_sync / t_fk:.2f} x read + FK")
        print(f"sync result: {result.verdict}, offset error "
              f"{(result.offset_s - take.truth.offset_s) * 1e3:+.2f} ms, drift error "
              f"{result.drift_ppm - take.truth.drift_ppm:+.2f} ppm, max residual "
              f"{result.max_residual_s * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
