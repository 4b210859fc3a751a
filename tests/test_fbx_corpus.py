"""The FBX reader on every real file of ``shared/corpus/fbx``, checked against ufbx.

For every file and every animation stack, the world position of every bone, at every frame,
must equal ufbx's to 1e-6 of the skeleton's size (the diagonal of the bounding box of all
bone positions over the take). ufbx runs in a subprocess (``tests/ufbx_oracle.py``).

Bone selection: ufbx's bones are the nodes with a bone attribute (``LimbNode``/``Limb``/
``Root``); hands-data's joints are those plus their ``Null``/``Root`` armature ancestors
(Blender's ``Armature``, Maya's ``Character1_Reference``), minus Blender's ``*_end`` leaf
bones, which become end sites. Names are matched with the actor namespace put back
(``actor:Joint``). Every ufbx bone must be a hands-data joint or end site; every extra joint
must be an armature ``Null``/``Root``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hands_data.domain.motion import Motion
from hands_data.domain.skeleton_profile import CAPTURY69, match_profile
from hands_data.errors import FbxParseError
from hands_data.io.fbx import fbx_axis_matrix, fbx_stacks, read_fbx

from .conftest import corpus_files, corpus_params, require_corpus
from .ufbx_oracle import SKIP_REASON, run_oracle, run_oracle_batch, ufbx_available

FBX_FILES = corpus_files("fbx", ".fbx")
#: One parameter per corpus file, or a single skipped one that says why there are none.
FILE_PARAMS = corpus_params("fbx", ".fbx")
#: Tolerance: world positions agree to this fraction of the skeleton's size.
REL_TOL = 1e-6


def _ids(paths: list) -> list[str]:
    return [p.stem if isinstance(p, Path) else "no-corpus" for p in paths]


@pytest.fixture(scope="session")
def corpus_oracle() -> dict[str, dict]:
    """ufbx's answers for every corpus file, computed once per session in one child process."""
    if not ufbx_available():
        pytest.skip(SKIP_REASON)
    require_corpus("fbx")
    results = run_oracle_batch(FBX_FILES)
    return {str(p): r for p, r in zip(FBX_FILES, results, strict=True)}


def full_name(motion: Motion, name: str) -> str:
    return f"{motion.actor}:{name}" if motion.actor else name


def positions_by_name(motions: dict) -> tuple[dict[str, np.ndarray], set[str]]:
    """World positions ``(F, 3)`` metres of every joint and end site, by full name."""
    out: dict[str, np.ndarray] = {}
    ends: set[str] = set()
    for m in motions.values():
        w = m.world_positions()
        r = m.world_rotations()
        for j, n in enumerate(m.joint_names):
            out[full_name(m, n)] = w[:, j]
        for e in m.end_sites:
            nm = full_name(m, e.name)
            out[nm] = w[:, e.parent] + np.einsum("fij,j->fi", r[:, e.parent], np.asarray(e.offset))
            ends.add(nm)
    return out, ends


def compare_with_oracle(path: Path, oracle: dict, stack: str | None, key: str) -> float:
    """Max error of hands-data vs ufbx, relative to the skeleton size; asserts coverage."""
    motions = read_fbx(path, stack=stack, axes="file")
    mine, ends = positions_by_name(motions)
    names = [str(n) for n in oracle["names"]]
    counts = {n: names.count(n) for n in names}
    um = float(oracle["unit_meters"])
    ref = oracle[key] * um
    if ref.ndim == 2:  # a rest pose: one frame
        ref = ref[None]
    bones = [i for i, n in enumerate(names) if oracle["is_bone"][i] and counts[n] == 1]
    assert bones, "ufbx found no bones"
    missing = [names[i] for i in bones if names[i] not in mine]
    assert not missing, f"ufbx bones that hands-data lost: {missing}"
    extra = [n for n in mine if n not in counts]
    assert not extra, f"joints ufbx does not know: {extra}"
    by_index = {n: i for i, n in enumerate(names)}
    for n in mine:
        i = by_index[n]
        if not oracle["is_bone"][i]:
            assert n not in ends
    pts = ref[:, bones].reshape(-1, 3)
    size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    assert size > 0
    worst = 0.0
    for n, p in mine.items():
        q = ref[:, by_index[n]]
        assert p.shape == q.shape, f"{n}: {p.shape[0]} frames, ufbx {q.shape[0]}"
        worst = max(worst, float(np.abs(p - q).max()))
    return worst / size


