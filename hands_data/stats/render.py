"""A picture of a take: both skeletons, the handover phases and what was said, as a GIF or an MP4.

>>> result = render_take("out", "P01-P02_mount-mic", "take.gif")     # 640x480 at the take's rate
>>> result.plan.captions[result.plan.frames.searchsorted(120)]        # 'hand-over 1/2: approach'

What is drawn (``docs/render.md``): a fixed orthographic camera at the primary's front right
(set from the primary's mean facing over the take), the floor with a 0.5 m grid, each actor's
bones and their shadows on the floor, nearer bones over farther ones; the robot participant's
right arm in the colour of the handover phase (the frames' ``phase``: approach, return, or a
segment without a transfer frame), a caption naming the handover and its phase, the transfer
moment (a star at the region of transfer and the caption ``transfer``, for
:data:`TRANSFER_MARK_S` either side of the transfer frame), the utterances as subtitles while
they are spoken, and a timeline of the rendered span with the handovers and transfers.

Speed: the still parts (floor, timeline, title) are drawn once; each frame restores them and
draws only what moves (matplotlib's blitting, on an Agg canvas), and its pixels go straight
to the encoder: for a GIF, a fixed palette of 256 colours (chosen once from sample frames) and
only the rectangle that changed, written as it is made (memory does not grow with the take);
for an MP4, raw frames piped to ffmpeg. matplotlib (the ``plots`` extra) is imported only
here, when a take is rendered.
"""

from __future__ import annotations

import difflib
import math
import queue
import re
import subprocess
import textwrap
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np
from numpy.typing import NDArray

from hands_data.atomic import atomic_path
from hands_data.domain.records import activity_by_id
from hands_data.domain.skeleton_profile import CAPTURY69, hand_joints
from hands_data.errors import DatasetError, ExportError, MissingExtraError, OutputExistsError, OutputPlaceError
from hands_data.store.checks import checked_handovers, reading_dataset
from hands_data.store.dataset import Dataset
from hands_data.store.layout import HANDOVERS_TABLE
from hands_data.store.outputs import container_of

from .figures import matplotlib_available

__all__ = [
    "DEFAULT_SIZE",
    "RENDER_FORMATS",
    "TRANSFER_MARK_S",
    "Moment",
    "RenderPlan",
    "RenderResult",
    "ffmpeg_available",
    "parse_moment",
    "parse_size",
    "plan_render",
    "render_take",
]

#: The picture's size in pixels (width, height) unless asked otherwise.
DEFAULT_SIZE = (640, 480)
#: The smallest and largest width and height.
MIN_SIZE = (160, 120)
MAX_SIZE = (3840, 2160)
#: The file kinds, by suffix.
RENDER_FORMATS = (".gif", ".mp4")
#: The transfer is marked for this long (seconds) either side of the transfer frame.
TRANSFER_MARK_S = 0.2

Progress = Callable[[int, int], None]

# --- colours (one place: the palette of a GIF is chosen from frames drawn with these) ---------
_BG = "#f6f5f0"
_FLOOR = "#e3e0d6"
_GRID = "#c8c4b6"
_SHADOW = "#cdc9bc"
_TEXT = "#222222"
_PRIMARY = "#2f6db3"
_ROBOT = "#6f6f6f"
_SUBTITLE_BG = "#2b2b2b"
_TRACK = "#dcd9cf"
_CURSOR = "#222222"
_TRANSFER = "#d62728"
#: The colour of the robot participant's right arm (and the caption) in each phase.
_PHASE_COLOURS = {"approach": "#e07b00", "transfer": _TRANSFER, "return": "#2e9e44", "segment": "#8e44ad"}
#: The caption's word for each phase of the frames' ``phase`` column.
_PHASE_WORDS = {"approach": "approach", "return": "return", "segment": "in progress"}

#: The camera: azimuth from the primary's facing towards their right, and elevation (degrees).
_AZIMUTH_DEG = 35.0
_ELEVATION_DEG = 18.0
_GRID_M = 0.5
_FLOOR_HALF_M = 2.0

# Layout, in fractions of the picture (x0, y0, x1, y1 from the bottom left).
_SCENE_BOX = (0.03, 0.2, 0.97, 0.85)  # the actors (and their shadows) fill this box
_BAND_TOP = 0.085  # the timeline's band at the bottom
_TIMELINE_BOX = (0.03, 0.02, 0.97, 0.065)
_CAPTION_XY = (0.5, 0.905)
_SUBTITLE_XY = (0.5, 0.1)
#: The regions of :attr:`RenderResult.regions`, in fractions as above.
_REGIONS = {
    "caption": (0.15, 0.86, 0.85, 0.95),
    "subtitle": (0.02, _BAND_TOP, 0.98, 0.26),
    "scene": _SCENE_BOX,
    "timeline": (0.0, 0.0, 1.0, _BAND_TOP),
}


# --- options ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Moment:
    """A point of a take: ``value`` seconds (``unit="s"``) or frames (``unit="f"``)."""

    value: float
    unit: Literal["s", "f"] = "s"

    def frame(self, rate_hz: float) -> int:
        """The frame it names at ``rate_hz`` (seconds rounded to the nearest frame)."""
        return int(self.value) if self.unit == "f" else int(round(self.value * rate_hz))

    def __str__(self) -> str:
        return f"{int(self.value)}f" if self.unit == "f" else f"{self.value:g} s"


_MOMENT = re.compile(r"\s*(\d+(?:\.\d*)?|\.\d+)\s*(s|f)?\s*", re.IGNORECASE)
_SIZE = re.compile(r"\s*(\d{1,5})\s*[xX]\s*(\d{1,5})\s*")


