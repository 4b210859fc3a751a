"""``write_fbx`` -> ``read_fbx`` round trips, and ufbx reading what the writer writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hands_data.domain.motion import EndSite, Motion
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import FbxParseError
from hands_data.io.fbx import fbx_stacks, parse_fbx, read_fbx, write_fbx
from hands_data.kinematics.rotations import euler_to_rotmat

from .ufbx_oracle import SKIP_REASON, run_oracle, ufbx_available


def captury_like(n_frames: int, seed: int, *, x: float = 0.0, period_ns: int = 40_000_000) -> Motion:
    """A Captury-69 motion with random smooth rotations (up to 60 degrees) and a moving root."""
    rng = np.random.default_rng(seed)
    names = [j.name for j in CAPTURY69.joints]
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[j.parent] if j.parent else -1 for j in CAPTURY69.joints])
    offsets = np.array([j.rest_offset for j in CAPTURY69.joints], dtype=np.float64)
    t = np.arange(n_frames) * (period_ns / 1e9)
    n_j = len(names)
    freq = rng.uniform(0.1, 1.5, (1, n_j, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, n_j, 3))
    amp = rng.uniform(5, 60, (1, n_j, 3))
    angles = amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)
    rot = euler_to_rotmat(angles, "ZXY", extrinsic=False)
    trans = np.broadcast_to(offsets, (n_frames, n_j, 3)).copy()
    trans[:, 0] = offsets[0] + np.stack([x + np.sin(t), 0.05 * np.sin(3 * t), np.cos(t)], -1)
    return Motion(tuple(names), parents, offsets, rot, trans, period_ns)


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Motion], Path]:
    motions = {"Dan": captury_like(60, 1), "Eve": captury_like(60, 2, x=1.5)}
    path = tmp_path_factory.mktemp("fbx-rt") / "take.fbx"
    write_fbx(motions, path)
    return motions, path


def test_round_trip_equals_input(pair: tuple[dict[str, Motion], Path]) -> None:
    motions, path = pair
    back = read_fbx(path)
    assert list(back) == ["Dan", "Eve"]
    for actor, m in motions.items():
        b = back[actor]
        assert b.actor == actor
        assert b.joint_names == m.joint_names
        np.testing.assert_array_equal(b.parents, m.parents)
        assert b.frame_period_ns == m.frame_period_ns and b.n_frames == m.n_frames
        assert b.source_unit == "mm" and b.unit_detected and b.up_axis == "Y"
        # float32 keys: ~1e-7 relative
        np.testing.assert_allclose(b.offsets, m.offsets, atol=1e-9)
        np.testing.assert_allclose(b.local_rotations, m.local_rotations, atol=2e-6)
        np.testing.assert_allclose(b.local_translations, m.local_translations, atol=1e-6)
        np.testing.assert_allclose(b.world_positions(), m.world_positions(), atol=1e-6)


def test_written_file_structure(pair: tuple[dict[str, Motion], Path]) -> None:
    _, path = pair
    doc = parse_fbx(path)
    assert doc.binary and doc.version == 7400
    assert fbx_stacks(path) == ["Take 001"]
    gs = doc.root.first("GlobalSettings").first("Properties70")
    props = {p.values[0]: p.values[4:] for p in gs.children}
    assert props["UnitScaleFactor"] == [0.1]
    assert props["UpAxis"] == [1] and props["UpAxisSign"] == [1]
    objects = doc.root.first("Objects")
    models = [o for o in objects.all("Model")]
    assert len(models) == 2 * 69
    assert all(o.values[2] == "LimbNode" for o in models)
    assert models[0].values[1] == "Dan:Hips\x00\x01Model"
    curves = list(objects.all("AnimationCurve"))
    assert curves
    kt = curves[0].first("KeyTime").values[0]
    assert kt.shape == (60,) and kt[1] == 46186158000 // 25
    flags = curves[0].first("KeyAttrFlags").values[0]
    assert list(flags) == [0x4]  # linear on every key
    data = path.read_bytes()
    assert data.endswith(bytes.fromhex("f85a8c6adef5d97eece90ce3758f290b"))


def test_writer_is_deterministic(tmp_path: Path) -> None:
    m = {"A": captury_like(5, 3)}
    write_fbx(m, tmp_path / "a.fbx")
    write_fbx(m, tmp_path / "b.fbx")
    assert (tmp_path / "a.fbx").read_bytes() == (tmp_path / "b.fbx").read_bytes()


@pytest.mark.parametrize("unit", ["mm", "cm", "m"])
def test_units(tmp_path: Path, unit: str) -> None:
    m = captury_like(4, 4)
    path = tmp_path / f"u_{unit}.fbx"
    write_fbx({"A": m}, path, unit=unit)
    b = read_fbx(path)["A"]
    assert b.source_unit == unit
    np.testing.assert_allclose(b.world_positions(), m.world_positions(), atol=1e-6)


def test_no_namespace_and_end_sites(tmp_path: Path) -> None:
    rot = np.broadcast_to(np.eye(3), (3, 3, 3, 3)).copy()
    rot[:, 1] = euler_to_rotmat(np.array([[10.0, 20.0, 30.0]] * 3), "XYZ", extrinsic=True)
    offsets = np.array([[0, 1.0, 0], [0, 0.5, 0], [0.2, 0, 0]])
    m = Motion(("Root", "A", "B"), np.array([-1, 0, 1]), offsets, rot,
               np.broadcast_to(offsets, (3, 3, 3)).copy(), 40_000_000,
               end_sites=(EndSite(2, (0.0, 0.1, 0.0), "B_end"),))
    path = tmp_path / "solo.fbx"
    write_fbx({"": m}, path)
    motions = read_fbx(path)
    assert list(motions) == ["solo"]
    b = motions["solo"]
    assert b.actor is None
    assert b.joint_names == ("Root", "A", "B")
    assert [(e.parent, e.name) for e in b.end_sites] == [(2, "B_end")]
    np.testing.assert_allclose(b.end_sites[0].offset, (0.0, 0.1, 0.0), atol=1e-9)
    np.testing.assert_allclose(b.local_rotations, m.local_rotations, atol=1e-6)


def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    a = captury_like(5, 5)
    b = captury_like(6, 6)
    with pytest.raises(ValueError, match="one frame grid"):
        write_fbx({"A": a, "B": b}, tmp_path / "x.fbx")
    with pytest.raises(ValueError, match="unit"):
        write_fbx({"A": a}, tmp_path / "x.fbx", unit="inch")
    with pytest.raises(ValueError, match="at least one"):
        write_fbx({}, tmp_path / "x.fbx")
    assert not (tmp_path / "x.fbx").exists()


def test_reader_rejects_bad_arguments(pair: tuple[dict[str, Motion], Path]) -> None:
    _, path = pair
    with pytest.raises(ValueError, match="unit"):
        read_fbx(path, unit="inch")
    with pytest.raises(ValueError, match="axes"):
        read_fbx(path, axes="z_up")  # type: ignore[arg-type]
    with pytest.raises(FbxParseError, match="no animation stack"):
        read_fbx(path, stack="Take 002")


def test_ufbx_reads_what_the_writer_writes(pair: tuple[dict[str, Motion], Path]) -> None:
    if not ufbx_available():
        pytest.skip(SKIP_REASON)
    motions, path = pair
    o = run_oracle(path)
    names = [str(n) for n in o["names"]]
    assert float(o["unit_meters"]) == pytest.approx(0.001)
    assert [str(s) for s in o["stack_names"]] == ["Take 001"]
    ref = o["pos_0"] * float(o["unit_meters"])
    bones = {names[i] for i in range(len(names)) if o["is_bone"][i]}
    assert bones == {f"{a}:{j}" for a, m in motions.items() for j in m.joint_names}
    for actor, m in motions.items():
        w = m.world_positions()
        size = float(np.ptp(w.reshape(-1, 3), axis=0).max())
        for j, n in enumerate(m.joint_names):
            err = np.abs(ref[:, names.index(f"{actor}:{n}")] - w[:, j]).max()
            assert err <= 1e-6 * size, f"{actor}:{n}: {err:.2e} m"
