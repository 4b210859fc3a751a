"""Both actors' motions for a timeline: the standing primary (placements, the activity's
oscillation, the claps, arm IK, gaze, fingers) and the seated robot participant who reaches
for each handover; both built in the primary's body frame, which then sways and turns on the
floor with the primary's pelvis (``_PelvisPath``), taking the robot participant along."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hands_data.domain.conventions import NS_PER_S
from hands_data.domain.motion import Motion
from hands_data.domain.records import Activity
from hands_data.synth.ik import arm_ik
from hands_data.synth.maths import keyed, rot_deg, unit, window
from hands_data.synth.poses import (
    seated_legs,
    set_fingers,
    set_look,
    slow_noise,
    standing_legs,
    yaw_pitch_deg,
)
from hands_data.synth.records import ParticipantSpec, Timeline
from hands_data.synth.skeleton import ScaledSkeleton, fk_frames, make_motion, scaled_skeleton

__all__ = ["Motions", "make_motions"]

_CLAP_OPEN_M = 0.22  # palm distance between claps
_CLAP_CLOSED_M = 0.03  # palm distance at a clap (two palm joint centres through the hands)

# motion range amplitudes (half the peak-to-peak extent of the main stroke), metres
_AMPLITUDE_M = {"small": 0.03, "medium": 0.10, "large": 0.25}
# per activity: main stroke axis, secondary axis (0.35 x amplitude) in the primary's body frame
# (x left, y up, z forward), stroke frequency in Hz
_STROKES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float], float]] = {
    "mount-mic": ((0, 1, 0), (1, 0, 0), 1.2),
    "sunscreen-face": ((1, 0, 0), (0, 1, 0), 1.5),
    "lotion-chest": ((1, 0, 0), (0, 1, 0), 0.9),
    "shampoo-hair": ((1, 0, 0), (0, 1, 0), 1.8),
    "wash-torso": ((0, 1, 0), (1, 0, 0), 0.6),
    "blow-dry-hair": ((0, 1, 0), (1, 0, 0), 0.5),
    "picture-low": ((0, 1, 0), (1, 0, 0), 0.6),
    "picture-high": ((0, 1, 0), (1, 0, 0), 0.6),
    "hammer-nail": ((0, 1, 0), (0, 0, 1), 2.0),
    "clean-window": ((1, 0, 0), (0, 1, 0), 0.8),
    "paint-wall-low": ((0, 1, 0), (1, 0, 0), 0.5),
    "paint-wall-high": ((0, 1, 0), (1, 0, 0), 0.5),
}
_DEFAULT_STROKE_HZ = {"small": 1.2, "medium": 0.9, "large": 0.5}

# the pelvis path on the floor: peak heading (degrees) and peak shift along the body's x (left)
# and z (forward) axes (metres), each the sum of a slow and a less slow sinusoid (Hz)
_PATH_PEAK = ((10.0, 15.0), (0.02, 0.04), (0.015, 0.03))
_PATH_HZ = ((0.03, 0.08), (0.10, 0.25))


def _identity(n_frames: int, n_joints: int) -> NDArray[np.float64]:
    return np.broadcast_to(np.eye(3), (n_frames, n_joints, 3, 3)).copy()


@dataclass
class Motions:
    """Both actors' motions, and each planned segment's transfer point (world, metres)."""

    primary: Motion
    robot: Motion
    transfer_points: list[tuple[float, float, float]]


@dataclass(frozen=True)
class _PelvisPath:
    """How the primary's pelvis sways and turns on the floor over a take: a heading (degrees
    about +Y) and a shift in the floor plane (metres, along the body frame's x and z), each
    a sum of two sinusoids. Rows of ``amp``/``hz``/``phase`` ``(3, 2)``: heading, x, z; the
    peak of a row is at most the sum of its amplitudes. The turn is about the vertical through
    the pelvis (the body frame's origin); there is no vertical shift, so the feet stay on the
    floor."""

    amp: NDArray[np.float64]
    hz: NDArray[np.float64]
    phase: NDArray[np.float64]

    @classmethod
    def draw(cls, rng: np.random.Generator) -> _PelvisPath:
        """A seeded path: peaks of 10-15 degrees of heading, 2-4 cm to the side and 1.5-3 cm
        forward and back (at most 5 cm in all), frequencies 0.03-0.08 and 0.10-0.25 Hz."""
        peak = np.array([rng.uniform(lo, hi) for lo, hi in _PATH_PEAK])
        share = rng.uniform(0.4, 1.0, size=(3, 2))
        hz = np.stack([rng.uniform(lo, hi, size=3) for lo, hi in _PATH_HZ], axis=1)
        phase = rng.uniform(0.0, 2 * np.pi, size=(3, 2))
        return cls(amp=peak[:, None] * share / share.sum(axis=1, keepdims=True), hz=hz, phase=phase)

    def at(self, t: np.ndarray) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The turn ``(F, 3, 3)`` and the shift ``(F, 3)`` (body frame) at times ``t`` ``(F,)`` (s)."""
        s = (np.sin(2 * np.pi * self.hz[None] * t[:, None, None] + self.phase[None]) * self.amp[None]).sum(axis=-1)
        shift = np.stack([s[:, 1], np.zeros(t.shape[0]), s[:, 2]], axis=-1)
        return rot_deg("Y", s[:, 0]), shift


@dataclass
class _Pose:
    """An actor's motion being built (body frame): local rotations ``(F, J, 3, 3)``, root
    positions ``(F, 3)`` and the world joint positions of the frame-0 pose ``(J, 3)``."""

    skel: ScaledSkeleton
    rot: NDArray[np.float64]
    root: NDArray[np.float64]
    rest: NDArray[np.float64]


@dataclass(frozen=True)
class _Places:
    """The primary's palm places and the body points the rest is placed by (body frame)."""

    side_r: NDArray[np.float64]
    side_l: NDArray[np.float64]
    clap_c: NDArray[np.float64]
    half_open: float
    act_c: NDArray[np.float64]
    act_n: NDArray[np.float64]
    head: NDArray[np.float64]
    sh_r: NDArray[np.float64]
    hip_r: NDArray[np.float64]
    hip_c: NDArray[np.float64]

    def palm(self, name: str, right: bool, meets: Sequence[NDArray[np.float64]]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Position and normal of a palm keyframe place (``side``, ``preclap``, ``act``, ``meet:<i>``)."""
        if name == "side":
            return (self.side_r, _EX) if right else (self.side_l, -_EX)
        if name == "preclap":
            return (self.clap_c - self.half_open * _EX, _EX) if right else (self.clap_c + self.half_open * _EX, -_EX)
        if name == "act":
            return self.act_c, self.act_n
        k = int(name.split(":")[1])
        return meets[k], -_UP


@dataclass
class _Seated(_Pose):
    """The robot participant's pose, with its chest's turn, its left axis, its palms' rest
    places on the thighs and the right palm's normals at rest and at a meeting point."""

    chest_rot: NDArray[np.float64]
    left: NDArray[np.float64]
    rest_palm: dict[str, NDArray[np.float64]]
    n_rest: NDArray[np.float64]
    n_meet: NDArray[np.float64]


_UP = np.array([0.0, 1.0, 0.0])
_EX = np.array([1.0, 0.0, 0.0])
_SPINE = ("Spine", "Spine1", "Spine2", "Spine3", "Spine4")


def make_motions(plan: Timeline, act: Activity, primary: ParticipantSpec, robot: ParticipantSpec,
                 rng: np.random.Generator) -> Motions:
    """Both actors' motions for a timeline; everything is built in the primary's body frame
    (x left, y up, z forward, floor at y = 0), which at the end follows the primary's pelvis
    path (a sway and turn on the floor) and the take's placement in the world."""
    period = plan.frame_period_ns / NS_PER_S
    t = np.arange(plan.n_frames) * period
    sp, sr = scaled_skeleton(primary.scale), scaled_skeleton(robot.scale)

    # ---- placement in the world (applied to both roots at the end, after the pelvis path)
    yaw0 = rng.uniform(-5.0, 5.0)
    place_rot = rot_deg("Y", yaw0)
    place_pos = np.array([rng.uniform(-0.05, 0.05), 0.0, rng.uniform(-0.05, 0.05)])

    p = _standing_primary(sp, t, rng)
    places = _primary_places(p, act, primary.scale, rng)
    r = _seated_robot(sr, plan, t, places, rng)
    centres, meets_p, meets_r = _meeting_points(plan, act, p, r, places, primary.scale)
    palms = _primary_palm_targets(plan, act, t, places, meets_p, primary.scale, rng)
    _primary_arms_gaze_fingers(plan, act, t, p, places, palms, rng)
    _robot_arms_gaze_fingers(plan, t, r, meets_r, palms[0], rng)

    # ---- into the world: the body frame follows the pelvis path, then the placement; both
    # actors move with it, so the robot participant keeps its place at the primary's right hip
    # (drawn last: the motion in the body frame is the one of the same seed without the path)
    path = _PelvisPath.draw(rng)
    turn, shift = path.at(t)
    to_world = place_rot @ turn  # (F, 3, 3)
    p.rot[:, 0] = to_world @ p.rot[:, 0]
    r.rot[:, 0] = to_world @ r.rot[:, 0]
    p_root = np.einsum("fab,fb->fa", to_world, p.root) + shift @ place_rot.T + place_pos
    r_root = np.einsum("fab,fb->fa", to_world, r.root) + shift @ place_rot.T + place_pos
    transfer_points: list[tuple[float, float, float]] = []
    for h, m in zip(plan.handovers, centres, strict=True):
        turn_h, shift_h = path.at(np.array([h.transfer]))  # at the transfer instant, between frames
        x, y, z = (float(v) for v in place_rot @ (turn_h[0] @ m + shift_h[0]) + place_pos)
        transfer_points.append((x, y, z))
    return Motions(
        primary=make_motion(sp, p.rot, p_root, plan.frame_period_ns, "primary"),
        robot=make_motion(sr, r.rot, r_root, plan.frame_period_ns, "robot"),
        transfer_points=transfer_points,
    )


def _standing_primary(sp: ScaledSkeleton, t: np.ndarray, rng: np.random.Generator) -> _Pose:
    """The primary standing, breathing and swaying (spine), feet on the floor."""
    f = t.shape[0]
    rp = _identity(f, len(sp.names))
    standing_legs(rp, sp)
    sway_x = slow_noise(rng, t, 1.2, (0.08, 0.25))
    sway_z = slow_noise(rng, t, 0.8, (0.08, 0.25))
    breath = 0.5 * np.sin(2 * np.pi * rng.uniform(0.2, 0.3) * t + rng.uniform(0, 2 * np.pi))
    for k, name in enumerate(_SPINE):
        bx = sway_x / 5 + (breath if 1 <= k <= 3 else 0.0)
        rp[:, sp.i(name)] = rot_deg("X", bx) @ rot_deg("Z", sway_z / 5)
    feet = fk_frames(sp, rp[:1], np.zeros((1, 3)))[1][0]
    root_y = -0.5 * (feet[sp.i("LeftToeBase"), 1] + feet[sp.i("RightToeBase"), 1])
    p_root = np.broadcast_to(np.array([0.0, root_y, 0.0]), (f, 3)).copy()
    rest_p = fk_frames(sp, rp[:1], p_root[:1])[1][0]  # places are taken from the frame-0 pose
    return _Pose(sp, rp, p_root, rest_p)


def _primary_places(p: _Pose, act: Activity, sc: float, rng: np.random.Generator) -> _Places:
    """The primary's places (body frame), from its frame-0 pose; ``sc``: its scale."""
    sp, rest_p = p.skel, p.rest
    sh_r, sh_l = rest_p[sp.i("RightArm")], rest_p[sp.i("LeftArm")]
    side_r = sh_r + np.array([-0.035, -0.555, 0.05]) * sc
    side_l = sh_l + np.array([0.035, -0.555, 0.05]) * sc
    chest = rest_p[sp.i("Spine3")]
    head = rest_p[sp.i("Head")]
    clap_c = chest + np.array([0.0, -0.02, 0.30]) * sc
    half_open = _CLAP_OPEN_M * sc / 2
    if act.height is None:
        act_c, act_n = side_r, _EX
    else:
        base = chest if act.height.value == "torso" else head + np.array([0.0, 0.03, 0.0]) * sc
        if act.distance is not None and act.distance.value == "on-body":
            surface = 0.11 if act.height.value == "torso" else 0.10
            act_c = np.array([-0.05 * sc, base[1], base[2] + (surface + rng.uniform(0.05, 0.10)) * sc])
            act_n = np.array([0.0, 0.0, -1.0])
        else:
            lift = -0.08 * sc if act.height.value == "head" else 0.0  # top of a large stroke ~ head top
            act_c = np.array([-0.15 * sc, base[1] + lift, rng.uniform(0.36, 0.46) * sc])
            act_n = np.array([0.0, 0.0, 1.0])
    return _Places(side_r=side_r, side_l=side_l, clap_c=clap_c, half_open=half_open, act_c=act_c,
                   act_n=act_n, head=head, sh_r=sh_r, hip_r=rest_p[sp.i("RightUpLeg")],
                   hip_c=rest_p[sp.i("Hips")])


def _seated_robot(sr: ScaledSkeleton, plan: Timeline, t: np.ndarray, places: _Places,
                  rng: np.random.Generator) -> _Seated:
    """The robot participant seated behind-right; its right shoulder at the primary's hip
    height, ~20 cm to the right of the primary's right hip joint, pelvis turned out, chest
    turned back forward; its hands resting on its thighs."""
    f = t.shape[0]
    hip_r, hip_c = places.hip_r, places.hip_c
    yaw_pelvis = rng.uniform(-61.0, -49.0)
    yaw_chest = rng.uniform(4.0, 16.0)
    lean = rng.uniform(2.0, 6.0)
    shoulder_target = np.array([
        hip_r[0] - 0.20 - rng.uniform(-0.02, 0.02),
        hip_c[1] + rng.uniform(-0.015, 0.015),
        hip_c[2] - 0.23 + rng.uniform(-0.02, 0.02),
    ])
    rr = _identity(f, len(sr.names))
    rr[:, 0] = rot_deg("Y", yaw_pelvis)
    twist = (yaw_chest - yaw_pelvis) / 5
    r_breath = 0.5 * np.sin(2 * np.pi * rng.uniform(0.2, 0.3) * t + rng.uniform(0, 2 * np.pi))
    r_sway = slow_noise(rng, t, 1.0, (0.05, 0.2))
    # lean in a little while reaching
    reach_w = np.zeros(f)
    for h in plan.handovers:
        reach_w = np.maximum(reach_w, window(t, h.start, h.end, 0.5 * (h.end - h.start)))
    for k, name in enumerate(_SPINE):
        bx = (lean if k < 2 else 0.0) + (r_breath if 1 <= k <= 3 else 0.0) + 1.5 * reach_w + r_sway / 5
        rr[:, sr.i(name)] = rot_deg("X", bx) @ rot_deg("Y", np.full(f, twist))
    base_r = fk_frames(sr, rr[:1], np.zeros((1, 3)))[1][0]
    r_root0 = shoulder_target - base_r[sr.i("RightArm")]
    hip_joint_y = r_root0[1] + (rr[0, 0] @ sr.offsets[sr.i("RightUpLeg")])[1]
    seated_legs(rr, sr, hip_joint_y)
    r_root = np.broadcast_to(r_root0, (f, 3)).copy()
    rest_r = fk_frames(sr, rr[:1], r_root[:1])[1][0]
    chest_rot_r = rot_deg("Y", yaw_chest)
    r_left = chest_rot_r @ _EX
    r_rest_palm = {}
    for side, along in (("Left", 0.35), ("Right", 0.6)):
        # right hand on the right thigh; left hand on the left thigh near the hip (the pelvis is
        # turned away from the chest, so further forward would cross the body)
        hj, kn = rest_r[sr.i(f"{side}UpLeg")], rest_r[sr.i(f"{side}Leg")]
        r_rest_palm[side] = hj + along * (kn - hj) + _UP * 0.085 * sr.scale
    inward_r = r_left  # for the robot's right hand, inward is the robot's left
    return _Seated(sr, rr, r_root, rest_r, chest_rot=chest_rot_r, left=r_left, rest_palm=r_rest_palm,
                   n_rest=unit(-_UP + 0.4 * inward_r), n_meet=unit(_UP + 0.4 * inward_r))


def _arm_reach(skel: ScaledSkeleton) -> float:
    """Elbow to palm of the right arm (forearm, hand and the palm point), metres."""
    return float(np.linalg.norm(skel.offsets[skel.i("RightForeArm")])
                 + np.linalg.norm(skel.offsets[skel.i("RightHand")])
                 + np.linalg.norm(skel.palm_local("Right")))


def _meeting_points(
    plan: Timeline, act: Activity, p: _Pose, r: _Seated, places: _Places, sc: float,
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Each segment's meeting point (body frame), kept within both people's reach, and the
    primary's and the robot's palm targets there (the object between them)."""
    reach_p, reach_r = _arm_reach(p.skel), _arm_reach(r.skel)
    r_sh = r.rest[r.skel.i("RightArm")]
    sh_r, up = places.sh_r, _UP
    off = act.object_diameter_m / 2 + 0.01
    centres, meets_p, meets_r = [], [], []
    head_level = act.height is not None and act.height.value == "head"
    mid_air = act.distance is not None and act.distance.value == "mid-air"
    for h in plan.handovers:
        m = places.hip_r + np.array([-0.12 * sc, (0.10 + (0.08 if head_level else 0.0)) * sc,
                                     (0.24 + (0.04 if mid_air else 0.0)) * sc]) + np.array(h.meet_jitter)
        for _ in range(3):
            d = (m - off * up) - r_sh
            if np.linalg.norm(d) > 0.86 * reach_r:
                m = m - unit(d) * (np.linalg.norm(d) - 0.86 * reach_r)
            d = (m + off * up) - sh_r
            if np.linalg.norm(d) > 0.9 * reach_p:
                m = m - unit(d) * (np.linalg.norm(d) - 0.9 * reach_p)
        meets_p.append(m + off * up)
        meets_r.append(m - off * up)
        centres.append(m)
    return centres, meets_p, meets_r


_Palms = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


def _primary_palm_targets(
    plan: Timeline, act: Activity, t: np.ndarray, places: _Places,
    meets_p: Sequence[NDArray[np.float64]], sc: float, rng: np.random.Generator,
) -> _Palms:
    """The primary's palm targets ``(right pos, right normal, left pos, left normal)``: the
    keyframed places, the activity's oscillation, the claps and a common wobble."""
    f = t.shape[0]

    def keyed_places(keys: Sequence[tuple[float, str]], right: bool
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        kt = [k[0] for k in keys]
        pv = [places.palm(k[1], right, meets_p) for k in keys]
        pos = keyed(t, kt, np.array([p for p, _ in pv]))
        nrm = unit(keyed(t, kt, np.array([n for _, n in pv])))
        return pos, nrm

    pr_pos, pr_n = keyed_places(plan.right_keys, True)
    pl_pos, pl_n = keyed_places(plan.left_keys, False)
    # the activity itself: an oscillation about the activity centre
    rng_act = _AMPLITUDE_M[act.motion_range.value] if act.motion_range is not None else 0.0
    main, second, hz = _STROKES.get(
        act.activity_id,
        ((0, 1, 0), (1, 0, 0), _DEFAULT_STROKE_HZ.get(act.motion_range.value if act.motion_range else "small", 1.0)))
    for a0, a1 in plan.activity:
        w = window(t, a0, a1, 0.5)
        ph = rng.uniform(0, 2 * np.pi, size=2)
        hz_k = hz * rng.uniform(0.85, 1.15)
        osc = (np.sin(2 * np.pi * hz_k * (t - a0) + ph[0])[:, None] * np.array(main, float)
               + 0.35 * np.sin(2 * np.pi * 0.5 * hz_k * (t - a0) + ph[1])[:, None] * np.array(second, float))
        pr_pos = pr_pos + (rng_act * w)[:, None] * osc
    # claps: the palms close along the body's x axis to _CLAP_CLOSED_M at each clap instant,
    # symmetric about it (cos^2 bump), so that the minimum of the palm distance is exact
    close = np.zeros(f)
    for c, hw in zip(plan.claps, plan.clap_half_widths, strict=True):
        u = np.clip((t - c) / hw, -1.0, 1.0)
        close += np.cos(0.5 * np.pi * u) ** 2
    delta = (_CLAP_OPEN_M - _CLAP_CLOSED_M) * sc / 2 * close
    pr_pos = pr_pos + delta[:, None] * _EX
    pl_pos = pl_pos - delta[:, None] * _EX
    wobble = np.stack([slow_noise(rng, t, 0.004, (0.1, 0.4)) for _ in range(3)], axis=-1)
    return pr_pos + wobble, pr_n, pl_pos + wobble, pl_n


def _primary_arms_gaze_fingers(
    plan: Timeline, act: Activity, t: np.ndarray, p: _Pose, places: _Places,
    palms: _Palms, rng: np.random.Generator,
) -> None:
    """Set the primary's arms (IK to the palm targets), gaze and finger curls in ``p.rot``."""
    sp, rp, sc = p.skel, p.rot, p.skel.scale
    f = t.shape[0]
    pr_pos, pr_n, pl_pos, pl_n = palms
    w_rot, w_pos = fk_frames(sp, rp, p.root)
    for side, pos, nrm, s in (("Right", pr_pos, pr_n, -1.0), ("Left", pl_pos, pl_n, 1.0)):
        # elbow down and out; further out for hands above the shoulder (less humeral rotation)
        high = np.clip((pos[:, 1] - w_pos[:, sp.i(f"{side}Arm"), 1]) / (0.25 * sc) + 0.3, 0.0, 1.0)
        hint = unit(np.array([s, -0.8, -0.3])[None] + high[:, None] * np.array([0.0, 0.6, 0.1])[None])
        a, fa, hd = arm_ik(sp, side, w_pos[:, sp.i(f"{side}Arm")], w_rot[:, sp.i(f"{side}Shoulder")],
                           pos, nrm, hint)
        rp[:, sp.i(f"{side}Arm")], rp[:, sp.i(f"{side}ForeArm")], rp[:, sp.i(f"{side}Hand")] = a, fa, hd
    # gaze: ahead, towards the meeting point around each transfer, at the hand in mid-air work
    gaze_w = np.zeros(f)
    for h in plan.handovers:
        gaze_w = np.maximum(gaze_w, 0.8 * window(t, h.transfer - 1.0, h.transfer + 0.5, 0.4))
    if act.distance is not None and act.distance.value == "mid-air":
        for a0, a1 in plan.activity:
            gaze_w = np.maximum(gaze_w, 0.7 * window(t, a0, a1, 0.5))
    head = places.head
    ahead = head + np.array([0.0, -0.1, 2.0])
    target = ahead[None] + gaze_w[:, None] * (pr_pos - ahead[None])
    yaw, pitch = yaw_pitch_deg(target - head[None])
    set_look(rp, sp, yaw + slow_noise(rng, t, 4.0), pitch + slow_noise(rng, t, 3.0))
    p_curl = keyed(t, [k[0] for k in plan.primary_curl_keys], [k[1] for k in plan.primary_curl_keys])
    l_curl = keyed(t, [k[0] for k in plan.left_keys],
                   [0.05 if k[1] == "preclap" else 0.2 for k in plan.left_keys])
    set_fingers(rp, sp, "Right", p_curl)
    set_fingers(rp, sp, "Left", l_curl)


def _robot_arms_gaze_fingers(
    plan: Timeline, t: np.ndarray, r: _Seated, meets_r: Sequence[NDArray[np.float64]],
    pr_pos: NDArray[np.float64], rng: np.random.Generator,
) -> None:
    """Set the robot participant's arms (its right palm reaching for each meeting point, its
    left on its thigh), gaze (at the primary's working hand ``pr_pos``) and finger curls."""
    sr, rr, f = r.skel, r.rot, t.shape[0]
    rest_palm, n_rest_r, n_meet_r = r.rest_palm, r.n_rest, r.n_meet
    rk_t: list[float] = [0.0]
    rk_p: list[NDArray[np.float64]] = [rest_palm["Right"]]
    rk_n: list[NDArray[np.float64]] = [n_rest_r]
    for k, h in enumerate(plan.handovers):
        rk_t += [h.start, h.transfer - h.dwell / 2, h.transfer + h.dwell / 2, h.end]
        rk_p += [rest_palm["Right"], meets_r[k], meets_r[k], rest_palm["Right"]]
        rk_n += [n_rest_r, n_meet_r, n_meet_r, n_rest_r]
    rk_t.append(plan.t_end)
    rk_p.append(rest_palm["Right"])
    rk_n.append(n_rest_r)
    rr_pos = keyed(t, rk_t, np.array(rk_p))
    rr_n = unit(keyed(t, rk_t, np.array(rk_n)))
    rl_pos = np.broadcast_to(rest_palm["Left"], (f, 3)) + np.stack(
        [slow_noise(rng, t, 0.003, (0.1, 0.3)) for _ in range(3)], axis=-1)
    rl_n = np.broadcast_to(unit(-_UP - 0.4 * r.left), (f, 3))
    w_rot_r, w_pos_r = fk_frames(sr, rr, r.root)
    for side, pos, nrm, hint in (("Right", rr_pos, rr_n, np.array([-0.6, -1.0, -0.3])),
                                 ("Left", rl_pos, rl_n, np.array([0.6, -1.0, -0.3]))):
        hint_w = r.chest_rot @ unit(hint)
        a, fa, hd = arm_ik(sr, side, w_pos_r[:, sr.i(f"{side}Arm")], w_rot_r[:, sr.i(f"{side}Shoulder")],
                           pos, nrm, np.broadcast_to(hint_w, (f, 3)))
        rr[:, sr.i(f"{side}Arm")], rr[:, sr.i(f"{side}ForeArm")], rr[:, sr.i(f"{side}Hand")] = a, fa, hd
    # the robot participant watches the primary's working hand
    head_r = r.rest[sr.i("Head")]
    look = np.einsum("ab,fb->fa", r.chest_rot.T, pr_pos - head_r[None])
    yaw_r, pitch_r = yaw_pitch_deg(look)
    set_look(rr, sr, yaw_r + slow_noise(rng, t, 3.0), pitch_r + slow_noise(rng, t, 2.0))
    r_curl = keyed(t, [k[0] for k in plan.robot_curl_keys], [k[1] for k in plan.robot_curl_keys])
    set_fingers(rr, sr, "Right", r_curl)
    set_fingers(rr, sr, "Left", np.full(f, 0.25))
