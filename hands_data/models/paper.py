"""The 3HANDS paper's published numbers, for the report columns labelled as the paper's.

Only what the specification quotes from the paper (``docs/models.md``, sources). The paper
reports the trajectory and ROT errors as ranges over activities; this module keeps them as
ranges (``low``, ``high``) and never invents per-activity values: ``per_activity`` stays empty
until someone copies the paper's tables in, with their page.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["PAPER", "PaperRange", "PaperValue", "paper_column"]


@dataclass(frozen=True)
class PaperRange:
    """A range over activities as the paper states it."""

    low: float
    high: float
    unit: str
    note: str = ""

    def label(self) -> str:
        return f"{self.low:g}-{self.high:g} {self.unit} (paper, range over activities)"


@dataclass(frozen=True)
class PaperValue:
    """A single published value."""

    value: float
    unit: str
    note: str = ""

    def label(self) -> str:
        return f"{self.value:g} {self.unit} (paper)"


@dataclass(frozen=True)
class PaperNumbers:
    """Every published number the reports compare with."""

    trajectory_mae_non_ar_cm: PaperRange = PaperRange(2.10, 2.71, "cm", "non-autoregressive")
    trajectory_mae_ar_cm: PaperRange = PaperRange(10.42, 23.85, "cm", "autoregressive")
    rot_mae_cm: PaperRange = PaperRange(4.02, 8.04, "cm", "palm midpoint at transfer")
    rot_meae_rad: PaperRange = PaperRange(
        0.0002, 0.004, "rad",
        "mean Euler angle error; implausibly small beside the position error, not a replication target",
    )
    timing_accuracy_overall_pct: PaperValue = PaperValue(
        84.4, "%",
        "overall timing accuracy as the issue quotes the paper; the specification's §4.3 argues "
        "with 84.3 % (134/159) instead, one of the two is a transcription slip",
    )
    per_activity: dict[str, dict[str, float]] = field(default_factory=dict)


PAPER = PaperNumbers()


def paper_column(metric: str) -> str:
    """The text of the paper's column for ``metric`` (a field name of ``PaperNumbers``)."""
    value = getattr(PAPER, metric, None)
    if not isinstance(value, PaperRange | PaperValue):
        raise KeyError(f"no published number for {metric!r}")
    return value.label()
