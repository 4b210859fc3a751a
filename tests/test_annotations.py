"""Handover annotations: CSV (frames or seconds), holder.csv, ELAN .eaf; validation errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hands_data.errors import AnnotationError, HandsDataError, MissingSourceError
from hands_data.io.annotations import (
    handover_id,
    normalise_kind,
    read_annotations,
    read_annotations_csv,
    read_eaf,
    read_holder_csv,
    time_to_frame,
)

PERIOD = 40_000_000  # 25 Hz
N = 400
TAKE = "P01-P02_mount-mic"
SEGMENTS = [  # kind, start, end, transfer
    ("hand-over", 50, 110, 80),
    ("take-back", 200, 260, 231),
    ("hand-over", 300, 350, 322),
]


def holder_for(segments: list[tuple[str, int, int, int]], n: int = N) -> np.ndarray:
    h = np.full(n, "robot", dtype="<U7")
    for kind, _, _, tf in segments:
        h[tf:] = "primary" if kind == "hand-over" else "robot"
    return h


def write_csv(path: Path, rows: list[str],
              header: str = "segment,kind,repetition,start_frame,end_frame,transfer_frame") -> Path:
    path.write_text(header + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


def seg_rows(segments: list[tuple[str, int, int, int]], transfer: bool = True) -> list[str]:
    reps = {"hand-over": 0, "take-back": 0}
    out = []
    for k, (kind, a, b, tf) in enumerate(segments, start=1):
        reps[kind] += 1
        out.append(f"{k},{kind},{reps[kind]},{a},{b},{tf if transfer else ''}")
    return out


def write_holder(path: Path, holder: np.ndarray) -> Path:
    path.write_text("frame,holder\n" + "".join(f"{i},{h}\n" for i, h in enumerate(holder)), encoding="utf-8")
    return path


def write_eaf(path: Path, segments: list[tuple[str, int, int, int]], holder: np.ndarray | None,
              *, segment_tier: str = "handover", transfer: bool = True, extra: str = "") -> Path:
    """An ELAN 3.0 document for the segments (times = frame * 40 ms)."""
    slots: list[int] = []

    def slot(ms: int) -> str:
        slots.append(ms)
        return f"ts{len(slots)}"

    def ann(aid: str, t0: int, t1: int, value: str) -> str:
        s1, s2 = slot(t0), slot(t1)
        return (f'<ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="{aid}" TIME_SLOT_REF1="{s1}" '
                f'TIME_SLOT_REF2="{s2}"><ANNOTATION_VALUE>{value}</ANNOTATION_VALUE>'
                f'</ALIGNABLE_ANNOTATION></ANNOTATION>')

    ms = PERIOD // 1_000_000
    seg = "".join(ann(f"s{k}", a * ms, b * ms, kind) for k, (kind, a, b, _) in enumerate(segments))
    tiers = f'<TIER TIER_ID="{segment_tier}" LINGUISTIC_TYPE_REF="default-lt">{seg}</TIER>'
    if transfer:
        tr = "".join(ann(f"t{k}", tf * ms, tf * ms + 20, "transfer") for k, (_, _, _, tf) in enumerate(segments))
        tiers += f'<TIER TIER_ID="Transfer" LINGUISTIC_TYPE_REF="default-lt">{tr}</TIER>'
    if holder is not None:
        runs = []
        start = 0
        for f in range(1, len(holder) + 1):
            if f == len(holder) or holder[f] != holder[start]:
                runs.append((start, f, holder[start]))
                start = f
        ho = "".join(ann(f"h{k}", a * ms, (b * ms if b < len(holder) else (b - 1) * ms), v)
                     for k, (a, b, v) in enumerate(runs))
        tiers += f'<TIER TIER_ID="holder" LINGUISTIC_TYPE_REF="default-lt">{ho}</TIER>'
    order = "".join(f'<TIME_SLOT TIME_SLOT_ID="ts{k}" TIME_VALUE="{v}"/>' for k, v in enumerate(slots, start=1))
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ANNOTATION_DOCUMENT AUTHOR="" DATE="2024-01-01T00:00:00+00:00" FORMAT="3.0" VERSION="3.0">'
        '<HEADER MEDIA_FILE="" TIME_UNITS="milliseconds"/>'
        f"<TIME_ORDER>{order}</TIME_ORDER>{tiers}{extra}"
        '<LINGUISTIC_TYPE LINGUISTIC_TYPE_ID="default-lt" TIME_ALIGNABLE="true"/>'
        "</ANNOTATION_DOCUMENT>\n", encoding="utf-8")
    return path


def read_csv(path: Path, holder: np.ndarray | None = None):
    return read_annotations_csv(path, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N, holder=holder)


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
def test_csv_frames(tmp_path: Path) -> None:
    hs = read_csv(write_csv(tmp_path / "a.csv", seg_rows(SEGMENTS)))
    assert [h.handover_id for h in hs] == [f"{TAKE}-h01", f"{TAKE}-h02", f"{TAKE}-h03"]
    h = hs[1]
    assert (h.kind.value, h.start_frame, h.end_frame, h.transfer_frame) == ("take-back", 200, 260, 231)
    assert h.transfer_source == "annotated" and h.repetition == 1
    assert (h.giver, h.receiver) == ("primary", "robot")
    assert (hs[0].giver, hs[0].receiver) == ("robot", "primary")
    assert h.duration_ns == 60 * PERIOD and h.take_id == TAKE
    assert hs[2].repetition == 2


def test_csv_seconds_round_half_up(tmp_path: Path) -> None:
    p = write_csv(tmp_path / "s.csv", ["hand-over,2.0,4.42,3.22", "Take Back,8.019,10.4,"],
                  header="kind,start_s,end_s,transfer_s")
    hs = read_csv(p)
    assert [(h.start_frame, h.end_frame, h.transfer_frame) for h in hs] == [(50, 111, 81), (200, 260, None)]
    assert hs[1].kind.value == "take-back" and hs[1].transfer_source == "none"
    assert [h.repetition for h in hs] == [1, 1]  # counted per kind when absent
    assert time_to_frame(0.02, PERIOD) == 1 and time_to_frame(0.0199, PERIOD) == 0


def test_csv_transfer_from_holder(tmp_path: Path) -> None:
    holder = holder_for(SEGMENTS)
    hs = read_csv(write_csv(tmp_path / "a.csv", seg_rows(SEGMENTS, transfer=False)), holder)
    assert [h.transfer_frame for h in hs] == [80, 231, 322]
    assert {h.transfer_source for h in hs} == {"holder-change"}


def test_holder_csv(tmp_path: Path) -> None:
    holder = holder_for(SEGMENTS)
    got = read_holder_csv(write_holder(tmp_path / "holder.csv", holder), n_frames=N)
    np.testing.assert_array_equal(got, holder)


def test_elan_equals_csv(tmp_path: Path) -> None:
    holder = holder_for(SEGMENTS)
    csv_hs = read_annotations(write_csv(tmp_path / "a.csv", seg_rows(SEGMENTS)), take_id=TAKE,
                              frame_period_ns=PERIOD, n_frames=N,
                              holder_path=write_holder(tmp_path / "holder.csv", holder))
    eaf = read_annotations(write_eaf(tmp_path / "a.eaf", SEGMENTS, holder), take_id=TAKE,
                           frame_period_ns=PERIOD, n_frames=N)
    assert list(eaf.handovers) == list(csv_hs.handovers)
    np.testing.assert_array_equal(eaf.holder, csv_hs.holder)
    # without a transfer tier, ELAN takes the holder change, like the CSV without transfers
    csv2 = read_csv(write_csv(tmp_path / "b.csv", seg_rows(SEGMENTS, transfer=False)), holder)
    eaf2 = read_eaf(write_eaf(tmp_path / "b.eaf", SEGMENTS, holder, transfer=False), take_id=TAKE,
                    frame_period_ns=PERIOD, n_frames=N)
    assert list(eaf2.handovers) == csv2


def test_elan_tier_names_are_parameters(tmp_path: Path) -> None:
    p = write_eaf(tmp_path / "a.eaf", SEGMENTS, None, segment_tier="Handovers (RA)")
    with pytest.raises(AnnotationError, match=r"no tier named 'handover'; tiers: Handovers \(RA\)"):
        read_eaf(p, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N)
    got = read_eaf(p, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N, segment_tier="handovers (ra)")
    assert [h.transfer_frame for h in got.handovers] == [80, 231, 322] and got.holder is None


def test_read_annotations_holder_only_and_suffix(tmp_path: Path) -> None:
    holder = np.full(N, "robot", dtype="<U7")  # no segments: the holder never changes
    got = read_annotations(None, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N,
                           holder_path=write_holder(tmp_path / "h.csv", holder))
    assert got.handovers == () and got.holder is not None
    p = tmp_path / "a.txt"
    p.write_text("x")
    with pytest.raises(AnnotationError, match="unknown annotation format .txt"):
        read_annotations(p, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N)
    with pytest.raises(MissingSourceError):
        read_annotations(tmp_path / "missing.csv", take_id=TAKE, frame_period_ns=PERIOD, n_frames=N)


def test_normalise_kind() -> None:
    assert normalise_kind(" Hand over ") == "hand-over"
    assert normalise_kind("TAKE_BACK") == "take-back"
    assert normalise_kind("handover") == "hand-over"
    assert normalise_kind("give") is None
    assert handover_id("T", 3) == "T-h03"


# ---------------------------------------------------------------------------------------------
# bad input: each a HandsDataError naming the file and the row (or time)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("rows", "line", "message"),
    [
        (["1,hand-over,1,50,400,80"], 2, r"ends at frame 400, after the take's last frame 399"),
        (["1,hand-over,1,50,110,80", "2,take-back,1,-3,20,5"], 3, r"start_frame -3 is before the take's first frame 0"),
        (["1,hand-over,1,50,110,80", "2,take-back,1,100,160,130"], 3,
         r"overlaps segment P01-P02_mount-mic-h01 \(frames 50-110\)"),
        (["1,hand-over,1,50,110,80", "2,give,1,200,260,230"], 3, r"unknown kind 'give'; known: hand-over, take-back"),
        (["1,hand-over,1,110,50,80"], 2, r"ends \(frame 50\) before or where it starts \(frame 110\)"),
        (["1,hand-over,1,50,110,120"], 2, r"transfer frame 120 outside the segment 50-110"),
        (["1,hand-over,1,50,1x0,80"], 2, r"end_frame '1x0' is not a number"),
        (["1,hand-over,1,50.5,110,80"], 2, r"start_frame '50.5' is not a whole frame number"),
        (["1,hand-over,1,50,110"], 2, r"5 cells, the header has 6"),
    ],
)
def test_csv_errors(tmp_path: Path, rows: list[str], line: int, message: str) -> None:
    p = write_csv(tmp_path / "bad.csv", rows)
    with pytest.raises(AnnotationError, match=message) as ei:
        read_csv(p)
    e = ei.value
    assert isinstance(e, HandsDataError) and e.path == p and e.row == line
    assert str(e).startswith(f"{p}, row {line}: ")


def test_csv_header_errors(tmp_path: Path) -> None:
    with pytest.raises(AnnotationError, match=r"unknown columns \['comment'\]") as ei:
        read_csv(write_csv(tmp_path / "a.csv", ["1,hand-over,1,50,110,80,x"],
                           header="segment,kind,repetition,start_frame,end_frame,transfer_frame,comment"))
    assert ei.value.row == 1
    with pytest.raises(AnnotationError, match="either start_frame,end_frame or start_s,end_s"):
        read_csv(write_csv(tmp_path / "b.csv", ["hand-over,1,2,3,4"],
                           header="kind,start_frame,end_frame,start_s,end_s"))
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(AnnotationError, match="empty file"):
        read_csv(tmp_path / "e.csv")


def test_csv_seconds_out_of_take(tmp_path: Path) -> None:
    p = write_csv(tmp_path / "s.csv", ["hand-over,-0.5,2.0,"], header="kind,start_s,end_s,transfer_s")
    with pytest.raises(AnnotationError, match=r"start_s -0.5 s is before the take's start") as ei:
        read_csv(p)
    assert ei.value.row == 2 and ei.value.time == -0.5


def test_csv_not_utf8(tmp_path: Path) -> None:
    p = tmp_path / "latin.csv"
    p.write_bytes(b"kind,start_s,end_s\nhand-over,1,2\n" + "übergabe,3,4\n".encode("latin-1"))
    with pytest.raises(AnnotationError, match=r"not UTF-8 \(byte \d+ is 0xfc\)") as ei:
        read_csv(p)
    assert ei.value.row == 3


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda h: h.__setitem__(slice(150, 160), "none"),
         r"holder changes from primary to none at frame 150, outside every handover segment"),
        (lambda h: h.__setitem__(slice(85, 90), "robot"),
         r"inside hand-over segment P01-P02_mount-mic-h01, whose receiver is primary"),
        (lambda h: h.__setitem__(7, "table"), r"unknown holder 'table' at frame 7"),
    ],
)
def test_holder_validation(tmp_path: Path, mutate, message: str) -> None:
    holder = holder_for(SEGMENTS)
    mutate(holder)
    with pytest.raises(AnnotationError, match=message) as ei:
        read_csv(write_csv(tmp_path / "a.csv", seg_rows(SEGMENTS)), holder)
    assert ei.value.path == tmp_path / "a.csv"


def test_holder_file_errors(tmp_path: Path) -> None:
    holder = holder_for(SEGMENTS)
    p = write_holder(tmp_path / "h.csv", holder[:-5])
    with pytest.raises(AnnotationError, match=r"5 frames have no holder, the first is frame 395"):
        read_holder_csv(p, n_frames=N)
    p.write_text("frame,holder\n0,robot\n0,robot\n")
    with pytest.raises(AnnotationError, match=r"frame 0 is given twice") as ei:
        read_holder_csv(p, n_frames=N)
    assert ei.value.row == 3
    p.write_text("frame,holder\n0,robot\n400,robot\n")
    with pytest.raises(AnnotationError, match=r"frame 400 is after the take's last frame 399"):
        read_holder_csv(p, n_frames=N)
    p.write_text("frame,holder\n0,Robot\n1,somebody\n")
    with pytest.raises(AnnotationError, match=r"unknown holder 'somebody'") as ei:
        read_holder_csv(p, n_frames=N)
    assert ei.value.row == 3
    p.write_text("frame,who\n")
    with pytest.raises(AnnotationError, match="header must be 'frame,holder'"):
        read_holder_csv(p, n_frames=N)


def test_holder_change_named_with_holder_file(tmp_path: Path) -> None:
    holder = holder_for(SEGMENTS)
    holder[150:160] = "none"
    hp = write_holder(tmp_path / "holder.csv", holder)
    with pytest.raises(AnnotationError, match="outside every handover segment") as ei:
        read_annotations(write_csv(tmp_path / "a.csv", seg_rows(SEGMENTS)), take_id=TAKE,
                         frame_period_ns=PERIOD, n_frames=N, holder_path=hp)
    assert ei.value.path == hp and ei.value.time == pytest.approx(6.0)


def test_holder_file_alone_is_validated(tmp_path: Path) -> None:
    """Without an annotations file the holder is checked like with one: a change is outside
    every (absent) segment."""
    hp = write_holder(tmp_path / "holder.csv", holder_for(SEGMENTS))
    with pytest.raises(AnnotationError, match="robot to primary at frame 80, outside every handover "
                                              "segment") as ei:
        read_annotations(None, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N, holder_path=hp)
    assert ei.value.path == hp and ei.value.time == pytest.approx(3.2)


@pytest.mark.parametrize("header", ["frame" + "x" * 200_000 + ",holder", "kind" + "x" * 200_000])
def test_oversized_header_field(tmp_path: Path, header: str) -> None:
    """A header field past the csv module's field limit names the file and row 1 (both readers)."""
    p = tmp_path / "big.csv"
    p.write_text(header + "\n")
    with pytest.raises(AnnotationError, match="malformed CSV: field larger than field limit") as ei:
        if header.startswith("frame"):
            read_holder_csv(p, n_frames=10)
        else:
            read_csv(p)
    assert ei.value.path == p and ei.value.row == 1


