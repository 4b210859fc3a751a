"""Crash-safe, concurrent-safe convert (issue 15) and the stat shortcut of a re-run (issue 13).

One writer per dataset (a lock naming its holder; a dead holder's lock taken over); a run
killed at any moment resumes with a plain re-run that equals a clean run byte for byte; a
failed take keeps its earlier outputs; workers exit when the main process dies; ``verify``
names every changed file; no symbolic link inside the output is followed; errors writing the
output are ``HandsDataError``s.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data.cli import commands  # noqa: F401
from hands_data.cli.app import app
from hands_data.errors import (
    DatasetIntegrityError,
    DatasetLockedError,
    ExportError,
    OutputExistsError,
    OutputLinkError,
)
from hands_data.pipeline.conversion import convert, merge
from hands_data.store.dataset import open_dataset
from hands_data.store.integrity import verify_dataset

from .factories import write_export

pytestmark = pytest.mark.slow

TAKES = {"P01-P02": ["mount-mic", "hammer-nail"], "P02-P01": ["neutral"], "P03-P04": ["clean-window"]}
REPO = Path(__file__).resolve().parents[1]
OLD = 1_600_000_000  # a fixed mtime (s) long past: sources are old enough for the shortcut


def _age(root: Path, when: int = OLD) -> None:
    """Give every file below ``root`` the mtime ``when`` (old enough for the stat shortcut)."""
    for p in root.rglob("*"):
        if p.is_file():
            os.utime(p, (when, when))


def _tree(root: Path) -> dict[str, bytes]:
    """Every file of a dataset folder but the writer's private state folder."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.relative_to(root).parts[0] != ".hands-data"}


def _tree_takes(root: Path) -> list[str]:
    return [e["take"]["take_id"] for e in json.loads((root / "dataset.json").read_text())["takes"]]


def _leftovers(root: Path) -> list[str]:
    """Temporaries anywhere, and anything in the state folder but the lock and the stat cache."""
    bad = [p.relative_to(root).as_posix() for p in root.rglob("*.tmp")]
    state = root / ".hands-data"
    if state.is_dir():
        bad += [f".hands-data/{p.name}" for p in state.iterdir() if p.name not in ("lock", "stat-cache.json")]
    return sorted(bad)


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("export")
    write_export(root, TAKES)
    _age(root)
    return root


@pytest.fixture()
def src(export: Path, tmp_path: Path) -> Path:
    s = tmp_path / "src"
    shutil.copytree(export, s)
    _age(s)
    return s


# ---------------------------------------------------------------------------------------------
# a real convert in another process, slowed down per take so that it can be killed mid-way
# ---------------------------------------------------------------------------------------------
_SLOW_CONVERT = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {repo!r})
    import hands_data.pipeline.assembly as assembly
    import hands_data.export.parquet as parquet
    from hands_data.pipeline.conversion import convert

    delay = float(sys.argv[3])
    real_assemble, real_write = assembly.assemble_take, parquet.write_table

    def slow_assemble(source, **kw):
        time.sleep(delay)
        return real_assemble(source, **kw)

    def slow_write(table, path, **kw):
        if path.endswith("takes.parquet"):
            time.sleep(3 * delay)  # the manifest step: a moment to kill it in
        return real_write(table, path, **kw)

    assembly.assemble_take, parquet.write_table = slow_assemble, slow_write
    report = convert(sys.argv[1], sys.argv[2], workers=int(sys.argv[4]))
    print("converted", len(report.converted), "skipped", len(report.skipped), flush=True)
""")


def _start_convert(src: Path, out: Path, tmp: Path, *, delay: float = 0.5, workers: int = 1) -> subprocess.Popen[bytes]:
    script = tmp / "slow_convert.py"
    script.write_text(_SLOW_CONVERT.format(repo=str(REPO)))
    return subprocess.Popen(
        [sys.executable, str(script), str(src), str(out), str(delay), str(workers)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )


def _journal_lines(out: Path) -> int:
    try:
        return (out / ".hands-data/journal.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def _wait(cond, proc: subprocess.Popen[bytes], what: str, limit_s: float = 60.0) -> None:
    """Poll ``cond()`` until true; fail (with the process's stderr) if the process ends first."""
    end = time.monotonic() + limit_s
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"the convert ended before {what}: {proc.stderr.read().decode()[-2000:]}")
        if time.monotonic() > end:
            raise AssertionError(f"{what} did not happen")
        time.sleep(0.01)


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


