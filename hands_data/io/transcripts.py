"""Transcripts: SRT, WebVTT and CSV cues on the audio clock -> ``Utterance`` on the motion clock.

``read_transcript(path, sync, take_id=...)`` parses the file (by suffix) and maps every cue
with ``t_motion = (t_audio - offset) / (1 + drift)`` to integer nanoseconds. A leading
``SPEAKER: `` (one word, then a colon and a space; WebVTT also ``<v SPEAKER>``) names the
speaker. Errors are :class:`~hands_data.errors.TranscriptError` naming the file, the line and
the cue (1-based, in file order). ``docs/annotations.md`` describes the formats.

Times on the file's clock must lie in ``[0, MAX_TIME_S)`` (a million seconds, eleven and a half
days), and so must their motion-clock images (in absolute value): longer is no recording this
reader knows, and the nanoseconds must fit an ``int64``.

``write_srt(path, cues)`` writes cues (:class:`Cue` records, or anything with ``start_s``,
``end_s``, ``speaker`` and ``text``) as SubRip, which :func:`read_cues` reads back.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from hands_data.atomic import atomic_write_text
from hands_data.domain.clock import ClockMap, HasClock, audio_to_motion_time
from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.records import Utterance
from hands_data.errors import MissingSourceError, TranscriptError

__all__ = [
    "TRANSCRIPT_SUFFIXES",
    "MAX_TIME_S",
    "Cue",
    "parse_srt",
    "parse_vtt",
    "parse_transcript_csv",
    "read_cues",
    "read_transcript",
    "cues_to_utterances",
    "split_speaker",
    "CueLike",
    "format_srt",
    "write_srt",
]

TRANSCRIPT_SUFFIXES = (".srt", ".vtt", ".csv")
#: Largest time a cue may have, in seconds (file clock; and, in absolute value, motion clock).
MAX_TIME_S = 1e6
_MAX_BYTES = 64 << 20
# Every pattern below runs on untrusted text in linear time: the pieces that repeat next to
# each other match disjoint characters, or are possessive ('*+', '++'), so that a failed match
# never tries another split of the same run (tests/test_crash_safety.py feeds each 1 MB).
_SPEAKER = re.compile(r"([A-Za-z0-9_\-]++):\s++(.*)", re.DOTALL)
# '<v' [.classes] blanks name '>' text; a tag name never holds blanks or '>', nor a class
_VOICE = re.compile(r"<v(?:\.[^\s>]*+)?\s++([^>]++)>(.*)", re.DOTALL)
# a tag ends at the first '>'; it cannot hold a '<' (which starts the next one)
_TAG = re.compile(r"</?[a-zA-Z][^<>]*+>|<\d[\d:.]*+>")
# hours: at most 3 digits (999 h is past MAX_TIME_S already, which _timing then names)
_SRT_TIME = re.compile(r"^\s*(\d{1,3}):([0-5]\d):([0-5]\d)[,.](\d{1,3})\s*$")
_VTT_TIME = re.compile(r"^\s*(?:(\d{1,3}):)?([0-5]\d):([0-5]\d)\.(\d{3})\s*$")


@dataclass(frozen=True)
class Cue:
    """One cue as read: times in seconds on the file's own clock; ``line`` where it starts."""

    index: int
    start_s: float
    end_s: float
    speaker: str | None
    text: str
    line: int


def split_speaker(text: str) -> tuple[str | None, str]:
    """``"primary: thank you"`` -> ``("primary", "thank you")``; no prefix -> ``(None, text)``."""
    m = _SPEAKER.fullmatch(text.strip())
    if m:
        return m.group(1), m.group(2).strip()
    return None, text.strip()


def _decode(path: Path) -> str:
    if not path.is_file():
        raise MissingSourceError(f"{path}: no such transcript file", path=path)
    if path.stat().st_size > _MAX_BYTES:
        raise TranscriptError(path, f"larger than {_MAX_BYTES} bytes")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        before = raw[: e.start].replace(b"\r\n", b"\n")
        cue = len([b for b in re.split(rb"\n\s*\n", before) if b.strip()]) or 1
        raise TranscriptError(
            path, f"not UTF-8 text (byte {e.start} is 0x{raw[e.start]:02x}); save it as UTF-8",
            line=line, cue=cue) from None
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _clip(text: str, n: int = 60) -> str:
    """``text`` shortened to ``n`` characters for a message (``...`` marks the cut)."""
    return text if len(text) <= n else text[: n - 3] + "..."


def _stamp(m: re.Match[str]) -> float:
    # the patterns bound every group to a few digits, so int() and the sum stay small
    h, mi, s, frac = m.groups()
    return int(h or 0) * 3600 + int(mi) * 60 + int(s) + int(frac.ljust(3, "0")) / 1000.0


