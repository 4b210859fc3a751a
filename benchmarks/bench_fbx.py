"""Benchmark: read and sample a Captury-size FBX with hands-data, beside ufbx on the same file.

The file (2 actors x 69 joints x 7,500 frames at 25 Hz by default) is written by
``hands_data.io.fbx.write_fbx`` into a temporary folder. hands-data's time is ``read_fbx``
(parse, build the scene, evaluate every curve on the frame grid, compose transforms, build the
Motions). ufbx (the ``fbx-oracle`` extra) runs in a subprocess, because its 0.0.5 Python
binding can crash: its time is ``load_file`` plus, for every frame, ``evaluate_transform`` of
every node composed into world positions in numpy (what a Python user of ufbx has to do to get
the same result; ufbx has no batched per-frame evaluation in the binding).

The two take turns for ``--rounds`` rounds (a burst of load on a shared machine slows both);
each round prints hands-data's best of ``--repeat`` reads, ufbx's load and their ratio, and the
summary the minimum and the median of the ratios (wall time; CPU time beside it).

Usage::

    python benchmarks/bench_fbx.py [--frames 7500] [--repeat 3] [--rounds 3] [--ufbx-frames N] [--skip-ufbx]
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

import numpy as np

from hands_data.domain.motion import Motion
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.io.fbx import read_fbx, write_fbx
from hands_data.kinematics.rotations import euler_to_rotmat

_UFBX_CHILD = r"""
import ctypes, json, os, sys, time
import numpy as np
import ufbx
inc = ctypes.pythonapi.Py_IncRef
inc.argtypes = [ctypes.py_object]
inc.restype = None
def elements(lst):
    out = [lst[i] for i in range(len(lst))]
    for o in out:
        inc(o)
    return out
def trs(tr):
    (tx, ty, tz), (x, y, z, w), (sx, sy, sz) = tr.translation, tr.rotation, tr.scale
    m = np.eye(4)
    m[:3, :3] = np.array([[1-2*(y*y+z*z), 2*(x*y-z*w), 2*(x*z+y*w)],
                          [2*(x*y+z*w), 1-2*(x*x+z*z), 2*(y*z-x*w)],
                          [2*(x*z-y*w), 2*(y*z+x*w), 1-2*(x*x+y*y)]]) * np.array([sx, sy, sz])
    m[:3, 3] = (tx, ty, tz)
    return m
t0, c0 = time.perf_counter(), time.process_time()
scene = ufbx.load_file(sys.argv[1])
inc(scene)
t1, c1 = time.perf_counter(), time.process_time()
nodes = elements(scene.nodes)
stacks = elements(scene.anim_stacks)
idx = {n.element_id: i for i, n in enumerate(nodes)}
parents = [idx[n.parent.element_id] if n.parent is not None else -1 for n in nodes]
order = sorted(range(len(nodes)), key=lambda i: nodes[i].node_depth)
fps = scene.settings.frames_per_second
stack = stacks[0]
anim = stack.anim
inc(anim)
n_frames = int(round((stack.time_end - stack.time_begin) * fps)) + 1
frames = min(n_frames, int(sys.argv[2]))
world = np.empty((len(nodes), 4, 4))
pos = np.empty((frames, len(nodes), 3))
for f in range(frames):
    t = stack.time_begin + f / fps
    for i in order:
        loc = trs(nodes[i].evaluate_transform(anim, float(t)))
        world[i] = world[parents[i]] @ loc if parents[i] >= 0 else loc
    pos[f] = world[:, :3, 3]
t2 = time.perf_counter()
print(json.dumps({"load_s": t1 - t0, "load_cpu_s": c1 - c0, "sample_s": t2 - t1, "frames": frames,
                  "total_frames": n_frames, "nodes": len(nodes)}))
