"""The report's figures (matplotlib, from the ``plots`` extra; imported only when asked).

Each figure function takes the analysis tables and returns a :class:`FigureData`: the PNG
bytes and the arrays it plotted (``data``), so that what a picture shows can be checked.
Each has a ``draw_*`` twin that returns the matplotlib ``Figure`` and that ``data`` instead of
the PNG (its axes, labels and texts can be read). Figures are drawn with matplotlib's object
API (no pyplot, no global state) at :data:`FIGURE_DPI`, :data:`FIGURE_SIZE_PX` pixels each;
every axis is labelled.
"""

from __future__ import annotations

import importlib.util
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from hands_data.domain.records import ACTIVITIES
from hands_data.errors import MissingExtraError

from .paper import PAPER

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "FIGURE_DPI",
    "FIGURE_NAMES",
    "FIGURE_SIZE_PX",
    "PLOTS_HINT",
    "FigureData",
    "draw_durations",
    "draw_palms",
    "draw_sync_residuals",
    "draw_transfers",
    "duration_figure",
    "matplotlib_available",
    "ordinal",
    "palm_figure",
    "sync_residual_figure",
    "transfer_figure",
]

#: Every figure is this many pixels (width, height) at this resolution.
FIGURE_SIZE_PX = (1600, 800)
FIGURE_DPI = 100
#: File stems of the figures, in report order.
FIGURE_NAMES = ("transfer_locations", "palm_coverage", "durations", "sync_residuals")
#: How to get the figures when matplotlib is missing.
PLOTS_HINT = "install the plots extra for figures: pip install 'hands-data[plots]'"
#: At most this many palm points per hand are drawn (every k-th frame).
MAX_PALM_POINTS = 20_000

_HAND_COLOURS = {"left": "#1f77b4", "right": "#ff7f0e"}
_ACTIVITY_IDS = tuple(a.activity_id for a in ACTIVITIES)
_ACTIVITY_NAMES = {a.activity_id: a.name for a in ACTIVITIES}


@dataclass
class FigureData:
    """One rendered figure: ``name`` (file stem), ``title``, ``png`` bytes, its size in
    pixels, and ``data``: the arrays drawn, by name (documented per figure function)."""

    name: str
    title: str
    png: bytes
    width_px: int
    height_px: int
    data: dict[str, object] = field(default_factory=dict)


def matplotlib_available() -> bool:
    """Whether matplotlib (the ``plots`` extra) can be imported."""
    return importlib.util.find_spec("matplotlib") is not None


def _figure() -> Figure:  # matplotlib, imported lazily
    if not matplotlib_available():
        raise MissingExtraError("plots", "matplotlib", "pip install 'hands-data[plots]'")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = FIGURE_SIZE_PX
    fig = Figure(figsize=(w / FIGURE_DPI, h / FIGURE_DPI), dpi=FIGURE_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig, name: str, title: str, data: dict[str, object]) -> FigureData:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=FIGURE_DPI, metadata={"Software": None})
    w, h = FIGURE_SIZE_PX
    return FigureData(name=name, title=title, png=buf.getvalue(), width_px=w, height_px=h, data=data)


def ordinal(n: int) -> str:
    """``1st``, ``2nd``, ``3rd``, ``4th`` ... ``11th``, ``12th``, ``13th``, ``21st`` ..."""
    suffix = "th" if n % 100 in (11, 12, 13) else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _activity_colours(ids: list[str]) -> dict[str, object]:
    from matplotlib import colormaps

    cmap = colormaps["tab20"]
    known = [a for a in _ACTIVITY_IDS if a in ids] + sorted(a for a in ids if a not in _ACTIVITY_IDS)
    return {a: cmap(k % 20) for k, a in enumerate(known)}