def _check_time(path: Path | None, name: str, t: float, line: int, cue: int) -> None:
    """File-clock seconds must be finite, not negative and below :data:`MAX_TIME_S`."""
    if not math.isfinite(t):
        raise TranscriptError(path, f"{name} {t!r} is not finite", line=line, cue=cue)
    if t < 0:
        raise TranscriptError(path, f"{name} {t!r} s is negative; expected seconds from the "
                                    f"start of the recording", line=line, cue=cue)
    if t >= MAX_TIME_S:
        raise TranscriptError(path, f"{name} {t!r} s is not below the largest supported time "
                                    f"{MAX_TIME_S:g} s", line=line, cue=cue)


def _timing(path: Path | None, line_text: str, line: int, cue: int, pattern: re.Pattern[str],
            example: str) -> tuple[float, float]:
    parts = line_text.split("-->")
    if len(parts) != 2:
        raise TranscriptError(path, f"expected a timing line like {example!r}, found {line_text.strip()!r}",
                              line=line, cue=cue)
    start_txt = parts[0]
    end_txt = parts[1].strip().split()[0] if parts[1].strip() else ""  # WebVTT settings follow
    ms, me = pattern.match(start_txt), pattern.match(end_txt)
    if not ms or not me:
        bad = start_txt.strip() if not ms else end_txt
        raise TranscriptError(path, f"malformed timestamp {_clip(bad)!r}; expected like {example!r}",
                              line=line, cue=cue)
    start, end = _stamp(ms), _stamp(me)
    _check_time(path, "start", start, line, cue)
    _check_time(path, "end", end, line, cue)
    if end < start:
        raise TranscriptError(path, f"cue ends ({end:.3f} s) before it starts ({start:.3f} s)",
                              line=line, cue=cue)
    return start, end


def _blocks(text: str) -> list[tuple[int, list[str]]]:
    """Blank-line separated blocks as (first line number, lines)."""
    out: list[tuple[int, list[str]]] = []
    cur: list[str] = []
    first = 0
    for k, ln in enumerate(text.split("\n"), start=1):
        if ln.strip() == "":
            if cur:
                out.append((first, cur))
                cur = []
            continue
        if not cur:
            first = k
        cur.append(ln)
    if cur:
        out.append((first, cur))
    return out


def parse_srt(text: str, path: str | os.PathLike[str] | None = None) -> list[Cue]:
    """SubRip cues: an optional index line, ``HH:MM:SS,mmm --> HH:MM:SS,mmm``, text lines."""
    p = Path(path) if path is not None else None
    cues: list[Cue] = []
    for n, (first, lines) in enumerate(_blocks(text), start=1):
        k = 0
        if "-->" not in lines[0]:
            if not lines[0].strip().isdigit():
                raise TranscriptError(p, f"expected a cue number or a timing line, found {lines[0].strip()!r}",
                                      line=first, cue=n)
            k = 1
        if k >= len(lines):
            raise TranscriptError(p, "cue has a number but no timing line", line=first, cue=n)
        start, end = _timing(p, lines[k], first + k, n, _SRT_TIME, "00:01:02,345 --> 00:01:03,000")
        speaker, body = split_speaker("\n".join(lines[k + 1 :]))
        cues.append(Cue(len(cues), start, end, speaker, body, first))
    return cues


def parse_vtt(text: str, path: str | os.PathLike[str] | None = None) -> list[Cue]:
    """WebVTT cues (``WEBVTT`` header; NOTE, STYLE and REGION blocks skipped; cue settings and
    tags dropped; ``<v Speaker>`` or ``Speaker: `` names the speaker)."""
    p = Path(path) if path is not None else None
    blocks = _blocks(text)
    if not blocks or not blocks[0][1][0].lstrip("\ufeff").startswith("WEBVTT"):
        raise TranscriptError(p, "a WebVTT file must start with 'WEBVTT'", line=1)
    cues: list[Cue] = []
    n = 0
    for first, lines in blocks[1:]:
        head = lines[0].strip()
        if head.startswith(("NOTE", "STYLE", "REGION")) and "-->" not in head:
            continue
        n += 1
        k = 0 if "-->" in lines[0] else 1  # an optional cue identifier
        if k >= len(lines) or "-->" not in lines[k]:
            raise TranscriptError(p, f"expected a timing line like '00:01.000 --> 00:02.000', found "
                                     f"{lines[min(k, len(lines) - 1)].strip()!r}",
                                  line=first + min(k, len(lines) - 1), cue=n)
        start, end = _timing(p, lines[k], first + k, n, _VTT_TIME, "00:01:02.345 --> 00:01:03.000")
        body = "\n".join(lines[k + 1 :]).strip()
        speaker = None
        mv = _VOICE.fullmatch(body)
        if mv:
            speaker, body = mv.group(1).strip(), mv.group(2)
        body = _TAG.sub("", body).strip()
        if speaker is None:
            speaker, body = split_speaker(body)
        cues.append(Cue(len(cues), start, end, speaker, body, first))
    return cues


