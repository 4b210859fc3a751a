"""Reports over a converted dataset that need no plotting library."""

from __future__ import annotations

import pandas as pd

from hands_data.store.dataset import Dataset

__all__ = ["sync_report"]

#: Worst first: a failed sync, then no audio, then verdicts from poor to good.
_RANK = {"failed": 0, "no-audio": 1, "poor": 2, "offset-only": 3, "fair": 4, "good": 5}


def sync_report(ds: Dataset) -> pd.DataFrame:
    """One row per take with its sync quality (from the manifest), worst first.

    Columns: ``take_id, pair, status, verdict, offset_s, drift_ppm, max_residual_ms,
    n_claps, reason``. Order: failed syncs, takes without audio, then verdicts poor,
    offset-only, fair, good; ties by the largest residual first.
    """
    rows = []
    for entry in ds.manifest.takes:
        take = entry.take
        s = take.sync
        status = take.sync_status
        rows.append({
            "take_id": take.take_id, "pair": take.pair, "status": status,
            "verdict": s.verdict if s else None,
            "offset_s": s.offset_ns / 1e9 if s else None,
            "drift_ppm": s.drift_ppm if s else None,
            "max_residual_ms": s.max_residual_ms if s else None,
            "n_claps": s.n_claps if s else 0,
            "reason": take.sync_error or ("; ".join(s.notes) if s and s.notes else ""),
            "_rank": _RANK.get(s.verdict if s else status, -1),
        })
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    df["_res"] = df["max_residual_ms"].fillna(float("inf"))
    df = df.sort_values(["_rank", "_res", "take_id"], ascending=[True, False, True])
    return df.drop(columns=["_rank", "_res"]).reset_index(drop=True)
