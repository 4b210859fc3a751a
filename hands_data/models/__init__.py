"""The reference models of the 3HANDS paper (the ``models`` extra: torch, safetensors).

Importing this package without torch or safetensors raises ``MissingExtraError`` with the
install hint; nothing else in hands-data imports torch. The submodules:

- ``config``: the pydantic run configuration, presets ``smoke`` and ``paper``, file loading;
- ``layout``: the feature layout (joints, window) and the flat frame packing;
- ``svae``: SVAE (encoder + mixture-of-experts decoder) and the latent controller;
- ``rot``: the region-of-transfer CVAE; ``timing``: the handover timing classifier;
- ``schedules``: learning-rate, KL-weight and scheduled-sampling schedules;
- ``sources``: the batch-source protocols the training loops read from;
- ``training``: training steps, epoch loops and resumable runs; ``checkpoint``: safetensors;
- ``baseline``: Kalman filter + activation region baseline and trivial predictors;
- ``importance``: gradient sensitivity per joint; ``metrics``: the paper's metrics;
- ``paper``: the paper's published numbers.
"""

from __future__ import annotations

from hands_data.errors import MissingExtraError

INSTALL_HINT = 'pip install torch==2.13.0 && pip install -e ".[models]"'

try:
    import safetensors  # noqa: F401
    import torch  # noqa: F401
except ImportError as e:  # pragma: no cover - exercised in a subprocess test
    raise MissingExtraError("models", e.name or "torch", INSTALL_HINT) from None

__all__ = ["INSTALL_HINT"]
