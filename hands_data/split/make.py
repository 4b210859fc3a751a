"""``make_split``: windows, labels, train-only statistics and (optionally) arrays of a split.

Layout of ``<dataset>/splits/<name>/`` (``docs/split.md``; the names are
``hands_data.store.layout``'s)::

    split.json                     SplitManifest, written last
    norm.json                      NormFile: z-score statistics of the training windows
    windows-train.parquet          one row per window (provenance, task flags, labels)
    windows-test.parquet
    events-train.parquet           one row per handover event (t_on, t_tr, t_end, targets)
    events-test.parquet
    arrays/                        with materialize: memory-mappable float32 .npy + columns.json

With folds, ``<name>/fold-<i>/`` each hold the files above. The folder is built under a
temporary name beside it and renamed into place, so a failure leaves nothing half-written.
"""

from __future__ import annotations

import json
import logging
import re
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ValidationError

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text, is_inside, replace_folder, sha256_file, temp_folder
from hands_data.domain.records import Take
from hands_data.errors import (
    DatasetError,
    OutputExistsError,
    SplitError,
    StaleSplitError,
    validation_summary,
)
from hands_data.split.features import HUMAN_FEATURES, TakeFeatures, resolve_joints, take_features
from hands_data.split.manifest import (
    TASKS,
    ArraySpec,
    Column,
    ColumnMap,
    DatasetRef,
    ExcludedSide,
    NormFile,
    NormGroup,
    SplitFile,
    SplitFold,
    SplitManifest,
    SplitOptions,
    SplitSide,
    SplitTake,
    check_split_files,
    read_split_manifest,
)
from hands_data.split.norm import Moments, WindowMoments, sample_moments
from hands_data.split.schemes import (
    Scheme,
    SideAssignment,
    assign_sides,
    couples_of,
    default_test_couples,
    fold_assignments,
)
from hands_data.split.windows import (
    TakeEvents,
    take_events,
    take_windows,
    window_frames,
    window_labels,
)
from hands_data.store.checks import check_dataset, check_finite_positions, reading_dataset
from hands_data.store.dataset import MANIFEST_NAME, Dataset, frames_array, open_dataset
from hands_data.store.layout import (
    COLUMNS_JSON,
    NORM_JSON,
    SPLIT_ARRAYS_DIR,
    SPLIT_FOLD_GLOB,
    SPLIT_JSON,
    SPLITS_DIR,
    events_file,
    side_array_file,
    split_fold_dir,
    task_array_file,
    windows_file,
)
from hands_data.store.locking import writer_lock

__all__ = [
    "DEFAULT_STD_FLOOR", "SPLITS_DIR", "MadeSplit", "SideArrays", "make_split", "dataset_sha256", "read_side_arrays",
]

log = logging.getLogger(__name__)

SIDES = ("train", "test")
_NAME_RE = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_.\-]{0,99}")  # whole name: fullmatch

#: A training std below this is stored as 1. The spec's 1e-8 is below float32 resolution: the
#: canonical Hips r00 has a std of 1.7e-8, so z-scoring it would turn rounding into unit noise;
#: 1e-5 keeps float32 rounding (<= 7e-8) under 1% of a z-scored unit (docs/split.md).
DEFAULT_STD_FLOOR = 1e-5

#: progress(done, total, what)
Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class MadeSplit:
    """What ``make_split`` did: ``path`` of the split (the folder holding ``fold-*`` for folds),
    ``splits`` the folders that hold a ``split.json``, ``reused`` when an identical split from
    the same ``dataset.json`` was already there and nothing was written."""

    path: Path
    splits: list[Path]
    reused: bool = False
    manifests: list[SplitManifest] = field(default_factory=list)


def dataset_sha256(root: Path) -> str:
    """sha256 of a dataset folder's ``dataset.json``."""
    return sha256_file(root / MANIFEST_NAME)


# --- request -------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Request:
    scheme: Scheme
    seed: int
    folds: int | None
    options: SplitOptions


def _request(
    scheme: str, seed: int, folds: int | None, tasks: Sequence[str], joints: str | Path | Sequence[str],
    window: int, stride: int, rollout: int, test_couples: int | None, test_participants: Sequence[str] | None,
    materialize: bool, std_floor: float,
) -> _Request:
    if test_participants and scheme == Scheme.couple.value:
        scheme = Scheme.explicit.value  # a test list means the explicit scheme
    try:
        sch = Scheme(scheme)
    except ValueError:
        raise SplitError(f"unknown scheme {scheme!r}; schemes: {', '.join(s.value for s in Scheme)}") from None
    if isinstance(tasks, str):
        tasks = tasks.split(",")
    tasks = list(dict.fromkeys(tasks))
    bad = [t for t in tasks if t not in TASKS]
    if bad or not tasks:
        raise SplitError(f"unknown tasks {bad}; tasks are {', '.join(TASKS)}" if bad else "no tasks asked for")
    for what, v in (("window", window), ("stride", stride), ("rollout", rollout)):
        if not isinstance(v, int) or v < 1:
            raise SplitError(f"{what} must be a positive number of frames, got {v!r}")
    if not (isinstance(std_floor, int | float) and 0 <= std_floor < 1):
        raise SplitError(f"std_floor must be in [0, 1), got {std_floor!r}")
    label, names = resolve_joints(joints)
    opts = SplitOptions(
        tasks=[t for t in TASKS if t in tasks], joint_set=label, joints=names, window=window,
        stride=stride, rollout=rollout,
        test_couples=None if sch is Scheme.explicit else test_couples,
        test_participants=sorted(test_participants) if sch is Scheme.explicit and test_participants else None,
        materialize=materialize, std_floor=float(std_floor),
    )
    return _Request(sch, int(seed), folds, opts)


