"""The package's shape: a small root, every module under a layer contract, and the import
paths of moved modules kept for one release."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path

import hands_data
from hands_data import _MOVED as MOVED

ROOT = Path(hands_data.__file__).parent
PYPROJECT = ROOT.parent / "pyproject.toml"


def _contracts() -> list[dict]:
    return tomllib.loads(PYPROJECT.read_text())["tool"]["importlinter"]["contracts"]


def _top_level() -> set[str]:
    """``hands_data.X`` for every package and module at the root (not the package itself)."""
    return {f"hands_data.{m.name}" for m in pkgutil.iter_modules([str(ROOT)])}


def test_the_root_holds_at_most_twelve_files_beside_the_subpackages() -> None:
    files = sorted(p.name for p in ROOT.iterdir() if p.is_file())
    assert len(files) <= 12, files


def test_every_module_is_under_the_layers_contract() -> None:
    layers = next(c for c in _contracts() if c["type"] == "layers" and "containers" not in c)
    named = {name.strip() for layer in layers["layers"] for name in layer.split("|")}
    missing = sorted(_top_level() - named)
    assert not missing, f"not in any layer of {layers['name']!r}: {missing}"


def test_every_library_module_is_kept_from_typer_rich_and_torch() -> None:
    forbidden = next(c for c in _contracts() if c["type"] == "forbidden" and "torch" in c["forbidden_modules"])
    covered = set(forbidden["source_modules"])
    exempt = {"hands_data.cli", "hands_data.models"}  # the CLI has typer and rich, models torch
    missing = sorted(_top_level() - covered - exempt)
    assert not missing, f"not in {forbidden['name']!r}: {missing}"


def test_every_subpackage_module_is_under_its_containers_contract() -> None:
    """A subpackage with an inner layers contract lists every module it holds."""
    for c in _contracts():
        for container in c.get("containers", []):
            folder = ROOT.joinpath(*container.split(".")[1:])
            named = {name.strip() for layer in c["layers"] for name in layer.split("|")}
            present = {m.name for m in pkgutil.iter_modules([str(folder)])}
            assert present <= named, f"{container}: {sorted(present - named)} in no layer of {c['name']!r}"


def test_the_old_import_paths_give_the_moved_modules_with_a_warning() -> None:
    code = (
        "import importlib, sys, warnings\n"
        "from hands_data import _MOVED as MOVED\n"
        "for old, new in MOVED.items():\n"
        "    with warnings.catch_warnings(record=True) as w:\n"
        "        warnings.simplefilter('always')\n"
        "        mod = importlib.import_module(old)\n"
        "    assert mod is importlib.import_module(new), old\n"
        "    assert any(issubclass(x.category, DeprecationWarning) and new in str(x.message) for x in w), old\n"
        "from hands_data.records import Take\n"
        "from hands_data.domain.records import Take as T2\n"
        "assert Take is T2\n"
        "print(len(MOVED))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) == len(MOVED) == 21


def test_no_module_of_the_library_uses_an_old_path() -> None:
    olds = tuple(MOVED)
    hits = []
    for path in ROOT.rglob("*.py"):
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            for old in olds:
                if f"{old} " in line or f"{old}\n" in line + "\n" or f"{old}." in line or f"{old}," in line:
                    if line.lstrip().startswith(("import ", "from ")):
                        hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, hits
