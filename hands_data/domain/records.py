"""Typed records of the 3HANDS data model (pydantic v2).

Bulk arrays (positions, rotations, samples) stay numpy and never live inside these models;
the models describe what the arrays mean. ``python -m hands_data.domain.records OUTDIR`` writes the
JSON Schemas committed under ``schemas/`` (a test fails when they are stale).
"""

from __future__ import annotations

import hashlib
import json
import re
import warnings
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Literal, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

from hands_data.domain.clock import ClockMap
from hands_data.domain.conventions import NS_PER_S, SCHEMA_VERSION, ActorRole, Role
from hands_data.errors import (
    HandsDataError,
    HandsDataWarning,
    SchemaVersionError,
    validation_summary,
)

__all__ = [
    "Record",
    "JointProfile",
    "SkeletonProfile",
    "Joint",
    "EndSiteRecord",
    "Skeleton",
    "Participant",
    "Height",
    "Distance",
    "MotionRange",
    "Activity",
    "ACTIVITIES",
    "activity_by_id",
    "Actor",
    "HandoverKind",
    "GIVER_RECEIVER",
    "Handover",
    "Utterance",
    "SyncInfo",
    "Take",
    "SourceFile",
    "OutputFile",
    "TakeEntry",
    "FailedTake",
    "DatasetManifest",
    "validate_versioned",
    "WriterHolder",
    "StatCache",
    "JournalHeader",
    "JournalTake",
]

Vec3 = tuple[float, float, float]


