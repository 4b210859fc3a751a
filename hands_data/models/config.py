"""Run configuration of the reference models: pydantic models, the two presets, file loading.

The file format is the spec's §10 default config (YAML or JSON): sections ``common``, ``svae``,
``rot``, ``timing``, ``importance``, ``baseline``. A file may name ``preset: smoke|paper`` to
start from a preset and override some keys; without it, unset keys take the paper values.
Unknown keys are refused (``ModelConfigError`` naming the key), never ignored, and every key
changes what a run trains or evaluates: the spec's settings that would change nothing here
(:data:`RETIRED_KEYS`: ``common.split``, ``timing.onset_window``, ``baseline.region``) are not
keys, so a file naming them is refused like any unknown key. A config saved with a run by an
earlier version is read with :func:`saved_config`, which drops them.

YAML needs PyYAML, which is not a dependency of hands-data (it comes with ``datasets`` in the
``dev`` extra); without it a YAML file is refused with a hint to write JSON instead.

A config file is untrusted input, read before anything is allocated or written:

- at most :data:`MAX_CONFIG_BYTES` of a regular file (never a device, a FIFO or a socket);
- YAML without aliases (``*name``; an alias bomb of a few hundred bytes expands to gigabytes),
  at most :data:`MAX_YAML_NODES` nodes nested at most :data:`MAX_YAML_DEPTH` deep, checked on
  the parser's events before any object is built;
- integers are integers (``true`` is not a batch of 1, ``3.0`` not 3 epochs), numbers are finite;
- every size has an upper bound: widths, latent sizes and ``d_model`` at most
  :data:`MAX_WIDTH`, at most :data:`MAX_LAYERS` hidden layers, :data:`MAX_EXPERTS` experts,
  :data:`MAX_EPOCHS` epochs, batches of :data:`MAX_BATCH`, windows and rollouts of
  :data:`MAX_FRAMES` frames, seeds ``0..``:data:`MAX_SEED`. ``hands_data.models.run`` also
  bounds each model's parameter count (``MAX_PARAMETERS``) before building it.

Errors are one line naming the file and the dotted key; values from the file are shortened
before they are quoted.

``common.T`` (the window) and ``svae.l`` (the rollout) come from the split a run trains on
unless a config sets them (:data:`SPLIT_KEYS`): the presets do not, so ``smoke`` and ``paper``
train on any split, at its window and rollout. A key is set when the file (or the ``preset``
it starts from, or the Python caller) names it, whatever its value; pydantic's
``model_fields_set`` records which. Unset, the model's value is the paper's (``T`` 25, ``l``
10, the defaults of ``hands-data split``) until :func:`with_split_keys` puts the split's in;
a run records the resolved configuration (``config.json``, checkpoints), where both are set.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    model_validator,
)

from hands_data.bounded import read_bounded
from hands_data.errors import ModelConfigError, printable, shorten

__all__ = [
    "BaselineConfig",
    "CommonConfig",
    "ImportanceConfig",
    "KalmanConfig",
    "LatentControllerConfig",
    "ModelsConfig",
    "MAX_BATCH",
    "MAX_CONFIG_BYTES",
    "MAX_EPOCHS",
    "MAX_EXPERTS",
    "MAX_FRAMES",
    "MAX_LAYERS",
    "MAX_SEED",
    "MAX_WIDTH",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "LATENTS",
    "PRESETS",
    "RETIRED_KEYS",
    "Latent",
    "RotConfig",
    "Stage1Config",
    "Stage2Config",
    "SvaeConfig",
    "SvaeEvalConfig",
    "SPLIT_KEYS",
    "TimingConfig",
    "config_json",
    "set_split_keys",
    "load_config",
    "preset",
    "resolve_config",
    "saved_config",
    "with_split_keys",
]

#: The largest config file read (bytes); the paper's config is about 1.5 kB.
MAX_CONFIG_BYTES = 1 << 20
#: YAML nodes (scalars, lists, mappings) in a config file; the spec's §10 config has about 150.
MAX_YAML_NODES = 10_000
#: Nesting of YAML lists and mappings; a config is 4 deep.
MAX_YAML_DEPTH = 32

#: Any layer width, latent size, gate width or ``d_model``: 256x the paper's widest layer. The
#: model's parameter count is bounded too (``hands_data.models.run.MAX_PARAMETERS``): the
#: product of two widths, not each, is what memory holds.
MAX_WIDTH = 65536
#: Hidden layers of an MLP (``rot.hidden``, ``timing.hidden``, ``svae.lc.mlp``); the paper uses 2.
MAX_LAYERS = 16
#: Experts of the SVAE's mixture decoder (the paper: 6); each is a full set of decoder weights.
MAX_EXPERTS = 1024
#: Epochs of any schedule (the paper: 500 at most); a day at a second per epoch is 86 400.
MAX_EPOCHS = 100_000
#: Windows per batch; a batch is also at most the split's training windows (checked with the split).
MAX_BATCH = 1 << 20
#: Frames of a window, a rollout, a horizon or a tolerance (T, l, ar_horizon, tol_frames, ...);
#: an hour at 25 fps is 90 000.
MAX_FRAMES = 100_000
#: Seeds are 32-bit: every generator takes them (numpy's legacy one stops at 2**32 - 1) and a
#: JSON reader that holds numbers as doubles reads them back exactly.
MAX_SEED = 2**32 - 1


def _not_bool(v: object) -> object:
    # floats stay lax (YAML 1.1 reads ``1e-4`` as a string, and the spec's config writes it so),
    # but ``true`` is not the number 1
    if isinstance(v, bool):
        raise ValueError("expected a number, not a boolean")
    return v


def _layers(v: tuple[int, ...]) -> tuple[int, ...]:
    # after the items (a bad width is named by its index first); the length bounds the model
    if len(v) > MAX_LAYERS:
        raise ValueError(f"at most {MAX_LAYERS} hidden layers, not {len(v)}")
    return v


# Integers are strict (no bool, float or string) and bounded above, so that nothing a file says
# reaches an allocator or a loop unchecked.
PosInt = Annotated[int, Strict(), Field(ge=1, le=MAX_FRAMES)]
Frames = Annotated[int, Strict(), Field(ge=0, le=MAX_FRAMES)]
Epochs = Annotated[int, Strict(), Field(ge=1, le=MAX_EPOCHS)]
EpochCount = Annotated[int, Strict(), Field(ge=0, le=MAX_EPOCHS)]
Width = Annotated[int, Strict(), Field(ge=1, le=MAX_WIDTH)]
Layers = Annotated[tuple[Width, ...], Field(min_length=1), AfterValidator(_layers)]
Seed = Annotated[int, Strict(), Field(ge=0, le=MAX_SEED)]
StrictBool = Annotated[bool, Strict()]
PosFloat = Annotated[float, BeforeValidator(_not_bool), Field(gt=0)]
NonNegFloat = Annotated[float, BeforeValidator(_not_bool), Field(ge=0)]
Prob = Annotated[float, BeforeValidator(_not_bool), Field(ge=0, le=1)]
#: Names in a config (joints, pairs): at most this many, each at most 200 characters.
_Names = Annotated[tuple[Annotated[str, Strict(), Field(max_length=200)], ...], Field(max_length=4096)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class CommonConfig(_Strict):
    """Settings shared by every model: frame rate, window, joints, frame, batch, threads.

    ``T``: the split's window unless set (:data:`SPLIT_KEYS`); 25 is the paper's."""

    fps: PosFloat = 25.0
    T: Annotated[int, Strict(), Field(ge=2, le=MAX_FRAMES)] = 25
    joints: Literal["body29", "all"] | _Names = "body29"
    up_axis: Literal["x", "y", "z"] = "y"
    canonical: Literal["heading_last_observed"] = "heading_last_observed"
    batch: Annotated[int, Strict(), Field(ge=1, le=MAX_BATCH)] = 64
    threads: Annotated[int, Strict(), Field(ge=1, le=1024)] | Literal["auto"] = "auto"
    seed: Seed = 0


def _check_lr(epochs: int, decay_start: int, where: str) -> None:
    if decay_start >= epochs:
        raise ValueError(
            f"{where}lr_decay_start ({decay_start}) must be below epochs ({epochs}): the rate "
            "decays linearly from there to lr[1] at the last epoch"
        )


class Stage1Config(_Strict):
    """SVAE stage 1 (encoder + decoder): epochs, KL warm-up, scheduled-sampling ramp, lr."""

    epochs: Epochs = 140
    recon_only: EpochCount = 10
    beta: NonNegFloat = 0.1
    ramp: tuple[Epochs, Epochs] = (1, 50)
    lr: tuple[PosFloat, PosFloat] = (1e-4, 1e-7)
    lr_decay_start: EpochCount = 50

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

    epochs: Epochs = 250
    kl_only: EpochCount = 50
    kl: Literal["q_given_future||p_lc"] = "q_given_future||p_lc"
    freeze: tuple[Literal["encoder", "decoder"], ...] = ("encoder", "decoder")
    sampling_p: Prob = 1.0
    lr: tuple[PosFloat, PosFloat] = (1e-4, 1e-7)
    lr_decay_start: EpochCount = 50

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

    d_model: Width = 128
    heads: Width = 4
    mlp: Layers = (256, 256)

    @model_validator(mode="after")
    def _heads_divide(self) -> LatentControllerConfig:
        if self.d_model % self.heads:
            raise ValueError(f"d_model ({self.d_model}) is not a multiple of heads ({self.heads})")
        return self


#: A latent the SVAE is evaluated with: the LC's mean (deployable), the posterior's mean (sees
#: the future) or zero.
Latent = Literal["lc_mean", "posterior_mean", "zero"]
#: Every latent, in the order ``evaluate`` runs and reports them.
LATENTS: tuple[Latent, ...] = ("lc_mean", "posterior_mean", "zero")


def _one_or_many(v: object) -> object:
    # one name is a list of one (the spec's §10 config writes ``latent: lc_mean``)
    return [v] if isinstance(v, str) else v


def _latent_order(v: tuple[Latent, ...]) -> tuple[Latent, ...]:
    if len(set(v)) != len(v):
        raise ValueError(f"a latent is named twice in {list(v)}")
    return tuple(x for x in LATENTS if x in v)


class SvaeEvalConfig(_Strict):
    """How the SVAE is evaluated (spec §2.8)."""

    latent: Annotated[tuple[Latent, ...], BeforeValidator(_one_or_many), AfterValidator(_latent_order),
                      Field(min_length=1, description="the latents evaluate runs (one name or a list)")] = LATENTS
    frames: Literal["events", "all"] = "events"
    ar: Literal["per_event_from_onset"] = "per_event_from_onset"
    mae: Literal["l2_cm"] = "l2_cm"
    ar_horizon: PosInt | None = None


class SvaeConfig(_Strict):
    """SVAE (trajectory) + latent controller."""

    Z: Width = 32
    hidden: Width = 256
    experts: Annotated[int, Strict(), Field(ge=1, le=MAX_EXPERTS)] = 6
    gate_hidden: Width = 64
    blend: Literal["output", "weight"] = "output"
    init: Literal["linear_per_expert", "mvae_literal"] = "linear_per_expert"
    predict_delta: StrictBool = False
    l: PosInt = 10  # noqa: E741 - the paper's symbol for the rollout length; the split's unless set
    sampling: Literal["per_batch", "per_sample"] = "per_batch"
    stage1: Stage1Config = Stage1Config()
    stage2: Stage2Config = Stage2Config()
    lc: LatentControllerConfig = LatentControllerConfig()
    eval: SvaeEvalConfig = SvaeEvalConfig()


class RotConfig(_Strict):
    """Region-of-transfer CVAE."""

    Z: Width = 16
    hidden: Layers = (256, 256)
    beta: NonNegFloat = 0.1
    epochs: Epochs = 250
    lr: PosFloat = 1e-4
    # the rot windows hands-data split builds end in [t_on, t_tr); no other anchor is built
    anchor: Literal["approach"] = "approach"
    test_z: Literal["zero", "sample"] = "zero"


class TimingConfig(_Strict):
    """Handover timing classifier."""

    hidden: Layers = (128, 128)
    epochs: Epochs = 500
    lr: PosFloat = 1e-3
    threshold: Annotated[float, BeforeValidator(_not_bool), Field(gt=0, lt=1)] = 0.6
    # the timing labels hands-data split builds are "approach" (1 from t_on to t_tr); no other is built
    label: Literal["approach"] = "approach"
    tol_frames: Frames = 12
    debounce: PosInt = 1
    pos_weight: PosFloat | None = None


class ImportanceConfig(_Strict):
    """Joint importance by gradient sensitivity."""

    inputs: Literal["normalised"] = "normalised"
    output: Literal["prob", "logit"] = "prob"
    svae_through_lc: StrictBool = True


class KalmanConfig(_Strict):
    """Constant-velocity Kalman filter on the user's palm."""

    sigma_a: PosFloat = 2.0
    sigma_m: PosFloat = 0.005
    q_model: Literal["discrete_white_noise", "continuous_white_noise"] = "discrete_white_noise"


