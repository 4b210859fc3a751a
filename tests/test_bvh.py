"""BVH reader and writer: grammar, errors, units, axes, conventions, round trips (no corpus needed)."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from hands_data.domain.motion import EndSite, Motion
from hands_data.errors import (
    BvhParseError,
    ExportError,
    MissingSourceError,
    SkeletonError,
    UnitError,
)
from hands_data.io.bvh import (
    BVH_EULER_ORDERS,
    detect_unit,
    detect_up_axis,
    read_bvh,
    write_bvh,
)
from hands_data.io.bvh import parser as bvh_mod
from hands_data.kinematics.rotations import euler_to_rotmat

# a small human-sized skeleton in centimetres: Hips > Spine > Head, Hips > L/R leg
SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 95 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 20 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 50 0
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 20 0
\t\t\t}
\t\t}
\t}
\tJOINT LeftLeg
\t{
\t\tOFFSET 10 -5 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -90 0
\t\t}
\t}
\tJOINT RightLeg
\t{
\t\tOFFSET -10 -5 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -90 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.04
1 95 2 10 20 30 0 0 0 0 0 0 0 0 0 0 0 0
1.5 95.5 2.5 0 0 90 0 0 0 0 0 0 0 0 0 0 0 0
"""
SMALL_COLS = 18


def write(tmp_path: Path, text: str | bytes, name: str = "t.bvh") -> Path:
    p = tmp_path / name
    if isinstance(text, str):
        text = text.encode("utf-8")
    p.write_bytes(text)
    return p


def with_frames(frames: list[str], declared: int | None = None, text: str = SMALL) -> str:
    head = text[: text.index("MOTION")]
    n = len(frames) if declared is None else declared
    return head + f"MOTION\nFrames: {n}\nFrame Time: 0.04\n" + "".join(f + "\n" for f in frames)


ZERO_FRAME = " ".join(["0"] * SMALL_COLS)


# ---------------------------------------------------------------------------------------------
# happy path
# ---------------------------------------------------------------------------------------------
def test_reads_small_file(tmp_path: Path) -> None:
    m = read_bvh(write(tmp_path, SMALL))
    assert m.joint_names == ("Hips", "Spine", "Head", "LeftLeg", "RightLeg")
    assert m.parents.tolist() == [-1, 0, 1, 0, 0]
    assert m.n_frames == 2 and m.frame_period_ns == 40_000_000
    assert m.local_rotations.shape == (2, 5, 3, 3) and m.local_rotations.dtype == np.float64
    assert m.local_translations.shape == (2, 5, 3) and m.local_translations.dtype == np.float64
    assert m.source_unit == "cm" and m.unit_detected and m.up_axis == "Y"
    assert m.root_convention == "channels" and m.actor is None and m.notes == []
    np.testing.assert_allclose(m.offsets[1], [0, 0.20, 0])
    # root position is the channels (OFFSET 0 95 0 ignored)
    np.testing.assert_allclose(m.local_translations[:, 0], [[0.01, 0.95, 0.02], [0.015, 0.955, 0.025]])
    # other joints: the offset in every frame
    np.testing.assert_allclose(m.local_translations[:, 3], [[0.1, -0.05, 0]] * 2)
    # intrinsic ZXY in degrees: R = Rz(10) Rx(20) Ry(30)
    np.testing.assert_allclose(
        m.local_rotations[0, 0], euler_to_rotmat([10, 20, 30], "ZXY", extrinsic=False), atol=1e-15
    )
    np.testing.assert_allclose(m.local_rotations[:, 1:], np.broadcast_to(np.eye(3), (2, 4, 3, 3)))
    assert [s.parent for s in m.end_sites] == [2, 3, 4]
    assert m.end_sites[0].offset == pytest.approx((0.0, 0.2, 0.0))
    assert m.channels[0] == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    # world positions: head end is the head's world position + rotated 20 cm
    w = m.world_positions()
    np.testing.assert_allclose(w[1, 2], [0.015, 0.955 + 0, 0.025] + m.local_rotations[1, 0] @ [0, 0.7, 0])


def test_wild_formatting(tmp_path: Path) -> None:
    """CRLF, tabs, blank lines, trailing blanks, '.0083333', 'Frames:    2', BOM."""
    text = SMALL.replace("Frame Time: 0.04", "Frame Time:\t.0083333").replace("Frames: 2", "Frames:    2")
    text = "\n" + text.replace("\n", "   \n").replace("\tJOINT Spine", "\n\n\tJOINT Spine")
    text = text.replace("\n", "\r\n")
    m = read_bvh(write(tmp_path, b"\xef\xbb\xbf" + text.encode()))
    ref = read_bvh(write(tmp_path, SMALL, "ref.bvh"))
    assert m.joint_names == ref.joint_names and m.n_frames == 2
    assert m.frame_period_ns == 8_333_333  # snapped to 120 Hz
    np.testing.assert_array_equal(m.local_rotations, ref.local_rotations)
    np.testing.assert_array_equal(m.local_translations, ref.local_translations)


def test_braces_on_keyword_lines_and_names_with_spaces(tmp_path: Path) -> None:
    text = SMALL.replace("ROOT Hips\n{", "ROOT Hips {").replace("JOINT Spine", "JOINT Upper Spine")
    m = read_bvh(write(tmp_path, text))
    assert m.joint_names[:2] == ("Hips", "Upper Spine")


