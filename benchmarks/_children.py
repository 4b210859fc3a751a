"""Helpers shared by the benchmarks that run a CLI command on a converted dataset."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path


def linked_copy(dataset: Path, tmp: Path) -> Path:
    """A folder that reads as ``dataset`` (links to its files) with its own ``splits/`` and
    writer state (``.hands-data/``), so that the dataset itself is not touched."""
    d = tmp / "ds"
    d.mkdir()
    for p in dataset.iterdir():
        if p.name not in ("splits", ".hands-data"):
            (d / p.name).symlink_to(p.resolve())
    return d


def run_child(cmd: list[str], what: str) -> tuple[float, int]:
    """Run ``cmd``; its wall time (s) and its own peak RSS (bytes, from ``os.wait4``)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        sys.exit(f"{what} failed with exit code {code}")
    return dt, usage.ru_maxrss * 1024  # Linux: kilobytes
