"""The FBX object graph: objects, properties with templates, connections, animation.

Built from an :class:`~hands_data.io.fbx.tree.FbxDocument` of either format and version:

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
:mod:`hands_data.io.fbx.curves`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hands_data.io.fbx.curves import (
    KTIME_PER_SECOND,
    AnimCurve,
    checked_float,
    checked_int,
    curve_from_6x,
    curve_from_7x,
    ktime_to_seconds,
)
from hands_data.io.fbx.tree import FbxDocument, FbxNode, split_object_name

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


#: ufbx's frame-rate table for GlobalSettings ``TimeMode`` (float32 literals, as ufbx has them).
_TIME_MODE_FPS = [float(np.float32(x)) for x in (
    30.0, 120.0, 100.0, 60.0, 50.0, 48.0, 30.0, 30.0, 29.97, 29.97, 25.0, 24.0, 1000.0, 23.976,
    24.0, 96.0, 72.0, 59.94,
)]
_TIME_MODE_CUSTOM = 14
#: Custom frame rates accepted (a frame period between 1 ns and about 11.6 days).
MIN_CUSTOM_FPS = 1e-6
MAX_CUSTOM_FPS = 1e9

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


def _prop_node(owner: FbxNode | None, name: str) -> FbxNode | None:
    """The ``P``/``Property`` node that gives ``owner`` its property ``name`` (the last one,
    as :func:`_props` keeps), for error messages; ``owner`` itself when there is none."""
    if owner is None:
        return None
    found = None
    for block in ("Properties70", "Properties60"):
        pb = owner.first(block)
        if pb is not None:
            for p in pb.children:
                if p.values and p.values[0] == name:
                    found = p
            break
    return found or owner


def _int_prop(values: list | None, default: int, doc: FbxDocument, owner: FbxNode | None,
              name: str, what: str) -> int:
    """An ``int``/``enum``/``bool`` property: ``default`` when absent, an
    :class:`FbxParseError` at its ``P`` node when not a finite 32-bit integer."""
    if not values:
        return default
    return checked_int(values[0], doc, _prop_node(owner, name), f"{what} property {name!r}")


def _float_prop(values: list | None, default: float, doc: FbxDocument, owner: FbxNode | None,
                name: str, what: str) -> float:
    """A number property: ``default`` when absent, an :class:`FbxParseError` at its ``P``
    node when not a finite number."""
    if not values:
        return default
    return checked_float(values[0], doc, _prop_node(owner, name), f"{what} property {name!r}")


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
            x, y, z = (_num(v[0]), _num(v[1]), _num(v[2]))
        except (ValueError, OverflowError):
            raise doc.error(f"property {name!r} of {self.name!r} is not a 3-vector: {v[:3]!r}",
                            _prop_node(self.node, name)) from None
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            raise doc.error(f"property {name!r} of {self.name!r} must be a finite 3-vector, "
                            f"found {(x, y, z)!r}", _prop_node(self.node, name))
        return x, y, z

    def integer(self, name: str, doc: FbxDocument) -> int:
        return _int_prop(self.prop(name), _DEFAULTS_INT.get(name, 0), doc, self.node, name,
                         f"model {self.name!r}")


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


def _settings_node(doc: FbxDocument) -> FbxNode | None:
    gs = doc.root.first("GlobalSettings")
    if gs is None:
        objs = doc.root.first("Objects")
        gs = objs.first("GlobalSettings") if objs is not None else None
    return gs


def _axis(settings: dict[str, list], axis: str, default: int, doc: FbxDocument,
          gs: FbxNode | None) -> tuple[int, int]:
    """``(axis, sign)``; an axis other than 0, 1, 2 reads as ``default`` (as ufbx does), one
    that is not a finite integer is an :class:`FbxParseError`."""
    ax = _int_prop(settings.get(axis), default, doc, gs, axis, "GlobalSettings")
    sign = _float_prop(settings.get(axis + "Sign"), 1.0, doc, gs, axis + "Sign", "GlobalSettings")
    if ax not in (0, 1, 2):
        ax = default
    return ax, 1 if sign > 0 else -1


def _round_if_near_pow10(value: float) -> float:
    for target in (0.0, *(10.0 ** e for e in range(-8, 10))):
        err = max(abs(target * 9.5367431640625e-7), 7.52316384526264005e-37)
        if target - err <= value <= target + err:
            return target
    return value


class _Ids:
    """Object identity: 7.x numeric ids; 6.1 ``(name, class)`` pairs."""

    def __init__(self, modern: bool, doc: FbxDocument) -> None:
        self.modern = modern
        self.doc = doc

    def key(self, v: object, node: FbxNode, what: str) -> object:
        """The identity of ``v``, the id of ``what`` (for errors, at ``node``)."""
        if isinstance(v, np.ndarray) or not isinstance(v, int | float | str | bytes | np.generic):
            raise self.doc.error(
                f"{what} is {'an array' if isinstance(v, np.ndarray) else type(v).__name__}; "
                "expected an integer id or an object name", node)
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


@dataclass
class _Objects:
    """The ``Objects`` section by kind, keyed by object id (7.x) or name (6.1)."""

    models: list[FbxModel] = field(default_factory=list)
    by_key: dict[object, tuple[str, FbxNode, object]] = field(default_factory=dict)
    model_by_key: dict[object, FbxModel] = field(default_factory=dict)
    curve_nodes: dict[object, FbxNode] = field(default_factory=dict)
    curves: dict[object, FbxNode] = field(default_factory=dict)
    layers: dict[object, FbxNode] = field(default_factory=dict)
    stacks: dict[object, FbxNode] = field(default_factory=dict)


@dataclass
class _Links:
    """The resolved connections: model parents, object-object children, object-property links."""

    model_parent: dict[int, list[FbxModel]] = field(default_factory=dict)
    oo_children: dict[object, list[object]] = field(default_factory=dict)
    op_links: list[tuple[object, object, str, FbxNode]] = field(default_factory=list)


def _scene_settings(
    doc: FbxDocument, objects_node: FbxNode, notes: list[str]
) -> tuple[float, float, float, tuple[tuple[int, int], tuple[int, int], tuple[int, int]]]:
    """``GlobalSettings``: ``(UnitScaleFactor, metres per unit, fps, (coord, up, front) axes)``."""
    gs_node = _settings_node(doc)
    settings = _props(gs_node) if gs_node is not None else {}
    usf_v = settings.get("UnitScaleFactor")
    try:
        usf = _num(usf_v[0]) if usf_v else 1.0
    except ValueError:
        usf = 1.0
    if not (usf > 0 and np.isfinite(usf)):
        raise doc.error(f"UnitScaleFactor {usf!r} is not a positive number", objects_node)
    unit_meters = _round_if_near_pow10(usf * 0.01)
    mode = _int_prop(settings.get("TimeMode"), 11, doc, gs_node, "TimeMode", "GlobalSettings")
    if not 0 <= mode <= 17:
        mode = 11
    if mode != _TIME_MODE_CUSTOM:
        fps = _TIME_MODE_FPS[mode]
    else:
        fv = settings.get("CustomFrameRate")
        try:
            fps = _num(fv[0]) if fv else 24.0
        except (ValueError, OverflowError):
            fps = float("nan")
        if not (fps > 0 and np.isfinite(fps)):
            notes.append(f"frame rate {fps!r} unusable; 24 fps assumed")
            fps = 24.0
        elif not MIN_CUSTOM_FPS <= fps <= MAX_CUSTOM_FPS:
            raise doc.error(
                f"GlobalSettings property 'CustomFrameRate' is {fps!r}; expected a frame rate "
                f"between {MIN_CUSTOM_FPS:g} and {MAX_CUSTOM_FPS:g} fps",
                _prop_node(gs_node, "CustomFrameRate"),
            )
    axes = (_axis(settings, "CoordAxis", 0, doc, gs_node), _axis(settings, "UpAxis", 1, doc, gs_node),
            _axis(settings, "FrontAxis", 2, doc, gs_node))
    return usf, unit_meters, fps, axes


def _creator(doc: FbxDocument) -> str:
    cr = doc.root.first("Creator")
    if cr is not None and cr.values and isinstance(cr.values[0], str):
        return cr.values[0]
    return ""


def _collect_objects(doc: FbxDocument, ids: _Ids, objects_node: FbxNode,
                     templates: dict[str, dict[str, list]]) -> _Objects:
    objs = _Objects()
    for obj in objects_node.children:
        if obj.name == "GlobalSettings":
            continue
        vals = obj.values
        if ids.modern:
            if len(vals) < 2:
                continue
            key = ids.key(vals[0], obj, f"the id of {obj.name}")
            name_raw = vals[1]
            cls = vals[2] if len(vals) > 2 and isinstance(vals[2], str) else ""
        else:
            if not vals:
                continue
            key = ids.key(vals[0], obj, f"the name of {obj.name}")
            name_raw = vals[0]
            cls = vals[1] if len(vals) > 1 and isinstance(vals[1], str) else ""
        name, _ = split_object_name(name_raw)
        if cls.startswith("Fbx") and len(cls) > 3:
            cls = cls[3:]
        if key in objs.by_key and objs.by_key[key][0] == obj.name:
            raise doc.error(f"object id {key!r} is defined twice", obj)
        objs.by_key[key] = (obj.name, obj, cls)
        if obj.name == "Model":
            m = FbxModel(key, name, cls, _props(obj), templates.get("Model", {}), obj, len(objs.models))
            objs.models.append(m)
            objs.model_by_key[key] = m
        elif obj.name == "AnimationCurveNode":
            objs.curve_nodes[key] = obj
        elif obj.name == "AnimationCurve":
            objs.curves[key] = obj
        elif obj.name == "AnimationLayer":
            objs.layers[key] = obj
        elif obj.name == "AnimationStack":
            objs.stacks[key] = obj
    return objs


def _connections(doc: FbxDocument, ids: _Ids, objs: _Objects, root_keys: set[object],
                 strict: bool) -> _Links:
    """Resolve ``Connections``; one naming a missing object is an error when it touches a
    model or the animation (or, with ``strict``, always)."""
    links = _Links()
    conns = doc.root.first("Connections")
    if conns is None:
        return links
    for c in conns.children:
        if c.name not in ("C", "Connect") or len(c.values) < 3:
            continue
        ctype = c.values[0]
        src = ids.key(c.values[1], c, "the source of a connection")
        dst = ids.key(c.values[2], c, "the destination of a connection")
        if ctype == "OO":
            prop = None
        elif ctype == "OP":
            prop = c.values[3] if len(c.values) > 3 and isinstance(c.values[3], str) else ""
        else:
            continue
        src_known = src in objs.by_key
        dst_known = dst in objs.by_key or dst in root_keys
        if not (src_known and dst_known):
            # connections that touch the transform hierarchy or its animation must resolve
            relevant = (src in objs.model_by_key or dst in objs.model_by_key
                        or src in objs.curve_nodes or src in objs.curves
                        or dst in objs.curve_nodes or src in objs.layers
                        or dst in objs.layers or dst in objs.stacks)
            if strict or relevant or (not src_known and not dst_known):
                missing = src if not src_known else dst
                raise doc.error(
                    f"connection {ctype} {c.values[1]!r} -> {c.values[2]!r} names an object "
                    f"that does not exist ({missing!r})", c,
                )
            continue
        if prop is None:
            links.oo_children.setdefault(dst, []).append(src)
            child = objs.model_by_key.get(src)
            parent = objs.model_by_key.get(dst)
            if child is not None and (parent is not None or dst in root_keys):
                links.model_parent.setdefault(id(child), [])
                if parent is not None:
                    links.model_parent[id(child)].append(parent)
        else:
            links.op_links.append((src, dst, prop, c))
    return links


def _link_hierarchy(doc: FbxDocument, models: list[FbxModel], links: _Links, notes: list[str]) -> None:
    """Set each model's parent and children; refuse a cyclic parent chain."""
    for m in models:
        parents = links.model_parent.get(id(m), [])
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


