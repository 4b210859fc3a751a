"""The oracle: LeRobot's own loader reads the export, installed and run as ``docs/lerobot.md`` says.

Opt-in, as it costs a virtual environment of its own (about 1.8 GB, a few minutes to build once):
it runs only when ``HANDS_DATA_CACHE`` names a folder to keep that environment in (``.ci/run``
sets ``.cache/`` in the checkout, which git ignores), and is skipped with that reason otherwise.
Nothing is written under the home folder: pip runs without a cache, and the loader's Hugging
Face cache is a temporary folder.

The environment is built from the doc's blocks marked ``<!-- lerobot-recipe: install-cpu -->``
(a ``python -m venv`` and then each line, run by bash with the environment's ``bin`` first on
``PATH``, as after ``activate``). ``pip install lerobot-dataset==...`` runs as written. The
torch line names PyTorch's CPU index, ``download.pytorch.org``; where that host cannot be
reached (the machine this suite is run on reaches PyPI only, whose torchvision is the CUDA build
that fails beside a CPU torch with ``operator torchvision::nms does not exist``), that line, and
only that one, becomes ``pip install torch==<the doc's version>`` (the CPU wheel such a machine
keeps on disk, found through pip's configuration), without torchvision. A stub ``torchvision``
(two modules, :data:`_STUB`) is then put on the path of the loader's process: LeRobot's data
utilities ``import torchvision`` and ``from torchvision import transforms`` at import time (for
image transforms and video decoding), and a state-only dataset (no image or video features)
never calls them; the stub's one class raises if it is ever used. A user installs the real
torchvision, as the doc says; where the CPU index answers, this test does too and uses no stub.

Two tests. ``test_the_docs_recipe_runs`` runs the doc's ``<!-- lerobot-recipe: load -->``
script unchanged in a folder holding a fresh export named ``ds-lerobot`` and checks what it
prints. ``test_lerobot_loads_the_export`` runs ``tests/lerobot_oracle_script.py``, which loads
the export with ``LeRobotDataset``, indexes frames, asks for ``delta_timestamps`` action chunks
(padded at episode ends), batches them with a DataLoader and loads a subset of episodes, and
compares what it returns with the export and with the converted dataset. When the environment
cannot be built (no network to the package registry, say) both are skipped with pip's reason.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hands_data.lerobot import export_lerobot
from hands_data.split import make_split
from hands_data.store.dataset import open_dataset

from .conftest import SMALL_SESSION
from .test_lerobot_recipe import CACHE_VAR, CPU_INDEX, doc_block, install_steps, pins

pytestmark = pytest.mark.slow

SCRIPT = Path(__file__).with_name("lerobot_oracle_script.py")
HORIZON = 10
_PINS = pins(doc_block("install-cpu"))
#: Measured with ``du -sh`` and the build's wall time (README, "Tests"; docs/lerobot.md).
COST = "about 1.8 GB, built once in about 3 minutes, then reused"
SKIP_REASON = (f"the LeRobot oracle is opt-in: set {CACHE_VAR} to a folder for its virtual environment "
               f"(torch {_PINS['torch']} CPU and lerobot-dataset {_PINS['lerobot-dataset']}, {COST}); "
               f".ci/run sets it to .cache/ in the checkout")
_STUB = {
    "torchvision/__init__.py": '"""Stub for LeRobot\'s import-time use: a state-only dataset decodes no images."""\n'
                               "from . import transforms  # noqa: F401\n\n__version__ = '0.0.0+stub'\n",
    "torchvision/transforms/__init__.py": "class ToTensor:\n    def __init__(self, *args, **kwargs):\n"
                                          "        raise NotImplementedError('torchvision stub: no images')\n",
}


@dataclass(frozen=True)
class Oracle:
    """The oracle's environment: its python, the lines it was built with, and the stub's folder
    (None where a real torchvision is installed)."""

    python: Path
    steps: tuple[str, ...]
    stub: Path | None


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME")}


def _run(cmd: list[str], timeout: float, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env or _env(), check=False)


def _tail(text: str, lines: int = 6) -> str:
    keep = [ln for ln in text.strip().splitlines() if not ln.startswith("WARNING: Location")]
    return " | ".join(keep[-lines:])


def _cpu_index_reachable() -> bool:
    try:
        with urllib.request.urlopen(CPU_INDEX + "/", timeout=10):
            return True
    except OSError:
        return False


