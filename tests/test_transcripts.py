"""Transcripts: SRT, WebVTT and CSV onto the motion clock; speakers; bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hands_data.errors import HandsDataError, MissingSourceError, TranscriptError
from hands_data.io.audio import read_audio
from hands_data.io.transcripts import (
    parse_srt,
    parse_transcript_csv,
    parse_vtt,
    read_cues,
    read_transcript,
    split_speaker,
)
from hands_data.sync import detect_audio_claps, detect_motion_claps, synchronize

SRT = """1
00:00:01,500 --> 00:00:02,250
primary: ready

2
00:01:02,345 --> 00:01:03,000
robot: here you go
take it

3
00:01:05,000 --> 00:01:05,000
no speaker here: just text
"""

VTT = """WEBVTT - a header line

NOTE a comment
spanning lines

STYLE
::cue { color: red }

cue-1
00:01.500 --> 00:02.250 align:start position:10%
<v primary>ready</v>

00:01:02.345 --> 00:01:03.000
robot: here <b>you</b> go

3
00:01:05.000 --> 00:01:05.000
no speaker here: just text
"""

CSV = """start_s,end_s,speaker,text
1.5,2.25,primary,ready
62.345,63.0,robot,"here you go, take it"
65,65,,no speaker here: just text
"""


def _write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    p = tmp_path / name
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return p


@pytest.mark.parametrize(("name", "text"), [("t.srt", SRT), ("t.vtt", VTT), ("t.csv", CSV)])
def test_formats_give_the_same_cues(tmp_path: Path, name: str, text: str) -> None:
    cues = read_cues(_write(tmp_path, name, text))
    assert [(c.start_s, c.end_s) for c in cues] == [(1.5, 2.25), (62.345, 63.0), (65.0, 65.0)]
    assert [c.speaker for c in cues] == ["primary", "robot", None]
    assert cues[0].text == "ready"
    assert cues[2].text == "no speaker here: just text"
    assert [c.index for c in cues] == [0, 1, 2]


def test_srt_crlf_bom_and_missing_numbers() -> None:
    text = "\ufeff00:00:01,000 --> 00:00:02,000\r\nprimary: hi\r\n\r\n7\r\n00:00:03.5 --> 00:00:04,25\r\nok\r\n"
    cues = parse_srt(text.replace("\r\n", "\n").lstrip("\ufeff"))
    assert [(c.start_s, c.end_s, c.speaker, c.text) for c in cues] == [
        (1.0, 2.0, "primary", "hi"), (3.5, 4.25, None, "ok")]


def test_utterances_on_motion_clock(tmp_path: Path) -> None:
    p = _write(tmp_path, "t.srt", SRT)
    offset, drift = 1.25, 50e-6
    us = read_transcript(p, (offset, drift), take_id="T")
    assert [u.index for u in us] == [0, 1, 2] and {u.take_id for u in us} == {"T"}
    expect = np.rint((np.array([1.5, 62.345, 65.0]) - offset) / (1 + drift) * 1e9).astype(np.int64)
    assert [u.start_ns for u in us] == expect.tolist()
    assert all(isinstance(u.start_ns, int) and u.end_ns >= u.start_ns for u in us)
    assert us[1].speaker == "robot" and us[1].text == "here you go\ntake it"
    # None: already on the motion clock
    assert read_transcript(p, None, take_id="T")[0].start_ns == 1_500_000_000


def test_split_speaker() -> None:
    assert split_speaker("primary: thank you") == ("primary", "thank you")
    assert split_speaker("Robot-2:  ok ") == ("Robot-2", "ok")
    assert split_speaker("two words: no") == (None, "two words: no")
    assert split_speaker("time 10:30 now") == (None, "time 10:30 now")


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "text", "line", "cue", "message"),
    [
        ("r.srt", "1\n00:00:05,000 --> 00:00:04,000\nhi\n", 2, 1,
         r"cue ends \(4\.000 s\) before it starts \(5\.000 s\)"),
        ("m.srt", "1\n00:00:01,000 --> 00:00:02,000\nok\n\n2\n00:00:0x,000 --> 00:00:04,000\nhi\n", 6, 2,
         r"malformed timestamp '00:00:0x,000'"),
        ("n.srt", "1\n00:00:01,000 -> 00:00:02,000\nhi\n", 2, 1, r"expected a timing line like"),
        ("x.srt", "one\n00:00:01,000 --> 00:00:02,000\nhi\n", 1, 1, r"expected a cue number or a timing line"),
        ("r.vtt", "WEBVTT\n\n00:05.000 --> 00:04.000\nhi\n", 3, 1, r"cue ends \(4\.000 s\) before it starts"),
        ("m.vtt", "WEBVTT\n\n00:01.000 --> 00:02.00\nhi\n", 3, 1, r"malformed timestamp '00:02.00'"),
        ("r.csv", "start_s,end_s,speaker,text\n5,4,primary,hi\n", 2, 1, r"cue ends \(4\.000 s\) before it starts"),
        ("m.csv", "start_s,end_s,speaker,text\n1,2,a,b\n1;5,4,primary,hi\n", 3, 2, r"malformed timestamp '1;5'"),
    ],
)
def test_errors(tmp_path: Path, name: str, text: str, line: int, cue: int, message: str) -> None:
    p = _write(tmp_path, name, text)
    with pytest.raises(TranscriptError, match=message) as ei:
        read_transcript(p, (0.0, 0.0), take_id="T")
    e = ei.value
    assert isinstance(e, HandsDataError) and e.path == p
    assert (e.line, e.cue) == (line, cue)
    assert str(e).startswith(f"{p}, line {line}, cue {cue}: ")


@pytest.mark.parametrize(
    ("name", "text", "line", "cue", "message"),
    [  # hours with hundreds / thousands of digits: OverflowError / int digit limit before
        ("h400.srt", "1\n" + "9" * 400 + ":00:01,000 --> " + "9" * 400 + ":00:02,000\nx\n", 2, 1,
         r"malformed timestamp '9{57}\.\.\.'"),
        ("h5000.srt", "1\n" + "9" * 5000 + ":00:01,000 --> 00:00:02,000\nx\n", 2, 1, r"malformed timestamp"),
        ("h5000.vtt", "WEBVTT\n\n" + "9" * 5000 + ":00:01.000 --> 00:02.000\nx\n", 3, 1, r"malformed timestamp"),
        # in the pattern, past the bound (999 h): was accepted
        ("h999.srt", "1\n00:00:01,000 --> 999:00:02,000\nx\n", 2, 1,
         r"end 3596402\.0 s is not below the largest supported time 1e\+06 s"),
        # out of range in CSV: start_ns was INT64_MIN
        ("big.csv", "start_s,end_s,speaker,text\n1e10,1e10,p,x\n", 2, 1,
         r"start_s 10000000000\.0 s is not below the largest supported time 1e\+06 s"),
        ("huge.csv", "start_s,end_s,speaker,text\n1,2,p,x\n1,1e300,p,x\n", 3, 2, r"end_s 1e\+300 s is not below"),
        ("neg.csv", "start_s,end_s,speaker,text\n-5,-4,p,x\n", 2, 1, r"start_s -5\.0 s is negative"),
    ],
)
def test_times_out_of_range(tmp_path: Path, name: str, text: str, line: int, cue: int, message: str) -> None:
    p = _write(tmp_path, name, text)
    with pytest.raises(TranscriptError, match=message) as ei:
        read_transcript(p, None, take_id="T")
    assert ei.value.path == p and (ei.value.line, ei.value.cue) == (line, cue)
    assert len(str(ei.value)) < 300  # the bad stamp is shortened, not repeated in full


@pytest.mark.parametrize("sync", [(0.0, -1.0), (float("nan"), 0.0), (-2e6, 0.0)])
def test_sync_out_of_range(tmp_path: Path, sync: tuple[float, float]) -> None:
    """A degenerate sync cannot turn cue times into int64 garbage (INT64_MIN before)."""
    p = _write(tmp_path, "t.srt", SRT)
    with pytest.raises(TranscriptError, match=r"start 1\.5 s maps to .* on the motion clock") as ei:
        read_transcript(p, sync, take_id="T")
    assert ei.value.path == p and (ei.value.line, ei.value.cue) == (1, 1)


def test_oversized_header_field(tmp_path: Path) -> None:
    p = _write(tmp_path, "big.csv", "start_s" + "x" * 200_000 + ",end_s,speaker,text\n")
    with pytest.raises(TranscriptError, match="malformed CSV: field larger than field limit") as ei:
        read_cues(p)
    assert ei.value.path == p and ei.value.line == 1


def test_not_utf8(tmp_path: Path) -> None:
    text = b"1\n00:00:01,000 --> 00:00:02,000\nok\n\n2\n00:00:03,000 --> 00:00:04,000\n"
    p = _write(tmp_path, "latin.srt", text + "primary: Gr\u00fc\u00dfe\n".encode("latin-1"))
    with pytest.raises(TranscriptError, match=r"not UTF-8 text \(byte \d+ is 0xfc\)") as ei:
        read_transcript(p, (0.0, 0.0), take_id="T")
    assert (ei.value.line, ei.value.cue) == (7, 2)


def test_other_errors(tmp_path: Path) -> None:
    with pytest.raises(TranscriptError, match="must start with 'WEBVTT'"):
        parse_vtt("00:01.000 --> 00:02.000\nhi\n")
    with pytest.raises(TranscriptError, match="header must be 'start_s,end_s,speaker,text'"):
        parse_transcript_csv("start,end,text\n")
    with pytest.raises(TranscriptError, match="unknown transcript format .txt"):
        read_cues(_write(tmp_path, "a.txt", "x"))
    with pytest.raises(MissingSourceError):
        read_cues(tmp_path / "none.srt")


# ---------------------------------------------------------------------------------------------
# synthetic session: the transcript on the motion clock
# ---------------------------------------------------------------------------------------------
def test_synthetic_transcript_on_motion_clock(synthetic) -> None:
    from hands_data.io.bvh import read_bvh

    d = next(synthetic.session().rglob("truth.json")).parent
    truth = json.loads((d / "truth.json").read_text())
    x, rate = read_audio(d / "audio.wav")
    s = synchronize(detect_audio_claps(x, rate), detect_motion_claps(read_bvh(d / "primary.bvh")))
    us = read_transcript(d / "transcript.srt", s, take_id=truth["take_id"])
    assert len(us) == len(truth["utterances"]) > 0
    for u, t in zip(us, truth["utterances"], strict=True):
        assert abs(u.start_ns / 1e9 - t["start_motion_s"]) < 0.005
        assert abs(u.end_ns / 1e9 - t["end_motion_s"]) < 0.005
        assert (u.speaker, u.text) == (t["speaker"], t["text"])
