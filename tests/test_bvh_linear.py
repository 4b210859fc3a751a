"""BVH reader on hostile sizes: header and number patterns in linear time, an early duplicate.

The timing tests assert *scaling ratios* (the CPU time at 1 MB over the CPU time at 128 KB, the
least of a few runs), never a time limit: a linear pattern gives about 8, a quadratic one 64. The
patterns before this check took 5.6-39 s at 16 KB on the blanks and digit cases (ratio 17-23
from 4 KB to 16 KB); the key-with-blanks case was already linear and stays as a guard.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hands_data.errors import BvhParseError
from hands_data.io.bvh import parser as bvh_mod
from hands_data.io.bvh import read_bvh
from hands_data.kinematics.rotations import euler_to_rotmat

HEAD = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 95 0
\tCHANNELS 3 Zrotation Xrotation Yrotation
\tEnd Site
\t{
\t\tOFFSET 0 20 0
\t}
}
MOTION
"""
SMALL_KB, LARGE_KB = 128, 1024
# linear: LARGE/SMALL = 8; quadratic: 64. The bound leaves room for a noisy, shared machine.
MAX_RATIO = 24.0


def _min_times(fns: dict[int, Callable[[], object]], rounds: int = 5) -> dict[int, float]:
    """The least CPU time of ``rounds`` runs of each function, the functions taking turns.

    CPU time of this process, not wall time: the time other processes of a shared machine
    take the core away is not counted (that would weigh on the longer run more often)."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for key, fn in fns.items():
            t0 = time.process_time()
            fn()
            best[key] = min(best[key], time.process_time() - t0)
    return best


def _read_fails(path: Path, pattern: str) -> Callable[[], None]:
    def run() -> None:
        with pytest.raises(BvhParseError, match=pattern):
            read_bvh(path)
    return run


# each case: the MOTION section built around ``n`` adversarial bytes, and the error it gives
CASES = {
    # the ``Frames:`` pattern: a long run of blanks inside the value, then text
    "frames-blanks": (lambda n: f"Frames: 1{' ' * n}x\nFrame Time: 0.04\n0 0 0\n",
                      r"line 12: expected a whole number of frames"),
    # the ``Frame Time:`` pattern: the same inside its value
    "frame-time-blanks": (lambda n: f"Frames: 1\nFrame Time: 0.04{' ' * n}x\n0 0 0\n",
                          r"line 13: expected a positive frame time"),
    # the key itself: blanks between its words, no colon
    "frame-time-key": (lambda n: f"Frames: 1\nFrame{' ' * n}Time 0.04\n0 0 0\n",
                       r"line 13: expected 'Frame Time: <seconds>'"),
    # the number pattern: a frame time of digits (no point) with a stray character at the end
    "frame-time-digits": (lambda n: f"Frames: 1\nFrame Time: {'1' * n}x\n0 0 0\n",
                          r"line 13: expected a positive frame time"),
    # the number pattern on a frame line (the scan that names the bad value)
    "frame-value-digits": (lambda n: f"Frames: 1\nFrame Time: 0.04\n0 0 {'1' * n}x\n",
                           r"line 14.*: expected a number \(value 3 of 3\)"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_header_and_number_patterns_scale_linearly(tmp_path: Path, case: str) -> None:
    build, pattern = CASES[case]
    runs = {}
    for kb in (SMALL_KB, LARGE_KB):
        path = tmp_path / f"{case}-{kb}.bvh"
        path.write_text(HEAD + build(kb * 1024))
        runs[kb] = _read_fails(path, pattern)
    times = _min_times(runs)
    ratio = times[LARGE_KB] / times[SMALL_KB]
    assert ratio < MAX_RATIO, f"{case}: {LARGE_KB} KB took {ratio:.1f}x the time of {SMALL_KB} KB ({times})"


def _chain(n_joints: int, duplicate_at: int) -> str:
    """A chain of ``n_joints`` joints whose joint ``duplicate_at`` repeats the root's name."""
    lines = ["HIERARCHY", "ROOT J0", "{", "OFFSET 0 0 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    for i in range(1, n_joints):
        lines += [f"JOINT {'J0' if i == duplicate_at else f'J{i}'}", "{", "OFFSET 0 1 0",
                  "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * n_joints
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.04", " ".join(["0"] * (3 * n_joints))]
    return "\n".join(lines) + "\n"


class _CountingTokens:
    """Stands in for the reader's token pattern and counts the lines it is asked to split."""

    def __init__(self) -> None:
        self.lines = 0
        self._re = bvh_mod._TOKEN_RE

    def findall(self, text: str) -> list[str]:
        self.lines += 1
        return self._re.findall(text)


def test_duplicate_name_is_reported_where_it_stands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A 32,000-joint chain repeating a name at line 10: the error names line 10 and the
    reader has split only the lines up to it, not the 128,000 lines of the hierarchy."""
    path = tmp_path / "chain.bvh"
    path.write_text(_chain(32_000, duplicate_at=2))
    counter = _CountingTokens()
    monkeypatch.setattr(bvh_mod, "_TOKEN_RE", counter)
    with pytest.raises(BvhParseError, match=r"line 10: expected a unique joint name \('J0' is also at line 2\), "
                                            r"found 'J0'"):
        read_bvh(path)
    assert counter.lines <= 11


def test_duplicate_name_with_namespace(tmp_path: Path) -> None:
    """Names are compared with their namespace: unique with it is unique without it."""
    def namespaced(text: str) -> str:
        return text.replace("JOINT ", "JOINT Dan:").replace("ROOT J0", "ROOT Dan:J0")

    bad = tmp_path / "bad.bvh"
    bad.write_text(namespaced(_chain(4, duplicate_at=3)))
    with pytest.raises(BvhParseError, match=r"line 14: expected a unique joint name \('Dan:J0' is also at line 2\)"):
        read_bvh(bad, unit="m")
    ok = tmp_path / "ok.bvh"
    ok.write_text(namespaced(_chain(4, duplicate_at=-1)))
    m = read_bvh(ok, unit="m")
    assert m.actor == "Dan" and m.joint_names == ("J0", "J1", "J2", "J3")


@pytest.mark.parametrize("sep", [" ", "  ", "\t", " \t "])
def test_separators_give_the_same_values(tmp_path: Path, sep: str) -> None:
    """Single spaces take the fast path; tabs, doubled and trailing blanks the general one:
    the values are the same."""
    rows = [["1.5", "-2.25", "3e1"], ["0.125", "4", "-0.5"]]
    body = "".join(sep.join(r) + sep + "\n" for r in rows)
    path = tmp_path / "sep.bvh"
    path.write_text(HEAD + f"Frames: 2\nFrame Time: 0.04\n{body}")
    m = read_bvh(path, unit="cm")
    expected = euler_to_rotmat([[float(x) for x in r] for r in rows], "ZXY", extrinsic=False)
    assert (m.local_rotations[:, 0] == expected).all()
