"""``hands-data export-lerobot`` on a small synthetic session: the v3.0 structure (checked by an
independent validator, no LeRobot needed), the action against the converted dataset, the state,
handover states and tasks against ``truth.json`` and a naive recomputation, train-only
statistics, file closing, and bad input."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data.domain.records import activity_by_id
from hands_data.errors import (
    ExportError,
    MissingJointsError,
    OutputExistsError,
    SplitError,
    SplitMismatchError,
)
from hands_data.kinematics import unitquat_to_rotmat
from hands_data.lerobot import export_lerobot
from hands_data.pipeline.conversion import convert
from hands_data.split import make_split, open_split
from hands_data.store.dataset import open_dataset
from tests.lerobot_validator import recompute_stats, validate

from .conftest import SMALL_SESSION

ARM = ("RightShoulder", "RightArm", "RightForeArm", "RightHand")


@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory) -> tuple[Path, Path]:
    """(session, dataset) of 3 couples x 2 role orders x 2 activities (``SMALL_SESSION``), with
    the split ``s`` (couple scheme, seed 1) in the dataset's ``splits/`` (of a copy)."""
    root = tmp_path_factory.mktemp("lerobot")
    ds = synthetic.dataset_copy(root / "ds", SMALL_SESSION, pairings=6)
    make_split(ds, "s", window=6, rollout=3, tasks=["timing"], seed=1)
    return synthetic.session(SMALL_SESSION, pairings=6), ds


@pytest.fixture(scope="module")
def exported(data, tmp_path_factory) -> Path:
    """The export with the split ``s`` and the default options."""
    out = tmp_path_factory.mktemp("exports") / "lr"
    export_lerobot(data[1], out, split="s")
    return out


@pytest.fixture(scope="module")
def other(synthetic, tmp_path_factory) -> Path:
    """Another dataset (2 couples x 1 activity) whose primary in one take has no
    ``LeftHandPinky3`` (renamed in the BVH), with its own split ``o``."""
    root = tmp_path_factory.mktemp("other")
    session = synthetic.session_copy(root / "session", SMALL_SESSION, activities=1)
    bvh = session / "P01-P02" / "mount-mic" / "primary.bvh"
    bvh.write_text(bvh.read_text().replace("JOINT LeftHandPinky3\n", "JOINT LeftHandPinkyX\n"))
    report = convert(session, root / "ds", workers=1)
    assert report.ok, report.failed
    make_split(root / "ds", "o", window=6, rollout=3, tasks=["timing"], test_couples=1)
    return root / "ds"


def _truth(session: Path, take_id: str) -> dict:
    pair, act = take_id.split("_", 1)
    return json.loads((session / pair / act / "truth.json").read_text())


def _actors(ds, take_id: str) -> dict[str, str]:
    take = next(e.take for e in ds.manifest.takes if e.take.take_id == take_id)
    return {a.role: a.name for a in take.actors}


def _episodes(root: Path):
    return pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pandas()


def _arrays(root: Path) -> dict[str, np.ndarray]:
    t = pq.read_table(sorted((root / "data").glob("*/*.parquet")))
    out = {}
    for name in t.column_names:
        col = t.column(name).combine_chunks()
        out[name] = (col.values.to_numpy().reshape(len(col), -1) if hasattr(col, "values") else col.to_numpy())
    return out


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# --- structure ------------------------------------------------------------------------------
def test_structure_with_a_split(data, exported) -> None:
    _, dspath = data
    v = validate(exported)
    info, eps = v["info"], v["episodes"]
    sp = open_split(dspath / "splits" / "s")
    train = [t.take_id for t in sp.manifest.train.takes]
    test = [t.take_id for t in sp.manifest.test.takes]
    assert list(eps["take_id"]) == train + test
    assert info["splits"] == {"train": f"0:{len(train)}", "test": f"{len(train)}:{len(train) + len(test)}"}
    assert list(eps["split"]) == ["train"] * len(train) + ["test"] * len(test)
    assert info["fps"] == 25 and info["codebase_version"] == "v3.0"
    ds = open_dataset(dspath)
    takes = ds.takes().set_index("take_id")
    assert list(eps["length"]) == [int(takes.loc[t, "n_frames"]) - 1 for t in train + test]
    hd = info["hands_data"]
    assert hd["split"]["name"] == "s"
    assert hd["split"]["manifest_sha256"] == hashlib.sha256((sp.path / "split.json").read_bytes()).hexdigest()
    assert hd["dataset"]["manifest_sha256"] == hashlib.sha256((dspath / "dataset.json").read_bytes()).hexdigest()
    assert hd["stats"]["episodes"] == "train" and hd["stats"]["episode_range"] == info["splits"]["train"]
    assert hd["split"]["test_participants"] == sp.manifest.test.participants
    names = info["features"]["observation.state"]["names"]
    assert names[:3] == ["primary.Hips.position.x", "primary.Hips.position.y", "primary.Hips.position.z"]
    assert names[-3:] == ["robot.RightHand.position.x", "robot.RightHand.position.y", "robot.RightHand.position.z"]
    assert len(names) == 29 * 3 + 4 * 3
    assert info["features"]["action"]["names"] == [f"robot.RightHand.next_position.{a}" for a in "xyz"]
    assert info["features"]["observation.handover_state"]["names"] == ["idle", "handing_in", "taking_away"]
    assert "hands_data" not in json.dumps(info["features"])  # LeRobot's part is plain
    assert (exported / "README.md").read_text().startswith("---\nlicense: other\ntask_categories:\n- robotics\n")
    mode = (exported / "meta" / "info.json").stat().st_mode & 0o777
    assert mode == 0o666 & ~_umask()
    assert exported.stat().st_mode & 0o777 == 0o777 & ~_umask()


