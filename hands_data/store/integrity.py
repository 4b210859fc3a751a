"""Is a converted dataset what its manifest says? The manifest reader, file checks, verify.

Every output a manifest lists has a sha256 and a size. :func:`check_file` compares one file
with its record: a missing file, a link, another size or another sha256 is named. Hashing is
skipped only where the caller passes a ``cached`` stat equal to the file's (size,
``mtime_ns``, ``ctime_ns``, inode, from the writer's stat cache): a file changed in any way
after it was written has a new ``ctime`` (which no tool can set back), so the cache never
hides a change. :func:`verify_dataset` hashes everything (``hands-data verify``,
``open_dataset(..., verify=True)``).

Light on purpose (no pandas, no pyarrow): a no-op re-run of ``convert`` goes through here.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from hands_data.atomic import atomic_write_text, inside_folder, is_temporary, sha256_file
from hands_data.domain.conventions import SCHEMA_VERSION
from hands_data.domain.records import DatasetManifest, OutputFile, StatCache, validate_versioned
from hands_data.errors import DatasetError, OutputLinkError, printable
from hands_data.io.jsonfile import read_json_object, read_state_file
from hands_data.store.layout import (
    CARD_NAME,
    FRAMES_DIR,
    MANIFEST_NAME,
    MCAP_DIR,
    SKELETONS_DIR,
    STAT_CACHE_PATH,
    STATE_DIR,
    TABLES,
)

__all__ = [
    "FileStat", "SourceStat", "file_stat", "read_manifest", "manifest_problems", "listed_files", "check_file",
    "unlisted_files", "read_stat_cache", "write_stat_cache", "is_exported_mcap", "WRITER_DIRS", "StatCacheView",
    "verify_dataset", "OUTPUT_DIRS",
]

#: (size, mtime_ns, ctime_ns, inode) of a regular file.
FileStat = tuple[int, int, int, int]
#: (size, mtime_ns) of a source when it was hashed.
SourceStat = tuple[int, int]

#: The folders whose files a manifest lists one by one (anything else there is unlisted).
OUTPUT_DIRS = (FRAMES_DIR, SKELETONS_DIR, MCAP_DIR)
#: Where a writer writes: the output folders and its state folder (and the dataset folder's top).
WRITER_DIRS = (*OUTPUT_DIRS, STATE_DIR)

# A manifest is about 10 kB per take; this is far above any dataset and below any harm.
_MAX_MANIFEST_BYTES = 512 << 20
_MAX_CACHE_BYTES = 256 << 20


def file_stat(path: str | Path) -> FileStat | None:
    """The stat of a regular file (a link is not followed); ``None`` when missing or not one."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode):
        return None
    return (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)


def read_manifest(root: Path) -> DatasetManifest | None:
    """The manifest of a dataset folder, or ``None`` when it has none.

    Unknown keys are ignored with a warning; a different major schema version raises
    ``SchemaVersionError``; an unreadable or invalid manifest raises ``DatasetError``.
    """
    mpath = root / MANIFEST_NAME
    if not mpath.is_file():
        return None
    raw = read_json_object(mpath, DatasetError, max_bytes=_MAX_MANIFEST_BYTES)
    manifest = validate_versioned(raw, DatasetManifest, mpath, reads=SCHEMA_VERSION,
                                  what="manifest", error=DatasetError)
    _check_listed_places(mpath, manifest)
    return manifest


def _check_listed_places(mpath: Path, manifest: DatasetManifest) -> None:
    """Every file a manifest lists lies where a writer of hands-data puts it (a take's outputs
    under frames/ or mcap/, skeletons in skeletons/, the tables and card at the top): a writer
    replaces and removes listed files, so a manifest naming any other file is refused."""
    def bad(rel: str, where: str) -> DatasetError:
        return DatasetError(f"{mpath}: lists {rel!r} as {where}; a dataset's files are only there",
                            path=mpath)

    for e in manifest.takes:
        for o in e.outputs:
            head, _, rest = o.path.partition("/")
            if not ((head == FRAMES_DIR and rest.endswith(".parquet")) or is_exported_mcap(o.path)):
                raise bad(o.path, f"an output of take {e.take.take_id} (frames/*.parquet or mcap/<take>.mcap)")
    for o in manifest.skeletons:
        head, _, name = o.path.partition("/")
        if head != SKELETONS_DIR or "/" in name or not name.endswith(".json"):
            raise bad(o.path, "a skeleton (skeletons/<id>.json)")
    for o in manifest.tables:
        if o.path not in (*TABLES, CARD_NAME):
            raise bad(o.path, f"a table (one of {', '.join((*TABLES, CARD_NAME))})")


