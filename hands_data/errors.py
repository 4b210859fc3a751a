"""Errors raised by hands-data.

What is wrong with the data or the files (an input that cannot be read, a dataset, split,
checkpoint or run that is invalid, stale or locked, an output that cannot be written) raises
a :class:`HandsDataError` subclass, which carries its data as attributes, so a caller can
react to the place (file, line, frame, joint) without parsing the message. The message itself
always names the file and the place, and says what was expected; ``remedy`` says whether
``force`` or ``lenient`` would go ahead.

The options of the commands' functions, which the CLI passes on from the user
(``make_split``'s scheme, tasks and window, a model config), are checked like data and raise
their command's HandsDataError (``SplitError``, ``ModelConfigError``, ...). Any other wrong
argument of a Python call is not a HandsDataError but the usual built-in: the wrong type
raises ``TypeError`` (``check_split`` without a test side), a value the function does not take
``ValueError`` (``Dataset.frames(layout=...)``, arrays of the wrong shape; a record built with
invalid fields raises pydantic's ``ValidationError``, a ``ValueError``), an unknown key
``KeyError`` (``activity_by_id``, ``paper_column``) and an index out of range ``IndexError``
(``Split.batch``). Those are mistakes in the calling code, not in the data: catch
``HandsDataError`` for the latter. Warnings are :class:`HandsDataWarning`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

__all__ = [
    "HandsDataError",
    "Remedy",
    "InputError",
    "BvhParseError",
    "FbxParseError",
    "UnitError",
    "IndexFileError",
    "MissingSourceError",
    "SkeletonError",
    "AudioError",
    "AnnotationError",
    "TranscriptError",
    "SyncError",
    "DatasetError",
    "OutputExistsError",
    "OutputLinkError",
    "OutputPlaceError",
    "DatasetLockedError",
    "DatasetIntegrityError",
    "ExportError",
    "SplitLeakageError",
    "SplitError",
    "StaleSplitError",
    "SplitMismatchError",
    "MissingJointsError",
    "SchemaVersionError",
    "NoHandoversError",
    "MissingExtraError",
    "ModelConfigError",
    "CheckpointError",
    "CheckpointLayoutError",
    "RunError",
    "HandsDataWarning",
    "shorten",
    "listing",
    "printable",
    "validation_summary",
]


# --- values in messages -----------------------------------------------------------------------
def shorten(value: object, limit: int = 80) -> str:
    """A short text for a value from untrusted data, built without the whole of it: a long
    string is cut before it is quoted, a container or a huge integer is described, not
    printed. Control characters are escaped (``repr``)."""
    if isinstance(value, str | bytes):
        cut = value[:limit]
        more = f"… ({len(value)} characters)" if len(value) > limit else ""
        return repr(cut) + more
    if isinstance(value, bool) or value is None:
        return repr(value)
    if isinstance(value, int):
        if value.bit_length() > 200:
            return f"an integer of about {int(value.bit_length() * 0.30103)} digits"
        return repr(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, dict):
        return f"an object of {len(value)} key{'s' if len(value) != 1 else ''}"
    if isinstance(value, list | tuple):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    return f"a {type(value).__name__}"


def listing(items: Sequence[object], limit: int = 8) -> str:
    """``"a, b, c"``; past ``limit`` items, the first ``limit`` and ``"… and N more"`` (an
    ellipsis only where something is left out)."""
    names = [str(x) for x in items[:limit]]
    more = len(items) - len(names)
    return ", ".join(names) + (f", … and {more} more" if more > 0 else "")


_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029]")


def printable(text: str, limit: int = 2000) -> str:
    """``text`` safe to print on a terminal, on one line: control characters (an escape
    sequence, a carriage return, a newline) shown as ``\\xNN`` escapes, and at most ``limit``
    characters (the cut said)."""
    cut = text[:limit]
    safe = _CONTROL.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), cut)
    safe = safe.replace("\n", "\\n")
    if len(text) > limit:
        safe += f"… ({len(text) - limit} more characters)"
    return safe


def validation_summary(error: Exception) -> str:
    """One line for a pydantic ``ValidationError``: the first problem's key (``a.b.0``), what
    was wrong and the value (shortened), and how many more problems there are; no URL."""
    errors = getattr(error, "errors", None)
    try:
        items = errors(include_url=False) if callable(errors) else []
    except TypeError:
        items = []
    if not items:
        return printable(str(error).splitlines()[0] if str(error) else type(error).__name__, 300)
    first = items[0]
    loc = ".".join(str(p) for p in first.get("loc", ())) or "(the whole record)"
    msg = str(first.get("msg", "invalid")).rstrip(".")
    line = f"key {loc}: {msg}"
    if "input" in first and first.get("type") != "missing":
        line += f" (found {shorten(first['input'], 60)})"
    if len(items) > 1:
        line += f"; and {len(items) - 1} more problem{'s' if len(items) > 2 else ''}"
    return printable(line, 400)


def _where(path: str | os.PathLike[str] | None, **place: object) -> str:
    parts = [str(path) if path is not None else "<input>"]
    parts += [f"{k} {v}" for k, v in place.items() if v is not None]
    return ", ".join(parts)


#: What would let the operation go ahead: ``"force"`` (replacing existing outputs) or
#: ``"lenient"`` (a lenient reading). Front ends turn it into their own hint (the CLI names
#: its flag); library messages say what is wrong in library terms only.
Remedy = Literal["force", "lenient"]


class HandsDataError(Exception):
    """Root of every error hands-data raises on purpose.

    ``path``: the file or folder concerned; ``remedy``: see :data:`Remedy` (``None`` when
    the input itself must change).
    """

    def __init__(self, message: str, *, path: str | os.PathLike[str] | None = None,
                 remedy: Remedy | None = None) -> None:
        super().__init__(message)
        self.path = Path(path) if path is not None else None
        self.remedy = remedy

    def __reduce__(self) -> tuple[object, ...]:
        # Subclasses take their data as arguments; pickle message and attributes instead, so
        # errors cross process boundaries (worker pools, Dask) intact.
        return (_rebuild, (type(self), self.args, self.__dict__))


def _rebuild(cls: type[HandsDataError], args: tuple[object, ...], state: dict[str, object]) -> HandsDataError:
    err = cls.__new__(cls)
    Exception.__init__(err, *args)
    err.__dict__.update(state)
    return err


class HandsDataWarning(UserWarning):
    """A recoverable problem that a lenient reading accepted (also recorded in the notes)."""


class InputError(HandsDataError):
    """An input file is unreadable or malformed (the generic case)."""


class BvhParseError(InputError):
    """A BVH file does not follow the grammar, or its numbers are unusable."""

    def __init__(
        self,
        path: str | Path | None,
        line: int | None,
        expected: str,
        found: str,
        *,
        column: int | None = None,
        frame: int | None = None,
        joint: str | None = None,
        remedy: Remedy | None = None,
    ) -> None:
        self.line = line
        self.column = column
        self.frame = frame
        self.joint = joint
        self.expected = expected
        self.found = found
        where = _where(path, line=line, column=column, frame=frame, joint=joint)
        super().__init__(f"{where}: expected {expected}, found {found}", path=path, remedy=remedy)


class FbxParseError(InputError):
    """An FBX file is truncated, corrupt, or uses something the reader does not support."""

    def __init__(
        self,
        path: str | Path | None,
        problem: str,
        *,
        offset: int | None = None,
        line: int | None = None,
        node_path: str | None = None,
    ) -> None:
        self.offset = offset
        self.line = line
        self.node_path = node_path
        self.problem = problem
        where = _where(path, **{"byte offset": offset, "line": line, "node": node_path})
        super().__init__(f"{where}: {problem}", path=path)


class UnitError(InputError):
    """The length unit of a file could not be determined or was given wrongly."""


class IndexFileError(InputError):
    """An export folder's index file is malformed or points outside the folder."""

    def __init__(self, path: str | Path | None, entry: str | int | None, problem: str) -> None:
        self.entry = entry
        self.problem = problem
        super().__init__(f"{_where(path, entry=entry)}: {problem}", path=path)


