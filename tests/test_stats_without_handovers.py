"""`stats` on a dataset without handover annotations (a raw capture before annotating): the
counts, the sync and the mocap quality check run, the handover sections are marked absent with
the reason in report.md, report.html and stats.json; one actor of unknown role (a single
converted motion file) gets a quality report; the figures label every axis and say how many
points they draw; the CLI names the report's files as they are in the report folder."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import re
import shutil
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data import stats
from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.errors import DatasetError, NoHandoversError
from hands_data.io.bvh import read_bvh, write_bvh
from hands_data.pipeline.conversion import convert
from hands_data.stats import analyse, write_report
from hands_data.stats import figures as fg
from hands_data.store.dataset import open_dataset

from .conftest import STANDARD_SESSION, corpus_files, corpus_skip_reason

REPO = Path(__file__).resolve().parents[1]
plots = pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None,
                           reason="the plots extra (matplotlib) is not installed")

#: The words every absent handover section gives (docs/stats.md), written out here.
NO_HANDOVERS = "the dataset has no handover annotations: handovers.parquet is empty"
NO_PRIMARY = "no take has an actor of role primary (e.g. a single motion file of unknown role)"
HANDOVER_SECTIONS = ("comparison", "repetitions", "durations", "transfer_points", "transfer_regions")
#: A jump planted in one take's robot participant: its root 0.6 m forward in frames 5-6 only.
JUMP_FRAMES, JUMP_M = (5, 6), 0.6
#: A stretched bone planted in the single file: RightForeArm 30 % longer in frames 60-90.
STRETCH_JOINT, STRETCH_FRAMES, STRETCH = "RightForeArm", (60, 90), 1.3


def _rewrite_bvh(path: Path, edit) -> None:  # edit(Motion) -> Motion
    m = read_bvh(path)
    write_bvh(dataclasses.replace(edit(m), actor=None), path, unit="mm", precision=6)


def _jump(m):
    tr = m.local_translations.copy()
    a, b = JUMP_FRAMES
    tr[a : b + 1, 0, 2] += JUMP_M
    return dataclasses.replace(m, local_translations=tr)


def _stretch(m):
    j = m.joint_index(STRETCH_JOINT)
    tr = m.local_translations.copy()
    a, b = STRETCH_FRAMES
    tr[a : b + 1, j] *= STRETCH
    return dataclasses.replace(m, local_translations=tr)


def _bvh_frames(path: Path) -> int:
    return int(re.search(r"Frames:\s*(\d+)", path.read_text()).group(1))


@dataclasses.dataclass(frozen=True)
class Unannotated:
    src: Path
    out: Path
    takes: list[str]      # <pair>_<activity>, from the export's folders
    jumped: str           # the take whose robot participant jumps


@pytest.fixture(scope="module")
def unannotated(synthetic, tmp_path_factory) -> Unannotated:
    """The standard synthetic session with its handover annotations (annotations.csv and the
    holder track) deleted before conversion, and a jump planted in one take."""
    root = tmp_path_factory.mktemp("unannotated")
    src = synthetic.session_copy(root / "export", STANDARD_SESSION)
    folders = sorted(p.parent for p in src.glob("*/*/primary.bvh"))
    for f in folders:
        for name in ("annotations.csv", "holder.csv"):
            (f / name).unlink()
    takes = [f"{f.parent.name}_{f.name}" for f in folders]
    _rewrite_bvh(folders[0] / "robot.bvh", _jump)
    report = convert(src, root / "dataset", workers=1)
    assert report.ok, report.failed
    return Unannotated(src=src, out=root / "dataset", takes=takes, jumped=takes[0])


@pytest.fixture(scope="module")
def result(unannotated):
    return analyse(unannotated.out, threads=1)


@pytest.fixture(scope="module")
def single(tmp_path_factory) -> tuple[Path, Path]:
    """One BVH file of one person (its role unknown) with a stretched bone, converted alone:
    (the file, the dataset)."""
    from hands_data.synth import generate_take, participants_for, write_take

    root = tmp_path_factory.mktemp("single")
    people = participants_for(1, 3)
    res = generate_take("mount-mic", seed=[3, 1, 0], primary=people[0], robot=people[1], repetitions=1,
                        activity_duration_s=(1.0, 1.5), pause_s=(0.2, 0.4), audio_rate=8000)
    write_take(res, root / "export")
    bvh = root / "capture.bvh"
    shutil.copy(root / "export" / "primary.bvh", bvh)
    _rewrite_bvh(bvh, _stretch)
    report = convert(bvh, root / "dataset", workers=1)
    assert report.ok, report.failed
    return bvh, root / "dataset"


# --- analyse -----------------------------------------------------------------------------------
def test_the_handover_sections_are_absent_with_the_reason(result):
    assert result.absent == dict.fromkeys(HANDOVER_SECTIONS, NO_HANDOVERS)
    assert not result.has_handovers
    for table in (result.comparison, result.repetitions, result.durations, result.handover_durations,
                  result.transfer_points, result.transfer_regions):
        assert len(table) == 0
    assert list(result.durations.columns) == ["level", "key", "n", "mean_s", "sd_s", "min_s", "median_s", "max_s"]
    assert "right_share" in result.transfer_regions.columns and "front_max" in result.transfer_regions.columns


def test_counts_show_every_take_and_zero_handovers(result, unannotated):
    c = result.counts
    assert (c[["handovers", "hand_over", "take_back"]] == 0).all().all()
    by = {(lv, k): n for lv, k, n in zip(c["level"], c["key"], c["takes"], strict=True)}
    pairs = [t.split("_", 1)[0] for t in unannotated.takes]
    activities = [t.split("_", 1)[1] for t in unannotated.takes]
    assert by[("all", "all")] == len(unannotated.takes) == 4
    assert {k: n for (lv, k), n in by.items() if lv == "pairing"} == {p: pairs.count(p) for p in set(pairs)}
    assert {k: n for (lv, k), n in by.items() if lv == "activity"} == {a: activities.count(a) for a in set(activities)}
    assert {k: n for (lv, k), n in by.items() if lv == "couple"} == {"P01+P02": 4}


def test_the_quality_check_runs_without_handovers(result, unannotated):
    q = result.quality
    tq = q.take_quality
    assert sorted(zip(tq["take_id"], tq["role"], strict=True)) == sorted(
        (t, r) for t in unannotated.takes for r in ("primary", "robot"))
    assert set(q.dof_motion["role"]) == {"primary", "robot"}
    jumps = q.findings[q.findings["check"] == "jump"]
    assert list(jumps["take_id"]) == [unannotated.jumped] and list(jumps["actor"]) == ["robot"]
    assert jumps["first_frame"].iloc[0] == JUMP_FRAMES[0]
    assert set(q.findings["check"]) == {"jump"}, q.findings[["take_id", "check", "message"]]
    assert list(result.sync["status"]) == ["synced"] * 4


def test_the_palm_coverage_needs_no_handovers(result, unannotated):
    assert "palm_coverage" not in result.absent
    frames = pq.read_table(unannotated.out / "takes.parquet", columns=["n_frames"]).column("n_frames").to_pylist()
    pc = result.palm_coverage.set_index(["level", "key", "hand"])
    assert pc.loc[("all", "all", "left"), "frames"] == pc.loc[("all", "all", "right"), "frames"] == sum(frames)


def test_the_functions_that_need_handovers_still_say_so(unannotated):
    ds = open_dataset(unannotated.out)
    for fn in (stats.durations, stats.transfer_regions, stats.repetitions, stats.counts):
        with pytest.raises(NoHandoversError, match=r"handovers\.parquet.*no handovers in 4 take"):
            fn(ds)


def test_a_dataset_without_takes_is_a_clear_error(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    report = convert(bad, tmp_path / "ds", workers=1)
    assert not report.ok
    with pytest.raises(DatasetError, match=r"the dataset has no takes \(1 failed in conversion"):
        analyse(tmp_path / "ds")


# --- the report ----------------------------------------------------------------------------------
def test_the_report_marks_each_handover_section_absent(result, unannotated, tmp_path):
    files = write_report(result, tmp_path / "rep", figures=False)
    md = (tmp_path / "rep" / "report.md").read_text()
    sections = dict(part.split("\n", 1) for part in re.split(r"^## ", md, flags=re.M)[1:])
    assert f"**Absent**: handover durations: {NO_HANDOVERS}." in sections["Handover durations"]
    assert "mean (s)" not in md
    assert f"**Absent**: extents of the regions of transfer: {NO_HANDOVERS}." in (
        sections["Regions of transfer and palm coverage"])
    assert "| level | group | hand | frames |" in sections["Regions of transfer and palm coverage"]
    assert f"**Absent**: repetitions per take: {NO_HANDOVERS}." in sections["Counts"]
    assert f"**Absent**: the comparison with the paper: {NO_HANDOVERS}." in sections["Dataset"]
    assert "| all | all | 4 | 0 | 0 | 0 |" in sections["Counts"]
    assert unannotated.jumped in sections["Mocap quality"] and "jump: robot: " in sections["Mocap quality"]
    page = (tmp_path / "rep" / "report.html").read_text()
    assert f"<b>Absent</b>: handover durations: {NO_HANDOVERS}." in page
    assert files.figures == ()


def test_stats_json_says_what_is_absent(result, unannotated, tmp_path):
    write_report(result, tmp_path / "rep", figures=False)
    doc = json.loads((tmp_path / "rep" / "stats.json").read_text())
    jsonschema.validate(doc, json.loads((REPO / "schemas" / "stats_report.schema.json").read_text()))
    assert doc["stats_version"] == "1.2"
    assert doc["absent"] == dict.fromkeys(HANDOVER_SECTIONS, NO_HANDOVERS)
    for key in HANDOVER_SECTIONS:
        assert doc[key] == []
    assert doc["counts"][0] == {"level": "all", "key": "all", "takes": 4, "handovers": 0, "hand_over": 0,
                                "take_back": 0}
    assert [(f["take_id"], f["check"]) for f in doc["findings"]] == [(unannotated.jumped, "jump")]
    assert len(doc["take_quality"]) == 8 and len(doc["palm_coverage"]) > 0
    wrong = dict(doc, absent={"counts": NO_HANDOVERS})  # the counts are never absent
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(wrong, json.loads((REPO / "schemas" / "stats_report.schema.json").read_text()))


@plots
def test_only_the_figures_of_present_sections_are_drawn(result, tmp_path):
    files = write_report(result, tmp_path / "rep")
    assert files.figures == ("palm_coverage", "sync_residuals")
    assert sorted(p.name for p in (tmp_path / "rep" / "figures").iterdir()) == ["palm_coverage.png",
                                                                               "sync_residuals.png"]
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "figures/durations.png" not in md and "figures/palm_coverage.png" in md


def test_a_report_with_handovers_has_nothing_absent(synthetic, tmp_path):
    r = analyse(synthetic.converted(STANDARD_SESSION).root, threads=1)
    assert r.absent == {} and r.has_handovers
    write_report(r, tmp_path / "rep", figures=False)
    doc = json.loads((tmp_path / "rep" / "stats.json").read_text())
    assert doc["absent"] == {} and len(doc["durations"]) > 0 and len(doc["comparison"]) == 11
    assert "**Absent" not in (tmp_path / "rep" / "report.md").read_text()


# --- one actor of unknown role --------------------------------------------------------------------
def test_one_actor_of_unknown_role_gets_a_quality_report(single, tmp_path):
    bvh, out = single
    manifest = json.loads((out / "dataset.json").read_text())
    (actor,) = [a for e in manifest["takes"] for a in e["take"]["actors"]]
    assert actor["role"] == "unknown"
    r = analyse(out, threads=1)
    assert r.absent == {**dict.fromkeys(HANDOVER_SECTIONS, NO_HANDOVERS), "palm_coverage": NO_PRIMARY}
    tq = r.quality.take_quality
    assert list(zip(tq["take_id"], tq["actor"], tq["role"], tq["frames"], strict=True)) == [
        ("capture", actor["name"], "unknown", _bvh_frames(bvh))]
    assert tq["moving_dof"].iloc[0] > 0 and set(r.quality.dof_motion["role"]) == {"unknown"}
    bones = r.quality.findings[r.quality.findings["check"] == "bone-length"]
    assert list(bones["subject"]) == [STRETCH_JOINT] and list(bones["actor"]) == [actor["name"]]
    assert bones["first_frame"].iloc[0] == STRETCH_FRAMES[0]
    write_report(r, tmp_path / "rep", figures=False)
    md = (tmp_path / "rep" / "report.md").read_text()
    assert f"**Absent**: palm coverage: {NO_PRIMARY}." in md and "| unknown |" in md
    assert f"->{STRETCH_JOINT} ranges" in md


# --- the CLI -------------------------------------------------------------------------------------
def test_cli_stats_without_handovers(unannotated, tmp_path):
    rep = tmp_path / "rep"
    args = ["stats", str(unannotated.out), "--report", str(rep)]
    res = CliRunner().invoke(app, args + ([] if importlib.util.find_spec("matplotlib") else ["--no-figures"]))
    assert res.exit_code == 0, res.output
    out = res.output
    assert "4 takes, 0 handovers" in out and "paper (published)" not in out
    assert (f"absent: the comparison with the paper, repetitions per take, handover durations, the handovers' "
            f"regions of transfer and extents of the regions of transfer: {NO_HANDOVERS}") in out
    assert "mocap quality: 1 findings in 1 of 4 takes" in out and unannotated.jumped in out
    line = next(x for x in out.splitlines() if x.startswith("report -> "))
    where, names = line[len("report -> "):].split(": ", 1)
    assert where == str(rep)
    listed = names.split(", ")
    assert {"stats.json", "report.md", "report.html"} <= set(listed)
    for name in listed:
        assert (rep / name).is_file(), name
    if importlib.util.find_spec("matplotlib"):
        assert "figures/sync_residuals.png" in listed and "figures/palm_coverage.png" in listed


def test_cli_stats_of_one_unknown_actor(single, tmp_path):
    _, out = single
    res = CliRunner().invoke(app, ["stats", str(out), "--report", str(tmp_path / "rep"), "--no-figures"])
    assert res.exit_code == 0, res.output
    assert "1 take, 0 handovers" in res.output and f"absent: palm coverage: {NO_PRIMARY}" in res.output
    assert "mocap quality: 2 findings in 1 of 1 takes" in res.output  # no audio, and the stretched bone
    assert f"report -> {tmp_path / 'rep'}: stats.json, report.md, report.html" in res.output


# --- figures -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def annotated(synthetic):
    return analyse(synthetic.converted(STANDARD_SESSION).root, threads=1)


@plots
def test_every_axis_of_every_figure_is_labelled(annotated):
    r = annotated
    drawn = {"transfer_locations": fg.draw_transfers(r.transfer_points), "palm_coverage": fg.draw_palms(r.palm_points),
             "durations": fg.draw_durations(r.handover_durations), "sync_residuals": fg.draw_sync_residuals(r.sync)}
    assert set(drawn) == set(fg.FIGURE_NAMES)
    for name, (fig, _) in drawn.items():
        axes = [ax for ax in fig.axes if ax.get_visible()]
        assert axes, name
        for ax in axes:
            assert ax.get_xlabel().strip() and ax.get_ylabel().strip(), (name, ax.get_title())
    (ax,) = drawn["durations"][0].axes
    assert ax.get_xlabel().startswith("activity") and ax.get_ylabel() == "handover duration (s)"


@plots
def test_the_saved_figures_are_the_drawn_ones(annotated, monkeypatch):
    """The PNG functions render what the draw_* functions return (the labels are in the PNG's
    figure): every axis of the figures :func:`render_report` writes has its labels."""
    seen: dict[str, list[tuple[str, str]]] = {}
    real = fg._png

    def spy(fig, name, title, data):
        seen[name] = [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes]
        return real(fig, name, title, data)

    monkeypatch.setattr(fg, "_png", spy)
    from hands_data.stats.report import render_report

    files, names, _ = render_report(annotated, figures=True)
    assert names == fg.FIGURE_NAMES and set(seen) == set(names)
    assert all(x and y for labels in seen.values() for x, y in labels), seen
    assert seen["durations"][0][0].startswith("activity")
    assert all(files[f"figures/{n}.png"][:8] == b"\x89PNG\r\n\x1a\n" for n in names)


@pytest.mark.parametrize(("n", "word"), [(1, "1st"), (2, "2nd"), (3, "3rd"), (4, "4th"), (10, "10th"),
                                         (11, "11th"), (12, "12th"), (13, "13th"), (21, "21st"), (22, "22nd"),
                                         (23, "23rd"), (101, "101st"), (111, "111th"), (112, "112th")])
def test_ordinal(n, word):
    assert fg.ordinal(n) == word


def _palms(frames: int) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    return pd.DataFrame({
        "take_id": ["T"] * (2 * frames), "hand": ["left"] * frames + ["right"] * frames,
        "frame": np.tile(np.arange(frames), 2), "front": rng.normal(size=2 * frames),
        "right": rng.normal(size=2 * frames), "up": rng.normal(size=2 * frames)})


@plots
@pytest.mark.parametrize(("frames", "max_points", "words"), [
    (30, 30, "30 frames (every frame drawn)"), (30, 15, "30 frames (every 2nd frame drawn)"),
    (30, 10, "30 frames (every 3rd frame drawn)"), (21, 1, "21 frames (every 21st frame drawn)"),
])
def test_the_palm_figure_says_which_frames_it_draws(frames, max_points, words):
    fig, data = fg.draw_palms(_palms(frames), max_points=max_points)
    assert words in fig.get_suptitle()
    assert "1th" not in fig.get_suptitle()
    assert len(data["left_points"]) == len(range(0, frames, data["left_step"]))


# --- a real capture -------------------------------------------------------------------------------
def test_stats_of_a_real_capturylive_fbx(tmp_path):
    """The Captury default avatar (one actor, a T-pose) converted alone: its stats run, with the
    handover sections absent and a quality report for the one actor of unknown role."""
    files = corpus_files("fbx", ".fbx")
    if not files:
        pytest.skip(corpus_skip_reason("fbx"))
    fbx = [p for p in files if p.name == "captury_defaultLive_tpose.fbx"]
    if not fbx:
        pytest.skip(f"the real-file corpus has no fbx/captury_defaultLive_tpose.fbx (in {files[0].parent})")
    report = convert(fbx[0], tmp_path / "ds", workers=1)
    assert report.ok, report.failed
    res = CliRunner().invoke(app, ["stats", str(tmp_path / "ds"), "--report", str(tmp_path / "rep"), "--no-figures"])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "rep" / "stats.json").read_text())
    assert doc["absent"] == {**dict.fromkeys(HANDOVER_SECTIONS, NO_HANDOVERS), "palm_coverage": NO_PRIMARY}
    (tq,) = doc["take_quality"]
    assert tq["role"] == "unknown" and tq["frames"] == 2 and tq["dof"] > 0
    assert doc["counts"][0]["takes"] == 1 and doc["counts"][0]["handovers"] == 0
