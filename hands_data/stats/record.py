"""The record of ``stats.json`` (written by ``hands-data stats --report``), as pydantic models;
its JSON Schema is ``schemas/stats_report.schema.json`` (written by ``hands_data.schema_files``). Missing
statistics (a group without handovers, the sd of one value) are ``null``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["STATS_VERSION", "StatsReport", "SCHEMA_MODELS"]

#: Version of the ``stats.json`` layout. 1.1: ``dataset.manifest_sha256``, the ``no-frames`` and
#: ``non-finite`` checks, ``take_quality.max_speed_m_s`` null without two neighbouring finite frames.
#: 1.2: ``absent`` (the sections a dataset without handovers, or without a primary, lacks, and why).
STATS_VERSION = "1.2"

Num = float | None
#: A section of the report that can be absent (its key in ``stats.json``).
SectionKey = Literal["comparison", "repetitions", "durations", "transfer_points", "transfer_regions", "palm_coverage"]


class _Row(BaseModel):
    model_config = ConfigDict(extra="forbid")


class DatasetInfo(_Row):
    path: str = Field(description="the dataset folder as given")
    schema_version: str
    tool_version: str = Field(description="hands-data version that converted it")
    manifest_sha256: str = Field(pattern=r"^[0-9a-f]{64}$",
                                 description="sha256 of the dataset.json the report was computed from")
    takes: int = Field(ge=0)
    failed_takes: int = Field(ge=0)


class PaperRow(_Row):
    quantity: str
    value: float
    unit: str
    source: str


class ComparisonRow(_Row):
    quantity: str
    ours: Num
    paper: Num = Field(description="the paper's published figure; null where it gives none")
    unit: str


class CountRow(_Row):
    level: Literal["all", "activity", "pairing", "couple"]
    key: str
    takes: int = Field(ge=0)
    handovers: int = Field(ge=0)
    hand_over: int = Field(ge=0)
    take_back: int = Field(ge=0)


class RepetitionRow(_Row):
    take_id: str
    pair: str
    activity_id: str | None
    handovers: int = Field(ge=0)
    hand_over: int = Field(ge=0)
    take_back: int = Field(ge=0)
    repetitions: int = Field(ge=0)


class DurationRow(_Row):
    level: Literal["all", "kind", "activity", "height", "distance", "motion_range"]
    key: str
    n: int = Field(ge=0)
    mean_s: Num
    sd_s: Num
    min_s: Num
    median_s: Num
    max_s: Num


class TransferPointRow(_Row):
    handover_id: str
    take_id: str
    activity_id: str | None
    kind: str
    transfer_frame: int
    front: float = Field(description="metres, primary's hip frame")
    right: float
    up: float
    x: float = Field(description="world metres (Y up)")
    y: float
    z: float


class RegionRow(_Row):
    level: Literal["all", "height", "activity"]
    key: str
    n: int = Field(ge=0)
    front_min: Num
    front_mean: Num
    front_max: Num
    right_min: Num
    right_mean: Num
    right_max: Num
    up_min: Num
    up_mean: Num
    up_max: Num
    right_share: Num = Field(description="share of transfers right of the primary's midline")


class PalmRow(_Row):
    level: Literal["all", "height", "activity"]
    key: str
    hand: Literal["left", "right"]
    frames: int = Field(ge=0)
    front_q01: Num
    front_q50: Num
    front_q99: Num
    right_q01: Num
    right_q50: Num
    right_q99: Num
    up_q01: Num
    up_q50: Num
    up_q99: Num
    right_share: Num


class SyncRow(_Row):
    take_id: str
    pair: str
    status: Literal["synced", "no-audio", "failed"]
    verdict: Literal["good", "fair", "offset-only", "poor"] | None
    offset_s: Num
    drift_ppm: Num
    max_residual_ms: Num
    n_claps: int = Field(ge=0, description="claps the fit used")
    reason: str
    residuals_ms: list[float]


class DofRow(_Row):
    role: str
    joint: str
    dof: str = Field(description="BVH-style channel: Xrotation ... or Xposition ...")
    unit: Literal["deg", "m"]
    takes: int = Field(ge=0)
    moving_takes: int = Field(ge=0)
    moving_share: Num
    median_range: Num
    max_range: Num


class TakeQualityRow(_Row):
    take_id: str
    actor: str
    role: str
    frames: int = Field(ge=0)
    dof: int = Field(ge=0, description="profile DoF present in the skeleton")
    moving_dof: int = Field(ge=0)
    constant_joints: int = Field(ge=0)
    frozen_joints: int = Field(ge=0)
    worst_bone: str
    bone_range_m: Num
    stretched_bones: int = Field(ge=0)
    max_speed_m_s: Num = Field(description="null when no two neighbouring frames have finite positions")
    max_speed_joint: str
    jump_frames: int = Field(ge=0)
    min_core_distance_m: Num
    close_frames: int = Field(ge=0)


class FindingRow(_Row):
    take_id: str
    check: Literal["sync", "no-frames", "non-finite", "frozen-joint", "bone-length", "jump", "interpenetration"]
    actor: str
    subject: str
    value: Num
    unit: str
    threshold: Num
    frames: int = Field(ge=0)
    first_frame: int | None
    message: str


class FigureRow(_Row):
    name: str
    file: str = Field(description="path relative to the report folder")
    title: str
    width_px: int = Field(gt=0)
    height_px: int = Field(gt=0)


class StatsReport(_Row):
    """``stats.json``: every number of a stats report."""

    format: Literal["hands-data-stats"] = "hands-data-stats"
    stats_version: str = STATS_VERSION
    tool_version: str = Field(description="hands-data version that wrote the report")
    dataset: DatasetInfo
    thresholds: dict[str, float] = Field(description="the quality thresholds used")
    paper: list[PaperRow]
    comparison: list[ComparisonRow]
    counts: list[CountRow]
    repetitions: list[RepetitionRow]
    durations: list[DurationRow]
    transfer_points: list[TransferPointRow]
    transfer_regions: list[RegionRow]
    palm_coverage: list[PalmRow]
    sync: list[SyncRow]
    dof_motion: list[DofRow]
    take_quality: list[TakeQualityRow]
    findings: list[FindingRow]
    figures: list[FigureRow]
    notes: list[str] = Field(default_factory=list)
    absent: dict[SectionKey, str] = Field(
        default_factory=dict,
        description="the sections that could not be computed (their lists are empty), each with the reason: "
                    "a dataset without handover annotations lacks comparison, repetitions, durations, "
                    "transfer_points and transfer_regions; one without a primary lacks palm_coverage. "
                    "Empty when every section is there")


#: (file stem, record) of the JSON Schemas in schemas/ (written by hands_data.schema_files)
SCHEMA_MODELS: tuple[tuple[str, type[BaseModel]], ...] = (("stats_report", StatsReport),)
