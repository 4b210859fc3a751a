"""FBX reader: Captury (and other) FBX skeletal animation as :class:`Motion`.

``read_fbx`` parses binary FBX 6.1 and 7.x (32- and 64-bit records, zlib arrays) and ASCII
FBX 6.1 and 7.x, builds the object graph, evaluates every animated transform property on the
file's frame grid and returns one :class:`~hands_data.domain.motion.Motion` per actor (namespace),
in metres, Y up (the writer is :mod:`hands_data.io.fbx.writer`). ``docs/fbx.md`` is the reference: what
is supported, the transform stack, units and axes, the actor and end-bone rules, and how the
reader is checked against ufbx.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import (
    UNIT_TO_METRES,
    SourceUnit,
    frame_period_ns_from_seconds,
)
from hands_data.domain.motion import EndSite, Motion
from hands_data.errors import FbxParseError, MissingSourceError
from hands_data.io.fbx.ascii import looks_like_ascii_fbx, parse_ascii
from hands_data.io.fbx.binary import BINARY_MAGIC, MIN_VERSION, parse_binary
from hands_data.io.fbx.evaluate import WorldTransforms, evaluate_hierarchy, mat_mul, mat_vec, transposed
from hands_data.io.fbx.scene import (
    ARMATURE_CLASSES,
    SKELETON_CLASSES,
    AnimStack,
    FbxModel,
    FbxScene,
    build_scene,
)
from hands_data.io.fbx.tree import FbxDocument

__all__ = ["read_fbx", "fbx_stacks", "fbx_takes", "fbx_axis_matrix", "parse_fbx"]

#: The most frames one stack may be sampled to (bounds every allocation by a sane size).
MAX_FRAMES = 2_000_000
#: Node-frames (one model at one frame, several hundred bytes of transforms while evaluating)
#: evaluated at most: ``NODE_FRAMES_PER_BYTE`` x file size, and at least this small floor
#: (a few MB), so memory is bounded by the file's size. Real files need far less than one
#: node-frame per byte (each animated node-frame is stored as keys).
MIN_NODE_FRAMES = 4096
NODE_FRAMES_PER_BYTE = 4
_AXIS_NAMES = "XYZ"


def parse_fbx(path: str | os.PathLike[str]) -> FbxDocument:
    """Parse ``path`` (binary or ASCII, by content) into a node tree.

    Raises :class:`MissingSourceError` when the file does not exist (as ``read_bvh``) and
    :class:`FbxParseError` for anything that is not FBX 6.1 or newer.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise MissingSourceError(f"{p}: FBX file not found", path=p) from None
    except IsADirectoryError:
        raise MissingSourceError(f"{p}: is a folder, not an FBX file", path=p) from None
    except OSError as exc:
        raise FbxParseError(p, f"cannot read file: {exc.strerror or exc}") from None
    if data.startswith(BINARY_MAGIC[:18]):
        return parse_binary(data, p)
    if not data:
        raise FbxParseError(p, "file is empty", offset=0)
    if not looks_like_ascii_fbx(data[:4096]):
        raise FbxParseError(p, "not an FBX file (neither the binary magic nor an ASCII header)",
                            offset=0)
    doc = parse_ascii(data, p)
    if doc.version == 0:
        raise FbxParseError(p, "ASCII FBX without a version (no FBXHeaderExtension/FBXVersion)",
                            line=1)
    if doc.version < MIN_VERSION:
        raise FbxParseError(
            p, f"FBX version {doc.version} is not supported (hands-data reads 6100 (FBX 6.1) "
            "and newer; re-save the file with a current FBX exporter)", line=1,
        )
    if doc.version >= 8000:
        raise FbxParseError(p, f"unknown FBX version {doc.version}", line=1)
    return doc


def fbx_stacks(path: str | os.PathLike[str]) -> list[str]:
    """Names of the animation stacks in ``path`` (FBX calls them takes), in file order."""
    return [s.name for s in build_scene(parse_fbx(path)).stacks]


