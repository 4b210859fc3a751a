"""Convert joins audio sync, annotations and transcripts: checked against synth's truth.json."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from hands_data import open_dataset
from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.pipeline.conversion import convert
from hands_data.stats.sync_report import sync_report

# End to end: a synthetic session converted, synced and read back.
pytestmark = pytest.mark.slow


@pytest.fixture
def session(synthetic):
    return synthetic.session()


@pytest.fixture
def converted(synthetic):
    return synthetic.converted()


def _truths(session):
    return {t["take_id"]: t for t in (json.loads(p.read_text()) for p in sorted(session.rglob("truth.json")))}


def test_sync_recovers_true_offset_and_drift(session, converted):
    takes = converted.takes().set_index("take_id")
    for take_id, truth in _truths(session).items():
        row = takes.loc[take_id]
        assert row.sync_status == "synced" and row.sync_verdict == "good"
        assert row.sync_n_claps == 6 == len(row.sync_residuals_ms)
        entry = next(e for e in converted.manifest.takes if e.take.take_id == take_id)
        assert list(row.sync_notes) == entry.take.sync.notes
        assert abs(row.sync_offset_ns / 1e9 - truth["offset_s"]) < 0.005
        assert abs(row.sync_drift_ppm - truth["drift_ppm"]) < 20


def test_handovers_match_truth_exactly(session, converted):
    ho = converted.handovers()
    for take_id, truth in _truths(session).items():
        got = ho[ho.take_id == take_id].sort_values("start_frame")
        want = truth["segments"]
        assert len(got) == len(want)
        for (_, g), w in zip(got.iterrows(), want, strict=True):
            assert (g.kind, g.start_frame, g.end_frame, g.transfer_frame) == (
                w["kind"], w["start_frame"], w["end_frame"], w["transfer_frame"])
            assert g.duration_ns == (w["end_frame"] - w["start_frame"]) * truth["frame_period_ns"]
            np.testing.assert_allclose(g.rot_world, w["transfer_point_m"], atol=0.01)


def test_frames_carry_phase_holder_and_handover(session, converted):
    truth = next(iter(_truths(session).values()))
    holder = (session / truth["pair"] / truth["activity_id"] / "holder.csv").read_text().splitlines()[1:]
    df = converted.frames(take=truth["take_id"], actor="robot", joints=["Hips"])
    assert list(df[("holder", "")]) == [line.split(",")[1] for line in holder]
    seg = truth["segments"][0]
    inside = df[("frame", "")].between(seg["start_frame"], seg["end_frame"])
    assert set(df.loc[inside, ("phase", "")]) == {"approach", "return"}
    assert df.loc[inside, ("handover_id", "")].nunique() == 1
    assert set(df.loc[~df[("frame", "")].between(
        min(s["start_frame"] for s in truth["segments"]),
        max(s["end_frame"] for s in truth["segments"])), ("phase", "")]) == {"none"}


def test_utterances_on_the_motion_clock(session, converted):
    utt = converted.utterances()
    for take_id, truth in _truths(session).items():
        got = utt[utt.take_id == take_id].sort_values("index")
        want = truth["utterances"]
        assert list(got.text) == [u["text"] for u in want]
        np.testing.assert_allclose(got.start_ns / 1e9, [u["start_motion_s"] for u in want], atol=0.005)


def test_takes_without_audio_or_annotations_still_convert(session, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(session, src)
    first, second = sorted(p for p in (src / "P01-P02").iterdir())
    (first / "audio.wav").unlink()
    (second / "annotations.csv").unlink()
    (second / "holder.csv").unlink()
    report = convert(src, tmp_path / "out", workers=1)
    assert report.ok
    ds = open_dataset(tmp_path / "out")
    takes = ds.takes().set_index("take_id")
    a, b = takes.loc[f"P01-P02_{first.name}"], takes.loc[f"P01-P02_{second.name}"]
    assert a.sync_status == "no-audio" and not a.has_audio
    assert any("transcript" in n and "no audio sync" in n for n in a.notes)
    assert b.sync_status == "synced" and b.n_handovers == 0 and not b.has_annotations
    assert ds.frames(take=b.name, actor="robot", joints=["Hips"])[("phase", "")].isna().all()


def test_bad_annotations_fail_the_take_unless_lenient(session, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(session, src)
    take = sorted((src / "P01-P02").iterdir())[0]
    ann = take / "annotations.csv"
    lines = ann.read_text().splitlines()
    lines.append(lines[1].replace("hand-over", "hand-out", 1))
    ann.write_text("\n".join(lines) + "\n")
    report = convert(src, tmp_path / "strict", workers=1)
    assert [f.take_id for f in report.failed] == [f"P01-P02_{take.name}"]
    assert "annotations.csv" in report.failed[0].error and "hand-out" in report.failed[0].error
    lenient = convert(src, tmp_path / "lenient", workers=1, lenient=True)
    assert lenient.ok
    row = open_dataset(tmp_path / "lenient").takes().set_index("take_id").loc[f"P01-P02_{take.name}"]
    assert row.n_handovers == 0 and any("annotations" in n and "not used" in n for n in row.notes)


def test_unsyncable_audio_is_recorded_not_guessed(session, tmp_path):
    from scipy.io import wavfile

    src = tmp_path / "src"
    shutil.copytree(session, src)
    take = sorted((src / "P01-P02").iterdir())[0]
    rate, samples = wavfile.read(take / "audio.wav")
    rng = np.random.default_rng(0)
    wavfile.write(take / "audio.wav", rate, (rng.normal(0, 300, samples.shape)).astype(np.int16))
    report = convert(src, tmp_path / "out", workers=1)
    assert report.ok
    ds = open_dataset(tmp_path / "out")
    row = ds.takes().set_index("take_id").loc[f"P01-P02_{take.name}"]
    assert row.sync_status == "failed"
    assert row.sync_offset_ns is None or np.isnan(row.sync_offset_ns)
    assert row.sync_error
    report_df = sync_report(ds)
    assert report_df.iloc[0].take_id == f"P01-P02_{take.name}" and report_df.iloc[0].status == "failed"


def test_sync_report_cli(converted):
    res = CliRunner().invoke(app, ["sync-report", str(converted.root)])
    assert res.exit_code == 0, res.output
    assert "synced" in res.output and "good" in res.output


def test_sync_report_cli_never_cuts_numbers(converted):
    """A narrow console (or a pipe) still gets every take id and number whole."""
    res = CliRunner().invoke(app, ["sync-report", str(converted.root)], env={"COLUMNS": "40"})
    assert res.exit_code == 0, res.output
    df = sync_report(converted)
    for r in df.itertuples():
        assert r.take_id in res.output
        assert f"{r.offset_s:.4f}" in res.output and f"{r.drift_ppm:.1f}" in res.output
    assert "…" not in res.output


def test_hugging_face_datasets_reads_annotated_tables(converted, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    hf = pytest.importorskip("datasets", reason="datasets is in the dev extra")
    counts = converted.manifest.counts
    for config in ("handovers", "utterances", "takes"):
        d = hf.load_dataset(str(converted.root), config, cache_dir=str(tmp_path / "hf"))
        assert d["full"].num_rows == counts[config] > 0


def test_sync_report_csv_is_atomic_and_never_replaces_unasked(converted, tmp_path):
    target = tmp_path / "mine.csv"
    target.write_text("mine")
    r = CliRunner().invoke(app, ["sync-report", str(converted.root), "--csv", str(target)])
    assert r.exit_code == 2 and "pass --force" in r.output and target.read_text() == "mine"
    r = CliRunner().invoke(app, ["sync-report", str(converted.root), "--csv", str(target), "--force"])
    assert r.exit_code == 0, r.output
    assert target.read_text().startswith("take_id,pair,status")
    r = CliRunner().invoke(app, ["sync-report", str(converted.root), "--csv", str(tmp_path), "--force"])
    assert r.exit_code == 2 and "is a folder, not a file to write" in r.output
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    r = CliRunner().invoke(app, ["sync-report", str(converted.root), "--csv", str(blocker / "x.csv")])
    assert r.exit_code == 2 and "x.csv: cannot be written" in r.output
