"""glTF binary snapshots with trimesh: both skeletons at one frame, regions of transfer as points.

``write_snapshot_glb(data, "x.glb", frame)`` writes every actor of a take at ``frame``: one
node per joint (a sphere, named ``<actor>/<joint>``, e.g. ``primary/RightHand``) and one node
per bone (a cylinder from parent to child, named ``<actor>/<parent>-<child>``). Spheres and
cylinders share one mesh per colour; each node's matrix places, orients and scales it, so the
node's translation is the joint's world position. glTF is Y up and in metres, as hands-data.

``write_rot_cloud(handovers, "rot.glb" | "rot.ply")`` writes the regions of transfer of
handovers as a coloured point cloud (colour by handover kind).

Both read only the typed model (`TakeData`, `Handover` records, arrays and skeletons);
``hands_data.export.from_dataset`` builds these inputs from a converted dataset.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from hands_data.atomic import atomic_write_bytes
from hands_data.domain.records import Handover, Skeleton
from hands_data.domain.skeleton_profile import hand_joints
from hands_data.domain.takedata import TakeData
from hands_data.errors import ExportError, OutputExistsError

__all__ = [
    "write_snapshot_glb",
    "write_rot_cloud",
    "snapshot_scene",
    "joint_node",
    "bone_node",
    "KIND_COLORS",
]

#: RGBA 0-255 per actor (body, hands); actors beyond two reuse the palette.
_PALETTE = (
    ((51, 115, 230, 255), (26, 217, 204, 255)),  # primary: blue, teal hands
    ((242, 128, 38, 255), (230, 38, 89, 255)),  # robot: orange, red hands
)
#: RGBA 0-255 of a region of transfer by handover kind.
KIND_COLORS: dict[str, tuple[int, int, int, int]] = {
    "hand-over": (38, 191, 64, 255),
    "take-back": (204, 51, 204, 255),
}
_UNKNOWN_KIND = (200, 200, 200, 255)

ActorInput = tuple[ArrayLike, Skeleton]  # positions (F, J, 3) or (J, 3) metres, skeleton


def joint_node(actor: str, joint: str) -> str:
    """Name of a joint's sphere node."""
    return f"{actor}/{joint}"


def bone_node(actor: str, parent: str, child: str) -> str:
    """Name of a bone's cylinder node."""
    return f"{actor}/{parent}-{child}"


def _check_out(path: Path, overwrite: bool) -> None:
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path}: exists; replacing it was not asked for", path=path, remedy="force")


def _colored(mesh: trimesh.Trimesh, rgba: tuple[int, int, int, int]) -> trimesh.Trimesh:
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile(rgba, (len(mesh.vertices), 1)))
    return mesh


def _bone_matrix(a: NDArray[np.float64], b: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    """Matrix taking the unit cylinder (radius 1, height 1, centred, along +Z) onto a -> b."""
    d = b - a
    length = float(np.linalg.norm(d))
    rot = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], d / length) if length > 0 else np.eye(4)
    m = rot @ np.diag([radius, radius, max(length, 1e-6), 1.0])
    m[:3, 3] = (a + b) / 2
    return m


def _place(
    scene: trimesh.Scene, node: str, geom_name: str, base: trimesh.Trimesh,
    rgba: tuple[int, int, int, int], matrix: NDArray[np.float64],
) -> None:
    """Add a node showing the shared mesh ``geom_name`` (made from ``base`` on first use)."""
    if geom_name in scene.geometry:
        scene.graph.update(frame_to=node, frame_from=scene.graph.base_frame, matrix=matrix, geometry=geom_name)
    else:
        scene.add_geometry(_colored(base.copy(), rgba), geom_name=geom_name, node_name=node, transform=matrix)


