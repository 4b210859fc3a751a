"""``export_lerobot``: a converted dataset as a LeRobot v3.0 dataset (a separate folder).

One episode per take, in the converted dataset's order, or with a split its training takes
first and then its test takes (``info.json``'s ``splits`` give both as ``"start:end"``
episode ranges). ``meta/stats.json`` pools the training episodes only (all episodes, with a
note saying so, when no split is given). The dataset is read under a shared lock
(:func:`~hands_data.store.checks.reading_dataset`: no ``convert`` rewrites it meanwhile), and
the sha256 of the ``dataset.json`` read is recorded in ``info.json``, the card and the output
marker (:mod:`hands_data.store.outputs`). The folder is built under a temporary name beside its
place and renamed into it at the end, so a failure leaves nothing half-written and a failed
replacement leaves the previous export as it was; ``--force`` replaces only an export
(a folder with a ``lerobot`` marker). ``docs/lerobot.md`` describes it.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text, replace_folder, sha256_file, temp_folder
from hands_data.domain.records import Take
from hands_data.errors import (
    DatasetError,
    ExportError,
    MissingJointsError,
    OutputPlaceError,
    SplitError,
    SplitMismatchError,
)
from hands_data.lerobot.card import dataset_card
from hands_data.lerobot.format import (
    CHUNKS_SIZE,
    CODEBASE_VERSION,
    DATA_FILES_SIZE_IN_MB,
    DATA_PATH,
    DEFAULT_FEATURES,
    INFO_PATH,
    MIB,
    STATS_PATH,
    TASKS_PATH,
    VIDEO_FILES_SIZE_IN_MB,
    data_path,
    episodes_path,
    next_file,
)
from hands_data.lerobot.frames import (
    ACTION_KINDS,
    DEFAULT_STATE,
    ROBOT_ARM_JOINTS,
    ActionKind,
    EpisodeFrames,
    StatePart,
    action_names,
    episode_frames,
    frame_state,
    frame_tasks,
    handover_names,
    is_action_kind,
    parse_state,
    state_names,
)
from hands_data.lerobot.manifest import (
    ActionSpec,
    DatasetSource,
    HandsDataInfo,
    LeRobotFeature,
    LeRobotInfo,
    SplitSource,
    StateSpec,
    StatsSource,
)
from hands_data.lerobot.stats import feature_stats
from hands_data.split import Split, open_split, resolve_joints
from hands_data.split.features import EE_JOINT, ROT6D_LAYOUT
from hands_data.store.checks import check_dataset, reading_dataset
from hands_data.store.dataset import Dataset, frames_array
from hands_data.store.layout import SPLIT_JSON, SPLITS_DIR
from hands_data.store.outputs import check_output_folder, write_marker

__all__ = ["ROBOT_TYPE", "LeRobotExport", "export_lerobot"]

#: ``info.json``'s ``robot_type``: a person enacting a hip-mounted third arm.
ROBOT_TYPE = "3hands_third_arm"
#: progress(done, total, what), after every take
Progress = Callable[[int, int, str], None]

_STATE_KEY = "observation.state"
_HANDOVER_KEY = "observation.handover_state"
_ACTION_KEY = "action"
#: Dictionary encoding pays for the repetitive integer columns only (floats rarely repeat).
_DICTIONARY = ["episode_index", "task_index"]


@dataclass(frozen=True)
class LeRobotExport:
    """What ``export_lerobot`` wrote: ``path`` of the LeRobot dataset, its ``info``, the data
    files (relative paths) and the size of the whole folder on disk in bytes."""

    path: Path
    info: LeRobotInfo
    data_files: list[str]
    size_bytes: int

    @property
    def episodes(self) -> int:
        return self.info.total_episodes

    @property
    def frames(self) -> int:
        return self.info.total_frames


@dataclass(frozen=True)
class _Episode:
    take: Take
    side: str | None  # "train" / "test" with a split
    row: pd.Series  # the take's row of takes.parquet
    primary: str
    robot: str


# --- options and inputs --------------------------------------------------------------------
def _fps(ds: Dataset, takes: Sequence[Take]) -> int:
    periods = sorted({t.frame_period_ns for t in takes})
    if len(periods) != 1:
        raise ExportError(f"{ds.root}: takes have frame periods {periods} ns; a LeRobot dataset has one fps",
                          path=ds.root)
    period = periods[0]
    if 1_000_000_000 % period:
        raise ExportError(f"{ds.root}: a frame period of {period} ns is not a whole number of frames per "
                          "second; LeRobot's fps is an integer", path=ds.root)
    return 1_000_000_000 // period


def _find_split(ds: Dataset, split: str | Path | Split) -> Split:
    """The split: an opened one, the name of one in ``<dataset>/splits/``, or a split folder;
    ``SplitMismatchError`` unless it was made from this dataset's ``dataset.json``."""
    if isinstance(split, Split):
        sp = split
    else:
        given = Path(split)
        named = ds.root / SPLITS_DIR / given
        if isinstance(split, str) and not given.is_absolute() and named.exists():
            p = named  # a name (or NAME/fold-<i>) under the dataset's splits/ comes first
        elif given.exists():
            p = given
        else:
            raise SplitError(f"no split {str(split)!r}: neither {named} nor {given} exists", path=given)
        sp = open_split(p, dataset=ds, check_dataset=False)
    found = ds.manifest_sha256  # of the dataset.json read under the lock
    if sp.manifest.dataset.manifest_sha256 != found:
        raise SplitMismatchError(sp.path / SPLIT_JSON, ds.root, sp.manifest.dataset.manifest_sha256, found)
    sp.check()  # no take on both sides: the statistics come from the training episodes only
    return sp


