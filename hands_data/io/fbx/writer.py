"""Binary FBX 7.4 writer for skeletal animation.

One file holds every actor of a take: each actor's joints are ``LimbNode`` models named
``actor:Joint`` (one namespace per actor), each with a ``LimbNode`` node attribute; one
``AnimationStack``/``AnimationLayer`` holds, per joint, an ``Lcl Rotation`` curve node (Euler
XYZ, degrees, unwrapped over frames) and, where the local translation varies, an
``Lcl Translation`` curve node, with one linearly interpolated key on every frame. Static
properties are the rest pose: ``Lcl Translation`` = ``Motion.offsets``, no rotation. Lengths
are written in ``unit`` (``UnitScaleFactor`` 0.1 for mm), Y up, right-handed; arrays of 128
bytes or more are zlib-compressed. The file ends with the standard FBX footer.

Output is deterministic (fixed ids, creation time and file id) and written atomically.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hands_data.atomic import atomic_write_bytes
from hands_data.domain.conventions import NS_PER_S, UNIT_TO_METRES, LengthUnit
from hands_data.domain.motion import Motion
from hands_data.io.fbx.curves import KTIME_PER_SECOND
from hands_data.kinematics.rotations import rotmat_to_euler

__all__ = ["write_fbx", "FBX_WRITE_VERSION"]

FBX_WRITE_VERSION = 7400
_MAGIC = b"Kaydara FBX Binary  \x00\x1a\x00"
# Constants every FBX SDK-compatible binary file carries (file id, creation time, footer).
_FILE_ID = bytes.fromhex("28b32aebb624ccc2bfc8b02aa92bfcf1")
_CREATION_TIME = "1970-01-01 10:00:00:000"
_FOOT_ID = bytes.fromhex("fabcab09d0c8d466b176fb831cf7267e")
_FOOT_MAGIC = bytes.fromhex("f85a8c6adef5d97eece90ce3758f290b")
_COMPRESS_MIN_BYTES = 128

_TIME_MODES = {120: 1, 100: 2, 60: 3, 50: 4, 48: 5, 30: 6, 25: 10, 24: 11, 1000: 12, 96: 15, 72: 16}
_UNIT_SCALE_FACTOR = {"mm": 0.1, "cm": 1.0, "m": 100.0}


class _I32(int):
    pass


class _I64(int):
    pass


class _F64(float):
    pass


class _Bool(int):
    pass


class _Raw(bytes):
    pass


class _Node:
    __slots__ = ("name", "values", "children")

    def __init__(self, name: str, *values: object, children: list[_Node] | None = None) -> None:
        self.name = name
        self.values = list(values)
        self.children = children if children is not None else []

    def add(self, name: str, *values: object) -> _Node:
        node = _Node(name, *values)
        self.children.append(node)
        return node


class _Encoder:
    """Serialises ``_Node`` trees as FBX 7.4 binary records (32-bit offsets)."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self._zcache: dict[bytes, bytes] = {}

    def value(self, v: object) -> bytes:
        if isinstance(v, np.ndarray):
            return self.array(v)
        if isinstance(v, _Bool):
            return b"C" + bytes([1 if v else 0])
        if isinstance(v, _I64):
            return b"L" + struct.pack("<q", int(v))
        if isinstance(v, _I32):
            return b"I" + struct.pack("<i", int(v))
        if isinstance(v, bool):
            return b"C" + bytes([1 if v else 0])
        if isinstance(v, int):
            return (b"I" + struct.pack("<i", v)) if -(2**31) <= v < 2**31 else (
                b"L" + struct.pack("<q", v))
        if isinstance(v, float):
            return b"D" + struct.pack("<d", v)
        if isinstance(v, _Raw):
            return b"R" + struct.pack("<I", len(v)) + bytes(v)
        if isinstance(v, bytes):
            return b"S" + struct.pack("<I", len(v)) + v
        if isinstance(v, str):
            b = v.encode("utf-8")
            return b"S" + struct.pack("<I", len(b)) + b
        raise TypeError(f"cannot encode {type(v).__name__} in FBX")

    def array(self, a: np.ndarray) -> bytes:
        codes = {np.dtype("<f4"): b"f", np.dtype("<f8"): b"d", np.dtype("<i8"): b"l",
                 np.dtype("<i4"): b"i", np.dtype("u1"): b"b"}
        a = np.ascontiguousarray(a)
        code = codes.get(a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype)
        if code is None:
            raise TypeError(f"cannot encode a {a.dtype} array in FBX")
        raw = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        if len(raw) >= _COMPRESS_MIN_BYTES:
            data = self._zcache.get(raw)
            if data is None:
                data = zlib.compress(raw, 1)
                if len(self._zcache) < 64:
                    self._zcache[raw] = data
            return code + struct.pack("<III", a.shape[0], 1, len(data)) + data
        return code + struct.pack("<III", a.shape[0], 0, len(raw)) + raw

    def node(self, n: _Node) -> None:
        start = len(self.buf)
        props = b"".join(self.value(v) for v in n.values)
        name = n.name.encode("ascii")
        self.buf += struct.pack("<III", 0, len(n.values), len(props))
        self.buf += bytes([len(name)]) + name + props
        if n.children or not n.values:
            for c in n.children:
                self.node(c)
            self.buf += b"\x00" * 13
        struct.pack_into("<I", self.buf, start, len(self.buf))

    def finish(self, version: int) -> bytes:
        self.buf += b"\x00" * 13  # end of the top-level list
        self.buf += _FOOT_ID
        pad = (16 - (len(self.buf) % 16)) % 16 or 16
        self.buf += b"\x00" * pad
        self.buf += struct.pack("<I", version) + b"\x00" * 120 + _FOOT_MAGIC
        if len(self.buf) >= 2**32:
            raise ValueError("FBX 7.4 files are limited to 4 GiB")
        return bytes(self.buf)


