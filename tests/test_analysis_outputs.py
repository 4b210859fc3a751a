"""What ``stats --report`` and ``export-lerobot`` may write, and from which dataset version.

The output folders: ``--force`` replaces only a folder the same command made (its marker),
never a folder of the user's; a symbolic link or a folder inside a dataset is refused; a failed
run leaves the previous output (or nothing) and no temporary. The dataset is read under its
shared lock from one version, whose ``dataset.json`` sha256 the output records (stats.json,
info.json, the card, the marker), also while ``convert --force`` rewrites it over and over.
The inputs: a joints file that is a FIFO, a device or a folder; frames files with garbled joint
metadata, non-finite positions or no frames; handovers of an unknown kind. Every failure is one
``error:`` line, exit 2, no traceback, with every file of the user's and the dataset unchanged.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from hands_data.cli import commands  # noqa: F401  (registers the commands)
from hands_data.cli.app import app
from hands_data.errors import DatasetError, DatasetLockedError, ExportError
from hands_data.store.locking import writer_lock
from hands_data.store.outputs import MARKER_NAME, output_status, read_marker

from .conftest import STANDARD_SESSION

#: A second version of the standard session (another seed: other motion, other numbers).
OTHER_SESSION = {**STANDARD_SESSION, "seed": 12}


# --- helpers ----------------------------------------------------------------------------------
def _tree(folder: Path) -> dict[str, str]:
    """Every file below ``folder`` (relative path -> sha256; a link -> where it points)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if p.is_symlink():
            out[rel] = "link:" + os.readlink(p)
        elif p.is_file():
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _cli(*args: object):  # click's Result
    return CliRunner().invoke(app, [str(a) for a in args])


def _error_line(output: str, code: int) -> str:
    """The one ``error:`` line of a failed command (exit 2, no traceback)."""
    assert code == 2, output
    assert "Traceback" not in output, output
    errors = [line for line in output.splitlines() if "error:" in line]
    assert len(errors) == 1 and errors[0].startswith("error: "), output
    return errors[0]


def _failed(res) -> str:  # click's Result
    return _error_line(res.output, res.exit_code)


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (_MEMORY_LIMIT, _MEMORY_LIMIT))


_MEMORY_LIMIT = 4 << 30


def _run_cli(*args: object, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    """``hands-data ARGS`` in its own process, with 4 GiB of memory at most: a read that blocks
    or never ends fails the test, it neither hangs it nor fills the machine's memory."""
    code = "import sys; from hands_data.cli.main import main; sys.argv[0] = 'hands-data'; main()"
    try:
        return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                              timeout=timeout, cwd=Path(__file__).resolve().parents[1],
                              preexec_fn=_limit_memory if sys.platform == "linux" else None)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hands-data {' '.join(map(str, args))} did not finish in {timeout} s (a blocking read?)")


def _rewrite(path: Path, change) -> None:  # Table -> Table
    path.chmod(0o644)
    pq.write_table(change(pq.read_table(path)), path)


@pytest.fixture(scope="module")
def dataset(synthetic, tmp_path_factory) -> Path:
    """A converted standard session (4 takes), this module's own copy; tests that damage it
    copy it again."""
    out = tmp_path_factory.mktemp("analysis") / "ds"
    shutil.copytree(synthetic.converted().root, out, symlinks=True)
    return out


@pytest.fixture
def copy(dataset, tmp_path) -> Path:
    """A copy of the dataset to damage."""
    out = tmp_path / "ds"
    shutil.copytree(dataset, out, symlinks=True)
    return out


@pytest.fixture
def pristine(dataset):  # yields nothing
    """Asserts that the module's dataset is unchanged by the test."""
    before = _tree(dataset)
    yield
    assert _tree(dataset) == before


def _frames_file(ds: Path, role: str = "primary") -> Path:
    return sorted((ds / "frames").rglob(f"*.{role}.parquet"))[0]


def _take_of(frames_file: Path) -> str:
    return frames_file.name.removeprefix("part-").split(".")[0]