@pytest.mark.parametrize("value", ["1e300", "1e6", "-1e300", "9" * 400])
def test_csv_seconds_beyond_the_bound(tmp_path: Path, value: str) -> None:
    p = write_csv(tmp_path / "s.csv", [f"hand-over,1,{value},"], header="kind,start_s,end_s,transfer_s")
    with pytest.raises(AnnotationError, match=r"end_s '.*' is not below the largest supported time "
                                              r"1e\+06 s|end_s '.*' is not finite") as ei:
        read_csv(p)
    assert ei.value.path == p and ei.value.row == 2
    with pytest.raises(ValueError, match="not a finite time"):
        time_to_frame(1e300, PERIOD)


def _eaf_doc(slots: str, tiers: str) -> str:
    return (f"<ANNOTATION_DOCUMENT><TIME_ORDER>{slots}</TIME_ORDER>{tiers}</ANNOTATION_DOCUMENT>")


def _eaf_seg(aid: str, r1: str, r2: str, value: str = "hand-over") -> str:
    return (f'<ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="{aid}" TIME_SLOT_REF1="{r1}" '
            f'TIME_SLOT_REF2="{r2}"><ANNOTATION_VALUE>{value}</ANNOTATION_VALUE>'
            f"</ALIGNABLE_ANNOTATION></ANNOTATION>")


