"""Half-open spans ``(a, b)`` of samples or seconds: one merging rule for every caller."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

__all__ = ["merge_spans"]

T = TypeVar("T", int, float)


def merge_spans(spans: Iterable[tuple[T, T]]) -> list[tuple[T, T]]:
    """Non-empty ``(a, b)`` spans sorted, overlapping or touching ones merged into one."""
    merged: list[tuple[T, T]] = []
    for a, b in sorted((a, b) for a, b in spans if b > a):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged
