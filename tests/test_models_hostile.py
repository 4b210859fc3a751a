"""``train-reference`` and ``evaluate`` against hostile input and each other: one writer per run
folder; runs never inside a dataset, a split or another output, and ``--force`` replaces only a
run; configs read bounded (no device, FIFO or alias bomb), every size bounded and integers
strict; checkpoints with NaN weights, runs missing a checkpoint they list, split rows past the
arrays, stale runs, datasets being rewritten. Every refusal is exit code 2 with one ``error:``
line, and leaves the user's files, the run and the dataset as they were (sha256 of every file)."""

from __future__ import annotations

import hashlib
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
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402
from safetensors.torch import load_file, save_file  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from hands_data.cli import commands  # noqa: E402,F401
from hands_data.cli.app import app  # noqa: E402
from hands_data.errors import (  # noqa: E402
    CheckpointError,
    ModelConfigError,
    OutputPlaceError,
    RunError,
)
from hands_data.models.checkpoint import read_checkpoint, read_checkpoint_meta  # noqa: E402
from hands_data.models.config import MAX_CONFIG_BYTES, MAX_SEED, load_config  # noqa: E402
from hands_data.models.evaluate import evaluate_run  # noqa: E402
from hands_data.models.run import train_reference  # noqa: E402
from hands_data.split import make_split  # noqa: E402
from hands_data.store.locking import writer_lock  # noqa: E402
from hands_data.store.outputs import MARKER_NAME, read_marker  # noqa: E402

from .conftest import SMALL_SESSION  # noqa: E402
from .train_data import ROLLOUT, WINDOW  # noqa: E402

torch.set_num_threads(1)
runner = CliRunner()


# --- fixtures and helpers ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(dataset, materialised split inside it): a copy of ``SMALL_SESSION`` converted, as in
    test_train_cli."""
    ds = synthetic.dataset_copy(tmp_path_factory.mktemp("hostile") / "ds", SMALL_SESSION)
    made = make_split(ds, "smoke", window=WINDOW, rollout=ROLLOUT, stride=3, test_couples=1, materialize=True, seed=0)
    return ds, made.path


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A smoke run of the timing model (the cheapest), evaluated."""
    _, split = data
    out = tmp_path_factory.mktemp("runs") / "ref"
    r = _cli("train-reference", "timing", "--split", split, "--config", "smoke", "--out", out)
    assert r.exit_code == 0, r.output
    r = _cli("evaluate", out)
    assert r.exit_code == 0, r.output
    return out


def _cli(*args: object):  # click's Result
    return runner.invoke(app, [str(a) for a in args])


