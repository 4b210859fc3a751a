"""World positions judged by tolerance, not bytes (issue 24).

From 0.1.1, ``fk`` composes joints component-major (elementwise products, no BLAS), so its
sums round differently in the last bit from 0.1.0's. Two checks replace byte identity:

* every world position is within 1e-6 m of a float64 reference FK of the same file, written
  here independently: a plain per-joint loop over ``scipy.spatial.transform.Rotation``, the
  local rotations of a BVH file built by scipy from the file's own channel values (parsed
  here with ``str.split``), an FBX file's from the reader's local matrices;
* every float32 value a frames file stores (world positions, local quaternions) is within one
  float32 ulp of what 0.1.0 stores, computed by a frozen copy of 0.1.0's Euler conversion, FK
  and quaternion code kept below (``_V010_*``, not to be edited: it is the baseline).

And the same version on the same input is byte-identical run to run (``test_convert_twice_
gives_the_same_bytes``). Files: the synthetic session (BVH and FBX) and the real corpus
(``../shared/corpus`` or ``$HANDS_DATA_CORPUS``; skipped with the reason when absent).
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hands_data.domain.conventions import UNIT_TO_METRES
from hands_data.domain.motion import Motion
from hands_data.errors import HandsDataWarning
from hands_data.io.bvh import read_bvh
from hands_data.io.fbx import read_fbx
from hands_data.pipeline.conversion import convert

from .conftest import STANDARD_SESSION, corpus_params

#: The tolerance of issue 24: metres.
TOLERANCE_M = 1e-6
#: The session of these tests: the standard one written as BVH and FBX both.
SESSION = dict(STANDARD_SESSION, format="both")
BVH_PARAMS = corpus_params("bvh", ".bvh")
FBX_PARAMS = corpus_params("fbx", ".fbx")


# ---------------------------------------------------------------------------------------------
# the float64 reference: scipy, joint by joint
# ---------------------------------------------------------------------------------------------
def _parents_first(parents: np.ndarray) -> list[int]:
    done: set[int] = set()
    order: list[int] = []
    while len(order) < len(parents):
        for j, p in enumerate(parents.tolist()):
            if j not in done and (p < 0 or p in done):
                done.add(j)
                order.append(j)
    return order


def reference_fk(parents: np.ndarray, local: list[Rotation], trans: np.ndarray) -> np.ndarray:
    """``(F, J, 3)`` world positions: ``x_w[j] = R_w[p] t[j] + x_w[p]``, ``R_w[j] = R_w[p] R[j]``;
    ``local[j]``: the joint's rotations over the frames, ``trans`` ``(F, J, 3)``."""
    world_r: dict[int, Rotation] = {}
    world_x: dict[int, np.ndarray] = {}
    for j in _parents_first(parents):
        p = int(parents[j])
        if p < 0:
            world_r[j], world_x[j] = local[j], trans[:, j]
        else:
            world_r[j] = world_r[p] * local[j]
            world_x[j] = world_r[p].apply(trans[:, j]) + world_x[p]
    return np.stack([world_x[j] for j in range(len(parents))], axis=1)


def bvh_channel_values(path: Path) -> np.ndarray:
    """``(F, C)`` the numbers of the frame lines, parsed here (after ``Frame Time:``)."""
    lines = path.read_bytes().decode("utf-8", "replace").splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.strip().lower().startswith("frame time")) + 1
    rows = [[float(v) for v in ln.split()] for ln in lines[start:] if ln.strip()]
    return np.array(rows, dtype=np.float64).reshape(len(rows), -1)


def bvh_reference(path: Path, m: Motion) -> tuple[list[Rotation], np.ndarray]:
    """The local rotations (scipy, from the channels) and translations (metres) of a BVH file
    as the reader's documented conventions say (intrinsic, channel order; root convention
    ``channels``; a position channel replaces that axis of the offset)."""
    vals = bvh_channel_values(path)[: m.n_frames]
    scale = UNIT_TO_METRES[m.source_unit]
    trans = np.broadcast_to(m.offsets, (m.n_frames, m.n_joints, 3)).copy()
    local: list[Rotation] = []
    col = 0
    for j, chans in enumerate(m.channels):
        seq, angles = "", []
        for name in chans:
            axis = "XYZ".index(name[0].upper())
            if name[1:].lower() == "position":
                trans[:, j, axis] = vals[:, col] * scale
            else:
                seq += "XYZ"[axis]
                angles.append(vals[:, col])
            col += 1
        if seq:
            local.append(Rotation.from_euler(seq, np.stack(angles, axis=1), degrees=True))
        else:
            local.append(Rotation.identity(m.n_frames))
    return local, trans


