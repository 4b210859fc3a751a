"""Checkpoints as ``safetensors`` files: tensors plus one JSON metadata header, never pickles.

Tensor names:

- ``model/<module>/<state_dict key>``: model weights (``module`` = ``svae``, ``lc``, ``rot``,
  ``timing``);
- ``optim/<name>/<param index>/<state key>``: optimiser state (Adam moments and step);
- ``rng/run`` (the run's ``torch.Generator`` state), ``rng/torch`` (the global CPU state);
- ``extra/<name>``: anything else the caller stores (e.g. normalisation statistics).

Metadata (safetensors' ``__metadata__``, string to string): ``format`` =
``hands-data-checkpoint``, ``format_version``, and ``meta``, a JSON object with ``kind``
(``trajectory``, ``rot``, ``timing``), ``config`` (the resolved run config), ``layout``
(joint names, ``J``, ``D_h``, ``T``), ``split_hash``, ``progress`` (stage, epoch, steps) and
``optim`` (each optimiser's ``param_groups``).
"""

from __future__ import annotations

import json
import os
import stat
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from hands_data.atomic import atomic_path
from hands_data.bounded import file_kind
from hands_data.errors import CheckpointError, CheckpointLayoutError, printable
from hands_data.models.layout import FeatureLayout

__all__ = [
    "Checkpoint",
    "FORMAT",
    "FORMAT_VERSION",
    "check_checkpoint",
    "optimizer_from_tensors",
    "optimizer_tensors",
    "read_checkpoint",
    "read_checkpoint_meta",
    "write_checkpoint",
]

FORMAT = "hands-data-checkpoint"
FORMAT_VERSION = "1"
MAX_HEADER_BYTES = 64 << 20  # safetensors' own limit is 100 MB; ours holds a few thousand names


@dataclass
class Checkpoint:
    """A checkpoint in memory: tensors by name and the metadata object."""

    tensors: dict[str, Tensor]
    meta: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    def module_state(self, name: str) -> dict[str, Tensor]:
        prefix = f"model/{name}/"
        return {k[len(prefix):]: v for k, v in self.tensors.items() if k.startswith(prefix)}


def optimizer_tensors(name: str, opt: torch.optim.Optimizer) -> tuple[dict[str, Tensor], list[dict[str, Any]]]:
    """An optimiser's state as named tensors and its JSON-ready ``param_groups``."""
    sd = opt.state_dict()
    tensors: dict[str, Tensor] = {}
    for pid, state in sd["state"].items():
        for key, value in state.items():
            t = value if isinstance(value, Tensor) else torch.tensor(value)
            tensors[f"optim/{name}/{pid}/{key}"] = t.detach().cpu().contiguous().clone()
    return tensors, json.loads(json.dumps(sd["param_groups"]))


def optimizer_from_tensors(ckpt: Checkpoint, name: str, opt: torch.optim.Optimizer) -> None:
    """Restore ``opt`` from a checkpoint written by ``optimizer_tensors``, on whatever device it
    was written: each parameter's state tensors go to that parameter's device (its ``step``
    where the optimiser keeps it: ``load_state_dict`` decides)."""
    groups = ckpt.meta.get("optim", {}).get(name)
    if groups is None:
        raise CheckpointError(ckpt.path, f"no state for optimiser {name!r}")
    prefix = f"optim/{name}/"
    # saved parameter ids, group by group, name the current parameters in the same order
    saved = [int(i) for g in groups for i in g.get("params", [])] if isinstance(groups, list) else []
    params = [p for g in opt.param_groups for p in g["params"]]
    device = {pid: p.device for pid, p in zip(saved, params, strict=False)}
    state: dict[int, dict[str, Tensor]] = {}
    for k, v in ckpt.tensors.items():
        if k.startswith(prefix):
            pid, key = k[len(prefix):].split("/", 1)
            at = device.get(int(pid))
            state.setdefault(int(pid), {})[key] = v if key == "step" or at is None else v.to(at)
    opt.load_state_dict({"state": state, "param_groups": groups})


def write_checkpoint(
    path: str | Path,
    modules: dict[str, nn.Module],
    meta: dict[str, Any],
    *,
    tensors: dict[str, Tensor] | None = None,
) -> None:
    """Write modules' weights, extra ``tensors`` and ``meta`` (JSON-ready) atomically."""
    out: dict[str, Tensor] = {}
    for name, module in modules.items():
        for k, v in module.state_dict().items():
            out[f"model/{name}/{k}"] = v.detach().cpu().contiguous().clone()
    for k, v in (tensors or {}).items():
        out[k] = v.detach().cpu().contiguous().clone()
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "meta": json.dumps(meta, sort_keys=True)}
    with atomic_path(path) as tmp:
        save_file(out, str(tmp), metadata=header)


