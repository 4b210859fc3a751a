"""The stats report: ``report.md`` (tables, figures linked), a self-contained ``report.html``
(figures embedded as base64 PNG, no external resource), ``stats.json`` (every number,
validated by :class:`~hands_data.stats.record.StatsReport`), ``figures/*.png`` and the output
marker (:mod:`hands_data.store.outputs`: kind ``stats-report``, the dataset and the sha256 of its
``dataset.json``). The report is written whole into a temporary folder beside its place and
renamed into it, so a failure leaves the previous report (or nothing) and no temporary.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from pydantic import ValidationError

from hands_data._version import __version__
from hands_data.atomic import atomic_write_bytes, replace_folder, temp_folder
from hands_data.domain.records import ACTIVITIES
from hands_data.errors import DatasetError, ExportError
from hands_data.store.outputs import check_output_folder, write_marker

from .analysis import Section, StatsResult
from .paper import PAPER_SOURCE, paper_figures
from .quality import findings_by_take
from .record import StatsReport

if TYPE_CHECKING:
    from .figures import FigureData

__all__ = ["REPORT_FILES", "SECTION_TITLES", "ReportFiles", "absent_text", "build_stats_json", "check_report_folder",
           "render_html", "render_markdown", "render_report", "write_report"]

#: The files a report writes (figures go to ``figures/<name>.png``).
REPORT_FILES = ("report.md", "report.html", "stats.json")
_NAMES = {a.activity_id: a.name for a in ACTIVITIES}


# --- values ---------------------------------------------------------------------------------
def _missing(v: object) -> bool:
    if v is None or v is pd.NA:
        return True
    return isinstance(v, float | np.floating) and not math.isfinite(float(v))


def _plain(v: object) -> object:
    """A JSON-ready Python value: numpy scalars unboxed, NaN/NA -> None, arrays -> lists."""
    if isinstance(v, np.ndarray | list | tuple):
        return [_plain(x) for x in v]
    if _missing(v):
        return None
    if isinstance(v, np.bool_ | bool):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    return v


def _records(df: pd.DataFrame, columns: Sequence[str] | None = None) -> list[dict[str, object]]:
    cols = list(columns) if columns is not None else list(df.columns)
    return [{c: _plain(v) for c, v in zip(cols, row, strict=True)}
            for row in df[cols].itertuples(index=False, name=None)]


def _cell(v: object, digits: int | None) -> str:
    if _missing(v):
        return ""
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return f"{float(v):.{3 if digits is None else digits}f}"
    return str(v)


# --- blocks: one structure rendered as Markdown and as HTML --------------------------------------
@dataclass
class _Table:
    columns: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class _Section:
    title: str
    blocks: list[object] = field(default_factory=list)  # str (paragraph), _Table, ("figure", name)


def _table(df: pd.DataFrame, columns: dict[str, str], digits: dict[str, int] | None = None,
           caption: str = "") -> _Table:
    """``columns``: DataFrame column -> header; ``digits``: decimals per column (default 3)."""
    digits = digits or {}
    rows = [[_cell(v, digits.get(c)) for c, v in zip(columns, r, strict=True)]
            for r in df[list(columns)].itertuples(index=False, name=None)]
    return _Table(list(columns.values()), rows, caption)


def _comparison_cells(cmp: pd.DataFrame) -> pd.DataFrame:
    """The comparison with counts as whole numbers and the rest to 3 decimals (as text)."""
    count = cmp["unit"].eq("") & ~cmp["quantity"].str.startswith("share")
    out = cmp.astype({"ours": object, "paper": object})
    for col in ("ours", "paper"):
        out[col] = [_cell(int(v) if c and not _missing(v) else v, None) for v, c in zip(cmp[col], count, strict=True)]
    return out


def _keys(df: pd.DataFrame, level: str) -> list[str]:
    return df.loc[df["level"] == level, "key"].tolist()


def _label(level: str, key: str) -> str:
    return _NAMES.get(key, key) if level == "activity" else key


#: What each absent section is called in the report's text.
SECTION_TITLES: dict[Section, str] = {
    "comparison": "the comparison with the paper", "repetitions": "repetitions per take",
    "durations": "handover durations", "transfer_points": "the handovers' regions of transfer",
    "transfer_regions": "extents of the regions of transfer", "palm_coverage": "palm coverage",
}


def _and(names: Sequence[str]) -> str:
    return ", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]


def absent_text(r: StatsResult, section: Section) -> str:
    """The marker of an absent section (one paragraph; the same words in report.md and report.html)."""
    return f"**Absent**: {SECTION_TITLES[section]}: {r.absent[section]}."


def _labelled(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with its ``key`` column as the report names each group (``_label`` of level and key)."""
    return df.assign(key=[_label(lv, k) for lv, k in zip(df["level"], df["key"], strict=True)])


