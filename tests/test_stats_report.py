"""The stats report: files, figures (valid PNGs of the stated size, the arrays they plot),
stats.json against its JSON Schema, a self-contained report.html, overwrite rules, the
figure-less path and the `hands-data stats` command."""

from __future__ import annotations

import importlib.util
import json
import re
import struct
from pathlib import Path

import jsonschema
import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.errors import MissingExtraError, OutputExistsError
from hands_data.stats import analyse, write_report
from hands_data.stats import figures as fg
from hands_data.store.dataset import open_dataset

from .stats_data import DAMAGED, sparse_dataset, stats_dataset

REPO = Path(__file__).resolve().parents[1]
#: the figures need the plots extra; without it the tables are still written (tested below)
plots = pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None,
                           reason="the plots extra (matplotlib) is not installed")
FIGURES = fg.FIGURE_NAMES


@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory):
    return stats_dataset(synthetic, tmp_path_factory)


@pytest.fixture(scope="module")
def result(data):
    return analyse(open_dataset(data.out))


@pytest.fixture(scope="module")
def report(result, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, write_report(result, out)


def _png_size(path: Path) -> tuple[int, int]:
    b = path.read_bytes()
    assert b[:8] == b"\x89PNG\r\n\x1a\n" and b[12:16] == b"IHDR"
    return struct.unpack(">II", b[16:24])


@plots
def test_report_files_and_figure_sizes(report):
    out, files = report
    assert files.figures == FIGURES
    for name in ("report.md", "report.html", "stats.json"):
        assert (out / name).is_file()
    for name in FIGURES:
        assert _png_size(out / "figures" / f"{name}.png") == fg.FIGURE_SIZE_PX == (1600, 800)
    md = (out / "report.md").read_text()
    for name in FIGURES:
        assert f"(figures/{name}.png)" in md
    assert not list(out.glob(".*.tmp")) and not list((out / "figures").glob(".*.tmp"))


@plots
def test_stats_json_validates_against_its_schema(report, data):
    out, _ = report
    schema = json.loads((REPO / "schemas" / "stats_report.schema.json").read_text())
    doc = json.loads((out / "stats.json").read_text())
    jsonschema.validate(doc, schema)
    assert doc["format"] == "hands-data-stats" and doc["dataset"]["takes"] == len(data.truths())
    assert [f["name"] for f in doc["figures"]] == list(FIGURES)
    assert {f["width_px"] for f in doc["figures"]} == {1600}
    # a number the schema cannot see: every handover is there
    assert len(doc["transfer_points"]) == sum(len(t["segments"]) for t in data.truths().values())
    bad = dict(doc, counts=[{**doc["counts"][0], "takes": -1}])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


@plots
def test_report_html_is_self_contained(report):
    out, _ = report
    html = (out / "report.html").read_text()
    assert 'src="http' not in html and "<link" not in html and "<script" not in html
    assert not re.search(r"https?://", html)
    assert not re.search(r'(?:src|href)\s*=\s*"(?!data:)', html)
    assert html.count('src="data:image/png;base64,') == len(FIGURES)
    assert "paper" in html and "2.244" in html


@plots
def test_report_shows_the_findings_and_the_paper(report):
    out, _ = report
    md = (out / "report.md").read_text()
    for take in DAMAGED:
        assert take in md
    assert "3HANDS paper (CHI 2025), published figures" in md
    assert "nan" not in md.lower().replace("nano", "")


@plots
def test_figure_data_transfer_locations(result, data):
    """The plotted points are the stored rot_hip (x left, y up, z front: the synthetic pelvis
    turns about Y only) of every handover, read here with pyarrow."""
    f = fg.transfer_figure(result.transfer_points)
    ho = pq.read_table(data.out / "handovers.parquet").to_pandas().set_index("handover_id")
    rot = np.stack(ho.loc[f.data["handover_id"], "rot_hip"].to_numpy())
    np.testing.assert_allclose(f.data["right"], -rot[:, 0], atol=1e-6)
    np.testing.assert_allclose(f.data["front"], rot[:, 2], atol=1e-6)
    np.testing.assert_allclose(f.data["up"], rot[:, 1], atol=1e-6)
    assert sorted(f.data["handover_id"]) == sorted(ho.index)
    assert list(f.data["activity_id"]) == list(ho.loc[f.data["handover_id"], "activity_id"])


@plots
def test_figure_data_palms(result, data):
    """Every k-th frame is drawn; a drawn point is the palm (mean of Hand, Index1, Pinky1) in
    the Hips' heading frame, recomputed here from the Parquet row with scipy."""
    from scipy.spatial.transform import Rotation

    f = fg.palm_figure(result.palm_points, max_points=500)
    for hand, side in (("left", "Left"), ("right", "Right")):
        takes, frames, pts = f.data[f"{hand}_take_id"], f.data[f"{hand}_frame"], f.data[f"{hand}_points"]
        step = f.data[f"{hand}_step"]
        n_all = int((result.palm_points["hand"] == hand).sum())
        assert len(pts) == -(-n_all // step) <= 500 and step > 1
        for k in (0, 7, len(pts) - 1):
            path = next((data.out / "frames").glob(f"**/part-{takes[k]}.primary.parquet"))
            t = pq.read_table(path)
            names = json.loads(t.schema.metadata[b"hands_data.joint_names"])
            pos = np.array(t.column("positions")[int(frames[k])].as_py()).reshape(-1, 3)
            quat = np.array(t.column("rotations")[int(frames[k])].as_py()).reshape(-1, 4)
            palm = pos[[names.index(f"{side}Hand"), names.index(f"{side}HandIndex1"),
                        names.index(f"{side}HandPinky1")]].mean(0)
            j = names.index("Hips")
            fwd = Rotation.from_quat(quat[j]).apply([0.0, 0.0, 1.0])
            local = Rotation.from_euler("y", np.arctan2(fwd[0], fwd[2])).inv().apply(palm - pos[j])
            np.testing.assert_allclose(pts[k], [local[2], -local[0], local[1]], atol=1e-5)


@plots
def test_figure_data_durations(result, data):
    """Per activity, the plotted durations are (end - start) frames x 40 ms of every handover
    of that activity, from handovers.parquet and takes.parquet read here."""
    f = fg.duration_figure(result.handover_durations)
    ho = pq.read_table(data.out / "handovers.parquet").to_pandas()
    for act, values in zip(f.data["activity_id"], f.data["durations_s"], strict=True):
        rows = ho[ho["activity_id"] == act]
        want = (rows["end_frame"] - rows["start_frame"]).to_numpy() * 0.04
        np.testing.assert_allclose(np.sort(values), np.sort(want), atol=1e-9)
    assert "hammer-nail" in set(f.data["activity_id"])


@plots
def test_figure_data_sync_residuals(result, data):
    f = fg.sync_residual_figure(result.sync)
    manifest = json.loads((data.out / "dataset.json").read_text())
    res = {e["take"]["take_id"]: e["take"]["sync"]["residuals_ms"] for e in manifest["takes"]}
    assert sorted(f.data["take_id"]) == sorted(res)
    for t, r in zip(f.data["take_id"], f.data["residuals_ms"], strict=True):
        np.testing.assert_array_equal(r, res[t])
    assert f.data["unsynced"] == []


@plots
def test_figures_take_the_papers_numbers_from_paper_py(result, monkeypatch):
    """The paper's limits drawn (lines and their labels) are stats.paper's: other numbers there
    give other figures."""
    import dataclasses

    other = dataclasses.replace(fg.PAPER, rot_front_max_m=0.61, rot_right_max_m=0.37, rot_up_max_m=0.55,
                                rot_up_max_head_m=0.9, handover_duration_mean_s=2.5, handover_duration_sd_s=0.7)
    texts: list[str] = []
    real = fg._png

    def spy(fig, name, title, data):
        for ax in fig.axes:
            texts.extend(t.get_text() for t in ax.texts)
            texts.extend(ax.get_legend_handles_labels()[1])
        return real(fig, name, title, data)

    monkeypatch.setattr(fg, "PAPER", other)
    monkeypatch.setattr(fg, "_png", spy)
    fg.transfer_figure(result.transfer_points)
    fg.duration_figure(result.handover_durations)
    shown = "\n".join(texts)
    for label in ("paper: 0.37 m right, 0.61 m front", "paper: hip level", "paper: 0.55 m above",
                  "paper: 0.9 m (head activities)", "paper: 2.5 ± 0.7 s"):
        assert label in shown, shown
    assert "0.45" not in shown and "0.8 m" not in shown and "2.244" not in shown


@plots
def test_an_existing_report_needs_force(result, report):
    out, _ = report
    before = (out / "stats.json").read_bytes()
    with pytest.raises(OutputExistsError, match="holds a stats report already") as e:
        write_report(result, out, figures=False)
    assert e.value.remedy == "force"
    assert (out / "stats.json").read_bytes() == before
    files = write_report(result, out, figures=False, force=True)
    assert files.figures == ()
    with pytest.raises(OutputExistsError, match="not a folder"):
        write_report(result, out / "report.md")


def test_without_matplotlib_the_tables_are_written(result, tmp_path, monkeypatch):
    monkeypatch.setattr(fg, "matplotlib_available", lambda: False)
    files = write_report(result, tmp_path / "r")
    assert files.figures == () and not (tmp_path / "r" / "figures").exists()
    assert "pip install 'hands-data[plots]'" in (tmp_path / "r" / "report.md").read_text()
    assert json.loads((tmp_path / "r" / "stats.json").read_text())["figures"] == []
    with pytest.raises(MissingExtraError, match=r"hands-data\[plots\]"):
        write_report(result, tmp_path / "r2", figures=True)
    assert not (tmp_path / "r2").exists()


@plots
def test_empty_activity_in_the_report(tmp_path_factory, tmp_path):
    ds = open_dataset(sparse_dataset(tmp_path_factory))
    r = analyse(ds)
    write_report(r, tmp_path, figures=False)
    md = (tmp_path / "report.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("| activity | Neutral pose | 0 |"))
    assert line == "| activity | Neutral pose | 0 |  |  |  |  |  |"
    doc = json.loads((tmp_path / "stats.json").read_text())
    neutral = next(d for d in doc["durations"] if d["key"] == "neutral")
    assert neutral == {"level": "activity", "key": "neutral", "n": 0, "mean_s": None, "sd_s": None,
                       "min_s": None, "median_s": None, "max_s": None}
    f = fg.duration_figure(r.handover_durations, ["mount-mic", "neutral"])
    assert list(f.data["activity_id"]) == ["mount-mic", "neutral"]
    assert [v.size for v in f.data["durations_s"]] == [2, 0]


@plots
def test_cli_stats(data, tmp_path):
    runner = CliRunner()
    res = runner.invoke(app, ["stats", str(data.out), "--report", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    assert "paper (published)" in res.output and "2.244" in res.output
    assert "5 findings in 5 of" in res.output
    assert (tmp_path / "rep" / "report.html").is_file() and (tmp_path / "rep" / "figures" / "durations.png").is_file()
    import hands_data.stats.analysis as analysis

    def no_analysis(*a, **k):  # an existing report is refused first
        raise AssertionError("analysed before the report folder was checked")

    real, analysis.analyse = analysis.analyse, no_analysis
    try:
        again = runner.invoke(app, ["stats", str(data.out), "--report", str(tmp_path / "rep")])
    finally:
        analysis.analyse = real
    assert again.exit_code == 2 and "--force" in again.output and "holds a stats report already" in again.output
    forced = runner.invoke(app, ["stats", str(data.out), "--report", str(tmp_path / "rep"), "--force", "--no-figures"])
    assert forced.exit_code == 0, forced.output
    # the sync report of the same dataset still works
    sync = runner.invoke(app, ["sync-report", str(data.out), "--limit", "3"])
    assert sync.exit_code == 0 and "P03-P04_picture-low" in sync.output


def test_cli_stats_bad_input(tmp_path, tmp_path_factory):
    runner = CliRunner()
    res = runner.invoke(app, ["stats", str(tmp_path)])
    assert res.exit_code == 2 and "not a converted dataset" in res.output
    no_ho = sparse_dataset(tmp_path_factory, with_handovers=False)
    res = runner.invoke(app, ["stats", str(no_ho)])  # what needs no handovers runs; the rest is absent
    assert res.exit_code == 0 and "0 handovers" in res.output and "absent:" in res.output


def _rewrite(path: Path, change) -> None:
    path.chmod(0o644)
    pq.write_table(change(pq.read_table(path)), path)


def test_a_non_finite_value_in_a_table_is_named(data, tmp_path):
    import shutil

    import pyarrow as pa

    from hands_data.errors import DatasetError

    ds = tmp_path / "ds"
    shutil.copytree(data.out, ds)

    def nan_rot(t: pa.Table) -> pa.Table:
        rot = t.column("rot_world").to_pylist()
        rot[0] = [float("nan"), 0.0, 0.0]
        i = t.schema.get_field_index("rot_world")
        return t.set_column(i, t.schema.field(i), pa.array(rot, t.schema.field(i).type))

    _rewrite(ds / "handovers.parquet", nan_rot)
    r = analyse(open_dataset(ds))
    with pytest.raises(DatasetError, match=r"the report cannot record transfer_points\.0\.\w+ = None .*handover_id "):
        write_report(r, tmp_path / "rep", figures=False)


def test_frames_of_unequal_rows_are_named(data, tmp_path):
    import shutil

    import pyarrow as pa

    from hands_data.errors import DatasetError

    ds = tmp_path / "ds"
    shutil.copytree(data.out, ds)
    f = sorted((ds / "frames").glob("*.primary.parquet"))[0]

    def ragged(t: pa.Table) -> pa.Table:
        pos = t.column("positions").to_pylist()
        pos[3] = pos[3][:-1]
        i = t.schema.get_field_index("positions")
        return t.set_column(i, pa.field("positions", pa.list_(pa.float32())), pa.array(pos, pa.list_(pa.float32())))

    _rewrite(f, ragged)
    with pytest.raises(DatasetError, match=rf"{f.name}: column positions: row 3 holds \d+ values, row 0 \d+"):
        analyse(open_dataset(ds), threads=1)
