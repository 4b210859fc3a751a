"""The README runs as it is: the "What it does" block line by line in a
temporary folder, the "pandas access" snippet after the first of "The two commands", and the
"Library" snippet. The lines are parsed from README.md, so README and tests cannot drift.

The venv of "Install" is the one running the tests: its ``bin`` folder is first on ``PATH``
(what ``source .venv/bin/activate`` does), and ``.venv/bin`` in the temporary folder points
to it for the lines that spell ``.venv/bin/hands-data``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
BIN = Path(sys.executable).parent


def readme_block(heading: str, lang: str) -> str:
    """The first ```lang block under the README's ``## heading``."""
    m = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", README, re.S | re.M)
    assert m, f"README has no section {heading!r}"
    block = re.search(rf"^```{lang}\n(.*?)^```", m.group(1), re.S | re.M)
    assert block, f"README's {heading!r} has no {lang} block"
    return block.group(1)


def command_lines(block: str) -> list[str]:
    return [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    env.update(HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1", COLUMNS="120")
    return env


def _run(line: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", "-c", line], cwd=cwd, env=_env(), capture_output=True, text=True,
                          timeout=900)


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=_env(), capture_output=True,
                          text=True, timeout=900)


@pytest.fixture(scope="module")
def what_it_does(tmp_path_factory):
    """Every line of "What it does", run in order in one temporary folder."""
    folder = tmp_path_factory.mktemp("readme")
    results = []
    for line in command_lines(readme_block("What it does", "bash")):
        r = _run(line, folder)
        results.append((line, r.returncode, r.stdout + r.stderr))
    return folder, results


def test_what_it_does_runs_line_by_line(what_it_does):
    _, results = what_it_does
    assert len(results) >= 12
    failed = [f"{line}\n  -> exit {rc}: {out[-1500:]}" for line, rc, out in results if rc != 0]
    assert not failed, "\n".join(failed)


def test_what_it_does_says_what_the_lines_do(what_it_does):
    """The comments' claims: the re-run converts nothing, --mcap converts nothing again and
    adds every MCAP file, the merge equals the unsharded run."""
    folder, results = what_it_does
    out = {line: text for line, _, text in results}
    converts = [text for line, text in out.items() if line.startswith("hands-data convert session/ --out ds/")]
    assert re.search(r"\b0 converted, (\d+) unchanged", converts[1]), converts[1]
    n = int(re.search(r"\b(\d+) converted", converts[0]).group(1))
    assert re.search(rf"\b0 converted, {n} unchanged, 0 failed.*{n} MCAP files added",
                     converts[2].replace("\n", " ")), converts[2]
    assert len(list((folder / "ds" / "mcap").glob("*.mcap"))) == n
    merged, ds = folder / "merged", folder / "ds"
    for rel in ("takes.parquet", "handovers.parquet", "utterances.parquet"):
        assert (merged / rel).read_bytes() == (ds / rel).read_bytes(), rel
    for p in (merged / "frames").glob("*.parquet"):
        assert p.read_bytes() == (ds / "frames" / p.name).read_bytes(), p.name


def test_library_snippet_runs_on_the_files_of_what_it_does(what_it_does):
    folder, _ = what_it_does
    r = _python(readme_block("Library", "python"), folder)
    assert r.returncode == 0, r.stderr


def test_pandas_snippet_runs_after_the_first_of_the_two_commands(tmp_path):
    """The first of "The two commands" (its last step, the conversion of the bundled example),
    then the "pandas access" snippet, in a folder holding the repository's examples/."""
    setup = readme_block("The two commands", "bash")
    convert = setup.strip().splitlines()[0].split("&&")[-1].strip()
    assert convert.startswith(".venv/bin/hands-data convert examples/session"), convert
    (tmp_path / "examples").symlink_to(REPO / "examples")
    (tmp_path / ".venv").mkdir()
    (tmp_path / ".venv" / "bin").symlink_to(BIN)
    r = _run(convert, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    r = _python(readme_block("pandas access", "python"), tmp_path)
    assert r.returncode == 0, r.stderr
