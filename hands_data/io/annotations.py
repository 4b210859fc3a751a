"""Handover annotations: ``annotations.csv`` / ELAN ``.eaf`` segments and ``holder.csv``.

Every reader returns records on the **motion clock** (frames of the take), validated against
the take: segments inside it, not overlapping, of a known kind; holder values known and
changing only inside segments. Each problem is an :class:`~hands_data.errors.AnnotationError`
naming the file and the row (CSV: the line number, the header being line 1) or the time (ELAN:
seconds on the motion clock). ``docs/annotations.md`` describes the formats and the rules.
Times (CSV seconds, ELAN time slots) must be finite and below :data:`MAX_TIME_S` in absolute
value.

* :func:`read_annotations`: one call for a take (``.csv`` or ``.eaf``, optional ``holder.csv``).
* :func:`read_annotations_csv`, :func:`read_eaf`, :func:`read_holder_csv`: the single formats.
* :func:`write_annotations_csv`, :func:`write_holder_csv`: the CSV files, as the readers read
  them (atomically).
"""

from __future__ import annotations

import csv
import io
import math
import operator
import os
import re
from bisect import bisect_right
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NotRequired, Protocol, TypedDict

import numpy as np
from defusedxml import ElementTree as DET  # no entity expansion, no external entities
from numpy.typing import NDArray

from hands_data.atomic import atomic_write_text
from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.records import GIVER_RECEIVER, Handover, HandoverKind
from hands_data.errors import AnnotationError, MissingSourceError

__all__ = [
    "HANDOVER_KINDS",
    "HOLDERS",
    "MAX_TIME_S",
    "SEGMENT_TIER",
    "HOLDER_TIER",
    "TRANSFER_TIER",
    "Annotations",
    "read_annotations",
    "read_annotations_csv",
    "read_eaf",
    "read_holder_csv",
    "normalise_kind",
    "handover_id",
    "time_to_frame",
    "holder_changes",
    "holder_transfer_frame",
    "validate",
    "SegmentLike",
    "ANNOTATION_CSV_COLUMNS",
    "format_annotations_csv",
    "write_annotations_csv",
    "format_holder_csv",
    "write_holder_csv",
]

#: Segment kinds, as written in the files.
HANDOVER_KINDS = tuple(k.value for k in HandoverKind)
#: Holder values of ``holder.csv`` and of an ELAN holder tier.
HOLDERS = ("primary", "robot", "none")
#: Default ELAN tier names (matched case-insensitively).
SEGMENT_TIER = "handover"
HOLDER_TIER = "holder"
TRANSFER_TIER = "transfer"
#: Largest annotated time, in seconds (absolute value): a million seconds, 11.6 days.
MAX_TIME_S = 1e6

#: kind -> (giver, receiver)
_KIND_ALIASES = {"hand-over": "hand-over", "handover": "hand-over",
                 "take-back": "take-back", "takeback": "take-back"}
_MAX_BYTES = 64 << 20
_CSV_FRAME_COLS = ("start_frame", "end_frame", "transfer_frame")
_CSV_TIME_COLS = ("start_s", "end_s", "transfer_s")
_CSV_COLS = ("segment", "kind", "repetition", *_CSV_FRAME_COLS, *_CSV_TIME_COLS)


@dataclass(frozen=True)
class Annotations:
    """A take's annotations: ``handovers`` sorted by start frame and, when annotated,
    ``holder``: ``(F,)`` str, one of :data:`HOLDERS` per frame."""

    handovers: tuple[Handover, ...]
    holder: NDArray[np.str_] | None


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------
def normalise_kind(value: str) -> str | None:
    """``"Hand over"``, ``"handover"``, ``"TAKE_BACK"`` ... -> ``"hand-over"``/``"take-back"``;
    ``None`` when the value is no known kind."""
    key = re.sub(r"[\s_]+", "-", value.strip().lower())
    return _KIND_ALIASES.get(key)


def handover_id(take_id: str, segment: int) -> str:
    """The id of a take's ``segment``-th handover: ``<take_id>-h<segment, 2 digits>``."""
    return f"{take_id}-h{segment:02d}"


def time_to_frame(t_s: float, frame_period_ns: int) -> int:
    """The frame nearest to ``t_s`` seconds (halves round up): ``floor(t / period + 0.5)``.

    ``t_s`` must be finite and below :data:`MAX_TIME_S` in absolute value (``ValueError``
    otherwise; the readers check their times first and name the file).
    """
    if not abs(t_s) < MAX_TIME_S:  # also NaN
        raise ValueError(f"time {t_s!r} s is not a finite time within +-{MAX_TIME_S:g} s")
    return math.floor(t_s * NS_PER_S / frame_period_ns + 0.5)


