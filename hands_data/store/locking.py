"""One writer per dataset folder: an exclusive lock that every command writing a dataset takes.

``with writer_lock(out, "convert") as lock: ...`` holds ``out/.hands-data/lock`` (an OS file
lock through ``filelock``: ``flock`` on Unix, which the kernel releases when the holder
exits, however it exits) and writes ``out/.hands-data/holder.json`` (pid, host, start time,
command line) so that a refused writer can say who holds the folder. A holder file left by a
process that died with the lock is recognised when the lock is next taken, and reported in
``lock.took_over``. A second writer is refused at once with ``DatasetLockedError``; it never
waits.

Readers that must not see a dataset in mid-rewrite (``stats``, ``export-lerobot``, ``evaluate``,
``verify``) hold the same file with a shared lock (:func:`reader_lock`): any number of them at
once, none while a writer holds it. A writer that finds readers is refused, and says so; a
reader that finds a writer is refused, naming it. Both locks are ``flock`` locks on one file,
so the kernel arbitrates them and releases them with the process.
"""

from __future__ import annotations

import fcntl
import logging
import os
import shlex
import socket
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from hands_data.atomic import atomic_write_text, inside_folder
from hands_data.domain.records import WriterHolder
from hands_data.errors import DatasetLockedError, ExportError
from hands_data.io.jsonfile import read_state_file
from hands_data.store.layout import HOLDER_PATH, LOCK_PATH, STATE_DIR

__all__ = ["WriterLock", "writer_lock", "reader_lock", "read_holder", "lock_is_held"]

log = logging.getLogger(__name__)
_MAX_HOLDER_BYTES = 64 << 10


@dataclass(frozen=True)
class WriterLock:
    """The lock a writer holds. ``took_over``: the holder record of a dead writer whose lock
    this one took over (``None`` when the folder was free)."""

    folder: Path
    holder: dict[str, object]
    took_over: dict[str, object] | None


def read_holder(folder: str | Path) -> dict[str, object]:
    """What the writer of ``folder`` (or the last one, if it died) says about itself; ``{}``
    when there is no readable holder file."""
    holder = read_state_file(Path(folder) / HOLDER_PATH, WriterHolder.model_validate_json,
                             max_bytes=_MAX_HOLDER_BYTES)
    return holder.model_dump() if holder is not None else {}


def _lock_file(folder: Path) -> Path:
    """The lock file, its folder made (a real folder, not a link); ``ExportError`` when the
    dataset folder cannot be written."""
    p = inside_folder(folder, LOCK_PATH)
    try:
        (folder / STATE_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ExportError(f"{folder}: cannot be written ({e.strerror or e})", path=folder) from None
    return p


def _try_flock(path: Path, exclusive: bool) -> int | None:
    """An open descriptor of ``path`` holding a ``flock`` (shared or exclusive), or ``None``
    when another process holds a conflicting one. ``OSError`` when it cannot be opened."""
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0))
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except OSError:
        os.close(fd)
        raise
    return fd


def lock_is_held(folder: str | Path) -> bool:
    """Whether a writer holds ``folder``'s lock now (readers do not count; False when there is
    no lock file or it cannot be opened, a read-only copy of a dataset say). Takes and releases
    a shared lock."""
    p = Path(folder) / LOCK_PATH
    if not p.is_file() or os.path.islink(p):
        return False
    try:
        fd = _try_flock(p, exclusive=False)
    except OSError:
        return False
    if fd is None:
        return True
    os.close(fd)
    return False


@contextmanager
def reader_lock(folder: str | Path, operation: str) -> Iterator[None]:
    """Hold a shared lock on ``folder``'s dataset for the block (``operation``: "stats", ...):
    no writer can start while it is held, and it is refused (``DatasetLockedError`` naming the
    writer) while one runs.

    The lock file is made when missing, where the folder can be written; a folder that cannot
    be written (a read-only copy) cannot be written by a writer either, and is read unlocked.
    """
    folder = Path(folder)
    p = folder / LOCK_PATH
    if not p.exists() and not os.path.islink(p):
        try:
            _lock_file(folder).touch(exist_ok=True)
        except (OSError, ExportError):
            yield  # a read-only dataset: no writer can change it
            return
    try:
        fd = _try_flock(inside_folder(folder, LOCK_PATH), exclusive=False)
    except OSError as e:
        if not os.access(folder, os.W_OK):
            yield  # not ours to lock, not writable by anyone who would need to
            return
        raise ExportError(f"{p}: cannot be locked for {operation} ({e.strerror or e})", path=p) from None
    if fd is None:
        raise DatasetLockedError(folder, read_holder(folder))
    try:
        yield
    finally:
        os.close(fd)  # releases the flock


@contextmanager
def writer_lock(folder: str | Path, operation: str) -> Iterator[WriterLock]:
    """Hold ``folder``'s writer lock for the block (``operation``: "convert", "merge", ...).

    ``folder`` is made when missing. Raises ``DatasetLockedError`` (naming the holder) when
    another process holds it, ``ExportError`` when the folder cannot be written,
    ``OutputLinkError`` when its state folder is a symbolic link.
    """
    from filelock import FileLock, Timeout  # here: importing the package does not need it

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ExportError(f"{folder}: cannot be made ({e.strerror or e})", path=folder) from None
    lock = FileLock(str(_lock_file(folder)), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        if not lock_is_held(folder):  # shared holders only: readers, not a writer
            raise DatasetLockedError(folder, {}, reading=True) from None
        raise DatasetLockedError(folder, read_holder(folder)) from None
    except OSError as e:
        raise ExportError(f"{folder / LOCK_PATH}: cannot be locked ({e.strerror or e})",
                          path=folder / LOCK_PATH) from None
    try:
        stale = read_holder(folder) or None
        if stale is not None:
            log.warning("%s: taking over the lock of a writer that is gone (pid %s on %s, "
                        "since %s)", folder, stale.get("pid"), stale.get("host"), stale.get("started"))
        holder = WriterHolder(
            pid=os.getpid(), host=socket.gethostname(),
            started=datetime.now(UTC).isoformat(timespec="seconds"),
            operation=operation, command=shlex.join(sys.argv)[:1000],
        )
        atomic_write_text(inside_folder(folder, HOLDER_PATH), holder.model_dump_json(indent=2) + "\n")
        try:
            yield WriterLock(folder=folder, holder=holder.model_dump(), took_over=stale)
        finally:
            try:
                (folder / HOLDER_PATH).unlink(missing_ok=True)
            except OSError:
                pass  # a read-only folder now: the next writer takes the stale record over
    finally:
        lock.release()
