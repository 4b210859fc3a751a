"""``read_bvh`` / ``write_bvh`` on every real BVH of the shared corpus (read in place, never copied)."""

from __future__ import annotations

import json
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from hands_data.domain.conventions import UNIT_TO_METRES, frame_period_ns_from_seconds
from hands_data.domain.motion import Motion
from hands_data.errors import BvhParseError
from hands_data.io.bvh import read_bvh, write_bvh

from .conftest import corpus_dir, corpus_files, corpus_params, require_corpus

BVH_FILES = corpus_files("bvh", ".bvh")
BVH_PARAMS = corpus_params("bvh", ".bvh")

#: files whose ``Frames:`` line disagrees with their data (strict mode refuses them)
FRAMES_MISMATCH = {"assimp_Boxing_Toes.bvh": (3069, 3070)}

#: Every corpus file is detected as centimetres. Those marked True are *not* whole bodies of
#: 0.8-3 m in centimetres and get a note: a hand alone (mocapnet), inches read as centimetres
#: (the classic Biovision example, and pymo's sample by its size), CMU's own unit (~5.6 cm) and
#: Bandai's root far from the body (the rest pose spans 4.3 m).
UNSURE_UNIT = {
    "mocapnet_lhand.bvh", "bvhio_example.bvh", "pymo_AV_8Walk_Meredith_HVHA_Rep1.bvh",
    "assimp_cmu_01_03.bvh", "bandai2_wave-left-hand_active_011.bvh",
}


def _facts() -> dict[str, dict[str, object]]:
    d = corpus_dir()
    if d is None or not (d / "manifest.json").is_file():
        return {}
    entries = json.loads((d / "manifest.json").read_text())
    return {Path(e["file"]).name: e["facts"] for e in entries if e.get("kind") == "bvh"}


FACTS = _facts()


def _read(path: Path, **kw: object) -> Motion:
    lenient = path.name in FRAMES_MISMATCH
    with warnings.catch_warnings():
        warnings.simplefilter("ignore" if lenient else "error")
        return read_bvh(path, lenient=lenient, **kw)  # type: ignore[arg-type]


def _layouts(m: Motion) -> Counter[str]:
    out: Counter[str] = Counter()
    for ch in m.channels:
        pos = "P" if any(c.lower().endswith("position") for c in ch) else ""
        rot = "".join(c[0].upper() for c in ch if c.lower().endswith("rotation"))
        out[f"{len(ch)}{pos}:{rot}"] += 1
    return out


def test_corpus_present() -> None:
    require_corpus("bvh")
    assert len(BVH_FILES) >= 12
    assert set(FACTS) >= {p.name for p in BVH_FILES}, "manifest.json lacks facts for some BVH"


