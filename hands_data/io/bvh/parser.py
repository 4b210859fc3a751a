"""BVH syntax: the HIERARCHY and the MOTION block of a file, parsed and checked.

The HIERARCHY is tokenised in Python (it is small); the MOTION block is parsed in bulk by
pandas' C parser (in a few threads for large files, where CPUs are idle) and converted with numpy. Problems are
then located by a slower line scan, so that every :class:`~hands_data.errors.BvhParseError`
names the file, the line (and frame) and what was expected. The result is the joints, End
Sites and channel layout as written, and the ``(F, C)`` channel values in file units: what
they mean (unit, up axis) is :mod:`~hands_data.io.bvh.formats`' business, the
:class:`~hands_data.domain.motion.Motion` :mod:`~hands_data.io.bvh.reader`'s.
"""

from __future__ import annotations

import csv
import io
import math
import re
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.cpus import idle_cpus
from hands_data.errors import BvhParseError, HandsDataWarning, MissingSourceError
from hands_data.kinematics.rotations import EULER_ORDERS

__all__ = ["BVH_CHANNELS", "BVH_EULER_ORDERS"]

_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
_ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
#: The Euler orders a BVH joint can list (each axis once): the six Tait-Bryan orders.
BVH_EULER_ORDERS = tuple(o for o in EULER_ORDERS if len(set(o)) == 3)
#: The channel names BVH knows (matched case-insensitively).
BVH_CHANNELS = _POSITION_CHANNELS + _ROTATION_CHANNELS
_CHANNEL_KIND = {c.lower(): (c[1:4] == "pos", "XYZ".index(c[0])) for c in BVH_CHANNELS}

_PARSE_CHUNK_BYTES = 2 << 20  # below this the MOTION block is parsed in one call
_MAX_THREADS = 8
# the arrays of a motion may take this much memory plus this many times the file's size
_ALLOC_BASE = 256 << 20
_ALLOC_PER_BYTE = 200
_TOKEN_RE = re.compile(r"[{}]|[^\s{}]+")
_MOTION_RE = re.compile(rb"(?m)^[ \t]*MOTION[ \t]*\r?$", re.IGNORECASE)
# The header keys, matched at the start of a stripped line (the value is the rest, stripped):
# anchored, with no quantifier followed by another that can match the same characters, so a
# match is linear in the line's length (``docs/bvh.md``, "Untrusted input").
_FRAMES_RE = re.compile(r"frames\s*+:", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"frame\s*+time\s*+:", re.IGNORECASE)
# A number as BVH writes it. Possessive quantifiers (no backtracking into a run of digits):
# ``fullmatch`` is linear in the token's length (``\d+\.?\d*`` would retry every split of a
# long run of digits followed by a stray character: quadratic).
_NON_BLANK_RE = re.compile(rb"\S")
_NUMBER_RE = re.compile(rb"[+-]?+(?:\d++(?:\.\d*+)?+|\.\d++)(?:[eE][+-]?+\d++)?+")
# A frame time must give a whole number of nanoseconds per frame that means something: from a
# microsecond (1 MHz capture) to an hour per frame.
_MIN_FRAME_TIME_S = 1e-6
_MAX_FRAME_TIME_S = 3600.0
_EOF = "end of file"


# ---------------------------------------------------------------------------------------------
# hierarchy
# ---------------------------------------------------------------------------------------------
@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    channels: tuple[str, ...] = ()


@dataclass
class _Site:
    parent: int
    offset: tuple[float, float, float]
    name: str


