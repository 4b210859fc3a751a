"""Reading a small JSON object file (a manifest, a take.json) as untrusted input.

:func:`read_json_object` reads a file the user or another run gave, and raises naming what is
wrong; :func:`read_state_file` reads a writer's own state (the holder record, the journal, the
stat cache), where a file that cannot be trusted is only a state to rebuild: ``None``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from hands_data.bounded import read_bounded
from hands_data.errors import HandsDataError

__all__ = ["read_json_object", "read_state_file"]

T = TypeVar("T")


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


class _Unusable(Exception):
    """A state file that is not there to be read (see :func:`read_state_file`)."""


def read_state_file(path: Path, parse: Callable[[bytes], T], *, max_bytes: int) -> T | None:
    """``parse(bytes)`` of the state file ``path`` (one of ``store.layout``'s ``STATE_DIR``),
    or ``None`` when there is none to trust.

    ``None`` when the file is missing, a symbolic link (never followed: the state folder is the
    writer's own), not a regular file (a FIFO, a device: never opened), larger than
    ``max_bytes`` (never read past it), cannot be read, or when ``parse`` raises ``ValueError``
    (pydantic's ``ValidationError``, ``json.JSONDecodeError`` and ``UnicodeDecodeError`` are
    ones: ``Model.model_validate_json`` takes the JSON object of a record). Raises nothing else
    for the file: a lost or torn state only means it is rebuilt.
    """
    if os.path.islink(path):
        return None
    try:
        raw = read_bounded(path, max_bytes=max_bytes, fail=_Unusable)
    except _Unusable:
        return None
    try:
        return parse(raw)
    except (ValueError, RecursionError):
        return None
