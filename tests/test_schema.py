"""Typed schema: generated files are fresh, the catalogue and profile are as specified."""

from __future__ import annotations

import filecmp
import json

import pytest
from pydantic import ValidationError

from hands_data.domain.records import (
    ACTIVITIES,
    DatasetManifest,
    Handover,
    SkeletonProfile,
    Take,
    activity_by_id,
)
from hands_data.domain.skeleton_profile import CAPTURY69, match_profile
from hands_data.schema_files import write_schemas

from .conftest import REPO


def test_committed_schemas_are_fresh(tmp_path):
    written = [p.relative_to(tmp_path) for p in write_schemas(tmp_path)]
    stale = [
        str(p) for p in written
        if not (REPO / "schemas" / p).is_file()
        or not filecmp.cmp(tmp_path / p, REPO / "schemas" / p, shallow=False)
    ]
    assert not stale, f"run `hands-data schemas schemas --force` to regenerate: {stale}"
    committed = {p.relative_to(REPO / "schemas") for p in (REPO / "schemas").glob("*.json")}
    committed |= {p.relative_to(REPO / "schemas") for p in (REPO / "schemas" / "mcap").glob("*.json")}
    assert committed == set(written)


def test_activity_catalogue_is_a_unique_grid():
    assert len(ACTIVITIES) == 13
    cells = [(a.height, a.distance, a.motion_range) for a in ACTIVITIES if a.activity_id != "neutral"]
    assert len(cells) == 12 and len(set(cells)) == 12
    assert {a.object_diameter_m for a in ACTIVITIES} == {0.025, 0.04, 0.06}
    assert activity_by_id("hammer-nail").name == "Hammer a nail"
    with pytest.raises(KeyError, match="unknown activity 'juggle'"):
        activity_by_id("juggle")


def test_captury69_profile_counts():
    body = [j for j in CAPTURY69.joints if "Hand" not in j.name or j.name.endswith("HandEE")]
    hands = [j for j in CAPTURY69.joints if j not in body]
    assert len(CAPTURY69.joints) == 69
    assert len(body) == 27
    assert len(hands) == 42  # 21 per hand: Hand, 15 phalanges, 5 tips
    assert CAPTURY69.dof == 107
    assert CAPTURY69.joints[0].name == "Hips" and CAPTURY69.joints[0].parent is None
    names = CAPTURY69.joint_names
    for chain in ("Spine", "Spine1", "Spine2", "Spine3", "Spine4", "Neck", "Head", "HeadEE",
                  "LeftHandEE", "RightFootEE", "RightHandPinky3", "LeftHandThumbEE"):
        assert chain in names
    for role in ("pelvis", "chest_notch", "face", "left_wrist", "right_palm", "left_fingertips"):
        assert role in CAPTURY69.roles


def test_profile_file_round_trips():
    text = (REPO / "schemas" / "captury69.profile.json").read_text()
    again = SkeletonProfile.model_validate_json(text)
    assert again == CAPTURY69


def test_profile_match_reports_differences():
    names = CAPTURY69.joint_names[:-1] + ["Tail"]
    m = match_profile(names)
    assert not m.matches
    assert m.missing == [CAPTURY69.joint_names[-1]] and m.extra == ["Tail"]
    assert "1 missing" in m.summary() and "Tail" in m.summary()


def test_records_reject_inconsistent_values():
    with pytest.raises(ValidationError, match="end frame before start frame"):
        Handover(handover_id="h", take_id="t", kind="hand-over", start_frame=10, end_frame=5, duration_ns=0)
    with pytest.raises(ValidationError, match="unknown activity"):
        Take(take_id="t", pair="p", activity_id="juggle", frame_period_ns=40_000_000, n_frames=1, actors=[])
    with pytest.raises(ValidationError):
        Take(take_id="bad id!", pair="p", frame_period_ns=40_000_000, n_frames=1, actors=[])


def test_manifest_ignores_unknown_keys():
    raw = {"tool_version": "0", "conventions": {}, "source_root": "x", "counts": {}, "takes": [],
           "future_key": 1}
    m = DatasetManifest.model_validate(raw)
    assert "future_key" not in json.loads(m.model_dump_json())


def test_schemas_keeps_an_edited_file_unless_force(tmp_path):
    """`hands-data schemas FOLDER` writes what is missing, keeps a file that differs (a hand
    edit) with a named error and the --force hint, and replaces it with --force."""
    from typer.testing import CliRunner

    from hands_data.cli import commands  # noqa: F401  (registers the commands)
    from hands_data.cli.app import app

    runner = CliRunner()
    assert runner.invoke(app, ["schemas", str(tmp_path)]).exit_code == 0
    edited = tmp_path / "take.schema.json"
    edited.write_text('{"edited": true}\n')
    other = tmp_path / "dataset_manifest.schema.json"
    other.unlink()
    r = runner.invoke(app, ["schemas", str(tmp_path)])
    assert r.exit_code == 2 and "Traceback" not in r.output
    assert "take.schema.json" in r.output and "--force" in r.output
    assert edited.read_text() == '{"edited": true}\n' and not other.exists()  # nothing written
    again = runner.invoke(app, ["schemas", str(tmp_path)])
    assert again.exit_code == 2
    r = runner.invoke(app, ["schemas", str(tmp_path), "--force"])
    assert r.exit_code == 0, r.output
    assert edited.read_text() != '{"edited": true}\n' and other.is_file()
    r = runner.invoke(app, ["schemas", str(tmp_path)])
    assert r.exit_code == 0 and "up to date" in r.output
    assert runner.invoke(app, ["schemas", str(tmp_path), "--check"]).exit_code == 0


def test_skeleton_id_hashes_the_whole_skeleton():
    """Two skeletons that differ only in unit, up axis, detection or root convention get
    different ids (schema 1.2; 1.1 hashed names, parents, offsets and end sites only), so the
    file ``skeletons/<id>.json`` never depends on which take wrote it first; the id is the hash
    of the file's other fields, read back or not."""
    from dataclasses import replace

    from hands_data.domain.records import Skeleton
    from hands_data.domain.takedata import skeleton_from_motion, skeleton_id

    from .factories import captury_motion

    m = captury_motion(3)
    base = skeleton_from_motion(m)
    assert base.skeleton_id == skeleton_id(m) == skeleton_from_motion(captury_motion(3)).skeleton_id
    assert Skeleton.model_validate_json(base.model_dump_json(indent=2)).content_id() == base.skeleton_id
    ids = {base.skeleton_id}
    for change in ({"source_unit": "cm"}, {"up_axis": "Z"}, {"unit_detected": True},
                   {"root_convention": "channels+offset"}):
        other = skeleton_from_motion(replace(m, **change))
        assert other.joints == base.joints and other.end_sites == base.end_sites
        assert other.skeleton_id not in ids, change
        ids.add(other.skeleton_id)