def parse_moment(text: str) -> Moment:
    """``"12.5"`` or ``"12.5s"``: seconds; ``"300f"``: frame 300. ``ValueError`` otherwise."""
    m = _MOMENT.fullmatch(text)
    if m is None:
        raise ValueError(f"expected seconds (12.5 or 12.5s) or a frame (300f), got {text!r:.40}")
    unit = (m.group(2) or "s").lower()
    if unit == "f" and "." in m.group(1):
        raise ValueError(f"a frame is a whole number, got {text!r:.40}")
    return Moment(float(m.group(1)), "f" if unit == "f" else "s")


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; ``ValueError`` for another form or a size outside
    :data:`MIN_SIZE` .. :data:`MAX_SIZE`."""
    m = _SIZE.fullmatch(text)
    if m is None:
        raise ValueError(f"expected WIDTHxHEIGHT in pixels (640x480), got {text!r:.40}")
    size = (int(m.group(1)), int(m.group(2)))
    _check_size(size, ValueError)
    return size


def _check_size(size: tuple[int, int], error: Callable[[str], Exception]) -> None:
    w, h = size
    if not (MIN_SIZE[0] <= w <= MAX_SIZE[0] and MIN_SIZE[1] <= h <= MAX_SIZE[1]):
        raise error(f"size {w}x{h} is outside {MIN_SIZE[0]}x{MIN_SIZE[1]} .. {MAX_SIZE[0]}x{MAX_SIZE[1]} pixels")


def ffmpeg_available() -> bool:
    """Whether matplotlib finds ffmpeg (``rcParams["animation.ffmpeg_path"]``), which an MP4 needs."""
    if not matplotlib_available():
        return False
    from matplotlib import animation

    return bool(animation.writers.is_available("ffmpeg"))


def _require_matplotlib() -> None:
    if not matplotlib_available():
        raise MissingExtraError("plots", "matplotlib", "pip install 'hands-data[plots]'")


# --- what a take holds for the picture ------------------------------------------------------------
@dataclass(frozen=True)
class _Actor:
    name: str
    role: str
    positions: NDArray[np.float32]  # (F, J, 3), metres, a copy (read under the lock)
    parents: NDArray[np.intp]  # (J,)
    hand: NDArray[np.bool_]  # (J,) hand joints (thin bones)
    right_arm: NDArray[np.bool_]  # (J,) the right shoulder joint (right_shoulder role) and all below it
    head: NDArray[np.intp]  # the face role's joints (their mean: the head's dot); empty without them
    shoulders: tuple[int, int] | None  # (left, right)


@dataclass(frozen=True)
class _Handover:
    handover_id: str
    kind: str
    number: int  # 1-based among the take's handovers of its kind
    of: int
    start: int
    end: int
    transfer: int | None
    rot_world: tuple[float, float, float] | None


@dataclass(frozen=True)
class _Utterance:
    start_ns: int
    end_ns: int
    text: str


@dataclass(frozen=True)
class _Take:
    take_id: str
    title: str
    period_ns: int
    n_frames: int
    actors: tuple[_Actor, ...]
    phase: NDArray[np.object_] | None  # (F,) the frames' phase
    handover_of: NDArray[np.object_] | None  # (F,) handover id or None
    handovers: tuple[_Handover, ...]
    utterances: tuple[_Utterance, ...]

    @property
    def rate_hz(self) -> float:
        return 1e9 / self.period_ns


def _no_take(ds: Dataset, take: str) -> DatasetError:
    ids = ds.take_ids
    close = difflib.get_close_matches(take, ids, n=1)
    shown = ", ".join(ids[:30]) + (f", … and {len(ids) - 30} more" if len(ids) > 30 else "")
    hint = f" (did you mean {close[0]}?)" if close else ""
    return DatasetError(f"{ds.root}: no take {take!r}{hint}; its takes: {shown or 'none'}", path=ds.root)


def _subtree(parents: NDArray[np.intp], root: int) -> NDArray[np.bool_]:
    """``root`` and every joint below it (any storage order)."""
    out = np.zeros(len(parents), dtype=bool)
    out[root] = True
    while True:
        grown = out | ((parents >= 0) & out[np.maximum(parents, 0)])
        if (grown == out).all():
            return out
        out = grown


def _role_joint(names: list[str], role: str) -> int | None:
    for n in CAPTURY69.roles.get(role, []):
        if n in names:
            return names.index(n)
    return None


def _load_actor(ds: Dataset, take: str, actor: str, role: str) -> _Actor:
    sk = ds.skeleton(take, actor)
    names = sk.joint_names
    parents = np.array([j.parent for j in sk.joints], dtype=np.intp)
    hand = np.zeros(len(names), dtype=bool)
    hand[sorted(hand_joints(sk))] = True
    right = _role_joint(names, "right_shoulder")
    right_arm = _subtree(parents, right) if right is not None else np.zeros(len(names), dtype=bool)
    left = _role_joint(names, "left_shoulder")
    return _Actor(
        name=actor, role=role, positions=np.array(ds.positions(take, actor), dtype=np.float32),
        parents=parents, hand=hand, right_arm=right_arm,
        head=np.array([names.index(n) for n in CAPTURY69.roles["face"] if n in names], dtype=np.intp),
        shoulders=(left, right) if left is not None and right is not None else None,
    )


def _point(v: object) -> tuple[float, float, float] | None:
    """A region of transfer read from the table: three finite numbers, else ``None``."""
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64).ravel()
    return (float(a[0]), float(a[1]), float(a[2])) if a.shape == (3,) and np.isfinite(a).all() else None


def _load(ds: Dataset, take: str) -> _Take:
    if take not in ds.take_ids:
        raise _no_take(ds, take)
    entry = next(e for e in ds.manifest.takes if e.take.take_id == take)
    rec = entry.take
    actors = tuple(_load_actor(ds, take, a.name, a.role) for a in rec.actors)
    phase = handover_of = None
    if actors:
        labels = ds.arrow_frames(take, actors[0].name, ["phase", "handover_id"])
        phase = np.array(labels.column("phase").to_pylist(), dtype=object)
        handover_of = np.array(labels.column("handover_id").to_pylist(), dtype=object)
    table = ds.handovers()
    rows = checked_handovers(take, rec.n_frames, table[table["take_id"] == take], path=ds.root / HANDOVERS_TABLE)
    counts = rows["kind"].value_counts().to_dict()
    seen: dict[str, int] = {}
    handovers = []
    for r in rows.itertuples(index=False):
        seen[r.kind] = seen.get(r.kind, 0) + 1
        tf = None if r.transfer_frame is None or r.transfer_frame != r.transfer_frame else int(r.transfer_frame)
        handovers.append(_Handover(
            handover_id=str(r.handover_id), kind=str(r.kind), number=seen[r.kind], of=int(counts[r.kind]),
            start=int(r.start_frame), end=int(r.end_frame), transfer=tf, rot_world=_point(r.rot_world),
        ))
    utt = ds.utterances()
    utt = utt[utt["take_id"] == take].sort_values(["start_ns", "index"], kind="stable")
    utterances = tuple(
        _Utterance(int(u.start_ns), int(u.end_ns),
                   f"{u.speaker}: {u.text}" if isinstance(u.speaker, str) and u.speaker else str(u.text))
        for u in utt.itertuples(index=False)
    )
    try:
        name = activity_by_id(rec.activity_id).name if rec.activity_id else None
    except KeyError:
        name = None
    return _Take(
        take_id=take, title=f"{take} · {name}" if name else take, period_ns=rec.frame_period_ns,
        n_frames=rec.n_frames, actors=actors, phase=phase, handover_of=handover_of,
        handovers=tuple(handovers), utterances=utterances,
    )


# --- the plan: which frames, and what each says -------------------------------------------------
@dataclass
class RenderPlan:
    """What a render shows, frame by frame (``K`` frames of the picture).

    ``frames`` ``(K,)``: the take's frame shown in each picture frame; ``fps``: picture frames
    per second; ``captions``: the phase caption of each (``""`` where no handover is under way,
    else e.g. ``"hand-over 1/2: approach"``, ``"take-back 2/2: transfer"``); ``phases``: the
    phase of each (``"none"``, ``"approach"``, ``"transfer"``, ``"return"``, ``"segment"``);
    ``subtitles``: what is being said (``"speaker: text"``, several joined by ``" / "``;
    ``""`` in silence)."""

    take_id: str
    frames: NDArray[np.int64]
    fps: float
    rate_hz: float
    captions: list[str]
    phases: list[str]
    subtitles: list[str]
    size: tuple[int, int] = DEFAULT_SIZE

    @property
    def n_frames(self) -> int:
        return len(self.frames)


def _frames(take: _Take, fps: float | None, start: Moment | float | None,
            end: Moment | float | None) -> tuple[NDArray[np.int64], float]:
    rate = take.rate_hz
    if take.n_frames == 0:
        raise ExportError(f"take {take.take_id}: has no frames to render")
    fps = rate if fps is None else float(fps)
    if not (math.isfinite(fps) and 0 < fps <= rate * (1 + 1e-9)):
        raise ExportError(f"take {take.take_id}: fps must be above 0 and at most the take's rate ({rate:g} Hz), "
                          f"got {fps:g}")
    last = take.n_frames - 1
    begin = Moment(0, "f") if start is None else _moment(start)
    s = begin.frame(rate)
    e = last if end is None else min(_moment(end).frame(rate), last)
    if s < 0:
        raise ExportError(f"take {take.take_id}: start {begin} is before its first frame")
    if s > last:
        raise ExportError(f"take {take.take_id}: start {begin} is past its end ({last / rate:.2f} s, frame {last})")
    if e < s:
        raise ExportError(f"take {take.take_id}: end {_moment(end or 0.0)} is before start {begin}")
    step = rate / fps
    n = int(math.floor((e - s) / step + 1e-9)) + 1
    return (s + np.round(np.arange(n) * step)).astype(np.int64), fps


def _moment(m: Moment | float) -> Moment:
    return m if isinstance(m, Moment) else Moment(float(m), "s")


def _frame_states(take: _Take, frames: NDArray[np.int64]) -> tuple[list[str], list[str], list[_Handover | None]]:
    by_id = {h.handover_id: h for h in take.handovers}
    mark = int(round(TRANSFER_MARK_S * take.rate_hz))
    captions: list[str] = []
    phases: list[str] = []
    current: list[_Handover | None] = []
    for f in frames:
        hid = take.handover_of[f] if take.handover_of is not None else None
        h = by_id.get(hid) if isinstance(hid, str) else None
        if h is None:  # no label in the frames: the table's spans
            h = next((x for x in take.handovers if x.start <= f <= x.end), None)
        if h is None:
            captions.append("")
            phases.append("none")
            current.append(None)
            continue
        stored = str(take.phase[f]) if take.phase is not None and take.phase[f] is not None else "segment"
        if h.transfer is not None and abs(int(f) - h.transfer) <= mark:
            p = "transfer"
        elif stored in _PHASE_WORDS:
            p = stored
        else:
            p = "segment" if h.transfer is None else ("approach" if f < h.transfer else "return")
        phases.append(p)
        captions.append(f"{h.kind} {h.number}/{h.of}: {_PHASE_WORDS.get(p, p)}")
        current.append(h)
    return captions, phases, current


def _subtitles(take: _Take, frames: NDArray[np.int64]) -> list[str]:
    t = frames * take.period_ns
    out = [""] * len(frames)
    for u in take.utterances:
        lo, hi = np.searchsorted(t, u.start_ns, "left"), np.searchsorted(t, u.end_ns, "right")
        for k in range(lo, hi):
            out[k] = f"{out[k]} / {u.text}" if out[k] else u.text
    return out


def _plan(take: _Take, fps: float | None, start: Moment | float | None, end: Moment | float | None,
          size: tuple[int, int]) -> tuple[RenderPlan, list[_Handover | None]]:
    frames, fps = _frames(take, fps, start, end)
    captions, phases, current = _frame_states(take, frames)
    plan = RenderPlan(take_id=take.take_id, frames=frames, fps=fps, rate_hz=take.rate_hz, captions=captions,
                      phases=phases, subtitles=_subtitles(take, frames), size=size)
    return plan, current


def plan_render(dataset: str | Path | Dataset, take: str, *, fps: float | None = None,
                start: Moment | float | None = None, end: Moment | float | None = None,
                size: tuple[int, int] = DEFAULT_SIZE) -> RenderPlan:
    """What :func:`render_take` would draw, frame by frame, without drawing it (see
    :class:`RenderPlan`). Raises ``DatasetError`` for an unknown take (listing the takes) or a
    damaged dataset, ``ExportError`` for options that do not fit the take."""
    _check_size(size, ExportError)
    with reading_dataset(dataset, "render") as ds:
        loaded = _load(ds, take)
    return _plan(loaded, fps, start, end, size)[0]


# --- the camera -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Camera:
    right: NDArray[np.float64]  # (3,) picture right, world
    up: NDArray[np.float64]  # (3,) picture up
    towards: NDArray[np.float64]  # (3,) from the scene to the camera (depth: larger is nearer)
    floor_y: float
    centre: NDArray[np.float64]  # (3,) on the floor
    facing: NDArray[np.float64]  # (3,) the primary's mean facing, horizontal unit
    side: NDArray[np.float64]  # (3,) the primary's right, horizontal unit

    def project(self, p: NDArray[np.floating]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(..., 3)`` world points -> ``(..., 2)`` picture coordinates (m) and ``(...)`` depth."""
        m = np.stack([self.right, self.up, self.towards], axis=1)
        a = np.asarray(p, dtype=np.float64)
        q = (a.reshape(-1, 3) @ m).reshape(a.shape)
        return q[..., :2], q[..., 2]


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64] | None:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 and math.isfinite(n) else None


