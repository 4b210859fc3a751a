"""Handover events, per-frame labels and the window rows of one take.

A window is named by its **last observed frame** ``t_o`` (column ``frame``), which is also the
frame of its canonical transform. The three tasks of the reference models share it:

* timing (spec §4.1): ``x = h[t_o-T+1 : t_o+1]``, label ``y = 1`` iff ``t_o`` is in
  ``[t_on, t_tr]`` of an event; valid for ``T-1 <= t_o <= F-1``;
* rot (§3.2): the same past window (human and robot), for ``t_o`` in ``[t_on, t_tr)`` of an
  event, target the event's region of transfer;
* trajectory (§2.1): predicted frame ``t = t_o + 1``, past ``[t-T, t)``, future ``[t, t+T)``;
  valid when ``T <= t`` and ``t + (l-1) + T <= F`` so that the ``l``-step rollout's windows
  exist (``T-1 <= t_o <= F-T-l``).

Windows never leave their take: near the take's edges there are simply no windows (no padding).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from hands_data.errors import SplitError
from hands_data.split.features import TakeFeatures, to_canonical_points, to_canonical_vectors
from hands_data.store.checks import checked_handovers

__all__ = ["STATES", "KIND_STATE", "TakeEvents", "checked_handovers", "take_events", "window_frames", "TakeWindows",
           "take_windows", "window_labels"]

#: Handover states of the spec: 0 idle, 1 handing in (hand-over), 2 taking away (take-back).
STATES = ("idle", "handing_in", "taking_away")
KIND_STATE = {"hand-over": 1, "take-back": 2}


@dataclass(frozen=True)
class TakeEvents:
    """Events of one take (E of them) and per-frame labels (F frames).

    Events: ``handover_id``, ``kind`` (str), ``state`` (1/2), ``t_on``, ``t_tr``, ``t_end``
    (one past the last frame), ``transfer_source``, ``active_hand`` (Left/Right), ``p_world``
    ``(E, 3)`` palm midpoint at ``t_tr`` and ``q_world`` ``(E, 3)`` unit giver->receiver.
    Frames: ``state`` ``(F,)`` int8, ``timing_label`` ``(F,)`` uint8, ``event`` ``(F,)`` int32
    (index of the event holding the frame, -1 outside).
    """

    handover_id: list[str]
    kind: list[str]
    state: NDArray[np.int8]
    t_on: NDArray[np.int64]
    t_tr: NDArray[np.int64]
    t_end: NDArray[np.int64]
    transfer_source: list[str]
    active_hand: list[str]
    p_world: NDArray[np.float64]
    q_world: NDArray[np.float64]
    frame_state: NDArray[np.int8]
    frame_timing: NDArray[np.uint8]
    frame_event: NDArray[np.int32]


def take_events(take_id: str, n_frames: int, handovers: pd.DataFrame, feats: TakeFeatures) -> TakeEvents:
    """Events and per-frame labels of one take from its rows of ``handovers.parquet``.

    ``t_on = start_frame``, ``t_end = end_frame + 1`` (the table's end frame is inclusive),
    ``t_tr`` the table's transfer frame; where it has none, the frame of the run where the EE is
    nearest to the nearer user palm (``transfer_source = "nearest-palm"``). The user's active
    hand is the palm nearer the EE at ``t_tr``. Hand-over: giver = the robot participant's right
    palm, receiver = the active palm; take-back: the reverse. Raises ``DatasetError`` for rows
    that :func:`hands_data.store.checks.checked_handovers` refuses (``check_dataset`` has
    refused them already where the dataset was checked).
    """
    h = checked_handovers(take_id, n_frames, handovers)
    e = len(h)
    ids = [str(x) for x in h["handover_id"]]
    kinds = [str(x) for x in h["kind"]]
    state = np.array([KIND_STATE[k] for k in kinds], dtype=np.int8)
    t_on = h["start_frame"].to_numpy(dtype=np.int64)
    t_end = h["end_frame"].to_numpy(dtype=np.int64) + 1
    tf = h["transfer_frame"].to_numpy(dtype=np.float64)
    ee = feats.ee.astype(np.float64)
    palms = feats.user_palms.astype(np.float64)
    t_tr = np.empty(e, dtype=np.int64)
    source: list[str] = []
    for k in range(e):
        if np.isfinite(tf[k]):
            t_tr[k] = int(tf[k])
            source.append(str(h["transfer_source"].iloc[k]) if "transfer_source" in h else "annotated")
        else:
            a, b = t_on[k], t_end[k]
            d = np.linalg.norm(palms[a:b] - ee[a:b, None, :], axis=-1).min(axis=1)
            t_tr[k] = a + int(np.argmin(d))
            source.append("nearest-palm")
    p = np.zeros((e, 3))
    q = np.zeros((e, 3))
    hands: list[str] = []
    for k in range(e):
        f = int(t_tr[k])
        side = int(np.argmin(np.linalg.norm(palms[f] - ee[f], axis=-1)))
        hands.append(("Left", "Right")[side])
        user = palms[f, side]
        robot = feats.robot_palm[f].astype(np.float64)
        giver, receiver = (robot, user) if state[k] == 1 else (user, robot)
        p[k] = 0.5 * (giver + receiver)
        d = receiver - giver
        dist = float(np.linalg.norm(d))
        if dist == 0:
            raise SplitError(f"take {take_id}: handover {ids[k]}: the palms coincide at the transfer frame "
                             f"{f}; no giver->receiver direction")
        q[k] = d / dist
    fs = np.zeros(n_frames, dtype=np.int8)
    ft = np.zeros(n_frames, dtype=np.uint8)
    fe = np.full(n_frames, -1, dtype=np.int32)
    for k in range(e):
        fs[t_on[k]:t_end[k]] = state[k]
        fe[t_on[k]:t_end[k]] = k
        ft[t_on[k]:t_tr[k] + 1] = 1
    return TakeEvents(
        handover_id=ids, kind=kinds, state=state, t_on=t_on, t_tr=t_tr, t_end=t_end,
        transfer_source=source, active_hand=hands, p_world=p, q_world=q,
        frame_state=fs, frame_timing=ft, frame_event=fe,
    )


def window_frames(task: str, t_o: NDArray[np.int64], window: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(a, b)``: the half-open frame range ``[a, b)`` a task's window reads, for last
    observed frames ``t_o``: ``trajectory`` ``[t_o-T+1, t_o+T+1)`` (past and future),
    ``rot``/``timing`` ``[t_o-T+1, t_o+1)``."""
    a = t_o - window + 1
    b = t_o + (window + 1 if task == "trajectory" else 1)
    return a, b


@dataclass(frozen=True)
class TakeWindows:
    """Window rows of one take: ``frame`` (t_o, int64) and one bool flag per task."""

    frame: NDArray[np.int64]
    flags: dict[str, NDArray[np.bool_]]


def take_windows(n_frames: int, events: TakeEvents, tasks: Sequence[str], *, window: int,
                 stride: int, rollout: int) -> TakeWindows:
    """The windows of one take (module docstring). The timing and trajectory windows sit on the
    grid ``t_o = T-1 + k*stride``; the rot windows at ``t_on + k*stride`` inside ``[t_on, t_tr)``
    (those before ``T-1`` do not fit and are dropped)."""
    grid = np.arange(window - 1, n_frames, stride, dtype=np.int64)
    cand = [grid] if ("timing" in tasks or "trajectory" in tasks) else []
    rot_frames = np.zeros(0, dtype=np.int64)
    if "rot" in tasks and len(events.t_on):
        rot_frames = np.concatenate([
            np.arange(a, b, stride, dtype=np.int64) for a, b in zip(events.t_on, events.t_tr, strict=True)
        ])
        rot_frames = rot_frames[rot_frames >= window - 1]
        cand.append(rot_frames)
    frames = np.unique(np.concatenate(cand)) if cand else np.zeros(0, dtype=np.int64)
    on_grid = np.isin(frames, grid)
    flags = {
        "trajectory": on_grid & (frames <= n_frames - window - rollout) if "trajectory" in tasks
        else np.zeros(len(frames), dtype=bool),
        "rot": np.isin(frames, rot_frames) if "rot" in tasks else np.zeros(len(frames), dtype=bool),
        "timing": on_grid.copy() if "timing" in tasks else np.zeros(len(frames), dtype=bool),
    }
    keep = flags["trajectory"] | flags["rot"] | flags["timing"]
    return TakeWindows(frame=frames[keep], flags={k: v[keep] for k, v in flags.items()})


def window_labels(t_o: NDArray[np.int64], feats: TakeFeatures, events: TakeEvents) -> dict[str, NDArray]:
    """Per-window labels (canonical frame of ``t_o``): ``state``, ``next_state`` (-1 at the
    last frame), ``timing_label``, ``event``, ``next_ee`` ``(W, 3)`` (NaN at the last frame) and
    ``rot_p``/``rot_q`` ``(W, 3)`` of the event holding ``t_o`` (NaN outside events)."""
    n = len(feats.ee)
    canon = feats.canon[t_o].astype(np.float64)
    origin, yaw = canon[:, :3], canon[:, 3]
    has_next = t_o + 1 < n
    nxt = np.minimum(t_o + 1, n - 1)
    next_ee = to_canonical_points(feats.ee[nxt], origin, yaw)
    next_ee[~has_next] = np.nan
    next_state = np.where(has_next, events.frame_state[nxt], -1).astype(np.int8)
    ev = events.frame_event[t_o]
    inside = ev >= 0
    rot_p = np.full((len(t_o), 3), np.nan)
    rot_q = np.full((len(t_o), 3), np.nan)
    if inside.any():
        rot_p[inside] = to_canonical_points(events.p_world[ev[inside]], origin[inside], yaw[inside])
        rot_q[inside] = to_canonical_vectors(events.q_world[ev[inside]], yaw[inside])
    return {
        "state": events.frame_state[t_o], "next_state": next_state,
        "timing_label": events.frame_timing[t_o], "event": ev.astype(np.int32),
        "next_ee": next_ee, "rot_p": rot_p, "rot_q": rot_q,
    }