class MissingSourceError(InputError):
    """A source file named by the layout or an index file does not exist."""


class SkeletonError(InputError):
    """A skeleton is inconsistent (cyclic parents, unknown joint, mismatching actors)."""


class AudioError(InputError):
    """An audio file is unreadable, empty, or holds unusable samples."""


class AnnotationError(InputError):
    """A handover annotation file is malformed or inconsistent with the take."""

    def __init__(
        self, path: str | Path | None, problem: str, *, row: int | None = None,
        time: float | None = None,
    ) -> None:
        self.row = row
        self.time = time
        self.problem = problem
        super().__init__(f"{_where(path, row=row, time=time)}: {problem}", path=path)


class TranscriptError(InputError):
    """A transcript (SRT, WebVTT, CSV) is malformed."""

    def __init__(
        self, path: str | os.PathLike[str] | None, problem: str, *, line: int | None = None,
        cue: int | None = None,
    ) -> None:
        self.line = line
        self.cue = cue
        self.problem = problem
        super().__init__(f"{_where(path, line=line, cue=cue)}: {problem}", path=path)


class SyncError(HandsDataError):
    """Audio and motion could not be synchronised consistently."""

    def __init__(self, take: str | None, reason: str, residual: float | None = None) -> None:
        self.take = take
        self.reason = reason
        self.residual = residual
        res = f" (residual {residual * 1e3:.1f} ms)" if residual is not None else ""
        super().__init__(f"take {take or '<unknown>'}: {reason}{res}")


