"""The oracle: LeRobot's own loader reads the export.

``lerobot-dataset`` (the standalone copy of LeRobot's ``datasets`` code) is installed with the
CPU torch into a virtual environment of its own, in a cache folder outside the repository
(``$HANDS_DATA_CACHE``, else ``$XDG_CACHE_HOME/hands-data``, else ``~/.cache/hands-data``),
built once and reused. ``tests/lerobot_oracle_script.py`` runs there in a subprocess with the
Hugging Face hub offline, loads an export with ``LeRobotDataset``, indexes frames, asks for
``delta_timestamps`` action chunks (padded at episode ends), batches them with a DataLoader
and loads a subset of episodes; this test compares what it returns with the export and with
the converted dataset. LeRobot's data utilities import ``torchvision`` at import time; where the
environment has none (the CPU torch wheel comes without it), a stub package on the
subprocess's path stands in: a state-only dataset never touches images. When the environment
cannot be built (no network to the package registry, say) the test is skipped with pip's
reason.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hands_data.lerobot import export_lerobot
from hands_data.split import make_split
from hands_data.store.dataset import open_dataset

from .conftest import SMALL_SESSION

pytestmark = pytest.mark.slow

LEROBOT_SPEC = os.environ.get("HANDS_DATA_ORACLE_LEROBOT", "lerobot-dataset==0.4.4")
TORCH_SPEC = os.environ.get("HANDS_DATA_ORACLE_TORCH", "torch==2.13.0")
SCRIPT = Path(__file__).with_name("lerobot_oracle_script.py")
HORIZON = 10
_STUB = {
    "torchvision/__init__.py": '"""Stub for LeRobot\'s import-time use: a state-only dataset decodes no images."""\n'
                               "from . import transforms  # noqa: F401\n\n__version__ = '0.0.0+stub'\n",
    "torchvision/transforms/__init__.py": "class ToTensor:\n    def __init__(self, *args, **kwargs):\n"
                                          "        raise NotImplementedError('torchvision stub: no images')\n",
}


def _cache() -> Path:
    if os.environ.get("HANDS_DATA_CACHE"):
        return Path(os.environ["HANDS_DATA_CACHE"])
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "hands-data"


def _run(cmd: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME")}
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, check=False)


def _tail(text: str, lines: int = 6) -> str:
    keep = [ln for ln in text.strip().splitlines() if not ln.startswith("WARNING: Location")]
    return " | ".join(keep[-lines:])


@pytest.fixture(scope="session")
def oracle_python() -> Path:
    """The oracle environment's python, built on first use."""
    tag = f"py{sys.version_info[0]}{sys.version_info[1]}-{LEROBOT_SPEC}-{TORCH_SPEC}".replace("==", "-")
    venv = _cache() / f"lerobot-oracle-{tag}"
    python = venv / "bin" / "python"
    try:
        venv.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        pytest.skip(f"no cache folder for the LeRobot oracle environment ({e})")
    with open(venv.parent / f".{venv.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one build at a time, whoever runs the tests
        if (venv / "ready").is_file():
            return python
        shutil.rmtree(venv, ignore_errors=True)
        steps = [
            ([sys.executable, "-m", "venv", str(venv)], 300),
            ([str(python), "-m", "pip", "install", "--quiet", TORCH_SPEC], 1200),
            ([str(python), "-m", "pip", "install", "--quiet", LEROBOT_SPEC], 1800),
        ]
        for cmd, timeout in steps:
            try:
                r = _run(cmd, timeout)
            except subprocess.TimeoutExpired:
                shutil.rmtree(venv, ignore_errors=True)
                pytest.skip(f"the LeRobot oracle environment was not built in {timeout} s: {' '.join(cmd[2:])}")
            if r.returncode != 0:
                shutil.rmtree(venv, ignore_errors=True)
                pytest.skip(f"the LeRobot oracle environment cannot be built ({' '.join(cmd[2:])}): "
                            f"{_tail(r.stderr + r.stdout)}")
        (venv / "ready").write_text(f"{LEROBOT_SPEC}\n{TORCH_SPEC}\n")
    return python


@pytest.fixture(scope="module")
def export(synthetic, tmp_path_factory) -> tuple[Path, Path]:
    """(dataset, export): 2 couples x 2 role orders x 1 activity (``SMALL_SESSION``), split ``s``
    (one couple held out, in a copy of the dataset), exported with rot6d in the state."""
    root = tmp_path_factory.mktemp("oracle")
    synthetic.dataset_copy(root / "ds", SMALL_SESSION, activities=1)
    make_split(root / "ds", "s", window=6, rollout=3, tasks=["timing"], test_couples=1)
    out = root / "lr"
    export_lerobot(root / "ds", out, split="s", state="positions,rot6d,robot-arm")
    return root / "ds", out


def _load(oracle_python: Path, out: Path, request: dict, tmp: Path) -> dict:
    stub = tmp / "stub"
    probe = _run([str(oracle_python), "-c", "import torchvision"], 120)
    path = []
    if probe.returncode != 0:  # the CPU torch wheel has no torchvision: stand in for it
        for rel, text in _STUB.items():
            (stub / rel).parent.mkdir(parents=True, exist_ok=True)
            (stub / rel).write_text(text)
        path = [str(stub)]
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONHOME")}
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", HF_HOME=str(tmp / "hf"),
               HF_LEROBOT_HOME=str(tmp / "hf" / "lerobot"), HF_HUB_DISABLE_PROGRESS_BARS="1",
               PYTHONPATH=os.pathsep.join(path))
    r = subprocess.run([str(oracle_python), str(SCRIPT), str(out), json.dumps(request)], capture_output=True,
                       text=True, timeout=600, env=env, check=False)
    assert r.returncode == 0, f"LeRobotDataset failed on the export:\n{r.stderr[-4000:]}"
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_lerobot_loads_the_export(oracle_python, export, tmp_path) -> None:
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
    got = _load(oracle_python, out, {"frames": frames, "chunk_frames": chunk_frames, "horizon": HORIZON,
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
