"""Reading a small JSON object file (a manifest, a take.json) as untrusted input."""

from __future__ import annotations

import json
from pathlib import Path

from hands_data.bounded import read_bounded
from hands_data.errors import HandsDataError

__all__ = ["read_json_object"]


def read_json_object(path: Path, error: type[HandsDataError], *, max_bytes: int) -> dict[str, object]:
    """The JSON object in ``path`` (UTF-8, a BOM allowed).

    Raises ``error(message, path=path)`` naming the file, and the line for a syntax error, when
    the file is not a regular file (a FIFO, a device: never opened), is larger than
    ``max_bytes`` (never read past it), cannot be read, is not UTF-8 or not JSON, or holds
    anything but an object.
    """
    raw = read_bounded(path, max_bytes=max_bytes, fail=lambda problem: error(f"{path}: {problem}", path=path))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise error(f"{path}: not UTF-8 (byte {e.start})", path=path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{path}: line {e.lineno}: invalid JSON ({e.msg})", path=path) from None
    except RecursionError:
        raise error(f"{path}: invalid JSON (nested too deeply)", path=path) from None
    except ValueError as e:  # an integer of more than sys.get_int_max_str_digits() digits
        raise error(f"{path}: invalid JSON ({str(e)[:120]})", path=path) from None
    if not isinstance(data, dict):
        raise error(f"{path}: expected a JSON object, found {type(data).__name__}", path=path)
    return data