def _actor(ds: Dataset, take: Take, role: str) -> str:
    actors = [a.name for a in take.actors if a.role == role]
    if len(actors) != 1:
        raise DatasetError(f"{ds.root}: take {take.take_id} has {len(actors)} {role} actors; expected one",
                           path=ds.root)
    return actors[0]


def _episodes(ds: Dataset, sp: Split | None) -> list[_Episode]:
    records = {e.take.take_id: e.take for e in ds.manifest.takes}
    rows = ds.takes().set_index("take_id", drop=False)
    if sp is None:
        order: list[tuple[str, str | None]] = [(t, None) for t in rows.index]
    else:
        order = [(t.take_id, "train") for t in sp.manifest.train.takes]
        order += [(t.take_id, "test") for t in sp.manifest.test.takes]
    out = []
    for take_id, side in order:
        if take_id not in records or take_id not in rows.index:
            raise DatasetError(f"{ds.root}: the split's take {take_id} is not in the dataset", path=ds.root)
        take = records[take_id]
        out.append(_Episode(take=take, side=side, row=rows.loc[take_id], primary=_actor(ds, take, "primary"),
                            robot=_actor(ds, take, "robot")))
    if not out:
        raise ExportError(f"{ds.root}: no takes to export", path=ds.root)
    return out


def _check_joints(ds: Dataset, episodes: Sequence[_Episode], joints: Sequence[str], parts: Sequence[str]) -> None:
    """Every take has the joints asked for, before anything is written."""
    robot_need = list(ROBOT_ARM_JOINTS) if "robot-arm" in parts else [EE_JOINT]
    if "positions" not in parts and "rot6d" not in parts:
        joints = []  # the state has the robot arm only
    for ep in episodes:
        t = ep.take.take_id
        for actor, need in ((ep.primary, joints), (ep.robot, robot_need)):
            have = set(ds.joint_names(t, actor))
            missing = [j for j in need if j not in have]
            if missing:
                raise MissingJointsError(ds.root, t, actor, missing, wanted_for="the LeRobot export")


def _check_out(out: Path, dataset: Path, force: bool) -> None:
    """Refuse ``out`` before any work: the dataset itself or a folder holding it, and whatever
    :func:`~hands_data.store.outputs.check_output_folder` refuses (a link, a folder inside a dataset,
    a folder that is not an export; an export unless ``force``)."""
    root = dataset.resolve()
    target = out.resolve()
    if target == root or target in root.parents:
        raise OutputPlaceError(f"{out}: is the converted dataset (or holds it); the export is written "
                               "beside it, never over it", path=out)
    check_output_folder(out, "lerobot", force=force)


def _build_folder(out: Path) -> Path:
    """The empty temporary folder beside ``out`` that the export is built in."""
    try:
        return temp_folder(out.parent, f".{out.name}.partial-")
    except OSError as e:
        raise ExportError(f"{out}: cannot be written ({e.strerror or e})", path=out) from None


