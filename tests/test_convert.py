"""End-to-end conversion: layout, contents, incremental re-runs, failures, shards, CLI."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data import open_dataset
from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.errors import DatasetError, IndexFileError, OutputExistsError
from hands_data.kinematics.fk import fk_naive
from hands_data.pipeline.conversion import convert, merge

from .factories import write_export

# End to end: conversions of written export folders.
pytestmark = pytest.mark.slow

TAKES = {"P01-P02": ["mount-mic", "hammer-nail"], "P02-P01": ["neutral"], "P03-P04": ["clean-window"]}


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    motions = write_export(root, TAKES)
    return root, motions


def _tree_bytes(root):
    """Every file of a dataset folder but the writer's private state (lock, stat cache)."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] != ".hands-data"}


def test_convert_writes_documented_layout(export, tmp_path):
    src, motions = export
    out = tmp_path / "out"
    report = convert(src, out, workers=1)
    assert report.ok and sorted(report.converted) == sorted(motions)
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["schema_version"] == "1.2"
    assert manifest["counts"]["takes"] == 4
    for entry in manifest["takes"]:
        for s in entry["sources"]:
            assert len(s["sha256"]) == 64
        for o in entry["outputs"]:
            assert (out / o["path"]).is_file()
    takes = pq.read_table(out / "takes.parquet").to_pandas()
    assert sorted(takes.take_id) == sorted(motions)
    row = takes.set_index("take_id").loc["P01-P02_hammer-nail"]
    assert row.activity == "Hammer a nail" and row.height == "torso" and row.primary_participant == "P01"
    frames = pq.read_table(out / "frames/part-P01-P02_mount-mic.robot.parquet")
    names = json.loads(frames.schema.metadata[b"hands_data.joint_names"])
    assert len(names) == 69 and names[0] == "Hips"
    assert frames.column_names[:8] == ["pair", "take_id", "actor", "frame", "t_ns", "phase", "handover_id", "holder"]
    assert frames.schema.field("positions").type.list_size == 69 * 3
    assert frames.column("t_ns").to_pylist()[:3] == [0, 40_000_000, 80_000_000]
    assert (out / "README.md").read_text().startswith("---\n")


def test_positions_equal_independent_fk(export, tmp_path):
    src, motions = export
    out = tmp_path / "out"
    convert(src, out, workers=1)
    ds = open_dataset(out)
    m = motions["P03-P04_clean-window"]["robot"]
    frames = [0, 17, 39]
    _, expected = fk_naive(m.parents, m.local_rotations[frames], m.local_translations[frames])
    got = ds.positions("P03-P04_clean-window", "robot")
    assert got.shape == (40, 69, 3) and got.dtype == np.float32
    np.testing.assert_allclose(got[frames], expected, atol=2e-5)  # float32 + mm text precision


def test_parallel_run_equals_serial(export, tmp_path):
    src, _ = export
    convert(src, tmp_path / "a", workers=1)
    convert(src, tmp_path / "b", workers=2)
    assert _tree_bytes(tmp_path / "a") == _tree_bytes(tmp_path / "b")


def test_rerun_converts_only_changed(export, tmp_path):
    src0, _ = export
    src = tmp_path / "src"
    shutil.copytree(src0, src)
    out = tmp_path / "out"
    convert(src, out, workers=1)
    again = convert(src, out, workers=1)
    assert again.converted == [] and len(again.skipped) == 4
    bvh = src / "P02-P01/neutral/robot.bvh"
    bvh.write_text(bvh.read_text() + "\n")  # same motion, different bytes
    third = convert(src, out, workers=1)
    assert third.converted == ["P02-P01_neutral"] and len(third.skipped) == 3