MOMENTS = {
    # the lock taken, nothing written yet
    "locked": lambda out: (out / ".hands-data/holder.json").is_file() and _journal_lines(out) >= 1,
    # one take done (header + 1 line), the next being read
    "one_take_done": lambda out: _journal_lines(out) >= 2,
    # three of four done
    "three_done": lambda out: _journal_lines(out) >= 4,
    # every take done: killed in the manifest step
    "manifest_step": lambda out: _journal_lines(out) >= 5,
}


@pytest.mark.parametrize(("moment", "workers"), [
    ("locked", 1), ("one_take_done", 1), ("three_done", 1), ("manifest_step", 1),
    ("one_take_done", 2), ("three_done", 2),  # worker processes killed with the group
])
def test_kill_9_then_a_plain_rerun_equals_a_clean_run(src: Path, tmp_path: Path, moment: str, workers: int) -> None:
    clean = tmp_path / "clean"
    assert convert(src, clean, workers=1).ok
    out = tmp_path / "out"
    proc = _start_convert(src, out, tmp_path, workers=workers)
    _wait(lambda: MOMENTS[moment](out), proc, moment)
    _kill_group(proc)
    assert not (out / "dataset.json").exists()  # killed before the end: no manifest yet
    report = convert(src, out, workers=1)  # a plain re-run: no force
    assert report.ok and report.took_over is not None and report.took_over["pid"] == proc.pid
    assert sorted(report.converted + report.skipped) == sorted(_tree_takes(clean))
    assert set(report.resumed) <= set(report.skipped)  # the takes done before the kill are kept
    if moment != "locked":
        assert report.resumed
    assert _tree(out) == _tree(clean)
    assert _leftovers(out) == []
    assert verify_dataset(out) == []


