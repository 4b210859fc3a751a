"""Byte-level mutations of a seed file, as hypothesis strategies (shrinkable)."""

from __future__ import annotations

from hypothesis import strategies as st

from .targets import INTERESTING

__all__ = ["mutated", "apply"]

# an operation: (kind, position in [0, 1), an argument)
_OPS = st.one_of(
    st.tuples(st.just("flip"), st.floats(0, 1, exclude_max=True), st.integers(1, 255)),
    st.tuples(st.just("insert"), st.floats(0, 1), st.sampled_from(INTERESTING) | st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("delete"), st.floats(0, 1, exclude_max=True), st.integers(1, 256)),
    st.tuples(st.just("truncate"), st.floats(0, 1), st.just(0)),
    st.tuples(st.just("repeat"), st.floats(0, 1, exclude_max=True), st.integers(2, 2000)),
    st.tuples(st.just("replace_line"), st.floats(0, 1, exclude_max=True),
              st.sampled_from(INTERESTING) | st.binary(max_size=32)),
)


def apply(seed: bytes, ops: list[tuple[str, float, object]]) -> bytes:
    """Apply mutation operations to ``seed`` in order (positions are fractions of the length)."""
    data = bytearray(seed)
    for kind, where, arg in ops:
        n = len(data)
        i = min(int(where * n), max(n - 1, 0))
        if kind == "flip" and n:
            data[i] ^= int(arg)  # type: ignore[call-overload]
        elif kind == "insert":
            data[int(where * n):int(where * n)] = arg  # type: ignore[assignment]
        elif kind == "delete" and n:
            del data[i:i + int(arg)]  # type: ignore[call-overload]
        elif kind == "truncate":
            del data[int(where * n):]
        elif kind == "repeat" and n:
            j = data.find(b"\n", i)
            piece = bytes(data[i:j if j > i else min(n, i + 8)]) or bytes(data[i:i + 1])
            data[i:i] = piece * min(int(arg), max(1, (1 << 20) // max(1, len(piece))))  # type: ignore[call-overload]
        elif kind == "replace_line" and n:
            a = data.rfind(b"\n", 0, i) + 1
            b = data.find(b"\n", i)
            data[a:b if b >= 0 else n] = arg  # type: ignore[assignment]
    return bytes(data)


@st.composite
def mutated(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` with 1-6 mutations, or (one draw in ten) arbitrary bytes."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=4096))
    return apply(seed, draw(st.lists(_OPS, min_size=1, max_size=6)))
