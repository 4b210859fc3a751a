"""Handover timing classifier (spec §4): is a handover approach under way at frame ``tau``?

``Linear(T*D_h -> 128) -> ELU -> Linear(128 -> 128) -> ELU -> Linear(128 -> 1)``; the model returns
logits and is trained with ``BCEWithLogitsLoss`` (sigmoid + BCE, numerically safer); the
decision threshold is 0.6 on the probability. Input: the primary user's past window
``(B, T*D_h)``, z-scored, canonical frame; no robot features.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from hands_data.models.config import TimingConfig
from hands_data.models.layout import FeatureLayout

__all__ = ["TimingClassifier", "timing_loss"]


class TimingClassifier(nn.Module):
    """Fully connected ELU network, one logit per window."""

    def __init__(self, layout: FeatureLayout, config: TimingConfig) -> None:
        super().__init__()
        self.layout = layout
        self.config = config
        layers: list[nn.Module] = []
        width = layout.T * layout.D_h
        for h in config.hidden:
            layers += [nn.Linear(width, h), nn.ELU()]
            width = h
        layers.append(nn.Linear(width, 1))
        self.net = nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        """Logits ``(B,)`` from ``x (B, T*D_h)``."""
        return self.net(x).squeeze(-1)

    def predict_proba(self, x: Tensor) -> Tensor:
        """Probabilities ``(B,)``."""
        return torch.sigmoid(self.forward(x))


def timing_loss(logits: Tensor, labels: Tensor, pos_weight: float | None = None) -> Tensor:
    """Binary cross-entropy on logits ``(B,)`` against labels ``(B,)`` in ``{0, 1}``."""
    pw = None if pos_weight is None else torch.tensor(pos_weight, dtype=logits.dtype, device=logits.device)
    return nn.functional.binary_cross_entropy_with_logits(logits, labels.to(logits.dtype), pos_weight=pw)
