"""Learning-rate, KL-weight and scheduled-sampling schedules (spec §2.6, §8.3 test 4)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402

from hands_data.models.schedules import beta_at, lr_at, sampling_p_at  # noqa: E402


def test_lr_schedule_endpoints() -> None:
    lr = lambda ep: lr_at(ep, 140, (1e-4, 1e-7), 50)  # noqa: E731
    assert lr(1) == 1e-4 and lr(50) == 1e-4
    assert lr(51) == pytest.approx(9.889e-5, rel=1e-4)
    assert lr(140) == pytest.approx(1e-7, rel=1e-9)
    # linear in between: equal steps
    steps = np.diff([lr(e) for e in range(50, 141)])
    np.testing.assert_allclose(steps, -(1e-4 - 1e-7) / 90, rtol=1e-9)
    # stage 2 uses the same rule over 250 epochs
    assert lr_at(50, 250, (1e-4, 1e-7), 50) == 1e-4
    assert lr_at(250, 250, (1e-4, 1e-7), 50) == pytest.approx(1e-7, rel=1e-9)
    with pytest.raises(ValueError, match="epoch 141 outside 1..140"):
        lr(141)


def test_beta_schedule() -> None:
    assert [beta_at(e, 10, 0.1) for e in range(1, 11)] == [0.0] * 10
    assert beta_at(11, 10, 0.1) == 0.1 and beta_at(140, 10, 0.1) == 0.1


def test_sampling_probability() -> None:
    assert sampling_p_at(1, (1, 50)) == 0.0
    assert sampling_p_at(50, (1, 50)) == 1.0
    assert sampling_p_at(51, (1, 50)) == 1.0
    np.testing.assert_allclose([sampling_p_at(e, (1, 50)) for e in range(1, 51)], np.linspace(0, 1, 50))
    # the smoke ramp over epochs 1-3: 0, 0.5, 1
    assert [sampling_p_at(e, (1, 3)) for e in (1, 2, 3, 4)] == [0.0, 0.5, 1.0, 1.0]
    # a later placement (spec §9 #11 option): 0 before the ramp
    assert sampling_p_at(5, (11, 60)) == 0.0 and sampling_p_at(11, (11, 60)) == 0.0
