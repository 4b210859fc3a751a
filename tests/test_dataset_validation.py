"""Every reader validates a dataset the same way (``check_dataset`` and the finite-values check
of ``hands_data.store.checks``), and a damaged dataset or split is refused with a named
error, never a traceback, leaving the dataset as it was and nothing behind.

Each test damages a copy of a small converted dataset (or split) it makes itself.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data.errors import DatasetError, HandsDataError, SplitError
from hands_data.split import make_split, open_split
from hands_data.store.checks import check_dataset, check_finite_positions, reading_dataset
from hands_data.store.dataset import open_dataset
from hands_data.store.integrity import verify_dataset

from .conftest import SMALL_SESSION

#: 2 couples (4 pairings) x 1 activity: the smallest dataset a couple split can be made of.
RECIPE: dict[str, object] = {**SMALL_SESSION, "activities": 1}
SPLIT = dict(window=6, rollout=3, tasks=["timing"], test_couples=1)


@pytest.fixture(scope="module")
def source(synthetic) -> Path:
    return synthetic.converted(RECIPE).root


@pytest.fixture()
def ds(source, tmp_path) -> Path:
    """A copy of the dataset, to damage."""
    out = tmp_path / "ds"
    shutil.copytree(source, out)
    return out


@pytest.fixture(scope="module")
def split_dir(source, tmp_path_factory) -> Path:
    """A materialised split of the dataset, made outside it."""
    return make_split(source, "s", root=tmp_path_factory.mktemp("splits"), materialize=True, **SPLIT).path


# --- helpers --------------------------------------------------------------------------------
def _state(root: Path) -> dict[str, str]:
    """sha256 of every file below ``root`` ('' for a folder): what must be the same after."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ""
    return out


def _rewrite(path: Path, change: Callable[[pa.Table], pa.Table]) -> None:
    pq.write_table(change(pq.read_table(path)), path)


def _rewrite_df(path: Path, change: Callable[[pd.DataFrame], None]) -> None:
    def go(t: pa.Table) -> pa.Table:
        df = t.to_pandas()
        change(df)
        return pa.Table.from_pandas(df, preserve_index=False)
    _rewrite(path, go)


def _edit_json(path: Path, change: Callable[[dict], None]) -> None:
    raw = json.loads(path.read_text())
    change(raw)
    path.write_text(json.dumps(raw, indent=2))


def _take(root: Path, k: int = 0) -> str:
    return open_dataset(root).take_ids[k]


def _cli(*args: object):  # click's Result
    from hands_data.cli import commands  # noqa: F401
    from hands_data.cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])


def _refused(result, match: str) -> None:
    """Exit 2, one ``error:`` line matching ``match``, no traceback."""
    assert result.exit_code == 2, result.output
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.output
    assert re.search(match, errors[0]), errors[0]
    assert "Traceback" not in result.output and isinstance(result.exception, SystemExit)


def _split_refused(root: Path, error: type[HandsDataError], match: str) -> None:
    """``make_split`` (library) and ``hands-data split`` (CLI) refuse the dataset at ``root``,
    which stays as it was, with nothing left behind (no splits/ folder, no temporary)."""
    before = _state(root)
    with pytest.raises(error, match=match):
        make_split(root, "s", **SPLIT)
    assert _state(root) == before
    _refused(_cli("split", root, "--name", "s", "--window", 6, "--rollout", 3, "--tasks", "timing",
                  "--test-couples", 1), match)
    assert _state(root) == before


# --- duplicates -----------------------------------------------------------------------------
def test_a_take_twice_in_takes_parquet_is_refused(ds) -> None:
    take = _take(ds)
    _rewrite(ds / "takes.parquet", lambda t: pa.concat_tables([t, t.slice(0, 1)]))
    match = rf"takes.parquet: take {take} has 2 rows; a take has one row"
    with pytest.raises(DatasetError, match=match), reading_dataset(ds, "test"):
        pass
    _split_refused(ds, DatasetError, match)


def test_a_take_twice_in_dataset_json_is_refused_and_verify_names_it(ds) -> None:
    take = _take(ds)
    _edit_json(ds / "dataset.json", lambda m: m["takes"].append(m["takes"][0]))
    match = rf"dataset.json: take {take} is listed 2 times in takes"
    with pytest.raises(DatasetError, match=match):
        check_dataset(open_dataset(ds))
    assert verify_dataset(ds) == [("dataset.json", f"take {take} is listed 2 times in takes; a take has one entry")]
    r = _cli("verify", ds)
    assert r.exit_code == 1 and f"dataset.json: take {take} is listed 2 times" in r.output, r.output
    assert "1 problem" in r.output
    _split_refused(ds, DatasetError, match)


