"""Performance: a Captury-size FBX (2 actors x 69 joints x 7,500 frames at 25 Hz, written by
``write_fbx``) is read and sampled in under 2 s (best of 2 runs). ``benchmarks/bench_fbx.py``
prints the same measurement beside ufbx's."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from hands_data.io.fbx import read_fbx, write_fbx

from .test_fbx_roundtrip import captury_like

N_FRAMES = 7500
BUDGET_S = 2.0


@pytest.fixture(scope="module")
def captury_size_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fbx-perf") / "captury_size.fbx"
    write_fbx({"primary": captury_like(N_FRAMES, 11), "robot": captury_like(N_FRAMES, 12, x=1.2)},
              path)
    return path


def test_captury_size_read_under_two_seconds(captury_size_file: Path) -> None:
    best = float("inf")
    for _ in range(2):
        t = time.perf_counter()
        motions = read_fbx(captury_size_file)
        best = min(best, time.perf_counter() - t)
    assert set(motions) == {"primary", "robot"}
    assert all(m.n_frames == N_FRAMES and m.n_joints == 69 for m in motions.values())
    assert best < BUDGET_S, f"read_fbx took {best:.2f} s (budget {BUDGET_S} s)"