def test_info_and_stats_follow_their_json_schemas(exported) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schemas = Path(__file__).resolve().parents[1] / "schemas"
    for name, schema in (("info.json", "lerobot_info"), ("stats.json", "lerobot_stats")):
        doc = json.loads((exported / "meta" / name).read_text())
        jsonschema.validate(doc, json.loads((schemas / f"{schema}.schema.json").read_text()))
    bad = json.loads((exported / "meta/stats.json").read_text())
    bad["action"]["count"] = [1, 2]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, json.loads((schemas / "lerobot_stats.schema.json").read_text()))


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def test_stats_are_from_the_training_episodes_only(exported) -> None:
    v = validate(exported)  # recomputes over splits["train"] and compares
    info, table = v["info"], v["table"]
    n_train = int(info["splits"]["train"].split(":")[1])
    stats = json.loads((exported / "meta/stats.json").read_text())
    every = recompute_stats(table, info["features"], range(0, info["total_episodes"]))
    assert stats["observation.state"]["count"] == [int(v["episodes"]["length"][:n_train].sum())]
    assert not np.allclose(stats["observation.state"]["mean"], every["observation.state"]["mean"])
    assert not np.allclose(stats["action"]["q50"], every["action"]["q50"])
    with pytest.raises(AssertionError, match="differ from the recomputation"):
        validate(exported, stats_range=(0, info["total_episodes"]))


def test_episode_stats_are_each_episodes(exported) -> None:
    v = validate(exported)
    eps, table = v["episodes"], v["table"]
    for i in (0, len(eps) - 1):
        want = recompute_stats(table, v["info"]["features"], range(i, i + 1))
        for name in ("observation.state", "action", "index"):
            for k in ("min", "max", "mean", "std", "count", "q50"):
                assert np.allclose(eps[f"stats/{name}/{k}"].iloc[i], want[name][k], rtol=1e-9, atol=1e-12)


def test_without_a_split_stats_pool_every_episode_with_a_note(data, tmp_path) -> None:
    _, dspath = data
    made = export_lerobot(dspath, tmp_path / "lr")
    v = validate(made.path, stats_range=(0, made.episodes))
    info = v["info"]
    assert info["splits"] == {"train": f"0:{made.episodes}"}
    assert list(v["episodes"]["take_id"]) == list(open_dataset(dspath).takes()["take_id"])
    hd = info["hands_data"]
    assert hd["split"] is None and hd["stats"]["episodes"] == "all"
    assert "no split was given" in hd["stats"]["note"] and hd["notes"] == [hd["stats"]["note"]]
    assert "no split was given" in (made.path / "README.md").read_text()
    assert v["episodes"]["split"].isna().all()


