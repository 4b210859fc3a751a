"""Conversion throughput: one 5-minute two-actor take, CPU per take, and the full synthetic dataset.

    python benchmarks/bench_convert.py                      # all parts (generates the session)
    python benchmarks/bench_convert.py --only take
    python benchmarks/bench_convert.py --only takes --session SESSION [--peer OLD_CHECKOUT]
    python benchmarks/bench_convert.py --only dataset --session SESSION [--peer OLD_CHECKOUT] [--mcap]

* ``take``: one 7,500-frame two-actor take, BVH -> Parquet wall time (best of 3) and the part
  spent reading + FK; the peak memory of the process.
* ``takes``: CPU seconds per take of what a worker does for each take, ``assemble_take`` and the
  Parquet writes of its frames files, in one process, over ``--takes`` takes spread over the
  session (``--rounds`` rounds; minimum and median). With ``--peer`` the two sides take turns,
  one round each, in separate processes, and each round's ratio is printed.
* ``dataset``: ``convert`` of the whole session with ``--workers`` processes: wall time and the
  CPU seconds of the main process and the workers together (``getrusage``), per take.

``--peer PATH`` runs the ``takes`` and ``dataset`` parts a second time, in the same run, with the
package found at ``PATH`` (a checkout of another version, put first on ``PYTHONPATH``) and prints
the ratio of its figures to today's. ``--session`` uses an existing synthetic session (e.g. from
``hands-data synth``) instead of generating 12 pairings x 13 activities. Targets: issue 2 (one
take in < 1 s, the dataset in < 60 s on 2 cores, < 1 GB per worker) and issue 13 (<= 0.2 CPU-s
per take).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _motions import long_motion


def bench_take(tmp: Path, n_frames: int) -> None:
    from hands_data.io.bvh import write_bvh
    from hands_data.pipeline.assembly import assemble_take
    from hands_data.pipeline.conversion import convert
    from hands_data.pipeline.discovery import discover

    take = tmp / "src" / "P01-P02" / "mount-mic"
    take.mkdir(parents=True)
    write_bvh(long_motion(n_frames, 1, 0.0), take / "primary.bvh", unit="mm")
    write_bvh(long_motion(n_frames, 2, 0.3), take / "robot.bvh", unit="mm")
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


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and its waited-for children."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def child_takes(session: Path, n_takes: int, rounds: int) -> dict[str, Any]:
    """CPU seconds per take of ``assemble_take`` + the frames files' Parquet writes."""
    from hands_data.export.parquet import write_frames
    from hands_data.pipeline.assembly import assemble_take
    from hands_data.pipeline.discovery import discover

    sources = discover(session)
    step = max(1, len(sources) // n_takes)
    chosen = sources[::step][:n_takes]
    per_take: list[float] = []
    with tempfile.TemporaryDirectory() as d:
        def run() -> None:
            for s in chosen:
                data = assemble_take(s)
                for a in data.actors:
                    write_frames(data, a, str(Path(d) / f"{s.take_id}.{a.actor}.parquet"))

        run()  # warm: imports, first-call set-up
        for _ in range(rounds):
            c0 = time.process_time()
            run()
            per_take.append((time.process_time() - c0) / len(chosen))
    return {"cpu_per_take_s": per_take, "takes": len(chosen)}


def child_dataset(session: Path, workers: int, mcap: bool) -> dict[str, Any]:
    from hands_data.pipeline.conversion import convert

    with tempfile.TemporaryDirectory() as d:
        c0, t0 = _cpu_s(), time.perf_counter()
        report = convert(session, Path(d) / "ds", workers=workers, mcap=mcap)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
        size = sum(p.stat().st_size for p in (Path(d) / "ds").rglob("*") if p.is_file())
    return {"wall_s": wall, "cpu_s": cpu, "takes": len(report.converted), "failed": len(report.failed),
            "output_mb": size / 1e6,
            "peak_worker_rss_mib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}


def _run_child(args: list[str], peer: Path | None) -> dict[str, Any]:
    env = dict(os.environ)
    if peer is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(peer), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    out = subprocess.run([sys.executable, __file__, *args], check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_takes(session: Path, n_takes: int, rounds: int, peer: Path | None) -> None:
    """Today's and the peer's children take turns, one timed round each per round (a burst of
    load on a shared machine slows both), and each round's ratio is printed."""
    args = ["--child-takes", str(session), "--takes", str(n_takes), "--rounds", "1"]
    ours: list[float] = []
    theirs: list[float] = []
    for r in range(rounds):
        ours += _run_child(args, None)["cpu_per_take_s"]
        line = f"round {r + 1}: today's {ours[-1]:.3f} CPU-s per take"
        if peer is not None:
            theirs += _run_child(args, peer)["cpu_per_take_s"]
            line += f", peer {theirs[-1]:.3f}: peer / today's {theirs[-1] / ours[-1]:.2f}x"
        print(f"{line} (load {os.getloadavg()[0]:.1f})")
    print(f"CPU per take (assemble_take + Parquet frames writes, one process, {n_takes} takes, "
          f"{rounds} rounds): min {min(ours):.3f} s, median {statistics.median(ours):.3f} s "
          f"(goal 0.2 s: {statistics.median(ours) / 0.2:.2f}x of it)")
    if peer is not None:
        ratios = [b / a for a, b in zip(ours, theirs, strict=True)]
        print(f"  peer ({peer}): min {min(theirs):.3f} s, median {statistics.median(theirs):.3f} s; "
              f"peer / today's: {min(theirs) / min(ours):.2f}x on the minimum, "
              f"{statistics.median(theirs) / statistics.median(ours):.2f}x on the median "
              f"(per round: min {min(ratios):.2f}x, median {statistics.median(ratios):.2f}x)")


def bench_dataset(session: Path, workers: int, mcap: bool, peer: Path | None) -> None:
    args = ["--child-dataset", str(session), "--workers", str(workers)] + (["--mcap"] if mcap else [])
    runs = [("today's", _run_child(args, None))]
    if peer is not None:
        runs.append((f"peer ({peer})", _run_child(args, peer)))
    for name, r in runs:
        print(f"full dataset, {name}: converted {r['takes']} takes (failed {r['failed']}) in "
              f"{r['wall_s']:.1f} s with {workers} workers{' and --mcap' if mcap else ''}; CPU "
              f"{r['cpu_s']:.1f} s = {r['cpu_s'] / max(r['takes'], 1):.3f} CPU-s per take (main process "
              f"and workers, imports included); output {r['output_mb']:.0f} MB; largest worker "
              f"{r['peak_worker_rss_mib']:.0f} MB")
    if peer is not None:
        (_, a), (_, b) = runs
        print(f"  peer / today's: CPU {b['cpu_s'] / a['cpu_s']:.2f}x, wall {b['wall_s'] / a['wall_s']:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=["take", "takes", "dataset"])
    ap.add_argument("--frames", type=int, default=7500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mcap", action="store_true", help="also write MCAP files (dataset part)")
    ap.add_argument("--session", type=Path, help="an existing synthetic session (default: generate one)")
    ap.add_argument("--takes", type=int, default=20, help="takes timed in the CPU-per-take part")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the CPU-per-take part")
    ap.add_argument("--peer", type=Path, help="another checkout of the package to measure beside this one")
    ap.add_argument("--child-takes", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--child-dataset", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_takes:
        print(json.dumps(child_takes(args.child_takes, args.takes, args.rounds)))
        return
    if args.child_dataset:
        print(json.dumps(child_dataset(args.child_dataset, args.workers, args.mcap)))
        return
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.only in (None, "take"):
            bench_take(tmp / "take", args.frames)
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"peak RSS of this (single-worker) process: {peak:.0f} MB")
        if args.only == "take":
            return
        session = args.session
        if session is None:
            from hands_data.synth import generate_session

            session = tmp / "session"
            t0 = time.perf_counter()
            generate_session(session, pairings=12, activities=13, seed=0)
            print(f"full synthetic session (12 x 13 takes) generated in {time.perf_counter() - t0:.1f} s")
        if args.only in (None, "takes"):
            bench_takes(session, args.takes, args.rounds, args.peer)
        if args.only in (None, "dataset"):
            bench_dataset(session, args.workers, args.mcap, args.peer)


if __name__ == "__main__":
    main()
