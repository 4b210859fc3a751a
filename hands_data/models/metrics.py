"""The paper's metrics, on plain numpy arrays (spec §2.8, §3.5, §4.3). No torch.

Conventions: positions in metres in, errors in cm out; angles in rad. Per-activity values are
pooled over the samples (frames) of each activity; ``overall_micro`` pools every sample,
``overall_macro`` is the mean of the per-activity values, and ``event_mean`` the mean of
per-event means (where events are given). Fractions are reported with their ``k/n``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Event",
    "EventOutcome",
    "Pooled",
    "TimingTrace",
    "angle_error",
    "event_outcomes",
    "false_alarms",
    "frame_counts",
    "kn",
    "meae",
    "pool",
    "rot_metrics",
    "timing_metrics",
    "trajectory_metrics",
    "yaw_pitch",
]


def kn(k: int, n: int) -> str:
    """``"k/n (p %)"``, e.g. ``"11/12 (91.7 %)"``; ``"0/0 (n/a)"`` for ``n = 0``."""
    return f"{k}/{n} ({100.0 * k / n:.1f} %)" if n else f"{k}/{n} (n/a)"


@dataclass(frozen=True)
class Pooled:
    """A per-sample value pooled per activity."""

    per_activity: dict[str, float]
    n: dict[str, int]
    overall_micro: float | None
    overall_macro: float | None
    event_mean: dict[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "per_activity": self.per_activity, "n": self.n, "overall_micro": self.overall_micro,
            "overall_macro": self.overall_macro, "event_mean": self.event_mean,
        }


def pool(values: ArrayLike, activity: ArrayLike, event: ArrayLike | None = None) -> Pooled:
    """Pool ``values (N,)`` by ``activity (N,)``; ``event (N,)`` ids add the event-mean variant."""
    v = np.asarray(values, dtype=np.float64)
    a = np.asarray(activity).astype(str)
    if v.shape != a.shape:
        raise ValueError(f"values {v.shape} and activity {a.shape} differ in shape")
    acts = sorted(set(a.tolist()))
    per = {act: float(v[a == act].mean()) for act in acts}
    n = {act: int(np.count_nonzero(a == act)) for act in acts}
    ev_mean = None
    if event is not None:
        e = np.asarray(event)
        ev_mean = {}
        for act in acts:
            sel = a == act
            ids = np.unique(e[sel])
            ev_mean[act] = float(np.mean([v[sel & (e == i)].mean() for i in ids]))
    return Pooled(
        per, n, float(v.mean()) if len(v) else None,
        float(np.mean(list(per.values()))) if per else None, ev_mean,
    )


def trajectory_metrics(
    pred: ArrayLike, true: ArrayLike, activity: ArrayLike, event: ArrayLike | None = None
) -> dict[str, Pooled]:
    """End-effector errors for predictions ``(N, 3)`` against ground truth ``(N, 3)``, metres.

    ``mae_cm``: Euclidean error (primary); ``mae_axis_cm``: mean absolute error over the 3 axes
    (about half the Euclidean one for isotropic errors).
    """
    d = np.asarray(pred, dtype=np.float64) - np.asarray(true, dtype=np.float64)
    return {
        "mae_cm": pool(100.0 * np.linalg.norm(d, axis=-1), activity, event),
        "mae_axis_cm": pool(100.0 * np.abs(d).mean(axis=-1), activity, event),
    }


_UP = {"x": 0, "y": 1, "z": 2}


def yaw_pitch(q: ArrayLike, up_axis: str = "y") -> tuple[NDArray, NDArray]:
    """Yaw and pitch (rad) of directions ``(N, 3)``; for ``y`` up ``yaw = atan2(q_x, q_z)``,
    ``pitch = asin(q_y)`` (other up axes: the same with the axes shifted cyclically)."""
    u = _UP[up_axis]
    a, b = (u + 2) % 3, (u + 1) % 3
    v = np.asarray(q, dtype=np.float64)
    v = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return np.arctan2(v[..., a], v[..., b]), np.arcsin(np.clip(v[..., u], -1.0, 1.0))


def angle_error(q_hat: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Angle (rad) between predicted directions (normalised here) and unit targets ``(N, 3)``."""
    qh = np.asarray(q_hat, dtype=np.float64)
    qh = qh / np.linalg.norm(qh, axis=-1, keepdims=True)
    qq = np.asarray(q, dtype=np.float64)
    qq = qq / np.linalg.norm(qq, axis=-1, keepdims=True)
    return np.arccos(np.clip((qh * qq).sum(axis=-1), -1.0, 1.0))


