"""FBX animation curves: keys, tangents and vectorised evaluation, as ufbx and the FBX SDK do.

A curve is a list of keys (time, value, interpolation) with cubic Bezier tangents. The
tangents are derived from the stored data exactly as ufbx builds them, in float32 like ufbx's
``ufbx_tangent``:

* 7.x ``AnimationCurve``: ``KeyAttrFlags`` (run-length expanded by ``KeyAttrRefCount``) say
  constant (0x2, "next" with 0x100), linear (0x4) or cubic (0x8) interpolation and, for cubic,
  the tangent mode: TCB (0x200, tension/continuity/bias in ``KeyAttrDataFloat``), user (0x400,
  slopes in the data) or automatic (the FBX SDK's auto tangent: time-independent 0x2000,
  clamped 0x1000, clamp-progressive 0x4000, with the stored slopes acting as auto bias).
  Weighted tangents (0x1000000 right, 0x2000000 next-left) unpack two 0.4-decimal fixed-point
  weights from the third data float; otherwise the weight is 1/3.
* 6.1 take channels: ``Key:`` lists of time, value and letters (``L`` linear, ``C`` constant
  with ``s``/``n``, ``U`` cubic with ``s``/``b`` slopes, ``a`` auto, and weight modes ``n``,
  ``a``, ``l``, ``r``).

Evaluation (:func:`evaluate_curve`) finds the segment with ``np.searchsorted``; a sample that
hits a key exactly takes the key's value; constant segments hold the previous (or next) value,
linear ones interpolate, cubic ones solve the Bezier's time polynomial for its parameter to
machine precision. Outside the keys, the curve's pre/post extrapolation applies (constant by
default; repeat, mirror, relative repeat and slope are supported).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from hands_data.io.fbx.tree import FbxDocument, FbxNode

__all__ = [
    "CONST_NEXT",
    "CONST_PREV",
    "CUBIC",
    "KTIME_PER_SECOND",
    "LINEAR",
    "AnimCurve",
    "curve_from_6x",
    "curve_from_7x",
    "evaluate_curve",
    "ktime_to_seconds",
]

#: FBX time unit: ticks per second (``KTime``).
KTIME_PER_SECOND = 46186158000
_KTIME_DOUBLE = float(KTIME_PER_SECOND)

CONST_PREV, CONST_NEXT, LINEAR, CUBIC = 0, 1, 2, 3

# extrapolation modes
EXTRAP_CONSTANT, EXTRAP_REPEAT, EXTRAP_MIRROR, EXTRAP_SLOPE, EXTRAP_REPEAT_RELATIVE = range(5)
_EXTRAP_CODES = {"C": EXTRAP_CONSTANT, "R": EXTRAP_REPEAT, "M": EXTRAP_MIRROR,
                 "K": EXTRAP_SLOPE, "A": EXTRAP_REPEAT_RELATIVE}

_F32 = np.float32
_THIRD = _F32(0.333333)
_F32_MAX = float(np.finfo(_F32).max)
_KEY_CLAMP_THRESHOLD = 0.0  # ufbx's default ``key_clamp_threshold``

_CONSTANT, _LINEAR, _CUBIC = 0x2, 0x4, 0x8
_CONSTANT_NEXT, _TCB, _USER, _BROKEN = 0x100, 0x200, 0x400, 0x800
_CLAMP, _TIME_INDEPENDENT, _CLAMP_PROGRESSIVE = 0x1000, 0x2000, 0x4000
_WEIGHTED_RIGHT, _WEIGHTED_NEXT_LEFT = 0x1000000, 0x2000000


def ktime_to_seconds(ticks: np.ndarray | int | float) -> np.ndarray | float:
    """FBX ticks to seconds (divided, as ufbx does, so that times agree to the last bit)."""
    return np.asarray(ticks, dtype=np.float64) / _KTIME_DOUBLE


def finite_number(v: object) -> float | None:
    """``v`` as a finite float, or ``None`` when it is not a number (a string that does not
    parse, an array, ...), NaN, infinite or too large for a float."""
    if isinstance(v, str):
        try:
            f = float(v)
        except ValueError:
            return None
    elif isinstance(v, int | float | np.integer | np.floating):
        try:
            f = float(v)
        except OverflowError:
            return None
    else:
        return None
    return f if np.isfinite(f) else None


#: The range of FBX ``int``/``enum``/``bool`` properties (stored as 32-bit integers).
INT32_RANGE = (-(2**31), 2**31 - 1)


def checked_int(v: object, doc: FbxDocument, node: FbxNode | None, what: str,
                lo: int = INT32_RANGE[0], hi: int = INT32_RANGE[1]) -> int:
    """``v`` as an ``int`` in ``lo..hi``; an :class:`FbxParseError` at ``node`` naming
    ``what`` when it is not a finite number in that range (NaN, inf, 1e300, an array, ...)."""
    f = finite_number(v)
    if f is None or not lo <= f <= hi:
        raise doc.error(f"{what} must be an integer in {lo}..{hi}, found {_show(v)}", node)
    return int(f)


def checked_float(v: object, doc: FbxDocument, node: FbxNode | None, what: str) -> float:
    """``v`` as a finite float; an :class:`FbxParseError` at ``node`` naming ``what`` if not."""
    f = finite_number(v)
    if f is None:
        raise doc.error(f"{what} must be a finite number, found {_show(v)}", node)
    return f


def _show(v: object) -> str:
    if isinstance(v, np.ndarray):
        return f"an array of {v.shape[0] if v.ndim else 1} values"
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


@dataclass(eq=False)
class AnimCurve:
    """One animation curve with per-key tangents.

    ``times`` ``(K,)`` float64 seconds (sorted); ``values`` ``(K,)`` float64; ``interp``
    ``(K,)`` int8: how to go from key ``k`` to ``k+1`` (``CONST_PREV``, ``CONST_NEXT``,
    ``LINEAR``, ``CUBIC``); ``right_dx/right_dy``, ``left_dx/left_dy`` ``(K,)`` float64
    holding float32 values: the Bezier control offsets after and before each key;
    ``pre``/``post``: ``(mode, repeat_count)`` extrapolation (``repeat_count`` -1: forever).
    """

    times: np.ndarray
    values: np.ndarray
    interp: np.ndarray
    right_dx: np.ndarray
    right_dy: np.ndarray
    left_dx: np.ndarray
    left_dy: np.ndarray
    pre: tuple[int, int] = (EXTRAP_CONSTANT, -1)
    post: tuple[int, int] = (EXTRAP_CONSTANT, -1)
    source: FbxNode | None = None


# ---------------------------------------------------------------------------------------------
# tangent solvers (vectorised over keys)
# ---------------------------------------------------------------------------------------------
def _solve_auto(prev_t: np.ndarray, t: np.ndarray, next_t: np.ndarray, prev_v: np.ndarray,
                v: np.ndarray, next_v: np.ndarray, w_left: np.ndarray, w_right: np.ndarray,
                bias: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """The FBX SDK automatic tangent at inner keys (float64 in, float32 out)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        slope = (next_v - prev_v) / (next_t - prev_t)
        dep = (flags & _TIME_INDEPENDENT) == 0
        if np.any(dep):
            sl = (v - prev_v) / (t - prev_t)
            sr = (next_v - v) / (next_t - t)
            delta = (t - prev_t) / (next_t - prev_t)
            blended = slope * 0.5 + (sl * (1.0 - delta) + sr * delta) * 0.5
            bw = np.abs(bias) / 100.0
            target = np.where(bias > 0.0, sr, sl)
            bias_delta = target - blended
            biased = blended * (1.0 - bw) + target * bw
            abw = bw - 5.0
            sign_src = np.where(np.abs(bias_delta) > 0.00001, bias_delta, bias)
            sign = np.where(sign_src > 0.0, 1.0, -1.0)
            biased = np.where(abw > 0.0, biased + abw * abw * sign * 40.0, biased)
            blended = np.where(bw > 0.0001, biased, blended)
            slope = np.where(dep, blended, slope)
        prog = (flags & _CLAMP_PROGRESSIVE) != 0
        if np.any(prog):
            sgn = np.where(slope >= 0.0, 1.0, -1.0)
            a = sgn * slope
            range_left = w_left * (t - prev_t)
            range_right = w_right * (next_t - t)
            max_left = np.where(range_left > 0.0, sgn * (v - prev_v) / range_left, 0.0)
            max_right = np.where(range_right > 0.0, sgn * (next_v - v) / range_right, 0.0)
            max_left = np.where(max_left > 0.0, max_left, 0.0)
            max_right = np.where(max_right > 0.0, max_right, 0.0)
            a = np.where(a > max_left, max_left, a)
            a = np.where(a > max_right, max_right, a)
            slope = np.where(prog, sgn * a, slope)
        clamp = (flags & _CLAMP) != 0
        if np.any(clamp):
            near = np.minimum(np.abs(prev_v - v), np.abs(next_v - v)) <= _KEY_CLAMP_THRESHOLD
            slope = np.where(clamp & near, 0.0, slope)
    return slope.astype(_F32)


