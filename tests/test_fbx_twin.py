"""One scene saved as FBX 6.1 ASCII and as FBX 7.4 binary reads to the same joints.

The corpus has no 6.1-ASCII/7.4-binary pair, so both files are generated from one scene
description (``test_fbx_scenes``): two namespaced actors, pre-rotations, static scale,
translations, and linear, constant and cubic (user tangent) keys at uneven times. The 6.1 file
exercises ``Properties60``, ``Connect`` by name and ``Takes``/``Channel``/``Key`` lists; the
7.4 file ``Properties70``, id connections and ``AnimationCurve`` objects. Both must give the
same Motions, and ufbx must agree with both. (The corpus's real twin, Maya's
``maya_character_6100_binary`` / ``maya_human_ik_7400_binary``, is checked in
``test_fbx_corpus``.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hands_data.io.fbx import parse_fbx, read_fbx

from .test_fbx_scenes import Anim, Curve, Layer, SceneModel, ascii61_scene, binary_scene
from .ufbx_oracle import SKIP_REASON, run_oracle_batch, ufbx_available


def _scene() -> tuple[list[SceneModel], list[Layer]]:
    rng = np.random.default_rng(7)
    models: list[SceneModel] = []
    anims: list[Anim] = []
    for actor, x in (("Dan", 0.0), ("Eve", 150.0)):
        base = len(models)
        models += [
            SceneModel(f"{actor}:Hips", props={"Lcl Translation": (x, 95.0, 0.0)}),
            SceneModel(f"{actor}:Spine", base, props={"Lcl Translation": (0.0, 10.0, 0.0),
                                                      "PreRotation": (0.0, 0.0, 90.0)}),
            SceneModel(f"{actor}:Neck", base + 1, props={"Lcl Translation": (30.0, 0.0, 0.0),
                                                         "Lcl Scaling": (1.0, 1.0, 1.0)}),
            SceneModel(f"{actor}:Head", base + 2, props={"Lcl Translation": (12.0, 0.0, 1.0),
                                                         "RotationOrder": (4,)}),
            SceneModel(f"{actor}:LeftArm", base + 1, props={"Lcl Translation": (25.0, 0.0, 15.0),
                                                            "PreRotation": (10.0, -20.0, 5.0)}),
        ]
        frames = [0, 2, 5, 6, 11, 17, 24]
        n = len(frames)
        for k, flags in enumerate((0x4, 0x2, 0x408, 0x4, 0x102)):
            data = [(float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)), 0.0, 0.0)
                    for _ in range(n)]
            anims.append(Anim(base + k, "Lcl Rotation",
                              [Curve(frames, rng.uniform(-40, 40, n).tolist(), flags, data)
                               for _ in range(3)]))
        anims.append(Anim(base, "Lcl Translation",
                          [Curve(frames, (x + rng.uniform(-5, 5, n)).tolist()),
                           Curve(frames, (95 + rng.uniform(-5, 5, n)).tolist()),
                           Curve(frames, rng.uniform(-5, 5, n).tolist())], (x, 95.0, 0.0)))
    return models, [Layer(anims)]


@pytest.fixture(scope="module")
def twins(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("fbx-twin")
    models, layers = _scene()
    a = ascii61_scene(d / "scene61.fbx", models, layers, stop=24)
    b = binary_scene(d / "scene74.fbx", models, layers, stop=24)
    return a, b


def test_formats_are_what_they_claim(twins: tuple[Path, Path]) -> None:
    a, b = twins
    da, db = parse_fbx(a), parse_fbx(b)
    assert (da.version, da.binary) == (6100, False)
    assert (db.version, db.binary) == (7400, True)
    assert da.root.first("Takes") is not None and db.root.first("Connections") is not None


def test_6100_ascii_and_7400_binary_give_identical_joints(twins: tuple[Path, Path]) -> None:
    a, b = twins
    ma, mb = read_fbx(a), read_fbx(b)
    assert list(ma) == list(mb) == ["Dan", "Eve"]
    for actor in ma:
        x, y = ma[actor], mb[actor]
        assert x.joint_names == y.joint_names == ("Hips", "Spine", "Neck", "Head", "LeftArm")
        np.testing.assert_array_equal(x.parents, y.parents)
        assert (x.n_frames, x.frame_period_ns) == (y.n_frames, y.frame_period_ns)
        np.testing.assert_allclose(x.offsets, y.offsets, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x.local_rotations, y.local_rotations, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x.local_translations, y.local_translations, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x.world_positions(), y.world_positions(), rtol=0, atol=1e-12)


def test_both_twins_match_ufbx(twins: tuple[Path, Path]) -> None:
    if not ufbx_available():
        pytest.skip(SKIP_REASON)
    results = run_oracle_batch(list(twins))
    for path, o in zip(twins, results, strict=True):
        names = [str(n) for n in o["names"]]
        ref = o["pos_0"] * float(o["unit_meters"])
        for m in read_fbx(path, axes="file").values():
            w = m.world_positions()
            for j, n in enumerate(m.joint_names):
                err = np.abs(w[:, j] - ref[:, names.index(f"{m.actor}:{n}")]).max()
                assert err <= 1e-9, f"{path.name} {m.actor}:{n}: {err:.2e} m"
