"""Counts: takes and handovers (by kind) overall, per activity, pairing and couple;
handovers and repetitions per take."""

from __future__ import annotations

import pandas as pd

from hands_data.domain.records import ACTIVITIES
from hands_data.store.dataset import Dataset

from ._frames import handovers_table

__all__ = ["counts", "couple_of", "repetitions"]

_KINDS = ("hand-over", "take-back")
_ACTIVITY_ORDER = {a.activity_id: k for k, a in enumerate(ACTIVITIES)}


def couple_of(primary: object, robot: object, pair: str) -> str:
    """The couple of a pairing: its two participants sorted, joined by ``+`` (``P01+P02`` for
    both ``P01-P02`` and ``P02-P01``); the ``pair`` itself when a participant is unknown."""
    if not isinstance(primary, str) or not isinstance(robot, str) or not primary or not robot:
        return pair
    return "+".join(sorted((primary, robot)))


def _takes(ds: Dataset) -> pd.DataFrame:
    tk = ds.takes()
    tk = tk.assign(couple=[couple_of(p, r, pair) for p, r, pair in
                           zip(tk["primary_participant"], tk["robot_participant"], tk["pair"], strict=True)])
    return tk


def _activity_key(ids: pd.Index) -> list[object]:
    return sorted(ids, key=lambda a: (_ACTIVITY_ORDER.get(a, len(_ACTIVITY_ORDER)), str(a)))


def counts(ds: Dataset) -> pd.DataFrame:
    """Takes and handovers per group, one row per (``level``, ``key``).

    ``level``: ``all`` (key ``all``), ``activity`` (activity id, catalogue order), ``pairing``
    (``P01-P02``, primary first) and ``couple`` (``P01+P02``, both role orders). Columns:
    ``takes``, ``handovers``, ``hand_over``, ``take_back``. A group with takes but no handovers
    has zeros. Raises ``NoHandoversError`` for a dataset without handovers.
    """
    ho = handovers_table(ds)
    tk = _takes(ds)
    ho = ho.merge(tk[["take_id", "couple"]], on="take_id", how="left")
    rows = []
    levels = (("all", None), ("activity", "activity_id"), ("pairing", "pair"), ("couple", "couple"))
    for level, col in levels:
        groups: list[tuple[object, pd.DataFrame, pd.DataFrame]]  # (key, takes, handovers)
        if col is None:
            groups = [("all", tk, ho)]
        else:
            keys = tk[col].dropna().unique()
            keys = _activity_key(keys) if level == "activity" else sorted(keys)
            groups = [(k, tk[tk[col] == k], ho[ho["take_id"].isin(tk.loc[tk[col] == k, "take_id"])])
                      for k in keys]
        for key, t, h in groups:
            rows.append({
                "level": level, "key": str(key), "takes": len(t), "handovers": len(h),
                "hand_over": int((h["kind"] == "hand-over").sum()),
                "take_back": int((h["kind"] == "take-back").sum()),
            })
    return pd.DataFrame(rows)


def repetitions(ds: Dataset) -> pd.DataFrame:
    """One row per take: ``take_id, pair, activity_id, handovers, hand_over, take_back,
    repetitions`` (distinct annotated repetition numbers; 0 for a take without handovers).
    Raises ``NoHandoversError`` for a dataset without handovers."""
    ho = handovers_table(ds)
    tk = ds.takes()
    kinds = pd.crosstab(ho["take_id"], ho["kind"]).reindex(columns=list(_KINDS), fill_value=0)
    reps = ho.dropna(subset=["repetition"]).groupby("take_id")["repetition"].nunique()
    ids = tk["take_id"]
    hand_over = kinds["hand-over"].reindex(ids, fill_value=0).to_numpy()
    take_back = kinds["take-back"].reindex(ids, fill_value=0).to_numpy()
    total = ho["take_id"].value_counts().reindex(ids, fill_value=0).to_numpy()
    return pd.DataFrame({
        "take_id": ids.to_numpy(), "pair": tk["pair"].to_numpy(), "activity_id": tk["activity_id"].to_numpy(),
        "handovers": total.astype(int), "hand_over": hand_over.astype(int), "take_back": take_back.astype(int),
        "repetitions": reps.reindex(ids, fill_value=0).to_numpy().astype(int),
    })
