"""Take assembly: the one place that wires the readers together.

``assemble_take(source)`` reads every source of one take (found by
:func:`hands_data.pipeline.discovery.discover`) into a `TakeData`: motion, audio sync, annotations,
derived handovers and the transcript on the motion clock.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np

from hands_data.cpus import idle_cpus
from hands_data.domain.conventions import Role, SourceUnit
from hands_data.domain.motion import Motion
from hands_data.domain.records import ACTOR_NAME_RE, Actor, Take, Utterance
from hands_data.domain.takedata import ActorFrames, TakeData, skeleton_from_motion
from hands_data.errors import (
    AudioError,
    HandsDataError,
    HandsDataWarning,
    InputError,
    SkeletonError,
    SyncError,
)
from hands_data.io.annotations import Annotations, read_annotations
from hands_data.io.audio import AudioWindows, audio_info, read_audio, read_audio_windows
from hands_data.io.transcripts import read_transcript
from hands_data.pipeline.discovery import MotionSource, TakeSource
from hands_data.pipeline.handovers import annotate_frames, derive_handovers
from hands_data.sync import (
    DEFAULT_CLAP_WINDOW_S,
    SyncResult,
    clap_windows,
    detect_motion_claps,
    find_claps,
    synchronize,
)

__all__ = ["assemble_take", "read_motion_file", "read_take_motions"]

T = TypeVar("T")
R = TypeVar("R")


# --- reading -------------------------------------------------------------------------------
def read_motion_file(path: Path, *, unit: SourceUnit = "auto", lenient: bool = False) -> dict[str, Motion]:
    """Read a BVH (one actor) or FBX (one actor per namespace) into ``actor name -> Motion``."""
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from hands_data.io.bvh import read_bvh

        m = read_bvh(path, unit=unit, lenient=lenient)
        return {m.actor or "actor": m}
    if suffix == ".fbx":
        from hands_data.io.fbx import read_fbx

        return dict(read_fbx(path, unit=unit))
    raise InputError(f"{path}: unknown motion format {suffix!r}; expected .bvh or .fbx", path=path)


def _pick(motions: Mapping[str, Motion], actor: str | None, path: Path, role: Role) -> Motion:
    if actor is None:
        if len(motions) != 1:
            raise SkeletonError(
                f"{path}: holds actors {sorted(motions)}; name which is the {role} "
                f"(take.json 'actors' or the index's {role}_actor column)", path=path,
            )
        return next(iter(motions.values()))
    if actor not in motions:
        raise SkeletonError(f"{path}: no actor {actor!r} for role {role}; file has {sorted(motions)}", path=path)
    return motions[actor]


def _each(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
    """``fn`` of every item, in order: in a thread per item (the readers and FK spend much of
    their time in numpy and pandas, outside the GIL) where the load average leaves CPUs idle,
    else in this thread (``convert``'s workers already fill the CPUs: threads there cost CPU
    and gain no time; ``hands_data.cpus``)."""
    threads = min(idle_cpus(), len(items))
    if threads <= 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(fn, items))


def read_take_motions(
    source: TakeSource, *, unit: SourceUnit = "auto", lenient: bool = False,
) -> dict[str, tuple[str, Motion, MotionSource]]:
    """Read a take's motion files: ``actor -> (role, Motion, MotionSource)`` in role order."""
    out: dict[str, tuple[str, Motion, MotionSource]] = {}
    read = _each(lambda ms: read_motion_file(ms.path, unit=unit, lenient=lenient), source.motions)
    for ms, motions in zip(source.motions, read, strict=True):
        if not ms.roles:  # a single file of unknown roles: every actor as it is named
            for name, m in motions.items():
                if not ACTOR_NAME_RE.fullmatch(name):  # it names an output file
                    raise InputError(
                        f"{ms.path}: actor name {name!r} (from its joint names or namespace) "
                        f"cannot name a frames file: expected letters, digits, '_', '-', '.' or "
                        f"spaces, not starting with '.' or a space", path=ms.path)
                out[name] = ("unknown", m, ms)
            continue
        for role, actor in ms.roles:
            out[role] = (role, _pick(motions, actor, ms.path, role), ms)
    return out


def _align_frames(
    source: TakeSource, actors: dict[str, tuple[str, Motion, MotionSource]], lenient: bool,
) -> tuple[int, int, list[str]]:
    periods = {name: m.frame_period_ns for name, (_, m, _) in actors.items()}
    if len(set(periods.values())) > 1:
        raise InputError(f"take {source.take_id}: actors have different frame periods (ns) {periods}")
    counts = {name: m.n_frames for name, (_, m, _) in actors.items()}
    notes: list[str] = []
    n = min(counts.values())
    if len(set(counts.values())) > 1:
        if not lenient:
            raise InputError(
                f"take {source.take_id}: actors have different frame counts {counts}; "
                f"a lenient conversion cuts every actor to {n} frames", remedy="lenient",
            )
        notes.append(f"actors had frame counts {counts}; cut to {n}")
    return n, next(iter(periods.values())), notes