def _same_request(m: SplitManifest, req: _Request, fold: int | None) -> bool:
    want_fold = SplitFold(index=fold, count=req.folds) if fold is not None and req.folds else None
    return (m.scheme == req.scheme.value and m.seed == req.seed and m.options == req.options
            and m.fold == want_fold)


# --- reading a take ------------------------------------------------------------------------
@dataclass(frozen=True)
class _TakeFeaturesAndEvents:
    """What a split reads of one take: its per-frame features, its handover events and the
    per-frame phase and handover id (not the dataset's ``TakeData``, which holds records)."""

    feats: TakeFeatures
    events: TakeEvents
    phase: np.ndarray
    handover_id: np.ndarray


def _actor(ds: Dataset, take: Take, role: str) -> tuple[str, list[str], list[int]]:
    take_id = take.take_id
    actors = [a for a in take.actors if a.role == role]
    if len(actors) != 1:
        raise SplitError(f"take {take_id}: expected one {role} actor, found {len(actors)}", path=ds.root)
    sk = ds.skeleton(take_id, actors[0].name)
    return actors[0].name, sk.joint_names, [j.parent for j in sk.joints]


def _read_take(ds: Dataset, take: Take, handovers, joints: Sequence[str]) -> _TakeFeaturesAndEvents:
    take_id, n_frames = take.take_id, take.n_frames
    pname, pjoints, pparents = _actor(ds, take, "primary")
    rname, rjoints, _ = _actor(ds, take, "robot")
    tbl = ds.arrow_frames(take_id, pname, ["positions", "rotations", "phase", "handover_id"])
    rtbl = ds.arrow_frames(take_id, rname, ["positions"])
    if tbl.num_rows != n_frames or rtbl.num_rows != n_frames:
        raise DatasetError(f"{ds.root}: take {take_id} has {n_frames} frames, its frames files "
                           f"{tbl.num_rows} (primary) and {rtbl.num_rows} (robot)", path=ds.root)
    ppath, rpath = ds.frames_file(take_id, pname), ds.frames_file(take_id, rname)
    ppos = frames_array(tbl, "positions", 3, path=ppath, joints=len(pjoints))
    prot = frames_array(tbl, "rotations", 4, path=ppath, joints=len(pjoints))
    rpos = frames_array(rtbl, "positions", 3, path=rpath, joints=len(rjoints))
    for values, path, actor, names, column in ((ppos, ppath, pname, pjoints, "positions"),
                                               (prot, ppath, pname, pjoints, "rotations"),
                                               (rpos, rpath, rname, rjoints, "positions")):
        check_finite_positions(values, path=path, take=take_id, actor=actor, joints=names, column=column)
    feats = take_features(ppos, prot, pjoints, pparents, rpos, rjoints, joints, what=f"take {take_id}")
    events = take_events(take_id, n_frames, handovers, feats)
    phase = tbl.column("phase").to_numpy(zero_copy_only=False)
    hid = tbl.column("handover_id").to_numpy(zero_copy_only=False)
    return _TakeFeaturesAndEvents(feats, events, phase, hid)


@dataclass(frozen=True)
class SideArrays:
    """Per-frame arrays of one side (rows = frames of the side's takes, in split.json order):
    ``human`` ``(N, J, 9)`` float32 world, ``robot`` ``(N, 3)`` float32 world EE, ``canon``
    ``(N, 4)`` float32 ``[o_x, 0, o_z, yaw]``, ``state`` ``(N,)`` int8, ``ranges``
    ``(takes, 2)`` int64 ``[row_start, row_stop)``. Memory maps when materialised."""

    human: np.ndarray
    robot: np.ndarray
    canon: np.ndarray
    state: np.ndarray
    ranges: np.ndarray


def read_side_arrays(ds: Dataset, manifest: SplitManifest, side: str) -> SideArrays:
    """Build a side's per-frame arrays in memory from the dataset (what materialising writes)."""
    s = manifest.side(side)
    j = len(manifest.options.joints)
    n = s.n_frames
    out = SideArrays(human=np.empty((n, j, 9), np.float32), robot=np.empty((n, 3), np.float32),
                     canon=np.empty((n, 4), np.float32), state=np.empty(n, np.int8),
                     ranges=np.array([[t.row_start, t.row_start + t.n_frames] for t in s.takes],
                                     dtype=np.int64).reshape(-1, 2))
    records = {e.take.take_id: e.take for e in ds.manifest.takes}
    handovers = ds.handovers()
    for st in s.takes:
        if st.take_id not in records:
            raise SplitError(f"take {st.take_id} of the split is not in the dataset", path=ds.root)
        td = _read_take(ds, records[st.take_id], handovers[handovers["take_id"] == st.take_id],
                        manifest.options.joints)
        r = slice(st.row_start, st.row_start + st.n_frames)
        out.human[r], out.robot[r], out.canon[r] = td.feats.human, td.feats.ee, td.feats.canon
        out.state[r] = td.events.frame_state
    return out