def test_namespace_becomes_actor(tmp_path: Path) -> None:
    text = SMALL
    for n in ("Hips", "Spine", "Head", "LeftLeg", "RightLeg"):
        text = text.replace(f"ROOT {n}\n", f"ROOT Dan:{n}\n").replace(f"JOINT {n}\n", f"JOINT Dan:{n}\n")
    m = read_bvh(write(tmp_path, text))
    assert m.actor == "Dan"
    assert m.joint_names == ("Hips", "Spine", "Head", "LeftLeg", "RightLeg")


def test_mixed_namespaces_kept(tmp_path: Path) -> None:
    text = SMALL.replace("ROOT Hips", "ROOT a:Hips").replace("JOINT Spine", "JOINT b:Spine")
    m = read_bvh(write(tmp_path, text))
    assert m.actor is None and m.joint_names[:2] == ("a:Hips", "b:Spine")


def test_channels_in_any_order_position_in_the_middle(tmp_path: Path) -> None:
    text = SMALL.replace(
        "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "CHANNELS 6 Yrotation Zposition Xrotation Xposition Zrotation Yposition",
    )
    # same values, permuted to the new channel order
    frame = "30 2 20 1 10 95"
    text = with_frames([frame + " " + " ".join(["0"] * 12)], text=text)
    m = read_bvh(write(tmp_path, text))
    np.testing.assert_allclose(m.local_translations[0, 0], [0.01, 0.95, 0.02])
    np.testing.assert_allclose(
        m.local_rotations[0, 0], euler_to_rotmat([30, 20, 10], "YXZ", extrinsic=False), atol=1e-15
    )


@pytest.mark.parametrize("order", BVH_EULER_ORDERS)
def test_every_channel_order(tmp_path: Path, order: str) -> None:
    rot = " ".join(f"{a}rotation" for a in order)
    text = SMALL.replace("CHANNELS 3 Zrotation Xrotation Yrotation", f"CHANNELS 3 {rot}", 1)
    m = read_bvh(write(tmp_path, with_frames(["0 95 0 0 0 0 11 -22 33 " + " ".join(["0"] * 9)], text=text)))
    np.testing.assert_allclose(
        m.local_rotations[0, 1], euler_to_rotmat([11, -22, 33], order, extrinsic=False), atol=1e-15
    )


def test_fewer_rotation_channels(tmp_path: Path) -> None:
    text = SMALL.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 1 Xrotation", 1)
    m = read_bvh(write(tmp_path, with_frames(["0 95 0 0 0 0 40 " + " ".join(["0"] * 9)], text=text)))
    np.testing.assert_allclose(m.local_rotations[0, 1], euler_to_rotmat([40, 0, 0], "XYZ", extrinsic=False))


def test_channels_zero_on_a_joint_is_a_fixed_joint(tmp_path: Path) -> None:
    text = SMALL.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0", 1)
    m = read_bvh(write(tmp_path, with_frames(["0 95 0 0 0 0 " + " ".join(["5"] * 9)], text=text)))
    assert m.channels[1] == ()
    np.testing.assert_array_equal(m.local_rotations[0, 1], np.eye(3))
    np.testing.assert_allclose(m.local_translations[0, 1], [0, 0.2, 0])
    np.testing.assert_allclose(m.local_rotations[0, 2], euler_to_rotmat([5, 5, 5], "ZXY", extrinsic=False))


def test_skeleton_without_any_channel(tmp_path: Path) -> None:
    text = SMALL.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "CHANNELS 0")
    text = text.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0")
    head = text[: text.index("MOTION")]
    m = read_bvh(write(tmp_path, head + "MOTION\nFrames: 2\nFrame Time: 0.04\n\n\n"))
    assert m.n_frames == 2 and all(c == () for c in m.channels)
    np.testing.assert_allclose(m.local_translations[:, 0], [[0, 0.95, 0]] * 2)
    with pytest.raises(BvhParseError, match=r"line 42, frame 0: expected no values "
                                            r"\(the skeleton has no channels\), found"):
        read_bvh(write(tmp_path, head + "MOTION\nFrames: 1\nFrame Time: 0.04\n1 2 3\n", "v.bvh"))
    with pytest.raises(BvhParseError, match=r"at most 3 frames .*found Frames: 1000000000000"):
        read_bvh(write(tmp_path, head + "MOTION\nFrames: 1000000000000\nFrame Time: 0.04\n\n\n", "w.bvh"))


def test_zero_frames(tmp_path: Path) -> None:
    m = read_bvh(write(tmp_path, with_frames([])))
    assert m.n_frames == 0 and m.local_rotations.shape == (0, 5, 3, 3)
    assert m.world_positions().shape == (0, 5, 3)
    m2 = read_bvh(write(tmp_path, with_frames([]).rstrip("\n"), "nonl.bvh"))
    assert m2.n_frames == 0


def test_end_site_name_kept(tmp_path: Path) -> None:
    m = read_bvh(write(tmp_path, SMALL.replace("End Site\n\t\t\t{", "End Site Nose\n\t\t\t{", 1)))
    assert m.end_sites[0].name == "Nose" and m.end_sites[1].name == ""


def test_component_major_views_and_fk(tmp_path: Path) -> None:
    from hands_data.kinematics.fk import fk_naive

    m = read_bvh(write(tmp_path, SMALL))
    assert m.local_rotations.transpose(1, 2, 3, 0).flags.c_contiguous
    assert m.local_translations.transpose(1, 2, 0).flags.c_contiguous
    rw, pw = fk_naive(m.parents, m.local_rotations, m.local_translations)
    np.testing.assert_allclose(m.world_positions(), pw, atol=1e-12)
    np.testing.assert_allclose(m.world_rotations(), rw, atol=1e-12)


