"""`convert`: an export folder to a converted dataset; `merge`: shards into one dataset.

Takes are mapped over any ``concurrent.futures.Executor`` (a process pool by default). Each
take is written under temporary names and renamed, so a failing take never corrupts others;
a re-run converts only takes whose sources changed (sha256 in ``dataset.json``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import (
    Executor,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    as_completed,
)
from dataclasses import dataclass, field
from pathlib import Path

from hands_data._version import __version__
from hands_data.assembly import assemble_take
from hands_data.atomic import atomic_copy, atomic_write_text, sha256_file
from hands_data.conventions import (
    DEFAULT_ROOT_CONVENTION,
    HANDEDNESS,
    OUTPUT_UNIT,
    QUATERNION_LAYOUT,
    ROT6D_LAYOUT,
    SCHEMA_VERSION,
    UP_AXIS,
    SourceUnit,
)
from hands_data.dataset import read_manifest, read_take_data
from hands_data.discovery import TakeSource, discover
from hands_data.errors import DatasetError, HandsDataError, OutputExistsError
from hands_data.export.card import dataset_card
from hands_data.export.parquet import (
    handovers_table,
    takes_table,
    utterances_table,
    write_frames,
    write_table,
)
from hands_data.layout import (
    CARD_NAME,
    HANDOVERS_TABLE,
    MANIFEST_NAME,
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
from hands_data.records import DatasetManifest, FailedTake, OutputFile, SourceFile, TakeEntry
from hands_data.sync import DEFAULT_CLAP_WINDOW_S

__all__ = ["ConvertOptions", "ConvertReport", "convert", "merge", "shard_of"]

log = logging.getLogger(__name__)

Progress = Callable[[str, str], None]  # (status: "ok"|"skipped"|"mcap"|"failed", take_id)


@dataclass(frozen=True)
class ConvertOptions:
    """Per-take conversion settings (picklable: sent to worker processes)."""

    unit: SourceUnit = "auto"
    lenient: bool = False
    mcap: bool = False
    clap_window_s: float | None = DEFAULT_CLAP_WINDOW_S


@dataclass
class ConvertReport:
    """What a run did. ``ok`` is False when any take failed."""

    out: Path
    converted: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    #: takes in ``skipped`` (unchanged) whose MCAP log this run added (``mcap=True``)
    mcap_added: list[str] = field(default_factory=list)
    failed: list[FailedTake] = field(default_factory=list)
    manifest: DatasetManifest | None = None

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


def _hash_sources(source: TakeSource) -> list[SourceFile]:
    return [
        SourceFile(path=source.rel(p) or p.name, sha256=sha256_file(p), size=p.stat().st_size)
        for p in source.source_paths()
    ]


def _outputs_intact(out: Path, entry: TakeEntry) -> bool:
    """Whether a take's outputs, and the skeletons its actors name, are still there."""
    for o in entry.outputs:
        p = out / o.path
        if not p.is_file() or p.stat().st_size != o.size:
            return False
    return all((out / skeleton_path(a.skeleton_id)).is_file() for a in entry.take.actors)