# --- one side ------------------------------------------------------------------------------
_WINDOW_SCHEMA = pa.schema([
    ("take_id", pa.string()), ("pair", pa.string()), ("primary_participant", pa.string()),
    ("robot_participant", pa.string()), ("activity_id", pa.string()),
    ("frame", pa.int32()), ("row", pa.int64()),
    ("trajectory", pa.bool_()), ("rot", pa.bool_()), ("timing", pa.bool_()),
    ("phase", pa.string()), ("handover_id", pa.string()), ("event", pa.int32()),
    ("state", pa.int8()), ("next_state", pa.int8()), ("timing_label", pa.uint8()),
    *[(f"next_ee_{a}", pa.float32()) for a in "xyz"],
    *[(f"rot_p_{a}", pa.float32()) for a in "xyz"],
    *[(f"rot_q_{a}", pa.float32()) for a in "xyz"],
])

_EVENT_SCHEMA = pa.schema([
    ("event", pa.int32()), ("handover_id", pa.string()), ("take_id", pa.string()),
    ("pair", pa.string()), ("activity_id", pa.string()), ("kind", pa.string()),
    ("state", pa.int8()), ("t_on", pa.int64()), ("t_tr", pa.int64()), ("t_end", pa.int64()),
    ("row_on", pa.int64()), ("transfer_source", pa.string()), ("active_hand", pa.string()),
    ("giver", pa.string()), ("receiver", pa.string()),
    *[(f"p_world_{a}", pa.float64()) for a in "xyz"],
    *[(f"q_world_{a}", pa.float64()) for a in "xyz"],
    ("rot_windows", pa.int32()),
])


def _write_parquet(table: pa.Table, path: Path) -> None:
    pq.write_table(table, path, compression="zstd", row_group_size=1 << 17)


