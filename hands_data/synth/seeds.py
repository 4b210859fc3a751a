"""Seeding: a take's seed (an int or a sequence of ints) and its independent random streams."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["entropy_list", "streams"]


def entropy_list(seed: int | Sequence[int]) -> list[int]:
    """A seed as the list of ints recorded in ``truth.json``."""
    return [int(seed)] if isinstance(seed, int | np.integer) else [int(s) for s in seed]


def streams(seed: int | Sequence[int]) -> list[np.random.SeedSequence]:
    """Independent streams of one take: timeline, placement and motion, audio."""
    return np.random.SeedSequence(entropy_list(seed)).spawn(3)