def _camera(take: _Take, frames: NDArray[np.int64]) -> _Camera:
    world_up = np.array([0.0, 1.0, 0.0])
    primary = next((a for a in take.actors if a.role == "primary"), take.actors[0] if take.actors else None)
    facing = np.array([0.0, 0.0, 1.0])
    if primary is not None and primary.shoulders is not None:
        lr = primary.positions[frames][:, primary.shoulders[0]] - primary.positions[frames][:, primary.shoulders[1]]
        f = np.cross(lr.astype(np.float64), world_up)
        f[:, 1] = 0.0
        mean = _unit(np.nanmean(f, axis=0)) if np.isfinite(f).all(axis=1).any() else None
        if mean is not None:
            facing = mean
    side = np.cross(facing, world_up)  # the primary's right
    az, el = math.radians(_AZIMUTH_DEG), math.radians(_ELEVATION_DEG)
    towards = math.cos(el) * (math.cos(az) * facing + math.sin(az) * side) + math.sin(el) * world_up
    right = np.cross(towards, world_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, towards)
    pts = np.concatenate([a.positions[frames].reshape(-1, 3) for a in take.actors]) if take.actors else np.zeros((0, 3))
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts):
        lowest = np.concatenate([np.nanmin(a.positions[frames][..., 1], axis=1) for a in take.actors])
        floor_y = float(np.nanpercentile(lowest, 1)) if np.isfinite(lowest).any() else 0.0
        centre = np.array([float(np.median(pts[:, 0])), floor_y, float(np.median(pts[:, 2]))])
    else:
        floor_y, centre = 0.0, np.zeros(3)
    return _Camera(right=right, up=up, towards=towards, floor_y=floor_y, centre=centre, facing=facing, side=side)


