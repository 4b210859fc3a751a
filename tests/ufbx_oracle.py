"""ufbx as the oracle for the FBX reader, run in a subprocess so that its crashes stay there.

The ``ufbx`` 0.0.5 Python binding (the ``fbx-oracle`` extra) loads every corpus file but has
reference-counting bugs: list ``__getitem__`` returns a cached wrapper without a new
reference, and freeing a scene double-frees. The child process therefore follows the rules of
``shared/corpus/PROVENANCE.md``: every list is materialised once with an extra reference per
item, the scene is never freed, ``evaluate_scene`` is never called, world transforms are
composed in numpy from ``Node.evaluate_transform(anim, t)`` down the parent chain, and the
process leaves with ``os._exit`` right after writing its ``.npz`` (no teardown, no pickle).

Use :func:`run_oracle` (or :func:`run_oracle_batch`) from tests;
``python tests/ufbx_oracle.py FILE OUT.npz [FILE OUT.npz ...]`` is the child.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["ufbx_available", "run_oracle", "run_oracle_batch", "OracleError", "SKIP_REASON"]

SKIP_REASON = "ufbx is not importable (install the 'fbx-oracle' extra: pip install ufbx==0.0.5)"


class OracleError(RuntimeError):
    """The ufbx child process failed (crashed, timed out or could not load the file)."""


def ufbx_available() -> bool:
    return importlib.util.find_spec("ufbx") is not None


_CACHE: dict[tuple[str, int, int], dict] = {}


def _key(path: str | os.PathLike[str]) -> tuple[str, int, int]:
    p = Path(path).resolve()
    st = p.stat()
    return str(p), st.st_mtime_ns, st.st_size


def _run(paths: list[str], timeout: float) -> list[dict]:
    import numpy as np

    with tempfile.TemporaryDirectory(prefix="ufbx-oracle-") as tmp:
        outs = [str(Path(tmp) / f"oracle{i}.npz") for i in range(len(paths))]
        args = [a for pair in zip(paths, outs, strict=True) for a in pair]
        try:
            proc = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), *args],
                capture_output=True, text=True, timeout=timeout, check=False,
            )
        except subprocess.TimeoutExpired:
            raise OracleError(f"ufbx oracle timed out after {timeout:.0f} s on {paths}") from None
        results = []
        for path, out in zip(paths, outs, strict=True):
            if not Path(out).exists():
                raise OracleError(
                    f"ufbx oracle failed on {path} (exit {proc.returncode}): "
                    f"{proc.stderr.strip()[-2000:]}"
                )
            with np.load(out, allow_pickle=False) as z:
                results.append({k: z[k] for k in z.files})
        return results


def run_oracle_batch(paths: list[str | os.PathLike[str]], *, timeout: float = 600.0) -> list[dict]:
    """:func:`run_oracle` for several files in one child process (results cached per file)."""
    keys = [_key(p) for p in paths]
    todo = sorted({k for k in keys if k not in _CACHE})
    if todo:
        for k, res in zip(todo, _run([k[0] for k in todo], timeout), strict=True):
            _CACHE[k] = res
    return [_CACHE[k] for k in keys]


def run_oracle(path: str | os.PathLike[str], *, timeout: float = 600.0) -> dict:
    """World transforms of every node of ``path`` according to ufbx, cached per file and session.

    Keys: ``names`` (N,) str, ``parents`` (N,) int, ``is_bone`` (N,) bool (ufbx bone
    attribute: LimbNode/Limb/Root), ``is_root`` (N,), ``rest_composed`` (N, 3) world
    positions composed from each node's load-time ``local_transform``, ``rest_node_to_world``
    (N, 3) ufbx's own ``node_to_world`` translation (which applies inherit modes),
    ``unit_meters``, ``fps``, ``axes`` (right, up, front as ufbx enum ints), ``stack_names``
    (S,), and per stack ``k``: ``pos_k`` (F, N, 3) in file units and axes, ``times_k`` (F,),
    ``span_k`` (2,) = (time_begin, time_end). Raises :class:`OracleError`.
    """
    return run_oracle_batch([path], timeout=timeout)[0]


# ---------------------------------------------------------------------------------------------
# the child process
# ---------------------------------------------------------------------------------------------
def _child(pairs: list[tuple[str, str]]) -> None:  # pragma: no cover - runs in the subprocess
    for path, out in pairs:
        _child_one(path, out)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _child_one(path: str, out: str) -> None:  # pragma: no cover - runs in the subprocess
    import ctypes

    import numpy as np
    import ufbx

    incref = ctypes.pythonapi.Py_IncRef
    incref.argtypes = [ctypes.py_object]
    incref.restype = None

    def elements(lst: object) -> list:
        items = [lst[i] for i in range(len(lst))]
        for o in items:
            incref(o)
        return items

    def trs(tr: object) -> np.ndarray:
        (tx, ty, tz), (x, y, z, w), (sx, sy, sz) = tr.translation, tr.rotation, tr.scale
        r = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        m = np.eye(4)
        m[:3, :3] = r * np.array([sx, sy, sz])
        m[:3, 3] = (tx, ty, tz)
        return m

    # Maya's segment scale compensation (InheritType Rrs) and RrSs with non-uniform scale do
    # not compose as plain matrices; ufbx compensates them in the local transforms (adding
    # helper nodes where it must) so that the composition below stays exact.
    scene = ufbx.load_file(path, inherit_mode_handling=ufbx.InheritModeHandling.COMPENSATE)
    incref(scene)
    nodes = elements(scene.nodes)
    stacks = elements(scene.anim_stacks)
    settings = scene.settings
    idx = {n.element_id: i for i, n in enumerate(nodes)}
    parents = []
    for n in nodes:
        p = n.parent
        parents.append(idx[p.element_id] if p is not None else -1)
    order = sorted(range(len(nodes)), key=lambda i: nodes[i].node_depth)
    fps = settings.frames_per_second or 30.0
    res: dict[str, object] = {
        "names": np.array([n.name for n in nodes], dtype=str),
        "parents": np.array(parents, dtype=np.int64),
        "is_bone": np.array([n.attrib_type == ufbx.ElementType.BONE for n in nodes]),
        "is_root": np.array([bool(n.is_root) for n in nodes]),
        "unit_meters": np.float64(settings.unit_meters),
        "fps": np.float64(fps),
        "axes": np.array([int(settings.axes.right), int(settings.axes.up),
                          int(settings.axes.front)]),
    }
    world = np.empty((len(nodes), 4, 4))
    for i in order:
        loc = trs(nodes[i].local_transform)
        world[i] = world[parents[i]] @ loc if parents[i] >= 0 else loc
    res["rest_composed"] = world[:, :3, 3].copy()
    ntw = np.empty((len(nodes), 3))
    for i, n in enumerate(nodes):
        m = n.node_to_world
        ntw[i] = (m.c3.x, m.c3.y, m.c3.z)
    res["rest_node_to_world"] = ntw
    names = []
    for k, stack in enumerate(stacks):
        anim = stack.anim
        incref(anim)
        t0, t1 = float(stack.time_begin), float(stack.time_end)
        n_frames = int(round((t1 - t0) * fps)) + 1
        times = t0 + np.arange(n_frames) / fps
        pos = np.empty((n_frames, len(nodes), 3))
        for f, t in enumerate(times):
            for i in order:
                loc = trs(nodes[i].evaluate_transform(anim, float(t)))
                world[i] = world[parents[i]] @ loc if parents[i] >= 0 else loc
            pos[f] = world[:, :3, 3]
        res[f"pos_{k}"] = pos
        res[f"times_{k}"] = times
        res[f"span_{k}"] = np.array([t0, t1])
        names.append(stack.name)
    res["stack_names"] = np.array(names, dtype=str)
    np.savez(out, **res)


if __name__ == "__main__":  # pragma: no cover
    if len(sys.argv) < 3 or len(sys.argv) % 2 != 1:
        sys.stderr.write("usage: ufbx_oracle.py FILE.fbx OUT.npz [FILE.fbx OUT.npz ...]\n")
        sys.exit(2)
    _child(list(zip(sys.argv[1::2], sys.argv[2::2], strict=True)))
