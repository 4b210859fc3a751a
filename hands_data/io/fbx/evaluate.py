"""Vectorised FBX evaluation: animated properties over a frame grid, and the transform stack.

Curves are evaluated by :mod:`hands_data.io.fbx.curves`; layers are combined as ufbx does
(the first layer sets a property, later ones add, override or blend with their weight).
The local transform of a model is composed as the FBX SDK does,
``T * Roff * Rp * Rpre * R * Rpost^-1 * Rp^-1 * Soff * Sp * S * Sp^-1``, where ``R`` is the
``Lcl Rotation`` Euler triple in the model's ``RotationOrder`` (FBX ``eEulerXYZ`` is X, then
Y, then Z about fixed axes, ``R = Rz @ Ry @ Rx``) and ``Rpre``/``Rpost`` are always XYZ. World
transforms follow the ``InheritType`` of each model (``RrSs`` = 0, ``RSrs`` = 1, ``Rrs`` = 2).
Everything is batched over frames, component-major: a 3-vector over ``F`` frames is ``(3, F)``
and a 3x3 matrix ``(3, 3, F)`` (each entry a run over the frames), a value that does not move
``(3, 1)`` or ``(3, 3, 1)``; one pass of elementwise products per model in hierarchy order.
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
    euler_channels_to_rotmat,
    euler_to_rotmat,
    rotmat_to_euler,
    rotmat_to_unitquat,
    unitquat_to_rotmat,
)

__all__ = ["animated_props", "evaluate_hierarchy", "WorldTransforms", "FBX_EULER_ORDERS", "mat_mul", "mat_vec",
           "transposed"]

#: FBX ``RotationOrder`` enum -> extrinsic axis sequence (first letter applied first).
FBX_EULER_ORDERS = ("XYZ", "XZY", "YZX", "YXZ", "ZXY", "ZYX", "XYZ")


class _SegmentCache:
    """Shares ``searchsorted`` results between curves with identical key times, and whether
    every sample time is one of those key times (then a curve's samples are its key values)."""

    def __init__(self, t: np.ndarray) -> None:
        self.t = t
        self.cache: dict[tuple[int, bytes], tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}

    def _entry(self, curve: AnimCurve) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        times = curve.times
        key = (times.shape[0], times[:4].tobytes() + times[-4:].tobytes())
        hit = self.cache.get(key)
        if hit is not None and (hit[0] is times or (hit[0].shape == times.shape and np.array_equal(hit[0], times))):
            return hit
        s = np.searchsorted(times, self.t, side="right")
        on_key = None
        if times.shape[0] >= 2 and self.t.size and bool((s >= 1).all()):
            k = s - 1
            if bool((times[k] == self.t).all()):
                on_key = k
        entry = (times, s, on_key)
        self.cache[key] = entry
        return entry

    def seg(self, curve: AnimCurve) -> np.ndarray:
        return self._entry(curve)[1]

    def on_key(self, curve: AnimCurve) -> np.ndarray | None:
        """The key index of every sample when each sample time is a key time (exactly), else
        ``None``: ``evaluate_curve`` gives those keys' values there, whatever the tangents."""
        return self._entry(curve)[2]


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
    scene: FbxScene, stack: AnimStack | None, models: Sequence[FbxModel], t: np.ndarray,
    *, lead: int = 0,
) -> dict[tuple[int, str], np.ndarray]:
    """``{(model.order, prop): (3, lead + F)}`` for every animated transform property of
    ``models``: the samples at ``t`` in columns ``lead:``, evaluated into one preallocated
    array per property; the first ``lead`` columns are left for the caller to fill."""
    out: dict[tuple[int, str], np.ndarray] = {}
    if stack is None:
        return out
    wanted = {m.order for m in models}
    cache = _SegmentCache(t)
    n = t.shape[0]
    for li, layer in enumerate(stack.layers):
        for av in layer.values:
            if av.model.order not in wanted or av.prop not in ANIMATED_TRANSFORM_PROPS:
                continue
            buf = np.empty((3, lead + n))
            v = buf[:, lead:]
            for c in range(3):
                crv = av.curves[c]
                if crv is None:
                    v[c] = av.default[c]
                elif crv.times.shape[0] <= 1:
                    v[c] = evaluate_curve(crv, t, av.default[c])
                else:
                    idx = cache.on_key(crv)
                    if idx is not None:
                        np.take(crv.values, idx, out=v[c])
                    else:
                        v[c] = evaluate_curve(crv, t, av.default[c], cache.seg(crv))
            k = (av.model.order, av.prop)
            if li == 0 or k not in out:
                if li == 0:
                    out[k] = buf
                else:
                    base = np.broadcast_to(
                        np.asarray(av.model.vec3(av.prop, scene.doc), dtype=np.float64), v.T.shape
                    ).copy()
                    order = FBX_EULER_ORDERS[_rotation_order(av.model, scene)]
                    buf[:, lead:] = _combine(layer, av.prop, base, v.T, order).T
                    out[k] = buf
            else:
                order = FBX_EULER_ORDERS[_rotation_order(av.model, scene)]
                prev = out[k]
                prev[:, lead:] = _combine(layer, av.prop, prev[:, lead:].T, v.T, order).T
    return out