def _move_into_place(tmp: Path, out: Path, force: bool) -> None:
    check_output_folder(out, "lerobot", force=force)  # again: the folder may have changed meanwhile
    try:
        replace_folder(tmp, out)
    except OSError as e:
        raise ExportError(f"{out}: cannot be replaced ({e.strerror or e})", path=out) from None


# --- one episode ---------------------------------------------------------------------------
def _activity(row: pd.Series) -> str:
    for key in ("activity", "activity_id"):
        v = row.get(key)
        if isinstance(v, str) and v:
            return v
    return "unlabelled activity"


def _read_episode(ds: Dataset, ep: _Episode, handovers: pd.DataFrame, joints: Sequence[str],
                  parts: Sequence[str], action: str, names: dict[str, list[str]]) -> EpisodeFrames:
    t = ep.take.take_id
    n = ep.take.n_frames
    if n < 2:
        raise DatasetError(f"{ds.root}: take {t} has {n} frame(s); an episode needs two (the action of a "
                           "frame is the next frame's position)", path=ds.root)
    cols = ["positions", "rotations"] if "rot6d" in parts else ["positions"]
    ptab = ds.arrow_frames(t, ep.primary, cols)
    rtab = ds.arrow_frames(t, ep.robot, ["positions"])
    if ptab.num_rows != n or rtab.num_rows != n:
        raise DatasetError(f"{ds.root}: take {t} has {n} frames, its frames files {ptab.num_rows} (primary) "
                           f"and {rtab.num_rows} (robot)", path=ds.root)
    pjoints = ds.joint_names(t, ep.primary)
    parents: list[int] = []
    if "rot6d" in parts:
        sk = ds.skeleton(t, ep.primary)
        if sk.joint_names != pjoints:
            raise DatasetError(f"{ds.root}: take {t}: the primary's skeleton and frames file list different "
                               "joints", path=ds.root)
        parents = [j.parent for j in sk.joints]
    state, kinds, ends = frame_state(t, n, handovers)
    tasks, task = frame_tasks(n - 1, kinds, ends, _activity(ep.row))
    frames = episode_frames(
        primary_positions=frames_array(ptab, "positions", 3, path=ds.frames_file(t, ep.primary)),
        primary_rotations=(frames_array(ptab, "rotations", 4, path=ds.frames_file(t, ep.primary))
                           if "rot6d" in parts else None),
        primary_joints=pjoints, primary_parents=parents,
        robot_positions=frames_array(rtab, "positions", 3, path=ds.frames_file(t, ep.robot)),
        robot_joints=ds.joint_names(t, ep.robot),
        joints=joints, parts=parts, action=action, state=state, tasks=tasks, task=task,
    )
    for key, arr in ((_STATE_KEY, frames.state), (_ACTION_KEY, frames.action)):
        finite = np.isfinite(arr)
        if not finite.all():
            row, col = (int(x) for x in np.argwhere(~finite)[0])
            element = names[key][col]  # <actor>.<joint>.<quantity>.<axis>
            path = ds.frames_file(t, ep.primary if element.startswith("primary.") else ep.robot)
            n_bad = int((~finite.all(axis=1)).sum())
            raise DatasetError(
                f"{path}: take {t}: {key} {element} is {float(arr[row, col])} at frame "
                f"{int(frames.frame_index[row])}" + (f" ({n_bad} frames hold such values)" if n_bad > 1 else "")
                + "; LeRobot's statistics need finite values", path=path)
    return frames


def _fixed(values: np.ndarray) -> pa.FixedSizeListArray:
    v = np.ascontiguousarray(values, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), v.shape[1])


def _schema(dims: dict[str, int]) -> pa.Schema:
    fields = [pa.field(k, pa.list_(pa.float32(), d)) for k, d in dims.items()]
    fields += [pa.field(k, pa.from_numpy_dtype(np.dtype(t))) for k, t in DEFAULT_FEATURES.items()]
    return pa.schema(fields)


