"""Inverse kinematics of an arm: an analytic two-bone solver that puts the palm on a target."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hands_data.synth.maths import dot, rot_deg, unit
from hands_data.synth.skeleton import ScaledSkeleton

__all__ = ["arm_ik"]


def arm_ik(
    skel: ScaledSkeleton,
    side: str,
    shoulder: NDArray[np.float64],
    parent_rot: NDArray[np.float64],
    palm: NDArray[np.float64],
    palm_normal: NDArray[np.float64],
    elbow_hint: NDArray[np.float64],
    *,
    iterations: int = 6,
    max_twist_deg: float = 85.0,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Analytic two-bone IK (shoulder-elbow-wrist) that puts the palm point at ``palm``.

    All arrays ``(F, 3)`` / ``(F, 3, 3)``, world frame: ``shoulder`` the ``{side}Arm`` joint,
    ``parent_rot`` the world rotation of ``{side}Shoulder``, ``palm`` the palm target,
    ``palm_normal`` the desired palm normal (reached by forearm twist, clipped to
    ``max_twist_deg``), ``elbow_hint`` the direction the elbow should swing towards (the swivel
    plane is the one containing the shoulder-wrist axis and this hint).

    The upper arm's frame follows the arm plane (bone axis, flexion axis normal to the plane),
    the elbow is ``ForeArm = Ry(flexion) @ Rx(twist)`` and the wrist is straight, so every
    rotation is a product of the joint's free axes. The wrist target depends on the hand's
    orientation (the palm point sits off the wrist), hence a few fixed-point iterations, which
    converge geometrically (ratio ~ palm offset / forearm length). Targets out of reach are
    pulled onto the reachable sphere. Returns local rotations ``(Arm, ForeArm, Hand)``.
    """
    s_bone = 1.0 if side == "Left" else -1.0
    l1 = float(np.linalg.norm(skel.offsets[skel.i(f"{side}ForeArm")]))
    l2 = float(np.linalg.norm(skel.offsets[skel.i(f"{side}Hand")]))
    palm_local = skel.palm_local(side)
    n_local = np.array([0.0, -1.0, 0.0])  # palm faces -Y in the rest pose (T-pose, palms down)
    f = shoulder.shape[0]
    eye = np.broadcast_to(np.eye(3), (f, 3, 3))

    wrist = palm - unit(palm - shoulder) * np.linalg.norm(palm_local)
    u_frame = eye
    flex = np.zeros(f)
    twist = np.zeros(f)
    for _ in range(iterations + 1):
        d = wrist - shoulder
        dist = np.linalg.norm(d, axis=-1)
        axis = d / np.maximum(dist, 1e-9)[:, None]
        dist_c = np.clip(dist, abs(l1 - l2) * 1.001 + 1e-6, (l1 + l2) * 0.9995)
        w_eff = shoulder + axis * dist_c[:, None]
        cos_a = np.clip((l1 * l1 + dist_c * dist_c - l2 * l2) / (2 * l1 * dist_c), -1.0, 1.0)
        sin_a = np.sqrt(1.0 - cos_a * cos_a)
        e1 = elbow_hint - dot(elbow_hint, axis)[:, None] * axis
        bad = np.linalg.norm(e1, axis=-1) < 1e-6
        if np.any(bad):
            alt = np.cross(axis[bad], np.array([0.0, 0.0, 1.0]))
            e1[bad] = alt
        e1 = unit(e1)
        elbow = shoulder + l1 * (cos_a[:, None] * axis + sin_a[:, None] * e1)
        u = (elbow - shoulder) / l1
        d_f = unit(w_eff - elbow)
        perp = d_f - dot(d_f, u)[:, None] * u
        straight = np.linalg.norm(perp, axis=-1) < 1e-9
        perp[straight] = -e1[straight]
        perp = unit(perp)
        x_l = s_bone * u
        z_l = perp
        y_l = np.cross(z_l, x_l)
        u_frame = np.stack([x_l, y_l, z_l], axis=-1)  # columns
        flex = np.degrees(np.arctan2(dot(d_f, perp), dot(d_f, u)))
        fore0 = u_frame @ rot_deg("Y", -s_bone * flex)
        # forearm twist about its own axis to turn the palm towards the desired normal
        ax = fore0[:, :, 0]
        n0 = np.einsum("fab,b->fa", fore0, n_local)
        nd = palm_normal - dot(palm_normal, ax)[:, None] * ax
        weight = np.clip(np.linalg.norm(nd, axis=-1) / 0.3, 0.0, 1.0)
        ang = np.arctan2(dot(np.cross(n0, nd), ax), dot(n0, nd))
        twist = np.clip(np.degrees(np.unwrap(ang)) * weight, -max_twist_deg, max_twist_deg)
        hand_w = fore0 @ rot_deg("X", twist)
        wrist = palm - np.einsum("fab,b->fa", hand_w, palm_local)
    arm_local = np.swapaxes(parent_rot, -1, -2) @ u_frame
    fore_local = rot_deg("Y", -s_bone * flex) @ rot_deg("X", twist)
    hand_local = eye.copy()
    return arm_local, fore_local, hand_local
