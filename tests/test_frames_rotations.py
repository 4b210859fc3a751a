"""The frames files' ``rotations`` column read directly: local unit quaternions, xyzw.

The expected quaternions come from the source BVH's own rotation matrices through scipy
(``Rotation.from_matrix(...).as_quat()``, scalar last), not from the toolkit's conversion, so
a writer that put ``w`` first (or any other permutation or sign slip) fails here without the
MCAP round trip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from hands_data.io.bvh import read_bvh
from hands_data.pipeline.conversion import convert
from hands_data.pipeline.discovery import discover
from hands_data.store.layout import frames_path
from hands_data.synth import generate_session


@pytest.fixture(scope="module")
def converted(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("rotations")
    src, out = root / "src", root / "ds"
    generate_session(src, pairings=1, activities=1, repetitions=1, seed=21,
                     activity_duration_s=(2.0, 2.5), pause_s=(0.5, 1.0), workers=1)
    report = convert(src, out, workers=1)
    assert not report.failed
    return src, out


def _expected_xyzw(matrices: np.ndarray) -> np.ndarray:
    """``(F, J, 4)`` unit quaternions xyzw with ``w >= 0`` of ``(F, J, 3, 3)`` matrices (scipy)."""
    q = Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_quat()  # x, y, z, w
    q = np.where(q[:, 3:4] < 0, -q, q)
    return q.reshape(*matrices.shape[:2], 4)


def test_rotations_column_is_xyzw_of_the_source_rotations(converted: tuple[Path, Path]) -> None:
    src, out = converted
    checked = 0
    for source in discover(src):
        for ms in source.motions:
            motion = read_bvh(ms.path)
            (role,) = [r for r, _ in ms.roles] if ms.roles else [motion.actor or "actor"]
            path = out / frames_path(source.pair, source.take_id, role)
            table = pq.read_table(path, columns=["frame", "rotations"])
            rot = np.asarray(table.column("rotations").combine_chunks().flatten(), dtype=np.float32)
            n, j = motion.n_frames, motion.n_joints
            assert table.num_rows == n
            assert table.column("frame").to_numpy().tolist() == list(range(n))
            got = rot.reshape(n, j, 4)
            want = _expected_xyzw(np.asarray(motion.local_rotations, dtype=np.float64))
            # float32 storage: a few 1e-8 of a unit quaternion
            assert np.abs(got - want).max() < 1e-6
            # and not another layout: w first would be off by far more
            assert np.abs(got - want[..., [3, 0, 1, 2]]).max() > 0.1
            assert np.all(got[..., 3] >= 0)
            checked += 1
    assert checked >= 2
