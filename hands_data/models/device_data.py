"""Batch sources that build every batch on the training device, from arrays uploaded once.

``SplitTrajectorySource`` and ``SplitWindowSource`` (``data``) rebuild each batch in numpy on
the host (gather, canonicalise, z-score in float64); the loop then copies it to the device and
each prediction back. The sources here serve the same protocols (``sources.TrajectorySource``,
``sources.WindowSource``) from tensors on ``device``. On construction they upload, once, a
side's per-frame arrays (``Split.arrays``: human, robot, the canonical frame as ``[o, cos yaw,
sin yaw]`` float64, the state), the task's window rows, its normalisation statistics and, for
ROT and timing, each window's target or label. A batch is then a few gathers and elementwise
kernels on the device; ``robot_history``, ``to_world`` and the batches are device tensors, and
``idx`` may live on the device: nothing comes back to the host.

When the arrays do not fit the device (:func:`fits_device` leaves headroom for the model), they
stay in host memory, pinned for CUDA: a batch gathers its rows there into one buffer, sent with
one ``non_blocking`` copy, and ``idx`` is a CPU tensor (``index_device``). :func:`frame_bytes`
and :func:`split_device_bytes` say what a split needs.

Precision. Robot features, ROT targets and the map back to the world are computed in float64,
as numpy computes them. The human windows, nearly all of the data, are computed in ``compute``
precision, float64 by default: the batches then equal the numpy batches to the last float32
bit but for rounding ties (the tests hold them to 1e-6). In float32 a window is first centred
on a float32 reference near its values (:class:`_HumanKernel`), which keeps float32 exact on
the features that hardly vary, whose z-score divides by a std as small as the split's floor
(1e-5): uncentred float32 is off by 1e-2 there. ``compute=torch.float32`` cannot be exact
where the rotation about the up axis mixes a component of small std with one of large std (the
pelvis' own rotation columns: measured 4e-6 off on the test split, 1.4e-6 on a T = 25 split),
nor where a z-score is large (above 8 one float32 step is 1e-6); ``benchmarks/bench_train.py``
prints both.

The fused kernel. On the CPU, the float64 window is one pass: a function compiled once per
process with ``torch.compile`` (TorchInductor, which needs a C++ compiler) reads the float32
frames and their x/z-swapped copy, does the float64 multiply-adds in registers and writes the
float32 window, where the eager kernel makes four passes over float64 work buffers; the data
path takes about two thirds of the eager kernel's time (``bench_train.py``). Its batches equal
the eager kernel's to 1e-6 (the tests hold both to the numpy batches). ``fuse``: ``None``
(default) fuses on the CPU where the compiler works, and otherwise warns once
(:class:`HandsDataWarning`, with the reason) and runs the eager kernel; ``True`` raises
:class:`~hands_data.errors.RunError` where it cannot fuse; ``False`` never fuses. Compiling
takes 3-8 s, once per process (a new kind of window, about 0.5 s). On CUDA the kernel is the
eager one.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor
from torch.utils._python_dispatch import _get_current_dispatch_mode

from hands_data.errors import HandsDataWarning, RunError, SplitError
from hands_data.models.layout import HUMAN_CHANNELS, ROBOT_CHANNELS, FeatureLayout
from hands_data.models.sources import Batch
from hands_data.split import Split
from hands_data.split.features import to_canonical_points, to_canonical_vectors

__all__ = [
    "DeviceTrajectorySource",
    "DeviceWindowSource",
    "FRAME_FIXED_BYTES",
    "HEADROOM_FRACTION",
    "MIN_HEADROOM",
    "WINDOW_BYTES",
    "DEFAULT_COMPUTE",
    "fits_device",
    "frame_bytes",
    "fused_kernel",
    "split_device_bytes",
]

Side = Literal["train", "test"]

#: Device bytes per frame besides the human features ``(J, 9)`` float32, per task: the robot
#: (3 float32, not for timing), the frame table (float64: 9 for the frame, 12 + 12 for the robot's
#: maps into and out of it, not for timing) and the state (int8, trajectory only).
FRAME_FIXED_BYTES = {"trajectory": 3 * 4 + 33 * 8 + 1, "rot": 3 * 4 + 33 * 8, "timing": 9 * 8}
#: Device bytes per window of a task: its row (int64) and a ROT target (6 float32) or a timing
#: label (float32).
WINDOW_BYTES = {"trajectory": 8, "rot": 8 + 6 * 4, "timing": 8 + 4}
#: What a split may not take of a CUDA device: a quarter of it, at least 1 GiB, stays free for
#: the model, its optimiser state and the activations.
HEADROOM_FRACTION = 0.25
MIN_HEADROOM = 1 << 30


def frame_bytes(joints: int, task: str = "trajectory") -> int:
    """Device bytes one frame of a side's arrays takes for ``task`` at ``joints`` joints: ``36 J``
    for the human features and :data:`FRAME_FIXED_BYTES`; for the trajectory task 1,321 at
    J = 29 and 2,761 at J = 69."""
    return HUMAN_CHANNELS * 4 * joints + FRAME_FIXED_BYTES[task]


def split_device_bytes(split: Split, side: Side, task: str) -> int:
    """Device bytes a source of ``task`` on ``side`` of ``split`` uploads: every frame of the
    side's arrays (:func:`frame_bytes`) and the task's windows (:data:`WINDOW_BYTES`)."""
    s = split.manifest.side(side)
    joints = len(split.manifest.options.joints)
    return s.n_frames * frame_bytes(joints, task) + s.windows.get(task, 0) * WINDOW_BYTES[task]


def fits_device(nbytes: int, device: torch.device | str) -> bool:
    """Whether ``nbytes`` of arrays may live on ``device``: always on the CPU (host memory);
    on CUDA when its free memory (``torch.cuda.mem_get_info``) holds them and leaves
    :data:`HEADROOM_FRACTION` of the device (at least :data:`MIN_HEADROOM`) free."""
    dev = torch.device(device)
    if dev.type != "cuda":
        return True
    free, total = torch.cuda.mem_get_info(dev)
    return nbytes + max(MIN_HEADROOM, int(HEADROOM_FRACTION * total)) <= free


#: The human windows' arithmetic unless a source is told otherwise (see the module docstring).
DEFAULT_COMPUTE = torch.float64

#: Columns of the frame table: ``[cos yaw, sin yaw, 1, o (3), R^T o (3)]``, then (with a robot
#: group) the robot's map into the frame, ``M / std`` row-major (9) and its bias (3), and out of
#: it, ``std M^T`` (9) and its bias (3); ``v @ M = R_yaw^T v`` for row vectors.
_FRAME, _ROBOT_IN, _ROBOT_OUT = slice(0, 9), slice(9, 21), slice(21, 33)


def _frame_table(canon: NDArray, robot: tuple[NDArray, NDArray] | None) -> NDArray[np.float64]:
    """``(N, 9)`` or ``(N, 33)`` float64 frame table (:data:`_FRAME` ...) of ``(N, 4)``
    canonical frames and a robot group's ``(mean, std)``; numpy's float64 ``cos`` and ``sin`` of
    the yaw, as ``split.features`` takes them."""
    c64 = np.asarray(canon, dtype=np.float64)
    n = len(c64)
    o, c, s = c64[:, :3], np.cos(c64[:, 3]), np.sin(c64[:, 3])
    m = np.zeros((n, 3, 3))
    m[:, 0, 0], m[:, 0, 2], m[:, 1, 1], m[:, 2, 0], m[:, 2, 2] = c, s, 1.0, -s, c
    t = np.einsum("ni,nij->nj", o, m)  # R^T o
    parts = [c[:, None], s[:, None], np.ones((n, 1)), o, t]
    if robot is not None:
        mean, std = (np.asarray(a, dtype=np.float64).reshape(3) for a in robot)
        w = m.transpose(0, 2, 1)
        parts += [(m / std).reshape(n, 9), -(t + mean) / std, (std[:, None] * w).reshape(n, 9), mean @ w + o]
    return np.concatenate(parts, axis=1)


def _swap_xz(v: Tensor, out: Tensor | None = None) -> Tensor:
    """``(..., 3k)``: ``x`` and ``z`` of every 3-vector swapped, ``y`` zeroed (into ``out``)."""
    out = torch.empty_like(v) if out is None else out
    out[..., 0::3] = v[..., 2::3]
    out[..., 1::3] = 0.0
    out[..., 2::3] = v[..., 0::3]
    return out


def _affine(table: Tensor, p: Tensor) -> Tensor:
    """``p @ m + bias`` float32 for ``p (..., F, 3)`` and maps ``table (..., 12)`` (``m``
    row-major, then ``bias``), in float64."""
    lead = table.shape[:-1]
    t = table.reshape(-1, 12)
    out = torch.baddbmm(t[:, None, 9:], p.to(torch.float64).reshape(-1, p.shape[-2], 3), t[:, :9].view(-1, 3, 3))
    return out.view(*lead, p.shape[-2], 3).to(torch.float32)


def _z_scored(h: Tensor, s: Tensor, shift: Tensor, a: Tensor, b: Tensor) -> Tensor:
    """``shift + a * h + b * s`` in float64 (``h``, ``s`` float32 frames; the rest float64),
    rounded to float32: the window's expression, which the fused kernel compiles (written with
    ``addcmul``, it also runs eagerly in about 2 ms a paper-config window, where the same sum
    written with ``+`` and ``*`` measured 13-19 ms)."""
    z = torch.addcmul(shift, a, h.to(torch.float64))
    return z.addcmul_(b, s.to(torch.float64)).to(torch.float32)


def _fused_inputs(d: Tensor, sd: Tensor, shift: Tensor, a: Tensor, b: Tensor, j0: int, count: int,
                  frames: int) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
    """:func:`_z_scored`'s inputs for steps ``j0 .. j0 + count - 1`` of centred frames ``d``,
    ``sd (B, F, C)`` and coefficients ``(B, n, C)``: step ``j``'s frames ``j .. j + frames - 1`` as
    a sliding view ``(B, count, frames, C)``, the coefficients ``(B, count, 1, C)`` as fresh
    tensors (views of them would differ in offset from step to step, and each difference
    compiles another graph)."""
    dw, sw = (x[:, j0:j0 + frames + count - 1].unfold(1, frames, 1).transpose(-1, -2) for x in (d, sd))
    sl = slice(j0, j0 + count)
    return dw, sw, shift[:, sl, None].clone(), a[:, sl, None].clone(), b[:, sl, None].clone()


_FusedFn = Callable[[Tensor, Tensor, Tensor, Tensor, Tensor], Tensor]
#: Elements a work buffer's view starts into its memory (256 bytes in float32: alignment kept).
_PAD = 64
#: The compiled :func:`_z_scored` once :func:`fused_kernel` has tried, or the reason it failed.
_FUSED: dict[str, _FusedFn | str] = {}


def fused_kernel() -> _FusedFn | str:
    """:func:`_z_scored` compiled for the CPU (dynamic shapes, one graph), or why it could not
    be: the first call compiles it and checks it on a small window against the eager
    expression (to 1e-6, the tests' tolerance); the answer is kept for the process."""
    if "fn" not in _FUSED:
        try:
            import torch._dynamo

            if torch._dynamo.config.disable:  # torch.compile would return the eager function
                raise RuntimeError("torch.compile is disabled (torch._dynamo.config.disable, TORCH_COMPILE_DISABLE=1)")
            # a graph per kind of window (a batch of 1, a contiguous one), a few a process;
            # where torch.compile takes it, a limit above the default 8 of them
            if "recompile_limit" in inspect.signature(torch.compile).parameters:
                # the function takes it, its typed overloads do not name it
                fn = torch.compile(_z_scored, dynamic=True, fullgraph=True, recompile_limit=64)  # type: ignore[call-overload]
            else:
                fn = torch.compile(_z_scored, dynamic=True, fullgraph=True)
            # a step of a rollout (5 samples, 4 of 7 frames, 9 channels; no two sizes equal, or
            # the graph would specialise on it), in work buffers
            g = torch.Generator().manual_seed(0)
            d, sd = (torch.randn(_PAD + 5 * 7 * 9, generator=g)[_PAD:].view(5, 7, 9) for _ in range(2))
            shift, a, b = (torch.randn(5, 4, 9, generator=g, dtype=torch.float64) for _ in range(3))
            x = _fused_inputs(d, sd, shift, a, b, 2, 1, 4)
            if not torch.allclose(fn(*x), _z_scored(*x), rtol=0.0, atol=1e-6):
                raise RuntimeError("the compiled kernel's window differs from the eager expression's")
            _FUSED["fn"] = fn
        except Exception as e:  # any failure to compile or check it leaves the eager kernel
            _FUSED["fn"] = f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
    return _FUSED["fn"]


def _resolve_fuse(fuse: bool | None, device: torch.device, compute: torch.dtype) -> _FusedFn | None:
    """The fused kernel a source uses (see the module docstring), or ``None`` for the eager one."""
    if fuse is False or (fuse is None and (device.type != "cpu" or compute != torch.float64)):
        return None
    if device.type != "cpu" or compute != torch.float64:
        raise RunError(f"fuse=True: the fused kernel computes float64 on the CPU, not {compute} on {device}")
    fn = fused_kernel()
    if isinstance(fn, str):
        if fuse:
            raise RunError(f"fuse=True: torch.compile could not build the fused kernel ({fn})")
        if not _FUSED.get("warned"):
            _FUSED["warned"] = "yes"
            warnings.warn(f"the training data path runs its eager kernel, about 1.5 times as slow, with the same "
                          f"batches: torch.compile could not build the fused one ({fn}); it needs a C++ compiler "
                          "and torch.compile enabled", HandsDataWarning, stacklevel=4)
        return None
    return fn


class _HumanNorm:
    """A human normalisation group on the device as the constants of the kernel, float64 over
    ``C = 9 J`` channels (3 3-vectors a joint): ``R_yaw^T v = a * v + b * swap_xz(v)`` with ``a =
    [c, 1, c]``, ``b = [-s, 0, s]`` per 3-vector, so the z-score of ``R^T v - o`` is ``A * v + B *
    swap_xz(v) - ...`` for ``A = a / std``, ``B = b / std``; every per-frame vector is a product of
    the frame table's first columns with a constant matrix."""

    def __init__(self, mean: NDArray, std: NDArray, device: torch.device) -> None:
        m = np.asarray(mean, dtype=np.float64).reshape(-1)
        inv = 1.0 / np.asarray(std, dtype=np.float64).reshape(-1)
        C = len(m)
        xz, sign = np.tile([1.0, 0.0, 1.0], C // 3), np.tile([-1.0, 0.0, 1.0], C // 3)
        y = 1.0 - xz
        pos = [np.tile(np.eye(HUMAN_CHANNELS)[i], C // HUMAN_CHANNELS) for i in range(3)]  # o_x, o_y, o_z

        def swap(v: NDArray) -> NDArray:
            out = np.zeros_like(v)
            out[..., 0::3], out[..., 2::3] = v[..., 2::3], v[..., 0::3]
            return out

        zero = np.zeros(C)
        # the world reference H = R m + o: rows for [c, s, 1, o, R^T o]
        ref = np.stack([m * xz, -sign * swap(m), m * y, *pos, zero, zero, zero])
        # [A | B] = c [inv_xz | 0] + s [0 | inv_sign] + [inv_y | 0]
        ab = np.zeros((9, 2 * C))
        ab[0, :C], ab[1, C:], ab[2, :C] = inv * xz, inv * sign, inv * y
        t = lambda a: torch.as_tensor(a, dtype=torch.float64, device=device)  # noqa: E731
        self.C = C
        self.ref, self.ab = t(ref), t(ab)
        self.origin = t(np.stack([inv * p for p in pos]))  # (3, C): R^T o at the position channels, z-scaled
        self.inv_xz, self.inv_y, self.inv_sign = t(inv * xz), t(inv * y), t(inv * sign)
        self.shift0 = t(-m * inv)


@dataclass
class _Centred:
    """Human frames ``(B, F, C)`` centred on a float32 world reference ``H`` (``d = h - H``, ``sd
    = swap_xz(d)``, in the compute precision) and, per canonical frame ``j`` of ``n``, the
    coefficients ``(B, n, C)`` with ``z_j = shift_j + a_j * d + b_j * sd``."""

    d: Tensor
    sd: Tensor
    a: Tensor
    b: Tensor
    shift: Tensor


class _HumanKernel:
    """Human windows: float32 world ``(B, F, J, 9)`` -> canonical, z-scored float32.

    ``z = (R^T (h - o) - m) / std`` is computed as ``shift + a * (h - H) + b * swap_xz(h - H)``.
    In float64, ``H = 0``. In float32, ``H = R_0 m + o_0`` (the feature means put in the world
    by the first frame served, rounded to float32) and ``shift`` is the float64 z-score of
    ``H``: ``h - H`` is then exact for the features that hardly vary, the ones a tiny std
    magnifies. Work buffers are kept between calls. ``fused``: the compiled float64 window
    (:func:`fused_kernel`), which reads the float32 frames themselves (``d = h``, ``sd`` their
    float32 swap) instead of float64 copies.
    """

    def __init__(self, norm: _HumanNorm, joints: int, compute: torch.dtype, fused: _FusedFn | None = None) -> None:
        if compute not in (torch.float32, torch.float64):
            raise ValueError(f"compute must be torch.float32 or torch.float64, not {compute}")
        self.norm = norm
        self.J = joints
        self.compute = compute
        self.fused = fused
        self._buffers: dict[str, Tensor] = {}

    def buffer(self, name: str, shape: tuple[int, ...], dtype: torch.dtype) -> Tensor:
        """A work buffer of ``shape``, reused between calls (only this kernel writes it). It
        starts :data:`_PAD` elements into its memory, so that no window of it starts at offset 0:
        the fused kernel's compiled graph would specialise on that."""
        n = int(np.prod(shape))
        b = self._buffers.get(name)
        if b is None or b.numel() < n + _PAD or b.dtype != dtype:
            b = self._buffers[name] = torch.empty(n + _PAD, dtype=dtype, device=self.norm.ref.device)
        return b[_PAD:_PAD + n].view(shape)

    def centre(self, h: Tensor, fr: Tensor) -> _Centred:
        """Centre ``h (B, F, C)`` (float32 world frames) for the canonical frames ``fr (B, n, 9)``
        (the frame table's first columns)."""
        n, dt, C = self.norm, self.compute, self.norm.C
        ab = (fr @ n.ab).to(dt)
        if dt == torch.float64:  # float64 needs no centring: H = 0, shift_j = -(R_j^T o_j + m) / std
            shift = torch.addmm(n.shift0, fr[..., 6:9].reshape(-1, 3), n.origin, alpha=-1.0).view(fr.shape[0], -1, C)
            if self.fused is not None:  # the kernel reads the float32 frames: d = h exactly
                return _Centred(h, _swap_xz(h, self.buffer("sd32", tuple(h.shape), h.dtype)), ab[..., :C],
                                ab[..., C:], shift)
            d = self.buffer("d", tuple(h.shape), dt)
            d.copy_(h)
        else:
            d = self.buffer("d", tuple(h.shape), dt)
            ref = (fr[:, 0] @ n.ref).to(torch.float32)  # (B, C): the reference h is centred on
            r64 = ref.to(torch.float64)
            pqy = torch.stack([r64 * n.inv_xz, _swap_xz(r64) * n.inv_sign, torch.addcmul(n.shift0, r64, n.inv_y)], 1)
            # shift_j = c_j P + s_j Q + Y - z-scaled R_j^T o_j at the position channels
            shift = torch.baddbmm(fr[..., 6:9] @ n.origin, fr[..., :3], pqy, beta=-1.0).to(dt)
            torch.sub(h, ref[:, None], out=d)
        sd = _swap_xz(d, self.buffer("sd", tuple(h.shape), dt))
        return _Centred(d, sd, ab[..., :C], ab[..., C:], shift)

    def window(self, c: _Centred, j: int, first: int, frames: int) -> Tensor:
        """The z-scored window ``(B, frames, J, 9)`` float32 (a new tensor) of centred frames
        ``first .. first + frames - 1`` in canonical frame ``j``."""
        if self.fused is not None:
            if first != j:
                raise ValueError(f"the fused kernel's step {j} starts at frame {j}, not {first}")
            return self.steps(c, frames, j, 1)[:, 0]
        d, sd = c.d[:, first:first + frames], c.sd[:, first:first + frames]
        shift, a, b = c.shift[:, j, None], c.a[:, j, None], c.b[:, j, None]
        if self.compute == torch.float32:
            z = torch.addcmul(shift, d, a)
            z.addcmul_(sd, b)
            return z.view(z.shape[0], frames, self.J, HUMAN_CHANNELS)
        # float64 in a work buffer, rounded once into the new float32 window (on the CPU, doing
        # this a few samples at a time to keep the buffer in the cache measured no faster)
        z = torch.addcmul(shift, d, a, out=self.buffer("z", tuple(d.shape), d.dtype))
        z.addcmul_(sd, b)
        return z.to(torch.float32).view(z.shape[0], frames, self.J, HUMAN_CHANNELS)

    def steps(self, c: _Centred, frames: int, j0: int, count: int) -> Tensor:
        """The fused kernel's windows ``(B, count, frames, J, 9)`` float32 (a new tensor) of
        canonical frames ``j0 .. j0 + count - 1`` of ``c``, step ``j``'s of centred frames ``j ..
        j + frames - 1`` (as :meth:`window` with ``first = j``), in one call. The sources ask for
        one step at a time: a window of a paper-config batch is 3.3 MB, which the allocator
        serves from its heap, where a block of steps (13-33 MB) measured slower and far noisier
        in some processes (mapped afresh, its pages faulted in, each time)."""
        assert self.fused is not None
        # under a dispatch mode (a FLOP counter, a profiler's) compiled code cannot run: the
        # same expression runs eagerly, op by op, where the mode sees it
        fn = _z_scored if _get_current_dispatch_mode() is not None else self.fused
        z = fn(*_fused_inputs(c.d, c.sd, c.shift, c.a, c.b, j0, count, frames))
        return z.view(z.shape[0], count, frames, self.J, HUMAN_CHANNELS)


class _Store:
    """Named arrays indexed along their first axis: on ``device`` (resident) or in host memory
    (pinned for CUDA), where a batch's rows are gathered into one buffer that goes to the
    device with one ``non_blocking`` copy."""

    def __init__(self, arrays: dict[str, NDArray], device: torch.device, resident: bool) -> None:
        self.device = device
        self.resident = resident
        self.index_device = device if resident else torch.device("cpu")
        self._pin = not resident and device.type == "cuda"
        self.arrays: dict[str, Tensor] = {}
        for name, a in arrays.items():
            t = torch.from_numpy(np.array(a, copy=True))  # in memory: rows of a memory map gather slowly
            self.arrays[name] = t.to(device) if resident else (t.pin_memory() if self._pin else t)

    def take(self, wanted: Sequence[tuple[str, Tensor]], out: dict[str, Tensor] | None = None) -> list[Tensor]:
        """``arrays[name][index]`` on the device for each ``(name, index)``, ``index`` a 1-D
        int64 tensor on :attr:`index_device`; ``out`` names device tensors to gather into."""
        if self.resident:
            got = []
            for name, index in wanted:
                o = (out or {}).get(name)
                got.append(self.arrays[name].index_select(0, index) if o is None
                           else torch.index_select(self.arrays[name], 0, index, out=o))
            return got
        # one host buffer, the widest elements first (every part stays aligned), one copy
        place: dict[int, tuple[int, int, tuple[int, ...]]] = {}
        size = 0
        for i in sorted(range(len(wanted)), key=lambda i: -self.arrays[wanted[i][0]].element_size()):
            a = self.arrays[wanted[i][0]]
            shape = (len(wanted[i][1]), *a.shape[1:])
            place[i] = (size, int(np.prod(shape)) * a.element_size(), shape)
            size += place[i][1]
        buf = torch.empty(size, dtype=torch.uint8, pin_memory=self._pin)
        for i, (name, index) in enumerate(wanted):
            at, nbytes, shape = place[i]
            a = self.arrays[name]
            torch.index_select(a, 0, index, out=buf[at:at + nbytes].view(a.dtype).view(shape))
        dev = buf.to(self.device, non_blocking=True)
        return [dev[place[i][0]:place[i][0] + place[i][1]].view(self.arrays[name].dtype).view(place[i][2])
                for i, (name, _) in enumerate(wanted)]


def _side_store(split: Split, side: Side, task: str, device: torch.device, resident: bool | None,
                robot: str | None, extra: dict[str, NDArray]) -> _Store:
    """The side's arrays for ``task``: human, the frame table (with the ``robot`` group's maps),
    robot and state where the task reads them, and ``extra`` per-window arrays."""
    arr = split.arrays(side)
    n = len(arr.human)
    arrays: dict[str, NDArray] = {
        "human": np.asarray(arr.human, dtype=np.float32).reshape(n, -1),
        "frame": _frame_table(arr.canon, None if robot is None else split.stats(robot)), **extra,
    }
    if robot is not None:
        arrays["robot"] = np.asarray(arr.robot, dtype=np.float32)
    if task == "trajectory":
        arrays["state"] = np.asarray(arr.state, dtype=np.int8)
    if resident is None:
        resident = fits_device(split_device_bytes(split, side, task), device)
    return _Store(arrays, device, resident)


def _human_kernel(split: Split, task: str, device: torch.device, compute: torch.dtype | None,
                  fuse: bool | None) -> _HumanKernel:
    """The kernel of ``task``'s human windows: its normalisation group on ``device``, in
    ``compute`` precision (``None``: :data:`DEFAULT_COMPUTE`), fused as ``fuse`` says."""
    dt = DEFAULT_COMPUTE if compute is None else compute
    return _HumanKernel(_HumanNorm(*split.stats(f"{task}.human"), device), len(split.manifest.options.joints), dt,
                        _resolve_fuse(fuse, device, dt))


def _layout(split: Split) -> FeatureLayout:
    o = split.manifest.options
    return FeatureLayout(tuple(o.joints), o.window)


@dataclass
class _Rollout:
    """What steps ``k0 .. k0 + n - 1`` of one batch of starts share, gathered at once: the
    union of their windows (human centred; robot in the world, and z-scored in each step's
    frame), the steps' frame tables ``(B, n, 33)`` and next states ``(B, n)``."""

    idx: Tensor
    version: int
    k0: int
    n: int
    human: _Centred
    robot_world: Tensor  # (B, 2T + n - 1, 3)
    robot: Tensor  # (B, n, 2T, 3)
    frames: Tensor
    state: Tensor

    def holds(self, idx: Tensor, step_k: int) -> bool:
        return self.idx is idx and self.version == idx._version and self.k0 <= step_k < self.k0 + self.n


class DeviceTrajectorySource:
    """``TrajectorySource`` over the trajectory windows of one side of a split, built on
    ``device``: start ``i`` is trajectory window ``i`` and the batches are those of
    ``SplitTrajectorySource`` (see the module docstring for the precision).

    The steps of a rollout share most of their frames: ``seed_history`` gathers the frames of
    ``steps`` steps (default: the split's ``l``) of its starts at once, and the batches of the
    same ``idx`` (the same tensor, unchanged) are cut from them; any other batch gathers its own
    step's frames. ``resident``: keep the arrays on the device (``None``: when
    :func:`fits_device`); ``compute``: the human windows' arithmetic (``None``:
    :data:`DEFAULT_COMPUTE`); ``fuse``: the fused kernel (see the module docstring).
    """

    def __init__(self, split: Split, side: Side = "train", device: torch.device | str = "cpu", *,
                 steps: int | None = None, resident: bool | None = None,
                 compute: torch.dtype | None = None, fuse: bool | None = None) -> None:
        self.split, self.side = split, side
        self.device = torch.device(device)
        self.layout = _layout(split)
        self.rollout = split.manifest.options.rollout
        self.steps = self.rollout if steps is None else steps
        if not 1 <= self.steps <= self.rollout:
            raise ValueError(f"steps {self.steps} outside 1..{self.rollout} (the split's l)")
        # the kernel first: a fuse= it cannot honour is refused before the arrays are uploaded
        self._human = _human_kernel(split, "trajectory", self.device, compute, fuse)
        self._store = _side_store(split, side, "trajectory", self.device, resident, "trajectory.robot", {})
        self.index_device = self._store.index_device
        self.resident = self._store.resident
        rows = np.asarray(split.task_rows("trajectory", side), dtype=np.int64)
        self._rows0 = torch.from_numpy(rows.copy()).to(self.index_device)
        self._cache: _Rollout | None = None

    def __len__(self) -> int:
        return len(self._rows0)

    def _check_step(self, step_k: int) -> None:
        if not 0 <= step_k < self.rollout:
            raise ValueError(f"rollout step {step_k} outside 0..{self.rollout - 1} (the split's l)")

    def _gather(self, idx: Tensor, k0: int, n: int) -> _Rollout:
        T, dev = self.layout.T, self.index_device
        rows = self._rows0[idx.to(dev)] + k0  # (B,) the last observed row of step k0
        B, F = len(rows), 2 * T + n - 1
        union = (rows[:, None] + torch.arange(1 - T, T + n, device=dev)).reshape(-1)
        steps = (rows[:, None] + torch.arange(n, device=dev)).reshape(-1)
        into = {"human": self._human.buffer("h", (B * F, self.layout.D_h), torch.float32)} if self.resident else None
        h, r, fr, st = self._store.take([("human", union), ("robot", union), ("frame", steps), ("state", steps + 1)],
                                        into)
        fr = fr.view(B, n, -1)
        r = r.view(B, F, ROBOT_CHANNELS)
        robot_w = r.unfold(1, 2 * T, 1).transpose(-1, -2)  # (B, n, 2T, 3)
        human = self._human.centre(h.view(B, F, -1), fr[..., _FRAME])
        return _Rollout(idx, idx._version, k0, n, human, r,
                        _affine(fr[..., _ROBOT_IN], robot_w), fr, st.view(B, n).to(torch.int64))

    def _rollout(self, idx: Tensor, step_k: int, *, whole: bool = False) -> _Rollout:
        """The frames of step ``step_k`` of ``idx``: the cached ones, else gathered for this step
        (``whole``: for steps ``step_k .. steps - 1``, a rollout about to run)."""
        self._check_step(step_k)
        c = self._cache
        if c is None or not c.holds(idx, step_k):
            n = self.steps - step_k if whole and step_k < self.steps else 1
            c = self._cache = self._gather(idx, step_k, n)
        return c

    def seed_history(self, idx: Tensor) -> Tensor:
        return self._rollout(idx, 0, whole=True).robot_world[:, : self.layout.T].clone()

    def batch(self, idx: Tensor, step_k: int, robot_history: Tensor | None) -> Batch:
        T = self.layout.T
        c = self._rollout(idx, step_k)
        j = step_k - c.k0
        human = self._human.window(c.human, j, j, 2 * T)
        robot = c.robot[:, j]
        if robot_history is None:
            past_robot = robot[:, :T]
        else:
            want = (len(robot), T, ROBOT_CHANNELS)
            if tuple(robot_history.shape) != want:
                raise ValueError(f"robot_history has shape {tuple(robot_history.shape)}, expected {want}")
            past_robot = _affine(c.frames[:, j, _ROBOT_IN], robot_history.to(self.device))
        return {
            "past_human": human[:, :T], "past_robot": past_robot, "future_human": human[:, T:],
            "future_robot": robot[:, T:], "state": c.state[:, j], "target": robot[:, T],
        }

    def to_world(self, idx: Tensor, step_k: int, robot: Tensor) -> Tensor:
        self._check_step(step_k)
        c = self._cache
        if c is not None and c.holds(idx, step_k):
            fr = c.frames[:, step_k - c.k0]
        else:
            (fr,) = self._store.take([("frame", self._rows0[idx.to(self.index_device)] + step_k)])
        return _affine(fr[:, _ROBOT_OUT], robot.to(self.device)[:, None])[:, 0]


def _window_targets(split: Split, side: Side, task: str, rows: NDArray[np.int64]) -> dict[str, NDArray]:
    """Per window: ROT ``target (W, 6)`` float32 ``[z-scored p, q]`` in the window's canonical
    frame, timing ``label (W,)`` float32 (as ``Split.batch``; from the window and event tables)."""
    w = split.windows(side, task)
    if task == "timing":
        return {"label": w["timing_label"].to_numpy(dtype=np.float32)}
    k = w["event"].to_numpy(dtype=np.int64)
    if (k < 0).any():
        raise SplitError(f"row {int(rows[k < 0][0])} is in no handover event; rot windows end inside one",
                         path=split.path)
    ev = split.events(side).iloc[k]
    pw = ev[[f"p_world_{a}" for a in "xyz"]].to_numpy(dtype=np.float64)
    qw = ev[[f"q_world_{a}" for a in "xyz"]].to_numpy(dtype=np.float64)
    canon = np.asarray(split.arrays(side).canon[rows], dtype=np.float64)
    p = split.normalize("rot.p", to_canonical_points(pw, canon[:, :3], canon[:, 3]))
    q = to_canonical_vectors(qw, canon[:, 3]).astype(np.float32)
    return {"target": np.concatenate([p, q], axis=1).astype(np.float32)}


class DeviceWindowSource:
    """``WindowSource`` over the ROT or timing windows of one side of a split, built on
    ``device``: the batches of ``SplitWindowSource`` (ROT ``human``, ``robot``, ``target (B, 6)``;
    timing ``human``, ``label (B,)``). ``resident``, ``compute`` and ``fuse`` as for
    :class:`DeviceTrajectorySource`."""

    def __init__(self, split: Split, side: Side, task: Literal["rot", "timing"],
                 device: torch.device | str = "cpu", *, resident: bool | None = None,
                 compute: torch.dtype | None = None, fuse: bool | None = None) -> None:
        if task not in ("rot", "timing"):
            raise ValueError(f"a window source serves rot or timing, not {task!r}")
        self.split, self.side, self.task = split, side, task
        self.device = torch.device(device)
        self.layout = _layout(split)
        rows = np.asarray(split.task_rows(task, side), dtype=np.int64)
        self._n = len(rows)
        self._human = _human_kernel(split, task, self.device, compute, fuse)  # first, as above
        self._store = _side_store(split, side, task, self.device, resident, "rot.robot" if task == "rot" else None,
                                  _window_targets(split, side, task, rows))
        self.index_device = self._store.index_device
        self.resident = self._store.resident
        self._rows0 = torch.from_numpy(rows.copy()).to(self.index_device)
        self._span = torch.arange(1 - self.layout.T, 1, device=self.index_device)

    def __len__(self) -> int:
        return self._n

    def batch(self, idx: Tensor) -> Batch:
        T = self.layout.T
        i = idx.to(self.index_device)
        rows = self._rows0[i]
        B = len(rows)
        frames = (rows[:, None] + self._span).reshape(-1)
        into = {"human": self._human.buffer("h", (B * T, self.layout.D_h), torch.float32)} if self.resident else None
        if self.task == "timing":
            h, fr, label = self._store.take([("human", frames), ("frame", rows), ("label", i)], into)
            return {"human": self._windows(h, fr), "label": label}
        h, r, fr, target = self._store.take([("human", frames), ("robot", frames), ("frame", rows), ("target", i)],
                                            into)
        return {"human": self._windows(h, fr), "robot": _affine(fr[:, _ROBOT_IN], r.view(B, T, ROBOT_CHANNELS)),
                "target": target}

    def _windows(self, h: Tensor, fr: Tensor) -> Tensor:
        T = self.layout.T
        return self._human.window(self._human.centre(h.view(len(fr), T, -1), fr[:, None, _FRAME]), 0, 0, T)
