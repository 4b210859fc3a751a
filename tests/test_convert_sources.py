"""A conversion and its sources: a take whose audio is unreadable or missing converts its
motion, ``read_fbx`` of a missing file, the source recorded relative to the dataset (no local
path in shared outputs, none across the file-system root), re-runs over a converted dataset
(``--mcap`` adds only the MCAP logs, a schema 1.0 dataset is taken over), shards converted
into different folders merge, a dataset far from its source still exports MCAP, and the card's
default config. (The wording of a missing corpus: ``test_corpus_skips.py``.)"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from hands_data.errors import MissingSourceError
from hands_data.pipeline.conversion import convert, merge
from hands_data.store.dataset import open_dataset

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def session(synthetic):
    """The shared small synthetic session (2 pairings x 2 activities); copy before changing."""
    return synthetic.session()


def _copy(session: Path, to: Path) -> Path:
    shutil.copytree(session, to)
    return to


def _takes(root: Path):
    return open_dataset(root).takes().set_index("take_id")


# --- a take with an unreadable WAV ----------------------------------------------------------------
@pytest.mark.parametrize("lenient", [False, True], ids=["strict", "lenient"])
@pytest.mark.parametrize("mcap", [False, True], ids=["windows", "whole-track"])
def test_unreadable_wav_converts_the_motion_and_fails_only_the_sync(session, tmp_path, lenient, mcap):
    src = _copy(session, tmp_path / "src")
    take_dir = sorted((src / "P01-P02").iterdir())[0]
    (take_dir / "audio.wav").write_bytes(b"RIFF\x04\x00\x00\x00junk")  # not a WAV
    missing = sorted((src / "P02-P01").iterdir())[0]
    (missing / "audio.wav").unlink()
    report = convert(src, tmp_path / "out", workers=1, lenient=lenient, mcap=mcap)
    assert report.ok, report.failed  # the motion is good: the take converts
    takes = _takes(tmp_path / "out")
    broken = takes.loc[f"P01-P02_{take_dir.name}"]
    assert broken.has_audio and broken.sync_status == "failed"
    assert "audio.wav: not a readable WAV" in broken.sync_error
    assert broken.n_frames > 0
    assert open_dataset(tmp_path / "out").positions(broken.name, "robot").shape[0] == broken.n_frames
    absent = takes.loc[f"P02-P01_{missing.name}"]
    assert not absent.has_audio and absent.sync_status == "no-audio"
    # the columns agree for every take: "no-audio" exactly when the take has no audio file
    assert ((takes.sync_status == "no-audio") == ~takes.has_audio).all()
    assert (takes.loc[takes.has_audio & (takes.sync_status != "failed"), "sync_status"] == "synced").all()


# --- the card, re-runs, missing sources, the recorded source root ---------------------------------
def test_card_marks_a_default_config(synthetic):
    yaml = pytest.importorskip("yaml", reason="pyyaml comes with datasets (dev extra)")
    card = (synthetic.converted().root / "README.md").read_text()
    header = yaml.safe_load(card.split("---")[1])
    configs = header["configs"]
    assert [c["config_name"] for c in configs if c.get("default")] == ["frames"]
    assert next(c for c in configs if c["config_name"] == "frames")["data_files"][0]["path"] == "frames/*.parquet"


def test_convert_mcap_over_a_converted_dataset_adds_the_mcap_files_only(session, tmp_path):
    out = tmp_path / "out"
    first = convert(session, out, workers=1)
    assert first.ok
    frames = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted((out / "frames").glob("*.parquet"))}
    again = convert(session, out, workers=1, mcap=True)
    assert again.ok and again.converted == []
    assert sorted(again.mcap_added) == sorted(again.skipped) == sorted(first.converted)
    # no take was converted again: every frames file is the same file, untouched
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in frames} == frames
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["options"]["mcap"] is True
    listed = {o["path"] for e in manifest["takes"] for o in e["outputs"]}
    assert {f"mcap/{t}.mcap" for t in first.converted} <= listed
    # the same MCAP logs as a conversion that wrote them in its workers, byte for byte
    fresh = tmp_path / "fresh"
    assert convert(session, fresh, workers=1, mcap=True).ok
    for t in first.converted:
        assert (out / "mcap" / f"{t}.mcap").read_bytes() == (fresh / "mcap" / f"{t}.mcap").read_bytes()
    third = convert(session, out, workers=1, mcap=True)
    assert third.converted == [] and third.mcap_added == [] and len(third.skipped) == len(first.converted)


def test_read_fbx_of_a_missing_file_is_missing_source_error(tmp_path):
    from hands_data.io.bvh import read_bvh
    from hands_data.io.fbx import read_fbx

    with pytest.raises(MissingSourceError, match=r"missing\.fbx: FBX file not found") as e:
        read_fbx(tmp_path / "missing.fbx")
    assert e.value.path == tmp_path / "missing.fbx"
    with pytest.raises(MissingSourceError, match="is a folder"):
        read_fbx(tmp_path)
    with pytest.raises(MissingSourceError):  # as read_bvh does
        read_bvh(tmp_path / "missing.bvh")


def test_source_root_is_relative_and_no_local_path_is_published(session, tmp_path):
    src = _copy(session, tmp_path / "raw" / "session").resolve()
    bad = sorted((src / "P01-P02").iterdir())[1]
    lines = (bad / "primary.bvh").read_text().splitlines()
    (bad / "primary.bvh").write_text("\n".join(lines[:-3]) + "\n")  # short: fails strict
    (sorted((src / "P01-P02").iterdir())[0] / "audio.wav").write_bytes(b"not a wav")
    out = (tmp_path / "converted" / "ds").resolve()
    report = convert(src, out, workers=1)  # absolute paths given: messages name files in src
    assert [f.take_id for f in report.failed] == [f"P01-P02_{bad.name}"]
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["source_root"] == "../../raw/session"
    assert open_dataset(out).source_root == src
    local = str(tmp_path.resolve())
    for name in ("dataset.json", "README.md", "takes.parquet", "handovers.parquet", "utterances.parquet"):
        assert local.encode() not in (out / name).read_bytes(), name
    assert "P01-P02/" in manifest["failed"][0]["error"]  # named relative to the source folder
    # dataset and source moved together: the re-run still knows its source
    (tmp_path / "elsewhere").mkdir()
    for name in ("raw", "converted"):
        shutil.move(tmp_path / name, tmp_path / "elsewhere" / name)
    moved = tmp_path / "elsewhere" / "converted" / "ds"
    assert open_dataset(moved).source_root == (tmp_path / "elsewhere" / "raw" / "session").resolve()
    again = convert(tmp_path / "elsewhere" / "raw" / "session", moved, workers=1)
    assert again.converted == [] and len(again.skipped) == len(report.converted)


def test_a_dataset_of_schema_1_0_is_read_and_taken_over(session, tmp_path):
    """1.0 datasets (frames/pair=<pair>/, an absolute source_root) open as they are, and a
    re-run over one rewrites it in the flat layout, leaving no pair= folder behind."""
    import pandas as pd

    out = tmp_path / "old"
    assert convert(session, out, workers=1).ok
    manifest = json.loads((out / "dataset.json").read_text())
    manifest["schema_version"] = "1.0"
    manifest["source_root"] = str(session.resolve())
    for e in manifest["takes"]:
        for o in e["outputs"]:
            if o["path"].startswith("frames/"):
                old = f"frames/pair={e['take']['pair']}/{o['path'].split('/', 1)[1]}"
                (out / old).parent.mkdir(parents=True, exist_ok=True)
                (out / o["path"]).rename(out / old)
                o["path"] = old
    (out / "dataset.json").write_text(json.dumps(manifest))
    ds = open_dataset(out)
    t = ds.take_ids[0]
    assert ds.positions(t, "robot").shape[1] == 69 and len(ds.frames(take=t, actor="primary")) > 0
    assert ds.source_root == session.resolve()
    again = convert(session, out, workers=1)  # same source: no --force needed; a new layout
    assert again.ok and len(again.converted) == len(ds.take_ids)
    assert not list((out / "frames").glob("pair=*"))
    assert len(pd.read_parquet(out / "frames")) == again.manifest.counts["frames"]


def test_merge_of_shards_in_different_folders(session, tmp_path):
    """Each shard records the source relative to itself; merge compares the folders."""
    shards = []
    for i in range(2):
        d = tmp_path / f"job{i}" / ("nested/" * i) / f"s{i}"  # at different depths
        assert convert(session, d, workers=1, shard=(i, 2)).ok
        shards.append(d)
    assert len({json.loads((d / "dataset.json").read_text())["source_root"] for d in shards}) == 2
    whole = tmp_path / "whole"
    convert(session, whole, workers=1)
    merged = tmp_path / "merged"
    merge(shards, merged)
    assert (merged / "dataset.json").read_bytes() == (whole / "dataset.json").read_bytes()


def test_source_root_across_the_file_system_root_is_the_name_only(tmp_path):
    from hands_data.store.layout import resolve_source_root, same_source, source_root_record

    # a relative path from /elsewhere/ds to /tmp/.../session would spell the absolute path
    src = tmp_path / "session"
    assert source_root_record(src, "/elsewhere-hands-data/ds") == "session"
    assert source_root_record(src, tmp_path / "ds") == "../session"
    assert resolve_source_root("/elsewhere-hands-data/ds", "session") is None
    assert resolve_source_root(tmp_path / "ds", "../session") == src.resolve()
    assert resolve_source_root(tmp_path / "ds", str(src)) == src.resolve()  # 1.0: absolute
    assert same_source("/elsewhere-hands-data/ds", "session", src)
    assert not same_source("/elsewhere-hands-data/ds", "session", tmp_path / "other")
    assert not same_source(tmp_path / "ds", "../session", tmp_path / "x" / "session")


def test_a_dataset_naming_only_its_source_exports_mcap_without_it(synthetic, tmp_path):
    from hands_data.export.from_dataset import export_dataset_mcap

    out = tmp_path / "ds"
    shutil.copytree(synthetic.converted().root, out)
    manifest = json.loads((out / "dataset.json").read_text())
    manifest["source_root"] = "session"  # as recorded far from its source
    (out / "dataset.json").write_text(json.dumps(manifest))
    ds = open_dataset(out)
    assert ds.source_root is None
    take = ds.take_ids[0]
    report = export_dataset_mcap(ds, [take])
    assert report.ok
    from mcap.reader import make_reader

    with open(out / "mcap" / f"{take}.mcap", "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert "records only the name of its source folder (session)" in meta["take"]["notes"]