def test_kill_9_during_a_rerun_keeps_what_was_done(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    for rel in ("P01-P02/mount-mic/robot.bvh", "P03-P04/clean-window/primary.bvh"):
        _edit(src, rel)  # new bytes, same motion
    proc = _start_convert(src, out, tmp_path)
    _wait(lambda: _journal_lines(out) >= 2, proc, "one re-converted take")
    _kill_group(proc)
    report = convert(src, out, workers=1)
    assert report.ok and len(report.resumed) == 1 and len(report.converted) == 1
    clean = tmp_path / "clean"
    assert convert(src, clean, workers=1).ok
    assert _tree(out) == _tree(clean) and _leftovers(out) == []


def test_temporaries_of_a_killed_run_are_removed(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    stray = out / "frames/.part-P01-P02_mount-mic.robot.parquet.ab12cd34.tmp"
    stray.write_bytes(b"half a file")
    report = convert(src, out, workers=1)
    assert report.temporaries_removed == 1 and not stray.exists()


def test_workers_exit_when_the_main_process_dies(src: Path, tmp_path: Path) -> None:
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc to find the worker processes")
    out = tmp_path / "out"
    proc = _start_convert(src, out, tmp_path, delay=2.0, workers=2)

    def children() -> list[int]:
        kids = []
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                if int(fields[1]) == proc.pid and fields[0] != "Z":
                    kids.append(int(d.name))
        return kids

    _wait(lambda: len(children()) >= 2, proc, "two worker processes")
    kids = children()
    os.kill(proc.pid, signal.SIGKILL)  # the main process only
    proc.wait()

    def alive(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        return state != "Z"

    end = time.monotonic() + 30  # they were blocked for over 100 s before (issue 15, item 3)
    while any(alive(k) for k in kids) and time.monotonic() < end:
        time.sleep(0.1)
    assert not [k for k in kids if alive(k)]
    assert convert(src, out, workers=1).ok  # and the folder resumes


# ---------------------------------------------------------------------------------------------
# one writer at a time
# ---------------------------------------------------------------------------------------------
_HOLD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {repo!r})
    from hands_data.store.locking import writer_lock
    with writer_lock(sys.argv[1], "convert"):
        print("locked", flush=True)
        time.sleep(120)
""")


def _hold_lock(out: Path, tmp: Path) -> subprocess.Popen[bytes]:
    script = tmp / "hold.py"
    script.write_text(_HOLD.format(repo=str(REPO)))
    proc = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    assert proc.stdout is not None and proc.stdout.readline() == b"locked\n", proc.stderr.read()
    return proc


def test_a_second_writer_is_refused_naming_the_holder(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    before = _tree(out)
    proc = _hold_lock(out, tmp_path)
    try:
        with pytest.raises(DatasetLockedError) as ei:
            convert(src, out, workers=1, force=True)
        h = ei.value.holder
        assert h["pid"] == proc.pid and h["host"] == socket.gethostname() and h["operation"] == "convert"
        assert "hold.py" in h["command"] and h["started"]
        msg = str(ei.value)
        assert f"pid {proc.pid} on {socket.gethostname()}" in msg and "since" in msg
        res = CliRunner().invoke(app, ["convert", str(src), "--out", str(out), "-j", "1"])
        assert res.exit_code == 2 and f"pid {proc.pid}" in res.output and "Traceback" not in res.output
        with pytest.raises(DatasetLockedError):  # a dataset being written is not verified
            open_dataset(out, verify=True)
        res = CliRunner().invoke(app, ["verify", str(out)])
        assert res.exit_code == 2 and f"pid {proc.pid}" in res.output
    finally:
        _kill_group(proc)
    assert _tree(out) == before  # the refused writers changed nothing


def test_merge_takes_the_same_lock(src: Path, tmp_path: Path) -> None:
    shards = [tmp_path / f"s{i}" for i in range(2)]
    for i, d in enumerate(shards):
        assert convert(src, d, workers=1, shard=(i, 2)).ok
    merged = tmp_path / "merged"
    proc = _hold_lock(merged, tmp_path)
    try:
        with pytest.raises(DatasetLockedError, match=f"pid {proc.pid}"):
            merge(shards, merged)
    finally:
        _kill_group(proc)
    merge(shards, merged)
    assert verify_dataset(merged) == []


def test_a_merged_dataset_is_rerun_without_hashing(src: Path, tmp_path: Path) -> None:
    """merge records the copied outputs' and the shards' sources' stats: a convert of the
    same sources into the merged dataset then hashes nothing."""
    shards = [tmp_path / f"s{i}" for i in range(2)]
    for i, d in enumerate(shards):
        assert convert(src, d, workers=1, shard=(i, 2)).ok
    merged = tmp_path / "merged"
    merge(shards, merged)
    report = convert(src, merged, workers=1)
    assert report.converted == [] and sorted(report.unchanged_by_stat) == sorted(report.skipped)
    assert len(report.skipped) == 4


def test_two_concurrent_converts_one_refused_the_dataset_intact(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _start_convert(src, out, tmp_path, delay=0.5)
    _wait(lambda: _journal_lines(out) >= 1, proc, "the first convert starting")
    with pytest.raises(DatasetLockedError, match=f"pid {proc.pid}"):
        convert(src, out, workers=1, force=True)  # what the 'not empty' error used to suggest
    assert proc.wait(timeout=120) == 0, proc.stderr.read()
    assert verify_dataset(out) == []
    clean = tmp_path / "clean"
    convert(src, clean, workers=1)
    assert _tree(out) == _tree(clean)


def test_the_lock_of_a_dead_writer_is_taken_over(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _hold_lock(out, tmp_path)
    _kill_group(proc)  # dies holding the lock: its holder record stays behind
    assert json.loads((out / ".hands-data/holder.json").read_text())["pid"] == proc.pid
    report = convert(src, out, workers=1)
    assert report.ok and report.took_over is not None and report.took_over["pid"] == proc.pid
    assert not (out / ".hands-data/holder.json").exists()  # released at the end


# ---------------------------------------------------------------------------------------------
# a failed take keeps its earlier outputs; nothing unlisted under frames/
# ---------------------------------------------------------------------------------------------
def _edit(src: Path, rel: str) -> None:
    p = src / rel
    p.write_text(p.read_text() + "\n")
    os.utime(p, (OLD + 50, OLD + 50))


def test_a_full_disk_during_a_rerun_keeps_the_old_take(src: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The disk is full (ENOSPC from the frames writer) while a changed take is re-converted."""
    import hands_data.pipeline.conversion as conversion

    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    before = _tree(out)
    _edit(src, "P02-P01/neutral/robot.bvh")
    real = conversion._write_frames

    def full(data, actor, path):
        if data.take.take_id == "P02-P01_neutral" and actor.actor == "robot":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(data, actor, path)

    monkeypatch.setattr(conversion, "_write_frames", full)
    report = convert(src, out, workers=1)
    (f,) = report.failed
    assert f.take_id == "P02-P01_neutral" and "No space left on device" in f.error and f.previous_kept
    frames = [k for k in before if "P02-P01_neutral" in k]
    assert frames and all(_tree(out)[k] == before[k] for k in frames)  # both actors' old files
    assert "P02-P01_neutral" in open_dataset(out, verify=True).take_ids
    assert verify_dataset(out) == [] and _leftovers(out) == []
    res = CliRunner().invoke(app, ["convert", str(src), "--out", str(out), "-j", "1"])
    assert res.exit_code == 1 and "its earlier outputs are kept" in res.output
    monkeypatch.setattr(conversion, "_write_frames", real)
    again = convert(src, out, workers=1)  # space again: the changed take is converted
    assert again.ok and again.converted == ["P02-P01_neutral"]


def test_a_full_tmpfs_during_a_rerun_keeps_the_old_take(export: Path, tmp_path: Path) -> None:
    """The same on a real full file system: a small tmpfs (needs the right to mount one)."""
    mnt = tmp_path / "tmpfs"
    mnt.mkdir()
    try:
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=32m", "tmpfs", str(mnt)],
                           capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        pytest.skip(f"cannot mount a tmpfs here ({e}); the ENOSPC test covers the same path")
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()}); the ENOSPC test covers the same path")
    try:
        src = tmp_path / "src"
        write_export(src, {"P01-P02": ["mount-mic"], "P02-P01": ["neutral"]}, n_frames=1500)
        _age(src)
        out = mnt / "out"
        assert convert(src, out, workers=1).ok
        before = _tree(out)
        _edit(src, "P02-P01/neutral/robot.bvh")
        free = os.statvfs(mnt).f_bavail * os.statvfs(mnt).f_frsize
        frame_file = max(len(v) for k, v in before.items() if k.startswith("frames/"))
        left = frame_file // 3  # room for the small files, not for a frames file
        with open(mnt / "filler", "wb") as fh:
            fh.write(b"\0" * max(0, free - left))
        report = convert(src, out, workers=1)
        (f,) = report.failed
        assert f.take_id == "P02-P01_neutral" and f.previous_kept, f
        assert "No space left on device" in f.error or "ENOSPC" in f.error or "space" in f.error
        now = _tree(out)
        assert all(now[k] == v for k, v in before.items() if k.startswith("frames/"))
        assert verify_dataset(out) == [] and not list(out.rglob("*.tmp"))
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True, timeout=30)