def _regular(path: Path) -> int:
    """The size of ``path``, a regular file (a link to one is followed); ``CheckpointError``
    for anything else (a FIFO would block the read, a device never end)."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise CheckpointError(path, f"cannot be read ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise CheckpointError(path, f"is {file_kind(st.st_mode)}, not a checkpoint file")
    return st.st_size


def _header(path: Path) -> dict[str, Any]:
    """The safetensors JSON header, checked without trusting the file."""
    size = _regular(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):  # replaced since the stat
                raise CheckpointError(path, "is not a regular file")
            head = fh.read(8)
            if len(head) < 8:
                raise CheckpointError(path, "not a safetensors file (shorter than its 8-byte header length)")
            (n,) = struct.unpack("<Q", head)
            if n > min(size - 8, MAX_HEADER_BYTES) or n < 2:
                raise CheckpointError(path, f"not a safetensors file (header length {n} for a {size}-byte file)")
            raw = fh.read(n)
    except OSError as e:
        raise CheckpointError(path, f"cannot be read ({e.strerror or e})") from None
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise CheckpointError(path, "not a safetensors file (its header is not JSON)") from None
    if not isinstance(header, dict):
        raise CheckpointError(path, "not a safetensors file (its header is not a JSON object)")
    meta = header.get("__metadata__")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(path, f"a safetensors file, but not a {FORMAT} (no such format in its metadata)")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            path, f"checkpoint format version {meta.get('format_version')!r}, this version reads {FORMAT_VERSION!r}"
        )
    return meta


def read_checkpoint_meta(path: str | Path) -> dict[str, Any]:
    """The metadata object of a checkpoint, reading only its header (cheap)."""
    path = Path(path)
    raw = _header(path).get("meta")
    try:
        meta = json.loads(raw) if isinstance(raw, str) else None
    except (json.JSONDecodeError, RecursionError):
        meta = None
    if not isinstance(meta, dict):
        raise CheckpointError(path, "checkpoint metadata 'meta' is not a JSON object")
    return meta


def read_checkpoint(path: str | Path) -> Checkpoint:
    """Read a checkpoint (tensors on the CPU). Raises ``CheckpointError`` for anything that is
    not a hands-data safetensors checkpoint, including truncated or corrupt files and a
    floating-point tensor with a NaN or an infinity (weights, optimiser state, statistics)."""
    path = Path(path)
    meta = read_checkpoint_meta(path)
    _regular(path)
    try:
        tensors = load_file(str(path), device="cpu")
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise CheckpointError(path, f"damaged safetensors file ({printable(str(e), 300)})") from None
    for name, t in tensors.items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise CheckpointError(path, f"tensor {printable(name, 120)} holds NaN or infinite values (the "
                                        "training diverged, or the file was changed); "
                                        "its predictions would mean nothing")
    return Checkpoint(tensors, meta, path)


def checkpoint_keys(path: str | Path) -> set[str]:
    """The tensor names of a checkpoint, reading its header only; ``CheckpointError`` when the
    file is not a whole safetensors file (safetensors checks that the header covers it)."""
    path = Path(path)
    _header(path)
    try:
        with safe_open(str(path), "pt") as f:
            return set(f.keys())
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise CheckpointError(path, f"damaged safetensors file ({printable(str(e), 300)})") from None


def check_checkpoint(
    path: str | Path,
    layout: FeatureLayout,
    *,
    kind: str | None = None,
    split_hash: str | None = None,
) -> dict[str, Any]:
    """Refuse a checkpoint that does not fit: another kind of model, feature layout or split.

    Reads only the header, so a run can check before any training starts. Returns the metadata;
    raises ``CheckpointError`` (kind) or ``CheckpointLayoutError`` (layout, split).
    """
    meta = read_checkpoint_meta(path)
    if kind is not None and meta.get("kind") != kind:
        raise CheckpointError(path, f"a {meta.get('kind')!r} checkpoint, expected {kind!r}")
    stored = meta.get("layout")
    if not isinstance(stored, dict):
        raise CheckpointError(path, "checkpoint metadata has no feature layout")
    diffs = layout.differences(stored)
    if split_hash is not None and meta.get("split_hash") != split_hash:
        diffs.append(f"split hash {meta.get('split_hash')!r} in the checkpoint, {split_hash!r} here")
    if diffs:
        raise CheckpointLayoutError(path, diffs)
    return meta
