"""Binary FBX parser: bytes to an :class:`~hands_data.io.fbx.tree.FbxNode` tree.

Layout (Kaydara FBX Binary, versions 6100..7700): a 27-byte header (magic, ``0x1A 0x00``,
``uint32`` version), then node records. A record is ``end_offset, n_values, values_bytes``
(``uint32`` each below version 7500, ``uint64`` from 7500), a ``uint8`` name length and the
name, the values, then child records closed by an all-zero record. Scalars are ``Y`` i16,
``C`` bool or char (kept as a 1-character ``str``), ``I`` i32, ``F`` f32, ``D`` f64, ``L`` i64; ``S`` string and
``R`` raw bytes are length-prefixed; arrays ``f d l i b`` are ``length, encoding (0 raw, 1 zlib), byte_length``
then the data, decoded with ``np.frombuffer`` (and ``zlib``: the compressed arrays are inflated
once the records are parsed, in a thread pool for a large file where CPUs are idle, since zlib
releases the GIL).

Every length read from the file is checked against the bytes that are left before it is used,
and decompressed arrays are bounded by zlib's maximum ratio, so a corrupt or hostile file
gives an :class:`~hands_data.errors.FbxParseError` (file, byte offset, node path), never a
crash, a hang or a huge allocation.
"""

from __future__ import annotations

import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hands_data.cpus import idle_cpus
from hands_data.errors import FbxParseError
from hands_data.io.fbx.tree import MAX_NODE_DEPTH, FbxDocument, FbxNode

__all__ = ["BINARY_MAGIC", "parse_binary", "MIN_VERSION"]

BINARY_MAGIC = b"Kaydara FBX Binary  \x00"
#: Oldest binary version read: FBX 6.1 (6100). Older files (FBX 5.x, 6.0) are refused.
MIN_VERSION = 6100
MAX_VERSION = 7999

_ARRAY_DTYPES: dict[int, np.dtype[Any]] = {
    ord("f"): np.dtype("<f4"),
    ord("d"): np.dtype("<f8"),
    ord("l"): np.dtype("<i8"),
    ord("i"): np.dtype("<i4"),
    ord("b"): np.dtype("u1"),
}
_SCALARS = {
    ord("Y"): struct.Struct("<h"),
    ord("I"): struct.Struct("<i"),
    ord("F"): struct.Struct("<f"),
    ord("D"): struct.Struct("<d"),
    ord("L"): struct.Struct("<q"),
}
_U32 = struct.Struct("<I")
_ARRAY_HEADER = struct.Struct("<III")
_HEAD32 = struct.Struct("<III")
_HEAD64 = struct.Struct("<QQQ")
#: zlib cannot expand data by more than about 1032:1; anything claiming more is corrupt.
_ZLIB_MAX_RATIO = 1100
#: Compressed arrays up to this size are decoded once per distinct payload.
_SHARE_MAX_BYTES = 1 << 20
#: Distinct payloads kept per look-up key (type, length, size, first and last 16 bytes): each
#: array is compared whole with at most this many, so the look-up stays linear in the file's
#: size however many arrays a file makes look alike.
_SHARE_MAX_CANDIDATES = 4
#: Compressed bytes from which the arrays are inflated in a thread pool (zlib releases the GIL).
_POOL_MIN_BYTES = 1 << 20
_MAX_THREADS = 8
#: Stands for a zlib array in its node's values until the parse is done.
_PLACEHOLDER = np.empty(0, dtype=np.uint8)


@dataclass(eq=False)
class _Inflate:
    """A zlib array found while parsing, inflated after the parse (in a pool when large)."""

    node: FbxNode
    code: int
    at: int  # byte offset of the value
    length: int
    payload: memoryview
    limit: int  # bytes inflated at most: one more than the array needs
    slots: list[tuple[list, int]]  # (values list, index) that this array fills
    raw: bytes | None = None
    problem: str | None = None

    def run(self) -> None:
        try:
            self.raw = zlib.decompressobj().decompress(self.payload, self.limit)
        except zlib.error as exc:
            self.problem = f"corrupt zlib array data ({exc})"


