"""`convert`: an export folder to a converted dataset; `merge`: shards into one dataset.

Takes are mapped over any ``concurrent.futures.Executor`` (a process pool by default). One
writer at a time holds the dataset folder (:func:`hands_data.store.locking.writer_lock`). Each
take's outputs are written under temporary names and renamed together only when the whole
take succeeded, so a failing take never corrupts others and keeps the outputs it had; each
done take is appended to a journal, so a run killed at any moment resumes where it stopped
(see ``docs/dataset.md``, "Re-runs, crashes and integrity"). A re-run converts only takes
whose sources changed (sha256 in ``dataset.json``; a source with the size and ``mtime_ns``
the writer's stat cache recorded when it hashed it is not hashed again unless ``verify``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import threading
import time
from collections.abc import Callable, Container, Iterable, Sequence
from concurrent.futures import (
    Executor,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    as_completed,
)
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hands_data._version import __version__
from hands_data.atomic import (
    atomic_copy,
    atomic_group,
    atomic_write_text,
    inside_folder,
    remove_temporaries,
    sha256_file,
    unlink_inside,
)
from hands_data.domain.conventions import (
    CLAP_WINDOW_S,
    DEFAULT_ROOT_CONVENTION,
    HANDEDNESS,
    OUTPUT_UNIT,
    QUATERNION_LAYOUT,
    ROT6D_LAYOUT,
    SCHEMA_VERSION,
    UP_AXIS,
    SourceUnit,
)
from hands_data.domain.records import (
    DatasetManifest,
    FailedTake,
    JournalHeader,
    OutputFile,
    SourceFile,
    TakeEntry,
)
from hands_data.errors import (
    DatasetError,
    ExportError,
    HandsDataError,
    OutputExistsError,
    OutputLinkError,
    Remedy,
)
from hands_data.pipeline.discovery import TakeSource, discover
from hands_data.pipeline.journal import Journal, read_journal, remove_journal
from hands_data.store.integrity import (
    OUTPUT_DIRS,
    WRITER_DIRS,
    FileStat,
    SourceStat,
    check_file,
    file_stat,
    is_exported_mcap,
    listed_files,
    read_manifest,
    read_stat_cache,
    unlisted_files,
    write_stat_cache,
)
from hands_data.store.layout import (
    CARD_NAME,
    FRAMES_DIR,
    HANDOVERS_TABLE,
    MANIFEST_NAME,
    STATE_DIR,
    TABLES,
    TAKES_TABLE,
    UTTERANCES_TABLE,
    frames_path,
    mcap_path,
    resolve_source_root,
    same_source,
    skeleton_path,
    source_root_record,
)
from hands_data.store.locking import WriterLock, writer_lock

if TYPE_CHECKING:
    from hands_data.domain.takedata import TakeData

__all__ = ["ConvertOptions", "ConvertReport", "convert", "merge", "shard_of"]

log = logging.getLogger(__name__)

Progress = Callable[[str, str], None]  # (status: "ok"|"skipped"|"mcap"|"failed", take_id)

#: A source whose mtime is closer than this to the moment it is hashed is "racy": a write in
#: the same timestamp tick as the hash would keep its mtime (coarse clocks, 2 s on FAT, network
#: file systems' skew), so its stat is not recorded in the stat cache and it is hashed again
#: next time. The manifest holds no stat at all: it is the same for the same source bytes.
RECENT_NS = 2_000_000_000
#: How often a worker checks that the process that started it is still there.
_PARENT_POLL_S = 0.5


#: A manifest's ``options``: each :class:`ConvertOptions` field's name and value (as
#: ``DatasetManifest.options`` types them).
OptionValues = dict[str, str | float | bool | None]


@dataclass(frozen=True)
class ConvertOptions:
    """Per-take conversion settings (picklable: sent to worker processes)."""

    unit: SourceUnit = "auto"
    lenient: bool = False
    mcap: bool = False
    clap_window_s: float | None = CLAP_WINDOW_S


@dataclass
class ConvertReport:
    """What a run did. ``ok`` is False when any take failed.

    ``unchanged_by_stat``: skipped takes whose sources had the size and ``mtime_ns`` the
    writer's stat cache records, so were not hashed (``verify=True`` hashes them); ``resumed``: takes a
    killed run had finished, kept (also in ``skipped``); ``temporaries_removed``: files a killed run left;
    ``took_over``: the holder record of a dead writer whose lock this run took over.
    """

    out: Path
    converted: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    #: takes in ``skipped`` (unchanged) whose MCAP log this run added (``mcap=True``)
    mcap_added: list[str] = field(default_factory=list)
    failed: list[FailedTake] = field(default_factory=list)
    manifest: DatasetManifest | None = None
    unchanged_by_stat: list[str] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)
    temporaries_removed: int = 0
    took_over: dict[str, object] | None = None

    @property
    def ok(self) -> bool:
        return not self.failed


def shard_of(take_id: str, n: int) -> int:
    """Deterministic shard of a take: stable under adding or removing other takes."""
    return int(hashlib.sha256(take_id.encode()).hexdigest()[:12], 16) % n


def _conventions() -> dict[str, str]:
    return {
        "length_unit": OUTPUT_UNIT, "up_axis": UP_AXIS, "handedness": HANDEDNESS,
        "time": "integer t_ns = frame * frame_period_ns", "quaternion": QUATERNION_LAYOUT,
        "rot6d": ROT6D_LAYOUT, "root": DEFAULT_ROOT_CONVENTION,
        "positions": "world, float32, (J*3) joint-major", "rotations": "local, float32, (J*4)",
    }


# --- the heavy parts, imported when a take is converted (a no-op re-run needs none) ---------
def assemble_take(source: TakeSource, **kwargs: Any) -> TakeData:
    """:func:`hands_data.pipeline.assembly.assemble_take` (imported on first use)."""
    from hands_data.pipeline.assembly import assemble_take as assemble

    return assemble(source, **kwargs)


def _write_frames(data: TakeData, actor: Any, path: Path) -> None:
    from hands_data.export.parquet import write_frames

    write_frames(data, actor, str(path))


# --- sources -------------------------------------------------------------------------------
def _hash_sources(source: TakeSource) -> tuple[list[SourceFile], dict[str, SourceStat]]:
    """sha256 and size of each source, and ``(size, mtime_ns)`` of those whose stat may be
    trusted next time (not changing while hashed, nor too recent, see :data:`RECENT_NS`)."""
    out: list[SourceFile] = []
    trusted: dict[str, SourceStat] = {}
    for p in source.source_paths():
        before = os.stat(p)
        started = time.time_ns()
        digest = sha256_file(p)
        after = os.stat(p)
        rel = source.rel(p) or p.name
        steady = (before.st_size, before.st_mtime_ns) == (after.st_size, after.st_mtime_ns)
        if steady and after.st_mtime_ns < started - RECENT_NS:
            trusted[rel] = (after.st_size, after.st_mtime_ns)
        out.append(SourceFile(path=rel, sha256=digest, size=after.st_size))
    return out, trusted


def _same_content(a: Sequence[SourceFile], b: Sequence[SourceFile]) -> bool:
    return [(s.path, s.sha256, s.size) for s in a] == [(s.path, s.sha256, s.size) for s in b]


def _unchanged_by_stat(source: TakeSource, prev: TakeEntry, known: dict[str, SourceStat]) -> bool:
    """Whether every source has the path and size the previous entry records, and the size
    and mtime_ns the stat cache trusts."""
    paths = source.source_paths()
    if len(paths) != len(prev.sources):
        return False
    root = str(source.root) + os.sep
    for p, rec in zip(paths, prev.sources, strict=True):
        text = str(p)  # source.rel(p), without pathlib's cost, for the paths below the root
        rel = text[len(root):].replace(os.sep, "/") if text.startswith(root) else source.rel(p)
        seen = known.get(rel) if rel is not None else None
        if seen is None or rel != rec.path:
            return False
        try:
            st = os.stat(p)
        except OSError:
            return False
        if st.st_size != rec.size or (st.st_size, st.st_mtime_ns) != tuple(seen):
            return False
    return True


# --- outputs -------------------------------------------------------------------------------
def _outputs_intact(
    out: Path, entry: TakeEntry, cached: dict[str, FileStat], *, hash_changed: bool,
    removed: Container[str] = (),
) -> dict[str, FileStat] | None:
    """The stats of a take's outputs when they are the files its entry records, and the
    skeletons its actors name are there (and not in ``removed``: to be removed before the
    take is converted); else ``None``. A file whose stat differs from ``cached`` is hashed
    when ``hash_changed``, else counts as not intact."""
    stats: dict[str, FileStat] = {}
    for o in entry.outputs:
        c = cached.get(o.path)
        if not hash_changed:
            now = file_stat(out / o.path)
            if c is None or now != tuple(c) or now[0] != o.size:
                return None
            stats[o.path] = now
            continue
        what, now = check_file(out, o, c)
        if what is not None or now is None:
            return None
        stats[o.path] = now
    for a in entry.take.actors:
        rel = skeleton_path(a.skeleton_id)
        if rel in removed or file_stat(out / rel) is None:
            return None
    return stats


Outcome = tuple[str, str, dict[str, FileStat], dict[str, SourceStat]]


def _convert_one(
    source: TakeSource, out: Path, options: ConvertOptions, previous: str | None,
    cached: dict[str, FileStat],
) -> Outcome:
    """Worker: convert one take. Returns ``(status, json, output stats, trusted source stats)`` with
    status ok|skipped|failed (json: a ``TakeEntry``, or a ``FailedTake``)."""
    try:
        if source.problem is not None:
            raise source.problem
        # hashing (hashlib releases the GIL) overlaps with reading when nothing can be skipped
        with ThreadPoolExecutor(max_workers=1) as hasher:
            hashing = hasher.submit(_hash_sources, source)
            if previous is not None:
                prev = TakeEntry.model_validate_json(previous)
                sources, trusted = hashing.result()
                if _same_content(prev.sources, sources):
                    stats = _outputs_intact(out, prev, cached, hash_changed=True)
                    if stats is not None:
                        if not options.mcap or _has_mcap(prev):
                            return "skipped", prev.model_dump_json(), stats, trusted
                        entry, mcap_stat = _add_mcap(source, out, prev)
                        return "mcap", entry.model_dump_json(), {**stats, **mcap_stat}, trusted
            data = assemble_take(
                source, unit=options.unit, lenient=options.lenient, keep_audio=options.mcap,
                clap_window_s=options.clap_window_s,
            )
            sources, trusted = hashing.result()
        return "ok", *_write_take(source, data, out, options, sources), trusted
    except HandsDataError as e:
        return "failed", _failed(source, str(e), type(e).__name__, e.remedy), {}, {}
    except (MemoryError, OSError) as e:
        return "failed", _failed(source, f"{type(e).__name__}: {e}", type(e).__name__), {}, {}
    except Exception as e:  # a bug must not take the other takes down; the trace goes to the log
        log.exception("take %s: internal error", source.take_id)
        return "failed", _failed(
            source, f"internal error ({type(e).__name__}: {e}); please report it", "InternalError"
        ), {}, {}


def _write_take(
    source: TakeSource, data: TakeData, out: Path, options: ConvertOptions,
    sources: list[SourceFile],
) -> tuple[str, dict[str, FileStat]]:
    """Write a take's outputs under temporary names, rename them together; its entry's JSON
    and the stats of its outputs."""
    rels = [frames_path(data.take.pair, data.take.take_id, a.actor) for a in data.actors]
    records: list[OutputFile] = []
    with atomic_group() as group:
        tmps = [group.path(inside_folder(out, rel)) for rel in rels]
        with ThreadPoolExecutor(max_workers=max(1, len(rels))) as writers:  # pyarrow frees the GIL
            list(writers.map(lambda a, tmp: _write_frames(data, a, tmp), data.actors, tmps))
        for rel, tmp in zip(rels, tmps, strict=True):
            records.append(OutputFile(path=rel, sha256=sha256_file(tmp), size=tmp.stat().st_size))
        for skel_rel, actor in {skeleton_path(a.skeleton.skeleton_id): a for a in data.actors}.items():
            if file_stat(inside_folder(out, skel_rel)) is None:
                text = actor.skeleton.model_dump_json(indent=2) + "\n"
                group.path(inside_folder(out, skel_rel)).write_text(text, encoding="utf-8")
        if options.mcap:
            from hands_data.export.mcap import write_take_mcap

            rel = mcap_path(data.take.take_id)
            tmp = group.path(inside_folder(out, rel))
            write_take_mcap(data, tmp, overwrite=True, attachments=_attachments(source))
            records.append(OutputFile(path=rel, sha256=sha256_file(tmp), size=tmp.stat().st_size))
    stats = {}
    for o in records:
        st = file_stat(out / o.path)
        if st is not None:
            stats[o.path] = st
    entry = TakeEntry(
        take=data.take, sources=sources, outputs=records,
        handovers=data.handovers, utterances=data.utterances,
    )
    return entry.model_dump_json(), stats


def _failed(source: TakeSource, error: str, error_type: str, remedy: Remedy | None = None) -> str:
    return FailedTake(
        take_id=source.take_id, sources=[source.rel(p) or str(p) for p in source.source_paths()],
        error=source.relative_text(error), error_type=error_type, remedy=remedy,
    ).model_dump_json()


def _attachments(source: TakeSource) -> dict[str, bytes]:
    """The take's annotation and transcript files for its MCAP log (relative path -> bytes)."""
    return {
        source.rel(p) or p.name: p.read_bytes()
        for p in (source.annotations, source.transcript) if p is not None
    }


