"""The window sizes of the train-reference tests; their dataset is ``SMALL_SESSION`` (2 couples
in both role orders x 2 activities, 2 handover cycles per take), converted once per test
session by the ``synthetic`` factory and copied into each module that splits it."""

from __future__ import annotations

WINDOW = 5  # the smoke preset's T
ROLLOUT = 3  # the smoke preset's l