class BaselineConfig(_Strict):
    """Kalman filter baseline (after Ajoudani et al.), triggered at the ground-truth onset.

    The activation region of spec §7 (b) has no settings here: ``evaluate`` does not report it
    yet (``hands_data.models.baseline.activation_triggers`` takes its sphere as arguments)."""

    kf: KalmanConfig = KalmanConfig()
    k_pred: Frames = 5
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


#: The smoke preset: every code path (both SVAE stages with KL, scheduled sampling and the LC's
#: KL-only and rollout phases, ROT, timing) in well under a minute of CPU on a split of the
#: README's example made with ``hands-data split``'s defaults (T 25, l 10, stride 1): small
#: widths and one epoch per phase (an SVAE or LC rollout epoch reads every window ``l`` times,
#: most of it canonicalising windows, whatever the widths), batches of 32 (a small split has a
#: hundred-odd ROT windows, and a batch is at most those). No window or rollout: the split's.
_SMOKE: dict[str, Any] = {
    "common": {"batch": 32, "threads": 1},
    "svae": {
        "Z": 4, "hidden": 16, "experts": 3, "gate_hidden": 8,
        "stage1": {"epochs": 1, "recon_only": 0, "ramp": [1, 1], "lr_decay_start": 0, "beta": 0.1},
        "stage2": {"epochs": 2, "kl_only": 1, "sampling_p": 0.5, "lr_decay_start": 1},
        "lc": {"d_model": 16, "heads": 2, "mlp": [32, 32]},
    },
    "rot": {"Z": 4, "hidden": [32, 32], "epochs": 3, "beta": 0.1},
    "timing": {"hidden": [32, 32], "epochs": 5, "threshold": 0.6, "tol_frames": 3},
    "baseline": {"k_pred": 5, "stop_distance": 0.12, "v_max": 0.6},
}

