"""MCAP export: time and size of a 5-minute two-actor take, and the encoding choices behind it.

    python benchmarks/bench_mcap.py                 # all parts, 7,500 frames
    python benchmarks/bench_mcap.py --only export   # export | grid | skeleton
    python benchmarks/bench_mcap.py --frames 1500

Parts:
* export: ``write_take_mcap`` with the defaults (zstd, 1 MiB chunks, 48 kHz mono audio, two
  handovers, three utterances): wall time, file size, messages; then the time to read every
  message back, and to seek to t = 150 s (first message at or after it) through the index.
  Target (issue 5): < 10 s.
* grid: compression (zstd, lz4, none) x chunk size (256 KiB .. 16 MiB): write time, size,
  seek time.
* skeleton: one actor's ``/<actor>/skeleton`` topic alone, encoded five ways: the template
  (our writer: one entity, a sphere per joint + two line lists), the same message through
  ``json.dumps`` of dicts, one entity per joint, line lists only (no spheres), and the
  template with 0.1 mm numbers (``%.4f``) instead of float32-exact ``%.9g``.
Numbers in docs/mcap.md come from this script.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _motions import long_motion
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from hands_data.domain.records import Actor, Handover, SyncInfo, Take, Utterance
from hands_data.domain.skeleton_profile import hand_joints
from hands_data.domain.takedata import ActorFrames, TakeData, skeleton_from_motion
from hands_data.export import mcap as mc
from hands_data.export.mcap import templates as tp
from hands_data.export.mcap.topics import FrameTopic, skeleton_frame_topic

PERIOD = 40_000_000


def synthetic_take(n: int, rate: int = 48000) -> TakeData:
    actors, records = [], []
    for name, seed, x in (("primary", 1, 0.0), ("robot", 2, 0.6)):
        m = long_motion(n, seed, x)
        sk = skeleton_from_motion(m)
        actors.append(ActorFrames(name, sk, m.world_positions().astype(np.float32),
                                  m.local_unitquats().astype(np.float32)))
        records.append(Actor(name=name, role=name, skeleton_id=sk.skeleton_id, source=f"{name}.bvh",
                             source_format="bvh", n_frames=n))
    take = Take(take_id="P01-P02_hammer-nail", pair="P01-P02", activity_id="hammer-nail",
                frame_period_ns=PERIOD, n_frames=n, actors=records,
                sync=SyncInfo(offset_ns=1_234_000_000, drift_ppm=35.0, verdict="good"))
    hs = [Handover(handover_id=f"h{i}", take_id=take.take_id, kind=k, start_frame=s, end_frame=s + 60,
                   duration_ns=61 * PERIOD, rot_world=(0.3, 1.1, 0.2), rot_direction_world=(1, 0, 0))
          for i, (k, s) in enumerate((("hand-over", n // 4), ("take-back", n // 2)))]
    us = [Utterance(take_id=take.take_id, index=i, start_ns=s * PERIOD, end_ns=(s + 50) * PERIOD,
                    speaker="primary", text="pass it over") for i, s in enumerate((10, n // 3, n // 2))]
    k = np.arange(int(rate * (1.3 + n * PERIOD / 1e9 + 1)))
    noise = np.random.default_rng(0).normal(0.0, 0.05, len(k))  # speech-like: barely compressible
    audio = (0.2 * np.sin(2 * np.pi * 220 * k / rate) + noise).astype(np.float32)[:, None]
    return TakeData(take=take, actors=actors, handovers=hs, utterances=us, audio=(audio, rate))


def _read_times(path: Path, t_seek: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    with open(path, "rb") as fh:
        for _ in make_reader(fh, validate_crcs=True).iter_messages():
            pass
    full = time.perf_counter() - t0
    t0 = time.perf_counter()
    with open(path, "rb") as fh:
        next(iter(make_reader(fh).iter_messages(starting_at=t_seek)))
    return full, time.perf_counter() - t0


def bench_export(data: TakeData, tmp: Path, repeat: int) -> None:
    path = tmp / "take.mcap"
    runs, cpu = [], []
    for _ in range(repeat):
        c0 = time.process_time()
        runs.append(mc.write_take_mcap(data, path, overwrite=True))
        cpu.append(time.process_time() - c0)
    s = min(runs, key=lambda r: r.elapsed_s)
    times = sorted(r.elapsed_s for r in runs)
    full, seek = _read_times(path, data.n_frames * PERIOD // 2)
    print(f"export (best of {repeat}; wall {', '.join(f'{t:.2f}' for t in times)} s; "
          f"CPU {', '.join(f'{t:.2f}' for t in sorted(cpu))} s; load {os.getloadavg()[0]:.1f}):")
    print(f"  {data.n_frames} frames x {len(data.actors)} actors in {s.elapsed_s:.2f} s, "
          f"{s.size_bytes / 1e6:.1f} MB, {s.n_messages} messages "
          f"({s.size_bytes / s.n_messages:.0f} B/message); read all {full:.2f} s; seek {seek * 1e3:.0f} ms")
    for topic, n in s.message_counts.items():
        print(f"    {topic:20s} {n}")
    no_audio = mc.write_take_mcap(data, tmp / "na.mcap", overwrite=True, audio=False)
    print(f"  without audio: {no_audio.elapsed_s:.2f} s, {no_audio.size_bytes / 1e6:.1f} MB")


def bench_grid(data: TakeData, tmp: Path) -> None:
    print("grid: compression x chunk size (audio off, to isolate the motion topics)")
    print(f"  {'compression':11s} {'chunk':>8s} {'write s':>8s} {'MB':>7s} {'seek ms':>8s}")
    for comp in ("zstd", "lz4", "none"):
        for chunk in (256 << 10, 1 << 20, 4 << 20, 16 << 20):
            path = tmp / f"{comp}-{chunk}.mcap"
            s = mc.write_take_mcap(data, path, overwrite=True, audio=False, compression=comp, chunk_size=chunk)
            _, seek = _read_times(path, data.n_frames * PERIOD // 2)
            print(f"  {comp:11s} {chunk >> 10:>6d}Ki {s.elapsed_s:8.2f} {s.size_bytes / 1e6:7.1f} {seek * 1e3:8.1f}")
            path.unlink()


def _write_topic(messages: list[bytes]) -> int:
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=mc.DEFAULT_CHUNK_SIZE, compression=CompressionType.ZSTD)
    w.start()
    sid = w.register_schema("foxglove.SceneUpdate", "jsonschema", mc.foxglove_schema("foxglove.SceneUpdate"))
    cid = w.register_channel("/primary/skeleton", "json", sid)
    for i, m in enumerate(messages):
        w.add_message(cid, i * PERIOD, m, i * PERIOD)
    w.finish()
    return len(buf.getvalue())


def _dict_message(actor: ActorFrames, f: int, hands: set[int], style: tp.Style) -> dict:
    p = actor.positions[f].tolist()
    parents = [j.parent for j in actor.skeleton.joints]
    spheres = [tp.sphere(tp.vec(*p[k]), style.hand_joint_diameter if k in hands else style.joint_diameter,
                         style.hand if k in hands else style.body) for k in range(len(p))]
    lines = []
    for is_hand in (False, True):
        bones = [(q, j) for j, q in enumerate(parents) if q >= 0 and (q in hands) == is_hand]
        pts = sorted({k for b in bones for k in b})
        local = {k: i for i, k in enumerate(pts)}
        lines.append({"type": 2, "pose": {"position": tp.vec(0, 0, 0), "orientation": tp.IDENTITY},
                      "thickness": 0.01, "scale_invariant": False, "points": [tp.vec(*p[k]) for k in pts],
                      "color": tp.rgba(style.hand if is_hand else style.body), "colors": [],
                      "indices": [local[k] for b in bones for k in b]})
    ts = tp.time_json(f * PERIOD)
    return {"deletions": [], "entities": [tp.entity("primary/skeleton", ts, spheres=spheres, lines=lines)]}


def bench_skeleton(data: TakeData) -> None:
    actor = data.actors[0]
    n = data.n_frames
    t_ns = data.t_ns()
    style = tp.STYLES[0]
    hands = hand_joints(actor.skeleton)
    print(f"skeleton: one actor, {n} frames, zstd, {mc.DEFAULT_CHUNK_SIZE >> 20} MiB chunks")
    print(f"  {'variant':34s} {'encode s':>8s} {'raw MB':>7s} {'file MB':>7s}")

    def run(label: str, make) -> None:
        t0 = time.perf_counter()
        msgs = make()
        dt = time.perf_counter() - t0
        print(f"  {label:34s} {dt:8.2f} {sum(map(len, msgs)) / 1e6:7.1f} {_write_topic(msgs) / 1e6:7.1f}")

    def from_topic(ft: FrameTopic) -> list[bytes]:
        out = []
        for a in range(0, n, 1024):
            b = min(n, a + 1024)
            out += [(ft.template % tuple(v)).encode() for v in ft.values(a, b).tolist()]
        return out

    run("template: spheres + 2 line lists", lambda: from_topic(skeleton_frame_topic(actor, style, t_ns)))
    run("json.dumps of dicts (same message)", lambda: [
        json.dumps(_dict_message(actor, f, hands, style), separators=(",", ":")).encode() for f in range(n)])

    def per_joint() -> list[bytes]:
        ents = [tp.entity(f"primary/{name}", tp.TIME,
                          spheres=[tp.sphere(tp.vec(tp.NUM, tp.NUM, tp.NUM), 0.03, style.body)])
                for name in actor.skeleton.joint_names]
        tmpl = tp.template({"deletions": [], "entities": ents})
        sec, nsec = np.divmod(t_ns, 10**9)
        out = []
        for f in range(n):
            args = []
            for xyz in actor.positions[f].tolist():
                args += [sec[f], nsec[f], *xyz]
            out.append((tmpl % tuple(args)).encode())
        return out

    run("one entity per joint (spheres only)", per_joint)

    run("line lists only (no spheres)", lambda: from_topic(skeleton_frame_topic(actor, style, t_ns, joints=False)))
    number = tp.NUMBER_FORMAT
    tp.NUMBER_FORMAT = "%.4f"
    try:
        run("template, numbers %.4f (0.1 mm)", lambda: from_topic(skeleton_frame_topic(actor, style, t_ns)))
    finally:
        tp.NUMBER_FORMAT = number


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=7500)
    ap.add_argument("--only", choices=("export", "grid", "skeleton"))
    ap.add_argument("--repeat", type=int, default=3, help="runs of the default export (best is shown)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    data = synthetic_take(args.frames)
    print(f"synthetic take: {args.frames} frames, 2 actors x 69 joints, 48 kHz mono audio "
          f"({time.perf_counter() - t0:.1f} s to build)")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.only in (None, "export"):
            bench_export(data, tmp, args.repeat)
        if args.only in (None, "grid"):
            bench_grid(data, tmp)
        if args.only in (None, "skeleton"):
            bench_skeleton(data)


if __name__ == "__main__":
    main()