def _has_mcap(entry: TakeEntry) -> bool:
    return any(o.path == mcap_path(entry.take.take_id) for o in entry.outputs)


def _add_mcap(source: TakeSource, out: Path, entry: TakeEntry) -> tuple[TakeEntry, dict[str, FileStat]]:
    """Write the MCAP log of a take that is already converted (from its frames files, its
    manifest entry and the source audio), as a conversion with ``mcap=True`` writes it; the
    entry with it, and its stat."""
    from hands_data.export.mcap import write_take_mcap
    from hands_data.io.audio import read_audio
    from hands_data.store.dataset import read_take_data

    data = read_take_data(out, entry)
    if entry.take.sync is not None and source.audio is not None:
        data.audio = read_audio(source.audio)
    rel = mcap_path(source.take_id)
    with atomic_group() as group:
        tmp = group.path(inside_folder(out, rel))
        write_take_mcap(data, tmp, overwrite=True, attachments=_attachments(source))
        record = OutputFile(path=rel, sha256=sha256_file(tmp), size=tmp.stat().st_size)
    st = file_stat(out / rel)
    return (entry.model_copy(update={"outputs": [*entry.outputs, record]}),
            {rel: st} if st is not None else {})


def _watch_parent() -> None:
    """Worker initializer: exit when the process that started this worker is gone (killed,
    say), instead of waiting for work that will never come."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(_PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="hands-data-parent-watch", daemon=True).start()


# --- the output folder ---------------------------------------------------------------------
def _check_out_path(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a folder", path=out)


def _has_content(out: Path) -> bool:
    """Whether ``out`` holds anything but the writer's state folder."""
    try:
        return any(p.name != STATE_DIR for p in out.iterdir())
    except FileNotFoundError:
        return False