class Record(BaseModel):
    """Base of every record: strict about unknown fields, validated on assignment."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


R = TypeVar("R", bound=BaseModel)


def validate_versioned(
    raw: dict[str, object], model: type[R], path: Path, *, reads: str, what: str,
    error: type[HandsDataError],
) -> R:
    """``model`` validated from the JSON object ``raw`` read from ``path``, which carries a
    ``schema_version``: another major version than ``reads`` raises ``SchemaVersionError``,
    unknown keys are ignored with a warning (a newer minor version may add some), an invalid
    record raises ``error`` naming the file, ``what`` it should have been and, on one line, the
    first key that is wrong (:func:`hands_data.errors.validation_summary`)."""
    version = str(raw.get("schema_version", "?"))
    if version.split(".")[0] != reads.split(".")[0]:
        raise SchemaVersionError(
            f"{path}: {what} schema version {version}; this hands-data reads {reads}", path=path)
    unknown = sorted(set(raw) - set(model.model_fields))
    if unknown:
        warnings.warn(f"{path}: ignoring unknown keys {unknown}", HandsDataWarning, stacklevel=3)
    try:
        return model.model_validate(raw)
    except ValueError as e:  # pydantic's ValidationError: one line naming the key, no URL
        raise error(f"{path}: invalid {what}: {validation_summary(e)}", path=path) from None


def inside_path(v: str) -> str:
    """A path that stays inside its folder: relative, '/'-separated, no '..', no drive.

    Manifests are read back (and their outputs replaced or deleted) by later runs, so a path
    in one must not reach outside the folder, whoever wrote the file."""
    parts = v.split("/")
    if (not v or v.startswith("/") or "\\" in v or "\0" in v or re.match(r"[A-Za-z]:", v)
            or any(part in ("", ".", "..") for part in parts)):
        raise ValueError(f"expected a relative path inside the folder ('a/b.ext', no '..'), got {v!r}")
    return v


#: A path kept inside its folder (:func:`inside_path`).
InsidePath = Annotated[str, AfterValidator(inside_path)]


# --- skeleton profile ----------------------------------------------------------------------
class JointProfile(Record):
    """One joint of a skeleton profile: what a joint of that name may do."""

    name: str
    parent: str | None
    rest_offset: Vec3 = Field(description="rest translation in the parent's frame, metres")
    translation_dof: Literal[0, 3] = 0
    rotation_axes: list[Literal["X", "Y", "Z"]] = Field(
        default_factory=list, description="free local rotation axes, in the order they apply"
    )
    rotation_limits_deg: list[tuple[float, float]] = Field(
        default_factory=list, description="(min, max) per free axis, degrees"
    )

    @property
    def dof(self) -> int:
        return self.translation_dof + len(self.rotation_axes)

    @model_validator(mode="after")
    def _limits_match_axes(self) -> JointProfile:
        if len(self.rotation_limits_deg) != len(self.rotation_axes):
            raise ValueError(f"joint {self.name}: one limit pair per free axis expected")
        for lo, hi in self.rotation_limits_deg:
            if lo > hi:
                raise ValueError(f"joint {self.name}: limit ({lo}, {hi}) has min > max")
        return self


class SkeletonProfile(Record):
    """A named skeleton layout (e.g. ``captury69``) with semantic roles for analyses."""

    name: str
    description: str = ""
    joints: list[JointProfile]
    roles: dict[str, list[str]] = Field(
        description="role -> joints whose mean position is that role's point (e.g. palms)"
    )
    rest_pose: str = ""

    @property
    def dof(self) -> int:
        return sum(j.dof for j in self.joints)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    def parent_indices(self) -> list[int]:
        idx = {j.name: i for i, j in enumerate(self.joints)}
        return [idx[j.parent] if j.parent is not None else -1 for j in self.joints]

    @model_validator(mode="after")
    def _consistent(self) -> SkeletonProfile:
        names = [j.name for j in self.joints]
        seen: set[str] = set()
        for j in self.joints:
            if j.parent is not None and j.parent not in seen:
                raise ValueError(f"joint {j.name}: parent {j.parent!r} must come before it")
            seen.add(j.name)
        for role, members in self.roles.items():
            for m in members:
                if m not in names:
                    raise ValueError(f"role {role}: unknown joint {m!r}")
        return self


# --- skeleton of a converted take ----------------------------------------------------------
class Joint(Record):
    """One joint as stored: storage index is its position in ``Skeleton.joints``."""

    name: str
    parent: int = Field(ge=-1, description="index of the parent joint, -1 for a root")
    offset: Vec3 = Field(description="rest translation in the parent's frame, metres")
    channels: list[str] = Field(default_factory=list, description="source channels in file order")
    dof: int | None = Field(default=None, description="degrees of freedom from the profile")


class EndSiteRecord(Record):
    """A leaf marker that is not a joint (BVH End Site, FBX ``*_end``)."""

    parent: int = Field(ge=0)
    offset: Vec3
    name: str = ""


class Skeleton(Record):
    """The skeleton of one actor in one take, in storage order."""

    skeleton_id: str = Field(pattern=r"^[0-9a-f]{16}$",
                             description="content hash of every other field (content_id); schema 1.1 and "
                                         "earlier: of names, parents, offsets and end sites only")
    joints: list[Joint]
    end_sites: list[EndSiteRecord] = Field(default_factory=list)
    source_unit: Literal["m", "cm", "mm"]
    unit_detected: bool
    root_convention: str
    up_axis: str = "Y"
    profile: str | None = Field(default=None, description="profile the names were matched to")
    profile_match: str = ""
    missing_joints: list[str] = Field(default_factory=list)
    extra_joints: list[str] = Field(default_factory=list)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    def content_id(self) -> str:
        """The id of this skeleton (schema 1.2): the first 16 hex digits of the sha256 of every
        field but ``skeleton_id`` as canonical JSON (sorted keys, no spaces): joint names,
        parents, offsets (as written), channels and DOF, end sites, source unit and whether it
        was detected, root convention, up axis and the profile match. Takes share a
        ``skeletons/<id>.json`` only when its every byte would be the same, so which take wrote
        it first does not matter. An id of schema 1.1 or earlier (names, parents, offsets to
        1 µm and end sites only) is read as it is: readers never recompute an id."""
        doc = self.model_dump(mode="json", exclude={"skeleton_id"})
        text = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- participants and activities -----------------------------------------------------------
class Participant(Record):
    participant_id: str = Field(pattern=r"^[A-Za-z0-9_.]+$")


class Height(StrEnum):
    torso = "torso"
    head = "head"


class Distance(StrEnum):
    on_body = "on-body"
    mid_air = "mid-air"


class MotionRange(StrEnum):
    small = "small"
    medium = "medium"
    large = "large"


class Activity(Record):
    """One of the 12 daily activities (or the neutral pose) of 3HANDS."""

    activity_id: str = Field(pattern=r"^[a-z0-9-]+$")
    name: str
    height: Height | None
    distance: Distance | None
    motion_range: MotionRange | None
    object_diameter_m: float = Field(gt=0, description="diameter of the handed-over sphere")


def _act(slug: str, name: str, h: str | None, d: str | None, r: str | None, diam: float) -> Activity:
    return Activity(
        activity_id=slug, name=name,
        height=Height(h) if h else None, distance=Distance(d) if d else None,
        motion_range=MotionRange(r) if r else None, object_diameter_m=diam,
    )


#: The activity catalogue (DESIGN.md): a unique cell of height x distance x range each.
#: Object sizes: the paper names 2.5, 4 and 6 cm spheres, one per activity; the assignment
#: here (small range -> 2.5 cm, medium -> 4 cm, large -> 6 cm) is our documented assumption.
ACTIVITIES: tuple[Activity, ...] = (
    _act("mount-mic", "Mount a mic", "torso", "on-body", "small", 0.025),
    _act("sunscreen-face", "Apply sunscreen to face", "head", "on-body", "small", 0.025),
    _act("lotion-chest", "Apply body lotion to chest", "torso", "on-body", "medium", 0.04),
    _act("shampoo-hair", "Shampoo hair", "head", "on-body", "medium", 0.04),
    _act("wash-torso", "Wash torso with washcloth", "torso", "on-body", "large", 0.06),
    _act("blow-dry-hair", "Blow dry hair", "head", "on-body", "large", 0.06),
    _act("picture-low", "Straighten a picture (low)", "torso", "mid-air", "small", 0.025),
    _act("picture-high", "Straighten a picture (high)", "head", "mid-air", "small", 0.025),
    _act("hammer-nail", "Hammer a nail", "torso", "mid-air", "medium", 0.04),
    _act("clean-window", "Clean a window", "head", "mid-air", "medium", 0.04),
    _act("paint-wall-low", "Paint the wall (low)", "torso", "mid-air", "large", 0.06),
    _act("paint-wall-high", "Paint the wall (high)", "head", "mid-air", "large", 0.06),
    _act("neutral", "Neutral pose", None, None, None, 0.04),
)
_ACTIVITY_BY_ID = {a.activity_id: a for a in ACTIVITIES}


def activity_by_id(activity_id: str) -> Activity:
    """Look up an activity by its slug; ``KeyError`` lists the known ones."""
    try:
        return _ACTIVITY_BY_ID[activity_id]
    except KeyError:
        raise KeyError(
            f"unknown activity {activity_id!r}; known: {', '.join(_ACTIVITY_BY_ID)}"
        ) from None


# --- takes ---------------------------------------------------------------------------------
#: An actor name: it names the actor's frames file, so no path separators and no leading dot.
ACTOR_NAME_RE = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_.\- ]*")


class Actor(Record):
    """One person in a take."""

    name: str = Field(pattern=f"^{ACTOR_NAME_RE.pattern}$",
                      description="actor name as stored in frames (the role, or the namespace)")
    role: ActorRole
    participant_id: str | None = None
    skeleton_id: str = Field(pattern=r"^[0-9a-f]{16}$", description="names skeletons/<id>.json")
    source: InsidePath = Field(description="motion source, relative to the export folder")
    source_format: Literal["bvh", "fbx"]
    namespace: str | None = Field(default=None, description="namespace prefix split off joint names")
    n_frames: int = Field(ge=0)


# A handover's direction: hand-over (robot participant to primary) or take-back. (No
# docstring: it would enter the committed JSON Schemas.)
class HandoverKind(StrEnum):
    hand_over = "hand-over"
    take_back = "take-back"


#: Who gives and who receives the object in each kind of handover: ``(giver, receiver)``.
GIVER_RECEIVER: dict[HandoverKind, tuple[Role, Role]] = {
    HandoverKind.hand_over: ("robot", "primary"),
    HandoverKind.take_back: ("primary", "robot"),
}


class Handover(Record):
    """One annotated handover, on the motion clock (frames of its take)."""

    handover_id: str
    take_id: str
    kind: HandoverKind
    repetition: int | None = None
    start_frame: int = Field(ge=0, description="robot participant's hand starts moving")
    end_frame: int = Field(ge=0, description="robot participant's hand is back at rest")
    transfer_frame: int | None = Field(default=None, ge=0)
    transfer_source: Literal["annotated", "holder-change", "none"] = "none"
    duration_ns: int = Field(ge=0)
    giver: Role | None = None
    receiver: Role | None = None
    rot_world: Vec3 | None = Field(default=None, description="palm midpoint at transfer, world, m")
    rot_direction_world: Vec3 | None = Field(default=None, description="unit giver->receiver, world")
    rot_hip: Vec3 | None = Field(default=None, description="palm midpoint in the primary's hip frame")
    rot_direction_hip: Vec3 | None = None

    @model_validator(mode="after")
    def _ordered(self) -> Handover:
        if self.end_frame < self.start_frame:
            raise ValueError(f"handover {self.handover_id}: end frame before start frame")
        if self.transfer_frame is not None and not (
            self.start_frame <= self.transfer_frame <= self.end_frame
        ):
            raise ValueError(f"handover {self.handover_id}: transfer frame outside the segment")
        return self


class Utterance(Record):
    """One transcript cue, on the motion clock."""

    take_id: str
    index: int = Field(ge=0)
    start_ns: int
    end_ns: int
    speaker: str | None = None
    text: str

    @model_validator(mode="after")
    def _ordered(self) -> Utterance:
        if self.end_ns < self.start_ns:
            raise ValueError(f"utterance {self.index}: end before start")
        return self


class SyncInfo(Record):
    """Result of aligning a take's audio with its motion (audio_time = offset + (1+drift) t)."""

    offset_ns: int = Field(description="audio clock time of motion frame 0")
    drift_ppm: float | None = Field(
        default=None, description="relative clock rate difference, ppm; None without an end triplet"
    )
    residuals_ms: list[float] = Field(default_factory=list)
    max_residual_ms: float | None = None
    n_claps: int = 0
    verdict: Literal["good", "fair", "offset-only", "poor"]
    notes: list[str] = Field(default_factory=list)

    @property
    def clock(self) -> ClockMap:
        """The audio <-> motion clock map (no drift when none was measured)."""
        return ClockMap(self.offset_ns / NS_PER_S, (self.drift_ppm or 0.0) * 1e-6)


