"""Checkpoints: safetensors with a JSON header; refusal of other files and of other layouts,
before any training."""

from __future__ import annotations

import json
import pickle
import struct
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

from safetensors.torch import save_file  # noqa: E402

from hands_data.errors import CheckpointError, CheckpointLayoutError  # noqa: E402
from hands_data.models.checkpoint import (  # noqa: E402
    FORMAT,
    check_checkpoint,
    read_checkpoint,
    read_checkpoint_meta,
    write_checkpoint,
)
from hands_data.models.layout import FeatureLayout  # noqa: E402
from hands_data.models.sources import ArrayWindowSource  # noqa: E402
from hands_data.models.training import (  # noqa: E402
    EpochLog,
    RunSpec,
    build_timing,
    build_trajectory,
    train_timing,
    train_trajectory,
)

from .models_toy import JOINTS, layout, toy_config, toy_source  # noqa: E402

torch.set_num_threads(1)
SMOKE = toy_config()  # the old smoke sizes: a few epochs of every phase on toy takes


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, torch.Tensor]]:
    """A finished smoke trajectory run's checkpoint and its LC weights."""
    src = toy_source(2, n=40, rollout=SMOKE.svae.l)
    svae, lc = build_trajectory(src.layout, SMOKE, 0)
    ck = tmp_path_factory.mktemp("ck") / "traj.safetensors"
    train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, split_hash="abc123", checkpoint=ck,
                                            extra_tensors={"norm/robot/mean": torch.zeros(3)}))
    return ck, {k: v.clone() for k, v in lc.state_dict().items()}


def test_checkpoint_is_safetensors_with_a_json_header(trained) -> None:
    ck, lc_state = trained
    raw = ck.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    assert header["__metadata__"]["format"] == FORMAT
    meta = json.loads(header["__metadata__"]["meta"])
    assert meta["kind"] == "trajectory" and meta["split_hash"] == "abc123"
    assert meta["layout"] == {"joint_names": list(JOINTS), "J": 4, "D_h": 36, "T": 5}
    assert meta["config"] == SMOKE.model_dump(mode="json")
    assert meta["progress"] == {"stage": 2, "epoch": 4, "steps": meta["progress"]["steps"]}
    assert len(meta["log"]) == 10
    names = set(header) - {"__metadata__"}
    assert {"rng/run", "rng/torch", "extra/norm/robot/mean"} <= names
    assert any(k.startswith("model/svae/encoder.") for k in names) and any(k.startswith("optim/stage2/") for k in names)
    assert not any(k.startswith("optim/stage1/") for k in names)  # stage 1 is over
    ckpt = read_checkpoint(ck)
    for k, v in lc_state.items():
        assert torch.equal(ckpt.module_state("lc")[k], v)
    assert read_checkpoint_meta(ck)["kind"] == "trajectory"


