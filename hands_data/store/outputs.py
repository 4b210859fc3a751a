"""The folders hands-data writes beside a dataset (a stats report, a LeRobot export, a run):
where they may go, the marker that says hands-data made them, and whether they are stale.

Every such folder holds ``.hands-data-output.json`` (:data:`MARKER_NAME`), written with the
output: its kind, the tool's version and the sha256 of the ``dataset.json`` it was made from
(with the dataset's path relative to the output). ``--force`` replaces a folder only when it
carries a marker of the same kind (:func:`check_output_folder`); anything else is refused,
naming what would be lost. An output is never placed inside a dataset, a split or another
output, and a symbolic link as the output is refused rather than replaced.
:func:`output_status` compares the recorded sha256 with the dataset's today (stale or not).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text
from hands_data.bounded import read_bounded
from hands_data.errors import DatasetError, OutputExistsError, OutputPlaceError, printable
from hands_data.store.layout import MANIFEST_NAME, NORM_JSON, SPLIT_JSON, STATE_DIR, TAKES_TABLE

__all__ = [
    "MARKER_NAME", "OutputKind", "OutputMarker", "OUTPUT_KINDS", "check_output_folder", "container_of",
    "marker_json", "write_marker", "read_marker", "output_status", "OutputStatus", "manifest_sha256",
    "place_stat",
]

#: The marker file of every folder hands-data writes outside a dataset.
MARKER_NAME = ".hands-data-output.json"
_MARKER_FORMAT = "hands-data-output"
_MAX_MARKER_BYTES = 64 << 10

OutputKind = Literal["stats-report", "lerobot", "run"]
#: What each kind is, in the words of the messages.
OUTPUT_KINDS: dict[str, str] = {"stats-report": "a stats report", "lerobot": "a LeRobot export",
                                "run": "a reference-model run"}

#: Files that make a folder a split (``split.json`` beside the windows) or a run.
_SPLIT_FILES = (SPLIT_JSON, NORM_JSON)


@dataclass(frozen=True)
class OutputMarker:
    """What a marker says: the kind of output, the version that wrote it, the dataset it was
    made from (a path relative to the output folder) and that dataset's manifest sha256."""

    kind: str
    version: str
    dataset: str | None
    manifest_sha256: str | None


def manifest_sha256(dataset: str | Path) -> str:
    """The sha256 of a dataset's ``dataset.json`` as it is now (``DatasetError`` when it
    cannot be read)."""
    p = Path(dataset) / MANIFEST_NAME
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as e:
        raise DatasetError(f"{p}: cannot be read ({e.strerror or e})", path=p) from None


def _relative(target: Path, start: Path) -> str:
    try:
        return Path(os.path.relpath(target.resolve(), start.resolve())).as_posix()
    except ValueError:  # another drive (Windows): only the name
        return target.name


def marker_json(kind: OutputKind, out: str | Path, *, dataset: str | Path | None = None,
                manifest: str | None = None) -> str:
    """The marker's text for an output of ``kind`` at ``out``, made from ``dataset`` whose
    manifest had the sha256 ``manifest``. Deterministic: the same inputs give the same bytes."""
    record = {
        "format": _MARKER_FORMAT, "kind": kind, "hands_data_version": __version__,
        "dataset": _relative(Path(dataset), Path(out)) if dataset is not None else None,
        "manifest_sha256": manifest,
    }
    return json.dumps(record, indent=2) + "\n"


def write_marker(folder: str | Path, kind: OutputKind, *, dataset: str | Path | None = None,
                 manifest: str | None = None, at: str | Path | None = None) -> Path:
    """Write the marker into ``folder`` (atomically). ``at``: the output's final place, when
    ``folder`` is a temporary that will be renamed there (the dataset path is relative to it)."""
    path = Path(folder) / MARKER_NAME
    atomic_write_text(path, marker_json(kind, at if at is not None else folder, dataset=dataset,
                                        manifest=manifest))
    return path


def read_marker(folder: str | Path) -> OutputMarker | None:
    """The marker of ``folder``, or ``None`` when it has none that hands-data wrote (missing,
    not a regular file, too large, not the marker's JSON)."""
    p = Path(folder) / MARKER_NAME
    try:
        if not stat.S_ISREG(os.lstat(p).st_mode):
            return None
        raw = json.loads(read_bounded(p, max_bytes=_MAX_MARKER_BYTES, fail=ValueError))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(raw, dict) or raw.get("format") != _MARKER_FORMAT or raw.get("kind") not in OUTPUT_KINDS:
        return None
    def text(key: str) -> str | None:
        v = raw.get(key)
        return v if isinstance(v, str) else None
    return OutputMarker(kind=str(raw["kind"]), version=text("hands_data_version") or "?",
                        dataset=text("dataset"), manifest_sha256=text("manifest_sha256"))


def _is_dataset(folder: Path) -> bool:
    return (folder / MANIFEST_NAME).is_file() and ((folder / TAKES_TABLE).is_file() or (folder / STATE_DIR).is_dir())


def _is_split(folder: Path) -> bool:
    return all((folder / n).is_file() for n in _SPLIT_FILES)


