"""``hands-data train-reference`` and ``evaluate`` end to end on a small synthetic split: the
smoke run writes every file and every table; a run killed with SIGKILL mid-training and
resumed ends with the same weights, log and metrics as an uninterrupted run with the same seed;
bad input is refused before training; the CLI and the schemas work without torch."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from hands_data.cli import commands  # noqa: E402,F401
from hands_data.cli.app import app  # noqa: E402
from hands_data.models.checkpoint import read_checkpoint, read_checkpoint_meta  # noqa: E402
from hands_data.models.config import config_json, preset, with_split_keys  # noqa: E402
from hands_data.split import make_split  # noqa: E402
from hands_data.store.run_folder import Metrics, RunManifest, json_schemas  # noqa: E402

from .conftest import SMALL_SESSION  # noqa: E402
from .train_data import ROLLOUT, WINDOW  # noqa: E402

torch.set_num_threads(1)
pytestmark = pytest.mark.slow
runner = CliRunner()
SMOKE_EPOCHS = {"trajectory": 3, "rot": 3, "timing": 5}  # SVAE 1 + LC 2 epochs; ROT; timing


@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory) -> tuple[Path, Path]:
    """(dataset, split): a copy of ``SMALL_SESSION`` converted (2 couples x 2 role orders x 2
    activities), T = 5, l = 3, stride 3."""
    ds = synthetic.dataset_copy(tmp_path_factory.mktemp("train-cli") / "ds", SMALL_SESSION)
    made = make_split(ds, "smoke", window=WINDOW, rollout=ROLLOUT, stride=3, test_couples=1, materialize=True, seed=0)
    return ds, made.path


def _cli(*args: str) -> object:
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory) -> Path:
    """An uninterrupted smoke run of all three models, evaluated."""
    _, split = data
    out = tmp_path_factory.mktemp("runs") / "ref"
    t0 = time.perf_counter()
    r = _cli("train-reference", "all", "--split", split, "--config", "smoke", "--out", out)
    assert r.exit_code == 0, r.output
    e = _cli("evaluate", out)
    assert e.exit_code == 0, e.output
    print(f"smoke train + evaluate: {time.perf_counter() - t0:.1f} s")
    return out


def _weights(run: Path) -> dict[str, dict[str, torch.Tensor]]:
    out = {}
    for task in SMOKE_EPOCHS:
        ck = read_checkpoint(run / f"{task}.safetensors")
        out[task] = {k: v for k, v in ck.tensors.items() if not k.startswith("extra/")}
    return out


def test_smoke_run_writes_every_file(data, reference) -> None:
    _, split = data
    run = reference
    assert (run / "config.json").read_text().strip() == config_json(
        with_split_keys(preset("smoke"), window=WINDOW, rollout=ROLLOUT))  # T and l resolved from the split
    man = RunManifest.model_validate_json((run / "run.json").read_text())
    assert man.tasks == ["trajectory", "rot", "timing"] and man.T == WINDOW and len(man.joints) == 29
    assert man.split.sha256 and Path(man.split.path) == split.resolve()
    for task, n in SMOKE_EPOCHS.items():
        meta = read_checkpoint_meta(run / f"{task}.safetensors")
        assert meta["kind"] == task and len(meta["log"]) == n
        # the safetensors layout, not a pickle: a little-endian u64 header length (whose first
        # byte may be 0x80 like a pickle's: 6016 is 0x1780), then that many bytes of JSON
        raw = (run / f"{task}.safetensors").read_bytes()
        n = int.from_bytes(raw[:8], "little")
        assert 8 + n <= len(raw) and "__metadata__" in json.loads(raw[8 : 8 + n])
    log = pd.read_csv(run / "log.csv")
    assert len(log) == sum(SMOKE_EPOCHS.values())
    assert log.groupby("task").size().to_dict() == SMOKE_EPOCHS
    assert set(log["model"]) == {"svae", "lc", "rot", "timing"} and log["loss"].notna().all()
    try:
        import matplotlib  # noqa: F401

        assert (run / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    except ImportError:
        assert not (run / "loss.png").exists()


def test_evaluation_writes_every_table(data, reference) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    run = reference
    raw = json.loads((run / "metrics.json").read_text())
    jsonschema.validate(raw, json.loads(json_schemas()["run_metrics.schema.json"]))
    m = Metrics.model_validate(raw)
    acts = {"mount-mic", "sunscreen-face"}
    t = m.trajectory
    assert t is not None and t.n_events > 0 and t.n_frames > 0
    assert set(t.non_ar) == {"lc_mean", "posterior_mean", "zero", "copy_last", "const_vel"}
    assert set(t.ar) == {"lc_mean", "posterior_mean", "zero", "hold", "kalman"}
    for block in [*t.non_ar.values(), *t.ar.values()]:
        assert set(block.mae_cm.per_activity) == acts and block.mae_cm.overall_micro > 0
        assert sum(block.mae_cm.n.values()) == t.n_frames
    assert "dataset" in t.kalman.palm_source
    # the hold baseline never moves: its error is the distance from the onset position
    r = m.rot
    assert r is not None and r.n_windows > 0 and set(r.model.mae_cm.per_activity) == acts
    assert r.train_mean.mae_cm.overall_micro > 0 and set(r.at_onset) == {"model", "train_mean"}
    tm = m.timing
    assert tm is not None and tm.model.overall_micro.n_events == t.n_events + t.n_events_skipped
    assert tm.majority_class in (0, 1) and set(tm.model.per_activity) == acts
    assert tm.model.overall_micro.event_acc_kn.endswith("%)")
    assert set(m.importance) == {"trajectory", "rot", "timing"}
    for ji in m.importance.values():
        assert sorted(ji.position.rank) == sorted(ji.joints) == sorted(ji.rotation.rank)
        assert all(s >= 0 for s in ji.position.score) and max(ji.position.score) > 0
    assert all(p.complete for p in m.progress.values())
    report = (run / "report.md").read_text()
    for heading in ("## Trajectory", "### Non-autoregressive", "### Autoregressive", "## Region of transfer",
                    "## Handover timing", "## Joint importance"):
        assert heading in report
    for col in ("copy-last", "const-vel", "hold", "Kalman baseline", "train mean", "majority", "*paper*"):
        assert col in report
    assert "2.1-2.71 cm" in report and "10.42-23.85 cm" in report and "4.02-8.04 cm" in report and "84.4 %" in report


def test_evaluate_matches_an_independent_copy_last(data, reference) -> None:
    """copy-last over the event frames, recomputed from the dataset's own tables."""
    from hands_data.split import open_split
    from hands_data.store.dataset import open_dataset

    ds_path, split = data
    sp = open_split(split)
    ds = open_dataset(ds_path)
    ev = sp.events("test")
    ev = ev[ev["t_on"] >= WINDOW]
    errs = []
    for e in ev.itertuples():
        rec = next(x.take for x in ds.manifest.takes if x.take.take_id == e.take_id)
        robot = next(a.name for a in rec.actors if a.role == "robot")
        names = ds.skeleton(e.take_id, robot).joint_names
        ee = ds.positions(e.take_id, robot)[:, names.index("RightHand")].astype(np.float64)
        f = np.arange(e.t_on, e.t_end)
        errs.append(100 * np.linalg.norm(ee[f] - ee[f - 1], axis=1))
    m = Metrics.model_validate_json((reference / "metrics.json").read_text())
    assert m.trajectory is not None
    assert m.trajectory.non_ar["copy_last"].mae_cm.overall_micro == pytest.approx(np.concatenate(errs).mean(), rel=1e-5)


