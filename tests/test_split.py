"""``hands-data split`` end to end on a small synthetic session: labels against ``truth.json``,
batches against a plain re-computation from the dataset, train-only statistics, leakage,
determinism, reuse and bad input."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hands_data.errors import (
    DatasetLockedError,
    OutputExistsError,
    SplitError,
    SplitLeakageError,
    StaleSplitError,
)
from hands_data.kinematics import fk_naive, unitquat_to_rotmat
from hands_data.pipeline.conversion import convert
from hands_data.split import check_split, make_split, open_folds, open_split
from hands_data.store.dataset import open_dataset

from .conftest import SMALL_SESSION

NO_TRANSFER_TAKE = "P05-P06_mount-mic"
T = 6  # a short window keeps the naive oracles small
L = 3


@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory) -> tuple[Path, Path]:
    """(session, dataset): 3 couples x 2 role orders x 2 activities (``SMALL_SESSION``); one
    take without transfer frames (annotations without them, no holder file)."""
    root = tmp_path_factory.mktemp("split")
    session = synthetic.session_copy(root / "session", SMALL_SESSION, pairings=6)
    folder = session / "P05-P06" / "mount-mic"
    rows = list(csv.DictReader((folder / "annotations.csv").open()))
    with (folder / "annotations.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({**r, "transfer_frame": ""})
    (folder / "holder.csv").unlink()
    report = convert(session, root / "ds", workers=1)
    assert report.ok, report.failed
    return session, root / "ds"


@pytest.fixture(scope="module")
def made(data, tmp_path_factory) -> Path:
    """A materialised split with a short window, all tasks."""
    root = tmp_path_factory.mktemp("splits")
    return make_split(data[1], "s", root=root, window=T, rollout=L, materialize=True, seed=1).path


def _truth(session: Path, take_id: str) -> dict:
    pair, act = take_id.split("_", 1)
    return json.loads((session / pair / act / "truth.json").read_text())


# --- labels against truth.json --------------------------------------------------------------
def test_events_and_labels_agree_with_truth(data, made) -> None:
    session, dspath = data
    ds = open_dataset(dspath)
    sp = open_split(made)
    n_checked = 0
    for side in ("train", "test"):
        ev = sp.events(side)
        arr = sp.arrays(side)
        w = sp.windows(side)
        for st in sp.manifest.side(side).takes:
            truth = _truth(session, st.take_id)
            n = truth["n_frames"]
            assert st.n_frames == n
            segs = sorted(truth["segments"], key=lambda s: s["start_frame"])
            e = ev[ev["take_id"] == st.take_id].sort_values("t_on")
            assert list(e["t_on"]) == [s["start_frame"] for s in segs]
            assert list(e["t_end"]) == [s["end_frame"] + 1 for s in segs]
            assert list(e["kind"]) == [s["kind"] for s in segs]
            state = np.zeros(n, dtype=np.int8)
            timing = np.zeros(n, dtype=np.uint8)
            for s in segs:
                state[s["start_frame"]:s["end_frame"] + 1] = 1 if s["kind"] == "hand-over" else 2
                timing[s["start_frame"]:s["transfer_frame"] + 1] = 1
            np.testing.assert_array_equal(arr.state[st.row_start:st.row_start + n], state)
            if st.take_id == NO_TRANSFER_TAKE:
                # no transfer frame: the spec's fallback, the frame of the event where the EE
                # (robot RightHand) is nearest to the nearer user palm, recomputed here
                assert set(e["transfer_source"]) == {"nearest-palm"}
                pos = ds.positions(st.take_id, "primary").astype(np.float64)
                names = ds.joint_names(st.take_id, "primary")
                palms = np.stack([(pos[:, names.index(f"{s}Hand")] + pos[:, names.index(f"{s}HandMiddle1")]) / 2
                                  for s in ("Left", "Right")], axis=1)
                ee = ds.positions(st.take_id, "robot")[:, ds.joint_names(st.take_id, "robot").index("RightHand")]
                d = np.linalg.norm(palms - ee[:, None].astype(np.float64), axis=-1).min(axis=1)
                want = [s["start_frame"] + int(np.argmin(d[s["start_frame"]:s["end_frame"] + 1])) for s in segs]
                assert list(e["t_tr"]) == want
            else:
                assert list(e["t_tr"]) == [s["transfer_frame"] for s in segs]
                rows = w[w["take_id"] == st.take_id]
                np.testing.assert_array_equal(rows["timing_label"], timing[rows["frame"]])
                np.testing.assert_array_equal(rows["state"], state[rows["frame"]])
                for _, x in e.iterrows():
                    s = next(s for s in segs if s["start_frame"] == x["t_on"])
                    p = x[[f"p_world_{a}" for a in "xyz"]].to_numpy(dtype=float)
                    q = x[[f"q_world_{a}" for a in "xyz"]].to_numpy(dtype=float)
                    # truth's palm is the mean of Hand, Index1, Pinky1; the spec's the midpoint
                    # of Hand and Middle1: the same place within a couple of cm
                    assert np.linalg.norm(p - s["transfer_point_m"]) < 0.02
                    # the primary's palm is above the object, the robot's below: hand-over
                    # (robot gives) points up, take-back down
                    assert q[1] * (1 if s["kind"] == "hand-over" else -1) > 0.9
                    n_checked += 1
    assert n_checked > 30


def test_rot_windows_lie_in_the_approach(made) -> None:
    sp = open_split(made)
    for side in ("train", "test"):
        w = sp.windows(side, "rot")
        ev = sp.events(side).set_index("event")
        e = ev.loc[w["event"]]
        f = w["frame"].to_numpy()
        assert np.all((e["t_on"].to_numpy() <= f) & (f < e["t_tr"].to_numpy()) & (f >= T - 1))
        assert w["take_id"].tolist() == e["take_id"].tolist()
        assert (ev["rot_windows"].sum()) == len(w)


def test_windows_near_take_edges(made) -> None:
    sp = open_split(made)
    for side in ("train", "test"):
        w = sp.windows(side)
        for st in sp.manifest.side(side).takes:
            rows = w[w["take_id"] == st.take_id]
            timing = rows.loc[rows["timing"], "frame"]
            traj = rows.loc[rows["trajectory"], "frame"]
            assert timing.min() == T - 1 and timing.max() == st.n_frames - 1
            assert list(timing) == list(range(T - 1, st.n_frames))
            assert traj.min() == T - 1 and traj.max() == st.n_frames - T - L
        # no window reads outside its take, and every frame it reads is of one take
        arr = sp.arrays(side)
        take_of_row = np.repeat(np.arange(len(arr.ranges)), np.diff(arr.ranges, axis=1)[:, 0])
        for task, lo, hi in (("timing", -T + 1, 1), ("trajectory", -T + 1, T + L)):
            r = sp.task_rows(task, side)
            assert np.all(take_of_row[r + lo] == take_of_row[r + hi - 1])
    check_split(sp)


# --- batches against a plain computation from the dataset ------------------------------------
def _pelvis_frame(ds, take: str, f: int) -> tuple[np.ndarray, float]:
    """The canonical frame of frame ``f``, recomputed: the primary's Hips on the ground plane and
    the heading of its forward (+Z) axis, with fk_naive."""
    sk = ds.skeleton(take, "primary")
    names = sk.joint_names
    rot = unitquat_to_rotmat(ds.rotations(take, "primary")[f:f + 1].astype(np.float64))
    w_rot, _ = fk_naive([j.parent for j in sk.joints], rot, np.zeros((len(names), 3)))
    hips = names.index("Hips")
    r_h = w_rot[0, hips]
    o = ds.positions(take, "primary")[f, hips].astype(np.float64) * [1, 0, 1]
    return o, float(np.arctan2(r_h[0, 2], r_h[2, 2]))


def _naive_window(ds, take: str, frames: np.ndarray, t_o: int, joints: list[str]) -> tuple:
    """Human (len(frames), J, 9) and EE (len(frames), 3) in the canonical frame of t_o, with
    fk_naive and explicit matrices."""
    sk = ds.skeleton(take, "primary")
    names = sk.joint_names
    parents = [j.parent for j in sk.joints]
    pos = ds.positions(take, "primary").astype(np.float64)
    rot = unitquat_to_rotmat(ds.rotations(take, "primary").astype(np.float64))
    used = sorted(set(frames) | {t_o})
    w_rot, _ = fk_naive(parents, rot[used], np.zeros((len(names), 3)))
    at = {f: k for k, f in enumerate(used)}
    o, yaw = _pelvis_frame(ds, take, t_o)
    c, s = np.cos(yaw), np.sin(yaw)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    idx = [names.index(j) for j in joints]
    out = np.empty((len(frames), len(joints), 9))
    for i, f in enumerate(frames):
        for k, j in enumerate(idx):
            rc = ry.T @ w_rot[at[f], j]
            out[i, k, :3] = ry.T @ (pos[f, j] - o)
            out[i, k, 3:6] = rc[:, 0]
            out[i, k, 6:] = rc[:, 1]
    rn = ds.joint_names(take, "robot").index("RightHand")
    ee = (ry.T @ (ds.positions(take, "robot")[frames, rn].astype(np.float64) - o).T).T
    return out, ee, o, yaw


@pytest.mark.parametrize("task", ["trajectory", "rot", "timing"])
def test_batch_equals_naive_canonical_windows(data, made, task) -> None:
    ds = open_dataset(data[1])
    sp = open_split(made)
    w = sp.windows("train", task)
    joints = sp.manifest.options.joints
    rng = np.random.default_rng(5)
    idx = rng.choice(len(w), size=6, replace=False)
    raw = sp.batch(task, "train", idx, normalize=False)
    z = sp.batch(task, "train", idx)
    for b, i in enumerate(idx):
        take, t_o = w.loc[i, "take_id"], int(w.loc[i, "frame"])
        span = np.arange(t_o - T + 1, t_o + (T + 1 if task == "trajectory" else 1))
        human, ee, o, yaw = _naive_window(ds, take, span, t_o, joints)
        # the data tell the frame of t_o from its neighbours' (the pelvis sways and turns), so a
        # window canonicalised at the predicted frame instead of the last observed one fails here
        n = len(ds.positions(take, "primary"))
        o_next, yaw_next = _pelvis_frame(ds, take, t_o + 1 if t_o + 1 < n else t_o - 1)
        assert max(np.abs(o_next - o).max(), abs(np.angle(np.exp(1j * (yaw_next - yaw))))) > 1e-4
        np.testing.assert_allclose(raw["origin"][b], o, atol=1e-6)
        assert abs(np.angle(np.exp(1j * (raw["yaw"][b] - yaw)))) < 1e-6
        if task == "trajectory":
            np.testing.assert_allclose(raw["past_human"][b], human[:T], atol=2e-5)
            np.testing.assert_allclose(raw["future_human"][b], human[T:], atol=2e-5)
            np.testing.assert_allclose(raw["past_robot"][b], ee[:T], atol=2e-5)
            np.testing.assert_allclose(raw["future_robot"][b], ee[T:], atol=2e-5)
            np.testing.assert_allclose(raw["target"][b], ee[T], atol=2e-5)
            np.testing.assert_allclose(w.loc[i, [f"next_ee_{a}" for a in "xyz"]].to_numpy(float), ee[T], atol=2e-5)
            assert raw["frame"][b] == t_o + 1 and raw["state"][b] == w.loc[i, "next_state"]
            assert raw["state_onehot"][b].argmax() == raw["state"][b]
            mean, std = sp.stats("trajectory.human")
            np.testing.assert_allclose(z["past_human"][b] * std, human[:T] - mean, atol=3e-5)
            mean, std = sp.stats("trajectory.robot")
            np.testing.assert_allclose(z["target"][b] * std, ee[T] - mean, atol=3e-5)
        else:
            np.testing.assert_allclose(raw["human"][b], human, atol=2e-5)
            mean, std = sp.stats(f"{task}.human")
            np.testing.assert_allclose(z["human"][b] * std, human - mean, atol=3e-5)
            assert raw["frame"][b] == t_o
        if task == "rot":
            np.testing.assert_allclose(raw["robot"][b], ee, atol=2e-5)
            ev = sp.events("train").set_index("event").loc[w.loc[i, "event"]]
            p = ev[[f"p_world_{a}" for a in "xyz"]].to_numpy(float)
            q = ev[[f"q_world_{a}" for a in "xyz"]].to_numpy(float)
            c, s = np.cos(yaw), np.sin(yaw)
            ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            np.testing.assert_allclose(raw["p"][b], ry.T @ (p - o), atol=2e-6)
            np.testing.assert_allclose(raw["q"][b], ry.T @ q, atol=2e-6)
            assert abs(np.linalg.norm(raw["q"][b]) - 1) < 1e-6
            mean, std = sp.stats("rot.p")
            np.testing.assert_allclose(z["p"][b] * std, ry.T @ (p - o) - mean, atol=3e-6)
        if task == "timing":
            assert raw["label"][b] == w.loc[i, "timing_label"]


def test_batch_rollout_and_world_round_trip(made) -> None:
    from hands_data.split import to_world_points

    sp = open_split(made)
    rows = sp.task_rows("trajectory", "train")
    idx = np.arange(0, len(rows), 97)
    for k in range(L):
        b = sp.batch("trajectory", "train", idx, rollout=k, normalize=False)
        at = sp.batch_at("trajectory", "train", rows[idx] + k, normalize=False)
        for key in b:
            np.testing.assert_array_equal(b[key], at[key])
        np.testing.assert_array_equal(b["origin"], sp.arrays("train").canon[rows[idx] + k, :3])
        assert np.all(b["row"] == rows[idx] + k)
        starts = np.asarray(sp.arrays("train").ranges)[b["take"], 0]
        assert np.all(b["frame"] == b["row"] - starts + 1)  # the predicted frame t, in its take
    world = sp.batch("trajectory", "train", idx, canonical=False, normalize=False)
    canon = sp.batch("trajectory", "train", idx, normalize=False)
    back = to_world_points(canon["past_robot"], canon["origin"][:, None], canon["yaw"][:, None])
    np.testing.assert_allclose(back, world["past_robot"], atol=1e-5)
    z = sp.batch("trajectory", "train", idx)
    np.testing.assert_allclose(sp.denormalize("trajectory.robot", z["target"]), canon["target"], atol=1e-5)
    with pytest.raises(SplitError, match=r"rollout must be 0\.\.2"):
        sp.batch("trajectory", "train", idx, rollout=L)
    with pytest.raises(SplitError, match="rollout is for the trajectory task"):
        sp.batch("timing", "train", idx, rollout=1)
    with pytest.raises(SplitError, match="would leave its take"):
        sp.batch_at("timing", "train", [0])
    with pytest.raises(SplitError, match="normalised batches are canonical"):
        sp.batch("timing", "train", idx, canonical=False)


# --- statistics -----------------------------------------------------------------------------
def _naive_stats(sp, sides: tuple[str, ...]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Mean and std of every group from the materialised arrays, window by window."""
    pooled: dict[str, list[np.ndarray]] = {}
    for side in sides:
        arr = sp.arrays(side)
        human = np.asarray(arr.human, dtype=np.float64)
        robot = np.asarray(arr.robot, dtype=np.float64)
        canon = np.asarray(arr.canon, dtype=np.float64)
        for task in ("trajectory", "rot", "timing"):
            for r in sp.task_rows(task, side):
                span = slice(r - T + 1, r + (T + 1 if task == "trajectory" else 1))
                c, s = np.cos(canon[r, 3]), np.sin(canon[r, 3])
                ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
                o = canon[r, :3]
                v = human[span].reshape(-1, sp.manifest.options.joints.__len__(), 3, 3).copy()
                v[:, :, 0] -= o
                v = v @ ry  # row vectors: (R^T x)^T = x^T R
                pooled.setdefault(f"{task}.human", []).append(v.reshape(v.shape[0], -1, 9))
                if task != "timing":
                    pooled.setdefault(f"{task}.robot", []).append((robot[span] - o) @ ry)
        rt = np.load(sp.path / "arrays" / f"rot-{side}-target.npy").astype(np.float64)
        pooled.setdefault("rot.p", []).append(rt[:, :3])
    out = {}
    for k, parts in pooled.items():
        x = np.concatenate(parts)
        out[k] = (x.mean(axis=0), x.std(axis=0), len(x))
    return out


