"""Atomic file writes: write to a temporary name in the same folder, then rename.

A reader never sees a half-written file under its final name, and a failure leaves the
previous file (if any) untouched. :func:`atomic_group` does the same for several files that
belong together (renamed together, only when all were written); :func:`remove_temporaries` removes what a killed
writer left.

Two questions about a path and a folder, answered here only:

* :func:`inside_folder` (where to write or delete ``root / rel``): lexical, resolves nothing;
  ``rel`` must be a plain relative path (no ``..``, ``.`` or empty part), and no folder between
  ``root`` and the file may be a symbolic link (refused, never followed).
* :func:`is_inside` (where a path really is): both resolved, every link followed; a folder is
  inside itself.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

from hands_data.errors import ExportError, OutputExistsError, OutputLinkError

__all__ = [
    "atomic_path", "atomic_write_bytes", "atomic_write_text", "atomic_copy", "temp_folder", "replace_folder",
    "atomic_group", "AtomicGroup", "is_temporary", "remove_temporaries", "inside_folder", "is_inside",
    "unlink_inside", "sha256_file",
]

#: The names :func:`atomic_path` gives its temporaries: ``.<final name>.<8 random>.tmp``
#: (``tempfile.mkstemp``'s random part is 8 characters of ``a-z 0-9 _``).
_TEMPORARY = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp", re.DOTALL)


@contextmanager
def atomic_path(final: str | os.PathLike[str], *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``final``; on success rename it to ``final``.

    On an exception the temporary file is removed and ``final`` is left as it was. A ``final``
    that is a folder raises ``OutputExistsError``; one whose folder cannot be made or written,
    or an ``OSError`` while writing or renaming it (a full disk), raises ``ExportError`` (its
    ``__cause__`` the ``OSError``). The file gets the mode ``0666`` less the umask (``0644`` for the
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
        # again: a writer that replaced the temporary (safetensors writes its own, 0600) keeps it shared
        os.chmod(tmp_path, 0o666 & ~_UMASK)
        if fsync:
            fd = os.open(tmp_path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp_path, final)
    except OSError as e:  # writing it (a full disk, a file too large) or renaming it
        tmp_path.unlink(missing_ok=True)
        raise ExportError(f"{final}: cannot be written ({e.strerror or e})", path=final) from e
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()  # read once: os.umask is process-wide and not thread-safe to query


def atomic_write_bytes(final: str | os.PathLike[str], data: bytes, *, fsync: bool = False) -> None:
    """Write ``data`` to ``final`` atomically (see :func:`atomic_path`)."""
    with atomic_path(final, fsync=fsync) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(final: str | os.PathLike[str], text: str, *, fsync: bool = False) -> None:
    """Write ``text`` as UTF-8 (newlines as given) to ``final`` atomically."""
    atomic_write_bytes(final, text.encode("utf-8"), fsync=fsync)


def atomic_copy(src: str | Path, final: str | Path) -> None:
    """Copy the file ``src`` to ``final`` atomically (see :func:`atomic_path`)."""
    with atomic_path(final) as tmp:
        shutil.copyfile(src, tmp)


def temp_folder(parent: str | Path, prefix: str) -> Path:
    """A new empty folder in ``parent`` (made when missing) named ``<prefix><random>``, with
    the mode a folder gets from the umask (``mkdtemp`` alone makes 0700: outputs are shared
    data). Built in place, then moved with :func:`replace_folder`."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    return tmp


def replace_folder(tmp: str | Path, target: str | Path) -> None:
    """Move the finished folder ``tmp`` to ``target`` (on the same file system), replacing
    what was there: the old folder is renamed aside first and put back if the move fails."""
    tmp, target = Path(tmp), Path(target)
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.rmdir(old)
        os.replace(target, old)
    try:
        os.replace(tmp, target)
    except BaseException:
        if old is not None:
            os.replace(old, target)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def is_temporary(name: str) -> bool:
    """Whether a file name is one of :func:`atomic_path`'s temporaries."""
    return _TEMPORARY.fullmatch(name) is not None


