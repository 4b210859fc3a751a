"""The config follows the split: ``common.T`` and ``svae.l`` are the split's window and rollout
unless a config sets them; ``--config smoke`` trains on a split made with ``hands-data split``'s
defaults; a config that sets a value the split does not fit is refused naming the file (or the
preset and ``--config``) and the key or split flag that fixes it."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

from typer.testing import CliRunner  # noqa: E402

from hands_data.cli import commands  # noqa: E402,F401
from hands_data.cli.app import app  # noqa: E402
from hands_data.errors import ModelConfigError  # noqa: E402
from hands_data.models.config import preset  # noqa: E402
from hands_data.models.data import check_split_for, config_for_split  # noqa: E402
from hands_data.models.run import check_run_inputs  # noqa: E402
from hands_data.split import make_split, open_split  # noqa: E402

from .conftest import SMALL_SESSION  # noqa: E402
from .train_data import ROLLOUT, WINDOW  # noqa: E402

pytestmark = pytest.mark.slow
runner = CliRunner()
torch.set_num_threads(1)


def _cli(*args: object):
    return runner.invoke(app, [str(a) for a in args])


def _flat(output: str) -> str:
    return " ".join(output.split())  # rich wraps long lines


@pytest.fixture(scope="module")
def ds(synthetic, tmp_path_factory) -> Path:
    return synthetic.dataset_copy(tmp_path_factory.mktemp("cfg-split") / "ds", SMALL_SESSION)


@pytest.fixture(scope="module")
def default_split(ds) -> Path:
    """A split with ``hands-data split``'s window, rollout and stride (T 25, l 10, stride 1), made
    by the CLI (one test couple: the dataset has two)."""
    r = _cli("split", ds, "--name", "main", "--test-couples", "1")
    assert r.exit_code == 0, r.output
    return ds / "splits" / "main"


@pytest.fixture(scope="module")
def small_split(ds) -> Path:
    return make_split(ds, "small", window=WINDOW, rollout=ROLLOUT, stride=3, test_couples=1, seed=0).path


def _options(split: Path) -> dict:
    return json.loads((split / "split.json").read_text())["options"]


def test_smoke_trains_on_a_split_made_with_the_defaults(default_split, tmp_path) -> None:
    out = tmp_path / "run"
    t0 = time.process_time()
    r = _cli("train-reference", "all", "--split", default_split, "--config", "smoke", "--out", out)
    cpu = time.process_time() - t0
    assert r.exit_code == 0, r.output
    print(f"train-reference all --config smoke on a T 25 split: {cpu:.1f} s of CPU")
    o = _options(default_split)
    cfg = json.loads((out / "config.json").read_text())
    assert (cfg["common"]["T"], cfg["svae"]["l"]) == (o["window"], o["rollout"]) == (25, 10)
    assert json.loads((out / "run.json").read_text())["T"] == o["window"]
    said = _flat(r.output)
    assert "Config: smoke (preset)" in said and "not a reproduction of the paper's" in said
    assert "SVAE 1/140" in said and "timing 5/500" in said
    e = _cli("evaluate", out)
    assert e.exit_code == 0, e.output
    assert "Config: smoke (preset)" in _flat(e.output)


def test_the_window_and_rollout_come_from_each_split(default_split, small_split) -> None:
    for split in (default_split, small_split):
        o = _options(split)
        for name in ("smoke", "paper"):
            inputs = check_run_inputs("all", split, name)
            assert (inputs.config.common.T, inputs.config.svae.l) == (o["window"], o["rollout"])
    # a config that sets l below the split's rollout keeps it
    short = preset("smoke").model_copy(update={"svae": preset("smoke").svae.model_copy(update={"l": 2})})
    assert config_for_split(open_split(small_split), short).svae.l == 2


def test_a_file_that_sets_another_window_names_itself_and_the_fix(default_split, tmp_path) -> None:
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"preset": "smoke", "common": {"T": 5}}))
    out = tmp_path / "r"
    r = _cli("train-reference", "rot", "--split", default_split, "--config", cfg, "--out", out)
    said = _flat(r.output)
    assert r.exit_code == 2 and not out.exists()
    assert f"{cfg}, key common.T" in said and "<input>" not in said
    assert f"set common.T: 25 in {cfg}" in said and "make the split with --window 5" in said


def test_a_file_that_sets_a_longer_rollout_names_itself_and_the_fix(default_split, tmp_path) -> None:
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"preset": "smoke", "svae": {"l": 12}}))
    r = _cli("train-reference", "trajectory", "--split", default_split, "--config", cfg, "--out", tmp_path / "r")
    said = _flat(r.output)
    assert r.exit_code == 2 and f"{cfg}, key svae.l" in said
    assert f"set svae.l: 10 in {cfg} or less" in said and "--rollout 12" in said
    # the rollout bounds the trajectory task only
    assert _cli("train-reference", "timing", "--split", default_split, "--config", cfg,
                "--out", tmp_path / "t").exit_code == 0


def test_a_preset_that_does_not_fit_names_the_preset_and_config(ds, tmp_path) -> None:
    every = make_split(ds, "all-joints", root=tmp_path, window=WINDOW, rollout=ROLLOUT, stride=3, test_couples=1,
                       joints="all", tasks="timing", seed=0).path
    r = _cli("train-reference", "timing", "--split", every, "--config", "smoke", "--out", tmp_path / "r")
    said = _flat(r.output)
    assert r.exit_code == 2 and "<input>" not in said and f"{every}, key common.joints" in said
    assert "the smoke preset (--config smoke)" in said and "--joints body" in said
    assert "`preset: smoke` and `common.joints: all`" in said
    with pytest.raises(ModelConfigError) as e:
        check_split_for(open_split(every), "timing", preset("smoke"))
    assert e.value.key == "common.joints" and e.value.path == every


def test_resume_compares_the_resolved_configs(small_split, tmp_path) -> None:
    out = tmp_path / "run"
    assert _cli("train-reference", "timing", "--split", small_split, "--config", "smoke", "--out", out).exit_code == 0
    # a file that spells out what the split gave the preset is the same config
    same = tmp_path / "same.json"
    same.write_text(json.dumps({"preset": "smoke", "common": {"T": WINDOW}, "svae": {"l": ROLLOUT}}))
    r = _cli("train-reference", "timing", "--split", small_split, "--config", same, "--out", out, "--resume")
    assert r.exit_code == 0, r.output
    assert json.loads((out / "run.json").read_text())["config_source"] == {"kind": "file", "name": str(same)}
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"preset": "smoke", "svae": {"l": ROLLOUT - 1}}))
    r = _cli("train-reference", "timing", "--split", small_split, "--config", other, "--out", out, "--resume")
    assert r.exit_code == 2 and "another configuration" in r.output