def _floor(cam: _Camera) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The floor's corners ``(4, 3)`` and grid lines ``(L, 2, 3)``: a square of
    :data:`_FLOOR_HALF_M` either side of the actors' centre, in the primary's facing and side
    axes, on a :data:`_GRID_M` grid."""
    g, m = _GRID_M, _FLOOR_HALF_M

    def at(f: float, s: float) -> NDArray[np.float64]:
        return cam.centre + f * cam.facing + s * cam.side

    corners = np.array([at(-m, -m), at(m, -m), at(m, m), at(-m, m)])
    ticks = np.arange(-m, m + g / 2, g)
    lines = [(at(f, -m), at(f, m)) for f in ticks] + [(at(-m, t), at(m, t)) for t in ticks]
    return corners, np.array(lines)


def _fit(lo: NDArray[np.float64], hi: NDArray[np.float64], box: tuple[float, float, float, float],
         size: tuple[int, int]) -> tuple[tuple[float, float], tuple[float, float]]:
    """The limits of axes that fill the picture (``size`` pixels) such that ``lo .. hi`` (2D
    picture metres, with a margin) fills the ``box`` (fractions ``x0, y0, x1, y1``) at one scale
    on both axes."""
    w, h = size
    x0, y0, x1, y1 = box
    c = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2 * 1.06, 0.25)
    bw, bh = (x1 - x0) * w, (y1 - y0) * h  # the box in pixels
    scale = min(bw / (2 * half[0]), bh / (2 * half[1]))  # pixels per metre
    # the box's centre in picture fractions maps to c
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return ((float(c[0] - cx * w / scale), float(c[0] + (1 - cx) * w / scale)),
            (float(c[1] - cy * h / scale), float(c[1] + (1 - cy) * h / scale)))


# --- drawing ------------------------------------------------------------------------------------------
def _rgba(colour: str) -> NDArray[np.float64]:
    from matplotlib.colors import to_rgba

    return np.array(to_rgba(colour))


def _fold(text: str, width: int, lines: int = 2) -> str:
    """``text`` on at most ``lines`` lines of ``width`` characters (cut with an ellipsis), control
    characters shown as spaces."""
    clean = re.sub(r"[\x00-\x1f\x7f-\x9f\u2028\u2029]", " ", text)
    folded = textwrap.wrap(clean, width=max(width, 8)) or [""]
    if len(folded) > lines:
        folded = folded[:lines]
        folded[-1] = folded[-1][: max(width - 1, 1)].rstrip() + "…"
    return "\n".join(folded)


def _polylines(parents: NDArray[np.intp], bones: NDArray[np.bool_]) -> NDArray[np.intp]:
    """The bones ``parent -> j`` of the joints ``j`` where ``bones`` is set, as chains of joint
    indices, each chain followed by -1 (a break in the line): one line per group of bones, drawn
    with joins where a bone continues its parent's."""
    kids: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        if p >= 0 and bones[j]:
            kids.setdefault(int(p), []).append(j)
    todo = [(p, j) for p, js in kids.items() if not (bones[p] and parents[p] >= 0) for j in js]
    out: list[int] = []
    while todo:
        p, j = todo.pop(0)
        chain = [p, j]
        while kids.get(j):
            first, *rest = kids[j]
            todo.extend((j, r) for r in rest)
            chain.append(first)
            j = first
        out += [*chain, -1]
    return np.array(out, dtype=np.intp)


#: A text drawn once: its top and left pixel, its colours times its alpha ``(h, w, 3)`` and one
#: less its alpha ``(h, w, 1)``.
_Piece = tuple[int, int, NDArray[np.floating], NDArray[np.floating]]


