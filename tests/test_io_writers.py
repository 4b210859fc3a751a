"""The io layer's writers, each against the reader beside it: SRT cues, annotations.csv,
holder.csv and WAV. Expected texts are written out by hand; round trips compare with the
records the test built, never with something the writer computed."""

from __future__ import annotations

import os
import wave
from pathlib import Path

import numpy as np
import pytest

from hands_data.domain.records import Handover, HandoverKind
from hands_data.errors import ExportError
from hands_data.io import audio as audio_io
from hands_data.io.annotations import (
    format_annotations_csv,
    format_holder_csv,
    read_annotations_csv,
    read_holder_csv,
    write_annotations_csv,
    write_holder_csv,
)
from hands_data.io.audio import read_audio, write_wav
from hands_data.io.transcripts import Cue, format_srt, read_cues, write_srt

PERIOD_NS = 40_000_000


def _mode(p: Path) -> int:
    return p.stat().st_mode & 0o777


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


# ---- SRT -------------------------------------------------------------------------------------------
def _cue(start: float, end: float, speaker: str | None, text: str) -> Cue:
    return Cue(index=0, start_s=start, end_s=end, speaker=speaker, text=text, line=0)


def test_srt_text_is_the_subrip_layout():
    cues = [_cue(1.25, 2.0, "primary", "thank you"), _cue(3723.004, 3724.5, None, "ok")]
    assert format_srt(cues) == ("1\n00:00:01,250 --> 00:00:02,000\nprimary: thank you\n\n"
                                "2\n01:02:03,004 --> 01:02:04,500\nok\n")
    assert format_srt([]) == ""
    # times are rounded to the millisecond
    assert "00:00:01,234 --> 00:00:01,235" in format_srt([_cue(1.2344, 1.2346, None, "x")])


def test_srt_round_trip(tmp_path):
    cues = [_cue(0.0, 0.5, "robot", "here you go"), _cue(0.9, 1.0, None, "plain text"),
            _cue(12.345, 14.0, "P-01_a", "two\nlines"), _cue(400000.001, 400000.002, "x", "late")]
    p = tmp_path / "t.srt"
    write_srt(p, cues)
    back = read_cues(p)
    assert [(c.start_s, c.end_s, c.speaker, c.text) for c in back] == [
        (0.0, 0.5, "robot", "here you go"), (0.9, 1.0, None, "plain text"),
        (12.345, 14.0, "P-01_a", "two\nlines"), (400000.001, 400000.002, "x", "late")]
    assert [c.index for c in back] == [0, 1, 2, 3]
    assert [c.line for c in back] == [1, 5, 9, 14]
    assert _mode(p) == _umask_mode()
    write_srt(p, cues[:1])  # an existing file is replaced
    assert len(read_cues(p)) == 1


@pytest.mark.parametrize(("cue", "match"), [
    (_cue(-0.5, 1.0, None, "x"), "start_s"),
    (_cue(0.0, float("nan"), None, "x"), "end_s"),
    (_cue(0.0, 1e6, None, "x"), "end_s"),
    (_cue(2.0, 1.0, None, "x"), "before it starts"),
    (_cue(0.0, 1.0, "two words", "x"), "speaker"),
    (_cue(0.0, 1.0, "a", "  "), "empty"),
    (_cue(0.0, 1.0, "a", "one\n\ntwo"), "empty line"),
    (_cue(0.0, 1.0, None, "robot: hi"), "speaker prefix"),
    (_cue(0.0, 1.0, None, " padded "), "blanks at a line's start or end"),
    (_cue(0.0, 1.0, None, "a\rb"), "carriage return"),
])
def test_srt_writer_refuses_what_the_reader_would_not_give_back(tmp_path, cue, match):
    p = tmp_path / "bad.srt"
    with pytest.raises(ValueError, match=match):
        write_srt(p, [_cue(0.0, 0.1, None, "fine"), cue])
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary left


# ---- annotations.csv ------------------------------------------------------------------------------
def _handover(seg: int, kind: str, rep: int | None, start: int, end: int, tf: int | None) -> Handover:
    giver, receiver = ("robot", "primary") if kind == "hand-over" else ("primary", "robot")
    return Handover(handover_id=f"T-h{seg:02d}", take_id="T", kind=HandoverKind(kind),
                    repetition=rep, start_frame=start, end_frame=end, transfer_frame=tf,
                    transfer_source="annotated" if tf is not None else "none",
                    duration_ns=(end - start) * PERIOD_NS, giver=giver, receiver=receiver)


def test_annotations_csv_text_and_round_trip(tmp_path):
    hs = [_handover(1, "hand-over", 1, 10, 60, 35), _handover(2, "take-back", 1, 100, 150, 120),
          _handover(3, "hand-over", None, 200, 240, None)]
    assert format_annotations_csv(hs) == (
        "segment,kind,repetition,start_frame,end_frame,transfer_frame\n"
        "1,hand-over,1,10,60,35\n2,take-back,1,100,150,120\n3,hand-over,,200,240,\n")
    p = tmp_path / "annotations.csv"
    write_annotations_csv(p, hs)
    back = read_annotations_csv(p, take_id="T", frame_period_ns=PERIOD_NS, n_frames=300)
    # the reader numbers an empty repetition by kind: the second hand-over is repetition 2
    assert back == [*hs[:2], _handover(3, "hand-over", 2, 200, 240, None)]
    assert _mode(p) == _umask_mode()


