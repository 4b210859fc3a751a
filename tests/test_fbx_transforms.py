"""The FBX transform stack and every curve mode, against ufbx on synthetic scenes.

Each case is a small scene built with the writer's encoder (``test_fbx_scenes``): rotation
orders, pivots and offsets, pre/post rotation, scale under each inherit type (uniform and
non-uniform), constant/linear/cubic keys with user, broken, automatic (clamped, time
independent, biased), weighted and TCB tangents, extrapolation modes, several layers, a mesh
parent and a Z-up file. All scenes go through one ufbx child process; world positions must
agree to 1e-9 of the scene size (they agree to ~1e-15 in practice).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hands_data.io.fbx import read_fbx

from .test_fbx_scenes import Anim, Curve, Layer, SceneModel, binary_scene
from .ufbx_oracle import SKIP_REASON, run_oracle_batch, ufbx_available

REL_TOL = 1e-9
_RNG = np.random.default_rng(1234)


def _rc(n: int = 9, lo: float = -60, hi: float = 60, flags: int | list[int] = 0x4,
        data: list | None = None) -> Curve:
    frames = sorted(_RNG.choice(np.arange(0, 49), n, replace=False).tolist())
    return Curve(frames, _RNG.uniform(lo, hi, n).tolist(), flags, data)


def _rot(node: int) -> Anim:
    return Anim(node, "Lcl Rotation", [_rc(), _rc(), _rc()])


def _cases() -> dict[str, tuple[list[SceneModel], list[Layer], dict]]:
    cases: dict[str, tuple[list[SceneModel], list[Layer], dict]] = {}
    for order in range(6):
        models = [
            SceneModel("A", props={"RotationOrder": (order,), "Lcl Translation": (1, 2, 3)}),
            SceneModel("B", 0, props={"Lcl Translation": (10, 0, 0), "RotationOrder": (order,)}),
            SceneModel("C", 1, props={"Lcl Translation": (0, 8, 0)}),
        ]
        cases[f"rotation_order_{order}"] = (models, [Layer([_rot(0), _rot(1)])], {})
    pivots = {"Lcl Translation": (1, 2, 3), "PreRotation": (10, 20, 30),
              "PostRotation": (-15, 5, 40), "RotationOffset": (0.5, -1, 2),
              "RotationPivot": (1, 2, -3), "ScalingOffset": (0.3, 0.2, 0.1),
              "ScalingPivot": (-1, 0.5, 2), "RotationOrder": (4,)}
    models = [SceneModel("A", props=dict(pivots)),
              SceneModel("B", 0, props=dict(pivots, **{"Lcl Translation": (5, 1, 0)})),
              SceneModel("C", 1, props={"Lcl Translation": (0, 4, 0)})]
    layer = Layer([_rot(0), _rot(1),
                   Anim(1, "Lcl Scaling", [_rc(lo=0.5, hi=2) for _ in range(3)], (1, 1, 1)),
                   Anim(0, "Lcl Translation", [_rc(lo=-5, hi=5), None, _rc(lo=-5, hi=5)],
                        (1, 2, 3))])
    cases["pivots_offsets_pre_post_rotation"] = (models, [layer], {})
    models = [SceneModel("A", props=dict(pivots, RotationActive=(0,))),
              SceneModel("B", 0, props=dict(pivots, RotationActive=(0,)))]
    cases["rotation_active_off_still_applies_pre_rotation"] = (models, [Layer([_rot(0)])], {})
    for inherit in (0, 1, 2):
        for uniform in (True, False):
            sa = (2, 2, 2) if uniform else (2, 1, 0.5)
            sb = (0.5, 0.5, 0.5) if uniform else (0.7, 1.3, 1)
            models = [
                SceneModel("A", props={"Lcl Scaling": sa, "InheritType": (inherit,)}),
                SceneModel("B", 0, props={"Lcl Translation": (5, 1, 0), "Lcl Scaling": sb,
                                          "InheritType": (inherit,)}),
                SceneModel("C", 1, props={"Lcl Translation": (0, 4, 0), "InheritType": (inherit,)}),
                SceneModel("D", 2, props={"Lcl Translation": (0, 0, 3), "InheritType": (inherit,)}),
            ]
            anims = [_rot(0), _rot(1), _rot(2)]
            if uniform:
                anims.append(Anim(1, "Lcl Scaling", [_rc(lo=0.5, hi=2)] * 3, (1, 1, 1)))
            name = f"scale_{'uniform' if uniform else 'nonuniform'}_inherit_{inherit}"
            cases[name] = (models, [Layer(anims)], {})
    frames = [0, 3, 4.5, 9, 17, 22, 30, 41, 46]
    modes = {
        "constant_prev": (0x2, None), "constant_next": (0x102, None), "linear": (0x4, None),
        "cubic_auto": (0x108, None), "cubic_auto_clamped": (0x1108, None),
        "cubic_auto_time_independent": (0x2108, None),
        "cubic_auto_clamp_progressive": (0x4108, None), "cubic_auto_biased": (0x108, "bias"),
        "cubic_user": (0x408, "slopes"), "cubic_broken": (0xC08, "slopes"),
        "cubic_weighted": (0x3000408, "weights"), "cubic_tcb": (0x208, "tcb"),
        "mixed_modes": ("mixed", "weights"),
    }
    for name, (flags, data_kind) in modes.items():
        n = len(frames)

        def data(kind: str | None = data_kind, n: int = n) -> list | None:
            if kind == "slopes":
                return [(float(_RNG.uniform(-100, 100)), float(_RNG.uniform(-100, 100)), 0.0, 0.0)
                        for _ in range(n)]
            if kind == "bias":
                return [(float(_RNG.uniform(-900, 900)), float(_RNG.uniform(-900, 900)), 0.0, 0.0)
                        for _ in range(n)]
            if kind == "tcb":
                return [tuple(float(x) for x in _RNG.uniform(-0.8, 0.8, 3)) + (0.0,)
                        for _ in range(n)]
            if kind == "weights":
                return [(float(_RNG.uniform(-100, 100)), float(_RNG.uniform(-100, 100)),
                         int(_RNG.integers(500, 6000)) | (int(_RNG.integers(500, 6000)) << 16), 0.0)
                        for _ in range(n)]
            return None

        fl = ([int(x) for x in _RNG.choice(
            [0x2, 0x102, 0x4, 0x108, 0x408, 0xC08, 0x3000408, 0x1000408, 0x208], n)]
            if flags == "mixed" else flags)
        vals = _RNG.uniform(-90, 90, n)
        vals[3] = vals[2]  # a flat stretch, for the clamped modes
        models = [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (10, 0, 0)})]
        layer = Layer([
            Anim(0, "Lcl Rotation", [Curve(frames, vals.tolist(), fl, data()) for _ in range(3)]),
            Anim(1, "Lcl Translation", [Curve(frames, _RNG.uniform(-5, 5, n).tolist(), fl, data()),
                                        None, None], (10, 0, 0)),
        ])
        cases[f"curve_{name}"] = (models, [layer], {"start": -3, "stop": 50})
    for mode in "RMAK":
        for rep in (-1, 2):
            c = Curve([5, 9, 14, 20], [1.0, 4.0, -2.0, 3.0], 0x4 if mode != "K" else 0x408,
                      [(3.0, -2.0, 0.0, 0.0)] * 4, pre=(mode, rep), post=(mode, rep))
            cases[f"extrapolation_{mode}_{rep}"] = (
                [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (0, 1, 0)})],
                [Layer([Anim(0, "Lcl Translation", [c, None, None])])],
                {"start": -40, "stop": 90})
    for blend, weight in ((0, 100.0), (0, 40.0), (1, 100.0), (2, 30.0)):
        models = [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (10, 0, 0)})]
        base = Layer([_rot(0),
                      Anim(1, "Lcl Translation", [_rc(lo=-5, hi=5), _rc(lo=-5, hi=5), None],
                           (10, 0, 0)),
                      Anim(1, "Lcl Scaling", [_rc(lo=0.5, hi=2)] * 3, (1, 1, 1))])
        top = Layer([Anim(0, "Lcl Rotation", [_rc(lo=-20, hi=20) for _ in range(3)]),
                     Anim(1, "Lcl Translation", [_rc(lo=-1, hi=1), None, None]),
                     Anim(1, "Lcl Scaling", [_rc(lo=0.5, hi=2)] * 3, (1, 1, 1))],
                    blend_mode=blend, weight=weight)
        cases[f"layers_blend{blend}_weight{weight:g}"] = (models, [base, top], {})
    models = [SceneModel("Group", cls="Mesh", props={"Lcl Translation": (3, 4, 5),
                                                     "Lcl Rotation": (10, 20, 30)}),
              SceneModel("A", 0), SceneModel("B", 1, props={"Lcl Translation": (0, 5, 0)})]
    cases["mesh_parent_above_the_skeleton"] = (models, [Layer([_rot(1)])], {})
    cases["z_up_axes"] = (models, [Layer([_rot(1)])],
                          {"up": (2, 1), "front": (1, -1), "coord": (0, 1)})
    cases["millimetres"] = (models, [Layer([_rot(1)])], {"unit_scale": 0.1})
    return cases


CASES = _cases()


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fbx-scenes")
    return {name: binary_scene(d / f"{name}.fbx", models, layers, **kw)
            for name, (models, layers, kw) in CASES.items()}


@pytest.fixture(scope="module")
def scenes(scene_files: dict[str, Path]) -> dict[str, tuple[Path, dict]]:
    if not ufbx_available():
        pytest.skip(SKIP_REASON)
    results = run_oracle_batch(list(scene_files.values()))
    return {name: (p, r) for (name, p), r in zip(scene_files.items(), results, strict=True)}


@pytest.mark.parametrize("case", list(CASES))
def test_world_positions_match_ufbx(case: str, scenes: dict) -> None:
    path, oracle = scenes[case]
    motion = next(iter(read_fbx(path, axes="file").values()))
    names = [str(n) for n in oracle["names"]]
    um = float(oracle["unit_meters"])
    ref = oracle["pos_0"] * um
    w = motion.world_positions()
    assert w.shape[0] == ref.shape[0]
    got = np.stack([w[:, j] for j in range(motion.n_joints)], axis=1)
    want = np.stack([ref[:, names.index(n)] for n in motion.joint_names], axis=1)
    size = max(float(np.ptp(want.reshape(-1, 3), axis=0).max()), 1e-3)
    err = float(np.abs(got - want).max()) / size
    assert err <= REL_TOL, f"{case}: {err:.2e} of the scene size"


def test_z_up_scene_is_rotated_to_y_up(scene_files: dict[str, Path]) -> None:
    path = scene_files["z_up_axes"]
    y = next(iter(read_fbx(path).values()))
    z = next(iter(read_fbx(path, axes="file").values()))
    c = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    np.testing.assert_allclose(y.world_positions(), z.world_positions() @ c.T, atol=1e-12)
    np.testing.assert_allclose(y.world_rotations(), c @ z.world_rotations(), atol=1e-12)


def test_scale_is_baked_into_translations(scene_files: dict[str, Path]) -> None:
    path = scene_files["scale_uniform_inherit_1"]
    m = next(iter(read_fbx(path).values()))
    assert any(n.startswith("scale:") for n in m.notes)
    # rotations stay proper rotations (scale removed); positions come from the translations
    r = m.local_rotations
    np.testing.assert_allclose(np.einsum("fjik,fjil->fjkl", r, r),
                               np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
