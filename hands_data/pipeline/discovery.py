"""Take discovery: an export folder (documented layout or index file) or a single motion
file turned into `TakeSource` records (ids and validated paths). See ``docs/export-layout.md``.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from hands_data.atomic import is_inside
from hands_data.bounded import read_bounded
from hands_data.domain.conventions import ROLES, Role
from hands_data.domain.records import activity_by_id
from hands_data.errors import HandsDataError, IndexFileError, InputError, MissingSourceError
from hands_data.io.jsonfile import read_json_object

__all__ = ["MotionSource", "TakeSource", "discover", "MOTION_SUFFIXES", "INDEX_NAMES"]

MOTION_SUFFIXES = (".bvh", ".fbx")
INDEX_NAMES = ("index.csv", "index.json")
INDEX_COLUMNS = (
    "take_id", "pair", "primary_participant", "robot_participant", "activity_id",
    "primary_motion", "robot_motion", "primary_actor", "robot_actor",
    "audio", "annotations", "holder", "transcript",
)
# matched with fullmatch: '$' would also match before a trailing newline
_ID = re.compile(r"[A-Za-z0-9_.\-]+")
_PAIR = re.compile(r"([A-Za-z0-9_.]+)-([A-Za-z0-9_.]+)")
_TAKE_DIR = re.compile(r"(?P<act>[a-z0-9-]+?)(?:-(?P<rep>\d+))?")
_ROLES = ROLES
_MAX_INDEX_BYTES = 16 << 20


@dataclass(frozen=True)
class MotionSource:
    """One motion file and which of its actors play which role."""

    path: Path
    rel: str
    # role -> actor name inside the file (None: the file's only actor)
    roles: tuple[tuple[Role, str | None], ...]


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

    def relative_text(self, text: str) -> str:
        """``text`` (a message) with this take's absolute source folder cut from the paths it
        names, so that records meant to be shared name files relative to the source folder."""
        if not self.root.is_absolute():
            return text  # paths as the user gave them: relative, no local folder in them
        for prefix in dict.fromkeys((str(self.root), str(self.root.resolve()))):
            text = text.replace(prefix.rstrip("/\\") + os.sep, "")
        return text

    def source_paths(self) -> list[Path]:
        """Every input file of this take, motion files first (the order hashes are listed in)."""
        out = [m.path for m in self.motions]
        out += [p for p in (self.audio, self.annotations, self.holder, self.transcript) if p]
        return list(dict.fromkeys(out))  # each once, in order


# -----------------------------------------------------------------------------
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


def _confined(path: Path | None, root: str) -> Path | None:
    """``path`` (a found file) when it lies inside ``root``, links followed
    (:func:`~hands_data.atomic.is_inside`), else ``None``."""
    return path if path is not None and is_inside(path, root) else None


def _outside(
    paths: dict[str, Path | None], root: str, src: Path,
) -> tuple[dict[str, Path | None], HandsDataError | None]:
    """The found files of a take with those that leave the export folder (through a link)
    dropped, and the problem that names the first of them (as the index layout refuses them)."""
    kept: dict[str, Path | None] = {}
    problem: HandsDataError | None = None
    for name, p in paths.items():
        kept[name] = _confined(p, root)
        if p is not None and kept[name] is None and problem is None:
            problem = InputError(
                f"{p}: leads outside the export folder {src} (to {os.path.realpath(p)}); a "
                f"take's files must lie inside it", path=p)
    return kept, problem


def _read_actors(overrides: dict[str, object], path: Path) -> tuple[dict[Role, str], HandsDataError | None]:
    """take.json's ``actors`` (role -> namespace in take.fbx), checked."""
    actors = overrides.get("actors", {"primary": "primary", "robot": "robot"})
    if not isinstance(actors, dict) or not all(isinstance(v, str) for v in actors.values()):
        return {}, InputError(f"{path}: 'actors' must map each role to a namespace (text)", path=path)
    unknown = sorted(set(actors) - set(_ROLES))
    if unknown:
        return {}, InputError(f"{path}: 'actors' has roles {unknown}; the roles are "
                              f"{', '.join(_ROLES)}", path=path)
    missing = [r for r in _ROLES if r not in actors]
    if missing:
        return {}, InputError(f"{path}: 'actors' names no namespace for {', '.join(missing)}; a take "
                              "has both actors", path=path)
    if len(set(actors.values())) < len(actors):
        return {}, InputError(f"{path}: 'actors' maps both roles to namespace {next(iter(actors.values()))!r}; "
                              "each actor is its own namespace in take.fbx", path=path)
    return actors, None


