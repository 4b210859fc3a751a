"""Take discovery and assembly: the one place that wires the readers together.

``discover(src)`` turns an export folder (documented layout or index file) or a single motion
file into `TakeSource` records; ``assemble_take(source)`` reads every source of one take into
a `TakeData`. See ``docs/export-layout.md``.
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from hands_data.errors import (
    AudioError,
    HandsDataError,
    IndexFileError,
    InputError,
    MissingSourceError,
    SkeletonError,
    SyncError,
)
from hands_data.handovers import annotate_frames, derive_handovers
from hands_data.io.annotations import Annotations, read_annotations
from hands_data.io.audio import (
    AudioWindows,
    audio_info,
    find_claps,
    read_audio,
    read_audio_windows,
)
from hands_data.io.jsonfile import read_json_object
from hands_data.io.transcripts import read_transcript
from hands_data.motion import Motion
from hands_data.schema import ACTOR_NAME_RE, Actor, Take, activity_by_id
from hands_data.sync import (
    DEFAULT_CLAP_WINDOW_S,
    SyncResult,
    clap_windows,
    detect_motion_claps,
    synchronize,
)
from hands_data.takedata import ActorFrames, TakeData, skeleton_from_motion

__all__ = ["TakeSource", "discover", "assemble_take", "read_motion_file", "MOTION_SUFFIXES"]

MOTION_SUFFIXES = (".bvh", ".fbx")
INDEX_NAMES = ("index.csv", "index.json")
INDEX_COLUMNS = (
    "take_id", "pair", "primary_participant", "robot_participant", "activity_id",
    "primary_motion", "robot_motion", "primary_actor", "robot_actor",
    "audio", "annotations", "holder", "transcript",
)
_ID = re.compile(r"^[A-Za-z0-9_.\-]+$")
_PAIR = re.compile(r"^([A-Za-z0-9_.]+)-([A-Za-z0-9_.]+)$")
_TAKE_DIR = re.compile(r"^(?P<act>[a-z0-9-]+?)(?:-(?P<rep>\d+))?$")
_MAX_INDEX_BYTES = 16 << 20
T = TypeVar("T")


@dataclass(frozen=True)
class MotionSource:
    """One motion file and which of its actors play which role."""

    path: Path
    rel: str
    # role -> actor name inside the file (None: the file's only actor)
    roles: tuple[tuple[str, str | None], ...]


@dataclass
class TakeSource:
    """Everything needed to convert one take: ids and absolute paths (validated)."""

    take_id: str
    pair: str
    root: Path
    motions: list[MotionSource]
    primary_participant: str | None = None
    robot_participant: str | None = None
    activity_id: str | None = None
    repetition: int | None = None
    audio: Path | None = None
    annotations: Path | None = None
    holder: Path | None = None
    transcript: Path | None = None
    overrides: dict[str, object] = field(default_factory=dict)
    #: A problem found while discovering this take: converting it reports this as its failure.
    problem: HandsDataError | None = None

    def rel(self, p: Path | None) -> str | None:
        if p is None:
            return None
        try:
            return p.relative_to(self.root).as_posix()
        except ValueError:
            return p.name

    def source_paths(self) -> list[Path]:
        """Every input file of this take, motion files first (the order hashes are listed in)."""
        out = [m.path for m in self.motions]
        out += [p for p in (self.audio, self.annotations, self.holder, self.transcript) if p]
        seen: set[Path] = set()
        return [p for p in out if not (p in seen or seen.add(p))]


# --- discovery -----------------------------------------------------------------------------
def discover(src: str | Path) -> list[TakeSource]:
    """Find the takes in ``src``: a motion file, an index file's folder, or the documented layout.

    Raises ``MissingSourceError`` when ``src`` does not exist and ``InputError`` when a folder
    holds no take in any known layout.
    """
    src = Path(src)
    if not src.exists():
        raise MissingSourceError(f"{src}: no such file or folder", path=src)
    if src.is_file():
        return [_single_file(src)]
    for name in INDEX_NAMES:
        if (src / name).is_file():
            return _from_index(src, src / name)
    takes = _from_layout(src)
    if not takes:
        raise InputError(
            f"{src}: no takes found; expected <pair>/<activity>/primary.bvh and robot.bvh "
            f"(or take.fbx), or an index.csv / index.json (see docs/export-layout.md)",
            path=src,
        )
    return takes


def _safe_id(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.\-]+", "_", text).strip("_") or "take"


def _single_file(path: Path) -> TakeSource:
    if path.suffix.lower() not in MOTION_SUFFIXES:
        raise InputError(f"{path}: expected a .bvh or .fbx file or an export folder", path=path)
    root = path.parent
    return TakeSource(
        take_id=_safe_id(path.stem), pair="single", root=root,
        motions=[MotionSource(path=path, rel=path.name, roles=())],
    )


def _first(folder: Path, stem: str, suffixes: tuple[str, ...]) -> Path | None:
    for s in suffixes:
        p = folder / f"{stem}{s}"
        if p.is_file():
            return p
    return None


def _from_layout(src: Path) -> list[TakeSource]:
    takes: list[TakeSource] = []
    for pair_dir in sorted(p for p in src.iterdir() if p.is_dir() and not p.name.startswith(".")):
        m = _PAIR.match(pair_dir.name)
        if not m:
            continue
        for take_dir in sorted(p for p in pair_dir.iterdir() if p.is_dir()):
            primary = _first(take_dir, "primary", MOTION_SUFFIXES)
            robot = _first(take_dir, "robot", MOTION_SUFFIXES)
            both = _first(take_dir, "take", (".fbx",))
            if not (primary or robot or both):
                continue
            motions: list[MotionSource] = []
            problem: HandsDataError | None = None
            try:
                overrides = _read_take_json(take_dir / "take.json")
            except HandsDataError as e:
                overrides, problem = {}, e
            if both is not None and not (primary or robot):
                actors = overrides.get("actors", {"primary": "primary", "robot": "robot"})
                if not isinstance(actors, dict):
                    problem = InputError(f"{take_dir / 'take.json'}: 'actors' must map role to namespace")
                    actors = {}
                motions.append(MotionSource(
                    both, both.relative_to(src).as_posix(),
                    tuple((str(r), str(a)) for r, a in sorted(actors.items())),
                ))
            else:
                for role, path in (("primary", primary), ("robot", robot)):
                    if path is None:
                        problem = problem or MissingSourceError(
                            f"{take_dir}: no {role}.bvh or {role}.fbx beside the other actor's file",
                            path=take_dir,
                        )
                    else:
                        motions.append(MotionSource(path, path.relative_to(src).as_posix(), ((role, None),)))
            tm = _TAKE_DIR.match(take_dir.name)
            activity, rep = None, None
            if tm:
                try:
                    activity = activity_by_id(tm.group("act")).activity_id
                    rep = int(tm.group("rep")) if tm.group("rep") else None
                except KeyError:
                    activity = None
            activity = overrides.get("activity_id", activity)  # type: ignore[assignment]
            take_id = str(overrides.get("take_id", f"{pair_dir.name}_{take_dir.name}"))
            takes.append(TakeSource(
                take_id=take_id, pair=pair_dir.name, root=src, motions=motions,
                primary_participant=m.group(1), robot_participant=m.group(2),
                activity_id=activity, repetition=rep,
                audio=_first(take_dir, "audio", (".wav", ".flac", ".ogg")),
                annotations=_first(take_dir, "annotations", (".csv", ".eaf")),
                holder=_first(take_dir, "holder", (".csv",)),
                transcript=_first(take_dir, "transcript", (".srt", ".vtt", ".csv")),
                overrides=overrides, problem=problem,
            ))
    _check_unique(takes, src)
    return takes


def _read_take_json(path: Path) -> dict[str, object]:
    if not path.is_file():
        return {}
    return read_json_object(path, InputError, max_bytes=_MAX_INDEX_BYTES)


def _check_unique(takes: list[TakeSource], where: Path) -> None:
    seen: dict[str, TakeSource] = {}
    for t in takes:
        if not _ID.match(t.take_id):
            raise InputError(f"{where}: take id {t.take_id!r} has characters other than A-Z a-z 0-9 _ . -")
        if t.take_id in seen:
            raise InputError(f"{where}: take id {t.take_id!r} appears twice")
        seen[t.take_id] = t


def _inside(root: Path, rel: str, index: Path, entry: int | str, column: str) -> Path:
    """Resolve an index path and make sure it stays inside the export folder."""
    if not rel:
        raise IndexFileError(index, entry, f"column {column!r} is empty")
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts or "\0" in rel:
        raise IndexFileError(index, entry, f"{column} {rel!r} must be a relative path inside {root}")
    full = (root / p).resolve()
    if not full.is_relative_to(root.resolve()):
        raise IndexFileError(index, entry, f"{column} {rel!r} leaves the export folder {root}")
    if not full.is_file():
        raise MissingSourceError(f"{index}, entry {entry}: {column} {rel!r} does not exist", path=root / p)
    return full


def _from_index(src: Path, index: Path) -> list[TakeSource]:
    if index.stat().st_size > _MAX_INDEX_BYTES:
        raise IndexFileError(index, None, f"larger than {_MAX_INDEX_BYTES} bytes")
    try:
        text = index.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise IndexFileError(index, None, f"not UTF-8 (byte {e.start})") from None
    rows: list[dict[str, object]]
    if index.suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise IndexFileError(index, f"line {e.lineno}", f"invalid JSON: {e.msg}") from None
        except RecursionError:
            raise IndexFileError(index, None, "invalid JSON: nested too deeply") from None
        if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
            raise IndexFileError(index, None, "expected a JSON list of objects")
        rows = data
    else:
        reader = csv.DictReader(io.StringIO(text))
        try:
            unknown = set(reader.fieldnames or []) - set(INDEX_COLUMNS)
            if unknown:
                raise IndexFileError(index, "header", f"unknown columns {sorted(unknown)}; known: {', '.join(INDEX_COLUMNS)}")
            rows = list(reader)
        except csv.Error as e:  # a field over csv's limit (128 kB), a NUL
            raise IndexFileError(index, None, f"not a readable CSV row after line {reader.line_num} ({e})") from None
    takes = []
    root = src.resolve()
    for i, row in enumerate(rows, start=1):
        entry = f"row {i}" if index.suffix == ".csv" else f"item {i}"
        r = {k: ("" if v is None else str(v)).strip() for k, v in row.items()}
        unknown = set(r) - set(INDEX_COLUMNS)
        if unknown:
            raise IndexFileError(index, entry, f"unknown keys {sorted(unknown)}")
        take_id = r.get("take_id", "")
        if not take_id or not _ID.match(take_id):
            raise IndexFileError(index, entry, f"take_id {take_id!r} must be non-empty, of A-Z a-z 0-9 _ . -")
        prim = _inside(root, r.get("primary_motion", ""), index, entry, "primary_motion")
        motions: list[MotionSource]
        if r.get("robot_motion"):
            rob = _inside(root, r["robot_motion"], index, entry, "robot_motion")
            motions = [
                MotionSource(prim, r["primary_motion"], (("primary", r.get("primary_actor") or None),)),
                MotionSource(rob, r["robot_motion"], (("robot", r.get("robot_actor") or None),)),
            ]
        else:
            roles: tuple[tuple[str, str | None], ...] = ()
            if r.get("primary_actor") or r.get("robot_actor"):
                roles = tuple((role, r.get(f"{role}_actor") or None) for role in ("primary", "robot"))
            motions = [MotionSource(prim, r["primary_motion"], roles)]
        act = r.get("activity_id") or None
        if act is not None:
            try:
                activity_by_id(act)
            except KeyError as e:
                raise IndexFileError(index, entry, str(e.args[0])) from None

        def opt(col: str, entry: str = entry, r: dict[str, str] = r) -> Path | None:
            return _inside(root, r[col], index, entry, col) if r.get(col) else None

        pp, rp = r.get("primary_participant") or None, r.get("robot_participant") or None
        pair = r.get("pair") or (f"{pp}-{rp}" if pp and rp else "unknown")
        takes.append(TakeSource(
            take_id=take_id, pair=_safe_id(pair), root=root, motions=motions,
            primary_participant=pp, robot_participant=rp, activity_id=act,
            audio=opt("audio"), annotations=opt("annotations"), holder=opt("holder"),
            transcript=opt("transcript"),
        ))
    _check_unique(takes, index)
    if not takes:
        raise IndexFileError(index, None, "lists no takes")
    return takes


# --- reading -------------------------------------------------------------------------------
def read_motion_file(path: Path, *, unit: str = "auto", lenient: bool = False) -> dict[str, Motion]:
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


def _pick(motions: Mapping[str, Motion], actor: str | None, path: Path, role: str) -> Motion:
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


def read_take_motions(source: TakeSource, *, unit: str = "auto", lenient: bool = False) -> dict[str, tuple[str, Motion, MotionSource]]:
    """Read a take's motion files: ``actor -> (role, Motion, MotionSource)`` in role order."""
    out: dict[str, tuple[str, Motion, MotionSource]] = {}
    # one thread per file: the parsers spend their time in numpy and pandas, outside the GIL
    with ThreadPoolExecutor(max_workers=max(1, len(source.motions))) as pool:
        read = list(pool.map(lambda ms: read_motion_file(ms.path, unit=unit, lenient=lenient), source.motions))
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


