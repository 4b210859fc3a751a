"""Read side of a converted dataset: pandas and numpy views.

>>> ds = open_dataset("out")
>>> ds.takes()                                   # one row per take
>>> ds.frames(take="P01-P02_mount-mic", actor="robot", joints=["RightHand"])   # wide
>>> ds.positions("P01-P02_mount-mic", "robot")   # (F, J, 3) float32, no copy of other columns
>>> ds.take_data("P01-P02_mount-mic")            # the typed TakeData (records + arrays)
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

from hands_data.domain.records import Skeleton, TakeEntry
from hands_data.domain.takedata import ActorFrames, TakeData
from hands_data.errors import (
    DatasetError,
    DatasetIntegrityError,
    DatasetLockedError,
    listing,
    shorten,
    validation_summary,
)
from hands_data.store import layout
from hands_data.store.integrity import read_manifest, verify_dataset
from hands_data.store.layout import (
    FRAME_META_COLUMNS,
    FRAMES_DIR,
    HANDOVERS_TABLE,
    MANIFEST_NAME,
    META_JOINTS,
    TAKES_TABLE,
    UTTERANCES_TABLE,
    resolve_source_root,
    skeleton_path,
)
from hands_data.store.locking import lock_is_held, read_holder
from hands_data.store.outputs import manifest_sha256

__all__ = ["MANIFEST_NAME", "Dataset", "FramesFooter", "frames_array", "joint_names_of", "open_dataset",
           "read_manifest", "read_take_data"]

_META_COLS = FRAME_META_COLUMNS
_AXES = ("x", "y", "z")


def _read_parquet(path: Path, *, columns: Sequence[str] | None = None,
                  schema_only: bool = False):  # returns a pa.Table or a pa.Schema
    """A Parquet file of the dataset (memory-mapped), or ``DatasetError`` naming it when it is
    missing, unreadable or not Parquet (a damaged or half-copied dataset)."""
    try:
        if schema_only:
            return pq.read_schema(path, memory_map=True)
        return pq.read_table(path, columns=columns, memory_map=True)
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing", path=path) from None
    except (OSError, pa.ArrowException) as e:
        raise DatasetError(f"{path}: not a readable Parquet file ({e})", path=path) from None


#: The name in ``layout`` of each table's Arrow schema.
_TABLE_SCHEMAS = {TAKES_TABLE: "TAKES_SCHEMA", HANDOVERS_TABLE: "HANDOVERS_SCHEMA",
                  UTTERANCES_TABLE: "UTTERANCES_SCHEMA"}


def open_dataset(path: str | Path, *, verify: bool = False) -> Dataset:
    """Open a folder written by ``hands-data convert``; raises ``DatasetError`` if it is not one.

    ``verify``: first hash every file the manifest lists (and look for unlisted files and
    temporaries, see :func:`hands_data.store.integrity.verify_dataset`); raises
    ``DatasetIntegrityError`` naming each file that differs, ``DatasetLockedError`` while a
    writer changes the dataset. Without it, files are trusted as they are (reading a changed
    file gives its values without a word).
    """
    ds = Dataset(Path(path))
    if verify:
        if lock_is_held(ds.root):  # its files are changing: differences would mean nothing
            raise DatasetLockedError(ds.root, read_holder(ds.root))
        problems = verify_dataset(ds.root, ds.manifest)
        if problems:
            raise DatasetIntegrityError(ds.root, problems)
    return ds


class Dataset:
    """A converted dataset on disk. Cheap to open; reads files only when asked."""

    def __init__(self, root: Path) -> None:
        self.root = root
        manifest = read_manifest(root)
        if manifest is None:
            raise DatasetError(f"{root}: no {MANIFEST_NAME}; not a converted dataset", path=root)
        self.manifest = manifest
        self.manifest_sha256 = manifest_sha256(root)  # of the dataset.json just read

    def __repr__(self) -> str:
        c = self.manifest.counts
        return f"Dataset({str(self.root)!r}, takes={c.get('takes')}, frames={c.get('frames')})"

    @property
    def source_root(self) -> Path | None:
        """The export folder the dataset was converted from (``dataset.json`` records it
        relative to the dataset folder), resolved; it may no longer exist. ``None`` when only
        its name was recorded (the two shared no folder but the file system's root)."""
        return resolve_source_root(self.root, self.manifest.source_root)

    # --- tables ----------------------------------------------------------------------------
    def _table(self, name: str) -> pd.DataFrame:
        """A dataset table, ``DatasetError`` when it lacks a column of its layout schema."""
        path = self.root / name
        table = _read_parquet(path)
        expected = getattr(layout, _TABLE_SCHEMAS[name]).names
        missing = [c for c in expected if c not in table.schema.names]
        if missing:
            raise DatasetError(f"{path}: no column {', '.join(missing[:8])}"
                               f"{f' (and {len(missing) - 8} more)' if len(missing) > 8 else ''}; "
                               f"expected the columns of schemas/parquet-{name.split('.')[0]}.json", path=path)
        return table.to_pandas()

    def takes(self) -> pd.DataFrame:
        """One row per take (ids, pair, roles, activity and its attributes, sync columns)."""
        return self._table(TAKES_TABLE)

    def handovers(self) -> pd.DataFrame:
        """One row per handover (kind, frames, duration, region of transfer)."""
        return self._table(HANDOVERS_TABLE)

    def utterances(self) -> pd.DataFrame:
        """Transcripts on the motion clock."""
        return self._table(UTTERANCES_TABLE)

    @cached_property
    def _entries(self) -> dict[str, TakeEntry]:
        return {e.take.take_id: e for e in self.manifest.takes}

    @property
    def take_ids(self) -> list[str]:
        return list(self._entries)

    def _entry(self, take: str) -> TakeEntry:
        try:
            return self._entries[take]
        except KeyError:
            raise DatasetError(f"{self.root}: no take {take!r}; takes: {listing(list(self._entries))}") from None

    def actors(self, take: str) -> list[str]:
        return [a.name for a in self._entry(take).take.actors]

    def frames_file(self, take: str, actor: str) -> Path:
        """The path of one actor's frames file of a take (as the manifest lists it)."""
        return _frames_file(self.root, self._entry(take), actor)

    def skeleton(self, take: str, actor: str) -> Skeleton:
        """The typed skeleton of one actor of a take."""
        e = self._entry(take)
        for a in e.take.actors:
            if a.name == actor:
                return self._skeleton(a.skeleton_id)
        raise DatasetError(f"{self.root}: take {take!r} has no actor {actor!r}")

    @cached_property
    def _skeletons(self) -> dict[str, Skeleton]:
        return {}  # skeleton id -> Skeleton, read once: takes of one pairing share them

    def _skeleton(self, skeleton_id: str) -> Skeleton:
        if skeleton_id not in self._skeletons:
            self._skeletons[skeleton_id] = _read_skeleton(self.root, skeleton_id)
        return self._skeletons[skeleton_id]

    def joint_names(self, take: str, actor: str) -> list[str]:
        """Joint names in storage order (from the frames file's schema metadata); raises
        ``DatasetError`` naming the file when they are missing or not a list of names."""
        path = self.frames_file(take, actor)
        return joint_names_of(_read_parquet(path, schema_only=True), path)

    def frames_footer(self, take: str, actor: str) -> FramesFooter:
        """What one actor's frames file says of itself in its footer (rows, joint names, values
        per row), read without its data; ``DatasetError`` naming the file when it is missing,
        not Parquet, or its joint names are missing or garbled."""
        path = self.frames_file(take, actor)
        try:
            f = pq.ParquetFile(path, memory_map=True)
            schema, rows = f.schema_arrow, f.metadata.num_rows
        except FileNotFoundError:
            raise DatasetError(f"{path}: missing", path=path) from None
        except (OSError, pa.ArrowException) as e:
            raise DatasetError(f"{path}: not a readable Parquet file ({e})", path=path) from None
        widths = {}
        for column in ("positions", "rotations"):
            t = schema.field(column).type if column in schema.names else None
            widths[column] = t.list_size if isinstance(t, pa.FixedSizeListType) else None
        return FramesFooter(path=path, rows=rows, joint_names=joint_names_of(schema, path),
                            positions_width=widths["positions"], rotations_width=widths["rotations"])

    # --- arrays ----------------------------------------------------------------------------
    def _column_array(self, take: str, actor: str, column: str, width: int) -> NDArray[np.float32]:
        return frames_array(self.arrow_frames(take, actor, [column]), column, width,
                            path=self.frames_file(take, actor))

    def positions(self, take: str, actor: str) -> NDArray[np.float32]:
        """``(F, J, 3)`` float32 world positions in metres (read-only view of the column)."""
        return self._column_array(take, actor, "positions", 3)

    def rotations(self, take: str, actor: str) -> NDArray[np.float32]:
        """``(F, J, 4)`` float32 local unit quaternions xyzw (read-only view of the column)."""
        return self._column_array(take, actor, "rotations", 4)

    # --- pandas frames ---------------------------------------------------------------------
    def frames(
        self,
        take: str | Sequence[str] | None = None,
        actor: str | Sequence[str] | None = None,
        joints: Sequence[str] | None = None,
        *,
        layout: Literal["wide", "long"] = "wide",
        rotations: bool = False,
    ) -> pd.DataFrame:
        """Frames of the selected takes and actors as a pandas DataFrame.

        ``layout="wide"``: one row per (take, actor, frame); metadata columns plus one column
        per (joint, axis), e.g. ``df[("RightHand", "x")]`` (and ``("RightHand", "qw")`` … with
        ``rotations=True``). ``layout="long"``: one row per (take, actor, frame, joint) with
        ``x, y, z`` (tidy). ``joints`` selects joints by exact name (default: all).
        """
        takes = [take] if isinstance(take, str) else list(take) if take is not None else self.take_ids
        actors_sel = [actor] if isinstance(actor, str) else list(actor) if actor is not None else None
        parts = []
        for t in takes:
            for a in self.actors(t):
                if actors_sel is not None and a not in actors_sel:
                    continue
                parts.append(self._one_frames(t, a, joints, layout, rotations))
        if not parts:
            raise DatasetError(f"{self.root}: no frames match take={take!r} actor={actor!r}")
        return pd.concat(parts, ignore_index=True)

    def _one_frames(
        self, take: str, actor: str, joints: Sequence[str] | None, layout: str, with_rot: bool
    ) -> pd.DataFrame:
        path = self.frames_file(take, actor)
        cols = [*_META_COLS, "positions", *(["rotations"] if with_rot else [])]
        table = _read_parquet(path, columns=cols)
        names = joint_names_of(table.schema, path)
        if joints is None:
            idx = np.arange(len(names))
        else:
            missing = [j for j in joints if j not in names]
            if missing:
                raise DatasetError(f"{path}: no joints {missing}; joints are {names[:6]}…", path=path)
            idx = np.array([names.index(j) for j in joints], dtype=np.intp)
        n = table.num_rows
        pos = frames_array(table, "positions", 3, path=path, joints=len(names))[:, idx]
        meta = table.select(list(_META_COLS)).to_pandas()
        sel = [names[i] for i in idx]
        if layout == "long":
            long = pd.DataFrame({
                c: np.repeat(meta[c].to_numpy(), len(sel)) for c in _META_COLS
            })
            long["joint"] = np.tile(np.array(sel, dtype=object), n)
            flat = pos.reshape(-1, 3)
            for k, ax in enumerate(_AXES):
                long[ax] = flat[:, k]
            return long
        if layout != "wide":
            raise ValueError(f"layout must be 'wide' or 'long', got {layout!r}")
        blocks = {(c, ""): meta[c] for c in _META_COLS}
        data = {(j, ax): pos[:, k, a] for k, j in enumerate(sel) for a, ax in enumerate(_AXES)}
        if with_rot:
            rot = frames_array(table, "rotations", 4, path=path, joints=len(names))[:, idx]
            for k, j in enumerate(sel):
                for a, ax in enumerate(("qx", "qy", "qz", "qw")):
                    data[(j, ax)] = rot[:, k, a]
        df = pd.DataFrame({**blocks, **data})
        df.columns = pd.MultiIndex.from_tuples(df.columns)
        return df

    def arrow_frames(self, take: str, actor: str, columns: Sequence[str] | None = None) -> pa.Table:
        """The raw Arrow table of one actor's frames (``columns``, default all; memory-mapped)."""
        return _read_parquet(self.frames_file(take, actor), columns=columns)

    # --- the typed model -------------------------------------------------------------------
    def take_data(self, take: str) -> TakeData:
        """The `TakeData` of one take, rebuilt from the dataset (no audio: it is not stored).

        Positions and rotations (``(F, J, 3)`` / ``(F, J, 4)`` float32, read-only views) and
        the per-frame phase / handover id / holder come from the frames files (each read
        once), the take, handovers and utterances from the manifest, skeletons from their
        JSON. Raises ``DatasetError`` for an unknown take, an unreadable file or frames that
        disagree with the manifest.
        """
        return read_take_data(self.root, self._entry(take), self._skeleton)


def _frames_file(root: Path, entry: TakeEntry, actor: str) -> Path:
    """One actor's frames file of a take, as its manifest entry lists it (any layout version)."""
    for o in entry.outputs:
        if o.path.startswith(FRAMES_DIR + "/") and o.path.endswith(f".{actor}.parquet"):
            return root / o.path
    actors = [a.name for a in entry.take.actors]
    raise DatasetError(f"{root}: take {entry.take.take_id!r} has no actor {actor!r}; actors: {actors}")


def _read_skeleton(root: Path, skeleton_id: str) -> Skeleton:
    p = root / skeleton_path(skeleton_id)
    try:
        return Skeleton.model_validate_json(p.read_bytes())
    except OSError as e:
        raise DatasetError(f"{p}: cannot be read ({e.strerror or e})", path=p) from None
    except ValueError as e:  # pydantic's ValidationError, bad JSON
        raise DatasetError(f"{p}: not a valid skeleton: {validation_summary(e)}", path=p) from None


def read_take_data(
    root: Path, entry: TakeEntry, skeleton: Callable[[str], Skeleton] | None = None,
) -> TakeData:
    """The `TakeData` of the take of a manifest ``entry`` of the dataset at ``root`` (see
    :meth:`Dataset.take_data`); ``skeleton(id)`` reads a skeleton (default: its JSON file)."""
    rec = entry.take
    take = rec.take_id
    read_skeleton = skeleton or (lambda sid: _read_skeleton(root, sid))
    actors = []
    per_frame: dict[str, NDArray[np.object_] | None] = dict.fromkeys(("phase", "handover_id", "holder"))
    for i, a in enumerate(rec.actors):  # one read of each frames file
        fpath = _frames_file(root, entry, a.name)
        table = _read_parquet(fpath, columns=["positions", "rotations", *(per_frame if i == 0 else ())])
        pos = frames_array(table, "positions", 3, path=fpath)
        if pos.shape[0] != rec.n_frames:
            raise DatasetError(
                f"{root}: take {take}, actor {a.name}: {pos.shape[0]} frames stored, "
                f"manifest says {rec.n_frames}", path=root,
            )
        actors.append(ActorFrames(
            actor=a.name, skeleton=read_skeleton(a.skeleton_id), positions=pos,
            rotations=frames_array(table, "rotations", 4, path=fpath),
        ))
        if i == 0:  # the per-frame labels are the same in every actor's file
            for name in per_frame:
                per_frame[name] = _object_column(table.column(name).to_pylist())
    return TakeData(
        take=rec, actors=actors, handovers=list(entry.handovers),
        utterances=list(entry.utterances), phase=per_frame["phase"],
        handover_id=per_frame["handover_id"], holder=per_frame["holder"],
    )


def _object_column(values: list[object]) -> NDArray[np.object_] | None:
    """A per-frame label column as an object array, or None when no frame has a label."""
    if all(v is None for v in values):
        return None
    return np.array(values, dtype=object)


def frames_array(table: pa.Table, column: str, width: int, *, path: str | Path | None = None,
                 joints: int | None = None) -> NDArray[np.float32]:
    """``(F, J, width)`` float32 view of a list column of a frames table (``positions``: 3,
    ``rotations``: 4), without a copy; ``F`` may be 0 (a take without frames). ``joints``: the
    J the file's joint names give, checked when given. ``DatasetError`` (naming ``path``, the
    file read) when the rows do not all hold the same number of values, a multiple of
    ``width`` (``joints * width``)."""
    col = table.column(column).combine_chunks()
    where = f"{path or 'a frames table'}: column {column}"
    try:
        flat = col.flatten().to_numpy(zero_copy_only=True)  # the values of these rows only
    except (pa.ArrowException, ValueError, AttributeError) as e:
        raise DatasetError(f"{where}: not a list of numbers ({e})", path=path) from None
    if isinstance(col, pa.FixedSizeListArray):
        per_row = col.type.list_size
    elif isinstance(col, pa.ListArray | pa.LargeListArray):
        lengths = np.diff(col.offsets.to_numpy())
        if len(lengths) and (lengths != lengths[0]).any():
            row = int(np.flatnonzero(lengths != lengths[0])[0])
            raise DatasetError(f"{where}: row {row} holds {int(lengths[row])} values, row 0 {int(lengths[0])}; "
                               "every frame holds one value per joint and axis", path=path)
        per_row = int(lengths[0]) if len(lengths) else (joints or 0) * width
    else:
        raise DatasetError(f"{where}: of type {col.type}, not a list of numbers", path=path)
    if per_row % width:
        raise DatasetError(f"{where}: {per_row} values per row, not {width} per joint", path=path)
    if joints is not None and per_row != joints * width:
        raise DatasetError(f"{where}: {per_row // width} joints per row, the file's joint names "
                           f"({META_JOINTS.decode()}) {joints}", path=path)
    if flat.size != len(col) * per_row:
        raise DatasetError(f"{where}: {flat.size} values over {len(col)} rows, not {per_row} each", path=path)
    return flat.reshape(len(col), per_row // width, width)


@dataclass(frozen=True)
class FramesFooter:
    """What a frames file's footer says (:meth:`Dataset.frames_footer`): ``rows`` (frames),
    ``joint_names`` in storage order, ``positions_width`` / ``rotations_width`` the values per
    row of those columns (``J*3`` / ``J*4``; ``None`` when the column is missing or not of a
    fixed size)."""

    path: Path
    rows: int
    joint_names: list[str]
    positions_width: int | None
    rotations_width: int | None


def joint_names_of(schema: pa.Schema, path: str | Path) -> list[str]:
    """The joint names (storage order) in a frames file's schema metadata
    (``hands_data.joint_names``, a JSON list of distinct names); ``DatasetError`` naming the
    file ``path`` when they are missing, not JSON, not a list of names or repeat a name."""
    raw = (schema.metadata or {}).get(META_JOINTS)
    key = META_JOINTS.decode()
    if raw is None:
        raise DatasetError(f"{path}: no joint names (schema metadata {key} is missing); a frames file "
                           "written by hands-data convert has them", path=path)
    try:
        names = json.loads(raw)
    except (ValueError, RecursionError):
        raise DatasetError(f"{path}: schema metadata {key} is not JSON (found {shorten(raw, 60)}); expected "
                           "a list of joint names", path=path) from None
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise DatasetError(f"{path}: schema metadata {key} is {shorten(names, 60)}; expected a list of "
                           "joint names", path=path)
    if len(set(names)) != len(names):
        twice = next(n for i, n in enumerate(names) if n in names[:i])
        raise DatasetError(f"{path}: schema metadata {key} names joint {shorten(twice, 60)} twice", path=path)
    return names