class Take(Record):
    """One recording: two actors doing one activity, plus what was heard and annotated."""

    take_id: str = Field(pattern=r"^[A-Za-z0-9_.\-]+$")
    pair: str = Field(description="participant pairing, primary-robot, e.g. P01-P02")
    primary_participant: str | None = None
    robot_participant: str | None = None
    activity_id: str | None = None
    repetition: int | None = None
    frame_period_ns: int = Field(gt=0)
    n_frames: int = Field(ge=0)
    actors: list[Actor]
    audio: InsidePath | None = None
    annotations: InsidePath | None = None
    transcript: InsidePath | None = None
    sync: SyncInfo | None = None
    sync_status: Literal["synced", "no-audio", "failed"] = Field(
        default="no-audio", description="synced: sync holds the result; failed: see sync_error"
    )
    sync_error: str | None = None
    n_handovers: int = 0
    notes: list[str] = Field(default_factory=list, description="what a lenient reading did")

    @field_validator("activity_id")
    @classmethod
    def _known_activity(cls, v: str | None) -> str | None:
        if v is not None:
            try:
                activity_by_id(v)
            except KeyError as e:
                raise ValueError(e.args[0]) from None
        return v


# --- manifest ------------------------------------------------------------------------------
class SourceFile(Record):
    path: InsidePath = Field(description="relative to the export folder (or the file name for one file)")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size: int = Field(ge=0)


