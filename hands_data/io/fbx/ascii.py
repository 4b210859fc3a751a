"""ASCII FBX parser (6.1 and 7.x): text to an :class:`~hands_data.io.fbx.tree.FbxNode` tree.

The grammar is the one the FBX SDK writes::

    ; comment
    Name: value, value, ... {      (the brace block is optional)
        Child: ...
    }

Values are ``"strings"`` (no escapes; FBX writes ``&quot;``), numbers, bare words
(``T``, ``Y``, and the ``L``/``U``/``s``/``a``/``n`` letters of FBX 6.1 animation keys) and, in
7.x, array blocks ``Vertices: *N { a: 1,2,3 }`` that are folded into one numpy array value
(the ``*N`` count is checked). Long numeric lists (6.1 arrays, 7.x ``a:`` blocks) are converted
in bulk with ``np.fromstring``; short ones become Python ``int``/``float`` values.

Errors (unbalanced braces, a stray character, a count that does not match) raise
:class:`~hands_data.errors.FbxParseError` with the file and the line.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hands_data.errors import FbxParseError
from hands_data.io.fbx.tree import MAX_NODE_DEPTH, FbxDocument, FbxNode

__all__ = ["parse_ascii", "looks_like_ascii_fbx"]

_NUM = r"(?>[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)"
_TOKEN = re.compile(
    r"""
    (?P<ws>(?:\s++|;[^\n]*+)++)
  | (?P<key>[A-Za-z_][\w|\-.]*)[ \t]*:
  | (?P<str>"[^"]*")
  | (?P<numlist>NUM(?:\s*+,\s*+NUM)*+)(?![\w.#])
  | (?P<count>\*\d+)
  | (?P<open>\{)
  | (?P<close>\})
  | (?P<comma>,)
  | (?P<word>[A-Za-z_#][\w#.\-]*)
    """.replace("NUM", _NUM),
    re.VERBOSE,
)
_FLOAT_CHARS = re.compile(r"[.eE]")
#: Lists with at least this many numbers become numpy arrays.
_BULK = 16
_VERSION_COMMENT = re.compile(r";\s*FBX\s+(\d+)\.(\d+)\.(\d+)\s+project file")


def looks_like_ascii_fbx(head: bytes) -> bool:
    """Whether the first bytes of a file look like an ASCII FBX (comment header or a node)."""
    text = head.lstrip(b"\xef\xbb\xbf").lstrip()
    return text.startswith(b";") or text.startswith(b"FBXHeaderExtension")


def _numbers(text: str) -> list[int | float] | np.ndarray:
    is_float = _FLOAT_CHARS.search(text) is not None
    n = text.count(",") + 1
    if n >= _BULK:
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            arr = np.fromstring(text, dtype=np.float64 if is_float else np.int64, sep=",")
        return arr
    parts = text.split(",")
    if is_float:
        return [float(p) if _FLOAT_CHARS.search(p) else int(p) for p in parts]
    return [int(p) for p in parts]


def parse_ascii(data: bytes, path: Path | None = None) -> FbxDocument:
    """Parse an ASCII FBX file held in ``data``.

    Raises :class:`FbxParseError` (file, line, node path) on malformed input and for FBX
    versions below 6100.
    """
    doc, text = _document(data, path)
    root, fail = doc.root, _failure(doc)
    stack: list[FbxNode] = [root]
    current: FbxNode | None = None  # node whose values are being read
    expect_value = False
    pos = 0
    end = len(text)
    match = _TOKEN.match
    while pos < end:
        m = match(text, pos)
        if m is None:
            raise fail(f"unexpected character {text[pos]!r}", pos, current or stack[-1])
        kind = m.lastgroup
        tok_start = pos
        pos = m.end()
        if kind == "ws":
            continue
        if kind == "key":
            parent = stack[-1]
            current = FbxNode(m.group("key"), [], [], tok_start, parent)
            parent.children.append(current)
            expect_value = True
            continue
        if kind == "open":
            if current is None:
                raise fail("'{' without a node name before it", tok_start, stack[-1])
            if len(stack) > MAX_NODE_DEPTH:
                raise fail(f"nodes nested deeper than {MAX_NODE_DEPTH}", tok_start, current)
            stack.append(current)
            current = None
            continue
        if kind == "close":
            if len(stack) == 1:
                raise fail("'}' without a matching '{'", tok_start)
            done = stack.pop()
            _fold_array(done, doc, fail)
            current = None
            continue
        if current is None:
            raise fail(f"value {m.group(0)[:20]!r} outside a node", tok_start, stack[-1])
        if kind == "comma":
            if expect_value:
                raise fail("empty value in a list", tok_start, current)
            expect_value = True
            continue
        if not expect_value:
            raise fail(f"missing ',' before {m.group(0)[:20]!r}", tok_start, current)
        expect_value = False
        if kind == "numlist":
            vals = _numbers(m.group("numlist"))
            if isinstance(vals, np.ndarray):
                if current.values:
                    current.values.extend(vals.tolist())
                else:
                    current.values.append(vals)
            else:
                current.values.extend(vals)
        elif kind == "str":
            current.values.append(m.group("str")[1:-1])
        elif kind == "count":
            current.values.append(_ArrayCount(int(m.group("count")[1:])))
        else:
            current.values.append(m.group("word"))
    if len(stack) != 1:
        raise fail(f"file ends inside {stack[-1].name!r} (missing '}}')", end, stack[-1])
    _merge_bulk_values(root)
    doc.version = _ascii_version(root, text)
    return doc


def _document(data: bytes, path: Path | None) -> tuple[FbxDocument, str]:
    """An empty document (version 0) for ``data``, and its text (UTF-8, a BOM dropped)."""
    text = data.decode("utf-8", "replace")
    if text.startswith("\ufeff"):
        text = text[1:]
    root = FbxNode("", [], [], 0, None)
    return FbxDocument(path=path, root=root, version=0, binary=False, size=len(data), text=text), text


def _failure(doc: FbxDocument) -> Callable[..., FbxParseError]:
    """``fail(problem, pos, node=None)``: the error at text offset ``pos`` (its line) in ``node``."""

    def fail(problem: str, pos: int, node: FbxNode | None = None) -> FbxParseError:
        return FbxParseError(
            doc.path, problem, line=doc.line_of(pos),
            node_path=node.path() if node is not None and node.name else None,
        )

    return fail


class _ArrayCount(int):
    """The ``*N`` marker in front of a 7.x array block."""


def _fold_array(node: FbxNode, doc: FbxDocument,
                fail: Callable[[str, int, FbxNode | None], FbxParseError]) -> None:
    if not (len(node.values) == 1 and isinstance(node.values[0], _ArrayCount)):
        return
    count = int(node.values[0])
    a = node.first("a")
    if a is None:
        arr: np.ndarray = np.zeros(0)
    else:
        vals = a.values
        if len(vals) == 1 and isinstance(vals[0], np.ndarray):
            arr = vals[0]
        else:
            try:
                arr = np.asarray(vals)
            except (ValueError, TypeError):
                raise fail(f"{node.name!r}: array holds non-numeric values", node.pos, node) from None
            if arr.dtype.kind not in "iuf":
                raise fail(f"{node.name!r}: array holds non-numeric values", node.pos, node)
    if arr.shape[0] != count:
        raise fail(
            f"{node.name!r}: array header says *{count}, block holds {arr.shape[0]} values",
            node.pos, node,
        )
    node.values = [arr]
    node.children = [c for c in node.children if c.name != "a"]


def _merge_bulk_values(root: FbxNode) -> None:
    """Turn a bulk-converted array followed by more scalars back into one list (rare)."""
    todo = [root]
    seen = 0
    while todo:
        node = todo.pop()
        seen += 1
        vals = node.values
        if len(vals) > 1 and any(isinstance(v, np.ndarray) for v in vals):
            flat: list = []
            for v in vals:
                flat.extend(v.tolist() if isinstance(v, np.ndarray) else [v])
            node.values = flat
        todo.extend(node.children)


def _ascii_version(root: FbxNode, text: str) -> int:
    head = root.first("FBXHeaderExtension")
    if head is not None:
        v = head.first("FBXVersion")
        if v is not None and v.values and isinstance(v.values[0], int):
            return int(v.values[0])
    m = _VERSION_COMMENT.search(text, 0, 4096)
    if m:
        return int(m.group(1)) * 1000 + int(m.group(2)) * 100 + int(m.group(3))
    return 0
