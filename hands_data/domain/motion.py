"""`Motion`: one actor's skeletal animation, the common result of every motion reader.

Bulk arrays are numpy; lengths are metres; rotations are local rotation matrices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import NS_PER_S, RootConvention
from hands_data.errors import SkeletonError
from hands_data.kinematics.fk import fk, topological_order
from hands_data.kinematics.rotations import rotmat_to_unitquat

__all__ = ["EndSite", "Motion"]


@dataclass(frozen=True)
class EndSite:
    """A leaf marker without channels (BVH ``End Site``, FBX ``*_end`` bones): kept, not a joint.

    ``parent`` indexes ``Motion.joint_names``; ``offset`` is ``(3,)`` metres in the parent's frame.
    """

    parent: int
    offset: tuple[float, float, float]
    name: str = ""


@dataclass(eq=False)
class Motion:
    """One actor's animation on a regular frame grid.

    Attributes
    ----------
    joint_names: names in storage (file) order, namespace prefix removed (it is ``actor``).
    parents: ``(J,)`` int, ``-1`` for a root.
    offsets: ``(J, 3)`` float64 metres, rest translation of each joint in its parent's frame.
    local_rotations: ``(F, J, 3, 3)`` float64 local rotation matrices.
    local_translations: ``(F, J, 3)`` float64 metres, per-frame local translations (equal to
        ``offsets`` for joints without position channels; for a root with position channels,
        the channels, see ``root_convention``).
    frame_period_ns: integer frame period.
    channels: per joint, the source's channel names in file order (empty where not applicable).
    end_sites: leaf markers that are not joints.
    actor: actor name (namespace) or ``None``.
    source: file the motion was read from.
    source_unit: the unit lengths were given in (``"m"``, ``"cm"``, ``"mm"``; an FBX scale
        that is none of them reads as its size, e.g. ``"2.54 m"``).
    unit_detected: whether ``source_unit`` was detected (``True``) or given by the caller.
    root_convention: how root position channels and the root OFFSET were combined.
    up_axis: the source's up axis before any conversion (outputs are always Y-up).
    notes: what a lenient reading did (e.g. "Frames: said 100, data has 98"), for the record.
    """

    joint_names: tuple[str, ...]
    parents: NDArray[np.intp]
    offsets: NDArray[np.float64]
    local_rotations: NDArray[np.float64]
    local_translations: NDArray[np.float64]
    frame_period_ns: int
    channels: tuple[tuple[str, ...], ...] = ()
    end_sites: tuple[EndSite, ...] = ()
    actor: str | None = None
    source: Path | None = None
    source_unit: str = "m"
    unit_detected: bool = False
    root_convention: RootConvention = "channels"
    up_axis: str = "Y"
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.joint_names = tuple(self.joint_names)
        self.parents = np.asarray(self.parents, dtype=np.intp)
        n = len(self.joint_names)
        if self.parents.shape != (n,):
            raise SkeletonError(f"{self.source}: parents has shape {self.parents.shape}, expected ({n},)")
        if self.offsets.shape != (n, 3):
            raise SkeletonError(f"{self.source}: offsets has shape {self.offsets.shape}, expected ({n}, 3)")
        f = self.local_rotations.shape[0]
        if self.local_rotations.shape != (f, n, 3, 3):
            raise SkeletonError(
                f"{self.source}: local_rotations has shape {self.local_rotations.shape}, expected ({f}, {n}, 3, 3)"
            )
        if self.local_translations.shape != (f, n, 3):
            raise SkeletonError(
                f"{self.source}: local_translations has shape {self.local_translations.shape}, expected ({f}, {n}, 3)"
            )
        if len(set(self.joint_names)) != n:
            dup = sorted({x for x in self.joint_names if self.joint_names.count(x) > 1})
            raise SkeletonError(f"{self.source}: duplicate joint names {dup}")
        if self.frame_period_ns <= 0:
            raise SkeletonError(f"{self.source}: frame period must be positive, got {self.frame_period_ns} ns")
        topological_order(self.parents)  # raises on cycles

    # -- sizes and time ---------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.local_rotations.shape[0])

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def fps(self) -> float:
        """Frame rate in Hz, derived for display."""
        return NS_PER_S / self.frame_period_ns

    def t_ns(self) -> NDArray[np.int64]:
        """``(F,)`` int64 time of each frame in nanoseconds: ``f * frame_period_ns``."""
        return np.arange(self.n_frames, dtype=np.int64) * np.int64(self.frame_period_ns)

    def joint_index(self, name: str) -> int:
        """Index of a joint by exact name; raises ``SkeletonError`` naming the file."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise SkeletonError(f"{self.source}: no joint named {name!r}") from None

    # -- kinematics -------------------------------------------------------------------------
    @cached_property
    def _fk(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return fk(self.parents, self.local_rotations, self.local_translations)

    def world_positions(self) -> NDArray[np.float64]:
        """``(F, J, 3)`` float64 world positions in metres, joints in file order."""
        return self._fk[1]

    def world_rotations(self) -> NDArray[np.float64]:
        """``(F, J, 3, 3)`` float64 world rotation matrices."""
        return self._fk[0]

    def local_unitquats(self) -> NDArray[np.float64]:
        """``(F, J, 4)`` float64 local rotations as unit quaternions xyzw, ``w >= 0``.

        When ``local_rotations`` is a view of a joint-major buffer (as the readers return), the
        conversion runs on that buffer (no frame-major copy) and the result is a view of a
        joint-major ``(J, F, 4)`` array; the values are the same (each rotation on its own).
        """
        r = self.local_rotations
        jm = r.transpose(1, 0, 2, 3)
        if jm.flags.c_contiguous and not r.flags.c_contiguous:
            return rotmat_to_unitquat(jm).transpose(1, 0, 2)
        return rotmat_to_unitquat(r)

    def rest_positions(self) -> NDArray[np.float64]:
        """``(J, 3)`` world positions of the rest pose (identity rotations, ``offsets``)."""
        eye = np.broadcast_to(np.eye(3), (1, self.n_joints, 3, 3))
        return fk(self.parents, eye, self.offsets)[1][0]

    def select_frames(self, frames: slice) -> Motion:
        """A new Motion over a slice of frames (arrays are views where numpy allows)."""
        return Motion(
            joint_names=self.joint_names, parents=self.parents, offsets=self.offsets,
            local_rotations=self.local_rotations[frames],
            local_translations=self.local_translations[frames],
            frame_period_ns=self.frame_period_ns, channels=self.channels,
            end_sites=self.end_sites, actor=self.actor, source=self.source,
            source_unit=self.source_unit, unit_detected=self.unit_detected,
            root_convention=self.root_convention, up_axis=self.up_axis, notes=list(self.notes),
        )