# --- public --------------------------------------------------------------------------------
def export_lerobot(
    dataset: str | Path | Dataset,
    out: str | Path,
    *,
    split: str | Path | Split | None = None,
    joints: str | Path | Sequence[str] = "body",
    state: str | Sequence[str] = DEFAULT_STATE,
    action: str = "position",
    force: bool = False,
    data_files_size_in_mb: float = DATA_FILES_SIZE_IN_MB,
    chunks_size: int = CHUNKS_SIZE,
    progress: Progress | None = None,
) -> LeRobotExport:
    """Write a converted dataset as a LeRobot v3.0 dataset into the folder ``out``.

    ``split``: a split of this dataset (its name under ``<dataset>/splits/``, a split folder,
    or an opened :class:`~hands_data.split.Split`): its training takes become the first
    episodes and ``meta/stats.json`` pools them only; without one, every take in the dataset's
    order and statistics over all of them (with a note). ``joints``: the primary's joints in
    the state, ``body`` (29), ``all`` (69), a joints file or a list. ``state``: parts of
    ``observation.state``, any of ``positions``, ``rot6d``, ``robot-arm`` (a list or a
    comma-separated string). ``action``: ``position`` (the end effector at ``t + 1``) or
    ``delta`` (its displacement from ``t`` to ``t + 1``). ``data_files_size_in_mb`` and
    ``chunks_size``: LeRobot's file limits (defaults: LeRobot's). ``progress(done, total,
    take_id)`` after every take.

    Raises ``OutputExistsError`` for an existing export unless ``force`` (remedy ``force``),
    ``OutputPlaceError`` for an ``out`` that is never written (a symbolic link, a folder inside
    a dataset, split or other output, a non-empty folder that is not an export: see
    :func:`~hands_data.store.outputs.check_output_folder`), ``DatasetLockedError`` while a writer
    holds the dataset, ``SplitMismatchError`` for a split of another dataset,
    ``MissingJointsError`` when a take lacks a joint asked for (before anything is written),
    ``ExportError`` for a bad option, ``DatasetError`` for inconsistent takes. On any error
    nothing is left at ``out`` (a previous export stays as it was) or beside it.
    """
    out = Path(out)
    try:
        parts = parse_state(state)
    except ValueError as e:
        raise ExportError(str(e)) from None
    if not is_action_kind(action):
        raise ExportError(f"action must be one of {', '.join(ACTION_KINDS)}, got {action!r}")
    if not (isinstance(chunks_size, int) and chunks_size >= 1) or not data_files_size_in_mb > 0:
        raise ExportError(f"chunks_size must be >= 1 and data_files_size_in_mb > 0, got {chunks_size}, "
                          f"{data_files_size_in_mb}")
    joint_set, joint_list = resolve_joints(joints)
    _check_out(out, dataset.root if isinstance(dataset, Dataset) else Path(dataset), force)
    with reading_dataset(dataset, "export-lerobot", check=False) as ds:
        sp = _find_split(ds, split) if split is not None else None  # first: a split of another dataset
        check_dataset(ds)
        episodes = _episodes(ds, sp)
        fps = _fps(ds, [e.take for e in episodes])
        if not any(ep.side in (None, "train") for ep in episodes):
            raise SplitError("the split has no training takes; the statistics need some",
                             path=sp.path if sp else None)
        _check_joints(ds, episodes, joint_list, parts)
        names = {
            _STATE_KEY: state_names(parts, joint_list), _HANDOVER_KEY: handover_names(),
            _ACTION_KEY: action_names(action),
        }
        schema = _schema({k: len(v) for k, v in names.items()})
        tmp = _build_folder(out)
        try:
            result = _write(ds, tmp, episodes, sp, joint_set, joint_list, parts, action, names, schema, fps,
                            float(data_files_size_in_mb), chunks_size, progress)
            write_marker(tmp, "lerobot", dataset=ds.root, manifest=ds.manifest_sha256, at=out)
            size = sum(os.path.getsize(p) for p in tmp.rglob("*") if p.is_file())
            _move_into_place(tmp, out, force)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return LeRobotExport(path=out, info=result[0], data_files=result[1], size_bytes=size)