# --- export-lerobot: where it writes ------------------------------------------------------------
def test_export_force_never_replaces_a_folder_of_the_users(dataset, tmp_path, pristine) -> None:
    """A folder with a stub meta/info.json beside the user's files was deleted by --force."""
    mine = tmp_path / "stuff"
    (mine / "meta").mkdir(parents=True)
    (mine / "meta" / "info.json").write_text("{}\n")
    (mine / "precious.txt").write_text("keep me\n")
    (mine / "mystuff").mkdir()
    (mine / "mystuff" / "thesis.tex").write_text("\\documentclass{article}\n")
    before = _tree(mine)
    line = _failed(_cli("export-lerobot", dataset, "--out", mine, "--force"))
    assert "did not make" in line and "precious.txt" in line and "mystuff/" in line
    assert _tree(mine) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stuff"]


def test_export_to_a_symbolic_link_is_refused(dataset, tmp_path, pristine) -> None:
    real = tmp_path / "real"
    assert _cli("export-lerobot", dataset, "--out", real).exit_code == 0
    link = tmp_path / "lr"
    link.symlink_to(real, target_is_directory=True)
    before = _tree(real)
    line = _failed(_cli("export-lerobot", dataset, "--out", link, "--force"))
    assert "symbolic link" in line
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert _tree(real) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lr", "real"]  # no .lr.old-* left


def test_export_inside_the_dataset_is_refused(copy) -> None:
    before = _tree(copy)
    for out in (copy / "frames" / "lr", copy / "lr"):
        line = _failed(_cli("export-lerobot", copy, "--out", out))
        assert "inside a dataset" in line, line
    line = _failed(_cli("export-lerobot", copy, "--out", copy, "--force"))
    assert "is the converted dataset" in line
    assert _tree(copy) == before


def test_export_records_the_dataset_version(dataset, tmp_path, pristine) -> None:
    out = tmp_path / "lr"
    res = _cli("export-lerobot", dataset, "--out", out)
    assert res.exit_code == 0, res.output
    sha = _sha(dataset / "dataset.json")
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["hands_data"]["dataset"]["manifest_sha256"] == sha
    assert sha in (out / "README.md").read_text()
    marker = read_marker(out)
    assert marker is not None and marker.kind == "lerobot" and marker.manifest_sha256 == sha
    assert (out / marker.dataset).resolve() == dataset.resolve()
    status = output_status(out)
    assert status is not None and status.stale is False
    again = _cli("export-lerobot", dataset, "--out", out)
    assert "holds a LeRobot export already" in _failed(again) and "--force" in again.output
    assert _cli("export-lerobot", dataset, "--out", out, "--force").exit_code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lr"]


# --- stats --report: where it writes ------------------------------------------------------------
def test_stats_report_records_the_dataset_version(dataset, tmp_path, pristine) -> None:
    rep = tmp_path / "rep"
    res = _cli("stats", dataset, "--report", rep, "--no-figures")
    assert res.exit_code == 0, res.output
    sha = _sha(dataset / "dataset.json")
    doc = json.loads((rep / "stats.json").read_text())
    assert doc["stats_version"] == "1.2" and doc["dataset"]["manifest_sha256"] == sha
    assert sha in (rep / "report.md").read_text()
    marker = read_marker(rep)
    assert marker is not None and marker.kind == "stats-report" and marker.manifest_sha256 == sha
    assert output_status(rep).stale is False
    assert sorted(p.name for p in rep.iterdir()) == sorted([MARKER_NAME, "report.html", "report.md", "stats.json"])


def test_stats_report_inside_the_dataset_is_refused(copy) -> None:
    before = _tree(copy)
    line = _failed(_cli("stats", copy, "--out", copy / "frames"))
    assert "inside a dataset" in line and "--out" in line
    assert "inside a dataset" in _failed(_cli("stats", copy, "--report", copy / "frames"))  # its other name
    line = _failed(_cli("stats", copy, "--report", copy, "--force"))
    assert "is a dataset" in line
    assert _tree(copy) == before


