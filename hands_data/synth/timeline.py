"""A take's timeline: claps, hand-over/take-back segments with the paper's timing, the
primary's palm keyframes, finger curls, utterances and the audio clock (no motion or audio)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import CAPTURY_FRAME_PERIOD_NS, NS_PER_S
from hands_data.domain.records import Activity, activity_by_id
from hands_data.synth.records import PlannedHandover, Speaker, Timeline
from hands_data.synth.seeds import streams

__all__ = [
    "HANDOVER_DURATION_MEAN_S",
    "HANDOVER_DURATION_STD_S",
    "HANDOVER_DURATION_MIN_S",
    "PHRASES",
    "draw_handover_durations",
    "as_activity",
    "plan_take",
]

#: Handover segment durations (robot hand starts moving .. back at rest), from the paper.
HANDOVER_DURATION_MEAN_S = 2.244
HANDOVER_DURATION_STD_S = 0.854
HANDOVER_DURATION_MIN_S = 0.8

_V = TypeVar("_V")  # a keyframe's value: a place name or a curl fraction

_CLAP_GAP_S = (0.4, 0.6)  # between successive claps of a triplet

#: What is said, and its syllable count (which sets the length of the sound).
PHRASES = {
    "ready": 2, "here you go": 3, "thank you": 2, "thanks": 1, "okay": 2, "got it": 2,
    "i'm done": 2, "can I have it back": 5, "here": 1, "done": 1, "let's start": 2,
}


def draw_handover_durations(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """``n`` segment durations (s): a shifted gamma with the paper's mean and standard deviation
    (2.244 +- 0.854 s) and a hard minimum of 0.8 s (right-skewed, like human timing)."""
    mean_excess = HANDOVER_DURATION_MEAN_S - HANDOVER_DURATION_MIN_S
    k = mean_excess**2 / HANDOVER_DURATION_STD_S**2
    theta = HANDOVER_DURATION_STD_S**2 / mean_excess
    return HANDOVER_DURATION_MIN_S + rng.gamma(k, theta, size=n)


def as_activity(activity: str | Activity) -> Activity:
    """The catalogue entry of ``activity`` (an id or the entry itself)."""
    return activity if isinstance(activity, Activity) else activity_by_id(activity)


def plan_take(
    activity: str | Activity = "mount-mic",
    *,
    seed: int | Sequence[int] = 0,
    repetitions: int | None = 3,
    duration_s: float | None = None,
    activity_duration_s: tuple[float, float] = (4.0, 8.0),
    pause_s: tuple[float, float] = (1.0, 2.0),
    frame_period_ns: int = CAPTURY_FRAME_PERIOD_NS,
) -> Timeline:
    """The seeded timeline of one take (see :class:`Timeline`); cheap, no motion or audio.

    With ``duration_s`` the take lasts exactly that long and holds as many hand-over/take-back
    cycles as fit (``repetitions`` is then a maximum, ``None`` for no maximum).
    ``activity_duration_s``: range of the time the primary does the activity in each cycle;
    ``pause_s``: range of the still times before the claps, between cycles and at the end.
    """
    act = as_activity(activity)
    if repetitions is not None and repetitions < 0:
        raise ValueError(f"repetitions must be >= 0, got {repetitions}")
    if activity_duration_s[0] <= 0 or activity_duration_s[1] < activity_duration_s[0]:
        raise ValueError(f"activity_duration_s must be 0 < lo <= hi, got {activity_duration_s}")
    if pause_s[0] < 0.2 or pause_s[1] < pause_s[0]:
        raise ValueError(f"pause_s must be 0.2 <= lo <= hi, got {pause_s}")
    rng = np.random.default_rng(streams(seed)[0])
    keys = _Keys(rng)

    t = rng.uniform(*pause_s)
    if rng.random() < 0.7:
        keys.utter.append((max(0.2, t - 0.9), "primary", "ready" if rng.random() < 0.6 else "let's start"))
    t = keys.clap_block(t)
    claps_len = 2 * 1.0 + 3 * _CLAP_GAP_S[1]  # rise + claps + lower, at most
    end_block_len = pause_s[1] + claps_len + pause_s[1]  # pause + claps + tail, at most

    rep = 0
    while True:
        if repetitions is not None and rep >= repetitions:
            break
        if duration_s is not None and (t + pause_s[1] + 2 * 5.5 + 2.5 + activity_duration_s[1]
                                       + end_block_len > duration_s):
            break
        rep += 1
        t = keys.cycle(t + rng.uniform(*pause_s), rep, activity_duration_s)  # pause before the robot moves

    t += rng.uniform(*pause_s)
    if duration_s is not None:
        t = max(t, duration_s - (claps_len + pause_s[1]))  # end claps land near the end
    t = keys.clap_block(t)
    if rng.random() < 0.5:
        keys.utter.append((t + 0.2, "primary", "done"))
    t_end = t + rng.uniform(*pause_s)
    period = frame_period_ns / NS_PER_S
    n_frames = int(np.floor(t_end / period + 1e-9)) + 1
    if duration_s is not None and n_frames <= round(duration_s / period):
        n_frames = int(round(duration_s / period))  # exactly as long as asked
        t_end = (n_frames - 1) * period
    keys.end(t_end)
    cues = _cues(keys.utter, t_end, rng)

    offset_s = rng.uniform(0.5, 3.0)
    drift = rng.uniform(10.0, 80.0) * (1 if rng.random() < 0.5 else -1)
    return Timeline(
        activity_id=act.activity_id, t_end=t_end, n_frames=n_frames,
        frame_period_ns=frame_period_ns, claps=tuple(keys.claps), clap_half_widths=tuple(keys.halves),
        handovers=tuple(keys.handovers), activity=tuple(keys.activity),
        right_keys=tuple(_monotone(keys.right)), left_keys=tuple(_monotone(keys.left)),
        primary_curl_keys=tuple(_monotone(keys.p_curl)), robot_curl_keys=tuple(_monotone(keys.r_curl)),
        utterances=tuple(cues), offset_s=float(offset_s), drift_ppm=float(drift),
        audio_tail_s=float(rng.uniform(0.5, 2.0)),
    )


class _Keys:
    """A timeline's keyframes and events as :func:`plan_take` lays them out in time, drawn
    from ``rng``: the primary's palm places (``right``, ``left``), finger curls of the
    primary's and the robot's right hands (fraction of a full fist), utterances ``(start,
    speaker, text)`` (their ends are drawn last), claps and their half widths, the segments
    and the activity intervals."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.right: list[tuple[float, str]] = [(0.0, "side")]
        self.left: list[tuple[float, str]] = [(0.0, "side")]
        self.p_curl: list[tuple[float, float]] = [(0.0, 0.2)]
        self.r_curl: list[tuple[float, float]] = [(0.0, 0.6)]  # the robot holds the object at the start
        self.utter: list[tuple[float, Speaker, str]] = []
        self.claps: list[float] = []
        self.halves: list[float] = []
        self.handovers: list[PlannedHandover] = []
        self.activity: list[tuple[float, float]] = []

    def clap_block(self, t: float) -> float:
        """Three claps from ``t``: the hands rise to the pre-clap place, clap, and lower; the end."""
        rng = self.rng
        rise = rng.uniform(0.7, 1.0)
        gaps = rng.uniform(*_CLAP_GAP_S, size=2)
        lower = rng.uniform(0.7, 1.0)
        h = [gaps[0] / 2, min(gaps) / 2, gaps[1] / 2]
        c1 = t + rise + h[0]
        cs = [c1, c1 + gaps[0], c1 + gaps[0] + gaps[1]]
        pre_start, pre_end = cs[0] - h[0], cs[2] + h[2]
        for keys in (self.right, self.left):
            keys += [(t, "side"), (pre_start, "preclap"), (pre_end, "preclap"),
                     (pre_end + lower, "side")]
        self.p_curl.extend([(t, 0.2), (pre_start, 0.05), (pre_end, 0.05), (pre_end + lower, 0.2)])
        self.claps.extend(cs)
        self.halves.extend(h)
        return pre_end + lower

    def cycle(self, t: float, rep: int, activity_duration_s: tuple[float, float]) -> float:
        """Repetition ``rep``, the robot starting to move at ``t``: hand-over, the activity,
        take-back; the time both hands are done."""
        rng = self.rng
        d1, d2 = draw_handover_durations(rng, 2)
        rho1, rho2 = rng.uniform(0.45, 0.55, size=2)
        dw1, dw2 = min(0.3, 0.25 * d1), min(0.3, 0.25 * d2)
        m = rng.uniform(0.7, 1.1, size=4)  # primary's move times
        jit = rng.uniform(-0.03, 0.03, size=(2, 3))
        ho_end, act_start = self._hand_over(t, rep, d1, rho1, dw1, m[:2], tuple(jit[0]))
        return self._take_back(ho_end, act_start, rep, d2, rho2, dw2, m[2:], tuple(jit[1]),
                               activity_duration_s)

    def _hand_over(self, ho_start: float, rep: int, d1: float, rho1: float, dw1: float,
                   m: NDArray[np.float64], jit: tuple[float, float, float]) -> tuple[float, float]:
        """The hand-over (the robot brings the object to the primary's right hand); its end and
        the activity's start."""
        rng, right = self.rng, self.right
        ho_tr = ho_start + rho1 * d1
        ho_end = ho_start + d1
        arrive = ho_tr - dw1 / 2
        depart = max(right[-1][0], arrive - m[0])
        k_ho = len(self.handovers)
        self.handovers.append(PlannedHandover("hand-over", rep, ho_start, ho_tr, ho_end, dw1, jit))
        right += [(depart, "side"), (arrive, f"meet:{k_ho}"), (ho_tr + dw1 / 2, f"meet:{k_ho}")]
        act_start = ho_tr + dw1 / 2 + m[1]
        right.append((act_start, "act"))
        self.p_curl += [(arrive - 0.35, 0.2), (ho_tr - 0.1, 0.05), (ho_tr + 0.2, 0.6)]
        self.r_curl += [(ho_tr, 0.6), (ho_tr + 0.3, 0.15)]
        if rng.random() < 0.8:
            self.utter.append((ho_tr - rng.uniform(0.6, 1.0), "robot",
                               "here you go" if rng.random() < 0.7 else "here"))
        if rng.random() < 0.7:
            self.utter.append((ho_tr + rng.uniform(0.2, 0.5), "primary",
                               "thank you" if rng.random() < 0.6 else "thanks"))
        return ho_end, act_start

    def _take_back(self, ho_end: float, act_start: float, rep: int, d2: float, rho2: float,
                   dw2: float, m: NDArray[np.float64], jit: tuple[float, float, float],
                   activity_duration_s: tuple[float, float]) -> float:
        """The activity, then take-back (the robot takes the object back); the time both hands
        are done."""
        rng, right = self.rng, self.right
        act_end = act_start + rng.uniform(*activity_duration_s)
        tb_tr = act_end + m[0] + dw2 / 2
        tb_start = tb_tr - rho2 * d2
        if tb_start < ho_end + 0.3:  # never overlap two segments
            shift = ho_end + 0.3 - tb_start
            act_end, tb_tr, tb_start = act_end + shift, tb_tr + shift, tb_start + shift
        tb_end = tb_start + d2
        self.activity.append((act_start, act_end))
        k_tb = len(self.handovers)
        self.handovers.append(PlannedHandover("take-back", rep, tb_start, tb_tr, tb_end, dw2, jit))
        right += [(act_end, "act"), (tb_tr - dw2 / 2, f"meet:{k_tb}"),
                  (tb_tr + dw2 / 2, f"meet:{k_tb}")]
        back = tb_tr + dw2 / 2 + m[1]
        right.append((back, "side"))
        self.p_curl += [(tb_tr - 0.05, 0.6), (tb_tr + 0.3, 0.2)]
        self.r_curl += [(tb_tr - 0.35, 0.15), (tb_tr - 0.1, 0.05), (tb_tr + 0.2, 0.6)]
        if rng.random() < 0.6:
            self.utter.append((act_end - 0.3, "primary", ("i'm done", "okay", "done")[rng.integers(3)]))
        elif rng.random() < 0.5:
            self.utter.append((tb_start - 0.2, "robot", "can I have it back"))
        if rng.random() < 0.6:
            self.utter.append((tb_tr + rng.uniform(0.3, 0.6), "robot",
                               "got it" if rng.random() < 0.5 else "thank you"))
        return max(tb_end, back)

    def end(self, t_end: float) -> None:
        """Close every keyframe list at the take's end."""
        self.right.append((t_end, "side"))
        self.left.append((t_end, "side"))
        self.p_curl.append((t_end, self.p_curl[-1][1]))
        self.r_curl.append((t_end, self.r_curl[-1][1]))


def _cues(utter: list[tuple[float, Speaker, str]], t_end: float,
          rng: np.random.Generator) -> list[tuple[float, float, Speaker, str]]:
    """The utterances' cues ``(start, end, speaker, text)``: lengths from syllables; any that
    would overlap the one before or outlast the take is dropped."""
    cues: list[tuple[float, float, Speaker, str]] = []
    for start, speaker, text in sorted(utter, key=lambda x: x[0]):
        dur = PHRASES[text] * rng.uniform(0.17, 0.24) + 0.1
        if cues and start < cues[-1][1] + 0.1:
            continue
        if start + dur > t_end:
            continue
        cues.append((start, start + dur, speaker, text))
    return cues


def _monotone(keys: list[tuple[float, _V]]) -> list[tuple[float, _V]]:
    """Keys sorted by time, stable (a key at the same time as the one before stays after it)."""
    return sorted(keys, key=lambda k: k[0])