def test_threaded_parse_matches_single(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    frames = [" ".join(f"{v:.5f}" for v in row) for row in rng.uniform(-90, 90, (400, SMALL_COLS))]
    p = write(tmp_path, with_frames(frames))
    one = read_bvh(p, threads=1)
    monkeypatch.setattr(bvh_mod, "_PARSE_CHUNK_BYTES", 1000)
    many = read_bvh(p, threads=4)
    np.testing.assert_array_equal(one.local_rotations, many.local_rotations)
    np.testing.assert_array_equal(one.local_translations, many.local_translations)
    bad = frames.copy()
    bad[377] = bad[377] + " 1"
    with pytest.raises(BvhParseError, match=r"line 419, frame 377: expected 18 values"):
        read_bvh(write(tmp_path, with_frames(bad), "bad.bvh"), threads=4)


# ---------------------------------------------------------------------------------------------
# conventions: root, non-root position channels, units, up axis
# ---------------------------------------------------------------------------------------------
def test_root_convention(tmp_path: Path) -> None:
    p = write(tmp_path, SMALL)
    a = read_bvh(p)
    b = read_bvh(p, root_convention="channels+offset")
    assert b.root_convention == "channels+offset"
    np.testing.assert_allclose(b.local_translations[:, 0], a.local_translations[:, 0] + [0, 0.95, 0])
    with pytest.raises(ValueError, match="root_convention"):
        read_bvh(p, root_convention="offset")


def test_non_root_position_channels_replace_offset(tmp_path: Path) -> None:
    text = SMALL.replace(
        "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 4 Yposition Zrotation Xrotation Yrotation", 1
    )
    m = read_bvh(write(tmp_path, with_frames(["0 95 0 0 0 0 33 0 0 0 " + " ".join(["0"] * 9)], text=text)))
    # Y replaced, X and Z kept from OFFSET 0 20 0
    np.testing.assert_allclose(m.local_translations[0, 1], [0, 0.33, 0])
    np.testing.assert_allclose(m.offsets[1], [0, 0.20, 0])


@pytest.mark.parametrize("unit", ["m", "cm", "mm"])
def test_unit_detection(tmp_path: Path, unit: str) -> None:
    m0 = read_bvh(write(tmp_path, SMALL, "ref.bvh"))
    motion = Motion(
        joint_names=m0.joint_names, parents=m0.parents, offsets=m0.offsets,
        local_rotations=m0.local_rotations, local_translations=m0.local_translations,
        frame_period_ns=m0.frame_period_ns, end_sites=m0.end_sites,
    )
    p = tmp_path / "u.bvh"
    write_bvh(motion, p, unit=unit)
    m = read_bvh(p)
    assert m.source_unit == unit and m.unit_detected
    np.testing.assert_allclose(m.offsets, m0.offsets, atol=1e-9)
    forced = read_bvh(p, unit="m")
    assert forced.source_unit == "m" and not forced.unit_detected
    np.testing.assert_allclose(forced.offsets, m0.offsets / {"m": 1, "cm": 0.01, "mm": 0.001}[unit], atol=1e-6)


def test_detect_unit_thresholds() -> None:
    assert detect_unit(1.8) == "m" and detect_unit(4.99) == "m"
    assert detect_unit(5.0) == "cm" and detect_unit(180) == "cm" and detect_unit(499) == "cm"
    assert detect_unit(500) == "mm" and detect_unit(1800) == "mm"
    with pytest.raises(UnitError, match="pass unit="):
        detect_unit(0.0)


def test_zero_size_skeleton_needs_a_unit(tmp_path: Path) -> None:
    text = (
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.04\n1 2 3\n"
    )
    p = write(tmp_path, text)
    with pytest.raises(UnitError, match=r"t\.bvh.*pass unit="):
        read_bvh(p)
    m = read_bvh(p, unit="cm")
    np.testing.assert_allclose(m.local_translations[0, 0], [0.01, 0.02, 0.03])


def test_hand_sized_skeleton_is_noted(tmp_path: Path) -> None:
    text = SMALL.replace("OFFSET 0 50 0", "OFFSET 0 1 0").replace("-90", "-2").replace("OFFSET 0 20 0", "OFFSET 0 1 0")
    text = text.replace("OFFSET 10 -5 0", "OFFSET 1 -1 0").replace("OFFSET -10 -5 0", "OFFSET -1 -1 0")
    m = read_bvh(write(tmp_path, text))
    assert m.source_unit == "cm"
    assert any("ambiguous" in n for n in m.notes)


def _rotated_take(tmp_path: Path, root_rot: np.ndarray) -> Path:
    m0 = read_bvh(write(tmp_path, SMALL, "ref.bvh"))
    rot = np.array(m0.local_rotations)
    rot[:, 0] = root_rot
    motion = Motion(
        joint_names=m0.joint_names, parents=m0.parents, offsets=m0.offsets, local_rotations=rot,
        local_translations=np.array(m0.local_translations), frame_period_ns=m0.frame_period_ns,
    )
    p = tmp_path / "rot.bvh"
    write_bvh(motion, p, unit="cm")
    return p


def test_up_axis_of_posed_body(tmp_path: Path) -> None:
    assert read_bvh(_rotated_take(tmp_path, np.eye(3))).up_axis == "Y"
    z_up = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # +Y -> +Z
    m = read_bvh(_rotated_take(tmp_path, z_up))
    assert m.up_axis == "Z"
    x_up = Rotation.from_euler("z", -90, degrees=True).as_matrix()  # +Y -> +X
    assert read_bvh(_rotated_take(tmp_path, x_up)).up_axis == "X"


def test_detect_up_axis_unclear() -> None:
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    assert detect_up_axis(pts, np.array([-1, 0, 0])) is None


def test_rest_frame_z_up_noted(tmp_path: Path) -> None:
    """iClone-style: root at 0, pelvis OFFSET along Z, the root's rotation stands it up in Y."""
    text = """HIERARCHY
ROOT Root
{
OFFSET 0 0 0
CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
JOINT Hip
{
OFFSET 0 0 100
CHANNELS 3 Zrotation Xrotation Yrotation
JOINT Spine
{
OFFSET 0 0 30
CHANNELS 3 Zrotation Xrotation Yrotation
End Site
{
OFFSET 0 0 60
}
}
JOINT LLeg
{
OFFSET 10 0 0
CHANNELS 3 Zrotation Xrotation Yrotation
End Site
{
OFFSET 0 0 -95
}
}
JOINT RLeg
{
OFFSET -10 0 0
CHANNELS 3 Zrotation Xrotation Yrotation
End Site
{
OFFSET 0 0 -95
}
}
}
}
MOTION
Frames: 1
Frame Time: 0.04
0 0 0 0 -90 0 0 0 0 0 0 0 0 0 0 0 0 0
"""
    m = read_bvh(write(tmp_path, text))
    assert m.up_axis == "Y"
    assert any("rest pose is Z-up" in n for n in m.notes)


# ---------------------------------------------------------------------------------------------
# bad input: every case names the file, the line (or frame) and what was expected
# ---------------------------------------------------------------------------------------------
def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MissingSourceError, match=r"nope\.bvh: BVH file not found"):
        read_bvh(tmp_path / "nope.bvh")