def test_stats_force_replaces_only_a_report(dataset, tmp_path, pristine) -> None:
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "report.md").write_text("my own notes\n")
    (mine / "thesis.tex").write_text("x\n")
    before = _tree(mine)
    line = _failed(_cli("stats", dataset, "--report", mine, "--force"))
    assert "did not make" in line and "thesis.tex" in line
    assert _tree(mine) == before
    link = tmp_path / "link"
    link.symlink_to(mine, target_is_directory=True)
    assert "symbolic link" in _failed(_cli("stats", dataset, "--report", link, "--force"))
    assert _tree(mine) == before and link.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "notes"]


def test_a_failed_stats_force_keeps_the_old_report(dataset, tmp_path, monkeypatch, pristine) -> None:
    import hands_data.stats.report as report

    rep = tmp_path / "rep"
    assert _cli("stats", dataset, "--report", rep, "--no-figures").exit_code == 0
    before = _tree(rep)
    real, calls = report.atomic_write_bytes, []

    def full_disk(path, data, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise ExportError(f"{path}: cannot be written (No space left on device)", path=path)
        return real(path, data, **kw)

    monkeypatch.setattr(report, "atomic_write_bytes", full_disk)
    line = _failed(_cli("stats", dataset, "--report", rep, "--force", "--no-figures"))
    assert "No space left on device" in line
    assert _tree(rep) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]  # no temporary beside it


def test_a_folder_that_is_no_dataset_is_left_alone(tmp_path) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("x\n")
    before = sorted(p.name for p in mine.iterdir())
    assert "not a converted dataset" in _failed(_cli("stats", mine))
    assert "not a converted dataset" in _failed(_cli("export-lerobot", mine, "--out", tmp_path / "lr"))
    assert sorted(p.name for p in mine.iterdir()) == before  # no lock folder made in it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


# --- the dataset's lock -------------------------------------------------------------------------
def test_readers_fail_cleanly_while_a_writer_holds_the_dataset(copy, tmp_path) -> None:
    before = _tree(copy)
    with writer_lock(copy, "convert"):
        line = _failed(_cli("stats", copy, "--report", tmp_path / "rep"))
        assert "another hands-data process is writing this dataset" in line
        line = _failed(_cli("export-lerobot", copy, "--out", tmp_path / "lr"))
        assert "another hands-data process is writing this dataset" in line
        from hands_data.lerobot import export_lerobot
        from hands_data.stats import analyse

        with pytest.raises(DatasetLockedError):
            analyse(copy)
        with pytest.raises(DatasetLockedError):
            export_lerobot(copy, tmp_path / "lr")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    after = _tree(copy)
    assert {k: v for k, v in after.items() if ".hands-data/" not in k} == \
        {k: v for k, v in before.items() if ".hands-data/" not in k}


# --- --joints FILE ------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["fifo", "device", "folder", "missing"])
def test_a_joints_file_that_is_not_a_file_is_named(dataset, tmp_path, kind, pristine) -> None:
    """A FIFO hung the export, a device was read for ever (24 GB), a folder was "missing"."""
    what = {"fifo": "FIFO", "device": "character device", "folder": "folder", "missing": "no such file"}[kind]
    path = tmp_path / "joints"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        path = Path("/dev/zero")
    elif kind == "folder":
        path.mkdir()
    res = _run_cli("export-lerobot", dataset, "--out", tmp_path / "lr", "--joints", path)
    line = _error_line(res.stdout + res.stderr, res.returncode)
    assert str(path) in line and what in line, line
    assert not (tmp_path / "lr").exists()


