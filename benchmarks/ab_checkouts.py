"""A/B benchmark: the same work timed with two installs of hands-data, alternated in one run.

For a change that must be "no slower than before": install the old and the new checkout in
two virtual environments and give their interpreters::

    python benchmarks/ab_checkouts.py --a /old/.venv/bin/python --b .venv/bin/python --repeat 7

The cases use the module names of any side of the package reshapes (``hands_data.take``
before the first, ``discovery`` / ``assembly`` at the root after it, ``pipeline.*`` after the
second). Each case runs in a fresh subprocess of each interpreter in turn (A, B, A, B, ...), so load
on a shared machine falls on both sides alike. Printed per case: CPU seconds (user + system
of the subprocess) and wall seconds, min and median of each side, and the B/A ratio of the
medians. Cases:

* ``bvh``: ``read_bvh`` + ``world_positions`` of a 7,500-frame Captury-69 take (written once
  by side A, in millimetres);
* ``take``: ``assemble_take`` + the Parquet frames of a synthetic two-actor take with audio,
  annotations and transcript (the per-take work of ``convert``);
* ``import``: ``import hands_data`` and first use of ``read_bvh``;
* ``help``: ``hands-data --help``.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SETUP_BVH = """
import sys
import numpy as np
from hands_data.io.bvh import write_bvh
from hands_data.kinematics.rotations import euler_to_rotmat
try:
    from hands_data.domain.motion import Motion
    from hands_data.domain.skeleton_profile import CAPTURY69
except ImportError:  # a checkout from before the second pass (or the first)
    from hands_data.motion import Motion
    try:
        from hands_data.skeleton_profile import CAPTURY69
    except ImportError:
        from hands_data.profile import CAPTURY69
n = 7500
rng = np.random.default_rng(0)
names = CAPTURY69.joint_names
offsets = np.array([j.rest_offset for j in CAPTURY69.joints])
t = np.arange(n)[:, None, None] / 25.0
ang = 20.0 * np.sin(2 * np.pi * rng.uniform(0.2, 1.0, (1, len(names), 3)) * t
                    + rng.uniform(0, 6.28, (1, len(names), 3)))
trans = np.broadcast_to(offsets, (n, len(names), 3)).copy()
m = Motion(joint_names=tuple(names), parents=np.array(CAPTURY69.parent_indices()), offsets=offsets,
           local_rotations=euler_to_rotmat(ang, "ZXY", extrinsic=False), local_translations=trans,
           frame_period_ns=40_000_000)
write_bvh(m, sys.argv[1], unit="mm")
"""

SETUP_TAKE = """
import sys
from hands_data.synth import generate_session
generate_session(sys.argv[1], pairings=1, activities=1, seed=3, workers=1)
"""

CASES = {
    "bvh": """
import sys
from hands_data.io.bvh import read_bvh
read_bvh(sys.argv[1]).world_positions()
""",
    "take": """
import sys, tempfile
from pathlib import Path
try:
    from hands_data.pipeline.assembly import assemble_take
    from hands_data.pipeline.discovery import discover
except ImportError:  # a checkout from before the second pass (or the first)
    try:
        from hands_data.assembly import assemble_take
        from hands_data.discovery import discover
    except ImportError:
        from hands_data.take import assemble_take, discover
from hands_data.export.parquet import write_frames
src = discover(sys.argv[1])[0]
data = assemble_take(src)
with tempfile.TemporaryDirectory() as d:
    for a in data.actors:
        write_frames(data, a, str(Path(d) / f"{a.actor}.parquet"))
""",
    "import": """
import hands_data
hands_data.read_bvh
""",
}


def _run(python: str, code: str | None, arg: str) -> tuple[float, float]:
    """(cpu_s, wall_s) of one subprocess running ``code`` (or ``hands-data --help``)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    cmd = [python, "-c", code, arg] if code is not None else [str(Path(python).with_name("hands-data")), "--help"]
    # in a neutral folder: `python -c` puts the working folder first on sys.path, and a
    # checkout there would be imported by both sides
    subprocess.run(cmd, check=True, capture_output=True, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--a", required=True, help="python of install A (the baseline)")
    ap.add_argument("--b", required=True, help="python of install B (the change)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cases", nargs="+", default=["bvh", "take", "import", "help"],
                    choices=[*CASES, "help"])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bvh = Path(tmp) / "take.bvh"
        session = Path(tmp) / "session"
        if "bvh" in args.cases:
            subprocess.run([args.a, "-c", SETUP_BVH, str(bvh)], check=True, cwd=tmp)
        if "take" in args.cases:
            subprocess.run([args.a, "-c", SETUP_TAKE, str(session)], check=True, cwd=tmp)
        inputs = {"bvh": str(bvh), "take": str(session), "import": "", "help": ""}
        print(f"{'case':8s} {'side':4s} {'cpu min':>8s} {'cpu med':>8s} {'wall min':>8s} {'wall med':>8s}")
        for case in args.cases:
            code = CASES.get(case)
            res: dict[str, list[tuple[float, float]]] = {"A": [], "B": []}
            for _ in range(args.repeat):
                for side, py in (("A", args.a), ("B", args.b)):
                    res[side].append(_run(py, code, inputs[case]))
            med = {}
            for side in ("A", "B"):
                cpu = [c for c, _ in res[side]]
                wall = [w for _, w in res[side]]
                med[side] = (statistics.median(cpu), statistics.median(wall))
                print(f"{case:8s} {side:4s} {min(cpu):8.3f} {med[side][0]:8.3f} {min(wall):8.3f} {med[side][1]:8.3f}")
            print(f"{case:8s} B/A  cpu {med['B'][0] / med['A'][0]:.3f}  wall {med['B'][1] / med['A'][1]:.3f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
