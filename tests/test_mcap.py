"""MCAP export: Foxglove schemas, timestamps, positions, audio alignment, bad input, CLI."""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.summary import Summary
from typer.testing import CliRunner

from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.domain.records import Actor, Handover, SyncInfo, Take, Utterance
from hands_data.domain.skeleton_profile import hand_joints
from hands_data.domain.takedata import ActorFrames, TakeData, skeleton_from_motion
from hands_data.errors import DatasetError, ExportError, HandsDataError, OutputExistsError
from hands_data.export import mcap as mc
from hands_data.export.from_dataset import export_dataset_mcap, load_take
from hands_data.export.mcap import (
    FOXGLOVE_SCHEMA_DIR,
    TOPIC_AUDIO,
    TOPIC_HAND_DISTANCE,
    TOPIC_HANDOVER,
    TOPIC_ROT,
    TOPIC_TF,
    TOPIC_TRANSCRIPT,
    hips_world_rotations,
    own_schema_files,
    write_take_mcap,
)
from hands_data.export.mcap import writer as mcap_writer
from hands_data.kinematics.rotations import unitquat_to_rotmat

from .conftest import REPO
from .factories import captury_motion, write_export

PERIOD = 40_000_000
RATE = 8000
OFFSET_NS = 312_500_000
DRIFT_PPM = 50.0
FOXGLOVE = ("foxglove.SceneUpdate", "foxglove.FrameTransforms", "foxglove.Log", "foxglove.RawAudio")
PER_FRAME = ("/primary/skeleton", "/robot/skeleton", TOPIC_TF, TOPIC_HAND_DISTANCE, TOPIC_HANDOVER)


def make_take(n: int = 50, *, sync: bool = True, audio: bool = True) -> TakeData:
    """A two-actor Captury-69 take with handovers, utterances, audio and a sync result."""
    actors, records = [], []
    for name, seed, x in (("primary", 3, 0.0), ("robot", 4, 0.6)):
        m = captury_motion(n, seed=seed, x=x)
        sk = skeleton_from_motion(m)
        actors.append(ActorFrames(
            name, sk, m.world_positions().astype(np.float32), m.local_unitquats().astype(np.float32)
        ))
        records.append(Actor(
            name=name, role=name, skeleton_id=sk.skeleton_id, source=f"{name}.bvh",
            source_format="bvh", n_frames=n,
        ))
    take = Take(
        take_id="P01-P02_hammer-nail", pair="P01-P02", primary_participant="P01",
        robot_participant="P02", activity_id="hammer-nail", frame_period_ns=PERIOD, n_frames=n,
        actors=records, audio="P01-P02/hammer-nail/audio.wav",
        annotations="P01-P02/hammer-nail/annotations.csv", transcript="transcript.srt",
        sync=SyncInfo(offset_ns=OFFSET_NS, drift_ppm=DRIFT_PPM, verdict="good", n_claps=6) if sync else None,
        n_handovers=2,
    )
    tid = take.take_id
    handovers = [
        Handover(handover_id=f"{tid}/h1", take_id=tid, kind="hand-over", repetition=1,
                 start_frame=5, end_frame=15, transfer_frame=10, transfer_source="annotated",
                 duration_ns=11 * PERIOD, giver="robot", receiver="primary",
                 rot_world=(0.3, 1.2, 0.25), rot_direction_world=(-0.6, 0.0, 0.8)),
        Handover(handover_id=f"{tid}/h2", take_id=tid, kind="take-back", repetition=1,
                 start_frame=30, end_frame=44, duration_ns=15 * PERIOD, rot_world=(0.35, 1.0, 0.2)),
    ]
    handovers = [h for h in handovers if h.end_frame < n]
    hid = np.array([None] * n, dtype=object)
    phase = np.array(["idle"] * n, dtype=object)
    for h in handovers:
        hid[h.start_frame:h.end_frame + 1] = h.handover_id
        phase[h.start_frame:h.end_frame + 1] = "reach"
    f = np.arange(n)
    holder = np.where((f >= 10) & (f < 35), "primary", "robot").astype(object)
    utterances = [
        Utterance(take_id=tid, index=1, start_ns=20 * PERIOD, end_ns=25 * PERIOD, speaker="robot",
                  text="Here, take it"),
        Utterance(take_id=tid, index=0, start_ns=-200_000_000, end_ns=PERIOD, speaker="primary", text="Ready? 100%"),
        Utterance(take_id=tid, index=2, start_ns=33 * PERIOD, end_ns=40 * PERIOD, text="\"thanks\" — ok"),
    ]
    samples = None
    if audio:
        k = np.arange(int(RATE * (OFFSET_NS / 1e9 + n * PERIOD / 1e9 + 0.7)))
        left = 0.5 * np.sin(2 * np.pi * 440 * k / RATE)
        right = 0.25 * np.cos(2 * np.pi * 97 * k / RATE)
        samples = (np.stack([left, right], axis=1).astype(np.float32), RATE)
    return TakeData(
        take=take, actors=actors, phase=phase, handover_id=hid, holder=holder,
        handovers=handovers, utterances=utterances, audio=samples,
    )