def _write(
    ds: Dataset, root: Path, episodes: Sequence[_Episode], sp: Split | None, joint_set: str,
    joints: Sequence[str], parts: Sequence[StatePart], action: ActionKind, names: dict[str, list[str]],
    schema: pa.Schema, fps: int, size_mb: float, chunks_size: int, progress: Progress | None,
) -> tuple[LeRobotInfo, list[str]]:
    handovers = ds.handovers()
    by_take = {tid: g for tid, g in handovers.groupby("take_id", sort=False)}
    empty = handovers.iloc[:0]
    limit = size_mb * MIB
    task_index: dict[str, int] = {}
    rows: list[dict[str, object]] = []
    pooled: dict[str, list[np.ndarray]] = {k: [] for k in schema.names}
    data_files: list[str] = []
    writer: pq.ParquetWriter | None = None
    chunk = file = 0
    file_frames = 0
    total = 0
    try:
        for e, ep in enumerate(episodes):
            fr = _read_episode(ds, ep, by_take.get(ep.take.take_id, empty), joints, parts, action, names)
            n = len(fr.frame_index)
            for t in fr.tasks:
                task_index.setdefault(t, len(task_index))
            cols: dict[str, np.ndarray] = {
                _STATE_KEY: fr.state, _HANDOVER_KEY: fr.handover, _ACTION_KEY: fr.action,
                "timestamp": (fr.frame_index / fps).astype(np.float32),
                "frame_index": fr.frame_index,
                "episode_index": np.full(n, e, dtype=np.int64),
                "index": np.arange(total, total + n, dtype=np.int64),
                "task_index": np.array([task_index[t] for t in fr.tasks], dtype=np.int64)[fr.task],
            }
            table = pa.Table.from_arrays(
                [_fixed(cols[k]) if cols[k].ndim == 2 else pa.array(cols[k]) for k in schema.names], schema=schema,
            )
            if writer is not None:
                path = root / data_files[-1]
                on_disk = path.stat().st_size
                if on_disk + on_disk / file_frames * n >= limit:
                    writer.close()
                    writer = None
                    chunk, file = next_file(chunk, file, chunks_size)
            if writer is None:
                data_files.append(data_path(chunk, file))
                (root / data_files[-1]).parent.mkdir(parents=True, exist_ok=True)
                writer = pq.ParquetWriter(root / data_files[-1], schema, compression="snappy",
                                          use_dictionary=_DICTIONARY)
                file_frames = 0
            writer.write_table(table)
            file_frames += n
            row: dict[str, object] = {
                "episode_index": e, "tasks": list(fr.tasks), "length": n,
                "data/chunk_index": chunk, "data/file_index": file,
                "dataset_from_index": total, "dataset_to_index": total + n,
                "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0,
                "take_id": ep.take.take_id, "pair": ep.take.pair,
                "primary_participant": ep.take.primary_participant,
                "robot_participant": ep.take.robot_participant,
                "activity_id": ep.take.activity_id, "split": ep.side,
            }
            for key, values in cols.items():
                for stat, v in feature_stats(values).items():
                    row[f"stats/{key}/{stat}"] = v
            rows.append(row)
            if ep.side in (None, "train"):
                for key, values in cols.items():
                    pooled[key].append(values)
            total += n
            if progress is not None:
                progress(e + 1, len(episodes), ep.take.take_id)
    finally:
        if writer is not None:
            writer.close()
    n_train = sum(1 for ep in episodes if ep.side in (None, "train"))
    _write_tasks(root, task_index)
    _write_episodes(root, rows)
    stats = {key: feature_stats(parts_) for key, parts_ in pooled.items()}
    atomic_write_text(root / STATS_PATH, json.dumps(stats, indent=4, allow_nan=False) + "\n")
    info = _info(ds, episodes, sp, joint_set, joints, parts, action, names, schema, fps, size_mb, chunks_size,
                 total, len(task_index), n_train, sum(len(p) for p in pooled["index"]))
    atomic_write_text(root / INFO_PATH, json.dumps(info.model_dump(mode="json"), indent=4, allow_nan=False) + "\n")
    atomic_write_text(root / "README.md", dataset_card(info))
    return info, data_files


def _write_tasks(root: Path, task_index: dict[str, int]) -> None:
    df = pd.DataFrame({"task_index": np.array(list(task_index.values()), dtype=np.int64)},
                      index=pd.Index(list(task_index), name="task"))
    path = root / TASKS_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    df.to_parquet(path, index=True)


_EPISODE_FIELDS = [
    ("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
    ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
    ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64()),
    ("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64()),
    ("take_id", pa.string()), ("pair", pa.string()), ("primary_participant", pa.string()),
    ("robot_participant", pa.string()), ("activity_id", pa.string()), ("split", pa.string()),
]


def _write_episodes(root: Path, rows: list[dict[str, object]]) -> None:
    """``meta/episodes/chunk-000/file-000.parquet``: one row per episode (a few kB each, so one
    file holds any dataset of thousands of takes)."""
    fields = [pa.field(k, t) for k, t in _EPISODE_FIELDS]
    fields += [pa.field(k, pa.list_(pa.int64() if k.endswith("/count") else pa.float64()))
               for k in rows[0] if k.startswith("stats/")]
    path = root / episodes_path(0, 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows, schema=pa.schema(fields)), path, compression="snappy")