def _journal_header(out: Path) -> JournalHeader | None:
    header, _ = read_journal(out)
    return header


def _prepare_out(
    out: Path, src: Path, force: bool, known: tuple[FileStat | None, DatasetManifest | None] | None = None,
) -> tuple[FileStat | None, DatasetManifest | None]:
    """Check that ``out`` may be written; return the stat of its manifest and the manifest
    (for incremental runs when it was converted from ``src``; with ``force`` over another
    dataset, so that its outputs are removed). A folder holding only an unfinished
    conversion of the same source (a killed first run) is resumed. ``known``: an earlier
    answer, re-used when the manifest's stat is still the same."""
    _check_out_path(out)
    if not out.exists():
        return None, None
    st = file_stat(out / MANIFEST_NAME)
    if known is not None and st is not None and known[0] == st:
        previous = known[1]
    else:
        previous = read_manifest(out)
    if previous is None:
        if not _has_content(out) or force:
            return st, None
        header = _journal_header(out)
        if header is not None and header.operation == "convert":
            if same_source(out, header.source_root, src):
                return st, None
            where = resolve_source_root(out, header.source_root) or header.source_root
            raise OutputExistsError(
                f"{out}: holds an unfinished conversion of {where}, not {src}; replacing it "
                f"was not asked for", path=out, remedy="force",
            )
        raise OutputExistsError(
            f"{out}: folder is not empty and holds no {MANIFEST_NAME}; choose an empty "
            f"folder, or ask to write into it anyway", path=out, remedy="force",
        )
    if not same_source(out, previous.source_root, src) and not force:
        where = resolve_source_root(out, previous.source_root) or previous.source_root
        raise OutputExistsError(
            f"{out}: holds a dataset converted from {where}, not {src}; replacing it was not "
            f"asked for", path=out, remedy="force",
        )
    return st, previous