class _SideBuilder:
    """Accumulates one side's windows, events, statistics and arrays, take after take."""

    def __init__(self, side: str, takes: list[SplitTake], opts: SplitOptions, out: Path) -> None:
        self.side = side
        self.takes = takes
        self.opts = opts
        self.out = out
        self.n_frames = sum(t.n_frames for t in takes)
        j = len(opts.joints)
        self.cols: dict[str, list[np.ndarray]] = {f.name: [] for f in _WINDOW_SCHEMA}
        self.ev: dict[str, list] = {f.name: [] for f in _EVENT_SCHEMA}
        self.arrays: dict[str, np.ndarray] = {}
        self.task_rows: dict[str, list[np.ndarray]] = {t: [] for t in opts.tasks}
        self.timing_labels: list[np.ndarray] = []
        self.rot_targets: list[np.ndarray] = []
        self.moments: dict[str, Moments] = {}
        if side == "train":
            for t in opts.tasks:
                self.moments[f"{t}.human"] = Moments((j * 3, 3))
                if t != "timing":
                    self.moments[f"{t}.robot"] = Moments((1, 3))
            if "rot" in opts.tasks:
                self.moments["rot.p"] = Moments((3,))
        if opts.materialize:
            d = out / SPLIT_ARRAYS_DIR
            d.mkdir(parents=True, exist_ok=True)
            n = self.n_frames

            def mk(path: Path, mode: str, dtype: type, shape: tuple[int, ...]) -> np.ndarray:
                if n == 0:  # an empty file cannot be memory-mapped
                    np.save(path, np.zeros(shape, dtype=dtype))
                    return np.zeros(shape, dtype=dtype)
                return np.lib.format.open_memmap(path, mode, dtype, shape)

            self.arrays = {
                "human": mk(d / side_array_file("human", side), "w+", np.float32, (n, j, 9)),
                "robot": mk(d / side_array_file("robot", side), "w+", np.float32, (n, 3)),
                "canon": mk(d / side_array_file("canon", side), "w+", np.float32, (n, 4)),
                "state": mk(d / side_array_file("state", side), "w+", np.int8, (n,)),
            }
        self.n_events = 0

    def add(self, st: SplitTake, td: _TakeFeaturesAndEvents) -> None:
        o = self.opts
        f = td.feats
        n = st.n_frames
        r0 = st.row_start
        if self.arrays:
            self.arrays["human"][r0:r0 + n] = f.human
            self.arrays["robot"][r0:r0 + n] = f.ee
            self.arrays["canon"][r0:r0 + n] = f.canon
            self.arrays["state"][r0:r0 + n] = td.events.frame_state
        ev = td.events
        win = take_windows(n, ev, o.tasks, window=o.window, stride=o.stride, rollout=o.rollout)
        t_o = win.frame
        lab = window_labels(t_o, f, ev)
        w = len(t_o)
        c = self.cols
        for key, val in (("take_id", st.take_id), ("pair", st.pair), ("activity_id", st.activity_id),
                         ("primary_participant", st.primary_participant),
                         ("robot_participant", st.robot_participant)):
            c[key].append(np.full(w, val, dtype=object))
        c["frame"].append(t_o.astype(np.int32))
        c["row"].append(t_o + r0)
        for t in TASKS:
            c[t].append(win.flags[t])
        c["phase"].append(td.phase[t_o])
        c["handover_id"].append(td.handover_id[t_o])
        c["event"].append(np.where(lab["event"] >= 0, lab["event"] + self.n_events, -1).astype(np.int32))
        for key in ("state", "next_state", "timing_label"):
            c[key].append(lab[key])
        for key in ("next_ee", "rot_p", "rot_q"):
            for k, a in enumerate("xyz"):
                c[f"{key}_{a}"].append(lab[key][:, k].astype(np.float32))
        for t in o.tasks:
            self.task_rows[t].append(t_o[win.flags[t]] + r0)
        if "timing" in o.tasks:
            self.timing_labels.append(lab["timing_label"][win.flags["timing"]])
        rot_sel = win.flags["rot"]
        if "rot" in o.tasks:
            self.rot_targets.append(np.concatenate([lab["rot_p"][rot_sel], lab["rot_q"][rot_sel]], axis=1))
        self._add_events(st, ev, lab["event"][rot_sel])
        if self.moments:
            self._add_moments(f, t_o, win.flags, lab)

    def _add_events(self, st: SplitTake, ev: TakeEvents, rot_event: np.ndarray) -> None:
        e = len(ev.t_on)
        counts = np.bincount(rot_event, minlength=e) if e else np.zeros(0, dtype=np.int64)
        v = self.ev
        for k in range(e):
            giver, receiver = ("robot", "primary") if ev.state[k] == 1 else ("primary", "robot")
            row = {
                "event": self.n_events + k, "handover_id": ev.handover_id[k], "take_id": st.take_id,
                "pair": st.pair, "activity_id": st.activity_id, "kind": ev.kind[k],
                "state": int(ev.state[k]), "t_on": int(ev.t_on[k]), "t_tr": int(ev.t_tr[k]),
                "t_end": int(ev.t_end[k]), "row_on": st.row_start + int(ev.t_on[k]),
                "transfer_source": ev.transfer_source[k], "active_hand": ev.active_hand[k],
                "giver": giver, "receiver": receiver, "rot_windows": int(counts[k]),
            }
            for i, a in enumerate("xyz"):
                row[f"p_world_{a}"] = float(ev.p_world[k, i])
                row[f"q_world_{a}"] = float(ev.q_world[k, i])
            for key, val in row.items():
                v[key].append(val)
        self.n_events += e

    def _add_moments(self, f: TakeFeatures, t_o: np.ndarray, flags: dict[str, np.ndarray], lab: dict) -> None:
        o = self.opts
        n, j = f.human.shape[:2]
        human = WindowMoments(f.human.reshape(n, j * 3, 3), np.tile([True, False, False], j))
        robot = WindowMoments(f.ee[:, None, :], [True])
        canon = f.canon.astype(np.float64)
        for t in o.tasks:
            rows = t_o[flags[t]]
            if not len(rows):
                continue
            a, b = window_frames(t, rows, o.window)
            origin, yaw = canon[rows, :3], canon[rows, 3]
            self.moments[f"{t}.human"].add(*human(a, b, origin, yaw))
            if t != "timing":
                self.moments[f"{t}.robot"].add(*robot(a, b, origin, yaw))
        if "rot" in o.tasks:
            self.moments["rot.p"].add(*sample_moments(lab["rot_p"][flags["rot"]]))

    def finish(self) -> dict[str, int]:
        """Write the side's tables and per-task arrays; returns the window count per task."""
        cols = {}
        for fld in _WINDOW_SCHEMA:
            parts = self.cols[fld.name]
            arr = np.concatenate(parts) if parts else np.zeros(0, dtype=object)
            cols[fld.name] = pa.array(arr, type=fld.type, from_pandas=True)
        _write_parquet(pa.Table.from_pydict(cols, schema=_WINDOW_SCHEMA), self.out / windows_file(self.side))
        _write_parquet(pa.Table.from_pydict(self.ev, schema=_EVENT_SCHEMA), self.out / events_file(self.side))
        counts: dict[str, int] = {}
        for t in self.opts.tasks:
            rows = np.concatenate(self.task_rows[t]) if self.task_rows[t] else np.zeros(0, dtype=np.int64)
            counts[t] = len(rows)
            if self.opts.materialize:
                d = self.out / SPLIT_ARRAYS_DIR
                np.save(d / task_array_file(t, self.side, "index"), rows.astype(np.int64))
                if t == "timing":
                    np.save(d / task_array_file("timing", self.side, "label"), _cat(self.timing_labels, np.uint8, (0,)))
                if t == "rot":
                    np.save(d / task_array_file("rot", self.side, "target"), _cat(self.rot_targets, np.float32, (0, 6)))
        if self.arrays:
            for a in self.arrays.values():
                if isinstance(a, np.memmap):
                    a.flush()
            self.arrays = {}
            ranges = np.array([[t.row_start, t.row_start + t.n_frames] for t in self.takes], dtype=np.int64)
            np.save(self.out / SPLIT_ARRAYS_DIR / side_array_file("ranges", self.side), ranges.reshape(-1, 2))
        return counts