def fbx_takes(path: str | os.PathLike[str]) -> list[str]:
    """Deprecated name of :func:`fbx_stacks` (an FBX "take" is an animation stack, not a
    3HANDS take); removed in the next release."""
    warnings.warn("fbx_takes is deprecated; use fbx_stacks", DeprecationWarning, stacklevel=2)
    return fbx_stacks(path)


def fbx_axis_matrix(up: tuple[int, int], right: tuple[int, int], front: tuple[int, int]
                    ) -> NDArray[np.float64]:
    """The ``(3, 3)`` matrix that takes file coordinates to hands-data's Y-up right-handed frame.

    ``up``/``right``/``front`` are ``(axis, sign)`` pairs from ``GlobalSettings`` (``UpAxis``,
    ``CoordAxis``, ``FrontAxis``). A Y-up file is not rotated (its front and right axes are
    kept, as BVH exports of the same capture keep them); any other up axis is brought to +Y by
    the smallest rotation. A left-handed file is then mirrored along its front axis (the
    matrix has determinant -1).
    """
    u = np.zeros(3)
    u[up[0]] = up[1]
    y = np.array([0.0, 1.0, 0.0])
    c = float(u @ y)
    if c > 1 - 1e-12:
        rot = np.eye(3)
    elif c < -1 + 1e-12:
        rot = np.diag([1.0, -1.0, -1.0])  # 180 degrees about X
    else:
        k = np.cross(u, y)
        s = np.linalg.norm(k)
        k = k / s
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rot = np.eye(3) + s * kx + (1 - c) * kx @ kx
    r = np.zeros(3)
    r[right[0]] = right[1]
    f = np.zeros(3)
    f[front[0]] = front[1]
    if right[0] in (up[0], front[0]) or up[0] == front[0]:
        return rot
    right_handed = float(np.cross(r, u) @ f) > 0
    if right_handed:
        return rot
    fr = rot @ f
    mirror = np.eye(3) - 2.0 * np.outer(fr, fr)
    return mirror @ rot


def _axis_label(axis: tuple[int, int]) -> str:
    return ("" if axis[1] > 0 else "-") + _AXIS_NAMES[axis[0]]


def _unit(scene: FbxScene, unit: str) -> tuple[float, str, bool]:
    if unit == "auto":
        um = scene.unit_meters
        names = {0.001: "mm", 0.01: "cm", 1.0: "m"}
        return um, names.get(um, f"{um:g} m"), True
    if unit not in UNIT_TO_METRES:
        raise ValueError(f"unit must be 'auto' or one of {sorted(UNIT_TO_METRES)}, got {unit!r}")
    return UNIT_TO_METRES[unit], unit, False


def _choose_stack(scene: FbxScene, take: str | None) -> AnimStack | None:
    if take is not None:
        for s in scene.stacks:
            if s.name == take:
                return s
        raise FbxParseError(
            scene.path, f"no animation stack named {take!r} (the file has "
            f"{[s.name for s in scene.stacks]})",
        )
    if not scene.stacks:
        return None
    best = scene.stacks[0]
    for s in scene.stacks[1:]:
        if s.time_end - s.time_begin > best.time_end - best.time_begin:
            best = s
    return best


def _split_namespace(name: str) -> tuple[str | None, str]:
    if ":" in name:
        ns, _, base = name.rpartition(":")
        if ns and base:
            return ns, base
    return None, name


