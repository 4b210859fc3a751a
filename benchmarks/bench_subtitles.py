"""The hand-written SRT/WebVTT reader against maintained parsers (pysubs2, webvtt-py, srt).

Three questions, each printed as a table (docs/annotations.md, "Why a hand-written subtitle
reader", quotes the result):

1. strictness: for a set of malformed files, does each parser refuse it (and does its error
   name the line), accept it silently, or accept a wrong reading?
2. speed: cues per second on a long file (best and median of several runs), with the ratio to
   the hand-written reader measured in the same run;
3. adversarial lines: seconds for a 1 MB line that made a pattern quadratic (``<v`` + blanks,
   ``<a`` repeated, a timing line padded with blanks).

The maintained parsers are not dependencies: ``pip install pysubs2 webvtt-py srt`` first
(a missing one is reported and skipped).

    python benchmarks/bench_subtitles.py [--cues 20000] [--runs 5] [--limit 60]
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hands_data.errors import TranscriptError  # noqa: E402
from hands_data.io.transcripts import parse_srt, parse_vtt  # noqa: E402

MALFORMED_SRT = {
    "end before start": "1\n00:00:02,000 --> 00:00:01,000\nhi\n",
    "minutes 61": "1\n00:61:00,000 --> 00:62:00,000\nhi\n",
    "no timing line": "1\nhello there\n",
    "letters in a time": "1\n00:00:0a,000 --> 00:00:01,000\nhi\n",
    "negative time": "1\n-00:00:01,000 --> 00:00:02,000\nhi\n",
    "text before the first cue": "garbage\n\n1\n00:00:01,000 --> 00:00:02,000\nhi\n",
    "second cue broken": "1\n00:00:01,000 --> 00:00:02,000\nhi\n\n2\n00:00:03,000 -> 00:00:04,000\nho\n",
}
MALFORMED_VTT = {
    "no WEBVTT header": "00:01.000 --> 00:02.000\nhi\n",
    "end before start": "WEBVTT\n\n00:02.000 --> 00:01.000\nhi\n",
    "two-digit milliseconds": "WEBVTT\n\n00:01.00 --> 00:02.000\nhi\n",
    "letters in a time": "WEBVTT\n\n00:0a.000 --> 00:02.000\nhi\n",
    "second cue broken": "WEBVTT\n\n00:01.000 --> 00:02.000\nhi\n\n00:03.000 -> 00:04.000\nho\n",
}


def _ours(kind: str) -> Callable[[str], int]:
    fn = parse_srt if kind == "srt" else parse_vtt
    return lambda text: len(fn(text, f"t.{kind}"))


def _parsers(kind: str) -> dict[str, Callable[[str], int] | str]:
    """name -> parse(text) -> number of cues, or the reason it is missing."""
    out: dict[str, Callable[[str], int] | str] = {"hands-data": _ours(kind)}
    try:
        import pysubs2

        out["pysubs2"] = lambda text: len(pysubs2.SSAFile.from_string(text, format_=kind))
    except ImportError as e:
        out["pysubs2"] = f"not installed ({e.name})"
    if kind == "srt":
        try:
            import srt

            out["srt"] = lambda text: len(list(srt.parse(text)))
        except ImportError as e:
            out["srt"] = f"not installed ({e.name})"
    try:
        import webvtt

        def wv(text: str) -> int:
            if kind == "srt":
                with tempfile.NamedTemporaryFile("w", suffix=".srt", delete=False) as fh:
                    fh.write(text)
                return len(webvtt.from_srt(fh.name).captions)
            return len(webvtt.from_buffer(io.StringIO(text)).captions)

        out["webvtt-py"] = wv
    except ImportError as e:
        out["webvtt-py"] = f"not installed ({e.name})"
    return out


def _outcome(parse: Callable[[str], int], text: str) -> str:
    try:
        n = parse(text)
    except TranscriptError as e:
        return f"refused, line {e.line}" if e.line else "refused"
    except Exception as e:  # the libraries' own errors
        msg = str(e).replace("\n", " ")
        has_line = any(w in msg.lower() for w in ("line", "row"))
        return f"refused{' (names a line)' if has_line else ''}: {type(e).__name__}"
    return f"accepted ({n} cues)"


def strictness() -> None:
    for kind, cases in (("srt", MALFORMED_SRT), ("vtt", MALFORMED_VTT)):
        parsers = _parsers(kind)
        print(f"\n## strictness, {kind}\n")
        names = list(parsers)
        print("| input | " + " | ".join(names) + " |")
        print("|---" * (len(names) + 1) + "|")
        for case, text in cases.items():
            cells = [p if isinstance(p, str) else _outcome(p, text) for p in parsers.values()]
            print(f"| {case} | " + " | ".join(cells) + " |")


def _long(kind: str, n: int) -> str:
    blocks = []
    for k in range(n):
        a, b = k * 2.0, k * 2.0 + 1.5
        def stamp(t: float) -> str:
            h, r = divmod(int(t * 1000), 3_600_000)
            m, r = divmod(r, 60_000)
            s, ms = divmod(r, 1000)
            sep = "," if kind == "srt" else "."
            return f"{h:02d}:{m:02d}:{s:02d}{sep}{ms:03d}"
        speaker = "primary" if k % 2 else "robot"
        blocks.append(f"{k + 1}\n{stamp(a)} --> {stamp(b)}\n{speaker}: cue number {k}\n")
    text = "\n".join(blocks)
    return text if kind == "srt" else "WEBVTT\n\n" + text


def speed(n: int, runs: int) -> None:
    for kind in ("srt", "vtt"):
        text = _long(kind, n)
        print(f"\n## speed, {kind}: {n} cues, {len(text) / 1e6:.1f} MB, {runs} runs\n")
        print("| parser | best s | median s | cues/s (best) | time / hands-data's (median) |")
        print("|---|---|---|---|---|")
        base = None
        for name, parse in _parsers(kind).items():
            if isinstance(parse, str):
                print(f"| {name} | {parse} | | | |")
                continue
            times = []
            for _ in range(runs):
                t0 = time.perf_counter()
                got = parse(text)
                times.append(time.perf_counter() - t0)
            assert got == n, (name, got)
            med = statistics.median(times)
            base = base if base is not None else med
            print(f"| {name} | {min(times):.3f} | {med:.3f} | {n / min(times):,.0f} | {med / base:.2f} |")


ADVERSARIAL = {
    "'<v' + 1 MB of blanks": lambda kind: _cue(kind, "<v" + " " * (1 << 20) + "x"),
    "'<a' x 512 K": lambda kind: _cue(kind, "<a" * (1 << 19)),
    "timing padded with 1 MB of blanks": lambda kind: _cue(kind, "hi", pad=" " * (1 << 20)),
}


def _cue(kind: str, body: str, pad: str = "") -> str:
    if kind == "srt":
        return f"1\n00:00:01,000{pad} --> 00:00:02,000\n{body}\n"
    return f"WEBVTT\n\n00:01.000{pad} --> 00:02.000\n{body}\n"


def _timed(parse: Callable[[str], int], text: str, limit_s: float) -> str:
    """Seconds for one parse in a child process (killed after ``limit_s``) and its outcome."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")  # the parsers are closures
    q = ctx.Queue()

    def child() -> None:
        t0 = time.perf_counter()
        outcome = _outcome(parse, text)
        q.put(f"{time.perf_counter() - t0:.3f} s, {outcome.split(':')[0]}")

    proc = ctx.Process(target=child)
    proc.start()
    proc.join(limit_s)
    if proc.is_alive():
        proc.kill()
        proc.join()
        return f"> {limit_s:.0f} s (stopped)"
    return q.get() if not q.empty() else f"died ({proc.exitcode})"


def adversarial(limit_s: float) -> None:
    for kind in ("srt", "vtt"):
        print(f"\n## adversarial lines, {kind}\n")
        parsers = _parsers(kind)
        print("| input | " + " | ".join(parsers) + " |")
        print("|---" * (len(parsers) + 1) + "|")
        for case, make in ADVERSARIAL.items():
            text = make(kind)
            cells = ["-" if isinstance(p, str) else _timed(p, text, limit_s) for p in parsers.values()]
            print(f"| {case} | " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cues", type=int, default=20000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--limit", type=float, default=60.0, help="seconds allowed per adversarial parse")
    args = ap.parse_args()
    strictness()
    speed(args.cues, args.runs)
    adversarial(args.limit)


if __name__ == "__main__":
    main()
