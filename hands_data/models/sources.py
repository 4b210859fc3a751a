"""Where the training loops get their batches: two small protocols and reference sources.

The loops never see files. A ``TrajectorySource`` serves the SVAE: for a batch of start indices
and a rollout step ``k`` it builds the windows of frame ``t = t0 + k`` (canonical frame of
``t - 1``, z-scored) from a robot history the loop supplies, and maps predictions back to the
world for the autoregressive feed-back. A ``WindowSource`` serves the ROT and timing models:
fixed windows and targets by index.

Batch keys (all ``float32`` unless said; ``B`` samples, ``T`` frames, ``J`` joints):

- trajectory: ``past_human (B,T,J,9)``, ``past_robot (B,T,3)``, ``future_human (B,T,J,9)``,
  ``future_robot (B,T,3)`` (``future_robot[:, 0]`` is the target), ``state (B,)`` int64 in
  ``0..2``, ``target (B,3)``;
- ROT: ``human (B,T,J,9)``, ``robot (B,T,3)``, ``target (B,6)`` (z-scored position, unit
  direction);
- timing: ``human (B,T,J,9)``, ``label (B,)`` in ``{0, 1}``.

``ArrayWindowSource`` serves any such arrays (memory maps included: a batch reads only its
rows). ``TakeTrajectorySource`` is the reference trajectory source over whole takes in world
coordinates with a per-frame heading frame (origin, yaw about the up axis) given by the caller.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import Tensor

from hands_data.kinematics.rotations import axis_angle_rotmat
from hands_data.models.layout import HUMAN_CHANNELS, ROBOT_CHANNELS, FeatureLayout

__all__ = [
    "ArrayWindowSource",
    "Batch",
    "NormStats",
    "TakeArrays",
    "TakeTrajectorySource",
    "TrajectorySource",
    "WindowSource",
    "heading_frames",
]

Batch = dict[str, Tensor]
UpAxis = Literal["x", "y", "z"]
_AXES = {"x": 0, "y": 1, "z": 2}


@runtime_checkable
class TrajectorySource(Protocol):
    """Serves SVAE rollouts. ``idx`` is a ``(B,)`` int64 tensor of start indices ``0..len-1``."""

    layout: FeatureLayout

    def __len__(self) -> int:
        """Number of start indices."""
        ...

    def seed_history(self, idx: Tensor) -> Tensor:
        """Ground-truth robot history ``r[t0-T : t0]`` of each start, world metres ``(B, T, 3)``."""
        ...

    def batch(self, idx: Tensor, step_k: int, robot_history: Tensor | None) -> Batch:
        """Windows for ``t = t0 + step_k``; ``robot_history`` ``(B, T, 3)`` world metres is the
        past robot to use (``None``: the ground truth ``r[t-T : t]``)."""
        ...

    def to_world(self, idx: Tensor, step_k: int, robot: Tensor) -> Tensor:
        """Z-scored canonical positions ``(B, 3)`` of step ``step_k`` to world metres ``(B, 3)``."""
        ...


@runtime_checkable
class WindowSource(Protocol):
    """Serves fixed windows (ROT, timing) by index."""

    layout: FeatureLayout

    def __len__(self) -> int: ...

    def batch(self, idx: Tensor) -> Batch: ...


_KNOWN_SHAPES = {
    "human": lambda lay: (lay.T, lay.J, HUMAN_CHANNELS),
    "robot": lambda lay: (lay.T, ROBOT_CHANNELS),
    "target": lambda lay: (6,),
    "label": lambda lay: (),
}


class ArrayWindowSource:
    """A ``WindowSource`` over arrays with one row per window (numpy, memmap or torch)."""

    def __init__(self, layout: FeatureLayout, arrays: Mapping[str, ArrayLike | Tensor]) -> None:
        self.layout = layout
        self.arrays: dict[str, np.ndarray] = {}
        n: int | None = None
        for key, arr in arrays.items():
            a = arr.numpy() if isinstance(arr, Tensor) else arr
            if not isinstance(a, np.ndarray):
                a = np.asarray(a)
            want = _KNOWN_SHAPES[key](layout) if key in _KNOWN_SHAPES else None
            if want is not None and tuple(a.shape[1:]) != want:
                raise ValueError(f"array {key!r} has rows of shape {a.shape[1:]}, expected {want}")
            if n is not None and len(a) != n:
                raise ValueError(f"array {key!r} has {len(a)} rows, the others {n}")
            n = len(a)
            self.arrays[key] = a
        if n is None:
            raise ValueError("no arrays given")
        self._n = n

    def __len__(self) -> int:
        return self._n

    def batch(self, idx: Tensor) -> Batch:
        rows = idx.cpu().numpy()
        out: Batch = {}
        for key, a in self.arrays.items():
            b = np.ascontiguousarray(a[rows])
            t = torch.from_numpy(b)
            out[key] = t.float() if t.is_floating_point() else t
        return out


@dataclass(frozen=True)
class NormStats:
    """Per-feature z-score statistics (train windows only, after canonicalisation)."""

    human_mean: NDArray[np.float64]  # (J, 9)
    human_std: NDArray[np.float64]  # (J, 9)
    robot_mean: NDArray[np.float64]  # (3,)
    robot_std: NDArray[np.float64]  # (3,)

    def __post_init__(self) -> None:
        for name in ("human_mean", "human_std", "robot_mean", "robot_std"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if name.endswith("std"):
                a = np.where(a < 1e-8, 1.0, a)  # constant features: std 1, as MVAE
            object.__setattr__(self, name, a)


@dataclass(frozen=True)
class TakeArrays:
    """One take in world coordinates, ``N`` frames.

    ``human (N, J, 9)``: per joint position (m) and rot6d of the global orientation;
    ``robot (N, 3)``: end-effector position (m); ``state (N,)``: 0 idle, 1 handing_in,
    2 taking_away; ``origin (N, 3)`` and ``yaw (N,)`` (rad, about the up axis): the heading
    frame of each frame (see ``heading_frames``).
    """

    human: NDArray[np.floating]
    robot: NDArray[np.floating]
    state: NDArray[np.integer]
    origin: NDArray[np.floating]
    yaw: NDArray[np.floating]


def heading_frames(pelvis: ArrayLike, forward: ArrayLike, up_axis: UpAxis) -> tuple[NDArray, NDArray]:
    """Heading frame per frame: origin = pelvis ``(N, 3)`` with the up coordinate zeroed; yaw
    ``(N,)`` = angle about the up axis that turns the next axis after up (``z`` for ``y`` up)
    onto the ground projection of ``forward (N, 3)``."""
    u = _AXES[up_axis]
    a, b = (u + 2) % 3, (u + 1) % 3
    origin = np.array(pelvis, dtype=np.float64)
    origin[..., u] = 0.0
    f = np.asarray(forward, dtype=np.float64)
    return origin, np.arctan2(f[..., a], f[..., b])


class TakeTrajectorySource:
    """Reference ``TrajectorySource`` over whole takes (world coordinates, see ``TakeArrays``).

    Start indices are ``(take, t0)`` pairs: by default every ``t0`` with ``T <= t0`` and
    ``t0 + rollout - 1 + T <= N`` (the rollout's future windows exist). With
    ``pad_future=True`` (evaluation), starts only need ``T <= t0 < N`` and future windows that
    run past the take repeat its last frame (only the posterior latent reads them).
    """

    def __init__(
        self,
        layout: FeatureLayout,
        takes: Sequence[TakeArrays],
        stats: NormStats,
        *,
        up_axis: UpAxis = "y",
        rollout: int = 1,
        starts: Sequence[tuple[int, int]] | None = None,
        pad_future: bool = False,
    ) -> None:
        self.layout = layout
        self.stats = stats
        self.up_axis = up_axis
        self.pad_future = pad_future
        T = layout.T
        lengths = []
        for i, tk in enumerate(takes):
            n = len(tk.robot)
            shapes = {
                "human": (tk.human.shape, (n, layout.J, HUMAN_CHANNELS)),
                "robot": (tk.robot.shape, (n, ROBOT_CHANNELS)),
                "state": (tk.state.shape, (n,)),
                "origin": (tk.origin.shape, (n, 3)),
                "yaw": (tk.yaw.shape, (n,)),
            }
            for name, (got, want) in shapes.items():
                if tuple(got) != want:
                    raise ValueError(f"take {i}: {name} has shape {tuple(got)}, expected {want}")
            lengths.append(n)
        self._h = np.concatenate([tk.human for tk in takes]).astype(np.float64)
        self._r = np.concatenate([tk.robot for tk in takes]).astype(np.float64)
        self._s = np.concatenate([tk.state for tk in takes]).astype(np.int64)
        self._o = np.concatenate([tk.origin for tk in takes]).astype(np.float64)
        self._yaw = np.concatenate([tk.yaw for tk in takes]).astype(np.float64)
        self._offset = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
        self._len = np.asarray(lengths, dtype=np.int64)
        if starts is None:
            pairs = [(i, t0) for i, n in enumerate(lengths) for t0 in range(T, n - (rollout - 1) - T + 1)]
        else:
            pairs = [(int(i), int(t0)) for i, t0 in starts]
            for i, t0 in pairs:
                last = lengths[i] - 1 if pad_future else lengths[i] - (rollout - 1) - T
                if not (0 <= i < len(lengths)) or not (T <= t0 <= last):
                    raise ValueError(f"start (take {i}, frame {t0}) outside {T}..{last}")
        self.starts = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self.starts)

    def _global(self, idx: Tensor, step_k: int) -> tuple[NDArray, NDArray]:
        """Global frame index of ``t`` and of each take's last frame."""
        rows = self.starts[idx.cpu().numpy()]
        take, t = rows[:, 0], rows[:, 1] + step_k
        if np.any(t >= self._len[take]):
            raise ValueError(f"rollout step {step_k} runs past the end of a take")
        return self._offset[take] + t, self._offset[take] + self._len[take] - 1

    def _frame(self, g: NDArray) -> tuple[NDArray, NDArray]:
        """Canonical frame of the last observed frame ``t - 1``: origin ``(B,3)``, rotation ``(B,3,3)``."""
        return self._o[g - 1], axis_angle_rotmat(self.up_axis.upper(), self._yaw[g - 1])

    @staticmethod
    def _to_local(v: NDArray, rot: NDArray) -> NDArray:
        # R^T v for each sample b, over any middle dimensions
        return np.einsum("bij,b...i->b...j", rot, v)

    def _robot_local(self, r: NDArray, o: NDArray, rot: NDArray) -> NDArray:
        p = self._to_local(r - o[:, None, :], rot)
        return (p - self.stats.robot_mean) / self.stats.robot_std

    def seed_history(self, idx: Tensor) -> Tensor:
        g, _ = self._global(idx, 0)
        win = g[:, None] + np.arange(-self.layout.T, 0)
        return torch.from_numpy(self._r[win].astype(np.float32))

    def batch(self, idx: Tensor, step_k: int, robot_history: Tensor | None) -> Batch:
        T = self.layout.T
        g, last = self._global(idx, step_k)
        o, rot = self._frame(g)
        past = g[:, None] + np.arange(-T, 0)
        fut = g[:, None] + np.arange(0, T)
        if self.pad_future:
            fut = np.minimum(fut, last[:, None])
        elif np.any(fut > last[:, None]):
            raise ValueError(f"rollout step {step_k}: a future window runs past the end of its take")
        hist = self._r[past] if robot_history is None else robot_history.detach().cpu().numpy().astype(np.float64)
        if hist.shape != (len(g), T, ROBOT_CHANNELS):
            raise ValueError(f"robot_history has shape {hist.shape}, expected {(len(g), T, 3)}")

        def human(win: NDArray) -> NDArray:
            h = self._h[win]  # (B, T, J, 9)
            pos = self._to_local(h[..., 0:3] - o[:, None, None, :], rot)
            a1 = self._to_local(h[..., 3:6], rot)
            a2 = self._to_local(h[..., 6:9], rot)
            return (np.concatenate([pos, a1, a2], axis=-1) - self.stats.human_mean) / self.stats.human_std

        f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
        future_robot = self._robot_local(self._r[fut], o, rot)
        return {
            "past_human": f32(human(past)),
            "past_robot": f32(self._robot_local(hist, o, rot)),
            "future_human": f32(human(fut)),
            "future_robot": f32(future_robot),
            "state": torch.from_numpy(self._s[g]),
            "target": f32(future_robot[:, 0]),
        }

    def to_world(self, idx: Tensor, step_k: int, robot: Tensor) -> Tensor:
        g, _ = self._global(idx, step_k)
        o, rot = self._frame(g)
        p = robot.detach().cpu().numpy().astype(np.float64) * self.stats.robot_std + self.stats.robot_mean
        return torch.from_numpy((np.einsum("bij,bj->bi", rot, p) + o).astype(np.float32))
