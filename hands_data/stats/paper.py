"""The 3HANDS paper's published figures (CHI 2025), to show beside a dataset's own numbers.

These are the paper's numbers as published, not computed here; every table that shows them
labels them ``paper``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["PAPER", "PAPER_SOURCE", "PaperFigures", "compare_with_paper", "paper_figures"]

PAPER_SOURCE = "3HANDS paper (CHI 2025), published figures"


@dataclass(frozen=True)
class PaperFigures:
    """The paper's dataset figures. Regions of transfer are in the primary's hip frame (m):
    about 0.5 m in front, 0.45 m to the right, from hip level to about 0.5 m above (0.8 m
    for head-level activities), skewed to the right (the robot participant's side)."""

    handover_duration_mean_s: float = 2.244
    handover_duration_sd_s: float = 0.854
    interactions: int = 946
    pairings: int = 12
    couples: int = 6
    rot_front_max_m: float = 0.5
    rot_right_max_m: float = 0.45
    rot_up_min_m: float = 0.0
    rot_up_max_m: float = 0.5
    rot_up_max_head_m: float = 0.8
    rot_skew: str = "right (towards the robot participant)"


PAPER = PaperFigures()


def paper_figures() -> pd.DataFrame:
    """The published figures, one row each: ``quantity, value, unit, source``."""
    p = PAPER
    rows = [
        ("handover duration, mean", p.handover_duration_mean_s, "s"),
        ("handover duration, sd", p.handover_duration_sd_s, "s"),
        ("interactions (handovers)", p.interactions, ""),
        ("pairings", p.pairings, ""),
        ("couples", p.couples, ""),
        ("region of transfer, front extent", p.rot_front_max_m, "m"),
        ("region of transfer, right extent", p.rot_right_max_m, "m"),
        ("region of transfer, lowest (hip level)", p.rot_up_min_m, "m"),
        ("region of transfer, highest", p.rot_up_max_m, "m"),
        ("region of transfer, highest (head activities)", p.rot_up_max_head_m, "m"),
    ]
    df = pd.DataFrame(rows, columns=["quantity", "value", "unit"]).astype({"value": "float64"})
    return df.assign(source=PAPER_SOURCE)


def _pick(df: pd.DataFrame, level: str, key: str, col: str) -> float:
    row = df[(df["level"] == level) & (df["key"] == key)]
    return float(row[col].iloc[0]) if len(row) else np.nan


def compare_with_paper(counts: pd.DataFrame, durations: pd.DataFrame, regions: pd.DataFrame) -> pd.DataFrame:
    """This dataset's headline numbers beside the paper's: ``quantity, ours, paper, unit``.

    ``counts``, ``durations``, ``regions``: the tables of :func:`~hands_data.stats.counts`,
    :func:`~hands_data.stats.durations` and :func:`~hands_data.stats.transfer_regions`.
    Extents are the largest front and right and the lowest and highest up coordinates of
    the regions of transfer; the skew row gives the share of transfers on the right (the
    paper gives no number: ``paper`` is empty there).
    """
    p = PAPER
    rows = [
        ("handovers", _pick(counts, "all", "all", "handovers"), p.interactions, ""),
        ("pairings", float((counts["level"] == "pairing").sum()), p.pairings, ""),
        ("couples", float((counts["level"] == "couple").sum()), p.couples, ""),
        ("handover duration, mean", _pick(durations, "all", "all", "mean_s"), p.handover_duration_mean_s, "s"),
        ("handover duration, sd", _pick(durations, "all", "all", "sd_s"), p.handover_duration_sd_s, "s"),
        ("region of transfer, front extent", _pick(regions, "all", "all", "front_max"), p.rot_front_max_m, "m"),
        ("region of transfer, right extent", _pick(regions, "all", "all", "right_max"), p.rot_right_max_m, "m"),
        ("region of transfer, lowest", _pick(regions, "all", "all", "up_min"), p.rot_up_min_m, "m"),
        ("region of transfer, highest", _pick(regions, "all", "all", "up_max"), p.rot_up_max_m, "m"),
        ("region of transfer, highest (head activities)", _pick(regions, "height", "head", "up_max"),
         p.rot_up_max_head_m, "m"),
        ("share of transfers on the right", _pick(regions, "all", "all", "right_share"), np.nan, ""),
    ]
    return pd.DataFrame(rows, columns=["quantity", "ours", "paper", "unit"]).astype(
        {"ours": "float64", "paper": "float64"})
