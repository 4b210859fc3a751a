"""The 3HANDS paper's published numbers, for the report columns labelled as the paper's.

Only what the specification quotes from the paper (``docs/models.md``, sources). The paper
reports the trajectory and ROT errors as ranges over activities; this module keeps them as
ranges (``low``, ``high``) and never invents per-activity values: ``per_activity`` stays empty
until someone copies the paper's tables in, with their page.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hands_data.models.config import ModelsConfig, preset
from hands_data.store.run_folder import MODELS, ConfigSource, EpochsRun, VersusPaper

__all__ = ["PAPER", "PAPER_EPOCHS", "PaperRange", "PaperValue", "config_epochs", "paper_column", "versus_paper"]

#: The paper's training schedule, epochs per model: SVAE stage 1, latent controller (stage 2),
#: ROT CVAE, timing classifier (the ``paper`` preset's ``svae.stage1.epochs``,
#: ``svae.stage2.epochs``, ``rot.epochs``, ``timing.epochs``).
PAPER_EPOCHS: dict[str, int] = {"svae": 140, "lc": 250, "rot": 250, "timing": 500}
#: Keys that do not make a run another experiment: the threads it ran on and its seed.
_NOT_SETUP = ("common.threads", "common.seed")


@dataclass(frozen=True)
class PaperRange:
    """A range over activities as the paper states it."""

    low: float
    high: float
    unit: str
    note: str = ""

    def label(self) -> str:
        return f"{self.low:g}-{self.high:g} {self.unit} (paper, range over activities)"


@dataclass(frozen=True)
class PaperValue:
    """A single published value."""

    value: float
    unit: str
    note: str = ""

    def label(self) -> str:
        return f"{self.value:g} {self.unit} (paper)"


@dataclass(frozen=True)
class PaperNumbers:
    """Every published number the reports compare with."""

    trajectory_mae_non_ar_cm: PaperRange = PaperRange(2.10, 2.71, "cm", "non-autoregressive")
    trajectory_mae_ar_cm: PaperRange = PaperRange(10.42, 23.85, "cm", "autoregressive")
    rot_mae_cm: PaperRange = PaperRange(4.02, 8.04, "cm", "palm midpoint at transfer")
    rot_meae_rad: PaperRange = PaperRange(
        0.0002, 0.004, "rad",
        "mean Euler angle error; implausibly small beside the position error, not a replication target",
    )
    timing_accuracy_overall_pct: PaperValue = PaperValue(
        84.4, "%",
        "overall timing accuracy as the issue quotes the paper; the specification's §4.3 argues "
        "with 84.3 % (134/159) instead, one of the two is a transcription slip",
    )
    per_activity: dict[str, dict[str, float]] = field(default_factory=dict)


PAPER = PaperNumbers()


def paper_column(metric: str) -> str:
    """The text of the paper's column for ``metric`` (a field name of ``PaperNumbers``)."""
    value = getattr(PAPER, metric, None)
    if not isinstance(value, PaperRange | PaperValue):
        raise KeyError(f"no published number for {metric!r}")
    return value.label()


def config_epochs(config: ModelsConfig) -> dict[str, int]:
    """Epochs of each model's schedule in ``config`` (the keys of :data:`PAPER_EPOCHS`)."""
    return {"svae": config.svae.stage1.epochs, "lc": config.svae.stage2.epochs, "rot": config.rot.epochs,
            "timing": config.timing.epochs}


def _flat(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


#: The config sections that bear on each task's numbers (``common`` and ``importance`` on every task's).
_SECTIONS = {"trajectory": ("svae", "baseline"), "rot": ("rot",), "timing": ("timing",)}


def _differs(config: ModelsConfig, tasks: Iterable[str]) -> list[str]:
    """Dotted keys of the sections of ``tasks`` where ``config`` differs from the paper's
    (threads and seed aside)."""
    sections = {"common", "importance", *(s for t in tasks for s in _SECTIONS[t])}
    ours = _flat(config.model_dump(mode="json"))
    paper = _flat(preset("paper").model_dump(mode="json"))
    return [k for k in ours if k.split(".", 1)[0] in sections and k not in _NOT_SETUP and ours[k] != paper.get(k)]


def versus_paper(config: ModelsConfig, source: ConfigSource | None, tasks: Iterable[str],
                 epochs_run: Mapping[str, int]) -> VersusPaper:
    """What a run of ``tasks`` with ``config`` (resolved: the split's ``T`` and ``l`` in it) is
    beside the paper's: ``epochs_run`` per model (svae, lc, rot, timing) against
    :data:`PAPER_EPOCHS`, the keys that differ from the paper's configuration, and whether
    both match (a reproduction)."""
    tasks = list(tasks)
    planned = config_epochs(config)
    models = [m for t in tasks for m in MODELS[t]]
    epochs = {m: EpochsRun(run=int(epochs_run.get(m, 0)), config=planned[m], paper=PAPER_EPOCHS[m]) for m in models}
    below = [m for m, e in epochs.items() if e.run < e.paper]
    differs = _differs(config, tasks)
    return VersusPaper(config=source, epochs=epochs, below_schedule=below, config_differs=differs,
                       reproduction=bool(models) and not below and not differs)
