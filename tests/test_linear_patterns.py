"""Every pattern that runs on untrusted text is fed a long adversarial line (up to 1 MB) and
must take time linear in its length (issue 15, item 7).

Asserted by scaling, not by wall-clock limits: the input doubles from 1 KB to 1 MB, each size
is timed (the least CPU time of a few runs), and the growth exponent (the slope of log time against log
size) is estimated: about 1 for a linear pattern, 2 for a quadratic one. Three sizes in a row
with an exponent above 1.75 (once the time is 2 ms or more) fail at once, long before 1 MB;
from the first size that takes 0.2 ms to 1 MB (five doublings or more) the exponent must stay
below 1.4. A linear pattern jumps now and then (caches, a loaded machine), which one doubling
cannot tell from a quadratic step, five can.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hands_data.errors import HandsDataError

KB = 1 << 10
SIZES = [KB << k for k in range(11)]  # 1 KB .. 1 MB
_MEASURABLE_S = 2e-3  # for the early stop
_BASE_S = 2e-4  # for the exponent over the whole range


def _best(fn: Callable[[], object], reps: int = 3) -> float:
    """The least CPU time of ``reps`` calls (CPU, not wall time: other processes on a shared
    machine do not count)."""
    best = float("inf")
    for _ in range(reps):
        t0 = time.process_time()
        try:
            fn()
        except HandsDataError:
            pass
        best = min(best, time.process_time() - t0)
    return best


def _exponent(n0: int, t0: float, n1: int, t1: float) -> float:
    return math.log(t1 / t0) / math.log(n1 / n0)


def assert_linear(run: Callable[[int], Callable[[], object]]) -> None:
    """``run(n)`` prepares an input of about ``n`` bytes and returns the call to time."""
    times: list[float] = []
    for k, n in enumerate(SIZES):
        times.append(_best(run(n)))
        shown = [f"{x * 1e3:.2f} ms" for x in times]
        if k >= 2 and times[k - 2] > _MEASURABLE_S:
            e = _exponent(SIZES[k - 2], times[k - 2], n, times[k])
            assert e < 1.75, f"superlinear (exponent {e:.2f}): {shown} for {SIZES[:k + 1]} bytes"
    base = next((k for k, t in enumerate(times) if t > _BASE_S), None)
    if base is not None and base < len(times) - 1:
        base = min(base, len(times) - 6)  # at least five doublings
        e = _exponent(SIZES[base], max(times[base], 1e-9), SIZES[-1], times[-1])
        assert e < 1.4, f"growth exponent {e:.2f} from {SIZES[base]} bytes to 1 MB: {times}"


# ---------------------------------------------------------------------------------------------
# transcripts (io/transcripts.py)
# ---------------------------------------------------------------------------------------------
def _vtt(body: str) -> Callable[[], object]:
    from hands_data.io.transcripts import parse_vtt

    text = f"WEBVTT\n\n00:00.000 --> 00:01.000\n{body}\n"
    return lambda: parse_vtt(text, "t.vtt")


def _vtt_file(cue: str) -> Callable[[], object]:
    from hands_data.io.transcripts import parse_vtt

    text = f"WEBVTT\n\n{cue}\n"
    return lambda: parse_vtt(text, "t.vtt")


def _srt(block: str) -> Callable[[], object]:
    from hands_data.io.transcripts import parse_srt

    text = f"1\n{block}\n"
    return lambda: parse_srt(text, "t.srt")


@pytest.mark.parametrize(("name", "make"), [
    ("voice tag: '<v' + blanks, no '>'", lambda n: _vtt("<v" + " " * n + "x")),
    ("voice tag: '<v.' + tabs", lambda n: _vtt("<v." + "\t" * n + "x")),
    ("voice tag: '<v ' + name, no '>'", lambda n: _vtt("<v " + "a " * (n // 2))),
    ("tags: '<a' repeated", lambda n: _vtt("<a" * (n // 2))),
    ("tags: '<1' + digits, no '>'", lambda n: _vtt("<1" + "1" * n)),
    ("speaker: a long word, no colon", lambda n: _vtt("a" * n + " x")),
    ("speaker: 'a:' + blanks", lambda n: _srt("00:00:00,000 --> 00:00:01,000\na:" + " " * n + "x")),
    ("srt time: blanks then junk", lambda n: _srt("00:00:00,000" + " " * n + "x --> 00:00:01,000\nhi")),
    ("srt time: leading blanks", lambda n: _srt(" " * n + "0 --> 00:00:01,000\nhi")),
    ("vtt time: blanks then junk", lambda n: _vtt_file("00:00.000" + " " * n + "x --> 00:01.000\nhi")),
])
def test_transcript_patterns_are_linear(name: str, make: Callable[[int], Callable[[], object]]) -> None:
    assert_linear(make)


def test_undecodable_transcript_error_place_is_linear(tmp_path: Path) -> None:
    """The cue count of a non-UTF-8 error splits the text on blank lines (a bytes pattern)."""
    from hands_data.io.transcripts import read_cues

    def make(n: int) -> Callable[[], object]:
        p = tmp_path / f"bad{n}.srt"
        p.write_bytes(b"\n" + b" \t" * (n // 2) + b"\n \r" * 8 + b"\xff")
        return lambda: read_cues(p)

    assert_linear(make)


# ---------------------------------------------------------------------------------------------
# discovery ids (discovery.py), annotation kinds (io/annotations.py), actor names (records.py)
# ---------------------------------------------------------------------------------------------
def test_index_take_id_and_pair_patterns_are_linear(tmp_path: Path) -> None:
    from hands_data.pipeline.discovery import discover

    (tmp_path / "a.bvh").touch()

    def make(n: int) -> Callable[[], object]:
        d = tmp_path / f"i{n}"
        d.mkdir()
        (d / "a.bvh").touch()
        rows = [{"take_id": "t" * n + "/", "primary_motion": "a.bvh"}]
        (d / "index.json").write_text(json.dumps(rows))
        return lambda: discover(d)

    assert_linear(make)

    def make_pair(n: int) -> Callable[[], object]:
        d = tmp_path / f"p{n}"
        d.mkdir()
        (d / "a.bvh").touch()
        rows = [{"take_id": "t1", "primary_motion": "a.bvh", "pair": "a!" * (n // 2)}]
        (d / "index.json").write_text(json.dumps(rows))
        return lambda: discover(d)

    assert_linear(make_pair)


def test_annotation_kind_and_actor_name_patterns_are_linear() -> None:
    from hands_data.domain.records import ACTOR_NAME_RE
    from hands_data.io.annotations import normalise_kind

    assert_linear(lambda n: lambda: normalise_kind("_ " * (n // 2) + "x"))
    assert_linear(lambda n: lambda: ACTOR_NAME_RE.fullmatch("a " * (n // 2) + "/"))


# ---------------------------------------------------------------------------------------------
# FBX ASCII tokens (io/fbx/ascii.py)
# ---------------------------------------------------------------------------------------------
_FBX_HEAD = "; FBX 7.4.0 project file\nFBXHeaderExtension:  {\n\tFBXVersion: 7400\n}\nObjects:  {\n"


@pytest.mark.parametrize(("name", "line"), [
    ("a key with no colon, blanks after", lambda n: "a" * 8 + " " * n + "x"),
    ("a long key, no colon", lambda n: "k" * n + " 1"),
    ("numbers then junk", lambda n: "P: " + "1," * (n // 2) + "x"),
    ("numbers with blanks", lambda n: "P: 1" + " ," * (n // 2) + "x"),
    ("an unclosed string", lambda n: 'P: "' + "a" * n),
    ("comments", lambda n: ";" * n),
])
def test_fbx_ascii_tokens_are_linear(name: str, line: Callable[[int], str]) -> None:
    from hands_data.io.fbx.ascii import parse_ascii

    assert_linear(lambda n: (lambda data: lambda: parse_ascii(data))((_FBX_HEAD + line(n) + "\n}\n").encode()))


# ---------------------------------------------------------------------------------------------
# BVH (io/bvh.py): the MOTION header and the number pattern
# ---------------------------------------------------------------------------------------------
_BVH = ("HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "\tEnd Site\n\t{\n\t\tOFFSET 0 10 0\n\t}\n}\n")


def _bvh(tmp_path: Path, text: Callable[[int], str]) -> Callable[[int], Callable[[], object]]:
    from hands_data.io.bvh import read_bvh

    def make(n: int) -> Callable[[], object]:
        p = tmp_path / f"x{n}.bvh"
        p.write_text(text(n))
        return lambda: read_bvh(p, threads=1)

    return make


def test_bvh_motion_keyword_search_is_linear(tmp_path: Path) -> None:
    assert_linear(_bvh(tmp_path, lambda n: "HIERARCHY\nROOT a\n{\n" + " " * n + "MOTIONx\n"))


def test_bvh_frames_line_is_linear(tmp_path: Path) -> None:
    assert_linear(_bvh(tmp_path, lambda n: _BVH + "MOTION\nFrames: 1" + " " * n + "x\nFrame Time: 0.04\n0 0 0\n"))


def test_bvh_frame_time_line_is_linear(tmp_path: Path) -> None:
    assert_linear(_bvh(tmp_path, lambda n: _BVH + "MOTION\nFrames: 1\nFrame Time: 0.04" + " " * n + "x\n0 0 0\n"))


@pytest.mark.parametrize("where", ["frame time", "frame value", "offset"])
def test_bvh_number_pattern_is_linear(tmp_path: Path, where: str) -> None:
    text = {
        "frame time": lambda n: _BVH + "MOTION\nFrames: 1\nFrame Time: " + "0" * n + "x\n0 0 0\n",
        "frame value": lambda n: _BVH + "MOTION\nFrames: 1\nFrame Time: 0.04\n" + "1" * n + "x 0 0\n",
        "offset": lambda n: _BVH.replace("OFFSET 0 10 0", "OFFSET " + "0" * n + "1_1 10 0")
        + "MOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0\n",
    }[where]
    assert_linear(_bvh(tmp_path, text))


def test_the_check_fails_a_quadratic_pattern() -> None:
    """The check itself: the WebVTT voice and tag patterns this package used before, on the
    lines that made them quadratic, fail it (within a second, at a few KB)."""
    import re

    old_voice = re.compile(r"^<v(?:\.[^ >]*)?\s+([^>]+)>(.*)$", re.DOTALL)
    old_tag = re.compile(r"</?[a-zA-Z][^>]*>|<\d[\d:.]*>")
    with pytest.raises(AssertionError, match="superlinear"):
        assert_linear(lambda n: (lambda s: lambda: old_voice.match(s))("<v" + " " * n + "x"))
    with pytest.raises(AssertionError, match="superlinear"):
        assert_linear(lambda n: (lambda s: lambda: old_tag.sub("", s))("<a" * (n // 2)))