#: The presets by name. Neither sets a key of :data:`SPLIT_KEYS`: both train at the split's
#: window and rollout.
PRESETS: dict[str, dict[str, Any]] = {"paper": {}, "smoke": _SMOKE}

#: The keys a config may leave to the split, each with the split option it then takes
#: (``SplitOptions.window``, ``SplitOptions.rollout``): a run's ``common.T`` is the split's
#: window and its ``svae.l`` the split's rollout unless the config sets them.
SPLIT_KEYS: dict[str, str] = {"common.T": "window", "svae.l": "rollout"}


def preset(name: str) -> ModelsConfig:
    """The named preset: ``paper`` (spec §10) or ``smoke`` (spec §8.2, every code path on CPU)."""
    if name not in PRESETS:
        raise ModelConfigError(None, None, f"unknown preset {shorten(name)}; expected one of {sorted(PRESETS)}")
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


def _found(value: object, limit: int = 80) -> str:
    """A value from the file, quoted for a message without building its whole text: a list's
    first items (each shortened) up to ``limit`` characters, anything else
    :func:`~hands_data.errors.shorten`."""
    if not isinstance(value, list | tuple) or not value:
        return shorten(value, limit)
    text = "["
    for i, item in enumerate(value):
        text += (", " if i else "") + shorten(item, limit)
        if len(text) > limit:
            return text[:limit] + "..."
    return text + "]"


