"""Reading a split back: ``open_split`` and the batch function the reference models train on.

>>> sp = open_split("OUT/splits/main")
>>> sp.windows("train", "timing")              # one row per timing window (pandas)
>>> b = sp.batch("trajectory", "train", np.arange(64))
>>> b["past_human"].shape                       # (64, T, J, 9), canonical, z-scored float32

``docs/split.md`` lists every key, shape, frame and normalisation group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
from numpy.typing import ArrayLike, NDArray

from hands_data.atomic import sha256_file
from hands_data.errors import SplitError, StaleSplitError
from hands_data.split.check import check_split
from hands_data.split.features import canonicalize_human, to_canonical_points, to_canonical_vectors
from hands_data.split.make import SideArrays, read_side_arrays
from hands_data.split.manifest import (
    NormFile,
    SplitManifest,
    check_side_rows,
    check_split_files,
    read_norm_file,
    read_split_manifest,
)
from hands_data.store.dataset import MANIFEST_NAME, Dataset, open_dataset
from hands_data.store.layout import (
    NORM_JSON,
    SPLIT_ARRAYS_DIR,
    SPLIT_FOLD_GLOB,
    SPLIT_JSON,
    events_file,
    side_array_file,
    split_fold_index,
    task_array_file,
    windows_file,
)

__all__ = ["Split", "open_split", "open_folds", "check_split_rows"]

_SIDES = ("train", "test")


def _load_npy(path: Path) -> NDArray:
    """A split's ``.npy`` array, memory-mapped; ``SplitError`` naming it when it is not one."""
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SplitError(f"not a readable .npy array ({e}); make the split again with --force", path=path) from None


def _find_dataset(split_dir: Path, manifest: SplitManifest) -> Path | None:
    up = 3 if manifest.fold is not None else 2
    p = split_dir.resolve().parents[up - 1] if len(split_dir.resolve().parents) >= up else None
    return p if p is not None and (p / MANIFEST_NAME).is_file() else None


