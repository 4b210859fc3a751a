"""The JSON files of a LeRobot export: ``meta/info.json`` and ``meta/stats.json``.

Pydantic models; their JSON Schemas are generated into ``schemas/`` with the others
(``hands-data schemas``, through ``SCHEMA_MODELS``). LeRobot's own keys come first in ``info.json``;
what hands-data adds (provenance, the split, how the statistics were made, the meaning of every feature) is under
one key, ``hands_data``, which LeRobot's loader ignores.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, RootModel

from hands_data.domain.records import Record

__all__ = [
    "LeRobotFeature", "DatasetSource", "SplitSource", "StatsSource", "StateSpec", "ActionSpec",
    "HandsDataInfo", "LeRobotInfo", "FeatureStats", "LeRobotStats", "SCHEMA_MODELS",
]


class LeRobotFeature(Record):
    """One column of the data files, as LeRobot declares it."""

    dtype: str = Field(description="numpy dtype name (float32, int64)")
    shape: list[int]
    names: list[str] | None = Field(description="one name per element; null for LeRobot's own scalar columns")


class DatasetSource(Record):
    """The converted dataset the export was made from."""

    manifest_sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="sha256 of its dataset.json")
    schema_version: str
    takes: int = Field(ge=0, description="takes in the dataset")


class SplitSource(Record):
    """The split that ordered the episodes and chose the statistics' episodes."""

    name: str
    fold: int | None = None
    scheme: str
    seed: int
    manifest_sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="sha256 of its split.json")
    dataset_manifest_sha256: str = Field(pattern=r"^[0-9a-f]{64}$",
                                         description="sha256 of the dataset.json it was made from")
    train_participants: list[str]
    test_participants: list[str]
    excluded_takes: list[str] = Field(description="takes the split uses nowhere; not exported")


class StatsSource(Record):
    """Which episodes ``meta/stats.json`` pools."""

    episodes: Literal["train", "all"]
    episode_range: str = Field(description="'start:end' episode range pooled")
    frames: int = Field(ge=0)
    note: str


class StateSpec(Record):
    """What ``observation.state`` holds."""

    parts: list[Literal["positions", "rot6d", "robot-arm"]]
    joint_set: str = Field(description="body, all, file:<name> or list")
    joints: list[str] = Field(description="the primary's joints, in feature order")
    robot_arm_joints: list[str]
    layout: str
    rot6d_layout: Literal["cols01_colmajor"] | None = None


class ActionSpec(Record):
    """What ``action`` holds."""

    kind: Literal["position", "delta"]
    actor: Literal["robot"] = "robot"
    joint: str = "RightHand"
    offset_frames: int = Field(default=1, description="the action of frame t is taken at frame t + offset_frames")
    description: str


class HandsDataInfo(Record):
    """What hands-data adds to ``info.json``: provenance and the meaning of every feature."""

    tool_version: str
    dataset: DatasetSource
    split: SplitSource | None
    stats: StatsSource
    state: StateSpec
    action: ActionSpec
    handover_state: str
    episodes: str
    frame: str
    timestamp: str
    task: str
    notes: list[str] = Field(default_factory=list)


class LeRobotInfo(Record):
    """``meta/info.json`` of a LeRobot v3.0 dataset written by hands-data."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    codebase_version: Literal["v3.0"] = "v3.0"
    robot_type: str
    total_episodes: int = Field(ge=0)
    total_frames: int = Field(ge=0)
    total_tasks: int = Field(ge=0)
    chunks_size: int = Field(ge=1)
    data_files_size_in_mb: int | float = Field(gt=0, description="MiB")
    video_files_size_in_mb: int | float = Field(gt=0, description="MiB")
    fps: int = Field(ge=1)
    splits: dict[str, str] = Field(description="split name -> 'start:end' episode range")
    data_path: str
    video_path: str | None = None
    features: dict[str, LeRobotFeature]
    hands_data: HandsDataInfo


class FeatureStats(BaseModel):
    """Statistics of one feature, per element (``count``: frames pooled)."""

    model_config = ConfigDict(extra="forbid")

    min: list[float]
    max: list[float]
    mean: list[float]
    std: list[float] = Field(description="population standard deviation (ddof 0)")
    count: list[int] = Field(min_length=1, max_length=1)
    q01: list[float]
    q10: list[float]
    q50: list[float]
    q90: list[float]
    q99: list[float]


class LeRobotStats(RootModel[dict[str, FeatureStats]]):
    """``meta/stats.json``: feature name -> its statistics."""


#: (file stem, model) of the export's JSON files, for ``schemas/`` (``hands_data.schema_files``)
SCHEMA_MODELS: tuple[tuple[str, type[BaseModel]], ...] = (
    ("lerobot_info", LeRobotInfo), ("lerobot_stats", LeRobotStats),
)
