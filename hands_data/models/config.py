"""Run configuration of the reference models: pydantic models, the two presets, file loading.

The file format is the spec's §10 default config (YAML or JSON): sections ``common``, ``svae``,
``rot``, ``timing``, ``importance``, ``baseline``. A file may name ``preset: smoke|paper`` to
start from a preset and override some keys; without it, unset keys take the paper values.
Unknown keys are refused (``ModelConfigError`` naming the key), never ignored.

YAML needs PyYAML, which is not a dependency of hands-data (it comes with ``datasets`` in the
``dev`` extra); without it a YAML file is refused with a hint to write JSON instead.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hands_data.errors import ModelConfigError

__all__ = [
    "BaselineConfig",
    "CommonConfig",
    "ImportanceConfig",
    "KalmanConfig",
    "LatentControllerConfig",
    "ModelsConfig",
    "PRESETS",
    "RegionConfig",
    "RotConfig",
    "SplitConfig",
    "Stage1Config",
    "Stage2Config",
    "SvaeConfig",
    "SvaeEvalConfig",
    "TimingConfig",
    "config_json",
    "load_config",
    "preset",
    "resolve_config",
]

MAX_CONFIG_BYTES = 1 << 20

PosInt = Annotated[int, Field(ge=1)]
#: The largest seed torch's generators take (a signed 64-bit integer).
MAX_SEED = 2**63 - 1
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]
NonNegInt = Annotated[int, Field(ge=0)]
PosFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Prob = Annotated[float, Field(ge=0, le=1)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SplitConfig(_Strict):
    """Which pairs are held out (the split itself is made by ``hands-data split``)."""

    test_pairs: Literal["auto_last2"] | tuple[str, ...] = "auto_last2"
    seed: Seed = 0


class CommonConfig(_Strict):
    """Settings shared by every model: frame rate, window, joints, frame, batch, threads."""

    fps: PosFloat = 25.0
    T: Annotated[int, Field(ge=2)] = 25
    joints: Literal["body29", "all"] | tuple[str, ...] = "body29"
    up_axis: Literal["x", "y", "z"] = "y"
    canonical: Literal["heading_last_observed"] = "heading_last_observed"
    split: SplitConfig = SplitConfig()
    batch: PosInt = 64
    threads: Annotated[int, Field(ge=1, le=1024)] | Literal["auto"] = "auto"
    seed: Seed = 0


def _check_lr(epochs: int, decay_start: int, where: str) -> None:
    if decay_start >= epochs:
        raise ValueError(
            f"{where}lr_decay_start ({decay_start}) must be below epochs ({epochs}): the rate "
            "decays linearly from there to lr[1] at the last epoch"
        )


class Stage1Config(_Strict):
    """SVAE stage 1 (encoder + decoder): epochs, KL warm-up, scheduled-sampling ramp, lr."""

    epochs: PosInt = 140
    recon_only: NonNegInt = 10
    beta: NonNegFloat = 0.1
    ramp: tuple[PosInt, PosInt] = (1, 50)
    lr: tuple[PosFloat, PosFloat] = (1e-4, 1e-7)
    lr_decay_start: NonNegInt = 50

    @model_validator(mode="after")
    def _consistent(self) -> Stage1Config:
        if self.ramp[0] > self.ramp[1]:
            raise ValueError(f"ramp {list(self.ramp)}: the first epoch is after the last")
        if self.recon_only > self.epochs:
            raise ValueError(f"recon_only ({self.recon_only}) exceeds epochs ({self.epochs})")
        _check_lr(self.epochs, self.lr_decay_start, "")
        return self


class Stage2Config(_Strict):
    """SVAE stage 2 (latent controller only, SVAE frozen): KL-only phase, then KL + rec."""

    epochs: PosInt = 250
    kl_only: NonNegInt = 50
    kl: Literal["q_given_future||p_lc"] = "q_given_future||p_lc"
    freeze: tuple[Literal["encoder", "decoder"], ...] = ("encoder", "decoder")
    sampling_p: Prob = 1.0
    lr: tuple[PosFloat, PosFloat] = (1e-4, 1e-7)
    lr_decay_start: NonNegInt = 50

    @model_validator(mode="after")
    def _consistent(self) -> Stage2Config:
        if sorted(self.freeze) != ["decoder", "encoder"]:
            raise ValueError("freeze: only [encoder, decoder] is implemented (stage 2 trains the LC)")
        if self.kl_only > self.epochs:
            raise ValueError(f"kl_only ({self.kl_only}) exceeds epochs ({self.epochs})")
        _check_lr(self.epochs, self.lr_decay_start, "")
        return self


class LatentControllerConfig(_Strict):
    """Latent controller: state-query cross-attention pooling, then an MLP."""

    d_model: PosInt = 128
    heads: PosInt = 4
    mlp: Annotated[tuple[PosInt, ...], Field(min_length=1)] = (256, 256)

    @model_validator(mode="after")
    def _heads_divide(self) -> LatentControllerConfig:
        if self.d_model % self.heads:
            raise ValueError(f"d_model ({self.d_model}) is not a multiple of heads ({self.heads})")
        return self


class SvaeEvalConfig(_Strict):
    """How the SVAE is evaluated (spec §2.8)."""

    latent: Literal["lc_mean", "posterior_mean", "zero"] = "lc_mean"
    frames: Literal["events", "all"] = "events"
    ar: Literal["per_event_from_onset"] = "per_event_from_onset"
    mae: Literal["l2_cm"] = "l2_cm"
    ar_horizon: PosInt | None = None


class SvaeConfig(_Strict):
    """SVAE (trajectory) + latent controller."""

    Z: PosInt = 32
    hidden: PosInt = 256
    experts: PosInt = 6
    gate_hidden: PosInt = 64
    blend: Literal["output", "weight"] = "output"
    init: Literal["linear_per_expert", "mvae_literal"] = "linear_per_expert"
    predict_delta: bool = False
    l: PosInt = 10  # noqa: E741 - the paper's symbol for the rollout length
    sampling: Literal["per_batch", "per_sample"] = "per_batch"
    stage1: Stage1Config = Stage1Config()
    stage2: Stage2Config = Stage2Config()
    lc: LatentControllerConfig = LatentControllerConfig()
    eval: SvaeEvalConfig = SvaeEvalConfig()


class RotConfig(_Strict):
    """Region-of-transfer CVAE."""

    Z: PosInt = 16
    hidden: Annotated[tuple[PosInt, ...], Field(min_length=1)] = (256, 256)
    beta: NonNegFloat = 0.1
    epochs: PosInt = 250
    lr: PosFloat = 1e-4
    # the rot windows hands-data split builds end in [t_on, t_tr); no other anchor is built
    anchor: Literal["approach"] = "approach"
    test_z: Literal["zero", "sample"] = "zero"


class TimingConfig(_Strict):
    """Handover timing classifier."""

    hidden: Annotated[tuple[PosInt, ...], Field(min_length=1)] = (128, 128)
    epochs: PosInt = 500
    lr: PosFloat = 1e-3
    threshold: Annotated[float, Field(gt=0, lt=1)] = 0.6
    # the timing labels hands-data split builds are "approach" (1 from t_on to t_tr); no other is built
    label: Literal["approach"] = "approach"
    onset_window: NonNegInt = Field(12, description="not read: only the approach label is built")
    tol_frames: NonNegInt = 12
    debounce: PosInt = 1
    pos_weight: PosFloat | None = None


class ImportanceConfig(_Strict):
    """Joint importance by gradient sensitivity."""

    inputs: Literal["normalised"] = "normalised"
    output: Literal["prob", "logit"] = "prob"
    svae_through_lc: bool = True


class KalmanConfig(_Strict):
    """Constant-velocity Kalman filter on the user's palm."""

    sigma_a: PosFloat = 2.0
    sigma_m: PosFloat = 0.005
    q_model: Literal["discrete_white_noise", "continuous_white_noise"] = "discrete_white_noise"


