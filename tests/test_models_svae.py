"""SVAE, mixture-of-experts decoder, latent controller, KL terms, ROT CVAE and timing shapes."""

from __future__ import annotations

import math

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import torch.nn.functional as F  # noqa: E402

from hands_data.models.config import preset  # noqa: E402
from hands_data.models.layout import FeatureLayout, flat_window, pack_frames  # noqa: E402
from hands_data.models.rot import RotCVAE, rot_loss  # noqa: E402
from hands_data.models.svae import (  # noqa: E402
    SVAE,
    LatentController,
    MixedDecoder,
    MixedLinear,
    kl_normal_normal,
    kl_standard_normal,
    weight_blend_forward,
)
from hands_data.models.timing import TimingClassifier  # noqa: E402

torch.set_num_threads(1)


def _layout(J: int, T: int) -> FeatureLayout:
    return FeatureLayout(tuple(f"j{i}" for i in range(J)), T)


def test_output_blend_equals_literal_weight_blend() -> None:
    torch.manual_seed(0)
    dec = MixedDecoder(latent=8, condition=300, hidden=64, experts=6, gate_hidden=16)
    z, c = torch.randn(32, 8), torch.randn(32, 300)
    out = dec(z, c)
    assert out.shape == (32, 3)
    torch.testing.assert_close(out, weight_blend_forward(dec, z, c), atol=1e-5, rtol=0)
    # also with the tiny MVAE-literal weights
    dec2 = MixedDecoder(8, 300, 64, 6, 16, init="mvae_literal")
    torch.testing.assert_close(dec2(z, c), weight_blend_forward(dec2, z, c), atol=1e-5, rtol=0)


def test_one_hot_gate_equals_that_experts_plain_mlp() -> None:
    torch.manual_seed(1)
    dec = MixedDecoder(latent=4, condition=20, hidden=16, experts=3, gate_hidden=8)
    z, c = torch.randn(5, 4), torch.randn(5, 20)
    for e in range(3):
        alpha = F.one_hot(torch.full((5,), e), 3).float()
        w = [layer.weight[e] for layer in dec.layers]
        b = [layer.bias[e] for layer in dec.layers]
        h = F.elu(torch.cat([z, c], 1) @ w[0] + b[0])
        h = F.elu(torch.cat([z, h], 1) @ w[1] + b[1])
        plain = torch.cat([z, h], 1) @ w[2] + b[2]
        torch.testing.assert_close(dec(z, c, alpha=alpha), plain, atol=1e-6, rtol=0)


def test_gating_sums_to_one_and_is_positive() -> None:
    dec = MixedDecoder(latent=4, condition=20, hidden=16, experts=6, gate_hidden=8)
    alpha = dec.gating(torch.randn(7, 4), 10 * torch.randn(7, 20))
    assert alpha.shape == (7, 6)
    torch.testing.assert_close(alpha.sum(1), torch.ones(7), atol=1e-6, rtol=0)
    assert (alpha > 0).all()


@pytest.mark.parametrize(("init", "bound"), [("linear_per_expert", lambda i, o: 1 / math.sqrt(i)),
                                              ("mvae_literal", lambda i, o: math.sqrt(6 / (i * o)))])
def test_expert_init_bounds(init: str, bound) -> None:
    torch.manual_seed(0)
    layer = MixedLinear(6, 400, 64, init=init)  # type: ignore[arg-type]
    b = bound(400, 64)
    w = layer.weight.detach().abs()
    assert w.max() <= b and w.max() > 0.95 * b  # uniform on [-b, b]
    assert torch.equal(layer.bias.detach(), torch.full((6, 64), 0.01))


def test_parameter_counts_match_the_spec() -> None:
    """Spec §2.3/2.4/3.3/4.2: encoder 5.57 M, decoder 11.07 M (gate 0.43 M) at J=29; 13.06 M and
    25.47 M at J=69; LC ~0.25 M; ROT ~3.5 M; timing 0.85 M."""
    cfg = preset("paper")
    count = lambda m: sum(p.numel() for p in m.parameters()) / 1e6  # noqa: E731
    with torch.device("meta"):
        s29 = SVAE(_layout(29, 25), cfg.svae)
        s69 = SVAE(_layout(69, 25), cfg.svae)
        lc = LatentController(_layout(29, 25), 32, cfg.svae.lc)
        rot = RotCVAE(_layout(29, 25), cfg.rot)
        tim = TimingClassifier(_layout(29, 25), cfg.timing)
    assert round(count(s29.encoder), 2) == 5.57
    assert round(count(s29.decoder), 2) == 11.07
    assert round(count(s29.decoder.gate), 2) == 0.43
    assert round(count(s69.encoder), 2) == 13.06
    assert round(count(s69.decoder), 2) == 25.47
    assert round(count(lc), 2) == 0.25
    assert round(count(rot), 1) == 3.5
    assert round(count(tim), 2) == 0.85


