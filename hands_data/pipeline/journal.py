"""The journal of a writer's run: what is done, so that a run killed at any moment resumes.

``out/.hands-data/journal.jsonl`` holds one JSON object per line: first a header (what the
run was asked: source root, options, tool version, shard, operation), then one line per take
whose outputs are in place, appended (and flushed to disk) right after they were renamed.
The manifest is written at the end of a run; then the journal is removed. A run that finds a
journal from a dead run with the same header keeps its takes; a torn last line (the writer
killed while appending) is ignored.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO

from hands_data.atomic import inside_folder
from hands_data.domain.records import JournalHeader, JournalTake, TakeEntry
from hands_data.errors import ExportError
from hands_data.io.jsonfile import read_state_file
from hands_data.store.layout import JOURNAL_PATH

__all__ = ["Journal", "read_journal", "remove_journal"]

_MAX_JOURNAL_BYTES = 1 << 30


def read_journal(root: Path) -> tuple[JournalHeader | None, list[JournalTake]]:
    """``(header, done takes)`` of ``root``'s journal; ``(None, [])`` when there is none to trust
    (:func:`~hands_data.io.jsonfile.read_state_file`) or its header is unreadable. Lines that
    are not valid (a torn last line) are left out."""
    found = read_state_file(root / JOURNAL_PATH, _parse_journal, max_bytes=_MAX_JOURNAL_BYTES)
    return found if found is not None else (None, [])


def _parse_journal(raw: bytes) -> tuple[JournalHeader, list[JournalTake]]:
    """The header and the valid take lines of a journal's bytes; ``ValueError`` for a bad header."""
    lines = raw.split(b"\n")
    header = JournalHeader.model_validate_json(lines[0])
    done: list[JournalTake] = []
    for ln in lines[1:]:
        if ln.strip():
            try:
                done.append(JournalTake.model_validate_json(ln))
            except ValueError:
                continue
    return header, done


def remove_journal(root: Path) -> None:
    """Remove the journal (after the manifest it led to is written)."""
    try:
        inside_folder(root, JOURNAL_PATH).unlink(missing_ok=True)
    except OSError as e:
        raise ExportError(f"{root / JOURNAL_PATH}: cannot be removed ({e.strerror or e})",
                          path=root / JOURNAL_PATH) from None


class Journal:
    """Appends done takes to ``root``'s journal. ``keep``: a journal of a dead run with the
    same header, appended to (else a new one is started)."""

    def __init__(self, root: Path, header: JournalHeader, *, keep: bool = False) -> None:
        self._path = inside_folder(root, JOURNAL_PATH)
        self._header = header
        self._fh: IO[bytes] | None = None
        self._keep = keep

    def _open(self) -> IO[bytes]:
        try:
            if self._keep:
                fh = open(self._path, "ab")  # noqa: SIM115 - held for the run
                fh.write(b"\n")  # ends a torn last line of the dead run, if any
            else:
                fh = open(self._path, "wb")  # noqa: SIM115
                fh.write(self._header.model_dump_json().encode() + b"\n")
        except OSError as e:
            raise ExportError(f"{self._path}: cannot be written ({e.strerror or e})", path=self._path) from None
        return fh

    def _sync(self) -> None:
        assert self._fh is not None
        try:
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as e:
            raise ExportError(f"{self._path}: cannot be written ({e.strerror or e})", path=self._path) from None

    def start(self) -> None:
        """Open the journal and write its header (on disk on return): the folder is marked as
        this run's before its first take is done."""
        if self._fh is None:
            self._fh = self._open()
            self._sync()

    def append(self, entry: TakeEntry, stats: dict[str, tuple[int, int, int, int]],
               sources: dict[str, tuple[int, int]]) -> None:
        """Record one done take (its entry, its outputs' stats, its sources' trusted stats), on
        disk on return."""
        self.start()
        assert self._fh is not None
        line = JournalTake(take=entry, stat=stats, sources=sources).model_dump_json().encode() + b"\n"
        try:
            self._fh.write(line)
        except OSError as e:
            raise ExportError(f"{self._path}: cannot be written ({e.strerror or e})", path=self._path) from None
        self._sync()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
