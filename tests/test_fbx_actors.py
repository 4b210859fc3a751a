"""Actors (namespaces), joint selection, ordering and axis handling of ``read_fbx``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hands_data.io.fbx import fbx_axis_matrix, read_fbx

from .test_fbx_scenes import Anim, Curve, Layer, SceneModel, binary_scene


def _rot(node: int) -> Anim:
    return Anim(node, "Lcl Rotation", [Curve([0, 12, 24], [0, 30, -10]), None,
                                       Curve([0, 24], [5, 45])])


def test_namespaces_split_into_actors(tmp_path: Path) -> None:
    models = [
        SceneModel("Root", cls="Root"),                      # un-namespaced, above Dan only
        SceneModel("Dan:Hips", 0, props={"Lcl Translation": (0, 90, 0)}),
        SceneModel("Dan:Spine", 1, props={"Lcl Translation": (0, 10, 0)}),
        SceneModel("Eve:Hips", props={"Lcl Translation": (100, 90, 0)}),
        SceneModel("Eve:Spine", 3, props={"Lcl Translation": (0, 10, 0)}),
        SceneModel("Camera", cls="Camera", props={"Lcl Translation": (0, 0, 500)}),
    ]
    p = binary_scene(tmp_path / "two.fbx", models, [Layer([_rot(1), _rot(3)])], stop=24)
    motions = read_fbx(p)
    assert list(motions) == ["Dan", "Eve"]
    dan, eve = motions["Dan"], motions["Eve"]
    assert dan.joint_names == ("Root", "Hips", "Spine") and dan.actor == "Dan"
    assert eve.joint_names == ("Hips", "Spine") and eve.actor == "Eve"
    np.testing.assert_array_equal(dan.parents, [-1, 0, 1])
    np.testing.assert_allclose(eve.world_positions()[:, 0], [[1.0, 0.9, 0.0]] * 25, atol=1e-12)


def test_no_namespace_is_one_actor_named_after_the_file(tmp_path: Path) -> None:
    models = [SceneModel("Grp", cls="Null"), SceneModel("Hips", 0), SceneModel("Spine", 1),
              SceneModel("Spine", 1)]
    p = binary_scene(tmp_path / "solo_take.fbx", models, [Layer([_rot(1)])], stop=24)
    motions = read_fbx(p)
    assert list(motions) == ["solo_take"]
    m = motions["solo_take"]
    assert m.actor is None
    assert m.joint_names == ("Grp", "Hips", "Spine", "Spine#1")
    assert any("duplicate joint name" in n for n in m.notes)


def test_joints_in_file_order_parents_first(tmp_path: Path) -> None:
    # the child is defined before its parent in the file: it moves just behind the parent
    models = [SceneModel("C", 2), SceneModel("A"), SceneModel("B", 1), SceneModel("D", 1)]
    m = next(iter(read_fbx(binary_scene(tmp_path / "o.fbx", models, [], stop=0)).values()))
    assert m.joint_names == ("A", "B", "C", "D")
    np.testing.assert_array_equal(m.parents, [-1, 0, 1, 0])


def test_left_handed_file_is_mirrored(tmp_path: Path) -> None:
    models = [SceneModel("A", props={"Lcl Translation": (1, 2, 3)}),
              SceneModel("B", 0, props={"Lcl Translation": (0, 5, 2), "PreRotation": (10, 20, 30)})]
    p = binary_scene(tmp_path / "lh.fbx", models, [Layer([_rot(0), _rot(1)])], stop=24,
                     up=(1, 1), front=(2, -1), coord=(0, 1))
    y = next(iter(read_fbx(p).values()))
    f = next(iter(read_fbx(p, axes="file").values()))
    c = fbx_axis_matrix((1, 1), (0, 1), (2, -1))
    np.testing.assert_allclose(c, np.diag([1.0, 1.0, -1.0]), atol=1e-15)
    np.testing.assert_allclose(y.world_positions(), f.world_positions() @ c.T, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(y.local_rotations), 1.0, atol=1e-12)
    assert any("mirrored" in n for n in y.notes)
