"""Exports made from a converted dataset: MCAP logs of its takes, GLB snapshots, ROT clouds.

The glue between the read side (`hands_data.store.dataset`), the source files a dataset still
points to (the audio, annotation and transcript files under ``source_root``) and the
exporters (`hands_data.export.mcap`, `hands_data.export.glb`), which read only the typed
model.

>>> ds = open_dataset("OUT")
>>> data = load_take(ds, "P01-P02_mount-mic")          # TakeData, with the source audio
>>> report = export_dataset_mcap(ds, overwrite=True)   # OUT/mcap/<take_id>.mcap per take
>>> write_snapshot_glb(dataset_actors(ds, "P01-P02_mount-mic"), "x.glb", 250)
>>> write_dataset_rot_cloud(ds, "rot.ply")             # every region of transfer
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hands_data.atomic import inside_folder
from hands_data.domain.records import Take
from hands_data.domain.takedata import TakeData
from hands_data.errors import DatasetError, HandsDataError, OutputExistsError, listing
from hands_data.export.glb import ActorInput, write_rot_cloud
from hands_data.export.mcap import (
    DEFAULT_CHUNK_SIZE,
    Compression,
    McapSummary,
    compression_type,
    write_take_mcap,
)
from hands_data.io.audio import read_audio
from hands_data.store.dataset import Dataset, open_dataset
from hands_data.store.layout import mcap_path
from hands_data.store.locking import writer_lock

__all__ = [
    "load_take",
    "McapExportReport",
    "export_dataset_mcap",
    "dataset_actors",
    "write_dataset_rot_cloud",
]

log = logging.getLogger(__name__)

#: Why a source file is not read when ``dataset.json`` names the source folder only.
_NO_SOURCE = "the dataset records only the name of its source folder ({}), not where it is"


def _open(dataset: Dataset | str | Path) -> Dataset:
    return dataset if isinstance(dataset, Dataset) else open_dataset(dataset)


def _source_audio(ds: Dataset, take: Take, notes: list[str]) -> tuple[NDArray[np.floating], int] | None:
    """The take's source audio (``source_root`` / ``take.audio``), when it has a sync result
    and the file is readable; otherwise None, with the reason appended to ``notes``."""
    if take.sync is None or not take.audio:
        return None
    if ds.source_root is None:
        notes.append(f"audio {take.audio} not read: {_NO_SOURCE.format(ds.manifest.source_root)}")
        return None
    p = ds.source_root / take.audio
    try:
        return read_audio(p)
    except (HandsDataError, OSError) as e:
        notes.append(f"audio {take.audio} not read: {e}")
        log.warning("take %s: audio %s not read: %s", take.take_id, p, e)
        return None


def _source_attachments(ds: Dataset, take: Take, notes: list[str]) -> dict[str, bytes]:
    """The take's annotation and transcript source files that are still readable (relative
    path -> bytes); the others are said in ``notes``."""
    root = ds.source_root
    out: dict[str, bytes] = {}
    for rel in (take.annotations, take.transcript):
        if not rel:
            continue
        if root is None:
            notes.append(f"source {rel} not attached: {_NO_SOURCE.format(ds.manifest.source_root)}")
            continue
        try:
            out[rel] = (root / rel).read_bytes()
        except OSError as e:
            notes.append(f"source {rel} not attached: {e.strerror or e}")
    return out


def load_take(dataset: Dataset | str | Path, take_id: str, *, audio: bool = True) -> TakeData:
    """The `TakeData` of one take of a converted dataset (``Dataset.take_data``), with the
    samples of its source audio where ``audio``, the take has a sync result and the file under
    ``source_root`` is still readable (else ``audio`` is None and a warning is logged).

    Raises ``DatasetError`` for an unknown take or frames that disagree with the manifest.
    """
    ds = _open(dataset)
    data = ds.take_data(take_id)
    if audio:
        data.audio = _source_audio(ds, data.take, [])
    return data


@dataclass
class McapExportReport:
    """What ``export_dataset_mcap`` did. ``ok`` is False when any take failed."""

    written: list[McapSummary] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (take_id, error)

    @property
    def ok(self) -> bool:
        return not self.failed


def export_dataset_mcap(
    dataset: Dataset | str | Path,
    takes: Sequence[str] | None = None,
    *,
    overwrite: bool = False,
    audio: bool = True,
    compression: Compression = "zstd",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    on_start: Callable[[int], None] | None = None,
    on_take: Callable[[str, McapSummary | None], None] | None = None,
) -> McapExportReport:
    """Write ``OUT/mcap/<take_id>.mcap`` for the given takes (default: all) of a dataset.

    Each take is rebuilt with ``Dataset.take_data``, with its source audio (``audio``) and
    its annotation and transcript source files as attachments where they are still readable;
    what could not be read goes into the file's notes. Checks every take id and every output
    before writing anything: an unknown take raises ``DatasetError``, existing outputs without
    ``overwrite`` raise ``OutputExistsError`` (listing them). A take that cannot be exported
    (``HandsDataError``) is reported in ``failed`` and the others are still written. Holds the
    dataset's writer lock (``DatasetLockedError`` while another writer runs); writes nothing
    through a symbolic link inside the dataset (``OutputLinkError``).
    """
    ds = _open(dataset)
    ids = list(dict.fromkeys(takes)) if takes else ds.take_ids  # a take named twice: once
    unknown = [t for t in ids if t not in ds.take_ids]
    if unknown:
        raise DatasetError(f"{ds.root}: no take {listing([repr(t) for t in unknown])}; "
                           f"takes: {listing(ds.take_ids)}", path=ds.root)
    with writer_lock(ds.root, "export-mcap"):
        return _export_mcap(ds, ids, overwrite=overwrite, audio=audio, compression=compression,
                            chunk_size=chunk_size, on_start=on_start, on_take=on_take)


def _export_mcap(
    ds: Dataset, ids: list[str], *, overwrite: bool, audio: bool, compression: Compression,
    chunk_size: int, on_start: Callable[[int], None] | None,
    on_take: Callable[[str, McapSummary | None], None] | None,
) -> McapExportReport:
    paths = {t: inside_folder(ds.root, mcap_path(t)) for t in ids}
    existing = [str(p) for p in paths.values() if p.exists()]
    if existing and not overwrite:
        files = "1 MCAP file exists" if len(existing) == 1 else f"{len(existing)} MCAP files exist"
        them = "it" if len(existing) == 1 else "them"
        raise OutputExistsError(
            f"{files} ({', '.join(existing[:3])}{'…' if len(existing) > 3 else ''}); "
            f"replacing {them} was not asked for", path=existing[0], remedy="force",
        )
    compression_type(compression)
    if on_start:
        on_start(len(ids))
    report = McapExportReport()
    for t in ids:
        try:
            data = ds.take_data(t)
            notes: list[str] = []
            if audio:
                data.audio = _source_audio(ds, data.take, notes)
            attachments = _source_attachments(ds, data.take, notes)
            summary = write_take_mcap(
                data, paths[t], overwrite=overwrite, audio=audio, compression=compression,
                chunk_size=chunk_size, attachments=attachments, notes=notes,
            )
        except HandsDataError as e:
            report.failed.append((t, str(e)))
            log.warning("take %s: MCAP not written: %s", t, e)
            if on_take:
                on_take(t, None)
            continue
        report.written.append(summary)
        if on_take:
            on_take(t, summary)
    return report


def dataset_actors(dataset: Dataset | str | Path, take_id: str) -> dict[str, ActorInput]:
    """``actor -> (positions (F, J, 3) metres, skeleton)`` of one take of a converted dataset,
    the input of ``write_snapshot_glb``. Raises ``DatasetError`` for an unknown take."""
    ds = _open(dataset)
    return {a: (ds.positions(take_id, a), ds.skeleton(take_id, a)) for a in ds.actors(take_id)}


def write_dataset_rot_cloud(dataset: Dataset | str | Path, path: str | Path, *, overwrite: bool = False) -> int:
    """Write the regions of transfer of every handover of a converted dataset as a coloured
    point cloud (``write_rot_cloud``: ``.glb`` or ``.ply``); return the number of points.

    The handovers are the manifest's, in take order. Raises ``ExportError`` when none has a
    region of transfer, ``OutputExistsError`` when ``path`` exists and ``overwrite`` is false.
    """
    ds = _open(dataset)
    handovers = [h for e in ds.manifest.takes for h in e.handovers]
    return write_rot_cloud(handovers, path, overwrite=overwrite)
