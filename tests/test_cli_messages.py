"""What the command line says: every command's help in the same words, the card and the README
naming only commands that exist, flags, hints, progress bars and plural words, the sync report
of a dataset mixing takes with and without audio, and lenient notes with a dropped audio."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from hands_data._version import __version__
from hands_data.cli import commands  # noqa: F401  (registers the commands)
from hands_data.cli.app import app

REPO = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _click():
    return typer.main.get_command(app)


def _commands() -> dict:
    return dict(_click().commands)


def run(*args: object):
    return runner.invoke(app, [str(a) for a in args])


# --- help: one word for each option, arguments as users see them ----------------------------
@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_command_help_reads_the_same_way(name):
    for flag in ("-h", "--help"):
        r = run(name, flag)
        assert r.exit_code == 0, r.output
        usage = next(line for line in r.output.splitlines() if "Usage:" in line)
        assert "{" not in usage and "<" not in usage, usage  # DATASET, not {out}
        for noise in ("<bool>", "<list", "<path>", "<str>", "<int>", "<float>", "no-force",
                      "--no-lenient", "--no-mcap", "--no-check", "--overwrite", "--output"):
            assert noise not in r.output, (name, noise)
    cmd = _commands()[name]
    for p in cmd.params:
        if p.param_type_name == "argument":
            assert p.metavar and p.metavar.isupper() and "_" not in p.metavar, (name, p.name)
        elif not p.hidden:
            if getattr(p, "is_flag", False):
                assert not p.secondary_opts, (name, p.opts, p.secondary_opts)  # one form only
                assert p.default is False, (name, p.opts)  # on by default: a --no-... flag
            if "-o" in p.opts:
                assert "--out" in p.opts, (name, p.opts)
            if "-f" in p.opts:
                assert "--frame" in p.opts, (name, p.opts)
            assert not {"--overwrite", "--output"} & set(p.opts), (name, p.opts)


def test_dataset_arguments_are_called_dataset():
    for name in ("export-mcap", "snapshot", "sync-report", "split"):
        first = next(p for p in _commands()[name].params if p.param_type_name == "argument")
        assert first.metavar == "DATASET", name


def test_top_level_help_version_and_h():
    r = run("-h")
    assert r.exit_code == 0 and "Usage:" in r.output
    assert "<bool>" not in r.output
    r = run("--version")
    assert r.exit_code == 0 and r.output.strip() == f"hands-data {__version__}"
    # the description advertises no command that is not registered
    description = _click().help or ""
    names = set(_commands())
    for word in ("analyse", "model", "stats", "train-reference", "evaluate"):
        if word not in names:
            assert word not in description.lower(), word


def _named_commands(text: str) -> set[str]:
    """The commands named in the code of a Markdown text (blocks and spans)."""
    blocks = re.findall(r"```.*?```", text, re.S)
    spans = re.findall(r"`[^`\n]+`", re.sub(r"```.*?```", "", text, flags=re.S))
    lines = [line.split(" #")[0] for b in blocks for line in b.splitlines()]  # not the comments
    return {m for c in lines + spans for m in re.findall(r"hands-data ([a-z][a-z-]*)", c)}


def test_the_card_and_the_readme_name_only_commands_that_exist(synthetic):
    from hands_data.export.card import CARD_COMMANDS

    names = set(_commands())
    card = (synthetic.converted().root / "README.md").read_text()
    assert _named_commands(card) and _named_commands(card) <= names, _named_commands(card) - names
    assert {c.split()[1] for c, _ in CARD_COMMANDS} <= names
    readme = (REPO / "README.md").read_text()
    assert _named_commands(readme) <= names, _named_commands(readme) - names


# --- flags, hints, words -----------------------------------------------------------------------
def test_synth_force_and_the_deprecated_overwrite(tmp_path):
    out = tmp_path / "s"
    out.mkdir()
    (out / "mine.txt").write_text("x")
    r = run("synth", out, "--pairings", 1, "--activities", 1, "-j", 1)
    assert r.exit_code == 2 and "--force" in r.output
    assert "overwrite=True" not in r.output and "--overwrite" not in r.output
    assert "━" not in r.output  # no empty progress bar before the error
    r = run("synth", out, "--pairings", 1, "--activities", 1, "-j", 1, "--force")
    assert r.exit_code == 0, r.output
    assert "1 take ->" in r.output and "eta" in r.output  # singular; time remaining
    r = run("synth", out, "--pairings", 1, "--activities", 1, "-j", 1, "--overwrite")
    assert r.exit_code == 0, r.output
    assert "--overwrite is deprecated" in r.output and "use --force" in r.output


def test_no_empty_bar_before_an_argument_error(tmp_path):
    for args in (["convert", tmp_path / "nope", "-o", tmp_path / "o"],
                 ["convert", tmp_path, "-o", tmp_path / "o", "--shard", "9"],
                 ["merge", tmp_path / "a", "-o", tmp_path / "m"],
                 ["export-mcap", tmp_path / "nope"]):
        r = run(*args)
        assert r.exit_code == 2, (args, r.output)
        assert "━" not in r.output, (args, r.output)
        assert "Traceback" not in r.output


@pytest.fixture(scope="module")
def converted(synthetic, tmp_path_factory):
    """The small synthetic session converted by the CLI, with and without --mcap."""
    out = tmp_path_factory.mktemp("cli") / "ds"
    r = run("convert", synthetic.session(), "-o", out, "-j", 1)
    assert r.exit_code == 0, r.output
    return out, r.output


def test_convert_bar_shows_time_remaining(converted):
    _, output = converted
    assert "convert" in output and "━" in output and "eta" in output


def test_merge_has_a_progress_bar_and_plural_words(synthetic, tmp_path):
    shards = []
    for i in range(2):
        d = tmp_path / f"s{i}"
        assert run("convert", synthetic.session(), "-o", d, "-j", 1, "--shard", f"{i}/2").exit_code == 0
        shards.append(d)
    r = run("merge", *shards, "-o", tmp_path / "m")
    assert r.exit_code == 0, r.output
    assert "merge" in r.output and "━" in r.output and "eta" in r.output
    assert "merged 2 shards: 4 takes" in r.output


def test_export_mcap_and_snapshot_words(converted, tmp_path):
    out, _ = converted
    take = "P01-P02_mount-mic"
    r = run("export-mcap", out, "--take", take, "--no-audio")
    assert r.exit_code == 0, r.output
    assert "1 MCAP file (" in r.output
    r = run("export-mcap", out, "--take", take)
    assert r.exit_code == 2 and "1 MCAP file exists" in r.output and "(pass --force" in r.output
    r = run("snapshot", out, take, "-o", tmp_path / "a.glb")
    assert r.exit_code == 0 and (tmp_path / "a.glb").is_file(), r.output
    r = run("snapshot", out, take, "--out", tmp_path / "b.glb")
    assert r.exit_code == 0 and (tmp_path / "b.glb").is_file(), r.output
    r = run("snapshot", out, take, "--output", tmp_path / "c.glb")  # the old name, for a release
    assert r.exit_code == 0 and (tmp_path / "c.glb").is_file() and "--output is deprecated" in r.output
    r = run("snapshot", out, take)
    assert r.exit_code == 2 and "--out" in r.output


# --- sync-report of takes with and without audio -----------------------------------------------
def test_sync_report_of_a_dataset_mixing_takes_with_and_without_audio(synthetic, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(synthetic.session(), src)
    first, second = sorted((src / "P01-P02").iterdir())
    (first / "audio.wav").unlink()
    (second / "audio.wav").write_bytes(b"RIFF junk")
    for extra in ([], ["--lenient"]):
        out = tmp_path / f"out{len(extra)}"
        assert run("convert", src, "-o", out, "-j", 1, *extra).exit_code == 0
        r = run("sync-report", out)
        assert r.exit_code == 0, r.output
        assert "MarkupError" not in r.output and "Traceback" not in r.output
        assert "no-audio" in r.output and "failed" in r.output and "nan" not in r.output
        assert "not a readable WAV" in r.output


# --- lenient notes, a dropped audio, the summary -----------------------------------------------
def _frames_mismatch(take: Path) -> None:
    p = take / "primary.bvh"
    text = p.read_text()
    n = int(re.search(r"^Frames:\s*(\d+)", text, re.M).group(1))
    p.write_text(re.sub(r"^Frames:\s*\d+", f"Frames: {n + 1}", text, count=1, flags=re.M))


def test_lenient_notes_are_clean_and_the_summary_says_so(synthetic, tmp_path):
    """Run as a user runs it (a process of its own, worker processes): no Python warning
    lines, each note printed, the dropped audio named, the summary says notes were recorded."""
    src = tmp_path / "src"
    shutil.copytree(synthetic.session(), src)
    first, second = sorted((src / "P01-P02").iterdir())
    _frames_mismatch(first)
    (second / "audio.wav").write_bytes(b"RIFF junk")
    exe = Path(sys.executable).parent / "hands-data"
    if not exe.is_file():
        pytest.skip(f"the hands-data script is not installed beside {sys.executable}")
    strict = subprocess.run([str(exe), "convert", str(src), "-o", str(tmp_path / "strict"), "-j", "2"],
                            capture_output=True, text=True, timeout=600)
    assert strict.returncode == 1
    assert re.search(r"failed P01-P02_\S+: .*Frames:.*\(--lenient accepts this\)", strict.stderr), strict.stderr
    assert "lenient=True" not in strict.stderr
    r = subprocess.run([str(exe), "convert", str(src), "-o", str(tmp_path / "out"), "-j", "2", "--lenient"],
                       capture_output=True, text=True, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    assert "HandsDataWarning" not in out and "warnings.warn" not in out and ".py:" not in out, out
    assert re.search(rf"note P01-P02_{first.name}: .*primary\.bvh: Frames: said", out), out
    assert re.search(rf"not synchronised P01-P02_{second.name}: .*audio\.wav: not a readable WAV", out), out
    summary = next(line for line in out.splitlines() if " converted, " in line)
    assert re.search(r"notes recorded for \d+ takes", summary) and "1 take not synchronised" in summary, summary