def _rotation_order(m: FbxModel, scene: FbxScene) -> int:
    o = m.integer("RotationOrder", scene.doc)
    return o if 0 <= o <= 6 else 0


# ---------------------------------------------------------------------------------------------
# transforms
# ---------------------------------------------------------------------------------------------
class WorldTransforms:
    """Local and world transforms of a set of models over ``n_frames`` frames, component-major.

    ``local_rot[i]``, ``local_pos[i]``: the model's own local rotation ``Rpre R Rpost^-1``
    ``(3, 3, F)`` and translation part ``(3, F)`` (``(3, 3, 1)``, ``(3, 1)`` where they do not
    move); ``scaled[i]``: whether any scale other than 1 acts on the model or its ancestors;
    ``nonuniform[i]``: whether that scale is non-uniform somewhere. ``rot(i)`` ``(3, 3, F)``:
    the rotation chain (product of the local rotations from the root down, scale removed) and
    ``pos(i)`` ``(3, F)``: the world position in file units, each computed when first asked
    for (with the chain above it), so that a reader that needs the local transforms only
    (every joint's parent a joint, no scale) composes nothing.
    """

    def __init__(self, n_frames: int) -> None:
        self.n_frames = n_frames
        self.local_rot: dict[int, np.ndarray] = {}
        self.local_pos: dict[int, np.ndarray] = {}
        self.scaled: dict[int, bool] = {}
        self.nonuniform: dict[int, bool] = {}
        self.parent: dict[int, int | None] = {}
        self.inherit: dict[int, int] = {}
        self.local_scale: dict[int, np.ndarray] = {}
        self._rot: dict[int, np.ndarray] = {}
        self._pos: dict[int, np.ndarray] = {}
        self._linear: dict[int, np.ndarray] = {}  # full world 3x3 where scale is present
        self._gscale: dict[int, np.ndarray] = {}  # world scale vector (3, F) for RrSs/Rrs children

    def rot(self, key: int) -> np.ndarray:
        self._compose(key)
        return self._rot[key]

    def pos(self, key: int) -> np.ndarray:
        self._compose(key)
        return self._pos[key]

    def _compose(self, key: int) -> None:
        chain: list[int] = []
        k: int | None = key
        while k is not None and k not in self._rot:
            chain.append(k)
            k = self.parent[k]
        for k in reversed(chain):
            self._compose_one(k)

    def _compose_one(self, key: int) -> None:
        n = self.n_frames
        R, loc, S = self.local_rot[key], self.local_pos[key], self.local_scale[key]
        pk = self.parent[key]
        if pk is None:
            self._rot[key] = _frames(R, n)
            self._pos[key] = _frames(loc, n)
            if self.scaled[key]:
                self._linear[key] = _frames(R * S[None, :, :], n)
                self._gscale[key] = _frames(S, n)
            return
        prot = self._rot[pk]
        self._rot[key] = mat_mul(prot, R)
        pos = mat_vec(self._linear[pk] if self.scaled[pk] else prot, loc)
        pos += self._pos[pk]
        self._pos[key] = pos
        if not self.scaled[key]:
            return
        self._linear[key], self._gscale[key] = _scaled_frame(
            self.inherit[key], R, S, self._rot[key],
            self._linear[pk] if self.scaled[pk] else prot,
            self._gscale[pk] if pk in self._gscale else np.ones((3, 1)), self.local_scale[pk], n,
        )


