"""Where objects change hands, and where the primary's palms go, in the primary's hip frame.

Coordinates are ``front``, ``right``, ``up`` in metres (see :mod:`hands_data.stats._frames`):
the robot participant sits at the primary's right hip, so ``right > 0`` is their side.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pandas as pd
from pandas.api.types import union_categoricals

from hands_data.domain.records import TakeEntry
from hands_data.store.dataset import Dataset

from ._frames import (
    HIP_AXES,
    ActorFrames,
    actor_of_role,
    handovers_table,
    hip_frame,
    read_actor,
    role_indices,
    take_entries,
    to_hip,
)
from .counting import _activity_key

__all__ = [
    "PALM_QUANTILES",
    "concat_palm_points",
    "palm_coverage",
    "palm_points",
    "take_palm_points",
    "take_transfer_points",
    "transfer_points",
    "transfer_regions",
    "with_activity",
    "empty_transfer_points",
]

#: Quantiles that bound the palm coverage (robust extents: 1 % and 99 %, and the median).
PALM_QUANTILES = (0.01, 0.5, 0.99)
_HANDS = ("left", "right")


_POINT_COLS = ("handover_id", "take_id", "kind", "transfer_frame", *HIP_AXES, "x", "y", "z")


def empty_transfer_points() -> pd.DataFrame:
    """A transfer-points table without rows."""
    return pd.DataFrame({c: pd.Series(dtype="float64" if c not in _POINT_COLS[:3] else object)
                         for c in _POINT_COLS})


def take_transfer_points(primary: ActorFrames, handovers: pd.DataFrame) -> pd.DataFrame:
    """Hip-frame region of transfer of each handover of one take that has one.

    ``handovers``: the take's rows of ``handovers.parquet``; the point is the stored
    ``rot_world`` (midpoint of the two right palms at the transfer frame) in the primary's hip
    frame at that frame. Columns: ``handover_id, take_id, kind, transfer_frame, front, right,
    up, x, y, z`` (world). Handovers without a region (no transfer frame, a missing actor) or
    with a transfer frame outside the primary's frames are left out.
    """
    ok = handovers["rot_world"].notna() & handovers["transfer_frame"].notna()
    h = handovers[ok]
    frames = h["transfer_frame"].to_numpy(dtype=np.int64)
    inside = (frames >= 0) & (frames < primary.n_frames)
    h, frames = h[inside], frames[inside]
    if h.empty:
        return empty_transfer_points()
    world = np.stack(h["rot_world"].to_numpy()).astype(np.float64)
    hip = to_hip(world, hip_frame(primary, frames))
    out = pd.DataFrame({
        "handover_id": h["handover_id"].to_numpy(), "take_id": h["take_id"].to_numpy(),
        "kind": h["kind"].to_numpy(), "transfer_frame": frames,
    })
    for k, ax in enumerate(HIP_AXES):
        out[ax] = hip[:, k]
    for k, ax in enumerate("xyz"):
        out[ax] = world[:, k]
    return out


def take_palm_points(primary: ActorFrames) -> pd.DataFrame:
    """Both palms of the primary in every frame, in the hip frame: ``take_id, hand, frame,
    front, right, up`` (``hand`` ``left``/``right``, categorical; a palm is the mean of its
    role's joints)."""
    hip = hip_frame(primary)
    n = primary.n_frames
    pts = []
    for hand in _HANDS:
        idx = role_indices(primary, f"{hand}_palm")
        pts.append(to_hip(primary.positions[:, idx].astype(np.float64).mean(axis=1), hip))
    p = np.concatenate(pts)
    return pd.DataFrame({
        "take_id": pd.Categorical.from_codes(np.zeros(2 * n, np.int8), [primary.take_id]),
        "hand": pd.Categorical.from_codes(np.repeat(np.arange(2, dtype=np.int8), n), list(_HANDS)),
        "frame": np.tile(np.arange(n, dtype=np.int32), 2),
        "front": p[:, 0], "right": p[:, 1], "up": p[:, 2]})


def concat_palm_points(ds: Dataset, parts: Sequence[pd.DataFrame]) -> pd.DataFrame:
    """Per-take palm tables (:func:`take_palm_points`) as one, with the take's
    ``activity_id``; the id columns stay categorical (a dataset has ~10^5-10^6 palm rows)."""
    if not parts:
        return pd.DataFrame({c: pd.Series(dtype="float64" if c in HIP_AXES else object)
                             for c in ("take_id", "activity_id", "hand", "frame", *HIP_AXES)})
    take = union_categoricals([p["take_id"] for p in parts])
    tk = ds.takes()
    activity = dict(zip(tk["take_id"], tk["activity_id"], strict=True))
    acts = sorted({str(activity.get(t)) for t in take.categories})
    code = np.array([acts.index(str(activity.get(t))) for t in take.categories], dtype=np.int16)
    return pd.DataFrame({
        "take_id": take, "activity_id": pd.Categorical.from_codes(code[take.codes], acts),
        "hand": union_categoricals([p["hand"] for p in parts]),
        **{c: np.concatenate([p[c].to_numpy() for p in parts]) for c in ("frame", *HIP_AXES)},
    })


def _primaries(ds: Dataset, take_ids: Iterable[str] | None,
               progress: Callable[[int, int], None] | None) -> Iterable[tuple[TakeEntry, ActorFrames]]:
    entries = take_entries(ds)
    ids = list(entries) if take_ids is None else [t for t in take_ids if t in entries]
    for k, t in enumerate(ids):
        actor = actor_of_role(entries[t], "primary")
        if actor is not None:
            yield entries[t], read_actor(ds, entries[t], actor)
        if progress is not None:
            progress(k + 1, len(ids))


def transfer_points(ds: Dataset, *, progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """Every handover's region of transfer in the primary's hip frame (one row each; see
    :func:`take_transfer_points`), with the take's ``activity_id``. Raises
    ``NoHandoversError`` for a dataset without handovers."""
    ho = handovers_table(ds)
    by_take = dict(tuple(ho.groupby("take_id", sort=False)))
    parts = [take_transfer_points(p, by_take[e.take.take_id])
             for e, p in _primaries(ds, list(by_take), progress)]
    return with_activity(ds, pd.concat(parts, ignore_index=True) if parts else empty_transfer_points())


def with_activity(ds: Dataset, df: pd.DataFrame) -> pd.DataFrame:
    """``df`` (with ``take_id``) with the take's ``activity_id`` after the id columns."""
    tk = ds.takes()[["take_id", "activity_id"]]
    df = df.merge(tk, on="take_id", how="left")
    first = ["handover_id", "take_id", "activity_id"] if "handover_id" in df else ["take_id", "activity_id"]
    return df[first + [c for c in df.columns if c not in first]]


def _activity_groups(ds: Dataset, df: pd.DataFrame) -> list[tuple[str, str, pd.DataFrame]]:
    """(level, key, rows) for ``all``, every height present and every activity with takes."""
    tk = ds.takes()
    height = dict(zip(tk["activity_id"], tk["height"], strict=False))
    heights = df["activity_id"].map(height)
    groups = [("all", "all", df)]
    for h in ("torso", "head"):
        if (tk["height"] == h).any():
            groups.append(("height", h, df[heights == h]))
    for a in _activity_key(tk["activity_id"].dropna().unique()):
        groups.append(("activity", str(a), df[df["activity_id"] == a]))
    return groups


def transfer_regions(ds: Dataset, points: pd.DataFrame | None = None) -> pd.DataFrame:
    """Extents of the regions of transfer per group, one row per (``level``, ``key``).

    Levels ``all``, ``height`` (torso, head) and ``activity`` (every activity with takes; one
    without handovers has ``n`` 0 and empty extents). Columns: ``n``; ``front_min``,
    ``front_mean``, ``front_max`` and the same for ``right`` and ``up`` (metres, hip frame);
    ``right_share``: the share of transfers right of the primary's midline (the robot
    participant's side), the skew. ``points``: :func:`transfer_points` when already computed.
    """
    pts = transfer_points(ds) if points is None else points
    rows = []
    for level, key, g in _activity_groups(ds, pts):
        row: dict[str, object] = {"level": level, "key": key, "n": len(g)}
        for ax in HIP_AXES:
            v = g[ax].to_numpy(dtype=np.float64)
            row.update({f"{ax}_min": v.min() if v.size else np.nan,
                        f"{ax}_mean": v.mean() if v.size else np.nan,
                        f"{ax}_max": v.max() if v.size else np.nan})
        r = g["right"].to_numpy(dtype=np.float64)
        row["right_share"] = float((r > 0).mean()) if r.size else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def palm_points(ds: Dataset, *, progress: Callable[[int, int], None] | None = None) -> pd.DataFrame:
    """The primary's palms in every frame of every take, hip frame (see
    :func:`take_palm_points`), with the take's ``activity_id``."""
    return concat_palm_points(ds, [take_palm_points(p) for _, p in _primaries(ds, None, progress)])


def palm_coverage(ds: Dataset, points: pd.DataFrame | None = None) -> pd.DataFrame:
    """Where the primary's palms go: one row per (``level``, ``key``, ``hand``).

    Levels ``all``, ``height`` and ``activity`` as in :func:`transfer_regions`; ``hand`` is
    ``left`` or ``right``. Columns: ``frames``; ``front_q01``, ``front_q50``, ``front_q99``
    and the same for ``right`` and ``up`` (metres, hip frame; :data:`PALM_QUANTILES`);
    ``right_share``: the share of frames the palm is right of the midline. ``points``:
    :func:`palm_points` when already computed.
    """
    pts = palm_points(ds) if points is None else points
    rows = []
    for level, key, g in _activity_groups(ds, pts):
        for hand in _HANDS:
            gh = g[g["hand"] == hand]
            row: dict[str, object] = {"level": level, "key": key, "hand": hand, "frames": len(gh)}
            for ax in HIP_AXES:
                v = gh[ax].to_numpy(dtype=np.float64)
                qs = np.quantile(v, PALM_QUANTILES) if v.size else [np.nan] * len(PALM_QUANTILES)
                row.update({f"{ax}_q{round(q * 100):02d}": float(x) for q, x in zip(PALM_QUANTILES, qs, strict=True)})
            r = gh["right"].to_numpy(dtype=np.float64)
            row["right_share"] = float((r > 0).mean()) if r.size else np.nan
            rows.append(row)
    return pd.DataFrame(rows)
