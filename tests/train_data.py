"""A small synthetic split for the train-reference tests (generated, converted, split once per
test module that asks for it)."""

from __future__ import annotations

from pathlib import Path

from hands_data.pipeline.conversion import convert
from hands_data.synth import generate_session

WINDOW = 5  # the smoke preset's T
ROLLOUT = 3  # the smoke preset's l


def small_dataset(root: Path, *, pairings: int = 4, activities: int = 2) -> Path:
    """A converted synthetic dataset: ``pairings / 2`` couples in both role orders, 2 handover
    cycles per take, short activities."""
    generate_session(root / "session", pairings=pairings, activities=activities, workers=1, audio_rate=8000,
                     repetitions=2, activity_duration_s=(1.0, 1.5), pause_s=(0.2, 0.4))
    report = convert(root / "session", root / "ds", workers=1)
    assert report.ok, report.failed
    return root / "ds"