def test_norm_json_equals_stats_of_train_windows_only(made) -> None:
    sp = open_split(made)
    train = _naive_stats(sp, ("train",))
    both = _naive_stats(sp, ("train", "test"))
    norm = json.loads((made / "norm.json").read_text())
    assert set(norm["groups"]) == set(train)
    for key, (mean, std, n) in train.items():
        g = norm["groups"][key]
        assert g["count"] == n
        np.testing.assert_allclose(np.array(g["mean"]), mean, rtol=1e-6, atol=1e-7)
        assert norm["std_floor"] == 1e-5
        np.testing.assert_allclose(np.array(g["std"]), np.where(std < 1e-5, 1.0, std), rtol=1e-5, atol=1e-7)
        # the test windows move the statistics: these are not train + test statistics
        assert np.abs(np.array(g["mean"]) - both[key][0]).max() > 1e-3, key


def test_arrays_built_in_memory_equal_the_materialised_ones(data, made, tmp_path) -> None:
    plain = make_split(data[1], "s", root=tmp_path, window=T, rollout=L, seed=1)
    assert not (plain.path / "arrays").exists()
    with pytest.raises(SplitError, match="was not materialised"):
        open_split(plain.path).arrays("train")  # not inside its dataset: nothing to build from
    a = open_split(plain.path, dataset=data[1])
    b = open_split(made)
    for side in ("train", "test"):
        for k in ("human", "robot", "canon", "state", "ranges"):
            np.testing.assert_array_equal(getattr(a.arrays(side), k), getattr(b.arrays(side), k))
        for task in ("trajectory", "rot", "timing"):
            np.testing.assert_array_equal(a.task_rows(task, side), b.task_rows(task, side))
    for name in ("windows-train.parquet", "events-test.parquet", "norm.json"):
        assert (plain.path / name).read_bytes() == (made / name).read_bytes()