sys.stdout.flush()
os._exit(0)
"""


def captury_like(n_frames: int, seed: int, x: float = 0.0) -> Motion:
    """A Captury-69 motion at 25 Hz with random smooth rotations and a moving root."""
    rng = np.random.default_rng(seed)
    names = [j.name for j in CAPTURY69.joints]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[j.parent] if j.parent else -1 for j in CAPTURY69.joints])
    offsets = np.array([j.rest_offset for j in CAPTURY69.joints], dtype=np.float64)
    t = np.arange(n_frames) / 25.0
    shape = (1, len(names), 3)
    angles = rng.uniform(5, 60, shape) * np.sin(
        2 * np.pi * rng.uniform(0.1, 1.5, shape) * t[:, None, None] + rng.uniform(0, 6.3, shape))
    rot = euler_to_rotmat(angles, "ZXY", extrinsic=False)
    trans = np.broadcast_to(offsets, (n_frames, len(names), 3)).copy()
    trans[:, 0] = offsets[0] + np.stack([x + np.sin(t), 0.05 * np.sin(3 * t), np.cos(t)], -1)
    return Motion(tuple(names), parents, offsets, rot, trans, 40_000_000)


def time_ufbx(path: Path, frames: int, timeout: float) -> dict | None:
    try:
        proc = subprocess.run([sys.executable, "-c", _UFBX_CHILD, str(path), str(frames)],
                              capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        print(f"ufbx: timed out after {timeout:.0f} s")
        return None
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
        print(f"ufbx: failed (exit {proc.returncode}): {tail[0]}")
        return None
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=7500)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--skip-ufbx", action="store_true")
    ap.add_argument("--ufbx-frames", type=int, default=0,
                    help="sample only this many frames with ufbx and extrapolate (0: all)")
    ap.add_argument("--timeout", type=float, default=900.0)
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="bench-fbx-") as tmp:
        path = Path(tmp) / "captury_size.fbx"
        motions = {"primary": captury_like(args.frames, 1), "robot": captury_like(args.frames, 2, 1.2)}
        t = time.perf_counter()
        write_fbx(motions, path)
        t_write = time.perf_counter() - t
        size_mb = path.stat().st_size / 1e6
        print(f"file: 2 actors x 69 joints x {args.frames} frames @ 25 Hz, {size_mb:.1f} MB "
              f"(write_fbx {t_write:.2f} s)")
        frames = args.ufbx_frames or args.frames
        ratios, cpu_ratios, bests = [], [], []
        for r in range(args.rounds):
            times, cpu = [], []
            for _ in range(args.repeat):
                t, c = time.perf_counter(), time.process_time()
                out = read_fbx(path)
                times.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
            assert all(m.n_frames == args.frames for m in out.values())
            del out
            ours = min(times)
            bests.append(ours)
            print(f"round {r + 1}: hands-data read_fbx (parse + sample every frame + Motion): best "
                  f"{ours:.3f} s of {args.repeat} (median {statistics.median(times):.3f} s; CPU best "
                  f"{min(cpu):.3f} s)")
            if args.skip_ufbx:
                continue
            res = time_ufbx(path, frames, args.timeout)
            if res is None:
                return 1
            sample = res["sample_s"] * res["total_frames"] / res["frames"]
            note = "" if res["frames"] == res["total_frames"] else (
                f" (sampled {res['frames']} frames, scaled to {res['total_frames']})")
            ratios.append(ours / res["load_s"])
            cpu_ratios.append(min(cpu) / res["load_cpu_s"])
            print(f"round {r + 1}: ufbx 0.0.5 load_file {res['load_s']:.3f} s (CPU "
                  f"{res['load_cpu_s']:.3f} s); per-frame evaluate_transform of {res['nodes']} nodes: "
                  f"{sample:.3f} s{note}; read_fbx / ufbx load {ratios[-1]:.2f}x (CPU "
                  f"{cpu_ratios[-1]:.2f}x), ufbx load + sample / read_fbx "
                  f"{(res['load_s'] + sample) / ours:.1f}x")
        print(f"hands-data read_fbx over {len(bests)} rounds: best {min(bests):.3f} s, median of the "
              f"rounds' bests {statistics.median(bests):.3f} s")
        if ratios:
            print(f"read_fbx / ufbx native load over {len(ratios)} rounds: min {min(ratios):.2f}x, "
                  f"median {statistics.median(ratios):.2f}x (CPU time: min {min(cpu_ratios):.2f}x, "
                  f"median {statistics.median(cpu_ratios):.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