def test_corpus_present() -> None:
    d = require_corpus("fbx")
    assert len(FBX_FILES) >= 1, f"no .fbx files in {d}"


@pytest.mark.parametrize("path", FILE_PARAMS, ids=_ids(FBX_FILES or [None]))
def test_matches_ufbx_every_stack_every_frame(path: Path, corpus_oracle: dict) -> None:
    oracle = corpus_oracle[str(path)]
    stacks = [str(s) for s in oracle["stack_names"]]
    assert fbx_stacks(path) == stacks
    if not stacks:
        rel = compare_with_oracle(path, oracle, None, "rest_composed")
        assert rel <= REL_TOL, f"rest pose differs from ufbx by {rel:.2e} of the skeleton size"
        # with no animation, ufbx's own node_to_world (which applies inherit modes) agrees too
        rel2 = compare_with_oracle(path, oracle, None, "rest_node_to_world")
        assert rel2 <= REL_TOL
        return
    for k, stack in enumerate(stacks):
        motions = read_fbx(path, stack=stack, axes="file")
        m = next(iter(motions.values()))
        assert m.n_frames == oracle[f"pos_{k}"].shape[0]
        assert abs(m.fps - float(oracle["fps"])) < 1e-6 * float(oracle["fps"])
        rel = compare_with_oracle(path, oracle, stack, f"pos_{k}")
        assert rel <= REL_TOL, f"{stack!r}: differs from ufbx by {rel:.2e} of the skeleton size"


