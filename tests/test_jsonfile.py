"""Small JSON object files (manifests, take.json) read as untrusted input."""

from __future__ import annotations

from pathlib import Path

import pytest

from hands_data.errors import DatasetError, InputError
from hands_data.io.jsonfile import read_json_object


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