def _layer_7x(doc: FbxDocument, lnode: FbxNode, lkey: object, objs: _Objects, links: _Links,
              templates: dict[str, dict[str, list]], cn_curves: dict[object, dict[str, object]],
              cn_targets: dict[object, list[tuple[FbxModel, str]]],
              parsed_curves: dict[object, AnimCurve]) -> AnimLayer:
    """One 7.x animation layer: its blending settings and every animated property's curves."""
    lprops = _props(lnode)
    lt = templates.get("AnimationLayer", {})
    layer = AnimLayer(split_object_name(lnode.values[1])[0] if len(lnode.values) > 1 else "", [])
    what = f"animation layer {layer.name!r}"
    lp = lt | {k: v for k, v in lprops.items() if v}  # own, then the template
    lprop = lp.get
    blend = _int_prop(lprop("BlendMode"), 0, doc, lnode, "BlendMode", what)
    layer.additive = blend == 0
    layer.blended = blend in (0, 2)
    w = _float_prop(lprop("Weight"), 100.0, doc, lnode, "Weight", what)
    layer.weight = min(max(w / 100.0, 0.0), 1.0)
    if layer.weight > 0.99999:
        layer.weight = 1.0
    ram = _int_prop(lprop("RotationAccumulationMode"), 0, doc, lnode,
                    "RotationAccumulationMode", what)
    sam = _int_prop(lprop("ScaleAccumulationMode"), 0, doc, lnode,
                    "ScaleAccumulationMode", what)
    layer.compose_rotation = ram == 0
    layer.compose_scale = sam == 0
    ctempl = templates.get("AnimationCurveNode", {})
    for ckey in links.oo_children.get(lkey, []):
        cnode = objs.curve_nodes.get(ckey)
        if cnode is None:
            continue
        targets = cn_targets.get(ckey, [])
        if not targets:
            continue
        cprops = _props(cnode)
        default = []
        for comp in ("X", "Y", "Z"):
            v = cprops.get("d|" + comp) or cprops.get(comp) or ctempl.get("d|" + comp)
            default.append(checked_float(
                v[0], doc, _prop_node(cnode, "d|" + comp),
                f"curve node default d|{comp}") if v else 0.0)
        comp_curves: list[AnimCurve | None] = [None, None, None]
        for pname, crv_key in cn_curves.get(ckey, {}).items():
            idx = {"d|X": 0, "X": 0, "d|Y": 1, "Y": 1, "d|Z": 2, "Z": 2}.get(pname)
            if idx is None:
                idx = 0
            if crv_key not in parsed_curves:
                parsed_curves[crv_key] = curve_from_7x(objs.curves[crv_key], doc)
            comp_curves[idx] = parsed_curves[crv_key]
            pv = cprops.get(pname)
            if pv:
                default[idx] = checked_float(pv[0], doc, _prop_node(cnode, pname),
                                             f"curve node default {pname}")
        for model, prop in targets:
            layer.values.append(AnimValue(model, prop, list(default), comp_curves))
    return layer