def test_elan_huge_time_value(tmp_path: Path) -> None:
    p = tmp_path / "huge.eaf"
    p.write_text(_eaf_doc('<TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="2000"/>'
                          '<TIME_SLOT TIME_SLOT_ID="ts2" TIME_VALUE="1e306"/>',
                          f'<TIER TIER_ID="handover">{_eaf_seg("a1", "ts1", "ts2")}</TIER>'))
    _eaf_err(p, r"time slot ts2: TIME_VALUE '1e306' ms is not below the largest supported time")


def test_elan_duplicate_ids(tmp_path: Path) -> None:
    slots = ('<TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="2000"/>'
             '<TIME_SLOT TIME_SLOT_ID="ts2" TIME_VALUE="4000"/>')
    seg = f'<TIER TIER_ID="handover">{_eaf_seg("a1", "ts1", "ts2")}</TIER>'
    p = tmp_path / "tier.eaf"
    p.write_text(_eaf_doc(slots, seg + '<TIER TIER_ID="handover"/>'))  # was: 0 handovers
    _eaf_err(p, r"tier id 'handover' is used by two TIERs")
    p.write_text(_eaf_doc(slots, seg + '<TIER TIER_ID="HandOver"/>'))  # which one is meant?
    _eaf_err(p, r"tiers 'handover', 'HandOver' all match the tier name 'handover'")
    p.write_text(_eaf_doc(slots + '<TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="3000"/>', seg))
    _eaf_err(p, r"time slot id 'ts1' is used by two TIME_SLOTs")