def holder_changes(holder: NDArray[np.str_]) -> NDArray[np.intp]:
    """Frames ``f`` where ``holder[f] != holder[f - 1]`` (the first frame of each new holder)."""
    h = np.asarray(holder)
    return np.flatnonzero(h[1:] != h[:-1]) + 1


def holder_transfer_frame(holder: NDArray[np.str_], segment: Handover) -> int | None:
    """The transfer frame the holder gives ``segment``: the first frame of the segment where
    the holder becomes the segment's receiver (it did not hold the frame before); ``None``
    when there is none."""
    h = np.asarray(holder)
    receiver = segment.receiver or GIVER_RECEIVER[segment.kind][1]
    a, b = max(segment.start_frame, 1), min(segment.end_frame, h.shape[0] - 1)
    if a > b:
        return None
    hit = np.flatnonzero((h[a : b + 1] == receiver) & (h[a - 1 : b] != receiver))
    return a + int(hit[0]) if hit.size else None


def _csv_header(path: Path, reader: Iterator[list[str]]) -> list[str] | None:
    """The header row of a CSV file (cells stripped, lower case); ``None`` for an empty file.
    A CSV error on it (an oversized field, say) is an ``AnnotationError`` at row 1."""
    try:
        return [h.strip().lower() for h in next(reader)]
    except StopIteration:
        return None
    except csv.Error as e:
        raise AnnotationError(path, f"malformed CSV: {e}", row=1) from None


def _read_text(path: Path, what: str) -> str:
    if not path.is_file():
        raise MissingSourceError(f"{path}: no such {what} file", path=path)
    if path.stat().st_size > _MAX_BYTES:
        raise AnnotationError(path, f"larger than {_MAX_BYTES} bytes")
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise AnnotationError(path, f"not UTF-8 (byte {e.start} is 0x{raw[e.start]:02x})", row=line) from None


class _Row(TypedDict):
    """A checked segment row of a CSV or ELAN file (frames; ``None`` where not given)."""

    segment: int | None
    kind: str
    repetition: int | None
    start: int
    end: int
    transfer: int | None
    line: NotRequired[int]  # CSV: the row's line
    t0: NotRequired[float]  # ELAN: the start in seconds


class _Place(TypedDict, total=False):
    """Where an :class:`AnnotationError` points: a CSV row or a time in seconds."""

    row: int | None
    time: float | None


def _by_start(row: _Row) -> tuple[int, int]:
    return int(row["start"]), int(row["end"])