@dataclass
class McapLog:
    """Everything read back from one MCAP file (with CRC validation)."""

    messages: dict[str, list[tuple[int, int, dict]]]  # topic -> (log_time, publish_time, decoded)
    schemas: dict[str, tuple[str, str, bytes, str]]  # topic -> (name, encoding, data, message encoding)
    summary: Summary
    metadata: dict[str, dict[str, str]]
    attachments: list


def read_all(path: Path) -> McapLog:
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        log = McapLog({}, {}, None, {}, [])  # type: ignore[arg-type]
        for schema, channel, message in reader.iter_messages():
            log.messages.setdefault(channel.topic, []).append(
                (message.log_time, message.publish_time, json.loads(message.data))
            )
            log.schemas[channel.topic] = (schema.name, schema.encoding, schema.data, channel.message_encoding)
        log.summary = reader.get_summary()
        log.metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        log.attachments = list(reader.iter_attachments())
    return log


@pytest.fixture(scope="module")
def take() -> TakeData:
    return make_take()


@pytest.fixture(scope="module")
def written(take, tmp_path_factory):
    path = tmp_path_factory.mktemp("mcap") / "take.mcap"
    summary = write_take_mcap(take, path,
                              attachments={"P01-P02/hammer-nail/annotations.csv": b"segment,kind\n1,hand-over\n"})
    return path, summary, read_all(path)


def official(name: str) -> dict:
    return json.loads((FOXGLOVE_SCHEMA_DIR / f"{name}.json").read_text())


# --- schemas ---------------------------------------------------------------------------------
def test_every_message_validates_against_its_official_schema(written):
    _, _, log = written
    msgs, schemas = log.messages, log.schemas
    own = {s["title"]: s for s in (mc.HANDOVER_STATE_SCHEMA, mc.HAND_DISTANCE_SCHEMA)}
    assert set(msgs) == {*PER_FRAME, TOPIC_ROT, TOPIC_TRANSCRIPT, TOPIC_AUDIO}
    for topic, items in msgs.items():
        name, encoding, data, msg_encoding = schemas[topic]
        assert (encoding, msg_encoding) == ("jsonschema", "json")
        if name.startswith("foxglove."):
            assert data == (FOXGLOVE_SCHEMA_DIR / f"{name}.json").read_bytes()
            schema = official(name)
        else:
            schema = own[name]
            assert json.loads(data) == schema
        validator = jsonschema.Draft202012Validator(schema)
        for _, _, msg in items:
            validator.validate(msg)


def test_foxglove_copies_are_the_official_files():
    shared = REPO.parent / "shared" / "foxglove-schemas"
    if not shared.is_dir():
        pytest.skip(f"official schemas not found at {shared}")
    for name in FOXGLOVE:
        assert (FOXGLOVE_SCHEMA_DIR / f"{name}.json").read_bytes() == (shared / f"{name}.json").read_bytes()
    assert "MIT" in (FOXGLOVE_SCHEMA_DIR / "README.md").read_text()


def test_own_schema_files_are_committed():
    for name, text in own_schema_files().items():
        assert (REPO / "schemas" / "mcap" / name).read_text() == text, f"regenerate schemas/mcap/{name}"
        jsonschema.Draft202012Validator.check_schema(json.loads(text))


# --- timestamps ------------------------------------------------------------------------------
def test_log_times_equal_frame_times_and_are_monotonic(written, take):
    msgs = written[2].messages
    t_ns = take.t_ns().tolist()
    for topic, items in msgs.items():
        times = [lt for lt, _, _ in items]
        assert times == sorted(times), topic
        assert all(lt == pt for lt, pt, _ in items), topic
        if topic in PER_FRAME:
            assert times == t_ns, topic
    for lt, _, msg in msgs["/primary/skeleton"]:
        ts = msg["entities"][0]["timestamp"]
        assert ts["sec"] * 10**9 + ts["nsec"] == lt
    for lt, _, msg in msgs[TOPIC_TF]:
        assert all(tr["timestamp"]["sec"] * 10**9 + tr["timestamp"]["nsec"] == lt for tr in msg["transforms"])