def _inflate_all(jobs: list[_Inflate]) -> None:
    """Run every job: in a thread pool (chunks in file order) when there is enough to inflate."""
    total = sum(len(j.payload) for j in jobs)
    threads = max(1, min(idle_cpus(_MAX_THREADS), len(jobs)))
    if threads == 1 or total < _POOL_MIN_BYTES:
        for j in jobs:
            j.run()
        return
    # contiguous runs of about equal compressed size, one per task, a few per thread
    n_tasks = threads * 4
    cuts, acc = [0], 0
    for i, j in enumerate(jobs):
        acc += len(j.payload)
        if acc * n_tasks >= total * len(cuts) and i + 1 < len(jobs):
            cuts.append(i + 1)
    cuts.append(len(jobs))

    def run_range(ab: tuple[int, int]) -> None:
        for j in jobs[ab[0]:ab[1]]:
            j.run()

    with ThreadPoolExecutor(threads) as ex:
        list(ex.map(run_range, [(a, b) for a, b in zip(cuts, cuts[1:], strict=False) if b > a]))


class _Parser:
    def __init__(self, data: bytes, path: Path | None, version: int) -> None:
        self.data = data
        self.view = memoryview(data)
        self.path = path
        self.size = len(data)
        self.version = version
        self.head = _HEAD64 if version >= 7500 else _HEAD32
        self.null_len = self.head.size + 1
        # total bytes that decompression may produce: bounded by the file's size
        self.inflate_budget = max(self.size, 1) * _ZLIB_MAX_RATIO
        self.shared: dict[tuple[int, int, int, bytes, bytes], list[tuple[bytes, _Inflate]]] = {}
        self.pending: list[_Inflate] = []

    def fail(self, problem: str, offset: int, node: FbxNode | None = None) -> FbxParseError:
        return FbxParseError(
            self.path, problem, offset=offset, node_path=node.path() if node is not None else None
        )

    def parse_children(self, start: int, end: int, parent: FbxNode, depth: int) -> int:
        """Parse records from ``start`` up to ``end``; return the position after the list."""
        pos = start
        head = self.head
        hsize = head.size
        while True:
            if pos + hsize + 1 > end:
                if parent.name == "" and pos == end:
                    raise self.fail(
                        "file ends after a complete top-level node but without the closing "
                        "null record: the file is truncated", pos,
                    )
                raise self.fail(
                    f"truncated node record: needs {hsize + 1} bytes, {max(end - pos, 0)} left",
                    pos, parent if parent.name else None,
                )
            node_end, n_values, values_len = head.unpack_from(self.view, pos)
            name_len = self.data[pos + hsize]
            if node_end == 0:
                if n_values or values_len or name_len:
                    raise self.fail("malformed null record", pos, parent if parent.name else None)
                return pos + self.null_len
            if node_end <= pos or node_end > end:
                raise self.fail(
                    f"node record ends at byte {node_end}, outside its parent "
                    f"(bytes {pos}..{end}); the file is truncated or corrupt",
                    pos, parent if parent.name else None,
                )
            name_start = pos + hsize + 1
            if name_start + name_len > node_end:
                raise self.fail("node name runs past the end of its record", pos, parent)
            name = self.data[name_start:name_start + name_len].decode("ascii", "replace")
            node = FbxNode(name, [], [], pos, parent)
            vstart = name_start + name_len
            vend = vstart + values_len
            if vend > node_end:
                raise self.fail(
                    f"values of {name!r} ({values_len} bytes) run past the end of the record",
                    pos, node,
                )
            if n_values > values_len:
                raise self.fail(
                    f"{name!r} claims {n_values} values in {values_len} bytes", pos, node
                )
            self.parse_values(node, vstart, vend, n_values)
            if vend < node_end:
                if depth >= MAX_NODE_DEPTH:
                    raise self.fail(f"nodes nested deeper than {MAX_NODE_DEPTH}", pos, node)
                after = self.parse_children(vend, node_end, node, depth + 1)
                if after != node_end:
                    raise self.fail(
                        f"children of {name!r} end at byte {after}, record says {node_end}", pos, node
                    )
            parent.children.append(node)
            pos = node_end

    def parse_values(self, node: FbxNode, pos: int, end: int, count: int) -> None:
        data = self.data
        out = node.values
        for _ in range(count):
            if pos >= end:
                raise self.fail(f"{node.name!r}: value list shorter than declared", pos, node)
            code = data[pos]
            pos += 1
            sc = _SCALARS.get(code)
            if code == ord("C"):
                # a bool in 7.x, a character in 6.1 animation keys ('L', 'U', 's', ...)
                if pos >= end:
                    raise self.fail(f"{node.name!r}: truncated C value", pos - 1, node)
                out.append(chr(data[pos]))
                pos += 1
            elif sc is not None:
                if pos + sc.size > end:
                    raise self.fail(f"{node.name!r}: truncated {chr(code)} value", pos - 1, node)
                out.append(sc.unpack_from(self.view, pos)[0])
                pos += sc.size
            elif code in (ord("S"), ord("R")):
                if pos + 4 > end:
                    raise self.fail(f"{node.name!r}: truncated string length", pos - 1, node)
                (n,) = _U32.unpack_from(self.view, pos)
                pos += 4
                if pos + n > end:
                    raise self.fail(
                        f"{node.name!r}: string of {n} bytes runs past the end of the record",
                        pos - 5, node,
                    )
                raw = data[pos:pos + n]
                out.append(raw.decode("utf-8", "replace") if code == ord("S") else raw)
                pos += n
            elif code in _ARRAY_DTYPES:
                arr = self.parse_array(node, code, pos - 1, end)
                if isinstance(arr, _Inflate):  # filled in when the parse is done
                    arr.slots.append((out, len(out)))
                    out.append(_PLACEHOLDER)
                else:
                    out.append(arr)
                pos += _ARRAY_HEADER.size + _ARRAY_HEADER.unpack_from(self.view, pos)[2]
            else:
                raise self.fail(
                    f"{node.name!r}: unknown value type code {code!r} ({chr(code)!r})", pos - 1, node
                )
        if pos != end:
            raise self.fail(
                f"{node.name!r}: value list ends at byte {pos}, record says {end}", pos, node
            )

    def parse_array(self, node: FbxNode, code: int, at: int, end: int) -> np.ndarray | _Inflate:
        """A raw array now; a zlib one checked now and inflated by :meth:`inflate` later."""
        pos = at + 1
        if pos + _ARRAY_HEADER.size > end:
            raise self.fail(f"{node.name!r}: truncated array header", at, node)
        length, encoding, nbytes = _ARRAY_HEADER.unpack_from(self.view, pos)
        pos += _ARRAY_HEADER.size
        dtype = _ARRAY_DTYPES[code]
        want = length * dtype.itemsize
        if pos + nbytes > end:
            raise self.fail(
                f"{node.name!r}: array data ({nbytes} bytes) runs past the end of the record",
                at, node,
            )
        payload = self.view[pos:pos + nbytes]
        if encoding == 0:
            if nbytes != want:
                raise self.fail(
                    f"{node.name!r}: raw array of {length} x {chr(code)} needs {want} bytes, "
                    f"record holds {nbytes}", at, node,
                )
            return np.frombuffer(payload, dtype=dtype).copy()
        if encoding != 1:
            raise self.fail(f"{node.name!r}: unknown array encoding {encoding}", at, node)
        if want > nbytes * _ZLIB_MAX_RATIO + 1024 or want > self.inflate_budget:
            raise self.fail(
                f"{node.name!r}: array length {length} is impossible for {nbytes} compressed "
                f"bytes in a {self.size}-byte file", at, node,
            )
        # identical arrays (e.g. the KeyTime of every curve) are inflated once: looked up by
        # their ends, then compared whole (hashing every payload would cost more)
        key = (code, length, nbytes, bytes(payload[:16]), bytes(payload[-16:])) if nbytes <= _SHARE_MAX_BYTES else None
        if key is not None:
            cands = self.shared.get(key)
            if cands:
                whole = bytes(payload)
                for hit_bytes, hit in cands:
                    if hit_bytes == whole:
                        return hit
        # Inflate at most one byte more than the array needs: ``max_length`` 0 would mean
        # "unlimited", so an empty array (want == 0) must still be capped, and the extra byte
        # tells a stream that holds more than the header says. Every inflation is charged.
        limit = want + 1
        if limit > self.inflate_budget:
            raise self.fail(
                f"{node.name!r}: zlib arrays inflate to more than a {self.size}-byte file "
                "can hold", at, node,
            )
        self.inflate_budget -= limit
        job = _Inflate(node, code, at, length, payload, limit, [])
        self.pending.append(job)
        if key is not None:
            cands = self.shared.setdefault(key, [])
            if len(cands) < _SHARE_MAX_CANDIDATES:
                cands.append((bytes(payload), job))
        return job

    def inflate(self) -> FbxParseError | None:
        """Inflate the zlib arrays found so far and put them in their nodes' values; the error
        of the first (in file order) that does not inflate to what its header says, if any."""
        jobs, self.pending = self.pending, []
        _inflate_all(jobs)
        for job in jobs:
            node, code = job.node, job.code
            want = job.length * _ARRAY_DTYPES[code].itemsize
            if job.problem is not None:
                return self.fail(f"{node.name!r}: {job.problem}", job.at, node)
            raw = job.raw if job.raw is not None else b""
            if len(raw) != want:
                held = "more than that" if len(raw) > want else f"{len(raw)}"
                return self.fail(
                    f"{node.name!r}: zlib array should inflate to {want} bytes ({job.length} x "
                    f"{chr(code)}), its data holds {held}", job.at, node,
                )
            arr = np.frombuffer(raw, dtype=_ARRAY_DTYPES[code])  # read-only, so sharing it is safe
            for values, i in job.slots:
                values[i] = arr
        return None


