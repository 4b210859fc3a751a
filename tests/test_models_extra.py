"""The models extra stays optional: nothing outside ``hands_data.models`` imports torch, and the
package says how to install it when it is missing."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

REPO = Path(__file__).resolve().parents[1]
HEAVY = {"torch", "safetensors"}


def test_no_module_outside_models_imports_torch() -> None:
    offenders = []
    for root in (REPO / "hands_data", REPO / "cli"):
        for path in root.rglob("*.py"):
            if (REPO / "hands_data" / "models") in path.parents:
                continue
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names = [node.module]
                offenders += [f"{path.relative_to(REPO)}: {n}" for n in names if n.split(".")[0] in HEAVY]
    assert offenders == []


def test_importing_hands_data_loads_no_torch() -> None:
    code = ("import sys, hands_data, hands_data.store.dataset, hands_data.kinematics.rotations; "
            "print(sorted(m for m in ('torch', 'safetensors') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == "[]"


def test_models_without_torch_raise_with_the_install_hint() -> None:
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'torch':\n"
        "            raise ImportError(\"No module named 'torch'\", name='torch')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from hands_data.errors import MissingExtraError\n"
        "try:\n"
        "    import hands_data.models.config\n"
        "except MissingExtraError as e:\n"
        "    print(e.extra, e.missing, '|', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == (
        "models torch | the 'models' extra is not installed (torch is missing): "
        "pip install torch==2.13.0 && pip install -e \".[models]\""
    )
