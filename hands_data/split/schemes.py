"""Which takes go to train and test: participant-level schemes and leave-k-couples-out folds.

Everything here works on the takes table alone (``take_id``, ``pair``, ``primary_participant``,
``robot_participant``), so it is cheap and property-tested over many seeds. A *couple* is a
connected group of participants who recorded together (the connected components of the
"recorded a take together" graph); in 3HANDS every couple is two people who recorded in both
role orders. Holding out whole couples is what keeps a person off both sides.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
import pandas as pd

from hands_data.errors import SplitError, SplitLeakageError

__all__ = [
    "Scheme",
    "SideAssignment",
    "couples_of",
    "default_test_couples",
    "assign_sides",
    "fold_assignments",
]


class Scheme(StrEnum):
    """How the test side is chosen (see ``docs/split.md``)."""

    #: whole couples, both role orders, held out for test (reading (a) of the spec)
    couple = "couple"
    #: one pairing of each test couple in test, its reversed pairing used nowhere (reading (b))
    paper = "paper"
    #: the participants given by the caller are the test side
    explicit = "explicit"


@dataclass(frozen=True)
class SideAssignment:
    """Takes (sorted ids) on each side; ``excluded`` takes are used nowhere."""

    train: tuple[str, ...]
    test: tuple[str, ...]
    excluded: tuple[str, ...] = ()
    test_couples: tuple[tuple[str, ...], ...] = field(default=())


_COLS = ("take_id", "pair", "primary_participant", "robot_participant")


def _checked(takes: pd.DataFrame) -> pd.DataFrame:
    missing = [c for c in _COLS if c not in takes.columns]
    if missing:
        raise SplitError(f"the takes table lacks the columns {missing}")
    no_ids = takes.loc[takes["primary_participant"].isna() | takes["robot_participant"].isna(), "take_id"]
    if len(no_ids):
        raise SplitError(
            f"takes without participant ids cannot be split by participant: {', '.join(map(str, no_ids[:8]))}"
        )
    if takes["take_id"].duplicated().any():
        raise SplitError(f"duplicate take ids: {sorted(set(takes.loc[takes['take_id'].duplicated(), 'take_id']))[:8]}")
    return takes.sort_values("take_id", kind="stable").reset_index(drop=True)


def couples_of(takes: pd.DataFrame) -> list[tuple[str, ...]]:
    """Couples (sorted participant ids each, sorted list): connected components of the graph
    whose edges are the takes' (primary, robot) participants."""
    t = _checked(takes)
    parent: dict[str, str] = {}

    def find(a: str) -> str:
        parent.setdefault(a, a)
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in zip(t["primary_participant"], t["robot_participant"], strict=True):
        ra, rb = find(str(a)), find(str(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[str, list[str]] = {}
    for p in list(parent):
        groups.setdefault(find(p), []).append(p)
    return sorted(tuple(sorted(g)) for g in groups.values())


def _takes_of(t: pd.DataFrame, participants: set[str]) -> np.ndarray:
    return (t["primary_participant"].isin(participants) | t["robot_participant"].isin(participants)).to_numpy()


def _pairings(t: pd.DataFrame, couple: Sequence[str]) -> list[str]:
    sel = _takes_of(t, set(couple))
    return sorted(set(t.loc[sel, "pair"]))


def _assignment(t: pd.DataFrame, test_mask: np.ndarray, excl_mask: np.ndarray,
                test_couples: Sequence[Sequence[str]]) -> SideAssignment:
    ids = t["take_id"].to_numpy()
    train_mask = ~test_mask & ~excl_mask
    return SideAssignment(
        train=tuple(ids[train_mask]), test=tuple(ids[test_mask & ~excl_mask]),
        excluded=tuple(ids[excl_mask]), test_couples=tuple(tuple(c) for c in test_couples),
    )


def _couple_split(t: pd.DataFrame, test_couples: Sequence[Sequence[str]], scheme: Scheme,
                  rng: np.random.Generator) -> SideAssignment:
    people = {p for c in test_couples for p in c}
    test_mask = _takes_of(t, people)
    excl_mask = np.zeros(len(t), dtype=bool)
    if scheme is Scheme.paper:
        # one pairing of each test couple is the test side; the couple's other takes (its
        # reversed pairing) are used nowhere
        for c in test_couples:
            pairs = _pairings(t, c)
            keep = pairs[int(rng.integers(len(pairs)))]
            sel = _takes_of(t, set(c))
            excl_mask |= sel & (t["pair"] != keep).to_numpy()
    return _assignment(t, test_mask, excl_mask, test_couples)


def _check_scheme(scheme: str | Scheme) -> Scheme:
    try:
        return Scheme(scheme)
    except ValueError:
        raise SplitError(f"unknown scheme {scheme!r}; schemes: {', '.join(s.value for s in Scheme)}") from None


def default_test_couples(n_couples: int) -> int:
    """The test couples of a split that names none: about a sixth of the couples (rounded half
    up), at least one, and fewer than the training side keeps (``(n - 1) // 2`` at most), so a
    small study never tests on more couples than it trains on: 1 of 2-8 couples, 2 of 9-14,
    3 of 15-20."""
    return max(1, min(int(n_couples / 6 + 0.5), (n_couples - 1) // 2))


def assign_sides(
    takes: pd.DataFrame,
    scheme: str | Scheme = Scheme.couple,
    *,
    seed: int = 0,
    test_couples: int | None = None,
    test_participants: Sequence[str] | None = None,
) -> SideAssignment:
    """Assign every take to train, test or nowhere.

    ``couple``: ``test_couples`` couples drawn with ``seed`` are the test side, all their takes
    (``None``: :func:`default_test_couples` of the couples the takes hold).
    ``paper``: the same couples, but only one pairing (role order, drawn with ``seed``) of each
    is in test and the others are excluded. ``explicit``: ``test_participants`` are the test
    side; a take of a test and a non-test participant raises ``SplitLeakageError`` (such a
    list splits a couple). Raises ``SplitError`` for too few couples or unknown participants.
    """
    scheme = _check_scheme(scheme)
    t = _checked(takes)
    couples = couples_of(t)
    rng = np.random.default_rng(seed)
    if scheme is Scheme.explicit:
        if not test_participants:
            raise SplitError("the explicit scheme needs the test participants")
        known = sorted({p for c in couples for p in c})
        unknown = sorted(set(test_participants) - set(known))
        if unknown:
            raise SplitError(f"unknown participants {unknown}; the dataset has {known}")
        test = set(test_participants)
        split = [c for c in couples if set(c) & test and not set(c) <= test]
        if split:
            leak = sorted({p for c in split for p in c})
            raise SplitLeakageError(leak, takes=[
                str(x) for x in t.loc[_takes_of(t, test) & ~(
                    t["primary_participant"].isin(test) & t["robot_participant"].isin(test)
                ).to_numpy(), "take_id"]
            ], suggested_test=sorted(test | set(leak)))
        chosen = [c for c in couples if set(c) <= test]
        if len(chosen) == len(couples):
            raise SplitError("every participant is in the test list; nothing is left to train on")
        return _couple_split(t, chosen, Scheme.couple, rng)
    if test_participants:
        raise SplitError(f"test participants are given only with the explicit scheme, not {scheme.value}")
    if test_couples is None:
        test_couples = default_test_couples(len(couples))
    if test_couples < 1:
        raise SplitError(f"the {scheme.value} scheme needs at least 1 test couple, got {test_couples}")
    if test_couples >= len(couples):
        raise SplitError(
            f"the {scheme.value} scheme with {test_couples} test couple(s) needs at least "
            f"{test_couples + 1} couples; the takes have {len(couples)}: "
            + ", ".join("+".join(c) for c in couples)
        )
    pick = sorted(rng.choice(len(couples), size=test_couples, replace=False).tolist())
    return _couple_split(t, [couples[i] for i in pick], scheme, rng)


def fold_assignments(
    takes: pd.DataFrame, scheme: str | Scheme = Scheme.couple, *, folds: int, seed: int = 0,
) -> list[SideAssignment]:
    """Leave-k-couples-out cross-validation: the couples, shuffled with ``seed``, are cut into
    ``folds`` groups of nearly equal size (``numpy.array_split``); fold ``i`` holds group ``i``
    out (every couple is in test exactly once). ``scheme`` ``couple`` or ``paper`` (per fold,
    one pairing per test couple, the rest excluded). Raises ``SplitError`` when ``folds`` is not
    in ``2..couples``.
    """
    scheme = _check_scheme(scheme)
    if scheme is Scheme.explicit:
        raise SplitError("folds are drawn from couples; they cannot be combined with the explicit scheme")
    t = _checked(takes)
    couples = couples_of(t)
    if not 2 <= folds <= len(couples):
        raise SplitError(
            f"folds must be 2..{len(couples)} (at least one couple per fold; the takes have "
            f"{len(couples)} couples), got {folds}"
        )
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(couples))
    out = []
    for group in np.array_split(order, folds):
        chosen = [couples[i] for i in sorted(group.tolist())]
        out.append(_couple_split(t, chosen, scheme, rng))
    return out