@dataclass
class _Hierarchy:
    joints: list[_Joint] = field(default_factory=list)
    sites: list[_Site] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class _Tokens:
    """The HIERARCHY as a token stream with line numbers (1-based), tokenised lazily line by
    line, so that an error is reported without reading the lines after it."""

    def __init__(self, lines: Sequence[str], path: Path, *, eof: str = _EOF,
                 eof_line: int | None = None) -> None:
        """``eof``/``eof_line``: what running out of tokens is reported as, and where."""
        self.path = path
        self._src = lines
        self._next_line = 0  # index in ``lines`` of the next line to tokenise
        self.toks: list[str] = []
        self.lines: list[int] = []
        self.i = 0
        self.eof = eof
        self.last_line = eof_line if eof_line is not None else max(len(lines), 1)

    def _fill(self) -> bool:
        """Tokenise lines until token ``i`` exists; ``False`` when the lines run out first."""
        while self.i >= len(self.toks):
            if self._next_line >= len(self._src):
                return False
            n = self._next_line
            self._next_line += 1
            found = _TOKEN_RE.findall(self._src[n])
            self.toks += found
            self.lines += [n + 1] * len(found)
        return True

    def peek(self) -> str | None:
        return self.toks[self.i] if self._fill() else None

    def line(self) -> int:
        return self.lines[self.i] if self._fill() else self.last_line

    def next(self, expected: str) -> tuple[str, int]:
        if not self._fill():
            raise BvhParseError(self.path, self.last_line, expected, self.eof)
        t, n = self.toks[self.i], self.lines[self.i]
        self.i += 1
        return t, n

    def expect(self, word: str, expected: str | None = None) -> int:
        t, n = self.next(expected or repr(word))
        if t.lower() != word.lower():
            raise BvhParseError(self.path, n, expected or repr(word), repr(t))
        return n

    def rest_of_line(self, line: int) -> list[str]:
        """Tokens left on ``line`` up to a ``{``."""
        out = []
        while self._fill() and self.lines[self.i] == line and self.toks[self.i] not in "{}":
            out.append(self.toks[self.i])
            self.i += 1
        return out

    def number(self, what: str) -> float:
        t, n = self.next(what)
        try:
            v = float(t)
        except ValueError:
            raise BvhParseError(self.path, n, what, repr(t)) from None
        if not math.isfinite(v) or not _NUMBER_RE.fullmatch(t.encode("utf-8", "replace")):
            raise BvhParseError(self.path, n, what, repr(t))
        return v


def _parse_hierarchy(tok: _Tokens, *, lenient: bool) -> _Hierarchy:
    """Parse ``HIERARCHY ROOT name { ... }`` up to (not including) ``MOTION``."""
    path = tok.path
    h = _Hierarchy()
    tok.expect("HIERARCHY", "'HIERARCHY'")
    t, n = tok.next("'ROOT'")
    if t.lower() == "joint":
        if not lenient:
            raise BvhParseError(path, n, "'ROOT' (the first joint; a lenient read takes JOINT as ROOT)", "'JOINT'",
                                 remedy="lenient")
        msg = f"line {n}: first joint written as JOINT, read as ROOT"
        h.notes.append(msg)
        warnings.warn(f"{path}: {msg}", HandsDataWarning, stacklevel=3)
    elif t.lower() != "root":
        raise BvhParseError(path, n, "'ROOT'", repr(t))
    # each stack entry: (joint index or -1 for an End Site, line it opened on, seen OFFSET,
    # seen CHANNELS); the loop is bounded by the number of tokens
    stack: list[list[int | bool]] = []
    # name -> line: a duplicate is reported where it stands, not after the whole hierarchy
    # (names are unique with their namespace prefix exactly when they are without it: the
    # prefix is split off only when every joint has the same one)
    seen: dict[str, int] = {}

    def open_joint(kw_line: int, parent: int) -> None:
        name_toks = tok.rest_of_line(kw_line)
        if not name_toks:
            raise BvhParseError(path, kw_line, "a joint name", repr(tok.peek()) if tok.peek() else tok.eof)
        name = " ".join(name_toks)
        if name in seen:
            raise BvhParseError(path, kw_line, f"a unique joint name ({name!r} is also at line "
                                               f"{seen[name]})", repr(name))
        seen[name] = kw_line
        h.joints.append(_Joint(name=name, parent=parent, line=kw_line))
        tok.expect("{", f"'{{' opening joint {name!r}")
        stack.append([len(h.joints) - 1, kw_line, False, False])

    open_joint(n, -1)
    while stack:
        top = stack[-1]
        j, opened = int(top[0]), int(top[1])
        is_site = j < 0
        owner = h.joints[int(-j - 1)].name if is_site else h.joints[j].name
        what = f"End Site of {owner!r}" if is_site else f"joint {owner!r}"
        t, n = tok.next(f"'}}' closing {what} (opened at line {opened})")
        word = t.lower()
        if word == "}":
            if not top[2]:
                raise BvhParseError(path, n, f"OFFSET in {what}", "'}'")
            if not is_site and not top[3]:
                raise BvhParseError(path, n, f"CHANNELS in {what}", "'}'", joint=owner)
            stack.pop()
        elif word == "offset":
            if top[2]:
                raise BvhParseError(path, n, f"one OFFSET per {what}", "a second OFFSET")
            what_num = f"a finite number in the OFFSET of {what}"
            vec = (tok.number(what_num), tok.number(what_num), tok.number(what_num))
            if is_site:
                h.sites[-1].offset = vec
            else:
                h.joints[j].offset = vec
            top[2] = True
        elif word == "channels" and not is_site:
            if top[3]:
                raise BvhParseError(path, n, f"one CHANNELS per {what}", "a second CHANNELS", joint=owner)
            c, cn = tok.next("a channel count 0..6")
            if not (c.isascii() and c.isdigit()) or int(c) > 6:
                raise BvhParseError(path, cn, "a channel count 0..6", repr(c), joint=owner)
            names: list[str] = []
            for _ in range(int(c)):
                name, ln = tok.next(f"{c} channel names")
                if name.lower() not in _CHANNEL_KIND:
                    raise BvhParseError(path, ln, f"a channel name ({', '.join(BVH_CHANNELS)})", repr(name),
                                        joint=owner)
                if name.lower() in (x.lower() for x in names):
                    raise BvhParseError(path, ln, "each channel at most once", f"{name!r} twice", joint=owner)
                names.append(name)
            h.joints[j].channels = tuple(names)
            top[3] = True
        elif word == "joint" and not is_site:
            if not top[2]:
                raise BvhParseError(path, n, f"OFFSET before child joints of {what}", "'JOINT'")
            open_joint(n, j)
        elif word == "end" and not is_site:
            following = tok.peek()
            if following is not None and following.lower() == "site" and tok.line() == n:
                tok.next("'Site'")
            site_name = " ".join(tok.rest_of_line(n))
            h.sites.append(_Site(parent=j, offset=(0.0, 0.0, 0.0), name=site_name))
            tok.expect("{", f"'{{' opening the End Site of {owner!r}")
            stack.append([-j - 1, n, False, True])
        elif word == "root" and not is_site:
            raise BvhParseError(path, n, f"'JOINT' or '}}' in {what} (ROOT only starts a file)", "'ROOT'")
        else:
            allowed = "OFFSET or '}'" if is_site else "OFFSET, CHANNELS, JOINT, End Site or '}'"
            raise BvhParseError(path, n, f"{allowed} in {what}", repr(t))
    return h