class _Sprites:
    """Texts drawn once each onto a transparent canvas of the picture's size and kept as RGBA
    pieces, then laid over the frames (a matplotlib text takes some 10 ms to draw: a caption or a
    subtitle is drawn once for all the frames that show it; the clock is laid out from one piece
    per character of its monospaced font)."""

    def __init__(self, size: tuple[int, int], dpi: float) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        w, h = size
        self._fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi, facecolor="none")
        self._canvas = FigureCanvasAgg(self._fig)
        self._cache: dict[tuple[str, str], _Piece | None] = {}

    def get(self, key: str, text: str, xy: tuple[float, float], **props: Any
            ) -> _Piece | None:
        """The piece of ``text`` drawn at ``xy`` (figure fractions) with ``props`` (``None`` when
        nothing shows), drawn on first use."""
        if (key, text) in self._cache:
            return self._cache[(key, text)]
        t = self._fig.text(*xy, text, parse_math=False, **props)
        self._canvas.draw()
        t.remove()
        buf = np.asarray(self._canvas.buffer_rgba())
        alpha = buf[..., 3]
        rows, cols = np.flatnonzero(alpha.any(axis=1)), np.flatnonzero(alpha.any(axis=0))
        piece = None
        if len(rows):
            y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
            a = buf[y0:y1, x0:x1, 3:4].astype(np.float32) / 255
            piece = (y0, x0, buf[y0:y1, x0:x1, :3].astype(np.float32) * a, 1 - a)
        self._cache[(key, text)] = piece
        return piece

    @staticmethod
    def paste(frame: NDArray[np.uint8], piece: _Piece | None,
              dx: int = 0) -> None:
        """Lay ``piece`` over ``frame`` (RGBA, in place), ``dx`` pixels to the right."""
        if piece is None:
            return
        y0, x0, rgb, inv = piece
        x0 += dx
        h, w = rgb.shape[:2]
        fh, fw = frame.shape[:2]
        if x0 < 0 or x0 + w > fw or y0 + h > fh:  # a clock wider than the picture: cut
            lo, hi = max(0, -x0), min(w, fw - x0)
            if hi <= lo:
                return
            rgb, inv, x0, w = rgb[:, lo:hi], inv[:, lo:hi], x0 + lo, hi - lo
            h = min(h, fh - y0)
            rgb, inv = rgb[:h], inv[:h]
        region = frame[y0 : y0 + h, x0 : x0 + w, :3]
        region[...] = (rgb + region * inv + 0.5).astype(np.uint8)


def _bone_groups(a: _Actor) -> list[tuple[NDArray[np.intp], float, bool]]:
    """An actor's bones as a few lines, each ``(chain, width in points, is the arm)``: the body,
    the hands (thin), and the robot participant's right arm apart (it takes the phase's colour).
    A bone ``parent -> j`` is a hand's when its parent is a hand joint (the wrist and below:
    the forearm ends at the wrist), the arm's from the shoulder on."""
    up = np.maximum(a.parents, 0)
    hand = a.hand[up]
    arm = a.right_arm[up] if a.role == "robot" else np.zeros_like(a.right_arm)
    groups = []
    for mask, width, is_arm in ((~hand & ~arm, 2.4, False), (hand & ~arm, 0.8, False),
                                (~hand & arm, 2.8, True), (hand & arm, 0.9, True)):
        chain = _polylines(a.parents, mask)
        if len(chain):
            groups.append((chain, width, is_arm))
    return groups