def _from_layout(src: Path) -> list[TakeSource]:
    takes: list[TakeSource] = []
    root = os.path.realpath(src)
    for pair_dir in sorted(p for p in src.iterdir() if p.is_dir() and not p.name.startswith(".")):
        m = _PAIR.fullmatch(pair_dir.name)
        if not m:
            continue
        for take_dir in sorted(p for p in pair_dir.iterdir() if p.is_dir()):
            primary = _first(take_dir, "primary", MOTION_SUFFIXES)
            robot = _first(take_dir, "robot", MOTION_SUFFIXES)
            both = _first(take_dir, "take", (".fbx",))
            if not (primary or robot or both):
                continue
            found, problem = _outside({
                "primary": primary, "robot": robot, "take": both,
                "take.json": take_dir / "take.json" if (take_dir / "take.json").is_file() else None,
                "audio": _first(take_dir, "audio", (".wav", ".flac", ".ogg")),
                "annotations": _first(take_dir, "annotations", (".csv", ".eaf")),
                "holder": _first(take_dir, "holder", (".csv",)),
                "transcript": _first(take_dir, "transcript", (".srt", ".vtt", ".csv")),
            }, root, src)
            if problem is None:
                primary, robot, both = found["primary"], found["robot"], found["take"]
            else:  # the take fails; nothing outside is read, not even its motion files
                primary = robot = both = None
                found = dict.fromkeys(found)
            motions: list[MotionSource] = []
            overrides: dict[str, object] = {}
            if found["take.json"] is not None:
                try:
                    overrides = _read_take_json(take_dir / "take.json")
                except HandsDataError as e:
                    problem = problem or e
            if both is not None and not (primary or robot):
                actors, bad = _read_actors(overrides, take_dir / "take.json")
                problem = problem or bad
                motions.append(MotionSource(
                    both, both.relative_to(src).as_posix(),
                    tuple((r, a) for r, a in sorted(actors.items())),
                ))
            else:
                for role, path in zip(_ROLES, (primary, robot), strict=True):
                    if path is None and problem is None:
                        problem = problem or MissingSourceError(
                            f"{take_dir}: no {role}.bvh or {role}.fbx beside the other actor's file",
                            path=take_dir,
                        )
                    elif path is not None:
                        motions.append(MotionSource(path, path.relative_to(src).as_posix(), ((role, None),)))
            tm = _TAKE_DIR.fullmatch(take_dir.name)
            activity, rep = None, None
            if tm:
                try:
                    activity = activity_by_id(tm.group("act")).activity_id
                    rep = int(tm.group("rep")) if tm.group("rep") else None
                except KeyError:
                    activity = None
            given_activity = overrides.get("activity_id", activity)
            activity = None
            if given_activity is not None:
                try:
                    activity = (activity_by_id(given_activity).activity_id
                                if isinstance(given_activity, str) else None)
                except KeyError as e:
                    problem = problem or InputError(f"{take_dir / 'take.json'}: {e.args[0]}",
                                                    path=take_dir / "take.json")
                    activity = None
                if activity is None:
                    problem = problem or InputError(f"{take_dir / 'take.json'}: 'activity_id' must be "
                                                    f"an activity id (text)", path=take_dir / "take.json")
            take_id = f"{pair_dir.name}_{take_dir.name}"
            given = overrides.get("take_id", take_id)
            if isinstance(given, str) and _ID.fullmatch(given):
                take_id = given
            else:  # the take fails under its folder's id, naming its take.json
                problem = problem or InputError(
                    f"{take_dir / 'take.json'}: 'take_id' {str(given)[:60]!r} must be text of A-Z a-z "
                    "0-9 _ . -", path=take_dir / "take.json")
            takes.append(TakeSource(
                take_id=take_id, pair=pair_dir.name, root=src, motions=motions,
                primary_participant=m.group(1), robot_participant=m.group(2),
                activity_id=activity, repetition=rep,
                audio=found["audio"], annotations=found["annotations"], holder=found["holder"],
                transcript=found["transcript"], overrides=overrides, problem=problem,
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
        if not _ID.fullmatch(t.take_id):
            raise InputError(f"{where}: take id {t.take_id!r} has characters other than A-Z a-z 0-9 _ . -")
        if t.take_id in seen:
            where_ = f"{_source_folder(seen[t.take_id])} and {_source_folder(t)}"
            raise InputError(f"{where}: take id {t.take_id!r} appears twice ({where_}); a take.json "
                             "'take_id' may not repeat another take's")
        seen[t.take_id] = t


def _source_folder(t: TakeSource) -> str:
    """The folder of a take's first motion file, relative to the export (for messages)."""
    return str(Path(t.motions[0].rel).parent) if t.motions else t.take_id


def _names(names: set[str], n: int = 8) -> str:
    """At most ``n`` of ``names`` (sorted, each cut to 40 characters) for a message."""
    shown = sorted(names)
    text = f"[{', '.join(repr(x[:40]) for x in shown[:n])}]"
    return text + (f" and {len(shown) - n} more" if len(shown) > n else "")


def _quote(text: str, n: int = 120) -> str:
    """``repr`` of ``text``, cut to about ``n`` characters for a message."""
    return repr(text) if len(text) <= n else repr(text[:n]) + f"... ({len(text)} characters)"


def _resolve_index_path(root: Path, rel: str, index: Path, entry: int | str, column: str) -> Path:
    """An index file's path ``rel`` (column ``column`` of entry ``entry``) resolved, raising
    ``IndexFileError`` unless it is relative, has no ``..`` and stays inside the export folder
    ``root`` with links followed (:func:`~hands_data.atomic.is_inside`), and
    ``MissingSourceError`` unless it is a file."""
    if not rel:
        raise IndexFileError(index, entry, f"column {column!r} is empty")
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts or "\0" in rel:
        raise IndexFileError(index, entry, f"{column} {_quote(rel)} must be a relative path inside {root}")
    try:
        full = Path(os.path.realpath(root / p))
        if not is_inside(full, root):
            raise IndexFileError(index, entry, f"{column} {_quote(rel)} leaves the export folder {root}")
        exists = full.is_file()
    except OSError as e:  # a name too long for the file system, say
        raise IndexFileError(index, entry, f"{column} {_quote(rel)}: not a usable path "
                                           f"({e.strerror or e})") from None
    if not exists:
        raise MissingSourceError(f"{index}, entry {entry}: {column} {_quote(rel)} does not exist", path=root / p)
    return full


def _from_index(src: Path, index: Path) -> list[TakeSource]:
    raw = read_bounded(index, max_bytes=_MAX_INDEX_BYTES,
                       fail=lambda problem: IndexFileError(index, None, problem))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise IndexFileError(index, None, f"not UTF-8 (byte {e.start})") from None
    rows: list[dict[str | None, object]]  # a CSV row holds cells beyond the header under None
    if index.suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise IndexFileError(index, f"line {e.lineno}", f"invalid JSON: {e.msg}") from None
        except RecursionError:
            raise IndexFileError(index, None, "invalid JSON: nested too deeply") from None
        except ValueError as e:  # an integer of more than sys.get_int_max_str_digits() digits
            raise IndexFileError(index, None, f"invalid JSON: {str(e)[:120]}") from None
        if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
            raise IndexFileError(index, None, "expected a JSON list of objects")
        rows = data
    else:
        reader = csv.DictReader(io.StringIO(text))
        try:
            unknown = set(reader.fieldnames or []) - set(INDEX_COLUMNS)
            if unknown:
                raise IndexFileError(index, "header",
                                     f"unknown columns {_names(unknown)}; known: {', '.join(INDEX_COLUMNS)}")
            rows = list(reader)
        except csv.Error as e:  # a field over csv's limit (128 kB), a NUL
            raise IndexFileError(index, None, f"not a readable CSV row after line {reader.line_num} ({e})") from None
    takes = []
    root = src.resolve()
    for i, row in enumerate(rows, start=1):
        entry = f"row {i}" if index.suffix == ".csv" else f"item {i}"
        if None in row:  # csv.DictReader puts the cells beyond the header under None
            extra = row[None]
            raise IndexFileError(index, entry, f"{len(extra) if isinstance(extra, list) else 1} "
                                               f"cell(s) more than the header's columns")
        # (no None key is left: one raised above)
        r = {k: ("" if v is None else str(v)).strip() for k, v in row.items() if k is not None}
        unknown = set(r) - set(INDEX_COLUMNS)
        if unknown:
            raise IndexFileError(index, entry, f"unknown keys {_names(unknown)}")
        take_id = r.get("take_id", "")
        if not take_id or not _ID.fullmatch(take_id):
            raise IndexFileError(index, entry, f"take_id {_quote(take_id)} must be non-empty, of A-Z a-z 0-9 _ . -")
        prim = _resolve_index_path(root, r.get("primary_motion", ""), index, entry, "primary_motion")
        motions: list[MotionSource]
        if r.get("robot_motion"):
            rob = _resolve_index_path(root, r["robot_motion"], index, entry, "robot_motion")
            motions = [
                MotionSource(prim, r["primary_motion"], (("primary", r.get("primary_actor") or None),)),
                MotionSource(rob, r["robot_motion"], (("robot", r.get("robot_actor") or None),)),
            ]
        else:
            roles: tuple[tuple[Role, str | None], ...] = ()
            if r.get("primary_actor") or r.get("robot_actor"):
                roles = tuple((role, r.get(f"{role}_actor") or None) for role in _ROLES)
            motions = [MotionSource(prim, r["primary_motion"], roles)]
        act = r.get("activity_id") or None
        if act is not None:
            try:
                activity_by_id(act)
            except KeyError as e:
                raise IndexFileError(index, entry, str(e.args[0])) from None

        def opt(col: str, entry: str = entry, r: dict[str, str] = r) -> Path | None:
            return _resolve_index_path(root, r[col], index, entry, col) if r.get(col) else None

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
