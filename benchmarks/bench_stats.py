"""The stats report of the full synthetic dataset, figures included.

    hands-data synth session/ && hands-data convert session/ --out ds/    # the full dataset
    python benchmarks/bench_stats.py ds/                   # 5 runs
    python benchmarks/bench_stats.py ds/ --runs 3 --no-figures

Each run is a fresh Python process (as `hands-data stats DATASET --report DIR` is): it imports
hands-data (and matplotlib, for the figures), opens the dataset, runs every analysis (one pass
over the frames) and writes the report (report.md, report.html, stats.json and the four PNG
figures) into a temporary folder. Prints each run's wall time, whole and split into imports,
analysis and report, then the min and median over the runs (the machine may be shared: the
min is the least disturbed run). Goal (issue 11): under 20 s for the full synthetic dataset.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def child(dataset: Path, out: Path, figures: bool) -> None:
    t0 = time.perf_counter()
    from hands_data.stats.analysis import analyse
    from hands_data.stats.report import write_report
    from hands_data.store.dataset import open_dataset

    if figures:
        import matplotlib.figure  # noqa: F401  (what the first figure would import)
    t1 = time.perf_counter()
    result = analyse(open_dataset(dataset))
    t2 = time.perf_counter()
    files = write_report(result, out, figures=figures)
    t3 = time.perf_counter()
    assert len(files.figures) == (4 if figures else 0)
    print(json.dumps({"imports": t1 - t0, "analysis": t2 - t1, "report": t3 - t2,
                      "cpu": time.process_time(), "takes": result.n_takes}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", type=Path, help="a converted dataset (the full synthetic session: 12 x 13 takes)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    figures = not args.no_figures
    if args.child is not None:
        child(args.dataset, args.child, figures)
        return
    totals = []
    with tempfile.TemporaryDirectory() as d:
        for k in range(args.runs):
            cmd = [sys.executable, __file__, str(args.dataset), "--child", str(Path(d) / f"r{k}")]
            if not figures:
                cmd.append("--no-figures")
            t0 = time.perf_counter()
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            total = time.perf_counter() - t0
            r = json.loads(out.strip().splitlines()[-1])
            totals.append(total)
            print(f"run {k + 1}: {total:.2f} s wall (imports {r['imports']:.2f} s, analysis "
                  f"{r['analysis']:.2f} s of {r['takes']} takes, report {r['report']:.2f} s; "
                  f"process CPU {r['cpu']:.1f} s)")
    print(f"stats report{' with figures' if figures else ''}: min {min(totals):.2f} s, "
          f"median {statistics.median(totals):.2f} s over {len(totals)} fresh processes (goal < 20 s)")


if __name__ == "__main__":
    main()
