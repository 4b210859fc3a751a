"""Toy handover takes for the model tests (spec §8.1 in miniature); import after torch is known
to be present (the tests ``importorskip`` it first)."""

from __future__ import annotations

import numpy as np

from hands_data.kinematics.rotations import axis_angle_rotmat, rotmat_to_rot6d
from hands_data.models.config import ModelsConfig
from hands_data.models.layout import FeatureLayout
from hands_data.models.sources import NormStats, TakeArrays, TakeTrajectorySource, heading_frames

JOINTS = ("Hips", "Spine", "Head", "RightHand")

#: The training-loop tests' config: every stage and schedule phase in a few epochs on toy takes
#: (T 5, l 3, batch 16; the smoke preset is sized for the default split's T 25 instead).
TOY_CONFIG: dict[str, object] = {
    "common": {"T": 5, "batch": 16, "threads": 1},
    "svae": {
        "Z": 4, "hidden": 32, "experts": 3, "gate_hidden": 8, "l": 3,
        "stage1": {"epochs": 6, "recon_only": 1, "ramp": [1, 3], "lr_decay_start": 3, "beta": 0.1},
        "stage2": {"epochs": 4, "kl_only": 2, "sampling_p": 1.0, "lr_decay_start": 2},
        "lc": {"d_model": 16, "heads": 2, "mlp": [32, 32]},
    },
    "rot": {"Z": 4, "hidden": [32, 32], "epochs": 3, "beta": 0.1},
    "timing": {"hidden": [128, 128], "epochs": 5, "threshold": 0.6, "tol_frames": 3},
    "baseline": {"k_pred": 5, "stop_distance": 0.12, "v_max": 0.6},
}


def toy_config() -> ModelsConfig:
    """:data:`TOY_CONFIG` as a validated config."""
    return ModelsConfig.model_validate(TOY_CONFIG)


def layout(T: int = 5) -> FeatureLayout:
    return FeatureLayout(JOINTS, T)


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def toy_take(seed: int, n: int = 60, *, yaw: float | None = None, offset: np.ndarray | None = None) -> TakeArrays:
    """One take: 4 joints, two events (handing_in at 0.18 n, taking_away at 0.6 n), a random
    global yaw and ground offset; the EE moves rest -> meeting point -> rest by minimum jerk and
    the user's right hand does the same 4 frames later."""
    rng = np.random.default_rng(seed)
    yaw0 = rng.uniform(-np.pi, np.pi) if yaw is None else yaw
    off = np.array([rng.uniform(-2, 2), 0.0, rng.uniform(-2, 2)]) if offset is None else np.asarray(offset, float)
    t = np.arange(n)
    rest = np.array([0.25, 0.9, -0.05])
    meet = np.array([0.05, 1.1, 0.35]) + rng.normal(scale=0.03, size=3)
    ee_local = np.repeat(rest[None], n, axis=0)
    state = np.zeros(n, dtype=np.int64)
    for kind, t_on in ((1, int(0.18 * n)), (2, int(0.6 * n))):
        t_tr, t_end = t_on + 8, t_on + 15
        state[t_on:t_end] = kind
        go = _min_jerk((t - t_on) / (t_tr - t_on))[:, None]
        back = _min_jerk((t - t_tr) / (t_end - t_tr))[:, None]
        seg = (t >= t_on) & (t < t_end)
        path = rest + (meet - rest) * go - (meet - rest) * back
        ee_local[seg] = path[seg]
    base = np.array([[0.0, 1.0, 0.0], [0.0, 1.3, 0.02], [0.0, 1.65, 0.05], [0.25, 1.0, 0.1]])
    local = base[None] + 0.02 * np.sin(2 * np.pi * t[:, None, None] / 30 + rng.uniform(0, 6, size=(1, 4, 3)))
    delayed = np.r_[np.repeat(ee_local[:1], 4, axis=0), ee_local[:-4]]
    local[:, 3] = delayed + np.array([0.0, 0.0, 0.12])
    g = axis_angle_rotmat("Y", yaw0)
    pos = local @ g.T + off
    ee = ee_local @ g.T + off
    local_yaw = 0.2 * np.sin(2 * np.pi * t[:, None] / 40 + np.arange(4)[None])
    rot = g @ axis_angle_rotmat("Y", local_yaw)  # (n, 4, 3, 3) global orientations
    human = np.concatenate([pos, rotmat_to_rot6d(rot)], axis=-1)
    origin, heading = heading_frames(pos[:, 0], rot[:, 0, :, 2], "y")
    return TakeArrays(human=human, robot=ee, state=state, origin=origin, yaw=heading)


def unit_stats(J: int = len(JOINTS)) -> NormStats:
    return NormStats(np.zeros((J, 9)), np.ones((J, 9)), np.zeros(3), np.ones(3))


def fitted_stats(takes: list[TakeArrays], lay: FeatureLayout) -> NormStats:
    """Z-score statistics of the canonical past windows of every start (a split would use the
    training windows only; here every take is training data)."""
    import torch

    src = TakeTrajectorySource(lay, takes, unit_stats(lay.J))
    b = src.batch(torch.arange(len(src)), 0, None)
    h = b["past_human"].double().reshape(-1, lay.J, 9).numpy()
    r = b["past_robot"].double().reshape(-1, 3).numpy()
    return NormStats(h.mean(0), h.std(0), r.mean(0), r.std(0))


def toy_source(n_takes: int = 4, *, T: int = 5, rollout: int = 3, n: int = 60, seed: int = 0,
               **kw: object) -> TakeTrajectorySource:
    lay = layout(T)
    takes = [toy_take(seed + i, n) for i in range(n_takes)]
    return TakeTrajectorySource(lay, takes, fitted_stats(takes, lay), rollout=rollout, **kw)  # type: ignore[arg-type]