# --- damaged frames files -----------------------------------------------------------------------
@pytest.mark.parametrize("metadata", [None, b"[\"Hips\", ", b"{\"a\": 1}"], ids=["missing", "not-json", "not-a-list"])
def test_garbled_joint_metadata_is_a_dataset_error_naming_the_file(copy, tmp_path, metadata) -> None:
    f = _frames_file(copy)

    def garble(t: pa.Table) -> pa.Table:
        meta = {k: v for k, v in (t.schema.metadata or {}).items() if k != b"hands_data.joint_names"}
        if metadata is not None:
            meta[b"hands_data.joint_names"] = metadata
        return t.replace_schema_metadata(meta)

    _rewrite(f, garble)
    before = _tree(copy)
    line = _failed(_cli("export-lerobot", copy, "--out", tmp_path / "lr"))
    assert f.name in line
    from hands_data.lerobot import export_lerobot

    with pytest.raises(DatasetError, match=f.name):
        export_lerobot(copy, tmp_path / "lr")
    assert _tree(copy) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def _nan_positions(f: Path, frames: slice, joint: int | None) -> None:
    def nan(t: pa.Table) -> pa.Table:
        i = t.schema.get_field_index("positions")
        field = t.schema.field(i)
        col = t.column(i).combine_chunks()
        flat = col.flatten().to_numpy().copy().reshape(len(col), -1, 3)
        if joint is None:
            flat[frames] = np.nan
        else:
            flat[frames, joint] = np.nan
        values = pa.array(flat.reshape(-1), pa.float32())
        arr = (pa.FixedSizeListArray.from_arrays(values, field.type.list_size)
               if pa.types.is_fixed_size_list(field.type) else
               pa.ListArray.from_arrays(pa.array(np.arange(len(col) + 1) * flat[0].size, pa.int32()), values))
        return t.set_column(i, field, arr.cast(field.type))

    _rewrite(f, nan)


def test_non_finite_positions_are_a_quality_finding(copy) -> None:
    """A take whose positions were all NaN gave "0 findings"."""
    from hands_data.stats import analyse

    f = _frames_file(copy)
    take = _take_of(f)
    _nan_positions(f, slice(None), None)
    r = analyse(copy, threads=1)
    found = r.quality.findings[r.quality.findings["take_id"] == take]
    assert list(found["check"]) == ["non-finite"], found
    row = found.iloc[0]
    n = pq.read_metadata(f).num_rows
    assert row["actor"] == "primary" and row["frames"] == n and row["first_frame"] == 0
    assert row["subject"] == "all 69 joints" and f"in {n} of {n} frames" in row["message"]
    res = _cli("stats", copy)
    assert res.exit_code == 0, res.output
    assert "non-finite" in res.output and "primary: positions of all 69 joints not finite" in res.output


def test_a_few_non_finite_frames_are_named_and_skipped_by_the_other_checks(copy) -> None:
    from hands_data.stats import analyse

    f = _frames_file(copy)
    take = _take_of(f)
    _nan_positions(f, slice(3, 6), 5)
    r = analyse(copy, threads=1)
    found = r.quality.findings[r.quality.findings["take_id"] == take]
    assert list(found["check"]) == ["non-finite"], found  # no jump, no bone finding beside them
    row = found.iloc[0]
    names = json.loads(pq.read_schema(f).metadata[b"hands_data.joint_names"])
    assert row["subject"] == names[5] and row["frames"] == 3 and row["first_frame"] == 3
    assert "frames (3-5)" in row["message"]
    tq = r.quality.take_quality.set_index(["take_id", "actor"]).loc[(take, "primary")]
    assert np.isfinite(tq["max_speed_m_s"]) and tq["max_speed_m_s"] < 10


