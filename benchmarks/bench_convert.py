"""Conversion throughput: one 5-minute two-actor take, and the full synthetic dataset.

    python benchmarks/bench_convert.py            # both parts
    python benchmarks/bench_convert.py --only take
    python benchmarks/bench_convert.py --only dataset --mcap

Prints wall times, the peak memory of the worker (RSS high-water mark) and, for the single
take, the time split between reading + FK and writing Parquet. Targets (issue 2): one
7,500-frame two-actor take BVH -> Parquet in < 1 s; 12 pairings x 13 activities in < 60 s on
2 cores; < 1 GB per worker.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from _motions import long_motion

from hands_data.conversion import convert
from hands_data.io.bvh import write_bvh


def bench_take(tmp: Path, n_frames: int) -> None:
    take = tmp / "src" / "P01-P02" / "mount-mic"
    take.mkdir(parents=True)
    write_bvh(long_motion(n_frames, 1, 0.0), take / "primary.bvh", unit="mm")
    write_bvh(long_motion(n_frames, 2, 0.3), take / "robot.bvh", unit="mm")
    from hands_data.assembly import assemble_take
    from hands_data.discovery import discover

    src = discover(tmp / "src")[0]
    t_read = t_all = float("inf")
    for i in range(3):  # best of 3: the machine may be shared
        t0 = time.perf_counter()
        assemble_take(src)
        t_read = min(t_read, time.perf_counter() - t0)
        t0 = time.perf_counter()
        convert(tmp / "src", tmp / f"out{i}", workers=1)
        t_all = min(t_all, time.perf_counter() - t0)
    size = sum(p.stat().st_size for p in (tmp / "out0").rglob("*.parquet"))
    print(f"one take, 2 actors x {n_frames} frames x 69 joints: BVH -> Parquet {t_all:.3f} s best of 3 "
          f"(of which reading + FK, timed alone: {t_read:.3f} s), Parquet {size / 1e6:.1f} MB")


def bench_dataset(tmp: Path, workers: int, mcap: bool) -> None:
    from hands_data.synth import generate_session

    t0 = time.perf_counter()
    generate_session(tmp / "session", pairings=12, activities=13, seed=0)
    t_gen = time.perf_counter() - t0
    t0 = time.perf_counter()
    report = convert(tmp / "session", tmp / "ds", workers=workers, mcap=mcap)
    t_conv = time.perf_counter() - t0
    frames = report.manifest.counts["frames"] if report.manifest else 0
    size = sum(p.stat().st_size for p in (tmp / "ds").rglob("*") if p.is_file())
    print(f"full synthetic dataset (12 x 13 takes): generated in {t_gen:.1f} s; converted "
          f"{len(report.converted)} takes ({frames} actor-frames) in {t_conv:.1f} s with "
          f"{workers} workers{' and --mcap' if mcap else ''}; failed {len(report.failed)}; "
          f"output {size / 1e6:.0f} MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=["take", "dataset"])
    ap.add_argument("--frames", type=int, default=7500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mcap", action="store_true", help="also write MCAP files (dataset part)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.only in (None, "take"):
            bench_take(tmp / "take", args.frames)
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"peak RSS of this (single-worker) process: {peak:.0f} MB")
        if args.only in (None, "dataset"):
            bench_dataset(tmp / "dataset", args.workers, args.mcap)
            peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
            print(f"peak RSS of the largest worker process: {peak:.0f} MB")


if __name__ == "__main__":
    main()
