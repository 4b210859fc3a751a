"""Every analysis of a dataset in one pass over its frames (what ``hands-data stats`` runs),
read under the dataset's shared lock from one version of it
(:func:`~hands_data.store.checks.reading_dataset`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hands_data.domain.records import TakeEntry
from hands_data.store.checks import reading_dataset
from hands_data.store.dataset import Dataset

from ._frames import actor_of_role, handovers_table, read_actor, take_entries
from .counting import counts, repetitions
from .paper import compare_with_paper
from .quality import QualityScan, QualityThresholds, TakeScan, build_quality, scan_take
from .regions import (
    concat_palm_points,
    empty_transfer_points,
    palm_coverage,
    take_palm_points,
    take_transfer_points,
    transfer_regions,
    with_activity,
)
from .sync import sync_quality
from .timing import durations, handover_durations

__all__ = ["StatsResult", "analyse"]


@dataclass
class StatsResult:
    """Every table of :func:`analyse` (pandas DataFrames; each documented by the function of
    the same name in :mod:`hands_data.stats`). ``manifest_sha256``: the sha256 of the
    ``dataset.json`` they were computed from."""

    root: Path
    schema_version: str
    tool_version: str
    manifest_sha256: str
    n_takes: int
    n_failed: int
    counts: pd.DataFrame
    repetitions: pd.DataFrame
    durations: pd.DataFrame
    handover_durations: pd.DataFrame
    transfer_points: pd.DataFrame
    transfer_regions: pd.DataFrame
    palm_points: pd.DataFrame
    palm_coverage: pd.DataFrame
    sync: pd.DataFrame
    quality: QualityScan
    comparison: pd.DataFrame


def _one_take(ds: Dataset, e: TakeEntry, handovers: pd.DataFrame | None, th: QualityThresholds
              ) -> tuple[TakeScan, pd.DataFrame | None, pd.DataFrame | None]:
    """Read one take's actors once: its quality scan, and the primary's palms and transfer
    points (``None`` without a primary, or without handovers for the points)."""
    actors = [read_actor(ds, e, a) for a in e.take.actors]
    prim = actor_of_role(e, "primary")
    primary = next((a for a in actors if prim is not None and a.actor == prim.name), None)
    palms = points = None
    if primary is not None:
        palms = take_palm_points(primary)
        if handovers is not None:
            points = take_transfer_points(primary, handovers)
    return scan_take(actors, th), palms, points


def analyse(dataset: Dataset | str | Path, thresholds: QualityThresholds | None = None, *,
            progress: Callable[[int, int], None] | None = None, threads: int | None = None) -> StatsResult:
    """Run every analysis of the dataset (a folder or an opened :class:`Dataset`, opened again
    under the lock), reading each take's frames once.

    The dataset is read under its shared lock and checked first
    (:func:`~hands_data.store.checks.reading_dataset`), so every table comes from the one
    version whose ``dataset.json`` sha256 the result records. ``threads``: takes read and
    measured at once (default: the CPU count, at most 4; Parquet decoding and numpy run
    outside the GIL); the result does not depend on it. ``progress(done, total)`` is called
    after each take. Raises ``DatasetLockedError`` while a writer holds the dataset,
    ``NoHandoversError`` for a dataset without handovers and ``DatasetError`` for missing,
    damaged or inconsistent files.
    """
    with reading_dataset(dataset, "stats") as ds:
        return _analyse(ds, thresholds or QualityThresholds(), progress, threads)


def _analyse(ds: Dataset, th: QualityThresholds, progress: Callable[[int, int], None] | None,
             threads: int | None) -> StatsResult:
    ho = handovers_table(ds)
    by_take = dict(tuple(ho.groupby("take_id", sort=False)))
    entries = list(take_entries(ds).values())
    n = max(1, min(threads or min(os.cpu_count() or 1, 4), len(entries)))
    scans, points, palms = [], [], []
    with ThreadPoolExecutor(n) as pool:
        jobs = [pool.submit(_one_take, ds, e, by_take.get(e.take.take_id), th) for e in entries]
        for k, job in enumerate(jobs):  # in take order, whatever finishes first
            scan, palm, pts = job.result()
            scans.append(scan)
            if palm is not None:
                palms.append(palm)
            if pts is not None:
                points.append(pts)
            if progress is not None:
                progress(k + 1, len(entries))
    pts = with_activity(ds, pd.concat(points, ignore_index=True) if points else empty_transfer_points())
    palm = concat_palm_points(ds, palms)
    sync = sync_quality(ds)
    per_handover = handover_durations(ds)
    c, d = counts(ds), durations(ds, per_handover)
    regions = transfer_regions(ds, pts)
    m = ds.manifest
    return StatsResult(
        root=ds.root, schema_version=m.schema_version, tool_version=m.tool_version,
        manifest_sha256=ds.manifest_sha256, n_takes=len(entries), n_failed=len(m.failed),
        counts=c, repetitions=repetitions(ds), durations=d,
        handover_durations=per_handover, transfer_points=pts,
        transfer_regions=regions, palm_points=palm, palm_coverage=palm_coverage(ds, palm),
        sync=sync, quality=build_quality(scans, sync, th), comparison=compare_with_paper(c, d, regions),
    )
