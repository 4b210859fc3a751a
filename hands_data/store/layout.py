"""The on-disk layout of a converted dataset: every path, metadata key and Arrow schema.

Writers (``hands_data.export``, ``hands_data.pipeline.conversion``, ``hands_data.split.make``)
and readers (``hands_data.store.dataset``, ``hands_data.split.reader``, ``hands_data.lerobot``,
``hands_data.models``) all take them from here, so the layout is spelled once.
``docs/dataset.md`` and ``docs/split.md`` describe it; ``schemas/parquet-*.json`` are
generated from it.

```
OUT/
  dataset.json                    MANIFEST_NAME
  README.md                       CARD_NAME (the dataset card)
  skeletons/<id>.json             SKELETON_PATH
  takes.parquet  handovers.parquet  utterances.parquet                     TABLES
  frames/part-<take>.<actor>.parquet                                      FRAMES_PATH
  mcap/<take_id>.mcap             MCAP_PATH
  .hands-data/                    STATE_DIR: the writer's lock, holder, journal, stat cache
  splits/<name>/                  SPLITS_DIR: a split (``hands_data.split``, docs/split.md)
    split.json  norm.json         SPLIT_JSON (written last), NORM_JSON
    windows-<side>.parquet        windows_file(side)
    events-<side>.parquet         events_file(side)
    arrays/                       SPLIT_ARRAYS_DIR (materialised): COLUMNS_JSON,
                                  side_array_file(key, side), task_array_file(task, side, kind)
  splits/<name>/fold-<i>/         split_fold_dir(i): a split made with folds, the files above
```

The frames folder is flat and ``pair`` is a column of every file, never a folder name: a
``pair=<pair>/`` folder is a hive partition to pyarrow (so pandas), which then meets the
column of the same name and refuses the folder (schema 1.0 had it; the read side takes paths
from the manifest and reads both). ``source_root`` is recorded relative to the dataset folder
or by name (:func:`source_root_record`), never as an absolute path of the converting machine.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pyarrow as pa

__all__ = [
    "MANIFEST_NAME", "CARD_NAME", "TAKES_TABLE", "HANDOVERS_TABLE", "UTTERANCES_TABLE", "TABLES",
    "FRAMES_DIR", "FRAMES_PATH", "frames_path", "SKELETONS_DIR", "SKELETON_PATH", "skeleton_path",
    "MCAP_DIR", "MCAP_PATH", "mcap_path", "FRAMES_GLOB", "source_root_record",
    "resolve_source_root", "same_source", "META_JOINTS", "META_SKELETON", "META_VERSION",
    "FRAME_META_COLUMNS", "frames_schema", "TAKES_SCHEMA", "HANDOVERS_SCHEMA",
    "UTTERANCES_SCHEMA", "table_layouts", "STATE_DIR", "LOCK_PATH", "HOLDER_PATH",
    "JOURNAL_PATH", "STAT_CACHE_PATH", "SPLITS_DIR", "SPLIT_JSON", "NORM_JSON", "SPLIT_ARRAYS_DIR",
    "COLUMNS_JSON", "SPLIT_FOLD_GLOB", "split_fold_dir", "split_fold_index", "windows_file", "events_file",
    "side_array_file", "task_array_file",
]

MANIFEST_NAME = "dataset.json"
CARD_NAME = "README.md"
TAKES_TABLE = "takes.parquet"
HANDOVERS_TABLE = "handovers.parquet"
UTTERANCES_TABLE = "utterances.parquet"
TABLES = (TAKES_TABLE, HANDOVERS_TABLE, UTTERANCES_TABLE)

FRAMES_DIR = "frames"
FRAMES_PATH = FRAMES_DIR + "/part-{take_id}.{actor}.parquet"
#: Every frames file of a dataset, as DuckDB, polars and Hugging Face ``datasets`` take it.
FRAMES_GLOB = FRAMES_DIR + "/*.parquet"
SKELETONS_DIR = "skeletons"
SKELETON_PATH = SKELETONS_DIR + "/{skeleton_id}.json"
MCAP_DIR = "mcap"
MCAP_PATH = MCAP_DIR + "/{take_id}.mcap"

#: The writer's private state, not part of the dataset (never listed in the manifest): the
#: lock, the holder record, the journal of a run in progress, the outputs' stat cache.
STATE_DIR = ".hands-data"
LOCK_PATH = STATE_DIR + "/lock"
HOLDER_PATH = STATE_DIR + "/holder.json"
JOURNAL_PATH = STATE_DIR + "/journal.jsonl"
STAT_CACHE_PATH = STATE_DIR + "/stat-cache.json"

# --- a split: <dataset>/splits/<name>/ (or a folder of the user's); paths relative to it -----
#: Splits live in this folder of the dataset (``make_split``'s default place).
SPLITS_DIR = "splits"
#: The split's manifest (``SplitManifest``, written last: a folder without it is no split).
SPLIT_JSON = "split.json"
#: The z-score statistics of the training windows (``NormFile``).
NORM_JSON = "norm.json"
#: The materialised arrays (``make_split(materialize=True)``): ``.npy`` files and COLUMNS_JSON.
SPLIT_ARRAYS_DIR = "arrays"
#: What every array and column is (``ColumnMap``), in SPLIT_ARRAYS_DIR.
COLUMNS_JSON = "columns.json"
#: The fold folders of a split made with folds (:func:`split_fold_dir`), as ``Path.glob`` takes it.
SPLIT_FOLD_GLOB = "fold-*"


def split_fold_dir(fold: int) -> str:
    """The folder of fold ``fold`` (from 0) of a split made with folds: ``fold-<i>``, relative
    to the split's folder; it holds the files of a split."""
    return f"fold-{fold}"