def meae(q_hat: ArrayLike, q: ArrayLike, up_axis: str = "y") -> NDArray[np.float64]:
    """Mean Euler-angle error per sample (rad): ``mean(|wrap(yaw_hat - yaw)|, |pitch_hat - pitch|)``."""
    yh, ph = yaw_pitch(q_hat, up_axis)
    y, p = yaw_pitch(q, up_axis)
    dyaw = np.abs((yh - y + np.pi) % (2 * np.pi) - np.pi)
    return 0.5 * (dyaw + np.abs(ph - p))


def rot_metrics(pred: ArrayLike, true: ArrayLike, activity: ArrayLike, *, up_axis: str = "y") -> dict[str, Pooled]:
    """ROT errors for ``(N, 6)`` predictions and targets ``[p (m), q (direction)]``.

    ``mae_cm``: ``|p_hat - p| * 100``; ``angle_rad``: geodesic angle of the directions (primary
    orientation metric); ``meae_rad``: the yaw/pitch "mean Euler angle error".
    """
    ph = np.asarray(pred, dtype=np.float64)
    pt = np.asarray(true, dtype=np.float64)
    return {
        "mae_cm": pool(100.0 * np.linalg.norm(ph[:, :3] - pt[:, :3], axis=-1), activity),
        "angle_rad": pool(angle_error(ph[:, 3:6], pt[:, 3:6]), activity),
        "meae_rad": pool(meae(ph[:, 3:6], pt[:, 3:6], up_axis), activity),
    }


@dataclass(frozen=True)
class Event:
    """A handover event of a take, frames: ``[t_on, t_end)``, transfer at ``t_tr``."""

    t_on: int
    t_tr: int
    t_end: int


@dataclass(frozen=True)
class EventOutcome:
    """The timing model on one event: first detection ``f`` (or ``None``) and its scores."""

    t_on: int
    detection: int | None
    correct: bool
    hit: bool

    @property
    def onset_error(self) -> int | None:
        """``|f - t_on|`` in frames, ``None`` without a detection."""
        return None if self.detection is None else abs(self.detection - self.t_on)


def _first_crossing(prob: NDArray, lo: int, hi: int, threshold: float, debounce: int) -> int | None:
    """First frame ``f`` in ``[lo, hi]`` with ``prob[f : f + debounce] >= threshold``."""
    above = prob >= threshold
    for f in range(max(lo, 0), min(hi, len(prob) - 1) + 1):
        if f + debounce <= len(prob) and above[f : f + debounce].all():
            return f
    return None


def event_outcomes(
    prob: ArrayLike, events: Sequence[Event], *, threshold: float, tol: int, T: int, debounce: int = 1
) -> list[EventOutcome]:
    """Per event of one take (sorted by onset): the first detection ``f`` and its scores.

    Search window ``[max(prev_event_end, t_on - 2T), t_tr]`` (both ends included); ``f`` = the
    first frame there with ``p >= threshold`` (held ``debounce`` frames); correct iff ``f``
    exists and ``|f - t_on| <= tol``. ``hit``: any ``p >= threshold`` in ``[t_on - tol, t_tr]``.
    """
    p = np.asarray(prob, dtype=np.float64)
    out = []
    prev_end = 0
    for ev in sorted(events, key=lambda e: e.t_on):
        lo = max(prev_end, ev.t_on - 2 * T)
        f = _first_crossing(p, lo, ev.t_tr, threshold, debounce)
        correct = f is not None and abs(f - ev.t_on) <= tol
        seg = p[max(ev.t_on - tol, 0) : ev.t_tr + 1]
        out.append(EventOutcome(ev.t_on, f, bool(correct), bool((seg >= threshold).any())))
        prev_end = ev.t_end
    return out


def false_alarms(
    prob: ArrayLike, events: Sequence[Event], *, threshold: float, tol: int, T: int
) -> tuple[int, int]:
    """``(gaps with an alarm, gaps)`` over the idle gaps of at least ``2T`` frames.

    A gap is a maximal stretch outside every event; an alarm is an upward crossing of the
    threshold (``p[f] >= threshold > p[f - 1]``, or ``p[f] >= threshold`` at the start of the
    take) inside it, not counting the last ``tol`` frames before an event's onset, where a
    detection scores as correct.
    """
    p = np.asarray(prob, dtype=np.float64)
    n = len(p)
    busy = np.zeros(n, dtype=bool)
    evs = sorted(events, key=lambda e: e.t_on)
    for ev in evs:
        busy[ev.t_on : ev.t_end] = True
    above = p >= threshold
    rising = above & ~np.r_[False, above[:-1]]
    rising[0] = above[0] if n else False
    gaps = alarms = 0
    t = 0
    while t < n:
        if busy[t]:
            t += 1
            continue
        start = t
        while t < n and not busy[t]:
            t += 1
        if t - start >= 2 * T:
            gaps += 1
            stop = t - tol if t < n else t  # a gap that ends in an onset loses its last tol frames
            if rising[start:max(stop, start)].any():
                alarms += 1
    return alarms, gaps