def test_annotations_csv_uses_a_segment_attribute_where_there_is_one(tmp_path):
    class Row:
        def __init__(self, segment: int, start: int) -> None:
            self.segment, self.kind, self.repetition = segment, "take-back", 4
            self.start_frame, self.end_frame, self.transfer_frame = start, start + 5, start + 2

    p = tmp_path / "a.csv"
    write_annotations_csv(p, [Row(7, 0), Row(9, 10)])
    assert p.read_text().splitlines()[1:] == ["7,take-back,4,0,5,2", "9,take-back,4,10,15,12"]
    back = read_annotations_csv(p, take_id="T", frame_period_ns=PERIOD_NS, n_frames=20)
    assert [h.handover_id for h in back] == ["T-h07", "T-h09"]


@pytest.mark.parametrize(("bad", "match"), [
    (dict(kind="handover"), "kind"),
    (dict(start_frame=10.0), "whole number"),
    (dict(start_frame=-1), "negative"),
    (dict(end_frame=10), "before or where it starts"),
    (dict(transfer_frame=61), "outside the segment"),
    (dict(start_frame=0, end_frame=5, transfer_frame=None), "share frames"),
    (dict(segment=1, start_frame=200, end_frame=210, transfer_frame=None), "given twice"),
])
def test_annotations_csv_writer_refuses_rows_the_reader_would_refuse(tmp_path, bad, match):
    class Row:
        pass

    row = Row()
    fields = dict(segment=2, kind="take-back", repetition=1, start_frame=10, end_frame=60,
                  transfer_frame=30)
    for k, v in {**fields, **bad}.items():
        setattr(row, k, v)
    first = _handover(1, "hand-over", 1, 0, 8, 4)
    p = tmp_path / "a.csv"
    with pytest.raises(ValueError, match=match):
        write_annotations_csv(p, [first, row])  # type: ignore[list-item]
    assert list(tmp_path.iterdir()) == []


# ---- holder.csv ------------------------------------------------------------------------------------
def test_holder_csv_text_and_round_trip(tmp_path):
    holder = np.array(["robot", "robot", "none", "primary", "primary"])
    assert format_holder_csv(holder) == "frame,holder\n0,robot\n1,robot\n2,none\n3,primary\n4,primary\n"
    assert format_holder_csv([]) == "frame,holder\n"
    p = tmp_path / "holder.csv"
    write_holder_csv(p, holder)
    np.testing.assert_array_equal(read_holder_csv(p, n_frames=5), holder)
    write_holder_csv(p, ["primary"] * 3)  # a list does too, and replaces the file
    np.testing.assert_array_equal(read_holder_csv(p, n_frames=3), ["primary"] * 3)
    assert _mode(p) == _umask_mode()


def test_holder_csv_writer_refuses_unknown_holders_and_shapes(tmp_path):
    p = tmp_path / "h.csv"
    with pytest.raises(ValueError, match="frame 2: holder 'Robot'"):
        write_holder_csv(p, ["robot", "robot", "Robot"])
    with pytest.raises(ValueError, match="frame 0: holder 1"):
        write_holder_csv(p, [1, 2])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="shape"):
        write_holder_csv(p, np.array([["robot"]]))
    assert list(tmp_path.iterdir()) == []


# ---- WAV ---------------------------------------------------------------------------------------------
def test_wav_round_trip_mono(tmp_path):
    x = np.array([0, 1, -1, 32767, -32768, 1234, -4321], dtype=np.int16)
    p = tmp_path / "a.wav"
    write_wav(p, x, 16000)
    samples, rate = read_audio(p, dtype=np.float64)
    assert rate == 16000 and samples.shape == (7, 1)
    np.testing.assert_array_equal(samples[:, 0], x / 32768.0)
    with wave.open(str(p)) as w:  # an independent reader: the standard library's
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()) == (1, 2, 16000, 7)
        assert w.readframes(7) == x.astype("<i2").tobytes()
    assert p.stat().st_size == 44 + 2 * 7  # the canonical header, nothing else
    assert _mode(p) == _umask_mode()


def test_wav_round_trip_stereo_big_endian_and_strided(tmp_path):
    rng = np.random.default_rng(3)
    x = rng.integers(-32768, 32768, size=(101, 4)).astype(">i2")[:, ::2]  # not contiguous
    p = tmp_path / "s.wav"
    write_wav(p, x, 44100)
    samples, rate = read_audio(p, dtype=np.float64)
    assert rate == 44100
    np.testing.assert_array_equal(samples, x.astype(np.float64) / 32768.0)


@pytest.mark.parametrize(("samples", "rate", "match"), [
    (np.zeros(4, np.float32), 8000, "int16"),
    (np.zeros(4, np.int32), 8000, "int16"),
    (np.zeros(0, np.int16), 8000, "shape"),
    (np.zeros((2, 2, 2), np.int16), 8000, "shape"),
    (np.zeros(4, np.int16), 0, "rate"),
    (np.zeros(4, np.int16), 8000.5, "rate"),
    (np.zeros(4, np.int16), 1 << 32, "rate"),
])
def test_wav_writer_refuses_bad_samples_and_rates(tmp_path, samples, rate, match):
    with pytest.raises(ValueError, match=match):
        write_wav(tmp_path / "x.wav", samples, rate)
    assert list(tmp_path.iterdir()) == []


def test_a_failing_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "a.wav"
    write_wav(p, np.arange(5, dtype=np.int16), 8000)
    before = p.read_bytes()

    def half_then_fail(path: object, rate: int, data: np.ndarray) -> None:
        Path(str(path)).write_bytes(b"RIFF\x00")
        raise OSError("disk full")

    monkeypatch.setattr(audio_io.wavfile, "write", half_then_fail)
    with pytest.raises(ExportError, match=r"a.wav: cannot be written \(disk full\)"):
        write_wav(p, np.arange(9, dtype=np.int16), 8000)
    assert p.read_bytes() == before
    assert [q.name for q in tmp_path.iterdir()] == ["a.wav"]