def matrix_reference(m: Motion) -> tuple[list[Rotation], np.ndarray]:
    """The motion's own local matrices as scipy rotations (the FK reference alone)."""
    rot = np.asarray(m.local_rotations, dtype=np.float64)
    return [Rotation.from_matrix(rot[:, j]) for j in range(m.n_joints)], np.asarray(m.local_translations)


def _read_bvh(path: Path) -> Motion:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HandsDataWarning)
        return read_bvh(path, lenient=True)


def _session_files(synthetic, suffix: str) -> list[Path]:
    return sorted(synthetic.session(SESSION).rglob(f"*{suffix}"))


def _worst(m: Motion, want: np.ndarray) -> float:
    return float(np.abs(m.world_positions() - want).max()) if want.size else 0.0


def test_synthetic_bvh_positions_within_tolerance_of_reference(synthetic) -> None:
    files = _session_files(synthetic, ".bvh")
    assert files
    for path in files:
        m = _read_bvh(path)
        worst = _worst(m, reference_fk(m.parents, *bvh_reference(path, m)))
        assert worst <= TOLERANCE_M, (path.name, worst)


def test_synthetic_fbx_positions_within_tolerance_of_reference(synthetic) -> None:
    files = _session_files(synthetic, ".fbx")
    assert files
    for path in files:
        for m in read_fbx(path).values():
            worst = _worst(m, reference_fk(m.parents, *matrix_reference(m)))
            assert worst <= TOLERANCE_M, (path.name, m.actor, worst)