class _Boom:
    """Unpickling this writes a marker file: proof that nothing is ever unpickled."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "unpickled!"))


def test_files_that_are_not_safetensors_are_refused(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    pkl = tmp_path / "model.pt"
    torch.save({"w": torch.zeros(2), "evil": _Boom(marker)}, pkl)
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps(_Boom(marker)))
    cases = {
        pkl: "not a safetensors file",
        plain: "not a safetensors file",
        tmp_path / "empty.safetensors": "shorter than its 8-byte header length",
        tmp_path / "text.safetensors": "not a safetensors file",
    }
    (tmp_path / "empty.safetensors").write_bytes(b"")
    (tmp_path / "text.safetensors").write_text("these are not the weights you are looking for")
    for path, message in cases.items():
        with pytest.raises(CheckpointError, match=message):
            read_checkpoint(path)
        with pytest.raises(CheckpointError, match=message):
            check_checkpoint(path, layout())
    assert not marker.exists()
    with pytest.raises(CheckpointError, match="cannot be read"):
        read_checkpoint(tmp_path / "missing.safetensors")


def test_foreign_or_damaged_safetensors_are_refused(tmp_path: Path, trained) -> None:
    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(3)}, str(foreign), metadata={"format": "pt"})
    with pytest.raises(CheckpointError, match=f"a safetensors file, but not a {FORMAT}"):
        read_checkpoint(foreign)
    ck, _ = trained
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(ck.read_bytes()[:-100])
    with pytest.raises(CheckpointError, match="damaged safetensors file"):
        read_checkpoint(cut)
    future = tmp_path / "future.safetensors"
    save_file({"w": torch.zeros(3)}, str(future), metadata={"format": FORMAT, "format_version": "9", "meta": "{}"})
    with pytest.raises(CheckpointError, match="format version '9', this version reads '1'"):
        read_checkpoint(future)


def test_layout_mismatch_is_refused(trained) -> None:
    ck, _ = trained
    assert check_checkpoint(ck, layout(), kind="trajectory", split_hash="abc123")["kind"] == "trajectory"
    with pytest.raises(CheckpointLayoutError, match="J 4 in the checkpoint, 29 here") as e:
        check_checkpoint(ck, FeatureLayout(tuple(f"j{i}" for i in range(29)), 5))
    assert e.value.differences == ("J 4 in the checkpoint, 29 here", "D_h 36 in the checkpoint, 261 here")
    with pytest.raises(CheckpointLayoutError, match="T 5 in the checkpoint, 25 here"):
        check_checkpoint(ck, layout(25))
    renamed = FeatureLayout(("Hips", "Spine", "Neck", "RightHand"), 5)
    with pytest.raises(CheckpointLayoutError, match=r"joint names differ \(2: 'Head' != 'Neck'\)"):
        check_checkpoint(ck, renamed)
    with pytest.raises(CheckpointLayoutError, match="split hash 'abc123' in the checkpoint, 'other' here"):
        check_checkpoint(ck, layout(), split_hash="other")
    with pytest.raises(CheckpointError, match="a 'trajectory' checkpoint, expected 'rot'"):
        check_checkpoint(ck, layout(), kind="rot")


def test_resume_refuses_a_misfit_before_any_training(tmp_path: Path, trained) -> None:
    ck, _ = trained
    src = toy_source(2, n=40, rollout=SMOKE.svae.l)
    epochs: list[EpochLog] = []
    svae, lc = build_trajectory(src.layout, SMOKE, 0)
    before = {k: v.clone() for k, v in lc.state_dict().items()}
    with pytest.raises(CheckpointLayoutError, match="split hash"):
        train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, checkpoint=ck, resume=True, split_hash="new"),
                         epochs.append)
    other = SMOKE.model_copy(update={"svae": SMOKE.svae.model_copy(update={"l": 2})})
    with pytest.raises(CheckpointError, match="written with another config"):
        train_trajectory(svae, lc, src, RunSpec(other, src.layout, checkpoint=ck, resume=True, split_hash="abc123"),
                         epochs.append)
    with pytest.raises(CheckpointError, match="written with seed 0, not 1"):
        train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, seed=1, checkpoint=ck, resume=True,
                                                split_hash="abc123"), epochs.append)
    timing = build_timing(src.layout, SMOKE, 0)
    with pytest.raises(CheckpointError, match="a 'trajectory' checkpoint, expected 'timing'"):
        windows = ArrayWindowSource(src.layout, {"human": torch.zeros(32, 5, 4, 9), "label": torch.zeros(32)})
        train_timing(timing, windows, RunSpec(SMOKE, src.layout, checkpoint=ck, resume=True), epochs.append)
    assert epochs == []
    assert all(torch.equal(v, before[k]) for k, v in lc.state_dict().items())


def test_write_is_atomic(tmp_path: Path) -> None:
    path = tmp_path / "m.safetensors"
    path.write_bytes(b"old")
    with pytest.raises(TypeError):
        write_checkpoint(path, {"m": torch.nn.Linear(2, 2)}, {"not json": object()})
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["m.safetensors"]


def test_resume_refuses_an_incomplete_training_state(tmp_path: Path, trained) -> None:
    ck, _ = trained
    full = read_checkpoint(ck)
    broken = tmp_path / "broken.safetensors"
    write_checkpoint(broken, {}, full.meta, tensors={k: v for k, v in full.tensors.items() if k != "rng/run"})
    src = toy_source(2, n=40, rollout=SMOKE.svae.l)
    svae, lc = build_trajectory(src.layout, SMOKE, 0)
    with pytest.raises(CheckpointError, match=r"incomplete training state in the checkpoint \(no rng/run\)"):
        train_trajectory(svae, lc, src, RunSpec(SMOKE, src.layout, checkpoint=str(broken), resume=True,
                                                split_hash="abc123"))
