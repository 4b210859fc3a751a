"""Derived per-handover quantities (transfer, giver/receiver, region of transfer) and the
per-frame phase / handover / holder columns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hands_data import synth
from hands_data.domain.records import Handover, HandoverKind
from hands_data.errors import SkeletonError
from hands_data.io.annotations import read_annotations_csv
from hands_data.kinematics.rotations import euler_to_rotmat
from hands_data.pipeline.handovers import (
    PHASES,
    annotate_frames,
    derive_handovers,
    palm_point,
    transfer_region,
)


@pytest.fixture(scope="module")
def take() -> synth.GeneratedTake:
    return synth.generate_take("hammer-nail", seed=4, audio=False)


def _annotations(tmp: Path, r: synth.GeneratedTake, transfer: bool = True) -> list[Handover]:
    rows = ["segment,kind,repetition,start_frame,end_frame,transfer_frame"]
    rows += [f"{s.segment},{s.kind},{s.repetition},{s.start_frame},{s.end_frame},"
             f"{s.transfer_frame if transfer else ''}" for s in r.truth.segments]
    p = tmp / "annotations.csv"
    p.write_text("\n".join(rows) + "\n")
    return read_annotations_csv(p, take_id=r.take_id, frame_period_ns=r.truth.frame_period_ns,
                                n_frames=r.truth.n_frames, holder=r.holder)


def test_region_of_transfer_matches_truth(tmp_path: Path, take: synth.GeneratedTake) -> None:
    hs = derive_handovers(_annotations(tmp_path, take), take.motions, take.holder)
    assert len(hs) == len(take.truth.segments) == 6
    for h, s in zip(hs, take.truth.segments, strict=True):
        assert h.transfer_frame == s.transfer_frame
        # the truth is the palm midpoint at the exact transfer instant; both palms dwell there
        np.testing.assert_allclose(h.rot_world, s.transfer_point_m, atol=0.01)
        d = np.array(h.rot_direction_world)
        assert np.linalg.norm(d) == pytest.approx(1.0)
        # the object is held between the palms along the vertical: the robot's palm below
        up = 1.0 if s.kind == "hand-over" else -1.0
        assert up * d[1] > 0.9 and up * h.rot_direction_hip[1] > 0.9
        # in the primary's hip frame (x left, y up, z forward): right of, above, in front of the hip
        x, y, z = h.rot_hip
        assert -0.3 < x < -0.1 and 0.0 < y < 0.3 and 0.15 < z < 0.4
        assert (h.giver, h.receiver) == (("robot", "primary") if s.kind == "hand-over" else ("primary", "robot"))


def test_hip_frame_is_rotation_transpose(take: synth.GeneratedTake) -> None:
    prim, rob = take.motions["primary"], take.motions["robot"]
    f = take.truth.segments[0].transfer_frame
    reg = transfer_region(rob, prim, prim, f)
    hips = prim.joint_index("Hips")
    r, x = prim.world_rotations()[f, hips], prim.world_positions()[f, hips]
    np.testing.assert_allclose(r @ reg.point_hip + x, reg.point_world, atol=1e-12)
    np.testing.assert_allclose(r @ reg.direction_hip, reg.direction_world, atol=1e-12)
    np.testing.assert_allclose(reg.point_world, 0.5 * (palm_point(rob, f) + palm_point(prim, f)))
    assert reg.distance_m == pytest.approx(np.linalg.norm(palm_point(prim, f) - palm_point(rob, f)))


def test_hip_frame_of_a_turned_actor(take: synth.GeneratedTake) -> None:
    """Turn and move the primary's root: world results change, hip-frame results do not."""
    prim, rob = take.motions["primary"], take.motions["robot"]
    f = take.truth.segments[1].transfer_frame
    ref = transfer_region(rob, prim, prim, f)
    turn = euler_to_rotmat(np.array([0.0, 70.0, 0.0]), "XYZ", extrinsic=True)
    move = np.array([1.0, 0.0, -2.0])

    def moved(m):  # rotate about the world origin, then translate: the whole scene
        rot = m.local_rotations.copy()
        tr = m.local_translations.copy()
        rot[:, 0] = turn @ rot[:, 0]
        tr[:, 0] = tr[:, 0] @ turn.T + move
        return type(m)(joint_names=m.joint_names, parents=m.parents, offsets=m.offsets,
                       local_rotations=rot, local_translations=tr, frame_period_ns=m.frame_period_ns)

    p2, r2 = moved(prim), moved(rob)
    reg = transfer_region(r2, p2, p2, f)
    np.testing.assert_allclose(reg.point_hip, ref.point_hip, atol=1e-9)
    np.testing.assert_allclose(reg.direction_hip, ref.direction_hip, atol=1e-9)
    np.testing.assert_allclose(reg.point_world, turn @ ref.point_world + move, atol=1e-9)