@pytest.mark.parametrize("path", BVH_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_corpus_bvh_positions_within_tolerance_of_reference(path: Path) -> None:
    m = _read_bvh(path)
    worst = _worst(m, reference_fk(m.parents, *bvh_reference(path, m)))
    assert worst <= TOLERANCE_M, worst


@pytest.mark.parametrize("path", FBX_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_corpus_fbx_positions_within_tolerance_of_reference(path: Path) -> None:
    for m in read_fbx(path).values():
        worst = _worst(m, reference_fk(m.parents, *matrix_reference(m)))
        assert worst <= TOLERANCE_M, (m.actor, worst)


# ---------------------------------------------------------------------------------------------
# 0.1.0's code, frozen (the baseline of the one-ulp check; copied from hands_data 0.1.0,
# kinematics/rotations.py and kinematics/fk.py, commit 6ac0143; do not edit)
# ---------------------------------------------------------------------------------------------
_V010_BLOCK = 4096
_V010_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _v010_cos_sin_half_tan(a: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.tan(a * a.dtype.type(scale))
    t2 = t * t
    inv = 1 / (1 + t2)
    return (1 - t2) * inv, 2 * t * inv


def _v010_fill_tait_bryan(out: np.ndarray, c: np.ndarray, s: np.ndarray, x: int, y: int, z: int) -> None:
    c0, c1, c2 = c[:, 0], c[:, 1], c[:, 2]
    s0, s1, s2 = s[:, 0], s[:, 1], s[:, 2]
    s0s1, c0s1 = s0 * s1, c0 * s1
    out[:, x, x] = c1 * c2
    out[:, x, y] = -c1 * s2
    out[:, x, z] = s1
    out[:, y, x] = s0s1 * c2 + c0 * s2
    out[:, y, y] = c0 * c2 - s0s1 * s2
    out[:, y, z] = -s0 * c1
    out[:, z, x] = s0 * s2 - c0s1 * c2
    out[:, z, y] = c0s1 * s2 + s0 * c2
    out[:, z, z] = c0 * c1


def _v010_euler_to_rotmat_intrinsic(a: np.ndarray, order: str) -> np.ndarray:
    """0.1.0's ``euler_to_rotmat(a, order, extrinsic=False)`` for a Tait-Bryan order (BVH's)."""
    i, j = _V010_AXIS[order[0]], _V010_AXIS[order[1]]
    k = 3 - i - j
    sign = -1.0 if (j - i) % 3 == 2 else 1.0
    half = sign * (np.pi / 360)
    flat = a.reshape(-1, 3)
    out = np.empty((flat.shape[0], 3, 3), dtype=a.dtype)
    for b in range(0, flat.shape[0], _V010_BLOCK):
        c, s = _v010_cos_sin_half_tan(flat[b : b + _V010_BLOCK], half)
        _v010_fill_tait_bryan(out[b : b + _V010_BLOCK], c, s, i, j, k)
    return out.reshape(*a.shape[:-1], 3, 3)


def _v010_rotmat_to_unitquat_block(m: np.ndarray, q: np.ndarray) -> None:
    r00, r01, r02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    r10, r11, r12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    r20, r21, r22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    d = r00 - r11
    tx = 1 + d - r22
    ty = 1 - d - r22
    d = r00 + r11
    tz = 1 - d + r22
    tw = 1 + d + r22
    xy, xz, yz = r10 + r01, r02 + r20, r21 + r12
    wx, wy, wz = r21 - r12, r02 - r20, r10 - r01
    big = np.maximum(np.maximum(tx, ty), np.maximum(tz, tw))
    cw, cx, cy = tw >= big, tx >= big, ty >= big
    qx = np.where(cw, wx, np.where(cx, tx, np.where(cy, xy, xz)))
    qy = np.where(cw, wy, np.where(cx, xy, np.where(cy, ty, yz)))
    qz = np.where(cw, wz, np.where(cx, xz, np.where(cy, yz, tz)))
    qw = np.where(cw, tw, np.where(cx, wx, np.where(cy, wy, wz)))
    inv = 1 / np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    np.negative(inv, out=inv, where=qw < 0)
    q[:, 0] = qx * inv
    q[:, 1] = qy * inv
    q[:, 2] = qz * inv
    q[:, 3] = qw * inv


def _v010_rotmat_to_unitquat(m: np.ndarray) -> np.ndarray:
    flat = m.reshape(-1, 3, 3)
    q = np.empty((flat.shape[0], 4), dtype=m.dtype)
    for b in range(0, flat.shape[0], _V010_BLOCK):
        _v010_rotmat_to_unitquat_block(flat[b : b + _V010_BLOCK], q[b : b + _V010_BLOCK])
    return q.reshape(*m.shape[:-2], 4)


def _v010_fk(parents: np.ndarray, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """0.1.0's ``fk`` (BLAS ``matmul`` per joint, joint-major): the world positions ``(F, J, 3)``."""
    n_frames, n_joints = rot.shape[:2]
    rot_jm = np.ascontiguousarray(rot.transpose(1, 0, 2, 3))
    trans_jm = np.ascontiguousarray(trans.transpose(1, 0, 2))
    w_rot = np.empty((n_joints, n_frames, 3, 3))
    w_pos = np.empty((n_joints, n_frames, 3))
    for j in _parents_first(parents):
        pj = int(parents[j])
        if pj < 0:
            w_rot[j] = rot_jm[j]
            w_pos[j] = trans_jm[j]
            continue
        pr = w_rot[pj]
        r_j = rot_jm[j]
        if n_frames > 1 and bool((r_j == r_j[:1]).all()):
            np.matmul(pr.reshape(-1, 3), r_j[0], out=w_rot[j].reshape(-1, 3))
        else:
            np.matmul(pr, r_j, out=w_rot[j])
        t_j = trans_jm[j]
        if n_frames > 1 and bool((t_j == t_j[:1]).all()):
            np.matmul(pr.reshape(-1, 3), t_j[0], out=w_pos[j].reshape(-1))
        else:
            np.matmul(pr, t_j[:, :, None], out=w_pos[j][:, :, None])
        w_pos[j] += w_pos[pj]
    return w_pos.transpose(1, 0, 2)


def v010_bvh_stored(path: Path, m: Motion) -> tuple[np.ndarray, np.ndarray]:
    """What 0.1.0 stores for this BVH file's motion: float32 world positions ``(F, J, 3)`` and
    local quaternions ``(F, J, 4)``, from the channel values by 0.1.0's code above."""
    vals = bvh_channel_values(path)[: m.n_frames]
    rot = np.broadcast_to(np.eye(3), (m.n_frames, m.n_joints, 3, 3)).copy()
    col = 0
    for j, chans in enumerate(m.channels):
        axes, angles = "", []
        for name in chans:
            if name[1:].lower() != "position":
                axes += name[0].upper()
                angles.append(vals[:, col])
            col += 1
        if axes:
            order = axes + "".join(a for a in "XYZ" if a not in axes)
            ang = np.zeros((m.n_frames, 3))
            ang[:, : len(angles)] = np.stack(angles, axis=1)
            rot[:, j] = _v010_euler_to_rotmat_intrinsic(ang, order)
    _, trans = bvh_reference(path, m)
    pos = _v010_fk(m.parents, rot, trans).astype(np.float32)
    quat = _v010_rotmat_to_unitquat(np.ascontiguousarray(rot.transpose(1, 0, 2, 3))).transpose(1, 0, 2)
    return pos, quat.astype(np.float32)


# ---------------------------------------------------------------------------------------------
# one float32 ulp of 0.1.0's stored values
# ---------------------------------------------------------------------------------------------
def ulps_apart(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How many float32 values lie between ``a`` and ``b`` (0 where equal), elementwise; the
    float32 bit patterns mapped to a monotone integer line (so -0 and +0 are 0 apart)."""
    def line(x: np.ndarray) -> np.ndarray:
        i = np.ascontiguousarray(x, dtype=np.float32).view(np.int32).astype(np.int64)
        return np.where(i < 0, -(i & 0x7FFFFFFF), i)

    return np.abs(line(a) - line(b))


def assert_within_one_ulp(new: np.ndarray, old: np.ndarray, what: str) -> None:
    """Within one float32 ulp; a value whose float64 origin is rounding noise about zero (the
    two differ by less than 1e-12) may be any number of ulps apart (an ulp of 1e-17 is no
    measure of a position)."""
    apart = ulps_apart(new, old)
    noise = np.abs(new.astype(np.float64) - old.astype(np.float64)) < 1e-12
    bad = (apart > 1) & ~noise
    assert not bad.any(), (f"{what}: {int(bad.sum())} values more than one ulp from 0.1.0's, e.g. "
                           f"{new[bad][:3]} against {old[bad][:3]}")


def _check_bvh_against_v010(path: Path) -> None:
    m = _read_bvh(path)
    pos, quat = v010_bvh_stored(path, m)
    assert_within_one_ulp(m.world_positions().astype(np.float32), pos, f"{path.name} positions")
    assert_within_one_ulp(m.local_unitquats().astype(np.float32), quat, f"{path.name} rotations")


def test_synthetic_bvh_stored_values_within_one_ulp_of_v010(synthetic) -> None:
    for path in _session_files(synthetic, ".bvh"):
        _check_bvh_against_v010(path)


@pytest.mark.parametrize("path", BVH_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_corpus_bvh_stored_values_within_one_ulp_of_v010(path: Path) -> None:
    _check_bvh_against_v010(path)


@pytest.mark.parametrize("path", FBX_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_corpus_fbx_positions_within_one_ulp_of_v010_fk(path: Path) -> None:
    """The FK of an FBX file's motion against 0.1.0's FK of the same local transforms."""
    for m in read_fbx(path).values():
        old = _v010_fk(m.parents, np.asarray(m.local_rotations), np.asarray(m.local_translations))
        assert_within_one_ulp(m.world_positions().astype(np.float32), old.astype(np.float32),
                              f"{path.name} {m.actor}")


def test_synthetic_fbx_positions_within_one_ulp_of_v010_fk(synthetic) -> None:
    for path in _session_files(synthetic, ".fbx"):
        for m in read_fbx(path).values():
            old = _v010_fk(m.parents, np.asarray(m.local_rotations), np.asarray(m.local_translations))
            assert_within_one_ulp(m.world_positions().astype(np.float32), old.astype(np.float32),
                                  f"{path.name} {m.actor}")


def test_the_frozen_baseline_is_not_the_code_under_test() -> None:
    """The baseline differs from today's FK somewhere (else the one-ulp check proves nothing)."""
    rng = np.random.default_rng(2)
    parents = np.array([-1, 0, 1, 2, 3, 4, 5, 6])
    rot = Rotation.random(500 * 8, random_state=3).as_matrix().reshape(500, 8, 3, 3)
    trans = rng.uniform(-0.5, 0.5, (500, 8, 3))
    from hands_data.kinematics.fk import fk

    new = fk(parents, rot, trans)[1]
    old = _v010_fk(parents, rot, trans)
    assert np.abs(new - old).max() < 1e-14
    assert not np.array_equal(new, old)


# ---------------------------------------------------------------------------------------------
# the same version, the same bytes
# ---------------------------------------------------------------------------------------------
def _digest(root: Path) -> dict[str, str]:
    """sha256 of every file of a dataset but the run's own records under ``.hands-data/``
    (the stat cache holds the outputs' mtimes)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] != ".hands-data"}


def test_convert_twice_gives_the_same_bytes(synthetic, tmp_path: Path) -> None:
    src = synthetic.session(SESSION)
    a = convert(src, tmp_path / "a", workers=1)
    b = convert(src, tmp_path / "b", workers=2)
    assert a.ok and b.ok
    da, db = _digest(tmp_path / "a"), _digest(tmp_path / "b")
    assert da.keys() == db.keys()
    assert [k for k in da if da[k] != db[k]] == []


# ---------------------------------------------------------------------------------------------
# a dataset of the previous version: converted again once, not reported as damaged
# ---------------------------------------------------------------------------------------------
def _convert_quietly(src: Path, out: Path, caplog: pytest.LogCaptureFixture):
    caplog.clear()
    with caplog.at_level("WARNING"):
        report = convert(src, out, workers=1)
    assert report.ok, report.failed
    assert [r.getMessage() for r in caplog.records if r.levelname in ("WARNING", "ERROR")] == []
    return report


def test_a_dataset_of_the_previous_version_is_converted_again_once(
    synthetic, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture,
) -> None:
    """The version stamp decides: a dataset 0.1.0 wrote (here: the version monkeypatched) is
    converted anew by this version, with no warning, then kept by the next run; ``verify``
    finds nothing wrong before or after."""
    import hands_data.pipeline.conversion as conversion
    from hands_data._version import __version__
    from hands_data.store.integrity import read_manifest, verify_dataset

    src = synthetic.session(SESSION)
    out = tmp_path / "ds"
    with monkeypatch.context() as mp:
        mp.setattr(conversion, "__version__", "0.1.0")
        first = _convert_quietly(src, out, caplog)
    manifest = read_manifest(out)
    assert manifest is not None and manifest.tool_version == "0.1.0"
    assert verify_dataset(out) == []
    again = _convert_quietly(src, out, caplog)
    assert sorted(again.converted) == sorted(first.converted) and again.skipped == []
    manifest = read_manifest(out)
    assert manifest is not None and manifest.tool_version == __version__
    assert verify_dataset(out) == []
    third = _convert_quietly(src, out, caplog)
    assert third.converted == [] and sorted(third.skipped) == sorted(first.converted)


def _previous_checkout() -> Path:
    import os

    p = os.environ.get("HANDS_DATA_PREVIOUS_CHECKOUT")
    if not p or not (Path(p) / "hands_data" / "__init__.py").is_file():
        pytest.skip("no previous checkout: set HANDS_DATA_PREVIOUS_CHECKOUT to a checkout of 0.1.0 "
                    "(e.g. git worktree add ../hands-data-0.1.0 71807bc)")
    return Path(p)


def _frames_values(root: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    import pyarrow.parquet as pq

    out = {}
    for f in sorted((root / "frames").rglob("*.parquet")):
        t = pq.read_table(f, columns=["positions", "rotations"])
        pos = np.asarray(t.column("positions").combine_chunks().flatten(), dtype=np.float32)
        rot = np.asarray(t.column("rotations").combine_chunks().flatten(), dtype=np.float32)
        out[str(f.relative_to(root))] = (pos, rot)
    return out


def test_a_dataset_the_previous_checkout_wrote(synthetic, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """With a checkout of 0.1.0: its dataset verifies, is converted again once by this version
    with no warning, and every stored position and rotation (BVH and FBX takes) is within one
    float32 ulp of what it stored."""
    import os
    import subprocess
    import sys

    from hands_data.store.integrity import verify_dataset

    prev = _previous_checkout()
    src = synthetic.session(SESSION)
    out = tmp_path / "ds"
    env = dict(os.environ, PYTHONPATH=str(prev))
    code = ("import sys; from hands_data.pipeline.conversion import convert; "
            "r = convert(sys.argv[1], sys.argv[2], workers=1); sys.exit(0 if r.ok else 1)")
    subprocess.run([sys.executable, "-P", "-c", code, str(src), str(out)], check=True, env=env, cwd=tmp_path)
    from hands_data._version import __version__
    from hands_data.store.integrity import read_manifest

    written = read_manifest(out)
    assert written is not None and written.tool_version != __version__  # the checkout's code wrote it
    old = _frames_values(out)
    assert old and verify_dataset(out) == []
    again = _convert_quietly(src, out, caplog)
    assert again.skipped == [] and again.converted
    assert verify_dataset(out) == []
    new = _frames_values(out)
    assert new.keys() == old.keys()
    for name, (pos, rot) in new.items():
        assert_within_one_ulp(pos, old[name][0], f"{name} positions")
        assert_within_one_ulp(rot, old[name][1], f"{name} rotations")
