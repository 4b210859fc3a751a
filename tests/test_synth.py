"""The synthetic session generator: layout, formats, determinism, and truth against the files.

Truth is checked against what the files say (FK of the written BVH, the WAV samples, the CSVs),
never against the generator's own constants. Small sessions only (1 pairing x 2 activities,
one cycle, short pauses) so that the module stays fast.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from hands_data import synth
from hands_data.domain.motion import Motion
from hands_data.domain.records import ACTIVITIES
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import ExportError, OutputExistsError
from hands_data.kinematics.rotations import rotmat_to_euler
from hands_data.synth.session import _pair_members

SMALL = dict(pairings=1, activities=2, repetitions=1, activity_duration_s=(1.5, 2.5),
             pause_s=(0.3, 0.6), audio_rate=16000)
TAKE_FILES = {"primary.bvh", "robot.bvh", "audio.wav", "annotations.csv", "holder.csv",
              "transcript.srt", "truth.json"}


def _hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> synth.SessionSummary:
    calls: list[tuple[int, int]] = []
    s = synth.generate_session(tmp_path_factory.mktemp("synth") / "s", seed=3, workers=1,
                               progress=lambda d, n: calls.append((d, n)), **SMALL)
    assert calls == [(1, 2), (2, 2)]
    return s


def _read_bvh(path: Path) -> Motion:
    from hands_data.io.bvh import read_bvh

    return read_bvh(path)


def _palm(m: Motion, side: str) -> np.ndarray:
    idx = [m.joint_index(n) for n in CAPTURY69.roles[f"{side}_palm"]]
    return m.world_positions()[:, idx].mean(axis=1)


def _truth(take_dir: Path) -> dict:
    return json.loads((take_dir / "truth.json").read_text())


# ---- determinism ---------------------------------------------------------------------------------
def test_same_seed_gives_identical_files_whatever_the_workers(session, tmp_path):
    again = synth.generate_session(tmp_path / "again", seed=3, workers=2, **SMALL)
    assert _hashes(session.root) == _hashes(again.root)


def test_different_seed_differs(session, tmp_path):
    other = synth.generate_session(tmp_path / "other", seed=4, **SMALL)
    a, b = _hashes(session.root), _hashes(other.root)
    assert a.keys() == b.keys()
    differing = [k for k in a if a[k] != b[k] and not k.endswith("session.json")]
    assert len(differing) == len(a) - 1


def test_generate_take_in_memory_is_deterministic():
    a = synth.generate_take("hammer-nail", seed=[5, 1], repetitions=1, audio_rate=16000)
    b = synth.generate_take("hammer-nail", seed=[5, 1], repetitions=1, audio_rate=16000)
    assert np.array_equal(a.audio, b.audio)
    for role in ("primary", "robot"):
        assert np.array_equal(a.motions[role].local_rotations, b.motions[role].local_rotations)
    assert a.truth == b.truth


# ---- the output folder ---------------------------------------------------------------------------
def test_refuses_a_non_empty_folder_unless_overwrite(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match="not empty"):
        synth.generate_session(out, **SMALL)
    synth.generate_session(out, overwrite=True, **SMALL)
    assert (out / "keep.txt").read_text() == "mine"  # not ours: never deleted
    # a second overwrite with fewer activities removes the takes the first one listed
    synth.generate_session(out, overwrite=True, **{**SMALL, "activities": 1})
    assert not (out / "P01-P02" / ACTIVITIES[1].activity_id).exists()
    assert (out / "P01-P02" / ACTIVITIES[0].activity_id / "truth.json").is_file()


def test_fbx_format_fails_before_writing_when_the_writer_is_missing(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "hands_data.io.fbx", None)
    out = tmp_path / "f"
    with pytest.raises(ExportError, match="write_fbx"):
        synth.generate_session(out, format="both", **SMALL)
    assert not out.exists() or not any(out.iterdir())
    with pytest.raises(ValueError, match="format"):
        synth.generate_session(tmp_path / "g", format="obj", **SMALL)  # type: ignore[arg-type]


def test_fbx_format_writes_one_take_fbx(tmp_path):
    res = synth.generate_take("neutral", seed=1, repetitions=1, pause_s=(0.3, 0.4),
                              activity_duration_s=(1.0, 1.5), audio=False)
    files = {p.name for p in synth.write_take(res, tmp_path, format="fbx")}
    assert "take.fbx" in files and "primary.bvh" not in files
    assert (tmp_path / "take.fbx").stat().st_size > 0


# ---- layout and formats ---------------------------------------------------------------------------
def test_layout_is_the_documented_one(session):
    root = session.root
    assert session.pairings == ("P01-P02",)
    assert session.take_ids == ["P01-P02_mount-mic", "P01-P02_sunscreen-face"]
    for info in session.takes:
        assert info.folder == root / info.pair / info.activity_id
        assert {p.name for p in info.folder.iterdir()} == TAKE_FILES
        assert {p.name for p in info.files} == TAKE_FILES
    meta = json.loads((root / "session.json").read_text())
    assert meta["seed"] == 3 and meta["generator_version"] == synth.SYNTH_VERSION
    assert [p["participant_id"] for p in meta["participants"]] == ["P01", "P02"]
    for p in meta["participants"]:
        assert 1.60 <= p["height_m"] <= 1.90
    assert meta["pairings"] == [{"pair": "P01-P02", "primary": "P01", "robot": "P02"}]
    assert [t["path"] for t in meta["takes"]] == ["P01-P02/mount-mic", "P01-P02/sunscreen-face"]


def test_pairings_are_couples_in_both_orders():
    people = synth.participants_for(4, seed=0)
    assert [p.participant_id for p in people] == ["P01", "P02", "P03", "P04"]
    assert [_pair_members(i) for i in range(4)] == [(0, 1), (1, 0), (2, 3), (3, 2)]
    assert synth.participants_for(4, seed=0) == people
    assert synth.participants_for(4, seed=1) != people


def test_bvh_is_captury69_in_millimetres_at_25_hz(session):
    take = session.takes[0].folder
    text = (take / "primary.bvh").read_text()
    assert text.startswith("HIERARCHY\nROOT Hips\n")
    assert "Frame Time: 0.04\n" in text
    m = _read_bvh(take / "primary.bvh")
    assert m.source_unit == "mm" and m.frame_period_ns == 40_000_000
    assert list(m.joint_names) == CAPTURY69.joint_names
    assert m.n_frames == _truth(take)["n_frames"]
    # body scale: the same participant has the same bones as primary and as robot
    meta = json.loads((session.root / "session.json").read_text())
    height = {p["participant_id"]: p["height_m"] for p in meta["participants"]}
    rest = np.array([j.rest_offset for j in CAPTURY69.joints])
    r = _read_bvh(take / "robot.bvh")
    np.testing.assert_allclose(m.offsets, rest * height["P01"] / 1.75, atol=1e-8)
    np.testing.assert_allclose(r.offsets, rest * height["P02"] / 1.75, atol=1e-8)


def test_annotation_holder_and_transcript_files(session):
    for info in session.takes:
        truth = _truth(info.folder)
        lines = (info.folder / "annotations.csv").read_text().splitlines()
        assert lines[0] == "segment,kind,repetition,start_frame,end_frame,transfer_frame"
        rows = [r.split(",") for r in lines[1:]]
        assert [r[1] for r in rows] == ["hand-over", "take-back"]
        for r, s in zip(rows, truth["segments"], strict=True):
            assert [int(r[0]), r[1], int(r[2]), int(r[3]), int(r[4]), int(r[5])] == [
                s["segment"], s["kind"], s["repetition"], s["start_frame"], s["end_frame"],
                s["transfer_frame"]]
        holder = (info.folder / "holder.csv").read_text().splitlines()
        assert holder[0] == "frame,holder"
        assert [int(h.split(",")[0]) for h in holder[1:]] == list(range(truth["n_frames"]))
        assert {h.split(",")[1] for h in holder[1:]} <= {"primary", "robot", "none"}

        srt = (info.folder / "transcript.srt").read_text()
        cues = re.findall(
            r"(\d+)\n(\d\d):(\d\d):(\d\d),(\d{3}) --> (\d\d):(\d\d):(\d\d),(\d{3})\n(\w+): (.+)\n", srt)
        assert len(cues) == len(truth["utterances"]) >= 1
        for k, (c, u) in enumerate(zip(cues, truth["utterances"], strict=True), start=1):
            assert int(c[0]) == k
            start = int(c[1]) * 3600 + int(c[2]) * 60 + int(c[3]) + int(c[4]) / 1000
            end = int(c[5]) * 3600 + int(c[6]) * 60 + int(c[7]) + int(c[8]) / 1000
            assert (start, end, c[9], c[10]) == pytest.approx((u["start_s"], u["end_s"], u["speaker"], u["text"]))
            assert c[9] in ("primary", "robot")
            # transcript is on the audio clock: motion time = (audio - offset) / (1 + drift)
            t_motion = (start - truth["offset_s"]) / (1 + truth["drift_ppm"] * 1e-6)
            assert t_motion == pytest.approx(u["start_motion_s"], abs=1e-9)
            assert 0 <= u["start_motion_s"] < u["end_motion_s"] <= truth["n_frames"] * 0.04


def test_audio_is_mono_16_bit_with_clap_transients_at_the_true_times(session):
    for info in session.takes:
        truth = _truth(info.folder)
        with wave.open(str(info.folder / "audio.wav")) as w:
            assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, 16000)
            x = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(float) / 32768
        assert x.shape[0] == truth["audio_samples"]
        assert x.shape[0] / 16000 > truth["offset_s"] + truth["n_frames"] * 0.04
        assert 0.5 <= truth["offset_s"] <= 3.0 and 10 <= abs(truth["drift_ppm"]) <= 80
        scale = 1 + truth["drift_ppm"] * 1e-6
        np.testing.assert_allclose(
            truth["claps_audio_s"], truth["offset_s"] + scale * np.array(truth["claps_motion_s"]),
            rtol=0, atol=1e-12)
        floor = np.sqrt(np.mean(x[: int(0.3 * 16000)] ** 2))
        for c in truth["claps_audio_s"]:
            i = int(c * 16000)
            before = np.abs(x[i - 80: i - 1]).max()  # 5 ms before the onset: quiet
            after = np.abs(x[i + 1: i + 160]).max()  # 10 ms after: loud
            assert after > 20 * max(before, floor)
        # speech is there, and quieter than the claps
        u = truth["utterances"][0]
        seg = x[int(u["start_s"] * 16000): int(u["end_s"] * 16000)]
        assert 5 * floor < np.sqrt(np.mean(seg**2)) < 0.5


# ---- truth against the motion files ---------------------------------------------------------------
def test_segments_and_holder_agree(session):
    for info in session.takes:
        truth = _truth(info.folder)
        n = truth["n_frames"]
        holder = [h.split(",")[1] for h in (info.folder / "holder.csv").read_text().splitlines()[1:]]
        changes = [f for f in range(1, n) if holder[f] != holder[f - 1]]
        assert changes == [s["transfer_frame"] for s in truth["segments"]]
        assert holder[0] == "robot"
        prev_end = -1
        for s in truth["segments"]:
            assert prev_end < s["start_frame"] < s["transfer_frame"] < s["end_frame"] < n
            prev_end = s["end_frame"]
            assert holder[s["transfer_frame"]] == ("primary" if s["kind"] == "hand-over" else "robot")
            assert holder[s["transfer_frame"] - 1] == ("robot" if s["kind"] == "hand-over" else "primary")
            assert s["end_s"] - s["start_s"] >= synth.HANDOVER_DURATION_MIN_S
            assert s["start_frame"] == int(np.floor(s["start_s"] / 0.04 + 0.5))


def test_claps_are_where_the_palms_are_closest(session):
    for info in session.takes:
        truth = _truth(info.folder)
        m = _read_bvh(info.folder / "primary.bvh")
        d = np.linalg.norm(_palm(m, "right") - _palm(m, "left"), axis=1)
        claps = np.array(truth["claps_motion_s"])
        assert len(claps) == 6
        gaps = np.diff(claps)
        assert np.all((gaps[[0, 1, 3, 4]] > 0.39) & (gaps[[0, 1, 3, 4]] < 0.61))
        assert claps[2] < truth["segments"][0]["start_s"] and claps[3] > truth["segments"][-1]["end_s"]
        for c in claps:
            f = int(round(c / 0.04))
            k = f - 3 + int(np.argmin(d[f - 3: f + 4]))
            y0, y1, y2 = d[k - 1], d[k], d[k + 1]
            t_min = (k + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)) * 0.04
            assert abs(t_min - c) < 0.004  # sub-frame: parabola through the closest three frames
            assert d[k] < 0.05  # the hands meet
            assert d[k - 6] > 0.08 and d[k + 6] > 0.08  # and part between claps


def test_hands_meet_at_the_transfers(session):
    for info in session.takes:
        truth = _truth(info.folder)
        p = _palm(_read_bvh(info.folder / "primary.bvh"), "right")
        r = _palm(_read_bvh(info.folder / "robot.bvh"), "right")
        dist = np.linalg.norm(p - r, axis=1)
        for s in truth["segments"]:
            f = s["transfer_frame"]
            assert 0.02 < dist[f] < 0.10
            np.testing.assert_allclose((p[f] + r[f]) / 2, s["transfer_point_m"], atol=0.01)
            # the robot's hand is at rest (far) at segment start and end, and moving in between
            assert dist[s["start_frame"]] > dist[f] + 0.15
            assert dist[s["end_frame"]] > dist[f] + 0.15


def test_robot_sits_at_the_primarys_right_hip(session):
    take = session.takes[0].folder
    p, r = _read_bvh(take / "primary.bvh"), _read_bvh(take / "robot.bvh")
    wp, wr = p.world_positions(), r.world_positions()
    hips_rot = p.world_rotations()[:, p.joint_index("Hips")]
    rel = np.einsum("fba,fb->fa", hips_rot,
                    wr[:, r.joint_index("RightArm")] - wp[:, p.joint_index("RightUpLeg")])
    lateral, height = -rel[:, 0], (wr[:, r.joint_index("RightArm")] - wp[:, p.joint_index("Hips")])[:, 1]
    assert 0.15 < np.median(lateral) < 0.25  # ~20 cm to the primary's right (-x in its frame)
    assert abs(np.median(height)) < 0.05  # at the primary's hip height
    # seated: hips lower than the primary's, thighs near horizontal, knees bent, feet near the floor
    assert np.median(wr[:, 0, 1]) < np.median(wp[:, 0, 1]) - 0.25
    for side in ("Left", "Right"):
        hip, knee, ankle = (wr[:, r.joint_index(f"{side}{j}")] for j in ("UpLeg", "Leg", "Foot"))
        thigh, shin = knee - hip, ankle - knee
        assert np.all(np.abs(np.degrees(np.arcsin(thigh[:, 1] / np.linalg.norm(thigh, axis=1)))) < 36)
        cos_knee = np.einsum("fi,fi->f", thigh, shin) / np.linalg.norm(thigh, axis=1) / np.linalg.norm(shin, axis=1)
        assert np.all(np.degrees(np.arccos(cos_knee)) > 55)
        assert np.all(wr[:, r.joint_index(f"{side}ToeBase"), 1] < 0.2)
    # the primary stands on the floor
    assert np.all(np.abs(wp[:, p.joint_index("LeftToeBase"), 1]) < 0.01)


def _heading_deg(rot: np.ndarray) -> np.ndarray:
    """Heading (degrees about +Y) of the forward (+Z) axis of world rotations ``(F, 3, 3)``."""
    return np.degrees(np.unwrap(np.arctan2(rot[:, 0, 2], rot[:, 2, 2])))


def test_the_pelvis_sways_and_turns_smoothly_on_the_floor(session):
    """A few cm of sway and up to about 15 degrees of turn (on top of the take's placement of up
    to 5 cm and 5 degrees), smooth, upright, on the floor; read from the written BVH."""
    for info in session.takes:
        p = _read_bvh(info.folder / "primary.bvh")
        hips = p.world_positions()[:, p.joint_index("Hips")]
        rot = p.world_rotations()[:, p.joint_index("Hips")]
        sway = np.ptp(hips, axis=0)
        assert np.all((sway[[0, 2]] > 0.01) & (sway[[0, 2]] < 0.10)), sway  # metres, x and z
        assert sway[1] < 1e-6  # no bob: the feet stay on the floor
        assert np.linalg.norm(hips[:, [0, 2]], axis=1).max() < 0.05 + 0.05 * np.sqrt(2)
        yaw = _heading_deg(rot)
        assert 3.0 < np.ptp(yaw) < 30.0 and np.abs(yaw).max() < 15.0 + 5.0
        np.testing.assert_allclose(rot[:, :, 1], np.broadcast_to([0.0, 1.0, 0.0], (p.n_frames, 3)), atol=1e-6)
        # smooth: slow turns and shifts, no jerks (per frame and per frame squared, 25 Hz)
        assert np.abs(np.diff(yaw)).max() < 1.0 and np.abs(np.diff(yaw, 2)).max() < 0.1
        step = np.diff(hips, axis=0)
        assert np.linalg.norm(step, axis=1).max() < 0.005
        assert np.linalg.norm(np.diff(step, axis=0), axis=1).max() < 5e-4


def test_the_robot_participant_keeps_its_seat_at_the_moving_hip(session):
    """The robot participant's root follows the primary's pelvis: in the pelvis frame its place
    and heading stay put while both move in the world."""
    for info in session.takes:
        p, r = _read_bvh(info.folder / "primary.bvh"), _read_bvh(info.folder / "robot.bvh")
        hp, hr = p.world_positions()[:, 0], r.world_positions()[:, 0]
        rp, rr = p.world_rotations()[:, 0], r.world_rotations()[:, 0]
        place = np.einsum("fba,fb->fa", rp, hr - hp)  # the robot's root in the primary's pelvis frame
        turn = np.einsum("fba,fbc->fac", rp, rr)
        np.testing.assert_allclose(place, np.broadcast_to(place[0], place.shape), atol=1e-6)
        np.testing.assert_allclose(turn, np.broadcast_to(turn[0], turn.shape), atol=1e-6)
        assert np.linalg.norm(np.ptp(hr, axis=0)) > 0.02  # while the seat moves in the world
        assert np.ptp(_heading_deg(rr)) > 3.0


# ---- joint limits ---------------------------------------------------------------------------------
_BY_NAME = {j.name: j for j in CAPTURY69.joints}


def _limit_violations(m: Motion, tol_deg: float = 3.0) -> dict[str, int]:
    """Frames per joint whose local rotation is not a product of the joint's free axes within
    the profile's limits (the profile mirrors the left side's limits). For 3-axis joints
    either Tait-Bryan solution may be the one in range."""
    bad = {}
    for j, name in enumerate(m.joint_names):
        jp = _BY_NAME[name]
        axes = jp.rotation_axes
        if not axes or jp.parent is None:
            continue
        rot = m.local_rotations[:, j]
        order = "".join(axes) + "".join(a for a in "XYZ" if a not in axes)
        e = rotmat_to_euler(rot, order, extrinsic=False)
        lim = np.array(jp.rotation_limits_deg)
        k = len(axes)

        def within(e: np.ndarray, lim: np.ndarray = lim, k: int = k) -> np.ndarray:
            ok = np.all((e[:, :k] >= lim[:, 0] - tol_deg) & (e[:, :k] <= lim[:, 1] + tol_deg), axis=1)
            return ok & np.all(np.abs(e[:, k:]) < tol_deg, axis=1) if k < 3 else ok

        ok = within(e)
        if k == 3:
            wrap = lambda a: (a + 180.0) % 360.0 - 180.0  # noqa: E731
            ok |= within(np.stack([wrap(e[:, 0] + 180), wrap(180 - e[:, 1]), wrap(e[:, 2] + 180)], 1))
        if not ok.all():
            bad[name] = int((~ok).sum())
    return bad


@pytest.mark.parametrize("activity", [a.activity_id for a in ACTIVITIES])
def test_joints_stay_within_the_profile_limits(activity):
    res = synth.generate_take(activity, seed=[11, len(activity)], repetitions=1,
                              activity_duration_s=(3.0, 4.0), pause_s=(0.3, 0.5), audio=False)
    for role, m in res.motions.items():
        assert _limit_violations(m) == {}, role


# ---- the activity shapes the primary's hand --------------------------------------------------------
def _activity_palm(activity: str, seed: int) -> tuple[np.ndarray, Motion]:
    res = synth.generate_take(activity, seed=seed, repetitions=2, activity_duration_s=(4.0, 5.0),
                              pause_s=(0.3, 0.5), audio=False)
    m = res.motions["primary"]
    palm = _palm(m, "right")
    t = np.arange(m.n_frames) * 0.04
    sel = np.zeros(m.n_frames, bool)
    for a0, a1 in res.plan.activity:
        sel |= (t > a0 + 0.6) & (t < a1 - 0.6)
    # into the primary's body frame (its Hips), so placement jitter does not matter
    hips = m.world_positions()[:, 0]
    rot = m.world_rotations()[:, 0]
    local = np.einsum("fba,fb->fa", rot, palm - hips)
    return local[sel], m


def test_activity_height_distance_and_range_show_in_the_hand():
    stats = {}
    for a in ACTIVITIES:
        local, m = _activity_palm(a.activity_id, seed=2)
        chest = m.world_positions()[:, m.joint_index("Spine3")] - m.world_positions()[:, 0]
        head = m.world_positions()[:, m.joint_index("Head")] - m.world_positions()[:, 0]
        stats[a.activity_id] = (a, local, float(np.median(chest[:, 1])), float(np.median(head[:, 1])))
    for a, local, chest_y, head_y in stats.values():
        centre = np.median(local, axis=0)
        if a.height is None:
            assert centre[1] < chest_y - 0.25  # neutral: hand down by the side
            assert np.ptp(local, axis=0).max() < 0.03
            continue
        ref = chest_y if a.height.value == "torso" else head_y
        assert abs(centre[1] - ref) < 0.1, a.activity_id
        forward = centre[2]
        if a.distance.value == "on-body":
            assert 0.12 < forward < 0.25, a.activity_id  # 5-10 cm off the chest / face
        else:
            assert 0.33 < forward < 0.5, a.activity_id
    spread = {k: float(np.ptp(v[1], axis=0).max()) for k, v in stats.items()}
    for a, *_ in stats.values():
        if a.motion_range is not None:
            lo, hi = {"small": (0.03, 0.12), "medium": (0.12, 0.35), "large": (0.35, 0.75)}[a.motion_range.value]
            assert lo < spread[a.activity_id] < hi, (a.activity_id, spread[a.activity_id])


# ---- timing statistics --------------------------------------------------------------------------
def test_handover_durations_match_the_paper():
    d = np.concatenate([synth.plan_take(seed=[s, 9]).handover_durations() for s in range(300)])
    assert d.shape == (1800,)
    assert abs(d.mean() - synth.HANDOVER_DURATION_MEAN_S) < 0.07
    assert abs(d.std() - synth.HANDOVER_DURATION_STD_S) < 0.08
    assert d.min() >= synth.HANDOVER_DURATION_MIN_S


def test_default_take_length_and_cycles():
    plan = synth.plan_take("paint-wall-low", seed=0)
    assert 38 < plan.t_end < 75
    assert [h.kind for h in plan.handovers] == ["hand-over", "take-back"] * 3
    assert [h.repetition for h in plan.handovers] == [1, 1, 2, 2, 3, 3]


def test_long_take_has_the_asked_duration():
    res = synth.generate_long_take(120.0, seed=1, audio=False)
    assert res.truth.n_frames == 3000
    assert len(res.truth.segments) >= 10
    assert res.truth.claps_motion_s[-1] < 120.0
    assert res.audio is None and res.truth.audio_samples > 120 * 48000


# ---- the package face and its layering -------------------------------------------------------------
@pytest.mark.parametrize(("old", "new"), [("TakePlan", "Timeline"), ("TakeResult", "GeneratedTake"),
                                          ("TakeInfo", "SessionTake")])
def test_old_class_names_are_deprecated_aliases(old, new):
    with pytest.warns(DeprecationWarning, match=f"synth.{old} is deprecated.*synth.{new}"):
        cls = getattr(synth, old)
    assert cls is getattr(synth, new)
    assert old not in synth.__all__ and new in synth.__all__
    with pytest.raises(AttributeError, match="no_such_name"):
        synth.no_such_name  # noqa: B018


def test_every_public_name_is_there():
    for name in synth.__all__:
        assert getattr(synth, name) is not None, name


_ALLOWED_BELOW = {"errors", "conventions", "_version", "atomic", "kinematics", "records",
                  "skeleton_profile", "motion", "io", "synth"}


def test_synth_imports_only_from_below_it():
    import ast

    root = Path(synth.__file__).parent
    found: dict[str, set[str]] = {}
    for f in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(), filename=str(f))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0
                     else [])
            for n in names:
                parts = n.split(".")
                if parts[0] == "hands_data":  # the module below the root (or below domain/)
                    below = parts[2] if len(parts) > 2 and parts[1] == "domain" else parts[1] if len(parts) > 1 else ""
                    found.setdefault(f.name, set()).add(below)
                assert parts[0] not in ("typer", "rich", "torch"), (f.name, n)
            assert not (isinstance(node, ast.ImportFrom) and node.level), f"{f.name}: relative import"
    assert found, "no imports seen: the walk is broken"
    bad = {f: mods - _ALLOWED_BELOW for f, mods in found.items() if mods - _ALLOWED_BELOW}
    assert bad == {}


def test_write_take_writes_every_file_atomically(tmp_path, monkeypatch):
    import hands_data.atomic as atomic

    replaced: list[Path] = []
    real = os.replace

    def spy(src: str | Path, dst: str | Path) -> None:
        replaced.append(Path(dst))
        real(src, dst)

    monkeypatch.setattr(atomic.os, "replace", spy)
    res = synth.generate_take("neutral", seed=2, repetitions=1, pause_s=(0.3, 0.4),
                              activity_duration_s=(1.0, 1.5), audio_rate=8000)
    files = synth.write_take(res, tmp_path / "t", format="both")
    assert {p.name for p in files} == TAKE_FILES | {"take.fbx"}
    assert sorted(replaced) == sorted(files)
    assert sorted(p.name for p in (tmp_path / "t").iterdir()) == sorted(p.name for p in files)
    mask = os.umask(0)
    os.umask(mask)
    assert {p.stat().st_mode & 0o777 for p in files} == {0o666 & ~mask}


def test_a_non_empty_folder_is_refused_in_library_terms(tmp_path):
    (tmp_path / "x").write_text("")
    with pytest.raises(OutputExistsError) as e:
        synth.generate_session(tmp_path, **SMALL)
    msg = str(e.value)
    assert str(tmp_path) in msg and "not empty" in msg
    assert "--" not in msg and "pass " not in msg and "=True" not in msg
    assert e.value.remedy == "force" and e.value.path == tmp_path