def manifest_problems(manifest: DatasetManifest) -> list[tuple[str, str]]:
    """What a manifest says twice: a take listed in more than one entry, a file listed more
    than once (by two takes, or as a take's output and a table). ``(dataset.json, what)``
    pairs in manifest order (empty: each take and file once). Readers would keep one of the
    entries without a word (a take exported twice, a file's first record never checked)."""
    problems: list[tuple[str, str]] = []
    seen: dict[str, int] = {}
    for e in manifest.takes:
        seen[e.take.take_id] = seen.get(e.take.take_id, 0) + 1
    for take_id, n in seen.items():
        if n > 1:
            problems.append((MANIFEST_NAME, f"take {printable(take_id, 120)} is listed {n} times in takes; "
                                            "a take has one entry"))
    owners: dict[str, list[str]] = {}
    for e in manifest.takes:
        for o in e.outputs:
            owners.setdefault(o.path, []).append(f"take {e.take.take_id}")
    for what, records in (("skeletons", manifest.skeletons), ("tables", manifest.tables)):
        for o in records:
            owners.setdefault(o.path, []).append(what)
    twice = {f"take {t}" for t, n in seen.items() if n > 1}
    for rel, by in owners.items():
        if len(by) > 1 and not (len(set(by)) == 1 and by[0] in twice):  # not only a take said twice
            shown = ", ".join(printable(b, 120) for b in dict.fromkeys(by))
            problems.append((MANIFEST_NAME, f"lists {printable(rel, 200)} {len(by)} times ({shown}); "
                                            "a file is listed once"))
    return problems


def listed_files(manifest: DatasetManifest) -> dict[str, OutputFile]:
    """Every file the manifest lists (outputs of each take, skeletons, tables, the card)."""
    out: dict[str, OutputFile] = {}
    for e in manifest.takes:
        for o in e.outputs:
            out[o.path] = o
    for o in (*manifest.skeletons, *manifest.tables):
        out[o.path] = o
    return out