def _sections(r: StatsResult, figures: Sequence[str]) -> list[_Section]:
    """The report's sections, in order (the same for report.md and report.html)."""
    return [_dataset_section(r), _counts_section(r), _durations_section(r, figures),
            _regions_section(r, figures), _sync_section(r, figures), _quality_section(r)]


def _dataset_section(r: StatsResult) -> _Section:
    """What was read, the absent sections and why, and the comparison with the paper."""
    counts_all = r.counts[r.counts["level"] == "all"].iloc[0]
    intro = _Section("Dataset", [
        f"Dataset `{r.root}`: {r.n_takes} takes ({r.n_failed} failed in conversion), "
        f"{int(counts_all['handovers'])} handovers; converted by hands-data {r.tool_version} "
        f"(schema {r.schema_version}); dataset.json sha256 `{r.manifest_sha256}`.",
    ])
    if r.absent:
        by_reason: dict[str, list[str]] = {}
        for k, why in r.absent.items():
            by_reason.setdefault(why, []).append(SECTION_TITLES[k])
        intro.blocks.append(
            "**Absent sections** (each marked below, and under `absent` in `stats.json`): "
            + "; ".join(f"{_and(names)}: {why}" for why, names in by_reason.items()) + "."
            + (" The counts, the sync and the mocap quality check need no handovers and are complete."
               if not r.has_handovers else ""))
    if "comparison" in r.absent:
        intro.blocks.append(absent_text(r, "comparison"))
    else:
        intro.blocks += [
            f"Columns marked **paper** are the {PAPER_SOURCE}: they are quoted, not computed from "
            "this dataset.",
            _table(_comparison_cells(r.comparison), {"quantity": "quantity", "ours": "this dataset",
                                                     "paper": "paper", "unit": "unit"}),
        ]
    return intro


def _part(r: StatsResult, key: str, build: Callable[[], list[object]], figure: str | None = None,
          figures: Sequence[str] = ()) -> list[object]:
    """One analysis's blocks: its text and table (``build``), or why it is absent; then its
    ``figure``, where it is drawn."""
    blocks: list[object] = [absent_text(r, key)] if key in r.absent else build()
    if figure is not None and figure in figures:
        blocks.append(("figure", figure))
    return blocks


def _counts_section(r: StatsResult) -> _Section:
    def repetitions() -> list[object]:
        reps = r.repetitions["repetitions"].value_counts().sort_index()
        rep_df = pd.DataFrame({"repetitions": reps.index.astype(int), "takes": reps.to_numpy()})
        return ["Repetitions (annotated cycles) per take:",
                _table(rep_df, {"repetitions": "repetitions", "takes": "takes"})]

    blocks: list[object] = [
        "Takes and handovers per activity, pairing (primary-robot) and couple (both role orders).",
        _table(_labelled(r.counts), {"level": "level", "key": "group", "takes": "takes", "handovers": "handovers",
                                     "hand_over": "hand-over", "take_back": "take-back"}),
    ]
    return _Section("Counts", blocks + _part(r, "repetitions", repetitions))


