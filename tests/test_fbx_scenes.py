"""Builders for synthetic FBX scenes (binary 7.4 and ASCII 6.1) used by the FBX tests.

``binary_scene`` writes arbitrary models, properties, curves (any interpolation flags and
tangent data) and layers with the writer's own record encoder, so the tests can exercise the
whole transform stack and every curve mode against ufbx. ``ascii61_scene`` writes the same
scene description as an FBX 6.1 ASCII file (``Properties60``, ``Connect`` by name, ``Takes``
with ``Channel``/``Key`` lists) for the 6.1-vs-7.4 twin test. The few tests here check the
builders themselves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hands_data.io.fbx.curves import KTIME_PER_SECOND
from hands_data.io.fbx.writer import _F64, _I32, _I64, _MAGIC, _Encoder, _Node, _p

FPS = 24
TICK = KTIME_PER_SECOND // FPS


@dataclass
class Curve:
    """Keys in frames (may be fractional), values, and per-key FBX attributes."""

    frames: list[float]
    values: list[float]
    flags: list[int] | int = 0x4
    data: list[tuple[float, float, float, float]] | None = None
    pre: tuple[str, int] | None = None  # extrapolation (mode letter, repetition)
    post: tuple[str, int] | None = None

    def ticks(self) -> np.ndarray:
        return np.round(np.asarray(self.frames, dtype=np.float64) * TICK).astype(np.int64)


@dataclass
class Anim:
    node: int
    prop: str
    curves: list[Curve | None]
    default: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class Layer:
    anims: list[Anim]
    blend_mode: int | None = None
    weight: float | None = None


@dataclass
class SceneModel:
    name: str
    parent: int = -1
    cls: str = "LimbNode"
    props: dict[str, tuple] = field(default_factory=dict)


def _prop_type(name: str, v: tuple) -> tuple[str, str, str]:
    if name in ("Lcl Translation", "Lcl Rotation", "Lcl Scaling"):
        return name, "", "A"
    if name in ("RotationOrder", "InheritType"):
        return "enum", "", ""
    if name == "RotationActive":
        return "bool", "", ""
    return "Vector3D", "Vector", ""


def binary_scene(path: Path, models: list[SceneModel], layers: list[Layer],
                 *, start: float = 0.0, stop: float = 48.0, unit_scale: float = 1.0,
                 up: tuple[int, int] = (1, 1), front: tuple[int, int] = (2, 1),
                 coord: tuple[int, int] = (0, 1), take: str = "Take 001") -> Path:
    """Write a binary FBX 7.4 scene; ``start``/``stop`` in frames at 24 fps."""
    ids = iter(range(5_000_000, 2**40))
    objs = _Node("Objects")
    conns = _Node("Connections")
    mids = [next(ids) for _ in models]
    for i, m in enumerate(models):
        if m.cls in ("LimbNode", "Null", "Root"):
            aid = next(ids)
            a = objs.add("NodeAttribute", _I64(aid), f"{m.name}\x00\x01NodeAttribute", m.cls)
            a.add("TypeFlags", "Skeleton" if m.cls == "LimbNode" else "Null")
            conns.add("C", "OO", _I64(aid), _I64(mids[i]))
        node = objs.add("Model", _I64(mids[i]), f"{m.name}\x00\x01Model", m.cls)
        node.add("Version", _I32(232))
        pp = node.add("Properties70")
        for name, v in m.props.items():
            ptype, label, flags = _prop_type(name, v)
            vals = [_I32(int(x)) for x in v] if ptype in ("enum", "bool") else [_F64(float(x)) for x in v]
            _p(pp, name, ptype, label, flags, *vals)
        conns.add("C", "OO", _I64(mids[i]), _I64(mids[m.parent] if m.parent >= 0 else 0))
    sid = next(ids)
    st = objs.add("AnimationStack", _I64(sid), f"{take}\x00\x01AnimStack", "")
    sp = st.add("Properties70")
    _p(sp, "LocalStart", "KTime", "Time", "", _I64(int(round(start * TICK))))
    _p(sp, "LocalStop", "KTime", "Time", "", _I64(int(round(stop * TICK))))
    for li, layer in enumerate(layers):
        lid = next(ids)
        ln = objs.add("AnimationLayer", _I64(lid), f"Layer{li}\x00\x01AnimLayer", "")
        lp = ln.add("Properties70")
        if layer.blend_mode is not None:
            _p(lp, "BlendMode", "enum", "", "", _I32(layer.blend_mode))
        if layer.weight is not None:
            _p(lp, "Weight", "Number", "", "A", _F64(layer.weight))
        conns.add("C", "OO", _I64(lid), _I64(sid))
        for an in layer.anims:
            cid = next(ids)
            cn = objs.add("AnimationCurveNode", _I64(cid), "\x00\x01AnimCurveNode", "")
            cp = cn.add("Properties70")
            for c, comp in enumerate("XYZ"):
                _p(cp, f"d|{comp}", "Number", "", "A", _F64(an.default[c]))
            conns.add("C", "OO", _I64(cid), _I64(lid))
            conns.add("C", "OP", _I64(cid), _I64(mids[an.node]), an.prop)
            for c, crv in enumerate(an.curves):
                if crv is None:
                    continue
                kid = next(ids)
                k = objs.add("AnimationCurve", _I64(kid), "\x00\x01AnimCurve", "")
                k.add("Default", _F64(0.0))
                k.add("KeyVer", _I32(4009))
                k.add("KeyTime", crv.ticks().astype("<i8"))
                k.add("KeyValueFloat", np.asarray(crv.values, dtype="<f4"))
                n = len(crv.frames)
                flags = [crv.flags] * n if isinstance(crv.flags, int) else list(crv.flags)
                data = crv.data if crv.data is not None else [(0.0, 0.0, 0.0, 0.0)] * n
                raw = np.zeros((n, 4), dtype="<f4")
                for r, row in enumerate(data):
                    raw[r] = row
                packed = [row[2] for row in data]
                for r, w in enumerate(packed):
                    if isinstance(w, int):  # packed weights given as raw uint32 bits
                        raw[r, 2] = np.array([w], dtype="<u4").view("<f4")[0]
                k.add("KeyAttrFlags", np.asarray(flags, dtype="<i4"))
                k.add("KeyAttrDataFloat", raw.reshape(-1))
                k.add("KeyAttrRefCount", np.ones(n, dtype="<i4"))
                for nm, ex in (("Pre-Extrapolation", crv.pre), ("Post-Extrapolation", crv.post)):
                    if ex is not None:
                        e = k.add(nm)
                        e.add("Type", _I32(ord(ex[0])))
                        e.add("Repetition", _I32(ex[1]))
                conns.add("C", "OP", _I64(kid), _I64(cid), f"d|{'XYZ'[c]}")
    gs = _Node("GlobalSettings")
    gs.add("Version", _I32(1000))
    gp = gs.add("Properties70")
    for name, (ax, sg) in (("UpAxis", up), ("FrontAxis", front), ("CoordAxis", coord)):
        _p(gp, name, "int", "Integer", "", _I32(ax))
        _p(gp, name + "Sign", "int", "Integer", "", _I32(sg))
    _p(gp, "UnitScaleFactor", "double", "Number", "", _F64(unit_scale))
    _p(gp, "TimeMode", "enum", "", "", _I32(11))
    head = _Node("FBXHeaderExtension")
    head.add("FBXHeaderVersion", _I32(1003))
    head.add("FBXVersion", _I32(7400))
    docs = _Node("Documents")
    docs.add("Count", _I32(1))
    d = docs.add("Document", _I64(1), "Scene", "Scene")
    d.add("RootNode", _I64(0))
    enc = _Encoder()
    enc.buf += _MAGIC + (7400).to_bytes(4, "little")
    for node in (head, gs, docs, _Node("Definitions", children=[_Node("Version", _I32(100))]),
                 objs, conns):
        enc.node(node)
    path.write_bytes(enc.finish(7400))
    return path


def _fmt(v: float) -> str:
    return repr(float(v))


def ascii61_scene(path: Path, models: list[SceneModel], layers: list[Layer], *,
                  start: float = 0.0, stop: float = 48.0, unit_scale: float = 1.0,
                  take: str = "Take 001") -> Path:
    """Write the same description as FBX 6.1 ASCII (one layer; linear/cubic-user/constant keys)."""
    if len(layers) > 1:
        raise ValueError("FBX 6.1 takes hold one layer")
    out: list[str] = [
        "; FBX 6.1.0 project file",
        "; hands-data test scene",
        "",
        "FBXHeaderExtension:  {",
        "\tFBXHeaderVersion: 1003",
        "\tFBXVersion: 6100",
        "}",
        "",
        "Objects:  {",
    ]
    for m in models:
        out.append(f'\tModel: "Model::{m.name}", "{m.cls}" {{')
        out.append("\t\tVersion: 232")
        out.append("\t\tProperties60:  {")
        for name, v in m.props.items():
            ptype, _, flags = _prop_type(name, v)
            vals = ",".join(str(int(x)) if ptype in ("enum", "bool") else _fmt(x) for x in v)
            out.append(f'\t\t\tProperty: "{name}", "{ptype}", "{flags}",{vals}')
        out.append("\t\t}")
        out.append("\t\tMultiLayer: 0")
        out.append("\t\tShading: Y")
        out.append('\t\tCulling: "CullingOff"')
        if m.cls == "LimbNode":
            out.append('\t\tTypeFlags: "Skeleton"')
        out.append("\t}")
    out += [
        '\tGlobalSettings:  {',
        "\t\tVersion: 1000",
        "\t\tProperties60:  {",
        '\t\t\tProperty: "UpAxis", "int", "",1',
        '\t\t\tProperty: "UpAxisSign", "int", "",1',
        '\t\t\tProperty: "FrontAxis", "int", "",2',
        '\t\t\tProperty: "FrontAxisSign", "int", "",1',
        '\t\t\tProperty: "CoordAxis", "int", "",0',
        '\t\t\tProperty: "CoordAxisSign", "int", "",1',
        f'\t\t\tProperty: "UnitScaleFactor", "double", "",{_fmt(unit_scale)}',
        '\t\t\tProperty: "TimeMode", "enum", "",11',
        "\t\t}",
        "\t}",
        "}",
        "",
        "Connections:  {",
    ]
    for m in models:
        parent = f"Model::{models[m.parent].name}" if m.parent >= 0 else "Model::Scene"
        out.append(f'\tConnect: "OO", "Model::{m.name}", "{parent}"')
    out += ["}", "", "Takes:  {", f'\tCurrent: "{take}"', f'\tTake: "{take}" {{',
            f'\t\tFileName: "{take.replace(" ", "_")}.tak"',
            f"\t\tLocalTime: {int(round(start * TICK))},{int(round(stop * TICK))}",
            f"\t\tReferenceTime: {int(round(start * TICK))},{int(round(stop * TICK))}"]
    short = {"Lcl Translation": "T", "Lcl Rotation": "R", "Lcl Scaling": "S"}
    by_node: dict[int, list[Anim]] = {}
    for an in (layers[0].anims if layers else []):
        by_node.setdefault(an.node, []).append(an)
    for ni, anims in by_node.items():
        out.append(f'\t\tModel: "Model::{models[ni].name}" {{')
        out.append("\t\t\tVersion: 1.1")
        out.append('\t\t\tChannel: "Transform" {')
        for an in anims:
            out.append(f'\t\t\t\tChannel: "{short[an.prop]}" {{')
            for c, comp in enumerate("XYZ"):
                out.append(f'\t\t\t\t\tChannel: "{comp}" {{')
                out.append(f"\t\t\t\t\t\tDefault: {_fmt(an.default[c])}")
                crv = an.curves[c]
                if crv is not None:
                    out.append("\t\t\t\t\t\tKeyVer: 4005")
                    out.append(f"\t\t\t\t\t\tKeyCount: {len(crv.frames)}")
                    parts = []
                    flags = [crv.flags] * len(crv.frames) if isinstance(crv.flags, int) else crv.flags
                    for k, (tk, v) in enumerate(zip(crv.ticks(), crv.values, strict=True)):
                        fl = flags[k]
                        if fl & 0x2:
                            parts.append(f"{int(tk)},{_fmt(np.float32(v))},C,{'n' if fl & 0x100 else 's'}")
                        elif fl & 0x8:
                            d = crv.data[k] if crv.data else (0.0, 0.0, 0.0, 0.0)
                            parts.append(f"{int(tk)},{_fmt(np.float32(v))},U,s,{_fmt(d[0])},{_fmt(d[1])},n")
                        else:
                            parts.append(f"{int(tk)},{_fmt(np.float32(v))},L")
                    out.append("\t\t\t\t\t\tKey: " + ",".join(parts))
                out.append("\t\t\t\t\t}")
            out.append("\t\t\t\t}")
        out.append("\t\t\t}")
        out.append("\t\t}")
    out += ["\t}", "}", ""]
    path.write_text("\n".join(out), encoding="utf-8")
    return path


def test_binary_scene_parses(tmp_path: Path) -> None:
    from hands_data.io.fbx import read_fbx

    models = [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (1.0, 2.0, 3.0)})]
    layers = [Layer([Anim(0, "Lcl Rotation", [None, Curve([0, 48], [0, 90]), None])])]
    m = read_fbx(binary_scene(tmp_path / "s.fbx", models, layers))["s"]
    assert m.joint_names == ("A", "B")
    assert m.n_frames == 49
    np.testing.assert_allclose(m.offsets[1], [0.01, 0.02, 0.03])


def test_ascii61_scene_parses(tmp_path: Path) -> None:
    from hands_data.io.fbx import read_fbx

    models = [SceneModel("A"), SceneModel("B", 0, props={"Lcl Translation": (1.0, 2.0, 3.0)})]
    layers = [Layer([Anim(0, "Lcl Rotation", [None, Curve([0, 48], [0, 90]), None])])]
    m = read_fbx(ascii61_scene(tmp_path / "s.fbx", models, layers))["s"]
    assert m.joint_names == ("A", "B")
    assert m.n_frames == 49
    assert any("FBX 6100 ASCII" in n for n in m.notes)
