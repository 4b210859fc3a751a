"""The FBX object graph: objects, properties with templates, connections, animation.

Built from an :class:`~hands_data.io.fbx_tree.FbxDocument` of either format and version:

* 7.x: ``Objects`` children carry a 64-bit id, ``"Name\\x00\\x01Class"`` (binary) or
  ``"Class::Name"`` (ASCII) and a sub-class; ``Connections`` are ``C: "OO"|"OP", src, dst[,
  prop]`` by id; animation is ``AnimationStack`` <- ``AnimationLayer`` <- ``AnimationCurveNode``
  (connected ``OP`` to a model property such as ``Lcl Translation``) <- ``AnimationCurve``
  (connected ``OP`` to ``d|X``/``d|Y``/``d|Z``).
* 6.1: objects are identified by their ``Class::Name``; ``Connections`` are ``Connect:`` by
  name; animation lives in ``Takes/Take/Model/Channel "Transform"/Channel "T"|"R"|"S"/Channel
  "X"|"Y"|"Z"`` with ``Key:`` lists (time, value, interpolation letters and tangents).

Both are turned into the same :class:`FbxScene`: models, their parent, their properties
(own, then the ``Definitions`` template, then FBX defaults), and stacks of layers of animated
properties whose curves carry ufbx/FBX-SDK-compatible cubic tangents (see
:func:`_curve_from_7x` and :func:`_curve_from_6x`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hands_data.errors import FbxParseError
from hands_data.io.fbx_tree import FbxDocument, FbxNode, split_object_name

__all__ = [
    "KTIME_PER_SECOND",
    "AnimCurve",
    "AnimLayer",
    "AnimStack",
    "AnimValue",
    "FbxModel",
    "FbxScene",
    "build_scene",
]

#: FBX time unit: ticks per second (``KTime``).
KTIME_PER_SECOND = 46186158000
_KTIME_TO_SEC = 1.0 / KTIME_PER_SECOND

# interpolation codes of AnimCurve.interp
CONST_PREV, CONST_NEXT, LINEAR, CUBIC = 0, 1, 2, 3

_F32_THIRD = np.float32(0.333333)

#: ufbx's frame-rate table for GlobalSettings ``TimeMode`` (float32 literals, as ufbx has them).
_TIME_MODE_FPS = [float(np.float32(x)) for x in (
    24.0, 120.0, 100.0, 60.0, 50.0, 48.0, 30.0, 30.0, 29.97, 29.97, 25.0, 24.0, 1000.0, 23.976,
    24.0, 96.0, 72.0, 59.94,
)]
_TIME_MODE_CUSTOM = 14

#: Model sub-classes that are skeleton joints.
SKELETON_CLASSES = frozenset({"LimbNode", "Limb", "Root"})
#: Model sub-classes that may be joints when they are ancestors of skeleton joints.
ARMATURE_CLASSES = frozenset({"Null", "Root"})

_DEFAULTS_VEC = {
    "Lcl Translation": (0.0, 0.0, 0.0),
    "Lcl Rotation": (0.0, 0.0, 0.0),
    "Lcl Scaling": (1.0, 1.0, 1.0),
    "RotationOffset": (0.0, 0.0, 0.0),
    "RotationPivot": (0.0, 0.0, 0.0),
    "ScalingOffset": (0.0, 0.0, 0.0),
    "ScalingPivot": (0.0, 0.0, 0.0),
    "PreRotation": (0.0, 0.0, 0.0),
    "PostRotation": (0.0, 0.0, 0.0),
    "GeometricTranslation": (0.0, 0.0, 0.0),
    "GeometricRotation": (0.0, 0.0, 0.0),
    "GeometricScaling": (1.0, 1.0, 1.0),
}
_DEFAULTS_INT = {"RotationOrder": 0, "InheritType": 0, "RotationActive": 0}
#: Properties whose animation the reader evaluates (others are static).
ANIMATED_TRANSFORM_PROPS = (
    "Lcl Translation", "Lcl Rotation", "Lcl Scaling", "PreRotation", "PostRotation",
    "RotationOffset", "RotationPivot", "ScalingOffset", "ScalingPivot",
)


def _props(node: FbxNode) -> dict[str, list]:
    """``Properties70`` (``P: name, type, label, flags, values...``) or ``Properties60``
    (``Property: name, type, flags, values...``) as ``{name: values}``."""
    out: dict[str, list] = {}
    p70 = node.first("Properties70")
    if p70 is not None:
        for p in p70.children:
            if p.values and isinstance(p.values[0], str):
                out[p.values[0]] = p.values[4:]
        return out
    p60 = node.first("Properties60")
    if p60 is not None:
        for p in p60.children:
            if p.values and isinstance(p.values[0], str):
                out[p.values[0]] = p.values[3:]
    return out


def _num(v: object) -> float:
    if isinstance(v, int | float | np.integer | np.floating):
        return float(v)
    if isinstance(v, str):
        return float(v)  # raises ValueError on garbage, turned into FbxParseError by callers
    raise ValueError(f"not a number: {v!r}")


@dataclass(eq=False)
class FbxModel:
    """A ``Model`` object: a node of the transform hierarchy."""

    key: object
    name: str
    cls: str
    props: dict[str, list]
    template: dict[str, list]
    node: FbxNode
    order: int
    parent: FbxModel | None = None
    children: list[FbxModel] = field(default_factory=list)

    def prop(self, name: str) -> list | None:
        v = self.props.get(name)
        if v is None:
            v = self.template.get(name)
        return v

    def vec3(self, name: str, doc: FbxDocument) -> tuple[float, float, float]:
        v = self.prop(name)
        if v is None or len(v) < 3:
            return _DEFAULTS_VEC.get(name, (0.0, 0.0, 0.0))
        try:
            return (_num(v[0]), _num(v[1]), _num(v[2]))
        except ValueError:
            raise doc.error(f"property {name!r} of {self.name!r} is not a 3-vector: {v[:3]!r}",
                            self.node) from None

    def integer(self, name: str, doc: FbxDocument) -> int:
        v = self.prop(name)
        if not v:
            return _DEFAULTS_INT.get(name, 0)
        try:
            return int(_num(v[0]))
        except ValueError:
            raise doc.error(f"property {name!r} of {self.name!r} is not an integer: {v[0]!r}",
                            self.node) from None


@dataclass(eq=False)
class AnimCurve:
    """One animation curve, with per-key tangents as ufbx builds them.

    ``times`` ``(K,)`` float64 seconds; ``values`` ``(K,)`` float64; ``interp`` ``(K,)`` int8
    (``CONST_PREV``, ``CONST_NEXT``, ``LINEAR``, ``CUBIC``: how to go from key ``k`` to
    ``k+1``); ``right_dx/right_dy`` and ``left_dx/left_dy`` ``(K,)`` float64 holding float32
    values: the Bezier control offsets after and before each key.
    """

    times: np.ndarray
    values: np.ndarray
    interp: np.ndarray
    right_dx: np.ndarray
    right_dy: np.ndarray
    left_dx: np.ndarray
    left_dy: np.ndarray
    source: FbxNode | None = None


@dataclass(eq=False)
class AnimValue:
    """An animated property of one model: a default per component and up to 3 curves."""

    model: FbxModel
    prop: str
    default: list[float]
    curves: list[AnimCurve | None]


@dataclass(eq=False)
class AnimLayer:
    name: str
    values: list[AnimValue]
    additive: bool = False
    blended: bool = False
    weight: float = 1.0
    compose_rotation: bool = True
    compose_scale: bool = True


@dataclass(eq=False)
class AnimStack:
    name: str
    time_begin: float
    time_end: float
    layers: list[AnimLayer]
    node: FbxNode | None = None
    notes: list[str] = field(default_factory=list)


@dataclass(eq=False)
class FbxScene:
    """Everything the reader needs from one file."""

    doc: FbxDocument
    models: list[FbxModel]
    stacks: list[AnimStack]
    unit_scale_factor: float
    unit_meters: float
    fps: float
    axes: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]  # (axis, sign) right, up, front
    creator: str
    notes: list[str] = field(default_factory=list)

    @property
    def path(self) -> Path | None:
        return self.doc.path


# ---------------------------------------------------------------------------------------------
# curves
# ---------------------------------------------------------------------------------------------
def _auto_slope(prev_t, t, next_t, prev_v, v, next_v, w_left, w_right):  # noqa: ANN001, ANN202
    """ufbx's clamped automatic tangent, vectorised (float64 in, float32-rounded out)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = (next_v - prev_v) / (next_t - prev_t)
        sign = np.where(slope >= 0.0, 1.0, -1.0)
        abs_slope = sign * slope
        range_left = w_left * (t - prev_t)
        range_right = w_right * (next_t - t)
        max_left = np.where(range_left > 0.0, sign * (v - prev_v) / range_left, 0.0)
        max_right = np.where(range_right > 0.0, sign * (next_v - v) / range_right, 0.0)
    max_left = np.where(max_left > 0.0, max_left, 0.0)  # also clears NaN
    max_right = np.where(max_right > 0.0, max_right, 0.0)
    abs_slope = np.minimum(np.minimum(abs_slope, max_left), max_right)
    abs_slope = np.where(np.isnan(abs_slope), 0.0, abs_slope)
    return (sign * abs_slope).astype(np.float32)