def _build(take_id: str, frame_period_ns: int, rows: Sequence[_Row]) -> list[Handover]:
    """Handover records from checked rows sorted by :func:`_by_start` (keys: segment, kind,
    repetition, start, end, transfer); segment numbers and repetitions are filled in where
    absent."""
    counts = {"hand-over": 0, "take-back": 0}
    out = []
    for k, r in enumerate(rows, start=1):
        kind = str(r["kind"])
        counts[kind] += 1
        seg = int(r["segment"]) if r["segment"] is not None else k
        rep = int(r["repetition"]) if r["repetition"] is not None else counts[kind]
        start, end = int(r["start"]), int(r["end"])
        tf = r["transfer"]
        giver, receiver = GIVER_RECEIVER[HandoverKind(kind)]
        out.append(Handover(
            handover_id=handover_id(take_id, seg), take_id=take_id, kind=HandoverKind(kind),
            repetition=rep, start_frame=start, end_frame=end,
            transfer_frame=int(tf) if tf is not None else None,
            transfer_source="annotated" if tf is not None else "none",
            duration_ns=(end - start) * frame_period_ns, giver=giver, receiver=receiver,
        ))
    return out


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------
def validate(
    handovers: Sequence[Handover], holder: NDArray[np.str_] | None, *, n_frames: int,
    path: str | os.PathLike[str] | None = None, holder_path: str | os.PathLike[str] | None = None,
    frame_period_ns: int | None = None, rows: Sequence[int | None] | None = None,
) -> list[Handover]:
    """Check ``handovers`` (sorted by start) against the take and fill in missing transfers.

    Rules: every segment lies inside ``[0, n_frames)``; no two segments share a frame;
    ``holder`` (``(n_frames,)``) changes only inside segments, and inside a hand-over only to
    the primary (or ``none``), inside a take-back only to the robot (or ``none``). A segment
    without an annotated transfer gets the first frame where the holder becomes its receiver
    (``transfer_source = "holder-change"``). ``rows`` gives, per handover, the CSV line to name
    in errors; otherwise the time (from ``frame_period_ns``) is named. Returns the records.
    """
    p = Path(path) if path is not None else None

    def where(k: int) -> _Place:
        if rows is not None and rows[k] is not None:
            return {"row": rows[k]}
        if frame_period_ns is not None:
            return {"time": round(handovers[k].start_frame * frame_period_ns / NS_PER_S, 6)}
        return {}

    out = list(handovers)
    for k, h in enumerate(out):
        if h.end_frame >= n_frames:
            raise AnnotationError(
                p, f"segment {h.handover_id} ends at frame {h.end_frame}, after the take's last "
                   f"frame {n_frames - 1}", **where(k))
        if k and h.start_frame <= out[k - 1].end_frame:
            raise AnnotationError(
                p, f"segment {h.handover_id} (frames {h.start_frame}-{h.end_frame}) overlaps "
                   f"segment {out[k - 1].handover_id} (frames {out[k - 1].start_frame}-"
                   f"{out[k - 1].end_frame})", **where(k))
    if holder is None:
        return out
    hp = Path(holder_path) if holder_path is not None else p
    h_arr = np.asarray(holder)
    if h_arr.shape != (n_frames,):
        raise AnnotationError(hp, f"holder has {h_arr.shape[0]} frames, the take {n_frames}")
    bad = ~np.isin(h_arr, HOLDERS)
    if bad.any():
        f = int(np.flatnonzero(bad)[0])
        raise AnnotationError(hp, f"unknown holder {str(h_arr[f])!r} at frame {f}; known: {', '.join(HOLDERS)}")
    starts = np.array([h.start_frame for h in out], dtype=np.intp)

    def at(f: int) -> _Place:
        return {"time": round(f * frame_period_ns / NS_PER_S, 6)} if frame_period_ns else {}

    for f in holder_changes(h_arr).tolist():
        k = int(np.searchsorted(starts, f, side="right")) - 1
        if k < 0 or f > out[k].end_frame:
            raise AnnotationError(
                hp, f"holder changes from {h_arr[f - 1]} to {h_arr[f]} at frame {f}, outside "
                    f"every handover segment", **at(f))
        seg = out[k]
        if h_arr[f] not in (seg.receiver, "none"):
            raise AnnotationError(
                hp, f"holder changes from {h_arr[f - 1]} to {h_arr[f]} at frame {f}, inside "
                    f"{seg.kind.value} segment {seg.handover_id}, whose receiver is "
                    f"{seg.receiver}", **at(f))
    for k, seg in enumerate(out):
        if seg.transfer_frame is not None:
            continue
        tf = holder_transfer_frame(h_arr, seg)
        if tf is not None:
            out[k] = Handover(**{**seg.model_dump(), "transfer_frame": tf,
                                 "transfer_source": "holder-change"})
    return out


# ---------------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------------
def _cell_int(path: Path, line: int, col: str, value: str) -> int | None:
    v = value.strip()
    if v == "":
        return None
    try:
        f = float(v)
    except ValueError:
        raise AnnotationError(path, f"{col} {value!r} is not a number", row=line) from None
    if not math.isfinite(f) or f != int(f):
        raise AnnotationError(path, f"{col} {value!r} is not a whole frame number", row=line)
    if f < 0:
        raise AnnotationError(path, f"{col} {int(f)} is before the take's first frame 0", row=line)
    return int(f)


def _cell_time(path: Path, line: int, col: str, value: str, period: int) -> int | None:
    v = value.strip()
    if v == "":
        return None
    try:
        t = float(v)
    except ValueError:
        raise AnnotationError(path, f"{col} {value!r} is not a number of seconds", row=line) from None
    if not math.isfinite(t):
        raise AnnotationError(path, f"{col} {value!r} is not finite", row=line)
    if abs(t) >= MAX_TIME_S:
        raise AnnotationError(path, f"{col} {value!r} is not below the largest supported time "
                                    f"{MAX_TIME_S:g} s", row=line, time=t)
    f = time_to_frame(t, period)
    if f < 0:
        raise AnnotationError(path, f"{col} {t} s is before the take's start", row=line, time=t)
    return f