def _align_frames(source: TakeSource, actors: dict[str, tuple[str, Motion, MotionSource]], lenient: bool) -> tuple[int, int, list[str]]:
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
                f"use --lenient to cut every actor to {n} frames"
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


def _synchronise(
    source: TakeSource, motions: Mapping[str, Motion], audio: tuple[np.ndarray, int] | None,
    lenient: bool, notes: list[str], *, read_windows: bool, clap_window_s: float | None,
) -> tuple[SyncResult | None, str, str | None]:
    """Audio claps against the primary's claps: ``(result, status, error)``.

    Only the clap windows of the track are searched (``hands_data.sync.clap_windows`` with
    ``clap_window_s`` at each end; ``None`` searches the whole track), for claps and for clap
    candidates (``find_claps``; the candidates serve the guided match of ``synchronize``).
    ``read_windows``: read only those windows of ``source.audio`` (memory-mapped, mixed to
    mono; reading errors handled like any sidecar's); otherwise ``audio`` holds the whole track
    the caller read (``None`` when it was unreadable and skipped).
    """
    if source.audio is None or (audio is None and not read_windows):
        return None, "no-audio", None
    primary = motions.get("primary")
    if primary is None:
        # a file that cannot be read is still reported, as a full read would report it
        if read_windows and _sidecar("audio", source.audio, lenient, notes, source,
                                     audio_info) is None:
            return None, "no-audio", None
        return None, "failed", "no primary actor to find the claps in the motion"
    motion_claps = detect_motion_claps(primary)
    if audio is not None:
        samples, rate = audio
        duration_s = samples.shape[0] / rate
        windows = clap_windows(duration_s, motion_claps, clap_window_s=clap_window_s)
        audio_in: AudioWindows | tuple[np.ndarray, int] = (samples, rate)
        search: tuple[tuple[float, float], ...] | None = windows
    else:
        def read(path: Path):  # noqa: ANN202 - (windows, AudioWindows)
            w = clap_windows(audio_info(path).duration_s, motion_claps,
                             clap_window_s=clap_window_s)
            return w, read_audio_windows(path, w, mono=True)

        got = _sidecar("audio", source.audio, lenient, notes, source, read)
        if got is None:
            return None, "no-audio", None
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
    source: TakeSource, *, unit: str = "auto", lenient: bool = False, keep_audio: bool = False,
    clap_window_s: float | None = DEFAULT_CLAP_WINDOW_S,
) -> TakeData:
    """Read every source of one take and build its `TakeData` (positions by FK, float32).

    Motion problems always fail the take. Problems in the audio, annotation or transcript files
    fail it too, unless ``lenient``, where the file is skipped and the reason recorded in the
    take's notes. Audio that cannot be synchronised is never a failure: the take converts
    with ``sync_status="failed"`` and the reason. ``keep_audio`` keeps the samples in the
    result (for the MCAP export). ``clap_window_s``: seconds at each end of the audio searched
    for claps (widened around the motion's claps, see ``docs/sync.md``); ``None``: all of it.
    """
    actors = read_take_motions(source, unit=unit, lenient=lenient)
    n_frames, period, notes = _align_frames(source, actors, lenient)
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

    with ThreadPoolExecutor(max_workers=max(1, len(actors))) as pool:
        computed = list(pool.map(kinematics, actors.items()))
    for (name, (role, _, ms)), (motion, af) in zip(actors.items(), computed, strict=True):
        skel = af.skeleton
        frames.append(af)
        notes += [f"{ms.rel}: {n}" for n in motion.notes]
        actor_records.append(Actor(
            name=name, role=role,  # type: ignore[arg-type]
            participant_id={"primary": source.primary_participant, "robot": source.robot_participant}.get(role),
            skeleton_id=skel.skeleton_id, source=ms.rel,
            source_format=ms.path.suffix.lower().lstrip("."),  # type: ignore[arg-type]
            namespace=motion.actor, n_frames=n_frames,
        ))
        motions[name] = motion

    # the whole track only when it is kept (MCAP); the sync reads just its clap windows
    audio = _sidecar("audio", source.audio, lenient, notes, source, read_audio) if keep_audio else None
    sync, sync_status, sync_error = _synchronise(source, motions, audio, lenient, notes,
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

    utterances = []
    if source.transcript is not None:
        if sync is None:
            notes.append(
                f"transcript {source.rel(source.transcript)} not placed on the motion clock: "
                f"no audio sync ({sync_status})"
            )
        else:
            utterances = _sidecar(
                "transcript", source.transcript, lenient, notes, source,
                lambda p: read_transcript(p, sync, take_id=source.take_id),
            ) or []
    try:
        take = Take(
            take_id=source.take_id, pair=source.pair,
            primary_participant=source.primary_participant,
            robot_participant=source.robot_participant,
            activity_id=source.activity_id, repetition=source.repetition,
            frame_period_ns=period, n_frames=n_frames, actors=actor_records,
            audio=source.rel(source.audio), annotations=source.rel(source.annotations),
            transcript=source.rel(source.transcript), notes=notes,
            sync=sync.to_info() if sync is not None else None, sync_status=sync_status,
            sync_error=sync_error, n_handovers=len(handovers),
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