def _key(loc: tuple[int | str, ...]) -> str | None:
    return ".".join(printable(str(p), 60) for p in loc) or None


#: Lists longer than this are refused before validation (``common.joints`` takes at most 4096).
_MAX_ITEMS = 8192


def _precheck(data: Mapping[Any, Any], model: type[BaseModel], loc: tuple[Any, ...],
              unknown: list[tuple[Any, ...]]) -> None:
    """Collect the unknown keys of ``data`` (a section of ``model``) into ``unknown`` and refuse
    an overlong list, before pydantic: its error list for a file of 100 000 bad keys takes
    longer to build than the file to read."""
    for k, v in data.items():
        field = model.model_fields.get(k) if isinstance(k, str) else None
        if field is None:
            unknown.append((*loc, k))
            continue
        ann = field.annotation
        if isinstance(v, Mapping) and isinstance(ann, type) and issubclass(ann, BaseModel):
            _precheck(v, ann, (*loc, k), unknown)
        elif isinstance(v, list | tuple) and len(v) > _MAX_ITEMS:
            raise ModelConfigError(None, _key((*loc, k)), f"a list of {len(v)} items; at most {_MAX_ITEMS}")


def _validate(data: Mapping[str, Any], path: Path | None) -> ModelsConfig:
    unknown: list[tuple[Any, ...]] = []
    try:
        _precheck(data, ModelsConfig, (), unknown)
    except ModelConfigError as e:
        raise ModelConfigError(path, e.key, e.problem) from None
    if unknown:
        allowed = _allowed_keys(unknown[0])
        problem = "unknown key" + (f" (allowed here: {', '.join(allowed)})" if allowed else "")
        if len(unknown) > 1:
            problem += f"; and {len(unknown) - 1} more unknown key{'s' if len(unknown) > 2 else ''}"
        raise ModelConfigError(path, _key(unknown[0]), problem)
    try:
        return ModelsConfig.model_validate(data)
    except ValidationError as e:
        err = e.errors(include_url=False)[0]
        loc = tuple(err["loc"])
        if err["type"] == "extra_forbidden":
            allowed = _allowed_keys(loc)
            problem = "unknown key" + (f" (allowed here: {', '.join(allowed)})" if allowed else "")
        else:
            problem = f"{str(err['msg'])[:300]} (found {_found(err.get('input'))})"
        more = e.error_count() - 1
        if more:
            problem += f"; and {more} more problem{'s' if more > 1 else ''}"
        raise ModelConfigError(path, _key(loc), problem) from None


