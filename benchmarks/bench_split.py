"""`hands-data split` on the full synthetic dataset: time, peak memory and output sizes.

    python benchmarks/bench_split.py                           # data/ds-full, 3 runs
    python benchmarks/bench_split.py --dataset OUT --repeat 5 --joints all

Runs the CLI (with its progress bar) as a child process, all tasks, --materialize, and reads
the child's own peak RSS with os.wait4. The dataset is not touched: the split goes into a
temporary folder of symbolic links to the dataset's files. Prints the min and median wall
time, the peak RSS, the window counts, the size of each output group and, for comparison, what
materialising every canonical window would take. Target (issue 10): < 30 s and < 4 GB.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from _children import linked_copy, run_child


def _sizes(split: Path) -> dict[str, int]:
    groups: dict[str, int] = {}
    for p in split.rglob("*"):
        if not p.is_file():
            continue
        name = p.name
        key = ("per-frame arrays" if name.split("-")[0] in ("human", "robot", "canon", "state", "ranges")
               else "per-task index/label arrays" if p.parent.name == "arrays" and name.endswith(".npy")
               else name if p.parent == split else f"arrays/{name}")
        groups[key] = groups.get(key, 0) + p.stat().st_size
    return groups


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", type=Path, default=Path("data/ds-full"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--joints", default="body")
    args = ap.parse_args()
    exe = [str(Path(sys.executable).parent / "hands-data")]
    with tempfile.TemporaryDirectory() as tmp:
        ds = linked_copy(args.dataset, Path(tmp))
        cmd = [*exe, "split", str(ds), "--name", "bench", "--materialize", "--force", "--joints", args.joints]
        times, peaks = [], []
        for _ in range(args.repeat):
            dt, peak = run_child(cmd, "split")
            times.append(dt)
            peaks.append(peak)
        split = ds / "splits" / "bench"
        m = json.loads((split / "split.json").read_text())
        j = len(m["options"]["joints"])
        t = m["options"]["window"]
        print(f"\nhands-data split {args.dataset} --materialize --joints {args.joints} (J={j}, T={t}), "
              f"{args.repeat} runs, machine shared with other work:")
        print(f"  wall time: min {min(times):.1f} s, median {statistics.median(times):.1f} s "
              f"(runs: {', '.join(f'{x:.1f}' for x in times)})")
        print(f"  peak RSS of the process: max {max(peaks) / 2**20:.0f} MiB "
              f"(runs: {', '.join(f'{p / 2**20:.0f}' for p in peaks)})")
        windows = {}
        for side in ("train", "test"):
            s = m[side]
            print(f"  {side}: {len(s['takes'])} takes, {s['n_frames']} frames, {s['events']} events, "
                  f"windows {s['windows']}, participants {','.join(s['participants'])}")
            for k, v in s["windows"].items():
                windows[k] = windows.get(k, 0) + v
        total = 0
        for k, v in sorted(_sizes(split).items()):
            total += v
            print(f"  {k:32s} {v / 1e6:9.1f} MB")
        print(f"  {'total':32s} {total / 1e6:9.1f} MB")
        per = {"trajectory": 2 * t * (9 * j + 3), "rot": t * (9 * j + 3) + 6, "timing": t * 9 * j}
        full = sum(windows[k] * per[k] * 4 for k in windows)
        print(f"  every canonical window materialised instead (float32, {per} floats each): {full / 1e9:.1f} GB")


if __name__ == "__main__":
    main()