def _hashes(folder: Path) -> dict[str, str]:
    """sha256 of every file below ``folder`` (links not followed), by relative path."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            out[p.relative_to(folder).as_posix()] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _refused(r, *needles: str) -> str:  # click's Result
    """Exit code 2, one line, starting ``error:`` (no blank line, no bar, no traceback), naming
    every needle; returns the line."""
    assert r.exit_code == 2, (r.exit_code, r.output, r.exception)
    lines = r.output.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert "Traceback" not in r.output
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _copy_run(reference: Path, dest: Path) -> Path:
    shutil.copytree(reference, dest, symlinks=True)
    return dest


# --- 1. one writer per run --------------------------------------------------------------------
def test_a_run_being_written_is_refused_to_a_second_writer_and_to_evaluate(data, reference, tmp_path) -> None:
    _, split = data
    run = _copy_run(reference, tmp_path / "run")
    before = _hashes(run)
    with writer_lock(run, "train-reference"):  # as a train-reference at work holds it
        r = _cli("train-reference", "timing", "--split", split, "--out", run, "--force", "--seed", "5")
        _refused(r, "another hands-data process is writing this run", "one writer per run")
        r = _cli("evaluate", run)
        _refused(r, "another hands-data process is writing this run")
    after = _hashes(run)
    assert after == before


@pytest.mark.slow
def test_two_forced_trainings_of_one_run_never_mix(data, tmp_path) -> None:
    """The finding: a second ``--force`` while the first trained left run.json of seed 5 beside
    the first's checkpoint and log (seed 0). Now the second is refused while the first runs."""
    _, split = data
    run = tmp_path / "run"
    cfg = tmp_path / "long.json"
    cfg.write_text(json.dumps({"preset": "smoke", "timing": {"epochs": 2000}}))
    cmd = [sys.executable, "-c", "from hands_data.cli.main import main; main()", "train-reference", "timing",
           "--split", str(split), "--config", str(cfg), "--out", str(run), "--force"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (run / "log.csv").is_file() and len((run / "log.csv").read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the first training ended before the second could start"
        r = _cli("train-reference", "timing", "--split", split, "--out", run, "--force", "--seed", "5")
        line = _refused(r, "another hands-data process is writing this run")
        assert f"pid {proc.pid}" in line
        r = _cli("evaluate", run)
        _refused(r, "one writer per run")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    man = json.loads((run / "run.json").read_text())
    meta = read_checkpoint_meta(run / "timing.safetensors")
    assert man["seed"] == meta["seed"] == 0
    assert json.loads((run / "config.json").read_text())["timing"]["epochs"] == 2000
    assert meta["config"]["timing"]["epochs"] == 2000


# --- 2. where a run may go, what --force replaces -----------------------------------------------
def test_a_run_is_never_written_inside_a_dataset_or_a_split(data, tmp_path) -> None:
    ds, split = data
    before = _hashes(ds)
    r = _cli("train-reference", "timing", "--split", split, "--out", ds / "frames" / "run", "--force")
    _refused(r, "inside a dataset", str(ds))
    r = _cli("train-reference", "timing", "--split", split, "--out", split / "run", "--force")
    _refused(r, "inside a split", str(split))
    r = _cli("train-reference", "timing", "--split", split, "--out", ds, "--force")
    _refused(r, "is a dataset")
    assert _hashes(ds) == before
    with pytest.raises(OutputPlaceError, match="inside a dataset"):
        train_reference("timing", split, "smoke", ds / "runs" / "a")
    assert not (ds / "runs").exists() and _hashes(ds) == before


def test_force_replaces_only_a_run(data, reference, tmp_path) -> None:
    _, split = data
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("months of work")
    (mine / "figures").mkdir()
    before = _hashes(mine)
    r = _cli("train-reference", "timing", "--split", split, "--out", mine, "--force")
    line = _refused(r, "thesis.tex", "figures/", "did not make")
    assert "--force" not in line and "--resume" not in line  # no hint that would lose the files
    r = _cli("train-reference", "timing", "--split", split, "--out", mine)
    line = _refused(r, "thesis.tex")
    assert "--force" not in line
    assert _hashes(mine) == before
    # another kind of output
    stats = tmp_path / "stats"
    stats.mkdir()
    (stats / MARKER_NAME).write_text(json.dumps({"format": "hands-data-output", "kind": "stats-report"}))
    r = _cli("train-reference", "timing", "--split", split, "--out", stats, "--force")
    _refused(r, "holds a stats report, not a reference-model run")
    # a symbolic link to a run is refused, not written through
    link = tmp_path / "link"
    link.symlink_to(reference)
    ref_before = _hashes(reference)
    r = _cli("train-reference", "timing", "--split", split, "--out", link, "--force")
    _refused(r, "symbolic link")
    assert link.is_symlink() and _hashes(reference) == ref_before
    # a run holds a run: the hint names --resume and --force
    r = _cli("train-reference", "timing", "--split", split, "--out", reference)
    _refused(r, "--resume", "--force")


def test_every_run_has_a_marker_and_a_run_of_the_previous_version_may_be_replaced(data, reference, tmp_path) -> None:
    ds, split = data
    m = read_marker(reference)
    assert m is not None and m.kind == "run"
    assert (reference / m.dataset).resolve() == ds.resolve()
    assert m.manifest_sha256 == hashlib.sha256((ds / "dataset.json").read_bytes()).hexdigest()
    # a run written before markers existed: a valid run.json, no marker, no lock folder
    old = _copy_run(reference, tmp_path / "old")
    (old / MARKER_NAME).unlink()
    shutil.rmtree(old / ".hands-data")
    r = _cli("train-reference", "timing", "--split", split, "--out", old)
    _refused(r, "holds a run already", "--force")
    r = _cli("train-reference", "timing", "--split", split, "--out", old, "--force")
    assert r.exit_code == 0, r.output
    assert read_marker(old) is not None and not (old / "metrics.json").exists()  # replaced, then marked


# --- 3-4. config files: bounded, no aliases, one line ------------------------------------------
def _hostile_configs(d: Path) -> dict[str, Path]:
    n = MAX_CONFIG_BYTES
    texts = {
        "flow.yaml": ("svae: {lc: {mlp: [" + "1, " * n)[: n - 12] + "1]}}\n",
        "block.yaml": "svae:\n  lc:\n    mlp:\n" + "    - 1\n" * ((n - 40) // 8),
        "keys.yaml": "".join(f"k{i}: 1\n" for i in range(n // 12)),
        "nest.yaml": "a: " + "[" * (n - 10),
        "keys.json": json.dumps({"svae": {f"k{i}": [1] for i in range(n // 16)}}),
        "mlp.json": json.dumps({"svae": {"lc": {"mlp": [-1] * (n // 5)}}}),
        "nest.json": "[" * n,
        "digits.json": '{"common": {"seed": ' + "9" * (n - 40) + "}}",
        "key.json": json.dumps({"x" * (n - 20): 1}),
        "string.json": json.dumps({"svae": {"blend": "y" * (n - 40)}}),
    }
    out = {}
    for name, text in texts.items():
        p = d / name
        p.write_text(text)
        assert p.stat().st_size <= n, name
        out[name] = p
    return out


def test_a_megabyte_of_hostile_config_is_refused_in_one_line(tmp_path) -> None:
    """Each is refused with one short line (``benchmarks/bench_hostile_inputs.py`` times them)."""
    for name, path in _hostile_configs(tmp_path).items():
        with pytest.raises(ModelConfigError) as e:
            load_config(path)
        assert str(path) in str(e.value) and len(str(e.value)) < 600, (name, str(e.value)[:300])


def test_a_yaml_alias_bomb_is_refused_naming_the_line(tmp_path) -> None:
    pytest.importorskip("yaml", reason="PyYAML is not installed (it comes with the dev extra)")
    bomb = tmp_path / "bomb.yaml"
    rows = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        rows.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    bomb.write_text("\n".join(rows) + "\n")
    assert bomb.stat().st_size < 600
    with pytest.raises(ModelConfigError, match=r"bomb\.yaml: line 2: YAML alias \*a; aliases are not read"):
        load_config(bomb)
    merge = tmp_path / "merge.yaml"
    merge.write_text("base: &b {Z: 4}\nsvae:\n  <<: *b\n")
    with pytest.raises(ModelConfigError, match="line 3: YAML alias"):
        load_config(merge)


def test_config_files_that_are_not_regular_files_are_never_read(data, tmp_path, no_hang) -> None:
    _, split = data
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    zero = tmp_path / "zero.yaml"
    zero.symlink_to("/dev/zero")
    folder = tmp_path / "folder.json"
    folder.mkdir()
    big = tmp_path / "big.json"
    big.write_text(" " * (MAX_CONFIG_BYTES + 1) + "{}")
    for path, what in ((fifo, "a FIFO"), (zero, "a character device"), (folder, "a folder"), (big, "larger than")):
        with pytest.raises(ModelConfigError, match=what):
            load_config(path)
    out = tmp_path / "run"
    r = _cli("train-reference", "timing", "--split", split, "--config", fifo, "--out", out)
    _refused(r, "fifo.json", "not a regular file")
    assert not out.exists()


def test_config_errors_are_one_line_with_the_value_shortened(tmp_path) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"svae": {"blend": "\x1b[31m" + "z" * 100_000}}))
    with pytest.raises(ModelConfigError) as e:
        load_config(f)
    msg = str(e.value)
    assert msg.startswith(f"{f}, key svae.blend: ") and len(msg) < 400 and "100005 characters" in msg
    assert "\x1b" not in msg and "\n" not in msg
    f.write_text(json.dumps({"common": {"joints": ["Hips"] * 10_000}}))
    with pytest.raises(ModelConfigError, match=r"key common\.joints: a list of 10000 items; at most"):
        load_config(f)


# --- 5. bounds, checked before anything is allocated or written ---------------------------------
@pytest.mark.parametrize(("over", "key"), [
    ({"svae": {"hidden": 10**9}}, "svae.hidden"),
    ({"svae": {"experts": 10**8}}, "svae.experts"),
    ({"rot": {"epochs": 10**21}}, "rot.epochs"),
    ({"timing": {"epochs": 100_001}}, "timing.epochs"),
    ({"common": {"batch": True}}, "common.batch"),
    ({"common": {"batch": 16.0}}, "common.batch"),
    ({"common": {"batch": "16"}}, "common.batch"),
    ({"common": {"seed": -1}}, "common.seed"),
    ({"common": {"seed": MAX_SEED + 1}}, "common.seed"),
    ({"rot": {"lr": True}}, "rot.lr"),
    ({"svae": {"predict_delta": 1}}, "svae.predict_delta"),
    ({"timing": {"hidden": [8] * 17}}, "timing.hidden"),
    ({"timing": {"hidden": [8, 0]}}, "timing.hidden.1"),
])
def test_sizes_and_types_out_of_bounds_are_refused(data, tmp_path, over: dict, key: str) -> None:
    _, split = data
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"preset": "smoke", **over}))
    out = tmp_path / "run"
    r = _cli("train-reference", "timing", "--split", split, "--config", cfg, "--out", out)
    _refused(r, f"c.json, key {key}:")
    assert not out.exists()


def test_a_model_too_large_as_a_whole_is_refused_before_it_is_built(data, tmp_path) -> None:
    _, split = data
    cfg = tmp_path / "huge.json"
    cfg.write_text(json.dumps({"preset": "smoke", "svae": {"hidden": 65536, "experts": 1024}}))
    out = tmp_path / "run"
    r = _cli("train-reference", "trajectory", "--split", split, "--config", cfg, "--out", out)
    _refused(r, "key svae:", "parameters", "more than")
    assert not out.exists()


@pytest.mark.parametrize("seed", ["-1", str(MAX_SEED + 1), str(2**70)])
def test_seeds_outside_32_bits_are_refused(data, tmp_path, seed: str) -> None:
    _, split = data
    out = tmp_path / "run"
    r = _cli("train-reference", "timing", "--split", split, "--out", out, "--seed", seed)
    _refused(r, f"seed {seed}: expected 0..{MAX_SEED}")
    assert not out.exists()


def test_a_run_json_seed_outside_32_bits_is_refused_by_evaluate(reference, tmp_path) -> None:
    run = _copy_run(reference, tmp_path / "run")
    m = json.loads((run / "run.json").read_text())
    m["seed"] = 2**70
    (run / "run.json").write_text(json.dumps(m))
    before = _hashes(run)
    r = _cli("evaluate", run)
    _refused(r, "run.json: seed 1180591620717411303424: expected 0..")
    assert _hashes(run) == before


# --- 6. checkpoints: non-finite weights, missing ones --------------------------------------------
def test_nan_weights_are_refused_naming_the_checkpoint_and_tensor(reference, tmp_path) -> None:
    run = _copy_run(reference, tmp_path / "run")
    ck = run / "timing.safetensors"
    tensors = load_file(str(ck))
    name = next(k for k in sorted(tensors) if k.startswith("model/") and tensors[k].is_floating_point())
    tensors[name] = tensors[name].clone()
    tensors[name].view(-1)[0] = float("nan")
    with open(ck, "rb") as fh:
        n = int.from_bytes(fh.read(8), "little")
        header = json.loads(fh.read(n))
    save_file(tensors, str(ck), metadata=header["__metadata__"])
    before = _hashes(run)
    r = _cli("evaluate", run)
    _refused(r, "timing.safetensors", name, "NaN or infinite")
    assert _hashes(run) == before  # metrics.json and report.md are the earlier ones
    with pytest.raises(CheckpointError, match="NaN or infinite"):
        read_checkpoint(ck)


def test_a_checkpoint_the_run_lists_but_lacks_is_named(reference, tmp_path) -> None:
    run = _copy_run(reference, tmp_path / "run")
    m = json.loads((run / "run.json").read_text())
    m["tasks"] = ["rot", "timing"]
    (run / "run.json").write_text(json.dumps(m))
    before = _hashes(run)
    r = _cli("evaluate", run)
    _refused(r, "lists rot, but there is no rot.safetensors")
    (run / "timing.safetensors").unlink()
    m["tasks"] = ["timing"]
    (run / "run.json").write_text(json.dumps(m))
    with pytest.raises(RunError, match="no timing.safetensors"):
        evaluate_run(run)
    assert set(before) - set(_hashes(run)) == {"timing.safetensors"}


def test_a_checkpoint_that_is_a_fifo_is_never_opened(reference, tmp_path, no_hang) -> None:
    run = _copy_run(reference, tmp_path / "run")
    (run / "timing.safetensors").unlink()
    os.mkfifo(run / "timing.safetensors")
    r = _cli("evaluate", run)
    _refused(r, "timing.safetensors", "FIFO")


# --- 7. split rows past the arrays --------------------------------------------------------------
def _split_with_bad_rows(split: Path, dest: Path, name: str) -> Path:
    copy = shutil.copytree(split, dest)
    p = copy / "arrays" / name
    size = p.stat().st_size
    rows = np.load(p)
    rows[-1] = 10**6  # past the side's arrays, the file the same size
    np.save(p, rows)
    assert p.stat().st_size == size
    return copy


def test_split_rows_past_the_arrays_are_refused_by_train(data, tmp_path) -> None:
    _, split = data
    bad = _split_with_bad_rows(split, tmp_path / "split", "timing-train-index.npy")
    before = _hashes(bad)
    out = tmp_path / "run"
    r = _cli("train-reference", "timing", "--split", bad, "--out", out)
    _refused(r)
    assert not out.exists() and _hashes(bad) == before


def test_a_window_reaching_into_the_next_take_is_refused(data, tmp_path) -> None:
    """Inside the arrays (``open_split`` lets it through), but its history is another take's."""
    _, split = data
    copy = shutil.copytree(split, tmp_path / "split")
    p = copy / "arrays" / "timing-train-index.npy"
    rows = np.load(p)
    rows[0] = np.load(copy / "arrays" / "ranges-train.npy")[1, 0]  # the first frame of the second take
    np.save(p, rows)
    out = tmp_path / "run"
    r = _cli("train-reference", "timing", "--split", copy, "--out", out)
    _refused(r, "timing-train-index.npy", "timing train window 0", "does not lie in one take")
    assert not out.exists()


def test_split_rows_past_the_arrays_are_refused_by_evaluate(data, reference, tmp_path) -> None:
    _, split = data
    bad = _split_with_bad_rows(split, tmp_path / "split", "timing-test-index.npy")
    run = _copy_run(reference, tmp_path / "run")
    before = _hashes(run)
    r = _cli("evaluate", run, "--split", bad)
    _refused(r)
    assert _hashes(run) == before


# --- 8. stale runs ------------------------------------------------------------------------------
def test_a_run_whose_dataset_changed_is_stale(data, reference, tmp_path) -> None:
    ds, _ = data
    # the dataset and the run side by side elsewhere (the marker records the dataset relative to the run)
    m = read_marker(reference)
    assert m is not None and m.dataset is not None
    ds2 = tmp_path / "x" / "ds"
    shutil.copytree(ds, ds2)
    run = tmp_path / "x" / "ds-run"
    shutil.copytree(reference, run)
    marker = json.loads((run / MARKER_NAME).read_text())
    marker["dataset"] = "../ds"
    (run / MARKER_NAME).write_text(json.dumps(marker))
    manifest = json.loads((ds2 / "dataset.json").read_text())
    manifest["counts"]["utterances"] += 1
    (ds2 / "dataset.json").write_text(json.dumps(manifest))
    before = _hashes(run)
    r = _cli("evaluate", run)
    _refused(r, "is stale", str(ds2.resolve()), "train again")
    assert _hashes(run) == before


def test_run_json_and_metrics_json_record_the_dataset_manifest(data, reference) -> None:
    ds, _ = data
    want = hashlib.sha256((ds / "dataset.json").read_bytes()).hexdigest()
    run = json.loads((reference / "run.json").read_text())
    metrics = json.loads((reference / "metrics.json").read_text())
    assert run["split"]["dataset_manifest_sha256"] == want
    assert metrics["run"]["dataset_manifest_sha256"] == want
    assert read_marker(reference).manifest_sha256 == want


# --- 9. a dataset being rewritten ---------------------------------------------------------------
def test_evaluate_is_refused_while_the_dataset_is_written(data, reference, tmp_path) -> None:
    ds, _ = data
    run = _copy_run(reference, tmp_path / "run")
    before = _hashes(run)
    with writer_lock(ds, "convert"):
        r = _cli("evaluate", run)
    _refused(r, str(ds), "writing this dataset")
    assert _hashes(run) == before


#: ``convert --force`` that tries again while readers hold the dataset (a writer is refused, not
#: queued, while a reader reads).
_RETRYING_CONVERT = """
import sys, time
from hands_data.pipeline.conversion import convert
from hands_data.errors import DatasetLockedError
for _ in range(600):
    try:
        convert(sys.argv[1], sys.argv[2], force=True, workers=1)
        break
    except DatasetLockedError:
        time.sleep(0.05)
else:
    sys.exit("never got the dataset")
"""


@pytest.mark.slow
def test_evaluate_against_convert_force_gives_one_manifest_or_a_clean_error(synthetic, tmp_path) -> None:
    """``convert --force`` rewrites the dataset from another session and back while ``evaluate``
    runs again and again: every evaluation either gives the metrics of the dataset it was
    trained on, exactly, or fails with one error line (locked, or stale while the other session
    is there); nothing in between."""
    from hands_data.pipeline.conversion import convert

    root = tmp_path / "race"
    synthetic.session_copy(root / "s1", SMALL_SESSION)
    synthetic.session_copy(root / "s2", SMALL_SESSION, seed=5)
    ds = root / "ds"
    assert convert(root / "s1", ds, workers=1).ok
    split = make_split(ds, "smoke", window=WINDOW, rollout=ROLLOUT, stride=3, test_couples=1, materialize=True,
                       seed=0).path
    run = root / "run"
    r = _cli("train-reference", "timing", "--split", split, "--out", run)
    assert r.exit_code == 0, r.output
    r = _cli("evaluate", run)
    assert r.exit_code == 0, r.output
    want = (run / "metrics.json").read_bytes()
    good = hashlib.sha256((ds / "dataset.json").read_bytes()).hexdigest()
    outcomes: dict[str, int] = {"ok": 0, "refused": 0}
    for src in ("s2", "s1", "s2", "s1"):
        cmd = [sys.executable, "-c", _RETRYING_CONVERT, str(root / src), str(ds)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        tries = 0
        while tries < 30:
            done = proc.poll() is not None
            r = _cli("evaluate", run)
            tries += 1
            if r.exit_code == 0:
                outcomes["ok"] += 1
                assert (run / "metrics.json").read_bytes() == want
            else:
                outcomes["refused"] += 1
                _refused(r)
                assert (run / "metrics.json").read_bytes() == want
            if done:
                break
            time.sleep(0.2)  # room for the writer between readers
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0 and "Traceback" not in err, err
        now = hashlib.sha256((ds / "dataset.json").read_bytes()).hexdigest()
        r = _cli("evaluate", run)
        if now == good:
            assert r.exit_code == 0, r.output
            assert (run / "metrics.json").read_bytes() == want
        else:
            _refused(r, "stale")
    assert outcomes["ok"] and outcomes["refused"]