class RegionConfig(_Strict):
    """Activation region (a sphere in the pelvis frame)."""

    radius: PosFloat = 0.20
    centre: Literal["train_mean_palm_at_transfer"] = "train_mean_palm_at_transfer"
    k_enter: PosInt = 3


class BaselineConfig(_Strict):
    """Activation region + Kalman filter baseline (after Ajoudani et al.)."""

    kf: KalmanConfig = KalmanConfig()
    k_pred: NonNegInt = 5
    region: RegionConfig = RegionConfig()
    stop_distance: NonNegFloat = 0.12
    v_max: PosFloat = 0.6


class ModelsConfig(_Strict):
    """The whole run configuration (spec §10 layout)."""

    common: CommonConfig = CommonConfig()
    svae: SvaeConfig = SvaeConfig()
    rot: RotConfig = RotConfig()
    timing: TimingConfig = TimingConfig()
    importance: ImportanceConfig = ImportanceConfig()
    baseline: BaselineConfig = BaselineConfig()


_SMOKE: dict[str, Any] = {
    "common": {"T": 5, "batch": 16, "threads": 1},
    "svae": {
        "Z": 4, "hidden": 32, "experts": 3, "gate_hidden": 8, "l": 3,
        "stage1": {"epochs": 6, "recon_only": 1, "ramp": [1, 3], "lr_decay_start": 3, "beta": 0.1},
        "stage2": {"epochs": 4, "kl_only": 2, "sampling_p": 1.0, "lr_decay_start": 2},
        "lc": {"d_model": 16, "heads": 2, "mlp": [32, 32]},
    },
    "rot": {"Z": 4, "hidden": [32, 32], "epochs": 3, "beta": 0.1},
    "timing": {"hidden": [128, 128], "epochs": 5, "threshold": 0.6, "tol_frames": 3},
    "baseline": {"k_pred": 5, "stop_distance": 0.12, "v_max": 0.6},
}

