"""A whole synthetic session: participants and pairings, one job per take (run in this
process or in worker processes), the output folder and ``session.json``."""

from __future__ import annotations

import concurrent.futures
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text
from hands_data.domain.conventions import CAPTURY_FRAME_PERIOD_NS, NS_PER_S
from hands_data.domain.records import ACTIVITIES
from hands_data.errors import OutputExistsError
from hands_data.synth.files import check_format, write_take
from hands_data.synth.records import (
    GENERATOR_NAME,
    SYNTH_VERSION,
    Format,
    ParticipantSpec,
    SessionSummary,
    SessionTake,
)
from hands_data.synth.take import generate_take

__all__ = ["participants_for", "generate_session"]

_HEIGHT_RANGE_M = (1.60, 1.90)


def participants_for(pairings: int, seed: int) -> tuple[ParticipantSpec, ...]:
    """The participants of ``pairings`` pairings (couples P01/P02, P03/P04 ...), seeded heights."""
    n = 2 * ((pairings + 1) // 2)
    out = []
    for i in range(n):
        h = np.random.default_rng(np.random.SeedSequence([int(seed), 1, i])).uniform(*_HEIGHT_RANGE_M)
        out.append(ParticipantSpec(f"P{i + 1:02d}", round(float(h), 4)))
    return tuple(out)


def _pair_members(index: int) -> tuple[int, int]:
    couple, order = divmod(index, 2)
    a, b = 2 * couple, 2 * couple + 1
    return (a, b) if order == 0 else (b, a)


def _range(lo_hi: tuple[float, float]) -> tuple[float, float]:
    """``lo_hi`` as a tuple (a caller may pass a list)."""
    lo, hi = lo_hi
    return lo, hi


@dataclass(frozen=True)
class _TakeJob:
    root: Path
    pair_index: int
    activity_index: int
    seed: int
    primary: ParticipantSpec
    robot: ParticipantSpec
    repetitions: int
    activity_duration_s: tuple[float, float]
    pause_s: tuple[float, float]
    audio_rate: int
    format: Format
    bvh_precision: int


def _run_job(job: _TakeJob) -> SessionTake:
    act = ACTIVITIES[job.activity_index]
    res = generate_take(
        act, seed=[job.seed, 2, job.pair_index, job.activity_index], primary=job.primary,
        robot=job.robot, repetitions=job.repetitions,
        activity_duration_s=job.activity_duration_s, pause_s=job.pause_s,
        audio_rate=job.audio_rate,
    )
    rel = Path(res.pair) / act.activity_id
    files = write_take(res, job.root / rel, format=job.format,
                       bvh_precision=job.bvh_precision)
    return SessionTake(take_id=res.take_id, pair=res.pair, activity_id=act.activity_id,
                       folder=job.root / rel, files=tuple(files), n_frames=res.truth.n_frames,
                       duration_s=(res.truth.n_frames - 1) * res.truth.frame_period_ns / NS_PER_S)


def _prepare_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a folder", path=out)
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise OutputExistsError(
                f"{out}: folder is not empty and writing into it was not asked for", path=out,
                remedy="force")
        # remove what an earlier synthetic session wrote (and only that), so no stale take stays
        old = out / "session.json"
        if old.is_file():
            try:
                listed = json.loads(old.read_text(encoding="utf-8")).get("takes", [])
            except (ValueError, AttributeError):
                listed = []
            for entry in listed:
                rel = Path(str(entry.get("path", ""))) if isinstance(entry, dict) else None
                if rel is None or rel.is_absolute() or ".." in rel.parts or not rel.parts:
                    continue
                target = out / rel
                if target.is_dir():
                    shutil.rmtree(target)
                    parent = target.parent
                    if parent != out and parent.is_dir() and not any(parent.iterdir()):
                        parent.rmdir()
    out.mkdir(parents=True, exist_ok=True)


def _run_jobs(jobs: list[_TakeJob], workers: int | None,
              progress: Callable[[int, int], None] | None) -> tuple[SessionTake, ...]:
    """Generate and write every take (in ``workers`` processes, this one for 1); the takes in
    job order. ``progress(done, total)`` after each."""
    total = len(jobs)
    n_workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
    n_workers = min(n_workers, total)
    infos: dict[tuple[int, int], SessionTake] = {}
    if n_workers <= 1:
        for j in jobs:
            infos[(j.pair_index, j.activity_index)] = _run_job(j)
            if progress:
                progress(len(infos), total)
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=n_workers) as pool:
            futs = {pool.submit(_run_job, j): (j.pair_index, j.activity_index) for j in jobs}
            for fut in concurrent.futures.as_completed(futs):
                infos[futs[fut]] = fut.result()
                if progress:
                    progress(len(infos), total)
    return tuple(infos[(j.pair_index, j.activity_index)] for j in jobs)


