"""Binary FBX zlib arrays are inflated after the parse, in a thread pool for a large file
(issue 24): the same document as inflating each array where it stands, and the same first
error, in file order, for a corrupt array before a record that is broken too."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from hands_data.errors import FbxParseError
from hands_data.io.fbx import binary as fbx_binary
from hands_data.io.fbx import parse_fbx, read_fbx, write_fbx
from hands_data.io.fbx.tree import FbxNode

from .test_fbx_bad_input import _corrupt_zlib, small_motion


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fbx-inflate") / "good.fbx"
    write_fbx({"Dan": small_motion(300), "Eve": small_motion(300)}, path)
    return path


def _values(node: FbxNode) -> list:
    out: list = []
    for v in node.values:
        out.append(("array", v.dtype.str, v.tobytes()) if isinstance(v, np.ndarray) else v)
    return [node.name, out, [_values(c) for c in node.children]]


def _pooled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fbx_binary, "_POOL_MIN_BYTES", 0)
    monkeypatch.setattr(fbx_binary, "idle_cpus", lambda limit=None: 4)


def test_pool_gives_the_same_document_as_inflating_in_order(good: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    serial = _values(parse_fbx(good).root)
    _pooled(monkeypatch)
    pooled = _values(parse_fbx(good).root)
    assert pooled == serial

    def placeholders(node: FbxNode) -> int:
        return sum(v is fbx_binary._PLACEHOLDER for v in node.values) + sum(map(placeholders, node.children))

    assert placeholders(parse_fbx(good).root) == 0  # every array put in its place


def test_identical_payloads_are_one_array(good: Path) -> None:
    doc = parse_fbx(good)
    times = [c.first("KeyTime").values[0] for c in doc.root.first("Objects").all("AnimationCurve")]
    assert len(times) > 2 and all(t is times[0] for t in times)  # every curve keys the same frames


@pytest.mark.parametrize("pool", [False, True])
def test_a_corrupt_array_before_a_broken_record_is_reported_first(
    good: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, pool: bool,
) -> None:
    if pool:
        _pooled(monkeypatch)
    bad = _corrupt_zlib(good.read_bytes())
    p = tmp_path / "bad.fbx"
    p.write_bytes(bad)
    with pytest.raises(FbxParseError, match="zlib") as only_zlib:
        read_fbx(p)
    # and a truncation after it: the corrupt array, earlier in the file, is still what is named
    p.write_bytes(bytes(bad[: len(bad) - 200]))
    with pytest.raises(FbxParseError, match="zlib") as both:
        read_fbx(p)
    assert str(both.value) == str(only_zlib.value)


def test_a_broken_record_alone_is_reported(good: Path, tmp_path: Path) -> None:
    data = good.read_bytes()
    p = tmp_path / "cut.fbx"
    p.write_bytes(data[: len(data) - 200])
    with pytest.raises(FbxParseError) as ei:
        read_fbx(p)
    assert "zlib" not in str(ei.value)


def test_look_alike_payloads_are_compared_with_a_bounded_number_of_others() -> None:
    """Payloads that share the look-up key (type, length, size, first and last 16 bytes) but
    differ inside are each compared whole with at most ``_SHARE_MAX_CANDIDATES`` others, so a
    file made of many look-alikes costs time linear in its size; identical payloads still give
    one array."""
    n_bytes, length = 64, 4
    head, tail = bytes(range(16)), bytes(range(100, 116))
    payloads = [head + bytes([i]) * (n_bytes - 32) + tail for i in range(40)]
    records = [b"d" + struct.pack("<III", length, 1, n_bytes) + p for p in payloads + payloads[:3]]
    data = b"".join(records)
    parser = fbx_binary._Parser(data, None, 7500)
    node = FbxNode("Look", [])
    jobs, at = [], 0
    for r in records:
        jobs.append(parser.parse_array(node, ord("d"), at, len(data)))
        at += len(r)
    (cands,) = parser.shared.values()
    assert len(cands) == fbx_binary._SHARE_MAX_CANDIDATES
    assert len({id(j) for j in jobs[:40]}) == 40  # every distinct payload its own array
    assert [jobs[40 + i] is jobs[i] for i in range(3)] == [True, True, True]  # kept ones are shared
    assert len(parser.pending) == 40