def _durations_section(r: StatsResult, figures: Sequence[str]) -> _Section:
    def durations() -> list[object]:
        return [
            "Handover duration: from the robot participant's hand starting to move to its being back "
            "at rest (annotated frames). Empty cells: no handovers (or one, for the sd).",
            _table(_labelled(r.durations), {"level": "level", "key": "group", "n": "n", "mean_s": "mean (s)",
                                            "sd_s": "sd (s)", "min_s": "min (s)", "median_s": "median (s)",
                                            "max_s": "max (s)"}),
        ]

    return _Section("Handover durations", _part(r, "durations", durations, "durations", figures))


def _regions_section(r: StatsResult, figures: Sequence[str]) -> _Section:
    def regions() -> list[object]:
        return [
            "Region of transfer: the midpoint of the two right palms at the transfer frame, in the "
            "primary's hip frame (origin at the pelvis, Y up, turned with the pelvis' heading; metres). "
            "`right` is the primary's right, where the robot participant sits; *right share* is the "
            "share of transfers right of the primary's midline (the skew).",
            _table(_labelled(r.transfer_regions), {"level": "level", "key": "group", "n": "n",
                                                   "front_min": "front min", "front_max": "front max",
                                                   "right_min": "right min", "right_max": "right max",
                                                   "up_min": "up min", "up_max": "up max",
                                                   "right_share": "right share"}, {"right_share": 2}),
        ]

    def coverage() -> list[object]:
        pc = _labelled(r.palm_coverage[r.palm_coverage["level"] != "activity"])
        return [
            "Palm coverage of the primary (both hands, every frame; 1 %, 50 % and 99 % quantiles, m; "
            "per activity in `stats.json`):",
            _table(pc, {"level": "level", "key": "group", "hand": "hand", "frames": "frames",
                        "front_q01": "front 1%", "front_q99": "front 99%", "right_q01": "right 1%",
                        "right_q99": "right 99%", "up_q01": "up 1%", "up_q50": "up 50%", "up_q99": "up 99%",
                        "right_share": "right share"}, {"right_share": 2}),
        ]

    return _Section("Regions of transfer and palm coverage",
                    _part(r, "transfer_regions", regions, "transfer_locations", figures)
                    + _part(r, "palm_coverage", coverage, "palm_coverage", figures))


def _sync_section(r: StatsResult, figures: Sequence[str]) -> _Section:
    s = r.sync
    verdicts = (s["verdict"].fillna(s["status"]).value_counts() if len(s) else pd.Series(dtype=int))
    vdf = pd.DataFrame({"verdict": verdicts.index.astype(str), "takes": verdicts.to_numpy()})
    worst = s.head(10)
    blocks: list[object] = [
        "Audio-motion sync per take (from the claps; `sync-report` lists every take).",
        _table(vdf, {"verdict": "verdict or status", "takes": "takes"}),
        "The ten worst takes:",
        _table(worst, {"take_id": "take", "status": "status", "verdict": "verdict", "offset_s": "offset (s)",
                       "drift_ppm": "drift (ppm)", "max_residual_ms": "max residual (ms)", "n_claps": "claps used"},
               {"offset_s": 4, "drift_ppm": 1, "max_residual_ms": 2}),
    ]
    if "sync_residuals" in figures:
        blocks.append(("figure", "sync_residuals"))
    return _Section("Sync quality", blocks)