def read_annotations_csv(
    path: str | os.PathLike[str], *, take_id: str, frame_period_ns: int, n_frames: int,
    holder: NDArray[np.str_] | None = None, holder_path: str | os.PathLike[str] | None = None,
) -> list[Handover]:
    """Read ``annotations.csv`` (see ``docs/annotations.md``) into validated records.

    Columns: ``kind`` and either ``start_frame, end_frame[, transfer_frame]`` or ``start_s,
    end_s[, transfer_s]`` (seconds; frame = ``floor(t / period + 0.5)``), optionally
    ``segment`` and ``repetition``. An empty transfer cell takes the holder change (with
    ``holder``). Raises ``AnnotationError`` naming the file and the line.
    """
    p = Path(path)
    text = _read_text(p, "annotation")
    reader = csv.reader(io.StringIO(text))
    header = _csv_header(p, reader)
    if header is None:
        raise AnnotationError(p, "empty file: expected a header line", row=1)
    unknown = [h for h in header if h not in _CSV_COLS]
    if unknown:
        shown = f"[{', '.join(repr(c[:40]) for c in unknown[:8])}]"  # a message of bounded size
        shown += f" and {len(unknown) - 8} more" if len(unknown) > 8 else ""
        raise AnnotationError(p, f"unknown columns {shown}; known: {', '.join(_CSV_COLS)}", row=1)
    if len(set(header)) != len(header):
        raise AnnotationError(p, "a column appears twice in the header", row=1)
    has_frames = {"start_frame", "end_frame"} <= set(header)
    has_times = {"start_s", "end_s"} <= set(header)
    if "kind" not in header or has_frames == has_times:
        raise AnnotationError(
            p, "the header needs 'kind' and either start_frame,end_frame or start_s,end_s (not both)",
            row=1)
    col = {h: i for i, h in enumerate(header)}
    rows: list[_Row] = []
    try:
        for rec in reader:
            line = reader.line_num
            if not rec or all(c.strip() == "" for c in rec):
                continue
            if len(rec) != len(header):
                raise AnnotationError(p, f"{len(rec)} cells, the header has {len(header)}", row=line)

            def cell(name: str, rec: list[str] = rec) -> str:
                return rec[col[name]] if name in col else ""

            kind = normalise_kind(cell("kind"))
            if kind is None:
                raise AnnotationError(
                    p, f"unknown kind {cell('kind')!r}; known: {', '.join(HANDOVER_KINDS)}", row=line)
            if has_frames:
                start = _cell_int(p, line, "start_frame", cell("start_frame"))
                end = _cell_int(p, line, "end_frame", cell("end_frame"))
                tf = _cell_int(p, line, "transfer_frame", cell("transfer_frame"))
            else:
                start = _cell_time(p, line, "start_s", cell("start_s"), frame_period_ns)
                end = _cell_time(p, line, "end_s", cell("end_s"), frame_period_ns)
                tf = _cell_time(p, line, "transfer_s", cell("transfer_s"), frame_period_ns)
            if start is None or end is None:
                raise AnnotationError(p, "start and end must not be empty", row=line)
            if end <= start:
                raise AnnotationError(p, f"segment ends (frame {end}) before or where it starts "
                                         f"(frame {start})", row=line)
            if tf is not None and not start <= tf <= end:
                raise AnnotationError(p, f"transfer frame {tf} outside the segment {start}-{end}", row=line)
            seg = _cell_int(p, line, "segment", cell("segment"))
            rep = _cell_int(p, line, "repetition", cell("repetition"))
            rows.append({"segment": seg, "kind": kind, "repetition": rep, "start": start,
                         "end": end, "transfer": tf, "line": line})
    except csv.Error as e:
        raise AnnotationError(p, f"malformed CSV: {e}", row=reader.line_num) from None
    numbers = [r["segment"] for r in rows if r["segment"] is not None]
    if len(set(numbers)) != len(numbers):
        raise AnnotationError(p, f"segment numbers repeat: {sorted(numbers)}")
    if numbers and len(numbers) != len(rows):
        raise AnnotationError(p, "the segment column is empty in some rows and not in others")
    rows.sort(key=_by_start)
    handovers = _build(take_id, frame_period_ns, rows)
    row_of = [int(r["line"]) for r in rows]
    return validate(handovers, holder, n_frames=n_frames, path=p, holder_path=holder_path,
                    frame_period_ns=frame_period_ns, rows=row_of)