def _refuse_links(out: Path) -> None:
    """Raise ``OutputLinkError`` for a symbolic link where the dataset has folders (the state
    folder, frames/, its pair folders, skeletons/, mcap/): nothing is written through one."""
    for d in (STATE_DIR, *OUTPUT_DIRS):
        p = out / d
        if os.path.islink(p):
            raise OutputLinkError(p, os.readlink(p))
    frames = out / FRAMES_DIR
    if frames.is_dir():
        for p in frames.iterdir():  # a 1.0 dataset's pair=<pair>/ folders
            if p.is_symlink() and p.is_dir():
                raise OutputLinkError(p, os.readlink(p))


def _sweep(out: Path, listed: Iterable[str], owned: Container[str]) -> list[str]:
    """Remove the files under frames/, skeletons/ and mcap/ that the manifest will not list
    and that a writer of hands-data makes (``.parquet``, ``.json``, ``.mcap``); return them.
    An MCAP log of ``export-mcap`` stays unless the earlier manifest listed it (``owned``:
    ``convert --mcap`` wrote it)."""
    removed = []
    for rel in unlisted_files(out, listed):
        if is_exported_mcap(rel) and rel not in owned:
            continue
        if rel.endswith((".parquet", ".json", ".mcap")) and file_stat(out / rel) is not None:
            unlink_inside(out, rel)
            _remove_empty_folders(out / rel, out)
            removed.append(rel)
    return removed


def _remove_empty_folders(removed: Path, out: Path) -> None:
    """Remove the folders above a removed output that it left empty (a 1.0 dataset's
    ``frames/pair=<pair>/``), up to ``out``'s own folders (``frames/``, ``mcap/``)."""
    folder = removed.parent
    while folder.parent != out and folder != out and folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()
        folder = folder.parent


def _same_run(a: JournalHeader, b: JournalHeader) -> bool:
    """Whether two journal headers ask for the same conversions (the shard only picks takes)."""
    return a.model_dump(exclude={"shard"}) == b.model_dump(exclude={"shard"})


def _header(source_root: str, options: ConvertOptions, shard: tuple[int, int] | None) -> JournalHeader:
    return JournalHeader(
        operation="convert", source_root=source_root, tool_version=__version__,
        options=dataclasses.asdict(options), shard=f"{shard[0]}/{shard[1]}" if shard else None,
    )


def convert(
    src: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    unit: SourceUnit = "auto",
    lenient: bool = False,
    mcap: bool = False,
    clap_window_s: float | None = CLAP_WINDOW_S,
    shard: tuple[int, int] | None = None,
    force: bool = False,
    verify: bool = False,
    progress: Progress | None = None,
    on_discovered: Callable[[int], None] | None = None,
) -> ConvertReport:
    """Convert the takes in ``src`` into the dataset folder ``out``.

    ``workers``: worker processes (default: all cores; 1 converts in this process).
    ``executor``: any ``concurrent.futures.Executor`` to use instead (e.g. a Dask client's).
    ``shard=(i, n)``: convert only the takes with ``shard_of(take_id, n) == i``.
    ``clap_window_s``: seconds at each end of the audio searched for claps (``None``: all).
    ``verify``: hash every source and every output of an earlier run, trusting no size and
    mtime (a re-run otherwise skips the hash of a file whose stat is what it was).
    Raises ``HandsDataError`` for problems with ``src`` or ``out`` as a whole
    (``DatasetLockedError`` while another process writes ``out``; ``OutputLinkError`` for a
    symbolic link among its folders); a failing take is reported in ``ConvertReport.failed``
    and the others are still written.
    """
    src, out = Path(src), Path(out)
    sources = discover(src)
    source_root = source_root_record(src, out)
    if shard is not None:
        i, n = shard
        if not (n >= 1 and 0 <= i < n):
            raise HandsDataError(f"shard {i}/{n}: expected 0 <= i < n")
        sources = [s for s in sources if shard_of(s.take_id, n) == i]
    earlier = _prepare_out(out, src, force)  # before the lock makes anything in a foreign folder
    if out.exists():
        _refuse_links(out)
    request = _ConvertRequest(
        src=src, out=out, source_root=source_root, shard=shard, force=force, verify=verify,
        options=ConvertOptions(unit=unit, lenient=lenient, mcap=mcap, clap_window_s=clap_window_s),
    )
    with writer_lock(out, "convert") as lock:
        return _convert_locked(
            request, sources, lock, earlier, workers=workers, executor=executor, progress=progress,
            on_discovered=on_discovered,
        )