def _stacks_7x(doc: FbxDocument, objs: _Objects, links: _Links,
               templates: dict[str, dict[str, list]]) -> list[AnimStack]:
    """7.x animation: stacks of layers of curve nodes of curves."""
    takes_time = _takes_times(doc)
    parsed_curves: dict[object, AnimCurve] = {}
    cn_curves: dict[object, dict[str, object]] = {}
    cn_targets: dict[object, list[tuple[FbxModel, str]]] = {}
    for src, dst, prop, _c in links.op_links:
        if src in objs.curves and dst in objs.curve_nodes:
            cn_curves.setdefault(dst, {})[prop] = src
        elif src in objs.curve_nodes and dst in objs.model_by_key:
            cn_targets.setdefault(src, []).append((objs.model_by_key[dst], prop))
    anim_stacks: list[AnimStack] = []
    for skey, snode in objs.stacks.items():
        sprops = _props(snode)
        sname = split_object_name(snode.values[1])[0] if len(snode.values) > 1 else ""
        stack_layers = [
            _layer_7x(doc, objs.layers[lkey], lkey, objs, links, templates, cn_curves,
                      cn_targets, parsed_curves)
            for lkey in links.oo_children.get(skey, []) if lkey in objs.layers
        ]
        t0, t1, tnote = _stack_time(sprops, templates.get("AnimationStack", {}),
                                    takes_time.get(sname))
        st = AnimStack(sname, t0, t1, stack_layers, snode)
        if tnote:
            st.notes.append(tnote)
        anim_stacks.append(st)
    return anim_stacks