def read_holder_csv(path: str | os.PathLike[str], *, n_frames: int) -> NDArray[np.str_]:
    """Read ``holder.csv`` (``frame,holder``, one row per frame of the take) into ``(F,)`` str.

    Raises ``AnnotationError`` (file, line) for another header, a frame outside the take or
    given twice, a frame missing, or a holder that is not one of :data:`HOLDERS`.
    """
    p = Path(path)
    text = _read_text(p, "holder")
    reader = csv.reader(io.StringIO(text))
    header = _csv_header(p, reader) or []
    if header != ["frame", "holder"]:
        found = ",".join(header)
        found = found if len(found) <= 60 else found[:57] + "..."
        raise AnnotationError(p, f"header must be 'frame,holder', found {found!r}", row=1)
    out = np.full(n_frames, "", dtype="<U7")
    seen = np.zeros(n_frames, dtype=bool)
    try:
        for rec in reader:
            line = reader.line_num
            if not rec or all(c.strip() == "" for c in rec):
                continue
            if len(rec) != 2:
                raise AnnotationError(p, f"{len(rec)} cells, expected 2 (frame,holder)", row=line)
            f = _cell_int(p, line, "frame", rec[0])
            if f is None:
                raise AnnotationError(p, "frame is empty", row=line)
            if f >= n_frames:
                raise AnnotationError(p, f"frame {f} is after the take's last frame {n_frames - 1}", row=line)
            if seen[f]:
                raise AnnotationError(p, f"frame {f} is given twice", row=line)
            h = rec[1].strip().lower()
            if h not in HOLDERS:
                raise AnnotationError(p, f"unknown holder {rec[1]!r}; known: {', '.join(HOLDERS)}", row=line)
            out[f] = h
            seen[f] = True
    except csv.Error as e:
        raise AnnotationError(p, f"malformed CSV: {e}", row=reader.line_num) from None
    if not seen.all():
        missing = np.flatnonzero(~seen)
        raise AnnotationError(
            p, f"{missing.size} frames have no holder, the first is frame {int(missing[0])} "
               f"(the file must list every frame 0-{n_frames - 1})")
    return out


# ---------------------------------------------------------------------------------------------
# ELAN
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _EafAnnotation:
    annotation_id: str
    start_ms: float
    end_ms: float
    value: str


def _eaf_tiers(path: Path, text: str) -> dict[str, list[_EafAnnotation]]:
    """Tier id -> time-aligned annotations (sorted). Time slot and tier ids must be unique."""
    try:
        root = DET.fromstring(text)
    except DET.ParseError as e:
        line = getattr(e, "position", (None,))[0]
        raise AnnotationError(path, f"not well-formed XML: {e}", row=line) from None
    except Exception as e:  # defusedxml refuses entities, DTDs with entities, external refs
        raise AnnotationError(path, f"XML refused ({type(e).__name__}: {e})") from None
    if root.tag != "ANNOTATION_DOCUMENT":
        raise AnnotationError(path, f"not an ELAN file: root element is <{root.tag}>, "
                                    f"expected <ANNOTATION_DOCUMENT>")
    header = root.find("HEADER")
    units = header.get("TIME_UNITS", "milliseconds") if header is not None else "milliseconds"
    if units != "milliseconds":
        raise AnnotationError(path, f"TIME_UNITS {units!r} not supported (ELAN writes milliseconds)")
    slots: dict[str, float | None] = {}
    order = root.find("TIME_ORDER")
    for ts in (order.findall("TIME_SLOT") if order is not None else []):
        sid = ts.get("TIME_SLOT_ID")
        if sid is None:
            raise AnnotationError(path, "a TIME_SLOT has no TIME_SLOT_ID")
        if sid in slots:
            raise AnnotationError(path, f"time slot id {sid!r} is used by two TIME_SLOTs; ids "
                                        f"must be unique")
        v = ts.get("TIME_VALUE")
        if v is None:
            slots[sid] = None
            continue
        try:
            ms = float(v)
        except ValueError:
            raise AnnotationError(path, f"time slot {sid}: TIME_VALUE {v!r} is not a number") from None
        if not math.isfinite(ms):
            raise AnnotationError(path, f"time slot {sid}: TIME_VALUE {v!r} is not finite")
        if abs(ms) >= MAX_TIME_S * 1e3:
            raise AnnotationError(path, f"time slot {sid}: TIME_VALUE {v!r} ms is not below the "
                                        f"largest supported time {MAX_TIME_S:g} s")
        slots[sid] = ms
    tiers: dict[str, list[_EafAnnotation]] = {}
    for tier in root.findall("TIER"):
        tid = tier.get("TIER_ID", "")
        if tid in tiers:
            raise AnnotationError(path, f"tier id {tid!r} is used by two TIERs; ids must be unique")
        anns = []
        for al in tier.iter("ALIGNABLE_ANNOTATION"):
            aid = al.get("ANNOTATION_ID", "?")
            refs = (al.get("TIME_SLOT_REF1"), al.get("TIME_SLOT_REF2"))
            times: list[float] = []
            for r in refs:
                if r not in slots:
                    raise AnnotationError(path, f"tier {tid!r}, annotation {aid}: unknown time slot {r!r}")
                slot_ms = slots[r]
                if slot_ms is None:
                    raise AnnotationError(path, f"tier {tid!r}, annotation {aid}: time slot {r} has no "
                                                f"time (unaligned); align it in ELAN")
                times.append(slot_ms)
            val = al.find("ANNOTATION_VALUE")
            anns.append(_EafAnnotation(aid, float(times[0]), float(times[1]),
                                       (val.text or "").strip() if val is not None else ""))
        tiers[tid] = sorted(anns, key=lambda a: (a.start_ms, a.end_ms))
    return tiers


