"""`hands-data stats`: the paper's dataset analyses and a mocap quality check."""

from __future__ import annotations

from pathlib import Path

import typer
from rich import box
from rich.console import Console, JustifyMethod
from rich.markup import escape
from rich.measure import Measurement
from rich.table import Table

from .app import Bar, app, console, handle_errors


def _num(v: object, fmt: str) -> str:
    return "" if v is None or v != v else format(v, fmt)


@app.command("stats")
@handle_errors
def stats_command(
    dataset: Path = typer.Argument(..., metavar="DATASET", help="A converted dataset folder."),
    report: Path | None = typer.Option(
        None, "--out", "-o", "--report", metavar="FOLDER",
        help="Write report.md, report.html, stats.json and figures/ here (--report: the same option)."),
    no_figures: bool = typer.Option(False, "--no-figures", help="Draw no figures (drawn with the plots extra)."),
    force: bool = typer.Option(
        False, "--force", help="Replace a report that stats wrote in --out (never another folder)."),
) -> None:
    """Counts, durations, regions of transfer, palm coverage, sync and mocap quality, beside
    the paper's published figures. The dataset is read under its shared lock (a running
    convert is named, and none can start meanwhile); the report records its dataset.json
    sha256. A dataset without handover annotations gets the counts, the sync and the mocap
    quality check; the report marks the handover sections absent."""
    from hands_data.stats.analysis import analyse
    from hands_data.stats.figures import PLOTS_HINT, matplotlib_available
    from hands_data.stats.report import SECTION_TITLES, check_report_folder, write_report

    figures = not no_figures
    if report is not None:
        check_report_folder(report, force=force)  # before the analysis, not after it
    with Bar("stats") as bar:
        result = analyse(dataset, progress=lambda done, total: bar.update(completed=done, total=total))
    stdout = Console()
    if "comparison" in result.absent:
        stdout.print(f"{result.n_takes} take{'' if result.n_takes == 1 else 's'}, 0 handovers", highlight=False)
    else:
        _print_comparison(stdout, result)
    by_reason: dict[str, list[str]] = {}
    for section, why in result.absent.items():
        by_reason.setdefault(why, []).append(SECTION_TITLES[section])
    for why, titles in by_reason.items():
        listed = ", ".join(titles[:-1]) + " and " + titles[-1] if len(titles) > 1 else titles[0]
        stdout.print(f"absent: {escape(listed)}: {escape(why)}", soft_wrap=True, highlight=False)
    q = result.quality
    verdicts = result.sync["verdict"].fillna(result.sync["status"]).value_counts()
    stdout.print("sync: " + ", ".join(f"{v} {k}" for k, v in verdicts.items()))
    n_flagged = q.findings["take_id"].nunique()
    stdout.print(f"mocap quality: {len(q.findings)} findings in {n_flagged} of {result.n_takes} takes"
                 + (" (see the report)" if n_flagged and report is not None else ""))
    for take, lines in list(_by_take(q.findings).items())[:10]:
        stdout.print(f"  [bold]{escape(take)}[/]: {escape(lines[0])}"
                     + (f" (+{len(lines) - 1})" if len(lines) > 1 else ""),
                     soft_wrap=True, highlight=False)
    if report is None:
        return
    draw = figures and matplotlib_available()
    # figures=None: drawn when matplotlib is there; else the report says how to get them
    files = write_report(result, report, figures=None if figures else False, force=force)
    # each file as it is named inside the report folder (figures/durations.png)
    names = [p.relative_to(files.folder).as_posix() for p in files.paths]
    console.print(f"report -> {escape(str(report))}: {', '.join(escape(n) for n in names)}",
                  soft_wrap=True, highlight=False)
    if figures and not draw:
        console.print(f"[yellow]no figures[/]: {escape(PLOTS_HINT)}", highlight=False)


def _print_comparison(stdout: Console, result) -> None:  # a StatsResult, imported lazily
    cmp = result.comparison
    table = Table(title=f"{result.n_takes} takes; the paper's column is its published figures",
                  box=box.SIMPLE_HEAD)
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("quantity", "left"), ("this dataset", "right"), ("paper (published)", "right"), ("unit", "left"))
    for col, just in columns:
        table.add_column(col, justify=just, no_wrap=True)
    for r in cmp.itertuples(index=False):
        fmt = ".0f" if r.unit == "" and r.quantity != "share of transfers on the right" else ".3f"
        table.add_row(r.quantity, _num(r.ours, fmt), _num(r.paper, fmt), r.unit)
    # never narrower than the table (a pipe is 80 columns): numbers are cut otherwise
    need = Measurement.get(stdout, stdout.options.update(width=10_000), table).maximum
    stdout.width = max(stdout.width, need)
    stdout.print(table)


def _by_take(findings) -> dict[str, list[str]]:  # a DataFrame, imported lazily
    from hands_data.stats.quality import findings_by_take

    return findings_by_take(findings)