@pytest.fixture(scope="session")
def oracle(tmp_path_factory) -> Oracle:
    """The oracle environment, built on first use from the doc's CPU block (module docstring)."""
    if not os.environ.get(CACHE_VAR):
        pytest.skip(SKIP_REASON)
    steps = install_steps(_cpu_index_reachable())
    key = hashlib.sha256("\n".join([sys.version, *steps]).encode()).hexdigest()[:12]
    venv = Path(os.environ[CACHE_VAR]).absolute() / f"lerobot-oracle-py{sys.version_info[0]}{sys.version_info[1]}-{key}"
    python = venv / "bin" / "python"
    try:
        venv.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        pytest.skip(f"no folder {venv.parent} for the LeRobot oracle environment ({CACHE_VAR}): {e}")
    with open(venv.parent / f".{venv.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time, whoever runs the tests
        if not (venv / "ready").is_file():
            shutil.rmtree(venv, ignore_errors=True)
            r = _run([sys.executable, "-m", "venv", str(venv)], 300)
            assert r.returncode == 0, r.stderr
            # as after `source venv/bin/activate`; pip keeps no cache (it would be under ~/.cache)
            env = {**_env(), "VIRTUAL_ENV": str(venv), "PATH": f"{venv / 'bin'}{os.pathsep}{os.environ['PATH']}",
                   "PIP_NO_CACHE_DIR": "1"}
            for step in steps:
                try:
                    r = _run(["bash", "-c", step], 1800, env)
                except subprocess.TimeoutExpired:
                    shutil.rmtree(venv, ignore_errors=True)
                    pytest.skip(f"the LeRobot oracle environment was not built in 1800 s: {step}")
                if r.returncode != 0:
                    shutil.rmtree(venv, ignore_errors=True)
                    pytest.skip(f"the LeRobot oracle environment cannot be built ({step}): "
                                f"{_tail(r.stderr + r.stdout)}")
            (venv / "ready").write_text("\n".join(steps) + "\n")
    find = "import importlib.util; print(importlib.util.find_spec('torchvision') is not None)"
    probe = _run([str(python), "-c", find], 120)
    if probe.stdout.strip() == "True":  # installed: it must import (docs/lerobot.md, the nms failure)
        r = _run([str(python), "-c", "import torch, torchvision"], 300)
        assert r.returncode == 0, f"torchvision is installed in {venv} but does not import: {_tail(r.stderr)}"
        return Oracle(python, tuple(steps), None)
    assert CPU_INDEX not in " ".join(steps), f"the doc's CPU line ran as written, yet no torchvision in {venv}"
    stub = tmp_path_factory.mktemp("torchvision-stub")
    for rel, text in _STUB.items():
        (stub / rel).parent.mkdir(parents=True, exist_ok=True)
        (stub / rel).write_text(text)
    return Oracle(python, tuple(steps), stub)


def _loader_env(oracle: Oracle, tmp: Path) -> dict[str, str]:
    """The loader's environment: the hub offline, Hugging Face's cache in ``tmp``, the stub (if any)."""
    env = _env()
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", HF_HOME=str(tmp / "hf"),
               HF_LEROBOT_HOME=str(tmp / "hf" / "lerobot"), HF_HUB_DISABLE_PROGRESS_BARS="1")
    if oracle.stub is not None:
        env["PYTHONPATH"] = str(oracle.stub)
    return env


@pytest.fixture(scope="module")
def export(synthetic, tmp_path_factory) -> tuple[Path, Path]:
    """(dataset, export): 2 couples x 2 role orders x 1 activity (``SMALL_SESSION``), split ``s``
    (one couple held out, in a copy of the dataset), exported with rot6d in the state."""
    root = tmp_path_factory.mktemp("oracle")
    synthetic.dataset_copy(root / "ds", SMALL_SESSION, activities=1)
    make_split(root / "ds", "s", window=6, rollout=3, tasks=["timing"], test_couples=1)
    out = root / "ds-lerobot"  # the doc's name for it: its recipe script opens ds-lerobot/
    export_lerobot(root / "ds", out, split="s", state="positions,rot6d,robot-arm")
    return root / "ds", out