def test_svae_shapes_and_predict_delta() -> None:
    lay = _layout(4, 5)
    cfg = preset("smoke").svae
    torch.manual_seed(0)
    m = SVAE(lay, cfg)
    B = 6
    hp, rp = torch.randn(B, 5, 4, 9), torch.randn(B, 5, 3)
    hf, rf = torch.randn(B, 5, 4, 9), torch.randn(B, 5, 3)
    c, x = flat_window(hp, rp), flat_window(hf, rf)
    assert c.shape == (B, 5 * 39) and x.shape == (B, 5 * 39)
    # frame-major layout: frame tau occupies [tau*D_f, (tau+1)*D_f) as [h (9J), r (3)]
    assert torch.equal(c[:, 39:39 + 9], hp[:, 1, 0]) and torch.equal(c[:, 2 * 39 - 3 : 2 * 39], rp[:, 1])
    out, mu, logvar = m(torch.cat([c, x], 1), x, c, torch.Generator().manual_seed(0))
    assert out.shape == (B, 3) and mu.shape == (B, 4) and logvar.shape == (B, 4)
    z = torch.randn(B, 4)
    delta = SVAE(lay, cfg.model_copy(update={"predict_delta": True}))
    delta.load_state_dict(m.state_dict())
    torch.testing.assert_close(delta.decode(z, c), m.decode(z, c) + rp[:, -1], atol=1e-6, rtol=0)
    weight = SVAE(lay, cfg.model_copy(update={"blend": "weight"}))
    weight.load_state_dict(m.state_dict())
    torch.testing.assert_close(weight.decode(z, c), m.decode(z, c), atol=1e-5, rtol=0)


def test_encoder_reconcatenates_the_target_at_every_layer() -> None:
    lay = _layout(4, 5)
    cfg = preset("smoke").svae
    m = SVAE(lay, cfg)
    C = 5 * lay.D_f
    H, Z = cfg.hidden, cfg.Z
    assert m.encoder.fc1.in_features == 2 * C
    assert m.encoder.fc2.in_features == C + H and m.encoder.mu.in_features == C + H
    assert [layer.weight.shape[1] for layer in m.decoder.layers] == [Z + C, Z + H, Z + H]


def test_latent_controller_shapes_and_state_dependence() -> None:
    lay = _layout(4, 5)
    torch.manual_seed(0)
    lc = LatentController(lay, 4, preset("smoke").svae.lc)
    frames = pack_frames(torch.randn(3, 5, 4, 9), torch.randn(3, 5, 3))
    assert frames.shape == (3, 5, lay.D_f)
    mu, logvar = lc(frames, torch.tensor([0, 1, 2]))
    assert mu.shape == (3, 4) and logvar.shape == (3, 4)
    same = frames[:1].expand(3, -1, -1)
    mu2, _ = lc(same, torch.tensor([0, 1, 2]))
    assert not torch.allclose(mu2[0], mu2[1]) and not torch.allclose(mu2[1], mu2[2])
    # the positional encoding makes the pooling order-aware
    mu3, _ = lc(frames.flip(1), torch.tensor([0, 1, 2]))
    assert not torch.allclose(mu3, mu)


def test_kl_terms() -> None:
    torch.manual_seed(0)
    mu, logvar = torch.randn(8, 5), torch.randn(8, 5)
    assert kl_normal_normal(mu, logvar, mu, logvar).abs() < 1e-7
    # closed form, computed element by element with math
    want = sum(
        0.5 * (m * m + math.exp(lv) - lv - 1.0)
        for m, lv in zip(mu.flatten().tolist(), logvar.flatten().tolist(), strict=True)
    ) / 40
    assert kl_standard_normal(mu, logvar).item() == pytest.approx(want, rel=1e-5)
    z = torch.zeros(8, 5)
    torch.testing.assert_close(kl_normal_normal(mu, logvar, z, z), kl_standard_normal(mu, logvar))
    # mean per element: doubling Z with the same entries leaves it unchanged (a sum would double)
    doubled = kl_standard_normal(torch.cat([mu, mu], 1), torch.cat([logvar, logvar], 1))
    torch.testing.assert_close(doubled, kl_standard_normal(mu, logvar))
    # KL(q||p) against a torch.distributions reference, mean over elements
    q = torch.distributions.Normal(mu, (0.5 * logvar).exp())
    mp, lp = torch.randn(8, 5), torch.randn(8, 5)
    p = torch.distributions.Normal(mp, (0.5 * lp).exp())
    torch.testing.assert_close(kl_normal_normal(mu, logvar, mp, lp), torch.distributions.kl_divergence(q, p).mean())


def test_rot_cvae_shapes_loss_and_test_time_z() -> None:
    lay = _layout(4, 5)
    cfg = preset("smoke").rot
    torch.manual_seed(0)
    m = RotCVAE(lay, cfg)
    c = torch.randn(6, 5 * lay.D_f)
    y = torch.randn(6, 6)
    y_hat, mu, logvar = m(c, y, torch.Generator().manual_seed(0))
    assert y_hat.shape == (6, 6) and mu.shape == (6, 4)
    torch.testing.assert_close(m.predict(c), m.decode(c, torch.zeros(6, 4)))
    total, rec, kl = rot_loss(y_hat, y, mu, logvar, 0.1)
    want_rec = 0.5 * ((y_hat - y) ** 2).sum(1).mean()
    torch.testing.assert_close(rec, want_rec)
    torch.testing.assert_close(total, want_rec + 0.1 * kl_standard_normal(mu, logvar))
    assert m.enc[0].in_features == 5 * lay.D_f + 6 and m.dec[0].in_features == 5 * lay.D_f + 4


def test_timing_classifier_layers() -> None:
    lay = _layout(29, 25)
    m = TimingClassifier(lay, preset("paper").timing)
    linears = [x for x in m.net if isinstance(x, torch.nn.Linear)]
    assert [(x.in_features, x.out_features) for x in linears] == [(25 * 261, 128), (128, 128), (128, 1)]
    assert sum(isinstance(x, torch.nn.ELU) for x in m.net) == 2
    x = torch.randn(4, 25 * 261)
    assert m(x).shape == (4,)
    torch.testing.assert_close(m.predict_proba(x), torch.sigmoid(m(x)))
