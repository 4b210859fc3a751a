"""A structural validator of LeRobot v3.0 datasets, written from the format's description alone
(pyarrow, pandas and numpy; neither LeRobot nor hands-data's exporter is used).

``validate(root)`` raises ``AssertionError`` naming what is wrong and returns a summary: the
required files; the declared features equal to the columns of every data file, with the
dtypes and widths declared and a name for every element; a contiguous global ``index``;
episode ranges that tile it; counts that agree (info.json, episodes, tasks, rows); fps and
timestamps consistent; ``splits`` as ``"start:end"`` ranges that tile the episodes; data files
holding whole episodes, in chunk/file order, closed at ``data_files_size_in_mb``; and
``meta/stats.json`` equal to a recomputation over the episodes of ``stats_range`` (default the
``train`` split) only.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

DEFAULTS = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64", "index": "int64",
            "task_index": "int64"}
INFO_KEYS = ("codebase_version", "robot_type", "total_episodes", "total_frames", "total_tasks", "chunks_size",
             "data_files_size_in_mb", "video_files_size_in_mb", "fps", "splits", "data_path", "video_path",
             "features")
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
TOLERANCE_S = 1e-4  # LeRobotDataset's default tolerance for timestamps


def _range(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"(\d+):(\d+)", text)
    assert m, f"split range {text!r} is not 'start:end'"
    return int(m[1]), int(m[2])


def _column(table: pa.Table, name: str) -> np.ndarray:
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        return col.values.to_numpy().reshape(len(col), col.type.list_size)
    return col.to_numpy()


def recompute_stats(table: pa.Table, features: dict, episodes: range) -> dict[str, dict[str, np.ndarray]]:
    """min, max, mean, std (ddof 0), count and quantiles of every feature over the frames of
    ``episodes``, in float64 with plain numpy."""
    ep = _column(table, "episode_index")
    keep = np.isin(ep, np.arange(episodes.start, episodes.stop))
    out = {}
    for name in features:
        x = _column(table, name)[keep].astype(np.float64).reshape(int(keep.sum()), -1)
        s = {"min": x.min(axis=0), "max": x.max(axis=0), "mean": x.mean(axis=0), "std": x.std(axis=0),
             "count": np.array([len(x)])}
        for k, q in QUANTILES.items():
            s[k] = np.quantile(x, q, axis=0)
        out[name] = s
    return out


def validate(root: str | Path, *, stats_range: tuple[int, int] | None = None) -> dict:
    root = Path(root)
    # --- required files ------------------------------------------------------------------
    for rel in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet",
                "meta/episodes/chunk-000/file-000.parquet", "README.md"):
        assert (root / rel).is_file(), f"{root}: {rel} is missing"
    info = json.loads((root / "meta/info.json").read_text())
    for k in INFO_KEYS:
        assert k in info, f"info.json has no {k!r}"
    assert info["codebase_version"] == "v3.0", info["codebase_version"]
    assert isinstance(info["fps"], int) and info["fps"] > 0, info["fps"]
    assert info["data_path"] == DATA_PATH, info["data_path"]
    card = (root / "README.md").read_text()
    header = card.split("---\n")[1] if card.startswith("---\n") else ""
    assert "config_name: default" in header and "data_files: data/*/*.parquet" in header, "card YAML header"
    assert "LeRobot" in header and "robotics" in header, "card tags"

    # --- features -------------------------------------------------------------------------
    features = info["features"]
    for k, t in DEFAULTS.items():
        assert k in features and features[k]["dtype"] == t and features[k]["shape"] == [1], f"default feature {k}"
    for k, ft in features.items():
        assert set(ft) >= {"dtype", "shape", "names"}, f"feature {k}: {sorted(ft)}"
        if k in DEFAULTS:
            continue
        assert len(ft["shape"]) == 1, f"feature {k}: shape {ft['shape']}"
        names = ft["names"]
        assert isinstance(names, list) and len(names) == ft["shape"][0], f"feature {k}: names vs shape"
        assert len(set(names)) == len(names) and all(isinstance(n, str) and n for n in names), f"feature {k}: names"

    # --- data files -----------------------------------------------------------------------
    files = sorted((root / "data").glob("*/*.parquet"))
    assert files, "no data files"
    tables = []
    for f in files:
        t = pq.read_table(f)
        assert t.column_names == list(features), f"{f}: columns {t.column_names} != features {list(features)}"
        for k, ft in features.items():
            typ = t.schema.field(k).type
            if k in DEFAULTS:
                assert typ == pa.from_numpy_dtype(np.dtype(ft["dtype"])), f"{f}: {k} is {typ}"
            else:
                assert pa.types.is_fixed_size_list(typ) and typ.list_size == ft["shape"][0], f"{f}: {k} is {typ}"
                assert typ.value_type == pa.from_numpy_dtype(np.dtype(ft["dtype"])), f"{f}: {k} is {typ}"
        tables.append(t)
    table = pa.concat_tables(tables)
    n = table.num_rows
    index = _column(table, "index")
    assert np.array_equal(index, np.arange(n)), "the global index is not 0..N-1 in file order"
    assert info["total_frames"] == n, f"total_frames {info['total_frames']} != rows {n}"

    # --- episodes -------------------------------------------------------------------------
    eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pandas()
    assert len(list((root / "meta/episodes").glob("*/*.parquet"))) == 1
    e = len(eps)
    assert info["total_episodes"] == e, f"total_episodes {info['total_episodes']} != {e} episode rows"
    assert list(eps["episode_index"]) == list(range(e)), "episode_index is not 0..E-1"
    lo = eps["dataset_from_index"].to_numpy()
    hi = eps["dataset_to_index"].to_numpy()
    assert lo[0] == 0 and hi[-1] == n and np.array_equal(lo[1:], hi[:-1]), "episode ranges do not tile the index"
    assert np.array_equal(eps["length"].to_numpy(), hi - lo) and (hi > lo).all(), "lengths"
    ep_col = _column(table, "episode_index")
    frame = _column(table, "frame_index")
    assert np.array_equal(ep_col, np.repeat(np.arange(e), hi - lo)), "rows' episode_index vs the episode ranges"
    starts = np.repeat(lo, hi - lo)
    assert np.array_equal(frame, np.arange(n) - starts), "frame_index is not 0..len-1 in each episode"

    # --- tasks ----------------------------------------------------------------------------
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    assert list(tasks["task_index"]) == list(range(len(tasks))), "task_index is not 0..T-1"
    assert tasks.index.is_unique and all(isinstance(x, str) for x in tasks.index), "task texts"
    assert info["total_tasks"] == len(tasks)
    ti = _column(table, "task_index")
    assert ti.min() >= 0 and ti.max() < len(tasks), "task_index out of range"
    texts = np.asarray(tasks.index, dtype=object)
    for i in range(e):
        used = list(dict.fromkeys(texts[ti[lo[i]:hi[i]]]))
        assert sorted(eps["tasks"].iloc[i]) == sorted(used), f"episode {i}: tasks {eps['tasks'].iloc[i]} vs {used}"

    # --- time -----------------------------------------------------------------------------
    fps = info["fps"]
    ts = _column(table, "timestamp")
    assert ts.dtype == np.float32
    assert np.array_equal(ts, (frame / fps).astype(np.float32)), "timestamp != frame_index / fps (float32)"
    d = np.diff(ts.astype(np.float64))[np.diff(ep_col) == 0]
    assert np.all(np.abs(d - 1 / fps) <= TOLERANCE_S), "consecutive timestamps are not 1/fps apart"

    # --- splits ---------------------------------------------------------------------------
    ranges = [_range(v) for v in info["splits"].values()]
    assert list(info["splits"])[0] == "train", "train episodes come first"
    assert ranges[0][0] == 0 and ranges[-1][1] == e, f"splits {info['splits']} do not cover 0:{e}"
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False)), "splits are not contiguous"

    # --- data files: whole episodes, in order, closed at the size --------------------------
    where = [DATA_PATH.format(chunk_index=c, file_index=f)
             for c, f in zip(eps["data/chunk_index"], eps["data/file_index"], strict=True)]
    assert sorted(set(where)) == [f.relative_to(root).as_posix() for f in files], "data files vs episodes"
    order = list(dict.fromkeys(where))
    assert order == sorted(order), "episodes are not in data-file order"
    chunks = info["chunks_size"]
    for a, b in zip(order, order[1:], strict=False):
        ca, fa = (int(x) for x in re.findall(r"\d+", a))
        cb, fb = (int(x) for x in re.findall(r"\d+", b))
        assert (cb, fb) == ((ca + 1, 0) if fa == chunks - 1 else (ca, fa + 1)), f"{a} -> {b} skips a file"
    limit = info["data_files_size_in_mb"] * 1024 * 1024
    for i, rel in enumerate(order):
        rows = [k for k in range(e) if where[k] == rel]
        assert rows == list(range(rows[0], rows[-1] + 1)), f"{rel}: its episodes are not consecutive"
        size = (root / rel).stat().st_size
        frames_in = int((hi[rows] - lo[rows]).sum())
        if i + 1 < len(order):
            nxt = where.index(order[i + 1])
            assert size + size / frames_in * (hi[nxt] - lo[nxt]) >= limit, f"{rel} was closed before it was full"
        if len(rows) > 1:
            last = int(hi[rows[-1]] - lo[rows[-1]])
            assert size - size / frames_in * last < limit, f"{rel} was not closed before its last episode"

    # --- statistics -----------------------------------------------------------------------
    a, b = stats_range if stats_range is not None else _range(info["splits"]["train"])
    stats = json.loads((root / "meta/stats.json").read_text())
    assert set(stats) == set(features), f"stats.json features {sorted(stats)} != {sorted(features)}"
    want = recompute_stats(table, features, range(a, b))
    for name, s in want.items():
        for k, v in s.items():
            got = np.asarray(stats[name][k])
            assert got.shape == v.shape, f"stats {name}/{k}: shape {got.shape} != {v.shape}"
            assert np.allclose(got, v, rtol=1e-9, atol=1e-12), f"stats {name}/{k} differ from the recomputation"
    return {"info": info, "episodes": eps, "tasks": tasks, "table": table, "files": order}