def _cat(parts: list[np.ndarray], dtype: type, empty: tuple[int, ...]) -> np.ndarray:
    return np.concatenate(parts).astype(dtype) if parts else np.zeros(empty, dtype=dtype)


# --- norm.json and columns.json ------------------------------------------------------------
_FRAMES_TEXT = {
    "trajectory": "frames t-T .. t+T-1 (past and future) of every training trajectory window, canonical at t-1",
    "rot": "frames tau-T+1 .. tau of every training rot window, canonical at tau",
    "timing": "frames tau-T+1 .. tau of every training timing window, canonical at tau",
}


def _norm_file(moments: dict[str, Moments], opts: SplitOptions) -> NormFile:
    j = len(opts.joints)
    floor = opts.std_floor
    groups = {}
    for key, m in moments.items():
        task, what = key.split(".")
        mean: list[float] | list[list[float]]
        std: list[float] | list[list[float]]
        if what == "human":
            shape, mean, std = [j, 9], m.mean.reshape(j, 9).tolist(), m.std(floor).reshape(j, 9).tolist()
        else:
            shape, mean, std = [3], m.mean.reshape(3).tolist(), m.std(floor).reshape(3).tolist()
        text = ("the region-of-transfer point p of every training rot window, canonical at tau"
                if what == "p" else _FRAMES_TEXT[task])
        groups[key] = NormGroup(shape=shape, count=m.count, mean=mean, std=std, frames=text)
    return NormFile(std_floor=floor, joints=list(opts.joints), features=list(HUMAN_FEATURES), groups=groups)


def _human_columns(joints: Sequence[str]) -> list[Column]:
    out = []
    for j, name in enumerate(joints):
        for c, feat in enumerate(HUMAN_FEATURES):
            q, ax = ("position", feat[-1]) if feat.startswith("pos") else ("rot6d", feat)
            out.append(Column(index=9 * j + c, joint=name, quantity=q, axis=ax))
    return out


def _column_map(opts: SplitOptions) -> ColumnMap:
    j = len(opts.joints)
    ee = [Column(index=k, joint=opts.ee_joint, quantity="position", axis=a) for k, a in enumerate("xyz")]
    specs = []
    for side in SIDES:
        specs += [
            ArraySpec(path=side_array_file("human", side), dtype="float32", shape=["rows", j, 9], frame="world",
                      description="primary user per frame: joint position (m) and rot6d (cols01_colmajor) "
                                  "of the global orientation; flat index 9*j + c",
                      columns=_human_columns(opts.joints)),
            ArraySpec(path=side_array_file("robot", side), dtype="float32", shape=["rows", 3], frame="world",
                      description="robot participant's end effector (RightHand) per frame, m", columns=ee),
            ArraySpec(path=side_array_file("canon", side), dtype="float32", shape=["rows", 4], frame="world",
                      description="canonical frame per frame: origin (Hips on the ground plane, m) and yaw "
                                  "(rad); p' = R_y(yaw)^T (p - origin)",
                      columns=[*(Column(index=k, joint="Hips", quantity="origin", axis=a)
                                 for k, a in enumerate("xyz")),
                               Column(index=3, joint="Hips", quantity="yaw", axis="y")]),
            ArraySpec(path=side_array_file("state", side), dtype="int8", shape=["rows"], frame="none",
                      description="handover state per frame: 0 idle, 1 handing in, 2 taking away"),
            ArraySpec(path=side_array_file("ranges", side), dtype="int64", shape=["takes", 2], frame="none",
                      description="[row_start, row_stop) of each take of split.json's side, in order"),
        ]
        for t in opts.tasks:
            specs.append(ArraySpec(
                path=task_array_file(t, side, "index"), dtype="int64", shape=["windows"], frame="none",
                description=f"row of each {t} window's last observed frame (its canonical frame) in the "
                            "per-frame arrays; batch index i is entry i",
            ))
        if "timing" in opts.tasks:
            specs.append(ArraySpec(path=task_array_file("timing", side, "label"), dtype="uint8", shape=["windows"],
                                   frame="none", description="1 iff tau is in [t_on, t_tr] of an event"))
        if "rot" in opts.tasks:
            specs.append(ArraySpec(
                path=task_array_file("rot", side, "target"), dtype="float32", shape=["windows", 6], frame="canonical",
                description="region of transfer of the window's event: p (palm midpoint, m), q (unit giver->"
                            "receiver), canonical at tau, not normalised",
                columns=[*(Column(index=k, quantity="rot_p", axis=a) for k, a in enumerate("xyz")),
                         *(Column(index=3 + k, quantity="rot_q", axis=a) for k, a in enumerate("xyz"))],
            ))
    return ColumnMap(arrays=specs)


