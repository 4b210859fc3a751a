"""GLB snapshots and region-of-transfer clouds: reload with trimesh, nodes, positions, errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.errors import ExportError, OutputExistsError
from hands_data.export.glb import (
    KIND_COLORS,
    bone_node,
    joint_node,
    write_rot_cloud,
    write_snapshot_glb,
)

from .factories import write_export
from .test_mcap import make_take


@pytest.fixture(scope="module")
def take():
    return make_take(20)


def test_snapshot_reloads_with_one_node_per_joint_and_bone(take, tmp_path):
    path = write_snapshot_glb(take, tmp_path / "s.glb", 12)
    scene = trimesh.load(path)
    assert isinstance(scene, trimesh.Scene)
    nodes = set(scene.graph.nodes_geometry)
    want = set()
    for a in take.actors:
        names = a.skeleton.joint_names
        want |= {joint_node(a.actor, n) for n in names}
        want |= {bone_node(a.actor, names[j.parent], j.name) for j in a.skeleton.joints if j.parent >= 0}
    assert nodes == want
    assert len(nodes) == 2 * (69 + 68)
    assert "primary/RightHand" in nodes and "robot/RightForeArm-RightHand" in nodes
    assert len(scene.geometry) == 8  # a sphere and a cylinder per actor and colour, shared by nodes
    for a in take.actors:
        for k, name in enumerate(a.skeleton.joint_names):
            matrix, _ = scene.graph[joint_node(a.actor, name)]
            np.testing.assert_allclose(matrix[:3, 3], a.positions[12, k], atol=1e-6)
    # a bone spans its two joints
    a = take.actors[0]
    names = a.skeleton.joint_names
    matrix, geom = scene.graph[bone_node("primary", "RightForeArm", "RightHand")]
    ends = trimesh.transform_points([[0, 0, -0.5], [0, 0, 0.5]], matrix)
    want_ends = a.positions[12, [names.index("RightForeArm"), names.index("RightHand")]]
    assert min(np.abs(ends - want_ends).max(), np.abs(ends[::-1] - want_ends).max()) < 1e-5
    assert scene.metadata.get("take_id") == take.take.take_id


def test_snapshot_from_positions_mapping(take, tmp_path):
    a = take.actors[1]
    path = write_snapshot_glb({"robot": (a.positions[3], a.skeleton)}, tmp_path / "one.glb", 0)
    scene = trimesh.load(path)
    assert len(scene.graph.nodes_geometry) == 69 + 68
    matrix, _ = scene.graph["robot/Hips"]
    np.testing.assert_allclose(matrix[:3, 3], a.positions[3, 0], atol=1e-6)


def test_snapshot_bad_input(take, tmp_path):
    with pytest.raises(ExportError, match="actor primary: frame 20 outside 0..19"):
        write_snapshot_glb(take, tmp_path / "a.glb", 20)
    a = take.actors[0]
    pos = a.positions.copy()
    pos[4, a.skeleton.joint_names.index("Head")] = np.inf
    with pytest.raises(ExportError, match="actor primary, frame 4, joint Head: non-finite position"):
        write_snapshot_glb({"primary": (pos, a.skeleton)}, tmp_path / "a.glb", 4)
    with pytest.raises(ExportError, match="actor primary: missing skeleton"):
        write_snapshot_glb({"primary": (pos, None)}, tmp_path / "a.glb", 0)
    assert not any(tmp_path.iterdir())
    path = tmp_path / "a.glb"
    path.write_bytes(b"keep")
    with pytest.raises(OutputExistsError):
        write_snapshot_glb(take, path, 0)
    assert path.read_bytes() == b"keep"
    write_snapshot_glb(take, path, 0, overwrite=True)
    assert path.read_bytes()[:4] == b"glTF"


@pytest.mark.parametrize("suffix", [".glb", ".ply"])
def test_rot_cloud_coloured_by_kind(take, tmp_path, suffix):
    handovers = make_take(50).handovers
    n = write_rot_cloud(handovers, tmp_path / f"rot{suffix}")
    assert n == 2
    loaded = trimesh.load(tmp_path / f"rot{suffix}")
    clouds = list(loaded.geometry.values()) if isinstance(loaded, trimesh.Scene) else [loaded]
    pts = np.concatenate([c.vertices for c in clouds])
    cols = np.concatenate([np.asarray(c.colors) for c in clouds])
    order = np.argsort(pts[:, 0])
    np.testing.assert_allclose(pts[order], [h.rot_world for h in handovers], atol=1e-6)
    assert [tuple(c) for c in cols[order]] == [KIND_COLORS["hand-over"], KIND_COLORS["take-back"]]
    if suffix == ".glb":
        assert set(loaded.graph.nodes_geometry) == {"rot/hand-over", "rot/take-back"}


def test_rot_cloud_bad_input(tmp_path):
    with pytest.raises(ExportError, match="suffix must be .glb or .ply"):
        write_rot_cloud(make_take(50).handovers, tmp_path / "rot.obj")
    with pytest.raises(ExportError, match="no handover has a region of transfer"):
        write_rot_cloud([], tmp_path / "rot.ply")
    assert not any(tmp_path.iterdir())


def test_snapshot_cli_from_converted_dataset(tmp_path):
    from hands_data import open_dataset
    from hands_data.pipeline.conversion import convert

    write_export(tmp_path / "src", {"P01-P02": ["mount-mic"]}, n_frames=12)
    assert convert(tmp_path / "src", tmp_path / "out", workers=1).ok
    runner = CliRunner()
    out = tmp_path / "x.glb"
    r = runner.invoke(app, ["snapshot", str(tmp_path / "out"), "P01-P02_mount-mic", "--frame", "7", "-o", str(out)])
    assert r.exit_code == 0, r.output
    ds = open_dataset(tmp_path / "out")
    matrix, _ = trimesh.load(out).graph["robot/LeftHand"]
    j = ds.joint_names("P01-P02_mount-mic", "robot").index("LeftHand")
    np.testing.assert_allclose(matrix[:3, 3], ds.positions("P01-P02_mount-mic", "robot")[7, j], atol=1e-6)
    r = runner.invoke(app, ["snapshot", str(tmp_path / "out"), "P01-P02_mount-mic", "-o", str(out)])
    assert r.exit_code == 2 and "exists" in r.output
    r = runner.invoke(app, ["snapshot", str(tmp_path / "out"), "P01-P02_mount-mic", "--frame", "99", "-o", str(out),
                            "--force"])
    assert r.exit_code == 2 and "frame 99 outside 0..11" in r.output
    r = runner.invoke(app, ["snapshot", str(tmp_path / "out"), "--rot", "-o", str(tmp_path / "rot.ply")])
    assert r.exit_code == 2 and "no handover has a region of transfer" in r.output


@pytest.fixture(scope="module")
def synth_dataset(tmp_path_factory):
    """A small synthetic session (annotated handovers with regions of transfer), converted."""
    from hands_data.pipeline.conversion import convert
    from hands_data.synth import generate_session

    root = tmp_path_factory.mktemp("rot")
    generate_session(root / "src", pairings=1, activities=1, repetitions=2, seed=2, audio_rate=8000,
                     workers=1, activity_duration_s=(2.0, 3.0), pause_s=(0.5, 1.0))
    assert convert(root / "src", root / "out", workers=1).ok
    return root / "out"


def test_rot_cloud_of_a_converted_dataset(synth_dataset, tmp_path):
    from hands_data import open_dataset
    from hands_data.export.from_dataset import write_dataset_rot_cloud

    ds = open_dataset(synth_dataset)
    table = ds.handovers()  # the handovers table, read apart from the manifest the writer reads
    assert len(table) == 4
    assert write_dataset_rot_cloud(synth_dataset, tmp_path / "rot.ply") == len(table)
    cloud = trimesh.load(tmp_path / "rot.ply")
    np.testing.assert_allclose(cloud.vertices, np.stack(table["rot_world"].to_list()), atol=1e-6)
    assert [tuple(c) for c in np.asarray(cloud.colors)] == [KIND_COLORS[k] for k in table["kind"]]
    with pytest.raises(OutputExistsError, match="exists; replacing it was not asked for") as e:
        write_dataset_rot_cloud(ds, tmp_path / "rot.ply")
    assert e.value.remedy == "force"
    r = CliRunner().invoke(app, ["snapshot", str(synth_dataset), "--rot", "-o", str(tmp_path / "rot.ply")])
    assert r.exit_code == 2 and "pass --force" in r.output


def test_rot_cloud_wants_typed_handovers(tmp_path):
    with pytest.raises(TypeError, match="write_dataset_rot_cloud"):
        write_rot_cloud(object(), tmp_path / "rot.ply")  # type: ignore[arg-type]
    assert not any(tmp_path.iterdir())


def test_dataset_actors_feed_the_snapshot(synth_dataset, tmp_path):
    from hands_data import open_dataset
    from hands_data.export.from_dataset import dataset_actors

    ds = open_dataset(synth_dataset)
    take_id = ds.take_ids[0]
    actors = dataset_actors(synth_dataset, take_id)
    assert list(actors) == ds.actors(take_id)
    for name, (pos, skel) in actors.items():
        assert pos.shape == (ds.takes().set_index("take_id").loc[take_id, "n_frames"], len(skel.joints), 3)
        assert skel.joint_names == ds.joint_names(take_id, name)
    write_snapshot_glb(actors, tmp_path / "a.glb", 3, take_id=take_id)
    write_snapshot_glb(ds.take_data(take_id), tmp_path / "b.glb", 3)
    assert (tmp_path / "a.glb").read_bytes() == (tmp_path / "b.glb").read_bytes()


def test_take_data_labels_equal_the_frames_view(synth_dataset):
    import pandas as pd

    from hands_data import open_dataset

    ds = open_dataset(synth_dataset)
    take_id = ds.take_ids[0]
    data = ds.take_data(take_id)
    df = ds.frames(take=take_id, actor="robot", joints=[])  # the labels, read through pandas
    for name in ("phase", "handover_id", "holder"):
        want = [None if pd.isna(v) else v for v in df[(name, "")]]
        assert any(want) and list(getattr(data, name)) == want
    assert {h.handover_id for h in data.handovers} == set(filter(None, data.handover_id))