def test_a_take_twice_in_a_split_side_is_refused(split_dir, tmp_path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(split_dir, bad)
    _edit_json(bad / "split.json", lambda m: m["train"]["takes"].append(m["train"]["takes"][0]))
    before = _state(bad)
    with pytest.raises(SplitError, match=r"split.json: train.takes lists \S+ more than once"):
        open_split(bad)
    _edit_json(bad / "split.json", lambda m: m["train"]["takes"].pop())
    _edit_json(bad / "split.json", lambda m: m["test"]["participants"].append(m["test"]["participants"][0]))
    with pytest.raises(SplitError, match=r"split.json: test.participants lists P\d\d more than once"):
        open_split(bad)
    _edit_json(bad / "split.json", lambda m: m["test"]["participants"].pop())
    _edit_json(bad / "split.json", lambda m: m["train"]["takes"][1].update(row_start=3))
    sp = open_split(bad)
    with pytest.raises(SplitError, match=r"split.json: train.takes: take \S+ starts at row 3, expected \d+"):
        sp.arrays("train")
    assert set(_state(bad)) == set(before)


# --- handovers, frames counts ---------------------------------------------------------------
def test_a_handover_ending_before_it_starts_has_its_own_message(ds) -> None:
    def end_before_start(df: pd.DataFrame) -> None:
        df.loc[0, "end_frame"] = df.loc[0, "start_frame"] - 10

    _rewrite_df(ds / "handovers.parquet", end_before_start)
    start = int(pq.read_table(ds / "handovers.parquet").column("start_frame")[0].as_py())
    match = rf"handovers.parquet: handover \S+ of take \S+ ends at frame {start - 10} before it starts at {start}$"
    with pytest.raises(DatasetError, match=match):
        check_dataset(open_dataset(ds))
    _split_refused(ds, DatasetError, match)


def test_a_handover_of_an_unknown_take_and_one_twice_are_refused(ds) -> None:
    rows = pq.read_table(ds / "handovers.parquet")
    _rewrite(ds / "handovers.parquet", lambda t: pa.concat_tables([t, t.slice(0, 1)]))
    with pytest.raises(DatasetError, match=r"handovers.parquet: handover \S+ has 2 rows"):
        check_dataset(open_dataset(ds))
    pq.write_table(rows, ds / "handovers.parquet")
    _rewrite_df(ds / "handovers.parquet", lambda df: df.__setitem__("take_id", df["take_id"].where(df.index != 0, "X")))
    with pytest.raises(DatasetError, match=r"handovers.parquet: handover \S+ is of take X, "
                                           r"which takes.parquet does not have"):
        check_dataset(open_dataset(ds))


def test_a_negative_frame_count_is_refused(ds) -> None:
    take = _take(ds)
    _rewrite_df(ds / "takes.parquet", lambda df: df.__setitem__("n_frames", df["n_frames"].where(df.index != 0, -5)))
    match = rf"takes.parquet: take {take} has n_frames -5; expected a whole number of frames, 0 or more"
    with pytest.raises(DatasetError, match=match):
        check_dataset(open_dataset(ds))
    _split_refused(ds, DatasetError, match)


def test_frames_and_takes_disagreeing_on_the_frame_count_are_refused(ds) -> None:
    take = _take(ds)
    f = open_dataset(ds).frames_file(take, "robot")
    _rewrite(f, lambda t: t.slice(0, t.num_rows - 1))
    match = rf"part-{take}.robot.parquet: \d+ rows; take {take} has \d+ frames"
    with pytest.raises(DatasetError, match=match):
        check_dataset(open_dataset(ds))
    _split_refused(ds, DatasetError, match)


def test_a_take_without_frames_is_read_and_split_cleanly(ds) -> None:
    """Zero frames is a valid take (``n_frames >= 0``): its arrays are empty, it has no
    windows; a handover in it is refused as outside the take."""
    take = _take(ds)
    d0 = open_dataset(ds)
    for actor in d0.actors(take):
        _rewrite(d0.frames_file(take, actor), lambda t: t.slice(0, 0))
    _rewrite_df(ds / "takes.parquet",
                lambda df: df.__setitem__("n_frames", df["n_frames"].where(df["take_id"] != take, 0)))

    def no_frames(m: dict) -> None:
        e = next(e for e in m["takes"] if e["take"]["take_id"] == take)
        e["take"]["n_frames"] = 0
    _edit_json(ds / "dataset.json", no_frames)
    with pytest.raises(DatasetError, match=rf"handover \S+ of take {take} spans frames \d+\.\.\d+, outside the "
                                           "take, which has no frames"):
        check_dataset(open_dataset(ds))
    _rewrite(ds / "handovers.parquet", lambda t: t.filter(pa.compute.not_equal(t.column("take_id"), take)))
    d = open_dataset(ds)
    check_dataset(d)
    names = d.joint_names(take, "primary")
    assert d.positions(take, "primary").shape == (0, len(names), 3)
    assert d.rotations(take, "robot").shape[0] == 0 and len(d.frames(take)) == 0
    made = make_split(ds, "s", root=ds.parent / "splits", **SPLIT)
    m = made.manifests[0]
    side = next(s for s in (m.train, m.test) if take in [t.take_id for t in s.takes])
    assert next(t for t in side.takes if t.take_id == take).n_frames == 0
    assert take not in set(open_split(made.path).windows("train")["take_id"]) | set(
        open_split(made.path).windows("test")["take_id"])


# --- frames files ---------------------------------------------------------------------------
@pytest.mark.parametrize(("meta", "match"), [
    (None, r"no joint names \(schema metadata hands_data.joint_names is missing\)"),
    (b"[oops", r"schema metadata hands_data.joint_names is not JSON"),
    (b'{"a": 1}', r"schema metadata hands_data.joint_names is an object of 1 key; expected a list"),
])
def test_missing_or_garbled_joint_names_are_a_dataset_error_naming_the_file(ds, meta, match) -> None:
    take = _take(ds)
    f = open_dataset(ds).frames_file(take, "primary")

    def change(t: pa.Table) -> pa.Table:
        kept = {k: v for k, v in t.schema.metadata.items() if k != b"hands_data.joint_names"}
        return t.replace_schema_metadata({**kept, **({b"hands_data.joint_names": meta} if meta else {})})
    _rewrite(f, change)
    with pytest.raises(DatasetError, match=rf"part-{take}.primary.parquet: {match}") as e:
        open_dataset(ds).joint_names(take, "primary")
    assert e.value.path == f
    with pytest.raises(DatasetError, match=match):
        open_dataset(ds).frames(take)
    _split_refused(ds, DatasetError, match)


def _poison(path: Path, frame: int, value: float) -> None:
    """Set one position value (frame ``frame``, joint 2, y) of a frames file."""
    def change(t: pa.Table) -> pa.Table:
        col = t.column("positions").combine_chunks()
        vals = col.values.to_numpy().copy()
        vals[frame * col.type.list_size + 2 * 3 + 1] = value
        new = pa.FixedSizeListArray.from_arrays(pa.array(vals, pa.float32()), col.type.list_size)
        i = t.schema.get_field_index("positions")
        return t.set_column(i, t.schema.field(i), new)
    _rewrite(path, change)


def test_non_finite_positions_are_named_by_file_take_actor_frame_and_joint(ds) -> None:
    take = _take(ds)
    d = open_dataset(ds)
    f = d.frames_file(take, "primary")
    joint = d.joint_names(take, "primary")[2]
    _poison(f, 7, float("nan"))
    _poison(f, 9, float("inf"))
    d = open_dataset(ds)
    check_dataset(d)  # table-level: stats flags non-finite positions, it does not refuse them
    match = (rf"part-{take}.primary.parquet: take {take}, actor primary, frame 7, joint {joint}: "
             rf"positions y is nan \(2 frames")
    with pytest.raises(DatasetError, match=match) as e:
        check_finite_positions(d.positions(take, "primary"), path=f, take=take, actor="primary",
                               joints=d.joint_names(take, "primary"))
    assert e.value.path == f
    check_finite_positions(d.positions(take, "robot"), path=f, take=take, actor="robot", joints=[])
    _split_refused(ds, DatasetError, match)  # read after the split's temporary folder was made


# --- split names, split rows, messages ------------------------------------------------------
@pytest.mark.parametrize("name", ["s\n", "s\nx", ".s", "a/b", "x" * 101])
def test_a_split_name_must_be_a_whole_plain_name(ds, name) -> None:
    before = _state(ds)
    with pytest.raises(SplitError, match="split name"):
        make_split(ds, name, **SPLIT)
    assert _state(ds) == before


def test_split_cli_refuses_a_name_with_a_newline(ds) -> None:
    before = _state(ds)
    _refused(_cli("split", ds, "--name", "s\n", "--window", 6, "--tasks", "timing"), r"split name 's\\n'")
    assert _state(ds) == before


def _resize_record(split: Path, rel: str) -> None:
    """split.json made to agree with a rewritten file's size and sha256."""
    p = split / rel

    def change(m: dict) -> None:
        rec = next(f for f in m["files"] if f["path"] == rel)
        rec.update(size=p.stat().st_size, sha256=hashlib.sha256(p.read_bytes()).hexdigest())
    _edit_json(split / "split.json", change)


def test_window_rows_past_the_arrays_are_refused_when_the_split_is_opened(split_dir, tmp_path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(split_dir, bad)
    n = json.loads((bad / "split.json").read_text())["train"]["n_frames"]
    index = bad / "arrays" / "timing-train-index.npy"
    rows = np.load(index)
    rows[3] = n + 5
    np.save(index, rows)  # the same size: only the values changed
    with pytest.raises(SplitError, match=rf"timing-train-index.npy: entry 3: a timing window at row {n + 5} reads "
                                         rf"rows {n}..{n + 5}, outside the {n} rows of the train side's "
                                         r"per-frame arrays"):
        open_split(bad)
    shutil.copy(split_dir / "arrays" / "timing-train-index.npy", index)
    open_split(bad)
    w = pq.read_table(bad / "windows-test.parquet")
    i = w.schema.get_field_index("row")
    row = w.column("row").to_numpy().copy()
    row[0] = -4
    pq.write_table(w.set_column(i, w.schema.field(i), pa.array(row, pa.int64())), bad / "windows-test.parquet")
    _resize_record(bad, "windows-test.parquet")
    with pytest.raises(SplitError, match=r"windows-test.parquet: row 0, column row: a window at row -4"):
        open_split(bad)


def test_an_invalid_record_is_one_line_naming_the_file_and_key(split_dir, tmp_path, ds) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(split_dir, bad)
    _edit_json(bad / "split.json", lambda m: m["train"]["takes"][0].update(n_frames=-5))
    with pytest.raises(SplitError) as e:
        open_split(bad)
    msg = str(e.value)
    assert msg.startswith(f"{bad / 'split.json'}: invalid split manifest: key train.takes.0.n_frames: ")
    assert "\n" not in msg and "pydantic.dev" not in msg and "(found -5)" in msg
    _edit_json(ds / "dataset.json", lambda m: m["takes"][0]["take"].update(n_frames="many"))
    with pytest.raises(DatasetError) as e:
        open_dataset(ds)
    msg = str(e.value)
    assert "invalid manifest: key takes.0.take.n_frames:" in msg and "\n" not in msg and "pydantic.dev" not in msg


# --- verify ---------------------------------------------------------------------------------
def test_verify_runs_the_readers_checks_on_a_dataset_its_manifest_agrees_with(ds) -> None:
    """A takes table that lists a take twice, with dataset.json recording it so (the files are
    what the manifest says): verify names what the readers refuse."""
    take = _take(ds)
    _rewrite(ds / "takes.parquet", lambda t: pa.concat_tables([t, t.slice(0, 1)]))
    p = ds / "takes.parquet"

    def record(m: dict) -> None:
        rec = next(f for f in m["tables"] if f["path"] == "takes.parquet")
        rec.update(size=p.stat().st_size, sha256=hashlib.sha256(p.read_bytes()).hexdigest())
    _edit_json(ds / "dataset.json", record)
    assert verify_dataset(ds) == []
    r = _cli("verify", ds)
    assert r.exit_code == 1 and f"invalid {ds / 'takes.parquet'}: take {take} has 2 rows" in r.output, r.output


def test_verify_says_whether_an_output_is_up_to_date(ds, tmp_path) -> None:
    from hands_data.store.outputs import manifest_sha256, write_marker

    report = tmp_path / "report"
    report.mkdir()
    write_marker(report, "stats-report", dataset=ds, manifest=manifest_sha256(ds))
    r = _cli("verify", report)
    assert r.exit_code == 0 and "a stats report of" in r.output and "up to date" in r.output, r.output
    _edit_json(ds / "dataset.json", lambda m: m["options"].update(note="changed"))
    r = _cli("verify", report)
    assert r.exit_code == 1 and "stale" in r.output, r.output
    shutil.rmtree(ds)
    r = _cli("verify", report)
    assert r.exit_code == 1 and "cannot be read now" in r.output, r.output
    _refused(_cli("verify", tmp_path), r"no dataset.json and no .hands-data-output.json")
