"""FBX (binary 6.1/7.x, ASCII 6.1/7.x): the reader and the writer.

``tree`` holds the node tree both parsers build (``binary``, ``ascii``); ``scene`` turns it
into models, skeletons and animation stacks; ``curves`` and ``evaluate`` sample the
animation; ``reader`` is the public reader (``read_fbx``), ``writer`` the binary 7.4 writer.
``docs/fbx.md`` is the reference.
"""

from hands_data.io.fbx.reader import fbx_axis_matrix, fbx_stacks, fbx_takes, parse_fbx, read_fbx
from hands_data.io.fbx.writer import write_fbx

__all__ = ["read_fbx", "write_fbx", "fbx_stacks", "fbx_takes", "fbx_axis_matrix", "parse_fbx"]
