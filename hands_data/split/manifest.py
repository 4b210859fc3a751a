"""The JSON files of a split: ``split.json``, ``norm.json`` and ``arrays/columns.json``.

Pydantic models; their JSON Schemas are generated into ``schemas/`` with the others
(``hands-data schemas``). The files' names and places are ``hands_data.store.layout``'s.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from hands_data.atomic import sha256_file
from hands_data.domain.conventions import TASKS, Task  # re-exported: the split's tasks
from hands_data.domain.records import InsidePath, Record, validate_versioned
from hands_data.errors import SplitError, printable
from hands_data.io.jsonfile import read_json_object
from hands_data.store.layout import SPLIT_JSON

__all__ = [
    "SPLIT_SCHEMA_VERSION",
    "read_norm_file",
    "check_split_files",
    "TASKS",
    "Task",
    "SplitTake",
    "SplitSide",
    "ExcludedSide",
    "SplitOptions",
    "DatasetRef",
    "SplitFile",
    "SplitFold",
    "SplitManifest",
    "NormGroup",
    "NormFile",
    "Column",
    "ArraySpec",
    "ColumnMap",
    "SCHEMA_MODELS",
    "read_split_manifest",
    "check_split_lists",
    "check_side_rows",
]

#: Version of the on-disk layout of a split (``split.json``'s ``schema_version``).
SPLIT_SCHEMA_VERSION = "1.0"

Side = Literal["train", "test"]


class SplitTake(Record):
    """One take on a side, and where its frames are in the side's per-frame arrays."""

    take_id: str
    pair: str
    activity_id: str | None
    primary_participant: str
    robot_participant: str
    n_frames: int = Field(ge=0)
    row_start: int = Field(ge=0, description="row of the take's frame 0 in the side's per-frame arrays")


class SplitSide(Record):
    """Who and what is on one side of the split."""

    participants: list[str]
    couples: list[list[str]]
    pairings: list[str]
    takes: list[SplitTake]
    n_frames: int = Field(ge=0, description="rows of the side's per-frame arrays")
    windows: dict[str, int] = Field(description="windows per task")
    events: int = Field(ge=0, description="handover events")


class ExcludedSide(Record):
    """Takes used on neither side (the ``paper`` scheme's reversed pairings)."""

    pairings: list[str] = Field(default_factory=list)
    takes: list[str] = Field(default_factory=list)


class SplitOptions(Record):
    """The options a split was made with; a re-run with other options is a different split."""

    tasks: list[Task]
    joint_set: str = Field(description="body, all, file:<name> or list")
    joints: list[str] = Field(description="the J primary-user joints, in feature order")
    window: int = Field(ge=1, description="T: frames of history (and of future, trajectory)")
    stride: int = Field(ge=1, description="frames between consecutive windows")
    rollout: int = Field(ge=1, description="l: autoregressive steps a trajectory window must support")
    test_couples: int | None = None
    test_participants: list[str] | None = None
    materialize: bool
    std_floor: float = Field(ge=0, description="a training std below it is stored as 1 (not scaled)")
    up_axis: Literal["Y"] = "Y"
    canonical: Literal["heading_last_observed"] = "heading_last_observed"
    rot6d_layout: Literal["cols01_colmajor"] = "cols01_colmajor"
    ee_joint: str = "RightHand"
    pelvis_joint: str = "Hips"
    palm: str = "midpoint of {side}Hand and {side}Middle1"


class DatasetRef(Record):
    """The converted dataset a split was made from."""

    manifest_sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="sha256 of its dataset.json")
    schema_version: str
    takes: int = Field(ge=0)


class SplitFile(Record):
    path: InsidePath = Field(description="relative to the split folder")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size: int = Field(ge=0)


class SplitFold(Record):
    index: int = Field(ge=0)
    count: int = Field(ge=2)


class SplitManifest(Record):
    """``split.json``: which participants, couples, pairings and takes are on each side, how
    the windows were made, and the dataset they came from. Written last."""

    model_config = ConfigDict(extra="ignore", validate_assignment=True)

    schema_version: str = SPLIT_SCHEMA_VERSION
    tool: str = "hands-data"
    tool_version: str
    name: str
    scheme: Literal["couple", "paper", "explicit"]
    seed: int
    fold: SplitFold | None = None
    dataset: DatasetRef
    options: SplitOptions
    train: SplitSide
    test: SplitSide
    excluded: ExcludedSide
    files: list[SplitFile] = Field(default_factory=list)
    notes: list[str] = Field(default_factory=list)

    def side(self, side: str) -> SplitSide:
        if side not in ("train", "test"):
            raise ValueError(f"side must be 'train' or 'test', got {side!r}")
        return self.train if side == "train" else self.test


class NormGroup(Record):
    """Per-feature z-score statistics of one group (population std, ``ddof = 0``)."""

    shape: list[int] = Field(description="[J, 9] for human features, [3] for points")
    count: int = Field(ge=0, description="frames (or samples) pooled")
    mean: list[float] | list[list[float]]
    std: list[float] | list[list[float]] = Field(description="std < std_floor is stored as 1")
    frames: str = Field(description="which frames of which training windows were pooled")

    @model_validator(mode="after")
    def _fits_shape(self) -> NormGroup:
        for what, v in (("mean", self.mean), ("std", self.std)):
            got = list(np.shape(v))
            if got != self.shape:
                raise ValueError(f"{what} has shape {got}, the group's shape is {self.shape}")
        if not (np.isfinite(self.mean).all() and np.all(np.asarray(self.std) > 0)):
            raise ValueError("mean must be finite and std positive")
        return self


