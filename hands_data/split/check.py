"""``check_split``: prove that no participant, take or window is on both sides of a split."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
import pandas as pd

from hands_data.errors import SplitError, SplitLeakageError

if TYPE_CHECKING:
    from hands_data.split.manifest import SplitManifest

__all__ = ["OpenedSplit", "check_split"]


@runtime_checkable
class OpenedSplit(Protocol):
    """What :func:`check_split` reads of an opened split: its folder, its ``split.json`` and
    each side's window and event tables. :class:`hands_data.split.reader.Split` is one; this
    module does not import the reader (the reader imports it)."""

    path: Path
    manifest: SplitManifest

    def windows(self, side: str) -> pd.DataFrame: ...

    def events(self, side: str) -> pd.DataFrame: ...

_PEOPLE = ("primary_participant", "robot_participant")


def _frame(x: pd.DataFrame | Sequence[str], what: str) -> pd.DataFrame:
    if isinstance(x, pd.DataFrame):
        if "take_id" not in x.columns:
            raise SplitError(f"the {what} side has no take_id column")
        return x
    return pd.DataFrame({"take_id": [str(t) for t in x]})


def _people(df: pd.DataFrame, takes: pd.DataFrame | None, what: str) -> set[str]:
    if all(c in df.columns for c in _PEOPLE):
        return {str(p) for c in _PEOPLE for p in df[c].dropna().unique()}
    if takes is None:
        raise SplitError(f"the {what} side has no participant columns ({', '.join(_PEOPLE)}); pass the "
                         "dataset's takes table to tell who is in each take")
    ids = set(df["take_id"].astype(str))
    known = takes[takes["take_id"].astype(str).isin(ids)]
    missing = sorted(ids - set(known["take_id"].astype(str)))
    if missing:
        raise SplitError(f"the {what} side names takes the takes table lacks: {missing[:5]}")
    return {str(p) for c in _PEOPLE for p in known[c].dropna().unique()}


def _leaks(train: dict[str, set], test: dict[str, set]) -> None:
    people = sorted(train["people"] & test["people"])
    takes = sorted(train["takes"] & test["takes"])
    windows = sorted(train["windows"] & test["windows"])
    if people or takes or windows:
        raise SplitLeakageError(people, takes=takes, windows=windows)


def _windows(df: pd.DataFrame) -> set[tuple[str, int]]:
    if "frame" not in df.columns:
        return set()
    return set(zip(df["take_id"].astype(str), df["frame"].astype(np.int64).tolist(), strict=True))


def check_split(
    train: OpenedSplit | pd.DataFrame | Sequence[str],
    test: pd.DataFrame | Sequence[str] | None = None,
    *,
    takes: pd.DataFrame | None = None,
) -> None:
    """Raise ``SplitLeakageError`` (with ``participants``, ``takes`` and ``windows``) when any
    participant, take or window is on both sides.

    Either an opened :class:`~hands_data.split.reader.Split` (any :class:`OpenedSplit`: its
    ``split.json`` lists, window tables and events are all checked, and every window must lie
    inside its take, else ``SplitError``), or two sides of your own: DataFrames with a
    ``take_id`` column (windows, events or takes; with ``frame``, windows are compared as
    ``(take_id, frame)``) or lists of take ids. Participants come from the
    ``primary_participant``/``robot_participant`` columns, else from ``takes`` (the dataset's takes table).
    """
    if not isinstance(train, pd.DataFrame) and isinstance(train, OpenedSplit):
        if test is not None:
            raise TypeError("check_split(split) checks both sides of an opened split; pass no test side")
        _check_opened(train)
        return
    if test is None:
        raise TypeError("check_split needs a test side (or an opened Split)")
    a, b = _frame(train, "train"), _frame(test, "test")
    sides = []
    for df, what in ((a, "train"), (b, "test")):
        sides.append({"people": _people(df, takes, what), "takes": set(df["take_id"].astype(str)),
                      "windows": _windows(df)})
    _leaks(*sides)


def _check_opened(sp: OpenedSplit) -> None:
    m = sp.manifest
    t = m.options.window
    sides: list[dict[str, set]] = []
    for side in ("train", "test"):
        s = m.side(side)
        w = sp.windows(side)
        ev = sp.events(side)
        listed = {x.take_id: x for x in s.takes}
        people = set(s.participants) | {p for x in s.takes for p in (x.primary_participant, x.robot_participant)}
        people |= _people(w, None, side) if len(w) else set()
        takes = set(listed) | set(w["take_id"].astype(str)) | set(ev["take_id"].astype(str))
        sides.append({"people": people, "takes": takes, "windows": _windows(w)})
        _check_inside(sp, side, w, listed, t, m.options.rollout)
    excluded = set(m.excluded.takes)
    both = sorted(excluded & (sides[0]["takes"] | sides[1]["takes"]))
    if both:
        raise SplitLeakageError([], takes=both)
    _leaks(*sides)


def _check_inside(sp: OpenedSplit, side: str, w: pd.DataFrame, listed: dict, window: int, rollout: int) -> None:
    if not len(w):
        return
    unknown = sorted(set(w["take_id"].astype(str)) - set(listed))
    if unknown:
        raise SplitError(f"{side} windows of takes not on the {side} side: {unknown[:5]}", path=sp.path)
    n = w["take_id"].map({k: v.n_frames for k, v in listed.items()}).to_numpy(dtype=np.int64)
    start = w["take_id"].map({k: v.row_start for k, v in listed.items()}).to_numpy(dtype=np.int64)
    f = w["frame"].to_numpy(dtype=np.int64)
    if not np.array_equal(w["row"].to_numpy(dtype=np.int64), start + f):
        raise SplitError(f"{side} windows whose row is not their take's row_start + frame", path=sp.path)
    # frames from t_o on that a window reads: t_o alone, or the future of every rollout step
    span = np.where(w["trajectory"].to_numpy(), window + rollout, 1)
    bad = (f - window + 1 < 0) | (f + span > n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SplitError(f"{side} window {w['take_id'].iloc[i]}@{f[i]} leaves its take of {n[i]} frames",
                         path=sp.path)
