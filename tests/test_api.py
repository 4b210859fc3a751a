"""The top-level API: every name in ``hands_data.__all__`` exists, and the functions the issues
name are reachable as ``hands_data.<name>`` and are the submodules' own."""

from __future__ import annotations

import hands_data
from hands_data import sync
from hands_data.io import annotations, audio, transcripts
from hands_data.pipeline import handovers


def test_all_names_exist() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        missing = [n for n in hands_data.__all__ if not hasattr(hands_data, n)]
    assert not missing
    assert len(set(hands_data.__all__)) == len(hands_data.__all__)


def test_sync_api_at_top_level() -> None:
    assert hands_data.detect_audio_claps is sync.detect_audio_claps
    assert hands_data.find_claps is sync.find_claps
    assert hands_data.read_audio is audio.read_audio
    assert hands_data.detect_motion_claps is sync.detect_motion_claps
    assert hands_data.synchronize is sync.synchronize
    assert hands_data.SyncResult is sync.SyncResult
    assert hands_data.read_annotations is annotations.read_annotations
    assert hands_data.read_transcript is transcripts.read_transcript
    assert hands_data.transfer_region is handovers.transfer_region


def test_all_names_exist_and_deprecated_ones_warn() -> None:
    import pytest

    for name in hands_data._DEPRECATED:
        with pytest.warns(DeprecationWarning, match=name):
            getattr(hands_data, name)


def test_import_loads_no_heavy_dependency() -> None:
    """`import hands_data` (and its errors) costs no pandas, pyarrow, scipy or pydantic; the
    first use of a name loads its module."""
    import subprocess
    import sys

    code = ("import sys, hands_data; from hands_data.errors import HandsDataError; "
            "heavy = ('pandas', 'pyarrow', 'scipy', 'pydantic', 'numpy'); "
            "print(','.join(m for m in heavy if m in sys.modules)); "
            "hands_data.read_bvh; print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded, after = out.stdout.splitlines()
    assert loaded == ""
    assert after == "True"  # the BVH reader uses pandas' parser


def test_fbx_take_names_are_deprecated(tmp_path) -> None:
    import pytest

    from hands_data.io.fbx import fbx_stacks, fbx_takes, read_fbx, write_fbx
    from tests.factories import captury_motion

    p = tmp_path / "t.fbx"
    write_fbx({"primary": captury_motion(3)}, p)
    with pytest.warns(DeprecationWarning, match="fbx_stacks"):
        assert fbx_takes(p) == fbx_stacks(p) == ["Take 001"]
    with pytest.warns(DeprecationWarning, match="stack="):
        assert set(read_fbx(p, take="Take 001")) == set(read_fbx(p, stack="Take 001"))


def test_the_analysis_half_is_on_the_package_face() -> None:
    from hands_data import lerobot, split, stats

    assert hands_data.open_split is split.open_split
    assert hands_data.open_folds is split.open_folds
    assert hands_data.make_split is split.make_split
    assert hands_data.check_split is split.check_split
    assert hands_data.Split is split.Split
    assert hands_data.analyse is stats.analyse
    assert hands_data.write_report is stats.write_report
    assert hands_data.export_lerobot is lerobot.export_lerobot
    for name in ("open_split", "make_split", "check_split", "analyse", "write_report", "export_lerobot"):
        assert name in hands_data.__all__, name