def _yaml_events(yaml: Any, text: str, loader: type, path: Path) -> None:
    """Refuse, from the parser's events and before any object is built, an alias, more than
    :data:`MAX_YAML_NODES` nodes or nesting deeper than :data:`MAX_YAML_DEPTH`."""
    nodes = depth = 0
    for ev in yaml.parse(text, Loader=loader):
        line = ev.start_mark.line + 1 if ev.start_mark is not None else None
        if isinstance(ev, yaml.AliasEvent):
            raise ModelConfigError(path, None, f"line {line}: YAML alias *{printable(str(ev.anchor), 60)}; "
                                               "aliases are not read in a config (write the value out)")
        if isinstance(ev, yaml.NodeEvent):
            nodes += 1
            if nodes > MAX_YAML_NODES:
                raise ModelConfigError(path, None, f"line {line}: more than {MAX_YAML_NODES} YAML nodes; "
                                                   "a config has a few hundred")
        if isinstance(ev, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                raise ModelConfigError(path, None, f"line {line}: nested more than {MAX_YAML_DEPTH} deep")
        elif isinstance(ev, yaml.CollectionEndEvent):
            depth -= 1


def _load_yaml(text: str, path: Path) -> object:
    try:
        import yaml
    except ImportError:
        raise ModelConfigError(
            path, None, "YAML needs PyYAML, which is not installed; write the config as JSON"
        ) from None
    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser: 1 MB in milliseconds
    try:
        _yaml_events(yaml, text, loader, path)
        return yaml.load(text, Loader=loader)  # a safe loader: CSafeLoader or SafeLoader
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(e, "problem", None) or type(e).__name__
        raise ModelConfigError(path, None, f"{where}invalid YAML ({printable(str(problem), 200)})") from None
    except RecursionError:
        raise ModelConfigError(path, None, "invalid YAML (nested too deeply)") from None


def _load_json(text: str, path: Path) -> object:
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ModelConfigError(path, None, f"line {e.lineno}: invalid JSON ({e.msg})") from None
    except RecursionError:
        raise ModelConfigError(path, None, "invalid JSON (nested too deeply)") from None
    except ValueError as e:  # an integer of more digits than int() converts
        raise ModelConfigError(path, None, f"invalid JSON ({printable(str(e), 120)})") from None


def _unreadable(path: Path, problem: str) -> ModelConfigError:
    said = problem if problem.startswith("cannot be read") else f"cannot be read: {problem}"
    return ModelConfigError(path, None, said)


def _read_mapping(path: Path) -> dict[str, Any]:
    suffix = path.suffix.lower()
    if suffix not in (".json", ".yaml", ".yml"):
        raise ModelConfigError(path, None, "expected a .json, .yaml or .yml config file")
    raw = read_bounded(path, max_bytes=MAX_CONFIG_BYTES, fail=lambda problem: _unreadable(path, problem))
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ModelConfigError(path, None, f"not UTF-8 (byte {e.start})") from None
    data = _load_json(text, path) if suffix == ".json" else _load_yaml(text, path)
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
                path, "preset", f"unknown preset {_found(base_name)}; expected one of {sorted(PRESETS)}"
            )
        data = _merge(PRESETS[base_name], data)
    return _validate(data, path)