class _Scene:
    """The figure and its still background (floor, grid, timeline bar, title), drawn once;
    :meth:`frame` copies it back, draws the moving lines and markers straight with the canvas's
    renderer (their pixel coordinates computed for every frame at once) and lays the texts over."""

    def __init__(self, take: _Take, plan: RenderPlan, current: list[_Handover | None]) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.transforms import Bbox

        self.take, self.plan, self.current = take, plan, current
        w, h = plan.size
        self.dpi = dpi = 100.0 * w / 640.0  # text and lines scale with the width
        self.fig = fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi, facecolor=_BG)
        self.canvas = FigureCanvasAgg(fig)
        self.cam = _camera(take, plan.frames)
        self.ax = self._floor_axes()
        timeline = self._timeline_axes()
        self._groups = [_bone_groups(a) for a in take.actors]
        self._colour = [_PRIMARY if a.role == "primary" else _ROBOT for a in take.actors]

        # the still texts, and the pieces of the moving ones
        self._fs = fs = 10.0
        fig.text(0.015, 0.975, _fold(take.title, 70, 1), ha="left", va="top", fontsize=fs, color=_TEXT,
                 parse_math=False)
        self.sprites = _Sprites(plan.size, dpi)
        self._subtitle_chars = int(w / (fs * 1.1 * dpi / 72 * 0.6))
        self._clock_props = dict(ha="left", va="top", fontsize=fs, color=_TEXT, family="DejaVu Sans Mono")
        self._advance = self._char_advance()

        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(fig.bbox)
        self._renderer = self.canvas.get_renderer()
        self._to_px = self.ax.transData.get_matrix()  # picture metres -> pixels (an affine map)
        m = timeline.transData.get_matrix()
        self._cursor_px = (m[0, 0], m[0, 2], _TIMELINE_BOX[1] * h, _TIMELINE_BOX[3] * h)  # x scale, offset; y
        self._gc = self._graphics_context(Bbox.from_extents(0, _BAND_TOP * h, w, h))
        self._cursor_gc = self._graphics_context(None, colour=_CURSOR, width=1.5)
        self._precompute()

    def _floor_axes(self) -> Any:
        """Axes over the whole picture, at one scale such that the actors and their shadows fill
        :data:`_SCENE_BOX`, holding the floor and its grid; the timeline's band below."""
        from matplotlib.collections import LineCollection
        from matplotlib.patches import Polygon, Rectangle

        fig, cam, frames = self.fig, self.cam, self.plan.frames
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_axis_off()
        pts = []
        for a in self.take.actors:
            pos = a.positions[frames].reshape(-1, 3).astype(np.float64)
            flat = pos.copy()
            flat[:, 1] = cam.floor_y
            for q in (pos, flat):
                q2, _ = cam.project(q)
                pts.append(q2[np.isfinite(q2).all(axis=1)])
        allp = np.concatenate(pts) if pts else np.zeros((0, 2))
        if not len(allp):
            allp = np.zeros((1, 2))
        xlim, ylim = _fit(allp.min(axis=0), allp.max(axis=0), _SCENE_BOX, self.plan.size)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        corners, grid = _floor(cam)
        ax.add_patch(Polygon(cam.project(corners)[0], closed=True, facecolor=_FLOOR, edgecolor=_GRID, lw=1.0,
                             zorder=0))
        ax.add_collection(LineCollection(list(cam.project(grid)[0]), colors=_GRID, linewidths=0.6, zorder=1))
        fig.patches.append(Rectangle((0, 0), 1, _BAND_TOP, transform=fig.transFigure, facecolor=_BG, lw=0,
                                     zorder=10))
        return ax

    def _timeline_axes(self) -> Any:
        """The timeline of the span: its bar, each handover by phase, each transfer (the cursor
        moves: drawn per frame)."""
        tx0, ty0, tx1, ty1 = _TIMELINE_BOX
        tl = self.fig.add_axes((tx0, ty0, tx1 - tx0, ty1 - ty0))
        tl.set_axis_off()
        tl.set_zorder(11)
        first, last = int(self.plan.frames[0]), int(self.plan.frames[-1])
        tl.set_xlim(first - 0.5, max(last, first + 1) + 0.5)
        tl.set_ylim(0, 1)
        tl.axhspan(0.3, 0.7, color=_TRACK, lw=0)
        for hd in self.take.handovers:
            if hd.end < first or hd.start > last:
                continue
            if hd.transfer is None:
                tl.axvspan(hd.start - 0.5, hd.end + 0.5, 0.15, 0.85, color=_PHASE_COLOURS["segment"], lw=0)
                continue
            tl.axvspan(hd.start - 0.5, hd.transfer - 0.5, 0.15, 0.85, color=_PHASE_COLOURS["approach"], lw=0)
            tl.axvspan(hd.transfer - 0.5, hd.end + 0.5, 0.15, 0.85, color=_PHASE_COLOURS["return"], lw=0)
            tl.axvline(hd.transfer, 0, 1, color=_TRANSFER, lw=2.0)
        return tl

    def _graphics_context(self, clip: Any, colour: str = _TEXT, width: float = 1.0) -> Any:
        gc = self._renderer.new_gc()
        gc.set_capstyle("round")
        gc.set_joinstyle("round")
        gc.set_antialiased(True)
        gc.set_foreground(colour)
        gc.set_linewidth(width)
        if clip is not None:
            gc.set_clip_rectangle(clip)
        return gc

    def _char_advance(self) -> float:
        """The clock font's advance in pixels, as the canvas lays text out (monospaced: one for
        every character)."""
        from matplotlib.font_manager import FontProperties

        props = FontProperties(family="DejaVu Sans Mono", size=self._fs)
        width, _, _ = self.canvas.get_renderer().get_text_width_height_descent("0" * 10, props, ismath=False)
        return float(width) / 10

    def _px(self, p2: NDArray[np.float64]) -> NDArray[np.float64]:
        m = self._to_px
        return p2 @ m[:2, :2].T + m[:2, 2]

    def _precompute(self) -> None:
        """Every picture frame's lines in pixels: per actor ``(K, J, 2)`` and its mean depth
        ``(K,)`` (``-inf`` where unknown), the shadows' line ``(K, L, 2)`` (NaN breaks it), the
        heads ``(K, 2)`` per actor (NaN where unknown)."""
        frames = self.plan.frames
        self._actor_px, depth, shadows, self._head_px = [], [], [], []
        for a in self.take.actors:
            pos = a.positions[frames].astype(np.float64)  # (K, J, 3)
            p2, d = self.cam.project(pos)
            px = self._px(p2)
            self._actor_px.append(px)
            with np.errstate(all="ignore"):
                depth.append(np.nanmean(np.where(np.isfinite(d), d, np.nan), axis=1) if d.shape[1]
                             else np.full(len(frames), np.nan))
                self._head_px.append(px[:, a.head].mean(axis=1) if len(a.head) else np.full((len(frames), 2), np.nan))
            flat = pos.copy()
            flat[..., 1] = self.cam.floor_y
            chain = _polylines(a.parents, np.ones(len(a.parents), dtype=bool))
            sh = self._px(self.cam.project(flat)[0])[:, chain]
            sh[:, chain < 0] = np.nan
            shadows.append(sh)
        d = np.stack(depth, axis=1) if depth else np.zeros((len(frames), 0))
        self._depth = np.where(np.isfinite(d), d, -np.inf)
        self._shadow_px = np.concatenate(shadows, axis=1) if shadows else np.zeros((len(frames), 0, 2))

    def _line(self, xy: NDArray[np.float64], colour: str, width: float) -> None:
        from matplotlib.path import Path as MplPath
        from matplotlib.transforms import IdentityTransform

        self._gc.set_foreground(colour)
        self._gc.set_linewidth(width)
        self._renderer.draw_path(self._gc, MplPath(xy), IdentityTransform())

    def _marker(self, shape: Any, xy: NDArray[np.float64], radius_pt: float, colour: str) -> None:
        from matplotlib.colors import to_rgb
        from matplotlib.transforms import Affine2D

        r = radius_pt * self.dpi / 72
        self._gc.set_foreground("white")
        self._gc.set_linewidth(0.9)
        self._renderer.draw_path(self._gc, shape, Affine2D().scale(r).translate(float(xy[0]), float(xy[1])),
                                 to_rgb(colour))

    def frame(self, i: int) -> NDArray[np.uint8]:
        """Picture frame ``i``: the RGBA pixels of the canvas ``(H, W, 4)`` (valid until the next)."""
        from matplotlib.path import Path as MplPath
        from matplotlib.transforms import IdentityTransform

        plan = self.plan
        f = int(plan.frames[i])
        phase = plan.phases[i]
        self.canvas.restore_region(self._background)
        self._line(self._shadow_px[i], _SHADOW, 2.2)
        for k in np.argsort(self._depth[i], kind="stable"):  # the farthest first
            px = self._actor_px[k][i]
            for chain, width, is_arm in self._groups[k]:
                xy = px[chain]
                xy[chain < 0] = np.nan
                self._line(xy, _PHASE_COLOURS.get(phase, self._colour[k]) if is_arm else self._colour[k], width)
            head = self._head_px[k][i]
            if np.isfinite(head).all():
                self._marker(MplPath.unit_circle(), head, 4.5, self._colour[k])
        h = self.current[i]
        if phase == "transfer" and h is not None and h.rot_world is not None:
            star = self._px(self.cam.project(np.array(h.rot_world))[0])
            self._marker(MplPath.unit_regular_star(5, 0.381966), star, 10.0, _TRANSFER)
        sx, ox, y0, y1 = self._cursor_px
        x = sx * f + ox
        self._renderer.draw_path(self._cursor_gc, MplPath(np.array([[x, y0], [x, y1]])), IdentityTransform())
        buf = np.asarray(self.canvas.buffer_rgba())
        self._texts(buf, i, f)
        return buf

    def _texts(self, buf: NDArray[np.uint8], i: int, f: int) -> None:
        plan, sp, fs = self.plan, self.sprites, self._fs
        if plan.captions[i]:
            colour = _PHASE_COLOURS[plan.phases[i]]
            sp.paste(buf, sp.get(f"caption{colour}", plan.captions[i], _CAPTION_XY, ha="center", va="center",
                                 fontsize=fs * 1.25, color="white", weight="bold",
                                 bbox=dict(boxstyle="round,pad=0.35", facecolor=colour, lw=0)))
        if plan.subtitles[i]:
            sp.paste(buf, sp.get("subtitle", _fold(plan.subtitles[i], self._subtitle_chars), _SUBTITLE_XY,
                                 ha="center", va="bottom", fontsize=fs * 1.1, color="white", linespacing=1.2,
                                 bbox=dict(boxstyle="round,pad=0.3", facecolor=_SUBTITLE_BG, lw=0)))
        clock = f"{f / self.take.rate_hz:6.2f} s  f{f:>5d}"
        w = plan.size[0]
        left = 0.985 * w - len(clock) * self._advance
        for k, ch in enumerate(clock):
            if ch != " ":
                sp.paste(buf, sp.get("clock", ch, (0.5, 0.975), **self._clock_props),
                         dx=int(round(left + k * self._advance - 0.5 * w)))

    def close(self) -> None:
        self.fig.clear()