def _info(
    ds: Dataset, episodes: Sequence[_Episode], sp: Split | None, joint_set: str, joints: Sequence[str],
    parts: Sequence[StatePart], action: ActionKind, names: dict[str, list[str]], schema: pa.Schema, fps: int,
    size_mb: float, chunks_size: int, total_frames: int, total_tasks: int, n_train: int, train_frames: int,
) -> LeRobotInfo:
    n = len(episodes)
    features = {k: LeRobotFeature(dtype="float32", shape=[len(v)], names=v) for k, v in names.items()}
    features.update({k: LeRobotFeature(dtype=t, shape=[1], names=None) for k, t in DEFAULT_FEATURES.items()})
    if sp is not None:
        m = sp.manifest
        splits = {"train": f"0:{n_train}"}
        if n > n_train:
            splits["test"] = f"{n_train}:{n}"
        split_src: SplitSource | None = SplitSource(
            name=m.name, fold=m.fold.index if m.fold else None, scheme=m.scheme, seed=m.seed,
            manifest_sha256=sha256_file(sp.path / SPLIT_JSON),
            dataset_manifest_sha256=m.dataset.manifest_sha256,
            train_participants=m.train.participants, test_participants=m.test.participants,
            excluded_takes=list(m.excluded.takes),
        )
        stats = StatsSource(episodes="train", episode_range=splits["train"], frames=train_frames,
                            note=f"statistics of the {n_train} training episodes of split {m.name!r} only; "
                                 "the test episodes are not in them")
    else:
        splits = {"train": f"0:{n}"}
        split_src = None
        stats = StatsSource(episodes="all", episode_range=f"0:{n}", frames=train_frames,
                            note="no split was given: the statistics pool every episode, so a model "
                                 "normalised with them has seen whatever episodes it is tested on; export "
                                 "with a split for statistics of its training episodes only")
    mds = ds.manifest
    hd = HandsDataInfo(
        tool_version=__version__,
        dataset=DatasetSource(manifest_sha256=ds.manifest_sha256,
                              schema_version=mds.schema_version, takes=len(mds.takes)),
        split=split_src, stats=stats,
        state=StateSpec(
            parts=list(parts), joint_set=joint_set, joints=list(joints), robot_arm_joints=list(ROBOT_ARM_JOINTS)
            if "robot-arm" in parts else [],
            layout="the primary's joints in order, each [position x y z] and/or [rot6d r00 r10 r20 r01 r11 r21] "
                   "as the parts ask, then the robot participant's right-arm joint positions; names give "
                   "<actor>.<joint>.<quantity>.<axis> of every element",
            rot6d_layout=ROT6D_LAYOUT if "rot6d" in parts else None,
        ),
        action=ActionSpec(kind=action, description=(
            "the robot participant's RightHand (the third arm's end effector) world position at frame t+1"
            if action == "position" else
            "the robot participant's RightHand displacement from frame t to frame t+1 (world, m)")),
        handover_state="one-hot of the annotated handover state at frame t: idle, handing_in (during a "
                       "hand-over), taking_away (during a take-back)",
        episodes="one per take; frames 0 .. F-2 of a take of F frames (its last frame has no next frame "
                 "for the action); frame_index is the take's frame",
        frame="world coordinates of the converted dataset: metres, right-handed, Y up",
        timestamp=f"frame_index / fps in seconds as float32 (LeRobot's type); the exact time of a frame is "
                  f"frame_index * {1_000_000_000 // fps} ns",
        task="'<activity>: <kind>' with the kind of the handover the frame belongs to, else the next one, "
             "else the last one; the activity alone in a take without handovers",
        notes=[stats.note] if sp is None else [],
    )
    return LeRobotInfo(
        codebase_version=CODEBASE_VERSION, robot_type=ROBOT_TYPE, total_episodes=n, total_frames=total_frames,
        total_tasks=total_tasks, chunks_size=chunks_size,
        data_files_size_in_mb=int(size_mb) if float(size_mb).is_integer() else size_mb,
        video_files_size_in_mb=VIDEO_FILES_SIZE_IN_MB, fps=fps, splits=splits, data_path=DATA_PATH,
        video_path=None, features=features, hands_data=hd,
    )