def test_bad_take_is_reported_and_others_written(export, tmp_path):
    src0, _ = export
    src = tmp_path / "src"
    shutil.copytree(src0, src)
    bad = src / "P01-P02/hammer-nail/primary.bvh"
    lines = bad.read_text().splitlines()
    lines[-5] = lines[-5] + " 1.0"  # one value too many on a frame line
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    report = convert(src, out, workers=2)
    assert [f.take_id for f in report.failed] == ["P01-P02_hammer-nail"]
    assert "primary.bvh" in report.failed[0].error and "line" in report.failed[0].error
    assert len(report.converted) == 3
    assert open_dataset(out).takes().shape[0] == 3
    assert not list(out.rglob("*.tmp"))


def test_refuses_foreign_nonempty_output(export, tmp_path):
    src, _ = export
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="not empty"):
        convert(src, out, workers=1)
    assert (out / "notes.txt").read_text() == "mine"


def test_four_shards_merge_equal_one_run(export, tmp_path):
    src, _ = export
    convert(src, tmp_path / "one", workers=1)
    shards = []
    for i in range(4):
        d = tmp_path / f"shard{i}"
        convert(src, d, workers=1, shard=(i, 4))
        shards.append(d)
    merge(shards, tmp_path / "merged")
    assert _tree_bytes(tmp_path / "one") == _tree_bytes(tmp_path / "merged")


def test_single_bvh_file(export, tmp_path):
    src, _ = export
    report = convert(src / "P01-P02/mount-mic/primary.bvh", tmp_path / "out", workers=1)
    assert report.ok
    ds = open_dataset(tmp_path / "out")
    assert ds.take_ids == ["primary"]
    assert ds.positions("primary", ds.actors("primary")[0]).shape == (40, 69, 3)


def test_actor_names_cannot_leave_the_output(export, tmp_path):
    """An actor's name (a joint-name prefix of a single BVH) names its frames file: one that
    climbs out of the folder fails that take, naming the file, and writes nothing outside."""
    src, _ = export
    text = (src / "P01-P02/mount-mic/primary.bvh").read_text()
    evil = tmp_path / "take.bvh"
    evil.write_text(text.replace("JOINT ", "JOINT ../../../evil:").replace("ROOT ", "ROOT ../../../evil:"))
    report = convert(evil, tmp_path / "out", workers=1)
    assert not report.ok
    (failure,) = report.manifest.failed
    assert "take.bvh: actor name '../../../evil'" in failure.error
    assert not list(tmp_path.rglob("evil*.parquet"))


def test_manifest_paths_outside_the_folder_are_refused(export, tmp_path):
    """A re-run replaces and deletes what the manifest lists: a listed path that leaves the
    folder makes the manifest invalid, and nothing outside is touched."""
    src, _ = export
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    victim = tmp_path / "victim.txt"
    victim.write_text("mine")
    manifest = json.loads((out / "dataset.json").read_text())
    manifest["takes"][0]["outputs"][0]["path"] = "../victim.txt"
    manifest["takes"][0]["take"]["take_id"] = "gone"  # counts as removed: its outputs deleted
    (out / "dataset.json").write_text(json.dumps(manifest))
    with pytest.raises(DatasetError, match=r"(?s)dataset.json: invalid manifest.*'\.\./victim.txt'"):
        convert(src, out, workers=1)
    assert victim.read_text() == "mine"
    with pytest.raises(DatasetError, match="invalid manifest"):
        open_dataset(out)


@pytest.mark.parametrize(("name", "content", "pattern"), [
    ("index.json", "[" * 100_000, r"index.json: invalid JSON: nested too deeply"),
    ("index.csv", "take_id,primary_motion\nt1," + "x" * 200_000 + "\n",
     r"index.csv: not a readable CSV row after line 1 \(field larger"),
    ("index.json", '[{"take_id": "t1", "primary_motion": "a\\u0000b.bvh"}]', r"must be a relative path inside"),
])
def test_hostile_index_files_are_errors(export, tmp_path, name, content, pattern):
    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    (src / name).write_text(content)
    with pytest.raises(IndexFileError, match=pattern):
        convert(src, tmp_path / "out", workers=1)