# --- writers --------------------------------------------------------------------------------------------
class _GifWriter:
    """A GIF written frame by frame: one global palette (255 colours and a transparent index),
    each frame after the first only the rectangle that changed, its unchanged pixels
    transparent (the last frame shows through), looping for ever. Frame times are kept to the
    GIF's 10 ms steps without drift (25 fps: 40 ms each)."""

    def __init__(self, fh: IO[bytes], size: tuple[int, int], fps: float, samples: Sequence[NDArray[np.uint8]]) -> None:
        self._fh, self._fps = fh, fps
        self._palette, self._lut = _palette(samples)
        self._prev: NDArray[np.uint32] | None = None
        self._n = 0
        w, h = size
        screen = b"GIF89a" + w.to_bytes(2, "little") + h.to_bytes(2, "little") + bytes([0xF7, 0, 0])
        loop = b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"  # loop for ever
        fh.write(screen + self._palette.tobytes() + loop)

    def write(self, rgba: NDArray[np.uint8]) -> None:
        from PIL import GifImagePlugin, Image

        v = rgba.view(np.uint32)[..., 0]  # R | G << 8 | B << 16 | A << 24 (little-endian)
        x0, y0 = 0, 0
        if self._prev is None:
            self._prev = v.copy()
            idx = self._index(v)
        else:
            diff = v != self._prev
            rows, cols = np.flatnonzero(diff.any(axis=1)), np.flatnonzero(diff.any(axis=0))
            if len(rows):
                y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
            else:
                y1, x1 = 1, 1  # the same picture: one transparent pixel keeps the timing
            changed = diff[y0:y1, x0:x1]
            idx = np.full(changed.shape, _TRANSPARENT, dtype=np.uint8)
            idx[changed] = self._index(v[y0:y1, x0:x1][changed])  # the changed pixels only
            self._prev[...] = v
        cs = round(100 * (self._n + 1) / self._fps) - round(100 * self._n / self._fps)
        self._n += 1
        im = Image.frombytes("P", (idx.shape[1], idx.shape[0]), idx.tobytes())
        for chunk in GifImagePlugin.getdata(im, (x0, y0), duration=max(cs, 1) * 10, transparency=_TRANSPARENT,
                                            disposal=1):
            self._fh.write(chunk)

    def _index(self, v: NDArray[np.uint32]) -> NDArray[np.uint8]:
        return self._lut[((v >> 3) & 0x1F) | ((v >> 6) & 0x3E0) | ((v >> 9) & 0x7C00)]

    def close(self) -> None:
        self._fh.write(b";")


#: The palette index of a GIF frame's unchanged pixels.
_TRANSPARENT = 255


