"""Output folders hands-data may write and replace, user-named files read with a bound, the
reader lock beside the writer lock, and error text that is safe to print on one line."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hands_data.bounded import read_bounded
from hands_data.errors import (
    DatasetLockedError,
    HandsDataError,
    InputError,
    OutputExistsError,
    OutputPlaceError,
    printable,
    shorten,
    validation_summary,
)
from hands_data.store.locking import lock_is_held, reader_lock, writer_lock
from hands_data.store.outputs import (
    MARKER_NAME,
    check_output_folder,
    container_of,
    output_status,
    read_marker,
    write_marker,
)


def _fail(problem: str) -> InputError:
    return InputError(f"the file: {problem}")


def _tree_digest(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and not p.is_symlink()}


# --- bounded reads ---------------------------------------------------------------------------
def test_read_bounded_reads_a_regular_file_and_a_link_to_one(tmp_path: Path) -> None:
    f = tmp_path / "c.yaml"
    f.write_bytes(b"a: 1\n")
    (tmp_path / "link.yaml").symlink_to(f)
    assert read_bounded(f, max_bytes=5, fail=_fail) == b"a: 1\n"
    assert read_bounded(tmp_path / "link.yaml", max_bytes=5, fail=_fail) == b"a: 1\n"


@pytest.mark.parametrize("make, words", [
    (lambda p: os.mkfifo(p), "FIFO"),
    (lambda p: p.mkdir(), "folder"),
    (lambda p: p.symlink_to("/dev/zero"), "character device"),
    (lambda p: None, "no such file"),
])
def test_read_bounded_refuses_what_is_not_a_regular_file_without_blocking(tmp_path: Path, make, words,
                                                                          no_hang) -> None:
    p = tmp_path / "x"
    make(p)
    with pytest.raises(InputError, match=words):  # a FIFO without a writer would block for ever
        read_bounded(p, max_bytes=1 << 20, fail=_fail)


def test_read_bounded_reads_at_most_the_limit(tmp_path: Path) -> None:
    p = tmp_path / "big"
    p.write_bytes(b"x" * 1001)
    with pytest.raises(InputError, match="larger than 1000 bytes"):
        read_bounded(p, max_bytes=1000, fail=_fail)
    assert read_bounded(p, max_bytes=1001, fail=_fail) == b"x" * 1001


# --- error text ------------------------------------------------------------------------------
def test_printable_escapes_control_characters_and_cuts() -> None:
    s = printable("take \x1b[2J\x1b[Herror: fake\nline\r" + "y" * 5000, limit=100)
    assert "\x1b" not in s and "\n" not in s and "\r" not in s
    assert "\\x1b[2J" in s and "\\n" in s
    assert s.endswith("more characters)") and len(s) < 200


def test_shorten_describes_large_values_without_building_them() -> None:
    assert shorten("z" * 10**6).endswith("(1000000 characters)")
    assert len(shorten("z" * 10**6)) < 150
    assert shorten(2**100_000).startswith("an integer of about 30103")
    assert shorten([[1] * 3] * 10**6) == "a list of 1000000 items"
    assert shorten({"a": 1}) == "an object of 1 key"


def test_validation_summary_is_one_line_naming_the_key() -> None:
    from pydantic import BaseModel, ValidationError

    class M(BaseModel):
        a: int
        b: list[int]

    with pytest.raises(ValidationError) as e:
        M.model_validate({"a": "x" * 5000, "b": [1, "q"]})
    line = validation_summary(e.value)
    assert "\n" not in line and "http" not in line
    assert line.startswith("key a: ") and "and 1 more problem" in line
    assert len(line) < 300


def test_cli_error_line_is_safe_to_print() -> None:
    from hands_data.cli.app import error_line

    e = HandsDataError("take \x1b[31mP01\x1b[0m: bad\n" + "v" * 300_000)
    line = error_line(e)
    assert "\x1b" not in line and "\n" not in line and len(line) < 2100


# --- output folders --------------------------------------------------------------------------
@pytest.fixture
def dataset(synthetic, tmp_path: Path) -> Path:
    ds = tmp_path / "ds"
    shutil.copytree(synthetic.converted().root, ds)
    return ds


def test_a_new_or_empty_folder_is_fine_and_an_own_output_needs_force(tmp_path: Path) -> None:
    check_output_folder(tmp_path / "new", "lerobot", force=False)
    (tmp_path / "empty").mkdir()
    check_output_folder(tmp_path / "empty", "lerobot", force=False)
    own = tmp_path / "own"
    own.mkdir()
    (own / "data.parquet").write_bytes(b"x")
    write_marker(own, "lerobot")
    with pytest.raises(OutputExistsError) as e:
        check_output_folder(own, "lerobot", force=False)
    assert e.value.remedy == "force" and not isinstance(e.value, OutputPlaceError)
    check_output_folder(own, "lerobot", force=True)


def test_force_never_replaces_a_folder_hands_data_did_not_make(tmp_path: Path) -> None:
    user = tmp_path / "mine"
    (user / "meta").mkdir(parents=True)
    (user / "meta" / "info.json").write_text("{}")
    (user / "precious.txt").write_text("thesis")
    (user / "mystuff").mkdir()
    before = _tree_digest(user)
    with pytest.raises(OutputPlaceError, match=r"did not make.*precious\.txt") as e:
        check_output_folder(user, "lerobot", force=True)
    assert e.value.remedy is None  # no --force hint: force would not be allowed either
    assert _tree_digest(user) == before


def test_an_output_of_another_kind_is_refused(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "x").write_text("1")
    write_marker(run, "run")
    with pytest.raises(OutputPlaceError, match="holds a reference-model run, not a LeRobot export"):
        check_output_folder(run, "lerobot", force=True)


def test_a_link_as_output_is_refused(tmp_path: Path) -> None:
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    with pytest.raises(OutputPlaceError, match="symbolic link"):
        check_output_folder(tmp_path / "link", "stats-report", force=True, flag="--report")
    assert (tmp_path / "link").is_symlink()


def test_outputs_inside_a_dataset_or_an_output_are_refused(dataset: Path, tmp_path: Path) -> None:
    for inside in (dataset / "frames", dataset / "frames" / "lr", dataset / "report"):
        with pytest.raises(OutputPlaceError, match="inside a dataset"):
            check_output_folder(inside, "lerobot", force=True)
    with pytest.raises(OutputPlaceError, match="is a dataset"):
        check_output_folder(dataset, "lerobot", force=True)
    # through a link to the dataset: still inside it
    (tmp_path / "via").symlink_to(dataset)
    with pytest.raises(OutputPlaceError, match="inside a dataset"):
        check_output_folder(tmp_path / "via" / "lr", "lerobot", force=False)
    run = tmp_path / "run"
    run.mkdir()
    write_marker(run, "run")
    with pytest.raises(OutputPlaceError, match="inside a reference-model run"):
        check_output_folder(run / "report", "stats-report", force=False)
    assert container_of(tmp_path / "elsewhere") is None


def test_a_marker_says_whether_its_output_is_stale(dataset: Path, tmp_path: Path) -> None:
    from hands_data.store.outputs import manifest_sha256

    out = tmp_path / "lr"
    out.mkdir()
    write_marker(out, "lerobot", dataset=dataset, manifest=manifest_sha256(dataset))
    text = (out / MARKER_NAME).read_bytes()
    write_marker(out, "lerobot", dataset=dataset, manifest=manifest_sha256(dataset))
    assert (out / MARKER_NAME).read_bytes() == text  # the same inputs, the same bytes
    assert read_marker(out).dataset == "../ds"
    assert output_status(out).stale is False
    m = dataset / "dataset.json"
    m.write_bytes(m.read_bytes() + b" ")
    st = output_status(out)
    assert st.stale is True and "stale" in st.describe()


# --- reader and writer locks -----------------------------------------------------------------
def test_readers_share_the_dataset_and_exclude_a_writer(dataset: Path) -> None:
    with reader_lock(dataset, "stats"), reader_lock(dataset, "export-lerobot"):
        assert not lock_is_held(dataset)  # readers are not a writer
        with pytest.raises(DatasetLockedError, match="reading this dataset") as e:
            with writer_lock(dataset, "convert"):
                pass
        assert e.value.reading
    with writer_lock(dataset, "convert"):
        assert lock_is_held(dataset)
        with pytest.raises(DatasetLockedError, match="another hands-data process is writing"):
            with reader_lock(dataset, "stats"):
                pass
    with reader_lock(dataset, "stats"):
        pass  # free again


def test_a_reader_in_another_process_blocks_convert(dataset: Path, synthetic) -> None:
    code = ("import sys, time; from hands_data.store.locking import reader_lock\n"
            "with reader_lock(sys.argv[1], 'stats'):\n    print('held', flush=True); time.sleep(30)\n")
    p = subprocess.Popen([sys.executable, "-c", code, str(dataset)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        before = _tree_digest(dataset)
        r = subprocess.run([str(Path(sys.executable).with_name("hands-data")), "convert",
                            str(synthetic.session()), "--out", str(dataset), "--force"],
                           capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert "reading this dataset" in r.stderr and "Traceback" not in r.stderr
        assert _tree_digest(dataset) == before
    finally:
        p.kill()
        p.wait()