def generate_session(
    out: str | os.PathLike[str],
    *,
    pairings: int = 12,
    activities: int = 13,
    seed: int = 0,
    format: Format = "bvh",
    audio_rate: int = 48000,
    repetitions: int = 3,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    workers: int | None = None,
    activity_duration_s: tuple[float, float] = (4.0, 8.0),
    pause_s: tuple[float, float] = (1.0, 2.0),
    bvh_precision: int = 6,
) -> SessionSummary:
    """Write a synthetic session (``pairings`` x ``activities`` takes) into the folder ``out``.

    Pairings are couples in both role orders (P01-P02, P02-P01, P03-P04 ...); ``activities``
    takes the first K of the catalogue (12 activities + neutral). Each participant has a seeded
    height (1.60-1.90 m) used in all their takes. ``format``: ``"bvh"`` (``primary.bvh``,
    ``robot.bvh``), ``"fbx"`` (``take.fbx``) or ``"both"``; FBX needs
    ``hands_data.io.fbx.write_fbx`` and raises ``ExportError`` before anything is written when it
    is missing. ``progress(done, total)`` is called after every take; ``workers`` processes
    (default: the CPU count, 1 = in this process) generate the takes. The result does not depend
    on ``workers``. Raises ``OutputExistsError`` (``remedy="force"``) when ``out`` is not empty
    and not ``overwrite`` (with ``overwrite``, the takes a previous ``session.json`` there lists
    are removed first).
    """
    if not 1 <= pairings <= 98:
        raise ValueError(f"pairings must be in 1..98, got {pairings}")
    if not 1 <= activities <= len(ACTIVITIES):
        raise ValueError(f"activities must be in 1..{len(ACTIVITIES)}, got {activities}")
    if repetitions < 1:
        raise ValueError(f"repetitions must be >= 1, got {repetitions}")
    if audio_rate < 8000:
        raise ValueError(f"audio_rate must be >= 8000 Hz, got {audio_rate}")
    check_format(format)
    root = Path(out)
    _prepare_out(root, overwrite)

    people = participants_for(pairings, seed)
    pair_ids = []
    jobs = []
    for p in range(pairings):
        a, b = _pair_members(p)
        pair_ids.append(f"{people[a].participant_id}-{people[b].participant_id}")
        for k in range(activities):
            jobs.append(_TakeJob(root, p, k, int(seed), people[a], people[b], repetitions,
                                 _range(activity_duration_s), _range(pause_s), audio_rate, format,
                                 bvh_precision))
    takes = _run_jobs(jobs, workers, progress)

    session = {
        "generator": GENERATOR_NAME,
        "generator_version": SYNTH_VERSION,
        "hands_data_version": __version__,
        "synthetic": True,
        "seed": int(seed),
        "parameters": {
            "pairings": pairings, "activities": activities, "format": format,
            "audio_rate": audio_rate, "repetitions": repetitions,
            "activity_duration_s": list(activity_duration_s), "pause_s": list(pause_s),
            "bvh_unit": "mm",
            "bvh_precision": bvh_precision, "frame_period_ns": CAPTURY_FRAME_PERIOD_NS,
        },
        "participants": [p.to_dict() for p in people],
        "pairings": [{"pair": pid, "primary": pid.split("-")[0], "robot": pid.split("-")[1]}
                     for pid in pair_ids],
        "activities": [ACTIVITIES[k].activity_id for k in range(activities)],
        "takes": [{"take_id": ti.take_id, "path": f"{ti.pair}/{ti.activity_id}",
                   "n_frames": ti.n_frames} for ti in takes],
        "notes": "Synthetic session made by hands_data.synth; ground truth in each take's truth.json.",
    }
    sj = root / "session.json"
    atomic_write_text(sj, json.dumps(session, indent=2) + "\n")
    return SessionSummary(root=root, seed=int(seed), format=format,
                          participants=people,
                          pairings=tuple(pair_ids), takes=takes, session_json=sj)
