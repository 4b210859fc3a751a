"""BVH (Biovision Hierarchy) reader and writer.

``read_bvh`` returns a :class:`~hands_data.domain.motion.Motion` in metres; ``write_bvh`` writes one.
The HIERARCHY is tokenised in Python (it is small); the MOTION block is parsed in bulk by
pandas' C parser (in a few threads for large files) and converted with numpy. Problems are
then located by a slower line scan, so that every :class:`~hands_data.errors.BvhParseError`
names the file, the line (and frame) and what was expected. ``docs/bvh.md`` describes the
accepted grammar, unit and up-axis detection, the root convention, lenient mode and errors.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.atomic import atomic_write_text
from hands_data.domain.conventions import (
    NS_PER_S,
    UNIT_TO_METRES,
    LengthUnit,
    RootConvention,
    SourceUnit,
    frame_period_ns_from_seconds,
)
from hands_data.domain.motion import EndSite, Motion
from hands_data.errors import (
    BvhParseError,
    HandsDataWarning,
    MissingSourceError,
    SkeletonError,
    UnitError,
)
from hands_data.kinematics.fk import fk
from hands_data.kinematics.rotations import EULER_ORDERS, euler_to_rotmat, rotmat_to_euler

__all__ = [
    "BVH_CHANNELS",
    "BVH_EULER_ORDERS",
    "UNIT_THRESHOLDS",
    "detect_unit",
    "detect_up_axis",
    "read_bvh",
    "write_bvh",
]

_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
_ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
#: The Euler orders a BVH joint can list (each axis once): the six Tait-Bryan orders.
BVH_EULER_ORDERS = tuple(o for o in EULER_ORDERS if len(set(o)) == 3)
#: The channel names BVH knows (matched case-insensitively).
BVH_CHANNELS = _POSITION_CHANNELS + _ROTATION_CHANNELS
_CHANNEL_KIND = {c.lower(): (c[1:4] == "pos", "XYZ".index(c[0])) for c in BVH_CHANNELS}

#: Unit detection from the largest extent ``E`` of the rest pose (joints and End Sites, in file
#: units): ``E < 5`` is metres, ``5 <= E < 500`` centimetres, ``E >= 500`` millimetres. A human
#: is 1-2.5 m tall or wide, so the three ranges do not overlap for a whole body; a hand alone
#: (~0.2 m) is ambiguous (200 mm reads as centimetres), see ``docs/bvh.md``.
UNIT_THRESHOLDS: tuple[tuple[float, str], ...] = ((5.0, "m"), (500.0, "cm"), (math.inf, "mm"))
#: Rest-pose sizes (metres) a whole human body has; outside it the detection is noted as unsure.
_HUMAN_EXTENT_M = (0.8, 3.0)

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
                    raise BvhParseError(path, ln, f"a channel name ({', '.join(BVH_CHANNELS)})", repr(name), joint=owner)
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


def _first_row_fields(chunk: bytes) -> int:
    """How many whitespace-separated fields the chunk's first non-blank line holds."""
    m = _NON_BLANK_RE.search(chunk)
    if m is None:
        return 0
    end = chunk.find(b"\n", m.start())
    return len(chunk[m.start():end if end >= 0 else len(chunk)].split())


def _read_csv(chunk: bytes, n_cols: int, sep: str) -> NDArray[np.float64] | None:
    # pandas takes its field count from the first row: with more fields there than names, it
    # drops the extra ones of every row (with a ParserWarning) instead of failing
    if _first_row_fields(chunk) != n_cols:
        return None
    try:
        df = pd.read_csv(
            io.BytesIO(chunk), sep=sep, header=None, names=range(n_cols), index_col=False,
            engine="c", dtype=np.float64, na_filter=False, quoting=csv.QUOTE_NONE,
            skip_blank_lines=True,
        )
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError):
        return None
    vals = df.to_numpy(dtype=np.float64, copy=False)
    if vals.shape[1] != n_cols:
        return None
    return vals


def _parse_chunk(chunk: bytes, n_cols: int) -> NDArray[np.float64] | None:
    """Bulk-parse whitespace-separated rows of exactly ``n_cols`` numbers; ``None`` on any problem.

    First with single spaces as separators (what writers write; pandas' C parser takes a
    one-character separator about 1.4x faster than a whitespace pattern), then, for tabs,
    doubled or leading spaces (a failure or a missing value there), with any whitespace.
    Both use the same number conversion, so they give the same values where both parse.
    """
    if not chunk or chunk.isspace():
        return np.empty((0, n_cols))
    vals = _read_csv(chunk, n_cols, " ")
    if vals is not None and np.isfinite(vals).all():
        return vals
    return _read_csv(chunk, n_cols, r"\s+")