# --- content against the converted dataset and truth.json -----------------------------------
def test_action_is_the_robots_right_hand_at_the_next_frame(data, exported) -> None:
    _, dspath = data
    ds = open_dataset(dspath)
    a = _arrays(exported)
    eps = _episodes(exported)
    for _, ep in eps.iterrows():
        take = ep["take_id"]
        who = _actors(ds, take)
        rows = slice(int(ep["dataset_from_index"]), int(ep["dataset_to_index"]))
        robot = ds.frames(take=take, actor=who["robot"], joints=list(ARM))
        hand = robot[[("RightHand", ax) for ax in "xyz"]].to_numpy()
        n = len(hand) - 1
        assert ep["length"] == n
        np.testing.assert_array_equal(a["action"][rows], hand[1:])  # action[t] = hand[t + 1]
        arm = np.stack([robot[[(j, ax) for ax in "xyz"]].to_numpy() for j in ARM], axis=1)[:n]
        np.testing.assert_array_equal(a["observation.state"][rows][:, -12:], arm.reshape(n, 12))
        prim = ds.frames(take=take, actor=who["primary"], joints=["Hips", "RightHand"])
        np.testing.assert_array_equal(a["observation.state"][rows][:, :3],
                                      prim[[("Hips", ax) for ax in "xyz"]].to_numpy()[:n])
        np.testing.assert_array_equal(a["frame_index"][rows], np.arange(n))


def test_handover_state_and_tasks_follow_truth(data, exported) -> None:
    session, dspath = data
    ds = open_dataset(dspath)
    takes = ds.takes().set_index("take_id")
    a = _arrays(exported)
    texts = list(pq.read_table(exported / "meta/tasks.parquet").to_pandas().index)
    eps = _episodes(exported)
    for _, ep in eps.iterrows():
        truth = _truth(session, ep["take_id"])
        segs = sorted(truth["segments"], key=lambda s: s["start_frame"])
        n = int(ep["length"])
        rows = slice(int(ep["dataset_from_index"]), int(ep["dataset_to_index"]))
        activity = activity_by_id(truth["activity_id"]).name
        assert activity == takes.loc[ep["take_id"], "activity"]
        state = np.zeros(n, dtype=int)
        want_tasks = []
        for f in range(n):
            kind = None
            for s in segs:  # naive: the first segment that has not ended before f
                if f <= s["end_frame"]:
                    kind = s["kind"]
                    break
            kind = kind or segs[-1]["kind"]
            want_tasks.append(f"{activity}: {kind}")
            for s in segs:
                if s["start_frame"] <= f <= s["end_frame"]:
                    state[f] = 1 if s["kind"] == "hand-over" else 2
        np.testing.assert_array_equal(a["observation.handover_state"][rows], np.eye(3, dtype=np.float32)[state])
        assert [texts[i] for i in a["task_index"][rows]] == want_tasks
        assert list(ep["tasks"]) == list(dict.fromkeys(want_tasks))


def test_rot6d_state_is_the_first_two_columns_of_the_global_rotation(data, tmp_path) -> None:
    _, dspath = data
    joints = ["Hips", "Spine2", "LeftForeArm", "RightHand"]
    made = export_lerobot(dspath, tmp_path / "lr", joints=joints, state="rot6d,positions", action="delta")
    v = validate(made.path, stats_range=(0, made.episodes))
    names = v["info"]["features"]["observation.state"]["names"]
    assert names[:9] == ["primary.Hips.position.x", "primary.Hips.position.y", "primary.Hips.position.z",
                         *(f"primary.Hips.rot6d.{c}" for c in ("r00", "r10", "r20", "r01", "r11", "r21"))]
    assert len(names) == 9 * len(joints) and v["info"]["hands_data"]["state"]["rot6d_layout"] == "cols01_colmajor"
    assert v["info"]["features"]["action"]["names"] == [f"robot.RightHand.next_displacement.{a}" for a in "xyz"]
    ds = open_dataset(dspath)
    a = _arrays(made.path)
    ep = _episodes(made.path).iloc[1]
    take = ep["take_id"]
    who = _actors(ds, take)
    sk = ds.skeleton(take, who["primary"])
    quats = ds.rotations(take, who["primary"]).astype(np.float64)
    rows = slice(int(ep["dataset_from_index"]), int(ep["dataset_to_index"]))
    state = a["observation.state"][rows].reshape(-1, len(joints), 9)
    for f in (0, 7, int(ep["length"]) - 1):
        for k, name in enumerate(joints):  # naive: multiply the local matrices up the chain
            j = sk.joint_names.index(name)
            r = np.eye(3)
            while j >= 0:
                r = unitquat_to_rotmat(quats[f, j]) @ r
                j = sk.joints[j].parent
            np.testing.assert_allclose(state[f, k, 3:6], r[:, 0], atol=2e-6)
            np.testing.assert_allclose(state[f, k, 6:9], r[:, 1], atol=2e-6)
    hand = ds.frames(take=take, actor=who["robot"], joints=["RightHand"])[[("RightHand", ax) for ax in "xyz"]]
    hand = hand.to_numpy().astype(np.float64)
    np.testing.assert_allclose(a["action"][rows], (hand[1:] - hand[:-1]).astype(np.float32), rtol=0, atol=0)