def test_summary_statistics_and_indexes(written, take):
    path, summary, log = written
    msgs, stats_summary = log.messages, log.summary
    n = take.n_frames
    expected = {t: n for t in PER_FRAME}
    expected[TOPIC_ROT] = 4  # two additions, two deletions at distinct times
    expected[TOPIC_TRANSCRIPT] = 3
    expected[TOPIC_AUDIO] = len(msgs[TOPIC_AUDIO])
    stats = stats_summary.statistics
    topic_of = {cid: ch.topic for cid, ch in stats_summary.channels.items()}
    assert {topic_of[c]: k for c, k in stats.channel_message_counts.items()} == expected
    assert summary.message_counts == expected
    assert stats.message_count == summary.n_messages == sum(expected.values())
    assert stats.message_start_time == 0
    assert stats.chunk_count == len(stats_summary.chunk_indexes) >= 1
    assert all(ci.compression == "zstd" and ci.message_index_offsets for ci in stats_summary.chunk_indexes)
    assert summary.size_bytes == path.stat().st_size
    assert summary.end_ns == int(take.t_ns()[-1])


def test_seeking_reads_one_frame_through_the_index(written, take):
    path = written[0]
    t = int(take.t_ns()[17])
    with open(path, "rb") as fh:
        got = [(c.topic, m.log_time) for _, c, m in make_reader(fh).iter_messages(starting_at=t, ending_before=t + 1)]
    assert {topic for topic, _ in got} >= set(PER_FRAME)
    assert all(lt == t for _, lt in got)


# --- content ---------------------------------------------------------------------------------
def test_joint_spheres_and_bones_are_the_frames(written, take):
    msgs = written[2].messages
    for actor in take.actors:
        parents = [j.parent for j in actor.skeleton.joints]
        hands = hand_joints(actor.skeleton)
        assert {actor.skeleton.joint_names[k] for k in hands} >= {"LeftHand", "RightHandPinky3", "RightHandEE"}
        assert "RightForeArm" not in {actor.skeleton.joint_names[k] for k in hands}
        items = msgs[f"/{actor.actor}/skeleton"]
        for f, (_, _, msg) in enumerate(items):
            assert len(msg["entities"]) == 1 and msg["deletions"] == []
            ent = msg["entities"][0]
            assert ent["frame_id"] == "world" and ent["id"] == f"{actor.actor}/skeleton"
            pos = np.array([[s["pose"]["position"][a] for a in "xyz"] for s in ent["spheres"]])
            np.testing.assert_array_equal(pos.astype(np.float32), actor.positions[f])
            bones = set()
            for line in ent["lines"]:
                assert line["type"] == 2  # LINE_LIST
                pts = np.array([[p[a] for a in "xyz"] for p in line["points"]]).astype(np.float32)
                for a, b in zip(line["indices"][::2], line["indices"][1::2], strict=True):
                    ja = int(np.flatnonzero((actor.positions[f] == pts[a]).all(axis=1))[0])
                    jb = int(np.flatnonzero((actor.positions[f] == pts[b]).all(axis=1))[0])
                    bones.add((ja, jb))
            assert bones == {(p, j) for j, p in enumerate(parents) if p >= 0}
        ent = items[0][2]["entities"][0]
        body, hand = ent["lines"][0]["color"], ent["lines"][1]["color"]
        assert body != hand
        colours = {k: tuple(s["color"].values()) for k, s in enumerate(ent["spheres"])}
        assert {colours[k] for k in hands} == {tuple(hand.values())}
        assert {colours[k] for k in colours if k not in hands} == {tuple(body.values())}


def test_tf_follows_the_hips(written, take):
    msgs = written[2].messages
    for f, (_, _, msg) in enumerate(msgs[TOPIC_TF]):
        tr = {t["child_frame_id"]: t for t in msg["transforms"]}
        assert tr["world"]["parent_frame_id"] == "z_up"
        for actor in take.actors:
            names = actor.skeleton.joint_names
            t = tr[f"{actor.actor}/hips"]
            assert t["parent_frame_id"] == "world"
            hips = np.array([t["translation"][a] for a in "xyz"])
            np.testing.assert_array_equal(hips.astype(np.float32), actor.positions[f, names.index("Hips")])
            q = np.array([t["rotation"][a] for a in "xyzw"])
            assert abs(np.linalg.norm(q) - 1) < 1e-6
            spine = names.index("Spine")
            offset = np.array(actor.skeleton.joints[spine].offset)
            np.testing.assert_allclose(hips + unitquat_to_rotmat(q) @ offset, actor.positions[f, spine], atol=2e-6)