def parse_transcript_csv(text: str, path: str | os.PathLike[str] | None = None) -> list[Cue]:
    """CSV cues: header ``start_s,end_s,speaker,text`` (``speaker`` may be empty), seconds."""
    p = Path(path) if path is not None else None
    reader = csv.reader(io.StringIO(text))
    cues: list[Cue] = []
    try:  # the header too: csv.Error (an oversized field, say) can come from its line
        header = [h.strip().lower() for h in next(reader, [])]
        if header != ["start_s", "end_s", "speaker", "text"]:
            raise TranscriptError(p, f"header must be 'start_s,end_s,speaker,text', found "
                                     f"{_clip(','.join(header))!r}", line=1)
        for rec in reader:
            line = reader.line_num
            if not rec or all(c.strip() == "" for c in rec):
                continue
            n = len(cues) + 1
            if len(rec) != 4:
                raise TranscriptError(p, f"{len(rec)} cells, expected 4", line=line, cue=n)
            times = []
            for name, v in zip(("start_s", "end_s"), rec[:2], strict=True):
                try:
                    t = float(v)
                except ValueError:
                    raise TranscriptError(p, f"malformed timestamp {_clip(v)!r} in {name}; expected "
                                             f"seconds", line=line, cue=n) from None
                _check_time(p, name, t, line, cue=n)
                times.append(t)
            if times[1] < times[0]:
                raise TranscriptError(p, f"cue ends ({times[1]:.3f} s) before it starts "
                                         f"({times[0]:.3f} s)", line=line, cue=n)
            speaker = rec[2].strip() or None
            cues.append(Cue(len(cues), times[0], times[1], speaker, rec[3].strip(), line))
    except csv.Error as e:
        raise TranscriptError(p, f"malformed CSV: {e}", line=reader.line_num) from None
    return cues


def read_cues(path: str | os.PathLike[str]) -> list[Cue]:
    """Parse a ``.srt``, ``.vtt`` or ``.csv`` transcript into cues (file clock, seconds)."""
    p = Path(path)
    suffix = p.suffix.lower()
    parsers = {".srt": parse_srt, ".vtt": parse_vtt, ".csv": parse_transcript_csv}
    if suffix not in parsers:
        raise TranscriptError(p, f"unknown transcript format {suffix or '(no suffix)'}; expected "
                                 f"{', '.join(TRANSCRIPT_SUFFIXES)}")
    return parsers[suffix](_decode(p), p)


def cues_to_utterances(
    cues: list[Cue], sync: ClockMap | HasClock | tuple[float, float] | None, *, take_id: str,
    path: str | os.PathLike[str] | None = None,
) -> list[Utterance]:
    """Map cues to ``Utterance`` records on the motion clock (integer ns, rounded).

    ``sync``: the take's clock map (a :class:`~hands_data.domain.clock.ClockMap`, anything with a
    ``clock`` such as a ``SyncResult`` or a stored ``SyncInfo``, or ``(offset_s, drift)``); ``None``
    means the cue times are on the motion clock already.
    Raises ``TranscriptError`` (``path``, the cue's line and number) where a motion-clock time
    is not finite or not below :data:`MAX_TIME_S` in absolute value (a broken sync, say).
    """
    if not cues:
        return []
    starts = np.array([c.start_s for c in cues], dtype=np.float64)
    ends = np.array([c.end_s for c in cues], dtype=np.float64)
    if sync is not None:
        with np.errstate(all="ignore"):  # a degenerate sync is named below, cue by cue
            starts, ends = audio_to_motion_time(starts, sync), audio_to_motion_time(ends, sync)
    for name, t in (("start", starts), ("end", ends)):
        bad = ~(np.abs(t) < MAX_TIME_S)  # also NaN
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            c = cues[k]
            raise TranscriptError(
                path, f"{name} {getattr(c, name + '_s')!r} s maps to {float(t[k])!r} s on the motion "
                      f"clock; expected a finite time within +-{MAX_TIME_S:g} s (check the sync)",
                line=c.line, cue=c.index + 1)
    s_ns = np.rint(starts * NS_PER_S).astype(np.int64)
    e_ns = np.rint(ends * NS_PER_S).astype(np.int64)
    return [Utterance(take_id=take_id, index=c.index, start_ns=int(a), end_ns=int(b),
                      speaker=c.speaker, text=c.text)
            for c, a, b in zip(cues, s_ns, e_ns, strict=True)]