def split_fold_index(name: str) -> int | None:
    """The fold whose folder :func:`split_fold_dir` names ``name``; ``None`` for any other name."""
    m = re.fullmatch(r"fold-(\d{1,6})", name)
    return int(m.group(1)) if m else None


def windows_file(side: str) -> str:
    """A side's window table (``train`` or ``test``), relative to the split folder."""
    return f"windows-{side}.parquet"


def events_file(side: str) -> str:
    """A side's handover events, relative to the split folder."""
    return f"events-{side}.parquet"


def side_array_file(key: str, side: str) -> str:
    """A side's per-frame array ``key`` (``human``, ``robot``, ``canon``, ``state``, ``ranges``):
    its file name in SPLIT_ARRAYS_DIR, as COLUMNS_JSON lists it."""
    return f"{key}-{side}.npy"


def task_array_file(task: str, side: str, kind: str) -> str:
    """A task's per-window array of a side (``kind``: ``index``, ``label`` for timing,
    ``target`` for rot): its file name in SPLIT_ARRAYS_DIR, as COLUMNS_JSON lists it."""
    return f"{task}-{side}-{kind}.npy"

#: Frames files' schema metadata: the joint names (JSON list), skeleton id, layout version.
META_JOINTS = b"hands_data.joint_names"
META_SKELETON = b"hands_data.skeleton_id"
META_VERSION = b"hands_data.schema_version"

#: The per-frame columns of a frames file beside ``positions`` and ``rotations``.
FRAME_META_COLUMNS = ("pair", "take_id", "actor", "frame", "t_ns", "phase", "handover_id", "holder")


def frames_path(pair: str, take_id: str, actor: str) -> str:
    """The frames file of one (take, actor), relative to the dataset folder.

    ``pair`` is stored in the file, not in its path (since schema 1.1); it is still taken so
    that a layout may group by it again without changing callers.
    """
    return FRAMES_PATH.format(pair=pair, take_id=take_id, actor=actor)


def source_root_record(src: str | os.PathLike[str], out: str | os.PathLike[str]) -> str:
    """What ``dataset.json`` records as ``source_root``, so that no absolute path of this
    machine is published: the source folder relative to the dataset folder (POSIX separators,
    ``../session``), or only the folder's name when the two share no folder but the file
    system's root (a relative path would spell the absolute one) or are on other drives."""
    src_abs, out_abs = Path(src).resolve(), Path(out).resolve()
    try:
        common = Path(os.path.commonpath([src_abs, out_abs]))
    except ValueError:  # other drives
        return src_abs.name
    if common == Path(common.anchor):
        return src_abs.name
    return Path(os.path.relpath(src_abs, out_abs)).as_posix()


def resolve_source_root(root: str | os.PathLike[str], recorded: str) -> Path | None:
    """The source folder a dataset at ``root`` was converted from, resolved: ``recorded``
    relative to ``root`` (an absolute path, as schema 1.0 wrote, as it is); ``None`` when only
    the folder's name was recorded (:func:`source_root_record`), which says no place."""
    p = Path(recorded)
    if p.is_absolute() or len(p.parts) > 1 or recorded.startswith(".."):
        return (Path(root) / p).resolve()
    return None


def same_source(root: str | os.PathLike[str], recorded: str, src: str | os.PathLike[str]) -> bool:
    """Whether ``src`` is the source folder a dataset at ``root`` recorded: the same folder, or
    (for a record of the name only) a folder of that name."""
    where = resolve_source_root(root, recorded)
    src_abs = Path(src).resolve()
    return where == src_abs if where is not None else recorded == src_abs.name


def skeleton_path(skeleton_id: str) -> str:
    """A skeleton's JSON file, relative to the dataset folder."""
    return SKELETON_PATH.format(skeleton_id=skeleton_id)


def mcap_path(take_id: str) -> str:
    """A take's MCAP log, relative to the dataset folder."""
    return MCAP_PATH.format(take_id=take_id)