def _json(model: BaseModel) -> str:
    return json.dumps(model.model_dump(mode="json"), indent=2, sort_keys=True, allow_nan=False) + "\n"


# --- one split -----------------------------------------------------------------------------
def _side_record(takes_df, ids: Sequence[str]) -> tuple[SplitSide, list[SplitTake]]:
    rows = takes_df.set_index("take_id").loc[list(ids)] if len(ids) else takes_df.iloc[:0].set_index("take_id")
    takes, r = [], 0
    for tid, t in rows.iterrows():
        takes.append(SplitTake(
            take_id=str(tid), pair=str(t["pair"]),
            activity_id=(None if t["activity_id"] is None or t["activity_id"] != t["activity_id"]
                         else str(t["activity_id"])),
            primary_participant=str(t["primary_participant"]), robot_participant=str(t["robot_participant"]),
            n_frames=int(t["n_frames"]), row_start=r,
        ))
        r += int(t["n_frames"])
    people = sorted({p for t in takes for p in (t.primary_participant, t.robot_participant)})
    sub = takes_df[takes_df["take_id"].isin(list(ids))]
    couples = [list(c) for c in couples_of(sub)] if len(sub) else []
    side = SplitSide(participants=people, couples=couples, pairings=sorted({t.pair for t in takes}),
                     takes=takes, n_frames=r, windows={}, events=0)
    return side, takes


def balance_warnings(sides: dict[str, SplitSide], takes_df, assign: SideAssignment) -> list[str]:
    """Warnings for a split a study would not want: a task with more test windows than
    training ones, and an activity on one side only (a model then never trains on it, or is
    never tested on it)."""
    out = []
    train, test = sides["train"].windows, sides["test"].windows
    for t in train:
        if test.get(t, 0) > train[t]:
            out.append(f"warning: more {t} windows in test than in train ({test[t]} against {train[t]}); "
                       "hold out fewer couples")
    acts = {side: set(takes_df.loc[takes_df["take_id"].isin(list(ids)), "activity_id"].dropna().astype(str))
            for side, ids in (("train", assign.train), ("test", assign.test))}
    for side, other in (("train", "test"), ("test", "train")):
        missing = sorted(acts[other] - acts[side])
        if missing:
            out.append(f"warning: {side} has no take of {', '.join(missing)}, which {other} has")
    return out


def _build_one(
    ds: Dataset, takes_df, handovers, assign: SideAssignment, req: _Request, name: str,
    fold: int | None, out: Path, sha: str, progress: Progress | None, done: list[int], total: int,
    cache: dict[str, _TakeFeaturesAndEvents] | None,
) -> SplitManifest:
    opts = req.options
    out.mkdir(parents=True, exist_ok=True)
    by_take = {tid: g for tid, g in handovers.groupby("take_id", sort=False)}
    records = {e.take.take_id: e.take for e in ds.manifest.takes}
    empty = handovers.iloc[:0]
    sides: dict[str, SplitSide] = {}
    moments: dict[str, Moments] = {}
    for side, ids in (("train", assign.train), ("test", assign.test)):
        rec, takes = _side_record(takes_df, ids)
        b = _SideBuilder(side, takes, opts, out)
        for st in takes:
            td = cache.get(st.take_id) if cache is not None else None
            if td is None:
                td = _read_take(ds, records[st.take_id], by_take.get(st.take_id, empty), opts.joints)
                if cache is not None:
                    cache[st.take_id] = td
            b.add(st, td)
            done[0] += 1
            if progress is not None:
                progress(done[0], total, f"{side} {st.take_id}")
        counts = b.finish()
        sides[side] = rec.model_copy(update={"windows": counts, "events": b.n_events})
        if side == "train":
            moments = b.moments
    atomic_write_text(out / NORM_JSON, _json(_norm_file(moments, opts)))
    notes = []
    for side in SIDES:
        for t in opts.tasks:
            if sides[side].windows[t] == 0:
                notes.append(f"{side}: no {t} windows (no take is long enough, or no event has an approach)")
    notes += balance_warnings(sides, takes_df, assign)
    if opts.materialize:
        atomic_write_text(out / SPLIT_ARRAYS_DIR / COLUMNS_JSON, _json(_column_map(opts)))
    files = []
    for p in sorted(out.rglob("*")):
        if p.is_file() and p.name != SPLIT_JSON:
            files.append(SplitFile(path=p.relative_to(out).as_posix(), sha256=sha256_file(p), size=p.stat().st_size))
    excl_pairs = sorted(set(takes_df.loc[takes_df["take_id"].isin(list(assign.excluded)), "pair"]))
    manifest = SplitManifest(
        tool_version=__version__, name=name, scheme=req.scheme.value, seed=req.seed,
        fold=SplitFold(index=fold, count=req.folds) if fold is not None and req.folds else None,
        dataset=DatasetRef(manifest_sha256=sha, schema_version=ds.manifest.schema_version,
                           takes=len(ds.manifest.takes)),
        options=opts, train=sides["train"], test=sides["test"],
        excluded=ExcludedSide(pairings=excl_pairs, takes=list(assign.excluded)),
        files=files, notes=notes,
    )
    atomic_write_text(out / SPLIT_JSON, _json(manifest))
    return manifest