def frame_counts(prob: ArrayLike, labels: ArrayLike, threshold: float) -> tuple[int, int, int, int]:
    """``(tp, fp, tn, fn)`` of ``prob >= threshold`` against ``labels`` in ``{0, 1}``."""
    pred = np.asarray(prob) >= threshold
    y = np.asarray(labels).astype(bool)
    return (
        int(np.count_nonzero(pred & y)), int(np.count_nonzero(pred & ~y)),
        int(np.count_nonzero(~pred & ~y)), int(np.count_nonzero(~pred & y)),
    )


@dataclass(frozen=True)
class TimingTrace:
    """One take's timing predictions: probability and label per frame, its events, activity."""

    activity: str
    prob: NDArray[np.float64]
    labels: NDArray[np.int64]
    events: tuple[Event, ...]


def _ratio(k: int, n: int) -> float | None:
    return k / n if n else None


def _timing_block(
    outcomes: list[EventOutcome], counts: Sequence[int], fa: Sequence[int], ms_per_frame: float
) -> dict[str, Any]:
    n = len(outcomes)
    correct = sum(o.correct for o in outcomes)
    hit = sum(o.hit for o in outcomes)
    tp, fp, tn, fn = counts
    total = tp + fp + tn + fn
    tpr, tnr = _ratio(tp, tp + fn), _ratio(tn, tn + fp)
    rates = [r for r in (tpr, tnr) if r is not None]
    errs = [o.onset_error * ms_per_frame for o in outcomes if o.onset_error is not None]
    return {
        "n_events": n,
        "event_acc": _ratio(correct, n), "event_acc_kn": kn(correct, n),
        "event_hit_acc": _ratio(hit, n), "event_hit_acc_kn": kn(hit, n),
        "frame_acc": _ratio(tp + tn, total),
        "balanced_acc": sum(rates) / len(rates) if len(rates) == 2 else None,
        "f1": _ratio(2 * tp, 2 * tp + fp + fn),
        "false_alarm_rate": _ratio(fa[0], fa[1]), "false_alarm_kn": kn(fa[0], fa[1]),
        "onset_error_ms_mean": float(np.mean(errs)) if errs else None,
        "onset_error_ms_median": float(np.median(errs)) if errs else None,
    }


def timing_metrics(
    traces: Sequence[TimingTrace], *, threshold: float, tol: int, T: int, fps: float, debounce: int = 1
) -> dict[str, Any]:
    """Per-activity and overall timing metrics: ``{"per_activity": {act: block}, "overall_micro":
    block, "overall_macro": {metric: mean over activities}}``.

    A block holds ``n_events``, ``event_acc`` (primary) and ``event_hit_acc`` with their ``k/n``
    strings, ``frame_acc``, ``balanced_acc``, ``f1``, ``false_alarm_rate`` and the onset error
    (ms) of the detected events; undefined values (no events, one class only) are ``None``.
    """
    outs: dict[str, list[EventOutcome]] = {}
    counts: dict[str, NDArray[np.int64]] = {}
    fas: dict[str, NDArray[np.int64]] = {}
    for tr in traces:
        outs.setdefault(tr.activity, []).extend(
            event_outcomes(tr.prob, tr.events, threshold=threshold, tol=tol, T=T, debounce=debounce)
        )
        counts[tr.activity] = counts.get(tr.activity, 0) + np.array(frame_counts(tr.prob, tr.labels, threshold))
        fas[tr.activity] = fas.get(tr.activity, 0) + np.array(
            false_alarms(tr.prob, tr.events, threshold=threshold, tol=tol, T=T)
        )
    ms = 1000.0 / fps
    blocks = {
        act: _timing_block(outs[act], counts[act].tolist(), fas[act].tolist(), ms) for act in sorted(outs)
    }
    micro = _timing_block(
        [o for act in sorted(outs) for o in outs[act]],
        np.sum(list(counts.values()), axis=0).tolist() if counts else [0, 0, 0, 0],
        np.sum(list(fas.values()), axis=0).tolist() if fas else [0, 0], ms,
    )
    macro = {}
    for key in ("event_acc", "event_hit_acc", "frame_acc", "balanced_acc", "f1"):
        vals = [b[key] for b in blocks.values() if b[key] is not None]
        macro[key] = float(np.mean(vals)) if vals else None
    return {"per_activity": blocks, "overall_micro": micro, "overall_macro": macro}