def _site_arrays(h: _Hierarchy) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    return (np.array([s.parent for s in h.sites], dtype=np.intp),
            np.array([s.offset for s in h.sites], dtype=np.float64).reshape(-1, 3))


# ---------------------------------------------------------------------------------------------
# MOTION block
# ---------------------------------------------------------------------------------------------
def _find_line_start(raw: bytes, pos: int) -> int:
    return raw.rfind(b"\n", 0, pos) + 1


def _line_number(raw: bytes, pos: int) -> int:
    return raw.count(b"\n", 0, pos) + 1


def _display(b: bytes, limit: int = 40) -> str:
    s = b[:limit].decode("utf-8", "backslashreplace")
    return repr(s + ("…" if len(b) > limit else ""))


def _first_row_fields(buf: bytes, start: int = 0) -> int:
    """How many whitespace-separated fields the first non-blank line of ``buf[start:]`` holds."""
    m = _NON_BLANK_RE.search(buf, start)
    if m is None:
        return 0
    end = buf.find(b"\n", m.start())
    return len(buf[m.start():end if end >= 0 else len(buf)].split())


def _read_csv(buf: bytes, start: int, n_cols: int, sep: str) -> NDArray[np.float64] | None:
    # pandas takes its field count from the first row: with more fields there than names, it
    # drops the extra ones of every row (with a ParserWarning) instead of failing
    if _first_row_fields(buf, start) != n_cols:
        return None
    handle = io.BytesIO(buf)  # shares ``buf`` (no copy); the parse starts at ``start``
    handle.seek(start)
    try:
        df = pd.read_csv(
            handle, sep=sep, header=None, names=range(n_cols), index_col=False,
            engine="c", dtype=np.float64, na_filter=False, quoting=csv.QUOTE_NONE,
            skip_blank_lines=True,
        )
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError):
        return None
    vals = df.to_numpy(dtype=np.float64, copy=False)
    if vals.shape[1] != n_cols:
        return None
    return vals