def _p(parent: _Node, name: str, ptype: str, label: str, flags: str, *values: object) -> None:
    parent.add("P", name, ptype, label, flags, *values)


def _ktime_per_frame(frame_period_ns: int) -> int:
    return frame_period_ns * KTIME_PER_SECOND // NS_PER_S


def _curve(enc_times: np.ndarray, values: np.ndarray, cid: int) -> _Node:
    n = values.shape[0]
    node = _Node("AnimationCurve", _I64(cid), "\x00\x01AnimCurve", "")
    node.add("Default", _F64(float(values[0]) if n else 0.0))
    node.add("KeyVer", _I32(4009))
    node.add("KeyTime", enc_times)
    node.add("KeyValueFloat", values.astype("<f4"))
    node.add("KeyAttrFlags", np.array([0x4], dtype="<i4"))  # eInterpolationLinear
    node.add("KeyAttrDataFloat", np.zeros(4, dtype="<f4"))
    node.add("KeyAttrRefCount", np.array([n], dtype="<i4"))
    return node


def write_fbx(motions: Mapping[str, Motion], path: str | os.PathLike[str], *,
              unit: LengthUnit = "mm", take: str = "Take 001") -> None:
    """Write ``motions`` (actor name -> Motion, all on the same frame grid) as binary FBX 7.4.

    Joint ``J`` of actor ``A`` becomes the ``LimbNode`` model ``"A:J"`` (no prefix when ``A``
    is empty). Rotations are written as Euler XYZ (FBX ``eEulerXYZ``: ``R = Rz Ry Rx``)
    degrees, unwrapped over frames; translations in ``unit`` (``"mm"`` -> ``UnitScaleFactor``
    0.1, ``"cm"`` -> 1, ``"m"`` -> 100). Every animated channel gets one linear key per frame.
    End sites become leaf ``LimbNode`` joints named ``"<parent>_end"`` (the Blender
    convention the reader maps back to end sites). Raises ``ValueError`` for an unknown unit,
    an empty mapping, or motions with different frame counts or periods.
    """
    if unit not in _UNIT_SCALE_FACTOR:
        raise ValueError(f"unit must be one of {sorted(_UNIT_SCALE_FACTOR)}, got {unit!r}")
    if not motions:
        raise ValueError("write_fbx needs at least one motion")
    items = list(motions.items())
    n_frames = items[0][1].n_frames
    period = items[0][1].frame_period_ns
    for name, m in items:
        if m.n_frames != n_frames or m.frame_period_ns != period:
            raise ValueError(
                f"all motions must share one frame grid: {name!r} has {m.n_frames} frames of "
                f"{m.frame_period_ns} ns, {items[0][0]!r} {n_frames} of {period} ns"
            )
        if n_frames == 0:
            raise ValueError(f"motion {name!r} has no frames")
    to_unit = 1.0 / UNIT_TO_METRES[unit]
    fps = NS_PER_S / period
    tick = _ktime_per_frame(period)
    key_times = (np.arange(n_frames, dtype=np.int64) * np.int64(tick)).astype("<i8")
    stop = int(key_times[-1])

    scene = _Scene(key_times)
    scene.add_stack(take, stop)
    for actor, m in items:
        scene.add_actor(actor, m, to_unit)

    root = [
        _header(),
        _Node("FileId", _Raw(_FILE_ID)),
        _Node("CreationTime", _CREATION_TIME),
        _Node("Creator", "hands-data FBX writer"),
        _global_settings(unit, fps, stop),
        _documents(take),
        _Node("References"),
        _definitions(scene.n_models, scene.n_attrs, scene.n_cnodes, scene.n_curves),
        scene.objects,
        scene.conns,
        _takes(take, stop),
    ]
    enc = _Encoder()
    enc.buf += _MAGIC + struct.pack("<I", FBX_WRITE_VERSION)
    for node in root:
        enc.node(node)
    data = enc.finish(FBX_WRITE_VERSION)
    atomic_write_bytes(Path(path), data)


