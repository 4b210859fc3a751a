"""Malformed FBX input: every case is an ``FbxParseError`` naming the file, the byte offset
(binary) or line (ASCII) and the node path, never a crash, a hang or a huge allocation.

The bad files are mutations of files the writer makes (no corpus file is committed or
copied): truncations, a wrong magic, a corrupt zlib array, a connection to a missing object,
an animation stack without curves, a cyclic parent graph, an absurd array length, an
unsupported version, and random byte damage (hypothesis).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hands_data.domain.motion import Motion
from hands_data.errors import FbxParseError, InputError
from hands_data.io.fbx import parse_fbx, read_fbx, write_fbx
from hands_data.io.fbx.tree import split_object_name
from hands_data.io.fbx.writer import _I32, _MAGIC, _Encoder, _Node

from .test_fbx_scenes import Anim, Layer, SceneModel, binary_scene


def small_motion(n_frames: int = 8) -> Motion:
    rng = np.random.default_rng(0)
    names = ("Hips", "Spine", "Head", "LeftArm")
    parents = np.array([-1, 0, 1, 1])
    offsets = np.array([[0, 1.0, 0], [0, 0.1, 0], [0, 0.3, 0], [0.2, 0.2, 0]])
    from hands_data.kinematics.rotations import euler_to_rotmat

    rot = euler_to_rotmat(rng.uniform(-30, 30, (n_frames, 4, 3)), "XYZ", extrinsic=True)
    trans = np.broadcast_to(offsets, (n_frames, 4, 3)).copy()
    trans[:, 0, 0] = np.linspace(0, 1, n_frames)
    return Motion(names, parents, offsets, rot, trans, 40_000_000)


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    path = tmp_path_factory.mktemp("fbx-good") / "good.fbx"
    write_fbx({"Dan": small_motion(40)}, path)
    return path.read_bytes()


def _write(tmp_path: Path, data: bytes, name: str = "bad.fbx") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _model_ids(data: bytes, tmp_path: Path) -> dict[str, int]:
    doc = parse_fbx(_write(tmp_path, data, "probe.fbx"))
    return {split_object_name(o.values[1])[0]: int(o.values[0])
            for o in doc.root.first("Objects").all("Model")}


def _oo(child: int, parent: int) -> bytes:
    return b"S\x02\x00\x00\x00OOL" + struct.pack("<q", child) + b"L" + struct.pack("<q", parent)


def _check(err: FbxParseError, path: Path, *, node: str | None = None) -> None:
    msg = str(err)
    assert str(path) in msg
    assert err.path == path
    assert err.offset is not None or err.line is not None, msg
    if node is not None:
        assert err.node_path is not None and node in err.node_path, msg


def test_the_good_file_reads(good: bytes, tmp_path: Path) -> None:
    m = read_fbx(_write(tmp_path, good))["Dan"]
    assert m.n_frames == 40


@pytest.mark.parametrize("cut", [0, 10, 26, 27, 40, 200, 0.5, -300, -200])
def test_truncated(good: bytes, tmp_path: Path, cut: float) -> None:
    n = int(len(good) * cut) if isinstance(cut, float) else (cut if cut >= 0 else len(good) + cut)
    p = _write(tmp_path, good[:n])
    with pytest.raises(FbxParseError) as ei:
        read_fbx(p)
    msg = str(ei.value)
    assert str(p) in msg
    if n >= 27:
        assert ei.value.offset is not None
        assert "truncated" in msg or "outside its parent" in msg or "null record" in msg


def test_missing_footer_is_tolerated(good: bytes, tmp_path: Path) -> None:
    """The footer after the closing null record carries no data; ufbx ignores it too."""
    end = good.rindex(bytes.fromhex("fabcab09d0c8d466b176fb831cf7267e"))
    m = read_fbx(_write(tmp_path, good[:end]))["Dan"]
    assert m.n_frames == 40


def test_wrong_magic(good: bytes, tmp_path: Path) -> None:
    p = _write(tmp_path, b"Kaydara FBX Binarx  " + good[20:])
    with pytest.raises(FbxParseError, match="not an FBX file") as ei:
        read_fbx(p)
    assert ei.value.offset == 0
    p = _write(tmp_path, good[:21] + b"\x00\x00" + good[23:], "header.fbx")
    with pytest.raises(FbxParseError, match="header is corrupt") as ei:
        read_fbx(p)
    assert ei.value.offset == 21
    with pytest.raises(FbxParseError, match="not an FBX file"):
        read_fbx(_write(tmp_path, b"hello world\n", "text.fbx"))
    with pytest.raises(FbxParseError, match="empty"):
        read_fbx(_write(tmp_path, b"", "empty.fbx"))


def _array_payload(data: bytes, name: bytes, nth: int = 0) -> tuple[int, int, int]:
    """(offset of the array's type code, its length field offset, payload offset)."""
    pos = -1
    for _ in range(nth + 1):
        pos = data.index(bytes([len(name)]) + name, pos + 1)
    code_at = pos + 1 + len(name)
    return code_at, code_at + 1, code_at + 13


def _corrupt_zlib(data: bytes, name: bytes = b"KeyValueFloat") -> bytes:
    """``data`` with the first zlib-encoded array named ``name`` scrambled past its zlib header."""
    code_at, _, payload = _array_payload(data, name)
    _, enc, nbytes = struct.unpack_from("<III", data, code_at + 1)
    assert enc == 1
    bad = bytearray(data)
    for k in range(2, min(nbytes, 40)):
        bad[payload + k] ^= 0x5A
    return bytes(bad)


def test_corrupt_zlib_array(good: bytes, tmp_path: Path) -> None:
    p = _write(tmp_path, _corrupt_zlib(good))
    with pytest.raises(FbxParseError, match="zlib") as ei:
        read_fbx(p)
    _check(ei.value, p, node="KeyValueFloat")
    assert "AnimationCurve" in ei.value.node_path


def test_absurd_array_length(good: bytes, tmp_path: Path) -> None:
    code_at, length_at, _ = _array_payload(good, b"KeyTime")
    bad = bytearray(good)
    struct.pack_into("<I", bad, length_at, 0x7FFFFFFF)
    p = _write(tmp_path, bytes(bad))
    with pytest.raises(FbxParseError, match="impossible") as ei:  # refused before allocating
        read_fbx(p)
    _check(ei.value, p, node="KeyTime")
    # a raw (uncompressed) array whose length disagrees with its byte count
    _, length_at, _ = _array_payload(good, b"KeyAttrFlags")
    bad = bytearray(good)
    struct.pack_into("<I", bad, length_at, 1_000_000_000)
    p = _write(tmp_path, bytes(bad), "raw.fbx")
    with pytest.raises(FbxParseError, match="needs 4000000000 bytes") as ei:
        read_fbx(p)
    _check(ei.value, p, node="KeyAttrFlags")


def test_connection_to_missing_object(good: bytes, tmp_path: Path) -> None:
    ids = _model_ids(good, tmp_path)
    rec = _oo(ids["Dan:Spine"], ids["Dan:Hips"])
    assert good.count(rec) == 1
    p = _write(tmp_path, good.replace(rec, _oo(ids["Dan:Spine"], 987654321)))
    with pytest.raises(FbxParseError, match="does not exist") as ei:
        read_fbx(p)
    _check(ei.value, p, node="Connections")
    assert "987654321" in str(ei.value)


def test_cyclic_parent_graph(good: bytes, tmp_path: Path) -> None:
    ids = _model_ids(good, tmp_path)
    rec = _oo(ids["Dan:Hips"], 0)
    assert good.count(rec) == 1
    p = _write(tmp_path, good.replace(rec, _oo(ids["Dan:Hips"], ids["Dan:Head"])))
    with pytest.raises(FbxParseError, match="cyclic") as ei:
        read_fbx(p)
    _check(ei.value, p, node="Model")


def test_animation_stack_without_curves(tmp_path: Path) -> None:
    models = [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (0, 3, 0)})]
    layers = [Layer([Anim(0, "Lcl Rotation", [None, None, None], (10.0, 20.0, 30.0))])]
    p = binary_scene(tmp_path / "nocurves.fbx", models, layers, stop=10)
    with pytest.raises(FbxParseError, match="has no curves") as ei:
        read_fbx(p, strict=True)
    _check(ei.value, p, node="AnimationStack")
    # leniently (as ufbx), the curve node's defaults give a static pose, recorded in the notes
    m = read_fbx(p)["nocurves"]
    assert m.n_frames == 11
    assert any("has no curves" in n for n in m.notes)
    assert np.allclose(m.local_rotations, m.local_rotations[0])


