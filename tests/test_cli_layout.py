"""The CLI's layout: the command list in workflow order, one sentence per command without
mid-phrase breaks, and progress bars that keep their counts and times at 80 columns."""

from __future__ import annotations

import io
import re

import pytest
from rich.console import Console
from typer.testing import CliRunner

from hands_data.cli.app import WORKFLOW, progress_bar, short_help
from hands_data.cli.main import app


def _command_list(columns: int) -> list[tuple[str, str]]:
    r = CliRunner().invoke(app, ["--help"], env={"COLUMNS": str(columns)}, terminal_width=columns)
    assert r.exit_code == 0, r.output
    body = r.output.split("Commands")[1]
    rows: list[tuple[str, str]] = []
    for line in body.splitlines():
        m = re.match(r"^│ (\S+)?\s+(.*?)\s*│$", line)
        if not m:
            continue
        name, text = m.groups()
        if name:
            rows.append((name, text))
        elif rows:
            rows[-1] = (rows[-1][0], rows[-1][1] + " " + text)
    return rows


def test_the_command_list_follows_the_workflow() -> None:
    names = [n for n, _ in _command_list(100)]
    known = [n for n in WORKFLOW if n in names]
    assert names[: len(known)] == known
    assert names.index("convert") < names.index("stats") < names.index("train-reference") < names.index("evaluate")


@pytest.mark.parametrize("columns", [80, 120])
def test_each_command_has_one_sentence_in_the_list(columns: int) -> None:
    rows = _command_list(columns)
    assert len(rows) == len(app.registered_commands)
    for name, text in rows:
        assert text.endswith((".", ")")), (name, text)
        assert ". " not in text, (name, text)  # one sentence, not the docstring's paragraph


def test_short_help_joins_the_first_sentence() -> None:
    doc = """Counts, durations and quality, beside
    the paper's figures. The dataset is read under its lock.

    More text."""
    assert short_help(doc) == "Counts, durations and quality, beside the paper's figures."
    assert short_help("One line only") == "One line only"
    assert short_help(None) is None


@pytest.mark.parametrize("width", [80, 100])
def test_progress_keeps_counts_and_times_at_narrow_widths(width: int) -> None:
    p = progress_bar("train-reference")
    p.add_task("svae epoch 3/140 loss 0.1234 rec 0.1000 kl 0.0234", total=390, completed=5)
    out = io.StringIO()
    Console(width=width, file=out, color_system=None).print(p.make_tasks_table(p.tasks))
    line = out.getvalue()
    assert "5/390" in line and re.search(r"\d:\d\d:\d\d eta [-\d]:[-\d]{2}:[-\d]{2}", line), line
    assert "…" not in line.split("eta")[0], line  # nothing before the text is cut


def test_a_list_ends_with_an_ellipsis_only_when_cut() -> None:
    from hands_data.errors import listing

    assert listing(["a", "b", "c"]) == "a, b, c"
    assert listing([f"t{i}" for i in range(8)]) == ", ".join(f"t{i}" for i in range(8))
    assert listing([f"t{i}" for i in range(11)]) == ", ".join(f"t{i}" for i in range(8)) + ", … and 3 more"


def test_snapshot_and_export_mcap_list_the_takes_alike(synthetic) -> None:
    from hands_data.errors import DatasetError
    from hands_data.export.from_dataset import export_dataset_mcap

    ds = synthetic.converted()
    with pytest.raises(DatasetError) as a:
        ds.actors("nosuch")  # what snapshot reads first
    with pytest.raises(DatasetError) as b:
        export_dataset_mcap(ds.root, ["nosuch"])
    tail = "no take 'nosuch'; takes: " + ", ".join(ds.take_ids)
    assert str(a.value).endswith(tail) and str(b.value).endswith(tail)


def test_a_checkpoint_follows_the_umask_like_every_output(tmp_path) -> None:
    import os

    torch = pytest.importorskip("torch")
    from hands_data.models.checkpoint import write_checkpoint

    mask = os.umask(0)
    os.umask(mask)
    write_checkpoint(tmp_path / "a.safetensors", {"m": torch.nn.Linear(2, 2)}, {"kind": "x"})
    (tmp_path / "b.txt").write_text("x")  # what open() gives a file under this umask
    assert (tmp_path / "a.safetensors").stat().st_mode & 0o777 == (tmp_path / "b.txt").stat().st_mode & 0o777
    assert (tmp_path / "a.safetensors").stat().st_mode & 0o777 == 0o666 & ~mask
