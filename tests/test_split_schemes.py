"""Split schemes and folds on takes tables alone: leak-freedom over many seeds (hypothesis),
refusals, and ``check_split`` on sides of one's own."""

from __future__ import annotations

import pickle

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hands_data.errors import SplitError, SplitLeakageError
from hands_data.split import assign_sides, check_split, couples_of, fold_assignments


def takes_table(n_couples: int, activities: int = 2, one_order: frozenset[int] = frozenset()) -> pd.DataFrame:
    """Couples (P01, P02), (P03, P04) ... recorded in both role orders, except the couples in
    ``one_order`` (only primary-robot)."""
    rows = []
    for c in range(n_couples):
        a, b = f"P{2 * c + 1:02d}", f"P{2 * c + 2:02d}"
        orders = [(a, b)] if c in one_order else [(a, b), (b, a)]
        for p, r in orders:
            for k in range(activities):
                rows.append({"take_id": f"{p}-{r}_act{k}", "pair": f"{p}-{r}",
                             "primary_participant": p, "robot_participant": r})
    return pd.DataFrame(rows)


def people(t: pd.DataFrame, ids) -> set[str]:
    sel = t[t["take_id"].isin(list(ids))]
    return set(sel["primary_participant"]) | set(sel["robot_participant"])


def assert_partition(t: pd.DataFrame, a) -> None:
    train, test, excl = set(a.train), set(a.test), set(a.excluded)
    assert not (train & test) and not (train & excl) and not (test & excl)
    assert train | test | excl == set(t["take_id"])
    assert train and test
    # no person on two sides, counting the excluded takes as a side of their own
    assert not (people(t, train) & people(t, test))
    assert not (people(t, train) & people(t, excl))


scenarios = st.tuples(
    st.integers(3, 9), st.integers(1, 3), st.integers(0, 2**32 - 1), st.data(),
)


@settings(max_examples=150, deadline=None)
@given(scenarios)
def test_couple_scheme_never_leaks(sc) -> None:
    n, acts, seed, data = sc
    one = frozenset(data.draw(st.sets(st.integers(0, n - 1), max_size=n // 2)))
    k = data.draw(st.integers(1, n - 1))
    t = takes_table(n, acts, one)
    a = assign_sides(t, "couple", seed=seed, test_couples=k)
    assert_partition(t, a)
    assert not a.excluded
    # whole couples: every take of a test participant is a test take
    test_people = people(t, a.test)
    assert set(t.loc[t["primary_participant"].isin(test_people), "take_id"]) <= set(a.test)
    assert len(test_people) == 2 * k


@settings(max_examples=150, deadline=None)
@given(scenarios)
def test_paper_scheme_never_leaks(sc) -> None:
    n, acts, seed, data = sc
    k = data.draw(st.integers(1, n - 1))
    t = takes_table(n, acts)
    a = assign_sides(t, "paper", seed=seed, test_couples=k)
    assert_partition(t, a)
    test_pairs = set(t.loc[t["take_id"].isin(a.test), "pair"])
    excl_pairs = set(t.loc[t["take_id"].isin(a.excluded), "pair"])
    assert len(test_pairs) == k  # one pairing per test couple...
    couples = {frozenset(p.split("-")) for p in test_pairs}
    assert len(couples) == k  # ... of k different couples
    # ... and their reversed pairings are used nowhere
    assert excl_pairs == {"-".join(reversed(p.split("-"))) for p in test_pairs}


@settings(max_examples=100, deadline=None)
@given(st.integers(3, 9), st.integers(0, 2**32 - 1), st.data(), st.sampled_from(["couple", "paper"]))
def test_folds_hold_every_couple_out_once(n, seed, data, scheme) -> None:
    k = data.draw(st.integers(2, n))
    t = takes_table(n)
    folds = fold_assignments(t, scheme, folds=k, seed=seed)
    assert len(folds) == k
    held = []
    for a in folds:
        assert_partition(t, a)
        held += [frozenset(c) for c in a.test_couples]
    assert sorted(held, key=sorted) == sorted({frozenset(c) for c in couples_of(t)}, key=sorted)
    sizes = [len(a.test_couples) for a in folds]
    assert max(sizes) - min(sizes) <= 1


@settings(max_examples=150, deadline=None)
@given(st.integers(3, 8), st.data())
def test_explicit_list_is_refused_iff_it_splits_a_couple(n, data) -> None:
    t = takes_table(n)
    everyone = sorted(set(t["primary_participant"]))
    chosen = data.draw(st.sets(st.sampled_from(everyone), min_size=1, max_size=len(everyone) - 1))
    couples = [{f"P{2 * c + 1:02d}", f"P{2 * c + 2:02d}"} for c in range(n)]
    splits_one = any(c & chosen and not c <= chosen for c in couples)
    if splits_one:
        with pytest.raises(SplitLeakageError) as e:
            assign_sides(t, "explicit", test_participants=sorted(chosen))
        leaked = set(e.value.participants)
        assert leaked == {p for c in couples if c & chosen and not c <= chosen for p in c}
        assert e.value.takes
    else:
        a = assign_sides(t, "explicit", test_participants=sorted(chosen))
        assert_partition(t, a)
        assert people(t, a.test) == chosen


def test_same_seed_same_sides_other_seeds_differ() -> None:
    t = takes_table(6)
    a = assign_sides(t, "couple", seed=3)
    assert assign_sides(t, "couple", seed=3) == a
    assert len({assign_sides(t, "couple", seed=s).test for s in range(20)}) > 3


def test_couples_are_connected_groups() -> None:
    t = takes_table(3)
    extra = pd.DataFrame([{"take_id": "P01-P03_x", "pair": "P01-P03", "primary_participant": "P01",
                           "robot_participant": "P03"}])
    assert couples_of(t) == [("P01", "P02"), ("P03", "P04"), ("P05", "P06")]
    # P01 also recorded with P03: the two couples are one group, held out together
    assert couples_of(pd.concat([t, extra])) == [("P01", "P02", "P03", "P04"), ("P05", "P06")]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"scheme": "couple", "test_couples": 3}, r"needs at least 4 couples; the takes have 3"),
    ({"scheme": "paper", "test_couples": 0}, r"needs at least 1 test couple, got 0"),
    ({"scheme": "explicit", "test_participants": ["P01", "P02", "P99"]}, r"unknown participants \['P99'\]"),
    ({"scheme": "explicit", "test_participants": ["P01", "P02", "P03", "P04", "P05", "P06"]},
     "nothing is left to train on"),
    ({"scheme": "explicit"}, "needs the test participants"),
    ({"scheme": "couple", "test_participants": ["P01", "P02"]}, "only with the explicit scheme"),
    ({"scheme": "random"}, "unknown scheme 'random'"),
])
def test_bad_requests_are_split_errors(kwargs, match) -> None:
    with pytest.raises(SplitError, match=match):
        assign_sides(takes_table(3), **kwargs)