def _select_joints(scene: FbxScene) -> tuple[list[FbxModel], list[FbxModel]]:
    """Joints (skeleton models plus their Null/Root armature ancestors) and end bones."""
    skeleton = [m for m in scene.models if m.cls in SKELETON_CLASSES]
    chosen: set[int] = {m.order for m in skeleton}
    for m in skeleton:
        p = m.parent
        while p is not None and p.cls in ARMATURE_CLASSES and p.order not in chosen:
            chosen.add(p.order)
            p = p.parent
    joints = [m for m in scene.models if m.order in chosen]
    ends: list[FbxModel] = []
    for m in joints:
        if (m.cls in SKELETON_CLASSES and m.name.endswith("_end") and m.parent is not None
                and m.name == m.parent.name + "_end" and m.parent.order in chosen
                and not any(c.order in chosen for c in m.children)):
            ends.append(m)
    end_ids = {m.order for m in ends}
    return [m for m in joints if m.order not in end_ids], ends


def _actor_of(joints: list[FbxModel]) -> dict[int, str | None]:
    ns = {m.order: _split_namespace(m.name)[0] for m in joints}
    by_order = {m.order: m for m in joints}
    actor: dict[int, str | None] = {}
    for m in joints:
        if ns[m.order] is not None:
            actor[m.order] = ns[m.order]
            continue
        p = m.parent
        found = None
        while p is not None:
            if p.order in by_order and ns[p.order] is not None:
                found = ns[p.order]
                break
            p = p.parent
        if found is None:
            # an un-namespaced armature node above one actor's skeleton belongs to that actor
            below: set[str] = set()
            todo = list(m.children)  # the hierarchy is acyclic (checked in build_scene)
            while todo:
                c = todo.pop()
                if c.order in by_order:
                    c_ns = ns[c.order]
                    if c_ns is not None:
                        below.add(c_ns)
                todo.extend(c.children)
            if len(below) == 1:
                found = below.pop()
        actor[m.order] = found
    return actor


def _file_order(models: list[FbxModel], parent_of: dict[int, int]) -> list[FbxModel]:
    """File order, moved only as needed so that parents come before their children."""
    import heapq

    ids = {m.order for m in models}
    kids: dict[int, list[int]] = {}
    indeg: dict[int, int] = {}
    for m in models:
        p = parent_of.get(m.order, -1)
        if p in ids:
            kids.setdefault(p, []).append(m.order)
            indeg[m.order] = 1
        else:
            indeg[m.order] = 0
    heap = [o for o, d in indeg.items() if d == 0]
    heapq.heapify(heap)
    by = {m.order: m for m in models}
    out: list[FbxModel] = []
    while heap:
        o = heapq.heappop(heap)
        out.append(by[o])
        for k in kids.get(o, []):
            heapq.heappush(heap, k)
    return out


def read_fbx(
    path: str | os.PathLike[str],
    *,
    unit: SourceUnit = "auto",
    stack: str | None = None,
    axes: Literal["y_up", "file"] = "y_up",
    strict: bool = False,
    take: str | None = None,
) -> dict[str, Motion]:
    """Read an FBX file into one :class:`Motion` per actor, keyed by actor name.

    ``unit``: ``"auto"`` (the file's ``UnitScaleFactor``: centimetres when absent) or
    ``"m" | "cm" | "mm"`` to override; lengths are returned in metres either way.
    ``stack``: the animation stack to sample (default: the longest, the first of equals);
    ``take`` is its deprecated former name.
    ``axes``: ``"y_up"`` (default) converts a non-Y-up file to Y up (see
    :func:`fbx_axis_matrix`); ``"file"`` keeps the file's own axes.
    ``strict``: also reject a stack that animates nothing and any connection to a missing
    object (by default those read as a static pose and are ignored, as ufbx does).

    Actors are the namespaces of the joint names (``Dan:Hips`` -> actor ``"Dan"``, joint
    ``"Hips"``); joints without a namespace form one actor keyed by the file stem
    (``Motion.actor`` is then ``None``). A file without an animation stack gives a 1-frame
    rest pose. Raises :class:`MissingSourceError` when the file does not exist,
    :class:`FbxParseError` (file, byte offset or line, node path) for anything malformed or
    unsupported, ``ValueError`` for a bad argument.
    """
    if axes not in ("y_up", "file"):
        raise ValueError(f"axes must be 'y_up' or 'file', got {axes!r}")
    if unit != "auto" and unit not in UNIT_TO_METRES:
        raise ValueError(f"unit must be 'auto' or one of {sorted(UNIT_TO_METRES)}, got {unit!r}")
    if take is not None:
        warnings.warn("read_fbx(take=...) is deprecated; use stack=", DeprecationWarning, stacklevel=2)
        stack = take if stack is None else stack
    p = Path(path)
    try:
        return _read(p, unit, stack, axes, strict)
    except FbxParseError:
        raise
    except (ValueError, TypeError, IndexError, KeyError, OverflowError, ZeroDivisionError,
            AttributeError) as exc:
        # a malformed value that slipped past the specific checks: still an FbxParseError
        raise FbxParseError(p, f"malformed FBX content ({type(exc).__name__}: {exc})") from exc


