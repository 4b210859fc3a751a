"""Sync quality per take: the sync report (``hands_data.stats.sync_report.sync_report``) with each
take's clap residuals."""

from __future__ import annotations

import pandas as pd

from hands_data.stats.sync_report import sync_report
from hands_data.store.dataset import Dataset

__all__ = ["sync_quality"]


def sync_quality(ds: Dataset) -> pd.DataFrame:
    """One row per take, worst first (the order of ``sync_report``).

    Columns: ``take_id, pair, status, verdict, offset_s, drift_ppm, max_residual_ms,
    n_claps`` (the claps the fit used), ``reason`` and ``residuals_ms`` (a list: each used
    clap's audio time minus the fitted line, in ms; empty without a sync).
    """
    df = sync_report(ds)
    residuals = {e.take.take_id: list(e.take.sync.residuals_ms) if e.take.sync else []
                 for e in ds.manifest.takes}
    if df.empty:
        return df.assign(residuals_ms=pd.Series(dtype=object))
    return df.assign(residuals_ms=[residuals.get(t, []) for t in df["take_id"]])