def _quality_section(r: StatsResult) -> _Section:
    q = r.quality
    by_take = findings_by_take(q.findings)
    th = q.thresholds
    blocks: list[object] = [
        "Checks: takes without frames, non-finite positions and rotations (the other checks "
        "skip those frames), "
        f"frozen joints (one rotation for a whole take while the joint varies in at least "
        f"{th.frozen_share:.0%} of the role's other takes), bone lengths (range over "
        f"max({th.bone_abs_m * 100:g} cm, {th.bone_rel:.0%})), jumps (a joint faster than "
        f"{th.max_speed_m_s:g} m/s), interpenetration (trunk centre lines under "
        f"{th.min_core_distance_m * 100:g} cm apart) and the sync (failed, poor, offset-only, drift "
        f"beyond ±{th.max_drift_ppm:g} ppm).",
    ]
    if by_take:
        blocks.append(f"{len(by_take)} of {r.n_takes} takes have findings:")
        rows = [[t, "<br>".join(lines)] for t, lines in by_take.items()]
        blocks.append(_Table(["take", "findings"], rows))
    else:
        blocks.append(f"No findings in {r.n_takes} takes.")
    dm = q.dof_motion
    if len(dm):
        summary = dm.groupby("role").agg(dof=("dof", "size"), moving=("moving_share", lambda v: int((v >= 0.5).sum())),
                                         never=("moving_takes", lambda v: int((v == 0).sum()))).reset_index()
        blocks += [
            f"Degrees of freedom of the profile that move (range above {th.moving_deg:g}° or "
            f"{th.moving_m * 100:g} cm) in at least half of a role's takes, and that never move "
            "(every DoF in `stats.json`):",
            _table(summary, {"role": "role", "dof": "DoF", "moving": "move in ≥ half", "never": "never move"}),
        ]
    tq = q.take_quality
    if len(tq):
        top = tq.sort_values("max_speed_m_s", ascending=False).head(5)
        blocks += [
            "Fastest joints (the five largest frame-to-frame speeds):",
            _table(top, {"take_id": "take", "actor": "actor", "max_speed_joint": "joint",
                         "max_speed_m_s": "speed (m/s)", "bone_range_m": "worst bone range (m)",
                         "min_core_distance_m": "closest trunks (m)"}, {"max_speed_m_s": 2, "bone_range_m": 4}),
        ]
    return _Section("Mocap quality", blocks)


def _md_table(t: _Table) -> str:
    esc = [[c.replace("|", "\\|") for c in row] for row in t.rows]
    lines = ["| " + " | ".join(t.columns) + " |", "|" + "|".join("---" for _ in t.columns) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in esc]
    return "\n".join(lines)


def render_markdown(secs: Sequence[_Section], figures: dict[str, str], notes: Sequence[str]) -> str:
    """Markdown of the sections; figures linked as ``figures/<name>.png``."""
    out = ["# hands-data stats", ""]
    for s in secs:
        out += [f"## {s.title}", ""]
        for b in s.blocks:
            if isinstance(b, _Table):
                out += [_md_table(b), ""]
            elif isinstance(b, tuple):
                out += [f"![{figures[b[1]]}](figures/{b[1]}.png)", ""]
            else:
                out += [str(b), ""]
    for n in notes:
        out += [f"> {n}", ""]
    return "\n".join(out)


_CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222;padding:0 1em}
table{border-collapse:collapse;margin:0.5em 0 1.5em;font-size:0.9em}
th,td{border:1px solid #ccc;padding:2px 8px;text-align:right;vertical-align:top}
th{background:#f2f2f2}td:first-child,td:nth-child(2){text-align:left}
img{max-width:100%;border:1px solid #ddd}code{background:#f4f4f4;padding:0 3px}
.note{background:#fff6d6;padding:0.5em 1em;border-left:4px solid #e0b000}"""


def _html_text(text: str) -> str:
    """Escape, then the bits of Markdown the report's paragraphs use (`code`, **bold**,
    *emphasis*)."""
    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)
    return re.sub(r"\*([^*]+)\*", r"<i>\1</i>", t)


def render_html(secs: Sequence[_Section], figures: dict[str, tuple[str, bytes]], notes: Sequence[str]) -> str:
    """A self-contained HTML page: inline CSS, figures as ``data:`` URIs, no external resource."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           "<title>hands-data stats</title>", f"<style>{_CSS}</style></head><body>",
           "<h1>hands-data stats</h1>"]
    for n in notes:
        out.append(f'<p class="note">{_html_text(n)}</p>')
    for s in secs:
        out.append(f"<h2>{html.escape(s.title)}</h2>")
        for b in s.blocks:
            if isinstance(b, _Table):
                head = "".join(f"<th>{html.escape(c)}</th>" for c in b.columns)
                body = "".join(
                    "<tr>" + "".join(f"<td>{'<br>'.join(html.escape(x) for x in c.split('<br>'))}</td>" for c in row)
                    + "</tr>" for row in b.rows)
                out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
            elif isinstance(b, tuple):
                title, png = figures[b[1]]
                uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
                out.append(f'<figure><img alt="{html.escape(title)}" src="{uri}">'
                           f"<figcaption>{html.escape(title)}</figcaption></figure>")
            else:
                out.append(f"<p>{_html_text(str(b))}</p>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


# --- stats.json ---------------------------------------------------------------------------------
def build_stats_json(r: StatsResult, figures: Sequence[FigureData] = (), notes: Sequence[str] = ()) -> StatsReport:
    """The validated ``stats.json`` record of a result (``figures``: the :class:`FigureData`
    written, for their names and sizes)."""
    try:
        return _stats_report(r, figures, notes)
    except ValidationError as e:  # a missing or non-finite value the tables allowed
        err = e.errors()[0]
        loc = [str(x) for x in err["loc"]]
        table = getattr(r, loc[0], None) if hasattr(r, loc[0]) else getattr(r.quality, loc[0], None)
        of = ""
        if isinstance(table, pd.DataFrame) and len(loc) > 1 and loc[1].isdigit() and int(loc[1]) < len(table):
            row = table.iloc[int(loc[1])]
            of = "".join(f", {k} {row[k]}" for k in ("take_id", "handover_id", "actor") if k in row.index)
        raise DatasetError(
            f"{r.root}: the report cannot record {'.'.join(loc)} = {err.get('input')!r} ({err['msg']}{of}): "
            "the dataset holds a missing or non-finite value there", path=r.root) from None


def _stats_report(r: StatsResult, figures: Sequence[FigureData], notes: Sequence[str]) -> StatsReport:
    q = r.quality
    tp = r.transfer_points
    return StatsReport.model_validate({
        "tool_version": __version__,
        "dataset": {"path": str(r.root), "schema_version": r.schema_version, "tool_version": r.tool_version,
                    "manifest_sha256": r.manifest_sha256, "takes": r.n_takes, "failed_takes": r.n_failed},
        "thresholds": {k: float(v) for k, v in asdict(q.thresholds).items()},
        "paper": _records(paper_figures()),
        "comparison": _records(r.comparison),
        "counts": _records(r.counts),
        "repetitions": _records(r.repetitions),
        "durations": _records(r.durations),
        "transfer_points": _records(tp, ["handover_id", "take_id", "activity_id", "kind", "transfer_frame",
                                          "front", "right", "up", "x", "y", "z"]),
        "transfer_regions": _records(r.transfer_regions),
        "palm_coverage": _records(r.palm_coverage),
        "sync": _records(r.sync),
        "dof_motion": _records(q.dof_motion),
        "take_quality": _records(q.take_quality),
        "findings": _records(q.findings),
        "figures": [{"name": f.name, "file": f"figures/{f.name}.png", "title": f.title,
                     "width_px": f.width_px, "height_px": f.height_px} for f in figures],
        "notes": list(notes),
        "absent": dict(r.absent),
    })


# --- writing ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote: every path, and the figures' names (empty when figures
    were not drawn; ``notes`` then says why)."""

    folder: Path
    paths: tuple[Path, ...]
    figures: tuple[str, ...]
    notes: tuple[str, ...]


def render_report(r: StatsResult, *, figures: bool | None = None
                  ) -> tuple[dict[str, bytes], tuple[str, ...], tuple[str, ...]]:
    """Every file of the report in memory: relative path -> bytes, plus the figure names and
    the notes. ``figures``: ``None`` draws them when matplotlib is installed, ``True``
    requires it (``MissingExtraError`` without it), ``False`` skips them."""
    from . import figures as fg

    notes: list[str] = []
    drawn: list[fg.FigureData] = []
    want = fg.matplotlib_available() if figures is None else figures
    if figures is None and not want:
        notes.append(f"No figures: matplotlib is not installed; {fg.PLOTS_HINT}.")
    if want:  # a figure of an absent section is not drawn
        if "transfer_points" not in r.absent:
            drawn.append(fg.transfer_figure(r.transfer_points))
        if "palm_coverage" not in r.absent:
            drawn.append(fg.palm_figure(r.palm_points))
        if "durations" not in r.absent:
            drawn.append(fg.duration_figure(r.handover_durations, _keys(r.counts, "activity")))
        drawn.append(fg.sync_residual_figure(r.sync))
    names = tuple(f.name for f in drawn)
    secs = _sections(r, names)
    record = build_stats_json(r, drawn, notes)
    files: dict[str, bytes] = {f"figures/{f.name}.png": f.png for f in drawn}
    files["stats.json"] = (json.dumps(record.model_dump(mode="json"), indent=1, ensure_ascii=False) + "\n").encode()
    files["report.md"] = render_markdown(secs, {f.name: f.title for f in drawn}, notes).encode()
    files["report.html"] = render_html(secs, {f.name: (f.title, f.png) for f in drawn}, notes).encode()
    return files, names, tuple(notes)


def check_report_folder(folder: str | Path, *, force: bool = False) -> None:
    """Refuse ``folder`` before any work (:func:`~hands_data.store.outputs.check_output_folder`):
    ``OutputPlaceError`` for a symbolic link, a file, a folder inside a dataset, a split or
    another output, or a non-empty folder that is not a stats report; ``OutputExistsError``
    (remedy ``force``) for a report unless ``force``."""
    check_output_folder(folder, "stats-report", force=force)


def write_report(r: StatsResult, folder: str | Path, *, figures: bool | None = None, force: bool = False,
                 progress: Callable[[str], None] | None = None) -> ReportFiles:
    """Write the report into ``folder``: ``report.md``, ``report.html``, ``stats.json``,
    ``figures/*.png`` and the output marker (see :func:`render_report` for ``figures``).

    ``folder`` is refused as :func:`check_report_folder` says (a report there is replaced only
    with ``force``, and nothing else ever is). Everything is rendered in memory, written into
    a temporary folder beside ``folder`` and renamed into place: on any error the previous
    report (or nothing) stays at ``folder`` and no temporary is left. Raises ``ExportError``
    when the folder cannot be written.
    """
    given = Path(folder)
    check_report_folder(given, force=force)
    files, names, notes = render_report(r, figures=figures)
    root = given.absolute()  # its parent holds the temporary (``--report .`` too)
    try:
        tmp = temp_folder(root.parent, f".{root.name}.partial-")
    except OSError as e:
        raise ExportError(f"{given}: cannot be written ({e.strerror or e})", path=given) from None
    try:
        for rel, data in files.items():  # report.html last: it is what a reader opens
            if progress is not None:
                progress(rel)
            atomic_write_bytes(tmp / rel, data)
        write_marker(tmp, "stats-report", dataset=r.root, manifest=r.manifest_sha256, at=root)
        check_report_folder(given, force=force)  # again: the folder may have changed meanwhile
        try:
            replace_folder(tmp, root)
        except OSError as e:
            raise ExportError(f"{given}: cannot be replaced ({e.strerror or e})", path=given) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ReportFiles(folder=given, paths=tuple(given / rel for rel in files), figures=names, notes=notes)
