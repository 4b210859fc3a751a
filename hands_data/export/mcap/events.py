"""Messages of an MCAP log not tied to frames: regions of transfer, transcript, audio blocks.

Each is an `Event`, ``(log time ns, topic, message bytes)``; the writer merges them, in time
order, with the per-frame topics.
"""

from __future__ import annotations

import base64
import json
import math
from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.records import SyncInfo, activity_by_id
from hands_data.domain.takedata import TakeData
from hands_data.export.mcap.names import TOPIC_AUDIO, TOPIC_ROT, TOPIC_TRANSCRIPT
from hands_data.export.mcap.templates import KIND_COLOR, entity, rgba, sphere, time_json, vec

__all__ = [
    "AUDIO_BLOCK_S",
    "Event",
    "arrow_orientation",
    "rot_events",
    "transcript_events",
    "audio_channel",
    "audio_events",
]

#: Length of one ``/audio`` block in seconds.
AUDIO_BLOCK_S = 0.1

Event = tuple[int, str, bytes]  # (log time ns, topic, message)


def arrow_orientation(direction: ArrayLike) -> tuple[float, float, float, float]:
    """Unit quaternion xyzw turning +X (a Foxglove arrow's axis) onto ``direction``."""
    d = np.asarray(direction, dtype=np.float64)
    n = float(np.linalg.norm(d))
    if not n > 0:
        return (0.0, 0.0, 0.0, 1.0)
    d = d / n
    if d[0] < -1.0 + 1e-9:  # opposite to +X: any half turn about an axis orthogonal to X
        return (0.0, 0.0, 1.0, 0.0)
    q = np.array([0.0, -d[2], d[1], 1.0 + d[0]])
    q /= np.linalg.norm(q)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def rot_events(data: TakeData) -> list[Event]:
    """``/handover/rot``: an arrow at the region of transfer from start to end of a handover."""
    period = data.take.frame_period_ns
    diameter = activity_by_id(data.take.activity_id).object_diameter_m if data.take.activity_id else 0.04
    adds: dict[int, list[dict[str, object]]] = {}
    dels: dict[int, list[dict[str, object]]] = {}
    for h in data.handovers:
        if h.rot_world is None:
            continue
        t0 = int(h.start_frame) * period
        t1 = (int(h.end_frame) + 1) * period  # visible through the end frame
        color = KIND_COLOR.get(h.kind.value, (1.0, 1.0, 1.0, 1.0))
        rot = np.asarray(h.rot_world, dtype=np.float64)
        arrows = []
        if h.rot_direction_world is not None:
            d = np.asarray(h.rot_direction_world, dtype=np.float64)
            d = d / (np.linalg.norm(d) or 1.0)
            shaft, head = 0.15, 0.05
            tail = rot - d * (shaft + head) / 2  # centred on the region of transfer
            q = arrow_orientation(d)
            arrows.append({
                "pose": {"position": vec(*tail.tolist()), "orientation": dict(zip("xyzw", q, strict=True))},
                "shaft_length": shaft, "shaft_diameter": 0.012, "head_length": head,
                "head_diameter": 0.035, "color": rgba(color),
            })
        ent = entity(
            f"rot/{h.handover_id}", time_json(t0), arrows=arrows,
            spheres=[sphere(vec(*rot.tolist()), diameter, (color[0], color[1], color[2], 0.5))],
            metadata={
                "handover_id": h.handover_id, "kind": h.kind.value,
                "giver": h.giver or "", "receiver": h.receiver or "",
                "transfer_frame": "" if h.transfer_frame is None else str(h.transfer_frame),
            },
        )
        adds.setdefault(t0, []).append(ent)
        dels.setdefault(t1, []).append({"timestamp": time_json(t1), "type": 0, "id": f"rot/{h.handover_id}"})
    out = []
    for t in sorted(set(adds) | set(dels)):
        msg = {"deletions": dels.get(t, []), "entities": adds.get(t, [])}
        out.append((t, TOPIC_ROT, json.dumps(msg, separators=(",", ":")).encode()))
    return out


