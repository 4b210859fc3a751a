"""Hostile FBX values: each case is an ``FbxParseError`` naming the file, the place (byte
offset or line, node path) and what was expected; never a crash, a raw exception wrapped as
"malformed FBX content", silently NaN data, or an allocation out of proportion to the file.

Every file is generated here, from one small scene (a joint, a stack, a layer, a rotation
curve) written either as binary FBX 7.4 (the writer's record encoder) or as ASCII FBX 7.4 (a
serialiser of the same node tree), then damaged in one place: run counts whose int64 sum wraps
around, a zero-length zlib array that inflates without limit, NaN / infinite keys and
properties, arrays where an id belongs, duplicate names that collide with a renamed one, and a
tiny file whose stack spans many frames.
"""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import tracemalloc
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hands_data.errors import FbxParseError
from hands_data.io.fbx import read_fbx
from hands_data.io.fbx.curves import KTIME_PER_SECOND
from hands_data.io.fbx.writer import _F64, _I32, _I64, _MAGIC, _Encoder, _Node

from .test_fbx_scenes import Anim, Curve, Layer, SceneModel, ascii61_scene

REPO = Path(__file__).resolve().parents[1]
SECOND = KTIME_PER_SECOND
INF = float("inf")
NAN = float("nan")


# ---------------------------------------------------------------------------------------------
# one small scene as a node tree, written as binary or ASCII FBX 7.4
# ---------------------------------------------------------------------------------------------
class _RawValue(bytes):
    """A value written byte for byte (type code included) by the binary encoder."""


class _Enc(_Encoder):
    def value(self, v: object) -> bytes:
        if isinstance(v, _RawValue):
            return bytes(v)
        return super().value(v)


def _P(parent: _Node, name: str, ptype: str, *values: object) -> _Node:
    return parent.add("P", name, ptype, "", "", *values)