def check_file(
    root: Path, record: OutputFile, cached: FileStat | None = None,
) -> tuple[str | None, FileStat | None]:
    """``(None, stat)`` when ``root / record.path`` is the file recorded, else ``(what differs,
    stat or None)``. Hashes the file unless ``cached`` equals its stat."""
    try:
        p = inside_folder(root, record.path)
    except OutputLinkError as e:
        return f"inside a linked folder ({e.path} -> {e.target})", None
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return "missing", None
    except OSError as e:
        return f"cannot be read ({e.strerror or e})", None
    if stat.S_ISLNK(st.st_mode):
        return f"is a symbolic link (to {os.readlink(p)})", None
    if not stat.S_ISREG(st.st_mode):
        return "is not a file", None
    now: FileStat = (st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
    if st.st_size != record.size:
        return f"{st.st_size} bytes, the manifest says {record.size}", now
    if cached is not None and tuple(cached) == now:
        return None, now
    try:
        digest = sha256_file(p)
    except OSError as e:
        return f"cannot be read ({e.strerror or e})", now
    if digest != record.sha256:
        return f"sha256 {digest[:12]}..., the manifest says {record.sha256[:12]}... (same size)", now
    return None, now


def unlisted_files(root: Path, listed: Iterable[str]) -> list[str]:
    """Files under the output folders (frames/, skeletons/, mcap/) that ``listed`` does not
    name, '/'-separated and sorted; links to folders are named, not entered; temporaries of
    :mod:`hands_data.atomic` are left out (see ``is_temporary``)."""
    keep = set(listed)
    found: list[str] = []
    for d in OUTPUT_DIRS:
        top = root / d
        if os.path.islink(top):
            found.append(d)
            continue
        for cur, dirs, files in os.walk(top, followlinks=False):
            rel_dir = Path(cur).relative_to(root).as_posix()
            for name in files:
                rel = f"{rel_dir}/{name}"
                if rel not in keep and not is_temporary(name):
                    found.append(rel)
            links = [x for x in dirs if os.path.islink(os.path.join(cur, x))]
            found += [f"{rel_dir}/{x}" for x in links]
            dirs[:] = sorted(x for x in dirs if x not in links)
    return sorted(found)


@dataclass(frozen=True)
class StatCacheView:
    """What a stat cache holds: ``files`` (output path -> stat), ``sources`` (source path ->
    ``(size, mtime_ns)`` when hashed, for the sources whose stat may be trusted), ``found``
    (False: no readable cache, so no stat may be trusted)."""

    files: dict[str, FileStat]
    sources: dict[str, SourceStat]
    found: bool


def read_stat_cache(root: Path) -> StatCacheView:
    """The writer's stat cache of ``root``; an empty one (``found=False``) when absent or
    unreadable (everything is then hashed)."""
    cache = read_state_file(root / STAT_CACHE_PATH, StatCache.model_validate_json, max_bytes=_MAX_CACHE_BYTES)
    if cache is None:
        return StatCacheView({}, {}, False)
    return StatCacheView(dict(cache.files), dict(cache.sources), True)


def write_stat_cache(root: Path, stats: Mapping[str, FileStat],
                     sources: Mapping[str, SourceStat] | None = None) -> None:
    """Write the stat cache (atomically; it lives in the state folder, outside the dataset)."""
    cache = StatCache(files=dict(sorted(stats.items())), sources=dict(sorted((sources or {}).items())))
    atomic_write_text(inside_folder(root, STAT_CACHE_PATH), cache.model_dump_json())


def is_exported_mcap(rel: str) -> bool:
    """Whether ``rel`` (relative to the dataset folder) is where ``export-mcap`` writes a
    take's log (``mcap/<take>.mcap``). Such a file the manifest does not list was written on
    request after the conversion: it is the user's, neither removed by ``convert`` nor a
    problem for ``verify`` (``convert --mcap`` lists the logs it writes)."""
    head, _, name = rel.partition("/")
    return head == MCAP_DIR and name.endswith(".mcap") and "/" not in name


def verify_dataset(
    root: str | Path, manifest: DatasetManifest | None = None, *, threads: int = 2,
    on_file: Callable[[str, int], None] | None = None,
) -> list[tuple[str, str]]:
    """Hash every file the manifest lists and look for files it does not list.

    Returns ``(relative path, what differs)`` pairs, sorted (empty: the dataset is what its
    manifest says): a listed file missing, a link, of another size or sha256; an unlisted
    file under frames/, skeletons/ or mcap/ (but an MCAP log of ``export-mcap``, see
    :func:`is_exported_mcap`); a temporary of an unfinished write anywhere; a take or file the
    manifest lists twice (:func:`manifest_problems`, as ``dataset.json``).
    ``on_file(path, size)`` is called after each listed file (progress). Raises
    ``DatasetError`` when ``root`` holds no readable manifest.
    """
    root = Path(root)
    if manifest is None:
        manifest = read_manifest(root)
        if manifest is None:
            raise DatasetError(f"{root}: no {MANIFEST_NAME}; not a converted dataset", path=root)
    listed = listed_files(manifest)

    def one(rec: OutputFile) -> tuple[str, str | None]:
        what, _ = check_file(root, rec)
        if on_file is not None:
            on_file(rec.path, rec.size)
        return rec.path, what

    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:  # hashlib frees the GIL
        results = list(pool.map(one, listed.values()))
    problems = [(p, what) for p, what in results if what is not None]
    problems += manifest_problems(manifest)
    problems += [(p, "not listed in the manifest") for p in unlisted_files(root, listed)
                 if not is_exported_mcap(p)]
    for cur, dirs, files in os.walk(root, followlinks=False):
        rel_dir = Path(cur).relative_to(root).as_posix()
        if rel_dir == ".":  # the writer's places only: a temporary of the user's elsewhere is theirs
            dirs[:] = [d for d in dirs if d in OUTPUT_DIRS]
        for name in files:
            if is_temporary(name):
                rel = name if rel_dir == "." else f"{rel_dir}/{name}"
                problems.append((rel, "temporary file of an unfinished write"))
        dirs[:] = [d for d in dirs if not os.path.islink(os.path.join(cur, d))]
    return sorted(set(problems))
