"""Schedules over 1-based epochs: learning rate, KL weight, scheduled-sampling probability."""

from __future__ import annotations

__all__ = ["beta_at", "lr_at", "sampling_p_at"]


def _check_epoch(epoch: int, epochs: int | None = None) -> None:
    if epoch < 1 or (epochs is not None and epoch > epochs):
        raise ValueError(f"epoch {epoch} outside 1..{epochs if epochs is not None else 'inf'}")


def lr_at(epoch: int, epochs: int, lr: tuple[float, float], decay_start: int) -> float:
    """Flat ``lr[0]`` up to ``decay_start``, then linear to ``lr[1]`` at epoch ``epochs``.

    With ``(1e-4, 1e-7)``, ``decay_start = 50``, ``epochs = 140``: ``lr(1) = lr(50) = 1e-4``,
    ``lr(51) = 9.889e-5``, ``lr(140) = 1e-7``.
    """
    _check_epoch(epoch, epochs)
    if decay_start >= epochs:
        raise ValueError(f"decay_start {decay_start} must be below epochs {epochs}")
    lr0, lr1 = lr
    if epoch <= decay_start:
        return lr0
    return lr0 - (lr0 - lr1) * (epoch - decay_start) / (epochs - decay_start)


def beta_at(epoch: int, recon_only: int, beta: float) -> float:
    """KL weight: 0 for the first ``recon_only`` (reconstruction-only) epochs, then ``beta``."""
    _check_epoch(epoch)
    return 0.0 if epoch <= recon_only else beta


def sampling_p_at(epoch: int, ramp: tuple[int, int]) -> float:
    """Probability of feeding back the model's own prediction.

    0 before ``ramp[0]``, ``linspace(0, 1, ramp[1] - ramp[0] + 1)`` over the ramp, then 1. A
    one-epoch ramp is a step to 1.
    """
    _check_epoch(epoch)
    first, last = ramp
    if epoch < first:
        return 0.0
    if epoch >= last:
        return 1.0
    return (epoch - first) / (last - first)
