"""Runs of a split made with folds: ``train-reference --fold i`` trains one ordinary run per fold
into RUN/fold-<i>/ (an independent job each), ``evaluate RUN`` evaluates every trained fold,
names the missing ones and reports the mean and sd over folds beside the paper's numbers."""

from __future__ import annotations

import hashlib
import json
import statistics
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

from typer.testing import CliRunner  # noqa: E402

from hands_data.cli import commands  # noqa: E402,F401
from hands_data.cli.app import app  # noqa: E402
from hands_data.errors import RunError  # noqa: E402
from hands_data.models.evaluate import evaluate_run  # noqa: E402
from hands_data.split import make_split  # noqa: E402
from hands_data.store.outputs import read_marker  # noqa: E402
from hands_data.store.run_folder import FoldsMetrics, Metrics, RunManifest  # noqa: E402

from .conftest import SMALL_SESSION  # noqa: E402
from .train_data import ROLLOUT, WINDOW  # noqa: E402

pytestmark = pytest.mark.slow
runner = CliRunner()
torch.set_num_threads(1)


def _cli(*args: object):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def folds(synthetic, tmp_path_factory) -> Path:
    """A split of 2 folds (``SMALL_SESSION``: 2 couples, one held out per fold), T 5, l 3, stride 3."""
    ds = synthetic.dataset_copy(tmp_path_factory.mktemp("folds") / "ds", SMALL_SESSION)
    made = make_split(ds, "cv", folds=2, window=WINDOW, rollout=ROLLOUT, stride=3, materialize=True, seed=0)
    return made.path


