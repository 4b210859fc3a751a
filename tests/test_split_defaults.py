"""The split a small study wants: the default number of test couples scales with the dataset
(about a sixth, at least one, never as many as training keeps), and a split whose test side
outweighs its training side, or whose sides lack an activity the other has, says so."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from hands_data.cli.main import app
from hands_data.split import assign_sides, make_split
from hands_data.split.make import balance_warnings
from hands_data.split.manifest import SplitSide
from hands_data.split.schemes import SideAssignment, default_test_couples

from .conftest import SMALL_SESSION


def _takes(n_couples: int, activities: int = 2) -> pd.DataFrame:
    rows = []
    for c in range(n_couples):
        a, b = f"P{2 * c + 1:02d}", f"P{2 * c + 2:02d}"
        for p, r in ((a, b), (b, a)):
            for k in range(activities):
                rows.append({"take_id": f"{p}-{r}_act{k}", "pair": f"{p}-{r}", "activity_id": f"act{k}",
                             "primary_participant": p, "robot_participant": r})
    return pd.DataFrame(rows)


def _test_couples(t: pd.DataFrame, a: SideAssignment) -> int:
    return len(set(t.loc[t["take_id"].isin(a.test), "primary_participant"])) // 2


@pytest.mark.parametrize(("n", "k"), [(2, 1), (3, 1), (6, 1), (8, 1), (9, 2), (12, 2), (14, 2), (15, 3), (20, 3)])
def test_the_default_is_about_a_sixth_of_the_couples(n: int, k: int) -> None:
    assert default_test_couples(n) == k
    t = _takes(n)
    a = assign_sides(t, "couple", seed=3)
    assert _test_couples(t, a) == k
    if n >= 3:
        assert k < n - k  # the test side never holds as many couples as training


def test_three_and_twelve_couples_by_default() -> None:
    for n, k in ((3, 1), (12, 2)):
        t = _takes(n)
        for seed in range(5):
            a = assign_sides(t, seed=seed)
            assert _test_couples(t, a) == k and len(a.test) < len(a.train)
    assert _test_couples(_takes(12), assign_sides(_takes(12), test_couples=4)) == 4  # asked for: as asked


def _side(windows: dict[str, int]) -> SplitSide:
    return SplitSide(participants=[], couples=[], pairings=[], takes=[], n_frames=0, windows=windows, events=0)


def test_the_warnings_name_the_task_and_the_activity() -> None:
    t = _takes(3, activities=3)
    t = t[~((t["primary_participant"].isin(["P05", "P06"])) & (t["activity_id"] == "act2"))]
    assign = SideAssignment(train=tuple(t.loc[~t["primary_participant"].isin(["P05", "P06"]), "take_id"]),
                            test=tuple(t.loc[t["primary_participant"].isin(["P05", "P06"]), "take_id"]))
    sides = {"train": _side({"trajectory": 100, "rot": 10}), "test": _side({"trajectory": 40, "rot": 12})}
    got = balance_warnings(sides, t, assign)
    assert got == ["warning: more rot windows in test than in train (12 against 10); hold out fewer couples",
                   "warning: test has no take of act2, which train has"]
    even = {"train": _side({"trajectory": 100}), "test": _side({"trajectory": 100})}
    full = SideAssignment(train=assign.train, test=tuple(t.loc[t["primary_participant"].isin(["P01"]), "take_id"]))
    assert balance_warnings(even, t, full) == []


def test_a_split_records_its_warnings_and_the_cli_prints_them(synthetic, tmp_path) -> None:
    ds = synthetic.dataset_copy(tmp_path / "ds", SMALL_SESSION)  # 2 couples: 1 held out by default
    made = make_split(ds, "auto", window=5, rollout=3, stride=3)
    m = made.manifests[0]
    assert m.options.test_couples == 1 and len(m.test.couples) == 1
    doc = json.loads((made.path / "split.json").read_text())
    assert doc["options"]["test_couples"] == 1
    heavier = [t for t in m.train.windows if m.test.windows[t] > m.train.windows[t]]
    warned = [n for n in m.notes if n.startswith("warning: more ")]
    assert [n.split()[2] for n in warned] == heavier  # warned exactly for the tasks where test outweighs train
    r = CliRunner().invoke(app, ["split", str(ds), "--name", "cli", "--window", "5", "--rollout", "3",
                                 "--stride", "3", "--test-couples", "1"])
    assert r.exit_code == 0, r.output
    assert r.output.count("warning:") == len(warned)