def test_data_files_are_closed_at_the_size_and_chunks_roll_over(data, tmp_path) -> None:
    _, dspath = data
    made = export_lerobot(dspath, tmp_path / "lr", split="s", data_files_size_in_mb=0.15, chunks_size=2)
    v = validate(made.path)  # whole episodes, in order, closed when the next episode would pass the size
    assert len(made.data_files) >= 4
    assert made.data_files[:3] == ["data/chunk-000/file-000.parquet", "data/chunk-000/file-001.parquet",
                                   "data/chunk-001/file-000.parquet"]
    assert v["files"] == made.data_files
    assert v["info"]["data_files_size_in_mb"] == 0.15 and v["info"]["chunks_size"] == 2
    one = export_lerobot(dspath, tmp_path / "lr1", split="s")
    assert one.data_files == ["data/chunk-000/file-000.parquet"]  # the default 100 MiB holds it all
    for name in ("observation.state", "action", "index"):  # the same frames, however they are filed
        np.testing.assert_array_equal(_arrays(made.path)[name], _arrays(one.path)[name])


def test_the_card_is_read_by_hugging_face_datasets(exported) -> None:
    datasets = pytest.importorskip("datasets")
    info = json.loads((exported / "meta/info.json").read_text())
    ds = datasets.load_dataset(str(exported), split="train", cache_dir=str(exported.parent / "hf-cache"))
    assert ds.num_rows == info["total_frames"]
    assert list(ds.column_names) == list(info["features"])
    assert len(ds[0]["observation.state"]) == info["features"]["observation.state"]["shape"][0]


# --- bad input ------------------------------------------------------------------------------
def test_missing_joints_are_a_clear_error_and_nothing_is_written(other, tmp_path) -> None:
    out = tmp_path / "lr"
    with pytest.raises(MissingJointsError, match=r"take P01-P02_mount-mic.*has no joint LeftHandPinky3") as e:
        export_lerobot(other, out, joints="all")
    assert e.value.take == "P01-P02_mount-mic" and e.value.missing == ("LeftHandPinky3",)
    assert _listing(tmp_path) == []
    export_lerobot(other, out, joints="body")  # the body joints are all there
    validate(out, stats_range=(0, 4))


def test_a_split_of_another_dataset_is_refused(data, other, tmp_path) -> None:
    _, dspath = data
    out = tmp_path / "lr"
    with pytest.raises(SplitMismatchError, match="belongs to another dataset") as e:
        export_lerobot(dspath, out, split=other / "splits" / "o")
    assert e.value.dataset == dspath
    changed = tmp_path / "changed"
    shutil.copytree(dspath, changed, ignore=shutil.ignore_patterns("frames"))
    (changed / "dataset.json").write_text((changed / "dataset.json").read_text() + "\n")
    with pytest.raises(SplitMismatchError, match="sha256"):
        export_lerobot(changed, out, split="s")
    assert _listing(tmp_path) == ["changed"]
    with pytest.raises(SplitError, match="no split 'nope'"):
        export_lerobot(dspath, out, split="nope")


def test_a_fold_is_named_by_its_folder(data, tmp_path) -> None:
    _, dspath = data
    made = make_split(dspath, "cv", folds=3, window=6, rollout=3, tasks=["timing"])
    with pytest.raises(SplitError, match="holds 3 folds"):
        export_lerobot(dspath, tmp_path / "lr", split="cv")
    lr = export_lerobot(dspath, tmp_path / "lr", split="cv/fold-1")
    info = validate(lr.path)["info"]
    assert info["hands_data"]["split"]["fold"] == 1 and info["hands_data"]["split"]["name"] == "cv"
    test = made.manifests[1].test
    assert info["splits"]["test"] == f"{info['total_episodes'] - len(test.takes)}:{info['total_episodes']}"
    assert export_lerobot(dspath, tmp_path / "lr2", split=made.splits[2]).info.hands_data.split.fold == 2