def transcript_events(data: TakeData) -> tuple[list[Event], int]:
    """``/transcript``: one ``foxglove.Log`` per utterance at its start (clamped to >= 0); and
    how many were clamped."""
    out = []
    clamped = 0
    for u in sorted(data.utterances, key=lambda u: (u.start_ns, u.index)):
        t = int(u.start_ns)
        if t < 0:
            clamped += 1
            t = 0
        msg = {
            "timestamp": time_json(t), "level": 2, "message": u.text, "name": u.speaker or "unknown",
            "file": data.take.transcript or "", "line": u.index,
        }
        out.append((t, TOPIC_TRANSCRIPT, json.dumps(msg, separators=(",", ":"), ensure_ascii=False).encode()))
    return out, clamped


def audio_channel(data: TakeData, wanted: bool, block_s: float) -> tuple[Iterator[Event] | None, str]:
    """The ``/audio`` messages and what they hold, or ``None`` and why there are none."""
    if not wanted:
        return None, "none: audio export switched off"
    take = data.take
    if take.sync is None:
        return None, "none: the take has no sync result"
    if data.audio is None:
        return None, "none: no audio samples"
    samples, rate = data.audio
    return audio_events(samples, int(rate), take.sync, take.n_frames, take.frame_period_ns, block_s)


def audio_events(
    samples: NDArray[np.floating], rate: int, sync: SyncInfo, n_frames: int, period_ns: int, block_s: float
) -> tuple[Iterator[Event] | None, str]:
    """``/audio``: pcm-s16 blocks of the audio inside the take, stamped on the motion clock.

    ``samples``: ``(N,)`` or ``(N, C)`` floats in -1..1 on the audio clock, ``rate`` in Hz;
    block times are ``motion_t = (audio_t - offset) / (1 + drift)``. Returns the messages (a
    generator) and what they hold, or ``None`` when the audio does not overlap the take.
    """
    x = np.asarray(samples)
    if x.ndim == 1:
        x = x[:, None]
    n, channels = x.shape
    drift = (sync.drift_ppm or 0.0) * 1e-6
    offset_s = sync.offset_ns / NS_PER_S
    end_s = n_frames * period_ns / NS_PER_S  # the take covers [0, n_frames * period)
    i0 = max(0, math.ceil(offset_s * rate - 1e-9))
    i1 = min(n, math.ceil((offset_s + (1.0 + drift) * end_s) * rate - 1e-9))
    if i1 <= i0:
        return None, "none: the audio does not overlap the take"
    block = max(1, round(block_s * rate))
    starts = range(i0, i1, block)

    def gen() -> Iterator[Event]:
        head = (
            '{"timestamp":{"sec":%d,"nsec":%d},"data":"%s","format":"pcm-s16",'
            f'"sample_rate":{int(rate)},"number_of_channels":{int(channels)}}}'
        )
        for k in starts:
            t = max(0, round((k / rate - offset_s) / (1.0 + drift) * NS_PER_S))
            chunk = x[k:min(k + block, i1)]
            pcm = np.clip(np.rint(chunk * 32767.0), -32768, 32767).astype("<i2")
            b64 = base64.b64encode(pcm.tobytes()).decode("ascii")
            yield t, TOPIC_AUDIO, (head % (t // NS_PER_S, t % NS_PER_S, b64)).encode()

    desc = (
        f"pcm-s16, {int(rate)} Hz, {channels} ch, {len(starts)} blocks of {block} samples; samples "
        f"{i0}..{i1} of {n} (audio clock {i0 / rate:.3f}..{i1 / rate:.3f} s) = the take's motion "
        f"time; block times motion_t = (audio_t - offset)/(1 + drift), offset {sync.offset_ns} ns, "
        f"drift {sync.drift_ppm if sync.drift_ppm is not None else 0} ppm"
    )
    return gen(), desc