def test_elan_transfers_matched_by_bisection(tmp_path: Path) -> None:
    """Many segments and transfers: matched in n log n, each to its own segment; a transfer
    between segments, or a second one in a segment, is still refused."""
    k = 3000
    slots = "".join(f'<TIME_SLOT TIME_SLOT_ID="s{i}" TIME_VALUE="{i * 200}"/>' for i in range(3 * k))
    segs = "".join(_eaf_seg(f"a{i}", f"s{3 * i}", f"s{3 * i + 1}") for i in range(k))
    trs = "".join(_eaf_seg(f"t{i}", f"s{3 * i + 1}", f"s{3 * i + 2}", "x") for i in range(k))
    p = tmp_path / "many.eaf"
    p.write_text(_eaf_doc(slots, f'<TIER TIER_ID="handover">{segs}</TIER><TIER TIER_ID="transfer">{trs}</TIER>'))
    got = read_eaf(p, take_id=TAKE, frame_period_ns=PERIOD, n_frames=50_000).handovers
    assert [h.transfer_frame for h in got] == [(3 * i + 1) * 5 for i in range(k)]
    assert all(h.transfer_source == "annotated" for h in got)
    slots = "".join(f'<TIME_SLOT TIME_SLOT_ID="s{i}" TIME_VALUE="{i * 1000}"/>' for i in range(6))
    segs = _eaf_seg("a0", "s0", "s1") + _eaf_seg("a1", "s3", "s4")
    p.write_text(_eaf_doc(slots, f'<TIER TIER_ID="handover">{segs}</TIER><TIER TIER_ID="transfer">'
                                 f'{_eaf_seg("t0", "s2", "s5", "x")}</TIER>'))
    _eaf_err(p, r"transfer annotation t0 at 2.000 s lies in no handover segment", time=2.0)
    p.write_text(_eaf_doc(slots, f'<TIER TIER_ID="handover">{segs}</TIER><TIER TIER_ID="transfer">'
                                 f'{_eaf_seg("t0", "s3", "s5", "x")}{_eaf_seg("t1", "s4", "s5", "x")}</TIER>'))
    _eaf_err(p, r"segment at 3.000 s has two transfer annotations", time=4.0)


