"""A refused split says the fix: an explicit test list that splits a couple names the list
that holds those couples out whole, and that list is accepted."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from hands_data.cli.main import app
from hands_data.errors import SplitLeakageError
from hands_data.split import assign_sides

from .conftest import SMALL_SESSION


def _takes(n_couples: int) -> pd.DataFrame:
    rows = []
    for c in range(n_couples):
        a, b = f"P{2 * c + 1:02d}", f"P{2 * c + 2:02d}"
        for p, r in ((a, b), (b, a)):
            rows.append({"take_id": f"{p}-{r}_act0", "pair": f"{p}-{r}",
                         "primary_participant": p, "robot_participant": r})
    return pd.DataFrame(rows)


@pytest.mark.parametrize(("asked", "whole"), [
    (["P01"], ("P01", "P02")),
    (["P02", "P05"], ("P01", "P02", "P05", "P06")),
    (["P03", "P04", "P06"], ("P03", "P04", "P05", "P06")),
])
def test_the_leak_names_the_whole_couples_and_that_list_works(asked: list[str], whole: tuple[str, ...]) -> None:
    t = _takes(4)
    with pytest.raises(SplitLeakageError) as e:
        assign_sides(t, "explicit", test_participants=asked)
    assert e.value.suggested_test == whole
    assert "a couple goes to one side whole" in str(e.value) and ",".join(whole) in str(e.value)
    a = assign_sides(t, "explicit", test_participants=list(e.value.suggested_test))
    test_people = set(t.loc[t["take_id"].isin(a.test), "primary_participant"])
    assert test_people == set(whole)


def test_a_leak_found_in_a_made_split_suggests_no_list() -> None:
    e = SplitLeakageError(["P01"], takes=["P01-P02_act0"])
    assert e.suggested_test == () and "whole" not in str(e)


def test_the_cli_gives_the_test_flag_that_works(synthetic, tmp_path) -> None:
    ds = synthetic.dataset_copy(tmp_path / "ds", SMALL_SESSION)
    r = CliRunner().invoke(app, ["split", str(ds), "--name", "x", "--scheme", "explicit", "--test", "P01"])
    assert r.exit_code == 2, r.output
    line = " ".join(r.output.split())
    assert "participants P01, P02" in line and "(--test P01,P02 holds out those couples whole)" in line
    r = CliRunner().invoke(app, ["split", str(ds), "--name", "x", "--scheme", "explicit", "--test", "P01,P02"])
    assert r.exit_code == 0, r.output
