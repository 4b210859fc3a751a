"""The FBX node tree: what both the binary and the ASCII parser produce.

An FBX file, binary or ASCII, is a tree of named nodes; each node has a list of values
("properties" in the FBX docs, not to be confused with ``Properties70`` entries) and children.
Values are Python scalars (``int``, ``float``, ``bool``, ``str``, ``bytes``) or 1-D numpy arrays
(the binary ``f d l i b`` arrays, and long numeric lists in ASCII files).

Object names are normalised here: the binary form ``"Hips\\x00\\x01Model"`` and the ASCII form
``"Model::Hips"`` both split into ``("Hips", "Model")`` with :func:`split_object_name`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypedDict

import numpy as np

from hands_data.errors import FbxParseError

__all__ = ["FbxDocument", "FbxNode", "split_object_name", "MAX_NODE_DEPTH"]

#: Deepest node nesting accepted (ufbx uses the same bound); deeper files are rejected.
MAX_NODE_DEPTH = 64

Value = int | float | bool | str | bytes | np.ndarray


class Where(TypedDict, total=False):
    """The place keywords of an :class:`FbxParseError` (see :meth:`FbxDocument.where`)."""

    offset: int
    line: int
    node_path: str | None


@dataclass(eq=False, slots=True)
class FbxNode:
    """One node: ``name``, its ``values``, its ``children`` and where it starts in the file.

    ``pos`` is a byte offset for binary files and a character offset for ASCII files (the
    document turns it into a line number for errors).
    """

    name: str
    values: list[Value]
    children: list[FbxNode] = field(default_factory=list)
    pos: int = 0
    parent: FbxNode | None = None

    def first(self, name: str) -> FbxNode | None:
        """The first child called ``name``, or ``None``."""
        for c in self.children:
            if c.name == name:
                return c
        return None

    def all(self, name: str) -> Iterator[FbxNode]:
        """Every child called ``name``, in file order."""
        return (c for c in self.children if c.name == name)

    def path(self) -> str:
        """``Objects/Model/Properties70`` style path of this node (for error messages)."""
        parts: list[str] = []
        node: FbxNode | None = self
        guard = 0
        while node is not None and node.name and guard <= MAX_NODE_DEPTH + 1:
            parts.append(node.name + _label(node))
            node = node.parent
            guard += 1
        return "/".join(reversed(parts))


@dataclass(eq=False)
class FbxDocument:
    """A parsed file: the root node (name ``""``), version, format, and position helpers."""

    path: Path | None
    root: FbxNode
    version: int
    binary: bool
    size: int
    text: str | None = None
    #: What readers derive from one array shared by many nodes (the binary parser shares an
    #: identical payload, e.g. the KeyTime of every curve), by ``id`` of the array (kept).
    derived: dict[tuple[str, int], tuple[object, object]] = field(default_factory=dict, repr=False)

    def where(self, node: FbxNode | None) -> Where:
        """``offset=``/``line=``/``node_path=`` keywords for an :class:`FbxParseError` at ``node``."""
        if node is None:
            return {}
        kw: Where = {"node_path": node.path() or None}
        if self.binary:
            kw["offset"] = node.pos
        else:
            kw["line"] = self.line_of(node.pos)
        return kw

    def line_of(self, char_pos: int) -> int:
        """1-based line number of a character offset (ASCII files; 0 for binary ones)."""
        if self.text is None:
            return 0
        return self.text.count("\n", 0, max(char_pos, 0)) + 1

    def error(self, problem: str, node: FbxNode | None = None) -> FbxParseError:
        """An :class:`FbxParseError` naming this file and ``node``'s place."""
        return FbxParseError(self.path, problem, **self.where(node))


def _label(node: FbxNode) -> str:
    """``['Hips']`` for named objects, ``[id 123]`` for unnamed 7.x ones, ``['Lcl Rotation']``
    for properties; empty for plain nodes."""
    v = node.values
    if not v:
        return ""
    if node.name in ("P", "Property"):
        return f"[{v[0]!r}]" if isinstance(v[0], str) else ""
    if isinstance(v[0], int) and len(v) > 1 and isinstance(v[1], str | bytes):
        name = split_object_name(v[1])[0]
        return f"[{name!r}]" if name else f"[id {v[0]}]"
    if isinstance(v[0], str) and node.name not in ("C", "Connect"):
        name = split_object_name(v[0])[0]
        return f"[{name[:60]!r}]" if name else ""
    return ""


def split_object_name(raw: object) -> tuple[str, str]:
    """``"Hips\\x00\\x01Model"`` or ``"Model::Hips"`` -> ``("Hips", "Model")``; other text -> ``(text, "")``."""
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    s = str(raw)
    if "\x00\x01" in s:
        name, _, cls = s.partition("\x00\x01")
        return name, cls
    if "::" in s:
        cls, _, name = s.partition("::")
        return name, cls
    return s, ""