def test_an_existing_output_is_replaced_only_when_asked(data, tmp_path) -> None:
    _, dspath = data
    out = tmp_path / "lr"
    export_lerobot(dspath, out, split="s", state="positions")
    before = (out / "meta/info.json").read_bytes()
    with pytest.raises(OutputExistsError, match="holds a LeRobot export already") as e:
        export_lerobot(dspath, out, split="s")
    assert e.value.remedy == "force"
    assert (out / "meta/info.json").read_bytes() == before
    export_lerobot(dspath, out, split="s", force=True)
    assert (out / "meta/info.json").read_bytes() != before
    validate(out)
    assert _listing(tmp_path) == ["lr"]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(OutputExistsError, match="hands-data did not make") as e:
        export_lerobot(dspath, mine, force=True)
    assert e.value.remedy is None and (mine / "notes.txt").read_text() == "keep me"
    with pytest.raises(OutputExistsError, match="is the converted dataset"):
        export_lerobot(dspath, dspath, force=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    export_lerobot(dspath, empty, split="s")
    validate(empty)


def test_a_failure_leaves_nothing_half_written(data, tmp_path, monkeypatch) -> None:
    import hands_data.lerobot.export as mod

    _, dspath = data
    out = tmp_path / "lr"
    export_lerobot(dspath, out, split="s")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    real = mod._read_episode
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk on fire")
        return real(*args, **kwargs)

    monkeypatch.setattr(mod, "_read_episode", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        export_lerobot(dspath, out, split="s", state="positions,rot6d", force=True)
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    calls.clear()
    with pytest.raises(RuntimeError, match="disk on fire"):
        export_lerobot(dspath, tmp_path / "new", split="s")
    assert _listing(tmp_path) == ["lr"]


def test_bad_options_are_export_errors(data, tmp_path) -> None:
    _, dspath = data
    with pytest.raises(ExportError, match="state parts must be"):
        export_lerobot(dspath, tmp_path / "lr", state="positions,velocity")
    with pytest.raises(ExportError, match="action must be one of position, delta"):
        export_lerobot(dspath, tmp_path / "lr", action="torque")
    with pytest.raises(SplitError, match="unknown joint 'Tail'"):
        (tmp_path / "joints.txt").write_text("Hips\nTail\n")
        export_lerobot(dspath, tmp_path / "lr", joints=tmp_path / "joints.txt")
    assert _listing(tmp_path) == ["joints.txt"]


# --- CLI ------------------------------------------------------------------------------------
def test_cli(data, tmp_path) -> None:
    from hands_data.cli.app import app
    from hands_data.cli.commands import lerobot_cmd  # noqa: F401  (registers the command)

    _, dspath = data
    out = tmp_path / "lr"
    runner = CliRunner()
    r = runner.invoke(app, ["export-lerobot", str(dspath), "--out", str(out), "--split", "s",
                            "--state", "positions,rot6d,robot-arm", "--joints", "all"])
    assert r.exit_code == 0, r.output
    assert "episodes" in r.output and "'test'" in r.output
    info = validate(out)["info"]
    assert len(info["features"]["observation.state"]["names"]) == 69 * 9 + 12
    r = runner.invoke(app, ["export-lerobot", str(dspath), "--out", str(out)])
    assert r.exit_code == 2 and "--force" in r.output
    r = runner.invoke(app, ["export-lerobot", str(dspath), "--out", str(out), "--force"])
    assert r.exit_code == 0 and "no split was given" in r.output


def test_quantiles_are_numpys_linear_quantiles() -> None:
    from hands_data.lerobot.format import QUANTILES
    from hands_data.lerobot.stats import feature_stats

    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 101):
        for dtype in (np.float32, np.int64):
            x = (rng.normal(size=(n, 40)) * 50).astype(dtype)
            s = feature_stats([x[: n // 2], x[n // 2:]])  # pooled from two episodes
            want = np.quantile(x.astype(np.float64), QUANTILES, axis=0)
            for k, key in enumerate(("q01", "q10", "q50", "q90", "q99")):
                np.testing.assert_allclose(s[key], want[k], rtol=1e-13, atol=0)
            np.testing.assert_allclose(s["std"], x.astype(np.float64).std(axis=0), rtol=1e-12, atol=1e-12)
            assert s["count"] == [n]


def test_a_split_with_a_take_on_both_sides_is_refused(data, tmp_path) -> None:
    """The export's statistics come from the training episodes only: a split.json edited to put
    a training take on the test side too is refused before anything is written."""
    from hands_data.errors import SplitLeakageError

    sp = tmp_path / "leaky"
    shutil.copytree(data[1] / "splits" / "s", sp)
    m = json.loads((sp / "split.json").read_text())
    m["test"]["takes"].append(m["train"]["takes"][0])
    (sp / "split.json").write_text(json.dumps(m))
    with pytest.raises(SplitLeakageError):
        export_lerobot(data[1], tmp_path / "lr", split=sp)
    assert not (tmp_path / "lr").exists()