def container_of(path: str | Path) -> tuple[Path, str] | None:
    """The dataset, split or hands-data output that ``path`` (or a folder above it) is, with
    what it is in words; ``None`` when it is in none of them. Links are resolved: a path that
    reaches a dataset through a link is inside it."""
    p = Path(path).resolve()
    for folder in (p, *p.parents):
        if _is_dataset(folder):
            return folder, "a dataset"
        if _is_split(folder):
            return folder, "a split"
        marker = read_marker(folder)
        if marker is not None:
            return folder, OUTPUT_KINDS[marker.kind]
    return None


def _listing(folder: Path, limit: int = 6) -> str:
    names = []
    try:
        with os.scandir(folder) as it:
            for entry in it:
                names.append(entry.name + ("/" if entry.is_dir(follow_symlinks=False) else ""))
                if len(names) > limit:
                    break
    except OSError:
        return "its files"
    shown = ", ".join(printable(n, 80) for n in sorted(names)[:limit])
    return shown + (", …" if len(names) > limit else "")


def place_stat(out: Path) -> os.stat_result | None:
    """``lstat`` of an output's place (``None``: nothing there); a place that cannot be
    examined is an ``OutputPlaceError``."""
    try:
        return os.lstat(out)
    except FileNotFoundError:
        return None
    except OSError as e:
        raise OutputPlaceError(f"{out}: cannot be examined ({e.strerror or e})", path=out) from None


def check_output_folder(out: str | Path, kind: OutputKind, *, force: bool, flag: str = "--out") -> None:
    """Refuse an output folder that hands-data must not write (``OutputPlaceError``) or must not
    replace without ``force`` (``OutputExistsError`` with the ``force`` remedy).

    Refused whatever ``force`` says: a symbolic link (it would be replaced by a folder, or
    written through to somewhere else: give the folder it points to), something that is not a
    folder, a folder inside a dataset, a split or another output (the dataset's own places are
    written by the commands that own them), and, with ``force``, a non-empty folder without a
    marker of ``kind`` (a folder of the user's: its files are named). An empty folder, or none,
    is always fine.
    """
    out = Path(out)
    what = OUTPUT_KINDS[kind]
    st = place_stat(out)
    if st is not None and stat.S_ISLNK(st.st_mode):
        raise OutputPlaceError(
            f"{out}: is a symbolic link (to {printable(os.readlink(out), 200)}); an output is written "
            f"only to a real folder, never replaced through a link: give {flag} the folder it points to",
            path=out)
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise OutputPlaceError(f"{out}: is a file, not a folder; {flag} names the folder of {what}", path=out)
    here = container_of(out.parent)
    if here is not None:
        folder, container = here
        raise OutputPlaceError(
            f"{out}: is inside {container} ({folder}); {what} is written outside datasets, splits and "
            f"other outputs, so that they stay as hands-data wrote them: choose another {flag}",
            path=out)
    if st is not None and (_is_dataset(out) or _is_split(out)):
        raise OutputPlaceError(
            f"{out}: is {'a dataset' if _is_dataset(out) else 'a split'}, not {what}; choose another {flag}",
            path=out)
    if st is None or not any(os.scandir(out)):
        return
    marker = read_marker(out)
    if marker is not None and marker.kind == kind:
        if force:
            return
        raise OutputExistsError(f"{out}: holds {what} already", path=out, remedy="force")
    if marker is not None:
        raise OutputPlaceError(
            f"{out}: holds {OUTPUT_KINDS[marker.kind]}, not {what}; choose another {flag}", path=out)
    raise OutputPlaceError(
        f"{out}: is a folder that hands-data did not make (it has no {MARKER_NAME}); it holds "
        f"{_listing(out)}, which replacing it would lose: empty it or choose another {flag}",
        path=out)


@dataclass(frozen=True)
class OutputStatus:
    """Whether an output is up to date with the dataset it was made from: ``stale`` when the
    dataset's ``dataset.json`` has changed since (``None`` when it cannot be told: the output
    records no dataset, or the dataset is gone)."""

    folder: Path
    marker: OutputMarker
    dataset: Path | None
    current_sha256: str | None
    stale: bool | None

    def describe(self) -> str:
        what = OUTPUT_KINDS.get(self.marker.kind, self.marker.kind)
        if self.stale is None:
            if self.dataset is None:
                return f"{what}; it records no dataset"
            return f"{what} of {self.dataset}, which cannot be read now"
        if self.stale:
            return (f"{what} of {self.dataset}: stale, made from a dataset.json with sha256 "
                    f"{(self.marker.manifest_sha256 or '?')[:12]}…, which is now {(self.current_sha256 or '?')[:12]}…")
        return f"{what} of {self.dataset}: up to date (dataset.json sha256 {(self.current_sha256 or '?')[:12]}…)"


def output_status(folder: str | Path) -> OutputStatus | None:
    """The :class:`OutputStatus` of a hands-data output folder; ``None`` when it has no marker."""
    folder = Path(folder)
    marker = read_marker(folder)
    if marker is None:
        return None
    if marker.dataset is None or marker.manifest_sha256 is None:
        return OutputStatus(folder, marker, None, None, None)
    dataset = (folder / marker.dataset).resolve()
    try:
        now = manifest_sha256(dataset)
    except DatasetError:
        return OutputStatus(folder, marker, dataset, None, None)
    return OutputStatus(folder, marker, dataset, now, now != marker.manifest_sha256)
