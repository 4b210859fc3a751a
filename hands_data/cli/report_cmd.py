"""`hands-data sync-report`: every take's audio-motion sync quality, worst first."""

from __future__ import annotations

from pathlib import Path

import typer
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.measure import Measurement
from rich.table import Table

from hands_data.atomic import atomic_write_text
from hands_data.errors import OutputExistsError

from .app import app, handle_errors, plural

_STYLE = {"failed": "bold red", "no-audio": "yellow", "poor": "red", "offset-only": "yellow",
          "fair": "yellow", "good": "green"}


@app.command("sync-report")
@handle_errors
def sync_report_command(
    dataset: Path = typer.Argument(..., metavar="DATASET", help="A converted dataset folder."),
    csv: Path | None = typer.Option(None, "--csv", metavar="FILE", help="Also write the table as CSV."),
    limit: int = typer.Option(0, "--limit", metavar="N", help="Show only the worst N takes (0: all)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --csv file."),
) -> None:
    """List every take's sync: status, verdict, offset, drift, residual; worst first."""
    from hands_data.stats.sync_report import sync_report
    from hands_data.store.dataset import open_dataset

    df = sync_report(open_dataset(dataset))
    if csv is not None:
        if csv.exists() and not force:
            raise OutputExistsError(f"{csv}: exists; replacing it was not asked for", path=csv,
                                    remedy="force")
        atomic_write_text(csv, df.to_csv(index=False))
    shown = df.head(limit) if limit else df
    console = Console()
    # numbers are never cut: the columns do not wrap, and the reasons (long) follow the table
    table = Table(title=f"audio-motion sync, {plural(len(df), 'take')} (worst first)",
                  box=box.SIMPLE_HEAD)
    for col in ("take", "status", "verdict", "offset s", "drift ppm", "resid ms", "claps"):
        table.add_column(col, no_wrap=True, overflow="fold",
                         justify="left" if col in ("take", "status", "verdict") else "right")

    def num(v: object, fmt: str) -> str:
        return "" if v is None or v != v else format(v, fmt)

    def text(v: object) -> str:  # a missing value is None or NaN (a column of mixed takes)
        return v if isinstance(v, str) else ""

    def styled(word: str) -> str:
        style = _STYLE.get(word)
        return f"[{style}]{escape(word)}[/]" if style and word else escape(word)

    reasons = []
    for r in shown.itertuples(index=False):
        verdict, status = text(r.verdict), text(r.status)
        table.add_row(
            escape(r.take_id), styled(status) if not verdict else escape(status), styled(verdict),
            num(r.offset_s, ".4f"), num(r.drift_ppm, ".1f"), num(r.max_residual_ms, ".2f"),
            str(r.n_claps),
        )
        if text(r.reason):
            reasons.append(f"[bold]{escape(r.take_id)}[/]: {escape(r.reason)}")
    # never narrower than the table (a pipe is 80 columns): numbers are cut otherwise
    need = Measurement.get(console, console.options.update(width=10_000), table).maximum
    console.width = max(console.width, need)
    console.print(table)
    for line in reasons:
        console.print(line, soft_wrap=True)
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    console.print(", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