def test_a_new_take_that_fails_leaves_no_frames_file(src: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import hands_data.pipeline.conversion as conversion

    real = conversion._write_frames

    def second_fails(data, actor, path):
        if data.take.take_id == "P03-P04_clean-window" and actor.actor == "robot":
            time.sleep(0.2)  # the primary's file is written by then
            raise OSError(errno.EIO, "Input/output error", str(path))
        return real(data, actor, path)

    monkeypatch.setattr(conversion, "_write_frames", second_fails)
    out = tmp_path / "out"
    report = convert(src, out, workers=1)
    assert [f.take_id for f in report.failed] == ["P03-P04_clean-window"] and not report.failed[0].previous_kept
    on_disk = sorted(p.relative_to(out).as_posix() for p in (out / "frames").rglob("*") if p.is_file())
    listed = sorted(o.path for e in report.manifest.takes for o in e.outputs)
    assert on_disk == listed and not any("P03-P04" in p for p in on_disk)


def test_unlisted_frames_files_are_removed(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    orphan = out / "frames/part-P09-P10_x.robot.parquet"
    orphan.write_bytes(b"PAR1")
    old_layout = out / "frames/pair=P01-P02/part-P01-P02_x.robot.parquet"  # schema 1.0's folders
    old_layout.parent.mkdir()
    old_layout.write_bytes(b"PAR1")
    mine = out / "frames/notes.txt"  # not a name hands-data writes: left alone
    mine.write_text("mine")
    problems = verify_dataset(out)
    assert ("frames/part-P09-P10_x.robot.parquet", "not listed in the manifest") in problems
    assert ("frames/pair=P01-P02/part-P01-P02_x.robot.parquet", "not listed in the manifest") in problems
    convert(src, out, workers=1)
    assert not orphan.exists() and mine.read_text() == "mine"
    assert not old_layout.parent.exists()  # emptied, so removed


def test_an_exported_mcap_log_is_the_users(src: Path, tmp_path: Path) -> None:
    """export-mcap writes mcap/<take>.mcap after the conversion, unlisted: a re-run keeps it
    and verify does not call it a problem. A log that convert --mcap wrote (listed) and a
    re-conversion without --mcap no longer lists is removed like any stale output."""
    from hands_data.export.from_dataset import export_dataset_mcap

    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    assert export_dataset_mcap(out, ["P01-P02_mount-mic"], audio=False).ok
    log = out / "mcap/P01-P02_mount-mic.mcap"
    before = log.read_bytes()
    assert verify_dataset(out) == []
    assert convert(src, out, workers=1).ok and convert(src, out, workers=1, verify=True).ok
    assert log.read_bytes() == before and verify_dataset(out) == []
    assert convert(src, out, workers=1, mcap=True).ok  # now convert's own, listed
    bvh = src / "P02-P01/neutral/robot.bvh"
    bvh.write_bytes(bvh.read_bytes().replace(b"0.04", b"0.0400", 1))  # the take changes
    report = convert(src, out, workers=1)
    assert report.converted == ["P02-P01_neutral"]
    assert not (out / "mcap/P02-P01_neutral.mcap").exists()  # stale, and convert's: removed
    assert (out / "mcap/P01-P02_mount-mic.mcap").exists() and verify_dataset(out) == []


# ---------------------------------------------------------------------------------------------
# integrity: verify, open_dataset(verify=True), re-runs look past the size
# ---------------------------------------------------------------------------------------------
def _corrupt_same_size(p: Path, *, keep_mtime: bool) -> None:
    st = p.stat()
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    if keep_mtime:
        os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert p.stat().st_size == st.st_size


@pytest.mark.parametrize("keep_mtime", [False, True])
def test_an_output_changed_in_place_is_named_and_reconverted(src: Path, tmp_path: Path, keep_mtime: bool) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    rel = "frames/part-P01-P02_hammer-nail.primary.parquet"
    good = (out / rel).read_bytes()
    _corrupt_same_size(out / rel, keep_mtime=keep_mtime)
    ((path, what),) = verify_dataset(out)
    assert path == rel and "sha256" in what and "same size" in what
    with pytest.raises(DatasetIntegrityError, match=r"part-P01-P02_hammer-nail\.primary\.parquet: sha256") as ei:
        open_dataset(out, verify=True)
    assert ei.value.problems == ((rel, what),)
    open_dataset(out)  # without verify it opens (and would read what is there)
    res = CliRunner().invoke(app, ["verify", str(out)])
    assert res.exit_code == 1 and "part-P01-P02_hammer-nail.primary.parquet" in res.output
    report = convert(src, out, workers=1)  # the size is the same; the re-run notices anyway
    assert report.converted == ["P01-P02_hammer-nail"] and (out / rel).read_bytes() == good
    assert verify_dataset(out) == []
    res = CliRunner().invoke(app, ["verify", str(out)])
    assert res.exit_code == 0 and "0 problems" in res.output


def test_verify_names_missing_linked_and_temporary_files(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    (out / "handovers.parquet").unlink()
    sk = next((out / "skeletons").glob("*.json"))
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_bytes(sk.read_bytes())
    sk.unlink()
    sk.symlink_to(elsewhere)
    (out / ".takes.parquet.abcd1234.tmp").write_bytes(b"x")
    problems = dict(verify_dataset(out))
    assert problems["handovers.parquet"] == "missing"
    assert problems[f"skeletons/{sk.name}"].startswith("is a symbolic link")
    assert problems[".takes.parquet.abcd1234.tmp"] == "temporary file of an unfinished write"


# ---------------------------------------------------------------------------------------------
# issue 13: the stat shortcut of a re-run, documented, and --verify
# ---------------------------------------------------------------------------------------------
def test_a_source_changed_with_size_and_mtime_kept_is_caught_by_verify_only(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    m = json.loads((out / "dataset.json").read_text())
    assert all(set(s) == {"path", "sha256", "size"} for e in m["takes"] for s in e["sources"])
    cache = json.loads((out / ".hands-data/stat-cache.json").read_text())
    assert cache["sources"] and all(v[1] == OLD * 10**9 for v in cache["sources"].values())
    assert set(cache["sources"]) == {s["path"] for e in m["takes"] for s in e["sources"]}
    bvh = src / "P02-P01/neutral/robot.bvh"
    text = bvh.read_text()
    i = text.index("MOTION") + 200  # a digit in the first frame
    j = next(k for k in range(i, len(text)) if text[k] in "12345678")
    bvh.write_text(text[:j] + str(int(text[j]) + 1) + text[j + 1:])  # same size
    os.utime(bvh, (OLD, OLD))  # and the mtime put back
    plain = convert(src, out, workers=1)
    assert plain.converted == [] and sorted(plain.unchanged_by_stat) == sorted(plain.skipped)
    assert len(plain.unchanged_by_stat) == 4  # the shortcut it took, named in the report
    res = CliRunner().invoke(app, ["convert", str(src), "--out", str(out), "-j", "1"])
    assert "4 unchanged by size and mtime, not hashed (--verify hashes them)" in res.output
    checked = convert(src, out, workers=1, verify=True)
    assert checked.converted == ["P02-P01_neutral"] and checked.unchanged_by_stat == []
    assert len(checked.skipped) == 3


def test_a_source_edited_in_place_with_the_same_size_is_caught(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    bvh = src / "P01-P02/mount-mic/primary.bvh"
    data = bytearray(bvh.read_bytes())
    k = data.rindex(b"1")
    data[k:k + 1] = b"2"
    bvh.write_bytes(bytes(data))  # same size; a normal edit moves the mtime
    report = convert(src, out, workers=1)
    assert report.converted == ["P01-P02_mount-mic"] and len(report.skipped) == 3


def test_a_recent_source_is_hashed_next_time_and_the_manifest_stays_the_same(src: Path, tmp_path: Path) -> None:
    """A source modified just before it was hashed is "racy" (a write in the same timestamp
    tick would keep its mtime): its stat is not recorded, the next run hashes it again. The
    stats are in the writer's stat cache only, so dataset.json does not depend on when the
    run happened or on the sources' times."""
    now = time.time()
    bvh = src / "P03-P04/clean-window/robot.bvh"
    os.utime(bvh, (now, now))
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    m = json.loads((out / "dataset.json").read_text())
    listed = {s["path"] for e in m["takes"] for s in e["sources"]}
    cache = json.loads((out / ".hands-data/stat-cache.json").read_text())
    assert set(cache["sources"]) == listed - {"P03-P04/clean-window/robot.bvh"}
    again = convert(src, out, workers=1)
    assert "P03-P04_clean-window" not in again.unchanged_by_stat and len(again.unchanged_by_stat) == 3
    time.sleep(2.1)  # the same sources converted when they are no longer recent:
    later = tmp_path / "later"
    assert convert(src, later, workers=1).ok
    assert set(json.loads((later / ".hands-data/stat-cache.json").read_text())["sources"]) == listed
    assert (later / "dataset.json").read_bytes() == (out / "dataset.json").read_bytes()
    _age(src, OLD - 86_400)  # the sources' times changed (a copy, say): the same dataset.json
    assert convert(src, tmp_path / "retimed", workers=1).ok
    assert (tmp_path / "retimed" / "dataset.json").read_bytes() == (out / "dataset.json").read_bytes()


def test_without_a_stat_cache_every_source_is_hashed(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    (out / ".hands-data/stat-cache.json").unlink()  # a copy of a dataset without its state
    again = convert(src, out, workers=1)
    assert again.unchanged_by_stat == [] and len(again.skipped) == 4
    assert len(convert(src, out, workers=1).unchanged_by_stat) == 4


def test_a_noop_rerun_imports_no_scipy_pandas_or_pyarrow(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    code = textwrap.dedent(f"""
        import sys
        sys.argv = ["hands-data", "convert", {str(src)!r}, "--out", {str(out)!r}, "-j", "2"]
        from hands_data.cli.main import main
        try:
            main()
        except SystemExit as e:
            assert e.code in (0, None), e.code
        print(sorted({{m.split(".")[0] for m in sys.modules}} & {{"scipy", "pandas", "pyarrow"}}))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]", r.stdout
    assert "0 converted, 4 unchanged" in r.stderr


def test_rotations_column_is_local_xyzw(export: Path, tmp_path: Path) -> None:
    """The frames' rotations column read directly: local unit quaternions, x y z w, against
    scipy's conversion of the motion's rotation matrices (an independent implementation)."""
    from scipy.spatial.transform import Rotation

    from tests.factories import captury_motion

    out = tmp_path / "out"
    convert(export, out, workers=1)
    table = pq.read_table(out / "frames/part-P01-P02_mount-mic.primary.parquet",
                          columns=["rotations"])
    got = table.column("rotations").combine_chunks().values.to_numpy().reshape(40, 69, 4)
    m = captury_motion(40, seed=1)  # what write_export wrote for the first take's primary
    want = Rotation.from_matrix(m.local_rotations.reshape(-1, 3, 3)).as_quat().reshape(40, 69, 4)
    sign = np.sign(np.sum(got * want, axis=-1, keepdims=True))  # q and -q are one rotation
    np.testing.assert_allclose(got, want * sign, atol=2e-5)  # float32 + printed precision


# ---------------------------------------------------------------------------------------------
# links inside the output (links out of the source folder: test_hostile_inputs.py)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("linked", ["frames", "frames/pair=P01-P02", "skeletons", ".hands-data"])
def test_a_symlinked_subfolder_of_out_is_refused(src: Path, tmp_path: Path, linked: str) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    elsewhere = tmp_path / "elsewhere"
    if linked == "frames/pair=P01-P02":  # a 1.0 dataset's pair folder, linked elsewhere
        elsewhere.mkdir()
        for p in (out / "frames").glob("part-P01-P02_*"):
            shutil.copy(p, elsewhere / p.name)
    else:
        shutil.move(out / linked, elsewhere)
    (out / linked).symlink_to(elsewhere, target_is_directory=True)
    (elsewhere / "keep.txt").write_text("mine")
    before = {p.relative_to(elsewhere).as_posix(): p.read_bytes() for p in elsewhere.rglob("*") if p.is_file()}
    for rel in ("P01-P02/mount-mic/robot.bvh", "P02-P01/neutral/robot.bvh"):
        _edit(src, rel)  # a re-run would rewrite and delete in there
    with pytest.raises(OutputLinkError, match=f"{linked}: is a symbolic link"):
        convert(src, out, workers=1)
    with pytest.raises(OutputLinkError):
        convert(src, out, workers=1, force=True)
    after = {p.relative_to(elsewhere).as_posix(): p.read_bytes() for p in elsewhere.rglob("*") if p.is_file()}
    assert after == before


def test_export_mcap_takes_the_lock_and_follows_no_link(src: Path, tmp_path: Path) -> None:
    from hands_data.export.from_dataset import export_dataset_mcap

    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    proc = _hold_lock(out, tmp_path)
    try:
        with pytest.raises(DatasetLockedError, match=f"pid {proc.pid}"):
            export_dataset_mcap(out, ["P01-P02_mount-mic"], audio=False)
    finally:
        _kill_group(proc)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "mcap").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(OutputLinkError, match="mcap: is a symbolic link"):
        export_dataset_mcap(out, ["P01-P02_mount-mic"], audio=False)
    assert list(elsewhere.iterdir()) == []


def test_a_manifest_naming_a_file_elsewhere_is_refused(src: Path, tmp_path: Path) -> None:
    """A writer replaces and removes the files its manifest lists: a dataset.json that lists a
    file outside the writer's places (edited by hand, say) is refused, nothing is deleted."""
    from hands_data.errors import DatasetError

    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    mine = out / "splits/mine/split.json"
    mine.parent.mkdir(parents=True)
    mine.write_text("the user's")
    m = json.loads((out / "dataset.json").read_text())
    m["skeletons"].append({"path": "splits/mine/split.json", "sha256": "0" * 64, "size": 1})
    (out / "dataset.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=r"lists 'splits/mine/split.json' as a skeleton"):
        convert(src, out, workers=1)
    with pytest.raises(DatasetError, match="as a skeleton"):
        open_dataset(out)
    assert mine.read_text() == "the user's"


def test_temporaries_outside_the_writers_places_are_the_users(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    mine = out / "notes/.draft.ab12cd34.tmp"  # a name like atomic_path's, in a folder of the user's
    mine.parent.mkdir()
    mine.write_text("draft")
    stale = out / "frames/.part-x.robot.parquet.ab12cd34.tmp"  # a killed writer's
    stale.write_bytes(b"PAR1")
    assert verify_dataset(out) == [("frames/.part-x.robot.parquet.ab12cd34.tmp",
                                    "temporary file of an unfinished write")]
    report = convert(src, out, workers=1)
    assert report.temporaries_removed == 1 and not stale.exists() and mine.read_text() == "draft"


# ---------------------------------------------------------------------------------------------
# errors that were not HandsDataErrors (issue 15, item 8)
# ---------------------------------------------------------------------------------------------
def test_a_read_only_output_place_is_an_export_error(src: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() == 0:  # root writes anywhere: make the folder calls fail as they would
        real_mkdir = Path.mkdir

        def denied(self: Path, *a: object, **k: object) -> None:
            if str(self).startswith(str(ro)):
                raise PermissionError(errno.EACCES, "Permission denied", str(self))
            real_mkdir(self, *a, **k)  # type: ignore[arg-type]

        monkeypatch.setattr(Path, "mkdir", denied)
    else:
        ro.chmod(0o555)
    with pytest.raises(ExportError, match=r"ro/out: cannot be made \(Permission denied\)"):
        convert(src, ro / "out", workers=1)


def test_deleting_a_stale_output_that_cannot_be_deleted_is_an_export_error(src: Path, tmp_path: Path,
                                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    assert convert(src, out, workers=1).ok
    shutil.rmtree(src / "P03-P04")
    real_unlink = Path.unlink

    def denied(self: Path, missing_ok: bool = False) -> None:
        if "P03-P04" in self.name:
            raise PermissionError(errno.EACCES, "Permission denied", str(self))
        real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(Path, "unlink", denied)
    with pytest.raises(ExportError, match=r"part-P03-P04_clean-window\.\w+\.parquet: cannot be removed"):
        convert(src, out, workers=1)


def test_a_killed_first_run_is_resumed_not_refused_as_foreign(src: Path, tmp_path: Path) -> None:
    """The folder of a killed first run holds frames but no dataset.json: a re-run resumes it,
    while a folder of someone else's files is still refused."""
    out = tmp_path / "out"
    proc = _start_convert(src, out, tmp_path)
    _wait(lambda: _journal_lines(out) >= 2, proc, "one take done")
    _kill_group(proc)
    assert convert(src, out, workers=1).ok
    other = tmp_path / "other"
    write_export(other, {"P05-P06": ["mount-mic"]})
    with pytest.raises(OutputExistsError, match="converted from"):
        convert(other, out, workers=1)


# ---------------------------------------------------------------------------------------------
# merge, and a full disk in the manifest step
# ---------------------------------------------------------------------------------------------
def test_a_merge_stopped_half_way_is_run_again_without_force(src: Path, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    import hands_data.pipeline.conversion as conversion

    shards = [tmp_path / f"s{i}" for i in range(2)]
    for i, d in enumerate(shards):
        assert convert(src, d, workers=1, shard=(i, 2)).ok
    merged = tmp_path / "merged"
    real = conversion._copy_checked
    calls = {"n": 0}

    def dies(*a: object) -> None:
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # stopped after two files
        real(*a)  # type: ignore[arg-type]

    monkeypatch.setattr(conversion, "_copy_checked", dies)
    with pytest.raises(KeyboardInterrupt):
        merge(shards, merged)
    assert any((merged / "frames").rglob("*.parquet")) and not (merged / "dataset.json").exists()
    monkeypatch.setattr(conversion, "_copy_checked", real)
    merge(shards, merged)  # no force: the folder is this merge's own
    one = tmp_path / "one"
    convert(src, one, workers=1)
    assert _tree(merged) == _tree(one) and _leftovers(merged) == []
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.txt").write_text("x")
    with pytest.raises(OutputExistsError, match="not empty"):
        merge(shards, other)


def test_a_full_disk_in_the_manifest_step_is_an_export_error_and_resumes(src: Path, tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import hands_data.export.parquet as parquet

    real = parquet.write_table

    def full(table, path, **kw):
        if path.endswith("takes.parquet"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(table, path, **kw)

    monkeypatch.setattr(parquet, "write_table", full)
    out = tmp_path / "out"
    with pytest.raises(ExportError, match="the tables and the manifest cannot be written .No space left"):
        convert(src, out, workers=1)
    assert not (out / "dataset.json").exists() and not list(out.rglob("*.tmp"))
    monkeypatch.setattr(parquet, "write_table", real)
    report = convert(src, out, workers=1)
    assert report.ok and sorted(report.resumed) == sorted(report.skipped) and len(report.skipped) == 4