def _eaf_err(p: Path, message: str, time: float | None = None) -> None:
    with pytest.raises(AnnotationError, match=message) as ei:
        read_eaf(p, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N)
    assert ei.value.path == p and str(p) in str(ei.value)
    if time is not None:
        assert ei.value.time == pytest.approx(time)


def test_elan_errors(tmp_path: Path) -> None:
    _eaf_err(write_eaf(tmp_path / "k.eaf", [("hand-over", 50, 110, 80), ("give", 200, 260, 231)], None),
             r"annotation s1: unknown kind 'give'", time=8.0)
    _eaf_err(write_eaf(tmp_path / "o.eaf", [("hand-over", 50, 110, 80), ("take-back", 100, 160, 130)], None),
             r"overlaps segment", time=4.0)
    _eaf_err(write_eaf(tmp_path / "x.eaf", [("hand-over", 350, 420, 380)], None),
             r"ends at frame 420, after the take's last frame 399", time=14.0)
    holder = holder_for(SEGMENTS)
    holder[150:160] = "none"
    _eaf_err(write_eaf(tmp_path / "h.eaf", SEGMENTS, holder), r"outside every handover segment", time=6.0)
    p = write_eaf(tmp_path / "t.eaf", SEGMENTS[:1], None, transfer=False,
                  extra='<TIER TIER_ID="transfer"><ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="z" '
                        'TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2"><ANNOTATION_VALUE/>'
                        '</ALIGNABLE_ANNOTATION></ANNOTATION></TIER>')
    assert read_eaf(p, take_id=TAKE, frame_period_ns=PERIOD, n_frames=N).handovers[0].transfer_frame == 50


