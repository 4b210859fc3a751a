"""Benchmark: hands-data's BVH read + forward kinematics against bvhio's, on one Captury-sized take.

Generates a 5-minute take (7,500 frames at 25 Hz) on the Captury-69 skeleton with smooth random
rotations inside the profile's joint limits, writes it with ``write_bvh`` in millimetres to a
temporary folder, then times, each in a fresh subprocess (so that peak memory is its own):

* hands-data: ``read_bvh(path)`` + ``motion.world_positions()`` (best of ``--repeat`` runs,
  and the first, cold, run);
* bvhio: ``readAsHierarchy(path)``, then per frame ``loadPose(frame)`` and ``PositionWorld``
  of every joint. ``--bvhio-frames N`` times the per-frame part on the first N frames only and
  extrapolates it linearly (the output says so).

The two sides take turns for ``--rounds`` rounds (so that a burst of load on a shared machine
slows both); each round prints both times, their ratio and each side's peak resident memory
(``resource.getrusage``), and the summary gives the minimum and the median of the ratios and of
hands-data's times. Wall time is what is compared (CPU time is printed beside it: hands-data
parses large files in several threads). The positions are compared too: hands-data's world
positions against bvhio's ``PositionWorld`` at the first, middle and last timed frames.

Usage: ``.venv/bin/python benchmarks/bench_bvh.py [--frames 7500] [--rounds 3] [--bvhio-frames N]``.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from hands_data.domain.motion import Motion


def _peak_rss_mib() -> float:
    """Peak resident set size of this process in MiB (Linux reports KiB)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib / 1024.0 if sys.platform != "darwin" else kib / 2**20


def make_take(n_frames: int, seed: int = 0) -> Motion:
    """A Captury-69 :class:`Motion` with smooth random rotations inside the profile's limits."""
    from hands_data.domain.conventions import CAPTURY_FRAME_PERIOD_NS
    from hands_data.domain.motion import Motion
    from hands_data.domain.skeleton_profile import CAPTURY69
    from hands_data.kinematics.rotations import euler_to_rotmat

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