class OutputFile(Record):
    path: InsidePath = Field(description="relative to the dataset folder")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size: int = Field(ge=0)


class TakeEntry(Record):
    """One take's line in the manifest: where it came from and what was written."""

    take: Take
    sources: list[SourceFile]
    outputs: list[OutputFile]
    handovers: list[Handover] = Field(default_factory=list)
    utterances: list[Utterance] = Field(default_factory=list)


class FailedTake(Record):
    take_id: str
    sources: list[str]
    error: str
    error_type: str
    remedy: Literal["force", "lenient"] | None = Field(
        default=None, description="what would let the take convert: 'lenient' (a lenient "
        "conversion accepts the problem); None: the source must change")
    previous_kept: bool = Field(
        default=False, description="the take's outputs of an earlier run were kept (and it is "
        "listed in takes with them): they are from its sources as they were then")


class DatasetManifest(Record):
    """``dataset.json``: everything needed to trust and re-use a converted dataset."""

    model_config = ConfigDict(extra="ignore", validate_assignment=True)

    schema_version: str = SCHEMA_VERSION
    tool: str = "hands-data"
    tool_version: str
    conventions: dict[str, str]
    source_root: str
    options: dict[str, str | float | bool | None] = Field(
        default_factory=dict, description="conversion options; a re-run with others converts anew"
    )
    counts: dict[str, int]
    takes: list[TakeEntry]
    failed: list[FailedTake] = Field(default_factory=list)
    skeletons: list[OutputFile] = Field(default_factory=list)
    tables: list[OutputFile] = Field(default_factory=list)
    shard: str | None = Field(default=None, pattern=r"^\d{1,6}/\d{1,6}$",
                              description="'i/n' for a shard of a sharded run")


