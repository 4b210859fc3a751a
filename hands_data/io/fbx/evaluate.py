"""Vectorised FBX evaluation: animated properties over a frame grid, and the transform stack.

Curves are evaluated by :mod:`hands_data.io.fbx.curves`; layers are combined as ufbx does
(the first layer sets a property, later ones add, override or blend with their weight).
The local transform of a model is composed as the FBX SDK does,
``T * Roff * Rp * Rpre * R * Rpost^-1 * Rp^-1 * Soff * Sp * S * Sp^-1``, where ``R`` is the
``Lcl Rotation`` Euler triple in the model's ``RotationOrder`` (FBX ``eEulerXYZ`` is X, then
Y, then Z about fixed axes, ``R = Rz @ Ry @ Rx``) and ``Rpre``/``Rpost`` are always XYZ. World
transforms follow the ``InheritType`` of each model (``RrSs`` = 0, ``RSrs`` = 1, ``Rrs`` = 2).
Everything is batched over frames: one numpy pass per model in hierarchy order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hands_data.io.fbx.curves import AnimCurve, evaluate_curve
from hands_data.io.fbx.scene import (
    ANIMATED_TRANSFORM_PROPS,
    AnimLayer,
    AnimStack,
    FbxModel,
    FbxScene,
)
from hands_data.kinematics.rotations import (
    euler_to_rotmat,
    rotmat_to_euler,
    rotmat_to_unitquat,
    unitquat_to_rotmat,
)

__all__ = ["animated_props", "evaluate_hierarchy", "WorldTransforms", "FBX_EULER_ORDERS"]

#: FBX ``RotationOrder`` enum -> extrinsic axis sequence (first letter applied first).
FBX_EULER_ORDERS = ("XYZ", "XZY", "YZX", "YXZ", "ZXY", "ZYX", "XYZ")


class _SegmentCache:
    """Shares ``searchsorted`` results between curves with identical key times."""

    def __init__(self, t: np.ndarray) -> None:
        self.t = t
        self.cache: dict[tuple[int, bytes], tuple[np.ndarray, np.ndarray]] = {}

    def seg(self, curve: AnimCurve) -> np.ndarray:
        times = curve.times
        key = (times.shape[0], times[:4].tobytes() + times[-4:].tobytes())
        hit = self.cache.get(key)
        if hit is not None and hit[0].shape == times.shape and np.array_equal(hit[0], times):
            return hit[1]
        s = np.searchsorted(times, self.t, side="right")
        self.cache[key] = (times, s)
        return s


# ---------------------------------------------------------------------------------------------
# properties over time
# ---------------------------------------------------------------------------------------------
def _slerp_identity(q: np.ndarray, w: float) -> np.ndarray:
    """``slerp(identity, q, w)`` for unit quaternions ``(..., 4)`` xyzw."""
    q = np.where(q[..., 3:4] < 0, -q, q)
    ang = np.arccos(np.clip(q[..., 3], -1.0, 1.0))
    s = np.sin(ang)
    with np.errstate(divide="ignore", invalid="ignore"):
        fa = np.where(s > 1e-12, np.sin((1 - w) * ang) / s, 1 - w)
        fb = np.where(s > 1e-12, np.sin(w * ang) / s, w)
    out = q * fb[..., None]
    out[..., 3] += fa
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def _to_rotmat(deg: np.ndarray, order: str) -> np.ndarray:
    return euler_to_rotmat(deg[..., [_AXIS_INDEX[a] for a in order]], order, extrinsic=True)


def _to_euler(m: np.ndarray, order: str) -> np.ndarray:
    return _euler_xyz_layout(rotmat_to_euler(m, order, extrinsic=True), order)


def _combine(layer: AnimLayer, prop: str, result: np.ndarray, value: np.ndarray,
             order: str) -> np.ndarray:
    """Blend a later layer's value onto ``result`` ``(F, 3)`` (ufbx's layer rules)."""
    w = layer.weight
    if layer.additive:
        if layer.compose_scale and prop == "Lcl Scaling":
            return result * np.sign(value) * np.abs(value) ** w if w < 1 else result * value
        if layer.compose_rotation and prop == "Lcl Rotation":
            ra = _to_rotmat(result, order)
            rb = _to_rotmat(value, order)
            if w < 1:
                rb = unitquat_to_rotmat(_slerp_identity(rotmat_to_unitquat(rb), w))
            return _to_euler(ra @ rb, order)
        return result + value * w
    if layer.blended:
        if w >= 1:
            return value.copy()
        if layer.compose_scale and prop == "Lcl Scaling":
            return (np.sign(result) * np.abs(result) ** (1 - w)) * (np.sign(value) * np.abs(value) ** w)
        if layer.compose_rotation and prop == "Lcl Rotation":
            ra = _to_rotmat(result, order)
            rb = _to_rotmat(value, order)
            rel = np.swapaxes(ra, -1, -2) @ rb
            step = unitquat_to_rotmat(_slerp_identity(rotmat_to_unitquat(rel), w))
            return _to_euler(ra @ step, order)
        return result * (1 - w) + value * w
    return value.copy()


def animated_props(
    scene: FbxScene, stack: AnimStack | None, models: Sequence[FbxModel], t: np.ndarray
) -> dict[tuple[int, str], np.ndarray]:
    """``{(model.order, prop): (F, 3)}`` for every animated transform property of ``models``."""
    out: dict[tuple[int, str], np.ndarray] = {}
    if stack is None:
        return out
    wanted = {m.order for m in models}
    cache = _SegmentCache(t)
    for li, layer in enumerate(stack.layers):
        for av in layer.values:
            if av.model.order not in wanted or av.prop not in ANIMATED_TRANSFORM_PROPS:
                continue
            comps = []
            for c in range(3):
                crv = av.curves[c]
                if crv is None:
                    comps.append(np.full(t.shape, av.default[c]))
                elif crv.times.shape[0] <= 1:
                    comps.append(evaluate_curve(crv, t, av.default[c]))
                else:
                    comps.append(evaluate_curve(crv, t, av.default[c], cache.seg(crv)))
            v = np.stack(comps, axis=-1)
            k = (av.model.order, av.prop)
            if li == 0 or k not in out:
                if li == 0:
                    out[k] = v
                else:
                    base = np.broadcast_to(
                        np.asarray(av.model.vec3(av.prop, scene.doc), dtype=np.float64), v.shape
                    ).copy()
                    order = FBX_EULER_ORDERS[_rotation_order(av.model, scene)]
                    out[k] = _combine(layer, av.prop, base, v, order)
            else:
                order = FBX_EULER_ORDERS[_rotation_order(av.model, scene)]
                out[k] = _combine(layer, av.prop, out[k], v, order)
    return out


def _rotation_order(m: FbxModel, scene: FbxScene) -> int:
    o = m.integer("RotationOrder", scene.doc)
    return o if 0 <= o <= 6 else 0


# ---------------------------------------------------------------------------------------------
# transforms
# ---------------------------------------------------------------------------------------------
class WorldTransforms:
    """World transforms of a set of models over ``F`` frames.

    ``rot[i]`` ``(F, 3, 3)``: the rotation chain (product of local rotations
    ``Rpre R Rpost^-1`` from the root down, scale removed); ``pos[i]`` ``(F, 3)``: world
    position in file units; ``local_rot[i]``: the model's own local rotation;
    ``scaled[i]``: whether any scale other than 1 acts on the model or its ancestors;
    ``nonuniform[i]``: whether that scale is non-uniform somewhere.
    """

    def __init__(self) -> None:
        self.rot: dict[int, np.ndarray] = {}
        self.pos: dict[int, np.ndarray] = {}
        self.local_rot: dict[int, np.ndarray] = {}
        self.local_pos: dict[int, np.ndarray] = {}
        self.scaled: dict[int, bool] = {}
        self.nonuniform: dict[int, bool] = {}


def evaluate_hierarchy(
    scene: FbxScene, models: Sequence[FbxModel], stack: AnimStack | None, t: np.ndarray,
    *, static_frame: bool = False,
) -> WorldTransforms:
    """World transforms of ``models`` (which must include all their ancestors).

    ``t`` ``(F,)`` sample times in seconds; with ``static_frame=True`` one frame of the
    properties without animation (the rest pose) is prepended as frame 0.
    """
    n_anim = t.shape[0]
    n = n_anim + (1 if static_frame else 0)
    anim = animated_props(scene, stack, models, t)
    doc = scene.doc
    out = WorldTransforms()
    linear: dict[int, np.ndarray] = {}   # full world 3x3 where scale is present
    gscale: dict[int, np.ndarray] = {}   # world scale vector (F, 3) for RrSs/Rrs children
    lscale: dict[int, np.ndarray] = {}

    def value(m: FbxModel, prop: str) -> np.ndarray:
        static = np.asarray(m.vec3(prop, doc), dtype=np.float64)
        a = anim.get((m.order, prop))
        if a is None:
            return np.broadcast_to(static, (n, 3))
        if static_frame:
            return np.concatenate([static[None], a], axis=0)
        return a

    for m in sorted(models, key=_depth_key):
        R, loc, S = _local_transform(m, value, FBX_EULER_ORDERS[_rotation_order(m, scene)])
        has_scale = bool(np.any(S != 1.0))
        nonuni = has_scale and bool(np.any((S[:, 0] != S[:, 1]) | (S[:, 1] != S[:, 2])))
        p = m.parent
        key = m.order
        out.local_rot[key] = R
        out.local_pos[key] = loc
        lscale[key] = S
        if p is None or p.order not in out.rot:
            out.rot[key] = R
            out.pos[key] = loc
            out.scaled[key] = has_scale
            out.nonuniform[key] = nonuni
            if has_scale:
                linear[key] = R * S[:, None, :]
                gscale[key] = np.array(S, dtype=np.float64)
            continue
        pk = p.order
        prot = out.rot[pk]
        out.rot[key] = prot @ R
        if out.scaled[pk]:
            plin = linear[pk]
            out.pos[key] = np.einsum("fij,fj->fi", plin, loc) + out.pos[pk]
        else:
            out.pos[key] = np.einsum("fij,fj->fi", prot, loc) + out.pos[pk]
        scaled = out.scaled[pk] or has_scale
        out.scaled[key] = scaled
        out.nonuniform[key] = out.nonuniform[pk] or nonuni
        if not scaled:
            continue
        linear[key], gscale[key] = _scaled_frame(
            m.integer("InheritType", doc), R, S, out.rot[key],
            linear[pk] if out.scaled[pk] else prot,
            gscale[pk] if pk in gscale else np.ones((n, 3)), lscale[pk],
        )
    return out


def _local_transform(m: FbxModel, value: Callable[[FbxModel, str], np.ndarray], order: str,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A model's local rotation ``Rpre R Rpost^-1`` ``(F, 3, 3)``, the translation part of its
    local matrix (offsets and pivots included) and its scaling ``(F, 3)``."""
    T = value(m, "Lcl Translation")
    Rdeg = value(m, "Lcl Rotation")
    S = value(m, "Lcl Scaling")
    Roff = value(m, "RotationOffset")
    Rp = value(m, "RotationPivot")
    Soff = value(m, "ScalingOffset")
    Sp = value(m, "ScalingPivot")
    pre = value(m, "PreRotation")
    post = value(m, "PostRotation")
    R = _euler_batch(Rdeg, order)
    if np.any(pre):
        R = _euler_batch(pre, "XYZ") @ R
    if np.any(post):
        R = R @ np.swapaxes(_euler_batch(post, "XYZ"), -1, -2)
    # translation part of the local matrix
    inner = Soff + Sp - S * Sp
    if np.any(Rp) or np.any(inner):
        loc = T + Roff + Rp + np.einsum("fij,fj->fi", R, inner - Rp)
    else:
        loc = T + Roff if np.any(Roff) else np.array(T, dtype=np.float64)
    return R, np.ascontiguousarray(loc, dtype=np.float64), S