def test_no_stack_gives_one_rest_frame(tmp_path: Path) -> None:
    models = [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (0, 3, 0)})]
    m = read_fbx(binary_scene(tmp_path / "rest.fbx", models, [], stop=0))["rest"]
    assert m.n_frames == 1
    np.testing.assert_allclose(m.world_positions()[0, 1], [0, 0.03, 0])


def test_unsupported_versions(good: bytes, tmp_path: Path) -> None:
    p = _write(tmp_path, good[:23] + struct.pack("<I", 5000) + good[27:])
    with pytest.raises(FbxParseError, match="5000 is not supported") as ei:
        read_fbx(p)
    assert ei.value.offset == 23
    ascii5 = b"; FBX 5.0.0 project file\nFBXHeaderExtension:  {\n\tFBXVersion: 5000\n}\n"
    p = _write(tmp_path, ascii5, "old.fbx")
    with pytest.raises(FbxParseError, match="5000 is not supported") as ei:
        read_fbx(p)
    assert ei.value.line == 1


def test_ascii_errors_name_the_line(tmp_path: Path) -> None:
    head = "; FBX 7.4.0 project file\nFBXHeaderExtension:  {\n\tFBXVersion: 7400\n}\n"
    p = _write(tmp_path, (head + "Objects:  {\n\tModel: 1, \"Model::A\", \"LimbNode\" {\n").encode(),
               "open.fbx")
    with pytest.raises(FbxParseError, match="missing '}'") as ei:
        read_fbx(p)
    assert ei.value.line == 7
    p = _write(tmp_path, (head + "Objects:  {\n\tV: *3 {\n\t\ta: 1,2\n\t}\n}\n").encode(), "count.fbx")
    with pytest.raises(FbxParseError, match=r"\*3") as ei:
        read_fbx(p)
    assert ei.value.line == 6 and "Objects/V" in ei.value.node_path
    p = _write(tmp_path, (head + "Objects:  {\n\tV: 1 ? 2\n}\n").encode(), "char.fbx")
    with pytest.raises(FbxParseError, match="unexpected character") as ei:
        read_fbx(p)
    assert ei.value.line == 6
    p = _write(tmp_path, (head + "}\n").encode(), "close.fbx")
    with pytest.raises(FbxParseError, match="without a matching") as ei:
        read_fbx(p)
    assert ei.value.line == 5


