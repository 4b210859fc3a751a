"""The no-op re-run of ``hands-data convert`` (issue 13): a converted dataset whose sources
did not change, converted again.

Converts ``--src`` (default ``data/session-full``, 156 takes) once into a scratch
folder (nothing big is copied: the sources are read where they are), then times, as separate
processes (wall time, imports included, as a user sees it):

* ``hands-data convert SRC --out SCRATCH``: the shortcut (sizes and mtimes; no hashing);
* ``hands-data convert SRC --out SCRATCH --verify``: every source and output hashed;

* with ``--peer PYTHON``: the same re-run by the ``hands-data`` installed beside another
  interpreter (say, a checkout of an earlier version), on its own scratch dataset; with
  ``--peer CHECKOUT`` (a folder holding ``hands_data/``, e.g. ``git worktree add /tmp/old
  REV``), by that checkout's package on ``PYTHONPATH`` under this interpreter (both sides then
  start the CLI the same way, ``python -P -c``, so that the folder it starts in is not on its path).

``--runs`` times each, alternating, and prints min and median and the ratios against the plain
re-run. The first re-run after the conversion records the stat cache; it is run once before
timing. The default ``--src`` is made with ``hands-data synth data/session-full``.

    python benchmarks/bench_rerun.py [--src DIR] [--scratch DIR] [--runs 7] [--keep]
                                     [--peer OTHER/.venv/bin/python]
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
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Cli:
    """How to start a ``hands-data``: its command words and environment (``None``: this one)."""

    argv: tuple[str, ...]
    env: dict[str, str] | None = None


CLI = Cli((str(Path(sys.executable).with_name("hands-data")),))
#: The CLI started by this interpreter (the same way for both sides of a checkout peer).
_CLI_C = (sys.executable, "-P", "-c", "import sys; from hands_data.cli.main import main; sys.exit(main())")


def run(args: list[str], cli: Cli = CLI) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([*cli.argv, *args], capture_output=True, text=True, env=cli.env)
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
    ap.add_argument("--peer", type=Path, default=None,
                    help="the python of another install, or a checkout (a folder holding hands_data/): "
                         "its hands-data re-runs beside this one")
    args = ap.parse_args()
    base = Path(tempfile.mkdtemp(prefix="bench-rerun-"))
    scratch = args.scratch or base / "ds"
    ours, peer_cli = CLI, None
    if args.peer is not None and (args.peer / "hands_data" / "__init__.py").is_file():
        path = os.pathsep.join([str(args.peer.resolve()), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        ours, peer_cli = Cli(_CLI_C), Cli(_CLI_C, dict(os.environ, PYTHONPATH=path))
    elif args.peer is not None:
        peer_cli = Cli((str(args.peer.with_name("hands-data")),))
    print(f"sources {args.src}; dataset {scratch}; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
          + (f"; peer {args.peer}" if args.peer else ""))

    def converted(cli: Cli, out: Path) -> list[str]:
        """The convert arguments for ``out``, converted first when it holds no dataset."""
        conv = ["convert", str(args.src), "--out", str(out), "-j", str(args.workers)]
        if not (out / "dataset.json").is_file():
            t0 = time.perf_counter()
            r = subprocess.run([*cli.argv, *conv], capture_output=True, text=True, env=cli.env)
            if r.returncode != 0:
                raise SystemExit(r.stderr[-2000:])
            print(f"first conversion ({'peer' if cli.env else 'today'}): {time.perf_counter() - t0:.1f} s")
        run(conv, cli)  # records the stat cache if not there yet
        return conv

    try:
        plain_args = converted(ours, scratch)
        peer_args = converted(peer_cli, base / "peer") if peer_cli else None
        times: dict[str, list[float]] = {"re-run (size + mtime)": [], "re-run --verify (sha256)": []}
        if peer_args:
            times["peer re-run"] = []
        for _ in range(args.runs):
            times["re-run (size + mtime)"].append(run(plain_args, ours))
            times["re-run --verify (sha256)"].append(run([*plain_args, "--verify"], ours))
            if peer_args and peer_cli:
                times["peer re-run"].append(run(peer_args, peer_cli))
        for name, ts in times.items():
            print(f"{name:26s} min {min(ts):.3f} s  median {statistics.median(ts):.3f} s  "
                  f"runs {' '.join(f'{t:.2f}' for t in ts)}")
        plain = statistics.median(times["re-run (size + mtime)"])
        for name, ts in times.items():
            if name != "re-run (size + mtime)":
                print(f"ratio {name} / plain re-run (medians): {statistics.median(ts) / plain:.1f}x")
        print(f"load after: {os.getloadavg()[0]:.1f}")
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