class DatasetError(HandsDataError):
    """A converted dataset folder is missing pieces or is inconsistent."""


class SchemaVersionError(DatasetError):
    """A converted dataset was written with an incompatible schema version."""


class NoHandoversError(DatasetError):
    """A converted dataset has no handovers, so handover analyses have nothing to describe."""

    def __init__(self, path: str | Path | None, n_takes: int) -> None:
        self.n_takes = n_takes
        super().__init__(
            f"{_where(path)}: no handovers in {n_takes} take(s) (handovers.parquet is empty); "
            "expected a dataset converted with handover annotations",
            path=path,
        )


class OutputExistsError(HandsDataError):
    """An output exists and overwriting it was not asked for."""


class ExportError(HandsDataError):
    """An export (MCAP, GLB) cannot be written from the given data."""


class OutputPlaceError(OutputExistsError):
    """An output was asked for where hands-data does not write: inside a dataset, a split or a
    run (outside the places their layout gives), through a symbolic link, or in place of a
    folder that hands-data did not make (``--force`` replaces only its own outputs)."""


class OutputLinkError(ExportError):
    """A folder inside a dataset folder is a symbolic link: hands-data writes and deletes
    only through real folders, never through a link to somewhere else."""

    def __init__(self, path: str | Path, target: str) -> None:
        self.target = target
        super().__init__(
            f"{path}: is a symbolic link (to {target}); a dataset folder's subfolders must be "
            f"real folders, so nothing is written or deleted through it", path=path,
        )


class DatasetLockedError(HandsDataError):
    """Another process is writing the dataset folder (it holds the folder's lock), or, for a
    writer (``reading``), other processes are reading it.

    ``holder``: what the holder wrote about itself (``pid``, ``host``, ``started``,
    ``command``; empty when it has not written it yet)."""

    def __init__(self, path: str | Path, holder: dict[str, object], *, reading: bool = False) -> None:
        self.holder = dict(holder)
        self.reading = reading
        if reading:
            super().__init__(
                f"{path}: other hands-data processes are reading this dataset (stats, export-lerobot, "
                f"evaluate or verify); wait for them to finish, a dataset is not rewritten under its readers",
                path=path,
            )
            return
        if holder:
            who = (f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, "
                   f"running {holder.get('command', '?')!s:.200} since {holder.get('started', '?')}")
        else:
            who = "a process that has not yet said who it is"
        super().__init__(
            f"{path}: another hands-data process is writing this dataset ({who}); wait for it "
            f"to finish, one writer at a time", path=path,
        )


class DatasetIntegrityError(DatasetError):
    """Files of a converted dataset differ from what its manifest records.

    ``problems``: one ``(relative path, what differs)`` pair per file."""

    def __init__(self, path: str | Path, problems: Sequence[tuple[str, str]]) -> None:
        self.problems = tuple(problems)
        shown = "; ".join(f"{p}: {what}" for p, what in self.problems[:10])
        more = f"; and {len(self.problems) - 10} more" if len(self.problems) > 10 else ""
        super().__init__(
            f"{path}: {len(self.problems)} file(s) differ from the manifest: {shown}{more}",
            path=path,
        )


class SplitLeakageError(HandsDataError):
    """A participant (or a take, or a window) would appear on more than one side of a split."""

    def __init__(
        self, participants: Sequence[str], *, takes: Sequence[str] = (),
        windows: Sequence[tuple[str, int]] = (), suggested_test: Sequence[str] = (),
    ) -> None:
        self.participants = tuple(participants)
        self.takes = tuple(takes)
        self.windows = tuple(windows)
        #: a test list that keeps every couple whole (the asked list and the partners it split)
        self.suggested_test = tuple(suggested_test)
        parts = []
        if self.participants:
            parts.append("participants " + ", ".join(self.participants))
        if self.takes:
            parts.append("takes " + ", ".join(self.takes[:8]) + ("…" if len(self.takes) > 8 else ""))
        if self.windows:
            shown = ", ".join(f"{t}@{f}" for t, f in self.windows[:5])
            parts.append(f"{len(self.windows)} windows ({shown}{'…' if len(self.windows) > 5 else ''})")
        fix = ""
        if self.suggested_test:
            fix = ("; a couple goes to one side whole, so test participants that keep every couple whole are "
                   + ",".join(self.suggested_test))
        super().__init__("on more than one side of the split: " + "; ".join(parts or ["?"]) + fix)