@pytest.fixture(scope="module")
def trained(folds, tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """RUN with fold 1 trained (alone, as one job of an array would) and evaluated, then fold 0
    trained by a second job; the outputs of the commands that made it."""
    run = tmp_path_factory.mktemp("runs") / "cv"
    said = {}
    r = _cli("train-reference", "all", "--split", folds, "--config", "smoke", "--out", run, "--fold", 1)
    assert r.exit_code == 0, r.output
    said["train-1"] = r.output
    e = _cli("evaluate", run)
    assert e.exit_code == 0, e.output
    said["evaluate-1"] = e.output
    said["metrics-1"] = (run / "metrics.json").read_text()
    r = _cli("train-reference", "all", "--split", folds, "--config", "smoke", "--out", run, "--fold", 0)
    assert r.exit_code == 0, r.output
    e = _cli("evaluate", run)
    assert e.exit_code == 0, e.output
    said["evaluate"] = e.output
    return run, said


def test_each_fold_is_a_complete_run_of_its_fold(folds, trained) -> None:
    run, said = trained
    assert "fold 1 of 2" in said["train-1"] and "1 other fold to train" in said["train-1"]
    assert read_marker(run) is not None and read_marker(run).kind == "run"
    manifest = json.loads((run / "folds.json").read_text())
    assert manifest["split"]["folds"] == 2 and Path(manifest["split"]["path"]) == folds.resolve()
    for i in (0, 1):
        fold = run / f"fold-{i}"
        for name in ("run.json", "config.json", "log.csv", "metrics.json", "report.md", "trajectory.safetensors",
                     "rot.safetensors", "timing.safetensors", ".hands-data-output.json"):
            assert (fold / name).is_file(), (i, name)
        sha = hashlib.sha256((folds / f"fold-{i}" / "split.json").read_bytes()).hexdigest()
        man = RunManifest.model_validate_json((fold / "run.json").read_text())
        assert man.split.sha256 == sha == manifest["folds"][i]["split_sha256"]
        assert Path(man.split.path) == (folds / f"fold-{i}").resolve()
        assert man.config_source is not None and man.config_source.name == "smoke"
        cfg = json.loads((fold / "config.json").read_text())
        assert (cfg["common"]["T"], cfg["svae"]["l"]) == (WINDOW, ROLLOUT)  # the split's
        m = Metrics.model_validate_json((fold / "metrics.json").read_text())
        assert m.run.fold is not None and (m.run.fold.index, m.run.fold.count) == (i, 2)
    # a fold job writes its own folder and the root's marker and folds.json: nothing else
    assert sorted(p.name for p in run.iterdir()) == sorted(
        [".hands-data", ".hands-data-output.json", "folds.json", "fold-0", "fold-1", "metrics.json", "report.md"])


def test_a_partial_evaluation_names_the_missing_fold(trained) -> None:
    _, said = trained
    m = FoldsMetrics.model_validate_json(said["metrics-1"])
    assert m.missing == [0] and [f.status for f in m.folds] == ["missing", "evaluated"]
    assert "not trained" in (m.folds[0].problem or "") and "--fold 0" in (m.folds[0].problem or "")
    assert m.summary["rot_mae_cm"].n == 1 and m.summary["rot_mae_cm"].sd is None
    assert "fold 0: missing: not trained" in said["evaluate-1"]


def _headline(fold: Path) -> dict[str, float]:
    """The headline metrics, read from a fold's metrics.json as plain JSON."""
    m = json.loads((fold / "metrics.json").read_text())
    return {
        "trajectory_mae_non_ar_cm": m["trajectory"]["non_ar"]["lc_mean"]["mae_cm"]["overall_micro"],
        "trajectory_mae_ar_cm": m["trajectory"]["ar"]["lc_mean"]["mae_cm"]["overall_micro"],
        "rot_mae_cm": m["rot"]["model"]["mae_cm"]["overall_micro"],
        "rot_meae_rad": m["rot"]["model"]["meae_rad"]["overall_micro"],
        "timing_accuracy_overall_pct": 100 * m["timing"]["model"]["overall_micro"]["event_acc"],
    }


def test_the_folds_report_gives_mean_and_sd_over_folds(trained) -> None:
    run, said = trained
    per_fold = [_headline(run / f"fold-{i}") for i in (0, 1)]
    got = json.loads((run / "metrics.json").read_text())
    assert got["kind"] == "folds" and got["missing"] == []
    report = (run / "report.md").read_text()
    for name in per_fold[0]:
        values = [f[name] for f in per_fold]
        mean, sd = statistics.mean(values), statistics.stdev(values)
        s = got["summary"][name]
        assert s["n"] == 2 and s["values"] == pytest.approx(values)
        assert s["mean"] == pytest.approx(mean) and s["sd"] == pytest.approx(sd)
        assert s["paper"]  # beside the paper's number
        digits = 3 if s["unit"] == "rad" else (1 if s["unit"] == "%" else 2)
        row = next(line for line in report.splitlines() if line.startswith(f"| {s['label']} ({s['unit']})"))
        assert f"{mean:.{digits}f} ± {sd:.{digits}f} (2)" in row
    head = " ".join(report.splitlines()[:5])
    assert "smoke (preset)" in head and "not a reproduction of the paper's" in head
    assert "over 2 folds" in said["evaluate"] and "not a reproduction" in said["evaluate"]
    # each fold's own report says what it is too
    fold_head = " ".join((run / "fold-0" / "report.md").read_text().splitlines()[:5])
    assert "smoke (preset)" in fold_head and "not a reproduction" in fold_head


def test_fold_jobs_refuse_what_they_must_not_replace(folds, trained, tmp_path) -> None:
    run, _ = trained
    r = _cli("train-reference", "timing", "--split", folds, "--config", "smoke", "--out", run, "--fold", 0)
    assert r.exit_code == 2 and "fold 0's run already" in r.output and "--force" in r.output
    r = _cli("train-reference", "timing", "--split", folds, "--out", tmp_path / "x", "--fold", 2)
    assert r.exit_code == 2 and "--fold 2" in r.output and "0..1" in r.output
    one = folds / "fold-0"
    r = _cli("train-reference", "timing", "--split", one, "--out", tmp_path / "y", "--fold", 0)
    assert r.exit_code == 2 and "not a split made with folds" in r.output
    # a fold's folder holding the user's files, and a root that is the user's folder: refused, never replaced
    user = tmp_path / "user"
    (user / "fold-1").mkdir(parents=True)
    (user / "fold-1" / "notes.txt").write_text("mine")
    r = _cli("train-reference", "timing", "--split", folds, "--out", user, "--fold", 1)
    assert r.exit_code == 2 and "did not make" in r.output.replace("\n", " ")
    assert (user / "fold-1" / "notes.txt").read_text() == "mine"
    (user / "notes.txt").write_text("mine")
    r = _cli("train-reference", "timing", "--split", folds, "--out", user, "--fold", 1, "--force")
    assert r.exit_code == 2 and "notes.txt" in r.output and not (user / "folds.json").exists()
    # a fold folder is trained only from its own fold of the split
    with pytest.raises(RunError, match="--fold 1"):
        from hands_data.models.run import train_reference

        train_reference("timing", folds / "fold-0", "smoke", run / "fold-1", force=True)
    # evaluate of a run of folds takes no --split, and evaluate_run points to evaluate_folds
    r = _cli("evaluate", run, "--split", one)
    assert r.exit_code == 2 and "--split" in r.output
    with pytest.raises(RunError, match="evaluate_folds"):
        evaluate_run(run)


def test_force_replaces_one_fold_only(folds, trained, tmp_path) -> None:
    run, _ = trained
    before = (run / "fold-1" / "timing.safetensors").read_bytes()
    stamp = (run / "fold-1" / "run.json").stat().st_mtime_ns
    r = _cli("train-reference", "timing", "--split", folds, "--config", "smoke", "--out", run, "--fold", 0,
             "--force")
    assert r.exit_code == 0, r.output
    assert (run / "fold-1" / "timing.safetensors").read_bytes() == before
    assert (run / "fold-1" / "run.json").stat().st_mtime_ns == stamp
    assert not (run / "fold-0" / "trajectory.safetensors").exists()  # fold 0 is now a timing run
    assert not (run / "metrics.json").exists()  # the evaluation of the folds as they were is gone