@dataclass(frozen=True)
class _ConvertRequest:
    """What a ``convert`` call asks for: its folders, per-take options and shard."""

    src: Path
    out: Path
    source_root: str  # as the manifest records it
    options: ConvertOptions
    shard: tuple[int, int] | None
    force: bool
    verify: bool


#: A take for a worker: its source, the earlier entry's JSON (or ``None``), its outputs' cached stats.
_Job = tuple[TakeSource, str | None, dict[str, FileStat]]


@dataclass(frozen=True)
class _Kept:
    """A take skipped without hashing: its sources have the stats the cache trusts and its
    outputs are the files its earlier entry records (``stats``)."""

    entry: TakeEntry
    stats: dict[str, FileStat]


@dataclass(frozen=True)
class _ConvertPlan:
    """What a locked ``convert`` run does, read from the output folder by :func:`_plan_convert`.

    ``reuse``: earlier entries a take may keep (the manifest's when its records still hold,
    and those a killed run of the same conversion journaled: ``resumed``, in journal order);
    ``cached``, ``known``: the output and trusted source stats (stat cache and journal);
    ``stale_skeletons``: ``(path, what)`` of the earlier run's skeletons that are not what it
    wrote, removed so that their takes write them again; ``kept``: takes skipped by stat
    alone; ``jobs``: the takes for the workers, both in source order. Nothing here is changed
    once planned.
    """

    header: JournalHeader
    resume: bool
    previous: DatasetManifest | None
    reuse: dict[str, TakeEntry]
    resumed: tuple[str, ...]
    cached: dict[str, FileStat]
    known: dict[str, SourceStat]
    old_sources: dict[str, SourceStat] | None  # the stat cache's, when there is one
    stale_skeletons: tuple[tuple[str, str], ...]
    kept: tuple[_Kept, ...]
    jobs: tuple[_Job, ...]


def _records_options(o: OptionValues) -> OptionValues:
    """The options that shape a take's records: all but ``mcap``, which changes none (a run
    that asks for it adds the MCAP logs of unchanged takes without converting them again)."""
    return {k: v for k, v in o.items() if k != "mcap"}


def _reusable_entries(request: _ConvertRequest, previous: DatasetManifest | None) -> dict[str, TakeEntry]:
    """The earlier manifest's entries by take, when its records still hold: a dataset written
    by another hands-data version or layout, or with other options, is converted anew."""
    reusable = (
        previous is not None and previous.schema_version == SCHEMA_VERSION
        and same_source(request.out, previous.source_root, request.src)
        and previous.tool_version == __version__
        and _records_options(previous.options) == _records_options(dataclasses.asdict(request.options))
    )
    return {e.take.take_id: e for e in previous.takes} if previous and reusable else {}


def _stale_skeletons(
    out: Path, previous: DatasetManifest | None, cached: dict[str, FileStat], verify: bool,
) -> tuple[tuple[str, str], ...]:
    """``(path, what)`` of the earlier run's skeletons that are there but not what it wrote."""
    stale = []
    for sk in previous.skeletons if previous is not None else ():
        what, _ = check_file(out, sk, None if verify else cached.get(sk.path))
        if what is not None and what != "missing":
            stale.append((sk.path, what))
    return tuple(stale)


def _plan_convert(
    request: _ConvertRequest, sources: Sequence[TakeSource],
    earlier: tuple[FileStat | None, DatasetManifest | None],
) -> _ConvertPlan:
    """Decide what a locked run does (see :class:`_ConvertPlan`): reads the output folder (its
    manifest, journal, stat cache, skeletons, and the stats of sources and outputs), writes
    nothing. ``earlier``: :func:`_prepare_out`'s answer from before the lock."""
    out, verify = request.out, request.verify
    _, previous = _prepare_out(out, request.src, request.force, earlier)  # again: the folder is ours only now
    header = _header(request.source_root, request.options, request.shard)
    old_header, records = read_journal(out)
    resume = old_header is not None and _same_run(old_header, header)
    cache = read_stat_cache(out)
    cached = dict(cache.files)
    known = dict(cache.sources)  # sources whose stat is trusted (none without a cache)
    reuse = _reusable_entries(request, previous)
    resumed = []
    if resume:
        for done in records:
            reuse[done.take.take.take_id] = done.take
            resumed.append(done.take.take.take_id)
            cached.update(done.stat)
            known.update(done.sources)
    stale = _stale_skeletons(out, previous, cached, verify)
    removed = {path for path, _ in stale}
    kept: list[_Kept] = []
    jobs: list[_Job] = []
    for s in sources:
        prev = reuse.get(s.take_id)
        if (prev is not None and s.problem is None and not verify
                and (not request.options.mcap or _has_mcap(prev)) and _unchanged_by_stat(s, prev, known)):
            intact = _outputs_intact(out, prev, cached, hash_changed=False, removed=removed)
            if intact is not None:
                kept.append(_Kept(prev, intact))
                continue
        prev_json = prev.model_dump_json() if prev is not None else None
        own = {o.path: cached[o.path] for o in prev.outputs if o.path in cached} if prev and not verify else {}
        jobs.append((s, prev_json, own))
    return _ConvertPlan(
        header=header, resume=resume, previous=previous, reuse=reuse, resumed=tuple(resumed),
        cached=cached, known=known, old_sources=cache.sources if cache.found else None,
        stale_skeletons=stale, kept=tuple(kept), jobs=tuple(jobs),
    )