def test_empty_file(tmp_path: Path) -> None:
    with pytest.raises(BvhParseError, match=r"t\.bvh, line 1: expected 'HIERARCHY', found end of file"):
        read_bvh(write(tmp_path, ""))


def test_truncated_inside_hierarchy(tmp_path: Path) -> None:
    text = SMALL[: SMALL.index("\tJOINT LeftLeg")]
    with pytest.raises(BvhParseError, match=r"t\.bvh, line 19: expected '}' closing joint 'Hips' "
                                            r"\(opened at line 2\), found end of file"):
        read_bvh(write(tmp_path, text))


def test_truncated_hierarchy_before_motion(tmp_path: Path) -> None:
    text = SMALL.replace("\t}\n}\nMOTION", "\t}\nMOTION")
    with pytest.raises(BvhParseError, match=r"line 38: expected '}' closing joint 'Hips' "
                                            r"\(opened at line 2\), found 'MOTION'"):
        read_bvh(write(tmp_path, text))


def test_no_motion_section(tmp_path: Path) -> None:
    text = SMALL[: SMALL.index("MOTION")]
    with pytest.raises(BvhParseError, match=r"line 38: expected 'MOTION', found end of file"):
        read_bvh(write(tmp_path, text))


@pytest.mark.parametrize(
    ("tail", "pattern"),
    [
        ("MOTION\n", r"line 39: expected 'Frames: <count>', found end of file"),
        ("MOTION\nFrames: 2\n", r"line 40: expected 'Frame Time: <seconds>', found end of file"),
        ("MOTION\nFrames: 2", r"line 40: expected 'Frame Time: <seconds>', found end of file"),
        ("MOTION\nFrame Time: 0.04\nFrames: 2\n", r"line 40: expected 'Frames: <count>', found 'Frame Time: 0.04'"),
        ("MOTION\nFrames: two\nFrame Time: 0.04\n", r"line 40: expected a whole number of frames, found 'two'"),
        ("MOTION\nFrames: -1\nFrame Time: 0.04\n", r"line 40: expected a whole number of frames, found '-1'"),
        ("MOTION\nFrames: 0\nFrame Time: 0\n", r"line 41: expected a positive frame time in seconds, found '0'"),
        ("MOTION\nFrames: 0\nFrame Time: fast\n", r"line 41: expected a positive frame time in seconds, found 'fast'"),
        ("MOTION\nFrames: 0\nFrame Time: 1e300\n",
         r"line 41: expected a frame time from 1e-06 to 3600 s, found '1e300'"),
        ("MOTION\nFrames: 0\nFrame Time: 1e-12\n",
         r"line 41: expected a frame time from 1e-06 to 3600 s, found '1e-12'"),
        ("MOTION\nFrames: 0\nFrame Time: 0_033\n",
         r"line 41: expected a positive frame time in seconds, found '0_033'"),
        ("MOTION\nFrames: 0\nFrame Time: inf\n", r"line 41: expected a positive frame time in seconds, found 'inf'"),
        ("MOTION\nFrames: 0\nFrameTime 0.1\n", r"line 41: expected 'Frame Time: <seconds>', found 'FrameTime 0.1'"),
    ],
)
def test_truncated_or_bad_motion_header(tmp_path: Path, tail: str, pattern: str) -> None:
    head = SMALL[: SMALL.index("MOTION")]
    with pytest.raises(BvhParseError, match=pattern):
        read_bvh(write(tmp_path, head + tail))


