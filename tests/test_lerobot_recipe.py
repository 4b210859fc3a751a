"""The LeRobot recipe of ``docs/lerobot.md`` as text: its marked blocks exist, pin versions that
go together, read the episodes from the export, and are what ``tests/test_lerobot_oracle.py``
(slow, opt-in) installs and runs. These tests build nothing; that one runs the blocks."""

from __future__ import annotations

import ast
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "lerobot.md"
#: PyTorch's index of CPU builds, which the doc's CPU line names.
CPU_INDEX = "https://download.pytorch.org/whl/cpu"
#: The variable that opts in to the oracle, naming the folder its environment is kept in.
CACHE_VAR = "HANDS_DATA_CACHE"


def doc_block(name: str) -> str:
    """The fenced block right after ``<!-- lerobot-recipe: NAME -->`` in ``docs/lerobot.md``."""
    m = re.search(rf"<!-- lerobot-recipe: {re.escape(name)} -->\n```\w*\n(.*?)\n```", DOC.read_text(), re.S)
    assert m, f"docs/lerobot.md has no fenced block right after <!-- lerobot-recipe: {name} -->"
    return m.group(1)


def pins(block: str) -> dict[str, str]:
    """``{name: version}`` of every ``name==version`` a block's pip lines ask for."""
    return dict(w.split("==", 1) for line in block.splitlines() for w in shlex.split(line) if "==" in w)


def install_steps(cpu_index_reachable: bool) -> list[str]:
    """The shell lines the oracle's environment is built with: the doc's CPU block as written,
    except, where PyTorch's CPU index cannot be reached, its torch line, which becomes
    ``pip install torch==<version>`` (found by pip's configuration; no torchvision, the stub
    stands in)."""
    steps = []
    for line in doc_block("install-cpu").splitlines():
        if CPU_INDEX in line and not cpu_index_reachable:
            line = f"pip install torch=={pins(line)['torch']}"
        steps.append(line)
    return steps


def test_the_install_blocks_pin_a_matching_pair():
    cpu, gpu = doc_block("install-cpu"), doc_block("install-gpu")
    want = {"torch", "torchvision", "lerobot-dataset"}
    assert set(pins(cpu)) == set(pins(gpu)) == want and pins(cpu) == pins(gpu)
    torch, vision = (tuple(int(x) for x in pins(cpu)[k].split(".")) for k in ("torch", "torchvision"))
    # torchvision 0.N+15 pins torch 2.N (0.28.0's METADATA: Requires-Dist: torch (==2.13.0))
    assert torch[0] == 2 and vision[:2] == (0, torch[1] + 15), (torch, vision)
    torch_line, loader_line = cpu.splitlines()
    assert shlex.split(torch_line) == ["pip", "install", f"torch=={pins(cpu)['torch']}",
                                       f"torchvision=={pins(cpu)['torchvision']}", "--index-url", CPU_INDEX]
    assert shlex.split(loader_line) == ["pip", "install", f"lerobot-dataset=={pins(cpu)['lerobot-dataset']}"]
    assert "--index-url" not in gpu and gpu.splitlines()[1] == loader_line  # PyPI's CUDA builds


def test_the_oracle_replaces_only_the_unreachable_index():
    cpu = doc_block("install-cpu").splitlines()
    assert install_steps(True) == cpu
    assert install_steps(False) == [f"pip install torch=={pins(cpu[0])['torch']}", *cpu[1:]]


def test_the_loader_script_takes_its_episodes_from_the_export():
    script = doc_block("load")
    tree = ast.parse(script)  # a complete script
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) for a in n.names}
    assert {"LeRobotDataset"} <= names and "DataLoader" in script
    assert '["splits"]["train"]' in script and "meta" in script and "info.json" in script
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "range"]
    assert not any(isinstance(a, ast.Constant) and a.value > 20 for c in calls for a in c.args), \
        "an episode range written into the script, not read from meta/info.json"


def test_without_the_variable_the_oracle_is_skipped_with_the_reason(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != CACHE_VAR}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "--basetemp",
                        str(tmp_path / "t"), str(REPO / "tests" / "test_lerobot_oracle.py")],
                       capture_output=True, text=True, timeout=300, env=env, cwd=REPO, check=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert re.search(r"\b2 skipped\b", r.stdout) and " passed" not in r.stdout, r.stdout[-3000:]
    assert f"opt-in: set {CACHE_VAR}" in r.stdout and " GB" in r.stdout, r.stdout[-3000:]