def frames_schema(n_joints: int, metadata: dict[bytes, bytes] | None = None) -> pa.Schema:
    import pyarrow as pa

    return pa.schema(
        [
            pa.field("pair", pa.string(), nullable=False),
            pa.field("take_id", pa.string(), nullable=False),
            pa.field("actor", pa.string(), nullable=False),
            pa.field("frame", pa.int32(), nullable=False),
            pa.field("t_ns", pa.int64(), nullable=False),
            pa.field("phase", pa.string()),
            pa.field("handover_id", pa.string()),
            pa.field("holder", pa.string()),
            pa.field("positions", pa.list_(pa.float32(), n_joints * 3), nullable=False),
            pa.field("rotations", pa.list_(pa.float32(), n_joints * 4), nullable=False),
        ],
        metadata=metadata,
    )


def _table_schemas() -> dict[str, pa.Schema]:
    """The tables' Arrow schemas (built on first use: the paths above need no pyarrow)."""
    import pyarrow as pa

    TAKES_SCHEMA = pa.schema([
        ("take_id", pa.string()), ("pair", pa.string()),
        ("primary_participant", pa.string()), ("robot_participant", pa.string()),
        ("activity_id", pa.string()), ("activity", pa.string()), ("height", pa.string()),
        ("distance", pa.string()), ("motion_range", pa.string()), ("object_diameter_m", pa.float64()),
        ("repetition", pa.int32()), ("frame_period_ns", pa.int64()), ("n_frames", pa.int64()),
        ("duration_s", pa.float64()), ("actors", pa.list_(pa.string())),
        ("skeleton_ids", pa.list_(pa.string())), ("source_formats", pa.list_(pa.string())),
        ("has_audio", pa.bool_()), ("has_annotations", pa.bool_()), ("has_transcript", pa.bool_()),
        ("sync_offset_ns", pa.int64()), ("sync_drift_ppm", pa.float64()),
        ("sync_max_residual_ms", pa.float64()), ("sync_residuals_ms", pa.list_(pa.float64())),
        ("sync_verdict", pa.string()), ("sync_n_claps", pa.int32()),
        ("sync_notes", pa.list_(pa.string())), ("sync_status", pa.string()), ("sync_error", pa.string()),
        ("n_handovers", pa.int32()), ("notes", pa.list_(pa.string())),
    ])

    HANDOVERS_SCHEMA = pa.schema([
        ("handover_id", pa.string()), ("take_id", pa.string()), ("pair", pa.string()),
        ("activity_id", pa.string()), ("kind", pa.string()), ("repetition", pa.int32()),
        ("start_frame", pa.int64()), ("end_frame", pa.int64()), ("transfer_frame", pa.int64()),
        ("transfer_source", pa.string()), ("duration_s", pa.float64()), ("duration_ns", pa.int64()),
        ("giver", pa.string()), ("receiver", pa.string()),
        ("rot_world", pa.list_(pa.float64(), 3)), ("rot_direction_world", pa.list_(pa.float64(), 3)),
        ("rot_hip", pa.list_(pa.float64(), 3)), ("rot_direction_hip", pa.list_(pa.float64(), 3)),
    ])

    UTTERANCES_SCHEMA = pa.schema([
        ("take_id", pa.string()), ("index", pa.int32()), ("start_ns", pa.int64()),
        ("end_ns", pa.int64()), ("speaker", pa.string()), ("text", pa.string()),
    ])
    return {"TAKES_SCHEMA": TAKES_SCHEMA, "HANDOVERS_SCHEMA": HANDOVERS_SCHEMA,
            "UTTERANCES_SCHEMA": UTTERANCES_SCHEMA}


#: The tables' Arrow schemas (module attributes built on first use, see ``__getattr__``).
TAKES_SCHEMA: pa.Schema
HANDOVERS_SCHEMA: pa.Schema
UTTERANCES_SCHEMA: pa.Schema
_SCHEMAS: dict[str, pa.Schema] = {}


def __getattr__(name: str) -> Any:
    if name in ("TAKES_SCHEMA", "HANDOVERS_SCHEMA", "UTTERANCES_SCHEMA"):
        if not _SCHEMAS:
            _SCHEMAS.update(_table_schemas())
        return _SCHEMAS[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _layout(schema: pa.Schema) -> list[dict[str, object]]:
    return [{"name": f.name, "type": str(f.type), "nullable": f.nullable} for f in schema]


def table_layouts() -> dict[str, str]:
    """File name -> JSON text describing each Parquet table's columns (for ``schemas/``)."""
    layouts = {
        "parquet-frames.json": {
            "path": FRAMES_PATH, "columns": _layout(frames_schema(69)),
            "notes": "positions/rotations widths are J*3 and J*4 for the file's J joints (69 for "
            "Captury-69); joint names in the schema metadata key 'hands_data.joint_names'; rows "
            "sorted by frame; one file per (take, actor)",
        },
        "parquet-takes.json": {"path": TAKES_TABLE, "columns": _layout(__getattr__("TAKES_SCHEMA"))},
        "parquet-handovers.json": {"path": HANDOVERS_TABLE, "columns": _layout(__getattr__("HANDOVERS_SCHEMA"))},
        "parquet-utterances.json": {"path": UTTERANCES_TABLE, "columns": _layout(__getattr__("UTTERANCES_SCHEMA"))},
    }
    return {k: json.dumps(v, indent=2) + "\n" for k, v in layouts.items()}