def _convert_one(
    source: TakeSource, out: Path, options: ConvertOptions, previous: str | None
) -> tuple[str, str]:
    """Worker: convert one take. Returns ``(status, json)`` with status ok|skipped|failed."""
    try:
        if source.problem is not None:
            raise source.problem
        # hashing (hashlib releases the GIL) overlaps with reading when nothing can be skipped
        with ThreadPoolExecutor(max_workers=1) as hasher:
            hashing = hasher.submit(_hash_sources, source)
            if previous is not None:
                prev = TakeEntry.model_validate_json(previous)
                if prev.sources == hashing.result() and _outputs_intact(out, prev):
                    has_mcap = any(o.path == mcap_path(source.take_id) for o in prev.outputs)
                    if not options.mcap or has_mcap:
                        return "skipped", previous
                    return "mcap", _add_mcap(source, out, prev).model_dump_json()
            data = assemble_take(
                source, unit=options.unit, lenient=options.lenient, keep_audio=options.mcap,
                clap_window_s=options.clap_window_s,
            )
            sources = hashing.result()
        outputs: list[OutputFile] = []
        rels = [frames_path(data.take.pair, data.take.take_id, a.actor) for a in data.actors]
        with ThreadPoolExecutor(max_workers=max(1, len(rels))) as writers:  # pyarrow frees the GIL
            list(writers.map(lambda a, rel: write_frames(data, a, str(out / rel)), data.actors, rels))
        for actor, rel in zip(data.actors, rels, strict=True):
            outputs.append(_output(out, rel))
            skel_rel = skeleton_path(actor.skeleton.skeleton_id)
            if not (out / skel_rel).is_file():
                atomic_write_text(out / skel_rel, actor.skeleton.model_dump_json(indent=2) + "\n")
        if options.mcap:
            from hands_data.export.mcap import write_take_mcap

            rel = mcap_path(data.take.take_id)
            write_take_mcap(data, out / rel, overwrite=True, attachments=_attachments(source))
            outputs.append(_output(out, rel))
        entry = TakeEntry(
            take=data.take, sources=sources, outputs=outputs,
            handovers=data.handovers, utterances=data.utterances,
        )
        return "ok", entry.model_dump_json()
    except HandsDataError as e:
        return "failed", _failed(source, str(e), type(e).__name__, e.remedy)
    except (MemoryError, OSError) as e:
        return "failed", _failed(source, f"{type(e).__name__}: {e}", type(e).__name__)
    except Exception as e:  # a bug must not take the other takes down; the trace goes to the log
        log.exception("take %s: internal error", source.take_id)
        return "failed", _failed(
            source, f"internal error ({type(e).__name__}: {e}); please report it", "InternalError"
        )


def _failed(source: TakeSource, error: str, error_type: str, remedy: str | None = None) -> str:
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


def _add_mcap(source: TakeSource, out: Path, entry: TakeEntry) -> TakeEntry:
    """Write the MCAP log of a take that is already converted (from its frames files, its
    manifest entry and the source audio), as a conversion with ``mcap=True`` writes it."""
    from hands_data.export.mcap import write_take_mcap
    from hands_data.io.audio import read_audio

    data = read_take_data(out, entry)
    if entry.take.sync is not None and source.audio is not None:
        data.audio = read_audio(source.audio)
    rel = mcap_path(source.take_id)
    write_take_mcap(data, out / rel, overwrite=True, attachments=_attachments(source))
    return entry.model_copy(update={"outputs": [*entry.outputs, _output(out, rel)]})


def _remove_empty_folders(removed: Path, out: Path) -> None:
    """Remove the folders above a removed output that it left empty (a 1.0 dataset's
    ``frames/pair=<pair>/``), up to ``out``'s own folders (``frames/``, ``mcap/``)."""
    folder = removed.parent
    while folder.parent != out and folder != out and folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()
        folder = folder.parent


def _output(out: Path, rel: str) -> OutputFile:
    p = out / rel
    return OutputFile(path=rel, sha256=sha256_file(p), size=p.stat().st_size)


def _prepare_out(out: Path, src: Path, force: bool) -> DatasetManifest | None:
    """Check that ``out`` may be written; return its previous manifest (for incremental runs
    when it was converted from ``src``; with ``force`` over another dataset, so that its
    outputs are removed)."""
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a folder", path=out)
    if not out.exists():
        return None
    previous = read_manifest(out)
    if previous is None:
        if any(out.iterdir()) and not force:
            raise OutputExistsError(
                f"{out}: folder is not empty and holds no {MANIFEST_NAME}; choose an empty "
                f"folder, or ask to write into it anyway", path=out, remedy="force",
            )
        return None
    if not same_source(out, previous.source_root, src) and not force:
        where = resolve_source_root(out, previous.source_root) or previous.source_root
        raise OutputExistsError(
            f"{out}: holds a dataset converted from {where}, not {src}; replacing it was not "
            f"asked for", path=out, remedy="force",
        )
    return previous


