"""`hands-data render`: the GIF's frames, size and timing, the phase captions and subtitles (as
strings and as pixels), the span and rate options, and the refusals (an existing file without
--force, a bad take id, an MP4 without ffmpeg, a place inside the dataset, matplotlib missing).

One converted synthetic dataset (``SMALL_SESSION``, one activity), rendered small (320x240 at
5 fps: every fifth frame) so that a whole take draws in a few seconds.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from hands_data.cli.main import app
from hands_data.errors import DatasetError, ExportError, MissingExtraError, OutputExistsError, OutputPlaceError
from hands_data.stats import render as render_module
from hands_data.stats.render import (
    TRANSFER_MARK_S,
    Moment,
    ffmpeg_available,
    parse_moment,
    parse_size,
    plan_render,
    render_take,
)

from .conftest import SMALL_SESSION

pytestmark = pytest.mark.skipif(importlib.util.find_spec("matplotlib") is None,
                                reason="the plots extra (matplotlib) is not installed")

RECIPE: dict[str, object] = {**SMALL_SESSION, "activities": 1}  # the dataset of test_dataset_validation
SIZE = (320, 240)
FPS = 5.0  # every fifth frame of a 25 Hz take
runner = CliRunner()


@pytest.fixture(scope="module")
def dataset(synthetic):
    return synthetic.converted(RECIPE)


@pytest.fixture(scope="module")
def take(dataset) -> str:
    return dataset.take_ids[0]


@pytest.fixture(scope="module")
def rendered(dataset, take, tmp_path_factory):
    """The whole first take as a GIF, and its frames decoded (RGB arrays)."""
    out = tmp_path_factory.mktemp("render") / "take.gif"
    result = render_take(dataset.root, take, out, fps=FPS, size=SIZE)
    with Image.open(out) as im:
        frames, durations = [], []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info.get("duration"))
            frames.append(np.asarray(im.convert("RGB")).astype(np.int16))
    return result, frames, durations


def _expected_captions(dataset, take: str, frames: np.ndarray) -> list[str]:
    """The caption of each frame, from handovers.parquet by the rule of docs/render.md."""
    h = dataset.handovers()
    h = h[h["take_id"] == take].sort_values("start_frame")
    of = h["kind"].value_counts().to_dict()
    rows, seen = [], {}
    for r in h.itertuples():
        seen[r.kind] = seen.get(r.kind, 0) + 1
        rows.append((r.kind, seen[r.kind], int(r.start_frame), int(r.transfer_frame), int(r.end_frame)))
    mark = round(TRANSFER_MARK_S * 25)
    out = []
    for f in frames:
        hit = [x for x in rows if x[2] <= f <= x[4]]
        if not hit:
            out.append("")
            continue
        kind, n, _, tf, _ = hit[0]
        word = "transfer" if abs(f - tf) <= mark else "approach" if f < tf else "return"
        out.append(f"{kind} {n}/{of[kind]}: {word}")
    return out


def _crop(frame: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    left, top, right, bottom = box
    return frame[top:bottom, left:right]


def _near(pixels: np.ndarray, colour: str, tol: int = 40) -> int:
    rgb = np.array([int(colour[i : i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(pixels - rgb).max(axis=-1) <= tol).sum())


# --- the picture ------------------------------------------------------------------------------
def test_the_gif_has_one_frame_per_fifth_take_frame_at_its_size_and_pace(dataset, take, rendered):
    result, frames, durations = rendered
    n = int(dataset.takes().set_index("take_id").loc[take, "n_frames"])
    assert result.n_frames == len(frames) == (n - 1) // 5 + 1
    assert list(result.plan.frames) == list(range(0, n, 5))
    assert result.size == SIZE and frames[0].shape == (SIZE[1], SIZE[0], 3)
    assert set(durations) == {200}  # 5 fps: 200 ms a frame, the take's own speed
    assert result.size_bytes == result.path.stat().st_size > 0
    # the people move: the scene changes from frame to frame
    scene = result.regions["scene"]
    moved = [not np.array_equal(_crop(a, scene), _crop(b, scene)) for a, b in zip(frames, frames[1:], strict=False)]
    assert sum(moved) > 0.8 * len(moved)


def test_the_captions_follow_the_handovers_table(dataset, take, rendered):
    result, _, _ = rendered
    plan = result.plan
    assert plan.captions == _expected_captions(dataset, take, plan.frames)
    words = {c.split(": ")[1] for c in plan.captions if c}
    assert words == {"approach", "transfer", "return"}
    assert "" in plan.captions


def test_the_caption_and_the_phase_colour_are_in_the_pixels(rendered):
    result, frames, _ = rendered
    plan, box, scene = result.plan, result.regions["caption"], result.regions["scene"]
    idle = [k for k, c in enumerate(plan.captions) if not c]
    caption_regions = [_crop(f, box) for f in frames]
    # the caption region is the same in every idle frame, and different in every other
    for k in idle[1:]:
        assert np.array_equal(caption_regions[k], caption_regions[idle[0]]), k
    for k, c in enumerate(plan.captions):
        if c:
            assert not np.array_equal(caption_regions[k], caption_regions[idle[0]]), k
    # the caption's box and the robot participant's arm take the phase's colour
    colours = {"approach": "#e07b00", "transfer": "#d62728", "return": "#2e9e44"}
    for k, phase in enumerate(plan.phases):
        if phase in colours:
            assert _near(caption_regions[k], colours[phase]) > 200, (k, phase)
            assert _near(_crop(frames[k], scene), colours[phase]) > 15, (k, phase)
        else:
            assert all(_near(_crop(frames[k], scene), c) == 0 for c in colours.values()), k


def test_the_subtitles_are_the_utterances_being_said(dataset, take, rendered):
    result, frames, _ = rendered
    plan = result.plan
    u = dataset.utterances()
    u = u[u["take_id"] == take]
    t_ns = plan.frames * 40_000_000
    for k, t in enumerate(t_ns):
        said = [f"{r.speaker}: {r.text}" for r in u.itertuples() if r.start_ns <= t <= r.end_ns]
        assert plan.subtitles[k] == " / ".join(said), k
        # the subtitle's dark box is drawn exactly when something is said
        assert (_near(_crop(frames[k], result.regions["subtitle"]), "#2b2b2b", 8) > 100) == bool(said), k
    assert any(plan.subtitles) and not all(plan.subtitles)


# --- the options ------------------------------------------------------------------------------
def test_start_end_and_fps_choose_the_frames(dataset, take):
    plan = plan_render(dataset.root, take, start=Moment(2.0), end=parse_moment("100f"))
    assert list(plan.frames) == list(range(50, 101)) and plan.fps == 25
    plan = plan_render(dataset.root, take, start=parse_moment("1.5s"), end=3.0, fps=12.5)
    assert list(plan.frames) == list(range(38, 75, 2))  # 1.5 s is frame 37.5, rounded to even: 38
    last = plan_render(dataset.root, take, start=parse_moment("10f"), end=1e6, fps=25)
    n = int(dataset.takes().set_index("take_id").loc[take, "n_frames"])
    assert last.frames[0] == 10 and last.frames[-1] == n - 1  # an end past the take: its end
    with pytest.raises(ExportError, match="at most the take's rate"):
        plan_render(dataset.root, take, fps=50)
    with pytest.raises(ExportError, match="past its end"):
        plan_render(dataset.root, take, start=Moment(n, "f"))
    with pytest.raises(ExportError, match="before start"):
        plan_render(dataset.root, take, start=Moment(5.0), end=Moment(4.0))
    with pytest.raises(ExportError, match="before its first frame"):
        plan_render(dataset.root, take, start=Moment(-1.0))


def test_moments_and_sizes_are_parsed_or_refused():
    assert parse_moment("12.5") == Moment(12.5, "s") == parse_moment(" 12.5s ")
    assert parse_moment("300f") == Moment(300.0, "f") and parse_moment("300F").frame(25) == 300
    assert Moment(1.02).frame(25) == 26
    for bad in ("", "-1", "1.5f", "12 s s", "abc", "1e3"):
        with pytest.raises(ValueError):
            parse_moment(bad)
    assert parse_size("640x480") == (640, 480) and parse_size("320X240") == (320, 240)
    for bad in ("640", "640x", "0x0", "100x100", "99999x480", "640*480"):
        with pytest.raises(ValueError):
            parse_size(bad)


# --- refusals ---------------------------------------------------------------------------------
def _cli(*args: object):
    return runner.invoke(app, ["render", *(str(a) for a in args)])


def test_an_existing_file_is_kept_without_force_and_replaced_with_it(dataset, take, tmp_path):
    out = tmp_path / "take.gif"
    out.write_bytes(b"mine")
    r = _cli(dataset.root, take, "-o", out, "--end", "10f", "--size", "160x120")
    assert r.exit_code == 2 and "--force" in r.output and "exists" in r.output, r.output
    assert out.read_bytes() == b"mine"
    with pytest.raises(OutputExistsError) as e:
        render_take(dataset.root, take, out, end=Moment(10, "f"))
    assert e.value.remedy == "force"
    r = _cli(dataset.root, take, "-o", out, "--end", "10f", "--size", "160x120", "--force")
    assert r.exit_code == 0, r.output
    with Image.open(out) as im:
        assert im.n_frames == 11 and im.size == (160, 120)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.gif"]  # no temporary left
    again = render_take(dataset.root, take, tmp_path / "again.gif", end=Moment(10, "f"), size=(160, 120))
    assert again.path.read_bytes() == out.read_bytes()  # the same picture, the same bytes


def test_a_failed_render_leaves_the_old_file_and_no_temporary(dataset, take, tmp_path):
    out = tmp_path / "take.gif"
    out.write_bytes(b"mine")

    class Stop(Exception):
        pass

    def progress(done: int, total: int) -> None:
        if done == 3:
            raise Stop

    with pytest.raises(Stop):
        render_take(dataset.root, take, out, end=Moment(10, "f"), size=(160, 120), force=True, progress=progress)
    assert out.read_bytes() == b"mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.gif"]


def test_a_bad_take_id_lists_the_takes(dataset, take, tmp_path):
    r = _cli(dataset.root, take + "x", "-o", tmp_path / "t.gif")
    assert r.exit_code == 2
    for t in dataset.take_ids:
        assert t in r.output
    assert f"did you mean {take}?" in r.output
    assert not (tmp_path / "t.gif").exists()
    with pytest.raises(DatasetError, match="no take 'nope'"):
        plan_render(dataset.root, "nope")


def test_an_mp4_without_ffmpeg_names_it_and_suggests_a_gif(dataset, take, tmp_path, monkeypatch):
    monkeypatch.setattr(render_module, "ffmpeg_available", lambda: False)
    r = _cli(dataset.root, take, "-o", tmp_path / "t.mp4")
    assert r.exit_code == 2 and "ffmpeg" in r.output and ".gif" in r.output, r.output
    assert not (tmp_path / "t.mp4").exists()


@pytest.mark.skipif(not ffmpeg_available(), reason="ffmpeg is not installed")
def test_an_mp4_with_ffmpeg(dataset, take, tmp_path):
    out = tmp_path / "t.mp4"
    result = render_take(dataset.root, take, out, end=Moment(1.0), size=(160, 120))
    data = out.read_bytes()
    assert result.n_frames == 26 and data[4:8] == b"ftyp" and result.size_bytes == len(data)
    with pytest.raises(ExportError, match="even width and height"):
        render_take(dataset.root, take, tmp_path / "odd.mp4", size=(161, 120))
    # ffmpeg refusing the codec: its words, the file asked for named, nothing left behind
    import matplotlib

    with matplotlib.rc_context({"animation.codec": "no-such-codec"}):
        with pytest.raises(ExportError, match=r"bad\.mp4: ffmpeg failed: .*no-such-codec"):
            render_take(dataset.root, take, tmp_path / "bad.mp4", end=Moment(1.0), size=(160, 120))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.mp4"]


def test_other_suffixes_places_inside_the_dataset_and_no_matplotlib_are_refused(dataset, take, tmp_path,
                                                                                   monkeypatch):
    with pytest.raises(ExportError, match=r"\.gif or \.mp4"):
        render_take(dataset.root, take, tmp_path / "t.png")
    with pytest.raises(OutputPlaceError, match="inside a dataset"):
        render_take(dataset.root, take, dataset.root / "t.gif")
    assert not (dataset.root / "t.gif").exists()
    monkeypatch.setattr(render_module, "matplotlib_available", lambda: False)
    with pytest.raises(MissingExtraError, match="plots"):
        render_take(dataset.root, take, tmp_path / "t.gif")
    assert not Path(tmp_path / "t.gif").exists()