def test_hips_rotation_below_a_root_composes_the_chain(take):
    actor = take.actors[0]
    root = actor.skeleton.model_copy(deep=True)
    # put an extra root above Hips (as Captury's "Root > Hips"): its rotation must be composed
    from hands_data.domain.records import Joint

    joints = [Joint(name="Root", parent=-1, offset=(0, 0, 0))] + [
        j.model_copy(update={"parent": j.parent + 1}) for j in root.joints
    ]
    skel = root.model_copy(update={"joints": joints})
    turn = np.array([0.0, math.sin(0.3), 0.0, math.cos(0.3)])
    rot = np.concatenate([np.broadcast_to(turn, (take.n_frames, 1, 4)), actor.rotations], axis=1)
    got = hips_world_rotations(skel, rot)
    want = hips_world_rotations(actor.skeleton, actor.rotations)
    np.testing.assert_allclose(
        unitquat_to_rotmat(got), unitquat_to_rotmat(turn) @ unitquat_to_rotmat(want), atol=1e-6
    )


def test_handover_state_per_frame(written, take):
    msgs = written[2].messages
    for f, (_, _, m) in enumerate(msgs[TOPIC_HANDOVER]):
        assert m["frame"] == f
        assert m["phase"] == take.phase[f] and m["holder"] == take.holder[f]
        assert m["handover_id"] == (take.handover_id[f] or "")
        assert m["active"] == (take.handover_id[f] is not None)
        assert m["kind"] == ("hand-over" if 5 <= f <= 15 else "take-back" if 30 <= f <= 44 else "")


def test_rot_arrow_appears_during_each_handover(written, take):
    msgs = written[2].messages
    events = [(lt, m) for lt, _, m in msgs[TOPIC_ROT]]
    h1, h2 = take.handovers
    assert [lt for lt, _ in events] == [5 * PERIOD, 16 * PERIOD, 30 * PERIOD, 45 * PERIOD]
    add1 = events[0][1]["entities"][0]
    assert add1["id"] == f"rot/{h1.handover_id}" and events[1][1]["deletions"][0]["id"] == add1["id"]
    assert events[1][1]["deletions"][0]["type"] == 0  # MATCHING_ID
    arrow = add1["arrows"][0]
    q = np.array([arrow["pose"]["orientation"][a] for a in "xyzw"])
    d = np.array(h1.rot_direction_world) / np.linalg.norm(h1.rot_direction_world)
    np.testing.assert_allclose(unitquat_to_rotmat(q) @ [1, 0, 0], d, atol=1e-9)
    tail = np.array([arrow["pose"]["position"][a] for a in "xyz"])
    half = (arrow["shaft_length"] + arrow["head_length"]) / 2
    np.testing.assert_allclose(tail + d * half, h1.rot_world, atol=1e-9)
    sphere = add1["spheres"][0]
    assert sphere["size"]["x"] == 0.04  # hammer-nail's object
    add2 = events[2][1]["entities"][0]
    assert add2["arrows"] == []  # no direction annotated: the region only
    assert [add2["spheres"][0]["pose"]["position"][a] for a in "xyz"] == list(h2.rot_world)


def test_transcript_logs(written, take):
    msgs = written[2].messages
    logs = msgs[TOPIC_TRANSCRIPT]
    assert [lt for lt, _, _ in logs] == [0, 20 * PERIOD, 33 * PERIOD]
    assert [m["name"] for _, _, m in logs] == ["primary", "robot", "unknown"]
    assert [m["message"] for _, _, m in logs] == ["Ready? 100%", "Here, take it", "\"thanks\" — ok"]
    assert all(m["level"] == 2 for _, _, m in logs)


def test_hand_distance_is_between_right_palms(written, take):
    msgs = written[2].messages
    roles = ["RightHand", "RightHandIndex1", "RightHandPinky1"]
    palms = []
    for a in take.actors:
        idx = [a.skeleton.joint_names.index(r) for r in roles]
        palms.append(a.positions[:, idx].astype(np.float64).mean(axis=1))
    want = np.linalg.norm(palms[0] - palms[1], axis=1)
    got = np.array([m["distance_m"] for _, _, m in msgs[TOPIC_HAND_DISTANCE]])
    np.testing.assert_allclose(got, want, rtol=1e-8)


