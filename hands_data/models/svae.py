"""SVAE (trajectory generation) and its latent controller (spec §2).

- ``Encoder``: MVAE-style ``q(z | past, future)``; the target window ``x`` (the future) is
  re-concatenated at every layer.
- ``MixedDecoder``: mixture of experts with a gating network; ``z`` is re-concatenated at every
  layer. Experts are blended on their **outputs** (``sum_e a_e (u W_e + b_e)``), which equals
  MVAE's weight blend (``u (sum_e a_e W_e) + sum_e a_e b_e``) because each layer is linear before
  its activation, at a fraction of the memory; ``weight_blend_forward`` is the literal version.
- ``LatentController``: ``p(z | past, state)`` by state-query cross-attention pooling.

All inputs are z-scored features in the canonical frame; see ``layout`` for the packing.
"""

from __future__ import annotations

import math
from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hands_data.models.config import LatentControllerConfig, SvaeConfig
from hands_data.models.layout import ROBOT_CHANNELS, FeatureLayout

__all__ = [
    "Encoder",
    "LatentController",
    "MixedDecoder",
    "MixedLinear",
    "SVAE",
    "kl_normal_normal",
    "kl_standard_normal",
    "reparameterise",
    "weight_blend_forward",
]

STATES = 3  # idle, handing_in, taking_away

ExpertInit = Literal["linear_per_expert", "mvae_literal"]


def kl_standard_normal(mu: Tensor, logvar: Tensor) -> Tensor:
    """``KL(N(mu, exp(logvar)) || N(0, I))``, mean per element (MVAE convention); a scalar."""
    return 0.5 * (mu.pow(2) + logvar.exp() - logvar - 1.0).mean()


def kl_normal_normal(mu_q: Tensor, logvar_q: Tensor, mu_p: Tensor, logvar_p: Tensor) -> Tensor:
    """``KL(q || p)`` of two diagonal Gaussians, mean per element; a scalar."""
    return 0.5 * (
        logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p).pow(2)) / logvar_p.exp() - 1.0
    ).mean()


def reparameterise(mu: Tensor, logvar: Tensor, generator: torch.Generator | None) -> Tensor:
    """``mu + exp(logvar / 2) * eps``, ``eps ~ N(0, I)`` drawn from ``generator`` on its device
    (no generator: the default CPU one); ``eps`` is copied only when that is not ``mu``'s."""
    gen_device = generator.device if generator is not None else torch.device("cpu")
    eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=gen_device)
    if eps.device != mu.device:
        eps = eps.to(mu.device)
    return mu + (0.5 * logvar).exp() * eps


class MixedLinear(nn.Module):
    """``E`` linear experts ``(E, in, out)`` + bias ``(E, out)``, blended by per-sample weights."""

    def __init__(self, experts: int, in_features: int, out_features: int, *, init: ExpertInit) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(experts, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(experts, out_features))
        self.init = init
        self.reset_parameters()

    def reset_parameters(self) -> None:
        if self.init == "linear_per_expert":
            # Each expert like nn.Linear: kaiming_uniform_(a=sqrt(5)) on W_e^T, bound 1/sqrt(in).
            bound = 1.0 / math.sqrt(self.weight.shape[1])
            nn.init.uniform_(self.weight, -bound, bound)
        elif self.init == "mvae_literal":
            # MVAE: kaiming_uniform_ on the 3-D tensor, so fan_in = in * out (tiny weights).
            nn.init.kaiming_uniform_(self.weight)
        else:
            raise ValueError(f"unknown expert init {self.init!r}")
        nn.init.constant_(self.bias, 0.01)

    def forward(self, u: Tensor, alpha: Tensor) -> Tensor:
        """Output blend: ``(B, in)``, weights ``(B, E)`` -> ``(B, out)``."""
        y = torch.matmul(u, self.weight) + self.bias[:, None, :]  # (E, B, out)
        return torch.einsum("be,ebo->bo", alpha, y)


class MixedDecoder(nn.Module):
    """Mixture-of-experts decoder ``(z, c) -> (B, out)``; gate ``(Z+C) -> g -> g -> E``, ELU."""

    def __init__(
        self, latent: int, condition: int, hidden: int, experts: int, gate_hidden: int,
        out_features: int = ROBOT_CHANNELS, *, init: ExpertInit = "linear_per_expert",
    ) -> None:
        super().__init__()
        self.gate = nn.Sequential(
            nn.Linear(latent + condition, gate_hidden), nn.ELU(),
            nn.Linear(gate_hidden, gate_hidden), nn.ELU(),
            nn.Linear(gate_hidden, experts),
        )
        self.layers = nn.ModuleList([
            MixedLinear(experts, latent + condition, hidden, init=init),
            MixedLinear(experts, latent + hidden, hidden, init=init),
            MixedLinear(experts, latent + hidden, out_features, init=init),
        ])

    def gating(self, z: Tensor, c: Tensor) -> Tensor:
        """Expert weights ``(B, E)``, softmax over experts."""
        return torch.softmax(self.gate(torch.cat([z, c], dim=-1)), dim=-1)

    def forward(self, z: Tensor, c: Tensor, alpha: Tensor | None = None) -> Tensor:
        """``z (B, Z)``, ``c (B, C)`` -> ``(B, out)``; ``alpha (B, E)`` overrides the gate."""
        if alpha is None:
            alpha = self.gating(z, c)
        h = torch.cat([z, c], dim=-1)
        for i, layer in enumerate(self.layers):
            if i:
                h = torch.cat([z, h], dim=-1)
            h = layer(h, alpha)
            if i < len(self.layers) - 1:
                h = F.elu(h)
        return h


