"""Reading a dataset for an analysis: under a shared lock, from one version of it, checked.

Every command that reads a dataset to make something from it (``stats``, ``export-lerobot``,
``split``, ``evaluate``) opens it with :func:`reading_dataset`: a shared lock is held for the
whole read (:func:`hands_data.store.locking.reader_lock`: no writer can rewrite the dataset under the
reader, and a writer already at work is named), the sha256 of the ``dataset.json`` read is
recorded (products carry it, so a changed dataset shows them stale), and :func:`check_dataset`
makes the one validation every reader shares.

Two levels, so that nothing expensive is done twice:

* :func:`check_dataset`, once per read: the tables and the manifest, and the footer of every
  frames file (no frame data is read). Each take once in ``takes.parquet`` and in
  ``dataset.json``, the two agreeing on the takes and their ``n_frames`` (a whole number,
  ``>= 0``); each file listed once; every handover checked (:func:`checked_handovers`); every
  frames file with ``n_frames`` rows, joint names in its metadata that are its skeleton's, and
  the values per row those joints need.
* :func:`check_finite_positions`, by a reader on the arrays it has just loaded, for the readers
  that need finite values (``split``, ``export-lerobot``; ``stats`` flags them instead).

A take without frames (``n_frames`` 0) is valid: its arrays are ``(0, J, 3)``, it has no
windows and no handover can lie in it.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.domain.records import HandoverKind, TakeEntry
from hands_data.errors import DatasetError, printable, shorten
from hands_data.store.dataset import Dataset, open_dataset
from hands_data.store.integrity import manifest_problems
from hands_data.store.layout import HANDOVERS_TABLE, MANIFEST_NAME, TAKES_TABLE
from hands_data.store.locking import reader_lock

__all__ = ["HANDOVER_KINDS", "check_dataset", "check_finite_positions", "checked_handovers", "reading_dataset"]

#: The kinds a handover may have (``handovers.parquet``'s ``kind``).
HANDOVER_KINDS = tuple(k.value for k in HandoverKind)

_AXES = {3: ("x", "y", "z"), 4: ("qx", "qy", "qz", "qw")}


def check_dataset(ds: Dataset) -> None:
    """The checks every reader of a dataset makes before it uses it (see the module's
    docstring); raises ``DatasetError`` naming the file, the take and what is wrong. Reads the
    tables, the skeletons and the footer of every frames file, never their frames."""
    n_frames = _checked_takes(ds, ds.takes())
    _check_manifest(ds, n_frames)
    _check_handovers_table(ds.root / HANDOVERS_TABLE, ds.handovers(), n_frames)
    ds.utterances()  # its columns
    for entry in ds.manifest.takes:
        for actor in entry.take.actors:
            _check_frames_file(ds, entry, actor.name)


def _checked_takes(ds: Dataset, takes: pd.DataFrame) -> dict[str, int]:
    """take id -> n_frames of ``takes.parquet``: each take once, ``n_frames`` a whole number
    ``>= 0``."""
    path = ds.root / TAKES_TABLE
    ids = takes["take_id"]
    if ids.isna().any():
        raise DatasetError(f"{path}: row {int(np.flatnonzero(ids.isna())[0])} has no take_id", path=path)
    ids = ids.astype(str)
    twice = ids[ids.duplicated()]
    if len(twice):
        t = twice.iloc[0]
        raise DatasetError(f"{path}: take {printable(t, 120)} has {int((ids == t).sum())} rows; a take has "
                           "one row", path=path)
    n = pd.to_numeric(takes["n_frames"], errors="coerce")
    bad = n.isna() | (n < 0) | (n != n.round())
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        value = takes["n_frames"].iloc[i]
        raise DatasetError(f"{path}: take {printable(ids.iloc[i], 120)} has n_frames "
                           f"{shorten(value.item() if isinstance(value, np.generic) else value)}; "
                           "expected a whole number of frames, 0 or more", path=path)
    return dict(zip(ids, n.astype(np.int64).tolist(), strict=True))


def _check_manifest(ds: Dataset, n_frames: Mapping[str, int]) -> None:
    """``dataset.json`` lists each take and file once, and the takes ``takes.parquet`` has
    with the same ``n_frames``."""
    mpath = ds.root / MANIFEST_NAME
    for _, what in manifest_problems(ds.manifest):
        raise DatasetError(f"{mpath}: {what}", path=mpath)
    listed = {e.take.take_id: e.take.n_frames for e in ds.manifest.takes}
    only_table = [t for t in n_frames if t not in listed]
    only_manifest = [t for t in listed if t not in n_frames]
    if only_table or only_manifest:
        t, where, other = ((only_table[0], TAKES_TABLE, MANIFEST_NAME) if only_table
                           else (only_manifest[0], MANIFEST_NAME, TAKES_TABLE))
        raise DatasetError(f"{mpath}: take {printable(t, 120)} is in {where} but not in {other}; the two "
                           "list the same takes", path=mpath)
    for t, n in n_frames.items():
        if listed[t] != n:
            raise DatasetError(f"{mpath}: take {printable(t, 120)} has {listed[t]} frames, {TAKES_TABLE} "
                               f"says {n}", path=mpath)


def _check_handovers_table(path: Path, handovers: pd.DataFrame, n_frames: Mapping[str, int]) -> None:
    ids = handovers["handover_id"].astype(str)
    twice = ids[ids.duplicated()]
    if len(twice):
        raise DatasetError(f"{path}: handover {printable(twice.iloc[0], 120)} has "
                           f"{int((ids == twice.iloc[0]).sum())} rows; a handover has one row", path=path)
    takes = handovers["take_id"].astype(str)
    unknown = sorted(set(takes) - set(n_frames))
    if unknown:
        raise DatasetError(f"{path}: handover {printable(ids[takes == unknown[0]].iloc[0], 120)} is of take "
                           f"{printable(unknown[0], 120)}, which {TAKES_TABLE} does not have", path=path)
    for take_id, rows in handovers.groupby(takes, sort=False):
        checked_handovers(str(take_id), n_frames[str(take_id)], rows, path=path)


def checked_handovers(take_id: str, n_frames: int, handovers: pd.DataFrame, *,
                      path: str | Path = HANDOVERS_TABLE) -> pd.DataFrame:
    """A take's rows of ``handovers.parquet`` in frame order, checked: a known kind, a span
    ``start_frame .. end_frame`` (inclusive, the end not before the start) inside the take's
    ``0 .. n_frames - 1``, no two overlapping (a frame has one state), a transfer frame
    (where there is one) inside its span. Raises ``DatasetError`` naming ``path`` (the table)
    and the handover otherwise."""
    for c in ("start_frame", "end_frame"):
        if handovers[c].isna().any():
            hid = handovers.loc[handovers[c].isna(), "handover_id"].iloc[0]
            raise DatasetError(f"{path}: handover {printable(str(hid), 120)} of take {take_id} has no {c}", path=path)
    h = handovers.sort_values("start_frame", kind="stable")
    ids = [printable(str(x), 120) for x in h["handover_id"]]
    start = h["start_frame"].to_numpy(dtype=np.int64)
    end = h["end_frame"].to_numpy(dtype=np.int64)
    tf = h["transfer_frame"].to_numpy(dtype=np.float64)
    for k, kind in enumerate(h["kind"]):
        where = f"{path}: handover {ids[k]} of take {take_id}"
        if kind not in HANDOVER_KINDS:
            raise DatasetError(f"{where} has kind {shorten(kind)}; expected {' or '.join(HANDOVER_KINDS)}", path=path)
        if end[k] < start[k]:
            raise DatasetError(f"{where} ends at frame {end[k]} before it starts at {start[k]}", path=path)
        if not 0 <= start[k] <= end[k] < n_frames:
            inside = f"the take's 0..{n_frames - 1}" if n_frames else "the take, which has no frames"
            raise DatasetError(f"{where} spans frames {start[k]}..{end[k]}, outside {inside}", path=path)
        if k and start[k] <= end[k - 1]:
            raise DatasetError(f"{where} overlaps handover {ids[k - 1]} (frames {start[k - 1]}..{end[k - 1]}); "
                               "a frame has one handover state", path=path)
        if np.isfinite(tf[k]) and not start[k] <= tf[k] <= end[k]:
            raise DatasetError(f"{where} has its transfer at frame {int(tf[k])}, outside its frames "
                               f"{start[k]}..{end[k]}", path=path)
    return h


def _check_frames_file(ds: Dataset, entry: TakeEntry, actor: str) -> None:
    """One frames file, from its footer: ``n_frames`` rows, its skeleton's joint names, and
    ``J*3`` positions and ``J*4`` rotations per row."""
    take = entry.take.take_id
    footer = ds.frames_footer(take, actor)
    path = footer.path
    if footer.rows != entry.take.n_frames:
        raise DatasetError(f"{path}: {footer.rows} rows; take {take} has {entry.take.n_frames} frames "
                           f"({MANIFEST_NAME}, {TAKES_TABLE})", path=path)
    names = footer.joint_names
    sk = ds.skeleton(take, actor)
    if sk.joint_names != names:
        raise DatasetError(f"{path}: its joint names are not those of its skeleton {sk.skeleton_id} "
                           f"({len(names)} and {len(sk.joint_names)} joints); take {take}, actor {actor}", path=path)
    for column, width in (("positions", footer.positions_width), ("rotations", footer.rotations_width)):
        per_joint = len(_AXES[3 if column == "positions" else 4])
        if width is not None and width != per_joint * len(names):
            raise DatasetError(f"{path}: column {column} holds {width} values per row; its {len(names)} joints "
                               f"need {per_joint * len(names)}", path=path)


def check_finite_positions(values: NDArray[np.floating], *, path: str | Path, take: str, actor: str,
                           joints: Sequence[str], column: str = "positions") -> None:
    """Raise ``DatasetError`` when ``values`` ``(F, J, 3)`` (``positions``; ``(F, J, 4)``
    ``rotations`` with ``column``) of one actor of a take, read from the frames file ``path``,
    hold a value that is not finite (NaN, ±inf): the message names the file, take, actor, the
    first such frame, its joint (from ``joints``, storage order) and axis, and how many frames
    have one. Free when every value is finite (one pass, no copy)."""
    finite = np.isfinite(values)
    if finite.all():
        return
    bad_frames = np.flatnonzero(~finite.all(axis=tuple(range(1, values.ndim))))
    f = int(bad_frames[0])
    j, a = (int(x) for x in np.argwhere(~finite[f])[0])
    joint = joints[j] if j < len(joints) else f"#{j}"
    axis = _AXES.get(values.shape[-1], tuple(str(i) for i in range(values.shape[-1])))[a]
    more = f" ({len(bad_frames)} frames hold such values)" if len(bad_frames) > 1 else ""
    raise DatasetError(
        f"{path}: take {take}, actor {actor}, frame {f}, joint {joint}: {column} {axis} is "
        f"{float(values[f, j, a])}{more}; motion capture values must be finite", path=path)


@contextmanager
def reading_dataset(path: str | Path | Dataset, operation: str, *, verify: bool = False,
                    check: bool = True) -> Iterator[Dataset]:
    """The dataset at ``path`` (a folder, or an opened :class:`Dataset`, opened again under the
    lock), held under a shared lock for the block, checked (:func:`check_dataset`) unless
    ``check`` is false. ``verify``: hash every file first (``open_dataset(verify=True)``).
    Raises ``DatasetLockedError`` while a writer holds the dataset."""
    root = path.root if isinstance(path, Dataset) else Path(path)
    if not (root / MANIFEST_NAME).is_file():  # refused before a lock file is made in it
        open_dataset(root)  # raises: not a converted dataset, naming what is there
    with reader_lock(root, operation):
        ds = open_dataset(root, verify=verify)
        if check:
            check_dataset(ds)
        yield ds