def test_audio_blocks_are_the_take_on_the_motion_clock(written, take):
    _, summary, log = written
    msgs = log.messages
    blocks = msgs[TOPIC_AUDIO]
    samples, rate = take.audio
    drift = DRIFT_PPM * 1e-6
    offset = OFFSET_NS / 1e9
    i0 = math.ceil(offset * rate)
    end = take.n_frames * PERIOD / 1e9
    pcm, k = [], i0
    for lt, _, m in blocks:
        assert (m["format"], m["sample_rate"], m["number_of_channels"]) == ("pcm-s16", RATE, 2)
        assert abs(lt - ((k / rate - offset) / (1 + drift)) * 1e9) <= 1
        block = np.frombuffer(base64.b64decode(m["data"]), dtype="<i2").reshape(-1, 2)
        pcm.append(block)
        k += len(block)
    pcm = np.concatenate(pcm)
    # exactly the samples whose motion time falls inside [0, n_frames * period)
    t_first = (i0 / rate - offset) / (1 + drift)
    t_last = ((k - 1) / rate - offset) / (1 + drift)
    t_next = (k / rate - offset) / (1 + drift)
    assert 0 <= t_first < 1 / rate and t_last < end <= t_next
    want = np.clip(np.rint(samples[i0:k] * 32767), -32768, 32767).astype(np.int16)
    np.testing.assert_array_equal(pcm, want)
    assert "pcm-s16" in summary.audio and blocks[0][0] == 0


def test_metadata_and_attachment(written, take):
    md, attachments = written[2].metadata, written[2].attachments
    t = md["take"]
    assert (t["take_id"], t["pair"], t["activity_id"], t["activity"]) == (
        "P01-P02_hammer-nail", "P01-P02", "hammer-nail", "Hammer a nail")
    assert t["primary_participant"] == "P01" and t["sync_offset_ns"] == str(OFFSET_NS)
    assert SyncInfo.model_validate_json(t["sync"]) == take.take.sync
    assert "1 utterances start before frame 0" in t["transcript_clamped"]
    assert json.loads(md["skeleton/robot"]["joints"]) == take.actors[1].skeleton.joint_names
    assert [(a.name, a.media_type, a.data) for a in attachments] == [
        ("P01-P02/hammer-nail/annotations.csv", "text/csv", b"segment,kind\n1,hand-over\n")]


@pytest.mark.parametrize("sync, audio_flag, reason", [
    (False, True, "no sync result"), (True, False, "switched off"),
])
def test_no_audio_channel_without_sync_or_when_off(tmp_path, sync, audio_flag, reason):
    data = make_take(20, sync=sync)
    s = write_take_mcap(data, tmp_path / "a.mcap", audio=audio_flag)
    assert TOPIC_AUDIO not in s.message_counts and reason in s.audio
    log = read_all(tmp_path / "a.mcap")
    assert TOPIC_AUDIO not in log.messages
    assert reason in log.metadata["take"]["audio"]


def test_no_samples_and_no_annotations(tmp_path):
    data = make_take(12, audio=False)
    data.phase = data.holder = data.handover_id = None
    data.handovers, data.utterances = [], []
    s = write_take_mcap(data, tmp_path / "b.mcap")
    assert "no audio samples" in s.audio
    assert set(s.message_counts) == {"/primary/skeleton", "/robot/skeleton", TOPIC_TF, TOPIC_HAND_DISTANCE}


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_other_compressions_and_small_chunks(tmp_path, compression):
    s = write_take_mcap(make_take(30), tmp_path / "c.mcap", compression=compression, chunk_size=32 << 10)
    summary = read_all(tmp_path / "c.mcap").summary
    assert summary.statistics.chunk_count > 1
    assert {ci.compression for ci in summary.chunk_indexes} == {"" if compression == "none" else compression}
    assert summary.statistics.message_count == s.n_messages


def test_unknown_compression_fails_before_writing(tmp_path):
    with pytest.raises(ValueError, match="compression must be one of zstd, lz4, none"):
        write_take_mcap(make_take(5), tmp_path / "d.mcap", compression="gzip")  # type: ignore[arg-type]
    assert not any(tmp_path.iterdir())


# --- bad input -------------------------------------------------------------------------------
def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_no_frames(tmp_path):
    data = make_take(5)
    data.take = data.take.model_copy(update={"n_frames": 0})
    for a in data.actors:
        a.positions, a.rotations = a.positions[:0], a.rotations[:0]
    with pytest.raises(ExportError, match="take P01-P02_hammer-nail: no frames to export"):
        write_take_mcap(data, tmp_path / "e.mcap")
    assert _leftovers(tmp_path) == []