def _convert_locked(
    request: _ConvertRequest, sources: Sequence[TakeSource], lock: WriterLock,
    earlier: tuple[FileStat | None, DatasetManifest | None], *, workers: int | None,
    executor: Executor | None, progress: Progress | None, on_discovered: Callable[[int], None] | None,
) -> ConvertReport:
    """Carry out :func:`_plan_convert`'s plan in the locked output folder."""
    out = request.out
    report = ConvertReport(out=out, took_over=lock.took_over)
    _refuse_links(out)
    report.temporaries_removed = len(remove_temporaries(out, into=WRITER_DIRS))
    plan = _plan_convert(request, sources, earlier)
    report.resumed = list(plan.resumed)
    if on_discovered:
        on_discovered(len(sources))
    for path, what in plan.stale_skeletons:
        log.warning("%s: %s; written again", out / path, what)
        unlink_inside(out, path)
    journal = Journal(out, plan.header, keep=plan.resume)
    outcomes = _Outcomes(out, plan, report, journal, progress)
    for k in plan.kept:
        outcomes.keep(k)
    if plan.jobs:
        journal.start()  # a run killed before its first take is done is still resumed
    try:
        _run_jobs(list(plan.jobs), out, request.options, workers, executor, outcomes.handle)
    finally:
        journal.close()
    report.manifest = _write_converted(request, plan, outcomes)
    remove_journal(out)
    return report


class _Outcomes:
    """The takes of a run as they are done: their entries and outputs' stats, the trusted
    stats of the sources hashed (``None`` for one not trusted), and the report and journal."""

    def __init__(self, out: Path, plan: _ConvertPlan, report: ConvertReport, journal: Journal,
                 progress: Progress | None) -> None:
        self.out, self.plan, self.report, self.journal, self.progress = out, plan, report, journal, progress
        self.entries: dict[str, TakeEntry] = {}
        self.stats: dict[str, FileStat] = {}
        self.hashed: dict[str, SourceStat | None] = {}

    def keep(self, kept: _Kept) -> None:
        """A take skipped by stat alone."""
        take_id = kept.entry.take.take_id
        self.report.unchanged_by_stat.append(take_id)
        self.entries[take_id] = kept.entry
        self.stats.update(kept.stats)
        self.report.skipped.append(take_id)
        if self.progress:
            self.progress("skipped", take_id)

    def handle(self, status: str, payload: str, take_stats: dict[str, FileStat],
               take_sources: dict[str, SourceStat], take_id: str) -> None:
        """A worker's :data:`Outcome` for ``take_id``."""
        report = self.report
        if status == "failed":
            f = FailedTake.model_validate_json(payload)
            prev = self.plan.reuse.get(take_id)
            kept = None if prev is None else _outputs_intact(self.out, prev, self.plan.cached, hash_changed=True)
            if prev is not None and kept is not None:
                self.entries[take_id] = prev
                self.stats.update(kept)
                f.previous_kept = True
            report.failed.append(f)
            log.info("take %s failed: %s", take_id, f.error)  # the report carries it; the CLI prints it
        else:
            entry = self.entries[take_id] = TakeEntry.model_validate_json(payload)
            self.stats.update(take_stats)
            self.hashed.update({s.path: take_sources.get(s.path) for s in entry.sources})
            if status in ("ok", "mcap"):  # new outputs in place
                self.journal.append(entry, take_stats, take_sources)
            (report.skipped if status in ("skipped", "mcap") else report.converted).append(take_id)
            if status == "mcap":
                report.mcap_added.append(take_id)
        if self.progress:
            self.progress(status, take_id)


def _write_converted(request: _ConvertRequest, plan: _ConvertPlan, outcomes: _Outcomes) -> DatasetManifest:
    """Sort the report, write the tables, the card and the manifest of a run's takes; the manifest."""
    out, report = request.out, outcomes.report
    report.failed.sort(key=lambda f: f.take_id)
    kept = set(report.skipped)
    report.resumed = [t for t in report.resumed if t in kept]  # the rest were converted again
    ordered = [outcomes.entries[k] for k in sorted(outcomes.entries)]
    # the trusted source stats: this run's where it hashed, the earlier ones for the rest,
    # of the sources the manifest lists
    merged = {**plan.known, **outcomes.hashed}
    source_stats = {s.path: st for e in ordered for s in e.sources if (st := merged.get(s.path)) is not None}
    try:
        manifest, _ = _finalize(
            out, ordered, report.failed, request.source_root, previous=plan.previous,
            cached={**plan.cached, **outcomes.stats}, shard=plan.header.shard,
            options=dataclasses.asdict(request.options), verify=request.verify,
            sources=source_stats, old_sources=plan.old_sources,
        )
    except (OSError, ExportError) as e:  # a full disk, say: the journal keeps what was done for the next run
        raise ExportError(
            f"{out}: the tables and the manifest cannot be written ({_os_reason(e)}); the "
            f"dataset is as the previous run left it, and a re-run keeps the takes converted "
            f"now", path=out,
        ) from None
    return manifest


def _run_jobs(
    jobs: list[tuple[TakeSource, str | None, dict[str, FileStat]]], out: Path,
    options: ConvertOptions, workers: int | None, executor: Executor | None,
    handle: Callable[[str, str, dict[str, FileStat], dict[str, SourceStat], str], None],
) -> None:
    if not jobs:
        return
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    if executor is None and (n_workers <= 1 or len(jobs) <= 1):
        for s, prev, own in jobs:
            handle(*_convert_one(s, out, options, prev, own), s.take_id)
        return
    owned = executor is None
    ex = executor or ProcessPoolExecutor(max_workers=min(n_workers, len(jobs)), initializer=_watch_parent)
    try:
        futures: dict[Future[Outcome], str] = {
            ex.submit(_convert_one, s, out, options, prev, own): s.take_id
            for s, prev, own in jobs
        }
        for fut in as_completed(futures):
            handle(*fut.result(), futures[fut])
    finally:
        if owned:
            ex.shutdown(wait=True, cancel_futures=True)


