"""Atomic file writes: write to a temporary name in the same folder, then rename.

A reader never sees a half-written file under its final name, and a failure leaves the
previous file (if any) untouched.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from hands_data.errors import ExportError, OutputExistsError

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_copy", "sha256_file"]


@contextmanager
def atomic_path(final: str | Path, *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``final``; on success rename it to ``final``.

    On an exception the temporary file is removed and ``final`` is left as it was. A ``final``
    that is a folder raises ``OutputExistsError``; one whose folder cannot be made or written
    raises ``ExportError``. The file gets the mode ``0666`` less the umask (``0644`` for the
    usual ``022``), as ``open`` would give it. ``fsync``: flush the data to disk before the
    rename (a crash then leaves the old file or the whole new one, never an empty one).
    """
    final = Path(final)
    if final.is_dir():
        raise OutputExistsError(f"{final}: is a folder, not a file to write", path=final)
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    except OSError as e:  # a parent that is a file, no permission, a read-only disk
        raise ExportError(f"{final}: cannot be written ({e.strerror or e})", path=final) from None
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs are shared data
    try:
        yield tmp_path
        if fsync:
            fd = os.open(tmp_path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp_path, final)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()  # read once: os.umask is process-wide and not thread-safe to query


def atomic_write_bytes(final: str | Path, data: bytes, *, fsync: bool = False) -> None:
    """Write ``data`` to ``final`` atomically (see :func:`atomic_path`)."""
    with atomic_path(final, fsync=fsync) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(final: str | Path, text: str, *, fsync: bool = False) -> None:
    """Write ``text`` as UTF-8 (newlines as given) to ``final`` atomically."""
    atomic_write_bytes(final, text.encode("utf-8"), fsync=fsync)


def atomic_copy(src: str | Path, final: str | Path) -> None:
    """Copy the file ``src`` to ``final`` atomically (see :func:`atomic_path`)."""
    with atomic_path(final) as tmp:
        shutil.copyfile(src, tmp)


def sha256_file(path: str | Path, *, chunk: int = 1 << 20, on_chunk: Callable[[int], None] | None = None) -> str:
    """Hex sha256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            block = fh.read(chunk)
            if not block:
                break
            h.update(block)
            if on_chunk is not None:
                on_chunk(len(block))
    return h.hexdigest()