def _sidecar(
    kind: str, path: Path | None, lenient: bool, notes: list[str], source: TakeSource,
    read: Callable[[Path], T],
) -> T | None:
    """Read an optional source. Strict: its errors fail the take. Lenient: recorded and skipped."""
    if path is None:
        return None
    try:
        return read(path)
    except HandsDataError as e:
        if not lenient:
            raise
        notes.append(f"{kind} {source.rel(path)} not used: {e}")
        return None


def _try_audio(read: Callable[[Path], T], path: Path) -> tuple[T | None, str | None]:
    """``(read(path), None)``, or ``(None, reason)`` when the audio file cannot be read."""
    try:
        return read(path), None
    except HandsDataError as e:
        return None, str(e)


_SyncStatus = Literal["synced", "no-audio", "failed"]  # Take.sync_status


def _synchronise(
    source: TakeSource, motions: Mapping[str, Motion], audio: tuple[np.ndarray, int] | None,
    audio_error: str | None, *, read_windows: bool, clap_window_s: float | None,
) -> tuple[SyncResult | None, _SyncStatus, str | None]:
    """Audio claps against the primary's claps: ``(result, status, error)``.

    Only the clap windows of the track are searched (``hands_data.sync.clap_windows`` with
    ``clap_window_s`` at each end; ``None`` searches the whole track), for claps and for clap
    candidates (``find_claps``; the candidates serve the guided match of ``synchronize``).
    ``read_windows``: read only those windows of ``source.audio`` (memory-mapped, mixed to
    mono); otherwise ``audio`` holds the whole track the caller read, or ``audio_error`` says
    why it could not be read. An audio file that cannot be read fails the sync (status
    ``failed``, the reason as the error), never the take: the motion is good.
    """
    if source.audio is None:
        return None, "no-audio", None
    if audio_error is not None:
        return None, "failed", audio_error
    primary = motions.get("primary")
    if primary is None:
        # a file that cannot be read is still reported, as a full read would report it
        if read_windows and (err := _try_audio(audio_info, source.audio)[1]) is not None:
            return None, "failed", err
        return None, "failed", "no primary actor to find the claps in the motion"
    motion_claps = detect_motion_claps(primary)
    if audio is not None:
        samples, rate = audio
        duration_s = samples.shape[0] / rate
        windows = clap_windows(duration_s, motion_claps, clap_window_s=clap_window_s)
        audio_in: AudioWindows | tuple[np.ndarray, int] = (samples, rate)
        search: tuple[tuple[float, float], ...] | None = windows
    else:
        def read(path: Path):  # returns (windows, AudioWindows)
            w = clap_windows(audio_info(path).duration_s, motion_claps,
                             clap_window_s=clap_window_s)
            return w, read_audio_windows(path, w, mono=True)

        got, err = _try_audio(read, source.audio)
        if got is None:
            return None, "failed", err
        windows, aw = got
        duration_s = aw.duration_s
        audio_in, search = aw, None  # the windows were read
    try:  # audio the detector cannot analyse (a rate too low for its bands) fails the sync only
        found = find_claps(audio_in, windows_s=search)
    except AudioError as e:
        return None, "failed", f"{source.audio}: {e}"
    try:
        result = synchronize(found.claps, motion_claps, take=source.take_id,
                             clap_windows_s=windows, audio_duration_s=duration_s,
                             audio_candidates_s=found.candidates)
    except SyncError as e:
        return None, "failed", str(e)
    return result, "synced", None