PRESETS: dict[str, dict[str, Any]] = {"paper": {}, "smoke": _SMOKE}


def preset(name: str) -> ModelsConfig:
    """The named preset: ``paper`` (spec §10) or ``smoke`` (spec §8.2, every code path on CPU)."""
    if name not in PRESETS:
        raise ModelConfigError(None, None, f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return _validate(PRESETS[name], None)


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _allowed_keys(loc: tuple[int | str, ...]) -> list[str]:
    model: type[BaseModel] = ModelsConfig
    for part in loc[:-1]:
        field = model.model_fields.get(str(part))
        ann = field.annotation if field is not None else None
        if not (isinstance(ann, type) and issubclass(ann, BaseModel)):
            return []
        model = ann
    return sorted(model.model_fields)


def _validate(data: Mapping[str, Any], path: Path | None) -> ModelsConfig:
    try:
        return ModelsConfig.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = tuple(err["loc"])
        key = ".".join(str(p) for p in loc) or None
        if err["type"] == "extra_forbidden":
            allowed = _allowed_keys(loc)
            problem = "unknown key" + (f" (allowed here: {', '.join(allowed)})" if allowed else "")
        else:
            found = repr(err.get("input"))
            problem = f"{err['msg']} (found {found[:80] + '...' if len(found) > 80 else found})"
        more = e.error_count() - 1
        if more:
            problem += f"; and {more} more problem{'s' if more > 1 else ''}"
        raise ModelConfigError(path, key, problem) from None


def _read_mapping(path: Path) -> dict[str, Any]:
    suffix = path.suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise ModelConfigError(path, None, "expected a .json, .yaml or .yml config file")
    try:
        if path.stat().st_size > MAX_CONFIG_BYTES:
            raise ModelConfigError(path, None, f"larger than {MAX_CONFIG_BYTES} bytes")
        text = path.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise ModelConfigError(path, None, f"cannot be read ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise ModelConfigError(path, None, f"not UTF-8 (byte {e.start})") from None
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ModelConfigError(path, None, f"line {e.lineno}: invalid JSON ({e.msg})") from None
        except RecursionError:
            raise ModelConfigError(path, None, "invalid JSON (nested too deeply)") from None
    else:
        try:
            import yaml
        except ImportError:
            raise ModelConfigError(
                path, None, "YAML needs PyYAML, which is not installed; write the config as JSON"
            ) from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            where = f"line {mark.line + 1}: " if mark is not None else ""
            raise ModelConfigError(path, None, f"{where}invalid YAML ({e})") from None
        except RecursionError:
            raise ModelConfigError(path, None, "invalid YAML (nested too deeply)") from None
    if not isinstance(data, dict):
        raise ModelConfigError(path, None, f"expected a mapping at the top, found {type(data).__name__}")
    return data


def load_config(path: str | Path) -> ModelsConfig:
    """The configuration in a ``.json``, ``.yaml`` or ``.yml`` file.

    A top-level ``preset: smoke|paper`` starts from that preset; other keys override it.
    Raises ``ModelConfigError`` naming the file and the key for an unknown key or a bad value,
    and for a file that cannot be read or parsed.
    """
    path = Path(path)
    data = _read_mapping(path)
    base_name = data.pop("preset", None)
    if base_name is not None:
        if not isinstance(base_name, str) or base_name not in PRESETS:
            raise ModelConfigError(
                path, "preset", f"unknown preset {base_name!r}; expected one of {sorted(PRESETS)}"
            )
        data = _merge(PRESETS[base_name], data)
    return _validate(data, path)


def resolve_config(spec: str | Path) -> ModelsConfig:
    """A preset name (``smoke``, ``paper``) or a config file path."""
    if isinstance(spec, str) and spec in PRESETS:
        return preset(spec)
    return load_config(spec)


def config_json(config: ModelsConfig) -> str:
    """The configuration as canonical JSON (sorted keys): written beside a run and into checkpoints."""
    return json.dumps(config.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