def _find_tier(path: Path, tiers: dict[str, list[_EafAnnotation]], name: str) -> str | None:
    """The id of the tier named ``name`` (case-insensitively); two such tiers are an error."""
    found = [tid for tid in tiers if tid.strip().lower() == name.strip().lower()]
    if len(found) > 1:
        raise AnnotationError(path, f"tiers {', '.join(map(repr, found))} all match the tier name "
                                    f"{name!r}; rename all but one")
    return found[0] if found else None


def read_eaf(
    path: str | os.PathLike[str], *, take_id: str, frame_period_ns: int, n_frames: int,
    segment_tier: str = SEGMENT_TIER, holder_tier: str | None = HOLDER_TIER,
    transfer_tier: str | None = TRANSFER_TIER, holder: NDArray[np.str_] | None = None,
    holder_path: str | os.PathLike[str] | None = None,
) -> Annotations:
    """Read an ELAN ``.eaf`` file (parsed with ``defusedxml``) into validated records.

    Time slots are milliseconds on the motion clock (frame = ``floor(t / period + 0.5)``).
    ``segment_tier``: one annotation per handover, value its kind (:func:`normalise_kind`).
    ``transfer_tier`` (optional): annotations whose start is a transfer instant, matched to
    the segment that contains it. ``holder_tier`` (optional): intervals valued
    ``primary``/``robot``/``none``; frame ``f`` takes the value of the last interval starting
    at or before ``f * period``, which must still cover it. A ``holder`` array (from
    ``holder.csv``) wins over the tier. Tier names match case-insensitively; a missing
    segment tier is an error, a missing optional tier is not. Errors name the time in seconds.
    """
    p = Path(path)
    text = _read_text(p, "ELAN")
    tiers = _eaf_tiers(p, text)
    sid = _find_tier(p, tiers, segment_tier)
    if sid is None:
        raise AnnotationError(p, f"no tier named {segment_tier!r}; tiers: {', '.join(tiers) or 'none'}")
    period_s = frame_period_ns / NS_PER_S
    rows: list[_Row] = []
    for a in tiers[sid]:
        t0, t1 = a.start_ms / 1e3, a.end_ms / 1e3
        kind = normalise_kind(a.value)
        if kind is None:
            raise AnnotationError(p, f"annotation {a.annotation_id}: unknown kind {a.value!r}; "
                                     f"known: {', '.join(HANDOVER_KINDS)}", time=t0)
        start, end = time_to_frame(t0, frame_period_ns), time_to_frame(t1, frame_period_ns)
        if start < 0:
            raise AnnotationError(p, f"annotation {a.annotation_id} starts before the take", time=t0)
        if end <= start:
            raise AnnotationError(p, f"annotation {a.annotation_id} is shorter than a frame "
                                     f"({t0:.3f}-{t1:.3f} s)", time=t0)
        rows.append({"segment": None, "kind": kind, "repetition": None, "start": start,
                     "end": end, "transfer": None, "t0": t0})
    rows.sort(key=_by_start)
    tid = _find_tier(p, tiers, transfer_tier) if transfer_tier else None
    if tid is not None:
        # the segments first (inside the take, not overlapping): then the one whose start is
        # the last at or before a transfer is the only one that can hold it
        validate(_build(take_id, frame_period_ns, rows), None, n_frames=n_frames, path=p,
                 frame_period_ns=frame_period_ns)
        starts = [int(r["start"]) for r in rows]
        for a in tiers[tid]:
            t = a.start_ms / 1e3
            f = time_to_frame(t, frame_period_ns)
            k = bisect_right(starts, f) - 1
            if k < 0 or f > int(rows[k]["end"]):
                raise AnnotationError(p, f"transfer annotation {a.annotation_id} at {t:.3f} s lies in "
                                         f"no handover segment", time=t)
            if rows[k]["transfer"] is not None:
                raise AnnotationError(p, f"segment at {rows[k]['t0']:.3f} s has two transfer "
                                         f"annotations", time=t)
            rows[k]["transfer"] = f
    h_arr = holder
    if h_arr is None and holder_tier:
        hid = _find_tier(p, tiers, holder_tier)
        if hid is not None:
            h_arr = _holder_from_tier(p, tiers[hid], n_frames, period_s)
            holder_path = p
    handovers = _build(take_id, frame_period_ns, rows)
    out = validate(handovers, h_arr, n_frames=n_frames, path=p, holder_path=holder_path,
                   frame_period_ns=frame_period_ns)
    return Annotations(handovers=tuple(out), holder=h_arr)