@pytest.mark.parametrize("path", FILE_PARAMS, ids=_ids(FBX_FILES or [None]))
def test_units_and_axes_recorded(path: Path, corpus_oracle: dict) -> None:
    oracle = corpus_oracle[str(path)]
    motions = read_fbx(path)
    um = float(oracle["unit_meters"])
    expected = {0.001: "mm", 0.01: "cm", 1.0: "m"}.get(um, f"{um:g} m")
    for m in motions.values():
        assert m.source_unit == expected
        assert m.unit_detected
        up = int(oracle["axes"][1])  # ufbx CoordinateAxis: 0 +X, 1 -X, 2 +Y, ...
        assert m.up_axis == ("-" if up % 2 else "") + "XYZ"[up // 2]
        assert m.parents.shape == (m.n_joints,)
        assert np.all(m.parents < np.arange(m.n_joints)), "parents must come before children"
        assert np.isfinite(m.local_translations).all() and np.isfinite(m.local_rotations).all()


def test_captury_avatar() -> None:
    d = require_corpus("fbx")
    path = d / "captury_defaultLive_tpose.fbx"
    if not path.exists():
        pytest.skip(f"{path.name} not in the corpus")
    motions = read_fbx(path)
    assert list(motions) == ["captury_defaultLive_tpose"]
    m = motions["captury_defaultLive_tpose"]
    assert m.actor is None
    assert m.source_unit == "mm" and m.unit_detected
    assert m.up_axis == "Y"
    body = ["Hips", "Spine", "Spine1", "Spine2", "Spine3", "Spine4", "Neck", "Head", "HeadEE"]
    for side in ("Left", "Right"):
        body += [f"{side}{j}" for j in ("Shoulder", "Arm", "ForeArm", "Hand", "HandEE",
                                        "UpLeg", "Leg", "Foot", "ToeBase", "FootEE")]
    assert m.joint_names[0] == "Root"
    assert set(m.joint_names) == {"Root", *body}
    parent = {n: (m.joint_names[p] if p >= 0 else None) for n, p in zip(m.joint_names, m.parents, strict=True)}
    assert parent["Hips"] == "Root" and parent["Spine"] == "Hips" and parent["HeadEE"] == "Head"
    assert parent["LeftHandEE"] == "LeftHand" and parent["RightFootEE"] == "RightToeBase"
    # the Captury-69 profile: every body joint is there, the hands' fingers are not
    pm = match_profile([n for n in m.joint_names if n != "Root"], CAPTURY69)
    assert pm.extra == []
    assert all("Hand" in n and n not in ("LeftHand", "RightHand", "LeftHandEE", "RightHandEE")
               for n in pm.missing)
    # T-pose stack: 1 s to 2 s at 1 fps; millimetres became metres (a ~1.77 m person)
    assert m.n_frames == 2 and m.fps == pytest.approx(1.0)
    w = m.world_positions()[0]
    height = w[m.joint_index("HeadEE"), 1] - w[m.joint_index("LeftFootEE"), 1]
    assert 1.6 < height < 1.95
    mm = read_fbx(path, unit="mm")["captury_defaultLive_tpose"]
    assert not mm.unit_detected
    cm = read_fbx(path, unit="cm")["captury_defaultLive_tpose"]
    np.testing.assert_allclose(cm.world_positions(), 10 * m.world_positions(), rtol=1e-12, atol=1e-12)


def test_z_up_file_is_converted_to_y_up() -> None:
    d = require_corpus("fbx")
    path = d / "ufbx_max_transformed_skin_6100_binary.fbx"
    if not path.exists():
        pytest.skip(f"{path.name} not in the corpus")
    y = read_fbx(path)["ufbx_max_transformed_skin_6100_binary"]
    z = read_fbx(path, axes="file")["ufbx_max_transformed_skin_6100_binary"]
    assert y.up_axis == "Z" and z.up_axis == "Z"
    c = fbx_axis_matrix((2, 1), (0, 1), (1, -1))
    np.testing.assert_allclose(c, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-15)
    np.testing.assert_allclose(y.world_positions(), z.world_positions() @ c.T, atol=1e-12)
    # only the roots change: local rotations below them are the file's
    np.testing.assert_allclose(y.local_rotations[:, 1:], z.local_rotations[:, 1:], atol=1e-15)
    assert any("converted to Y up" in n for n in y.notes)


def test_maya_6100_and_7400_are_the_same_scene() -> None:
    """The corpus's real twin: one Maya HumanIK scene saved as FBX 6.1 (cm) and 7.4 (m, scaled)."""
    d = require_corpus("fbx")
    a_path = d / "ufbx_maya_character_6100_binary.fbx"
    b_path = d / "ufbx_maya_human_ik_7400_binary.fbx"
    if not (a_path.exists() and b_path.exists()):
        pytest.skip("the Maya twin files are not in the corpus")
    a = next(iter(read_fbx(a_path).values()))
    b = next(iter(read_fbx(b_path).values()))
    assert a.joint_names == b.joint_names
    np.testing.assert_array_equal(a.parents, b.parents)
    assert a.n_frames == b.n_frames and a.frame_period_ns == b.frame_period_ns
    assert (a.source_unit, b.source_unit) == ("cm", "m")
    # stored differently (7.4 in metres with Lcl Scaling 0.01 and segment scale compensation,
    # some finger joints oriented differently) but the same pose: world positions agree to
    # the float32 precision of the stored values
    np.testing.assert_allclose(a.world_positions(), b.world_positions(), atol=1e-6)


def test_unknown_take_is_an_error() -> None:
    d = require_corpus("fbx")
    path = d / "assimp_huesitos.fbx"
    if not path.exists():
        pytest.skip(f"{path.name} not in the corpus")
    with pytest.raises(FbxParseError, match="no animation stack named 'nope'"):
        read_fbx(path, stack="nope")


def test_blender_end_bones_become_end_sites() -> None:
    d = require_corpus("fbx")
    path = d / "assimp_animation_with_skeleton.fbx"
    if not path.exists():
        pytest.skip(f"{path.name} not in the corpus")
    m = next(iter(read_fbx(path).values()))
    assert {e.name for e in m.end_sites} == {"Bone.006_end", "Bone.013_end"}
    assert not any(n.endswith("_end") for n in m.joint_names)
    for e in m.end_sites:
        assert m.joint_names[e.parent] + "_end" == e.name
    assert m.joint_names[0] == "Armature"  # the Null above the bones is kept as the root


def test_oracle_reports_ufbx_settings() -> None:
    if not ufbx_available():
        pytest.skip(SKIP_REASON)
    d = require_corpus("fbx")
    path = d / "captury_defaultLive_tpose.fbx"
    if not path.exists():
        pytest.skip(f"{path.name} not in the corpus")
    o = run_oracle(path)
    assert float(o["unit_meters"]) == pytest.approx(0.001)
    assert [str(s) for s in o["stack_names"]] == ["T-Pose"]
    np.testing.assert_allclose(o["span_0"], [1.0, 2.0])