def _record(
    out: Path, rel: str, previous: dict[str, OutputFile], cached: dict[str, FileStat], verify: bool,
) -> tuple[OutputFile, FileStat | None]:
    """The manifest record of a written file: the earlier one when the stat cache vouches for
    it (and not ``verify``), else hashed now."""
    prev = previous.get(rel)
    st = file_stat(out / rel)
    if prev is not None and not verify and st is not None and cached.get(rel) == st and st[0] == prev.size:
        return prev, st
    p = inside_folder(out, rel)
    return OutputFile(path=rel, sha256=sha256_file(p), size=p.stat().st_size), file_stat(p)


def _finalize(
    out: Path, entries: Sequence[TakeEntry], failed: Sequence[FailedTake], source_root: str,
    *, previous: DatasetManifest | None, cached: dict[str, FileStat], shard: str | None,
    options: OptionValues, verify: bool = False, sources: dict[str, SourceStat] | None = None,
    old_sources: dict[str, SourceStat] | None = None,
) -> tuple[DatasetManifest, bool]:
    """Write the dataset tables, the dataset card and the manifest (last), atomically, and
    remove files under the output folders it does not list. Nothing is written when the
    manifest would be the earlier one and its tables are intact (a no-op re-run). Returns
    ``(manifest, whether anything was written)``."""
    takes = [e.take for e in entries]
    handovers = [h for e in entries for h in e.handovers]
    utterances = [u for e in entries for u in e.utterances]
    skeleton_ids = sorted({a.skeleton_id for t in takes for a in t.actors})
    old = listed_files(previous) if previous is not None else {}
    stats: dict[str, FileStat] = {}
    skeletons = []
    for s in skeleton_ids:
        rec, st = _record(out, skeleton_path(s), old, cached, verify)
        skeletons.append(rec)
        if st is not None:
            stats[rec.path] = st
    outputs = {o.path for e in entries for o in e.outputs}
    listed = outputs | {s.path for s in skeletons}
    removed = _sweep(out, listed, old)
    for e in entries:
        for o in e.outputs:
            st = cached.get(o.path)
            if st is not None:
                stats[o.path] = st
    counts = {
        "takes": len(takes), "failed": len(failed),
        "frames": sum(t.n_frames * len(t.actors) for t in takes),
        "handovers": len(handovers), "utterances": len(utterances), "skeletons": len(skeleton_ids),
    }
    manifest = DatasetManifest(
        tool_version=__version__, conventions=_conventions(), source_root=source_root,
        options=options, counts=counts, takes=list(entries), failed=list(failed),
        skeletons=skeletons, tables=previous.tables if previous is not None else [], shard=shard,
    )
    if previous is not None and not removed and manifest == previous:
        tables_ok = True
        for t in previous.tables:
            what, st = check_file(out, t, None if verify else cached.get(t.path))
            if what is not None or st is None:
                tables_ok = False
                break
            stats[t.path] = st
        if tables_ok:
            if stats != {k: cached.get(k) for k in stats} or (sources or {}) != old_sources:
                write_stat_cache(out, stats, sources)
            return manifest, False
    from hands_data.export.card import dataset_card
    from hands_data.export.parquet import (
        handovers_table,
        takes_table,
        utterances_table,
        write_table,
    )

    write_table(takes_table(takes), str(inside_folder(out, TAKES_TABLE)))
    write_table(handovers_table(handovers, takes), str(inside_folder(out, HANDOVERS_TABLE)))
    write_table(utterances_table(utterances), str(inside_folder(out, UTTERANCES_TABLE)))
    atomic_write_text(inside_folder(out, CARD_NAME), dataset_card(takes, len(handovers), len(utterances)))
    tables = []
    for name in (*TABLES, CARD_NAME):
        rec, st = _record(out, name, {}, {}, True)
        tables.append(rec)
        if st is not None:
            stats[name] = st
    manifest.tables = tables
    text = manifest.model_dump_json(indent=2, exclude={"shard"} if shard is None else None) + "\n"
    atomic_write_text(inside_folder(out, MANIFEST_NAME), text)
    write_stat_cache(out, stats, sources)
    return manifest, True