def _palette(samples: Sequence[NDArray[np.uint8]]) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """255 colours (``(256, 3)``, the last one the transparent index's) from sample frames
    (median cut, every colour of the scene kept), and the lookup table from 5-bit RGB
    (``r | g << 5 | b << 10``) to the nearest of them."""
    from PIL import Image
    from scipy.spatial import cKDTree

    rgb = np.concatenate([s[..., :3].reshape(-1, 3) for s in samples])
    named = np.array([np.round(_rgba(c)[:3] * 255) for c in
                      (_BG, _FLOOR, _GRID, _SHADOW, _TEXT, _PRIMARY, _ROBOT, _SUBTITLE_BG, _TRACK, _CURSOR,
                       "#ffffff", *_PHASE_COLOURS.values())], dtype=np.uint8)
    free = _TRANSPARENT - len(named)
    img = Image.fromarray(rgb.reshape(1, -1, 3))
    q = img.quantize(colors=free, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    pal = np.array((q.getpalette() or [])[: 3 * free], dtype=np.uint8).reshape(-1, 3)
    palette = np.zeros((256, 3), dtype=np.uint8)
    palette[: len(named)] = named
    palette[len(named) : len(named) + len(pal)] = pal
    grid = np.arange(32, dtype=np.float64) * 8 + 3.5  # the middle of each 5-bit step
    b, g, r = np.meshgrid(grid, grid, grid, indexing="ij")  # key = r | g << 5 | b << 10
    used = palette[: len(named) + len(pal)].astype(np.float64)
    _, nearest = cKDTree(used).query(np.stack([r.ravel(), g.ravel(), b.ravel()], axis=1))
    lut = nearest.astype(np.uint8)
    n5 = named.astype(np.int64) >> 3
    lut[n5[:, 0] | n5[:, 1] << 5 | n5[:, 2] << 10] = np.arange(len(named))  # the scene's colours exact
    return palette, lut


class _Mp4Writer:
    """An MP4 from raw frames piped to ffmpeg: matplotlib's ffmpeg path and codec
    (``rcParams["animation.ffmpeg_path"]``, ``["animation.codec"]``, H.264 by default, with the
    ``veryfast`` preset), 4:2:0 colour, as most players take."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float, final: Path) -> None:
        """Write ``path`` (a temporary name); messages name ``final``, the file asked for."""
        import matplotlib
        from matplotlib.animation import FFMpegWriter

        w, h = size
        self._path = final
        codec = str(matplotlib.rcParams["animation.codec"])
        args = [str(FFMpegWriter.bin_path()), "-hide_banner", "-loglevel", "error", "-y",
                "-f", "rawvideo", "-pix_fmt", "rgba", "-s", f"{w}x{h}", "-framerate", f"{fps:g}", "-i", "pipe:",
                "-an", "-vcodec", codec, "-pix_fmt", "yuv420p",
                *(["-preset", "veryfast"] if codec in ("h264", "libx264") else []), "-f", "mp4", str(path)]
        try:
            self._proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE)
        except OSError as e:
            raise ExportError(f"{final}: ffmpeg cannot be started ({e.strerror or e})", path=final) from None

        # a thread feeds the pipe, so that the next frames are drawn while ffmpeg encodes
        self._queue: queue.Queue[bytes | None] = queue.Queue(maxsize=8)
        self._broken = False
        self._thread = threading.Thread(target=self._feed, name="hands-data render: ffmpeg", daemon=True)
        self._thread.start()

    def _feed(self) -> None:
        stdin = self._proc.stdin
        assert stdin is not None
        while (frame := self._queue.get()) is not None:
            if not self._broken:
                try:
                    stdin.write(frame)
                except OSError:  # ffmpeg has stopped: the frames left are dropped
                    self._broken = True
        try:
            stdin.close()
        except OSError:
            self._broken = True

    def write(self, rgba: NDArray[np.uint8]) -> None:
        if self._broken:
            self._fail()
        self._queue.put(np.ascontiguousarray(rgba).tobytes())

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join()
        if self._proc.wait() != 0 or self._broken:
            self._fail()

    def abort(self) -> None:
        """Stop ffmpeg and the thread (after a failure: the file is thrown away)."""
        self._broken = True
        self._proc.kill()
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self._proc.wait()

    def _fail(self) -> None:
        self.abort()
        err = self._proc.stderr.read() if self._proc.stderr is not None else b""
        tail = err.decode("utf-8", "replace").strip().splitlines()[-3:]
        code = self._proc.returncode
        raise ExportError(f"{self._path}: ffmpeg failed: {' | '.join(tail) or f'exit code {code}'}", path=self._path)


# --- the command ------------------------------------------------------------------------------------
@dataclass
class RenderResult:
    """A written picture: ``path``, ``n_frames``, ``size`` (width, height), ``size_bytes``, the
    ``plan`` it drew, and ``regions``: where the caption, subtitles, scene and timeline lie,
    as pixel boxes ``(left, top, right, bottom)`` of the picture."""

    path: Path
    n_frames: int
    size: tuple[int, int]
    size_bytes: int
    plan: RenderPlan
    regions: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)


def _regions(size: tuple[int, int]) -> dict[str, tuple[int, int, int, int]]:
    w, h = size
    return {name: (int(x0 * w), int((1 - y1) * h), int(math.ceil(x1 * w)), int(math.ceil((1 - y0) * h)))
            for name, (x0, y0, x1, y1) in _REGIONS.items()}


def _check_out(out: Path, force: bool) -> str:
    suffix = out.suffix.lower()
    if suffix not in RENDER_FORMATS:
        raise ExportError(f"{out}: a render is written as {' or '.join(RENDER_FORMATS)}, not {suffix or 'no suffix'}",
                          path=out)
    here = container_of(out.parent)
    if here is not None:
        raise OutputPlaceError(f"{out}: inside {here[1]} ({here[0]}), where hands-data writes only its own "
                               "files; write the picture outside it", path=out)
    if out.is_symlink():
        raise OutputPlaceError(f"{out}: is a symbolic link; give the file it points to, or another name", path=out)
    if out.is_dir():
        raise OutputExistsError(f"{out}: is a folder, not a file to write", path=out)
    if out.exists() and not force:
        raise OutputExistsError(f"{out}: exists; replacing it was not asked for", path=out, remedy="force")
    if suffix == ".mp4" and not ffmpeg_available():
        raise ExportError(f"{out}: an MP4 needs ffmpeg, which matplotlib does not find (install ffmpeg, or set "
                          "rcParams['animation.ffmpeg_path']); write a .gif instead, which needs no ffmpeg", path=out)
    return suffix


def _samples(scene: _Scene, plan: RenderPlan) -> list[NDArray[np.uint8]]:
    """Picture frames to choose a GIF's palette from: the first, and the first of each phase
    and of each subtitle state."""
    picks = {0}
    for values in (plan.phases, [bool(s) for s in plan.subtitles]):
        seen: set[object] = set()
        for i, v in enumerate(values):
            if v not in seen:
                seen.add(v)
                picks.add(i)
    return [scene.frame(i).copy() for i in sorted(picks)]


def render_take(
    dataset: str | Path | Dataset,
    take: str,
    out: str | Path,
    *,
    fps: float | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
    start: Moment | float | None = None,
    end: Moment | float | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> RenderResult:
    """Draw a take of a converted dataset as a GIF or an MP4 (``out``'s suffix) and return what
    was written (see the module's docstring for what is drawn).

    ``fps``: picture frames per second, at most the take's rate (its default; 12.5 for a 25 Hz
    take shows every other frame, at the same speed); ``size``: (width, height) in pixels;
    ``start`` / ``end``: the span, a :class:`Moment` or seconds (``end`` inclusive, past the
    take's end meaning its end); ``force``: replace an existing file; ``progress(done, total)``
    after every frame.

    Written atomically (a temporary file beside ``out``, renamed when complete). Raises
    ``OutputExistsError`` (remedy ``force``) when ``out`` exists, ``OutputPlaceError`` for a
    place inside a dataset, split or output folder, ``ExportError`` for another suffix, options
    that do not fit the take, or an MP4 without ffmpeg, ``DatasetError`` for an unknown take
    (listing the takes) and ``MissingExtraError`` without matplotlib (the ``plots`` extra).
    """
    out = Path(out)
    _require_matplotlib()
    _check_size(size, ExportError)
    suffix = _check_out(out, force)
    if suffix == ".mp4" and (size[0] % 2 or size[1] % 2):
        raise ExportError(f"{out}: an MP4 (H.264, 4:2:0) needs an even width and height, not {size[0]}x{size[1]}",
                          path=out)
    with reading_dataset(dataset, "render") as ds:  # the arrays are copied: the lock is held for the read only
        loaded = _load(ds, take)
    plan, current = _plan(loaded, fps, start, end, size)
    scene = _Scene(loaded, plan, current)
    total = plan.n_frames
    try:
        with atomic_path(out) as tmp:
            if suffix == ".gif":
                with open(tmp, "wb") as fh:
                    gif = _GifWriter(fh, size, plan.fps, _samples(scene, plan))
                    for i in range(total):
                        gif.write(scene.frame(i))
                        if progress is not None:
                            progress(i + 1, total)
                    gif.close()
            else:
                mp4 = _Mp4Writer(tmp, size, plan.fps, out)
                try:
                    for i in range(total):
                        mp4.write(scene.frame(i))
                        if progress is not None:
                            progress(i + 1, total)
                    mp4.close()
                except BaseException:
                    mp4.abort()
                    raise
    finally:
        scene.close()
    return RenderResult(path=out, n_frames=total, size=size, size_bytes=out.stat().st_size, plan=plan,
                        regions=_regions(size))