def _sample_frames(n: int) -> list[int]:
    return sorted({0, n // 2, max(n - 1, 0)}) if n else []


def _child_hands(path: str, repeat: int, frames: int) -> dict[str, Any]:
    from hands_data.io.bvh import read_bvh

    times, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        motion = read_bvh(path, unit="mm")
        pos = motion.world_positions()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        sample = (pos[_sample_frames(frames)] * 1000.0).tolist()  # mm, as bvhio gives them
        names = list(motion.joint_names)
        del motion, pos
    return {"times_s": times, "cpu_s": cpu, "peak_rss_mib": _peak_rss_mib(), "sample_mm": sample,
            "names": names}


def _child_bvhio(path: str, frames: int | None) -> dict[str, Any]:
    import bvhio

    t0, c0 = time.perf_counter(), time.process_time()
    root = bvhio.readAsHierarchy(path)
    t_read, c_read = time.perf_counter() - t0, time.process_time() - c0
    layout = [j for j, _, _ in root.layout()]
    n_total = len(root.Keyframes)
    n = n_total if frames is None else min(frames, n_total)
    keep = set(_sample_frames(n))
    sample = []
    t1, c1 = time.perf_counter(), time.process_time()
    for f in range(n):
        root.loadPose(f)
        rows = [joint.PositionWorld for joint in layout]
        if f in keep:
            sample.append([[p.x, p.y, p.z] for p in rows])
    t_fk, c_fk = time.perf_counter() - t1, time.process_time() - c1
    return {"read_s": t_read, "fk_s": t_fk, "read_cpu_s": c_read, "fk_cpu_s": c_fk, "frames_timed": n,
            "frames_total": n_total, "peak_rss_mib": _peak_rss_mib(), "sample_mm": sample,
            "names": [j.Name for j in layout]}


def _run_child(args: list[str]) -> dict[str, Any]:
    out = subprocess.run([sys.executable, __file__, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=7500, help="frames in the take (default 7500 = 5 min at 25 Hz)")
    ap.add_argument("--bvhio-frames", type=int, default=None,
                    help="time bvhio's per-frame FK on the first N frames and extrapolate (default: all)")
    ap.add_argument("--repeat", type=int, default=5, help="hands-data runs per round (its best is the round's)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of hands-data and bvhio taking turns")
    ap.add_argument("--skip-bvhio", action="store_true", help="time hands-data only")
    ap.add_argument("--child-hands", help=argparse.SUPPRESS)
    ap.add_argument("--child-bvhio", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child_hands:
        print(json.dumps(_child_hands(a.child_hands, a.repeat, a.bvhio_frames or a.frames)))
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
        hands_args = ["--child-hands", str(path), "--repeat", str(a.repeat), "--frames", str(a.frames)]
        bvhio_args = ["--child-bvhio", str(path)]
        if a.bvhio_frames is not None:
            hands_args += ["--bvhio-frames", str(a.bvhio_frames)]
            bvhio_args += ["--bvhio-frames", str(a.bvhio_frames)]
        ratios, cpu_ratios, hd_best, hd_all = [], [], [], []
        for r in range(a.rounds):
            hd = _run_child(hands_args)
            best = min(hd["times_s"])
            hd_best.append(best)
            hd_all += hd["times_s"]
            print(f"round {r + 1}: hands-data read_bvh + world_positions: best {best:.3f} s of "
                  f"{a.repeat} (median {statistics.median(hd['times_s']):.3f} s, first "
                  f"{hd['times_s'][0]:.3f} s; CPU best {min(hd['cpu_s']):.3f} s), peak RSS "
                  f"{hd['peak_rss_mib']:.0f} MiB")
            if a.skip_bvhio:
                continue
            bv = _run_child(bvhio_args)
            n_t, n_all = int(bv["frames_timed"]), int(bv["frames_total"])
            scale = n_all / n_t if n_t else 0.0
            fk_s = float(bv["fk_s"]) * scale
            total = float(bv["read_s"]) + fk_s
            cpu_total = float(bv["read_cpu_s"]) + float(bv["fk_cpu_s"]) * scale
            note = "" if n_t == n_all else f" (per-frame part timed on {n_t} of {n_all} frames, extrapolated linearly)"
            ours = np.asarray(hd["sample_mm"])
            theirs = np.asarray(bv["sample_mm"])
            same_names = [n.split(":")[-1] for n in bv["names"]] == hd["names"]
            err = float(np.max(np.abs(ours - theirs))) if same_names and ours.shape == theirs.shape else float("nan")
            ratios.append(total / best)
            cpu_ratios.append(cpu_total / min(hd["cpu_s"]))
            print(f"round {r + 1}: bvhio readAsHierarchy {bv['read_s']:.2f} s + loadPose/PositionWorld "
                  f"{fk_s:.2f} s = {total:.2f} s{note}, peak RSS {bv['peak_rss_mib']:.0f} MiB; "
                  f"ratio bvhio / hands-data {total / best:.0f}x (CPU {cpu_ratios[-1]:.0f}x); "
                  f"positions: largest difference {err:.2e} mm over {ours.shape[0]} frames x "
                  f"{ours.shape[1] if ours.ndim > 1 else 0} joints")
        print(f"hands-data over {len(hd_best)} rounds: best {min(hd_best):.3f} s, median of the "
              f"rounds' bests {statistics.median(hd_best):.3f} s, median of all runs "
              f"{statistics.median(hd_all):.3f} s")
        if ratios:
            print(f"ratio bvhio / hands-data over {len(ratios)} rounds: min {min(ratios):.0f}x, "
                  f"median {statistics.median(ratios):.0f}x, max {max(ratios):.0f}x (CPU time: min "
                  f"{min(cpu_ratios):.0f}x, median {statistics.median(cpu_ratios):.0f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