def _holder_from_tier(path: Path, anns: list[_EafAnnotation], n_frames: int,
                      period_s: float) -> NDArray[np.str_]:
    if not anns:
        raise AnnotationError(path, "the holder tier is empty")
    starts = np.array([a.start_ms / 1e3 for a in anns])
    ends = np.array([a.end_ms / 1e3 for a in anns])
    for k, a in enumerate(anns):
        if a.value.strip().lower() not in HOLDERS:
            raise AnnotationError(path, f"holder annotation {a.annotation_id}: unknown holder "
                                        f"{a.value!r}; known: {', '.join(HOLDERS)}", time=float(starts[k]))
        if k and starts[k] < ends[k - 1] - 1e-9:
            raise AnnotationError(path, f"holder annotations {anns[k - 1].annotation_id} and "
                                        f"{a.annotation_id} overlap", time=float(starts[k]))
    t = np.arange(n_frames) * period_s
    last = np.searchsorted(starts, t + 1e-9, side="right") - 1
    covered = (last >= 0) & (t <= ends[np.maximum(last, 0)] + 1e-9)
    if not covered.all():
        f = int(np.flatnonzero(~covered)[0])
        raise AnnotationError(path, f"frame {f} ({t[f]:.3f} s) is in no holder annotation",
                              time=round(float(t[f]), 6))
    values = np.array([a.value.strip().lower() for a in anns], dtype="<U7")
    return values[last]


# ---------------------------------------------------------------------------------------------
# one call per take
# ---------------------------------------------------------------------------------------------
def read_annotations(
    path: str | os.PathLike[str] | None, *, take_id: str, frame_period_ns: int, n_frames: int,
    holder_path: str | os.PathLike[str] | None = None,
    segment_tier: str = SEGMENT_TIER, holder_tier: str | None = HOLDER_TIER,
    transfer_tier: str | None = TRANSFER_TIER,
) -> Annotations:
    """A take's annotations from ``annotations.csv`` or ``.eaf`` and an optional ``holder.csv``.

    ``path`` may be ``None`` (only a holder file). The holder file wins over an ELAN holder
    tier. Everything is validated together (see :func:`validate`).
    """
    holder = read_holder_csv(holder_path, n_frames=n_frames) if holder_path is not None else None
    if path is None:  # no segments: the holder must not change at all
        validate([], holder, n_frames=n_frames, holder_path=holder_path,
                 frame_period_ns=frame_period_ns)
        return Annotations(handovers=(), holder=holder)
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".eaf":
        return read_eaf(p, take_id=take_id, frame_period_ns=frame_period_ns, n_frames=n_frames,
                        segment_tier=segment_tier, holder_tier=holder_tier,
                        transfer_tier=transfer_tier, holder=holder, holder_path=holder_path)
    if suffix == ".csv":
        hs = read_annotations_csv(p, take_id=take_id, frame_period_ns=frame_period_ns,
                                  n_frames=n_frames, holder=holder, holder_path=holder_path)
        return Annotations(handovers=tuple(hs), holder=holder)
    raise AnnotationError(p, f"unknown annotation format {suffix or '(no suffix)'}; expected .csv or .eaf")



# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------
#: The columns :func:`write_annotations_csv` writes, in order.
ANNOTATION_CSV_COLUMNS = ("segment", "kind", "repetition", "start_frame", "end_frame",
                          "transfer_frame")


class SegmentLike(Protocol):
    """What :func:`write_annotations_csv` needs of a segment (a :class:`Handover` has it)."""

    @property
    def kind(self) -> str: ...
    @property
    def repetition(self) -> int | None: ...
    @property
    def start_frame(self) -> int: ...
    @property
    def end_frame(self) -> int: ...
    @property
    def transfer_frame(self) -> int | None: ...


