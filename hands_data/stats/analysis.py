"""Every analysis of a dataset in one pass over its frames (what ``hands-data stats`` runs),
read under the dataset's shared lock from one version of it
(:func:`~hands_data.store.checks.reading_dataset`)."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import get_args

import pandas as pd

from hands_data.domain.records import TakeEntry
from hands_data.errors import DatasetError
from hands_data.store.checks import reading_dataset
from hands_data.store.dataset import Dataset

from ._frames import HIP_AXES, actor_of_role, read_actor, take_entries
from .counting import _activity_key, _takes, counts, repetitions
from .paper import compare_with_paper
from .quality import QualityScan, QualityThresholds, TakeScan, build_quality, scan_take
from .record import SectionKey as Section
from .regions import (
    PALM_QUANTILES,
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

__all__ = ["NO_HANDOVERS", "NO_PRIMARY", "SECTIONS", "Section", "StatsResult", "analyse"]

#: The parts of a result that can be absent (their keys in ``stats.json``), in ``stats.json`` order.
SECTIONS: tuple[Section, ...] = get_args(Section)
#: Why the handover sections are absent from the result of a dataset without handovers.
NO_HANDOVERS = "the dataset has no handover annotations: handovers.parquet is empty"
#: Why the palm coverage is absent from the result of a dataset without a primary.
NO_PRIMARY = "no take has an actor of role primary (e.g. a single motion file of unknown role)"
#: The sections a dataset without handovers lacks (the palm coverage needs a primary only).
HANDOVER_SECTIONS: tuple[Section, ...] = ("comparison", "repetitions", "durations", "transfer_points",
                                          "transfer_regions")


@dataclass
class StatsResult:
    """Every table of :func:`analyse` (pandas DataFrames; each documented by the function of
    the same name in :mod:`hands_data.stats`). ``manifest_sha256``: the sha256 of the
    ``dataset.json`` they were computed from.

    ``absent``: the sections (:data:`SECTIONS`) that could not be computed, each with the
    reason (:data:`NO_HANDOVERS`, :data:`NO_PRIMARY`); their tables (``handover_durations``
    with ``durations``) are empty, with their columns. Empty for a dataset with handovers and
    a primary."""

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
    absent: dict[Section, str] = field(default_factory=dict)

    @property
    def has_handovers(self) -> bool:
        """Whether the dataset has handovers (else the handover sections are absent)."""
        return "durations" not in self.absent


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
    after each take.

    A dataset without handovers (a capture not yet annotated) gets the counts (zero
    handovers), the sync table, the palm coverage (with a primary) and the mocap quality check
    of every actor whatever its role; the handover sections are empty and named in
    ``StatsResult.absent`` with the reason (:data:`NO_HANDOVERS`), and the palm coverage there
    too (:data:`NO_PRIMARY`) when no take has a primary. Raises ``DatasetLockedError`` while a
    writer holds the dataset and ``DatasetError`` for a dataset without takes (every one failed in
    conversion) and for missing, damaged or inconsistent files.
    """
    with reading_dataset(dataset, "stats") as ds:
        return _analyse(ds, thresholds or QualityThresholds(), progress, threads)


def _analyse(ds: Dataset, th: QualityThresholds, progress: Callable[[int, int], None] | None,
             threads: int | None) -> StatsResult:
    entries = list(take_entries(ds).values())
    if not entries:
        failed = len(ds.manifest.failed)
        raise DatasetError(f"{ds.root}: the dataset has no takes"
                           + (f" ({failed} failed in conversion: dataset.json says why)" if failed else "")
                           + "; there is nothing to describe", path=ds.root)
    ho = ds.handovers()
    by_take = dict(tuple(ho.groupby("take_id", sort=False)))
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
    absent: dict[Section, str] = {}
    palm = concat_palm_points(ds, palms)
    if palms:
        coverage = palm_coverage(ds, palm)
    else:
        coverage = _empty(_PALM_COLUMNS)
        absent["palm_coverage"] = NO_PRIMARY
    sync = sync_quality(ds)
    if ho.empty:
        absent.update(dict.fromkeys(HANDOVER_SECTIONS, NO_HANDOVERS))
        c = _counts_without_handovers(ds)
        reps, per_handover, d = _empty(_REPETITION_COLUMNS), _empty(_HANDOVER_COLUMNS), _empty(_DURATION_COLUMNS)
        pts, regions, cmp = empty_transfer_points(), _empty(_REGION_COLUMNS), _empty(_COMPARISON_COLUMNS)
        pts = with_activity(ds, pts)
    else:
        pts = with_activity(ds, pd.concat(points, ignore_index=True) if points else empty_transfer_points())
        per_handover = handover_durations(ds)
        c, d, reps = counts(ds), durations(ds, per_handover), repetitions(ds)
        regions = transfer_regions(ds, pts)
        cmp = compare_with_paper(c, d, regions)
    m = ds.manifest
    return StatsResult(
        root=ds.root, schema_version=m.schema_version, tool_version=m.tool_version,
        manifest_sha256=ds.manifest_sha256, n_takes=len(entries), n_failed=len(m.failed),
        counts=c, repetitions=reps, durations=d,
        handover_durations=per_handover, transfer_points=pts,
        transfer_regions=regions, palm_points=palm, palm_coverage=coverage,
        sync=sync, quality=build_quality(scans, sync, th), comparison=cmp,
        absent={k: absent[k] for k in SECTIONS if k in absent},
    )


# --- the tables of absent sections: no rows, the columns of the functions that make them -----------
_REPETITION_COLUMNS = ("take_id", "pair", "activity_id", "handovers", "hand_over", "take_back", "repetitions")
_HANDOVER_COLUMNS = ("handover_id", "take_id", "activity_id", "kind", "duration_s", "height", "distance",
                     "motion_range")
_DURATION_COLUMNS = ("level", "key", "n", "mean_s", "sd_s", "min_s", "median_s", "max_s")
_REGION_COLUMNS = ("level", "key", "n", *(f"{ax}_{s}" for ax in HIP_AXES for s in ("min", "mean", "max")),
                   "right_share")
_PALM_COLUMNS = ("level", "key", "hand", "frames",
                 *(f"{ax}_q{round(q * 100):02d}" for ax in HIP_AXES for q in PALM_QUANTILES), "right_share")
_COMPARISON_COLUMNS = ("quantity", "ours", "paper", "unit")


def _empty(columns: tuple[str, ...]) -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype=object) for c in columns})


def _counts_without_handovers(ds: Dataset) -> pd.DataFrame:
    """:func:`~hands_data.stats.counts` of a dataset without handovers: its groups' takes, and
    zero handovers of each kind."""
    tk = _takes(ds)
    rows = [("all", "all", len(tk))]
    for level, col in (("activity", "activity_id"), ("pairing", "pair"), ("couple", "couple")):
        keys = tk[col].dropna().unique()
        for k in (_activity_key(keys) if level == "activity" else sorted(keys)):
            rows.append((level, str(k), int((tk[col] == k).sum())))
    return pd.DataFrame([{"level": lv, "key": k, "takes": n, "handovers": 0, "hand_over": 0, "take_back": 0}
                         for lv, k, n in rows])
