"""Mocap quality checks: each damage planted in one synthetic take (tests/stats_data.py) is
found in that take alone; clean takes have no findings; the DoF table agrees with scipy."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.stats import QualityThresholds, analyse, findings_by_take, quality_scan
from hands_data.store.dataset import open_dataset

from .stats_data import AUDIO_SHIFT_PPM, DAMAGED, FREEZE_JOINT, JUMP, PUSH, STRETCH, stats_dataset


@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory):
    return stats_dataset(synthetic, tmp_path_factory)


@pytest.fixture(scope="module")
def scan(data):
    return analyse(open_dataset(data.out)).quality


def _one(findings, take):
    f = findings[findings["take_id"] == take]
    assert len(f) == 1, f.to_dict("records")
    return f.iloc[0]


def test_each_planted_damage_is_found_in_its_take_alone(scan):
    f = scan.findings
    assert sorted(zip(f["take_id"], f["check"], strict=True)) == sorted(DAMAGED.items())


def test_stretched_bone(scan, data):
    r = _one(scan.findings, "P03-P04_lotion-chest")
    a, b = STRETCH["frames"]
    assert (r["actor"], r["subject"]) == ("robot", STRETCH["joint"])
    assert r["first_frame"] == a and r["frames"] == b - a + 1
    bones = scan.bone_lengths
    b_row = bones[(bones["take_id"] == "P03-P04_lotion-chest") & (bones["actor"] == "robot")
                  & (bones["bone"] == STRETCH["joint"])].iloc[0]
    # the elbow offset grew by 30 % in some frames: the bone ranges over 0.3 of its rest length
    skel = open_dataset(data.out).skeleton("P03-P04_lotion-chest", "robot")
    rest = np.linalg.norm(next(j.offset for j in skel.joints if j.name == STRETCH["joint"]))
    assert b_row["range_m"] == pytest.approx((STRETCH["factor"] - 1) * rest, rel=1e-3)
    tq = scan.take_quality.set_index(["take_id", "actor"])
    assert tq.loc[("P03-P04_lotion-chest", "robot"), "stretched_bones"] == 1
    # nothing else changes length: BVH offsets are fixed
    others = bones[~((bones["take_id"] == "P03-P04_lotion-chest") & (bones["bone"] == STRETCH["joint"]))]
    assert others["range_m"].max() < 1e-5


def test_frozen_joint(scan):
    r = _one(scan.findings, "P03-P04_shampoo-hair")
    assert (r["actor"], r["subject"], r["value"]) == ("primary", FREEZE_JOINT, 1.0)
    tq = scan.take_quality.set_index(["take_id", "actor"])
    assert tq.loc[("P03-P04_shampoo-hair", "primary"), "frozen_joints"] == 1
    dof = scan.dof_motion
    neck = dof[(dof["role"] == "primary") & (dof["joint"] == FREEZE_JOINT) & (dof["dof"] == "Yrotation")].iloc[0]
    assert neck["moving_takes"] == neck["takes"] - 1  # it moves in every take but the frozen one


def test_jump(scan):
    r = _one(scan.findings, "P03-P04_wash-torso")
    a, b = JUMP["frames"]
    # the body leaves at frame a and comes back at b + 1: 0.6 m in 40 ms = 15 m/s, every joint
    assert r["actor"] == "primary" and r["first_frame"] == a and r["frames"] == 2
    assert r["value"] == pytest.approx(np.linalg.norm(JUMP["offset_m"]) / 0.04, rel=0.02)
    assert "69 joints" in r["message"]


def test_shifted_audio(scan, data):
    r = _one(scan.findings, "P03-P04_picture-low")
    truth = data.truth("P03-P04_picture-low")
    assert r["subject"] == "drift"
    # silence of 600 ppm of the clap span, inserted between the triplets, on top of the true drift
    assert r["value"] == pytest.approx(truth["drift_ppm"] + AUDIO_SHIFT_PPM, abs=40)


def test_interpenetration(scan):
    r = _one(scan.findings, "P03-P04_picture-high")
    a, b = PUSH["frames"]
    assert r["actor"] == "primary+robot"
    assert a <= r["first_frame"] and r["first_frame"] + r["frames"] - 1 <= b
    assert r["value"] < 0.15


def test_clean_takes_are_clean(scan):
    tq = scan.take_quality
    clean = tq[~tq["take_id"].isin(list(DAMAGED))]
    assert (clean[["frozen_joints", "stretched_bones", "jump_frames", "close_frames"]] == 0).all().all()
    assert clean["max_speed_m_s"].max() < 10.0 and clean["min_core_distance_m"].min() > 0.15


def test_thresholds_are_parameters(data):
    th = QualityThresholds(max_speed_m_s=1.0, min_core_distance_m=0.0, max_drift_ppm=1e4)
    q = quality_scan(open_dataset(data.out), th)
    jumps = q.findings[q.findings["check"] == "jump"]
    assert jumps["take_id"].nunique() > 5  # ordinary reaches pass 1 m/s
    assert "interpenetration" not in set(q.findings["check"]) and "sync" not in set(q.findings["check"])
    assert q.thresholds == th


def test_dof_table_covers_the_profile_and_agrees_with_scipy(scan, data):
    """107 DoF per role; the range of each rotation DoF is recomputed here with scipy's
    intrinsic Euler angles in the profile's axis order, and of each position DoF (the root's)
    from the positions, from the Parquet file."""
    dof = scan.dof_motion
    for role in ("primary", "robot"):
        assert len(dof[dof["role"] == role]) == CAPTURY69.dof == 107
    take = "P01-P02_hammer-nail"
    path = next((data.out / "frames").glob(f"**/part-{take}.robot.parquet"))
    t = pq.read_table(path)
    names = json.loads(t.schema.metadata[b"hands_data.joint_names"])
    quat = np.array(t.column("rotations").to_pylist(), dtype=np.float64).reshape(t.num_rows, -1, 4)
    pos = np.array(t.column("positions").to_pylist(), dtype=np.float64).reshape(t.num_rows, -1, 3)
    moving = 0
    for jp in CAPTURY69.joints:
        # the root's position moves along the floor (it follows the primary's pelvis), 1 cm counts
        moving += int((np.ptp(pos[:, names.index(jp.name)], axis=0)[: jp.translation_dof] > 0.01).sum())
        if not jp.rotation_axes:
            continue
        order = "".join(jp.rotation_axes) + "".join(a for a in "XYZ" if a not in jp.rotation_axes)
        ang = Rotation.from_quat(quat[:, names.index(jp.name)]).as_euler(order.upper(), degrees=True)
        rng = np.ptp(np.unwrap(ang, period=360, axis=0), axis=0)
        moving += int((rng[: len(jp.rotation_axes)] > 1.0).sum())
        # the DoF table's per-take range is not stored per take; check its maximum bounds this
        for k, ax in enumerate(jp.rotation_axes):
            row = dof[(dof["role"] == "robot") & (dof["joint"] == jp.name) & (dof["dof"] == f"{ax}rotation")].iloc[0]
            assert rng[k] <= row["max_range"] + 1e-3
    tq = scan.take_quality.set_index(["take_id", "actor"])
    assert tq.loc[(take, "robot"), "moving_dof"] == moving
    # the primary's pelvis sways a few cm and turns up to 15 degrees on the floor, and the robot
    # participant's root follows it, keeping its seat at the primary's right hip (docs/synth.md):
    # both roots move along the floor and turn in every take, and never rise, sink or tilt
    n_takes = int(dof[dof["role"] == "robot"]["takes"].max())
    for role in ("primary", "robot"):
        root = dof[(dof["role"] == role) & (dof["joint"] == "Hips")].set_index("dof")["moving_takes"]
        assert root.to_dict() == {"Xposition": n_takes, "Yposition": 0, "Zposition": n_takes,
                                  "Xrotation": 0, "Yrotation": n_takes, "Zrotation": 0}, role


def test_findings_by_take(scan):
    lines = findings_by_take(scan.findings)
    assert sorted(lines) == sorted(DAMAGED)
    assert lines["P03-P04_wash-torso"][0].startswith("jump: primary: ")


def test_threads_do_not_change_the_result(data, scan):
    one = analyse(open_dataset(data.out), threads=1)
    assert one.quality.take_quality.equals(scan.take_quality)
    assert one.quality.findings.equals(scan.findings)
    assert one.quality.dof_motion.equals(scan.dof_motion)
