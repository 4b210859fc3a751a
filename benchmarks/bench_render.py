"""`hands-data render`: time and size of the picture of a 60 s take (issue 21's goal: < 60 s at
25 fps, 640x480).

    python benchmarks/bench_render.py                       # GIF (and MP4 where ffmpeg is found)
    python benchmarks/bench_render.py --seconds 120 --size 320x240 --fps 12.5 --rounds 3
    python benchmarks/bench_render.py --baseline 10         # also FuncAnimation + PillowWriter, 10 s

Makes one synthetic take of ``--seconds`` (``hands_data.synth.generate_long_take``: claps, then
hand-over / activity / take-back cycles, with audio and a transcript, so the picture has
phases, transfers and subtitles) and converts it, then runs ``hands-data render DS TAKE -o FILE``
in a fresh process ``--rounds`` times: the whole command, Python's start and the imports
included, through reading the take under the dataset's lock, drawing, encoding and the atomic
rename. Prints its wall time (the best round), its CPU time (user + system, the child and
ffmpeg), the time per frame, the file's size and the command's peak memory. Every part runs in
a process of its own, so that no peak memory is another part's.

``--baseline S`` draws the first S seconds the plain way for comparison, in a process of its
own: a matplotlib ``FuncAnimation`` that redraws the whole figure for every frame, saved by
``PillowWriter`` (which keeps every frame in memory as RGBA until the end): the same still
figure, the bones as one ``LineCollection`` (no shadows, heads, texts or phase colours, so
less than the command draws).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _child(args: list[str], *, quiet: bool = True) -> tuple[float, float, float, str]:
    """Run ``python ARGS`` in a fresh process: its wall and CPU seconds (with its children), its
    peak RSS (MB) and its standard error."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, *args], stdout=None if not quiet else subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    err = proc.stderr.read() if proc.stderr else ""
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(args)} failed:\n{err}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, err


def make_dataset(tmp: Path, seconds: float) -> None:
    """(In a child) one synthetic take of ``seconds``, converted to ``tmp/ds``; prints the take id."""
    from hands_data.pipeline.conversion import convert
    from hands_data.synth import generate_long_take, write_take

    take = generate_long_take(seconds, activity="mount-mic", seed=1, audio_rate=16000)
    write_take(take, tmp / "src" / take.pair / take.activity_id)
    report = convert(tmp / "src", tmp / "ds", workers=1)
    assert report.ok, report.failed
    print(take.take_id, file=sys.stderr)


def bench(ds: Path, take: str, out: Path, *, size: str, fps: float | None, rounds: int) -> None:
    args = ["render", str(ds), take, "-o", str(out), "--size", size, "--force"]
    if fps is not None:
        args += ["--fps", f"{fps:g}"]
    code = "from hands_data.cli.main import main; main()"
    runs = [_child(["-c", code, *args]) for _ in range(rounds)]
    wall, cpu, peak, err = min(runs)
    m = re.search(r"(\d+) frames at", err)
    n = int(m.group(1)) if m else 0
    mb = out.stat().st_size / 1e6
    walls = ", ".join(f"{r[0]:.1f}" for r in runs)
    print(f"hands-data {' '.join(['render', 'DS', take, *args[3:]])}")
    print(f"  {n} frames in {wall:.1f} s wall (rounds: {walls}), {cpu:.1f} s CPU "
          f"({wall / max(n, 1) * 1e3:.1f} ms a frame), {mb:.2f} MB ({mb / max(n, 1) * 1e3:.1f} kB a frame); "
          f"peak memory {peak:.0f} MB")


def baseline(ds: Path, take: str, out: Path, *, size: tuple[int, int], seconds: float) -> None:
    """(In a child) FuncAnimation + PillowWriter over the same figure, redrawn whole for every frame."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.collections import LineCollection

    from hands_data.stats.render import _load, _plan, _Scene
    from hands_data.store.dataset import open_dataset

    loaded = _load(open_dataset(ds), take)
    plan, current = _plan(loaded, None, None, seconds, size)
    scene = _Scene(loaded, plan, current)
    bones = LineCollection([], colors="#2f6db3", linewidths=2.4)
    scene.ax.add_collection(bones)
    px = scene.ax.transData.inverted()

    def update(i: int) -> list:
        segs = []
        for k, groups in enumerate(scene._groups):
            xy = px.transform(scene._actor_px[k][i])
            for chain, _, _ in groups:
                c = chain[chain >= 0]
                segs += [xy[[a, b]] for a, b in zip(c, c[1:], strict=False)]
        bones.set_segments(segs)
        return [bones]

    anim = FuncAnimation(scene.fig, update, frames=plan.n_frames, blit=False, repeat=False)
    t0 = time.perf_counter()
    anim.save(str(out), writer=PillowWriter(fps=plan.fps), dpi=scene.dpi)
    dt = time.perf_counter() - t0
    print(f"{plan.n_frames} {dt:.3f}", file=sys.stderr)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the take (>= 45)")
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--fps", type=float, default=None, help="default: the take's rate (25)")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--baseline", type=float, default=0.0, metavar="S",
                    help="also draw the first S seconds with FuncAnimation + PillowWriter")
    ap.add_argument("--keep", type=Path, default=None, help="write the take, dataset and pictures here")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)  # make DIR SECONDS | baseline DIR TAKE SIZE S
    args = ap.parse_args(argv)

    if args.child:
        what, folder, *rest = args.child
        if what == "make":
            make_dataset(Path(folder), float(rest[0]))
        else:
            w, h = (int(v) for v in rest[1].lower().split("x"))
            baseline(Path(folder) / "ds", rest[0], Path(folder) / "baseline.gif", size=(w, h), seconds=float(rest[2]))
        return

    with tempfile.TemporaryDirectory() as t:
        tmp = args.keep or Path(t)
        tmp.mkdir(parents=True, exist_ok=True)
        me = str(Path(__file__).resolve())
        wall, _, _, err = _child([me, "--child", "make", str(tmp), f"{args.seconds:g}"])
        take = err.strip().splitlines()[-1]
        print(f"take {take}: {args.seconds:g} s, made and converted in {wall:.1f} s")
        ds = tmp / "ds"
        bench(ds, take, tmp / "take.gif", size=args.size, fps=args.fps, rounds=args.rounds)
        if shutil.which("ffmpeg"):
            bench(ds, take, tmp / "take.mp4", size=args.size, fps=args.fps, rounds=args.rounds)
        else:
            print("mp4: ffmpeg not found, not timed")
        if args.baseline:
            _, cpu, peak, err = _child([me, "--child", "baseline", str(tmp), take, args.size, f"{args.baseline:g}"])
            n, dt = err.strip().splitlines()[-1].split()
            size_mb = (tmp / "baseline.gif").stat().st_size / 1e6
            print(f"baseline: FuncAnimation + PillowWriter, the first {args.baseline:g} s ({n} frames): "
                  f"{float(dt):.1f} s to save ({float(dt) / int(n) * 1e3:.1f} ms a frame), {size_mb:.2f} MB; "
                  f"peak memory {peak:.0f} MB")


if __name__ == "__main__":
    main()
