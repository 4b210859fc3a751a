"""Applying trained models: SVAE predictions (non-autoregressive and rollouts), ROT, timing.

Everything runs without gradients in eval mode and returns CPU tensors.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from hands_data.models.config import Latent
from hands_data.models.layout import flat_window, pack_frames
from hands_data.models.rot import RotCVAE
from hands_data.models.sources import Batch, TrajectorySource, WindowSource
from hands_data.models.svae import SVAE, LatentController
from hands_data.models.timing import TimingClassifier

__all__ = ["Latent", "predict_events", "predict_rot", "predict_timing", "predict_trajectory", "svae_latent"]



def svae_latent(svae: SVAE, lc: LatentController, b: Batch, latent: Latent) -> Tensor:
    """``z (B, Z)``: the LC mean (deployable), the posterior mean (sees the future) or zero."""
    if latent == "lc_mean":
        return lc(pack_frames(b["past_human"], b["past_robot"]), b["state"])[0]
    if latent == "posterior_mean":
        c = flat_window(b["past_human"], b["past_robot"])
        x = flat_window(b["future_human"], b["future_robot"])
        return svae.encoder(torch.cat([c, x], dim=-1), x)[0]
    if latent == "zero":
        return torch.zeros(b["target"].shape[0], svae.config.Z, dtype=b["target"].dtype, device=b["target"].device)
    raise ValueError(f"unknown latent {latent!r}")


@torch.no_grad()
def predict_trajectory(
    svae: SVAE,
    lc: LatentController,
    source: TrajectorySource,
    idx: Tensor,
    steps: int,
    *,
    autoregressive: bool,
    latent: Latent = "lc_mean",
    device: str = "cpu",
) -> Tensor:
    """Predicted end-effector positions ``(B, steps, 3)``, world metres, for ``t0 .. t0+steps-1``.

    Non-autoregressive: every step sees the ground-truth robot history. Autoregressive: the
    history starts as the ground truth ``r[t0-T : t0]`` and each prediction is appended to it
    (human frames and states stay ground truth).
    """
    svae.eval()
    lc.eval()
    hist = source.seed_history(idx) if autoregressive else None
    preds = []
    for k in range(steps):
        b = {key: v.to(device) for key, v in source.batch(idx, k, hist).items()}
        z = svae_latent(svae, lc, b, latent)
        out = svae.decode(z, flat_window(b["past_human"], b["past_robot"])).cpu()
        world = source.to_world(idx, k, out)
        preds.append(world)
        if hist is not None:
            hist = torch.cat([hist[:, 1:], world[:, None, :]], dim=1)
    return torch.stack(preds, dim=1)


def predict_events(
    svae: SVAE,
    lc: LatentController,
    source: TrajectorySource,
    lengths: Sequence[int],
    *,
    autoregressive: bool = True,
    latent: Latent = "lc_mean",
    device: str = "cpu",
) -> list[Tensor]:
    """One rollout per start index ``i`` of ``source`` over ``lengths[i]`` frames (world metres,
    ``(lengths[i], 3)`` each): the per-event AR protocol when the starts are the events' onsets
    (and the source pads future windows). Starts of equal length share a batch."""
    if len(lengths) != len(source):
        raise ValueError(f"{len(lengths)} lengths for {len(source)} starts")
    if any(n < 1 for n in lengths):
        raise ValueError("every rollout needs at least one frame")
    out: list[Tensor | None] = [None] * len(lengths)
    for steps in sorted(set(lengths)):
        idx = torch.tensor([i for i, n in enumerate(lengths) if n == steps], dtype=torch.int64)
        preds = predict_trajectory(svae, lc, source, idx, steps, autoregressive=autoregressive, latent=latent,
                                   device=device)
        for row, i in enumerate(idx.tolist()):
            out[i] = preds[row]
    return [t for t in out if t is not None]


def _all(source: WindowSource, batch: int) -> list[Tensor]:
    n = len(source)
    return [torch.arange(i, min(i + batch, n)) for i in range(0, n, batch)]


@torch.no_grad()
def predict_rot(
    model: RotCVAE, source: WindowSource, *, batch: int = 256, generator: torch.Generator | None = None,
    device: str = "cpu",
) -> Tensor:
    """``(N, 6)`` for every window: z-scored position (3), direction (3, not normalised)."""
    model.eval()
    out = []
    for idx in _all(source, batch):
        b = source.batch(idx)
        out.append(model.predict(flat_window(b["human"], b["robot"]).to(device), generator).cpu())
    return torch.cat(out) if out else torch.zeros(0, 6)


@torch.no_grad()
def predict_timing(model: TimingClassifier, source: WindowSource, *, batch: int = 1024, device: str = "cpu") -> Tensor:
    """Handover probability ``(N,)`` for every window."""
    model.eval()
    out = [model.predict_proba(flat_window(source.batch(idx)["human"]).to(device)).cpu() for idx in _all(source, batch)]
    return torch.cat(out) if out else torch.zeros(0)