def _hip_axes(ax, x: str, y: str) -> None:
    ax.axhline(0, color="0.8", lw=0.8, zorder=0)
    ax.axvline(0, color="0.8", lw=0.8, zorder=0)
    ax.plot([0], [0], marker="+", color="k", ms=12, mew=2, zorder=5)
    ax.set_xlabel(f"{x} (m), primary's hip frame")
    ax.set_ylabel(f"{y} (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)


def transfer_figure(points: pd.DataFrame) -> FigureData:
    """Regions of transfer, top view (right vs front) and front view (right vs up), one dot
    per handover coloured by activity, with the paper's extents (:data:`~hands_data.stats.paper.PAPER`)
    dashed.

    ``points``: :func:`~hands_data.stats.transfer_points`. ``data``: ``handover_id``,
    ``activity_id`` (arrays, in plotting order) and ``front``, ``right``, ``up`` (m).
    """
    fig, data = draw_transfers(points)
    return _png(fig, "transfer_locations", "Regions of transfer (top and front view)", data)


def draw_transfers(points: pd.DataFrame) -> tuple[Figure, dict[str, object]]:
    """:func:`transfer_figure`'s figure and data, not rendered."""
    fig = _figure()
    top, front = fig.subplots(1, 2)
    acts = [str(a) for a in points["activity_id"].fillna("?").unique()]
    colours = _activity_colours(acts)
    order = [a for a in colours if a in acts]
    sel = [points[points["activity_id"].fillna("?") == a] for a in order]
    drawn = pd.concat(sel) if sel else points.iloc[:0]
    rgba = np.array([colours[a] for a, g in zip(order, sel, strict=True) for _ in range(len(g))]).reshape(-1, 4)
    # one collection per view (fast); the legend from empty stand-ins
    top.scatter(drawn["right"], drawn["front"], s=14, c=rgba, alpha=0.85)
    front.scatter(drawn["right"], drawn["up"], s=14, c=rgba, alpha=0.85)
    for a in order:
        top.scatter([], [], s=14, color=colours[a], label=_ACTIVITY_NAMES.get(a, a))
    p = PAPER
    top.axhline(p.rot_front_max_m, ls="--", color="0.3", lw=1)
    top.axvline(p.rot_right_max_m, ls="--", color="0.3", lw=1)
    top.text(p.rot_right_max_m, p.rot_front_max_m,
             f" paper: {p.rot_right_max_m:g} m right, {p.rot_front_max_m:g} m front",
             va="bottom", ha="right", fontsize=9, color="0.3")
    up_min = "hip level" if p.rot_up_min_m == 0 else f"{p.rot_up_min_m:g} m above the hip"
    for yv, txt, ls in ((p.rot_up_min_m, f"paper: {up_min}", "--"),
                        (p.rot_up_max_m, f"paper: {p.rot_up_max_m:g} m above", "--"),
                        (p.rot_up_max_head_m, f"paper: {p.rot_up_max_head_m:g} m (head activities)", ":")):
        front.axhline(yv, ls=ls, color="0.3", lw=1)
        front.text(-0.05, yv, txt, va="bottom", ha="left", fontsize=9, color="0.3")
    front.axvline(p.rot_right_max_m, ls="--", color="0.3", lw=1)
    _hip_axes(top, "right", "front")
    _hip_axes(front, "right", "up")
    top.set_title("top view (the robot participant sits on the right)")
    front.set_title("front view")
    fig.suptitle(f"Regions of transfer, {len(points)} handovers, by activity")
    if order:
        fig.legend(loc="outside right upper", fontsize=8, markerscale=1.5)
    data: dict[str, object] = {col: drawn[col].to_numpy()
                               for col in ("handover_id", "activity_id", "front", "right", "up")}
    return fig, data


def palm_figure(palms: pd.DataFrame, *, max_points: int = MAX_PALM_POINTS) -> FigureData:
    """Where the primary's palms go, top view and front view, coloured by hand; every k-th
    frame of each hand so that at most ``max_points`` are drawn per hand.

    ``palms``: :func:`~hands_data.stats.palm_points`. ``data``: per hand ``{hand}_take_id``,
    ``{hand}_frame`` and ``{hand}_points`` ``(N, 3)`` (front, right, up; m) as drawn, and
    ``{hand}_step`` (k).
    """
    fig, data = draw_palms(palms, max_points=max_points)
    return _png(fig, "palm_coverage", "Palm coverage of the primary (top and front view)", data)


def draw_palms(palms: pd.DataFrame, *, max_points: int = MAX_PALM_POINTS) -> tuple[Figure, dict[str, object]]:
    """:func:`palm_figure`'s figure and data, not rendered."""
    fig = _figure()
    top, front = fig.subplots(1, 2)
    data: dict[str, object] = {}
    steps = []
    for hand in ("left", "right"):
        g = palms[palms["hand"] == hand]
        step = max(1, int(np.ceil(len(g) / max_points)))
        steps.append(step)
        g = g.iloc[::step]
        pts = g[["front", "right", "up"]].to_numpy(dtype=np.float64)
        data.update({f"{hand}_take_id": g["take_id"].to_numpy(), f"{hand}_frame": g["frame"].to_numpy(),
                     f"{hand}_points": pts, f"{hand}_step": step})
        kw = {"s": 2, "color": _HAND_COLOURS[hand], "alpha": 0.15, "rasterized": True, "linewidths": 0}
        top.scatter(pts[:, 1], pts[:, 0], label=f"{hand} palm", **kw)
        front.scatter(pts[:, 1], pts[:, 2], **kw)
    _hip_axes(top, "right", "front")
    _hip_axes(front, "right", "up")
    top.set_title("top view")
    front.set_title("front view")
    n = int((palms["hand"] == "left").sum())
    step = steps[0]  # both hands have a point in every frame: one step
    drawn = "every frame drawn" if step == 1 else f"every {ordinal(step)} frame drawn"
    fig.suptitle(f"The primary's palms, {n} frames ({drawn}), by hand")
    leg = fig.legend(loc="outside right upper", markerscale=6)
    for h in leg.legend_handles:
        if h is not None:
            h.set_alpha(1)
    return fig, data


def duration_figure(per_handover: pd.DataFrame, activities: Sequence[str] = ()) -> FigureData:
    """Handover durations per activity (box plots with every handover as a dot), the paper's
    mean +- sd as a band. ``activities`` (e.g. every activity with takes) keep their place
    even without handovers, marked so.

    ``per_handover``: :func:`~hands_data.stats.handover_durations`. ``data``:
    ``activity_id`` (order drawn, catalogue order) and ``durations_s`` (one array each).
    """
    fig, data = draw_durations(per_handover, activities)
    return _png(fig, "durations", "Handover durations per activity", data)


def draw_durations(per_handover: pd.DataFrame, activities: Sequence[str] = ()
                   ) -> tuple[Figure, dict[str, object]]:
    """:func:`duration_figure`'s figure and data, not rendered."""
    fig = _figure()
    ax = fig.subplots()
    ids = list(dict.fromkeys([*map(str, activities), *map(str, per_handover["activity_id"].dropna().unique())]))
    known = [a for a in _ACTIVITY_IDS if a in ids] + sorted(a for a in ids if a not in _ACTIVITY_IDS)
    values = [per_handover.loc[per_handover["activity_id"] == a, "duration_s"].to_numpy(dtype=np.float64)
              for a in known]
    p = PAPER
    lo, hi = (p.handover_duration_mean_s - p.handover_duration_sd_s,
              p.handover_duration_mean_s + p.handover_duration_sd_s)
    ax.axhspan(lo, hi, color="0.85", zorder=0,
               label=f"paper: {p.handover_duration_mean_s} ± {p.handover_duration_sd_s} s")
    ax.axhline(p.handover_duration_mean_s, color="0.5", lw=1, zorder=0)
    pos = np.arange(1, len(known) + 1)
    filled = [k for k, v in enumerate(values) if v.size]
    if filled:
        ax.boxplot([values[k] for k in filled], positions=pos[filled], widths=0.5, showfliers=False)
    rng = np.random.default_rng(0)
    for k, v in enumerate(values):
        if v.size:
            ax.scatter(pos[k] + rng.uniform(-0.18, 0.18, v.size), v, s=8, alpha=0.5, color="#1f77b4", zorder=3)
        else:
            ax.text(pos[k], lo, "no handovers", rotation=90, ha="center", va="bottom", fontsize=9, color="0.4")
    ax.set_xticks(pos, [_ACTIVITY_NAMES.get(a, a) for a in known], rotation=30, ha="right")
    ax.set_xlim(0.4, len(known) + 0.6)
    ax.set_xlabel("activity (boxes: median and quartiles; dots: one handover each)")
    ax.set_ylabel("handover duration (s)")
    all_v = per_handover["duration_s"].to_numpy(dtype=np.float64)
    spread = f" ± {all_v.std(ddof=1):.3f}" if all_v.size > 1 else ""
    ax.set_title(f"Handover durations per activity: {all_v.size} handovers"
                 + (f", {all_v.mean():.3f}{spread} s" if all_v.size else ""))
    ax.legend(loc="upper right")
    ax.grid(True, axis="y", lw=0.3)
    return fig, {"activity_id": np.array(known, dtype=object), "durations_s": values}


def sync_residual_figure(sync: pd.DataFrame) -> FigureData:
    """Each take's clap residuals (ms), takes worst first, with the sync verdicts' good and fair
    limits (``GOOD_RESIDUAL_S``, ``FAIR_RESIDUAL_S`` of ``hands_data.sync.matching``: 10 and
    20 ms); takes without a sync are marked at zero in red.

    ``sync``: :func:`~hands_data.stats.sync_quality`. ``data``: ``take_id`` (order drawn),
    ``residuals_ms`` (one array per take) and ``unsynced`` (take ids without a sync).
    """
    fig, data = draw_sync_residuals(sync)
    return _png(fig, "sync_residuals", "Sync residuals per take", data)


def draw_sync_residuals(sync: pd.DataFrame) -> tuple[Figure, dict[str, object]]:
    """:func:`sync_residual_figure`'s figure and data, not rendered."""
    fig = _figure()
    ax = fig.subplots()
    ids = sync["take_id"].to_list()
    res = [np.asarray(r, dtype=np.float64) for r in sync["residuals_ms"]]
    unsynced = [t for t, s in zip(ids, sync["status"], strict=True) if s != "synced"]
    xs = np.concatenate([np.full(r.size, k + 1) for k, r in enumerate(res)]) if res else np.empty(0)
    ax.scatter(xs, np.concatenate(res) if res else np.empty(0), s=10, color="#1f77b4", alpha=0.7)
    no_sync = set(unsynced)
    bad = [k + 1 for k, t in enumerate(ids) if t in no_sync]
    if bad:
        ax.scatter(bad, np.zeros(len(bad)), marker="x", s=40, color="red")
    from hands_data.sync.matching import FAIR_RESIDUAL_S, GOOD_RESIDUAL_S  # the verdicts' limits

    good_ms, fair_ms = GOOD_RESIDUAL_S * 1e3, FAIR_RESIDUAL_S * 1e3
    for yv, txt in ((good_ms, f"good ≤ {good_ms:g} ms"), (fair_ms, f"fair ≤ {fair_ms:g} ms")):
        for sgn in (1, -1):
            ax.axhline(sgn * yv, ls="--", lw=1, color="0.4")
        ax.text(len(ids) + 0.5, yv, txt, ha="right", va="bottom", fontsize=9, color="0.3")
    ax.axhline(0, color="0.7", lw=0.8)
    worst = [f"{k + 1}. {t}: " + (f"{np.abs(r).max():.2f} ms" if r.size else "no sync")
             for k, (t, r) in enumerate(zip(ids[:5], res[:5], strict=True))]
    if worst:
        ax.text(0.01, 0.98, "worst takes (largest |residual|, or no sync):\n" + "\n".join(worst),
                transform=ax.transAxes, va="top", ha="left", fontsize=9,
                bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    ax.set_xlim(0, len(ids) + 1)
    ax.set_xlabel("takes, worst first (rank 1: the worst)")
    ax.set_ylabel("clap residual (ms): audio time minus the fitted line")
    ax.set_title(f"Audio-motion sync residuals of {len(ids)} takes"
                 + (f"; {len(unsynced)} without a sync (red x)" if unsynced else ""))
    ax.grid(True, axis="y", lw=0.3)
    return fig, {"take_id": np.array(ids, dtype=object), "residuals_ms": res, "unsynced": unsynced}