def _scene(*, models: tuple[str, ...] = ("Hips",), stop: int = SECOND,
           refs: object = None, flags: object = None, data: object = None,
           values: object = None) -> list[_Node]:
    """Top-level nodes; ``models`` after the first are children of the first."""
    head = _Node("FBXHeaderExtension")
    head.add("FBXHeaderVersion", _I32(1003))
    head.add("FBXVersion", _I32(7400))
    gs = _Node("GlobalSettings")
    gs.add("Version", _I32(1000))
    gp = gs.add("Properties70")
    for name, v in (("UpAxis", 1), ("UpAxisSign", 1), ("FrontAxis", 2), ("FrontAxisSign", 1),
                    ("CoordAxis", 0), ("CoordAxisSign", 1)):
        _P(gp, name, "int", _I32(v))
    _P(gp, "UnitScaleFactor", "double", _F64(1.0))
    _P(gp, "TimeMode", "enum", _I32(11))
    objs = _Node("Objects")
    conns = _Node("Connections")
    for i, name in enumerate(models):
        m = objs.add("Model", _I64(10 + i), f"{name}\x00\x01Model", "LimbNode")
        m.add("Version", _I32(232))
        m.add("Properties70")
        conns.add("C", "OO", _I64(10 + i), _I64(0 if i == 0 else 10))
    st = objs.add("AnimationStack", _I64(100), "Take\x00\x01AnimStack", "")
    sp = st.add("Properties70")
    _P(sp, "LocalStart", "KTime", _I64(0))
    _P(sp, "LocalStop", "KTime", _I64(stop))
    objs.add("AnimationLayer", _I64(101), "Base\x00\x01AnimLayer", "").add("Properties70")
    cn = objs.add("AnimationCurveNode", _I64(102), "R\x00\x01AnimCurveNode", "")
    cp = cn.add("Properties70")
    for comp in "XYZ":
        _P(cp, f"d|{comp}", "Number", _F64(0.0))
    c = objs.add("AnimationCurve", _I64(103), "\x00\x01AnimCurve", "")
    c.add("Default", _F64(0.0))
    c.add("KeyVer", _I32(4009))
    c.add("KeyTime", np.array([0, stop // 2, stop], dtype="<i8"))
    c.add("KeyValueFloat", np.asarray(values if values is not None else [0, 10, 20], dtype="<f4"))
    c.add("KeyAttrFlags", np.asarray(flags if flags is not None else [4], dtype="<i4"))
    c.add("KeyAttrDataFloat", np.asarray(data if data is not None else [0, 0, 0, 0], dtype="<f4"))
    c.add("KeyAttrRefCount", np.asarray(refs if refs is not None else [3], dtype="<i8"))
    for a, b in ((100, 0), (101, 100), (102, 101)):
        conns.add("C", "OO", _I64(a), _I64(b))
    conns.add("C", "OP", _I64(102), _I64(10), "Lcl Rotation")
    conns.add("C", "OP", _I64(103), _I64(102), "d|X")
    return [head, gs, objs, conns]


def _find(nodes: list[_Node], *path: str) -> _Node:
    """The first node along ``path``; a ``P`` step is written ``P:name``."""
    cur: list[_Node] = nodes
    node = None
    for step in path:
        name, _, prop = step.partition(":")
        node = next(n for n in cur if n.name == name and (not prop or n.values[0] == prop))
        cur = node.children
    assert node is not None
    return node


def _binary(nodes: list[_Node]) -> bytes:
    enc = _Enc()
    enc.buf += _MAGIC + struct.pack("<I", 7400)
    for n in nodes:
        enc.node(n)
    return enc.finish(7400)


def _ascii_value(v: object) -> str:
    if isinstance(v, str):
        if "\x00\x01" in v:
            name, _, cls = v.partition("\x00\x01")
            v = f"{cls}::{name}"
        return f'"{v}"'
    if isinstance(v, float):
        if np.isnan(v):
            raise ValueError("ASCII FBX has no NaN")
        return "1e999" if v == INF else "-1e999" if v == -INF else repr(v)
    return str(int(v))  # type: ignore[call-overload]


def _ascii_node(n: _Node, depth: int, out: list[str]) -> None:
    pad = "\t" * depth
    if len(n.values) == 1 and isinstance(n.values[0], np.ndarray):
        a = n.values[0]
        items = ",".join(_ascii_value(x.item()) for x in a)
        out.append(f"{pad}{n.name}: *{a.shape[0]} {{")
        out.append(f"{pad}\ta: {items}")
        out.append(f"{pad}}}")
        return
    vals = ", ".join(_ascii_value(v) for v in n.values)
    if n.children or not n.values:
        out.append(f"{pad}{n.name}: {vals} {{")
        for c in n.children:
            _ascii_node(c, depth + 1, out)
        out.append(f"{pad}}}")
    else:
        out.append(f"{pad}{n.name}: {vals}")


def _ascii(nodes: list[_Node]) -> bytes:
    out = ["; FBX 7.4.0 project file"]
    for n in nodes:
        _ascii_node(n, 0, out)
    return ("\n".join(out) + "\n").encode()


def _write(tmp_path: Path, nodes: list[_Node], fmt: str, name: str = "bad.fbx") -> Path:
    p = tmp_path / name
    p.write_bytes(_binary(nodes) if fmt == "binary" else _ascii(nodes))
    return p


def _expect(p: Path, node: str, *problem: str) -> FbxParseError:
    """Reading ``p`` fails with an FbxParseError at a node path containing ``node``."""
    with pytest.raises(FbxParseError) as ei:
        read_fbx(p)
    err = ei.value
    msg = str(err)
    assert "malformed FBX content" not in msg, msg
    assert str(p) in msg
    assert err.offset is not None or err.line is not None, msg
    assert err.node_path is not None and node in err.node_path, msg
    for part in problem:
        assert part in msg, msg
    return err


def test_the_scene_reads_in_both_formats(tmp_path: Path) -> None:
    for fmt in ("binary", "ascii"):
        m = read_fbx(_write(tmp_path, _scene(), fmt, f"good_{fmt}.fbx"))[f"good_{fmt}"]
        assert m.n_frames == 25
        assert np.isfinite(m.local_rotations).all()


# ---------------------------------------------------------------------------------------------
# 1. KeyAttrRefCount: run counts whose int64 sum wraps around used to overrun np.repeat
# ---------------------------------------------------------------------------------------------
_WRAP = [2**63 - 1, 2**63 - 1, 5]  # sums to 3 (the key count) modulo 2**64


def test_wrapping_run_counts_are_rejected_not_a_segfault(tmp_path: Path) -> None:
    files = [_write(tmp_path, _scene(refs=_WRAP, flags=[4, 4, 4], data=[0] * 12), fmt,
                    f"wrap_{fmt}.fbx") for fmt in ("binary", "ascii")]
    code = (
        "import sys\n"
        "from hands_data.errors import FbxParseError\n"
        "from hands_data.io.fbx import read_fbx\n"
        "for f in sys.argv[1:]:\n"
        "    try:\n"
        "        read_fbx(f)\n"
        "        print('READ', f)\n"
        "    except FbxParseError as e:\n"
        "        print('ERR', e.node_path, '|', e.problem)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", code, *map(str, files)], capture_output=True,
                       text=True, env=env, cwd=REPO, timeout=120)
    assert r.returncode == 0, f"reader crashed (rc {r.returncode}): {r.stderr[-2000:]}"
    lines = r.stdout.splitlines()
    assert len(lines) == 2, r.stdout
    for line in lines:
        assert line.startswith("ERR") and "KeyAttrRefCount" in line, line
        assert "expected a key count in 0..3" in line, line


@pytest.mark.parametrize("fmt", ["binary", "ascii"])
@pytest.mark.parametrize(("refs", "problem"), [
    ([-1, 2, 2], "KeyAttrRefCount[0] is -1"),
    ([1, 4, -2], "KeyAttrRefCount[1] is 4"),
    ([1, 1, 2], "runs cover 4 keys, KeyTime has 3"),
])
def test_bad_run_counts(tmp_path: Path, fmt: str, refs: list[int], problem: str) -> None:
    p = _write(tmp_path, _scene(refs=refs, flags=[4, 4, 4], data=[0] * 12), fmt)
    _expect(p, "AnimationCurve", problem)


# ---------------------------------------------------------------------------------------------
# 2. a zero-length zlib array must not inflate without limit
# ---------------------------------------------------------------------------------------------
def test_zero_length_zlib_array_is_not_inflated(tmp_path: Path) -> None:
    bomb = zlib.compress(b"\0" * (32 << 20), 9)  # 32 MiB of zeros in ~32 KB
    nodes = _scene()
    geo = _find(nodes, "Objects").add("Geometry", _I64(200), "g\x00\x01Geometry", "Mesh")
    geo.add("Vertices", _RawValue(b"d" + struct.pack("<III", 0, 1, len(bomb)) + bomb))
    p = _write(tmp_path, nodes, "binary")
    assert p.stat().st_size * 1100 > 32 << 20  # the file-size inflate budget alone allows it
    tracemalloc.start()
    try:
        with pytest.raises(FbxParseError) as ei:
            read_fbx(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    err = ei.value
    assert err.offset is not None and err.node_path is not None
    assert "Geometry" in err.node_path and "Vertices" in err.node_path
    assert "should inflate to 0 bytes" in str(err) and "more than that" in str(err)
    assert peak < 8 << 20, f"peak {peak} bytes while rejecting a zero-length array"


def test_zlib_array_longer_than_its_header_is_rejected(tmp_path: Path) -> None:
    raw = np.arange(64, dtype="<f8").tobytes()
    z = zlib.compress(raw)
    nodes = _scene()
    geo = _find(nodes, "Objects").add("Geometry", _I64(200), "g\x00\x01Geometry", "Mesh")
    geo.add("Vertices", _RawValue(b"d" + struct.pack("<III", 8, 1, len(z)) + z))
    with pytest.raises(FbxParseError, match="should inflate to 64 bytes") as ei:
        read_fbx(_write(tmp_path, nodes, "binary"))
    assert ei.value.offset is not None


# ---------------------------------------------------------------------------------------------
# 3. non-finite key values and tangents
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("fmt", "bad"), [("binary", NAN), ("binary", INF), ("binary", -INF),
                                          ("ascii", INF), ("ascii", -INF)])
def test_non_finite_key_value(tmp_path: Path, fmt: str, bad: float) -> None:
    p = _write(tmp_path, _scene(values=[0.0, bad, 20.0]), fmt)
    err = _expect(p, "AnimationCurve", "KeyValueFloat[1]", "expected a finite number")
    assert err.node_path is not None and err.node_path.endswith("KeyValueFloat")


@pytest.mark.parametrize("fmt", ["binary", "ascii"])
def test_non_finite_cubic_slope(tmp_path: Path, fmt: str) -> None:
    # cubic, user tangents (0x8 | 0x400): the first key's right slope is infinite
    p = _write(tmp_path, _scene(refs=[1, 2], flags=[0x408, 0x408],
                                data=[INF, 0, 0, 0, 0, 0, 0, 0]), fmt)
    _expect(p, "AnimationCurve", "cubic segment from key 0 to key 1", "non-finite tangent")


def test_huge_key_time_in_a_61_take(tmp_path: Path) -> None:
    models = [SceneModel("A")]
    layers = [Layer([Anim(0, "Lcl Rotation", [Curve([0, 48], [0, 90]), None, None])])]
    p = ascii61_scene(tmp_path / "take.fbx", models, layers)
    text = p.read_text()
    assert "Key: 0,0.0,L," in text
    p.write_text(text.replace("Key: 0,0.0,L,", "Key: " + "9" * 400 + ",0.0,L,"))
    _expect(p, "Channel", "key 0: expected a finite number (time) in Key")


# ---------------------------------------------------------------------------------------------
# 4. non-finite, huge or ill-typed property values and ids
# ---------------------------------------------------------------------------------------------
def _set_gs(name: str, ptype: str, value: object) -> Callable[[list[_Node]], None]:
    def f(nodes: list[_Node]) -> None:
        gp = _find(nodes, "GlobalSettings", "Properties70")
        for p in gp.children:
            if p.values[0] == name:
                p.values[4] = value
                return
        _P(gp, name, ptype, value)
    return f


def _custom_fps(fps: float) -> Callable[[list[_Node]], None]:
    def f(nodes: list[_Node]) -> None:
        _set_gs("TimeMode", "enum", _I32(14))(nodes)
        _set_gs("CustomFrameRate", "double", _F64(fps))(nodes)
    return f


def _model_prop(name: str, value: object) -> Callable[[list[_Node]], None]:
    def f(nodes: list[_Node]) -> None:
        _P(_find(nodes, "Objects", "Model", "Properties70"), name, "enum", value)
    return f


def _layer_prop(name: str, value: object) -> Callable[[list[_Node]], None]:
    def f(nodes: list[_Node]) -> None:
        _P(_find(nodes, "Objects", "AnimationLayer", "Properties70"), name, "enum", value)
    return f


def _extrapolation(type_: object, rep: object = None) -> Callable[[list[_Node]], None]:
    def f(nodes: list[_Node]) -> None:
        e = _find(nodes, "Objects", "AnimationCurve").add("Post-Extrapolation")
        e.add("Type", type_)
        if rep is not None:
            e.add("Repetition", rep)
    return f


def _model_id_array(nodes: list[_Node]) -> None:
    _find(nodes, "Objects", "Model").values[0] = np.array([1, 2], dtype="<i8")


def _connection_id_array(nodes: list[_Node]) -> None:
    _find(nodes, "Connections", "C").values[1] = np.array([1, 2], dtype="<i8")


_PROPERTY_CASES = {
    "custom_fps_tiny": ("ascii", _custom_fps(1e-300), "P['CustomFrameRate']", "frame rate between"),
    "custom_fps_huge": ("binary", _custom_fps(1e300), "P['CustomFrameRate']", "frame rate between"),
    "time_mode_inf": ("ascii", _set_gs("TimeMode", "enum", _F64(INF)), "P['TimeMode']",
                      "'TimeMode' must be an integer"),
    "time_mode_nan": ("binary", _set_gs("TimeMode", "enum", _F64(NAN)), "P['TimeMode']",
                      "'TimeMode' must be an integer"),
    "up_axis_inf": ("ascii", _set_gs("UpAxis", "int", _F64(INF)), "P['UpAxis']",
                    "'UpAxis' must be an integer"),
    "up_axis_sign_nan": ("binary", _set_gs("UpAxisSign", "int", _F64(NAN)), "P['UpAxisSign']",
                         "'UpAxisSign' must be a finite number"),
    "rotation_order_inf": ("ascii", _model_prop("RotationOrder", _F64(INF)), "P['RotationOrder']",
                           "'RotationOrder' must be an integer"),
    "rotation_order_huge": ("binary", _model_prop("RotationOrder", _F64(1e300)),
                            "P['RotationOrder']", "'RotationOrder' must be an integer"),
    "blend_mode_nan": ("binary", _layer_prop("BlendMode", _F64(NAN)), "P['BlendMode']",
                       "'BlendMode' must be an integer"),
    "blend_mode_inf": ("ascii", _layer_prop("BlendMode", _F64(INF)), "P['BlendMode']",
                       "'BlendMode' must be an integer"),
    "extrapolation_type_nan": ("binary", _extrapolation(_F64(NAN)), "Post-Extrapolation/Type",
                               "Type (a character code) must be a finite number"),
    "extrapolation_type_inf": ("ascii", _extrapolation(_F64(INF)), "Post-Extrapolation/Type",
                               "Type (a character code) must be a finite number"),
    "extrapolation_repetition_inf": ("ascii", _extrapolation(_I32(ord("R")), _F64(INF)),
                                     "Post-Extrapolation/Repetition",
                                     "Repetition must be an integer"),
    "model_id_array": ("binary", _model_id_array, "Objects/Model", "the id of Model is an array"),
    "connection_id_array": ("binary", _connection_id_array, "Connections/C",
                            "the source of a connection is an array"),
}


@pytest.mark.parametrize("case", list(_PROPERTY_CASES))
def test_bad_property_values(tmp_path: Path, case: str) -> None:
    fmt, damage, node, problem = _PROPERTY_CASES[case]
    nodes = _scene()
    damage(nodes)
    _expect(_write(tmp_path, nodes, fmt), node, problem)


# ---------------------------------------------------------------------------------------------
# 5. a renamed duplicate must not collide with a name the file already has
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["binary", "ascii"])
def test_duplicate_names_are_renamed_to_free_names(tmp_path: Path, fmt: str) -> None:
    p = _write(tmp_path, _scene(models=("A:Dup", "A:Dup", "A:Dup#1")), fmt)
    m = read_fbx(p)["A"]
    assert len(set(m.joint_names)) == 3
    assert set(m.joint_names) == {"Dup", "Dup#1", "Dup#2"}
    assert m.joint_names[2] == "Dup#1"  # the file's own "Dup#1" keeps its name
    assert any("renamed 'Dup#2'" in n for n in m.notes)


# ---------------------------------------------------------------------------------------------
# 6. frames x nodes sampled are bounded by the file size
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["binary", "ascii"])
def test_a_tiny_file_cannot_ask_for_many_frames(tmp_path: Path, fmt: str) -> None:
    p = _write(tmp_path, _scene(stop=100_000 * SECOND // 24), fmt)  # 100 001 frames at 24 fps
    assert p.stat().st_size < 5_000
    _expect(p, "AnimationStack", "100001 frames of 1 nodes", "byte file can hold")