def remove_temporaries(folder: str | Path, *, into: Iterable[str] | None = None) -> list[Path]:
    """Remove every temporary of :func:`atomic_path` below ``folder`` (what a writer killed
    before its rename left); return them. Symbolic links to folders are not entered; with
    ``into``, only ``folder`` itself and those of its subfolders (the places the writer
    writes: nothing of the user's elsewhere is touched).

    Only call it while no other writer uses ``folder`` (hold its lock). Raises
    ``ExportError`` when one cannot be removed.
    """
    removed: list[Path] = []
    keep = None if into is None else set(into)
    for top, dirs, files in os.walk(folder, followlinks=False):
        if keep is not None and Path(top) == Path(folder):
            dirs[:] = [d for d in dirs if d in keep]
        for name in files:
            if is_temporary(name):
                p = Path(top) / name
                try:
                    p.unlink(missing_ok=True)
                except OSError as e:
                    raise ExportError(f"{p}: cannot be removed ({e.strerror or e})", path=p) from None
                removed.append(p)
        dirs[:] = [d for d in dirs if not os.path.islink(os.path.join(top, d))]
    return removed


def inside_folder(root: str | Path, rel: str) -> Path:
    """``root / rel``, after checking that no folder between them is a symbolic link.

    Lexical: nothing is resolved. ``rel`` is '/'-separated and relative, with no empty, ``.``
    or ``..`` part (so it names a file strictly below ``root``, never ``root`` itself: a
    ``ValueError`` otherwise, as the callers pass the layout's paths or a manifest's
    validated ones). ``root`` itself may be a link (the user chose it); the folders below it
    must be real, so that nothing is written or deleted elsewhere through them. The file
    itself may be a link: writing replaces a link (:func:`atomic_path` renames over it) and
    deleting removes the link, neither follows it. Raises ``OutputLinkError``.
    """
    root = Path(root)
    parts = rel.split("/")
    if any(part in ("", ".", "..") for part in parts) or "\0" in rel:
        raise ValueError(f"expected a relative path below the folder ('a/b.ext', no '..'), got {rel!r}")
    cur = root
    for part in parts[:-1]:
        cur = cur / part
        try:
            st = os.lstat(cur)
        except FileNotFoundError:
            break  # made later as a real folder
        except OSError:
            break  # not a folder: the write names the problem
        if stat.S_ISLNK(st.st_mode):
            raise OutputLinkError(cur, os.readlink(cur))
    return root.joinpath(*parts)


def is_inside(path: str | os.PathLike[str], folder: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is ``folder`` or lies below it, where each of them really is.

    Both are resolved as ``os.path.realpath`` does: every symbolic link followed (a link in
    ``folder`` that leads out of it is outside; one from elsewhere into it is inside), ``..``
    taken after the link before it, a relative path from the working folder, a part that does
    not exist taken as spelled. ``folder`` is inside itself (``is_inside(f, f)`` is True).
    Nothing is opened and nothing raised (a loop of links resolves where it stops; paths on
    other drives are not inside each other). For where a writer may write, see
    :func:`inside_folder`, which follows no link.
    """
    full, top = os.path.realpath(path), os.path.realpath(folder)
    try:
        return full == top or os.path.commonpath([full, top]) == top
    except ValueError:  # other drives
        return False


def unlink_inside(root: str | Path, rel: str) -> bool:
    """Remove the file ``root / rel`` (a link is removed, not followed); whether it was there.

    Raises ``OutputLinkError`` (see :func:`inside_folder`), ``ExportError`` when it cannot be
    removed (a read-only folder, say) or is a folder.
    """
    p = inside_folder(root, rel)
    try:
        p.unlink()
    except FileNotFoundError:
        return False
    except OSError as e:
        raise ExportError(f"{p}: cannot be removed ({e.strerror or e})", path=p) from None
    return True


class AtomicGroup:
    """Files written under temporary names and renamed together (see :func:`atomic_group`)."""

    def __init__(self, stack: ExitStack, fsync: bool) -> None:
        self._stack = stack
        self._fsync = fsync

    def path(self, final: str | Path) -> Path:
        """A temporary path to write ``final``'s content to; renamed to ``final`` when the
        group succeeds (raises like :func:`atomic_path`)."""
        return self._stack.enter_context(atomic_path(final, fsync=self._fsync))


@contextmanager
def atomic_group(*, fsync: bool = False) -> Iterator[AtomicGroup]:
    """Write several files that belong together: every ``group.path(final)`` is a temporary,
    and only when the block succeeds are they all renamed to their finals (the last asked for
    first). On an exception every temporary is removed and every final left as it was.

    The renames themselves are not one step: a process killed, or a rename that fails (an
    ``ExportError``), during them leaves the finals renamed so far new and the others old. A
    caller that must know (``convert``) records each group as done only after the block, and
    a take whose group did not finish is converted again.
    """
    with ExitStack() as stack:
        yield AtomicGroup(stack, fsync)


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
