"""`hands-data convert` and `hands-data merge`."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.markup import escape

from hands_data.domain.conventions import CLAP_WINDOW_S

from .app import EXIT_PARTIAL, Bar, app, console, handle_errors, plural, print_lines, remedy_hint

if TYPE_CHECKING:
    from hands_data.pipeline.conversion import ConvertReport


def _parse_shard(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise typer.BadParameter(f"expected i/n such as 0/4, got {text!r}", param_hint="'--shard'") from None
    if not (n >= 1 and 0 <= i < n):
        raise typer.BadParameter(f"expected 0 <= i < n, got {text!r}", param_hint="'--shard'")
    return i, n


def _print_outcome(report: ConvertReport, out: Path, seconds: float) -> None:
    """The notes of the takes this run converted, the summary line, then the failed takes."""
    m = report.manifest
    if report.took_over:
        h = report.took_over
        console.print(f"took over the lock of a writer that is gone (pid {h.get('pid')} on "
                      f"{escape(str(h.get('host')))}, since {h.get('started')})", highlight=False)
    if report.resumed or report.temporaries_removed:
        console.print(f"resumed a killed run: {plural(len(report.resumed), 'take')} it had finished "
                      f"kept, {plural(report.temporaries_removed, 'unfinished file')} removed",
                      highlight=False)
    done = set(report.converted)
    takes = [e.take for e in m.takes if e.take.take_id in done] if m else []
    n_noted = print_lines("note", "yellow", [(t.take_id, n) for t in takes for n in t.notes],
                          more="the notes column of takes.parquet")
    unsynced = [(t.take_id, t.sync_error or "") for t in takes if t.sync_status == "failed"]
    print_lines("not synchronised", "yellow", unsynced, more=f"hands-data sync-report {out}")
    noted = sum(1 for t in takes if t.notes)
    extra = []
    if report.mcap_added:
        extra.append(f"{plural(len(report.mcap_added), 'MCAP file')} added")
    if n_noted:
        extra.append(f"notes recorded for {plural(noted, 'take')} (takes.parquet, dataset.json)")
    if unsynced:
        extra.append(f"{plural(len(unsynced), 'take')} not synchronised")
    frames = plural(m.counts["frames"] if m else 0, "actor-frame")
    console.print(
        f"{len(report.converted)} converted, {len(report.skipped)} unchanged, "
        f"{len(report.failed)} failed in {seconds:.1f} s -> {escape(str(out))} ({frames})"
        + "".join(f"; {escape(x)}" for x in extra), highlight=False, soft_wrap=True,
    )
    if report.unchanged_by_stat:
        console.print(f"{len(report.unchanged_by_stat)} unchanged by size and mtime, not hashed "
                      f"(--verify hashes them)", highlight=False)
    for f in report.failed:
        hint = remedy_hint(f.remedy)
        error = f"{f.error} ({hint})" if hint else f.error
        kept = " (its earlier outputs are kept)" if f.previous_kept else ""
        console.print(f"[red]failed[/] {escape(f.take_id)}: {escape(error)}{kept}", highlight=False,
                      soft_wrap=True)


@app.command("convert")
@handle_errors
def convert_command(
    src: Path = typer.Argument(
        ..., metavar="SRC", help="Export folder (documented layout or index file) or one BVH/FBX file."
    ),
    out: Path = typer.Option(..., "--out", "-o", metavar="DATASET", help="Dataset folder to write."),
    workers: int = typer.Option(0, "--workers", "-j", metavar="N", help="Worker processes (0: all cores)."),
    unit: str = typer.Option("auto", "--unit", metavar="UNIT", help="Length unit of the sources: auto, m, cm or mm."),
    lenient: bool = typer.Option(
        False, "--lenient", help="Accept recoverable problems (each recorded in the take's notes)."
    ),
    mcap: bool = typer.Option(False, "--mcap", help="Also write mcap/<take>.mcap for Foxglove (over a converted "
                                                    "dataset: adds them to unchanged takes)."),
    clap_window: float = typer.Option(
        CLAP_WINDOW_S, "--clap-window", min=0, metavar="SECONDS",
        help="Seconds at each end of the audio searched for claps (0: the whole track).",
    ),
    shard: str | None = typer.Option(
        None, "--shard", metavar="I/N", help="Convert only shard i of n, for cluster array jobs."
    ),
    force: bool = typer.Option(False, "--force", help="Write into a non-empty folder or replace another dataset."),
    verify: bool = typer.Option(
        False, "--verify", help="Hash every source and earlier output again, trusting no size and mtime."
    ),
) -> None:
    """Convert Captury exports into typed Parquet (+ manifest, skeletons, dataset card).

    A re-run converts only takes whose sources changed; a source with the size and mtime
    recorded when it was last hashed (OUT/.hands-data/stat-cache.json) is not hashed again
    (--verify hashes everything). A run that was killed resumes: run the same command again."""
    from hands_data.pipeline.conversion import convert

    if unit not in ("auto", "m", "cm", "mm"):
        raise typer.BadParameter(f"unit must be auto, m, cm or mm, got {unit!r}", param_hint="'--unit'")
    shard_ = _parse_shard(shard)
    t0 = time.perf_counter()
    with Bar("convert") as bar:

        def on_discovered(n: int) -> None:
            bar.update(total=n)

        def on_progress(status: str, take_id: str) -> None:
            bar.update(advance=1, description=f"{status} {take_id}")

        report = convert(
            src, out, workers=workers or None, unit=unit, lenient=lenient, mcap=mcap,  # type: ignore[arg-type]  # unit: a str, checked against the Literal above
            clap_window_s=clap_window or None,
            shard=shard_, force=force, verify=verify, progress=on_progress,
            on_discovered=on_discovered,
        )
    _print_outcome(report, out, time.perf_counter() - t0)
    if not report.ok:
        raise typer.Exit(EXIT_PARTIAL)


@app.command("merge")
@handle_errors
def merge_command(
    shards: list[Path] = typer.Argument(..., metavar="SHARD", help="Dataset folders written with --shard i/n."),
    out: Path = typer.Option(..., "--out", "-o", metavar="DATASET", help="Merged dataset folder."),
    force: bool = typer.Option(False, "--force", help="Merge into a non-empty folder."),
) -> None:
    """Merge sharded conversions into one dataset (equal to one unsharded run)."""
    from hands_data.pipeline.conversion import merge

    t0 = time.perf_counter()
    with Bar("merge") as bar:

        def on_progress(done: int, total: int) -> None:
            bar.update(completed=done, total=total)

        m = merge(shards, out, force=force, progress=on_progress)
    console.print(
        f"merged {plural(len(shards), 'shard')}: {plural(m.counts['takes'], 'take')} in "
        f"{time.perf_counter() - t0:.1f} s -> {escape(str(out))}", highlight=False, soft_wrap=True,
    )
