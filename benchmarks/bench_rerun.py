"""The no-op re-run of ``hands-data convert`` (issue 13): a converted dataset whose sources
did not change, converted again.

Converts ``--src`` (default ``data/session-full``, 156 takes) once into a scratch
folder (nothing big is copied: the sources are read where they are), then times, as separate
processes (wall time, imports included, as a user sees it):

* ``hands-data convert SRC --out SCRATCH``: the shortcut (sizes and mtimes; no hashing);
* ``hands-data convert SRC --out SCRATCH --verify``: every source and output hashed;

``--runs`` times each, alternating, and prints min and median and the ratio verify / plain.
The first re-run after the conversion records the stat cache; it is run once before timing.

    python benchmarks/bench_rerun.py [--src DIR] [--scratch DIR] [--runs 7] [--keep]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = [sys.executable, "-c", "from hands_data.cli.app import main; main()"]


def run(args: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(CLI + args, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    if "0 converted" not in r.stderr:
        raise SystemExit(f"not a no-op re-run:\n{r.stderr[-2000:]}")
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, default=Path("data/session-full"))
    ap.add_argument("--scratch", type=Path, default=None, help="dataset folder (default: a temporary one)")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", action="store_true", help="keep the scratch dataset")
    args = ap.parse_args()
    scratch = args.scratch or Path(tempfile.mkdtemp(prefix="bench-rerun-")) / "ds"
    print(f"sources {args.src}; dataset {scratch}; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    try:
        if not (scratch / "dataset.json").is_file():
            t0 = time.perf_counter()
            r = subprocess.run(CLI + ["convert", str(args.src), "--out", str(scratch), "-j", str(args.workers)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                raise SystemExit(r.stderr[-2000:])
            print(f"first conversion: {time.perf_counter() - t0:.1f} s")
        plain_args = ["convert", str(args.src), "--out", str(scratch), "-j", str(args.workers)]
        run(plain_args)  # records the stat cache (and the sources' mtimes) if not there yet
        plain: list[float] = []
        verify: list[float] = []
        for _ in range(args.runs):
            plain.append(run(plain_args))
            verify.append(run([*plain_args, "--verify"]))
        for name, ts in (("re-run (size + mtime)", plain), ("re-run --verify (sha256)", verify)):
            print(f"{name:26s} min {min(ts):.3f} s  median {statistics.median(ts):.3f} s  "
                  f"runs {' '.join(f'{t:.2f}' for t in ts)}")
        print(f"ratio verify / plain (medians): {statistics.median(verify) / statistics.median(plain):.1f}x")
        print(f"load after: {os.getloadavg()[0]:.1f}")
    finally:
        if not args.keep and args.scratch is None:
            shutil.rmtree(scratch.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
