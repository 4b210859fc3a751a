"""Region-of-transfer CVAE (spec §3): 6 numbers, a palm-midpoint position and a direction.

``enc: [c, y] -> hidden -> (mu, logvar)``, ``dec: [c, z] -> hidden -> 6``, ELU; prior
``N(0, I)``; at test time ``z = 0`` unless sampling is asked for. ``c`` is the past window of both
actors ``(B, T*D_f)``, z-scored, canonical frame; ``y = [p (3, z-scored), q (3, unit)]``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from hands_data.models.config import RotConfig
from hands_data.models.layout import FeatureLayout
from hands_data.models.svae import kl_standard_normal, reparameterise

__all__ = ["ROT_OUT", "RotCVAE", "rot_loss"]

ROT_OUT = 6


def _mlp(width: int, hidden: tuple[int, ...]) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ELU()]
        width = h
    return nn.Sequential(*layers), width


class RotCVAE(nn.Module):
    """Conditional VAE ``p(y | c)`` for the region of transfer."""

    def __init__(self, layout: FeatureLayout, config: RotConfig) -> None:
        super().__init__()
        self.layout = layout
        self.config = config
        cond = layout.T * layout.D_f
        self.enc, width = _mlp(cond + ROT_OUT, config.hidden)
        self.mu = nn.Linear(width, config.Z)
        self.logvar = nn.Linear(width, config.Z)
        dec, width = _mlp(cond + config.Z, config.hidden)
        self.dec = nn.Sequential(*dec, nn.Linear(width, ROT_OUT))

    def encode(self, c: Tensor, y: Tensor) -> tuple[Tensor, Tensor]:
        """``(mu, logvar)``, each ``(B, Z)``, from ``c (B, T*D_f)`` and ``y (B, 6)``."""
        h = self.enc(torch.cat([c, y], dim=-1))
        return self.mu(h), self.logvar(h)

    def decode(self, c: Tensor, z: Tensor) -> Tensor:
        """``(B, 6)``: z-scored position, then direction (not normalised)."""
        return self.dec(torch.cat([c, z], dim=-1))

    def forward(
        self, c: Tensor, y: Tensor, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Training pass: ``(y_hat (B, 6), mu, logvar)`` with ``z`` from the posterior."""
        mu, logvar = self.encode(c, y)
        return self.decode(c, reparameterise(mu, logvar, generator)), mu, logvar

    def predict(self, c: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Test-time ``(B, 6)``: ``z = 0`` (``test_z: zero``) or ``z ~ N(0, I)`` (``sample``)."""
        z = torch.zeros(c.shape[0], self.config.Z, dtype=c.dtype, device=c.device)
        if self.config.test_z == "sample":
            z = reparameterise(z, torch.zeros_like(z), generator)
        return self.decode(c, z)


def rot_loss(y_hat: Tensor, y: Tensor, mu: Tensor, logvar: Tensor, beta: float) -> tuple[Tensor, Tensor, Tensor]:
    """``0.5 (|p_hat - p|^2 + |q_hat - q|^2)`` (batch mean) ``+ beta KL``: ``(total, rec, kl)``."""
    rec = 0.5 * (y_hat - y).pow(2).sum(dim=-1).mean()
    kl = kl_standard_normal(mu, logvar)
    return rec + beta * kl, rec, kl