def convert(
    src: str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    unit: SourceUnit = "auto",
    lenient: bool = False,
    mcap: bool = False,
    clap_window_s: float | None = DEFAULT_CLAP_WINDOW_S,
    shard: tuple[int, int] | None = None,
    force: bool = False,
    progress: Progress | None = None,
    on_discovered: Callable[[int], None] | None = None,
) -> ConvertReport:
    """Convert the takes in ``src`` into the dataset folder ``out``.

    ``workers``: worker processes (default: all cores; 1 converts in this process).
    ``executor``: any ``concurrent.futures.Executor`` to use instead (e.g. a Dask client's).
    ``shard=(i, n)``: convert only the takes with ``shard_of(take_id, n) == i``.
    ``clap_window_s``: seconds at each end of the audio searched for claps (``None``: all).
    Raises ``HandsDataError`` for problems with ``src`` or ``out`` as a whole; a failing take
    is reported in ``ConvertReport.failed`` and the others are still written.
    """
    src, out = Path(src), Path(out)
    sources = discover(src)
    source_root = source_root_record(src, out)
    if shard is not None:
        i, n = shard
        if not (n >= 1 and 0 <= i < n):
            raise HandsDataError(f"shard {i}/{n}: expected 0 <= i < n")
        sources = [s for s in sources if shard_of(s.take_id, n) == i]
    previous = _prepare_out(out, src, force)
    out.mkdir(parents=True, exist_ok=True)
    options = ConvertOptions(unit=unit, lenient=lenient, mcap=mcap, clap_window_s=clap_window_s)
    # A dataset written by another hands-data version or layout, or with other options, is
    # converted anew: its records may differ. ``mcap`` changes no record: a run that asks for
    # it adds the MCAP logs of unchanged takes without converting them again.
    def records_options(o: dict[str, object]) -> dict[str, object]:
        return {k: v for k, v in o.items() if k != "mcap"}

    reusable = (
        previous is not None and previous.schema_version == SCHEMA_VERSION
        and same_source(out, previous.source_root, src)
        and previous.tool_version == __version__
        and records_options(previous.options) == records_options(dataclasses.asdict(options))
    )
    prev_entries = {e.take.take_id: e for e in previous.takes} if previous else {}
    reuse = prev_entries if reusable else {}
    if on_discovered:
        on_discovered(len(sources))
    report = ConvertReport(out=out)
    entries: dict[str, TakeEntry] = {}

    def handle(status: str, payload: str, take_id: str) -> None:
        if status == "failed":
            f = FailedTake.model_validate_json(payload)
            report.failed.append(f)
            log.info("take %s failed: %s", take_id, f.error)  # the report carries it; the CLI prints it
        else:
            entries[take_id] = TakeEntry.model_validate_json(payload)
            (report.skipped if status in ("skipped", "mcap") else report.converted).append(take_id)
            if status == "mcap":
                report.mcap_added.append(take_id)
        if progress:
            progress(status, take_id)

    jobs = [(s, reuse[s.take_id].model_dump_json() if s.take_id in reuse else None) for s in sources]
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    if executor is None and (n_workers <= 1 or len(jobs) <= 1):
        for s, prev in jobs:
            status, payload = _convert_one(s, out, options, prev)
            handle(status, payload, s.take_id)
    else:
        own = executor is None
        ex = executor or ProcessPoolExecutor(max_workers=min(n_workers, len(jobs)))
        try:
            futures: dict[Future[tuple[str, str]], str] = {
                ex.submit(_convert_one, s, out, options, prev): s.take_id for s, prev in jobs
            }
            for fut in as_completed(futures):
                status, payload = fut.result()
                handle(status, payload, futures[fut])
        finally:
            if own:
                ex.shutdown(wait=True, cancel_futures=True)

    failed_ids = {f.take_id for f in report.failed}
    keep_paths = {o.path for e in entries.values() for o in e.outputs}
    # outputs of takes removed from the source, failing now, of the dataset --force replaced, or
    # of an older layout (1.0's frames/pair=<pair>/)
    for e in prev_entries.values():
        for o in e.outputs:
            if o.path not in keep_paths:
                (out / o.path).unlink(missing_ok=True)
                _remove_empty_folders(out / o.path, out)
    used = {skeleton_path(a.skeleton_id) for e in entries.values() for a in e.take.actors}
    for sk in previous.skeletons if previous else ():
        if sk.path not in used:
            (out / sk.path).unlink(missing_ok=True)
    report.failed.sort(key=lambda f: f.take_id)
    report.manifest = _finalize(
        out, [entries[k] for k in sorted(entries)], report.failed, source_root,
        shard=f"{shard[0]}/{shard[1]}" if shard else None, options=dataclasses.asdict(options),
    )
    assert not (failed_ids & set(entries))
    return report