def _parse_chunk(buf: bytes, n_cols: int, start: int = 0) -> NDArray[np.float64] | None:
    """Bulk-parse ``buf[start:]``, whitespace-separated rows of exactly ``n_cols`` finite
    numbers; ``None`` on any problem.

    First with single spaces as separators (what writers write; pandas' C parser takes a
    one-character separator about 1.4x faster than a whitespace pattern), then, for tabs,
    doubled or leading spaces (a failure or a missing value there), with any whitespace.
    Both use the same number conversion, so they give the same values where both parse.
    """
    if _NON_BLANK_RE.search(buf, start) is None:
        return np.empty((0, n_cols))
    for sep in (" ", r"\s+"):
        vals = _read_csv(buf, start, n_cols, sep)
        if vals is not None and np.isfinite(vals).all():
            return vals
    return None


def _parse_block(buf: bytes, n_cols: int, threads: int, start: int = 0) -> NDArray[np.float64] | None:
    """Parse the MOTION data ``buf[start:]``: in one call, or split at line breaks into
    ``threads`` chunks parsed in parallel. The values are finite, or ``None``."""
    n = len(buf) - start
    k = max(1, min(threads, n // _PARSE_CHUNK_BYTES))
    if k == 1:
        return _parse_chunk(buf, n_cols, start)
    cuts = [start]
    for q in range(1, k):
        c = buf.find(b"\n", max(start + n * q // k, cuts[-1]))
        cuts.append(len(buf) if c < 0 else c + 1)
    cuts.append(len(buf))
    chunks = [buf[a:b] for a, b in zip(cuts, cuts[1:], strict=False) if b > a]
    with ThreadPoolExecutor(len(chunks)) as ex:  # pandas' C parser releases the GIL
        parts = list(ex.map(_parse_chunk, chunks, [n_cols] * len(chunks)))
    done = [p for p in parts if p is not None]
    if len(done) != len(parts):
        return None
    return np.concatenate(done, axis=0)


@dataclass
class _BadLine:
    line: int
    frame: int
    expected: str
    found: str
    start: int  # byte offset of the line in the block
    short: bool  # too few values


def _scan_block(block: bytes, n_cols: int, first_line: int) -> _BadLine | None:
    """The slow path: find the first bad data line (count, syntax, finiteness)."""
    frame = 0
    pos = 0
    n = len(block)
    line = first_line
    while pos < n:
        end = block.find(b"\n", pos)
        if end < 0:
            end = n
        toks = block[pos:end].split()
        if toks:
            if len(toks) != n_cols:
                few = len(toks) < n_cols
                return _BadLine(line, frame, f"{n_cols} values (one per channel)",
                                f"{len(toks)} ({'too few' if few else 'too many'})", pos, few)
            for k, t in enumerate(toks):
                if not _NUMBER_RE.fullmatch(t):
                    return _BadLine(line, frame, f"a number (value {k + 1} of {n_cols})",
                                    _display(t), pos, False)
                if not math.isfinite(float(t)):
                    return _BadLine(line, frame, f"a finite number (value {k + 1} of {n_cols})",
                                    _display(t), pos, False)
            frame += 1
        pos = end + 1
        line += 1
    return None


# ---------------------------------------------------------------------------------------------
# reading a file: bytes, hierarchy, MOTION header, frames
# ---------------------------------------------------------------------------------------------
@dataclass
class _MotionHeader:
    """The ``MOTION`` section's header and where its frame lines start."""

    frames_declared: int
    frames_line: int
    frame_time_s: float
    raw: bytes  # the file
    start: int  # where the frame lines start in ``raw``
    first_data_line: int

    @property
    def block(self) -> bytes:
        """The frame lines (a copy: the bulk parse reads ``raw`` from ``start`` in place)."""
        return self.raw[self.start:]


@dataclass
class _ChannelLayout:
    """Where each joint's channels are in a frame line: column per (joint, axis), -1 if none."""

    rot_cols: NDArray[np.intp]  # (J, 3), in the joint's channel order
    pos_cols: NDArray[np.intp]  # (J, 3), x y z
    orders: list[str]  # the joint's rotation order, e.g. "ZXY"
    n_cols: int


def _read_bytes(p: Path) -> bytes:
    try:
        return p.read_bytes()
    except FileNotFoundError:
        raise MissingSourceError(f"{p}: BVH file not found", path=p) from None
    except IsADirectoryError:
        raise MissingSourceError(f"{p}: is a folder, not a BVH file", path=p) from None


def _read_hierarchy(
    raw: bytes, p: Path, lenient: bool, note: Callable[[str], None], notes: list[str]
) -> tuple[_Hierarchy, re.Match[bytes], int]:
    """Decode and parse ``HIERARCHY`` up to ``MOTION``: ``(hierarchy, MOTION match, its line)``."""
    bom = 3 if raw.startswith(b"\xef\xbb\xbf") else 0
    m = _MOTION_RE.search(raw, bom)
    head_end = m.start() if m else len(raw)
    head = raw[bom:head_end]
    try:
        head_text = head.decode("utf-8")
    except UnicodeDecodeError as e:
        line = _line_number(head, e.start)
        col = e.start - _find_line_start(head, e.start) + 1
        if not lenient:
            raise BvhParseError(
                p, line, "UTF-8 text (a lenient read takes latin-1 names)",
                f"byte 0x{head[e.start]:02x}", column=col, remedy="lenient",
            ) from None
        head_text = head.decode("latin-1")
        note(f"line {line}: not UTF-8, hierarchy read as latin-1")
    head_lines = head_text.split("\n")
    if head_lines and head_lines[-1] == "":
        head_lines.pop()  # the line break ending the last line does not start a new one
    motion_line = _line_number(raw, m.start()) if m else None
    tok = _Tokens(head_lines, p, eof="'MOTION'" if m else _EOF, eof_line=motion_line)
    h = _parse_hierarchy(tok, lenient=lenient)
    notes.extend(h.notes)
    if tok.peek() is not None:
        t, n = tok.next("'MOTION'")
        if t.lower() == "root":
            raise BvhParseError(p, n, "'MOTION' after the root joint (a BVH file holds one ROOT)", "a second 'ROOT'")
        raise BvhParseError(p, n, "'MOTION'", repr(t))
    if m is None or motion_line is None:
        raise BvhParseError(p, tok.last_line, "'MOTION'", _EOF)
    return h, m, motion_line


def _read_motion_header(raw: bytes, m: re.Match[bytes], motion_line: int, p: Path) -> _MotionHeader:
    """The ``Frames:`` and ``Frame Time:`` lines after ``MOTION`` (blank lines skipped)."""
    pos = raw.find(b"\n", m.end())
    pos = len(raw) if pos < 0 else pos + 1
    line_no = motion_line + 1
    header: list[tuple[str, int]] = []
    while len(header) < 2:
        if pos >= len(raw):
            want = "'Frames: <count>'" if not header else "'Frame Time: <seconds>'"
            total_lines = raw.count(b"\n") + (0 if raw.endswith(b"\n") else 1)
            raise BvhParseError(p, min(line_no, total_lines), want, _EOF)
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end
        text = raw[pos:end].decode("utf-8", "replace").strip()
        if text:
            header.append((text, line_no))
        pos = end + 1
        line_no += 1
    (ftext, fline), (ttext, tline) = header
    fm = _FRAMES_RE.match(ftext)
    if not fm:
        raise BvhParseError(p, fline, "'Frames: <count>'", repr(ftext[:40]))
    count = ftext[fm.end():].strip()
    if not (count.isascii() and count.isdigit() and len(count) <= 18):
        raise BvhParseError(p, fline, "a whole number of frames", repr(count[:40]))
    tm = _FRAME_TIME_RE.match(ttext)
    if not tm:
        raise BvhParseError(p, tline, "'Frame Time: <seconds>'", repr(ttext[:40]))
    ft_text = ttext[tm.end():].strip()
    frame_time = (float(ft_text) if _NUMBER_RE.fullmatch(ft_text.encode("ascii", "replace"))
                  else math.nan)  # float() alone also takes '0_033', 'inf', '１'
    if not (math.isfinite(frame_time) and frame_time > 0):
        raise BvhParseError(p, tline, "a positive frame time in seconds", repr(ft_text[:40]))
    if not _MIN_FRAME_TIME_S <= frame_time <= _MAX_FRAME_TIME_S:
        raise BvhParseError(p, tline, f"a frame time from {_MIN_FRAME_TIME_S:g} to "
                                      f"{_MAX_FRAME_TIME_S:g} s", repr(ft_text[:40]))
    return _MotionHeader(
        frames_declared=int(count), frames_line=fline, frame_time_s=frame_time,
        raw=raw, start=min(pos, len(raw)), first_data_line=line_no,
    )


def _channel_layout(joints: Sequence[_Joint]) -> _ChannelLayout:
    col = 0
    rot_cols = np.full((len(joints), 3), -1, dtype=np.intp)
    pos_cols = np.full((len(joints), 3), -1, dtype=np.intp)
    orders: list[str] = []
    for j, jt in enumerate(joints):
        axes = ""
        for c in jt.channels:
            is_pos, axis = _CHANNEL_KIND[c.lower()]
            if is_pos:
                pos_cols[j, axis] = col
            else:
                rot_cols[j, len(axes)] = col
                axes += "XYZ"[axis]
            col += 1
        orders.append(axes + "".join(a for a in "XYZ" if a not in axes))
    return _ChannelLayout(rot_cols, pos_cols, orders, col)


def _read_frames(
    hd: _MotionHeader, n_cols: int, p: Path, lenient: bool, note: Callable[[str], None],
    threads: int | None,
) -> NDArray[np.float64]:
    """The ``(F, C)`` channel values of the frame lines (checked against ``Frames:``)."""
    first = hd.first_data_line
    if n_cols == 0:
        block = hd.block
        extra = None if not block or block.isspace() else _scan_block(block, 0, first)
        if extra is not None:
            raise BvhParseError(p, extra.line, "no values (the skeleton has no channels)", extra.found,
                                frame=extra.frame)
        n_frames = hd.frames_declared
        bound = block.count(b"\n") + 1
        if n_frames > bound:
            if not lenient:
                raise BvhParseError(
                    p, hd.frames_line, f"at most {bound} frames (one empty line each: the skeleton has no channels)",
                    f"Frames: {hd.frames_declared}",
                )
            note(f"Frames: said {hd.frames_declared}, the file has room for {bound}")
            n_frames = bound
        return np.empty((n_frames, 0))
    vals = _parse_block(hd.raw, n_cols, threads or idle_cpus(_MAX_THREADS), hd.start)
    if vals is None:
        block = hd.block
        bad = _scan_block(block, n_cols, first)
        if bad is None:  # the bulk parser refused something the scan accepts
            raise BvhParseError(p, first, f"{n_cols} numbers per frame line", "unparseable data")
        rest = block[bad.start:]
        nl = rest.find(b"\n")
        is_last = nl < 0 or not rest[nl + 1:].strip()
        if lenient and bad.short and is_last:
            note(f"line {bad.line}: last frame line truncated ({bad.found.split()[0]} of {n_cols} values), dropped")
            vals = _parse_block(block[:bad.start], n_cols, 1)
            if vals is None:  # pragma: no cover - the scan found nothing before
                raise BvhParseError(p, bad.line, bad.expected, bad.found, frame=bad.frame)
        else:
            raise BvhParseError(p, bad.line, bad.expected, bad.found, frame=bad.frame)
    if vals.shape[0] != hd.frames_declared:
        if not lenient:
            raise BvhParseError(
                p, hd.frames_line,
                f"{hd.frames_declared} frame lines as 'Frames:' says (a lenient read takes the data)",
                f"{vals.shape[0]}", remedy="lenient",
            )
        note(f"Frames: said {hd.frames_declared}, data has {vals.shape[0]}; read {vals.shape[0]}")
    return vals


def _check_allocation(p: Path, hd: _MotionHeader, n_frames: int, n_joints: int, n_bytes: int) -> None:
    """Bound the arrays by the input: frames and joints are each bounded by the file's size,
    their product is not (many CHANNELS 0 joints over many short frame lines)."""
    need = n_frames * n_joints * (9 + 3) * 8
    if need > _ALLOC_BASE + _ALLOC_PER_BYTE * n_bytes:
        raise BvhParseError(
            p, hd.frames_line, f"a motion whose arrays fit {_ALLOC_PER_BYTE}x the file's size "
            f"({n_bytes} bytes) plus {_ALLOC_BASE >> 20} MiB",
            f"{n_frames} frames x {n_joints} joints ({need >> 20} MiB)",
        )