# --- reuse and replacement -----------------------------------------------------------------
def _existing(target: Path) -> list[tuple[Path, SplitManifest]] | None:
    """The manifests of an existing split folder (one, or one per fold), or None if the folder
    is not a split."""
    if (target / SPLIT_JSON).is_file():
        return [(target, read_split_manifest(target / SPLIT_JSON))]
    folds = sorted(target.glob(f"{SPLIT_FOLD_GLOB}/{SPLIT_JSON}"))
    if folds:
        return [(p.parent, read_split_manifest(p)) for p in folds]
    return None


def _check_reuse(target: Path, req: _Request, sha: str, force: bool) -> list[tuple[Path, SplitManifest]] | None:
    if not target.exists():
        return None
    if not target.is_dir():
        raise OutputExistsError(f"{target}: exists and is not a split folder", path=target)
    if force:
        return None
    found = _existing(target)
    if found is None:
        raise OutputExistsError(f"{target}: exists and is not a split; it is replaced only when asked", path=target)
    n = req.folds or 1
    same = len(found) == n and all(
        _same_request(m, req, i if req.folds else None) for i, (_, m) in enumerate(found)
    )
    if not same:
        raise OutputExistsError(f"{target}: a split of this name exists with other options; it is replaced "
                                "only when asked", path=target)
    for p, m in found:
        if m.dataset.manifest_sha256 != sha:
            raise StaleSplitError(p / SPLIT_JSON, m.dataset.manifest_sha256, sha)
    for p, m in found:
        try:
            check_split_files(p, m)
        except SplitError as e:  # ours, same options, same dataset: made again, the same bytes
            log.warning("the split there is damaged (%s); making it again", e)
            return None
    return found


# --- public --------------------------------------------------------------------------------
def make_split(
    dataset: str | Path | Dataset,
    name: str,
    *,
    scheme: str = "couple",
    seed: int = 0,
    test_couples: int | None = None,
    test_participants: Sequence[str] | None = None,
    folds: int | None = None,
    tasks: Sequence[str] = TASKS,
    joints: str | Path | Sequence[str] = "body",
    window: int = 25,
    stride: int = 1,
    rollout: int = 10,
    materialize: bool = False,
    std_floor: float = DEFAULT_STD_FLOOR,
    force: bool = False,
    root: str | Path | None = None,
    progress: Progress | None = None,
) -> MadeSplit:
    """Make the split ``name`` of a converted dataset into ``root/name`` (default
    ``<dataset>/splits/<name>``); see the module docstring and ``docs/split.md``.

    ``scheme``: ``couple`` (``test_couples`` whole couples held out), ``paper`` (one pairing of
    each of ``test_couples`` couples in test, the reversed pairings unused) or ``explicit``
    (``test_participants``; giving them implies it). ``folds``: leave-k-couples-out folds
    written to ``fold-<i>/``. ``tasks``: any of ``trajectory``, ``rot``, ``timing``. ``joints``:
    ``body`` (29), ``all`` (69), a joints file or a list. ``window`` T, ``stride``, ``rollout`` l
    in frames. ``materialize``: also write the per-frame arrays. ``std_floor``: a feature whose
    training std is below it is not scaled (std stored as 1). ``progress(done, total, what)``
    after every take.

    An existing split of the same name made with the same options from the same
    ``dataset.json`` is reused (nothing is written); with other options it raises
    ``OutputExistsError``, and from a changed ``dataset.json`` ``StaleSplitError``, unless
    ``force``. Raises ``SplitError`` for bad options, too few couples, unknown participants,
    takes without annotations or a window longer than every take; ``SplitLeakageError`` for an
    explicit list that splits a couple; ``DatasetError`` for a dataset that
    :func:`hands_data.store.checks.check_dataset` refuses, or a take whose frames hold a value
    that is not finite (naming the file, take, actor, frame and joint);
    ``DatasetLockedError`` while a writer holds the dataset. A failed split leaves nothing
    behind (no temporary folder, no ``splits/`` folder it made).
    """
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise SplitError(f"split name {name!r}: use letters, digits, '_', '-' and '.', not starting with '.', "
                         "at most 100 characters")
    req = _request(scheme, seed, folds, tasks, joints, window, stride, rollout, test_couples,
                   test_participants, materialize, std_floor)
    dataset_root = dataset.root if isinstance(dataset, Dataset) else Path(dataset)
    if not (dataset_root / MANIFEST_NAME).is_file():  # before a lock would make its folder
        raise DatasetError(f"{dataset_root}: no {MANIFEST_NAME}; not a converted dataset", path=dataset_root)
    splits_root = Path(root) if root is not None else dataset_root / SPLITS_DIR
    target = splits_root / name
    with _dataset_held(dataset_root, splits_root) as ds:
        takes_df = _checked_takes(ds, req)
        if req.options.test_couples is None and req.scheme is not Scheme.explicit:  # the default: by size
            k = default_test_couples(len(couples_of(takes_df)))
            req = replace(req, options=req.options.model_copy(update={"test_couples": k}))
        if req.folds is not None:
            assigns = fold_assignments(takes_df, req.scheme, folds=req.folds, seed=req.seed)
        else:
            assigns = [assign_sides(takes_df, req.scheme, seed=req.seed, test_couples=req.options.test_couples,
                                    test_participants=test_participants)]
        return _make(ds, name, req, assigns, takes_df, splits_root, target, force, progress)