def assemble_take(
    source: TakeSource, *, unit: SourceUnit = "auto", lenient: bool = False, keep_audio: bool = False,
    clap_window_s: float | None = DEFAULT_CLAP_WINDOW_S,
) -> TakeData:
    """Read every source of one take and build its `TakeData` (positions by FK, float32).

    Motion problems always fail the take. Problems in the annotation or transcript files fail
    it too, unless ``lenient``, where the file is skipped and the reason recorded in the take's
    notes. Audio that cannot be read or synchronised is never a failure: the take converts
    with ``sync_status="failed"`` and the reason in ``sync_error`` (``has_audio`` stays true:
    the take has an audio file; ``"no-audio"`` is the status of takes without one). The
    readers' warnings (what a lenient reading accepted) are not shown: each is in the notes.
    Messages in the records name files relative to the source folder when it was given as
    an absolute path. ``keep_audio`` keeps the samples in the result (for the MCAP export).
    ``clap_window_s``: seconds at each end of the audio searched for claps (widened around the
    motion's claps, see ``docs/sync.md``); ``None``: all of it.
    """
    with warnings.catch_warnings():  # each is also a line of the motion's notes
        warnings.simplefilter("ignore", HandsDataWarning)
        actors = read_take_motions(source, unit=unit, lenient=lenient)
    n_frames, period, notes = _align_frames(source, actors, lenient)
    frames, actor_records, motions = _actor_frames(source, actors, n_frames, notes)

    # the whole track only when it is kept (MCAP); the sync reads just its clap windows
    audio, audio_error = (_try_audio(read_audio, source.audio)
                          if keep_audio and source.audio is not None else (None, None))
    sync, sync_status, sync_error = _synchronise(source, motions, audio, audio_error,
                                                 read_windows=not keep_audio,
                                                 clap_window_s=clap_window_s)
    if sync is not None:
        notes += [f"sync: {n}" for n in sync.notes]
    roles = {r: motions[a] for a, (r, _, _) in actors.items() if r in ("primary", "robot")}

    def annotations(path: Path | None) -> Annotations:
        return read_annotations(
            path, take_id=source.take_id, frame_period_ns=period, n_frames=n_frames,
            holder_path=source.holder,
        )

    ann = None
    if source.annotations is not None or source.holder is not None:
        ann = _sidecar("annotations", source.annotations or source.holder, lenient, notes, source,
                       lambda _p: annotations(source.annotations))
    handovers = derive_handovers(ann.handovers, roles, ann.holder) if ann is not None else []
    columns = annotate_frames(n_frames, handovers, ann.holder) if ann is not None else None
    utterances = _utterances(source, sync, sync_status, lenient, notes)
    try:
        take = Take(
            take_id=source.take_id, pair=source.pair,
            primary_participant=source.primary_participant,
            robot_participant=source.robot_participant,
            activity_id=source.activity_id, repetition=source.repetition,
            frame_period_ns=period, n_frames=n_frames, actors=actor_records,
            audio=source.rel(source.audio), annotations=source.rel(source.annotations),
            transcript=source.rel(source.transcript),
            notes=[source.relative_text(n) for n in notes],
            sync=sync.to_info() if sync is not None else None, sync_status=sync_status,
            sync_error=source.relative_text(sync_error) if sync_error else None,
            n_handovers=len(handovers),
        )
    except ValueError as e:
        raise HandsDataError(f"take {source.take_id}: invalid take record: {e}") from None
    return TakeData(
        take=take, actors=frames, motions=motions, handovers=handovers, utterances=utterances,
        phase=columns["phase"] if columns else None,
        handover_id=columns["handover_id"] if columns else None,
        holder=columns["holder"] if columns else None,
        audio=audio if keep_audio else None,
    )


def _actor_frames(
    source: TakeSource, actors: dict[str, tuple[str, Motion, MotionSource]], n_frames: int,
    notes: list[str],
) -> tuple[list[ActorFrames], list[Actor], dict[str, Motion]]:
    """Each actor's frames (world positions by FK, local rotations, float32) and record, and
    its motion cut to ``n_frames``; the motions' notes appended to ``notes``."""
    frames: list[ActorFrames] = []
    actor_records: list[Actor] = []
    motions: dict[str, Motion] = {}

    def kinematics(item: tuple[str, tuple[str, Motion, MotionSource]]) -> tuple[Motion, ActorFrames]:
        name, (_, motion, ms) = item
        if motion.n_frames != n_frames:
            motion = motion.select_frames(slice(0, n_frames))
        pos = motion.world_positions()
        if not np.all(np.isfinite(pos)):
            f = int(np.flatnonzero(~np.isfinite(pos).all(axis=(1, 2)))[0])
            raise InputError(f"{ms.path}: non-finite world position at frame {f}", path=ms.path)
        return motion, ActorFrames(
            actor=name, skeleton=skeleton_from_motion(motion),
            positions=pos.astype(np.float32),
            rotations=motion.local_unitquats().astype(np.float32),
        )

    computed = _each(kinematics, list(actors.items()))
    for (name, (role, _, ms)), (motion, af) in zip(actors.items(), computed, strict=True):
        skel = af.skeleton
        frames.append(af)
        notes += [f"{ms.rel}: {n}" for n in motion.notes]
        actor_records.append(Actor(
            name=name, role=role,  # type: ignore[arg-type]  # "unknown" or a MotionSource role (a str; only ROLES)
            participant_id={"primary": source.primary_participant, "robot": source.robot_participant}.get(role),
            skeleton_id=skel.skeleton_id, source=ms.rel,
            source_format=ms.path.suffix.lower().lstrip("."),  # type: ignore[arg-type]  # a str: .bvh or .fbx, as read
            namespace=motion.actor, n_frames=n_frames,
        ))
        motions[name] = motion
    return frames, actor_records, motions


def _utterances(source: TakeSource, sync: SyncResult | None, sync_status: str, lenient: bool,
                notes: list[str]) -> list[Utterance]:
    """The transcript's utterances on the motion clock; none without a transcript or a sync
    (a note says why), or (lenient) when it cannot be read."""
    if source.transcript is None:
        return []
    if sync is None:
        notes.append(
            f"transcript {source.rel(source.transcript)} not placed on the motion clock: "
            f"no audio sync ({sync_status})"
        )
        return []
    return _sidecar(
        "transcript", source.transcript, lenient, notes, source,
        lambda p: read_transcript(p, sync, take_id=source.take_id),
    ) or []
