"""Regenerate the small bundled example export folder, ``examples/session/``.

    python examples/make_example.py            # writes examples/session/ (replacing it)
    hands-data convert examples/session --out out/example

One pairing (P01 as primary, P02 as robot participant) x the first three activities, one
hand-over/take-back cycle per take with short pauses, 16 kHz audio and BVH at 3 decimals
(micrometres, millidegrees), so that the folder stays small enough to commit. Everything is
seeded: running this again gives the same bytes (``hands_data.synth.SYNTH_VERSION`` permitting).
"""

from __future__ import annotations

import sys
from pathlib import Path

from hands_data.synth import generate_session

HERE = Path(__file__).resolve().parent
OUT = HERE / "session"


def main(out: Path = OUT) -> None:
    summary = generate_session(
        out, pairings=1, activities=3, seed=2025, repetitions=1,
        activity_duration_s=(1.0, 1.5), pause_s=(0.2, 0.4), audio_rate=16000,
        bvh_precision=3, overwrite=True, workers=1,
    )
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    for take in summary.takes:
        print(f"{take.take_id}: {take.n_frames} frames ({take.duration_s:.1f} s)")
    print(f"{out}: {len(summary.takes)} takes, {size / 1e6:.2f} MB")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