def mat_mul(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``a @ b`` of component-major matrices ``(3, 3, n)`` (or ``(3, 3, 1)``, broadcast):
    ``out[r, c] = (a[r, 0] b[0, c] + a[r, 1] b[1, c]) + a[r, 2] b[2, c]``, written into
    ``out`` (preallocated, or a new array)."""
    if out is None:
        out = np.empty((3, 3, max(a.shape[-1], b.shape[-1])))
    tmp = np.empty_like(out)
    np.multiply(a[:, 0:1], b[0], out=out)
    np.multiply(a[:, 1:2], b[1], out=tmp)
    out += tmp
    np.multiply(a[:, 2:3], b[2], out=tmp)
    out += tmp
    return out


def mat_vec(a: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """``a @ v`` of a component-major matrix ``(3, 3, n)`` and vector ``(3, n)`` (either may
    have ``n = 1``): ``out[r] = (a[r, 0] v[0] + a[r, 1] v[1]) + a[r, 2] v[2]``."""
    if out is None:
        out = np.empty((3, max(a.shape[-1], v.shape[-1])))
    tmp = np.empty_like(out)
    np.multiply(a[:, 0], v[0], out=out)
    np.multiply(a[:, 1], v[1], out=tmp)
    out += tmp
    np.multiply(a[:, 2], v[2], out=tmp)
    out += tmp
    return out


def transposed(a: np.ndarray) -> np.ndarray:
    """The transpose of each matrix of a component-major ``(3, 3, n)`` stack (a view)."""
    return a.transpose(1, 0, 2)


def evaluate_hierarchy(
    scene: FbxScene, models: Sequence[FbxModel], stack: AnimStack | None, t: np.ndarray,
    *, static_frame: bool = False,
) -> WorldTransforms:
    """Local transforms of ``models`` (which must include all their ancestors), and their world
    transforms on demand (:class:`WorldTransforms`).

    ``t`` ``(F,)`` sample times in seconds; with ``static_frame=True`` one frame of the
    properties without animation (the rest pose) is prepended as frame 0.
    """
    lead = 1 if static_frame else 0
    n = t.shape[0] + lead
    anim = animated_props(scene, stack, models, t, lead=lead)
    doc = scene.doc
    out = WorldTransforms(n)
    present = {m.order for m in models}

    def value(m: FbxModel, prop: str) -> np.ndarray:
        """``(3, n)`` over the frames, or ``(3, 1)`` for a property that is not animated."""
        static = np.asarray(m.vec3(prop, doc), dtype=np.float64)[:, None]
        a = anim.get((m.order, prop))
        if a is None:
            return static
        if lead:
            a[:, :lead] = static
        return a

    for m in sorted(models, key=_depth_key):
        R, loc, S = _local_transform(m, value, FBX_EULER_ORDERS[_rotation_order(m, scene)])
        has_scale = bool(np.any(S != 1.0))
        nonuni = has_scale and bool(np.any((S[0] != S[1]) | (S[1] != S[2])))
        key = m.order
        pk = m.parent.order if m.parent is not None and m.parent.order in present else None
        out.local_rot[key] = R
        out.local_pos[key] = loc
        out.local_scale[key] = S
        out.parent[key] = pk
        if pk is None:
            out.scaled[key] = has_scale
            out.nonuniform[key] = nonuni
        else:
            out.scaled[key] = out.scaled[pk] or has_scale
            out.nonuniform[key] = out.nonuniform[pk] or nonuni
            if out.scaled[key]:
                out.inherit[key] = m.integer("InheritType", doc)
    return out


def _frames(a: np.ndarray, n: int) -> np.ndarray:
    """``a`` ``(..., n)`` or ``(..., 1)`` as an ``(..., n)`` array of its own."""
    return np.array(np.broadcast_to(a, (*a.shape[:-1], n)), dtype=np.float64)


def _local_transform(m: FbxModel, value: Callable[[FbxModel, str], np.ndarray], order: str,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A model's local rotation ``Rpre R Rpost^-1`` ``(3, 3, F)``, the translation part of its
    local matrix (offsets and pivots included) ``(3, F)`` and its scaling ``(3, F)`` (each
    with ``F = 1`` where it does not move)."""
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
        R = mat_mul(_euler_batch(pre, "XYZ"), R)
    if np.any(post):
        R = mat_mul(R, transposed(_euler_batch(post, "XYZ")))
    # translation part of the local matrix
    inner = Soff + Sp - S * Sp
    if np.any(Rp) or np.any(inner):
        loc = T + Roff + Rp + mat_vec(R, inner - Rp)
    else:
        loc = T + Roff if np.any(Roff) else np.array(T, dtype=np.float64)
    return R, np.ascontiguousarray(loc, dtype=np.float64), S


def _scaled_frame(inherit: int, R: np.ndarray, S: np.ndarray, rot: np.ndarray, plin: np.ndarray,
                  ps: np.ndarray, pls: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The world 3x3 (rotation times scale) and world scale vector of a scaled model, by its
    ``InheritType``: ``R``, ``S``: its local rotation and scaling; ``rot``: its rotation
    chain; ``plin``: its parent's world 3x3 (its rotation chain when unscaled); ``ps``,
    ``pls``: the parent's world and local scale. Component-major, ``(3, 3, n)`` and ``(3, n)``."""
    if inherit == 1:          # RSrs: plain matrix composition
        lin = mat_mul(plin, R * S[None, :, :])
        return lin, _frames(np.sqrt(np.sum(lin * lin, axis=0)), n)
    if inherit == 2:          # Rrs: the parent's own scale is not inherited
        with np.errstate(divide="ignore", invalid="ignore"):
            inh = np.where(pls != 0, ps / pls, 0.0)
        s = inh * S
        return _frames(rot * s[None, :, :], n), _frames(s, n)
    s = ps * S                # RrSs: parent scale applied after the child's rotation
    return _frames(rot * s[None, :, :], n), _frames(s, n)


def _depth_key(m: FbxModel) -> tuple[int, int]:
    d = 0
    k = m.parent
    while k is not None:
        d += 1
        k = k.parent
    return d, m.order


def _euler_batch(deg: np.ndarray, order: str) -> np.ndarray:
    """``(3, F)`` angles about X, Y, Z (FBX's layout, whatever the order) -> ``(3, 3, F)``;
    ``(3, 1)`` (a value that does not move) -> ``(3, 3, 1)``. A component that holds one
    value on every frame is a number to :func:`euler_channels_to_rotmat` (its sine and cosine
    computed once)."""
    if not np.any(deg):
        return np.eye(3)[:, :, None]
    chans: list[np.ndarray | float] = []
    for a in order:
        row = deg[_AXIS_INDEX[a]]
        chans.append(float(row[0]) if row.shape[0] == 1 or _one_value(row) else row)
    n = deg.shape[-1] if any(not isinstance(c, float) for c in chans) else 1
    return euler_channels_to_rotmat(chans, order, np.empty((3, 3, n)), extrinsic=True)


def _one_value(row: np.ndarray) -> bool:
    """Whether every frame of ``row`` holds its first value (first and last compared first)."""
    return bool(row[0] == row[-1]) and bool((row == row[0]).all())


_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def _euler_xyz_layout(angles_in_order: np.ndarray, order: str) -> np.ndarray:
    """Angles given in ``order``'s sequence back to FBX's X, Y, Z layout."""
    out = np.empty_like(angles_in_order)
    for k, a in enumerate(order):
        out[..., _AXIS_INDEX[a]] = angles_in_order[..., k]
    return out