class SplitError(HandsDataError):
    """A split cannot be made or read as asked (bad option, too few couples, missing labels)."""

    def __init__(self, problem: str, *, path: str | Path | None = None, line: int | None = None) -> None:
        self.problem = problem
        self.line = line
        where = _where(path, line=line) + ": " if path is not None else ""
        if line is None and path is not None and problem.startswith(f"{path}: "):
            where = ""  # a message that names the file already (validate_versioned's)
        super().__init__(f"{where}{problem}", path=path)


class StaleSplitError(SplitError):
    """A split was made from a dataset whose ``dataset.json`` has changed since."""

    def __init__(self, path: str | Path, expected_sha256: str, found_sha256: str) -> None:
        self.expected_sha256 = expected_sha256
        self.found_sha256 = found_sha256
        super().__init__(
            f"made from a dataset.json with sha256 {expected_sha256[:12]}…, which is now "
            f"{found_sha256[:12]}…; the dataset changed since the split was made",
            path=path,
        )


class SplitMismatchError(SplitError):
    """A split was made from another dataset than the one it is used with (the sha256 of the
    ``dataset.json`` it records is not this dataset's)."""

    def __init__(self, path: str | Path, dataset: str | Path, expected_sha256: str,
                 found_sha256: str) -> None:
        self.dataset = Path(dataset)
        self.expected_sha256 = expected_sha256
        self.found_sha256 = found_sha256
        super().__init__(
            f"made from a dataset.json with sha256 {expected_sha256[:12]}…, but {self.dataset} has "
            f"{found_sha256[:12]}…; the split belongs to another dataset (or this one changed since "
            "the split was made)",
            path=path,
        )


class MissingJointsError(DatasetError):
    """An actor of a take lacks joints that were asked for."""

    def __init__(self, path: str | Path | None, take: str, actor: str, missing: Sequence[str],
                 *, wanted_for: str = "the export") -> None:
        self.take = take
        self.actor = actor
        self.missing = tuple(missing)
        shown = ", ".join(self.missing[:8]) + ("…" if len(self.missing) > 8 else "")
        super().__init__(
            f"{_where(path, take=take, actor=actor)}: has no joint{'s' if len(self.missing) > 1 else ''} "
            f"{shown}; {wanted_for} needs {'them' if len(self.missing) > 1 else 'it'}",
            path=path,
        )


class MissingExtraError(HandsDataError):
    """An optional part of hands-data was used without the extra it needs installed."""

    def __init__(self, extra: str, missing: str, hint: str) -> None:
        self.extra = extra
        self.missing = missing
        self.hint = hint
        super().__init__(f"the {extra!r} extra is not installed ({missing} is missing): {hint}")


class ModelConfigError(HandsDataError):
    """A model configuration file or preset is unreadable, or a key or value is not allowed."""

    def __init__(self, path: str | Path | None, key: str | None, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{_where(path, key=key)}: {problem}", path=path)


class CheckpointError(HandsDataError):
    """A file is not a hands-data safetensors checkpoint, or does not fit the run."""

    def __init__(self, path: str | Path | None, problem: str) -> None:
        self.problem = problem
        super().__init__(f"{_where(path)}: {problem}", path=path)


class CheckpointLayoutError(CheckpointError):
    """A checkpoint was written for another feature layout (joints, window) or split."""

    def __init__(self, path: str | Path | None, differences: Sequence[str]) -> None:
        self.differences = tuple(differences)
        super().__init__(
            path,
            "checkpoint was written for another feature layout: " + "; ".join(self.differences),
        )


class RunError(HandsDataError):
    """A run folder (train-reference, evaluate) is missing, incomplete or does not fit what was
    asked (another split, config or seed; a device that is not there)."""

    def __init__(self, problem: str, *, path: str | Path | None = None, remedy: Remedy | None = None) -> None:
        self.problem = problem
        where = f"{path}: " if path is not None and not problem.startswith(f"{path}:") else ""
        super().__init__(f"{where}{problem}", path=path, remedy=remedy)