def test_non_finite_positions_stop_the_export_naming_the_place(copy, tmp_path) -> None:
    f = _frames_file(copy)
    _nan_positions(f, slice(3, 6), 0)
    line = _failed(_cli("export-lerobot", copy, "--out", tmp_path / "lr"))
    assert f.name in line and "primary.Hips.position" in line and "frame 3" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_a_frames_file_without_frames_is_named(copy, tmp_path) -> None:
    """A take with zero frames gave a reshape ValueError in stats."""
    f = _frames_file(copy)
    _rewrite(f, lambda t: t.slice(0, 0))
    before = _tree(copy)
    line = _failed(_cli("stats", copy, "--report", tmp_path / "rep"))
    assert f.name in line and "0 rows" in line
    line = _failed(_cli("export-lerobot", copy, "--out", tmp_path / "lr"))
    assert f.name in line
    assert _tree(copy) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def _empty_take(ds: Path, take: str) -> None:
    """Make ``take`` a take without frames, consistently: its frames files, both tables and
    dataset.json say 0 frames, and it has no handovers."""
    for f in (ds / "frames").rglob(f"part-{take}.*.parquet"):
        _rewrite(f, lambda t: t.slice(0, 0))
    _rewrite(ds / "takes.parquet", lambda t: t.set_column(
        t.schema.get_field_index("n_frames"), t.schema.field("n_frames"),
        pa.array([0 if x == take else n for x, n in zip(t.column("take_id").to_pylist(),
                                                       t.column("n_frames").to_pylist(), strict=True)],
                 t.schema.field("n_frames").type)))
    ho = pq.read_table(ds / "handovers.parquet")
    keep = [x != take for x in ho.column("take_id").to_pylist()]
    (ds / "handovers.parquet").chmod(0o644)
    pq.write_table(ho.filter(pa.array(keep)), ds / "handovers.parquet")
    m = json.loads((ds / "dataset.json").read_text())
    for e in m["takes"]:
        if e["take"]["take_id"] == take:
            e["take"]["n_frames"] = 0
            e["take"]["n_handovers"] = 0
            e["handovers"] = []
    (ds / "dataset.json").chmod(0o644)
    (ds / "dataset.json").write_text(json.dumps(m, indent=1))


def test_stats_of_a_take_without_frames(copy, tmp_path) -> None:
    """A take of zero frames (a valid dataset: check_dataset) is a finding, not a ValueError."""
    from hands_data.stats import analyse

    take = _take_of(_frames_file(copy))
    _empty_take(copy, take)
    r = analyse(copy, threads=1)
    found = r.quality.findings[r.quality.findings["take_id"] == take]
    assert list(found["check"]) == ["no-frames"], found
    tq = r.quality.take_quality.set_index("take_id").loc[[take]]
    assert (tq["frames"] == 0).all() and tq["max_speed_m_s"].isna().all() and (tq["dof"] == 0).all()
    res = _cli("stats", copy, "--report", tmp_path / "rep", "--no-figures")
    assert res.exit_code == 0 and "Traceback" not in res.output, res.output
    assert f"{take}: no-frames: the take has no frames" in " ".join(res.output.split())
    doc = json.loads((tmp_path / "rep" / "stats.json").read_text())
    assert [f["check"] for f in doc["findings"] if f["take_id"] == take] == ["no-frames"]


# --- handovers ----------------------------------------------------------------------------------
@pytest.mark.parametrize("damage", ["kind", "span"])
def test_stats_checks_the_handovers(copy, tmp_path, damage) -> None:
    """stats checked no handover (split and export-lerobot did): an unknown kind, an end before
    the start."""
    path = copy / "handovers.parquet"
    first = pq.read_table(path).column("handover_id")[0].as_py()

    def damaged(t: pa.Table) -> pa.Table:
        if damage == "kind":
            col, values = "kind", ["juggle", *t.column("kind").to_pylist()[1:]]
        else:
            ends = t.column("end_frame").to_pylist()
            col, values = "end_frame", [t.column("start_frame")[0].as_py() - 5, *ends[1:]]
        i = t.schema.get_field_index(col)
        return t.set_column(i, t.schema.field(i), pa.array(values, t.schema.field(i).type))

    _rewrite(path, damaged)
    before = _tree(copy)
    line = _failed(_cli("stats", copy, "--report", tmp_path / "rep"))
    assert first in line and ("juggle" in line if damage == "kind" else "before" in line), line
    line = _failed(_cli("export-lerobot", copy, "--out", tmp_path / "lr"))
    assert first in line
    assert _tree(copy) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