def _read(p: Path, unit: str, take: str | None, axes: str, strict: bool) -> dict[str, Motion]:
    doc = parse_fbx(p)
    scene = build_scene(doc, strict=strict)
    scale, source_unit, detected = _unit(scene, unit)
    stack = _choose_stack(scene, take)
    notes: list[str] = list(scene.notes)
    fps = scene.fps
    n_frames = _n_frames(doc, stack, fps, strict, notes)
    joints, ends = _select_joints(scene)
    if not joints:
        raise doc.error("the file has no skeleton (no LimbNode/Limb/Root models)",
                        doc.root.first("Objects"))
    # every ancestor of a joint takes part in the world transform
    needed: dict[int, FbxModel] = {}
    for m in joints + ends:
        k: FbxModel | None = m
        while k is not None and k.order not in needed:
            needed[k.order] = k
            k = k.parent
    budget = max(MIN_NODE_FRAMES, NODE_FRAMES_PER_BYTE * doc.size)
    if (n_frames + 1) * len(needed) > budget:
        raise doc.error(
            f"sampling {n_frames} frames of {len(needed)} nodes is more than a "
            f"{doc.size}-byte file can hold (limit {budget} node-frames)",
            stack.node if stack is not None else None,
        )
    t = np.zeros(1) if stack is None else stack.time_begin + np.arange(n_frames) / fps
    world = evaluate_hierarchy(scene, list(needed.values()), stack, t, static_frame=True)

    right, up, front = scene.axes
    conv = fbx_axis_matrix(up, right, front) if axes == "y_up" else np.eye(3)
    mirrored = float(np.linalg.det(conv)) < 0
    rotated = not np.allclose(conv, np.eye(3))
    base_notes = [
        f"source: FBX {doc.version} {'binary' if doc.binary else 'ASCII'}"
        + (f" ({scene.creator})" if scene.creator else ""),
        f"unit: UnitScaleFactor {scene.unit_scale_factor:g} -> {source_unit}"
        + ("" if detected else " (given by the caller)"),
        f"axes: up {_axis_label(up)}, front {_axis_label(front)}, right {_axis_label(right)}"
        + (" (converted to Y up" + (", mirrored: left-handed file" if mirrored else "") + ")"
           if rotated else " (kept)"),
    ]
    actor_of = _actor_of(joints)
    actors: dict[str | None, list[FbxModel]] = {}
    for m in joints:
        actors.setdefault(actor_of[m.order], []).append(m)
    stem = p.stem
    out: dict[str, Motion] = {}
    period = frame_period_ns_from_seconds(1.0 / fps)
    for actor, members in actors.items():
        key = actor if actor is not None else stem
        if key in out:
            key = f"{key} (no namespace)"
            n = 2
            while key in out:  # a namespace already spelled that way
                key = f"{actor if actor is not None else stem} (no namespace {n})"
                n += 1
        motion = _actor_motion(
            scene, world, members, ends, actor, conv, mirrored, scale, period, p,
            source_unit, detected, _axis_label(up), base_notes + notes,
        )
        out[key] = motion
    return out