# --- the writer's private state (OUT/.hands-data/, not part of the dataset) ----------------
#: (size, mtime_ns, ctime_ns, inode) of a regular file.
FileStatList = tuple[int, int, int, int]
#: (size, mtime_ns) of a source when it was hashed.
SourceStatList = tuple[int, int]
_SOURCES_DESCRIPTION = (
    "source path (relative to the export folder) -> [size, mtime_ns] when it was hashed, for "
    "the sources whose mtime was old enough then to be trusted: a re-run that finds the same "
    "size and mtime_ns trusts the manifest's sha256 without hashing (convert --verify hashes "
    "anyway); a source not listed (changed while hashed, or modified too shortly before) is "
    "hashed again")


class WriterHolder(Record):
    """``.hands-data/holder.json``: who holds a dataset folder's writer lock."""

    model_config = ConfigDict(extra="ignore")

    pid: int
    host: str
    started: str = Field(description="ISO 8601, UTC")
    operation: str = Field(description="convert, merge, ...")
    command: str = Field(description="the holder's command line (cut to 1000 characters)")


class StatCache(Record):
    """``.hands-data/stat-cache.json``: each output's stat when it was last written or checked
    (a re-run hashes a file only when its stat differs)."""

    version: Literal[1] = 1
    files: dict[str, FileStatList] = Field(
        default_factory=dict, description="path relative to the dataset folder -> "
        "[size, mtime_ns, ctime_ns, inode]")
    sources: dict[str, SourceStatList] = Field(default_factory=dict, description=_SOURCES_DESCRIPTION)


class JournalHeader(Record):
    """The first line of ``.hands-data/journal.jsonl``: what the run was asked."""

    model_config = ConfigDict(extra="ignore")

    journal: Literal[1] = 1
    operation: str
    source_root: str
    tool_version: str | None = None
    options: dict[str, str | float | bool | None] | None = None
    shard: str | None = None
    shards: list[str] | None = None


class JournalTake(Record):
    """A later line of ``.hands-data/journal.jsonl``: a take whose outputs are in place."""

    take: TakeEntry
    stat: dict[str, FileStatList] = Field(default_factory=dict)
    sources: dict[str, SourceStatList] = Field(
        default_factory=dict, description="its sources' stats, as in StatCache.sources")
