"""Reading a file the user names (a config, a joints list, an index file) as untrusted input.

:func:`read_bounded` opens a path only when it is a regular file (a link to one is followed:
the user chose it), never a device, a FIFO or a socket, and reads at most a byte limit. The
size check is on what is read, not on ``stat`` (a device says 0 bytes and never ends; a file
may grow between the two), and the open never blocks (``O_NONBLOCK``: a FIFO without a writer
would wait forever).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

__all__ = ["read_bounded", "file_kind"]

_KINDS = (
    (stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
)


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words ("a regular file", "a FIFO (named pipe)", ...)."""
    if stat.S_ISREG(mode):
        return "a regular file"
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def read_bounded(path: str | Path, *, max_bytes: int, fail: Callable[[str], Exception]) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    ``fail(problem)`` builds the error to raise (the caller's own class, naming the file): for
    a missing file, one that is not a regular file (a folder, a FIFO, a device, a socket, or a
    link to one), one that cannot be read, and one larger than ``max_bytes``. At most
    ``max_bytes + 1`` bytes are ever read.
    """
    p = Path(path)
    try:
        st = os.stat(p)  # follows a link: what it points to must be a regular file
    except FileNotFoundError:
        raise fail("no such file") from None
    except OSError as e:
        raise fail(f"cannot be read ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise fail(f"is {file_kind(st.st_mode)}, not a regular file")
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise fail(f"cannot be read ({e.strerror or e})") from None
    try:
        st = os.fstat(fd)  # what was opened, in case the path changed since the stat
        if not stat.S_ISREG(st.st_mode):
            raise fail(f"is {file_kind(st.st_mode)}, not a regular file")
        chunks: list[bytes] = []
        left = max_bytes + 1
        while left > 0:
            block = os.read(fd, min(left, 1 << 20))
            if not block:
                break
            chunks.append(block)
            left -= len(block)
    except OSError as e:
        raise fail(f"cannot be read ({e.strerror or e})") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise fail(f"larger than {max_bytes} bytes")
    return data