def _scaled_frame(inherit: int, R: np.ndarray, S: np.ndarray, rot: np.ndarray, plin: np.ndarray,
                  ps: np.ndarray, pls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The world 3x3 (rotation times scale) and world scale vector of a scaled model, by its
    ``InheritType``: ``R``, ``S``: its local rotation and scaling; ``rot``: its rotation
    chain; ``plin``: its parent's world 3x3 (its rotation chain when unscaled); ``ps``,
    ``pls``: the parent's world and local scale."""
    if inherit == 1:          # RSrs: plain matrix composition
        lin = plin @ (R * S[:, None, :])
        return lin, np.linalg.norm(lin, axis=1)
    if inherit == 2:          # Rrs: the parent's own scale is not inherited
        with np.errstate(divide="ignore", invalid="ignore"):
            inh = np.where(pls != 0, ps / pls, 0.0)
        s = inh * S
        return rot * s[:, None, :], s
    s = ps * S                # RrSs: parent scale applied after the child's rotation
    return rot * s[:, None, :], s


def _depth_key(m: FbxModel) -> tuple[int, int]:
    d = 0
    k = m.parent
    while k is not None:
        d += 1
        k = k.parent
    return d, m.order


def _euler_batch(deg: np.ndarray, order: str) -> np.ndarray:
    """``(F, 3)`` angles about X, Y, Z (FBX's layout, whatever the order) -> ``(F, 3, 3)``."""
    if not np.any(deg):
        return np.broadcast_to(np.eye(3), (deg.shape[0], 3, 3)).copy()
    cols = [_AXIS_INDEX[a] for a in order]
    if deg.strides[0] == 0:  # static value broadcast over frames: compute once
        r = euler_to_rotmat(np.asarray(deg[0, cols], dtype=np.float64), order, extrinsic=True)
        return np.broadcast_to(r, (deg.shape[0], 3, 3)).copy()
    return euler_to_rotmat(np.asarray(deg[:, cols], dtype=np.float64), order, extrinsic=True)


_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def _euler_xyz_layout(angles_in_order: np.ndarray, order: str) -> np.ndarray:
    """Angles given in ``order``'s sequence back to FBX's X, Y, Z layout."""
    out = np.empty_like(angles_in_order)
    for k, a in enumerate(order):
        out[..., _AXIS_INDEX[a]] = angles_in_order[..., k]
    return out