def read_transcript(
    path: str | os.PathLike[str], sync: ClockMap | HasClock | tuple[float, float] | None, *,
    take_id: str,
) -> list[Utterance]:
    """Read a transcript on the audio clock and return it on the motion clock.

    ``sync`` maps the clocks (``t_motion = (t_audio - offset) / (1 + drift)``); pass ``None``
    only for a transcript written on the motion clock. Raises ``TranscriptError`` (file, line,
    cue) for malformed, reversed or out-of-range times (see :data:`MAX_TIME_S`) and non-UTF-8
    text.
    """
    return cues_to_utterances(read_cues(path), sync, take_id=take_id, path=path)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------
class CueLike(Protocol):
    """What the writers need of a cue: seconds on the file's clock, an optional speaker."""

    @property
    def start_s(self) -> float: ...
    @property
    def end_s(self) -> float: ...
    @property
    def speaker(self) -> str | None: ...
    @property
    def text(self) -> str: ...


def _srt_stamp(t_s: float) -> str:
    """Seconds -> ``HH:MM:SS,mmm`` (rounded to the millisecond)."""
    ms = int(round(t_s * 1000))
    h, rem = divmod(ms, 3_600_000)
    m, rem = divmod(rem, 60_000)
    sec, ms = divmod(rem, 1000)
    return f"{h:02d}:{m:02d}:{sec:02d},{ms:03d}"


def _check_cue(k: int, cue: CueLike) -> None:
    """Refuse a cue that the readers would not give back as it is (``ValueError``)."""
    for name in ("start_s", "end_s"):
        t = float(getattr(cue, name))
        if not (math.isfinite(t) and t >= 0.0 and round(t * 1000) < MAX_TIME_S * 1000):
            raise ValueError(f"cue {k}: {name} {t!r} is not a time in [0, {MAX_TIME_S:g}) s")
    if round(cue.end_s * 1000) < round(cue.start_s * 1000):
        raise ValueError(f"cue {k}: ends ({cue.end_s!r} s) before it starts ({cue.start_s!r} s)")
    if cue.speaker is not None and not re.fullmatch(r"[A-Za-z0-9_\-]+", cue.speaker):
        raise ValueError(f"cue {k}: speaker {cue.speaker!r} is not one word of letters, digits, "
                         f"'_' or '-'")
    if not cue.text.strip():
        raise ValueError(f"cue {k}: text is empty")
    if any(not ln.strip() for ln in cue.text.split("\n")):
        raise ValueError(f"cue {k}: text {_clip(cue.text)!r} holds an empty line, which ends a cue")
    if "\r" in cue.text or any(ln != ln.strip() for ln in cue.text.split("\n")):
        raise ValueError(f"cue {k}: text {_clip(cue.text)!r} has a carriage return or blanks at a line's "
                         "start or end, which the readers do not keep")
    if cue.speaker is None and split_speaker(cue.text)[0] is not None:
        raise ValueError(f"cue {k}: text {_clip(cue.text)!r} starts like a speaker prefix but the "
                         f"cue has no speaker")


def format_srt(cues: Sequence[CueLike]) -> str:
    """SubRip text of ``cues`` in the given order: numbered from 1, times rounded to the
    millisecond, ``speaker: text`` where there is a speaker; blocks separated by one empty
    line (no cues: an empty text). Raises ``ValueError`` for a cue :func:`parse_srt` would not
    read back as it is (a time outside ``[0, MAX_TIME_S)``, an end before the start, a speaker
    that is not one word, an empty text, an empty line in it, a carriage return or blanks
    around a line)."""
    blocks = []
    for k, c in enumerate(cues, start=1):
        _check_cue(k, c)
        body = c.text if c.speaker is None else f"{c.speaker}: {c.text}"
        blocks.append(f"{k}\n{_srt_stamp(c.start_s)} --> {_srt_stamp(c.end_s)}\n{body}\n")
    return "\n".join(blocks)


def write_srt(path: str | os.PathLike[str], cues: Sequence[CueLike]) -> None:
    """Write ``cues`` (file clock, seconds) to ``path`` as SubRip (:func:`format_srt`), UTF-8,
    atomically; an existing file is replaced. Raises ``ValueError`` like :func:`format_srt`
    (nothing is written), ``ExportError`` when the file cannot be written."""
    atomic_write_text(path, format_srt(cues))