def test_numpy_only_reading(made) -> None:
    """What docs/split.md promises: the arrays and split.json are enough, without hands-data.
    Runs the document's own numpy example."""
    d = made / "arrays"
    cols = json.loads((d / "columns.json").read_text())
    spec = {a["path"]: a for a in cols["arrays"]}
    assert [c["joint"] for c in spec["human-train.npy"]["columns"][::9]] == open_split(made).manifest.options.joints
    assert spec["human-train.npy"]["columns"][12] == {"index": 12, "joint": "Spine", "quantity": "rot6d", "axis": "r00"}
    doc = (Path(__file__).parents[1] / "docs" / "split.md").read_text()
    code = doc.split("## Without hands-data", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 12
    code = code.replace('"OUT/splits/main", 25', f"{str(made)!r}, {T}")
    env: dict = {}
    exec(code, env)  # noqa: S102 - the documented example, run as written
    np.testing.assert_allclose(env["z"], open_split(made).batch("timing", "train", np.arange(64))["human"], atol=1e-5)


# --- determinism, reuse, staleness ----------------------------------------------------------
def _snapshot(d: Path) -> dict[str, bytes]:
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes(data, tmp_path) -> None:
    kw = dict(root=tmp_path, window=T, rollout=L, materialize=True, seed=4)
    first = _snapshot(make_split(data[1], "a", folds=3, **kw).path)
    again = _snapshot(make_split(data[1], "a", folds=3, force=True, **kw).path)
    assert first == again
    assert len(first) > 40
    single = make_split(data[1], "b", **kw).path
    assert _snapshot(single) == _snapshot(make_split(data[1], "b", force=True, **kw).path)


def test_reuse_refused_after_dataset_changed(data, tmp_path) -> None:
    ds = tmp_path / "ds"
    shutil.copytree(data[1], ds)
    made = make_split(ds, "main", window=T, rollout=L)
    assert made.path == ds / "splits" / "main"
    before = _snapshot(made.path)
    again = make_split(ds, "main", window=T, rollout=L)
    assert again.reused and _snapshot(made.path) == before
    with pytest.raises(OutputExistsError, match="exists with other options"):
        make_split(ds, "main", window=T + 1, rollout=L)
    m = ds / "dataset.json"
    m.write_text(m.read_text() + "\n")
    with pytest.raises(StaleSplitError, match="the dataset changed since the split was made") as e:
        make_split(ds, "main", window=T, rollout=L)
    assert e.value.expected_sha256 == open_split(made.path, check_dataset=False).manifest.dataset.manifest_sha256
    with pytest.raises(StaleSplitError):
        open_split(made.path)
    assert open_split(made.path, check_dataset=False).manifest.name == "main"
    remade = make_split(ds, "main", window=T, rollout=L, force=True)
    assert not remade.reused
    open_split(remade.path)  # fresh again


# --- leakage over schemes and folds on real windows -----------------------------------------
@pytest.mark.parametrize(("kwargs"), [
    {"scheme": "couple", "seed": 0}, {"scheme": "couple", "seed": 7, "test_couples": 1},
    {"scheme": "paper", "seed": 2}, {"scheme": "explicit", "test_participants": ["P03", "P04"]},
    {"folds": 3, "seed": 1}, {"folds": 2, "scheme": "paper", "seed": 3},
])
def test_no_participant_take_or_window_on_both_sides(data, tmp_path, kwargs) -> None:
    made = make_split(data[1], "x", root=tmp_path, window=T, rollout=L, stride=3, **kwargs)
    splits = open_folds(made.path) if "folds" in kwargs else [open_split(made.path)]
    for sp in splits:
        check_split(sp)
        tr, te = sp.windows("train"), sp.windows("test")
        people_tr = set(tr["primary_participant"]) | set(tr["robot_participant"])
        people_te = set(te["primary_participant"]) | set(te["robot_participant"])
        assert not people_tr & people_te
        assert not set(tr["take_id"]) & set(te["take_id"])
        m = sp.manifest
        assert not set(m.train.participants) & set(m.test.participants)
        if m.scheme == "paper":
            assert len(m.test.pairings) == len(m.test.couples) and m.excluded.pairings
            assert not set(m.excluded.takes) & (set(tr["take_id"]) | set(te["take_id"]))
    if "folds" in kwargs:
        held = sorted(p for sp in splits for p in sp.manifest.test.participants)
        assert held == [f"P0{i}" for i in range(1, 7)]


def test_check_split_catches_a_tampered_split(made, tmp_path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(made, bad)
    tr = pd.read_parquet(bad / "windows-train.parquet")
    te = pd.read_parquet(bad / "windows-test.parquet")
    pd.concat([te, tr.iloc[:1]]).to_parquet(bad / "windows-test.parquet")
    with pytest.raises(SplitError, match=r"windows-test.parquet: \d+ bytes, split.json records \d+"):
        open_split(bad)  # the file is not the one split.json lists
    m = json.loads((bad / "split.json").read_text())  # a tampering that keeps split.json true
    rec = next(f for f in m["files"] if f["path"] == "windows-test.parquet")
    rec["size"] = (bad / "windows-test.parquet").stat().st_size
    rec["sha256"] = hashlib.sha256((bad / "windows-test.parquet").read_bytes()).hexdigest()
    (bad / "split.json").write_text(json.dumps(m))
    with pytest.raises(SplitError, match="windows of takes not on the test side"):
        check_split(open_split(bad, verify=True))
    with pytest.raises(SplitLeakageError) as e:
        check_split(tr, pd.concat([te, tr.iloc[:1]]))
    assert e.value.windows == ((tr["take_id"].iloc[0], int(tr["frame"].iloc[0])),)


# --- bad input ------------------------------------------------------------------------------
def _nothing_left(root: Path, name: str) -> None:
    """No split folder and no temporary folder of it."""
    assert not (root / name).exists()
    assert not list(root.glob(f".{name}.*"))


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"test_couples": 3}, SplitError, r"needs at least 4 couples; the takes have 3"),
    ({"scheme": "paper", "test_couples": 3}, SplitError, r"needs at least 4 couples"),
    ({"test_participants": ["P03", "P04", "P42"]}, SplitError, r"unknown participants \['P42'\]"),
    ({"test_participants": ["P03"]}, SplitLeakageError, r"participants P03, P04"),
    ({"window": 5000}, SplitError, r"a trajectory window needs 10009 frames .* the longest take has \d+"),
    ({"window": 800, "tasks": ["timing"]}, SplitError, r"a timing window needs 800 frames"),
    ({"tasks": ["timing", "pose"]}, SplitError, r"unknown tasks \['pose'\]"),
    ({"tasks": "timing,pose"}, SplitError, r"unknown tasks \['pose'\]"),
    ({"stride": 0}, SplitError, "stride must be a positive number of frames"),
    ({"folds": 7}, SplitError, r"folds must be 2\.\.3"),
])
def test_bad_requests(data, tmp_path, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        make_split(data[1], "bad", root=tmp_path, **kwargs)
    _nothing_left(tmp_path, "bad")


def test_bad_joints_file(data, tmp_path) -> None:
    f = tmp_path / "joints.txt"
    f.write_text("Hips\n# the hands\nRightHand\nRightPalm\n")
    with pytest.raises(SplitError, match=r"joints\.txt, line 4: unknown joint 'RightPalm'") as e:
        make_split(data[1], "j", root=tmp_path, joints=f)
    assert e.value.line == 4 and e.value.path == f
    f.write_text("Hips\nRightHand\n")
    made = make_split(data[1], "j", root=tmp_path, joints=f, window=T, rollout=L, tasks=["timing"])
    sp = open_split(made.path, dataset=data[1])
    assert sp.manifest.options.joints == ["Hips", "RightHand"] and sp.manifest.options.joint_set == "file:joints.txt"
    assert sp.batch("timing", "train", [0, 1])["human"].shape == (2, T, 2, 9)
    with pytest.raises(SplitError, match="task 'rot' is not in this split"):
        sp.batch("rot", "train", [0])


def test_bad_names_and_existing_folders(data, tmp_path) -> None:
    with pytest.raises(SplitError, match="split name '../x'"):
        make_split(data[1], "../x", root=tmp_path)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(OutputExistsError, match="exists and is not a split"):
        make_split(data[1], "mine", root=tmp_path)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


def test_dataset_without_annotations(synthetic, tmp_path) -> None:
    session = synthetic.session_copy(tmp_path / "session", SMALL_SESSION, pairings=2, activities=1)
    for f in session.glob("*/*/annotations.csv"):
        f.unlink()
    for f in session.glob("*/*/holder.csv"):
        f.unlink()
    assert convert(session, tmp_path / "ds", workers=1).ok
    with pytest.raises(SplitError, match=r"2 of 2 takes have no handover annotations .*; the labels need them"):
        make_split(tmp_path / "ds", "x")
    _nothing_left(tmp_path / "ds" / "splits", "x")


def test_failure_midway_leaves_nothing_and_keeps_the_old_split(data, tmp_path, monkeypatch) -> None:
    from hands_data.split import make as make_mod

    old = make_split(data[1], "s", root=tmp_path, window=T, rollout=L, materialize=True)
    before = _snapshot(old.path)
    calls = {"n": 0}
    real = make_mod._read_take

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] == 5:
            raise OSError("disk on fire")
        return real(*a, **k)

    monkeypatch.setattr(make_mod, "_read_take", flaky)
    with pytest.raises(OSError, match="disk on fire"):
        make_split(data[1], "s", root=tmp_path, window=T + 1, rollout=L, materialize=True, force=True)
    assert _snapshot(old.path) == before
    assert not list(tmp_path.glob(".s.*"))
    calls["n"] = 0
    with pytest.raises(OSError, match="disk on fire"):
        make_split(data[1], "new", root=tmp_path, window=T, rollout=L)
    _nothing_left(tmp_path, "new")