class NormFile(Record):
    """``norm.json``: z-score statistics from the training windows only, after
    canonicalisation, one group per model input (``docs/split.md``)."""

    schema_version: str = SPLIT_SCHEMA_VERSION
    side: Literal["train"] = "train"
    ddof: Literal[0] = 0
    std_floor: float = Field(ge=0, description="a std below it is stored as 1")
    joints: list[str]
    features: list[str] = Field(description="the 9 per-joint features of human groups")
    groups: dict[str, NormGroup]


class Column(Record):
    """One named feature of an array's last axes (flattened index ``index``)."""

    index: int = Field(ge=0)
    joint: str | None = None
    quantity: str
    axis: str


class ArraySpec(Record):
    """One ``.npy`` file: dtype, shape (``"rows"`` = the first axis) and what each axis holds."""

    path: InsidePath
    dtype: str
    shape: list[int | str]
    frame: Literal["world", "canonical", "none"]
    description: str
    columns: list[Column] = Field(default_factory=list)


class ColumnMap(Record):
    """``arrays/columns.json``: every array of the split and every feature in it."""

    schema_version: str = SPLIT_SCHEMA_VERSION
    arrays: list[ArraySpec]


#: (file stem, record) of the JSON Schemas in schemas/ (written by hands_data.schema_files)
SCHEMA_MODELS: tuple[tuple[str, type[BaseModel]], ...] = (
    ("split_manifest", SplitManifest), ("split_norm", NormFile), ("split_columns", ColumnMap),
)


_MAX_JSON = 256 << 20


def check_split_files(path: Path, manifest: SplitManifest, *, verify: bool = False) -> None:
    """Every file ``split.json`` lists is there, a regular file of the recorded size (and, with
    ``verify``, sha256): else ``SplitError`` naming it."""
    for f in manifest.files:
        p = path / f.path
        if p.is_symlink() or not p.is_file():
            raise SplitError("missing (or not a regular file); the split is incomplete: make it again "
                             "with --force", path=p)
        size = p.stat().st_size
        if size != f.size or (verify and sha256_file(p) != f.sha256):
            what = (f"{size} bytes, {SPLIT_JSON} records {f.size}" if size != f.size
                    else f"another sha256 than {SPLIT_JSON} records")
            raise SplitError(f"{what}: changed since the split was made; make it again with --force", path=p)


def read_norm_file(path: Path) -> NormFile:
    """A ``norm.json``; ``SplitError`` when unreadable or invalid (a group whose mean or std
    does not have its shape, say), ``SchemaVersionError`` for another major version."""
    raw = read_json_object(path, SplitError, max_bytes=_MAX_JSON)
    return validate_versioned(raw, NormFile, path, reads=SPLIT_SCHEMA_VERSION,
                              what="split normalisation file", error=SplitError)


def read_split_manifest(path: Path) -> SplitManifest:
    """A ``split.json``; ``SplitError`` when unreadable or invalid, ``SchemaVersionError`` for
    another major version; unknown keys are ignored with a warning."""
    raw = read_json_object(path, SplitError, max_bytes=_MAX_JSON)
    m = validate_versioned(raw, SplitManifest, path, reads=SPLIT_SCHEMA_VERSION,
                           what="split manifest", error=SplitError)
    check_split_lists(path, m)
    return m


def _twice(items: list[str]) -> str | None:
    seen: set[str] = set()
    for x in items:
        if x in seen:
            return x
        seen.add(x)
    return None


def check_split_lists(path: Path, manifest: SplitManifest) -> None:
    """``split.json``'s lists say each thing once: on each side the participants, couples,
    pairings and takes, the excluded pairings and takes, the listed files. Else ``SplitError``
    naming the file, the list and the item (a reader would count a take twice)."""
    lists: list[tuple[str, list[str]]] = []
    for side in ("train", "test"):
        s = manifest.side(side)
        lists += [(f"{side}.participants", list(s.participants)),
                  (f"{side}.couples", ["+".join(sorted(c)) for c in s.couples]),
                  (f"{side}.pairings", list(s.pairings)), (f"{side}.takes", [t.take_id for t in s.takes])]
    lists += [("excluded.pairings", list(manifest.excluded.pairings)),
              ("excluded.takes", list(manifest.excluded.takes)), ("files", [f.path for f in manifest.files])]
    for key, items in lists:
        dup = _twice(items)
        if dup is not None:
            raise SplitError(f"{key} lists {printable(dup, 120)} more than once; each is listed once", path=path)


def check_side_rows(path: Path, manifest: SplitManifest, side: str) -> None:
    """The takes of a side lie end to end in its per-frame arrays: ``row_start`` of each the
    previous one's end, the last ending at the side's ``n_frames``; else ``SplitError`` naming
    ``path`` (``split.json``) and the take. (Checked where the arrays are read or built, after
    ``check_split``'s leakage checks have had their say.)"""
    s = manifest.side(side)
    row = 0
    for t in s.takes:
        if t.row_start != row:
            raise SplitError(f"{side}.takes: take {printable(t.take_id, 120)} starts at row {t.row_start}, "
                             f"expected {row} (the end of the takes before it)", path=path)
        row += t.n_frames
    if row != s.n_frames:
        raise SplitError(f"{side}.n_frames is {s.n_frames}, its takes have {row} frames", path=path)