def test_index_file_paths_stay_inside(export, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    (src / "index.csv").write_text(
        "take_id,primary_motion,robot_motion\nt1,P01-P02/mount-mic/primary.bvh,../outside.bvh\n"
    )
    with pytest.raises(IndexFileError, match=r"row 1: robot_motion '../outside.bvh'"):
        convert(src, tmp_path / "out", workers=1)
    (src / "index.csv").write_text(
        "take_id,primary_motion,robot_motion,activity_id\n"
        "t1,P01-P02/mount-mic/primary.bvh,P01-P02/mount-mic/robot.bvh,mount-mic\n"
    )
    report = convert(src, tmp_path / "out", workers=1)
    assert report.converted == ["t1"]


def test_frames_wide_and_long(export, tmp_path):
    src, motions = export
    out = tmp_path / "out"
    convert(src, out, workers=1)
    ds = open_dataset(out)
    wide = ds.frames(take="P01-P02_mount-mic", actor="robot", joints=["RightHand", "Head"])
    assert isinstance(wide.columns, pd.MultiIndex)
    assert ("RightHand", "x") in wide.columns and ("Head", "z") in wide.columns
    assert len(wide) == 40
    pos = ds.positions("P01-P02_mount-mic", "robot")
    j = ds.joint_names("P01-P02_mount-mic", "robot").index("RightHand")
    np.testing.assert_array_equal(wide[("RightHand", "y")].to_numpy(), pos[:, j, 1])
    long = ds.frames(take="P01-P02_mount-mic", joints=["Hips"], layout="long")
    assert len(long) == 80 and set(long.actor) == {"primary", "robot"}
    assert list(long.columns[-4:]) == ["joint", "x", "y", "z"]


def test_cli_exit_codes_and_messages(export, tmp_path):
    runner = CliRunner()
    src, _ = export
    ok = runner.invoke(app, ["convert", str(src), "--out", str(tmp_path / "o"), "-j", "1"])
    assert ok.exit_code == 0, ok.output
    missing = runner.invoke(app, ["convert", str(tmp_path / "nope"), "--out", str(tmp_path / "o2")])
    assert missing.exit_code == 2
    assert "no such file or folder" in missing.output
    assert "Traceback" not in missing.output


def test_frames_read_by_other_engines(export, tmp_path):
    """pyarrow datasets, DuckDB and polars read the shards as they are (as docs/dataset.md says)."""
    import pyarrow.dataset as pads

    src, _ = export
    out = tmp_path / "out"
    report = convert(src, out, workers=1)
    n = report.manifest.counts["frames"]
    table = pads.dataset(out / "frames", partitioning="hive").to_table()
    assert table.num_rows == n and set(table.column("pair").to_pylist()) == set(TAKES)
    duckdb = pytest.importorskip("duckdb", reason="duckdb is in the dev extra")
    glob = str(out / "frames" / "*.parquet")
    rows = duckdb.sql(f"select count(*), count(distinct take_id) from '{glob}'").fetchall()[0]
    assert rows == (n, 4)
    width = duckdb.sql(f"select len(positions) from '{glob}' limit 1").fetchall()[0][0]
    assert width == 69 * 3
    pl = pytest.importorskip("polars", reason="polars is in the dev extra")
    df = pl.scan_parquet(glob).select(pl.len()).collect()
    assert df.item() == n


def test_fbx_and_mixed_takes_match_bvh(export, tmp_path):
    """A take as one two-actor FBX, or mixing FBX and BVH, converts to the BVH positions."""
    from hands_data.io.fbx import write_fbx

    src0, motions = export
    src = tmp_path / "src"
    m = motions["P01-P02_mount-mic"]
    both = src / "P01-P02" / "mount-mic"
    both.mkdir(parents=True)
    write_fbx({"primary": m["primary"], "robot": m["robot"]}, both / "take.fbx", unit="mm")
    mixed = src / "P01-P02" / "hammer-nail"
    mixed.mkdir(parents=True)
    write_fbx({"primary": m["primary"]}, mixed / "primary.fbx", unit="mm")
    shutil.copy(src0 / "P01-P02/mount-mic/robot.bvh", mixed / "robot.bvh")
    report = convert(src, tmp_path / "out", workers=1)
    assert report.ok, report.failed
    ref = tmp_path / "ref"
    convert(src0, ref, workers=1)
    ds, dref = open_dataset(tmp_path / "out"), open_dataset(ref)
    for actor in ("primary", "robot"):
        np.testing.assert_allclose(
            ds.positions("P01-P02_mount-mic", actor), dref.positions("P01-P02_mount-mic", actor), atol=2e-5
        )
    np.testing.assert_allclose(
        ds.positions("P01-P02_hammer-nail", "primary"), dref.positions("P01-P02_mount-mic", "primary"), atol=2e-5
    )
    takes = ds.takes().set_index("take_id")
    assert list(takes.loc["P01-P02_hammer-nail", "source_formats"]) == ["fbx", "bvh"]


def test_take_missing_an_actor_fails_alone(export, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    (src / "P02-P01/neutral/robot.bvh").unlink()
    report = convert(src, tmp_path / "out", workers=2)
    assert [f.take_id for f in report.failed] == ["P02-P01_neutral"]
    assert "no robot.bvh or robot.fbx" in report.failed[0].error
    assert report.failed[0].error_type == "MissingSourceError"
    assert len(report.converted) == 3


def test_internal_error_in_one_take_does_not_stop_the_run(export, tmp_path, monkeypatch):
    import hands_data.pipeline.conversion as conv

    real = conv.assemble_take

    def flaky(source, **kw):
        if source.take_id == "P03-P04_clean-window":
            raise ZeroDivisionError("boom")
        return real(source, **kw)

    monkeypatch.setattr(conv, "assemble_take", flaky)
    report = convert(export[0], tmp_path / "out", workers=1)
    assert [(f.take_id, f.error_type) for f in report.failed] == [("P03-P04_clean-window", "InternalError")]
    assert "ZeroDivisionError: boom" in report.failed[0].error
    assert len(report.converted) == 3


def test_errors_survive_pickling():
    import pickle

    from hands_data.errors import BvhParseError, SyncError

    e = pickle.loads(pickle.dumps(BvhParseError("a.bvh", 7, "a number", "'x'", frame=3)))
    assert (e.line, e.frame, str(e.path)) == (7, 3, "a.bvh")
    assert str(e) == "a.bvh, line 7, frame 3: expected a number, found 'x'"
    s = pickle.loads(pickle.dumps(SyncError("t1", "no claps")))
    assert (s.take, s.reason) == ("t1", "no claps")


def test_manifest_versions_and_unknown_keys(export, tmp_path):
    from hands_data.errors import DatasetError, HandsDataWarning, SchemaVersionError

    out = tmp_path / "out"
    convert(export[0], out, workers=1)
    path = out / "dataset.json"
    raw = json.loads(path.read_text())
    path.write_text(json.dumps({**raw, "added_later": {"x": 1}}))
    with pytest.warns(HandsDataWarning, match="ignoring unknown keys"):
        assert open_dataset(out).manifest.counts["takes"] == 4
    path.write_text(json.dumps({**raw, "schema_version": "2.0"}))
    with pytest.raises(SchemaVersionError, match="schema version 2.0"):
        open_dataset(out)
    with pytest.raises(SchemaVersionError):
        convert(export[0], out, workers=1)  # never overwrite a dataset it cannot read
    path.write_text("{not json")
    with pytest.raises(DatasetError, match=r"dataset.json: line 1: invalid JSON"):
        open_dataset(out)


def test_index_naming_a_missing_file(export, tmp_path):
    from hands_data.errors import MissingSourceError

    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    (src / "index.json").write_text(json.dumps([
        {"take_id": "t1", "primary_motion": "P01-P02/mount-mic/primary.bvh",
         "robot_motion": "P01-P02/mount-mic/gone.bvh"},
    ]))
    with pytest.raises(MissingSourceError, match=r"item 1: robot_motion 'P01-P02/mount-mic/gone.bvh' does not exist"):
        convert(src, tmp_path / "out", workers=1)
    res = CliRunner().invoke(app, ["convert", str(src), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "gone.bvh" in res.output and "Traceback" not in res.output


def test_cli_reports_a_bad_take_and_exits_1(export, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    bad = src / "P03-P04/clean-window/robot.bvh"
    bad.write_text(bad.read_text().replace("MOTION", "MOTON"))
    res = CliRunner().invoke(app, ["convert", str(src), "--out", str(tmp_path / "o"), "-j", "1"])
    assert res.exit_code == 1
    assert "3 converted" in res.output and "1 failed" in res.output
    assert "P03-P04_clean-window" in res.output and "robot.bvh, line" in res.output
    assert "Traceback" not in res.output


def test_rerun_with_other_options_converts_anew(export, tmp_path):
    # (mcap=True changes no record: over a converted dataset it only adds the MCAP logs,
    # tests/test_convert_sources.py)
    out = tmp_path / "out"
    convert(export[0], out, workers=1)
    again = convert(export[0], out, workers=1, lenient=True)
    assert len(again.converted) == 4 and again.skipped == []
    third = convert(export[0], out, workers=1, lenient=True)
    assert third.converted == [] and len(third.skipped) == 4
    assert json.loads((out / "dataset.json").read_text())["options"]["lenient"] is True


def test_hugging_face_datasets_reads_every_config(export, tmp_path, monkeypatch):
    """The dataset card's configs load with `datasets` as they are, with no row lost."""
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    hf = pytest.importorskip("datasets", reason="datasets is in the dev extra")
    out = tmp_path / "out"
    counts = convert(export[0], out, workers=1).manifest.counts
    expected = {"frames": counts["frames"], "takes": counts["takes"],
                "handovers": counts["handovers"], "utterances": counts["utterances"]}
    card = (out / "README.md").read_text()
    for config, rows in expected.items():
        if rows == 0:  # `datasets` cannot load an empty Parquet file: no config for it
            assert f"config_name: {config}" not in card
            continue
        d = hf.load_dataset(str(out), config, cache_dir=str(tmp_path / "hf-cache"))
        assert list(d) == ["full"] and d["full"].num_rows == rows, config
    frames = hf.load_dataset(str(out), "frames", cache_dir=str(tmp_path / "hf-cache"))["full"]
    assert len(frames[0]["positions"]) == 69 * 3 and set(frames["pair"]) == set(TAKES)


def test_any_executor_runs_the_takes(export, tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    convert(export[0], tmp_path / "serial", workers=1)
    with ThreadPoolExecutor(max_workers=2) as ex:
        report = convert(export[0], tmp_path / "threads", executor=ex)
    assert report.ok and len(report.converted) == 4
    assert _tree_bytes(tmp_path / "serial") == _tree_bytes(tmp_path / "threads")


def test_take_removed_from_source_is_removed_from_output(export, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    out = tmp_path / "out"
    convert(src, out, workers=1)
    old = out / "frames/part-P02-P01_neutral.robot.parquet"
    assert old.is_file()
    shutil.rmtree(src / "P02-P01")
    report = convert(src, out, workers=1)
    assert len(report.skipped) == 3 and not old.exists()
    assert "P02-P01_neutral" not in open_dataset(out).take_ids


def test_merge_refuses_incomplete_or_foreign_shards(export, tmp_path):
    from hands_data.errors import DatasetError

    shards = [tmp_path / f"s{i}" for i in range(3)]
    for i, d in enumerate(shards):
        convert(export[0], d, workers=1, shard=(i, 3))
    with pytest.raises(DatasetError, match=r"missing \[2\]"):
        merge(shards[:2], tmp_path / "m1")
    convert(export[0], tmp_path / "whole", workers=1)
    with pytest.raises(DatasetError, match="not a shard"):
        merge([*shards[:2], tmp_path / "whole"], tmp_path / "m2")
    victim = next((shards[0] / "frames").rglob("*.parquet"), None) or next((shards[1] / "frames").rglob("*.parquet"))
    victim.write_bytes(victim.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(DatasetError, match="sha256 differs"):
        merge(shards, tmp_path / "m3")


def test_cli_prints_paths_that_look_like_markup(export, tmp_path):
    """Rich markup in a user's path ('[/]') is printed as it is, not parsed (it raised)."""
    src, _ = export
    (tmp_path / "a[").mkdir()
    out = tmp_path / "a[" / "]c"
    r = CliRunner().invoke(app, ["convert", str(src), "--out", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert f"-> {out}" in r.output.replace("\n", "")


def test_audio_too_low_a_rate_fails_the_sync_not_the_take(export, tmp_path):
    from scipy.io import wavfile

    src = tmp_path / "src"
    shutil.copytree(export[0], src)
    wavfile.write(src / "P01-P02/mount-mic/audio.wav", 1000, np.zeros(2000, dtype=np.int16))
    report = convert(src, tmp_path / "out", workers=1)
    assert report.ok
    row = open_dataset(tmp_path / "out").takes().set_index("take_id").loc["P01-P02_mount-mic"]
    assert row.sync_status == "failed"
    assert "audio.wav: a 1000 Hz track has no band" in row.sync_error


def test_deleted_skeleton_is_rewritten_by_a_rerun(export, tmp_path):
    src, _ = export
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    for p in (out / "skeletons").glob("*.json"):
        p.unlink()
    again = convert(src, out, workers=1)  # the first take of a pairing writes its skeletons
    assert again.ok and again.converted  # (it crashed in the manifest step)
    ds = open_dataset(out)
    for t in ds.take_ids:
        for a in ds.actors(t):
            assert ds.skeleton(t, a).joints


@pytest.mark.parametrize("what", ["merge", "schemas"])
def test_output_that_is_a_file_is_an_error(export, tmp_path, what):
    target = tmp_path / "afile"
    target.write_text("mine")
    if what == "merge":
        src, _ = export
        for i in range(2):
            convert(src, tmp_path / f"s{i}", workers=1, shard=(i, 2))
        with pytest.raises(OutputExistsError, match="afile: exists and is not a folder"):
            merge([tmp_path / "s0", tmp_path / "s1"], target, force=True)
    else:
        from hands_data.schema_files import write_schemas

        with pytest.raises(OutputExistsError, match="afile: exists and is not a folder"):
            write_schemas(target)
    assert target.read_text() == "mine"


def test_shard_field_must_be_i_of_n(export, tmp_path):
    src, _ = export
    convert(src, tmp_path / "s0", workers=1, shard=(0, 1))
    m = json.loads((tmp_path / "s0" / "dataset.json").read_text())
    m["shard"] = "x"
    (tmp_path / "s0" / "dataset.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="(?s)invalid manifest.*shard"):
        merge([tmp_path / "s0"], tmp_path / "m")


def test_force_over_another_dataset_leaves_none_of_its_files(tmp_path):
    write_export(tmp_path / "a", {"P01-P02": ["mount-mic", "clean-window"]})
    write_export(tmp_path / "b", {"P05-P06": ["hammer-nail"]})
    out = tmp_path / "out"
    assert convert(tmp_path / "a", out, workers=1).ok
    with pytest.raises(OutputExistsError, match="converted from"):
        convert(tmp_path / "b", out, workers=1)
    assert convert(tmp_path / "b", out, workers=1, force=True).ok
    frames = sorted(p.relative_to(out).as_posix() for p in (out / "frames").rglob("*.parquet"))
    assert frames and all("P05-P06" in f for f in frames), frames
    ds = open_dataset(out)
    used = {f"{a.skeleton_id}.json" for e in ds.manifest.takes for a in e.take.actors}
    assert {p.name for p in (out / "skeletons").glob("*.json")} == used


def _skeleton_id_1_1(sk):
    """The skeleton id of schema 1.1 and earlier: names, parents, offsets (to 1 µm), end sites."""
    import hashlib

    h = hashlib.sha256()
    h.update("\n".join(sk.joint_names).encode())
    h.update(np.asarray([j.parent for j in sk.joints], dtype=np.int64).tobytes())
    h.update(np.round(np.asarray([j.offset for j in sk.joints]) * 1e6).astype(np.int64).tobytes())
    for e in sk.end_sites:
        h.update(f"{e.parent}:{e.name}:".encode())
        h.update(np.round(np.asarray(e.offset) * 1e6).astype(np.int64).tobytes())
    return h.hexdigest()[:16]


def test_skeleton_ids_of_schema_1_1_are_read_as_they_are(export, tmp_path, monkeypatch):
    """A 1.1 dataset names its skeletons by the older hash: readers take its ids as they are
    (never recomputing one), and a re-run converts it anew with the 1.2 ids, leaving none of
    the old skeleton files behind."""
    import hands_data.pipeline.assembly as assembly
    from hands_data.store.checks import check_dataset
    from hands_data.store.integrity import verify_dataset

    real = assembly.skeleton_from_motion

    def old_ids(motion):
        sk = real(motion)
        return sk.model_copy(update={"skeleton_id": _skeleton_id_1_1(sk)})

    src, _ = export
    out = tmp_path / "out"
    monkeypatch.setattr(assembly, "skeleton_from_motion", old_ids)
    assert convert(src, out, workers=1).ok
    monkeypatch.undo()
    manifest = json.loads((out / "dataset.json").read_text())
    manifest["schema_version"] = "1.1"
    (out / "dataset.json").write_text(json.dumps(manifest))
    old = {p.name for p in (out / "skeletons").glob("*.json")}
    ds = open_dataset(out)
    check_dataset(ds)
    assert verify_dataset(out) == []
    for t in ds.take_ids:
        for a in ds.actors(t):
            sk = ds.skeleton(t, a)
            assert f"{sk.skeleton_id}.json" in old and sk.skeleton_id != sk.content_id()
    again = convert(src, out, workers=1)
    assert again.ok and len(again.converted) == len(ds.take_ids)  # another schema: converted anew
    new = {p.name for p in (out / "skeletons").glob("*.json")}
    assert new and not new & old
    ds = open_dataset(out)
    for t in ds.take_ids:
        for a in ds.actors(t):
            sk = ds.skeleton(t, a)
            assert sk.skeleton_id == sk.content_id()


@pytest.mark.parametrize("idle", [1, 4])
def test_a_take_assembled_in_threads_or_in_one_equals_the_other(export, monkeypatch, idle):
    """``assemble_take`` reads and poses the actors in threads only where the load average
    leaves CPUs idle (``hands_data.cpus``); either way the take is the same."""
    from hands_data.pipeline import assembly
    from hands_data.pipeline.discovery import discover

    src, _ = export
    source = next(s for s in discover(src) if len(s.motions) > 1)
    monkeypatch.setattr(assembly, "idle_cpus", lambda limit=None: 1)
    one = assembly.assemble_take(source)
    calls = []

    def counted(limit=None):
        calls.append(limit)
        return idle

    monkeypatch.setattr(assembly, "idle_cpus", counted)
    other = assembly.assemble_take(source)
    assert calls  # the choice was asked for
    assert one.take == other.take and one.handovers == other.handovers
    assert [a.actor for a in one.actors] == [a.actor for a in other.actors]
    for a, b in zip(one.actors, other.actors, strict=True):
        assert a.skeleton == b.skeleton
        assert a.positions.tobytes() == b.positions.tobytes() and a.rotations.tobytes() == b.rotations.tobytes()