# --- against convert --force, over and over -----------------------------------------------------
_CONVERTER = textwrap.dedent("""
    import hashlib, shutil, sys, time
    from pathlib import Path
    from hands_data.pipeline.conversion import convert
    from hands_data.errors import DatasetLockedError

    out, versions, n = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
    sources = [Path(p) for p in sys.argv[4:]]
    done = refused = 0
    while done < n:
        try:
            convert(sources[done % len(sources)], out, force=True, workers=1)
        except DatasetLockedError:  # readers hold it: try again
            refused += 1
            time.sleep(0.05)
            continue
        done += 1
        sha = hashlib.sha256((out / "dataset.json").read_bytes()).hexdigest()
        if not (versions / sha).exists():  # the version as it stands, to compute from later
            shutil.copytree(out, versions / sha)
        time.sleep(0.2)
    print(done, refused)
""")


def _without_path(stats_json: dict) -> dict:
    return {**stats_json, "dataset": {k: v for k, v in stats_json["dataset"].items() if k != "path"}}


@pytest.mark.slow
def test_outputs_match_one_dataset_version_while_convert_rewrites_it(synthetic, tmp_path) -> None:
    from hands_data.lerobot import export_lerobot
    from hands_data.pipeline.conversion import convert
    from hands_data.stats import analyse, write_report

    sources = [synthetic.session(), synthetic.session(**OTHER_SESSION)]
    ds, versions, outs = tmp_path / "ds", tmp_path / "versions", tmp_path / "outs"
    versions.mkdir()
    outs.mkdir()
    assert convert(sources[1], ds, workers=1).ok
    shutil.copytree(ds, versions / _sha(ds / "dataset.json"))
    writer = subprocess.Popen([sys.executable, "-c", _CONVERTER, ds, versions, "4", *sources],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = []
    deadline = time.monotonic() + 120
    try:
        k = 0
        while (writer.poll() is None or k < 2) and time.monotonic() < deadline:
            out = outs / f"{k:02d}"
            res = (_cli("stats", ds, "--report", out, "--no-figures") if k % 2 == 0
                   else _cli("export-lerobot", ds, "--out", out))
            results.append((k, out, res.exit_code, res.output))
            k += 1
            if res.exit_code:
                time.sleep(0.05)  # refused: give the writer the processor
    finally:
        rest = writer.communicate(timeout=120)
    assert writer.returncode == 0, rest[1]
    seen = {p.name for p in versions.iterdir()}
    assert len(seen) == 2
    reference: dict[tuple[str, str], object] = {}
    for sha in seen:
        v = versions / sha
        write_report(analyse(v), tmp_path / f"ref-stats-{sha[:8]}", figures=False)
        reference[("stats", sha)] = _without_path(
            json.loads((tmp_path / f"ref-stats-{sha[:8]}" / "stats.json").read_text()))
        lr = tmp_path / f"ref-lr-{sha[:8]}"
        export_lerobot(v, lr)
        reference[("lerobot", sha)] = (json.loads((lr / "meta/info.json").read_text()),
                                       json.loads((lr / "meta/stats.json").read_text()))
    ok = 0
    for k, out, code, output in results:
        if code != 0:
            line = _error_line(output, code)
            assert "another hands-data process is writing this dataset" in line, line
            assert not out.exists()
            continue
        ok += 1
        marker = read_marker(out)
        assert marker is not None and marker.manifest_sha256 in seen
        if k % 2 == 0:
            doc = json.loads((out / "stats.json").read_text())
            assert doc["dataset"]["manifest_sha256"] == marker.manifest_sha256
            assert _without_path(doc) == reference[("stats", marker.manifest_sha256)]
        else:
            info = json.loads((out / "meta/info.json").read_text())
            stats = json.loads((out / "meta/stats.json").read_text())
            assert info["hands_data"]["dataset"]["manifest_sha256"] == marker.manifest_sha256
            assert (info, stats) == reference[("lerobot", marker.manifest_sha256)]
    assert ok >= 1, results
    assert sorted(p.name for p in outs.iterdir()) == sorted(out.name for _, out, c, _ in results if c == 0)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