class _Scene:
    """The ``Objects`` and ``Connections`` of a file being written: object ids drawn in
    order, and the counts of each object type that ``Definitions`` lists."""

    def __init__(self, key_times: np.ndarray) -> None:
        self.key_times = key_times
        self.ids = iter(range(1_000_000_000, 2**62))
        self.objects = _Node("Objects")
        self.conns = _Node("Connections")
        self.n_models = self.n_attrs = self.n_cnodes = self.n_curves = 0
        self.layer_id = 0

    def add_stack(self, take: str, stop: int) -> None:
        """The animation stack ``take`` (from 0 to ``stop`` ticks) and its one layer."""
        objects = self.objects
        stack_id = next(self.ids)
        self.layer_id = next(self.ids)
        stack = objects.add("AnimationStack", _I64(stack_id), f"{take}\x00\x01AnimStack", "")
        sp = stack.add("Properties70")
        for nm in ("LocalStart", "LocalStop", "ReferenceStart", "ReferenceStop"):
            _p(sp, nm, "KTime", "Time", "", _I64(0 if nm.endswith("Start") else stop))
        objects.add("AnimationLayer", _I64(self.layer_id), "BaseLayer\x00\x01AnimLayer", "")
        self.conns.add("C", "OO", _I64(self.layer_id), _I64(stack_id))

    def add_actor(self, actor: str, m: Motion, to_unit: float) -> None:
        """An actor's joints (models, their attributes and animation channels) and end sites."""
        objects, conns, ids = self.objects, self.conns, self.ids
        prefix = f"{actor}:" if actor else ""
        model_ids = [next(ids) for _ in range(m.n_joints)]
        offsets = m.offsets * to_unit
        trans = m.local_translations * to_unit
        euler = rotmat_to_euler(m.local_rotations, "XYZ", extrinsic=True, degrees=True)
        euler = np.rad2deg(np.unwrap(np.deg2rad(euler), axis=0))
        for j, jname in enumerate(m.joint_names):
            mid = model_ids[j]
            aid = next(ids)
            full = prefix + jname
            _add_limb(objects, conns, mid, aid, full, offsets[j])
            self.n_models += 1
            self.n_attrs += 1
            parent = int(m.parents[j])
            conns.add("C", "OO", _I64(mid), _I64(model_ids[parent] if parent >= 0 else 0))
            channels = [("Lcl Rotation", "R", euler[:, j])]
            tr = trans[:, j]
            if np.any(np.abs(tr - offsets[j]) > 1e-9 * max(1.0, float(np.abs(offsets[j]).max()))):
                channels.insert(0, ("Lcl Translation", "T", tr))
            for prop, short, vals in channels:
                self._add_channel(mid, prop, short, vals)
        for e in m.end_sites:
            if not 0 <= e.parent < m.n_joints:
                raise ValueError(f"motion {actor!r}: end site {e.name!r} has no valid parent")
            mid = next(ids)
            aid = next(ids)
            name = prefix + m.joint_names[e.parent] + "_end"
            _add_limb(objects, conns, mid, aid, name, np.asarray(e.offset) * to_unit)
            conns.add("C", "OO", _I64(mid), _I64(model_ids[e.parent]))
            self.n_models += 1
            self.n_attrs += 1

    def _add_channel(self, mid: int, prop: str, short: str, vals: np.ndarray) -> None:
        """An animated property of model ``mid``: a curve node and its X, Y, Z curves."""
        objects, conns = self.objects, self.conns
        cn_id = next(self.ids)
        cn = objects.add("AnimationCurveNode", _I64(cn_id), f"{short}\x00\x01AnimCurveNode", "")
        cp = cn.add("Properties70")
        for c, comp in enumerate("XYZ"):
            _p(cp, f"d|{comp}", "Number", "", "A", _F64(float(vals[0, c])))
        conns.add("C", "OO", _I64(cn_id), _I64(self.layer_id))
        conns.add("C", "OP", _I64(cn_id), _I64(mid), prop)
        self.n_cnodes += 1
        for c, comp in enumerate("XYZ"):
            crv_id = next(self.ids)
            objects.children.append(_curve(self.key_times, np.asarray(vals[:, c]), crv_id))
            conns.add("C", "OP", _I64(crv_id), _I64(cn_id), f"d|{comp}")
            self.n_curves += 1


