"""Joint importance by gradient sensitivity (spec §6, §8.3 test 12)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.models.config import preset  # noqa: E402
from hands_data.models.importance import (  # noqa: E402
    gradient_sensitivity,
    joint_importance,
    ranks,
    rot_output,
    svae_output,
    timing_output,
)
from hands_data.models.layout import pack_frames  # noqa: E402
from hands_data.models.training import build_rot, build_timing, build_trajectory  # noqa: E402

from .models_toy import JOINTS, layout  # noqa: E402

torch.set_num_threads(1)


def test_known_answer_on_a_linear_toy_model() -> None:
    """``y = w . x[joint 2 position]``: joint 2 ranks first for position with score mean |w|."""
    torch.manual_seed(0)
    w = torch.randn(5, 3)
    x = torch.randn(10, 5, 4, 9)
    fn = lambda h: (h[:, :, 2, 0:3] * w).sum(dim=(1, 2))[:, None]  # noqa: E731
    s_pos, s_rot = gradient_sensitivity(fn, x, batch_size=3)
    np.testing.assert_allclose(s_pos, [0, 0, w.abs().mean().item(), 0], atol=1e-7)
    np.testing.assert_array_equal(s_rot, np.zeros(4))
    assert ranks(s_pos)[0] == 2
    out = joint_importance(fn, x, JOINTS)
    assert out["position"]["rank"][0] == "Head" and out["joints"] == list(JOINTS)


def test_outputs_are_averaged_and_rotation_channels_per_component() -> None:
    w = torch.full((5, 3), 2.0)

    def fn(h: torch.Tensor) -> torch.Tensor:
        return torch.stack([(h[:, :, 2, 0:3] * w).sum(dim=(1, 2)), 3.0 * h[:, :, 1, 4].sum(dim=1)], dim=1)

    s_pos, s_rot = gradient_sensitivity(fn, torch.randn(4, 5, 4, 9))
    np.testing.assert_allclose(s_pos, [0, 0, 1.0, 0], atol=1e-7)  # |2| / 2 outputs
    np.testing.assert_allclose(s_rot, [0, 3.0 / 6 / 2, 0, 0], atol=1e-7)  # one of six channels, / 2 outputs
    assert ranks(s_rot)[0] == 1


def _finite_difference_scores(fn, human: torch.Tensor, ctx: dict, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    n, T, J, C = human.shape
    with torch.no_grad():
        K = fn(human, **ctx).shape[1]
        g = torch.zeros_like(human)
        flat = human.reshape(-1)
        for i in range(flat.numel()):
            up, down = flat.clone(), flat.clone()
            up[i] += eps
            down[i] -= eps
            d = (fn(up.view_as(human), **ctx) - fn(down.view_as(human), **ctx)) / (2 * eps)  # (n, K)
            sample = i // (T * J * C)
            g.view(-1)[i] = d[sample].abs().sum() / K  # only this sample's outputs depend on it
    per = g.mean(dim=(0, 1)).numpy()
    return per[:, 0:3].mean(1), per[:, 3:9].mean(1)


def test_svae_through_the_lc_matches_finite_differences() -> None:
    lay = layout(5)
    svae, lc = build_trajectory(lay, preset("smoke"), 0)
    svae.double()
    lc.double()
    gen = torch.Generator().manual_seed(1)
    human = torch.randn(2, 5, 4, 9, generator=gen, dtype=torch.float64)
    ctx = {"robot": torch.randn(2, 5, 3, generator=gen, dtype=torch.float64), "state": torch.tensor([1, 2])}
    fn = svae_output(svae, lc, through_lc=True)
    s_pos, s_rot = gradient_sensitivity(fn, human, ctx)
    f_pos, f_rot = _finite_difference_scores(fn, human, ctx)
    np.testing.assert_allclose(s_pos, f_pos, rtol=1e-5)
    np.testing.assert_allclose(s_rot, f_rot, rtol=1e-5)
    # z held fixed: the same as differentiating the decoder with a constant latent
    fixed = svae_output(svae, lc, through_lc=False)
    with torch.no_grad():
        z = lc(pack_frames(human, ctx["robot"]), ctx["state"])[0]
    decoder_only = lambda h, robot, state: svae.decode(z, pack_frames(h, robot).flatten(-2))  # noqa: E731
    np.testing.assert_allclose(gradient_sensitivity(fixed, human, ctx)[0],
                               gradient_sensitivity(decoder_only, human, ctx)[0], rtol=1e-10)
    assert not np.allclose(gradient_sensitivity(fixed, human, ctx)[0], s_pos)


def test_rot_and_timing_outputs() -> None:
    lay = layout(5)
    cfg = preset("smoke")
    human = torch.randn(6, 5, 4, 9)
    rot = rot_output(build_rot(lay, cfg, 0))
    assert rot(human, torch.randn(6, 5, 3)).shape == (6, 6)
    tm = build_timing(lay, cfg, 0)
    prob = timing_output(tm)(human)
    assert prob.shape == (6, 1) and ((prob > 0) & (prob < 1)).all()
    logit = timing_output(tm, "logit")(human)
    torch.testing.assert_close(torch.sigmoid(logit), prob)
    out = joint_importance(rot, human, JOINTS, {"robot": torch.randn(6, 5, 3)})
    assert sorted(out["rotation"]["rank"]) == sorted(JOINTS) and len(out["position"]["score"]) == 4