def _finish_tangents(
    times: np.ndarray, slope_right: np.ndarray, next_slope_left: np.ndarray,
    w_right: np.ndarray, next_w_left: np.ndarray, key_slope_left: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Turn slopes and weights into Bezier offsets exactly as ufbx does (float32 storage).

    ``key_slope_left[i]`` is the slope used for the left tangent of key ``i``;
    ``next_w_left[i-1]`` its weight.
    """
    n = times.shape[0]
    f32 = np.float32
    right_dx = np.zeros(n, dtype=f32)
    right_dy = np.zeros(n, dtype=f32)
    left_dx = np.zeros(n, dtype=f32)
    left_dy = np.zeros(n, dtype=f32)
    if n >= 2:
        delta = np.diff(times)
        ok = delta > 0
        rdx = (w_right[:-1].astype(np.float64) * delta).astype(f32)
        right_dx[:-1] = np.where(ok, rdx, f32(0))
        right_dy[:-1] = np.where(ok, right_dx[:-1] * slope_right[:-1].astype(f32), f32(0))
        ldx = (next_w_left[:-1].astype(np.float64) * delta).astype(f32)
        left_dx[1:] = np.where(ok, ldx, f32(0))
        left_dy[1:] = np.where(ok, left_dx[1:] * key_slope_left[1:].astype(f32), f32(0))
    return (right_dx.astype(np.float64), right_dy.astype(np.float64),
            left_dx.astype(np.float64), left_dy.astype(np.float64))


def _curve_from_7x(node: FbxNode, doc: FbxDocument) -> AnimCurve:
    """An ``AnimationCurve`` object (KeyTime, KeyValueFloat, KeyAttr*), tangents as ufbx."""

    def arr(name: str, required: bool = True) -> np.ndarray | None:
        c = node.first(name)
        if c is None or not c.values:
            if required:
                raise doc.error(f"animation curve has no {name}", node)
            return None
        v = c.values[0]
        if isinstance(v, np.ndarray):
            return v
        try:
            return np.asarray([_num(x) for x in c.values])
        except ValueError:
            raise doc.error(f"{name} holds non-numeric values", c) from None

    kt = arr("KeyTime")
    kv = arr("KeyValueFloat")
    assert kt is not None and kv is not None
    if kt.shape[0] != kv.shape[0]:
        raise doc.error(
            f"KeyTime has {kt.shape[0]} keys, KeyValueFloat {kv.shape[0]}", node.first("KeyTime")
        )
    n = kt.shape[0]
    times = kt.astype(np.int64).astype(np.float64) * _KTIME_TO_SEC
    values = kv.astype(np.float64)
    if n >= 2 and np.any(np.diff(times) < 0):
        raise doc.error("KeyTime is not sorted", node.first("KeyTime"))
    flags_a = arr("KeyAttrFlags", required=False)
    data_a = arr("KeyAttrDataFloat", required=False)
    refs_a = arr("KeyAttrRefCount", required=False)
    if flags_a is None or refs_a is None:
        flags = np.full(n, 0x4, dtype=np.int64)  # linear when the attributes are missing
        data = np.zeros((n, 4), dtype=np.float32)
    else:
        refs = refs_a.astype(np.int64)
        if flags_a.shape[0] != refs.shape[0] or np.any(refs < 0) or int(refs.sum()) != n:
            raise doc.error(
                f"KeyAttrRefCount ({refs.shape[0]} runs, {int(refs.sum())} keys) does not "
                f"match KeyAttrFlags ({flags_a.shape[0]}) and KeyTime ({n} keys)", node
            )
        if data_a is None:
            raw = np.zeros((refs.shape[0], 4), dtype=np.float32)
        else:
            d = data_a
            if d.dtype == np.float64 or d.dtype.kind in "iu":
                d = d.astype(np.float32)
            elif d.dtype != np.float32:
                d = d.view(np.float32)
            if d.shape[0] != refs.shape[0] * 4:
                raise doc.error(
                    f"KeyAttrDataFloat has {d.shape[0]} values, expected {refs.shape[0] * 4}", node
                )
            raw = d.reshape(-1, 4)
        flags = np.repeat(flags_a.astype(np.int64) & 0xFFFFFFFF, refs)
        data = np.repeat(raw, refs, axis=0)
    slope_right = data[:, 0].astype(np.float32).copy()
    next_slope_left = data[:, 1].astype(np.float32).copy()
    packed = np.ascontiguousarray(data[:, 2]).view(np.uint32)
    w_right = np.full(n, _F32_THIRD, dtype=np.float32)
    next_w_left = np.full(n, _F32_THIRD, dtype=np.float32)
    weighted_r = (flags & 0x1000000) != 0
    weighted_l = (flags & 0x2000000) != 0
    w_right = np.where(weighted_r, (packed & 0xFFFF).astype(np.float32) * np.float32(0.0001), w_right)
    next_w_left = np.where(weighted_l, (packed >> 16).astype(np.float32) * np.float32(0.0001),
                           next_w_left)
    interp = np.full(n, LINEAR, dtype=np.int8)
    const = (flags & 0x2) != 0
    cubic = ~const & ((flags & 0x8) != 0)
    linear = ~const & ~cubic
    interp[const] = np.where((flags[const] & 0x100) != 0, CONST_NEXT, CONST_PREV)
    interp[cubic] = CUBIC
    # constant: flat tangents of default weight
    for a, val in ((w_right, _F32_THIRD), (next_w_left, _F32_THIRD),
                   (slope_right, np.float32(0)), (next_slope_left, np.float32(0))):
        a[const] = val
    # linear: slopes matching the segment
    w_right[linear] = _F32_THIRD
    next_w_left[linear] = _F32_THIRD
    lin_slope = np.zeros(n, dtype=np.float32)
    if n >= 2:
        dt = np.diff(times)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(dt > 0, (values[1:] - values[:-1]) / np.where(dt > 0, dt, 1.0), 0.0)
        lin_slope[:-1] = s.astype(np.float32)
    slope_right[linear] = lin_slope[linear]
    next_slope_left[linear] = lin_slope[linear]
    # the left slope of key i comes from key i-1, unless key i is an automatic cubic key
    key_slope_left = np.zeros(n, dtype=np.float32)
    key_slope_left[1:] = next_slope_left[:-1]
    auto = cubic & ((flags & 0x400) == 0)
    if np.any(auto):
        idx = np.flatnonzero(auto)
        inner = idx[(idx > 0) & (idx < n - 1)]
        zero = np.setdiff1d(idx, inner)
        slope_right[zero] = 0
        key_slope_left[zero] = 0
        if inner.size:
            w_left_prev = next_w_left[inner - 1]
            good = (times[inner] > times[inner - 1]) & (times[inner + 1] > times[inner])
            s = _auto_slope(times[inner - 1], times[inner], times[inner + 1],
                            values[inner - 1], values[inner], values[inner + 1],
                            w_left_prev.astype(np.float64), w_right[inner].astype(np.float64))
            s = np.where(good, s, np.float32(0))
            slope_right[inner] = s
            key_slope_left[inner] = s
    rdx, rdy, ldx, ldy = _finish_tangents(times, slope_right, next_slope_left, w_right,
                                          next_w_left, key_slope_left)
    return AnimCurve(times, values, interp, rdx, rdy, ldx, ldy, node)


def _curve_from_6x(node: FbxNode, doc: FbxDocument) -> AnimCurve | None:
    """A 6.1 take channel's ``Key:`` list (heterogeneous: numbers and letters), as ufbx reads it."""
    key_node = node.first("Key")
    if key_node is None:
        return None
    count_node = node.first("KeyCount")
    raw = key_node.values
    if len(raw) == 1 and isinstance(raw[0], np.ndarray):
        raw = raw[0].tolist()
    if count_node is None or not count_node.values:
        raise doc.error("take channel has Key but no KeyCount", node)
    try:
        n = int(_num(count_node.values[0]))
    except ValueError:
        raise doc.error("KeyCount is not a number", count_node) from None
    if n < 0 or n > len(raw):
        raise doc.error(f"KeyCount {n} is impossible for {len(raw)} key values", count_node)

    def char(v: object) -> str:
        if isinstance(v, str) and len(v) == 1:
            return v
        raise doc.error(f"expected an interpolation letter in Key, found {v!r}", key_node)

    def number(v: object) -> float:
        try:
            return _num(v)
        except ValueError:
            raise doc.error(f"expected a number in Key, found {v!r}", key_node) from None

    times = np.empty(n, dtype=np.float64)
    values = np.empty(n, dtype=np.float64)
    interp = np.empty(n, dtype=np.int8)
    slope_right = np.zeros(n, dtype=np.float32)
    next_slope_left = np.zeros(n, dtype=np.float32)
    w_right = np.full(n, _F32_THIRD, dtype=np.float32)
    next_w_left = np.full(n, _F32_THIRD, dtype=np.float32)
    auto = np.zeros(n, dtype=bool)
    pos = 0
    end = len(raw)

    def need(k: int) -> None:
        if pos + k > end:
            raise doc.error("Key list ends in the middle of a key", key_node)

    for i in range(n):
        need(3)
        t = raw[pos]
        if isinstance(t, str):
            raise doc.error(f"expected a key time, found {t!r}", key_node)
        times[i] = float(int(number(t))) * _KTIME_TO_SEC
        values[i] = number(raw[pos + 1])
        mode = char(raw[pos + 2])
        pos += 3
        if mode == "U":
            interp[i] = CUBIC
            need(1)
            slope_mode = char(raw[pos])
            pos += 1
            n_weights = 1
            if slope_mode in ("s", "b"):
                need(2)
                slope_right[i] = np.float32(number(raw[pos]))
                next_slope_left[i] = np.float32(number(raw[pos + 1]))
                pos += 2
            elif slope_mode == "a":
                auto[i] = True
            elif slope_mode == "p":
                need(2)
                pos += 2
                n_weights = 2
            elif slope_mode == "t":
                need(3)
                pos += 3
                n_weights = 0
            else:
                raise doc.error(f"unknown slope mode {slope_mode!r} in Key", key_node)
            for _ in range(n_weights):
                need(1)
                wm = char(raw[pos])
                pos += 1
                if wm == "a":
                    need(2)
                    w_right[i] = np.float32(number(raw[pos]))
                    next_w_left[i] = np.float32(number(raw[pos + 1]))
                    pos += 2
                elif wm == "l":
                    need(1)
                    next_w_left[i] = np.float32(number(raw[pos]))
                    pos += 1
                elif wm == "r":
                    need(1)
                    w_right[i] = np.float32(number(raw[pos]))
                    pos += 1
                elif wm not in ("n", "c"):
                    raise doc.error(f"unknown weight mode {wm!r} in Key", key_node)
        elif mode == "L":
            interp[i] = LINEAR
        elif mode == "C":
            need(1)
            interp[i] = CONST_NEXT if raw[pos] == "n" else CONST_PREV
            pos += 1
        else:
            raise doc.error(f"unknown key mode {mode!r} in Key", key_node)
    if pos != end:
        raise doc.error(f"Key list has {end - pos} values after its {n} keys", key_node)
    if n >= 2 and np.any(np.diff(times) < 0):
        raise doc.error("Key times are not sorted", key_node)
    # linear keys: slopes matching the segment; automatic keys: clamped auto tangents
    lin = interp == LINEAR
    if n >= 2:
        dt = np.diff(times)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(dt > 0, (values[1:] - values[:-1]) / np.where(dt > 0, dt, 1.0), 0.0)
        ls = np.zeros(n, dtype=np.float32)
        ls[:-1] = s.astype(np.float32)
        slope_right[lin] = ls[lin]
        next_slope_left[lin] = ls[lin]
    key_slope_left = np.zeros(n, dtype=np.float32)
    key_slope_left[1:] = next_slope_left[:-1]
    if np.any(auto):
        idx = np.flatnonzero(auto)
        # ufbx: the first key gets flat tangents; later ones the clamped auto slope (the next
        # key of the last one is itself, which clamps the slope to zero)
        nxt = np.minimum(idx + 1, n - 1)
        prv = np.maximum(idx - 1, 0)
        s = _auto_slope(np.where(idx > 0, times[prv], 0.0), times[idx],
                        np.where(idx + 1 < n, times[nxt], times[idx]),
                        values[prv], values[idx], np.where(idx + 1 < n, values[nxt], values[idx]),
                        np.where(idx > 0, next_w_left[prv], _F32_THIRD).astype(np.float64),
                        w_right[idx].astype(np.float64))
        s = np.where(idx > 0, s, np.float32(0))
        slope_right[idx] = s
        key_slope_left[idx] = s
        # a linear key after an auto key still takes its own linear slope
        slope_right[lin] = np.where(lin, slope_right, 0)[lin]
    rdx, rdy, ldx, ldy = _finish_tangents(times, slope_right, next_slope_left, w_right,
                                          next_w_left, key_slope_left)
    return AnimCurve(times, values, interp, rdx, rdy, ldx, ldy, key_node)


# ---------------------------------------------------------------------------------------------
# scene
# ---------------------------------------------------------------------------------------------
def _templates(doc: FbxDocument) -> dict[str, dict[str, list]]:
    out: dict[str, dict[str, list]] = {}
    defs = doc.root.first("Definitions")
    if defs is None:
        return out
    for ot in defs.all("ObjectType"):
        if not ot.values or not isinstance(ot.values[0], str):
            continue
        merged: dict[str, list] = {}
        for pt in ot.all("PropertyTemplate"):
            for k, v in _props(pt).items():
                merged.setdefault(k, v)
        if merged:
            out.setdefault(ot.values[0], merged)
    return out


def _settings(doc: FbxDocument) -> dict[str, list]:
    gs = doc.root.first("GlobalSettings")
    if gs is None:
        objs = doc.root.first("Objects")
        gs = objs.first("GlobalSettings") if objs is not None else None
    return _props(gs) if gs is not None else {}


def _axis(settings: dict[str, list], axis: str, default: int) -> tuple[int, int]:
    a = settings.get(axis)
    s = settings.get(axis + "Sign")
    try:
        ax = int(_num(a[0])) if a else default
        sg = 1 if not s or _num(s[0]) > 0 else -1
    except ValueError:
        return default, 1
    if ax not in (0, 1, 2):
        ax = default
    return ax, sg


def _round_if_near_pow10(value: float) -> float:
    for target in (0.0, *(10.0 ** e for e in range(-8, 10))):
        err = max(abs(target * 9.5367431640625e-7), 7.52316384526264005e-37)
        if target - err <= value <= target + err:
            return target
    return value


class _Ids:
    """Object identity: 7.x numeric ids; 6.1 ``(name, class)`` pairs."""

    def __init__(self, modern: bool) -> None:
        self.modern = modern

    def key(self, v: object) -> object:
        if self.modern:
            if isinstance(v, int | np.integer):
                return int(v)
            if isinstance(v, str):
                try:
                    return int(v)
                except ValueError:
                    return split_object_name(v)
            return v
        return split_object_name(v)


def build_scene(doc: FbxDocument) -> FbxScene:
    """Build the :class:`FbxScene` of a parsed file; raises :class:`FbxParseError`."""
    modern = doc.version >= 7000
    ids = _Ids(modern)
    objects_node = doc.root.first("Objects")
    if objects_node is None:
        raise doc.error("file has no Objects section", None)
    templates = _templates(doc)
    settings = _settings(doc)
    notes: list[str] = []

    usf_v = settings.get("UnitScaleFactor")
    try:
        usf = _num(usf_v[0]) if usf_v else 1.0
    except ValueError:
        usf = 1.0
    if not (usf > 0 and np.isfinite(usf)):
        raise doc.error(f"UnitScaleFactor {usf!r} is not a positive number", objects_node)
    unit_meters = _round_if_near_pow10(usf * 0.01)
    try:
        fps = _num(settings["CustomFrameRate"][0]) if settings.get("CustomFrameRate") else 24.0
        mode = int(_num(settings["TimeMode"][0])) if settings.get("TimeMode") else 11
    except ValueError:
        fps, mode = 24.0, 11
    if not 0 <= mode <= 17:
        mode = 11
    if mode != _TIME_MODE_CUSTOM:
        fps = _TIME_MODE_FPS[mode]
    if not (fps > 0 and np.isfinite(fps)):
        notes.append(f"frame rate {fps!r} unusable; 24 fps assumed")
        fps = 24.0
    axes = (_axis(settings, "CoordAxis", 0), _axis(settings, "UpAxis", 1),
            _axis(settings, "FrontAxis", 2))
    creator = ""
    cr = doc.root.first("Creator")
    if cr is not None and cr.values and isinstance(cr.values[0], str):
        creator = cr.values[0]

    # -- objects ------------------------------------------------------------------------------
    models: list[FbxModel] = []
    by_key: dict[object, tuple[str, FbxNode, object]] = {}
    model_by_key: dict[object, FbxModel] = {}
    curve_nodes: dict[object, FbxNode] = {}
    curves: dict[object, FbxNode] = {}
    layers: dict[object, FbxNode] = {}
    stacks: dict[object, FbxNode] = {}
    for obj in objects_node.children:
        if obj.name == "GlobalSettings":
            continue
        vals = obj.values
        if modern:
            if len(vals) < 2:
                continue
            key = ids.key(vals[0])
            name_raw = vals[1]
            cls = vals[2] if len(vals) > 2 and isinstance(vals[2], str) else ""
        else:
            if not vals:
                continue
            key = ids.key(vals[0])
            name_raw = vals[0]
            cls = vals[1] if len(vals) > 1 and isinstance(vals[1], str) else ""
        name, _ = split_object_name(name_raw)
        if cls.startswith("Fbx") and len(cls) > 3:
            cls = cls[3:]
        if key in by_key and by_key[key][0] == obj.name:
            raise doc.error(f"object id {key!r} is defined twice", obj)
        by_key[key] = (obj.name, obj, cls)
        if obj.name == "Model":
            m = FbxModel(key, name, cls, _props(obj), templates.get("Model", {}), obj, len(models))
            models.append(m)
            model_by_key[key] = m
        elif obj.name == "AnimationCurveNode":
            curve_nodes[key] = obj
        elif obj.name == "AnimationCurve":
            curves[key] = obj
        elif obj.name == "AnimationLayer":
            layers[key] = obj
        elif obj.name == "AnimationStack":
            stacks[key] = obj

    root_keys: set[object] = {0, ("Scene", "Model"), ("", "")} if modern else {
        ("Scene", "Model")}

    # -- connections ------------------------------------------------------------------------------
    conns = doc.root.first("Connections")
    model_parent: dict[int, list[FbxModel]] = {}
    oo_children: dict[object, list[object]] = {}
    op_links: list[tuple[object, object, str, FbxNode]] = []
    if conns is not None:
        for c in conns.children:
            if c.name not in ("C", "Connect") or len(c.values) < 3:
                continue
            ctype = c.values[0]
            src = ids.key(c.values[1])
            dst = ids.key(c.values[2])
            if ctype == "OO":
                prop = None
            elif ctype == "OP":
                prop = c.values[3] if len(c.values) > 3 and isinstance(c.values[3], str) else ""
            else:
                continue
            src_known = src in by_key
            dst_known = dst in by_key or dst in root_keys
            if not (src_known and dst_known):
                # connections that touch the transform hierarchy or its animation must resolve
                relevant = (src in model_by_key or dst in model_by_key or src in curve_nodes
                            or src in curves or dst in curve_nodes or src in layers
                            or dst in layers or dst in stacks)
                if relevant or (not src_known and not dst_known):
                    missing = src if not src_known else dst
                    raise doc.error(
                        f"connection {ctype} {c.values[1]!r} -> {c.values[2]!r} names an object "
                        f"that does not exist ({missing!r})", c,
                    )
                continue
            if prop is None:
                oo_children.setdefault(dst, []).append(src)
                child = model_by_key.get(src)
                parent = model_by_key.get(dst)
                if child is not None and (parent is not None or dst in root_keys):
                    model_parent.setdefault(id(child), [])
                    if parent is not None:
                        model_parent[id(child)].append(parent)
            else:
                op_links.append((src, dst, prop, c))

    # -- hierarchy ---------------------------------------------------------------------------
    for m in models:
        parents = model_parent.get(id(m), [])
        if parents:
            if len(parents) > 1:
                notes.append(f"model {m.name!r} has {len(parents)} parents; the first is used")
            m.parent = parents[0]
            m.parent.children.append(m)
    # cycles: every chain must reach a root within len(models) steps
    for m in models:
        k = m
        steps = 0
        while k.parent is not None:
            k = k.parent
            steps += 1
            if steps > len(models):
                raise doc.error(f"the parent chain of model {m.name!r} is cyclic", m.node)

    # -- animation: 7.x stacks/layers/curve nodes/curves ---------------------------------------
    anim_stacks: list[AnimStack] = []
    takes_time = _takes_times(doc)
    if modern:
        parsed_curves: dict[object, AnimCurve] = {}
        cn_curves: dict[object, dict[str, object]] = {}
        cn_targets: dict[object, list[tuple[FbxModel, str]]] = {}
        for src, dst, prop, c in op_links:
            if src in curves and dst in curve_nodes:
                cn_curves.setdefault(dst, {})[prop] = src
            elif src in curve_nodes and dst in model_by_key:
                cn_targets.setdefault(src, []).append((model_by_key[dst], prop))
        for skey, snode in stacks.items():
            sprops = _props(snode)
            sname = split_object_name(snode.values[1])[0] if len(snode.values) > 1 else ""
            stack_layers: list[AnimLayer] = []
            for lkey in oo_children.get(skey, []):
                lnode = layers.get(lkey)
                if lnode is None:
                    continue
                lprops = _props(lnode)
                lt = templates.get("AnimationLayer", {})
                layer = AnimLayer(split_object_name(lnode.values[1])[0] if len(lnode.values) > 1
                                  else "", [])
                blend = int(_num((lprops.get("BlendMode") or lt.get("BlendMode") or [0])[0]))
                layer.additive = blend == 0
                layer.blended = blend in (0, 2)
                w = lprops.get("Weight") or lt.get("Weight")
                layer.weight = min(max(_num(w[0]) / 100.0, 0.0), 1.0) if w else 1.0
                if layer.weight > 0.99999:
                    layer.weight = 1.0
                ram = lprops.get("RotationAccumulationMode") or lt.get("RotationAccumulationMode")
                sam = lprops.get("ScaleAccumulationMode") or lt.get("ScaleAccumulationMode")
                layer.compose_rotation = not ram or int(_num(ram[0])) == 0
                layer.compose_scale = not sam or int(_num(sam[0])) == 0
                for ckey in oo_children.get(lkey, []):
                    cnode = curve_nodes.get(ckey)
                    if cnode is None:
                        continue
                    targets = cn_targets.get(ckey, [])
                    if not targets:
                        continue
                    cprops = _props(cnode)
                    ctempl = templates.get("AnimationCurveNode", {})
                    default = []
                    for comp in ("X", "Y", "Z"):
                        v = cprops.get("d|" + comp) or cprops.get(comp) or ctempl.get("d|" + comp)
                        try:
                            default.append(_num(v[0]) if v else 0.0)
                        except ValueError:
                            raise doc.error(f"curve node default d|{comp} is not a number",
                                            cnode) from None
                    comp_curves: list[AnimCurve | None] = [None, None, None]
                    for pname, crv_key in cn_curves.get(ckey, {}).items():
                        idx = {"d|X": 0, "X": 0, "d|Y": 1, "Y": 1, "d|Z": 2, "Z": 2}.get(pname)
                        if idx is None:
                            idx = 0
                        if crv_key not in parsed_curves:
                            parsed_curves[crv_key] = _curve_from_7x(curves[crv_key], doc)
                        comp_curves[idx] = parsed_curves[crv_key]
                        pv = cprops.get(pname)
                        if pv:
                            default[idx] = _num(pv[0])
                    for model, prop in targets:
                        layer.values.append(AnimValue(model, prop, list(default), comp_curves))
                stack_layers.append(layer)
            t0, t1, tnote = _stack_time(sprops, takes_time.get(sname))
            st = AnimStack(sname, t0, t1, stack_layers, snode)
            if tnote:
                st.notes.append(tnote)
            anim_stacks.append(st)
    else:
        anim_stacks = _takes_6x(doc, model_by_key, ids)

    return FbxScene(doc, models, anim_stacks, usf, unit_meters, fps, axes, creator, notes)


def _takes_times(doc: FbxDocument) -> dict[str, tuple[int, int]]:
    out: dict[str, tuple[int, int]] = {}
    takes = doc.root.first("Takes")
    if takes is None:
        return out
    for tk in takes.all("Take"):
        if not tk.values or not isinstance(tk.values[0], str):
            continue
        for which in ("LocalTime", "ReferenceTime"):
            n = tk.first(which)
            if n is not None and len(n.values) >= 2:
                try:
                    out[tk.values[0]] = (int(_num(n.values[0])), int(_num(n.values[1])))
                except ValueError:
                    continue
                break
    return out


def _stack_time(sprops: dict[str, list], take_time: tuple[int, int] | None
                ) -> tuple[float, float, str | None]:
    for a, b in (("LocalStart", "LocalStop"), ("ReferenceStart", "ReferenceStop")):
        if a in sprops and b in sprops:
            try:
                return (float(int(_num(sprops[a][0]))) * _KTIME_TO_SEC,
                        float(int(_num(sprops[b][0]))) * _KTIME_TO_SEC, None)
            except ValueError:
                continue
        if b in sprops and a not in sprops:
            try:
                return 0.0, float(int(_num(sprops[b][0]))) * _KTIME_TO_SEC, None
            except ValueError:
                continue
    if take_time is not None:
        return (float(take_time[0]) * _KTIME_TO_SEC, float(take_time[1]) * _KTIME_TO_SEC,
                "stack has no LocalStart/LocalStop: time span taken from Takes/Take LocalTime")
    return 0.0, 0.0, "stack has no time span: a single frame at t=0"


def _takes_6x(doc: FbxDocument, model_by_key: dict[object, FbxModel], ids: _Ids) -> list[AnimStack]:
    out: list[AnimStack] = []
    takes = doc.root.first("Takes")
    if takes is None:
        return out
    remap = {"T": "Lcl Translation", "R": "Lcl Rotation", "S": "Lcl Scaling"}
    for tk in takes.all("Take"):
        if not tk.values or not isinstance(tk.values[0], str):
            continue
        layer = AnimLayer("BaseLayer", [])
        begin = end = 0
        found = False
        for which in ("LocalTime", "ReferenceTime"):
            n = tk.first(which)
            if n is not None and len(n.values) >= 2:
                try:
                    begin, end = int(_num(n.values[0])), int(_num(n.values[1]))
                    found = True
                except ValueError:
                    raise doc.error(f"{which} is not a pair of integers", n) from None
                break
        for mnode in tk.all("Model"):
            if not mnode.values:
                continue
            model = model_by_key.get(ids.key(mnode.values[0]))
            if model is None:
                raise doc.error(
                    f"take {tk.values[0]!r} animates model {mnode.values[0]!r}, which does not "
                    "exist", mnode,
                )
            for ch in mnode.all("Channel"):
                if not ch.values:
                    continue
                if ch.values[0] == "Transform":
                    for sub in ch.all("Channel"):
                        if sub.values and sub.values[0] in remap:
                            _take_prop(doc, layer, model, remap[sub.values[0]], sub)
                elif isinstance(ch.values[0], str):
                    _take_prop(doc, layer, model, ch.values[0], ch)
        st = AnimStack(tk.values[0], begin * _KTIME_TO_SEC, end * _KTIME_TO_SEC, [layer], tk)
        if not found:
            st.notes.append("take has no LocalTime/ReferenceTime: a single frame at t=0")
        out.append(st)
    return out


def _take_prop(doc: FbxDocument, layer: AnimLayer, model: FbxModel, prop: str, node: FbxNode) -> None:
    channels: list[tuple[int, FbxNode]] = []
    if node.first("Key") is not None or node.first("Default") is not None:
        channels.append((0, node))
    else:
        for sub in node.all("Channel"):
            if sub.first("Key") is None and sub.first("Default") is None:
                continue
            if len(channels) == 3:
                break
            channels.append((len(channels), sub))
    if not channels:
        return
    default = [0.0, 0.0, 0.0]
    curves: list[AnimCurve | None] = [None, None, None]
    for i, ch in channels:
        d = ch.first("Default")
        if d is not None and d.values:
            try:
                default[i] = _num(d.values[0])
            except ValueError:
                raise doc.error("channel Default is not a number", d) from None
        curves[i] = _curve_from_6x(ch, doc)
    layer.values.append(AnimValue(model, prop, default, curves))


def scene_error(scene: FbxScene, problem: str, node: FbxNode | None = None) -> FbxParseError:
    return scene.doc.error(problem, node)
