"""A report that says what it is: the config and the epochs against the paper's schedule on its
first lines, "not a reproduction" below that schedule, and labelled loss-curve axes."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import pandas as pd  # noqa: E402

from hands_data.models.config import preset, with_split_keys  # noqa: E402
from hands_data.models.paper import PAPER_EPOCHS, config_epochs, versus_paper  # noqa: E402
from hands_data.store.run_folder import (  # noqa: E402
    LOG_COLUMNS,
    ConfigSource,
    Metrics,
    MetricsRun,
    loss_figure,
    plot_losses,
    render_report,
    versus_paper_lines,
)

SMOKE = with_split_keys(preset("smoke"), window=25, rollout=10)
PAPER = with_split_keys(preset("paper"), window=25, rollout=10)
ALL = ("trajectory", "rot", "timing")


def _metrics(v) -> Metrics:
    run = MetricsRun(seed=0, split_name="main", split_sha256="0" * 64, test_participants=["P03"], tasks=[],
                     device="cpu")
    return Metrics(tool_version="x", run=run, progress={}, paper={}, versus_paper=v)


def test_the_paper_schedule_is_the_paper_preset() -> None:
    assert config_epochs(preset("paper")) == PAPER_EPOCHS
    assert PAPER_EPOCHS == {"svae": 140, "lc": 250, "rot": 250, "timing": 500}


def test_a_smoke_report_starts_with_smoke_and_not_a_reproduction() -> None:
    run = {"svae": SMOKE.svae.stage1.epochs, "lc": SMOKE.svae.stage2.epochs, "rot": SMOKE.rot.epochs,
           "timing": SMOKE.timing.epochs}
    v = versus_paper(SMOKE, ConfigSource(kind="preset", name="smoke"), ALL, run)
    assert not v.reproduction and v.below_schedule == ["svae", "lc", "rot", "timing"]
    assert "svae.hidden" in v.config_differs and "common.T" not in v.config_differs
    assert {m: (e.run, e.paper) for m, e in v.epochs.items()} == {m: (run[m], PAPER_EPOCHS[m]) for m in run}
    first = render_report(_metrics(v)).splitlines()[:5]
    assert first[0] == "# Reference models: evaluation"
    head = " ".join(first)
    assert "smoke (preset)" in head and "not a reproduction of the paper's" in head
    for model, n in (("SVAE", run["svae"]), ("LC", run["lc"]), ("ROT", run["rot"]), ("timing", run["timing"])):
        assert f"{model} {n}/" in head


def test_the_paper_config_at_its_whole_schedule_is_a_reproduction() -> None:
    src = ConfigSource(kind="preset", name="paper")
    full = versus_paper(PAPER, src, ALL, PAPER_EPOCHS)
    assert full.reproduction and full.below_schedule == [] and full.config_differs == []
    lines = versus_paper_lines(full)
    assert "paper (preset)" in lines[0] and "not a reproduction" not in " ".join(lines)
    # one model short of its schedule, or another window than the paper's: not a reproduction
    short = versus_paper(PAPER, src, ALL, {**PAPER_EPOCHS, "lc": PAPER_EPOCHS["lc"] - 1})
    assert short.below_schedule == ["lc"] and "not a reproduction" in versus_paper_lines(short)[1]
    other_t = versus_paper(with_split_keys(preset("paper"), window=5, rollout=10), src, ALL, PAPER_EPOCHS)
    assert other_t.config_differs == ["common.T"] and "not a reproduction" in versus_paper_lines(other_t)[1]
    # only the models of the tasks trained count; another task's keys are not this run's
    rot = versus_paper(SMOKE, ConfigSource(kind="file", name="c.json"), ("rot",), {"rot": 3})
    assert list(rot.epochs) == ["rot"] and not any(k.startswith(("svae.", "timing.")) for k in rot.config_differs)
    assert "c.json (config file)" in versus_paper_lines(rot)[0]


def test_a_run_of_an_earlier_version_says_it_was_not_recorded() -> None:
    first = render_report(_metrics(None)).splitlines()[2]
    assert "not recorded" in first


def _log() -> pd.DataFrame:
    rows = []
    for model, n in (("svae", 3), ("lc", 2), ("rot", 3), ("timing", 4)):
        for e in range(1, n + 1):
            rows.append({"task": model, "model": model, "stage": 1, "epoch": e, "lr": 1e-4, "beta": 0.1, "p": 1.0,
                         "loss": 1.0 / e, "rec": 0.5 / e if model != "timing" else None,
                         "kl": 0.1 / e if model != "timing" else None, "steps": 4, "seconds": 0.1})
    return pd.DataFrame(rows, columns=list(LOG_COLUMNS))


def test_every_loss_axis_is_labelled(tmp_path) -> None:
    pytest.importorskip("matplotlib", reason="matplotlib (the plots extra) is not installed")
    import matplotlib.pyplot as plt

    fig = loss_figure(_log())
    assert fig is not None
    try:
        axes = fig.get_axes()
        assert [ax.get_title() for ax in axes] == ["SVAE (stage 1)", "latent controller (stage 2)", "ROT CVAE",
                                                    "timing classifier"]
        for ax in axes:
            assert ax.get_xlabel() == "epoch"
            assert ax.get_ylabel().startswith("loss = ")
        ylabels = [ax.get_ylabel() for ax in axes]
        assert "KL" in ylabels[0] and "p_LC" in ylabels[1] and "cross-entropy" in ylabels[3]
        assert len(set(ylabels)) == len(ylabels)  # each says which loss it is
    finally:
        plt.close(fig)
    log = tmp_path / "log.csv"
    _log().to_csv(log, index=False)
    assert plot_losses(log, tmp_path / "loss.png")
    assert (tmp_path / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