def _whole(k: int, name: str, value: object, *, optional: bool = False) -> str:
    """A CSV cell for a frame-like number: a non-negative integer (``""`` for ``None`` when
    ``optional``); anything else is a ``ValueError`` naming segment ``k``."""
    if value is None and optional:
        return ""
    try:
        v = operator.index(value)  # type: ignore[arg-type]  # any object: a TypeError is the answer
    except TypeError:
        raise ValueError(f"segment {k}: {name} {value!r} is not a whole number") from None
    if v < 0:
        raise ValueError(f"segment {k}: {name} {v} is negative")
    return str(v)


def format_annotations_csv(segments: Sequence[SegmentLike]) -> str:
    """``annotations.csv`` text: the header :data:`ANNOTATION_CSV_COLUMNS`, one row per segment
    in the given order, an empty cell for a ``None`` repetition or transfer frame.

    The segment number is the item's ``segment`` attribute where it has one, else its place
    (1, 2, ...), which is what :func:`read_annotations_csv` numbers :class:`Handover` records
    by. Raises ``ValueError`` for a row the reader would refuse: an unknown kind, a frame that
    is not a non-negative integer, an end not after the start, a transfer outside the segment,
    two segments sharing a frame or a number.
    """
    rows = [",".join(ANNOTATION_CSV_COLUMNS)]
    spans: list[tuple[int, int, int]] = []
    numbers: set[str] = set()
    for k, s in enumerate(segments, start=1):
        kind = str(s.kind)
        if kind not in HANDOVER_KINDS:
            raise ValueError(f"segment {k}: kind {s.kind!r} is not one of {', '.join(HANDOVER_KINDS)}")
        seg = _whole(k, "segment", getattr(s, "segment", k))
        cells = [seg, kind, _whole(k, "repetition", s.repetition, optional=True),
                 _whole(k, "start_frame", s.start_frame), _whole(k, "end_frame", s.end_frame),
                 _whole(k, "transfer_frame", s.transfer_frame, optional=True)]
        start, end = int(cells[3]), int(cells[4])
        if end <= start:
            raise ValueError(f"segment {k}: ends (frame {end}) before or where it starts (frame {start})")
        if cells[5] and not start <= int(cells[5]) <= end:
            raise ValueError(f"segment {k}: transfer frame {cells[5]} outside the segment {start}-{end}")
        if seg in numbers:
            raise ValueError(f"segment {k}: segment number {seg} is given twice")
        numbers.add(seg)
        spans.append((start, end, k))
        rows.append(",".join(cells))
    spans.sort()
    for (_, end0, k0), (start1, _, k1) in zip(spans, spans[1:], strict=False):
        if start1 <= end0:
            raise ValueError(f"segments {k0} and {k1} share frames")
    return "\n".join(rows) + "\n"


def write_annotations_csv(path: str | os.PathLike[str], segments: Sequence[SegmentLike]) -> None:
    """Write ``annotations.csv`` (:func:`format_annotations_csv`) to ``path`` atomically; an
    existing file is replaced. Raises ``ValueError`` like :func:`format_annotations_csv`
    (nothing is written), ``ExportError`` when the file cannot be written."""
    atomic_write_text(path, format_annotations_csv(segments))


def format_holder_csv(holder: Sequence[str] | NDArray[np.str_]) -> str:
    """``holder.csv`` text: the header ``frame,holder``, then ``f,holder[f]`` for every frame.
    Raises ``ValueError`` for a value that is not one of :data:`HOLDERS` (naming the frame)."""
    a = np.asarray(holder)
    if a.ndim != 1:
        raise ValueError(f"holder must be one value per frame, shape (F,), got shape {a.shape}")
    values = a.tolist()
    for f, h in enumerate(values):
        if not isinstance(h, str) or h not in HOLDERS:
            raise ValueError(f"frame {f}: holder {h!r} is not one of {', '.join(HOLDERS)}")
    return "frame,holder\n" + "".join(f"{i},{h}\n" for i, h in enumerate(values))


def write_holder_csv(path: str | os.PathLike[str], holder: Sequence[str] | NDArray[np.str_]) -> None:
    """Write ``holder.csv`` (:func:`format_holder_csv`; ``holder``: ``(F,)`` str, one of
    :data:`HOLDERS` per frame) to ``path`` atomically; an existing file is replaced. Raises
    ``ValueError`` like :func:`format_holder_csv` (nothing is written), ``ExportError`` when the
    file cannot be written."""
    atomic_write_text(path, format_holder_csv(holder))