def _finalize(
    out: Path, entries: Sequence[TakeEntry], failed: Sequence[FailedTake], source_root: str,
    *, shard: str | None, options: dict[str, object],
) -> DatasetManifest:
    """Write the dataset tables, the dataset card and the manifest (last), atomically."""
    takes = [e.take for e in entries]
    handovers = [h for e in entries for h in e.handovers]
    utterances = [u for e in entries for u in e.utterances]
    write_table(takes_table(takes), str(out / TAKES_TABLE))
    write_table(handovers_table(handovers, takes), str(out / HANDOVERS_TABLE))
    write_table(utterances_table(utterances), str(out / UTTERANCES_TABLE))
    skeleton_ids = sorted({a.skeleton_id for t in takes for a in t.actors})
    atomic_write_text(out / CARD_NAME, dataset_card(takes, len(handovers), len(utterances)))
    manifest = DatasetManifest(
        tool_version=__version__, conventions=_conventions(), source_root=source_root,
        options=options,
        counts={
            "takes": len(takes), "failed": len(failed),
            "frames": sum(t.n_frames * len(t.actors) for t in takes),
            "handovers": len(handovers), "utterances": len(utterances),
            "skeletons": len(skeleton_ids),
        },
        takes=list(entries), failed=list(failed),
        skeletons=[_output(out, skeleton_path(s)) for s in skeleton_ids],
        tables=[_output(out, t) for t in (*TABLES, CARD_NAME)],
        shard=shard,
    )
    atomic_write_text(out / MANIFEST_NAME, manifest.model_dump_json(indent=2, exclude={"shard"} if shard is None else None) + "\n")
    return manifest


def merge(
    shards: Iterable[str | Path], out: str | Path, *, force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> DatasetManifest:
    """Assemble datasets converted with ``shard=(i, n)`` into one; checks they fit together.

    The result equals a single unsharded run byte for byte. ``progress(done, total)`` is
    called after each take is copied.
    """
    out = Path(out)
    dirs = [Path(s) for s in shards]
    manifests = []
    for d in dirs:
        m = read_manifest(d)
        if m is None:
            raise DatasetError(f"{d}: no {MANIFEST_NAME}; not a converted dataset", path=d)
        manifests.append(m)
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
    the_root = roots.pop()
    root = source_root_record(the_root, out) if isinstance(the_root, Path) else the_root
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a folder", path=out)
    if out.exists() and any(out.iterdir()):
        if not force:
            raise OutputExistsError(f"{out}: not empty; merging into it was not asked for", path=out,
                                   remedy="force")
    out.mkdir(parents=True, exist_ok=True)
    entries: list[TakeEntry] = []
    failed: list[FailedTake] = []
    total = sum(len(m.takes) for m in manifests)
    for d, m in zip(dirs, manifests, strict=True):
        for e in m.takes:
            for o in e.outputs:
                _copy_checked(d / o.path, out / o.path, o)
            entries.append(e)
            if progress:
                progress(len(entries), total)
        for s in m.skeletons:
            _copy_checked(d / s.path, out / s.path, s)
        failed += m.failed
    entries.sort(key=lambda e: e.take.take_id)
    failed.sort(key=lambda f: f.take_id)
    return _finalize(out, entries, failed, root, shard=None, options=manifests[0].options)


def _copy_checked(src: Path, dst: Path, record: OutputFile) -> None:
    if not src.is_file():
        raise DatasetError(f"{src}: listed in the shard's manifest but missing", path=src)
    if sha256_file(src) != record.sha256:
        raise DatasetError(f"{src}: sha256 differs from the shard's manifest", path=src)
    atomic_copy(src, dst)