def _rewrite_handovers(ds: Path, change) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    (ds / "handovers.parquet").chmod(0o644)
    df = pq.read_table(ds / "handovers.parquet").to_pandas()
    table = change(df)
    pq.write_table(table if isinstance(table, pa.Table) else pa.Table.from_pandas(table, preserve_index=False),
                   ds / "handovers.parquet")


@pytest.mark.parametrize(("change", "match"), [
    (lambda df: df.assign(transfer_frame=df["transfer_frame"].where(df.index != 0, 10**6)),
     r"handovers.parquet: handover \S+ of take \S+ has its transfer at frame 1000000, outside its frames"),
    (lambda df: df.assign(start_frame=df["start_frame"].where(df.index != 0, -5)),
     r"spans frames -5\.\.\d+, outside the take's"),
    (lambda df: df.assign(kind=df["kind"].where(df.index != 0, "hand-off")), r"has kind 'hand-off'"),
    (lambda df: df.drop(columns=["kind"]), r"handovers.parquet: no column kind; expected the columns of "
                                            r"schemas/parquet-handovers.json"),
])
def test_a_damaged_handovers_table_is_named(data, tmp_path, change, match) -> None:
    """The split and the LeRobot export read handovers.parquet through the same checks."""
    from hands_data.errors import DatasetError
    from hands_data.lerobot import export_lerobot

    ds = tmp_path / "ds"
    shutil.copytree(data[1], ds)
    _rewrite_handovers(ds, change)
    with pytest.raises(DatasetError, match=match):
        make_split(ds, "s", root=tmp_path / "splits", window=T, rollout=L, tasks=["timing"])
    with pytest.raises(DatasetError, match=match):
        export_lerobot(ds, tmp_path / "lr")


