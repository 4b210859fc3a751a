"""Handover durations (robot's hand starts moving -> back at rest), in seconds."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hands_data.store.dataset import Dataset

from ._frames import handovers_table
from .counting import _activity_key

__all__ = ["DURATION_LEVELS", "durations", "handover_durations", "summarise"]

#: Levels of the duration table, in order; the groups are the take's activity attributes.
DURATION_LEVELS = ("all", "kind", "activity", "height", "distance", "motion_range")
_STATS = ("mean_s", "sd_s", "min_s", "median_s", "max_s")


def summarise(values: np.ndarray) -> dict[str, float | None]:
    """``n, mean_s, sd_s`` (sample sd, ddof 1), ``min_s, median_s, max_s`` of durations; the
    statistics are ``None`` where they are undefined (no values; ``sd`` of one value)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    n = int(v.size)
    out: dict[str, float | None] = {"n": n, **dict.fromkeys(_STATS)}
    if n:
        out.update(mean_s=float(v.mean()), min_s=float(v.min()), median_s=float(np.median(v)),
                   max_s=float(v.max()))
    if n > 1:
        out["sd_s"] = float(v.std(ddof=1))
    return out


def handover_durations(ds: Dataset) -> pd.DataFrame:
    """One row per handover: ``handover_id, take_id, activity_id, kind, duration_s``
    (``(end_frame - start_frame) x frame period``) and the take's ``height``, ``distance``
    and ``motion_range``. Raises ``NoHandoversError`` for a dataset without handovers."""
    ho = handovers_table(ds)
    tk = ds.takes()
    ho = ho[["handover_id", "take_id", "kind", "duration_ns"]].merge(
        tk[["take_id", "activity_id", "height", "distance", "motion_range"]], on="take_id", how="left")
    ho["duration_s"] = ho.pop("duration_ns").to_numpy(dtype=np.float64) / 1e9
    return ho[["handover_id", "take_id", "activity_id", "kind", "duration_s", "height", "distance",
               "motion_range"]]


def durations(ds: Dataset, per_handover: pd.DataFrame | None = None) -> pd.DataFrame:
    """Duration statistics per group, one row per (``level``, ``key``).

    ``level`` in :data:`DURATION_LEVELS`: ``all``; ``kind`` (hand-over, take-back);
    ``activity`` (every activity that has takes, catalogue order; one without handovers has
    ``n`` 0 and empty statistics); ``height`` (torso, head), ``distance`` (on-body, mid-air)
    and ``motion_range`` (small, medium, large) from the take's activity (the neutral pose
    belongs to none). Columns ``n, mean_s, sd_s, min_s, median_s, max_s``; missing statistics
    are NaN in the frame. ``per_handover``: :func:`handover_durations` when already read.
    Raises ``NoHandoversError`` for a dataset without handovers.
    """
    ho = handover_durations(ds) if per_handover is None else per_handover
    tk = ds.takes()
    dur = ho["duration_s"].to_numpy(dtype=np.float64)
    rows = [{"level": "all", "key": "all", **summarise(dur)}]
    order = {"kind": ["hand-over", "take-back"], "height": ["torso", "head"],
             "distance": ["on-body", "mid-air"], "motion_range": ["small", "medium", "large"]}
    for level in DURATION_LEVELS[1:]:
        col = "activity_id" if level == "activity" else level
        present = list(tk[col].dropna().unique()) if col in tk else []
        if level == "kind":
            present = list(ho["kind"].dropna().unique())
        if level == "activity":
            keys = _activity_key(present)
        else:
            known = order[level]
            keys = [k for k in known if k in present] + sorted(k for k in present if k not in known)
        values = ho[col].to_numpy()
        for k in keys:
            rows.append({"level": level, "key": str(k), **summarise(dur[values == k])})
    df = pd.DataFrame(rows)
    return df.astype({c: "float64" for c in _STATS})
