"""Small JSON object files (manifests, take.json) read as untrusted input."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hands_data.domain.records import WriterHolder
from hands_data.errors import DatasetError, InputError
from hands_data.io.jsonfile import read_json_object, read_state_file


def test_reads_an_object_with_or_without_bom(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    p.write_bytes(b'\xef\xbb\xbf{"a": 1}')
    assert read_json_object(p, InputError, max_bytes=100) == {"a": 1}


@pytest.mark.parametrize(("content", "pattern"), [
    (b'{"a": 1,\n "b": }', r"a.json: line 2: invalid JSON"),
    (b"[1, 2]", r"a.json: expected a JSON object, found list"),
    (b'{"a": "\xff"}', r"a.json: not UTF-8 \(byte 7\)"),
    (b"{" + b" " * 200 + b"}", r"a.json: larger than 100 bytes"),
])
def test_bad_files_name_the_file_and_the_problem(tmp_path: Path, content: bytes, pattern: str) -> None:
    p = tmp_path / "a.json"
    p.write_bytes(content)
    with pytest.raises(DatasetError, match=pattern) as info:
        read_json_object(p, DatasetError, max_bytes=100)
    assert info.value.path == p


def test_unreadable_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    d = tmp_path / "a.json"
    d.mkdir()  # a folder where the file should be
    with pytest.raises(InputError, match=r"a.json: is a folder, not a regular file"):
        read_json_object(d, InputError, max_bytes=1 << 20)


def test_deep_nesting_is_an_error_not_a_recursion_error(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    p.write_bytes(b"[" * 100_000)
    with pytest.raises(DatasetError, match=r"a.json: invalid JSON \(nested too deeply\)"):
        read_json_object(p, DatasetError, max_bytes=1 << 20)


# --- a writer's state files (holder, journal, stat cache): None when not to be trusted -------
def test_a_state_file_is_parsed(tmp_path: Path) -> None:
    p = tmp_path / "state.json"
    p.write_bytes(b'{"a": 1}')
    assert read_state_file(p, lambda raw: raw.decode(), max_bytes=100) == '{"a": 1}'


@pytest.mark.parametrize("make", [
    pytest.param(lambda p: None, id="missing"),
    pytest.param(lambda p: p.mkdir(), id="a folder"),
    pytest.param(lambda p: os.mkfifo(p), id="a FIFO (never opened: no hang)"),
    pytest.param(lambda p: p.write_bytes(b"{" + b" " * 200 + b"}"), id="too large"),
    pytest.param(lambda p: p.write_bytes(b'{"pid": "x"}'), id="invalid record"),
    pytest.param(lambda p: p.write_bytes(b"[1]"), id="not an object"),
    pytest.param(lambda p: p.write_bytes(b"\xff"), id="not UTF-8"),
    pytest.param(lambda p: p.write_bytes(b"[" * 100_000), id="nested too deeply"),
])
def test_a_state_file_not_to_trust_is_none(tmp_path: Path, make) -> None:
    p = tmp_path / "holder.json"
    make(p)
    assert read_state_file(p, WriterHolder.model_validate_json, max_bytes=100) is None


def test_a_state_file_that_is_a_link_is_not_followed(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_bytes(b"{}")
    (tmp_path / "state.json").symlink_to(real)
    assert read_state_file(tmp_path / "state.json", bytes, max_bytes=100) is None
    assert read_state_file(real, bytes, max_bytes=100) == b"{}"