def build_scene(doc: FbxDocument, *, strict: bool = False) -> FbxScene:
    """Build the :class:`FbxScene` of a parsed file; raises :class:`FbxParseError`.

    A connection naming a missing object is an error when it touches a model or the
    animation (or, with ``strict``, always); others are ignored, as ufbx does.
    """
    modern = doc.version >= 7000
    ids = _Ids(modern, doc)
    objects_node = doc.root.first("Objects")
    if objects_node is None:
        raise doc.error("file has no Objects section", doc.root)
    templates = _templates(doc)
    notes: list[str] = []
    usf, unit_meters, fps, axes = _scene_settings(doc, objects_node, notes)
    objs = _collect_objects(doc, ids, objects_node, templates)
    root_keys: set[object] = {0, ("Scene", "Model"), ("", "")} if modern else {("Scene", "Model")}
    links = _connections(doc, ids, objs, root_keys, strict)
    _link_hierarchy(doc, objs.models, links, notes)
    if modern:
        anim_stacks = _stacks_7x(doc, objs, links, templates)
    else:
        anim_stacks = _takes_6x(doc, objs.model_by_key, ids)
    return FbxScene(doc, objs.models, anim_stacks, usf, unit_meters, fps, axes, _creator(doc), notes)


def _takes_times(doc: FbxDocument) -> dict[str, dict[str, int]]:
    """``{take name: {"LocalStart": ticks, "LocalStop": ..., "ReferenceStart": ...}}``."""
    out: dict[str, dict[str, int]] = {}
    takes = doc.root.first("Takes")
    if takes is None:
        return out
    for tk in takes.all("Take"):
        if not tk.values or not isinstance(tk.values[0], str):
            continue
        props: dict[str, int] = {}
        for which, start, stop in (("LocalTime", "LocalStart", "LocalStop"),
                                   ("ReferenceTime", "ReferenceStart", "ReferenceStop")):
            n = tk.first(which)
            if n is not None and len(n.values) >= 2:
                try:
                    props[start], props[stop] = int(_num(n.values[0])), int(_num(n.values[1]))
                except (ValueError, OverflowError):
                    continue
        out[tk.values[0]] = props
    return out


