"""Benchmark: read and sample a Captury-size FBX with hands-data, beside ufbx on the same file.

The file (2 actors x 69 joints x 7,500 frames at 25 Hz by default) is written by
``hands_data.io.fbx.write_fbx`` into a temporary folder. hands-data's time is ``read_fbx``
(parse, build the scene, evaluate every curve on the frame grid, compose transforms, build the
Motions). ufbx (the ``fbx-oracle`` extra) runs in a subprocess, because its 0.0.5 Python
binding can crash: its time is ``load_file`` plus, for every frame, ``evaluate_transform`` of
every node composed into world positions in numpy (what a Python user of ufbx has to do to get
the same result; ufbx has no batched per-frame evaluation in the binding).

Usage::

    python benchmarks/bench_fbx.py [--frames 7500] [--repeat 3] [--skip-ufbx]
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

from hands_data.io.fbx import read_fbx, write_fbx
from hands_data.kinematics.rotations import euler_to_rotmat
from hands_data.motion import Motion
from hands_data.skeleton_profile import CAPTURY69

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
t0 = time.perf_counter()
scene = ufbx.load_file(sys.argv[1])
inc(scene)
t1 = time.perf_counter()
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
print(json.dumps({"load_s": t1 - t0, "sample_s": t2 - t1, "frames": frames,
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
        times = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            out = read_fbx(path)
            times.append(time.perf_counter() - t)
        assert all(m.n_frames == args.frames for m in out.values())
        ours = statistics.median(times)
        print(f"hands-data read_fbx (parse + sample + Motion): median {ours:.3f} s, "
              f"best {min(times):.3f} s over {args.repeat} runs")
        if args.skip_ufbx:
            return 0
        frames = args.ufbx_frames or args.frames
        res = time_ufbx(path, frames, args.timeout)
        if res is None:
            return 1
        sample = res["sample_s"] * res["total_frames"] / res["frames"]
        total = res["load_s"] + sample
        note = "" if res["frames"] == res["total_frames"] else (
            f" (sampled {res['frames']} frames, scaled to {res['total_frames']})")
        print(f"ufbx 0.0.5 load_file: {res['load_s']:.3f} s; per-frame evaluate_transform of "
              f"{res['nodes']} nodes: {sample:.3f} s{note}; total {total:.3f} s")
        print(f"ratio ufbx / hands-data: load only {res['load_s'] / ours:.2f}x, "
              f"load + sample {total / ours:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
