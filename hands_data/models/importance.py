"""Joint importance by gradient sensitivity (spec §6).

For z-scored human inputs ``x (N, T, J, 9)`` and a model output ``y (N, K)``:
``G = mean_k |dy_k / dx|`` (autograd, per sample: samples are independent, so the gradient of
the batch sum is each sample's own), then per joint ``S_pos[j] = mean G[:, :, j, 0:3]`` and
``S_rot[j] = mean G[:, :, j, 3:9]`` (a mean per component, so 3 position and 6 rotation
channels compare), ranked in descending order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from hands_data.models.layout import flat_window, pack_frames
from hands_data.models.rot import RotCVAE
from hands_data.models.svae import SVAE, LatentController
from hands_data.models.timing import TimingClassifier

__all__ = [
    "gradient_sensitivity",
    "joint_importance",
    "ranks",
    "rot_output",
    "svae_output",
    "timing_output",
]

OutputFn = Callable[..., Tensor]


def gradient_sensitivity(
    fn: OutputFn, human: Tensor, context: Mapping[str, Tensor] | None = None, *, batch_size: int = 256
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(S_pos (J,), S_rot (J,))`` for ``fn(human_batch, **context_batch) -> (b, K)``.

    ``human (N, T, J, 9)``; ``context``: other inputs with the same leading ``N`` (held fixed).
    """
    if human.ndim != 4 or human.shape[-1] != 9:
        raise ValueError(f"human inputs must have shape (N, T, J, 9), got {tuple(human.shape)}")
    n, _, J, _ = human.shape
    total = torch.zeros(J, 9, dtype=torch.float64)
    for i in range(0, n, batch_size):
        x = human[i : i + batch_size].detach().clone().requires_grad_(True)
        ctx = {k: v[i : i + batch_size] for k, v in (context or {}).items()}
        y = fn(x, **ctx)
        y = y.reshape(len(x), -1)
        g = torch.zeros_like(x)
        for k in range(y.shape[1]):
            (grad,) = torch.autograd.grad(y[:, k].sum(), x, retain_graph=k < y.shape[1] - 1)
            g += grad.abs()
        g /= y.shape[1]
        total += g.sum(dim=(0, 1)).double()
    per = total / (n * human.shape[1])  # mean over samples and frames, per (joint, channel)
    return per[:, 0:3].mean(dim=1).numpy(), per[:, 3:9].mean(dim=1).numpy()


def ranks(scores: NDArray[np.float64]) -> list[int]:
    """Joint indices by descending score (ties: lower index first)."""
    return [int(i) for i in np.argsort(-np.asarray(scores), kind="stable")]


def joint_importance(
    fn: OutputFn, human: Tensor, joint_names: Sequence[str], context: Mapping[str, Tensor] | None = None,
    *, batch_size: int = 256,
) -> dict[str, Any]:
    """Scores and ranks, JSON-ready: ``{"joints", "position": {"score", "rank"}, "rotation": ...}``;
    ``rank`` lists joint names, most important first."""
    s_pos, s_rot = gradient_sensitivity(fn, human, context, batch_size=batch_size)
    if len(joint_names) != len(s_pos):
        raise ValueError(f"{len(joint_names)} joint names for {len(s_pos)} joints")
    names = list(joint_names)
    return {
        "joints": names,
        "position": {"score": s_pos.tolist(), "rank": [names[i] for i in ranks(s_pos)]},
        "rotation": {"score": s_rot.tolist(), "rank": [names[i] for i in ranks(s_rot)]},
    }


def timing_output(model: TimingClassifier, output: str = "prob") -> OutputFn:
    """``human -> (b, 1)``: the handover probability (``output="logit"``: the logit)."""
    model.eval()

    def fn(human: Tensor) -> Tensor:
        logit = model(flat_window(human))[:, None]
        return torch.sigmoid(logit) if output == "prob" else logit

    return fn


def rot_output(model: RotCVAE) -> OutputFn:
    """``(human, robot) -> (b, 6)``: the test-time prediction with ``z = 0``."""
    model.eval()

    def fn(human: Tensor, robot: Tensor) -> Tensor:
        c = flat_window(human, robot)
        return model.decode(c, torch.zeros(len(c), model.config.Z, dtype=c.dtype))

    return fn


def svae_output(svae: SVAE, lc: LatentController, *, through_lc: bool = True) -> OutputFn:
    """``(human, robot, state) -> (b, 3)``: ``Decoder(mu_LC(past, s), c)``; the total derivative
    through the LC, or (``through_lc=False``) with ``z`` held fixed at its value."""
    svae.eval()
    lc.eval()

    def fn(human: Tensor, robot: Tensor, state: Tensor) -> Tensor:
        frames = pack_frames(human, robot)
        if through_lc:
            z = lc(frames, state)[0]
        else:
            with torch.no_grad():
                z = lc(frames.detach(), state)[0]
        return svae.decode(z, frames.flatten(-2))

    return fn
