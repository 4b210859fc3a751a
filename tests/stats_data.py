"""A small synthetic dataset for the stats tests: clean takes, one take without handovers, and
five takes each damaged in one known way (then converted like any export).

Built once per test session (``stats_dataset(synthetic, tmp_path_factory)``) and shared by the
``test_stats*.py`` modules: a copy of the ``synthetic`` factory's :data:`STATS_SESSION` with
more takes written into it; each damage is planted in the export (BVH motion, WAV audio) and
goes through ``convert``, as a broken recording would.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.io import wavfile

from hands_data.io.bvh import read_bvh, write_bvh
from hands_data.pipeline.conversion import convert
from hands_data.synth import generate_take, participants_for, write_take

from .conftest import SMALL_SESSION

SEED = 11
PAIRINGS = 3  # P01-P02, P02-P01, P03-P04: two couples
#: The session the takes below are added to: ``SMALL_SESSION``'s takes at 16 kHz.
STATS_SESSION: dict[str, object] = {**SMALL_SESSION, "pairings": PAIRINGS, "seed": SEED, "audio_rate": 16000}
#: The added takes' durations and audio rate: the session's.
SHORT = {k: STATS_SESSION[k] for k in ("activity_duration_s", "pause_s", "audio_rate")}
#: Clean takes beyond the session's first two activities (mid-air, both heights).
EXTRA_CLEAN = {"P01-P02": ["hammer-nail"], "P02-P01": ["paint-wall-high"], "P03-P04": ["clean-window"]}
#: Damaged takes: take id -> the finding's check; all P03-P04.
DAMAGED = {
    "P03-P04_lotion-chest": "bone-length",       # robot RightForeArm bone 30 % longer, frames 60-90
    "P03-P04_shampoo-hair": "frozen-joint",      # primary Neck holds frame 0's rotation
    "P03-P04_wash-torso": "jump",                # primary 0.6 m forward in frames 5-6 only
    "P03-P04_picture-low": "sync",               # 600 ppm of the span of silence inserted mid-audio
    "P03-P04_picture-high": "interpenetration",  # robot pushed into the primary, frames 100-160
}
STRETCH = {"joint": "RightForeArm", "frames": (60, 90), "factor": 1.3}
FREEZE_JOINT = "Neck"  # the gaze turns it in every take; nothing else depends on it
JUMP = {"frames": (5, 6), "offset_m": (0.0, 0.0, 0.6)}
AUDIO_SHIFT_PPM = 600.0
PUSH = {"frames": (100, 160), "ramp": 20, "distance_m": 0.28}


@dataclass(frozen=True)
class StatsData:
    src: Path
    out: Path
    participants: dict[str, float]  # id -> scale (height / 1.75 m)

    def truth(self, take_id: str) -> dict:
        pair, activity = take_id.split("_", 1)
        return json.loads((self.src / pair / activity / "truth.json").read_text())

    def truths(self) -> dict[str, dict]:
        return {json.loads(p.read_text())["take_id"]: json.loads(p.read_text())
                for p in sorted(self.src.glob("*/*/truth.json"))}


def _take(src: Path, pair: str, activity: str, seed: list[int], *, repetitions: int = 2) -> None:
    people = {p.participant_id: p for p in participants_for(PAIRINGS, SEED)}
    primary, robot = pair.split("-")
    res = generate_take(activity, seed=seed, primary=people[primary], robot=people[robot],
                        repetitions=repetitions, **SHORT)
    write_take(res, src / pair / activity)


def _rewrite_bvh(path: Path, edit) -> None:  # edit(Motion) -> Motion
    m = read_bvh(path)
    write_bvh(dataclasses.replace(edit(m), actor=None), path, unit="mm", precision=6)


def _stretch(m):
    j = m.joint_index(STRETCH["joint"])
    tr = m.local_translations.copy()
    a, b = STRETCH["frames"]
    tr[a : b + 1, j] *= STRETCH["factor"]
    return dataclasses.replace(m, local_translations=tr)


def _freeze(m):
    j = m.joint_index(FREEZE_JOINT)
    rot = m.local_rotations.copy()
    rot[:, j] = rot[0, j]
    return dataclasses.replace(m, local_rotations=rot)


def _jump(m):
    tr = m.local_translations.copy()
    a, b = JUMP["frames"]
    tr[a : b + 1, 0] += np.array(JUMP["offset_m"])
    return dataclasses.replace(m, local_translations=tr)


def _push(robot, primary):
    """Move the robot participant's root towards the primary's hips, smoothly in and out."""
    a, b = PUSH["frames"]
    ramp = PUSH["ramp"]
    w = np.zeros(robot.n_frames)
    up = np.linspace(0.0, 1.0, ramp)
    w[a : a + ramp] = 3 * up**2 - 2 * up**3
    w[a + ramp : b - ramp] = 1.0
    w[b - ramp : b] = (3 * up**2 - 2 * up**3)[::-1]
    d = primary.local_translations[0, 0] - robot.local_translations[0, 0]
    d[1] = 0.0
    d = d / np.linalg.norm(d) * PUSH["distance_m"]
    tr = robot.local_translations.copy()
    tr[:, 0] += w[:, None] * d
    return dataclasses.replace(robot, local_translations=tr)


def _shift_audio(folder: Path, truth: dict) -> None:
    rate, samples = wavfile.read(folder / "audio.wav")
    claps = truth["claps_audio_s"]
    span = claps[3] - claps[0]
    gap = int(round(AUDIO_SHIFT_PPM * 1e-6 * span * rate))
    mid = int(round(0.5 * (claps[2] + claps[3]) * rate))
    out = np.concatenate([samples[:mid], np.zeros(gap, samples.dtype), samples[mid:]])
    wavfile.write(folder / "audio.wav", rate, out)


def build(synthetic, root: Path) -> StatsData:  # conftest.SyntheticSessions
    src, out = root / "export", root / "dataset"
    synthetic.session_copy(src, STATS_SESSION)
    k = 100
    for pair, acts in EXTRA_CLEAN.items():
        for act in acts:
            _take(src, pair, act, [SEED, 2, k])
            k += 1
    for take_id in DAMAGED:
        k += 1
        pair, act = take_id.split("_", 1)
        _take(src, pair, act, [SEED, 2, k])
    d = {t: src / t.split("_")[0] / t.split("_", 1)[1] for t in DAMAGED}
    _rewrite_bvh(d["P03-P04_lotion-chest"] / "robot.bvh", _stretch)
    _rewrite_bvh(d["P03-P04_shampoo-hair"] / "primary.bvh", _freeze)
    _rewrite_bvh(d["P03-P04_wash-torso"] / "primary.bvh", _jump)
    _shift_audio(d["P03-P04_picture-low"], json.loads((d["P03-P04_picture-low"] / "truth.json").read_text()))
    primary = read_bvh(d["P03-P04_picture-high"] / "primary.bvh")
    _rewrite_bvh(d["P03-P04_picture-high"] / "robot.bvh", lambda m: _push(m, primary))
    report = convert(src, out, workers=2)
    assert report.ok, [f.error for f in report.failed]
    scales = {p.participant_id: p.scale for p in participants_for(PAIRINGS, SEED)}
    return StatsData(src=src, out=out, participants=scales)


def build_sparse(root: Path, *, with_handovers: bool = True) -> Path:
    """A dataset of a neutral-pose take without handovers (``repetitions=0``) and, with
    ``with_handovers``, a mount-mic take with one cycle; returns the dataset folder."""
    src, out = root / "export", root / "dataset"
    if with_handovers:
        _take(src, "P01-P02", "mount-mic", [SEED, 3, 0], repetitions=1)
    _take(src, "P01-P02", "neutral", [SEED, 3, 1], repetitions=0)
    report = convert(src, out, workers=1)
    assert report.ok, [f.error for f in report.failed]
    return out


_CACHE: dict[str, object] = {}


def stats_dataset(synthetic, tmp_path_factory) -> StatsData:  # the fixtures
    """The main dataset, built on first use in this test session."""
    if "data" not in _CACHE:
        _CACHE["data"] = build(synthetic, tmp_path_factory.mktemp("stats-data"))
    return _CACHE["data"]  # type: ignore[return-value]


def sparse_dataset(tmp_path_factory, *, with_handovers: bool = True) -> Path:
    """:func:`build_sparse`, built on first use in this test session."""
    key = f"sparse-{with_handovers}"
    if key not in _CACHE:
        _CACHE[key] = build_sparse(tmp_path_factory.mktemp(key), with_handovers=with_handovers)
    return _CACHE[key]  # type: ignore[return-value]