def _n_frames(doc: FbxDocument, stack: AnimStack | None, fps: float, strict: bool,
              notes: list[str]) -> int:
    """The frames sampled from ``stack`` at ``fps`` (1 without a stack: the rest pose); notes
    on the stack appended to ``notes``. Raises for a stack that ends before it starts, spans
    more than ``MAX_FRAMES``, or (``strict``) has no curves."""
    if stack is None:
        notes.append("no animation stack: one frame of the rest pose")
        return 1
    span = stack.time_end - stack.time_begin
    if not np.isfinite(span) or span < 0:
        raise doc.error(f"animation stack {stack.name!r} ends before it starts", stack.node)
    n_frames = int(round(span * fps)) + 1 if span * fps < 1e12 else 10**12
    if n_frames > MAX_FRAMES:
        raise doc.error(
            f"animation stack {stack.name!r} spans {span:.0f} s at {fps:g} fps "
            f"({n_frames} frames, more than {MAX_FRAMES})", stack.node,
        )
    notes.append(f"animation stack {stack.name!r}: {n_frames} frames from "
                 f"{stack.time_begin:.6g} s at {fps:g} fps")
    notes.extend(stack.notes)
    n_animated = sum(len(layer.values) for layer in stack.layers)
    n_curves = sum(1 for layer in stack.layers for v in layer.values for c in v.curves
                   if c is not None)
    if n_curves == 0:
        msg = (f"animation stack {stack.name!r} has no curves "
               f"({n_animated} animated properties without keys)")
        if strict:
            raise doc.error(msg, stack.node)
        notes.append(msg + ": the pose is static")
    return n_frames


def _actor_motion(
    scene: FbxScene, world: WorldTransforms, members: list[FbxModel], ends: list[FbxModel],
    actor: str | None, conv: np.ndarray, mirrored: bool, scale: float, period: int,
    path: Path, source_unit: str, detected: bool, up_label: str, notes: list[str],
) -> Motion:
    member_ids = {m.order for m in members}
    parent_of: dict[int, int] = {}
    direct: dict[int, bool] = {}  # whether the parent joint is the parent node
    for m in members:
        k = m.parent
        direct[m.order] = True
        while k is not None and k.order not in member_ids:
            direct[m.order] = False
            k = k.parent
        parent_of[m.order] = k.order if k is not None else -1
    ordered = _file_order(members, parent_of)
    index = {m.order: i for i, m in enumerate(ordered)}
    my_notes = list(notes)
    names = _unique_names(
        [_split_namespace(m.name)[1] if actor is not None else m.name for m in ordered], my_notes)
    rots, trans, any_scale, any_nonuniform = _local_transforms(
        world, ordered, parent_of, direct, index, conv, mirrored)
    parents = np.full(len(ordered), -1, dtype=np.intp)
    for i, m in enumerate(ordered):
        if parent_of[m.order] >= 0:
            parents[i] = index[parent_of[m.order]]
    trans *= scale
    if any_scale:
        my_notes.append(
            "scale: the file scales some nodes; Motion has no scale, so each local translation "
            "is stored already multiplied by the scale its parents apply (world positions are "
            "exact, local rotations exclude scale)"
            + ("; the scale is non-uniform, so world rotations are the scale-free rotation "
               "chain, not the sheared frames" if any_nonuniform else "")
        )
    end_sites = _end_sites(world, ends, index, actor, conv, mirrored, scale)
    if end_sites:
        my_notes.append(f"{len(end_sites)} '*_end' leaf bones kept as end sites, not joints")
    return Motion(
        joint_names=tuple(names),
        parents=parents,
        offsets=np.ascontiguousarray(trans[:, :, 0]),
        # (F, J, ...) views of the component-major buffers past the rest frame (frames run
        # contiguously: what fk and rotmat_to_unitquat read in place)
        local_rotations=rots[..., 1:].transpose(3, 0, 1, 2),
        local_translations=trans[..., 1:].transpose(2, 0, 1),
        frame_period_ns=period,
        end_sites=tuple(end_sites),
        actor=actor,
        source=path,
        source_unit=source_unit,
        unit_detected=detected,
        root_convention="channels",
        up_axis=up_label,
        notes=my_notes,
    )


