"""Benchmark: hands-data's BVH read + forward kinematics against bvhio's, on one Captury-sized take.

Generates a 5-minute take (7,500 frames at 25 Hz) on the Captury-69 skeleton with smooth random
rotations inside the profile's joint limits, writes it with ``write_bvh`` in millimetres to a
temporary folder, then times, each in a fresh subprocess (so that peak memory is its own):

* hands-data: ``read_bvh(path)`` + ``motion.world_positions()`` (best of ``--repeat`` runs,
  and the first, cold, run);
* bvhio: ``readAsHierarchy(path)``, then per frame ``loadPose(frame)`` and ``PositionWorld``
  of every joint. ``--bvhio-frames N`` times the per-frame part on the first N frames only and
  extrapolates it linearly (the output says so).

Prints both times, the ratio and each side's peak resident memory (``resource.getrusage``).
Usage: ``.venv/bin/python benchmarks/bench_bvh.py [--frames 7500] [--bvhio-frames N]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hands_data.motion import Motion


def _peak_rss_mib() -> float:
    """Peak resident set size of this process in MiB (Linux reports KiB)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib / 1024.0 if sys.platform != "darwin" else kib / 2**20


def make_take(n_frames: int, seed: int = 0) -> Motion:
    """A Captury-69 :class:`Motion` with smooth random rotations inside the profile's limits."""
    from hands_data.conventions import CAPTURY_FRAME_PERIOD_NS
    from hands_data.kinematics.rotations import euler_to_rotmat
    from hands_data.motion import Motion
    from hands_data.skeleton_profile import CAPTURY69

    rng = np.random.default_rng(seed)
    joints = CAPTURY69.joints
    names = [j.name for j in joints]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[j.parent] if j.parent else -1 for j in joints], dtype=np.intp)
    offsets = np.array([j.rest_offset for j in joints], dtype=np.float64)
    t = np.arange(n_frames) / 25.0
    order = "ZXY"
    angles = np.zeros((n_frames, len(joints), 3))
    for j, jp in enumerate(joints):
        for axis, (lo, hi) in zip(jp.rotation_axes, jp.rotation_limits_deg, strict=True):
            # a few slow sinusoids with random phases, scaled into the joint's range
            freqs = rng.uniform(0.05, 0.8, 3)
            phases = rng.uniform(0, 2 * np.pi, 3)
            s = np.sin(2 * np.pi * freqs[None] * t[:, None] + phases[None]).sum(axis=1) / 3.0
            mid, half = (lo + hi) / 2.0, (hi - lo) / 2.0
            angles[:, j, order.index(axis)] = mid + 0.8 * half * s
    rot = euler_to_rotmat(angles, order, extrinsic=False)
    trans = np.broadcast_to(offsets, (n_frames, len(joints), 3)).copy()
    walk = np.cumsum(rng.normal(0, 0.01, (n_frames, 2)), axis=0)
    trans[:, 0, 0] = walk[:, 0]
    trans[:, 0, 2] = walk[:, 1]
    trans[:, 0, 1] = offsets[0, 1] + 0.02 * np.sin(2 * np.pi * 1.8 * t)
    return Motion(
        joint_names=tuple(names), parents=parents, offsets=offsets, local_rotations=rot,
        local_translations=trans, frame_period_ns=CAPTURY_FRAME_PERIOD_NS, actor="Bench",
    )


def _child_hands(path: str, repeat: int) -> dict[str, Any]:
    from hands_data.io.bvh import read_bvh

    times = []
    checksum = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        motion = read_bvh(path, unit="mm")
        pos = motion.world_positions()
        times.append(time.perf_counter() - t0)
        checksum = float(pos[-1].sum())
        del motion, pos
    return {"cold_s": times[0], "best_s": min(times), "times_s": times,
            "peak_rss_mib": _peak_rss_mib(), "checksum": checksum}


def _child_bvhio(path: str, frames: int | None) -> dict[str, Any]:
    import bvhio

    t0 = time.perf_counter()
    root = bvhio.readAsHierarchy(path)
    t_read = time.perf_counter() - t0
    layout = [j for j, _, _ in root.layout()]
    n_total = len(root.Keyframes)
    n = n_total if frames is None else min(frames, n_total)
    t1 = time.perf_counter()
    checksum = 0.0
    for f in range(n):
        root.loadPose(f)
        for joint in layout:
            p = joint.PositionWorld
            checksum += p.x
    t_fk = time.perf_counter() - t1
    return {"read_s": t_read, "fk_s": t_fk, "frames_timed": n, "frames_total": n_total,
            "peak_rss_mib": _peak_rss_mib(), "checksum": checksum}


def _run_child(args: list[str]) -> dict[str, Any]:
    out = subprocess.run([sys.executable, __file__, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=7500, help="frames in the take (default 7500 = 5 min at 25 Hz)")
    ap.add_argument("--bvhio-frames", type=int, default=None,
                    help="time bvhio's per-frame FK on the first N frames and extrapolate (default: all)")
    ap.add_argument("--repeat", type=int, default=5, help="hands-data runs (best is reported)")
    ap.add_argument("--skip-bvhio", action="store_true", help="time hands-data only")
    ap.add_argument("--child-hands", help=argparse.SUPPRESS)
    ap.add_argument("--child-bvhio", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child_hands:
        print(json.dumps(_child_hands(a.child_hands, a.repeat)))
        return 0
    if a.child_bvhio:
        print(json.dumps(_child_bvhio(a.child_bvhio, a.bvhio_frames)))
        return 0

    from hands_data.io.bvh import write_bvh

    with tempfile.TemporaryDirectory(prefix="bench_bvh_") as tmp:
        path = Path(tmp) / "captury69_5min.bvh"
        t0 = time.perf_counter()
        motion = make_take(a.frames)
        t_gen = time.perf_counter() - t0
        t0 = time.perf_counter()
        write_bvh(motion, path, unit="mm")
        t_write = time.perf_counter() - t0
        size_mb = path.stat().st_size / 1e6
        n_j = motion.n_joints
        del motion
        print(f"take: {a.frames} frames x {n_j} joints, {size_mb:.1f} MB BVH (mm); "
              f"generated in {t_gen:.2f} s, write_bvh {t_write:.2f} s")

        hd = _run_child(["--child-hands", str(path), "--repeat", str(a.repeat)])
        print(f"hands-data read_bvh + world_positions: best {hd['best_s']:.3f} s of {a.repeat} "
              f"(cold {hd['cold_s']:.3f} s), peak RSS {hd['peak_rss_mib']:.0f} MiB")
        if a.skip_bvhio:
            return 0
        args = ["--child-bvhio", str(path)]
        if a.bvhio_frames is not None:
            args += ["--bvhio-frames", str(a.bvhio_frames)]
        bv = _run_child(args)
        n_t, n_all = int(bv["frames_timed"]), int(bv["frames_total"])
        fk_s = float(bv["fk_s"]) * (n_all / n_t if n_t else 0.0)
        total = float(bv["read_s"]) + fk_s
        note = "" if n_t == n_all else f" (per-frame part timed on {n_t} of {n_all} frames, extrapolated linearly)"
        print(f"bvhio readAsHierarchy {bv['read_s']:.2f} s + loadPose/PositionWorld {fk_s:.2f} s "
              f"= {total:.2f} s{note}, peak RSS {bv['peak_rss_mib']:.0f} MiB")
        print(f"ratio (bvhio / hands-data best): {total / float(hd['best_s']):.0f}x "
              f"(cold: {total / float(hd['cold_s']):.0f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
