"""How long a hostile file the user names takes to be refused: a 1 MB model config (YAML and
JSON) and a 1 MB index file of an export folder.

Each hostile file is at most 1 MiB (the config limit; an index may be 16 MiB, these are 1 MiB).
Every one must be refused with a ``HandsDataError``; the time is the best of ``--runs`` in this
process, printed beside the peer run side by side in the same process: reading a valid file of
the same kind (the paper config as JSON; an index of 48 takes), and the ratio of the two. The
budget is a second per file.

    python benchmarks/bench_hostile_inputs.py [--runs 3] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hands_data.errors import HandsDataError  # noqa: E402
from hands_data.models.config import MAX_CONFIG_BYTES, config_json, load_config, preset  # noqa: E402
from hands_data.pipeline.discovery import discover  # noqa: E402

BUDGET_S = 1.0
MB = MAX_CONFIG_BYTES


def hostile_configs() -> dict[str, str]:
    """1 MiB texts of model configs that must be refused (each case a way a parser or an error
    message could take long: long lists, many keys, deep nesting, long numbers and strings)."""
    bomb = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        bomb.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    return {
        "alias-bomb.yaml": "\n".join(bomb) + "\n",
        "flow-list.yaml": ("svae: {lc: {mlp: [" + "1, " * MB)[: MB - 12] + "1]}}\n",
        "block-list.yaml": "svae:\n  lc:\n    mlp:\n" + "    - 1\n" * ((MB - 40) // 8),
        "keys.yaml": "".join(f"k{i}: 1\n" for i in range(MB // 12)),
        "nesting.yaml": "a: " + "[" * (MB - 10),
        "keys.json": json.dumps({"svae": {f"k{i}": [1] for i in range(MB // 16)}}),
        "bad-widths.json": json.dumps({"svae": {"lc": {"mlp": [-1] * (MB // 5)}}}),
        "nesting.json": "[" * MB,
        "digits.json": '{"common": {"seed": ' + "9" * (MB - 40) + "}}",
        "long-key.json": json.dumps({"x" * (MB - 20): 1}),
        "long-string.json": json.dumps({"svae": {"blend": "y" * (MB - 40)}}),
    }


_COLUMNS = ("take_id,pair,primary_participant,robot_participant,activity_id,primary_motion,robot_motion,"
            "audio,annotations,holder,transcript")


def hostile_indexes() -> dict[str, str]:
    """1 MiB index files that must be refused."""
    row = "t{i},p1,A,B,neutral,../../etc/passwd{i}.bvh,r.bvh,,,,\n"
    rows, i = [_COLUMNS + "\n"], 0
    while sum(map(len, rows)) < MB - 100:
        rows.append(row.format(i=i))
        i += 1
    return {
        "index.json (nesting)": "[" * MB,
        "index.json (digits)": '[{"take_id": ' + "9" * (MB - 40) + "}]",
        "index.json (rows)": json.dumps([{"take_id": f"t{i}", "pair": 1} for i in range(MB // 36)]),
        "index.csv (one line)": _COLUMNS + "\n" + "x" * (MB - len(_COLUMNS) - 2) + "\n",
        "index.csv (paths out)": "".join(rows),
    }


def valid_index(n: int = 48) -> str:
    from hands_data.domain.records import ACTIVITIES

    acts = [a.activity_id for a in ACTIVITIES]
    lines = [_COLUMNS]
    lines += [f"t{i},p{i // 12},A{i // 12},B{i // 12},{acts[i % 12]},t{i}/primary.bvh,t{i}/robot.bvh,,,,"
              for i in range(n)]
    return "\n".join(lines) + "\n"


def best(fn: Callable[[], object], runs: int, *, refused: bool) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        try:
            fn()
        except HandsDataError:
            if not refused:
                raise
        else:
            if refused:
                raise SystemExit("a hostile file was accepted")
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--work", type=Path, default=None, help="Scratch folder (default: a temporary one).")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        paper = work / "paper.json"
        paper.write_text(config_json(preset("paper")) + "\n")
        peer = best(lambda: load_config(paper), args.runs, refused=False)
        print(f"peer: the paper config ({paper.stat().st_size} B) read in {peer * 1e3:.2f} ms")
        worst = 0.0
        print(f"{'config':<22} {'bytes':>9} {'refused in':>11} {'/ peer':>8}  error")
        for name, text in hostile_configs().items():
            p = work / name
            p.write_text(text)
            dt = best(lambda p=p: load_config(p), args.runs, refused=True)
            worst = max(worst, dt)
            try:
                load_config(p)
            except HandsDataError as e:
                msg = str(e).replace(str(p), name)
            print(f"{name:<22} {p.stat().st_size:>9} {dt * 1e3:>8.1f} ms {dt / peer:>7.1f}x  {msg[:70]}")
        src = work / "valid"
        src.mkdir(exist_ok=True)
        (src / "index.csv").write_text(valid_index())
        for i in range(48):
            (src / f"t{i}").mkdir(exist_ok=True)
            (src / f"t{i}" / "primary.bvh").write_text("")
            (src / f"t{i}" / "robot.bvh").write_text("")
        ipeer = best(lambda: discover(src), args.runs, refused=False)
        print(f"peer: a valid index of 48 takes ({(src / 'index.csv').stat().st_size} B) read in {ipeer * 1e3:.2f} ms")
        print(f"{'index':<22} {'bytes':>9} {'refused in':>11} {'/ peer':>8}  error")
        for k, (name, text) in enumerate(hostile_indexes().items()):
            folder = work / f"index-{k}"
            folder.mkdir(exist_ok=True)
            p = folder / name.split(" ")[0]
            p.write_text(text)
            dt = best(lambda folder=folder: discover(folder), args.runs, refused=True)
            worst = max(worst, dt)
            try:
                discover(folder)
            except HandsDataError as e:
                msg = str(e).replace(str(folder), "SRC")
            print(f"{name:<22} {p.stat().st_size:>9} {dt * 1e3:>8.1f} ms {dt / ipeer:>7.1f}x  {msg[:70]}")
        verdict = "within" if worst < BUDGET_S else "OVER"
        print(f"slowest refusal {worst * 1e3:.1f} ms: {verdict} the {BUDGET_S:g} s budget "
              f"({worst / BUDGET_S:.3f} of it)")


if __name__ == "__main__":
    main()