def _unique_names(bases: list[str], notes: list[str]) -> list[str]:
    """The joint names, a duplicate renamed to the first ``name#k`` that no joint has or is
    given (a note for each in ``notes``)."""
    names: list[str] = []
    taken = set(bases)
    used: set[str] = set()
    next_k: dict[str, int] = {}
    for base in bases:
        if base in used:
            n = next_k.get(base, 1)
            while f"{base}#{n}" in taken:
                n += 1
            next_k[base] = n + 1
            new = f"{base}#{n}"
            taken.add(new)
            notes.append(f"duplicate joint name {base!r} renamed {new!r}")
            base = new
        used.add(base)
        names.append(base)
    return names


def _local_transforms(
    world: WorldTransforms, ordered: list[FbxModel], parent_of: dict[int, int],
    direct: dict[int, bool], index: dict[int, int], conv: np.ndarray, mirrored: bool,
) -> tuple[np.ndarray, np.ndarray, bool, bool]:
    """Each joint's rotation and translation in its parent joint's frame, component-major
    ``(J, 3, 3, F)``, ``(J, 3, F)`` (a root's in the converted world), unscaled; and whether
    any node is scaled, non-uniformly."""
    n_j = len(ordered)
    f_all = world.n_frames
    rots = np.empty((n_j, 3, 3, f_all))
    trans = np.empty((n_j, 3, f_all))
    conv_m = conv[:, :, None]
    conv_t = transposed(conv_m)
    any_scale = False
    any_nonuniform = False
    for i, m in enumerate(ordered):
        o = m.order
        po = parent_of[o]
        any_scale |= world.scaled[o]
        any_nonuniform |= world.nonuniform[o]
        if po < 0:
            r = mat_mul(conv_m, world.rot(o))
            if mirrored:
                mat_mul(r, conv_t, out=rots[i])
            else:
                rots[i] = r
            mat_vec(conv_m, world.pos(o), out=trans[i])
            continue
        if direct[o]:
            rots[i] = world.local_rot[o]
        else:
            mat_mul(transposed(world.rot(po)), world.rot(o), out=rots[i])
        if direct[o] and not world.scaled[po]:
            trans[i] = world.local_pos[o]
        else:
            mat_vec(transposed(world.rot(po)), world.pos(o) - world.pos(po), out=trans[i])
        if mirrored:
            mat_mul(mat_mul(conv_m, rots[i]), conv_t, out=rots[i])
            trans[i] = mat_vec(conv_m, trans[i])
    return rots, trans, any_scale, any_nonuniform


def _end_sites(world: WorldTransforms, ends: list[FbxModel], index: dict[int, int],
               actor: str | None, conv: np.ndarray, mirrored: bool, scale: float) -> list[EndSite]:
    """End bones of the actor's joints (``index``): static offsets in the parent's frame (rest pose)."""
    end_sites: list[EndSite] = []
    for e in ends:
        po = e.parent.order if e.parent is not None else -1
        if po not in index:
            continue
        prot = world.rot(po)[:, :, 0]
        d = (world.pos(e.order)[:, 0] - world.pos(po)[:, 0])
        off = prot.T @ d * scale
        if mirrored:
            off = conv @ off
        nm = _split_namespace(e.name)[1] if actor is not None else e.name
        end_sites.append(EndSite(index[po], (float(off[0]), float(off[1]), float(off[2])), nm))
    return end_sites