def test_missing_skeleton(tmp_path):
    data = make_take(5)
    data.actors[1].skeleton = None  # type: ignore[assignment]
    with pytest.raises(ExportError, match="take P01-P02_hammer-nail, actor robot: missing skeleton"):
        write_take_mcap(data, tmp_path / "f.mcap")
    assert _leftovers(tmp_path) == []


def test_nan_positions_name_frame_and_joint(tmp_path):
    data = make_take(10)
    j = data.actors[0].skeleton.joint_names.index("LeftArm")
    data.actors[0].positions = data.actors[0].positions.copy()
    data.actors[0].positions[7, j, 1] = np.nan
    with pytest.raises(ExportError, match="actor primary, frame 7, joint LeftArm: non-finite positions"):
        write_take_mcap(data, tmp_path / "g.mcap")
    assert _leftovers(tmp_path) == []


def test_positions_of_the_wrong_shape(tmp_path):
    data = make_take(10)
    data.actors[0].positions = data.actors[0].positions[:, :-1]
    with pytest.raises(ExportError, match=r"actor primary: positions have shape \(10, 68, 3\), expected \(10, 69, 3\)"):
        write_take_mcap(data, tmp_path / "h.mcap")


def test_existing_output_is_kept_unless_overwrite(tmp_path):
    path = tmp_path / "i.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(OutputExistsError, match="exists; replacing it was not asked for") as e:
        write_take_mcap(make_take(5), path)
    assert e.value.remedy == "force" and "--force" not in str(e.value)
    assert path.read_bytes() == b"precious"
    write_take_mcap(make_take(5), path, overwrite=True)
    assert path.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_failure_midway_leaves_no_file(tmp_path, monkeypatch):
    path = tmp_path / "j.mcap"
    path.write_bytes(b"old")

    def boom(*args, **kwargs):
        raise ExportError("disk on fire")

    monkeypatch.setattr(mcap_writer.Writer, "add_metadata", boom)
    with pytest.raises(ExportError, match="disk on fire"):
        write_take_mcap(make_take(8), path, overwrite=True)
    assert path.read_bytes() == b"old" and _leftovers(tmp_path) == ["j.mcap"]


# --- layout ----------------------------------------------------------------------------------
def test_layout_names_the_topics_we_write(written):
    layout = json.loads((REPO / "examples" / "foxglove-layout.json").read_text())
    config = layout["configById"]
    three_d = next(v for k, v in config.items() if k.startswith("3D!"))
    assert three_d["followTf"] == "primary/hips"
    assert set(three_d["topics"]) <= set(written[2].messages) and "/primary/skeleton" in three_d["topics"]
    plot = next(v for k, v in config.items() if k.startswith("Plot!"))
    assert plot["paths"][0]["value"] == f"{TOPIC_HAND_DISTANCE}.distance_m"
    log = next(v for k, v in config.items() if k.startswith("RosOut!"))
    assert log["topicToRender"] == TOPIC_TRANSCRIPT

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(config)


# --- from a converted dataset ----------------------------------------------------------------
@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    from hands_data.pipeline.conversion import convert

    root = tmp_path_factory.mktemp("conv")
    write_export(root / "src", {"P01-P02": ["mount-mic"], "P03-P04": ["hammer-nail"]}, n_frames=30)
    report = convert(root / "src", root / "out", workers=1, mcap=True)
    assert report.ok, report.failed
    return root / "out"


def test_convert_mcap_equals_parquet_frames(converted):
    from hands_data import open_dataset

    ds = open_dataset(converted)
    for take_id in ds.take_ids:
        msgs = read_all(converted / "mcap" / f"{take_id}.mcap").messages
        for actor in ds.actors(take_id):
            pos = ds.positions(take_id, actor)
            items = msgs[f"/{actor}/skeleton"]
            assert len(items) == len(pos)
            for f, (lt, _, m) in enumerate(items):
                assert lt == f * 40_000_000
                got = np.array([[s["pose"]["position"][a] for a in "xyz"] for s in m["entities"][0]["spheres"]])
                np.testing.assert_array_equal(got.astype(np.float32), pos[f])
        assert TOPIC_AUDIO not in msgs  # no audio and no sync in this export


def test_load_take_rebuilds_the_take(converted):
    from hands_data import open_dataset

    ds = open_dataset(converted)
    data = load_take(ds, "P01-P02_mount-mic")
    assert data.take.take_id == "P01-P02_mount-mic" and data.n_frames == 30
    assert [a.actor for a in data.actors] == ["primary", "robot"]
    assert data.audio is None  # the export has no audio
    with pytest.raises(HandsDataError, match="no take 'nope'"):
        load_take(ds, "nope")