def _add_limb(objects: _Node, conns: _Node, mid: int, aid: int, name: str,
              offset: np.ndarray) -> None:
    attr = objects.add("NodeAttribute", _I64(aid), f"{name}\x00\x01NodeAttribute", "LimbNode")
    ap = attr.add("Properties70")
    _p(ap, "Size", "double", "Number", "", _F64(1.0))
    attr.add("TypeFlags", "Skeleton")
    model = objects.add("Model", _I64(mid), f"{name}\x00\x01Model", "LimbNode")
    model.add("Version", _I32(232))
    mp = model.add("Properties70")
    _p(mp, "InheritType", "enum", "", "", _I32(1))
    _p(mp, "DefaultAttributeIndex", "int", "Integer", "", _I32(0))
    _p(mp, "Lcl Translation", "Lcl Translation", "", "A",
       _F64(float(offset[0])), _F64(float(offset[1])), _F64(float(offset[2])))
    _p(mp, "Lcl Rotation", "Lcl Rotation", "", "A", _F64(0.0), _F64(0.0), _F64(0.0))
    _p(mp, "Lcl Scaling", "Lcl Scaling", "", "A", _F64(1.0), _F64(1.0), _F64(1.0))
    model.add("Shading", _Bool(1))
    model.add("Culling", "CullingOff")
    conns.add("C", "OO", _I64(aid), _I64(mid))


def _header() -> _Node:
    h = _Node("FBXHeaderExtension")
    h.add("FBXHeaderVersion", _I32(1003))
    h.add("FBXVersion", _I32(FBX_WRITE_VERSION))
    h.add("EncryptionType", _I32(0))
    ts = h.add("CreationTimeStamp")
    for k, v in (("Version", 1000), ("Year", 1970), ("Month", 1), ("Day", 1), ("Hour", 10),
                 ("Minute", 0), ("Second", 0), ("Millisecond", 0)):
        ts.add(k, _I32(v))
    h.add("Creator", "hands-data FBX writer")
    return h