def test_resume_after_sigkill_equals_an_uninterrupted_run(data, reference, tmp_path) -> None:
    _, split = data
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    cmd = [sys.executable, "-c", "from hands_data.cli.main import main; main()",
           "train-reference", "all", "--split", str(split), "--config", "smoke", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = out / "log.csv"
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if log.exists() and len(log.read_text().splitlines()) >= 2:  # header + 1 epoch
                break
            time.sleep(0.02)
        assert proc.poll() is None, "training ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    meta = read_checkpoint_meta(out / "trajectory.safetensors")
    killed_at = len(meta["log"])
    assert 1 <= killed_at < SMOKE_EPOCHS["trajectory"]  # killed mid-training
    assert not (out / "rot.safetensors").exists()

    r = _cli("train-reference", "all", "--split", split, "--config", "smoke", "--out", out)
    assert r.exit_code == 2 and "--resume" in r.output  # an existing run is never replaced unasked
    r = _cli("train-reference", "all", "--split", split, "--config", "smoke", "--out", out, "--resume")
    assert r.exit_code == 0, r.output
    want, got = _weights(reference), _weights(out)
    for task in SMOKE_EPOCHS:
        assert want[task].keys() == got[task].keys()
        for k in want[task]:
            if k.startswith("model/"):
                assert torch.equal(want[task][k], got[task][k]), (task, k)
    cols = ["task", "model", "stage", "epoch", "lr", "beta", "p", "loss", "rec", "kl", "steps"]
    pd.testing.assert_frame_equal(pd.read_csv(out / "log.csv")[cols], pd.read_csv(reference / "log.csv")[cols])
    # the same seed on the CPU: the same metrics, to the last digit
    assert _cli("evaluate", out).exit_code == 0
    a = json.loads((out / "metrics.json").read_text())
    b = json.loads((reference / "metrics.json").read_text())
    assert a == b


def test_bad_input_is_refused_before_training(data, reference, tmp_path) -> None:
    ds, split = data
    only = make_split(ds, "timing-only", root=tmp_path, window=WINDOW, rollout=ROLLOUT, test_couples=1,
                      tasks="timing", materialize=True).path  # outside its dataset: its arrays travel with it
    out = tmp_path / "r"
    r = _cli("train-reference", "all", "--split", only, "--config", "smoke", "--out", out)
    assert r.exit_code == 2 and "no trajectory windows" in r.output and str(only) in r.output.replace("\n", "")
    assert not out.exists()
    cfg = tmp_path / "bad.json"
    cfg.write_text(json.dumps({"preset": "smoke", "svae": {"epochz": 3}}))
    r = _cli("train-reference", "rot", "--split", split, "--config", cfg, "--out", out)
    assert r.exit_code == 2 and "svae.epochz" in r.output and "unknown key" in r.output
    assert not out.exists()
    t25 = tmp_path / "t25.json"  # a config that sets T, against a split of another window
    t25.write_text(json.dumps({"preset": "smoke", "common": {"T": 25}}))
    r = _cli("train-reference", "rot", "--split", split, "--config", t25, "--out", out)
    assert r.exit_code == 2 and "common.T" in r.output and "t25.json" in r.output.replace("\n", "")
    r = _cli("train-reference", "rot", "--split", split, "--out", out, "--device", "cuda:7")
    if not torch.cuda.is_available():
        assert r.exit_code == 2 and "CUDA" in r.output
    r = _cli("train-reference", "walk", "--split", split, "--out", out)
    assert r.exit_code == 2

    # a file that is not a safetensors checkpoint, in a run being resumed or evaluated
    bad = tmp_path / "bad-run"
    shutil.copytree(reference, bad)
    (bad / "rot.safetensors").write_bytes(b"\x80\x04\x95" + b"\x00" * 64)  # a pickle's opening
    before = (bad / "timing.safetensors").stat().st_mtime_ns
    r = _cli("train-reference", "all", "--split", split, "--out", bad, "--resume")
    assert r.exit_code == 2 and "rot.safetensors" in r.output and "not a safetensors file" in r.output
    assert (bad / "timing.safetensors").stat().st_mtime_ns == before
    r = _cli("evaluate", bad)
    assert r.exit_code == 2 and "not a safetensors file" in r.output

    # a checkpoint of another feature layout (a split of 4 joints, T = 5)
    joints = tmp_path / "joints.txt"
    joints.write_text("Hips\nSpine\nHead\nRightHand\n")
    other = make_split(ds, "four", root=tmp_path, window=WINDOW, rollout=ROLLOUT, test_couples=1,
                       joints=joints).path
    r = _cli("evaluate", reference, "--split", other)
    assert r.exit_code == 2 and "another feature layout" in r.output and "J 29" in r.output
    r = _cli("train-reference", "all", "--split", other, "--out", reference, "--resume")
    assert r.exit_code == 2 and "common.joints" in r.output  # the config does not fit that split
    r = _cli("train-reference", "timing", "--split", only, "--out", reference, "--resume")
    assert r.exit_code == 2 and "another split" in r.output
    r = _cli("train-reference", "timing", "--split", split, "--out", reference, "--resume", "--seed", "5")
    assert r.exit_code == 2 and "seed" in r.output
    r = _cli("evaluate", tmp_path)
    assert r.exit_code == 2 and "run.json" in r.output


_NO_TORCH = """
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch.") or name == "safetensors" or name == "matplotlib":
            raise ImportError(f"No module named {name!r} (blocked)")
sys.meta_path.insert(0, _Block())
"""


def _without_torch(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", _NO_TORCH + code, *args], capture_output=True, text=True, timeout=120)


def test_cli_help_and_schemas_work_without_torch(data, tmp_path) -> None:
    p = _without_torch("from hands_data.cli.main import main; sys.argv[0] = 'hands-data'; main()", "--help")
    assert p.returncode == 0, p.stderr
    assert "train-reference" in p.stdout and "evaluate" in p.stdout
    p = _without_torch("from hands_data.schema_files import schema_files; f = schema_files(); "
                       "assert 'run_metrics.schema.json' in f and 'torch' not in sys.modules; print(len(f))")
    assert p.returncode == 0, p.stderr
    _, split = data
    p = _without_torch("from hands_data.cli.main import main; sys.argv[0] = 'hands-data'; main()",
                       "train-reference", "all", "--split", str(split), "--out", str(tmp_path / "x"))
    assert p.returncode == 2 and "torch==2.13.0" in p.stderr and "Traceback" not in p.stderr


def test_every_resume_check_comes_before_any_training(data, reference, tmp_path) -> None:
    """A damaged checkpoint of a later task is refused before an earlier task trains (here the
    trajectory model, whose checkpoint is gone, would train first)."""
    _, split = data
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    (run / "trajectory.safetensors").unlink()
    ck = run / "rot.safetensors"
    ck.write_bytes(ck.read_bytes()[:-100])
    r = _cli("train-reference", "all", "--split", split, "--config", "smoke", "--out", run, "--resume")
    assert r.exit_code == 2 and "rot.safetensors" in r.output and "damaged safetensors file" in r.output
    assert not (run / "trajectory.safetensors").exists()  # nothing trained


def test_bad_run_requests_are_refused_before_anything_is_written(data, reference, tmp_path) -> None:
    ds, split = data
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    before = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    r = _cli("train-reference", "timing", "--split", split, "--config", "smoke", "--out", run, "--resume", "--force")
    assert r.exit_code == 2 and "ask for one of them" in r.output
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == before  # nothing deleted
    fresh = tmp_path / "fresh"
    r = _cli("train-reference", "timing", "--split", split, "--config", "smoke", "--out", fresh, "--seed", str(2**70))
    assert r.exit_code == 2 and "expected 0.." in r.output and not fresh.exists()
    (tmp_path / "file").write_text("x")
    r = _cli("train-reference", "timing", "--split", split, "--config", "smoke", "--out", tmp_path / "file" / "run")
    assert r.exit_code == 2 and "cannot be made or written" in r.output and "Traceback" not in r.output
    cfg = tmp_path / "inf.json"
    cfg.write_text(json.dumps({"rot": {"lr": float("inf")}}))
    r = _cli("train-reference", "rot", "--split", split, "--config", cfg, "--out", tmp_path / "inf")
    assert r.exit_code == 2 and "rot.lr" in r.output and not (tmp_path / "inf").exists()
    # evaluate with a dataset the split was not made from: its palm tracks would be another take's
    other = tmp_path / "other"
    shutil.copytree(ds, other)
    m = json.loads((other / "dataset.json").read_text())
    m["counts"]["utterances"] += 1  # any change: another dataset.json
    (other / "dataset.json").write_text(json.dumps(m))
    r = _cli("evaluate", reference, "--dataset", other)
    assert r.exit_code == 2 and "belongs to another dataset" in r.output


def test_a_run_json_of_another_major_version_is_refused(reference, tmp_path) -> None:
    run = tmp_path / "run"
    shutil.copytree(reference, run)
    m = json.loads((run / "run.json").read_text())
    m["schema_version"] = "9.0"
    (run / "run.json").write_text(json.dumps(m))
    r = _cli("evaluate", run)
    assert r.exit_code == 2 and "run.json schema version 9.0" in r.output


def test_eval_latent_chooses_the_latents_evaluated(data, reference, tmp_path) -> None:
    """``svae.eval.latent`` is read: a run that names one latent is evaluated with that one only
    (the same numbers as the reference run's, whose weights are the same), and its report
    says ``n/a`` for the others."""
    _, split = data
    cfg = tmp_path / "zero.json"
    cfg.write_text(json.dumps({"preset": "smoke", "svae": {"eval": {"latent": "zero"}}}))
    run = tmp_path / "zero"
    r = _cli("train-reference", "trajectory", "--split", split, "--config", cfg, "--out", run)
    assert r.exit_code == 0, r.output
    e = _cli("evaluate", run)
    assert e.exit_code == 0, e.output
    assert "trajectory MAE (zero) non-AR" in e.output
    t = Metrics.model_validate_json((run / "metrics.json").read_text()).trajectory
    ref = Metrics.model_validate_json((reference / "metrics.json").read_text()).trajectory
    assert t is not None and ref is not None
    assert set(t.non_ar) == {"zero", "copy_last", "const_vel"} and set(t.ar) == {"zero", "hold", "kalman"}
    assert t.ar["zero"] == ref.ar["zero"] and t.non_ar["zero"] == ref.non_ar["zero"]
    assert t.ar["kalman"] == ref.ar["kalman"]
    rows = [line for line in (run / "report.md").read_text().splitlines() if line.startswith("| **overall (micro)**")]
    assert len(rows) == 2 and all(row.split("|")[3].strip() == "n/a" for row in rows)  # no LC-mean column values


def test_without_a_compiler_training_says_so_in_one_warning_line_and_trains(data, tmp_path, monkeypatch) -> None:
    """Where ``torch.compile`` cannot build the data path's fused kernel (no C++ compiler), the
    run trains with the eager kernel and says why, once, as a ``warning:`` line."""
    from hands_data.models import device_data

    def no_compiler(*args, **kwargs):  # noqa: ANN202 - stands in for torch.compile
        raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found")

    monkeypatch.setattr(device_data, "_FUSED", {})
    monkeypatch.setattr(torch, "compile", no_compiler)
    _, split = data
    r = _cli("train-reference", "timing", "--split", split, "--config", "smoke", "--out", tmp_path / "run")
    assert r.exit_code == 0, r.output
    lines = [x for x in r.output.splitlines() if x.startswith("warning:")]
    assert lines == ["warning: the training data path runs its eager kernel, about 1.5 times as slow, with the same "
                     "batches: torch.compile could not build the fused one (RuntimeError: InvalidCxxCompiler: No "
                     "working C++ compiler found); it needs a C++ compiler and torch.compile "
                     "enabled"], r.output
    assert (tmp_path / "run" / "timing.safetensors").is_file()