def test_nesting_too_deep(tmp_path: Path) -> None:
    node = _Node("Leaf", _I32(1))
    for _ in range(80):
        node = _Node("N", children=[node])
    enc = _Encoder()
    enc.buf += _MAGIC + struct.pack("<I", 7400)
    enc.node(node)
    p = _write(tmp_path, enc.finish(7400), "deep.fbx")
    with pytest.raises(FbxParseError, match="nested deeper than 64") as ei:
        read_fbx(p)
    _check(ei.value, p, node="N/N/N")


def test_a_file_without_skeleton(tmp_path: Path) -> None:
    models = [SceneModel("Box", cls="Mesh")]
    p = binary_scene(tmp_path / "mesh.fbx", models, [], stop=0)
    with pytest.raises(FbxParseError, match="no skeleton") as ei:
        read_fbx(p)
    assert isinstance(ei.value, InputError)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(st.data())
def test_random_damage_is_an_fbx_parse_error_or_reads(good: bytes, tmp_path: Path,
                                                     data: st.DataObject) -> None:
    buf = bytearray(good)
    kind = data.draw(st.sampled_from(["flip", "truncate", "splice", "zero"]))
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(buf) - 1))
            buf[i] = data.draw(st.integers(0, 255))
    elif kind == "truncate":
        buf = buf[: data.draw(st.integers(0, len(buf) - 1))]
    elif kind == "splice":
        i = data.draw(st.integers(0, len(buf) - 1))
        j = data.draw(st.integers(0, len(buf) - 1))
        buf[i:i] = buf[j:j + data.draw(st.integers(1, 64))]
    else:
        i = data.draw(st.integers(0, len(buf) - 1))
        buf[i:i + 8] = b"\x00" * 8
    p = _write(tmp_path, bytes(buf), "fuzz.fbx")
    try:
        read_fbx(p)
    except FbxParseError as err:
        assert str(p) in str(err)