def _global_settings(unit: str, fps: float, stop: int) -> _Node:
    g = _Node("GlobalSettings")
    g.add("Version", _I32(1000))
    p = g.add("Properties70")
    for name, v in (("UpAxis", 1), ("UpAxisSign", 1), ("FrontAxis", 2), ("FrontAxisSign", 1),
                    ("CoordAxis", 0), ("CoordAxisSign", 1), ("OriginalUpAxis", 1),
                    ("OriginalUpAxisSign", 1)):
        _p(p, name, "int", "Integer", "", _I32(v))
    usf = _UNIT_SCALE_FACTOR[unit]
    _p(p, "UnitScaleFactor", "double", "Number", "", _F64(usf))
    _p(p, "OriginalUnitScaleFactor", "double", "Number", "", _F64(usf))
    rate = round(fps)
    mode = _TIME_MODES.get(rate, 14) if abs(fps - rate) < 1e-9 else 14
    _p(p, "TimeMode", "enum", "", "", _I32(mode))
    _p(p, "TimeSpanStart", "KTime", "Time", "", _I64(0))
    _p(p, "TimeSpanStop", "KTime", "Time", "", _I64(stop))
    _p(p, "CustomFrameRate", "double", "Number", "", _F64(fps))
    return g


def _documents(take: str) -> _Node:
    d = _Node("Documents")
    d.add("Count", _I32(1))
    doc = d.add("Document", _I64(999_999_999), "Scene", "Scene")
    p = doc.add("Properties70")
    _p(p, "SourceObject", "object", "", "")
    _p(p, "ActiveAnimStackName", "KString", "", "", take)
    doc.add("RootNode", _I64(0))
    return d


def _definitions(n_models: int, n_attrs: int, n_cnodes: int, n_curves: int) -> _Node:
    d = _Node("Definitions")
    d.add("Version", _I32(100))
    d.add("Count", _I32(1 + n_models + n_attrs + 2 + n_cnodes + n_curves))
    d.add("ObjectType", "GlobalSettings").add("Count", _I32(1))
    mt = d.add("ObjectType", "Model")
    mt.add("Count", _I32(n_models))
    tp = mt.add("PropertyTemplate", "FbxNode").add("Properties70")
    for name in ("Lcl Translation", "Lcl Rotation"):
        _p(tp, name, name, "", "A", _F64(0.0), _F64(0.0), _F64(0.0))
    _p(tp, "Lcl Scaling", "Lcl Scaling", "", "A", _F64(1.0), _F64(1.0), _F64(1.0))
    _p(tp, "RotationOrder", "enum", "", "", _I32(0))
    _p(tp, "InheritType", "enum", "", "", _I32(0))
    for name in ("RotationOffset", "RotationPivot", "ScalingOffset", "ScalingPivot",
                 "PreRotation", "PostRotation"):
        _p(tp, name, "Vector3D", "Vector", "", _F64(0.0), _F64(0.0), _F64(0.0))
    d.add("ObjectType", "NodeAttribute").add("Count", _I32(n_attrs))
    st = d.add("ObjectType", "AnimationStack")
    st.add("Count", _I32(1))
    sp = st.add("PropertyTemplate", "FbxAnimStack").add("Properties70")
    for name in ("LocalStart", "LocalStop", "ReferenceStart", "ReferenceStop"):
        _p(sp, name, "KTime", "Time", "", _I64(0))
    d.add("ObjectType", "AnimationLayer").add("Count", _I32(1))
    d.add("ObjectType", "AnimationCurveNode").add("Count", _I32(n_cnodes))
    d.add("ObjectType", "AnimationCurve").add("Count", _I32(n_curves))
    return d


def _takes(take: str, stop: int) -> _Node:
    t = _Node("Takes")
    t.add("Current", take)
    tk = t.add("Take", take)
    tk.add("FileName", take.replace(" ", "_") + ".tak")
    tk.add("LocalTime", _I64(0), _I64(stop))
    tk.add("ReferenceTime", _I64(0), _I64(stop))
    return t