def _load(oracle: Oracle, out: Path, request: dict, tmp: Path) -> dict:
    r = subprocess.run([str(oracle.python), str(SCRIPT), str(out), json.dumps(request)], capture_output=True,
                       text=True, timeout=600, env=_loader_env(oracle, tmp), check=False)
    assert r.returncode == 0, f"LeRobotDataset failed on the export:\n{r.stderr[-4000:]}"
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_the_docs_recipe_runs(oracle, export, tmp_path) -> None:
    """docs/lerobot.md's loader script, unchanged, beside a fresh export named ``ds-lerobot``."""
    _, out = export
    script = tmp_path / "recipe.py"
    script.write_text(doc_block("load") + "\n")
    r = subprocess.run([str(oracle.python), str(script)], cwd=out.parent, capture_output=True, text=True,
                       timeout=600, env=_loader_env(oracle, tmp_path), check=False)
    assert r.returncode == 0, f"the doc's recipe failed:\n{r.stderr[-4000:]}"
    info = json.loads((out / "meta/info.json").read_text())
    n = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").column("length").to_pylist()
    start, end = (int(i) for i in info["splits"]["train"].split(":"))
    frames = sum(n[start:end])
    padded = sum(min(k, m) for m in n[start:end] for k in range(HORIZON))  # frames t with t + k past the end
    d = info["features"]["observation.state"]["shape"][0]
    assert 0 == start < end < len(n)
    line = r.stdout.strip().splitlines()[-1].replace(" on cuda,", " on cpu,")  # cuda where torch has a GPU
    assert line == (f"train episodes {start}:{end}: {frames} frames of {frames} on cpu, state ({d},), "
                    f"action ({HORIZON}, 3), {padded} padded action steps")


def test_lerobot_loads_the_export(oracle, export, tmp_path) -> None:
    dspath, out = export
    ds = open_dataset(dspath)
    info = json.loads((out / "meta/info.json").read_text())
    stats = json.loads((out / "meta/stats.json").read_text())
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pandas()
    tasks = list(pq.read_table(out / "meta/tasks.parquet").to_pandas().index)
    lo, n = eps["dataset_from_index"].to_numpy(), eps["length"].to_numpy()
    n_train = int(info["splits"]["train"].split(":")[1])
    test_eps = list(range(n_train, len(eps)))
    frames = [0, 7, int(lo[0] + n[0] - 1), int(lo[1]), info["total_frames"] - 1]
    chunk_frames = [3, int(lo[0] + n[0] - 1), int(lo[0] + n[0] - HORIZON // 2), int(lo[1])]
    got = _load(oracle, out, {"frames": frames, "chunk_frames": chunk_frames, "horizon": HORIZON,
                                     "episodes": test_eps}, tmp_path)

    assert got["len"] == info["total_frames"] and got["num_episodes"] == info["total_episodes"] == len(eps)
    assert got["fps"] == 25 and got["features"] == list(info["features"])
    assert got["tasks"] == tasks and got["episode_lengths"] == list(n)
    for key, st in stats.items():
        for k, v in st.items():
            np.testing.assert_allclose(got["stats"][key][k], v, rtol=1e-12)

    table = pq.read_table(sorted((out / "data").glob("*/*.parquet")))
    state = table.column("observation.state").combine_chunks()
    state = state.values.to_numpy().reshape(len(state), -1)
    hands = {}
    for e, take in enumerate(eps["take_id"]):
        robot = next(a.name for t in ds.manifest.takes if t.take.take_id == take for a in t.take.actors
                     if a.role == "robot")
        hands[e] = ds.frames(take=take, actor=robot, joints=["RightHand"])[[("RightHand", a) for a in "xyz"]].to_numpy()
    for i in frames:
        item = got["frames"][str(i)]
        e, t = item["episode_index"], item["frame_index"]
        assert item["index"] == i and t == i - lo[e]
        np.testing.assert_array_equal(np.float32(item["observation.state"]), state[i])
        np.testing.assert_array_equal(np.float32(item["action"]), hands[e][t + 1])  # the next frame's hand
        assert item["task"] == tasks[item["task_index"]] and item["task"].startswith("Mount a mic: ")
        assert np.float32(item["timestamp"]) == np.float32(t / 25)
    for i in chunk_frames:
        c = got["chunks"][str(i)]
        e, t = c["episode_index"], c["frame_index"]
        pad = [t + k >= n[e] for k in range(HORIZON)]
        assert c["action_is_pad"] == pad  # padded past the episode's end, never into the next one
        want = [hands[e][min(t + k, n[e] - 1) + 1] for k in range(HORIZON)]
        np.testing.assert_array_equal(np.float32(c["action"]), np.stack(want))
    assert any(any(c["action_is_pad"]) for c in got["chunks"].values())
    assert got["batch_shapes"]["action"] == [4, HORIZON, 3] and got["batch_shapes"]["action_is_pad"] == [4, HORIZON]
    assert got["batch_shapes"]["observation.state"] == [4, info["features"]["observation.state"]["shape"][0]]
    assert got["subset"] == {"len": int(n[test_eps].sum()), "first_index": int(lo[test_eps[0]]),
                             "episode_indices": test_eps}