def test_take_data_equals_the_read_side_views(converted):
    """Dataset.take_data against the pandas and numpy views of the same take, read apart."""
    from hands_data import open_dataset

    ds = open_dataset(converted)
    take_id = "P01-P02_mount-mic"
    data = ds.take_data(take_id)
    entry = next(e for e in ds.manifest.takes if e.take.take_id == take_id)
    assert data.take == entry.take and data.handovers == entry.handovers and data.utterances == entry.utterances
    assert data.audio is None and data.motions == {}
    for a in data.actors:
        np.testing.assert_array_equal(a.positions, ds.positions(take_id, a.actor))
        np.testing.assert_array_equal(a.rotations, ds.rotations(take_id, a.actor))
        assert a.skeleton == ds.skeleton(take_id, a.actor)
        assert a.skeleton.joint_names == ds.joint_names(take_id, a.actor)
    assert data.phase is None and data.handover_id is None and data.holder is None  # unannotated


def test_take_data_rejects_frames_that_disagree_with_the_manifest(converted, tmp_path):
    import shutil

    from hands_data import open_dataset

    d = tmp_path / "copy"
    shutil.copytree(converted, d)
    manifest = json.loads((d / "dataset.json").read_text())
    manifest["takes"][0]["take"]["n_frames"] = 31
    (d / "dataset.json").write_text(json.dumps(manifest))
    take_id = manifest["takes"][0]["take"]["take_id"]
    with pytest.raises(DatasetError, match=rf"take {take_id}, actor primary: 30 frames stored, manifest says 31"):
        open_dataset(d).take_data(take_id)


def test_export_dataset_mcap_and_cli(converted):
    with pytest.raises(OutputExistsError, match="2 MCAP files exist") as e:
        export_dataset_mcap(converted)
    assert e.value.remedy == "force" and "--force" not in str(e.value)
    in_worker = (converted / "mcap" / "P03-P04_hammer-nail.mcap").read_bytes()
    report = export_dataset_mcap(converted, ["P03-P04_hammer-nail"], overwrite=True)
    assert report.ok and [s.take_id for s in report.written] == ["P03-P04_hammer-nail"]
    # rebuilt from Parquet + manifest, the file equals the one convert wrote, byte for byte
    assert (converted / "mcap" / "P03-P04_hammer-nail.mcap").read_bytes() == in_worker
    runner = CliRunner()
    r = runner.invoke(app, ["export-mcap", str(converted)])
    assert r.exit_code == 2 and "pass --force" in r.output
    r = runner.invoke(app, ["export-mcap", str(converted), "--force", "--take", "P01-P02_mount-mic"])
    assert r.exit_code == 0, r.output
    assert "1 MCAP file (" in r.output
    r = runner.invoke(app, ["export-mcap", str(converted), "--force", "--take", "nope"])
    assert r.exit_code == 2 and "no take 'nope'" in r.output


