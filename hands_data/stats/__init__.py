"""The 3HANDS paper's dataset analyses and a mocap quality check, as pandas DataFrames.

>>> from hands_data.store.dataset import open_dataset
>>> from hands_data import stats
>>> ds = open_dataset("out")
>>> stats.durations(ds)            # mean +- sd overall, per activity and activity group
>>> stats.quality_findings(ds)     # which takes are suspect, and why

Every function takes an opened :class:`~hands_data.store.dataset.Dataset` and returns a tidy
DataFrame; :func:`analyse` runs them all in one pass over the frames and
:func:`write_report` writes ``report.md``, ``report.html``, ``stats.json`` and the figures.
``docs/stats.md`` defines every quantity. Submodules are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "counts": "counting", "repetitions": "counting", "couple_of": "counting",
    "durations": "timing", "handover_durations": "timing",
    "transfer_points": "regions", "transfer_regions": "regions", "palm_points": "regions",
    "palm_coverage": "regions",
    "sync_quality": "sync",
    "QualityThresholds": "quality", "QualityScan": "quality", "quality_scan": "quality",
    "dof_motion": "quality", "bone_lengths": "quality", "take_quality": "quality",
    "quality_findings": "quality", "findings_by_take": "quality", "CHECKS": "quality",
    "PAPER": "paper", "PaperFigures": "paper", "paper_figures": "paper", "compare_with_paper": "paper",
    "StatsResult": "analysis", "analyse": "analysis",
    "ReportFiles": "report", "write_report": "report", "render_report": "report",
    "build_stats_json": "report",
}

__all__ = sorted(_NAMES)


#: Submodules; none is named like a function, which its import would shadow.
_SUBMODULES = ("analysis", "counting", "figures", "paper", "quality", "regions", "report", "sync", "timing")


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return importlib.import_module(f"hands_data.stats.{name}")
    module = _NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'hands_data.stats' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"hands_data.stats.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