def snapshot_scene(
    source: TakeData | Mapping[str, ActorInput],
    frame: int,
    *,
    joint_radius: float = 0.02,
    hand_joint_radius: float = 0.007,
    bone_radius: float = 0.01,
    hand_bone_radius: float = 0.003,
    take_id: str | None = None,
) -> trimesh.Scene:
    """The trimesh scene of every actor's skeleton at ``frame`` (see module docstring).

    ``source``: a `TakeData`, or ``actor -> (positions, skeleton)`` with positions
    ``(F, J, 3)`` (or ``(J, 3)`` for one pose, then ``frame`` must be 0), world metres.
    Raises ``ExportError`` for a frame outside the take, a missing skeleton, positions that do
    not match it, or non-finite positions (naming actor, frame and joint).
    """
    if isinstance(source, TakeData):
        take_id = take_id or source.take.take_id
        actors: dict[str, ActorInput] = {a.actor: (a.positions, a.skeleton) for a in source.actors}
    else:
        actors = dict(source)
    where = f"take {take_id}" if take_id else "snapshot"
    if not actors:
        raise ExportError(f"{where}: no actors")
    scene = trimesh.Scene()
    scene.metadata.update({"take_id": take_id or "", "frame": int(frame)})
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    cylinder = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=12)
    for i, (actor, (positions, skel)) in enumerate(actors.items()):
        if skel is None or not skel.joints:
            raise ExportError(f"{where}, actor {actor}: missing skeleton")
        pos = np.asarray(positions)
        if pos.ndim == 2:
            pos = pos[None]
        j = len(skel.joints)
        if pos.ndim != 3 or pos.shape[1:] != (j, 3):
            raise ExportError(f"{where}, actor {actor}: positions of shape {pos.shape} for a {j}-joint skeleton")
        if not 0 <= frame < pos.shape[0]:
            raise ExportError(f"{where}, actor {actor}: frame {frame} outside 0..{pos.shape[0] - 1}")
        p = pos[frame].astype(np.float64)
        bad = ~np.isfinite(p).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ExportError(f"{where}, actor {actor}, frame {frame}, joint {skel.joints[k].name}: "
                              "non-finite position")
        body_rgba, hand_rgba = _PALETTE[i % len(_PALETTE)]
        meshes = {
            (kind, is_hand): (f"{actor}/{kind}-{'hand' if is_hand else 'body'}",
                              sphere if kind == "joint" else cylinder, hand_rgba if is_hand else body_rgba)
            for kind in ("joint", "bone") for is_hand in (False, True)
        }
        hands = hand_joints(skel)
        names = skel.joint_names
        for k, jt in enumerate(skel.joints):
            is_hand = k in hands
            r = hand_joint_radius if is_hand else joint_radius
            m = np.diag([r, r, r, 1.0])
            m[:3, 3] = p[k]
            _place(scene, joint_node(actor, jt.name), *meshes[("joint", is_hand)], m)
            if jt.parent >= 0:
                hand_bone = jt.parent in hands
                radius = hand_bone_radius if hand_bone else bone_radius
                _place(scene, bone_node(actor, names[jt.parent], jt.name), *meshes[("bone", hand_bone)],
                       _bone_matrix(p[jt.parent], p[k], radius))
    return scene


def write_snapshot_glb(
    source: TakeData | Mapping[str, ActorInput],
    path: str | Path,
    frame: int,
    *,
    overwrite: bool = False,
    take_id: str | None = None,
    **sizes: float,
) -> Path:
    """Write every actor's skeleton at ``frame`` as a glTF binary (``.glb``) file.

    ``sizes``: ``joint_radius``, ``hand_joint_radius``, ``bone_radius``, ``hand_bone_radius``
    in metres (see ``snapshot_scene``). Written atomically. Raises ``OutputExistsError`` when
    ``path`` exists and ``overwrite`` is false, ``ExportError`` for unusable input.
    """
    path = Path(path)
    _check_out(path, overwrite)
    scene = snapshot_scene(source, frame, take_id=take_id, **sizes)
    atomic_write_bytes(path, scene.export(file_type="glb"))
    return path


def _rot_points(source: TakeData | Iterable[Handover]) -> tuple[NDArray[np.float64], list[str]]:
    if isinstance(source, TakeData):
        source = source.handovers
    if not isinstance(source, Iterable):
        raise TypeError(
            f"source must be a TakeData or Handover records, got {type(source).__name__}; for a "
            "converted dataset use hands_data.export.from_dataset.write_dataset_rot_cloud"
        )
    rows = [(h.rot_world, h.kind.value) for h in source if isinstance(h, Handover) and h.rot_world is not None]
    if not rows:
        return np.zeros((0, 3)), []
    pts = np.array([r for r, _ in rows], dtype=np.float64)
    return pts, [k for _, k in rows]


def write_rot_cloud(
    source: TakeData | Iterable[Handover], path: str | Path, *, overwrite: bool = False
) -> int:
    """Write regions of transfer as a coloured point cloud; return the number of points.

    ``source``: a `TakeData` or an iterable of `Handover` (those without ``rot_world`` are
    left out; a converted dataset's: ``dataset_exports.write_dataset_rot_cloud``). The format
    follows the suffix: ``.glb`` (one point cloud node per handover kind, named ``rot/<kind>``)
    or ``.ply`` (one cloud, per-vertex colours). Colours: ``KIND_COLORS``. Written atomically.
    Raises ``ExportError`` for another suffix or when no handover has a region of transfer.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".glb", ".ply"):
        raise ExportError(f"{path}: suffix must be .glb or .ply, got {suffix or 'none'!r}", path=path)
    _check_out(path, overwrite)
    pts, kinds = _rot_points(source)
    if not len(pts):
        raise ExportError(f"{path}: no handover has a region of transfer (rot_world)", path=path)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        raise ExportError(f"{path}: region of transfer of handover {int(np.flatnonzero(~finite)[0])} is not finite",
                          path=path)
    colors = np.array([KIND_COLORS.get(k, _UNKNOWN_KIND) for k in kinds], dtype=np.uint8)
    if suffix == ".ply":
        blob = trimesh.PointCloud(pts, colors=colors).export(file_type="ply")
    else:
        scene = trimesh.Scene()
        karr = np.array(kinds)
        for kind in sorted(set(kinds)):
            sel = karr == kind
            scene.add_geometry(trimesh.PointCloud(pts[sel], colors=colors[sel]), geom_name=f"rot/{kind}",
                               node_name=f"rot/{kind}")
        blob = scene.export(file_type="glb")
    atomic_write_bytes(path, blob)
    return len(pts)
