"""Every common reader (pandas, pyarrow, DuckDB, polars, Hugging Face datasets) opens a
converted dataset's frames folder as it is, and ``pair`` comes back the same (a plain string)
from each.

Expected rows come from the manifest (each take's pair, actors and frame count), not from a
reader."""

from __future__ import annotations

import os

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest

pytestmark = pytest.mark.slow

KEY = ["take_id", "actor", "frame"]


@pytest.fixture(scope="module")
def dataset(synthetic):
    return synthetic.converted()


@pytest.fixture(scope="module")
def expected(dataset) -> pd.DataFrame:
    """One row per (take, actor, frame) with its pair, from the manifest alone."""
    rows = [
        (e.take.take_id, a.name, f, e.take.pair)
        for e in dataset.manifest.takes for a in e.take.actors for f in range(e.take.n_frames)
    ]
    return pd.DataFrame(rows, columns=[*KEY, "pair"]).sort_values(KEY).reset_index(drop=True)


def _check(df: pd.DataFrame, expected: pd.DataFrame, reader: str) -> None:
    got = df[[*KEY, "pair"]].sort_values(KEY).reset_index(drop=True)
    assert len(got) == len(expected), reader
    assert not isinstance(got["pair"].dtype, pd.CategoricalDtype), f"{reader}: a dictionary column"
    assert all(isinstance(v, str) for v in got["pair"]), f"{reader}: pair is {got['pair'].dtype}"
    assert got["pair"].astype(object).tolist() == expected["pair"].tolist(), reader
    assert got["take_id"].astype(object).tolist() == expected["take_id"].tolist(), reader


def test_pandas_reads_the_folder_and_the_file_list(dataset, expected):
    frames = dataset.root / "frames"
    _check(pd.read_parquet(frames), expected, "pd.read_parquet(folder)")
    files = sorted(str(p) for p in frames.glob("*.parquet"))
    _check(pd.read_parquet(files), expected, "pd.read_parquet(list)")


def test_pyarrow_reads_the_folder(dataset, expected):
    frames = dataset.root / "frames"
    table = pq.read_table(frames)
    assert table.schema.field("pair").type == pa.string()
    _check(table.to_pandas(), expected, "pq.read_table")
    for partitioning in ("hive", None):
        t = pads.dataset(frames, format="parquet", partitioning=partitioning).to_table()
        assert t.schema.field("pair").type == pa.string(), partitioning
        _check(t.to_pandas(), expected, f"pyarrow.dataset partitioning={partitioning}")


def test_duckdb_reads_the_glob(dataset, expected):
    duckdb = pytest.importorskip("duckdb", reason="duckdb is in the dev extra")
    glob = str(dataset.root / "frames" / "*.parquet")
    df = duckdb.sql(f"select take_id, actor, frame, pair from '{glob}'").df()
    _check(df, expected, "duckdb")
    assert duckdb.sql(f"select typeof(pair) from '{glob}' limit 1").fetchall()[0][0] == "VARCHAR"


def test_polars_reads_the_glob_and_the_folder(dataset, expected):
    pl = pytest.importorskip("polars", reason="polars is in the dev extra")
    for source in (str(dataset.root / "frames" / "*.parquet"), str(dataset.root / "frames")):
        df = pl.read_parquet(source, columns=[*KEY, "pair"])
        assert df.schema["pair"] == pl.String, source
        _check(df.to_pandas(), expected, f"polars {source}")


@pytest.mark.parametrize("config", ["frames", None], ids=["config", "default"])
def test_hugging_face_datasets_reads_frames_with_and_without_a_config(dataset, expected, config,
                                                                      tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    hf = pytest.importorskip("datasets", reason="datasets is in the dev extra")
    args = (str(dataset.root),) if config is None else (str(dataset.root), config)
    d = hf.load_dataset(*args, cache_dir=str(tmp_path / "hf"))
    assert list(d) == ["full"]
    full = d["full"]
    assert full.features["pair"].dtype == "string"
    _check(full.select_columns([*KEY, "pair"]).to_pandas(), expected, f"datasets {config}")
    assert os.environ["HF_DATASETS_OFFLINE"] == "1"
