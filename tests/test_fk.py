"""Forward kinematics: ``fk`` against ``fk_naive`` and against bvhio on every corpus BVH."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hands_data.domain.conventions import UNIT_TO_METRES
from hands_data.errors import SkeletonError
from hands_data.io.bvh import read_bvh
from hands_data.kinematics.fk import fk, fk_naive, topological_order

from .conftest import corpus_files, corpus_params, require_corpus

BVH_FILES = corpus_files("bvh", ".bvh")
BVH_PARAMS = corpus_params("bvh", ".bvh")
#: frames of each file compared with bvhio (its per-frame Python FK is slow)
BVHIO_FRAMES = 8


def random_skeleton(rng: np.random.Generator, n_joints: int, *, shuffled: bool) -> np.ndarray:
    """Random tree parents; ``shuffled`` puts some parents after their children."""
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, n_joints)], dtype=np.intp)
    if not shuffled:
        return parents
    perm = rng.permutation(n_joints)  # new index k holds old joint perm[k]
    inv = np.argsort(perm)
    return np.array([inv[parents[j]] if parents[j] >= 0 else -1 for j in perm], dtype=np.intp)


def random_pose(rng: np.random.Generator, n_frames: int, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    rot = Rotation.random(n_frames * n_joints, random_state=int(rng.integers(1 << 31))).as_matrix()
    trans = rng.uniform(-0.5, 0.5, (n_frames, n_joints, 3))
    return rot.reshape(n_frames, n_joints, 3, 3), trans


@pytest.mark.parametrize("shuffled", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_fk_matches_naive_float64(seed: int, shuffled: bool) -> None:
    rng = np.random.default_rng(seed)
    n_joints = int(rng.integers(1, 30))
    parents = random_skeleton(rng, n_joints, shuffled=shuffled)
    rot, trans = random_pose(rng, 7, n_joints)
    w_rot, w_pos = fk(parents, rot, trans)
    n_rot, n_pos = fk_naive(parents, rot, trans)
    assert w_rot.dtype == np.float64 and w_pos.shape == (7, n_joints, 3)
    np.testing.assert_allclose(w_pos, n_pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(w_rot, n_rot, rtol=0, atol=1e-12)
    # constant (J, 3) translations give the same as broadcasting them
    c_rot, c_pos = fk(parents, rot, trans[0])
    b_rot, b_pos = fk_naive(parents, rot, trans[0])
    np.testing.assert_allclose(c_pos, b_pos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c_rot, b_rot, rtol=0, atol=1e-12)


def test_fk_several_roots_and_deep_chain() -> None:
    rng = np.random.default_rng(11)
    parents = np.array([-1, 0, -1, 2, 3, 1] + list(range(5, 5 + 60)), dtype=np.intp)
    rot, trans = random_pose(rng, 4, parents.shape[0])
    np.testing.assert_allclose(fk(parents, rot, trans)[1], fk_naive(parents, rot, trans)[1], atol=1e-9)


def test_fk_float32() -> None:
    rng = np.random.default_rng(5)
    parents = random_skeleton(rng, 25, shuffled=True)
    rot, trans = random_pose(rng, 9, 25)
    w_rot, w_pos = fk(parents, rot.astype(np.float32), trans.astype(np.float32))
    assert w_rot.dtype == np.float32 and w_pos.dtype == np.float32
    _, n_pos = fk_naive(parents, rot, trans)
    np.testing.assert_allclose(w_pos, n_pos, rtol=0, atol=1e-5)


def test_fk_frame_major_and_joint_major_inputs_agree() -> None:
    rng = np.random.default_rng(6)
    parents = random_skeleton(rng, 10, shuffled=False)
    rot, trans = random_pose(rng, 5, 10)
    jm_rot = np.ascontiguousarray(rot.transpose(1, 0, 2, 3)).transpose(1, 0, 2, 3)
    jm_trans = np.ascontiguousarray(trans.transpose(1, 0, 2)).transpose(1, 0, 2)
    a = fk(parents, rot, trans)
    b = fk(parents, jm_rot, jm_trans)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_fk_zero_frames_and_errors() -> None:
    parents = np.array([-1, 0])
    w_rot, w_pos = fk(parents, np.zeros((0, 2, 3, 3)), np.zeros((0, 2, 3)))
    assert w_rot.shape == (0, 2, 3, 3) and w_pos.shape == (0, 2, 3)
    with pytest.raises(ValueError, match="local_rotations"):
        fk(parents, np.zeros((2, 3, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="local_translations"):
        fk(parents, np.zeros((1, 2, 3, 3)), np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="parents"):
        fk(np.array([-1]), np.zeros((1, 2, 3, 3)), np.zeros((1, 2, 3)))
    with pytest.raises(SkeletonError, match="cyclic"):
        topological_order(np.array([1, 0]))


# ---------------------------------------------------------------------------------------------
# against bvhio on real files
# ---------------------------------------------------------------------------------------------
def _bvhio_world_positions(path: Path, n_sample: int) -> tuple[list[int], np.ndarray]:
    """bvhio's ``PositionWorld`` of every joint (file order) at ``n_sample`` frames, file units.

    The same as ``readAsHierarchy(path)`` + ``loadPose(f)``, but with the keyframes cut to the
    sampled frames before bvhio's slow hierarchy conversion. Returns ``(frames, (K, J, 3))``.
    """
    bvhio = pytest.importorskip("bvhio")
    container = bvhio.readAsBvh(str(path))
    n_frames = len(container.Root.Keyframes)  # bvhio reads as many frames as 'Frames:' says
    frames = sorted({int(f) for f in np.linspace(0, n_frames - 1, min(n_frames, n_sample))})

    def trim(joint: object) -> None:
        joint.Keyframes = [joint.Keyframes[f] for f in frames]  # type: ignore[attr-defined]
        for child in joint.Children:  # type: ignore[attr-defined]
            trim(child)

    trim(container.Root)
    root = bvhio.convertBvhToHierarchy(container.Root).loadRestPose(recursive=True)
    layout = [j for j, _, _ in root.layout()]
    out = np.empty((len(frames), len(layout), 3))
    for k in range(len(frames)):
        root.loadPose(k)
        for i, joint in enumerate(layout):
            p = joint.PositionWorld
            out[k, i] = (p.x, p.y, p.z)
    return frames, out


def test_corpus_present_for_bvhio_comparison() -> None:
    require_corpus("bvh")
    assert BVH_FILES, "corpus bvh/ folder holds no .bvh files"


@pytest.mark.parametrize("path", BVH_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_fk_matches_bvhio(path: Path) -> None:
    require_corpus("bvh")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # one corpus file has one more frame line than it says
        motion = read_bvh(path, lenient=True)
    frames, ref = _bvhio_world_positions(path, BVHIO_FRAMES)
    ours = motion.world_positions()[frames] / UNIT_TO_METRES[motion.source_unit]
    assert ref.shape == ours.shape
    size = float(np.ptp(ours.reshape(-1, 3), axis=0).max())
    # bvhio computes in float32 (glm): agree to ~1e-4 of the skeleton's size
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-4 * size)
    # and fk itself agrees with the per-frame oracle on these frames
    _, naive = fk_naive(motion.parents, motion.local_rotations[frames], motion.local_translations[frames])
    np.testing.assert_allclose(motion.world_positions()[frames], naive, rtol=0, atol=1e-9)


def test_first_joint_written_as_joint(tmp_path: Path) -> None:
    """bvhio refuses a first joint written as JOINT; lenient read_bvh takes it, same FK."""
    bvhio = pytest.importorskip("bvhio")
    from hands_data.domain.motion import Motion
    from hands_data.io.bvh import write_bvh

    rng = np.random.default_rng(12)
    parents = random_skeleton(rng, 8, shuffled=False)
    rot, trans = random_pose(rng, 3, 8)
    trans[:, 1:] = trans[0, 1:]  # only the root moves
    motion = Motion(
        joint_names=tuple(f"J{j}" for j in range(8)), parents=parents, offsets=trans[0],
        local_rotations=rot, local_translations=trans, frame_period_ns=40_000_000,
    )
    good = tmp_path / "root.bvh"
    write_bvh(motion, good, unit="cm", precision=9)
    bad = tmp_path / "joint.bvh"
    bad.write_text(good.read_text().replace("ROOT J0", "JOINT J0", 1))
    with pytest.raises(SyntaxError):
        bvhio.readAsBvh(str(bad))
    with pytest.warns(UserWarning, match="JOINT"):
        ours = read_bvh(bad, lenient=True, unit="cm")
    frames, ref = _bvhio_world_positions(good, 3)
    np.testing.assert_allclose(ours.world_positions()[frames] * 100, ref, rtol=0, atol=1e-4 * 100)
