"""`hands-data export-lerobot` on the full synthetic dataset: time, peak memory, size on disk.

    python benchmarks/bench_lerobot.py                                # data/ds-full, 3 runs
    python benchmarks/bench_lerobot.py --repeat 5 --state positions,rot6d,robot-arm --joints all

Makes a split (`couple` scheme, seed 0; not timed) in a temporary folder of symbolic links to
the dataset's files, so the dataset is not touched; then runs the CLI (with its progress bar)
as a child process `--repeat` times with that split and once without one, and reads each
child's peak RSS with os.wait4. Prints the min and median wall time (including the CLI's
start-up), the peak RSS, the episodes, frames and data files, and the size on disk of the
export by part. Target (issue 16): < 30 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from _children import linked_copy, run_child


def _sizes(root: Path) -> dict[str, int]:
    groups: dict[str, int] = {}
    for p in root.rglob("*"):
        if p.is_file():
            rel = p.relative_to(root).as_posix()
            key = "data/*/*.parquet" if rel.startswith("data/") else rel
            groups[key] = groups.get(key, 0) + p.stat().st_size
    return groups


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", type=Path, default=Path("data/ds-full"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--joints", default="body")
    ap.add_argument("--state", default="positions,robot-arm")
    args = ap.parse_args()
    from hands_data.split import make_split

    exe = [str(Path(sys.executable).parent / "hands-data")]
    with tempfile.TemporaryDirectory() as tmp:
        ds = linked_copy(args.dataset, Path(tmp))
        make_split(ds, "bench", tasks=["timing"])
        out = Path(tmp) / "lr"
        base = [*exe, "export-lerobot", str(ds), "--out", str(out), "--force", "--joints", args.joints,
                "--state", args.state]
        times, peaks = [], []
        for _ in range(args.repeat):
            dt, peak = run_child([*base, "--split", "bench"], "export-lerobot")
            times.append(dt)
            peaks.append(peak)
        info = json.loads((out / "meta" / "info.json").read_text())
        sizes = _sizes(out)
        files = len(list((out / "data").glob("*/*.parquet")))
        t_nosplit, p_nosplit = run_child(base, "export-lerobot")
        d = info["features"]["observation.state"]["shape"][0]
        print(f"\nhands-data export-lerobot {args.dataset} --split bench --joints {args.joints} --state {args.state} "
              f"(state {d} floats), {args.repeat} runs, machine shared with other work:")
        print(f"  wall time: min {min(times):.1f} s, median {statistics.median(times):.1f} s "
              f"(runs: {', '.join(f'{x:.1f}' for x in times)}); without --split: {t_nosplit:.1f} s")
        print(f"  peak RSS of the process: max {max(peaks) / 2**20:.0f} MiB "
              f"(runs: {', '.join(f'{p / 2**20:.0f}' for p in peaks)}); without --split {p_nosplit / 2**20:.0f} MiB")
        print(f"  {info['total_episodes']} episodes, {info['total_frames']} frames, {info['total_tasks']} tasks, "
              f"splits {info['splits']}, {files} data file(s)")
        total = 0
        for k, v in sorted(sizes.items()):
            total += v
            print(f"  {k:42s} {v / 1e6:9.2f} MB")
        print(f"  {'total on disk':42s} {total / 1e6:9.2f} MB")


if __name__ == "__main__":
    main()