def weight_blend_forward(decoder: MixedDecoder, z: Tensor, c: Tensor, alpha: Tensor | None = None) -> Tensor:
    """The literal MVAE weight blend (``W = sum_e a_e W_e`` per sample, then ``baddbmm``).

    A reference for tests and for ``blend: weight``: it allocates ``B * in * out`` floats per layer.
    """
    if alpha is None:
        alpha = decoder.gating(z, c)
    h = torch.cat([z, c], dim=-1)
    for i, layer in enumerate(decoder.layers):
        if i:
            h = torch.cat([z, h], dim=-1)
        assert isinstance(layer, MixedLinear)
        w = torch.einsum("be,eio->bio", alpha, layer.weight)
        b = alpha @ layer.bias
        h = torch.baddbmm(b[:, None, :], h[:, None, :], w).squeeze(1)
        if i < len(decoder.layers) - 1:
            h = F.elu(h)
    return h


class Encoder(nn.Module):
    """``q(z | e, x)``: ``e`` = past + future window ``(B, 2T*D_f)``, ``x`` = future ``(B, T*D_f)``."""

    def __init__(self, window: int, target: int, hidden: int, latent: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(window, hidden)
        self.fc2 = nn.Linear(target + hidden, hidden)
        self.mu = nn.Linear(target + hidden, latent)
        self.logvar = nn.Linear(target + hidden, latent)

    def forward(self, e: Tensor, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(mu, logvar)``, each ``(B, Z)``."""
        h1 = F.elu(self.fc1(e))
        h2 = F.elu(self.fc2(torch.cat([x, h1], dim=-1)))
        h = torch.cat([x, h2], dim=-1)
        return self.mu(h), self.logvar(h)


class SVAE(nn.Module):
    """Encoder + mixture-of-experts decoder predicting the next end-effector position.

    Shapes for a layout with window ``T`` and ``D_f`` features per frame: condition ``c``
    ``(B, T*D_f)`` (past human + robot), encoder input ``e`` ``(B, 2T*D_f)``, target window
    ``x`` ``(B, T*D_f)``; the output is ``(B, 3)``, z-scored, canonical frame.
    """

    def __init__(self, layout: FeatureLayout, config: SvaeConfig) -> None:
        super().__init__()
        self.layout = layout
        self.config = config
        cond = layout.T * layout.D_f
        self.encoder = Encoder(2 * cond, cond, config.hidden, config.Z)
        self.decoder = MixedDecoder(
            config.Z, cond, config.hidden, config.experts, config.gate_hidden, init=config.init
        )

    def decode(self, z: Tensor, c: Tensor) -> Tensor:
        """Next end-effector position ``(B, 3)`` from ``z (B, Z)`` and ``c (B, T*D_f)``."""
        if self.config.blend == "weight":
            out = weight_blend_forward(self.decoder, z, c)
        else:
            out = self.decoder(z, c)
        if self.config.predict_delta:
            out = out + c[:, -ROBOT_CHANNELS:]  # residual on r_{t-1}, the last robot frame of c
        return out

    def forward(
        self, e: Tensor, x: Tensor, c: Tensor, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """``(out (B, 3), mu (B, Z), logvar (B, Z))`` with ``z`` from the posterior."""
        mu, logvar = self.encoder(e, x)
        z = reparameterise(mu, logvar, generator)
        return self.decode(z, c), mu, logvar


class LatentController(nn.Module):
    """``p(z | past frames, state)``: frames ``(B, T, D_f)``, state ``(B,)`` in ``0..2``.

    ``tok = Linear(D_f, d)(frame) + PE`` (learnable ``(T, d)``); the one-hot state is embedded as
    the query of one multi-head cross-attention over the tokens; ``cat(pool, query)`` goes
    through an ELU MLP to ``(mu, logvar)``, each ``(B, Z)``.
    """

    def __init__(self, layout: FeatureLayout, latent: int, config: LatentControllerConfig) -> None:
        super().__init__()
        d = config.d_model
        self.tok = nn.Linear(layout.D_f, d)
        self.pe = nn.Parameter(torch.empty(layout.T, d))
        nn.init.normal_(self.pe, std=0.02)
        self.query = nn.Linear(STATES, d)
        self.attn = nn.MultiheadAttention(d, config.heads, batch_first=True)
        layers: list[nn.Module] = []
        width = 2 * d
        for h in config.mlp:
            layers += [nn.Linear(width, h), nn.ELU()]
            width = h
        self.mlp = nn.Sequential(*layers)
        self.mu = nn.Linear(width, latent)
        self.logvar = nn.Linear(width, latent)

    def forward(self, frames: Tensor, state: Tensor) -> tuple[Tensor, Tensor]:
        tok = self.tok(frames) + self.pe
        q = self.query(F.one_hot(state.long(), STATES).to(frames.dtype))[:, None, :]
        pool, _ = self.attn(q, tok, tok, need_weights=False)
        g = self.mlp(torch.cat([pool[:, 0], q[:, 0]], dim=-1))
        return self.mu(g), self.logvar(g)