def binary_version(data: bytes, path: Path | None) -> int:
    """The version field of a binary FBX header; raises on a short or foreign header."""
    if len(data) < 27 or not data.startswith(BINARY_MAGIC):
        raise FbxParseError(path, "not a binary FBX file (bad magic)", offset=0)
    if data[21:23] != b"\x1a\x00":
        raise FbxParseError(path, "binary FBX header is corrupt (bytes 21-22)", offset=21)
    return _U32.unpack_from(data, 23)[0]


def parse_binary(data: bytes, path: Path | None = None) -> FbxDocument:
    """Parse a whole binary FBX file held in ``data``.

    Raises :class:`FbxParseError` for a bad header, a version outside 6100..7999, and any
    truncated, corrupt or inconsistent record.
    """
    version = binary_version(data, path)
    if version < MIN_VERSION:
        raise FbxParseError(
            path,
            f"FBX version {version} is not supported (hands-data reads 6100 (FBX 6.1) and "
            "newer; re-save the file with a current FBX exporter)",
            offset=23,
        )
    if version > MAX_VERSION:
        raise FbxParseError(path, f"unknown FBX version {version}", offset=23)
    parser = _Parser(data, path, version)
    root = FbxNode("", [], [], 0, None)
    try:
        parser.parse_children(27, len(data), root, 0)
    except FbxParseError as later:
        # a zlib array before the record that failed is reported first, as it comes first
        raise (parser.inflate() or later) from None
    bad = parser.inflate()
    if bad is not None:
        raise bad
    return FbxDocument(path=path, root=root, version=version, binary=True, size=len(data))