def test_too_few_values(tmp_path: Path) -> None:
    p = write(tmp_path, with_frames([ZERO_FRAME, " ".join(["0"] * 17)]))
    with pytest.raises(BvhParseError, match=r"t\.bvh, line 43, frame 1: expected 18 values \(one per channel\), "
                                            r"found 17 \(too few\)"):
        read_bvh(p)


def test_too_many_values(tmp_path: Path) -> None:
    p = write(tmp_path, with_frames([ZERO_FRAME + " 0", ZERO_FRAME]))
    with pytest.raises(BvhParseError, match=r"line 42, frame 0: expected 18 values \(one per channel\), "
                                            r"found 19 \(too many\)"):
        read_bvh(p)


@pytest.mark.parametrize("sep", [" ", "\t"])
def test_one_value_too_many_in_every_row(tmp_path: Path, sep: str) -> None:
    """Every row one value too many: pandas would drop the extra column of each row (taking
    its field count from the first row, with a ParserWarning); it is refused at frame 0."""
    p = write(tmp_path, with_frames([sep.join([ZERO_FRAME.replace(" ", sep), "1"])] * 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(BvhParseError, match=r"line 42, frame 0: expected 18 values \(one per channel\), "
                                                r"found 19 \(too many\)"):
            read_bvh(p)


@pytest.mark.parametrize("token", ["abc", "1,5", "0x10", "1_0", "--1", '"1"', "1e"])
def test_non_numeric_value(tmp_path: Path, token: str) -> None:
    bad = " ".join(["0"] * 5 + [token] + ["0"] * 12)
    p = write(tmp_path, with_frames([ZERO_FRAME, ZERO_FRAME, bad]))
    with pytest.raises(BvhParseError, match=rf"line 44, frame 2: expected a number \(value 6 of 18\), found '{token}'"):
        read_bvh(p)


@pytest.mark.parametrize("token", ["nan", "NaN", "inf", "-Infinity", "1e999"])
def test_non_finite_value(tmp_path: Path, token: str) -> None:
    bad = " ".join([token] + ["0"] * 17)
    p = write(tmp_path, with_frames([bad]))
    with pytest.raises(BvhParseError, match=r"line 42, frame 0: expected a (finite )?number \(value 1 of 18\)"):
        read_bvh(p)


def test_frames_count_disagrees(tmp_path: Path) -> None:
    p = write(tmp_path, with_frames([ZERO_FRAME, ZERO_FRAME], declared=5))
    with pytest.raises(BvhParseError, match=r"line 40: expected 5 frame lines as 'Frames:' says .*found 2"):
        read_bvh(p)
    with pytest.warns(UserWarning, match="Frames: said 5, data has 2"):
        m = read_bvh(p, lenient=True)
    assert m.n_frames == 2 and any("Frames: said 5" in n for n in m.notes)
    p2 = write(tmp_path, with_frames([ZERO_FRAME] * 3, declared=2), "more.bvh")
    with pytest.raises(BvhParseError, match=r"expected 2 frame lines .*found 3"):
        read_bvh(p2)
    with pytest.warns(UserWarning):
        assert read_bvh(p2, lenient=True).n_frames == 3


def test_huge_frames_count_does_not_allocate(tmp_path: Path) -> None:
    p = write(tmp_path, with_frames([ZERO_FRAME], declared=10**17))
    with pytest.raises(BvhParseError, match=r"expected 100000000000000000 frame lines"):
        read_bvh(p)
    with pytest.warns(UserWarning):
        assert read_bvh(p, lenient=True).n_frames == 1
    p2 = write(tmp_path, with_frames([ZERO_FRAME], declared=10**30), "huge.bvh")
    with pytest.raises(BvhParseError, match=r"line 40: expected a whole number of frames"):
        read_bvh(p2)


def test_empty_motion_with_frames(tmp_path: Path) -> None:
    p = write(tmp_path, with_frames([], declared=3))
    with pytest.raises(BvhParseError, match=r"line 40: expected 3 frame lines .*found 0"):
        read_bvh(p)


def test_truncated_last_frame(tmp_path: Path) -> None:
    text = with_frames([ZERO_FRAME, ZERO_FRAME])
    text = text[: text.rindex(" 0 0 0 0")]
    p = write(tmp_path, text)
    with pytest.raises(BvhParseError, match=r"line 43, frame 1: expected 18 values .*found 14 \(too few\)"):
        read_bvh(p)
    with pytest.warns(UserWarning, match="truncated"):
        m = read_bvh(p, lenient=True)
    assert m.n_frames == 1


def test_unknown_channel(tmp_path: Path) -> None:
    text = SMALL.replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xscale Yrotation", 1)
    with pytest.raises(BvhParseError, match=r"line 9, joint Spine: expected a channel name \(Xposition, .*\), "
                                            r"found 'Xscale'"):
        read_bvh(write(tmp_path, text))


@pytest.mark.parametrize(
    ("channels", "pattern"),
    [
        ("CHANNELS 7 Xposition", r"line 9, joint Spine: expected a channel count 0..6, found '7'"),
        ("CHANNELS x", r"line 9, joint Spine: expected a channel count 0..6, found 'x'"),
        ("CHANNELS \u00b3 Zrotation Xrotation Yrotation",
         r"line 9, joint Spine: expected a channel count 0..6, found '\u00b3'"),
        ("CHANNELS \uff13 Zrotation Xrotation Yrotation",
         r"line 9, joint Spine: expected a channel count 0..6, found '\uff13'"),
        ("CHANNELS 2 Zrotation Zrotation", r"line 9, joint Spine: expected each channel at most once"),
        ("CHANNELS 4 Zrotation Xrotation Yrotation", r"line 10, joint Spine: expected a channel name .*found 'JOINT'"),
    ],
)
def test_bad_channels(tmp_path: Path, channels: str, pattern: str) -> None:
    text = SMALL.replace("CHANNELS 3 Zrotation Xrotation Yrotation", channels, 1)
    with pytest.raises(BvhParseError, match=pattern):
        read_bvh(write(tmp_path, text))


def test_joint_where_root_expected(tmp_path: Path) -> None:
    p = write(tmp_path, SMALL.replace("ROOT Hips", "JOINT Hips"))
    with pytest.raises(BvhParseError, match=r"line 2: expected 'ROOT' .*found 'JOINT'"):
        read_bvh(p)
    with pytest.warns(UserWarning, match="first joint written as JOINT"):
        m = read_bvh(p, lenient=True)
    assert m.joint_names[0] == "Hips" and any("JOINT" in n for n in m.notes)


def test_multiple_roots(tmp_path: Path) -> None:
    head = SMALL[: SMALL.index("MOTION")]
    second = "ROOT Other\n{\n\tOFFSET 0 0 0\n\tCHANNELS 0\n}\n"
    with pytest.raises(BvhParseError, match=r"line 39: expected 'MOTION' after the root joint "
                                            r"\(a BVH file holds one ROOT\), found a second 'ROOT'"):
        read_bvh(write(tmp_path, head + second + "MOTION\nFrames: 0\nFrame Time: 0.04\n"))


@pytest.mark.parametrize(
    ("old", "new", "pattern"),
    [
        ("HIERARCHY", "HIERARCY", r"line 1: expected 'HIERARCHY', found 'HIERARCY'"),
        ("ROOT Hips\n{", "ROOT\n{", r"line 2: expected a joint name, found '\{'"),
        ("\tOFFSET 0 95 0", "\tOFFSET 0 x 0",
         r"line 4: expected a finite number in the OFFSET of joint 'Hips', found 'x'"),
        ("\tOFFSET 0 95 0", "\tOFFSET 0 nan 0", r"line 4: expected a finite number in the OFFSET"),
        ("\tOFFSET 0 95 0\n", "", r"line 5: expected OFFSET before child joints of joint 'Hips', found 'JOINT'"),
        ("\t\tOFFSET 0 -90 0\n", "", r"line 26: expected OFFSET in End Site of 'LeftLeg', found '\}'"),
        ("\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site", "\t\tEnd Site",
         r"line 27, joint LeftLeg: expected CHANNELS in joint 'LeftLeg', found '\}'"),
        ("\t\tOFFSET 0 20 0\n", "\t\tOFFSET 0 20 0\n\t\tOFFSET 0 20 0\n",
         r"line 9: expected one OFFSET per joint 'Spine', found a second OFFSET"),
        ("\t\t\t\tOFFSET 0 20 0\n", "\t\t\t\tOFFSET 0 20 0\n\t\t\t\tCHANNELS 0\n",
         r"line 17: expected OFFSET or '\}' in End Site of 'Head', found 'CHANNELS'"),
        ("\tJOINT LeftLeg", "\tROOT LeftLeg",
         r"line 20: expected 'JOINT' or '\}' in joint 'Hips' \(ROOT only starts a file\), found 'ROOT'"),
        ("\tJOINT LeftLeg", "\tBONE LeftLeg",
         r"line 20: expected OFFSET, CHANNELS, JOINT, End Site or '\}' in joint 'Hips', found 'BONE'"),
        ("JOINT RightLeg", "JOINT LeftLeg",
         r"line 29: expected a unique joint name \('LeftLeg' is also at line 20\), found 'LeftLeg'"),
    ],
)
def test_bad_hierarchy(tmp_path: Path, old: str, new: str, pattern: str) -> None:
    assert old in SMALL
    with pytest.raises(BvhParseError, match=pattern):
        read_bvh(write(tmp_path, SMALL.replace(old, new, 1)))


def test_non_utf8(tmp_path: Path) -> None:
    raw = SMALL.replace("JOINT Head", "JOINT Kopf\xe9").encode("latin-1")
    p = write(tmp_path, raw)
    with pytest.raises(BvhParseError, match=r"t\.bvh, line 10, column 13: expected UTF-8 text .*found byte 0xe9"):
        read_bvh(p)
    with pytest.warns(UserWarning, match="latin-1"):
        m = read_bvh(p, lenient=True)
    assert m.joint_names[2] == "Kopf\xe9"


def test_non_utf8_in_motion_data(tmp_path: Path) -> None:
    raw = with_frames([ZERO_FRAME]).encode() + b"0 \xff 0\n"
    with pytest.raises(BvhParseError, match=r"line 43, frame 1: expected 18 values"):
        read_bvh(write(tmp_path, raw))
    raw = with_frames([ZERO_FRAME]).encode().replace(b"\n0 0", b"\n\xff0 0")
    with pytest.raises(BvhParseError, match=r"line 42, frame 0: expected a number \(value 1 of 18\), found '\\\\xff0'"):
        read_bvh(write(tmp_path, raw, "b.bvh"))


def test_error_carries_data(tmp_path: Path) -> None:
    p = write(tmp_path, with_frames([ZERO_FRAME, "0 0"]))
    with pytest.raises(BvhParseError) as info:
        read_bvh(p)
    e = info.value
    assert e.path == p and e.line == 43 and e.frame == 1 and "18 values" in e.expected


def test_bad_arguments(tmp_path: Path) -> None:
    p = write(tmp_path, SMALL)
    with pytest.raises(ValueError, match="unit must be"):
        read_bvh(p, unit="inch")


# ---------------------------------------------------------------------------------------------
# writer and round trips
# ---------------------------------------------------------------------------------------------
def random_motion(
    rng: np.random.Generator, n_joints: int = 9, n_frames: int = 13, *, moving: tuple[int, ...] = (),
    actor: str | None = None, end_sites: bool = True,
) -> Motion:
    parents = np.array([-1] + [int(rng.integers(0, j)) for j in range(1, n_joints)], dtype=np.intp)
    offsets = rng.uniform(-0.3, 0.3, (n_joints, 3))
    rot = Rotation.random(n_frames * n_joints, random_state=int(rng.integers(1 << 31))).as_matrix()
    trans = np.broadcast_to(offsets, (n_frames, n_joints, 3)).copy()
    trans[:, 0] = rng.uniform(-2, 2, (n_frames, 3))
    for j in moving:
        trans[:, j] = rng.uniform(-0.2, 0.2, (n_frames, 3))
    kids = set(parents[1:].tolist())
    sites = tuple(
        EndSite(parent=j, offset=tuple(rng.uniform(-0.1, 0.1, 3).tolist()))  # type: ignore[arg-type]
        for j in range(n_joints) if j not in kids
    ) if end_sites else ()
    return Motion(
        joint_names=tuple(f"J{j}" for j in range(n_joints)), parents=parents, offsets=offsets,
        local_rotations=rot.reshape(n_frames, n_joints, 3, 3), local_translations=trans,
        frame_period_ns=40_000_000, end_sites=sites, actor=actor,
    )


def preorder_permutation(parents: np.ndarray) -> list[int]:
    kids: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(j)
    out, stack = [], [int(np.flatnonzero(parents < 0)[0])]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(kids[j]))
    return out


def assert_same_motion(a: Motion, b: Motion, *, atol_rot: float, atol_m: float) -> None:
    """``b`` (read back) equals ``a`` (written), joints of ``a`` taken in file (DFS) order."""
    perm = preorder_permutation(a.parents)
    assert b.joint_names == tuple(a.joint_names[j] for j in perm)
    assert b.frame_period_ns == a.frame_period_ns and b.n_frames == a.n_frames
    assert b.actor == a.actor
    np.testing.assert_allclose(b.local_rotations, a.local_rotations[:, perm], atol=atol_rot)
    np.testing.assert_allclose(b.local_translations, a.local_translations[:, perm], atol=atol_m)
    np.testing.assert_allclose(b.offsets, a.offsets[perm], atol=atol_m)
    np.testing.assert_allclose(b.world_positions(), a.world_positions()[:, perm], atol=10 * atol_m + 10 * atol_rot)


@pytest.mark.parametrize("order", BVH_EULER_ORDERS)
@pytest.mark.parametrize("unit", ["m", "cm", "mm"])
def test_round_trip_random_rotations(tmp_path: Path, order: str, unit: str) -> None:
    rng = np.random.default_rng(sum(map(ord, order + unit)))
    m = random_motion(rng, moving=(3,), actor="Ann")
    p = tmp_path / "rt.bvh"
    write_bvh(m, p, unit=unit, euler_order=order, precision=12)
    back = read_bvh(p, unit=unit)
    assert_same_motion(m, back, atol_rot=1e-9, atol_m=1e-9)
    assert back.channels[0][:3] == ("Xposition", "Yposition", "Zposition")
    assert all(len(c) == 3 for j, c in enumerate(back.channels) if j and back.joint_names[j] != "J3")
    assert len(back.channels[back.joint_names.index("J3")]) == 6
    # default precision: 1e-6 degrees and 1e-6 units
    write_bvh(m, p, unit=unit, euler_order=order)
    back = read_bvh(p, unit=unit)
    scale = {"m": 1.0, "cm": 0.01, "mm": 0.001}[unit]
    assert_same_motion(m, back, atol_rot=1e-7, atol_m=1e-6 * scale)


def test_round_trip_end_sites_and_leaves(tmp_path: Path) -> None:
    m = random_motion(np.random.default_rng(1), end_sites=False)
    p = tmp_path / "e.bvh"
    write_bvh(m, p)
    back = read_bvh(p, unit="mm")
    leaves = [j for j in range(m.n_joints) if j not in set(m.parents.tolist())]
    assert len(back.end_sites) == len(leaves)
    assert all(s.offset == (0.0, 0.0, 0.0) for s in back.end_sites)
    m2 = random_motion(np.random.default_rng(2))
    write_bvh(m2, p, precision=9)
    back2 = read_bvh(p, unit="mm")
    perm = preorder_permutation(m2.parents)
    pos = {j: k for k, j in enumerate(perm)}
    got = sorted((s.parent, s.offset) for s in back2.end_sites)
    want = sorted((pos[s.parent], s.offset) for s in m2.end_sites)
    assert [g[0] for g in got] == [w[0] for w in want]
    np.testing.assert_allclose([g[1] for g in got], [w[1] for w in want], atol=1e-9)


def test_round_trip_file_read_twice_is_stable(tmp_path: Path) -> None:
    """read -> write -> read -> write gives the same bytes (a fixed point)."""
    p = write(tmp_path, SMALL)
    a = tmp_path / "a.bvh"
    b = tmp_path / "b.bvh"
    write_bvh(read_bvh(p), a, unit="cm")
    write_bvh(read_bvh(a), b, unit="cm")
    assert a.read_bytes() == b.read_bytes()


@settings(max_examples=25, deadline=None)
@given(
    n_joints=st.integers(1, 12), n_frames=st.integers(0, 6), seed=st.integers(0, 2**31),
    order=st.sampled_from(BVH_EULER_ORDERS),
)
def test_round_trip_property(n_joints: int, n_frames: int, seed: int, order: str,
                             tmp_path_factory: pytest.TempPathFactory) -> None:
    rng = np.random.default_rng(seed)
    m = random_motion(rng, n_joints=n_joints, n_frames=n_frames)
    p = tmp_path_factory.mktemp("prop") / "p.bvh"
    write_bvh(m, p, unit="m", euler_order=order, precision=12)
    back = read_bvh(p, unit="m")
    assert_same_motion(m, back, atol_rot=1e-9, atol_m=1e-9)


def test_write_header_text(tmp_path: Path) -> None:
    m = random_motion(np.random.default_rng(5), n_joints=3, n_frames=2, actor="Dan")
    p = tmp_path / "h.bvh"
    write_bvh(m, p, unit="cm", euler_order="yxz", precision=3)
    text = p.read_text()
    assert text.startswith("HIERARCHY\nROOT Dan:J0\n{\n\tOFFSET ")
    assert "\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n" in text
    assert "\nMOTION\nFrames: 2\nFrame Time: 0.04\n" in text
    frame_lines = text.split("Frame Time: 0.04\n")[1].splitlines()
    assert len(frame_lines) == 2 and len(frame_lines[0].split()) == 6 + 3 + 3
    off = m.offsets[1] * 100
    assert f"OFFSET {off[0]:.3f} {off[1]:.3f} {off[2]:.3f}" in text


def test_write_is_atomic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    m = random_motion(np.random.default_rng(6))
    p = tmp_path / "out.bvh"
    p.write_text("old")

    def boom(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(ExportError, match=r"out.bvh: cannot be written \(disk full\)"):
        write_bvh(m, p)
    assert p.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["out.bvh"]  # no temporary left behind
    monkeypatch.undo()
    write_bvh(m, p)
    assert p.read_text().startswith("HIERARCHY") and sorted(os.listdir(tmp_path)) == ["out.bvh"]


def test_write_refuses(tmp_path: Path) -> None:
    m = random_motion(np.random.default_rng(8))
    two_roots = Motion(
        joint_names=m.joint_names, parents=np.where(np.arange(m.n_joints) == 1, -1, m.parents),
        offsets=m.offsets, local_rotations=m.local_rotations, local_translations=m.local_translations,
        frame_period_ns=m.frame_period_ns,
    )
    with pytest.raises(SkeletonError, match="one root joint, the motion has 2"):
        write_bvh(two_roots, tmp_path / "x.bvh")
    with pytest.raises(ValueError, match="euler_order"):
        write_bvh(m, tmp_path / "x.bvh", euler_order="ZXZ")
    with pytest.raises(ValueError, match="unit"):
        write_bvh(m, tmp_path / "x.bvh", unit="ft")
    assert not (tmp_path / "x.bvh").exists()


def test_write_out_of_order_parents(tmp_path: Path) -> None:
    """Joints whose parents come later are written depth-first and read back in that order."""
    rng = np.random.default_rng(9)
    m = random_motion(rng, n_joints=6)
    perm = np.array([3, 0, 5, 1, 4, 2])  # new index k holds old joint perm[k]
    inv = np.argsort(perm)
    shuffled = Motion(
        joint_names=tuple(m.joint_names[j] for j in perm),
        parents=np.array([inv[m.parents[j]] if m.parents[j] >= 0 else -1 for j in perm]),
        offsets=m.offsets[perm], local_rotations=m.local_rotations[:, perm],
        local_translations=m.local_translations[:, perm], frame_period_ns=m.frame_period_ns,
    )
    p = tmp_path / "o.bvh"
    write_bvh(shuffled, p, precision=12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = read_bvh(p, unit="mm")
    assert_same_motion(shuffled, back, atol_rot=1e-9, atol_m=1e-9)


def test_allocation_bounded_by_file_size(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Many CHANNELS 0 joints over many one-value frame lines: refused before allocating."""
    joints = "".join(f"JOINT F{k}\n{{\nOFFSET 0 1 0\nCHANNELS 0\nEnd Site\n{{\nOFFSET 0 1 0\n}}\n}}\n"
                     for k in range(300))
    text = (
        "HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n" + joints + "}\n"
        "MOTION\nFrames: 2000\nFrame Time: 0.04\n" + "0\n" * 2000
    )
    p = write(tmp_path, text)
    assert read_bvh(p, unit="cm").n_frames == 2000  # 55 MiB of arrays: fine
    monkeypatch.setattr(bvh_mod, "_ALLOC_BASE", 1 << 20)
    with pytest.raises(BvhParseError, match=r"expected a motion whose arrays fit 200x the file's size "
                                            r".*found 2000 frames x 301 joints"):
        read_bvh(p, unit="cm")
