"""Up-axis notes: the tool does not warn about its own data (every synthetic take once carried
"robot.bvh: up axis not clear from the pose, Y assumed"; nor does the bundled example), a
seated robot is Y-up without a note, and a seated body turned Z-up is still noted."""

from __future__ import annotations

import numpy as np
import pytest

from hands_data.io.bvh import detect_up_axis, read_bvh

pytestmark = pytest.mark.slow


def test_synthetic_takes_carry_no_up_axis_note(synthetic):
    ds = synthetic.converted()
    notes = [n for ns in ds.takes().notes for n in ns]
    assert not [n for n in notes if "up axis" in n], notes


def test_seated_robot_is_y_up_without_a_note(synthetic):
    """The seated robot participant's legs point forward as much as down; the first check
    (every subtree of the pelvis by its length) cannot tell, the spine against the legs can."""
    path = sorted((synthetic.session() / "P01-P02").iterdir())[0] / "robot.bvh"
    m = read_bvh(path)
    pos = m.world_positions()
    assert detect_up_axis(pos[[0, len(pos) // 2, -1]], np.asarray(m.parents)) is None  # the reason
    assert m.up_axis == "Y" and not [n for n in m.notes if "up axis" in n], m.notes




def test_bundled_example_carries_no_up_axis_note():
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "session"
    for path in sorted(example.glob("*/*/*.bvh")):
        m = read_bvh(path)
        assert m.up_axis == "Y" and not [n for n in m.notes if "up axis" in n], (path, m.notes)


def test_seated_body_turned_z_up_is_still_noted(synthetic, tmp_path):
    """The second check only confirms Y: a seated body whose spine says Z keeps the note."""
    from scipy.spatial.transform import Rotation

    from hands_data.domain.motion import Motion
    from hands_data.io.bvh import write_bvh

    m0 = read_bvh(sorted((synthetic.session() / "P01-P02").iterdir())[0] / "robot.bvh")
    turn = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # +Y -> +Z
    rot = np.array(m0.local_rotations)
    trans = np.array(m0.local_translations)
    rot[:, 0] = turn @ rot[:, 0]
    trans[:, 0] = trans[:, 0] @ turn.T
    p = tmp_path / "turned.bvh"
    write_bvh(Motion(joint_names=m0.joint_names, parents=m0.parents, offsets=m0.offsets,
                     local_rotations=rot, local_translations=trans,
                     frame_period_ns=m0.frame_period_ns), p, unit="cm")
    m = read_bvh(p)
    assert m.up_axis == "Y" and any("up axis not clear" in n for n in m.notes), m.notes