def test_elan_malformed(tmp_path: Path) -> None:
    p = tmp_path / "bad.eaf"
    p.write_text("<ANNOTATION_DOCUMENT><TIER>")
    _eaf_err(p, "not well-formed XML")
    p.write_text("<html/>")
    _eaf_err(p, r"not an ELAN file: root element is <html>")
    p.write_text('<ANNOTATION_DOCUMENT><TIME_ORDER><TIME_SLOT TIME_SLOT_ID="ts1"/>'
                 '<TIME_SLOT TIME_SLOT_ID="ts2" TIME_VALUE="4000"/></TIME_ORDER>'
                 '<TIER TIER_ID="handover"><ANNOTATION><ALIGNABLE_ANNOTATION ANNOTATION_ID="a1" '
                 'TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2"><ANNOTATION_VALUE>hand-over'
                 '</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION></TIER></ANNOTATION_DOCUMENT>')
    _eaf_err(p, r"time slot ts1 has no time \(unaligned\)")


def test_elan_entities_are_refused(tmp_path: Path) -> None:
    p = tmp_path / "lol.eaf"
    p.write_text('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
                 '<!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>\n'
                 "<ANNOTATION_DOCUMENT><HEADER/>&lol2;</ANNOTATION_DOCUMENT>")
    _eaf_err(p, "XML refused")


# ---------------------------------------------------------------------------------------------
# synthetic sessions: every segment and transfer frame exact
# ---------------------------------------------------------------------------------------------
@pytest.fixture
def session(synthetic) -> Path:
    return synthetic.session()


def test_synthetic_session_annotations_exact(session: Path) -> None:
    folders = sorted(p.parent for p in session.rglob("truth.json"))
    assert len(folders) == 4
    for d in folders:
        truth = json.loads((d / "truth.json").read_text())
        kw = dict(take_id=truth["take_id"], frame_period_ns=truth["frame_period_ns"], n_frames=truth["n_frames"])
        ann = read_annotations(d / "annotations.csv", holder_path=d / "holder.csv", **kw)
        assert len(ann.handovers) == len(truth["segments"]) == 4
        for h, s in zip(ann.handovers, truth["segments"], strict=True):
            assert (h.kind.value, h.repetition, h.start_frame, h.end_frame, h.transfer_frame) == (
                s["kind"], s["repetition"], s["start_frame"], s["end_frame"], s["transfer_frame"])
            assert h.handover_id == handover_id(truth["take_id"], s["segment"])
        # the holder alone gives the same transfer frames
        rows = (d / "annotations.csv").read_text().splitlines()
        blank = [",".join(r.split(",")[:5] + [""]) for r in rows[1:]]
        p = write_csv(d.parent / f"{d.name}-notransfer.csv", blank)
        hs = read_annotations(p, holder_path=d / "holder.csv", **kw).handovers
        assert [h.transfer_frame for h in hs] == [s["transfer_frame"] for s in truth["segments"]]
        p.unlink()
