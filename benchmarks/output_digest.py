"""sha256 of every file the toolkit writes for a small synthetic session.

Run it with two installs of hands-data (say, before and after a refactor) on the same
``--work`` folder and compare the lines: every output must be byte-identical.

    python benchmarks/output_digest.py --work /tmp/digest > before.txt
    # ... change the code ...
    python benchmarks/output_digest.py --work /tmp/digest > after.txt
    diff before.txt after.txt

It writes, with the ``hands-data`` beside the running interpreter: a BVH session and an FBX
session (``synth``), their conversions (``convert --mcap``), a 2-shard convert and ``merge``,
``export-mcap`` (into the FBX dataset), a glTF snapshot and a region-of-transfer cloud, and the JSON Schemas.
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

HANDS_DATA = Path(sys.executable).with_name("hands-data")


def run(*args: str | Path) -> None:
    subprocess.run([str(HANDS_DATA), *map(str, args)], check=True, capture_output=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, required=True, help="scratch folder (emptied first)")
    w = ap.parse_args().work
    if w.exists():
        shutil.rmtree(w)
    w.mkdir(parents=True)
    run("synth", w / "bvh", "--pairings", "2", "--activities", "3", "--seed", "5")
    run("synth", w / "fbx", "--pairings", "2", "--activities", "2", "--format", "fbx", "--seed", "6")
    run("convert", w / "bvh", "--out", w / "ds-bvh", "--mcap", "--workers", "2")
    run("convert", w / "fbx", "--out", w / "ds-fbx", "--workers", "1")
    for i in range(2):
        run("convert", w / "bvh", "--out", w / f"s{i}", "--shard", f"{i}/2", "--workers", "1")
    run("merge", w / "s0", w / "s1", "--out", w / "ds-merged")
    run("export-mcap", w / "ds-fbx")
    take = sorted(p.name for p in (w / "bvh").glob("P01-P02/*"))[0]
    run("snapshot", w / "ds-bvh", f"P01-P02_{take}", "--frame", "20", "-o", w / "frame.glb")
    run("snapshot", w / "ds-bvh", "--rot", "-o", w / "rot.ply")
    run("schemas", w / "schemas")
    for p in sorted(w.rglob("*")):
        if p.is_file():
            print(hashlib.sha256(p.read_bytes()).hexdigest(), p.relative_to(w))


if __name__ == "__main__":
    main()