@pytest.mark.parametrize("path", BVH_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_reads_with_manifest_facts(path: Path) -> None:
    require_corpus("bvh")
    facts = FACTS[path.name]
    m = _read(path)
    assert m.n_joints == facts["joints"]
    assert len(m.end_sites) == facts["end_sites"]
    declared, actual = FRAMES_MISMATCH.get(path.name, (facts["frames"], facts["frames"]))
    assert declared == facts["frames"]
    assert m.n_frames == actual
    assert m.frame_period_ns == frame_period_ns_from_seconds(float(str(facts["frame_time"])))
    assert _layouts(m) == Counter(facts["channel_layouts"])  # type: ignore[arg-type]
    assert m.local_rotations.shape == (actual, m.n_joints, 3, 3)
    assert np.isfinite(m.local_rotations).all() and np.isfinite(m.local_translations).all()
    # rotations are proper
    r = m.local_rotations[:: max(1, actual // 50)]
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    assert m.source == path and m.root_convention == "channels"


@pytest.mark.parametrize("path", BVH_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_detected_unit_is_sensible(path: Path) -> None:
    require_corpus("bvh")
    m = _read(path)
    assert m.source_unit == "cm" and m.unit_detected
    unsure = any("unit detected" in n and "ambiguous" in n for n in m.notes)
    assert unsure == (path.name in UNSURE_UNIT), m.notes
    size = float(np.ptp(m.rest_positions(), axis=0).max())
    if path.name not in UNSURE_UNIT:
        assert 0.8 <= size <= 3.0
    # every whole body stands Y-up once posed (iClone's rest pose is Z-up: noted)
    assert m.up_axis == "Y"
    if path.name == "iclone_cmu_002_01.bvh":
        assert any("rest pose is Z-up" in n for n in m.notes)


def test_strict_refuses_frames_mismatch() -> None:
    require_corpus("bvh")
    for name, (declared, actual) in FRAMES_MISMATCH.items():
        path = corpus_dir() / "bvh" / name  # type: ignore[operator]
        with pytest.raises(BvhParseError, match=rf"{name}, line \d+: expected {declared} frame lines .*found {actual}"):
            read_bvh(path)
        with pytest.warns(UserWarning, match=f"Frames: said {declared}, data has {actual}"):
            m = read_bvh(path, lenient=True)
        assert any(f"said {declared}" in n for n in m.notes)


def test_namespace_split_off() -> None:
    require_corpus("bvh")
    m = _read(corpus_dir() / "bvh" / "bvhpython_test_freebvh_mixamo.bvh")  # type: ignore[operator]
    assert m.actor == "mixamorig" and m.joint_names[0] == "Hips"
    assert not any(":" in n for n in m.joint_names)


def test_non_root_position_channels_like_bvhio() -> None:
    """Every joint of the Perception Neuron file has position channels: they replace OFFSET."""
    require_corpus("bvh")
    bvhio = pytest.importorskip("bvhio")
    path = corpus_dir() / "bvh" / "meifeng_pnpro_down_1Char00.bvh"  # type: ignore[operator]
    m = _read(path)
    scale = UNIT_TO_METRES[m.source_unit]
    container = bvhio.readAsBvh(str(path))
    joints = [container.Root]
    order = []
    while joints:  # depth first, as in the file
        j = joints.pop()
        order.append(j)
        joints.extend(reversed(j.Children))
    frames = [0, 1, m.n_frames // 2, m.n_frames - 1]
    for k, joint in enumerate(order):
        for f in frames:
            p = joint.Keyframes[f].Position
            np.testing.assert_allclose(m.local_translations[f, k] / scale, (p.x, p.y, p.z), rtol=1e-6, atol=1e-4)
    assert not np.allclose(m.local_translations[:, 1:], m.offsets[None, 1:])


@pytest.mark.parametrize("path", BVH_PARAMS, ids=lambda p: getattr(p, "name", "no-corpus"))
def test_round_trip(path: Path, tmp_path: Path) -> None:
    require_corpus("bvh")
    m = _read(path)
    out = tmp_path / path.name
    write_bvh(m, out, unit=m.source_unit, euler_order="ZXY", precision=9)
    back = read_bvh(out, unit=m.source_unit)
    assert back.joint_names == m.joint_names and back.actor == m.actor
    assert back.parents.tolist() == m.parents.tolist()
    assert back.frame_period_ns == m.frame_period_ns and back.n_frames == m.n_frames
    assert len(back.end_sites) == len(m.end_sites)
    np.testing.assert_allclose(back.offsets, m.offsets, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.local_rotations, m.local_rotations, rtol=0, atol=1e-8)
    np.testing.assert_allclose(back.local_translations, m.local_translations, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.world_positions(), m.world_positions(), rtol=0, atol=1e-7)
    # and once more with the defaults: 1e-6 degrees, 1e-6 mm
    write_bvh(m, out)
    back = read_bvh(out, unit="mm")
    np.testing.assert_allclose(back.world_positions(), m.world_positions(), rtol=0, atol=1e-6)
