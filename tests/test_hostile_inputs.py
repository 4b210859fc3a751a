"""Hostile or odd input files (issue 15, items 6, 8 and 9): the folder layout confines links
to the export folder like the index layout; ids are whole-string matches; take.json's roles
are checked; error messages quote a bounded part of a huge header; float audio near the
float32 limit reads without NumPy warnings; synth writes every file with one mode.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from hands_data.errors import HandsDataError
from hands_data.pipeline.conversion import convert

from .factories import write_export

TAKES = {"P01-P02": ["mount-mic", "hammer-nail"], "P02-P01": ["neutral"], "P03-P04": ["clean-window"]}


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("export")
    write_export(root, TAKES)
    return root


@pytest.fixture()
def src(export: Path, tmp_path: Path) -> Path:
    s = tmp_path / "src"
    shutil.copytree(export, s)
    return s


def test_folder_layout_links_leaving_the_source_are_refused(src: Path, tmp_path: Path) -> None:
    secret = tmp_path / "secret.csv"
    secret.write_text("segment,kind,repetition,start_frame,end_frame,transfer_frame\n1,hand-over,1,1,5,3\n")
    take = src / "P01-P02/mount-mic"
    (take / "annotations.csv").symlink_to(secret)
    (take / "transcript.srt").symlink_to(tmp_path / "gone.srt")  # a dangling link: not found
    inside = src / "P02-P01/neutral"
    (inside / "transcript.srt").write_text("1\n00:00:00,100 --> 00:00:00,500\nprimary: hi\n")
    (src / "P03-P04/clean-window/transcript.srt").symlink_to(inside / "transcript.srt")  # inside
    report = convert(src, tmp_path / "out", workers=1)
    (f,) = report.failed
    assert f.take_id == "P01-P02_mount-mic" and "leads outside the export folder" in f.error
    assert "annotations.csv" in f.error and os.path.realpath(secret) in f.error
    assert sorted(report.converted) == ["P01-P02_hammer-nail", "P02-P01_neutral", "P03-P04_clean-window"]
    takes = {e.take.take_id: e.take for e in report.manifest.takes}
    assert takes["P03-P04_clean-window"].transcript == "P03-P04/clean-window/transcript.srt"  # inside


def test_take_json_with_an_unknown_actor_role_fails_the_take_clearly(src: Path, tmp_path: Path) -> None:
    take = src / "P09-P10/mount-mic"
    take.mkdir(parents=True)
    (take / "take.fbx").write_bytes(b"not read")
    (take / "take.json").write_text(json.dumps({"actors": {"primary": "a", "helper": "b"}}))
    report = convert(src, tmp_path / "out", workers=1)
    (f,) = report.failed
    assert f.error_type == "InputError" and "'actors' has roles ['helper']" in f.error


@pytest.mark.parametrize("take_id", ["P01-P02_x\n", "P01-P02_x\r", "a/b", None, 7])
def test_a_bad_take_id_in_take_json_fails_that_take(src: Path, tmp_path: Path, take_id: object) -> None:
    """A take.json 'take_id' that is not an id (a trailing newline, a slash, not text) fails
    its own take, naming the take.json; the other takes convert."""
    (src / "P01-P02/mount-mic/take.json").write_text(json.dumps({"take_id": take_id}))
    report = convert(src, tmp_path / "out", workers=1)
    (f,) = report.failed
    assert f.take_id == "P01-P02_mount-mic" and f.error_type == "InputError"
    assert "P01-P02/mount-mic/take.json: 'take_id'" in f.error and "must be text of" in f.error
    assert len(report.converted) == 3


def test_a_take_id_given_twice_names_both_folders(src: Path, tmp_path: Path) -> None:
    (src / "P01-P02/mount-mic/take.json").write_text(json.dumps({"take_id": "P02-P01_neutral"}))
    with pytest.raises(HandsDataError, match=r"'P02-P01_neutral' appears twice \(P0.-P0./\S+ and P0.-P0./\S+\)"):
        convert(src, tmp_path / "out", workers=1)


@pytest.mark.parametrize(("actors", "match"), [
    ({"primary": "a", "robot": "a"}, "maps both roles to namespace 'a'"),
    ({"primary": "a"}, "names no namespace for robot"),
])
def test_take_json_actors_name_two_namespaces(src: Path, tmp_path: Path, actors: dict, match: str) -> None:
    take = src / "P09-P10/mount-mic"
    take.mkdir(parents=True)
    (take / "take.fbx").write_bytes(b"not read")
    (take / "take.json").write_text(json.dumps({"actors": actors}))
    report = convert(src, tmp_path / "out", workers=1)
    (f,) = report.failed
    assert f.error_type == "InputError" and match in f.error


def test_synth_writes_every_file_with_the_same_mode(tmp_path: Path) -> None:
    from hands_data.synth import generate_session

    generate_session(tmp_path / "s", pairings=2, activities=1, format="both", audio_rate=8000,
                     repetitions=1, activity_duration_s=(0.3, 0.4), pause_s=(0.2, 0.3), workers=1)
    modes = {p.suffix: p.stat().st_mode & 0o777 for p in (tmp_path / "s").rglob("*") if p.is_file()}
    assert {".bvh", ".fbx", ".wav", ".csv", ".srt"} <= set(modes)
    assert len(set(modes.values())) == 1, modes


def test_float_audio_near_the_float32_limit_reads_without_warnings(tmp_path: Path) -> None:
    """Found by the fuzzer: a float WAV whose samples are finite but whose sums overflow
    float32 gave NumPy overflow warnings (the finite check, the mono mix)."""
    import warnings

    from scipy.io import wavfile

    from hands_data.io.audio import read_audio, read_audio_windows

    x = np.full((800, 2), 3e38, dtype=np.float32)
    x[::2] *= -1
    wavfile.write(tmp_path / "loud.wav", 8000, x)
    wavfile.write(tmp_path / "huge64.wav", 8000, np.full(800, 1e300))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        samples, rate = read_audio(tmp_path / "loud.wav")
        assert rate == 8000 and np.isfinite(samples).all()
        (mono,) = read_audio_windows(tmp_path / "loud.wav", [(0.0, 0.05)], mono=True).segments
        np.testing.assert_array_equal(mono, x[:400, 0])  # the mean of two equal channels
        with pytest.raises(HandsDataError, match=r"huge64.wav: non-finite sample \(inf\) at sample 0"):
            read_audio(tmp_path / "huge64.wav")  # beyond float32: named, not a warning


@pytest.mark.parametrize("name", ["annotations.csv", "index.csv"])
def test_an_error_quotes_a_bounded_part_of_a_huge_header(src: Path, tmp_path: Path, name: str) -> None:
    header = ",".join(f"column{i}" for i in range(200_000))
    if name == "index.csv":
        (src / "index.csv").write_text(header + "\n")
        with pytest.raises(HandsDataError) as ei:
            convert(src, tmp_path / "out", workers=1)
    else:
        from hands_data.io.annotations import read_annotations

        p = tmp_path / name
        p.write_text(header + "\n1,2\n")
        with pytest.raises(HandsDataError) as ei:
            read_annotations(p, take_id="t", frame_period_ns=40_000_000, n_frames=10)
    msg = str(ei.value)
    assert name in msg and "unknown columns ['column0'" in msg and "and 199992 more" in msg
    assert len(msg) < 1000