def test_bad_folds() -> None:
    t = takes_table(3)
    with pytest.raises(SplitError, match=r"folds must be 2\.\.3 .* got 4"):
        fold_assignments(t, folds=4)
    with pytest.raises(SplitError, match="cannot be combined with the explicit scheme"):
        fold_assignments(t, "explicit", folds=2)


def test_takes_without_participants_are_refused() -> None:
    t = takes_table(3)
    t.loc[0, "robot_participant"] = None
    with pytest.raises(SplitError, match="without participant ids.*P01-P02_act0"):
        assign_sides(t)


def test_check_split_on_own_sides() -> None:
    t = takes_table(3)
    a = assign_sides(t, seed=1)
    check_split(list(a.train), list(a.test), takes=t)  # leak-free: no error
    # a take on both sides
    with pytest.raises(SplitLeakageError) as e:
        check_split(list(a.train), [*a.test, a.train[0]], takes=t)
    assert a.train[0] in e.value.takes and e.value.participants
    # a person on both sides through different takes
    tr = t[t["take_id"].isin(a.train)]
    te = t[t["take_id"].isin(a.test)].copy()
    te.loc[te.index[0], "robot_participant"] = tr["primary_participant"].iloc[0]
    with pytest.raises(SplitLeakageError) as e:
        check_split(tr, te)
    assert e.value.participants == (tr["primary_participant"].iloc[0],)
    assert not e.value.takes
    # a window (take, frame) on both sides
    w = pd.DataFrame({"take_id": ["x", "x"], "frame": [3, 4], "primary_participant": ["A", "A"],
                      "robot_participant": ["B", "B"]})
    with pytest.raises(SplitLeakageError, match=r"1 windows \(x@4\)") as e:
        check_split(w.iloc[:2], w.iloc[1:])
    assert e.value.windows == (("x", 4),)
    with pytest.raises(SplitError, match="pass the dataset's takes table"):
        check_split(["a"], ["b"])


def test_leakage_error_pickles_with_its_data() -> None:
    e = SplitLeakageError(["P01"], takes=["t1"], windows=[("t1", 5)])
    back = pickle.loads(pickle.dumps(e))
    assert (back.participants, back.takes, back.windows, str(back)) == (e.participants, e.takes, e.windows, str(e))