def set_split_keys(config: ModelsConfig) -> dict[str, int]:
    """The keys of :data:`SPLIT_KEYS` that ``config`` sets (a file, a preset or a caller named
    them), with their values; the others come from the split."""
    out = {}
    if "T" in config.common.model_fields_set:
        out["common.T"] = config.common.T
    if "l" in config.svae.model_fields_set:
        out["svae.l"] = config.svae.l
    return out


def with_split_keys(config: ModelsConfig, *, window: int, rollout: int) -> ModelsConfig:
    """``config`` with the split's ``window`` as ``common.T`` and its ``rollout`` as ``svae.l``
    where ``config`` does not set them (:func:`set_split_keys`); both are set in the result, so
    resolving it again keeps them. Whether set values fit the split is
    ``hands_data.models.data.config_for_split``'s question, not this one's."""
    given = set_split_keys(config)
    data = config.model_dump()
    data["common"]["T"] = given.get("common.T", window)
    data["svae"]["l"] = given.get("svae.l", rollout)
    return _validate(data, None)


def resolve_config(spec: str | Path) -> ModelsConfig:
    """A preset name (``smoke``, ``paper``) or a config file path."""
    if isinstance(spec, str) and spec in PRESETS:
        return preset(spec)
    return load_config(spec)


#: Keys of the spec's §10 config that changed nothing and are no longer keys: ``common.split``
#: (the split is made by ``hands-data split``, whose options say which pairs are held out),
#: ``timing.onset_window`` (the split builds only the ``approach`` label), ``baseline.region``
#: (the Kalman baseline is triggered at the ground-truth onset). A file naming one is refused.
RETIRED_KEYS: tuple[tuple[str, str], ...] = (("common", "split"), ("timing", "onset_window"), ("baseline", "region"))


def saved_config(data: object) -> ModelsConfig:
    """The configuration saved with a run (a checkpoint's ``config``) by this or an earlier
    version, as that version ran it: the :data:`RETIRED_KEYS` are dropped, and an
    ``svae.eval.latent`` of one name (which earlier versions wrote, and ignored: they evaluated
    every latent) reads as every latent. Raises pydantic's ``ValidationError`` (a ``ValueError``)."""
    if not isinstance(data, Mapping):
        return ModelsConfig.model_validate(data)
    data = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    for section, key in RETIRED_KEYS:
        if isinstance(data.get(section), dict):
            data[section].pop(key, None)
    svae = data.get("svae")
    if isinstance(svae, dict) and isinstance(svae.get("eval"), Mapping) and isinstance(svae["eval"].get("latent"), str):
        svae["eval"] = {**svae["eval"], "latent": list(LATENTS)}
    return ModelsConfig.model_validate(data)


def config_json(config: ModelsConfig) -> str:
    """The configuration as canonical JSON (sorted keys): written beside a run and into checkpoints."""
    return json.dumps(config.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