class Split:
    """An opened split (see :func:`open_split`)."""

    def __init__(self, path: Path, manifest: SplitManifest, norm: NormFile, dataset: Path | None) -> None:
        self.path = path
        self.manifest = manifest
        self.norm = norm
        self.dataset_path = dataset
        self._arrays: dict[str, SideArrays] = {}
        self._windows: dict[str, pd.DataFrame] = {}
        self._rows: dict[tuple[str, str], NDArray[np.int64]] = {}
        self._ev: dict[str, tuple[NDArray, NDArray, NDArray, NDArray]] = {}

    def __repr__(self) -> str:
        m = self.manifest
        return (f"Split({str(self.path)!r}, scheme={m.scheme}, test={m.test.participants}, "
                f"windows train={m.train.windows} test={m.test.windows})")

    # --- tables ----------------------------------------------------------------------------
    def _side(self, side: str) -> str:
        if side not in _SIDES:
            raise SplitError(f"side must be 'train' or 'test', got {side!r}", path=self.path)
        return side

    def _task(self, task: str) -> str:
        if task not in self.manifest.options.tasks:
            raise SplitError(f"task {task!r} is not in this split; it has {self.manifest.options.tasks}",
                             path=self.path)
        return task

    def windows(self, side: str, task: str | None = None) -> pd.DataFrame:
        """The window table of a side; with ``task``, only that task's windows, in order, with
        a fresh index: row ``i`` is batch index ``i``."""
        side = self._side(side)
        if side not in self._windows:
            self._windows[side] = self._parquet(windows_file(side))
        df = self._windows[side]
        if task is None:
            return df
        return df[df[self._task(task)].to_numpy()].reset_index(drop=True)

    def events(self, side: str) -> pd.DataFrame:
        """One row per handover event of a side (``t_on``, ``t_tr``, ``t_end`` exclusive, kind,
        state, region of transfer in the world)."""
        return self._parquet(events_file(self._side(side)))

    def _parquet(self, name: str) -> pd.DataFrame:
        p = self.path / name
        try:
            return pq.read_table(p).to_pandas()
        except FileNotFoundError:
            raise SplitError("missing; the split is incomplete", path=p) from None
        except OSError as e:
            raise SplitError(f"not a readable Parquet file ({e})", path=p) from None

    def task_rows(self, task: str, side: str) -> NDArray[np.int64]:
        """``(W,)`` int64: the row (in the side's per-frame arrays) of each window's last
        observed frame; batch index ``i`` is window ``i``."""
        key = (self._task(task), self._side(side))
        if key not in self._rows:
            p = self.path / SPLIT_ARRAYS_DIR / task_array_file(task, side, "index")
            if p.is_file():
                self._rows[key] = _load_npy(p)
            else:
                self._rows[key] = self.windows(side, task)["row"].to_numpy(dtype=np.int64)
        return self._rows[key]

    # --- arrays ----------------------------------------------------------------------------
    def arrays(self, side: str) -> SideArrays:
        """The side's per-frame arrays: memory maps of ``arrays/*.npy`` when the split was
        materialised; otherwise built in memory from the dataset the split sits in (a few
        seconds), or ``SplitError`` when there is none, or when the side's takes do not lie
        end to end in its rows (``check_side_rows``) or the materialised arrays have other
        shapes than ``split.json`` gives them."""
        side = self._side(side)
        if side not in self._arrays:
            check_side_rows(self.path / SPLIT_JSON, self.manifest, side)
            d = self.path / SPLIT_ARRAYS_DIR
            if (d / side_array_file("human", side)).is_file():
                load = {k: _load_npy(d / side_array_file(k, side))
                        for k in ("human", "robot", "canon", "state", "ranges")}
                _check_arrays(d, side, self.manifest, load)
                self._arrays[side] = SideArrays(**load)
            else:
                self._arrays[side] = self._build_arrays(side)
        return self._arrays[side]

    def _build_arrays(self, side: str) -> SideArrays:
        if self.dataset_path is None:
            raise SplitError("was not materialised and its dataset is not beside it; make it with "
                             "materialize or open it with dataset=", path=self.path)
        return read_side_arrays(open_dataset(self.dataset_path), self.manifest, side)

    # --- normalisation ---------------------------------------------------------------------
    def stats(self, group: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean, std)`` float64 of a ``norm.json`` group (``trajectory.human`` ``(J, 9)``,
        ``trajectory.robot`` ``(3,)``, ``rot.human``, ``rot.robot``, ``rot.p``,
        ``timing.human``)."""
        try:
            g = self.norm.groups[group]
        except KeyError:
            raise SplitError(f"no normalisation group {group!r}; groups: {sorted(self.norm.groups)}",
                             path=self.path / NORM_JSON) from None
        return np.asarray(g.mean, dtype=np.float64), np.asarray(g.std, dtype=np.float64)

    def normalize(self, group: str, x: ArrayLike) -> NDArray[np.float32]:
        """``(x - mean) / std`` with a group's statistics (broadcast over leading axes),
        computed in float64, returned as float32."""
        mean, std = self.stats(group)
        return ((np.asarray(x, dtype=np.float64) - mean) / std).astype(np.float32)

    def denormalize(self, group: str, x: ArrayLike) -> NDArray[np.float32]:
        """``x * std + mean``: a z-scored prediction back to metres (still canonical)."""
        mean, std = self.stats(group)
        return (np.asarray(x, dtype=np.float64) * std + mean).astype(np.float32)

    # --- batches ---------------------------------------------------------------------------
    def batch(self, task: str, side: str, idx: ArrayLike, *, rollout: int = 0,
              canonical: bool = True, normalize: bool = True) -> dict[str, NDArray]:
        """A batch of windows ``idx`` (indices into the task's windows, ``(B,)``).

        ``rollout=k`` (trajectory only, ``0 <= k < l``) gives the samples at ``t0 + k`` for the
        windows' start frames ``t0``, each in its own canonical frame at ``t0 + k - 1``.
        ``canonical=False`` keeps world coordinates (then ``normalize`` must be False);
        ``normalize=False`` gives canonical metres. Keys, shapes and frames: ``docs/split.md``.
        """
        rows0 = self.task_rows(task, side)
        i = np.asarray(idx, dtype=np.int64).reshape(-1)
        if len(i) and (i.min() < -len(rows0) or i.max() >= len(rows0)):
            raise IndexError(f"{task} {side}: window index out of range 0..{len(rows0) - 1}")
        if rollout and task != "trajectory":
            raise SplitError(f"rollout is for the trajectory task, not {task}", path=self.path)
        if not 0 <= rollout < self.manifest.options.rollout:
            raise SplitError(f"rollout must be 0..{self.manifest.options.rollout - 1} (the split's l), got {rollout}",
                             path=self.path)
        return self._batch(task, side, np.asarray(rows0[i], dtype=np.int64) + rollout, canonical, normalize,
                           checked=True)

    def batch_at(self, task: str, side: str, rows: ArrayLike, *, canonical: bool = True,
                 normalize: bool = True) -> dict[str, NDArray]:
        """Like :meth:`batch` for any last observed frames ``rows`` (rows of the side's
        per-frame arrays: ``row_start`` of the take + frame), e.g. an event's frames for an
        evaluation rollout. Raises ``SplitError`` when a window would leave its take."""
        return self._batch(self._task(task), self._side(side), np.asarray(rows, dtype=np.int64).reshape(-1),
                           canonical, normalize, checked=False)

    def _batch(self, task: str, side: str, rows: NDArray[np.int64], canonical: bool, normalize: bool,
               *, checked: bool) -> dict[str, NDArray]:
        if normalize and not canonical:
            raise SplitError("normalised batches are canonical; ask for canonical=True or normalize=False",
                             path=self.path)
        arr = self.arrays(side)
        t = self.manifest.options.window
        lo = -t + 1
        hi = t + 1 if task == "trajectory" else 1
        if not checked:
            self._check_inside(arr, rows, lo, hi, task)
        frames = rows[:, None] + np.arange(lo, hi)[None, :]  # (B, span)
        canon = np.asarray(arr.canon[rows], dtype=np.float64)
        origin, yaw = canon[:, :3], canon[:, 3]
        human = np.asarray(arr.human[frames])  # (B, span, J, 9)
        if canonical:
            human = canonicalize_human(human, origin[:, None], yaw[:, None])
        out: dict[str, NDArray] = {}
        if task != "timing":
            # float64 metres, float32 once normalized
            robot: NDArray[np.floating] = np.asarray(arr.robot[frames], dtype=np.float64)
            if canonical:
                robot = to_canonical_points(robot, origin[:, None], yaw[:, None])
        g = task
        if normalize:
            human = self.normalize(f"{g}.human", human)
            if task != "timing":
                robot = self.normalize(f"{g}.robot", robot)
        human = human.astype(np.float32)
        if task == "trajectory":
            robot = robot.astype(np.float32)
            st = np.asarray(arr.state[rows + 1], dtype=np.int64)
            out.update(
                past_human=human[:, :t], past_robot=robot[:, :t], future_human=human[:, t:],
                future_robot=robot[:, t:], target=robot[:, t].copy(), state=st,
                state_onehot=np.eye(3, dtype=np.float32)[st],
            )
        elif task == "rot":
            out.update(human=human, robot=robot.astype(np.float32), **self._rot_targets(side, rows, canon, normalize))
        else:
            out.update(human=human, label=self._timing_labels(side, rows))
        ranges = np.asarray(arr.ranges)
        take = np.searchsorted(ranges[:, 0], rows, side="right") - 1
        out.update(origin=origin.astype(np.float32), yaw=yaw.astype(np.float32), row=rows.copy(),
                   take=take.astype(np.int64),
                   frame=rows - ranges[take, 0] + (1 if task == "trajectory" else 0))
        return out

    @staticmethod
    def _check_inside(arr: SideArrays, rows: NDArray[np.int64], lo: int, hi: int, task: str) -> None:
        r = np.asarray(arr.ranges)
        k = np.searchsorted(r[:, 0], rows, side="right") - 1
        ok = (k >= 0) & (rows + lo >= r[np.maximum(k, 0), 0]) & (rows + hi <= r[np.maximum(k, 0), 1])
        if not ok.all():
            bad = int(rows[~ok][0])
            raise SplitError(f"a {task} window at row {bad} would leave its take (it reads rows "
                             f"{bad + lo}..{bad + hi - 1})")

    def _side_events(self, side: str) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        if side not in self._ev:
            ev = self.events(side)
            on = ev["row_on"].to_numpy(dtype=np.int64)
            tr = on + (ev["t_tr"] - ev["t_on"]).to_numpy(dtype=np.int64)
            end = on + (ev["t_end"] - ev["t_on"]).to_numpy(dtype=np.int64)
            pq_ = ev[[f"p_world_{a}" for a in "xyz"] + [f"q_world_{a}" for a in "xyz"]].to_numpy(dtype=np.float64)
            self._ev[side] = (on, tr, end, pq_)
        return self._ev[side]

    def _event_of(self, side: str, rows: NDArray[np.int64]) -> NDArray[np.int64]:
        on, _, end, _ = self._side_events(side)
        k = np.searchsorted(on, rows, side="right") - 1
        inside = (k >= 0) & (rows < end[np.maximum(k, 0)])
        return np.where(inside, k, -1)

    def _timing_labels(self, side: str, rows: NDArray[np.int64]) -> NDArray[np.float32]:
        on, tr, _, _ = self._side_events(side)
        k = self._event_of(side, rows)
        return ((k >= 0) & (rows <= tr[np.maximum(k, 0)])).astype(np.float32)

    def _rot_targets(self, side: str, rows: NDArray[np.int64], canon: NDArray[np.float64],
                     normalize: bool) -> dict[str, NDArray]:
        k = self._event_of(side, rows)
        if (k < 0).any():
            raise SplitError(f"row {int(rows[k < 0][0])} is in no handover event; rot windows end inside one",
                             path=self.path)
        _, _, _, pq_ = self._side_events(side)
        p: NDArray[np.floating] = to_canonical_points(pq_[k, :3], canon[:, :3], canon[:, 3])  # float32 once normalized
        q = to_canonical_vectors(pq_[k, 3:], canon[:, 3])
        if normalize:
            p = self.normalize("rot.p", p)
        return {"p": p.astype(np.float32), "q": q.astype(np.float32)}

    # --- checks ----------------------------------------------------------------------------
    def check(self) -> None:
        """``check_split`` on this split's own sides (participants, takes, windows) and on its
        manifest; raises ``SplitLeakageError``."""
        check_split(self)


def open_split(path: str | Path, *, dataset: str | Path | Dataset | None = None,
               check_dataset: bool = True, verify: bool = False) -> Split:
    """Open a split folder (the one holding ``split.json``).

    Every file ``split.json`` lists must be there with its recorded size (``verify``: its
    sha256 too), else ``SplitError`` naming it; its lists must name each take, participant,
    couple and pairing once (:func:`~hands_data.split.manifest.check_split_lists`), and every
    window row lie inside the side's per-frame arrays (:func:`check_split_rows`), else
    ``SplitError`` naming the file, row and column.

    The dataset is ``dataset`` or, when the split sits in one (``<dataset>/splits/<name>``), that
    one. If it is found and its ``dataset.json`` no longer has the sha256 the split was made
    from, raises ``StaleSplitError`` unless ``check_dataset=False``. A folder of folds raises
    ``SplitError`` naming them (use :func:`open_folds`).
    """
    p = Path(path)
    mpath = p / SPLIT_JSON
    if not mpath.is_file():
        folds = sorted(p.glob(f"{SPLIT_FOLD_GLOB}/{SPLIT_JSON}"))
        if folds:
            raise SplitError(f"holds {len(folds)} folds; open one of {', '.join(f.parent.name for f in folds)}",
                             path=p)
        raise SplitError(f"no {SPLIT_JSON}; not a split (or an incomplete one)", path=p)
    m = read_split_manifest(mpath)
    check_split_files(p, m, verify=verify)
    norm = read_norm_file(p / NORM_JSON)
    check_split_rows(p, m)
    if isinstance(dataset, Dataset):
        ds_path: Path | None = dataset.root
    elif dataset is not None:
        ds_path = Path(dataset)
        if not (ds_path / MANIFEST_NAME).is_file():
            raise SplitError(f"no {MANIFEST_NAME}; not a converted dataset", path=ds_path)
    else:
        ds_path = _find_dataset(p, m)
    if ds_path is not None and check_dataset:
        found = sha256_file(ds_path / MANIFEST_NAME)
        if found != m.dataset.manifest_sha256:
            raise StaleSplitError(mpath, m.dataset.manifest_sha256, found)
    return Split(p, m, norm, ds_path)


def check_split_rows(path: str | Path, manifest: SplitManifest) -> None:
    """Every row a split's windows point at lies inside its side's per-frame arrays, so that a
    batch never reads past them: the ``row`` column of ``windows-<side>.parquet`` and each
    ``arrays/<task>-<side>-index.npy`` (a window of the task reads rows ``row - T + 1`` to
    ``row`` (rot, timing) or ``row + T + l - 1`` (trajectory, every rollout step)); the side
    has ``n_frames`` rows (``split.json``; :meth:`Split.arrays` checks the materialised arrays'
    shapes when it loads them). Else ``SplitError`` naming the file, the row (entry) and the
    column. Reads the window tables' row and task columns and the index arrays."""
    p = Path(path)
    opts = manifest.options
    t, steps = opts.window, opts.rollout
    for side in _SIDES:
        s = manifest.side(side)
        n = s.n_frames
        wpath = p / windows_file(side)
        try:
            w = pq.read_table(wpath, columns=["row", *opts.tasks]).to_pandas()
        except (OSError, KeyError, ValueError) as e:  # a missing column: ArrowInvalid, a ValueError
            raise SplitError(f"not a window table of this split ({e})", path=wpath) from None
        rows = w["row"].to_numpy(dtype=np.int64, na_value=-1)
        _check_rows(wpath, side, rows, np.arange(len(rows)), 0, 1, n, "a", column="row")
        for task in opts.tasks:
            lo, hi = -t + 1, (t + steps if task == "trajectory" else 1)
            flag = w[task].to_numpy(dtype=bool, na_value=False)
            _check_rows(wpath, side, rows[flag], np.flatnonzero(flag), lo, hi, n, f"a {task}", column="row")
            ipath = p / SPLIT_ARRAYS_DIR / task_array_file(task, side, "index")
            if ipath.is_file():
                index = _load_npy(ipath)
                if index.ndim != 1 or index.dtype.kind not in "iu":
                    raise SplitError(f"holds {index.dtype} of shape {index.shape}; expected (windows,) int64",
                                     path=ipath)
                _check_rows(ipath, side, np.asarray(index, dtype=np.int64), np.arange(len(index)), lo, hi, n,
                            f"a {task}", column=None)


def _check_arrays(d: Path, side: str, manifest: SplitManifest, arrays: dict[str, NDArray]) -> None:
    """The materialised arrays of a side have its rows, joints and takes (``SplitError``
    naming the file otherwise)."""
    s = manifest.side(side)
    n = s.n_frames
    shapes = {"human": (n, len(manifest.options.joints), 9), "robot": (n, 3), "canon": (n, 4), "state": (n,),
              "ranges": (len(s.takes), 2)}
    for key, shape in shapes.items():
        if arrays[key].shape != shape:
            raise SplitError(f"has shape {arrays[key].shape}; split.json's {side} side needs {shape}",
                             path=d / side_array_file(key, side))
    want = np.array([[x.row_start, x.row_start + x.n_frames] for x in s.takes], dtype=np.int64).reshape(-1, 2)
    got = np.asarray(arrays["ranges"])
    if not np.array_equal(got, want):
        i = int(np.flatnonzero((got != want).any(axis=1))[0])
        raise SplitError(f"row {i}: [{got[i, 0]}, {got[i, 1]}), split.json's take {s.takes[i].take_id} has "
                         f"[{want[i, 0]}, {want[i, 1]})", path=d / side_array_file("ranges", side))


def _check_rows(path: Path, side: str, rows: NDArray[np.int64], where: NDArray[np.int64], lo: int, hi: int,
                n: int, what: str, *, column: str | None) -> None:
    """``rows + lo .. rows + hi - 1`` inside ``0 .. n - 1``; else ``SplitError`` naming the first
    row (``where``: its row in the file) and ``column``."""
    bad = (rows + lo < 0) | (rows + hi > n)
    if not bad.any():
        return
    i = int(np.flatnonzero(bad)[0])
    r = int(rows[i])
    place = f"row {int(where[i])}, column {column}" if column else f"entry {int(where[i])}"
    reads = f"rows {r + lo}..{r + hi - 1}" if hi - lo > 1 else f"row {r}"
    raise SplitError(f"{place}: {what} window at row {r} reads {reads}, outside the {n} rows of the {side} "
                     "side's per-frame arrays; make the split again with --force", path=path)


def open_folds(path: str | Path, *, dataset: str | Path | Dataset | None = None,
               check_dataset: bool = True, verify: bool = False) -> list[Split]:
    """Every ``fold-<i>`` of a split made with folds, in order (arguments as :func:`open_split`)."""
    p = Path(path)
    found = [(split_fold_index(f.parent.name), f) for f in p.glob(f"{SPLIT_FOLD_GLOB}/{SPLIT_JSON}")]
    folds = [f for _, f in sorted((i, f) for i, f in found if i is not None)]
    if not folds:
        raise SplitError("holds no fold-<i>/split.json", path=p)
    return [open_split(f.parent, dataset=dataset, check_dataset=check_dataset, verify=verify) for f in folds]