def _solve_auto_edge(t0: np.ndarray, t1: np.ndarray, v0: np.ndarray, v1: np.ndarray,
                     bias: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """Automatic tangent at the first or last key (one neighbour)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        slope = (v1 - v0) / (t1 - t0)
        dep = (flags & _TIME_INDEPENDENT) == 0
        abw = np.abs(bias) / 100.0 - 5.0
        sign = np.where(bias > 0.0, 1.0, -1.0)
        slope = np.where(dep & (abw > 0.0), slope + abw * abw * sign * 40.0, slope)
        clamp = ((flags & _CLAMP) != 0) & (np.abs(v1 - v0) <= _KEY_CLAMP_THRESHOLD)
        slope = np.where(clamp, 0.0, slope)
        slope = np.where((flags & _CLAMP_PROGRESSIVE) != 0, 0.0, slope)
    return slope.astype(_F32)


def _tangents(times: np.ndarray, slope_right: np.ndarray, next_slope_left: np.ndarray,
              w_right: np.ndarray, next_w_left: np.ndarray, key_slope_left: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Slopes and weights to Bezier offsets (``dx = weight * dt`` in float32, ``dy = dx*slope``).

    ``key_slope_left[i]`` is the slope of key ``i``'s left tangent; its weight is
    ``next_w_left[i-1]``.
    """
    n = times.shape[0]
    right_dx = np.zeros(n, dtype=_F32)
    right_dy = np.zeros(n, dtype=_F32)
    left_dx = np.zeros(n, dtype=_F32)
    left_dy = np.zeros(n, dtype=_F32)
    if n >= 2:
        delta = np.diff(times)
        ok = delta > 0
        rdx = (w_right[:-1].astype(np.float64) * delta).astype(_F32)
        right_dx[:-1] = np.where(ok, rdx, _F32(0))
        right_dy[:-1] = np.where(ok, right_dx[:-1] * slope_right[:-1].astype(_F32), _F32(0))
        ldx = (next_w_left[:-1].astype(np.float64) * delta).astype(_F32)
        left_dx[1:] = np.where(ok, ldx, _F32(0))
        left_dy[1:] = np.where(ok, left_dx[1:] * key_slope_left[1:].astype(_F32), _F32(0))
    return (right_dx.astype(np.float64), right_dy.astype(np.float64),
            left_dx.astype(np.float64), left_dy.astype(np.float64))


def _linear_slopes(times: np.ndarray, values: np.ndarray) -> np.ndarray:
    n = times.shape[0]
    out = np.zeros(n, dtype=_F32)
    if n >= 2:
        dt = np.diff(times)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s = np.where(dt > 0, (values[1:] - values[:-1]) / np.where(dt > 0, dt, 1.0), 0.0)
        out[:-1] = s.astype(_F32)
    return out


def _extrapolation(node: FbxNode, name: str, doc: FbxDocument) -> tuple[int, int]:
    child = node.first(name)
    if child is None:
        return EXTRAP_CONSTANT, -1
    t = child.first("Type")
    mode = EXTRAP_CONSTANT
    rep = -1
    if t is not None and t.values:
        v = t.values[0]
        if isinstance(v, str | bytes):
            code = (v.decode("latin-1") if isinstance(v, bytes) else v)[:1]
        else:
            # a character code: 'C', 'R', 'M', 'K', 'A' (other codes read as constant)
            f = checked_float(v, doc, t, f"{name} Type (a character code)")
            code = chr(int(f)) if 0 <= f < 128 else ""
        mode = _EXTRAP_CODES.get(code, EXTRAP_CONSTANT)
        r = child.first("Repetition")
        if r is not None and r.values and not isinstance(r.values[0], str | bytes):
            rep = checked_int(r.values[0], doc, r, f"{name} Repetition", -(2**63), 2**63 - 1)
            rep = -1 if rep < 0 else rep
    return mode, rep


# ---------------------------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------------------------
def _numeric(node: FbxNode, name: str, doc: FbxDocument, required: bool) -> np.ndarray | None:
    c = node.first(name)
    if c is None or not c.values:
        if required:
            raise doc.error(f"animation curve has no {name}", node)
        return None
    v = c.values[0]
    if isinstance(v, np.ndarray):
        return v
    try:
        return np.asarray([float(x) for x in c.values])
    except (TypeError, ValueError, OverflowError):
        raise doc.error(f"{name} holds non-numeric values", c) from None


def _first_bad(bad: np.ndarray) -> int | None:
    """Index of the first ``True`` in ``bad``, or ``None``."""
    return int(np.flatnonzero(bad)[0]) if np.any(bad) else None


def _require_finite(a: np.ndarray, name: str, doc: FbxDocument, node: FbxNode,
                    int_range: bool = False) -> None:
    """Raise naming ``node`` (the curve), ``name`` and the key index of the first value of
    ``a`` that is NaN or infinite (or, with ``int_range``, outside the int64 range)."""
    if a.dtype.kind not in "fc":
        return
    bad = ~np.isfinite(a)
    if int_range:
        bad |= np.abs(np.where(bad, 0.0, a)) >= 2.0**63
    i = _first_bad(bad)
    if i is not None:
        raise doc.error(
            f"{name}[{i}] is {a[i].item()!r}; expected a finite "
            + ("64-bit integer" if int_range else "number"), node.first(name) or node,
        )


def _check_run_counts(refs_a: np.ndarray, n_runs: int, n: int, doc: FbxDocument,
                      node: FbxNode) -> np.ndarray:
    """``KeyAttrRefCount`` as int64 run lengths: each in ``0..n`` and summing to ``n`` (the
    number of keys), summed without wrap-around; raises :class:`FbxParseError` otherwise."""
    where = node.first("KeyAttrRefCount") or node
    if refs_a.shape[0] != n_runs:
        raise doc.error(
            f"KeyAttrRefCount has {refs_a.shape[0]} runs, KeyAttrFlags {n_runs}", where)
    if refs_a.dtype.kind in "fc":
        bad = ~np.isfinite(refs_a) | (refs_a != np.floor(np.where(np.isfinite(refs_a), refs_a, 0)))
        bad |= (refs_a < 0) | (refs_a > n)
    else:
        bad = (refs_a < 0) | (refs_a > n)
    i = _first_bad(bad)
    if i is not None:
        raise doc.error(
            f"KeyAttrRefCount[{i}] is {refs_a[i].item()!r}; expected a key count in 0..{n} "
            f"(KeyTime has {n} keys)", where)
    refs = refs_a.astype(np.int64)
    # each count is at most n, so the int64 sum cannot wrap unless n_runs * n is huge
    total = int(refs.sum()) if n_runs * n < 2**62 else sum(int(r) for r in refs)
    if total != n:
        raise doc.error(
            f"KeyAttrRefCount runs cover {total} keys, KeyTime has {n}", where)
    return refs


def _check_tangents(curve: AnimCurve, doc: FbxDocument, node: FbxNode, data_name: str) -> None:
    """Every cubic segment's Bezier control offsets must be finite (a NaN or infinite slope,
    weight or TCB parameter would make every sample of the segment NaN)."""
    n = curve.times.shape[0]
    if n < 2:
        return
    seg = curve.interp[:-1] == CUBIC
    if not np.any(seg):
        return
    ok = (np.isfinite(curve.right_dx[:-1]) & np.isfinite(curve.right_dy[:-1])
          & np.isfinite(curve.left_dx[1:]) & np.isfinite(curve.left_dy[1:]))
    i = _first_bad(seg & ~ok)
    if i is not None:
        raise doc.error(
            f"the cubic segment from key {i} to key {i + 1} has a non-finite tangent "
            f"(from {data_name}); expected finite slopes and weights", node)


def _keys_7x(node: FbxNode, doc: FbxDocument) -> tuple[np.ndarray, np.ndarray]:
    """A 7.x curve's key times (seconds, sorted) and values; raises on bad arrays."""
    kt = _numeric(node, "KeyTime", doc, True)
    kv = _numeric(node, "KeyValueFloat", doc, True)
    assert kt is not None and kv is not None
    if kt.shape[0] != kv.shape[0]:
        raise doc.error(f"KeyTime has {kt.shape[0]} keys, KeyValueFloat {kv.shape[0]}",
                        node.first("KeyTime"))
    n = kt.shape[0]
    _require_finite(kt, "KeyTime", doc, node, int_range=True)
    _require_finite(kv, "KeyValueFloat", doc, node)
    hit = doc.derived.get(("KeyTime", id(kt)))
    if hit is not None and hit[0] is kt:  # the same array as an earlier curve's: its times
        times, in_order = cast(tuple[np.ndarray, bool], hit[1])
    else:
        times = cast(np.ndarray, ktime_to_seconds(kt.astype(np.int64)))
        in_order = not (n >= 2 and bool(np.any(np.diff(times) < 0)))
        doc.derived[("KeyTime", id(kt))] = (kt, (times, in_order))
    values = kv.astype(np.float64)
    if not in_order:
        raise doc.error("KeyTime is not sorted", node.first("KeyTime"))
    return times, values


def _attrs_7x(node: FbxNode, doc: FbxDocument, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each key's attribute flags (int64) and its four data floats (float32 ``(n, 4)``),
    expanded from the runs of ``KeyAttrRefCount``; linear keys without them."""
    flags, data, refs = _attr_runs_7x(node, doc, n)
    return np.repeat(flags, refs), np.repeat(data, refs, axis=0)


def _attr_runs_7x(node: FbxNode, doc: FbxDocument, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The runs of key attributes: flags (int64), four data floats (float32 ``(R, 4)``) and
    the number of keys of each run (summing to ``n``); one linear run without them."""
    flags_a = _numeric(node, "KeyAttrFlags", doc, False)
    data_a = _numeric(node, "KeyAttrDataFloat", doc, False)
    refs_a = _numeric(node, "KeyAttrRefCount", doc, False)
    if flags_a is None or refs_a is None:
        return (np.full(1, _LINEAR, dtype=np.int64), np.zeros((1, 4), dtype=_F32),
                np.full(1, n, dtype=np.int64))
    _require_finite(flags_a, "KeyAttrFlags", doc, node, int_range=True)
    refs = _check_run_counts(refs_a, flags_a.shape[0], n, doc, node)
    if data_a is None:
        raw = np.zeros((refs.shape[0], 4), dtype=_F32)
    else:
        with np.errstate(over="ignore", invalid="ignore"):  # checked by _check_tangents
            d = data_a if data_a.dtype == _F32 else data_a.astype(_F32)
        if d.shape[0] != refs.shape[0] * 4:
            raise doc.error(
                f"KeyAttrDataFloat has {d.shape[0]} values, expected {refs.shape[0] * 4}", node)
        raw = d.reshape(-1, 4)
    return flags_a.astype(np.int64) & 0xFFFFFFFF, raw, refs


@dataclass(frozen=True)
class _Neighbours:
    """Each key's previous and next key (clamped at the ends) and whether it has one at an
    earlier (later) time."""

    prv: np.ndarray
    nxt: np.ndarray
    has_prev: np.ndarray
    has_next: np.ndarray

    @classmethod
    def of(cls, times: np.ndarray) -> _Neighbours:
        n = times.shape[0]
        idx = np.arange(n)
        prv = np.maximum(idx - 1, 0)
        nxt = np.minimum(idx + 1, n - 1)
        return cls(prv, nxt, (idx > 0) & (times > times[prv]), (idx + 1 < n) & (times[nxt] > times))


def _tcb_slopes(k: np.ndarray, times: np.ndarray, values: np.ndarray, data: np.ndarray,
                nb: _Neighbours) -> tuple[np.ndarray, np.ndarray]:
    """The left and right slopes (float32) of the TCB keys ``k`` (tension, continuity, bias
    in their data floats)."""
    prv, nxt, has_prev, has_next = nb.prv, nb.nxt, nb.has_prev, nb.has_next
    with np.errstate(divide="ignore", invalid="ignore"):
        sl = np.where(has_prev[k], (values[k] - values[prv[k]]) / (times[k] - times[prv[k]]), 0.0)
        sr = np.where(has_next[k], (values[nxt[k]] - values[k]) / (times[nxt[k]] - times[k]), 0.0)
    edge = ~(has_prev[k] & has_next[k])
    factor = np.where(edge, 1.0, 0.5)
    tension = data[k, 0].astype(np.float64)
    cont = data[k, 1].astype(np.float64)
    bias = data[k, 2].astype(np.float64)
    d00 = factor * (1 - tension) * (1 + bias) * (1 - cont)
    d01 = factor * (1 - tension) * (1 - bias) * (1 + cont)
    d10 = factor * (1 - tension) * (1 + bias) * (1 + cont)
    d11 = factor * (1 - tension) * (1 - bias) * (1 - cont)
    return (d00 * sl + d01 * sr).astype(_F32), (d10 * sl + d11 * sr).astype(_F32)


def _auto_slopes_7x(
    k: np.ndarray, times: np.ndarray, values: np.ndarray, flags: np.ndarray, w_left: np.ndarray,
    w_right: np.ndarray, slope_left: np.ndarray, slope_right: np.ndarray, nb: _Neighbours,
) -> None:
    """Set the slopes of the automatic keys ``k`` in ``slope_left``/``slope_right`` (which
    hold their stored slopes, the auto bias): the FBX SDK's auto tangent at inner keys, its
    one-sided form at the first and last, flat for a key alone."""
    prv, nxt, has_prev, has_next = nb.prv, nb.nxt, nb.has_prev, nb.has_next
    inner = k[has_prev[k] & has_next[k]]
    if inner.size:
        p, q = prv[inner], nxt[inner]
        fl = flags[inner]
        args = (times[p], times[inner], times[q], values[p], values[inner], values[q],
                w_left[inner].astype(np.float64), w_right[inner].astype(np.float64))
        in_l = slope_left[inner]
        in_r = slope_right[inner]
        unified = np.abs(in_l + in_r) <= _F32(0.0001)
        s_r = _solve_auto(*args, in_r.astype(np.float64), fl)
        s_l = _solve_auto(*args, (-in_l).astype(np.float64), fl)
        slope_right[inner] = s_r
        slope_left[inner] = np.where(unified, s_r, s_l)
    last = k[has_prev[k] & ~has_next[k]]
    if last.size:
        p = prv[last]
        s = _solve_auto_edge(times[p], times[last], values[p], values[last],
                             (-slope_left[last]).astype(np.float64), flags[last])
        slope_left[last] = s
        slope_right[last] = s
    first = k[~has_prev[k] & has_next[k]]
    if first.size:
        q = nxt[first]
        s = _solve_auto_edge(times[first], times[q], values[first], values[q],
                             slope_right[first].astype(np.float64), flags[first])
        slope_left[first] = s
        slope_right[first] = s
    lone = k[~has_prev[k] & ~has_next[k]]
    slope_left[lone] = 0
    slope_right[lone] = 0


def curve_from_7x(node: FbxNode, doc: FbxDocument) -> AnimCurve:
    """An FBX 7.x ``AnimationCurve`` object; raises :class:`FbxParseError` on bad arrays."""
    times, values = _keys_7x(node, doc)
    n = times.shape[0]
    run_flags, run_data, refs = _attr_runs_7x(node, doc, n)
    pre = _extrapolation(node, "Pre-Extrapolation", doc)
    post = _extrapolation(node, "Post-Extrapolation", doc)
    run_cubic = ((run_flags & _CONSTANT) == 0) & ((run_flags & _CUBIC) != 0)
    if not np.any(run_cubic & (refs > 0)) and pre[0] != EXTRAP_SLOPE and post[0] != EXTRAP_SLOPE:
        # no Bezier segment and no slope extrapolation: the tangents are never used
        run_interp = np.where((run_flags & _CONSTANT) == 0, LINEAR,
                              np.where((run_flags & _CONSTANT_NEXT) != 0, CONST_NEXT, CONST_PREV))
        zero = np.zeros(n)
        return AnimCurve(times, values, np.repeat(run_interp.astype(np.int8), refs), zero, zero, zero,
                         zero, pre, post, node)
    flags, data = np.repeat(run_flags, refs), np.repeat(run_data, refs, axis=0)
    attr0 = data[:, 0].astype(_F32)
    attr1 = data[:, 1].astype(_F32)
    packed = np.ascontiguousarray(data[:, 2]).view(np.uint32)

    w_right = np.where((flags & _WEIGHTED_RIGHT) != 0,
                       (packed & 0xFFFF).astype(_F32) * _F32(0.0001), _THIRD).astype(_F32)
    next_w_left = np.where((flags & _WEIGHTED_NEXT_LEFT) != 0,
                           (packed >> 16).astype(_F32) * _F32(0.0001), _THIRD).astype(_F32)
    const = (flags & _CONSTANT) != 0
    cubic = ~const & ((flags & _CUBIC) != 0)
    linear = ~const & ~cubic
    tcb = cubic & ((flags & _TCB) != 0)
    user = cubic & ~tcb & ((flags & _USER) != 0)
    auto = cubic & ~tcb & ~user

    interp = np.full(n, LINEAR, dtype=np.int8)
    interp[const] = np.where((flags[const] & _CONSTANT_NEXT) != 0, CONST_NEXT, CONST_PREV)
    interp[cubic] = CUBIC
    if not np.any(cubic):
        # no Bezier segment: tangents are never used, except by slope extrapolation
        if pre[0] != EXTRAP_SLOPE and post[0] != EXTRAP_SLOPE:
            zero = np.zeros(n)
            return AnimCurve(times, values, interp, zero, zero, zero, zero, pre, post, node)

    lin = _linear_slopes(times, values)
    slope_right = attr0.copy()
    next_slope_left = attr1.copy()
    # constant and linear keys reset weights; their slopes are flat or follow the segment
    w_right[const | linear] = _THIRD
    next_w_left[const | linear] = _THIRD
    slope_right[const] = 0
    next_slope_left[const] = 0
    slope_right[linear] = lin[linear]
    next_slope_left[linear] = lin[linear]
    next_slope_left[tcb] = 0
    next_w_left[tcb] = _THIRD
    # the left slope a key starts with comes from its predecessor
    slope_left = np.zeros(n, dtype=_F32)
    slope_left[1:] = next_slope_left[:-1]
    w_left = np.full(n, _THIRD, dtype=_F32)
    w_left[1:] = next_w_left[:-1]
    nb = _Neighbours.of(times)
    if np.any(tcb):
        k = np.flatnonzero(tcb)
        slope_left[k], slope_right[k] = _tcb_slopes(k, times, values, data, nb)
    if np.any(auto):
        _auto_slopes_7x(np.flatnonzero(auto), times, values, flags, w_left, w_right,
                        slope_left, slope_right, nb)
    rdx, rdy, ldx, ldy = _tangents(times, slope_right, next_slope_left, w_right, next_w_left,
                                   slope_left)
    curve = AnimCurve(times, values, interp, rdx, rdy, ldx, ldy, pre, post, node)
    _check_tangents(curve, doc, node, "KeyAttrDataFloat")
    return curve


class _KeyCursor:
    """Reads a 6.1 ``Key:`` list from the front: numbers and letters, each checked."""

    def __init__(self, raw: Sequence[object], doc: FbxDocument, key_node: FbxNode) -> None:
        self.raw, self.doc, self.key_node = raw, doc, key_node
        self.pos = 0
        self.end = len(raw)

    def need(self, k: int) -> None:
        if self.pos + k > self.end:
            raise self.doc.error("Key list ends in the middle of a key", self.key_node)

    def skip(self, k: int) -> None:
        self.pos += k

    def value(self) -> object:
        v = self.raw[self.pos]
        self.pos += 1
        return v

    def letter(self) -> str:
        v = self.value()
        if isinstance(v, str) and len(v) == 1:
            return v
        raise self.doc.error(f"expected an interpolation letter in Key, found {v!r}", self.key_node)

    def number(self, i: int, what: str) -> float:
        v = self.value()
        f = finite_number(v) if isinstance(v, int | float) and not isinstance(v, bool) else None
        if f is None or (what in ("slope", "weight") and abs(f) > _F32_MAX):
            raise self.doc.error(f"key {i}: expected a finite number ({what}) in Key, found "
                                 f"{_show(v)}", self.key_node)
        return f


@dataclass(frozen=True)
class _Keys6x:
    """The per-key arrays of a 6.1 take channel as its ``Key:`` list sets them."""

    times: np.ndarray
    values: np.ndarray
    interp: np.ndarray
    slope_right: np.ndarray
    next_slope_left: np.ndarray
    w_right: np.ndarray
    next_w_left: np.ndarray
    auto: np.ndarray

    @classmethod
    def empty(cls, n: int) -> _Keys6x:
        return cls(
            times=np.empty(n, dtype=np.float64), values=np.empty(n, dtype=np.float64),
            interp=np.empty(n, dtype=np.int8), slope_right=np.zeros(n, dtype=_F32),
            next_slope_left=np.zeros(n, dtype=_F32), w_right=np.full(n, _THIRD, dtype=_F32),
            next_w_left=np.full(n, _THIRD, dtype=_F32), auto=np.zeros(n, dtype=bool),
        )


def _read_key_6x(cur: _KeyCursor, i: int, keys: _Keys6x) -> None:
    """Key ``i``: time, value and its mode letter (``U`` cubic, ``L`` linear, ``C`` constant)."""
    cur.need(3)
    keys.times[i] = cur.number(i, "time") / _KTIME_DOUBLE
    keys.values[i] = cur.number(i, "value")
    mode = cur.letter()
    if mode == "U":
        keys.interp[i] = CUBIC
        _read_cubic_6x(cur, i, keys)
    elif mode == "L":
        keys.interp[i] = LINEAR
    elif mode == "C":
        cur.need(1)
        keys.interp[i] = CONST_NEXT if cur.value() == "n" else CONST_PREV
    else:
        raise cur.doc.error(f"unknown key mode {mode!r} in Key", cur.key_node)


def _read_cubic_6x(cur: _KeyCursor, i: int, keys: _Keys6x) -> None:
    """A cubic key's slope mode (``s``/``b`` slopes, ``a`` auto, ``p``, ``t``) and weights."""
    cur.need(1)
    slope_mode = cur.letter()
    n_weights = 1
    if slope_mode in ("s", "b"):
        cur.need(2)
        keys.slope_right[i] = _F32(cur.number(i, "slope"))
        keys.next_slope_left[i] = _F32(cur.number(i, "slope"))
    elif slope_mode == "a":
        keys.auto[i] = True
    elif slope_mode == "p":
        cur.need(2)
        cur.skip(2)
        n_weights = 2
    elif slope_mode == "t":
        cur.need(3)
        cur.skip(3)
        n_weights = 0
    else:
        raise cur.doc.error(f"unknown slope mode {slope_mode!r} in Key", cur.key_node)
    for _ in range(n_weights):
        cur.need(1)
        wm = cur.letter()
        if wm == "a":
            cur.need(2)
            keys.w_right[i] = _F32(cur.number(i, "weight"))
            keys.next_w_left[i] = _F32(cur.number(i, "weight"))
        elif wm == "l":
            cur.need(1)
            keys.next_w_left[i] = _F32(cur.number(i, "weight"))
        elif wm == "r":
            cur.need(1)
            keys.w_right[i] = _F32(cur.number(i, "weight"))
        elif wm not in ("n", "c"):
            raise cur.doc.error(f"unknown weight mode {wm!r} in Key", cur.key_node)


def curve_from_6x(node: FbxNode, doc: FbxDocument) -> AnimCurve | None:
    """A 6.1 take channel's ``Key:`` list (numbers and letters), or ``None`` without keys."""
    key_node = node.first("Key")
    if key_node is None:
        return None
    count_node = node.first("KeyCount")
    raw = key_node.values
    if len(raw) == 1 and isinstance(raw[0], np.ndarray):
        raw = raw[0].tolist()
    if count_node is None or not count_node.values or not isinstance(
            count_node.values[0], int | float):
        raise doc.error("take channel has Key but no numeric KeyCount", node)
    n = checked_int(count_node.values[0], doc, count_node, "KeyCount", 0, 2**63 - 1)
    if n < 0 or 3 * n > len(raw):
        raise doc.error(f"KeyCount {n} is impossible for {len(raw)} key values", count_node)
    cur = _KeyCursor(raw, doc, key_node)
    keys = _Keys6x.empty(n)
    for i in range(n):
        _read_key_6x(cur, i, keys)
    if cur.pos != cur.end:
        raise doc.error(f"Key list has {cur.end - cur.pos} values after its {n} keys", key_node)
    times, values, interp = keys.times, keys.values, keys.interp
    slope_right, next_slope_left = keys.slope_right, keys.next_slope_left
    w_right, next_w_left = keys.w_right, keys.next_w_left
    if n >= 2 and np.any(np.diff(times) < 0):
        raise doc.error("Key times are not sorted", key_node)
    lin = interp == LINEAR
    ls = _linear_slopes(times, values)
    slope_right[lin] = ls[lin]
    next_slope_left[lin] = ls[lin]
    slope_left = np.zeros(n, dtype=_F32)
    slope_left[1:] = next_slope_left[:-1]
    if np.any(keys.auto):
        k = np.flatnonzero(keys.auto)
        later = k[k > 0]
        if later.size:
            # the last key's "next" is itself: the progressive clamp then flattens it
            q = np.where(later + 1 < n, later + 1, later)
            s = _solve_auto(times[later - 1], times[later], times[q], values[later - 1],
                            values[later], values[q], next_w_left[later - 1].astype(np.float64),
                            w_right[later].astype(np.float64), np.zeros(later.size),
                            np.full(later.size, _CLAMP_PROGRESSIVE | _TIME_INDEPENDENT))
            slope_left[later] = s
            slope_right[later] = s
        first = k[k == 0]
        slope_left[first] = 0
        slope_right[first] = 0
    rdx, rdy, ldx, ldy = _tangents(times, slope_right, next_slope_left, w_right, next_w_left,
                                   slope_left)
    curve = AnimCurve(times, values, interp, rdx, rdy, ldx, ldy,
                      _extrapolation(node, "Pre-Extrapolation", doc),
                      _extrapolation(node, "Post-Extrapolation", doc), key_node)
    _check_tangents(curve, doc, key_node, "the Key slopes and weights")
    return curve


# ---------------------------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------------------------
def _solve_bezier_t(x1: np.ndarray, x2: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Parameter ``u`` in [0, 1] with ``3u(1-u)^2 x1 + 3u^2(1-u) x2 + u^3 = x``.

    Newton steps from ``u = x``, each kept inside a shrinking bisection bracket, until the
    residual is below 1e-15 (at most 64 iterations).
    """
    u = np.clip(x, 0.0, 1.0)
    lo = np.zeros_like(u)
    hi = np.ones_like(u)
    a = 3.0 * x1
    b = 3.0 * x2
    active = np.ones(u.shape, dtype=bool)
    for _ in range(64):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        uu = u[idx]
        vv = 1.0 - uu
        f = a[idx] * uu * vv * vv + b[idx] * uu * uu * vv + uu * uu * uu - x[idx]
        done = np.abs(f) <= 1e-15
        pos = f > 0
        hi[idx] = np.where(pos, uu, hi[idx])
        lo[idx] = np.where(pos, lo[idx], uu)
        d = a[idx] * (vv * vv - 2.0 * uu * vv) + b[idx] * (2.0 * uu * vv - uu * uu) + 3.0 * uu * uu
        with np.errstate(divide="ignore", invalid="ignore"):
            step = uu - f / d
        bad = ~np.isfinite(step) | (step <= lo[idx]) | (step >= hi[idx])
        new = np.where(bad, 0.5 * (lo[idx] + hi[idx]), step)
        narrow = (hi[idx] - lo[idx]) <= 1e-16
        u[idx] = np.where(done, uu, new)
        active[idx] = ~(done | narrow)
    return u


def _evaluate_inside(curve: AnimCurve, t: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Values at ``t`` with ``seg = searchsorted(times, t, 'right')``, no extrapolation."""
    n = curve.times.shape[0]
    out = np.empty(t.shape, dtype=np.float64)
    before = seg == 0
    after = seg >= n
    out[before] = curve.values[0]
    out[after] = curve.values[-1]
    mid = np.flatnonzero(~(before | after))
    if mid.size == 0:
        return out
    nxt = seg[mid]
    prv = nxt - 1
    t0 = curve.times[prv]
    tm = t[mid]
    exact = tm == t0
    if exact.all():  # every sample on a key (a curve keyed on every frame): its values
        out[mid] = curve.values[prv]
        return out
    if exact.any():  # the samples on a key take its value; interpolate the others
        out[mid[exact]] = curve.values[prv[exact]]
        keep = ~exact
        mid, nxt, prv, t0, tm = mid[keep], nxt[keep], prv[keep], t0[keep], tm[keep]
    t1 = curve.times[nxt]
    rcp = 1.0 / (t1 - t0)
    frac = (tm - t0) * rcp
    v0 = curve.values[prv]
    v1 = curve.values[nxt]
    mode = curve.interp[prv]
    res = v0 * (1.0 - frac) + v1 * frac
    cn = mode == CONST_NEXT
    if np.any(cn):
        res[cn] = v1[cn]
    cp = mode == CONST_PREV
    if np.any(cp):
        res[cp] = v0[cp]
    cu = np.flatnonzero(mode == CUBIC)
    if cu.size:
        p = prv[cu]
        q = nxt[cu]
        r = rcp[cu]
        x1 = curve.right_dx[p] * r
        x2 = 1.0 - curve.left_dx[q] * r
        u = _solve_bezier_t(x1, x2, frac[cu])
        w = 1.0 - u
        y0 = v0[cu]
        y3 = v1[cu]
        y1 = y0 + curve.right_dy[p]
        y2 = y3 - curve.left_dy[q]
        res[cu] = w * w * w * y0 + 3.0 * (w * w * u * y1 + w * u * u * y2) + u * u * u * y3
    out[mid] = res
    return out


def _extrapolate(curve: AnimCurve, t: np.ndarray, pre: bool) -> np.ndarray:
    mode, rep_count = curve.pre if pre else curve.post
    k = 0 if pre else -1
    key_v = curve.values[k]
    if mode == EXTRAP_CONSTANT or (mode != EXTRAP_SLOPE and rep_count == 0):
        return np.full(t.shape, key_v)
    if mode == EXTRAP_SLOPE:
        dx = curve.right_dx[0] if pre else curve.left_dx[-1]
        dy = curve.right_dy[0] if pre else curve.left_dy[-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            return key_v + dy * ((t - curve.times[k]) / dx)
    scale = _KTIME_DOUBLE
    tmin = np.rint(curve.times[0] * scale)
    tmax = np.rint(curve.times[-1] * scale)
    tt = t * scale
    delta = tmin - tt if pre else tt - tmax
    duration = tmax - tmin
    if not duration >= 1.0:
        return np.full(t.shape, key_v)
    rep_n = np.floor(delta / duration)
    rep_d = delta - rep_n * duration
    if rep_count > 0:
        over = rep_n >= rep_count
        rep_n = np.where(over, rep_count - 1, rep_n)
        rep_d = np.where(over, duration, rep_d)
    if mode == EXTRAP_MIRROR:
        parity = rep_n * 0.5 - np.floor(rep_n * 0.5)
        rep_d = np.where(parity <= 0.25, duration - rep_d, rep_d)
    if pre:
        rep_d = duration - rep_d
    new_t = (tmin + rep_d) / scale
    seg = np.searchsorted(curve.times, new_t, side="right")
    vals = _evaluate_inside(curve, new_t, seg)
    if mode == EXTRAP_REPEAT_RELATIVE:
        d = curve.values[-1] - curve.values[0]
        vals = vals + (-d if pre else d) * (rep_n + 1.0)
    return vals


def evaluate_curve(curve: AnimCurve, t: np.ndarray, default: float,
                   seg: np.ndarray | None = None) -> np.ndarray:
    """Values ``(F,)`` of ``curve`` at times ``t`` ``(F,)`` seconds.

    ``seg``: optional precomputed ``np.searchsorted(curve.times, t, side="right")`` (shared
    between curves with the same key times). A curve without keys gives ``default``, one key
    its value everywhere.
    """
    n = curve.times.shape[0]
    if n == 0:
        return np.full(t.shape, float(default))
    if n == 1:
        return np.full(t.shape, float(curve.values[0]))
    if seg is None:
        seg = np.searchsorted(curve.times, t, side="right")
    out = _evaluate_inside(curve, t, seg)
    lo = t < curve.times[0]
    if np.any(lo) and curve.pre[0] != EXTRAP_CONSTANT:
        out[lo] = _extrapolate(curve, t[lo], True)
    hi = t > curve.times[-1]
    if np.any(hi) and curve.post[0] != EXTRAP_CONSTANT:
        out[hi] = _extrapolate(curve, t[hi], False)
    return out