def _parse_block(block: bytes, n_cols: int, threads: int) -> NDArray[np.float64] | None:
    """Parse the MOTION data, split at line breaks into ``threads`` chunks parsed in parallel."""
    n = len(block)
    k = max(1, min(threads, n // _PARSE_CHUNK_BYTES))
    if k == 1:
        return _parse_chunk(block, n_cols)
    cuts = [0]
    for q in range(1, k):
        c = block.find(b"\n", max(n * q // k, cuts[-1]))
        cuts.append(n if c < 0 else c + 1)
    cuts.append(n)
    chunks = [block[a:b] for a, b in zip(cuts, cuts[1:], strict=False) if b > a]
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
# units and axes
# ---------------------------------------------------------------------------------------------
def _rest_points(parents: NDArray[np.intp], offsets: NDArray[np.float64],
                 site_parents: NDArray[np.intp], site_offsets: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(J + S, 3)`` rest-pose positions (identity rotations) of joints then End Sites."""
    pos = np.zeros_like(offsets)
    for j in range(parents.shape[0]):  # file order: parents come first
        p = parents[j]
        pos[j] = offsets[j] + (pos[p] if p >= 0 else 0.0)
    sites = pos[site_parents] + site_offsets if site_parents.size else np.zeros((0, 3))
    return np.concatenate([pos, sites], axis=0)


def detect_unit(extent: float) -> str:
    """The length unit of a skeleton whose rest pose spans ``extent`` file units (see ``UNIT_THRESHOLDS``).

    Raises ``UnitError`` for a zero or non-finite extent.
    """
    if not math.isfinite(extent) or extent <= 0:
        raise UnitError(f"cannot detect the unit of a skeleton of extent {extent!r}: pass unit=")
    for limit, unit in UNIT_THRESHOLDS:
        if extent < limit:
            return unit
    return "mm"


def _up_scores(points: NDArray[np.float64], parents: NDArray[np.intp]) -> NDArray[np.float64]:
    """``(3,)`` per-axis score of being "up" for posed joint positions ``(..., J, 3)``."""
    n = parents.shape[0]
    pts = points.reshape(-1, n, 3)
    kids: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(j)
    hub = next((j for j in range(n) if len(kids[j]) >= 2), None)
    if hub is None:  # a single chain: its mean direction
        return np.abs((pts - pts[:, :1]).mean(axis=1)).sum(axis=0)
    owner = np.full(n, -1, dtype=np.intp)
    for k, c in enumerate(kids[hub]):
        owner[c] = k
    for j in range(n):  # parents precede children in file order
        if owner[j] < 0 and parents[j] >= 0 and owner[parents[j]] >= 0:
            owner[j] = owner[parents[j]]
    score = np.zeros(3)
    for k in range(len(kids[hub])):
        members = np.flatnonzero(owner == k)
        score += np.abs((pts[:, members] - pts[:, hub : hub + 1]).mean(axis=1)).sum(axis=0)
    return score


def detect_up_axis(points: NDArray[np.float64], parents: NDArray[np.intp]) -> str | None:
    """The up axis (``"X"|"Y"|"Z"``) of a posed body, or ``None`` when it is not clear.

    ``points``: ``(J, 3)`` or ``(K, J, 3)`` joint positions (K poses), joints in an order where
    parents come first. The body branches at its first joint with several children (the
    pelvis): legs point down, the spine up, and the arms, on both sides, cancel sideways; so
    the axis along which the mean directions of that joint's subtrees are longest is up. It
    is "clear" when that axis scores at least ``1.5`` times the next one.
    """
    score = _up_scores(np.asarray(points, dtype=np.float64), np.asarray(parents, dtype=np.intp))
    second, best = np.sort(score)[-2:]
    if not best > 0 or best < 1.5 * second:
        return None
    return "XYZ"[int(np.argmax(score))]


def _spine_over_legs_up(points: NDArray[np.float64], parents: NDArray[np.intp]) -> str | None:
    """The up axis from the spine against the legs, or ``None`` when that is not clear.

    ``points``: ``(K, J, 3)`` poses. At the first joint with several children (the pelvis) the
    subtree of most joints is the spine (with the arms), the others are the legs; the signed
    mean direction of the spine minus that of the legs points up whether the body stands or
    sits (a seated body's thighs point forward as much as its shins point down, which leaves
    :func:`detect_up_axis`, scoring every subtree by its length, undecided). "Clear": the axis
    scores at least ``1.5`` times the next one.
    """
    n = parents.shape[0]
    pts = points.reshape(-1, n, 3)
    n_kids = np.bincount(parents[parents >= 0], minlength=n)
    hubs = np.flatnonzero(n_kids >= 2)
    if hubs.size == 0:
        return None
    hub = int(hubs[0])
    owner = np.full(n, -1, dtype=np.intp)
    for k, c in enumerate(np.flatnonzero(parents == hub)):
        owner[c] = k
    for j in range(n):  # parents precede children in file order
        if owner[j] < 0 and parents[j] >= 0 and owner[parents[j]] >= 0:
            owner[j] = owner[parents[j]]
    groups = [np.flatnonzero(owner == k) for k in range(int(n_kids[hub]))]
    dirs = np.array([(pts[:, g] - pts[:, hub : hub + 1]).mean(axis=(0, 1)) for g in groups])
    spine = int(np.argmax([len(g) for g in groups]))
    score = np.abs(dirs[spine] - np.delete(dirs, spine, axis=0).mean(axis=0))
    second, best = np.sort(score)[-2:]
    if not best > 0 or best < 1.5 * second:
        return None
    return "XYZ"[int(np.argmax(score))]


def _rest_frame_up(parents: NDArray[np.intp], offsets: NDArray[np.float64],
                   pos_cols: NDArray[np.intp], extent: float) -> str | None:
    """The axis of the root-to-pelvis rest offset when it alone lifts the body (iClone's Z)."""
    n = parents.shape[0]
    n_kids = np.bincount(parents[parents >= 0], minlength=n)
    hubs = np.flatnonzero(n_kids >= 2)
    if hubs.size == 0 or parents[hubs[0]] < 0 or np.any(offsets[0] != 0):
        return None
    lift = np.zeros(3)
    j = int(hubs[0])
    while parents[j] >= 0:
        if np.any(pos_cols[j] >= 0):  # channels replace this offset: it says nothing
            return None
        lift += offsets[j]
        j = int(parents[j])
    norm = float(np.linalg.norm(lift))
    a = int(np.argmax(np.abs(lift)))
    if norm > 0.25 * extent and abs(lift[a]) > 0.9 * norm:
        return "XYZ"[a]
    return None


# ---------------------------------------------------------------------------------------------
# reader
# ---------------------------------------------------------------------------------------------
def _euler_channels_to_rotmat(
    vt: NDArray[np.float64], cols: NDArray[np.intp], order: str
) -> NDArray[np.float64]:
    """``(Jg, F, 3, 3)`` joint-major rotations from degree channels.

    ``vt``: ``(C, F)`` channel values; ``cols``: ``(Jg, 3)`` channel of the angle about
    ``order[k]`` (``-1``: no channel, angle 0); intrinsic, as BVH lists them.
    """
    ang = np.zeros((cols.shape[0], vt.shape[1], 3))  # joint-major in, joint-major out
    for k in range(3):
        have = cols[:, k] >= 0
        if have.all():
            ang[:, :, k] = vt[cols[:, k]]
        elif have.any():
            ang[have, :, k] = vt[cols[have, k]]
    return euler_to_rotmat(ang, order, extrinsic=False)


def _split_actor(names: list[str]) -> tuple[str | None, list[str]]:
    """Split a namespace prefix common to every joint (``Dan:Hips`` -> ``Dan``, ``Hips``)."""
    if not names or any(":" not in n for n in names):
        return None, names
    prefixes = {n.rpartition(":")[0] for n in names}
    if len(prefixes) != 1:
        return None, names
    actor = prefixes.pop()
    if not actor:
        return None, names
    return actor, [n[len(actor) + 1:] for n in names]


def _default_threads() -> int:
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(n, _MAX_THREADS))


@dataclass
class _MotionHeader:
    """The ``MOTION`` section's header and where its frame lines start."""

    frames_declared: int
    frames_line: int
    frame_time_s: float
    block: bytes  # the frame lines
    first_data_line: int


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
        block=raw[pos:] if pos < len(raw) else b"", first_data_line=line_no,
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
    block, first = hd.block, hd.first_data_line
    if n_cols == 0:
        extra = None if not block or block.isspace() else _scan_block(block, 0, first)
        if extra is not None:
            raise BvhParseError(p, extra.line, "no values (the skeleton has no channels)", extra.found, frame=extra.frame)
        n_frames = hd.frames_declared
        bound = block.count(b"\n") + 1
        if n_frames > bound:
            if not lenient:
                raise BvhParseError(p, hd.frames_line, f"at most {bound} frames (one empty line each: the skeleton has no channels)", f"Frames: {hd.frames_declared}")
            note(f"Frames: said {hd.frames_declared}, the file has room for {bound}")
            n_frames = bound
        return np.empty((n_frames, 0))
    vals = _parse_block(block, n_cols, threads or _default_threads())
    if vals is not None and not np.isfinite(vals).all():
        vals = None
    if vals is None:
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
                p, hd.frames_line, f"{hd.frames_declared} frame lines as 'Frames:' says (a lenient read takes the data)",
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


def _source_unit(
    unit: SourceUnit, p: Path, extent: float, parents: NDArray[np.intp], offsets: NDArray[np.float64],
    h: _Hierarchy, layout: _ChannelLayout, vals: NDArray[np.float64], notes: list[str],
) -> LengthUnit:
    """The file's length unit: ``unit``, or detected from the rest pose's size."""
    if unit != "auto":
        return unit
    pos_cols = layout.pos_cols
    if extent == 0.0 and vals.shape[0] and np.any(pos_cols[1:] >= 0):
        # zero offsets with the translations in the channels: size the first frame instead
        first = offsets.copy()
        for j in range(1, offsets.shape[0]):
            for a in range(3):
                if pos_cols[j, a] >= 0:
                    first[j, a] = vals[0, pos_cols[j, a]]
        site_par, site_off = _site_arrays(h)
        extent = float(np.max(np.ptp(_rest_points(parents, first, site_par, site_off), axis=0)))
    try:
        src_unit = detect_unit(extent)
    except UnitError as e:
        raise UnitError(f"{p}: {e}", path=p) from None
    size_m = extent * UNIT_TO_METRES[src_unit]
    if not _HUMAN_EXTENT_M[0] <= size_m <= _HUMAN_EXTENT_M[1]:
        notes.append(
            f"unit detected as {src_unit!r} from a rest pose {extent:g} {src_unit} across "
            f"({size_m:.3g} m, not a whole human body): ambiguous, pass unit= to be sure"
        )
    return src_unit


def _site_arrays(h: _Hierarchy) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    return (np.array([s.parent for s in h.sites], dtype=np.intp),
            np.array([s.offset for s in h.sites], dtype=np.float64).reshape(-1, 3))


def _local_transforms(
    vals: NDArray[np.float64], layout: _ChannelLayout, offsets: NDArray[np.float64],
    parents: NDArray[np.intp], scale: float, root_convention: RootConvention,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint-major local rotations ``(J, F, 3, 3)`` and translations ``(J, F, 3)`` (metres)."""
    n_joints, n_frames = offsets.shape[0], vals.shape[0]
    rot_cols, pos_cols = layout.rot_cols, layout.pos_cols
    vt = vals.T  # (C, F)
    groups: dict[str, list[int]] = {}
    for j in range(n_joints):
        groups.setdefault(layout.orders[j] if rot_cols[j, 0] >= 0 else "", []).append(j)
    if len(groups) == 1 and "" not in groups:  # one order on every joint: no copy
        rot_jm = _euler_channels_to_rotmat(vt, rot_cols, next(iter(groups)))
    else:
        rot_jm = np.empty((n_joints, n_frames, 3, 3))
        for order, js_list in groups.items():
            js = np.asarray(js_list, dtype=np.intp)
            rot_jm[js] = np.eye(3) if order == "" else _euler_channels_to_rotmat(vt, rot_cols[js], order)

    trans_jm = np.empty((n_joints, n_frames, 3))
    trans_jm[:] = (offsets * scale)[:, None, :]
    root_add = root_convention == "channels+offset"
    for a in range(3):
        js = np.flatnonzero(pos_cols[:, a] >= 0)
        if js.size == 0:
            continue
        trans_jm[js, :, a] = vt[pos_cols[js, a]] * scale
        if root_add:
            roots = js[parents[js] < 0]
            trans_jm[roots, :, a] += offsets[roots, a][:, None] * scale
    return rot_jm, trans_jm


def _up_axis(
    parents: NDArray[np.intp], rot_jm: NDArray[np.float64], trans_jm: NDArray[np.float64],
    rest: NDArray[np.float64], offsets: NDArray[np.float64], layout: _ChannelLayout,
    extent: float, scale: float, notes: list[str],
) -> str:
    """The up axis of the posed body (the world the motion lives in), else of the rest pose."""
    n_joints, n_frames = rot_jm.shape[0], rot_jm.shape[1]
    n_kids = np.bincount(parents[parents >= 0], minlength=n_joints)
    hub_kids = next((int(k) for k in n_kids if k >= 2), 0)
    if not 2 <= hub_kids <= 4:
        notes.append(
            f"the skeleton's first branching joint has {hub_kids} children, not a pelvis' 2-4 "
            "(legs and spine; a hand-only skeleton?): up axis not detected, Y assumed"
        )
        return "Y"
    if n_frames:
        sample = np.unique(np.array([0, n_frames // 2, n_frames - 1]))
        posed = fk(parents, rot_jm[:, sample].transpose(1, 0, 2, 3),
                   trans_jm[:, sample].transpose(1, 0, 2))[1]
    else:
        posed = rest[None, :n_joints] * scale
    found = detect_up_axis(posed, parents)
    up = found or "Y"
    # a seated body leaves the first check undecided; the spine against the legs may confirm Y
    if found is None and _spine_over_legs_up(posed, parents) != "Y":
        notes.append("up axis not clear from the pose, Y assumed")
    rest_up = _rest_frame_up(parents, offsets, layout.pos_cols, extent)
    if rest_up is not None and rest_up != up and n_frames:
        notes.append(
            f"the rest pose is {rest_up}-up (root-to-pelvis offset along {rest_up}) but the "
            f"root's rotation channels pose the body {up}-up: up_axis records {up!r}"
        )
    return up


def read_bvh(
    path: str | os.PathLike[str],
    *,
    unit: SourceUnit = "auto",
    lenient: bool = False,
    root_convention: RootConvention = "channels",
    threads: int | None = None,
) -> Motion:
    """Read a BVH file into a :class:`Motion` (metres, local rotation matrices).

    ``unit``: ``"auto"`` detects m/cm/mm from the rest pose's size (``UNIT_THRESHOLDS``), or
    ``"m"|"cm"|"mm"``. ``root_convention``: ``"channels"`` (the root's position channels are
    its position, its OFFSET is ignored) or ``"channels+offset"`` (they are added).
    ``lenient``: accept a first joint written as ``JOINT``, a ``Frames:`` count that disagrees
    with the data, a truncated last frame line and non-UTF-8 (latin-1) names, each with a
    warning and a line in ``motion.notes``. ``threads``: parser threads for large files
    (default: the CPUs available, at most 8).

    The result's ``local_rotations`` ``(F, J, 3, 3)`` and ``local_translations`` ``(F, J, 3)``
    are views of joint-major buffers (what ``fk`` walks fastest).

    Raises ``MissingSourceError`` when the file does not exist, ``BvhParseError`` naming the
    line (or frame) and what was expected for every malformed input, and ``UnitError`` when
    ``unit="auto"`` meets a skeleton of zero size.
    """
    p = Path(path)
    if unit != "auto" and unit not in UNIT_TO_METRES:
        raise ValueError(f"unit must be 'auto' or one of {sorted(UNIT_TO_METRES)}, got {unit!r}")
    if root_convention not in ("channels", "channels+offset"):
        raise ValueError(f"root_convention must be 'channels' or 'channels+offset', got {root_convention!r}")
    raw = _read_bytes(p)
    notes: list[str] = []

    def note(msg: str) -> None:  # what a lenient read accepted
        notes.append(msg)
        warnings.warn(f"{p}: {msg}", HandsDataWarning, stacklevel=3)

    h, m, motion_line = _read_hierarchy(raw, p, lenient, note, notes)
    hd = _read_motion_header(raw, m, motion_line, p)
    joints = h.joints
    layout = _channel_layout(joints)
    vals = _read_frames(hd, layout.n_cols, p, lenient, note, threads)
    _check_allocation(p, hd, vals.shape[0], len(joints), len(raw))
    actor, names = _split_actor([jt.name for jt in joints])  # unique: checked while parsing

    parents = np.array([jt.parent for jt in joints], dtype=np.intp)
    offsets = np.array([jt.offset for jt in joints], dtype=np.float64).reshape(len(joints), 3)
    rest = _rest_points(parents, offsets, *_site_arrays(h))
    extent = float(np.max(np.ptp(rest, axis=0))) if rest.size else 0.0
    src_unit = _source_unit(unit, p, extent, parents, offsets, h, layout, vals, notes)
    scale = UNIT_TO_METRES[src_unit]
    rot_jm, trans_jm = _local_transforms(vals, layout, offsets, parents, scale, root_convention)
    up = _up_axis(parents, rot_jm, trans_jm, rest, offsets, layout, extent, scale, notes)
    end_sites = tuple(
        EndSite(parent=s.parent, offset=(s.offset[0] * scale, s.offset[1] * scale, s.offset[2] * scale), name=s.name)
        for s in h.sites
    )
    return Motion(
        joint_names=tuple(names),
        parents=parents,
        offsets=offsets * scale,
        local_rotations=rot_jm.transpose(1, 0, 2, 3),
        local_translations=trans_jm.transpose(1, 0, 2),
        frame_period_ns=frame_period_ns_from_seconds(hd.frame_time_s),
        channels=tuple(jt.channels for jt in joints),
        end_sites=end_sites,
        actor=actor,
        source=p,
        source_unit=src_unit,
        unit_detected=unit == "auto",
        root_convention=root_convention,
        up_axis=up,
        notes=notes,
    )


# ---------------------------------------------------------------------------------------------
# writer
# ---------------------------------------------------------------------------------------------
def _children_lists(parents: NDArray[np.intp]) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(parents.shape[0])]
    for j, p in enumerate(parents.tolist()):
        if p >= 0:
            kids[p].append(j)
    return kids


def _preorder(root: int, kids: list[list[int]]) -> list[int]:
    out: list[int] = []
    stack = [root]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(kids[j]))
    return out


def _fmt_vec(v: NDArray[np.float64], precision: int) -> str:
    return " ".join(f"{x:.{precision}f}" for x in v.tolist())


def write_bvh(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    unit: LengthUnit = "mm",
    euler_order: str = "ZXY",
    precision: int = 6,
) -> None:
    """Write ``motion`` as a BVH file, atomically (temporary file + ``os.replace``).

    The root gets 6 channels (``Xposition Yposition Zposition`` + rotations in ``euler_order``),
    its position channels being ``local_translations[:, root]`` (so that reading the file with
    the default ``root_convention="channels"`` gives the motion back). Other joints get 3
    rotation channels, or 6 when their per-frame translations differ from their offset by more
    than the printed precision. Lengths are converted from metres to ``unit``
    (``"m"|"cm"|"mm"``); angles are intrinsic Euler degrees printed with ``precision``
    decimals (``euler_order``: one of ``BVH_EULER_ORDERS``). Joints are written depth-first
    (children in index order); ``motion.actor``, when set, is written as an ``actor:`` name
    prefix. End Sites come from ``motion.end_sites``; a leaf joint without one gets an
    ``End Site`` with a zero offset.

    Raises ``SkeletonError`` when the motion has no root or more than one (BVH holds one
    skeleton) and ``ValueError`` for an unknown unit or Euler order.
    """
    if unit not in UNIT_TO_METRES:
        raise ValueError(f"unit must be one of {sorted(UNIT_TO_METRES)}, got {unit!r}")
    order = euler_order.upper()
    if order not in BVH_EULER_ORDERS:
        raise ValueError(
            f"euler_order must be one of {BVH_EULER_ORDERS} (a BVH joint lists each rotation "
            f"channel once), got {euler_order!r}"
        )
    if precision < 0 or precision > 17:
        raise ValueError(f"precision must be in 0..17, got {precision}")
    scale = 1.0 / UNIT_TO_METRES[unit]
    parents = np.asarray(motion.parents, dtype=np.intp)
    roots = np.flatnonzero(parents < 0)
    if roots.shape[0] != 1:
        raise SkeletonError(
            f"{motion.source}: a BVH file holds one root joint, the motion has {roots.shape[0]} "
            f"({', '.join(motion.joint_names[int(r)] for r in roots[:5])})"
        )
    root = int(roots[0])
    kids = _children_lists(parents)
    file_order = _preorder(root, kids)
    if len(file_order) != motion.n_joints:  # unreachable joints mean a cycle
        raise SkeletonError(f"{motion.source}: joints not reachable from the root {motion.joint_names[root]!r}")

    n_frames = motion.n_frames
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    trans = np.asarray(motion.local_translations, dtype=np.float64)
    # a joint is written with position channels when its translation moves by more than the
    # last printed digit (in metres), otherwise its OFFSET alone reproduces it
    tol = 0.5 * 10.0 ** (-precision) / scale
    if n_frames:
        moving = np.max(np.abs(trans - offsets[None]), axis=(0, 2)) > tol
    else:
        moving = np.zeros(motion.n_joints, dtype=bool)
    moving[root] = True

    sites_of: dict[int, list[tuple[float, float, float]]] = {}
    for site in motion.end_sites:
        sites_of.setdefault(int(site.parent), []).append(tuple(site.offset))
    prefix = f"{motion.actor}:" if motion.actor else ""
    rot_channels = " ".join(f"{axis}rotation" for axis in order)

    lines: list[str] = ["HIERARCHY"]
    _emit_hierarchy(lines, root, kids, motion, prefix, offsets, scale, precision, moving,
                    sites_of, rot_channels)
    lines.append("MOTION")
    lines.append(f"Frames: {n_frames}")
    lines.append(f"Frame Time: {motion.frame_period_ns / NS_PER_S:.10g}")

    # MOTION block: one (F, C) array, formatted by numpy
    cols: list[NDArray[np.float64]] = []
    if n_frames:
        idx = np.asarray(file_order, dtype=np.intp)
        euler = rotmat_to_euler(
            np.asarray(motion.local_rotations, dtype=np.float64)[:, idx], order, extrinsic=False
        )  # (F, J, 3) degrees
        euler[np.abs(euler) < 0.5 * 10.0 ** (-precision)] = 0.0  # no "-0.000000"
        pos = trans[:, idx] * scale
        for k, j in enumerate(file_order):
            if moving[j]:
                cols.append(pos[:, k])
            cols.append(euler[:, k])
        data = np.concatenate(cols, axis=1)
    else:
        data = np.zeros((0, 0))

    buf = io.StringIO()
    buf.write("\n".join(lines))
    buf.write("\n")
    if n_frames:
        np.savetxt(buf, data, fmt=f"%.{precision}f", delimiter=" ", newline="\n")
    atomic_write_text(Path(path), buf.getvalue(), fsync=True)


def _emit_hierarchy(
    lines: list[str],
    root: int,
    kids: list[list[int]],
    motion: Motion,
    prefix: str,
    offsets: NDArray[np.float64],
    scale: float,
    precision: int,
    moving: NDArray[np.bool_],
    sites_of: dict[int, list[tuple[float, float, float]]],
    rot_channels: str,
) -> None:
    """Append the ROOT..} lines, depth first, without recursion (depth is unbounded)."""
    stack: list[tuple[int, int, bool]] = [(root, 0, False)]
    while stack:
        j, depth, closing = stack.pop()
        ind = "\t" * depth
        if closing:
            sites = sites_of.get(j, [])
            if not kids[j] and not sites:
                sites = [(0.0, 0.0, 0.0)]
            for off in sites:
                vec = np.asarray(off, dtype=np.float64) * scale
                lines += [f"{ind}\tEnd Site", f"{ind}\t{{",
                          f"{ind}\t\tOFFSET {_fmt_vec(vec, precision)}", f"{ind}\t}}"]
            lines.append(f"{ind}}}")
            continue
        kw = "ROOT" if j == root else "JOINT"
        lines += [f"{ind}{kw} {prefix}{motion.joint_names[j]}", f"{ind}{{",
                  f"{ind}\tOFFSET {_fmt_vec(offsets[j] * scale, precision)}"]
        if moving[j]:
            lines.append(f"{ind}\tCHANNELS 6 {' '.join(_POSITION_CHANNELS)} {rot_channels}")
        else:
            lines.append(f"{ind}\tCHANNELS 3 {rot_channels}")
        stack.append((j, depth, True))
        for c in reversed(kids[j]):
            stack.append((c, depth + 1, False))