def _checked_takes(ds: Dataset, req: _Request):  # the takes table (pandas)
    """The takes table, when the dataset can be split with ``req``: Y up, takes with
    annotations, one long enough for each task's window; else ``SplitError``."""
    up = ds.manifest.conventions.get("up_axis", "Y")
    if up.upper() != "Y":
        raise SplitError(f"the dataset's up axis is {up!r}; the canonical frame expects Y up", path=ds.root)
    takes_df = ds.takes()
    if not len(takes_df):
        raise SplitError("the dataset has no takes", path=ds.root)
    no_ann = takes_df.loc[~takes_df["has_annotations"].astype(bool), "take_id"].tolist()
    if no_ann:
        raise SplitError(
            f"{len(no_ann)} of {len(takes_df)} takes have no handover annotations ({', '.join(no_ann[:5])}"
            f"{'…' if len(no_ann) > 5 else ''}); the labels need them", path=ds.root,
        )
    longest = int(takes_df["n_frames"].max())
    opts = req.options
    need = {"timing": opts.window, "rot": opts.window, "trajectory": 2 * opts.window + opts.rollout - 1}
    for t in opts.tasks:
        if need[t] > longest:
            raise SplitError(
                f"a {t} window needs {need[t]} frames (window {opts.window}"
                f"{f', rollout {opts.rollout}' if t == 'trajectory' else ''}); the longest take has {longest}",
                path=ds.root,
            )
    return takes_df


@contextmanager
def _dataset_held(dataset_root: Path, splits_root: Path) -> Iterator[Dataset]:
    """The dataset, opened and checked (``check_dataset``) under a lock held for the block: a
    split written into its dataset's folder holds the dataset's writer lock (no convert or
    merge changes the frames it reads, and no two splits write at once); one written
    elsewhere holds a reader's shared lock. Either is refused while a writer holds the
    dataset."""
    if is_inside(splits_root, dataset_root):
        with writer_lock(dataset_root, "split"):
            _remove_leftovers(splits_root)
            ds = open_dataset(dataset_root)
            check_dataset(ds)
            yield ds
        return
    with reading_dataset(dataset_root, "split") as ds:
        yield ds


def _remove_leftovers(splits_root: Path) -> None:
    """The half-made and replaced folders a killed split left (the lock is held: no split is
    being written now)."""
    if not splits_root.is_dir():
        return
    for p in splits_root.iterdir():
        if p.name.startswith(".") and (".partial-" in p.name or ".old-" in p.name) \
                and p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)


def _remove_made(tmp: Path | None, made_root: Path | None) -> None:
    """Remove what a failed split made: its temporary folder, and the splits folder when it
    made it and nothing else is in it now."""
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    if made_root is not None:
        try:
            made_root.rmdir()  # only when empty
        except OSError:
            pass


def _make(ds: Dataset, name: str, req: _Request, assigns: list, takes_df,
          splits_root: Path, target: Path, force: bool, progress: Progress | None) -> MadeSplit:
    sha = ds.manifest_sha256  # of the dataset.json read (under the lock)
    found = _check_reuse(target, req, sha, force)
    if found is not None:
        return MadeSplit(path=target, splits=[p for p, _ in found], reused=True, manifests=[m for _, m in found])
    handovers = ds.handovers()
    made_root = not splits_root.exists()
    try:
        tmp = temp_folder(splits_root, f".{name}.partial-")
    except OSError as e:
        if made_root:
            _remove_made(None, splits_root)
        raise OutputExistsError(f"{splits_root}: cannot be written ({e.strerror or e})", path=splits_root) from None
    try:
        total = sum(len(a.train) + len(a.test) for a in assigns)
        done = [0]
        cache: dict[str, _TakeFeaturesAndEvents] | None = {} if len(assigns) > 1 else None
        manifests, rel = [], []
        for i, a in enumerate(assigns):
            sub = split_fold_dir(i) if req.folds else ""
            manifests.append(_build_one(ds, takes_df, handovers, a, req, name, i if req.folds else None,
                                        tmp / sub if sub else tmp, sha, progress, done, total, cache))
            rel.append(sub)
        now = dataset_sha256(ds.root)
        if now != sha:  # written elsewhere, and a convert ran meanwhile
            raise StaleSplitError(target / SPLIT_JSON, sha, now)
        replace_folder(tmp, target)
    except ValidationError as e:  # a record the values of the dataset make invalid
        _remove_made(tmp, splits_root if made_root else None)
        raise SplitError(f"split {name}: {e.title} would be invalid: {validation_summary(e)}; the dataset's "
                         "values cannot be split", path=ds.root) from None
    except BaseException:
        _remove_made(tmp, splits_root if made_root else None)
        raise
    return MadeSplit(path=target, splits=[target / r if r else target for r in rel], manifests=manifests)