def _stack_time(sprops: dict[str, list], template: dict[str, list],
                take_time: dict[str, int] | None) -> tuple[float, float, str | None]:
    """ufbx's rule: a stack with no properties of its own takes them from its Take; then
    ``LocalStart``/``LocalStop`` (own or template), else ``ReferenceStart``/``ReferenceStop``."""
    note = None
    if not sprops and take_time:
        sprops = {k: [v] for k, v in take_time.items()}
        note = "stack has no properties: time span taken from Takes/Take"

    def get(name: str) -> float | None:
        v = sprops.get(name) or template.get(name)
        if not v:
            return None
        try:
            return float(ktime_to_seconds(int(_num(v[0]))))
        except (ValueError, OverflowError):
            return None

    for a, b in (("LocalStart", "LocalStop"), ("ReferenceStart", "ReferenceStop")):
        t0, t1 = get(a), get(b)
        if t0 is not None and t1 is not None:
            return t0, t1, note
    return 0.0, 0.0, "stack has no time span: a single frame at t=0"


def _takes_6x(doc: FbxDocument, model_by_key: dict[object, FbxModel], ids: _Ids) -> list[AnimStack]:
    out: list[AnimStack] = []
    takes = doc.root.first("Takes")
    if takes is None:
        return out
    remap = {"T": "Lcl Translation", "R": "Lcl Rotation", "S": "Lcl Scaling"}
    times = _takes_times(doc)
    for tk in takes.all("Take"):
        if not tk.values or not isinstance(tk.values[0], str):
            continue
        layer = AnimLayer("BaseLayer", [])
        own = {k: [v] for k, v in times.get(tk.values[0], {}).items()}
        t0, t1, tnote = _stack_time(own, {}, None)
        for mnode in tk.all("Model"):
            if not mnode.values:
                continue
            model = model_by_key.get(ids.key(mnode.values[0], mnode, "the model of a take"))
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
                        # (a value in remap is a str: the isinstance check only tells mypy)
                        if sub.values and sub.values[0] in remap and isinstance(sub.values[0], str):
                            _take_prop(doc, layer, model, remap[sub.values[0]], sub)
                elif isinstance(ch.values[0], str):
                    _take_prop(doc, layer, model, ch.values[0], ch)
        st = AnimStack(tk.values[0], t0, t1, [layer], tk)
        if tnote:
            st.notes.append(tnote)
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
            default[i] = checked_float(d.values[0], doc, d, "channel Default")
        curves[i] = curve_from_6x(ch, doc)
    layer.values.append(AnimValue(model, prop, default, curves))