def test_a_damaged_split_is_named_and_made_again(data, made, tmp_path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(made, bad)
    human = next((bad / "arrays").glob("human-train.npy"))
    human.write_bytes(b"\x93NUMPY" + b"\0" * (human.stat().st_size - 6))  # same size, not an array
    sp = open_split(bad)
    with pytest.raises(SplitError, match=r"human-train.npy: not a readable .npy array"):
        sp.batch("timing", "train", [0])
    with pytest.raises(SplitError, match=r"human-train.npy: another sha256 than split.json records"):
        open_split(bad, verify=True)
    with pytest.raises(SplitError, match="side must be 'train' or 'test'"):
        sp.windows("val")
    (bad / "windows-train.parquet").unlink()
    with pytest.raises(SplitError, match=r"windows-train.parquet: missing .*the split is incomplete"):
        open_split(bad)
    # a re-run with the same options makes a damaged split again instead of calling it up to date
    again = make_split(data[1], "bad", root=tmp_path, window=T, rollout=L, materialize=True, seed=1)
    ours, clean = _snapshot(again.path), _snapshot(made)
    assert not again.reused and set(ours) == set(clean)
    assert all(ours[k] == clean[k] for k in ours if k != "split.json")  # split.json names the split
    assert make_split(data[1], "bad", root=tmp_path, window=T, rollout=L, materialize=True, seed=1).reused
    assert again.path.stat().st_mode & 0o777 == 0o777 & ~_umask()  # not mkdtemp's 0700


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize(("edit", "match"), [
    (lambda n: n["groups"]["timing.human"].update(mean=[0.0, 1.0]), r"(?s)timing.human.*mean has shape \[2\]"),
    (lambda n: n["groups"]["timing.human"].update(std=[[0.0] * 9] * len(n["joints"])), "std positive"),
    (lambda n: n.update(schema_version="9.0"), "schema version 9.0"),
])
def test_a_bad_norm_json_is_refused(made, tmp_path, edit, match) -> None:
    from hands_data.errors import HandsDataError

    bad = tmp_path / "bad"
    shutil.copytree(made, bad)
    norm = json.loads((bad / "norm.json").read_text())
    edit(norm)
    (bad / "norm.json").write_text(json.dumps(norm))
    m = json.loads((bad / "split.json").read_text())  # split.json made to agree: norm.json itself is checked
    rec = next(f for f in m["files"] if f["path"] == "norm.json")
    rec["size"] = (bad / "norm.json").stat().st_size
    (bad / "split.json").write_text(json.dumps(m))
    with pytest.raises(HandsDataError, match=match):
        open_split(bad)


def test_open_folds_skips_folders_that_are_not_folds(data, tmp_path) -> None:
    made = make_split(data[1], "cv", root=tmp_path, window=T, rollout=L, folds=3, tasks=["timing"])
    shutil.copytree(made.splits[0], made.path / "fold-a")  # not fold-<i>
    assert [sp.path.name for sp in open_folds(made.path)] == ["fold-0", "fold-1", "fold-2"]


_HOLD = ("import sys, time\nfrom hands_data.store.locking import writer_lock\n"
         "with writer_lock(sys.argv[1], 'convert'):\n    print('locked', flush=True)\n    time.sleep(120)\n")


def test_a_split_waits_for_no_writer(data, tmp_path) -> None:
    """While a convert holds the dataset, a split is refused naming it: written into the
    dataset (it takes the dataset's writer lock) or elsewhere (the frames it would read are
    changing); the half-made folder a killed split left in the dataset is removed."""
    ds = tmp_path / "ds"
    shutil.copytree(data[1], ds)
    leftover = ds / "splits" / ".s.partial-x1y2"
    (leftover / "arrays").mkdir(parents=True)
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(ds)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == b"locked\n", proc.stderr.read()
        with pytest.raises(DatasetLockedError, match=f"pid {proc.pid}"):
            make_split(ds, "s", window=T, rollout=L, tasks=["timing"])
        with pytest.raises(DatasetLockedError, match=f"pid {proc.pid}"):
            make_split(ds, "s", root=tmp_path / "elsewhere", window=T, rollout=L, tasks=["timing"])
        assert leftover.is_dir() and not (ds / "splits" / "s").exists()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    made = make_split(ds, "s", window=T, rollout=L, tasks=["timing"])  # the dead holder's lock
    assert made.path == ds / "splits" / "s" and (made.path / "split.json").is_file()
    assert not leftover.exists()
    assert not (ds / ".hands-data" / "holder.json").exists()  # released


def test_a_dataset_changed_while_splitting_elsewhere_is_refused(data, tmp_path, monkeypatch) -> None:
    from hands_data.split import make as make_mod

    ds = tmp_path / "ds"
    shutil.copytree(data[1], ds)
    real = make_mod._read_take

    def and_reconvert(*a, **k):  # a convert that ran meanwhile
        (ds / "dataset.json").write_text((ds / "dataset.json").read_text().replace('"takes"', '"takes" ', 1))
        return real(*a, **k)

    monkeypatch.setattr(make_mod, "_read_take", and_reconvert)
    with pytest.raises(StaleSplitError, match="the dataset changed"):
        make_split(ds, "s", root=tmp_path / "elsewhere", window=T, rollout=L, tasks=["timing"])
    assert not (tmp_path / "elsewhere" / "s").exists()


# --- CLI ------------------------------------------------------------------------------------
def test_cli(data, tmp_path) -> None:
    from hands_data.cli import commands  # noqa: F401
    from hands_data.cli.app import app

    ds = tmp_path / "ds"
    shutil.copytree(data[1], ds)
    runner = CliRunner()
    args = ["split", str(ds), "--name", "cv", "--folds", "3", "--window", str(T), "--rollout", str(L),
            "--stride", "2", "--materialize"]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    assert "fold 2/3" in r.output and "windows train" in r.output
    assert len(open_folds(ds / "splits" / "cv")) == 3
    r = runner.invoke(app, args)
    assert r.exit_code == 0 and "up to date" in r.output
    r = runner.invoke(app, [*args[:-1], "--tasks", "timing"])
    assert r.exit_code == 2 and "exists with other options" in r.output and "--force" in r.output
    r = runner.invoke(app, ["split", str(ds), "--name", "e", "--test", "P01"])
    assert r.exit_code == 2 and "participants P01, P02" in r.output
    r = runner.invoke(app, ["split", str(ds), "--name", "p", "--scheme", "paper", "--tasks", "rot,timing",
                            "--window", str(T)])
    assert r.exit_code == 0, r.output
    sp = open_split(ds / "splits" / "p")
    assert sp.manifest.scheme == "paper" and sp.manifest.options.tasks == ["rot", "timing"]