def test_audio_starting_after_motion_frame_zero(tmp_path):
    data = make_take(25)
    data.take = data.take.model_copy(update={"sync": SyncInfo(offset_ns=-150_000_000, drift_ppm=None,
                                                              verdict="offset-only")})
    write_take_mcap(data, tmp_path / "late.mcap")
    msgs = read_all(tmp_path / "late.mcap").messages
    blocks = msgs[TOPIC_AUDIO]
    assert blocks[0][0] == 150_000_000  # the first sample is heard 0.15 s into the take
    n = sum(len(base64.b64decode(m["data"])) // 4 for _, _, m in blocks)
    assert n == round((25 * PERIOD / 1e9 - 0.15) * RATE)
    assert all(0 < lt < 25 * PERIOD for lt, _, _ in blocks)


def test_load_take_reads_audio_and_attaches_annotations(converted, tmp_path):
    import shutil

    from scipy.io import wavfile

    from hands_data import open_dataset

    out = tmp_path / "out"
    shutil.copytree(converted, out)
    manifest = json.loads((out / "dataset.json").read_text())
    src = (Path(converted) / manifest["source_root"]).resolve()  # recorded relative to the dataset
    manifest["source_root"] = str(src)  # the copy elsewhere: absolute, as schema 1.0 wrote it
    rel = "P01-P02/mount-mic"
    for entry in manifest["takes"]:
        if entry["take"]["take_id"] == "P01-P02_mount-mic":
            entry["take"].update(
                audio=f"{rel}/audio-test.wav", annotations=f"{rel}/annotations-test.csv",
                sync={"offset_ns": 100_000_000, "drift_ppm": 20.0, "verdict": "good"},
            )
        else:
            entry["take"].update(audio=f"{rel}/missing.wav", sync={"offset_ns": 0, "verdict": "poor"})
    (out / "dataset.json").write_text(json.dumps(manifest))
    wav = (0.2 * np.sin(np.arange(RATE * 2) * 0.3) * 32767).astype(np.int16)
    wavfile.write(src / rel / "audio-test.wav", RATE, wav)
    (src / rel / "annotations-test.csv").write_text("segment,kind,start_frame,end_frame\n")
    try:
        ds = open_dataset(out)
        samples, rate = load_take(ds, "P01-P02_mount-mic").audio
        assert rate == RATE and samples.shape == (RATE * 2, 1)
        np.testing.assert_allclose(samples[:, 0], wav / 32768.0, atol=1e-6)
        assert load_take(ds, "P01-P02_mount-mic", audio=False).audio is None
        assert load_take(ds, "P03-P04_hammer-nail").audio is None  # missing.wav: a warning, no error
        report = export_dataset_mcap(ds, overwrite=True)
        assert report.ok
        log = read_all(out / "mcap" / "P01-P02_mount-mic.mcap")
        assert TOPIC_AUDIO in log.messages
        assert [(a.name, a.data) for a in log.attachments] == [
            (f"{rel}/annotations-test.csv", b"segment,kind,start_frame,end_frame\n")]
        log = read_all(out / "mcap" / "P03-P04_hammer-nail.mcap")
        take_md = log.metadata["take"]
        assert TOPIC_AUDIO not in log.messages and "no audio samples" in take_md["audio"]
        assert "missing.wav not read" in take_md["notes"]
    finally:
        for name in ("audio-test.wav", "annotations-test.csv"):
            (src / rel / name).unlink()


def test_audio_outside_the_take_and_bad_samples(tmp_path):
    data = make_take(20)
    data.take = data.take.model_copy(update={"sync": SyncInfo(offset_ns=60 * 10**9, verdict="poor")})
    s = write_take_mcap(data, tmp_path / "far.mcap")
    assert TOPIC_AUDIO not in s.message_counts and "does not overlap" in s.audio
    samples, rate = data.audio
    samples = samples.copy()
    samples[123, 1] = np.nan
    data.audio = (samples, rate)
    with pytest.raises(ExportError, match="non-finite audio sample 123"):
        write_take_mcap(data, tmp_path / "nan.mcap")
    data = make_take(20)
    data.handovers[0] = data.handovers[0].model_copy(update={"rot_world": (0.1, float("nan"), 0.2)})
    with pytest.raises(ExportError, match="handover P01-P02_hammer-nail/h1: non-finite rot_world"):
        write_take_mcap(data, tmp_path / "rot.mcap")
    assert _leftovers(tmp_path) == ["far.mcap"]


def test_damaged_dataset_gives_errors_and_the_other_takes_export(converted, tmp_path):
    """A frames file cut short, a skeleton deleted: the reader names the file (no pyarrow or
    OS traceback), and export-mcap still writes the take that is whole."""
    import shutil

    from hands_data import open_dataset

    d = tmp_path / "copy"
    shutil.copytree(converted, d)
    ds = open_dataset(d)
    broken = ds.frames_file("P01-P02_mount-mic", "primary")
    broken.write_bytes(broken.read_bytes()[:1000])
    with pytest.raises(DatasetError, match=r"part-P01-P02_mount-mic.primary.parquet: not a readable Parquet"):
        ds.positions("P01-P02_mount-mic", "primary")
    report = export_dataset_mcap(d, ["P01-P02_mount-mic", "P03-P04_hammer-nail", "P03-P04_hammer-nail"],
                                 overwrite=True)
    assert [s.take_id for s in report.written] == ["P03-P04_hammer-nail"]  # once, though named twice
    assert [t for t, _ in report.failed] == ["P01-P02_mount-mic"]
    sk = d / "skeletons" / f"{ds._entry('P03-P04_hammer-nail').take.actors[0].skeleton_id}.json"
    sk.unlink()
    with pytest.raises(DatasetError, match=r"skeletons/[0-9a-f]{16}.json: cannot be read"):
        open_dataset(d).skeleton("P03-P04_hammer-nail", "primary")
    (d / "takes.parquet").unlink()
    with pytest.raises(DatasetError, match=r"takes.parquet: missing"):
        open_dataset(d).takes()