def test_transfer_from_holder_and_none(tmp_path: Path, take: synth.GeneratedTake) -> None:
    hs = _annotations(tmp_path, take, transfer=False)
    assert all(h.transfer_source == "holder-change" for h in hs)  # the reader took the holder
    bare = [Handover(**{**h.model_dump(), "transfer_frame": None, "transfer_source": "none"}) for h in hs]
    got = derive_handovers(bare, take.motions, take.holder)
    assert [h.transfer_frame for h in got] == [s.transfer_frame for s in take.truth.segments]
    assert all(h.transfer_source == "holder-change" and h.rot_world is not None for h in got)
    none = derive_handovers(bare, take.motions, None)
    assert all(h.transfer_frame is None and h.rot_world is None for h in none)
    assert none[0].giver == "robot"


def test_missing_actor_keeps_timing(tmp_path: Path, take: synth.GeneratedTake) -> None:
    """A take without the robot's motion (lenient assembly): no region of transfer, no KeyError."""
    hs = _annotations(tmp_path, take)
    for motions in ({"primary": take.motions["primary"]}, {"robot": take.motions["robot"]}, {}):
        got = derive_handovers(hs, motions, take.holder)
        assert [h.transfer_frame for h in got] == [s.transfer_frame for s in take.truth.segments]
        assert all(h.rot_world is None and h.rot_hip is None and h.rot_direction_world is None
                   and h.rot_direction_hip is None for h in got)
        assert [(h.start_frame, h.end_frame, h.giver) for h in got] == [
            (h.start_frame, h.end_frame, h.giver) for h in hs]


def test_region_errors(take: synth.GeneratedTake) -> None:
    prim, rob = take.motions["primary"], take.motions["robot"]
    with pytest.raises(SkeletonError, match="outside the motion"):
        transfer_region(rob, prim, prim, prim.n_frames)


def _h(k: int, kind: str, a: int, b: int, tf: int | None) -> Handover:
    return Handover(handover_id=f"T-h{k:02d}", take_id="T", kind=HandoverKind(kind), start_frame=a,
                    end_frame=b, transfer_frame=tf, duration_ns=(b - a) * 40_000_000)


def test_annotate_frames() -> None:
    hs = [_h(1, "hand-over", 10, 20, 15), _h(2, "take-back", 30, 40, None)]
    holder = np.array(["robot"] * 15 + ["primary"] * 35)
    cols = annotate_frames(50, hs, holder)
    assert set(cols) == {"phase", "handover_index", "handover_id", "holder"}
    ph = cols["phase"]
    assert set(ph) <= set(PHASES)
    assert list(ph[9:22]) == ["none"] + ["approach"] * 5 + ["return"] * 6 + ["none"]
    assert set(ph[30:41]) == {"segment"} and ph[41] == "none"
    assert cols["handover_index"].dtype == np.int32
    assert list(cols["handover_index"][[9, 10, 20, 21, 30, 40]]) == [-1, 0, 0, -1, 1, 1]
    assert cols["handover_id"][12] == "T-h01" and cols["handover_id"][0] is None
    assert cols["holder"][14] == "robot" and cols["holder"][15] == "primary"
    assert all(v is None for v in annotate_frames(50, hs)["holder"])
    with pytest.raises(ValueError):
        annotate_frames(49, hs, holder)