def merge(
    shards: Iterable[str | Path], out: str | Path, *, force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> DatasetManifest:
    """Assemble datasets converted with ``shard=(i, n)`` into one; checks they fit together.

    The result equals a single unsharded run byte for byte. ``progress(done, total)`` is
    called after each take is copied. ``out`` is locked like ``convert``'s; a merge killed
    before its end is run again into the same folder without ``force``.
    """
    out = Path(out)
    dirs = [Path(s) for s in shards]
    manifests = []
    for d in dirs:
        m = read_manifest(d)
        if m is None:
            raise DatasetError(f"{d}: no {MANIFEST_NAME}; not a converted dataset", path=d)
        manifests.append(m)
    the_root = _check_shards(dirs, manifests)
    root = source_root_record(the_root, out) if isinstance(the_root, Path) else the_root
    header = JournalHeader(operation="merge", source_root=root,
                           shards=sorted(str(d.resolve()) for d in dirs))
    _check_merge_out(out, header, force)
    if out.exists():
        _refuse_links(out)
    with writer_lock(out, "merge"):
        _refuse_links(out)
        remove_temporaries(out, into=WRITER_DIRS)
        _check_merge_out(out, header, force)
        previous = read_manifest(out)
        journal = Journal(out, header)
        journal.start()  # marks the folder as this merge's until its end
        journal.close()
        entries, failed, copied = _copy_shards(dirs, manifests, out, progress)
        known: dict[str, SourceStat] = {}  # the shards' trusted source stats (none without a cache)
        for d in dirs:
            known.update(read_stat_cache(d).sources)
        listed = {s.path for e in entries for s in e.sources}
        known = {k: v for k, v in known.items() if k in listed}
        try:
            manifest, _ = _finalize(out, entries, failed, root, previous=previous,
                                    cached={k: v for k, v in copied.items() if v is not None},
                                    shard=None, options=manifests[0].options, verify=True, sources=known)
        except (OSError, ExportError) as e:
            raise ExportError(f"{out}: the merged dataset cannot be written ({_os_reason(e)})",
                              path=out) from None
        remove_journal(out)
        return manifest


def _check_shards(dirs: Sequence[Path], manifests: Sequence[DatasetManifest]) -> Path | str:
    """Raise ``DatasetError`` unless the shards' manifests fit together (one source, the same
    options and version, each take once, shards ``0..n-1`` of one split once each); the
    source they share (a folder, or a name only)."""
    # each shard records its source relative to itself (or by name only)
    roots = {resolve_source_root(d, m.source_root) or m.source_root
             for d, m in zip(dirs, manifests, strict=True)}
    if len(roots) != 1:
        raise DatasetError(f"shards come from different sources: {sorted(map(str, roots))}")
    if len({json.dumps(m.options, sort_keys=True) for m in manifests}) != 1:
        raise DatasetError("shards were converted with different options: " + "; ".join(
            f"{d}: {m.options}" for d, m in zip(dirs, manifests, strict=True)))
    versions = {m.tool_version for m in manifests}
    if len(versions) != 1:
        raise DatasetError(f"shards were written by different hands-data versions: {sorted(versions)}")
    seen: dict[str, Path] = {}
    shard_ids = []
    for d, m in zip(dirs, manifests, strict=True):
        if m.shard is None:
            raise DatasetError(f"{d}: not a shard (converted without a shard=(i, n))", path=d)
        shard_ids.append(m.shard)
        for e in m.takes:
            if e.take.take_id in seen:
                raise DatasetError(f"take {e.take.take_id} is in both {seen[e.take.take_id]} and {d}")
            seen[e.take.take_id] = d
    ns = {s.split("/")[1] for s in shard_ids}
    if len(ns) != 1:
        raise DatasetError(f"shards of different splits: {sorted(shard_ids)}")
    n = int(ns.pop())
    have = sorted(int(s.split("/")[0]) for s in shard_ids)
    if have != list(range(n)):
        missing = sorted(set(range(n)) - set(have))
        dup = sorted({x for x in have if have.count(x) > 1})
        raise DatasetError(f"shards do not cover 0..{n - 1} once: missing {missing}, repeated {dup}")
    return roots.pop()


def _copy_shards(
    dirs: Sequence[Path], manifests: Sequence[DatasetManifest], out: Path,
    progress: Callable[[int, int], None] | None,
) -> tuple[list[TakeEntry], list[FailedTake], dict[str, FileStat | None]]:
    """Copy the shards' outputs and skeletons into ``out`` (each checked against its record);
    the entries and failed takes, sorted by take, and the copied outputs' stats (the next
    convert need not hash them)."""
    entries: list[TakeEntry] = []
    failed: list[FailedTake] = []
    copied: dict[str, FileStat | None] = {}
    total = sum(len(m.takes) for m in manifests)
    for d, m in zip(dirs, manifests, strict=True):
        for e in m.takes:
            for o in e.outputs:
                _copy_checked(d / o.path, out, o)
                copied[o.path] = file_stat(out / o.path)
            entries.append(e)
            if progress:
                progress(len(entries), total)
        for s in m.skeletons:
            _copy_checked(d / s.path, out, s)
        failed += m.failed
    entries.sort(key=lambda e: e.take.take_id)
    failed.sort(key=lambda f: f.take_id)
    return entries, failed, copied


def _os_reason(e: BaseException) -> str:
    """The operating system's reason for a failed write (an ``ExportError`` of
    :func:`~hands_data.atomic.atomic_path` carries the ``OSError`` as its cause)."""
    cause = e if isinstance(e, OSError) else e.__cause__
    return str(cause.strerror or cause) if isinstance(cause, OSError) else str(e)


def _check_merge_out(out: Path, header: JournalHeader, force: bool) -> None:
    _check_out_path(out)
    if out.exists() and _has_content(out) and not force:
        h = _journal_header(out)
        if h is None or not _same_run(h, header):
            raise OutputExistsError(f"{out}: not empty; merging into it was not asked for", path=out,
                                    remedy="force")


def _copy_checked(src: Path, out: Path, record: OutputFile) -> None:
    if not src.is_file():
        raise DatasetError(f"{src}: listed in the shard's manifest but missing", path=src)
    if sha256_file(src) != record.sha256:
        raise DatasetError(f"{src}: sha256 differs from the shard's manifest", path=src)
    try:
        atomic_copy(src, inside_folder(out, record.path))
    except OSError as e:
        raise ExportError(f"{out / record.path}: cannot be written ({e.strerror or e})",
                          path=out / record.path) from None
